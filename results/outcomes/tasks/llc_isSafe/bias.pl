% llc_isSafe from simulated outcomes: 264 states, labels from simulated outcomes or records; body predicates built by sil_sumo.logic.thresholds (relevance filter: 24 of 94 candidates).
head_pred(llc_isSafe,1).
body_pred(left_isValid,1).  % MI 0.1903 bits
body_pred(frontLeftGap_m_lt_99p5,1).  % MI 0.0721 bits; frontLeftGap_m < 99.5 m
body_pred(frontLeft_isBusy,1).  % MI 0.0699 bits
body_pred(frontLeftGap_m_lt_97p5,1).  % MI 0.0685 bits; frontLeftGap_m < 97.5 m
body_pred(backLeftGap_m_lt_174p5,1).  % MI 0.0656 bits; backLeftGap_m < 174.5 m
body_pred(backLeft_isBusy,1).  % MI 0.0656 bits
body_pred(backRightGap_m_lt_35p5,1).  % MI 0.0604 bits; backRightGap_m < 35.5 m
body_pred(backRightGap_m_lt_36p5,1).  % MI 0.0573 bits; backRightGap_m < 36.5 m
body_pred(backLeftGap_m_lt_91,1).  % MI 0.0519 bits; backLeftGap_m < 91 m
body_pred(backLeftTtc_s_lt_9p8,1).  % MI 0.0484 bits; backLeftTtc_s < 9.8 s
body_pred(backDv_mps_lt_m3p2,1).  % MI 0.0484 bits; backDv_mps < -3.2 m/s
body_pred(backLeftTtc_s_lt_10p6,1).  % MI 0.0474 bits; backLeftTtc_s < 10.6 s
body_pred(backLeftDv_mps_lt_m1,1).  % MI 0.0466 bits; backLeftDv_mps < -1 m/s
body_pred(backLeftDv_mps_lt_m0p7,1).  % MI 0.0460 bits; backLeftDv_mps < -0.7 m/s
body_pred(right_isValid,1).  % MI 0.0460 bits
body_pred(frontRightVel_isEqual,1).  % MI 0.0442 bits
body_pred(ego_speed_mps_lt_25p2,1).  % MI 0.0438 bits; ego_speed_mps < 25.2 m/s
body_pred(backRightGap_isSafe,1).  % MI 0.0430 bits
body_pred(frontGap_m_lt_73p5,1).  % MI 0.0429 bits; frontGap_m < 73.5 m
body_pred(frontGap_m_lt_76,1).  % MI 0.0422 bits; frontGap_m < 76 m
body_pred(backDv_mps_lt_m2p9,1).  % MI 0.0388 bits; backDv_mps < -2.9 m/s
body_pred(rightVel_isBigger,1).  % MI 0.0376 bits
body_pred(ego_speed_mps_lt_30p8,1).  % MI 0.0339 bits; ego_speed_mps < 30.8 m/s
body_pred(backLeftVel_isLower,1).  % MI 0.0337 bits
body_pred(left_isInvalid,1).
body_pred(frontLeftGap_m_ge_99p5,1).
body_pred(frontLeft_isFree,1).
body_pred(frontLeftGap_m_ge_97p5,1).
body_pred(backLeftGap_m_ge_174p5,1).
body_pred(backLeft_isFree,1).
body_pred(backRightGap_m_ge_35p5,1).
body_pred(backRightGap_m_ge_36p5,1).
body_pred(backLeftGap_m_ge_91,1).
body_pred(backLeftTtc_s_ge_9p8,1).
body_pred(backDv_mps_ge_m3p2,1).
body_pred(backLeftTtc_s_ge_10p6,1).
body_pred(backLeftDv_mps_ge_m1,1).
body_pred(backLeftDv_mps_ge_m0p7,1).
body_pred(right_isInvalid,1).
body_pred(ego_speed_mps_ge_25p2,1).
body_pred(backRightGap_isUnsafe,1).
body_pred(frontGap_m_ge_73p5,1).
body_pred(frontGap_m_ge_76,1).
body_pred(backDv_mps_ge_m2p9,1).
body_pred(ego_speed_mps_ge_30p8,1).
