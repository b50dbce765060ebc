% SIL rule base: the paper's h1-h10 (text order, sil_sumo.core.predicates.HEADS) and our h11-h20
% (gaps in the adjacent lanes, lanes that end; sil_sumo.core.predicates.SAFETY_HEADS), each learned by
% sil_sumo.logic.ilp (exact mode: the smallest program consistent with every example) from a
% freshly generated clean knowledge-acquisition dataset (sil_sumo.logic.knowledge).
% Regenerate with:  python -m sil_sumo learn --all --out rules/sil_rules.pl
% Read with sil_sumo.logic.rulebase.load_rule_base (one clause per line; a head's clauses are
% a disjunction).

% h1 rlc_isFatal (Fatal Lane Changing / RLC; paper Table 'rules' h1)
% dataset sha256=cc6f82ae84a7f6be0f1af90166b1376fdf793a712861b38dc8ad0a79bf44144e examples=1024 (+768/-256) bias=20 body predicates
% settings: exact max_body=none max_clauses=none | size=4 status=optimal tp=768 fp=0 tn=256 fn=0 | learned in 0.049 s
rlc_isFatal(S) :- right_isBusy(S).
rlc_isFatal(S) :- not(right_isValid(S)).

% h2 llc_isFatal (Fatal Lane Changing / LLC; paper Table 'rules' h2)
% dataset sha256=d3f5e7c4cbb264eb597ce371d907b1d9947fd10e1b3bafcf6e6aca7f12373320 examples=1024 (+768/-256) bias=20 body predicates
% settings: exact max_body=none max_clauses=none | size=4 status=optimal tp=768 fp=0 tn=256 fn=0 | learned in 0.036 s
llc_isFatal(S) :- left_isBusy(S).
llc_isFatal(S) :- not(left_isValid(S)).

% h3 rlc_isRisky (Risky Lane Changing / RLC; paper Table 'rules' h4)
% dataset sha256=c7ec091f30cf53db1b11475a4421627441f471c2a6b533d7058d49802ddd1906 examples=1024 (+448/-576) bias=14 body predicates
% settings: exact max_body=none max_clauses=none | size=6 status=optimal tp=448 fp=0 tn=576 fn=0 | learned in 0.037 s
rlc_isRisky(S) :- backRight_isBusy(S), backRightVel_isBigger(S).
rlc_isRisky(S) :- frontRight_isBusy(S), frontRightVel_isLower(S).

% h4 llc_isRisky (Risky Lane Changing / LLC; paper Table 'rules' h5)
% dataset sha256=77bffa73ffabae49069360330db5a42ef7400b5fd1d145e9aec63fbbef992951 examples=1024 (+448/-576) bias=14 body predicates
% settings: exact max_body=none max_clauses=none | size=6 status=optimal tp=448 fp=0 tn=576 fn=0 | learned in 0.034 s
llc_isRisky(S) :- backLeft_isBusy(S), backLeftVel_isBigger(S).
llc_isRisky(S) :- frontLeft_isBusy(S), frontLeftVel_isLower(S).

% h5 lk_isRisky (Risky Lane Changing / LK; paper Table 'rules' h3)
% dataset sha256=a8be11e1b6351198afca24b9ab5aabfd3f66039457375497849027ee65a18794 examples=1024 (+128/-896) bias=16 body predicates
% settings: exact max_body=none max_clauses=none | size=4 status=optimal tp=128 fp=0 tn=896 fn=0 | learned in 0.035 s
lk_isRisky(S) :- back_isBusy(S), backVel_isBigger(S), not(backDist_isSafe(S)).

% h6 llc_isBetter (Efficient Lane Changing / LLC; paper Table 'rules' h7)
% dataset sha256=62942ccc4affba2e8dbf23ce10ee1fbe536c2364f85cc21c531cc7c625a37002 examples=1024 (+128/-896) bias=20 body predicates
% settings: exact max_body=none max_clauses=none | size=4 status=optimal tp=128 fp=0 tn=896 fn=0 | learned in 0.037 s
llc_isBetter(S) :- front_isBusy(S), not(left_isBusy(S)), not(frontLeft_isBusy(S)).

% h7 rlc_isBetter (Efficient Lane Changing / RLC; paper Table 'rules' h6)
% dataset sha256=65f18114fa9bcd79a784f59ac038f339ec09b9dd6484568dabf59fe7b1151853 examples=1024 (+32/-992) bias=20 body predicates
% settings: exact max_body=none max_clauses=none | size=6 status=optimal tp=32 fp=0 tn=992 fn=0 | learned in 0.039 s
rlc_isBetter(S) :- front_isBusy(S), left_isBusy(S), frontLeft_isBusy(S), not(right_isBusy(S)), not(frontRight_isBusy(S)).

% h8 reachDesiredSpeed (Smooth Longitudinal Velocity / Catch-up; paper Table 'rules' h8)
% dataset sha256=c524c7b839d82ba75e5055b5b4f2ffcba24d9ed192350cf8a46f92b8fd86c0e6 examples=1024 (+512/-512) bias=16 body predicates
% settings: exact max_body=none max_clauses=none | size=2 status=optimal tp=512 fp=0 tn=512 fn=0 | learned in 0.058 s
reachDesiredSpeed(S) :- not(front_isBusy(S)).

% h9 reachFrontSpeed (Smooth Longitudinal Velocity / Follow-up; paper Table 'rules' h9)
% dataset sha256=39e42435f640975dfd42b431236b6aecd423ef1e71a0be398899f6ab08a7e4d8 examples=1024 (+256/-768) bias=16 body predicates
% settings: exact max_body=none max_clauses=none | size=3 status=optimal tp=256 fp=0 tn=768 fn=0 | learned in 0.036 s
reachFrontSpeed(S) :- front_isBusy(S), frontDist_isSafe(S).

% h10 brake (Smooth Longitudinal Velocity / Brake; paper Table 'rules' h10)
% dataset sha256=aa77e9a96649ccb9ff1ff38d91e3fdf3278e4dfd4d837f422584a7c2a45e4833 examples=1024 (+128/-896) bias=16 body predicates
% settings: exact max_body=none max_clauses=none | size=4 status=optimal tp=128 fp=0 tn=896 fn=0 | learned in 0.040 s
brake(S) :- front_isBusy(S), frontVel_isLower(S), not(frontDist_isSafe(S)).

% h11 rlcGap_isFatal (Fatal Lane Changing (gap) / RLC; paper Table 'rules' -)
% dataset sha256=5f36611f825bba2cbde9a66b63e2a7d651baf8bcabc2a38b975efd8cbb911e1e examples=1024 (+768/-256) bias=18 body predicates
% settings: exact max_body=none max_clauses=none | size=4 status=optimal tp=768 fp=0 tn=256 fn=0 | learned in 0.032 s
rlcGap_isFatal(S) :- not(backRightGap_isSafe(S)).
rlcGap_isFatal(S) :- not(frontRightGap_isSafe(S)).

% h12 llcGap_isFatal (Fatal Lane Changing (gap) / LLC; paper Table 'rules' -)
% dataset sha256=b6ac6374d097729920cd73174c909b03f4d8cefc848534dd02879d80d399245f examples=1024 (+768/-256) bias=18 body predicates
% settings: exact max_body=none max_clauses=none | size=4 status=optimal tp=768 fp=0 tn=256 fn=0 | learned in 0.035 s
llcGap_isFatal(S) :- not(backLeftGap_isSafe(S)).
llcGap_isFatal(S) :- not(frontLeftGap_isSafe(S)).

% h13 rlcLaneEnd_isRisky (Risky Lane Changing (lane end) / RLC; paper Table 'rules' -)
% dataset sha256=2b31f677c35030a0d30b98f0884c2e87e0cf23e5059d73c20febf6c7f706c5db examples=1024 (+512/-512) bias=20 body predicates
% settings: exact max_body=none max_clauses=none | size=2 status=optimal tp=512 fp=0 tn=512 fn=0 | learned in 0.036 s
rlcLaneEnd_isRisky(S) :- rightLane_isEnding(S).

% h14 llcLaneEnd_isRisky (Risky Lane Changing (lane end) / LLC; paper Table 'rules' -)
% dataset sha256=c054b02827bbde1f05421505bb33cb64c25c45b8b4d13e5b7d52f1e868a6f7b2 examples=1024 (+512/-512) bias=20 body predicates
% settings: exact max_body=none max_clauses=none | size=2 status=optimal tp=512 fp=0 tn=512 fn=0 | learned in 0.040 s
llcLaneEnd_isRisky(S) :- leftLane_isEnding(S).

% h15 llc_isMandatory (Mandatory Lane Changing / LLC; paper Table 'rules' -)
% dataset sha256=8ee96c29cfabd27d849873001e1e30ba8c13707704fab71021f421bc02e3dfee examples=1024 (+128/-896) bias=20 body predicates
% settings: exact max_body=none max_clauses=none | size=4 status=optimal tp=128 fp=0 tn=896 fn=0 | learned in 0.032 s
llc_isMandatory(S) :- lane_isEnding(S), left_isValid(S), not(leftLane_isEnding(S)).

% h16 rlc_isMandatory (Mandatory Lane Changing / RLC; paper Table 'rules' -)
% dataset sha256=a845fa7e6928b746f1f0a3201e45ecf7b27c2babc5af8cb38ee3b9e6677a9983 examples=1024 (+96/-928) bias=20 body predicates
% settings: exact max_body=none max_clauses=none | size=10 status=optimal tp=96 fp=0 tn=928 fn=0 | learned in 0.055 s
rlc_isMandatory(S) :- lane_isEnding(S), right_isValid(S), leftLane_isEnding(S), not(rightLane_isEnding(S)).
rlc_isMandatory(S) :- lane_isEnding(S), right_isValid(S), not(rightLane_isEnding(S)), not(left_isValid(S)).

% h17 lkGap_isRisky (Risky Lane Changing (gap) / LK; paper Table 'rules' -)
% dataset sha256=a435727b00f1adc2c7a53a5dc5a1bd1d712cc20be0ab4a029c5087682f48ac5c examples=1024 (+512/-512) bias=18 body predicates
% settings: exact max_body=none max_clauses=none | size=2 status=optimal tp=512 fp=0 tn=512 fn=0 | learned in 0.041 s
lkGap_isRisky(S) :- not(backGap_isSafe(S)).

% h18 lc_isTooLate (Fatal Lane Changing (follower) / RLC/LLC; paper Table 'rules' -)
% dataset sha256=5097524b56c669f50b93269aa0d84128e414fc25e98b697d5d8b5238345d4d72 examples=1024 (+512/-512) bias=18 body predicates
% settings: exact max_body=none max_clauses=none | size=2 status=optimal tp=512 fp=0 tn=512 fn=0 | learned in 0.036 s
lc_isTooLate(S) :- backTtc_isShort(S).

% h19 signal_isStop (Signal / Stop; paper Table 'rules' -)
% dataset sha256=c48539cab72e818ce4d02343aa44f40fdbcce50fadba3f203e891401f39b55f6 examples=1024 (+640/-384) bias=19 body predicates
% settings: exact max_body=none max_clauses=none | size=5 status=optimal tp=640 fp=0 tn=384 fn=0 | learned in 0.037 s
signal_isStop(S) :- signal_isRed(S).
signal_isStop(S) :- signal_isYellow(S), signalDist_isStoppable(S).

% h20 rlcBlocked_isBetter (Efficient Lane Changing (blocked lane) / RLC; paper Table 'rules' -)
% dataset sha256=d6901321af97b1514724377b02a73ec839476489c00aa3ed6438e98f843ad647 examples=1024 (+64/-960) bias=19 body predicates
% settings: exact max_body=none max_clauses=none | size=5 status=optimal tp=64 fp=0 tn=960 fn=0 | learned in 0.056 s
rlcBlocked_isBetter(S) :- front_isStopped(S), not(right_isBusy(S)), not(frontRight_isBusy(S)), not(signal_isRed(S)).
