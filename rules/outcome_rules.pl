% SIL rule base with outcome-learned heads (issue 26), written by
% python -m sil_sumo learn --from-outcomes ... --rules-out FILE.
% The hand rules of sil_rules.pl except: llc_isFatal := not llc_isSafe; rlc_isFatal := not rlc_isSafe; brake := brake_isNeeded; switched off (the outcome rule judges the action): llcGap_isFatal, llc_isRisky, rlcGap_isFatal, rlc_isRisky.

% llc_isSafe: 264 states (+81/-183), dataset sha256=d0cd37ec28a82432ae9efe3f7660cc92ae9c7746545711759e3f5785e59ae731, objective fscore beta=0.25, best
%   threshold backDv_mps_lt_m3p2 = backDv_mps < -3.2 m/s
%   threshold backLeftGap_m_lt_91 = backLeftGap_m < 91 m
%   threshold frontLeftGap_m_lt_99p5 = frontLeftGap_m < 99.5 m
llc_isSafe(S) :- left_isValid(S), backDv_mps_lt_m3p2(S), not(backLeftGap_m_lt_91(S)).
llc_isSafe(S) :- frontLeftGap_m_lt_99p5(S), not(backLeftGap_m_lt_91(S)), not(right_isValid(S)).
llc_isFatal(S) :- not(llc_isSafe(S)).
llcGap_isFatal(S) :- left_isBusy(S), not(left_isBusy(S)).   % never true (switched off)
llc_isRisky(S) :- left_isBusy(S), not(left_isBusy(S)).   % never true (switched off)

% rlc_isSafe: 264 states (+108/-156), dataset sha256=f9f45a37ae478d6f9ee3ba2a83e74aee327babef6d1267d13800dfbe918b80a6, objective fscore beta=0.25, best
%   threshold backLeftDv_mps_lt_0p7 = backLeftDv_mps < 0.7 m/s
%   threshold backLeftTtc_s_lt_75p2 = backLeftTtc_s < 75.2 s
%   threshold backRightDv_mps_lt_m0p1 = backRightDv_mps < -0.1 m/s
%   threshold backTtc_s_lt_59p3 = backTtc_s < 59.3 s
%   threshold frontRightGap_m_lt_16p5 = frontRightGap_m < 16.5 m
rlc_isSafe(S) :- right_isValid(S), backLeftTtc_s_lt_75p2(S), not(backTtc_s_lt_59p3(S)).
rlc_isSafe(S) :- backRightDv_mps_lt_m0p1(S), backLeftDv_mps_lt_0p7(S), not(frontRightGap_m_lt_16p5(S)).
rlc_isFatal(S) :- not(rlc_isSafe(S)).
rlcGap_isFatal(S) :- right_isBusy(S), not(right_isBusy(S)).   % never true (switched off)
rlc_isRisky(S) :- right_isBusy(S), not(right_isBusy(S)).   % never true (switched off)

% brake_isNeeded: 264 states (+3/-261), dataset sha256=c1d83fc3adec4416de59cdaae7fff0a0d85d9430a6cf6743a5b6be83289bf274, objective fscore beta=2, best
% (empty program: brake_isNeeded never holds)
brake(S) :- brake_isNeeded(S).
brake_isNeeded(S) :- front_isBusy(S), not(front_isBusy(S)).   % never true (empty program)

% The hand-labelled rules kept:
lk_isRisky(S) :- back_isBusy(S), backVel_isBigger(S), not(backDist_isSafe(S)).
llc_isBetter(S) :- front_isBusy(S), not(left_isBusy(S)), not(frontLeft_isBusy(S)).
rlc_isBetter(S) :- front_isBusy(S), left_isBusy(S), frontLeft_isBusy(S), not(right_isBusy(S)), not(frontRight_isBusy(S)).
reachDesiredSpeed(S) :- not(front_isBusy(S)).
reachFrontSpeed(S) :- front_isBusy(S), frontDist_isSafe(S).
rlcLaneEnd_isRisky(S) :- rightLane_isEnding(S).
llcLaneEnd_isRisky(S) :- leftLane_isEnding(S).
llc_isMandatory(S) :- lane_isEnding(S), left_isValid(S), not(leftLane_isEnding(S)).
rlc_isMandatory(S) :- lane_isEnding(S), right_isValid(S), leftLane_isEnding(S), not(rightLane_isEnding(S)).
rlc_isMandatory(S) :- lane_isEnding(S), right_isValid(S), not(rightLane_isEnding(S)), not(left_isValid(S)).
lkGap_isRisky(S) :- not(backGap_isSafe(S)).
lc_isTooLate(S) :- backTtc_isShort(S).
