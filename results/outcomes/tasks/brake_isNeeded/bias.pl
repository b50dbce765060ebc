% brake_isNeeded from simulated outcomes: 802 states, labels from simulated outcomes or records; body predicates built by sil_sumo.logic.thresholds (relevance filter: 24 of 97 candidates).
head_pred(brake_isNeeded,1).
body_pred(frontTtc_s_lt_7p6,1).  % MI 0.0557 bits; frontTtc_s < 7.6 s
body_pred(frontTtc_s_lt_5p2,1).  % MI 0.0554 bits; frontTtc_s < 5.2 s
body_pred(frontLeftTtc_s_lt_2p3,1).  % MI 0.0411 bits; frontLeftTtc_s < 2.3 s
body_pred(left_isValid,1).  % MI 0.0391 bits
body_pred(frontLeftTtc_s_lt_2p7,1).  % MI 0.0391 bits; frontLeftTtc_s < 2.7 s
body_pred(frontLeftDv_mps_lt_m5p5,1).  % MI 0.0328 bits; frontLeftDv_mps < -5.5 m/s
body_pred(frontLeftDv_mps_lt_m7p9,1).  % MI 0.0309 bits; frontLeftDv_mps < -7.9 m/s
body_pred(frontGap_m_lt_11,1).  % MI 0.0264 bits; frontGap_m < 11 m
body_pred(frontGap_m_lt_17,1).  % MI 0.0262 bits; frontGap_m < 17 m
body_pred(frontLeftGap_isSafe,1).  % MI 0.0248 bits
body_pred(frontDist_isSafe,1).  % MI 0.0226 bits
body_pred(frontLeftVel_isLower,1).  % MI 0.0217 bits
body_pred(right_isValid,1).  % MI 0.0190 bits
body_pred(frontDv_mps_lt_m2p4,1).  % MI 0.0169 bits; frontDv_mps < -2.4 m/s
body_pred(frontDv_mps_lt_m8,1).  % MI 0.0167 bits; frontDv_mps < -8 m/s
body_pred(frontVel_isEqual,1).  % MI 0.0157 bits
body_pred(ego_speed_mps_lt_29p2,1).  % MI 0.0147 bits; ego_speed_mps < 29.2 m/s
body_pred(backDv_mps_lt_0,1).  % MI 0.0132 bits; backDv_mps < 0 m/s
body_pred(backGap_m_lt_77,1).  % MI 0.0130 bits; backGap_m < 77 m
body_pred(ego_speed_mps_lt_25p6,1).  % MI 0.0128 bits; ego_speed_mps < 25.6 m/s
body_pred(frontVel_isLower,1).  % MI 0.0127 bits
body_pred(frontLeftGap_m_lt_9,1).  % MI 0.0126 bits; frontLeftGap_m < 9 m
body_pred(backGap_m_lt_174,1).  % MI 0.0115 bits; backGap_m < 174 m
body_pred(back_isBusy,1).  % MI 0.0115 bits
body_pred(frontTtc_s_ge_7p6,1).
body_pred(frontTtc_s_ge_5p2,1).
body_pred(frontLeftTtc_s_ge_2p3,1).
body_pred(left_isInvalid,1).
body_pred(frontLeftTtc_s_ge_2p7,1).
body_pred(frontLeftDv_mps_ge_m5p5,1).
body_pred(frontLeftDv_mps_ge_m7p9,1).
body_pred(frontGap_m_ge_11,1).
body_pred(frontGap_m_ge_17,1).
body_pred(frontLeftGap_isUnsafe,1).
body_pred(frontDist_isUnsafe,1).
body_pred(right_isInvalid,1).
body_pred(frontDv_mps_ge_m2p4,1).
body_pred(frontDv_mps_ge_m8,1).
body_pred(ego_speed_mps_ge_29p2,1).
body_pred(backDv_mps_ge_0,1).
body_pred(backGap_m_ge_77,1).
body_pred(ego_speed_mps_ge_25p6,1).
body_pred(frontLeftGap_m_ge_9,1).
body_pred(backGap_m_ge_174,1).
body_pred(back_isFree,1).
