% rlc_isSafe from simulated outcomes: 598 states, labels from simulated outcomes or records; body predicates built by sil_sumo.logic.thresholds (relevance filter: 24 of 99 candidates).
head_pred(rlc_isSafe,1).
body_pred(frontRightGap_isSafe,1).  % MI 0.1679 bits
body_pred(frontRightGap_m_lt_95,1).  % MI 0.1503 bits; frontRightGap_m < 95 m
body_pred(frontRightGap_m_lt_91p5,1).  % MI 0.1500 bits; frontRightGap_m < 91.5 m
body_pred(frontRight_isBusy,1).  % MI 0.1393 bits
body_pred(backRightTtc_s_lt_58p7,1).  % MI 0.0812 bits; backRightTtc_s < 58.7 s
body_pred(frontRightTtc_s_lt_3p8,1).  % MI 0.0779 bits; frontRightTtc_s < 3.8 s
body_pred(backRightTtc_s_lt_90p8,1).  % MI 0.0777 bits; backRightTtc_s < 90.8 s
body_pred(frontRightTtc_s_lt_3p6,1).  % MI 0.0774 bits; frontRightTtc_s < 3.6 s
body_pred(backRightDv_mps_lt_0p2,1).  % MI 0.0751 bits; backRightDv_mps < 0.2 m/s
body_pred(ego_speed_mps_lt_15p5,1).  % MI 0.0748 bits; ego_speed_mps < 15.5 m/s
body_pred(ego_speed_mps_lt_14p8,1).  % MI 0.0696 bits; ego_speed_mps < 14.8 m/s
body_pred(backRightVel_isBigger,1).  % MI 0.0671 bits
body_pred(frontRightDv_mps_lt_0,1).  % MI 0.0665 bits; frontRightDv_mps < 0 m/s
body_pred(backRightDv_mps_lt_m7p7,1).  % MI 0.0635 bits; backRightDv_mps < -7.7 m/s
body_pred(frontRightDv_mps_lt_m0p1,1).  % MI 0.0615 bits; frontRightDv_mps < -0.1 m/s
body_pred(frontRightVel_isLower,1).  % MI 0.0485 bits
body_pred(backTtc_s_lt_14p3,1).  % MI 0.0344 bits; backTtc_s < 14.3 s
body_pred(frontRightVel_isBigger,1).  % MI 0.0342 bits
body_pred(backTtc_s_lt_52p6,1).  % MI 0.0322 bits; backTtc_s < 52.6 s
body_pred(rightDv_mps_lt_1p2,1).  % MI 0.0315 bits; rightDv_mps < 1.2 m/s
body_pred(rightVel_isBigger,1).  % MI 0.0315 bits
body_pred(backRightVel_isLower,1).  % MI 0.0300 bits
body_pred(rightGap_m_lt_4p5,1).  % MI 0.0250 bits; rightGap_m < 4.5 m
body_pred(backDv_mps_lt_0p2,1).  % MI 0.0249 bits; backDv_mps < 0.2 m/s
body_pred(frontRightGap_isUnsafe,1).
body_pred(frontRightGap_m_ge_95,1).
body_pred(frontRightGap_m_ge_91p5,1).
body_pred(frontRight_isFree,1).
body_pred(backRightTtc_s_ge_58p7,1).
body_pred(frontRightTtc_s_ge_3p8,1).
body_pred(backRightTtc_s_ge_90p8,1).
body_pred(frontRightTtc_s_ge_3p6,1).
body_pred(backRightDv_mps_ge_0p2,1).
body_pred(ego_speed_mps_ge_15p5,1).
body_pred(ego_speed_mps_ge_14p8,1).
body_pred(frontRightDv_mps_ge_0,1).
body_pred(backRightDv_mps_ge_m7p7,1).
body_pred(frontRightDv_mps_ge_m0p1,1).
body_pred(backTtc_s_ge_14p3,1).
body_pred(backTtc_s_ge_52p6,1).
body_pred(rightDv_mps_ge_1p2,1).
body_pred(rightGap_m_ge_4p5,1).
body_pred(backDv_mps_ge_0p2,1).
