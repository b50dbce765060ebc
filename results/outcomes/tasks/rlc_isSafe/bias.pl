% rlc_isSafe from simulated outcomes: 264 states, labels from simulated outcomes or records; body predicates built by sil_sumo.logic.thresholds (relevance filter: 22 of 95 candidates).
head_pred(rlc_isSafe,1).
body_pred(right_isValid,1).  % MI 0.2436 bits
body_pred(backRightDv_mps_lt_m1,1).  % MI 0.1101 bits; backRightDv_mps < -1 m/s
body_pred(backRightDv_mps_lt_m0p1,1).  % MI 0.1101 bits; backRightDv_mps < -0.1 m/s
body_pred(backRightVel_isLower,1).  % MI 0.1004 bits
body_pred(ego_speed_mps_lt_9p3,1).  % MI 0.0611 bits; ego_speed_mps < 9.3 m/s
body_pred(backRightTtc_s_lt_58p7,1).  % MI 0.0554 bits; backRightTtc_s < 58.7 s
body_pred(ego_speed_mps_lt_14p8,1).  % MI 0.0554 bits; ego_speed_mps < 14.8 m/s
body_pred(backLeftTtc_s_lt_56p6,1).  % MI 0.0541 bits; backLeftTtc_s < 56.6 s
body_pred(backDv_mps_lt_m6p3,1).  % MI 0.0541 bits; backDv_mps < -6.3 m/s
body_pred(backDv_mps_lt_m7p1,1).  % MI 0.0523 bits; backDv_mps < -7.1 m/s
body_pred(backRightTtc_s_lt_8p6,1).  % MI 0.0513 bits; backRightTtc_s < 8.6 s
body_pred(backLeftTtc_s_lt_75p2,1).  % MI 0.0511 bits; backLeftTtc_s < 75.2 s
body_pred(backLeftDv_mps_lt_0p7,1).  % MI 0.0507 bits; backLeftDv_mps < 0.7 m/s
body_pred(backLeftDv_mps_lt_1p1,1).  % MI 0.0504 bits; backLeftDv_mps < 1.1 m/s
body_pred(backTtc_s_lt_33p5,1).  % MI 0.0439 bits; backTtc_s < 33.5 s
body_pred(backLeftVel_isBigger,1).  % MI 0.0434 bits
body_pred(frontRightGap_m_lt_16p5,1).  % MI 0.0431 bits; frontRightGap_m < 16.5 m
body_pred(backRightVel_isBigger,1).  % MI 0.0425 bits
body_pred(backTtc_s_lt_59p3,1).  % MI 0.0414 bits; backTtc_s < 59.3 s
body_pred(frontRightGap_m_lt_18,1).  % MI 0.0410 bits; frontRightGap_m < 18 m
body_pred(rightDv_mps_lt_0p8,1).  % MI 0.0373 bits; rightDv_mps < 0.8 m/s
body_pred(rightVel_isBigger,1).  % MI 0.0345 bits
body_pred(right_isInvalid,1).
body_pred(backRightDv_mps_ge_m1,1).
body_pred(backRightDv_mps_ge_m0p1,1).
body_pred(ego_speed_mps_ge_9p3,1).
body_pred(backRightTtc_s_ge_58p7,1).
body_pred(ego_speed_mps_ge_14p8,1).
body_pred(backLeftTtc_s_ge_56p6,1).
body_pred(backDv_mps_ge_m6p3,1).
body_pred(backDv_mps_ge_m7p1,1).
body_pred(backRightTtc_s_ge_8p6,1).
body_pred(backLeftTtc_s_ge_75p2,1).
body_pred(backLeftDv_mps_ge_0p7,1).
body_pred(backLeftDv_mps_ge_1p1,1).
body_pred(backTtc_s_ge_33p5,1).
body_pred(frontRightGap_m_ge_16p5,1).
body_pred(backTtc_s_ge_59p3,1).
body_pred(frontRightGap_m_ge_18,1).
body_pred(rightDv_mps_ge_0p8,1).
