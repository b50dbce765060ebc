% overtake_isSafe from simulated outcomes: 120 states, labels from simulated outcomes or records; body predicates built by sil_sumo.logic.thresholds (relevance filter: 20 of 100 candidates).
head_pred(overtake_isSafe,1).
body_pred(rightTtc_s_lt_0p4,1).  % MI 0.2226 bits; rightTtc_s < 0.4 s
body_pred(rightGap_m_lt_0p5,1).  % MI 0.2101 bits; rightGap_m < 0.5 m
body_pred(rightTtc_s_lt_0p2,1).  % MI 0.2101 bits; rightTtc_s < 0.2 s
body_pred(rightDv_mps_lt_4,1).  % MI 0.1866 bits; rightDv_mps < 4 m/s
body_pred(rightGap_m_lt_m1,1).  % MI 0.1834 bits; rightGap_m < -1 m
body_pred(rightDv_mps_lt_2p9,1).  % MI 0.1737 bits; rightDv_mps < 2.9 m/s
body_pred(rightVel_isBigger,1).  % MI 0.1420 bits
body_pred(frontRightGap_m_lt_81p5,1).  % MI 0.0928 bits; frontRightGap_m < 81.5 m
body_pred(ego_speed_mps_lt_8p3,1).  % MI 0.0907 bits; ego_speed_mps < 8.3 m/s
body_pred(frontDv_mps_lt_m8p3,1).  % MI 0.0907 bits; frontDv_mps < -8.3 m/s
body_pred(signalTime_s_lt_30p1,1).  % MI 0.0907 bits; signalTime_s < 30.1 s
body_pred(right_isBusy,1).  % MI 0.0893 bits
body_pred(frontTtc_s_lt_5p1,1).  % MI 0.0886 bits; frontTtc_s < 5.1 s
body_pred(frontGap_m_lt_33p5,1).  % MI 0.0833 bits; frontGap_m < 33.5 m
body_pred(frontDv_mps_lt_m10p6,1).  % MI 0.0781 bits; frontDv_mps < -10.6 m/s
body_pred(signalTime_s_lt_23p6,1).  % MI 0.0781 bits; signalTime_s < 23.6 s
body_pred(ego_speed_mps_lt_10p6,1).  % MI 0.0781 bits; ego_speed_mps < 10.6 m/s
body_pred(frontTtc_s_lt_5p5,1).  % MI 0.0772 bits; frontTtc_s < 5.5 s
body_pred(backTtc_s_lt_5p6,1).  % MI 0.0749 bits; backTtc_s < 5.6 s
body_pred(frontGap_m_lt_14p5,1).  % MI 0.0735 bits; frontGap_m < 14.5 m
body_pred(rightTtc_s_ge_0p4,1).
body_pred(rightGap_m_ge_0p5,1).
body_pred(rightTtc_s_ge_0p2,1).
body_pred(rightDv_mps_ge_4,1).
body_pred(rightGap_m_ge_m1,1).
body_pred(rightDv_mps_ge_2p9,1).
body_pred(frontRightGap_m_ge_81p5,1).
body_pred(ego_speed_mps_ge_8p3,1).
body_pred(frontDv_mps_ge_m8p3,1).
body_pred(signalTime_s_ge_30p1,1).
body_pred(right_isFree,1).
body_pred(frontTtc_s_ge_5p1,1).
body_pred(frontGap_m_ge_33p5,1).
body_pred(frontDv_mps_ge_m10p6,1).
body_pred(signalTime_s_ge_23p6,1).
body_pred(ego_speed_mps_ge_10p6,1).
body_pred(frontTtc_s_ge_5p5,1).
body_pred(backTtc_s_ge_5p6,1).
body_pred(frontGap_m_ge_14p5,1).
