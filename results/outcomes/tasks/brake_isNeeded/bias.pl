% brake_isNeeded from simulated outcomes: 264 states, labels from simulated outcomes or records; body predicates built by sil_sumo.logic.thresholds (relevance filter: 7 of 79 candidates).
head_pred(brake_isNeeded,1).
body_pred(frontLeftDv_mps_lt_m15p9,1).  % MI 0.0897 bits; frontLeftDv_mps < -15.9 m/s
body_pred(frontLeftTtc_s_lt_1p2,1).  % MI 0.0670 bits; frontLeftTtc_s < 1.2 s
body_pred(backRightDv_mps_lt_m11p1,1).  % MI 0.0434 bits; backRightDv_mps < -11.1 m/s
body_pred(frontLeftTtc_s_lt_0p8,1).  % MI 0.0434 bits; frontLeftTtc_s < 0.8 s
body_pred(frontRightDv_mps_lt_m12p4,1).  % MI 0.0434 bits; frontRightDv_mps < -12.4 m/s
body_pred(frontRightDv_mps_lt_m7p2,1).  % MI 0.0382 bits; frontRightDv_mps < -7.2 m/s
body_pred(frontRightTtc_s_lt_7p2,1).  % MI 0.0353 bits; frontRightTtc_s < 7.2 s
body_pred(frontLeftDv_mps_ge_m15p9,1).
body_pred(frontLeftTtc_s_ge_1p2,1).
body_pred(backRightDv_mps_ge_m11p1,1).
body_pred(frontLeftTtc_s_ge_0p8,1).
body_pred(frontRightDv_mps_ge_m12p4,1).
body_pred(frontRightDv_mps_ge_m7p2,1).
body_pred(frontRightTtc_s_ge_7p2,1).
