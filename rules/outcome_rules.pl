% SIL rule base with outcome-learned heads, written by
% python -m sil_sumo learn --from-outcomes ... --rules-out FILE.
% The hand rules of sil_rules.pl except: llc_isFatal := not llc_isSafe; rlc_isFatal := not rlc_isSafe; brake := brake_isNeeded; switched off (the outcome rule judges the action): llcGap_isFatal, llc_isRisky, rlcGap_isFatal, rlc_isRisky.

% llc_isSafe: 802 states (+250/-552), dataset sha256=8c73f66e0fc3473a4c555b100d58937f9fce92ed1915d5801f0bb02075e75b64, objective fscore beta=0.25, best
%   threshold backLeftGap_m_lt_95 = backLeftGap_m < 95 m
%   threshold backLeftTtc_s_lt_11p3 = backLeftTtc_s < 11.3 s
%   threshold frontLeftGap_m_lt_175 = frontLeftGap_m < 175 m
%   threshold frontLeftTtc_s_lt_90p1 = frontLeftTtc_s < 90.1 s
%   threshold leftGap_m_lt_127p5 = leftGap_m < 127.5 m
%   threshold leftTtc_s_lt_5 = leftTtc_s < 5 s
llc_isSafe(S) :- left_isValid(S), not(backLeftGap_m_lt_95(S)), not(leftTtc_s_lt_5(S)), not(frontLeftTtc_s_lt_90p1(S)).
llc_isSafe(S) :- left_isValid(S), not(backLeftTtc_s_lt_11p3(S)), not(leftGap_m_lt_127p5(S)), not(frontLeftGap_m_lt_175(S)).
llc_isFatal(S) :- not(llc_isSafe(S)).
llcGap_isFatal(S) :- left_isBusy(S), not(left_isBusy(S)).   % never true (switched off)
llc_isRisky(S) :- left_isBusy(S), not(left_isBusy(S)).   % never true (switched off)

% rlc_isSafe: 802 states (+401/-401), dataset sha256=8db0a5f46f172257818ca23822210bd50a4dd5631399fbb3ea6c36c92d98aace, objective fscore beta=0.25, best
%   threshold backRightDv_mps_lt_m7p7 = backRightDv_mps < -7.7 m/s
%   threshold backTtc_s_lt_52p6 = backTtc_s < 52.6 s
%   threshold frontRightGap_m_lt_95 = frontRightGap_m < 95 m
%   threshold frontRightTtc_s_lt_3p8 = frontRightTtc_s < 3.8 s
rlc_isSafe(S) :- right_isValid(S), backRightDv_mps_lt_m7p7(S), not(frontRightTtc_s_lt_3p8(S)).
rlc_isSafe(S) :- right_isValid(S), frontRightGap_isSafe(S), not(frontRightGap_m_lt_95(S)), not(backTtc_s_lt_52p6(S)).
rlc_isFatal(S) :- not(rlc_isSafe(S)).
rlcGap_isFatal(S) :- right_isBusy(S), not(right_isBusy(S)).   % never true (switched off)
rlc_isRisky(S) :- right_isBusy(S), not(right_isBusy(S)).   % never true (switched off)

% brake_isNeeded: 802 states (+35/-767), dataset sha256=ee6d27b0d6285f26c3eb68a1dc7f811c1f6d985293e1a53571b4c44a7d6d9b43, objective fscore beta=1, best
%   threshold ego_speed_mps_lt_29p2 = ego_speed_mps < 29.2 m/s
%   threshold frontLeftTtc_s_lt_2p3 = frontLeftTtc_s < 2.3 s
%   threshold frontTtc_s_lt_5p2 = frontTtc_s < 5.2 s
brake_isNeeded(S) :- frontTtc_s_lt_5p2(S).
brake_isNeeded(S) :- frontLeftTtc_s_lt_2p3(S), right_isValid(S), not(ego_speed_mps_lt_29p2(S)).
brake(S) :- brake_isNeeded(S).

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
signal_isStop(S) :- signal_isRed(S).
signal_isStop(S) :- signal_isYellow(S), signalDist_isStoppable(S).
rlcBlocked_isBetter(S) :- front_isStopped(S), not(right_isBusy(S)), not(frontRight_isBusy(S)), not(signal_isRed(S)).
