% llc_isSafe from simulated outcomes: 439 states, labels from simulated outcomes or records; body predicates built by sil_sumo.logic.thresholds (relevance filter: 24 of 98 candidates).
head_pred(llc_isSafe,1).
body_pred(backLeftGap_isSafe,1).  % MI 0.1336 bits
body_pred(backLeftTtc_s_lt_10p6,1).  % MI 0.0743 bits; backLeftTtc_s < 10.6 s
body_pred(backLeftGap_m_lt_95,1).  % MI 0.0698 bits; backLeftGap_m < 95 m
body_pred(backLeftTtc_s_lt_11p3,1).  % MI 0.0694 bits; backLeftTtc_s < 11.3 s
body_pred(backLeftGap_m_lt_90,1).  % MI 0.0694 bits; backLeftGap_m < 90 m
body_pred(backLeft_isBusy,1).  % MI 0.0648 bits
body_pred(leftGap_m_lt_127p5,1).  % MI 0.0517 bits; leftGap_m < 127.5 m
body_pred(leftGap_m_lt_5,1).  % MI 0.0517 bits; leftGap_m < 5 m
body_pred(left_isBusy,1).  % MI 0.0517 bits
body_pred(frontLeftDv_mps_lt_14p7,1).  % MI 0.0421 bits; frontLeftDv_mps < 14.7 m/s
body_pred(frontLeftDv_mps_lt_10p5,1).  % MI 0.0406 bits; frontLeftDv_mps < 10.5 m/s
body_pred(ego_speed_mps_lt_29,1).  % MI 0.0382 bits; ego_speed_mps < 29 m/s
body_pred(leftDv_mps_lt_m0p1,1).  % MI 0.0360 bits; leftDv_mps < -0.1 m/s
body_pred(leftDv_mps_lt_m0p4,1).  % MI 0.0344 bits; leftDv_mps < -0.4 m/s
body_pred(leftTtc_s_lt_5,1).  % MI 0.0329 bits; leftTtc_s < 5 s
body_pred(leftTtc_s_lt_22p4,1).  % MI 0.0327 bits; leftTtc_s < 22.4 s
body_pred(backLeftDv_mps_lt_0p2,1).  % MI 0.0322 bits; backLeftDv_mps < 0.2 m/s
body_pred(frontLeftGap_m_lt_175,1).  % MI 0.0294 bits; frontLeftGap_m < 175 m
body_pred(frontLeft_isBusy,1).  % MI 0.0294 bits
body_pred(frontLeftTtc_s_lt_90p1,1).  % MI 0.0291 bits; frontLeftTtc_s < 90.1 s
body_pred(frontLeftTtc_s_lt_79p1,1).  % MI 0.0289 bits; frontLeftTtc_s < 79.1 s
body_pred(frontRightVel_isEqual,1).  % MI 0.0268 bits
body_pred(frontLeftGap_m_lt_96p5,1).  % MI 0.0257 bits; frontLeftGap_m < 96.5 m
body_pred(leftVel_isLower,1).  % MI 0.0246 bits
body_pred(backLeftGap_isUnsafe,1).
body_pred(backLeftTtc_s_ge_10p6,1).
body_pred(backLeftGap_m_ge_95,1).
body_pred(backLeftTtc_s_ge_11p3,1).
body_pred(backLeftGap_m_ge_90,1).
body_pred(backLeft_isFree,1).
body_pred(leftGap_m_ge_127p5,1).
body_pred(leftGap_m_ge_5,1).
body_pred(left_isFree,1).
body_pred(frontLeftDv_mps_ge_14p7,1).
body_pred(frontLeftDv_mps_ge_10p5,1).
body_pred(ego_speed_mps_ge_29,1).
body_pred(leftDv_mps_ge_m0p1,1).
body_pred(leftDv_mps_ge_m0p4,1).
body_pred(leftTtc_s_ge_5,1).
body_pred(leftTtc_s_ge_22p4,1).
body_pred(backLeftDv_mps_ge_0p2,1).
body_pred(frontLeftGap_m_ge_175,1).
body_pred(frontLeft_isFree,1).
body_pred(frontLeftTtc_s_ge_90p1,1).
body_pred(frontLeftTtc_s_ge_79p1,1).
body_pred(frontLeftGap_m_ge_96p5,1).
