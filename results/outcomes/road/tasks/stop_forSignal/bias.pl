% stop_forSignal from simulated outcomes: 100 states, labels from simulated outcomes or records; body predicates built by sil_sumo.logic.thresholds (relevance filter: 11 of 78 candidates).
head_pred(stop_forSignal,1).
body_pred(signal_isRed,1).  % MI 0.2846 bits
body_pred(frontGap_m_lt_174,1).  % MI 0.1652 bits; frontGap_m < 174 m
body_pred(front_isBusy,1).  % MI 0.1652 bits
body_pred(frontRightDv_mps_lt_m5p7,1).  % MI 0.1241 bits; frontRightDv_mps < -5.7 m/s
body_pred(frontRightTtc_s_lt_9p2,1).  % MI 0.1241 bits; frontRightTtc_s < 9.2 s
body_pred(signalTime_s_lt_6,1).  % MI 0.1177 bits; signalTime_s < 6 s
body_pred(signalTime_s_lt_5,1).  % MI 0.1090 bits; signalTime_s < 5 s
body_pred(frontDv_mps_lt_m0p4,1).  % MI 0.1035 bits; frontDv_mps < -0.4 m/s
body_pred(frontTtc_s_lt_90p2,1).  % MI 0.1035 bits; frontTtc_s < 90.2 s
body_pred(frontVel_isLower,1).  % MI 0.0900 bits
body_pred(frontRightGap_isSafe,1).  % MI 0.0876 bits
body_pred(signal_isNotRed,1).
body_pred(frontGap_m_ge_174,1).
body_pred(front_isFree,1).
body_pred(frontRightDv_mps_ge_m5p7,1).
body_pred(frontRightTtc_s_ge_9p2,1).
body_pred(signalTime_s_ge_6,1).
body_pred(signalTime_s_ge_5,1).
body_pred(frontDv_mps_ge_m0p4,1).
body_pred(frontTtc_s_ge_90p2,1).
body_pred(frontRightGap_isUnsafe,1).
