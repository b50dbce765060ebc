"""The SIL policy: aggregation on hand-built scenes, rule-file edits, errors, explanations."""
import math

import numpy as np
import pytest
from helpers import DATA

from sil_sumo.core.decision import BRAKE, CATCH_UP, FOLLOW_UP, LK, LLC, RLC, EgoState
from sil_sumo.core.params import LongitudinalParams, PerceptionParams
from sil_sumo.core.perception import Ego, Neighbours, perceive
from sil_sumo.policies.sil import RuleBase, RuleFileError, SILPolicy

PAPER_RULES = DATA / "sil_rules_paper.pl"
PP = PerceptionParams()
#: The opt-in cut-in view (off by default, docs/sil_policy.md "Cut-ins").
PP_CUT_IN = PerceptionParams(cut_in_view=True)
V = 30.0  # AV speed, m/s

# Sector placements in the AV frame: (ds, rel_lane) for a 4.5 m car next to a 4.5 m AV.
AT = {"front": (40.0, 0), "back": (-40.0, 0), "left": (0.0, 1), "right": (0.0, -1),
      "frontLeft": (40.0, 1), "frontRight": (40.0, -1), "backLeft": (-40.0, 1), "backRight": (-40.0, -1)}


def scene(*vehicles, left_valid=True, right_valid=True, v=V):
    """vehicles: (sector, speed) or (sector, speed, ds) tuples."""
    ds, lanes, speeds = [], [], []
    for veh in vehicles:
        sector, speed = veh[0], veh[1]
        d, lane = AT[sector]
        ds.append(veh[2] if len(veh) > 2 else d)
        lanes.append(lane)
        speeds.append(speed)
    n = len(ds)
    nb = Neighbours(np.array(ds, float), np.array(lanes, float) * 3.75, np.array(lanes), np.array(speeds, float),
                    np.full(n, 4.5), np.full(n, 1.9), tuple(f"v{i}" for i in range(n)))
    return perceive(Ego(v, 4.5, 1.9, left_valid, right_valid), nb, PP)


def ego(lane=1, n_lanes=3, changing=False, origin=None, target=None, v=V):
    return EgoState(speed_mps=v, lane_index=lane, n_lanes=n_lanes, changing_lanes=changing,
                    origin_lane=lane if origin is None else origin, target_lane=lane if target is None else target,
                    lateral_offset_m=0.0, time_s=0.0)


@pytest.fixture(scope="module")
def policy():
    return SILPolicy(RuleBase.load(PAPER_RULES), PP, LongitudinalParams())


def test_free_road_keeps_lane_and_catches_up(policy):
    d = policy.decide(scene(), ego())
    assert d.lane_action == LK and d.phase == CATCH_UP
    assert d.explanation.reason == "default" and d.accel_mps2 > 0


def test_slow_leader_prefers_left_lane_change(policy):
    d = policy.decide(scene(("front", 20.0)), ego())
    assert d.lane_action == LLC and d.explanation.winner_rule == "llc_isBetter"
    assert d.phase == FOLLOW_UP
    assert "front_isBusy" in str(d.explanation) and "(h6)" in str(d.explanation)


def test_right_when_left_is_blocked(policy):
    d = policy.decide(scene(("front", 20.0), ("left", 30.0), ("frontLeft", 30.0)), ego())
    assert d.lane_action == RLC and d.explanation.winner_rule == "rlc_isBetter"
    assert d.explanation.removed[LLC] == ("llc_isFatal", "fatal")
    assert "LLC removed (fatal): left_isBusy (h2)" in str(d.explanation)


def test_fatal_lane_changes_are_removed_at_road_edges(policy):
    d = policy.decide(scene(("front", 20.0), left_valid=False), ego(lane=2))
    assert d.lane_action == LK   # LLC fatal (no lane); RLC not better (left not busy)
    assert d.explanation.removed[LLC] == ("llc_isFatal", "fatal")
    assert RLC not in d.explanation.removed   # allowed, but h7 does not prefer it here


def test_risky_left_is_removed(policy):
    # A faster car coming up behind on the left makes LLC risky: keep lane and follow.
    d = policy.decide(scene(("front", 20.0), ("backLeft", 40.0)), ego())
    assert d.explanation.removed[LLC] == ("llc_isRisky", "risky")
    assert d.lane_action == LK


def test_risky_lane_keeping_escapes_a_fast_approacher(policy):
    # A much faster car close behind: LK risky (h5), no lane change is better -> LLC (priority).
    d = policy.decide(scene(("back", 40.0, -12.0)), ego())
    assert d.explanation.removed[LK] == ("lk_isRisky", "risky")
    assert d.lane_action == LLC


def test_risky_fallback_when_nothing_else_remains(policy):
    # Both lane changes fatal (no lanes) and LK risky: the risky LK is the fallback.
    d = policy.decide(scene(("back", 40.0, -12.0), left_valid=False, right_valid=False), ego(lane=0, n_lanes=1))
    assert d.lane_action == LK and d.explanation.reason == "fallback"


def test_brake_when_too_close_to_a_slower_leader(policy):
    d = policy.decide(scene(("front", 20.0, 12.0)), ego())
    assert d.phase == BRAKE and d.accel_mps2 < 0


def test_abort_a_lane_change_that_became_fatal(policy):
    d = policy.decide(scene(("left", 30.0)), ego(lane=1, changing=True, origin=1, target=2))
    assert d.abort and d.explanation.reason == "abort"
    d2 = policy.decide(scene(), ego(lane=1, changing=True, origin=1, target=2))
    assert not d2.abort


def test_abort_a_lane_change_that_became_risky_unless_nothing_safer_remains(policy):
    # A faster car closing in on the target lane from behind: back to the origin lane...
    d = policy.decide(scene(("backLeft", 40.0)), ego(lane=1, changing=True, origin=1, target=2))
    assert d.abort
    # ...but not when the origin lane is risky too and the change is the fallback.
    d = policy.decide(scene(("backLeft", 40.0), ("back", 40.0, -12.0), ("right", 30.0)),
                      ego(lane=1, changing=True, origin=1, target=2))
    assert not d.abort
    # Once across the lane line (in the target lane) the change is held.
    d = policy.decide(scene(("back", 40.0, -30.0)), ego(lane=2, changing=True, origin=1, target=2))
    assert not d.abort


def test_editing_one_rule_changes_the_decision(tmp_path):
    edited = tmp_path / "rules.pl"
    text = PAPER_RULES.read_text()
    # h6 rewritten: never prefer LLC.
    text = text.replace("llc_isBetter(S) :- front_isBusy(S), not(left_isBusy(S)), not(frontLeft_isBusy(S)).",
                        "llc_isBetter(S) :- fail.")
    edited.write_text(text)
    p = SILPolicy(RuleBase.load(edited), PP, LongitudinalParams())
    d = p.decide(scene(("front", 20.0)), ego())
    assert d.lane_action == LK


def test_unknown_predicate_and_missing_head_are_errors(tmp_path):
    bad = tmp_path / "bad.pl"
    bad.write_text(PAPER_RULES.read_text().replace("right_isBusy(S) ;", "right_isBusyy(S) ;"))
    with pytest.raises(RuleFileError, match=r"bad.pl:\d+:\d+: unknown predicate 'right_isBusyy'"):
        RuleBase.load(bad)
    missing = tmp_path / "missing.pl"
    missing.write_text("\n".join(l for l in PAPER_RULES.read_text().splitlines() if not l.startswith("brake")))
    with pytest.raises(RuleFileError, match="missing.pl: no rule for head.*brake"):
        RuleBase.load(missing)
    syntax = tmp_path / "syntax.pl"
    syntax.write_text("rlc_isFatal(S) :- right_isBusy(S\n")
    with pytest.raises(RuleFileError, match="syntax.pl:"):
        RuleBase.load(syntax)


def test_paper_printed_propositional_form_is_accepted(tmp_path):
    f = tmp_path / "printed.pl"
    f.write_text(PAPER_RULES.read_text().replace("(S)", ""))
    rb = RuleBase.load(f)
    assert rb.evaluate(scene(("right", 30.0)).predicates.tolist())[0] is True


def test_helper_heads_are_inlined(tmp_path):
    f = tmp_path / "helpers.pl"
    f.write_text(PAPER_RULES.read_text().replace(
        "llc_isBetter(S) :- front_isBusy(S), not(left_isBusy(S)), not(frontLeft_isBusy(S)).",
        "left_isFree(X) :- not(left_isBusy(X)), !.\n"
        "llc_isBetter(S) :- front_isBusy(S), left_isFree(S), \\+ frontLeft_isBusy(S)."))
    p = SILPolicy(RuleBase.load(f), PP, LongitudinalParams())
    assert p.decide(scene(("front", 20.0)), ego()).lane_action == LLC


# --- gap rules (h11/h12), lane ends (h13-h16) and the lane-end fallback -----------

from sil_sumo.core.params import LaneEndParams  # noqa: E402
from sil_sumo.core.predicates import OPTIONAL_HEADS  # noqa: E402
from sil_sumo.policies.sil import DEFAULT_RULES  # noqa: E402

LE = LaneEndParams()


@pytest.fixture(scope="module")
def shipped():
    """The learned rule base with h1-h21 (rules/sil_rules.pl)."""
    return SILPolicy(RuleBase.load(DEFAULT_RULES), PP, LongitudinalParams())


def road(rows=(), v=V, left_valid=True, right_valid=True, here=math.inf, left=math.inf, right=math.inf):
    """rows: (ds, rel_lane, speed); lane-end distances from the AV's front bumper, m."""
    n = len(rows)
    a = np.array(rows, float).reshape(n, 3)
    nb = Neighbours(a[:, 0], a[:, 1] * 3.75, a[:, 1].astype(int), a[:, 2], np.full(n, 4.5),
                    np.full(n, 1.9), tuple(f"v{i}" for i in range(n)))
    return perceive(Ego(v, 4.5, 1.9, left_valid, right_valid, here, left, right), nb, PP)


def test_paper_rule_base_has_no_safety_heads_and_shipped_has_all(policy, shipped):
    assert policy.rules.missing == OPTIONAL_HEADS
    assert shipped.rules.missing == ()


def test_gap_rule_removes_a_change_in_front_of_a_fast_car_beyond_the_radar(policy, shipped):
    # AV at 5 m/s behind a slow leader; a car 25 m/s faster 125 m back in the left lane (beyond
    # the 100 m sectors): it needs 6 + 0.5*30 + 25*1 + 25^2/6 = 150 m. The paper changes left.
    p = road([(20.0, 0, 2.0), (-130.0, 1, 30.0)], v=5.0)
    assert not p["backLeft_isBusy"] and not p["backLeftGap_isSafe"]
    assert policy.decide(p, ego(v=5.0)).lane_action == LLC
    d = shipped.decide(p, ego(v=5.0))
    assert d.lane_action == LK and d.explanation.removed[LLC] == ("llcGap_isFatal", "fatal")
    assert "¬backLeftGap_isSafe (h12)" in str(d.explanation)
    # Beyond gap_range_m (160 m) the car is not judged: the change is allowed again.
    far = road([(20.0, 0, 2.0), (-170.0, 1, 30.0)], v=5.0)
    assert far["backLeftGap_isSafe"] and shipped.decide(far, ego(v=5.0)).lane_action == LLC


def test_gap_formula_boundary():
    # Ahead in the right lane, AV 30 m/s, TV 20 m/s: need = 6 + 0.5*30 + 10*1 + 100/6 = 47.67 m.
    need = PP.gap_min_m + PP.gap_headway_s * 30.0 + 10.0 * PP.gap_reaction_s + 100.0 / (2 * PP.gap_closing_decel_mps2)
    at = lambda gap: road([(gap + 4.5, -1, 20.0)])["frontRightGap_isSafe"]  # noqa: E731
    assert not at(need - 0.01) and at(need + 0.01)
    # Separating vehicles need only the minimum plus the rear vehicle's headway.
    assert road([(-(6.0 + 0.5 * 20.0 + 0.1 + 4.5), 1, 20.0)])["backLeftGap_isSafe"]
    # An invalid side is never judged.
    assert road([(-10.0, 1, 40.0)], left_valid=False)["backLeftGap_isSafe"]


def test_mandatory_merge_leaves_an_ending_lane_over_a_risky_rule(shipped):
    # Lane ends in 100 m at 20 m/s (< 20*10 + 50 m): LLC is mandatory (h15), even though a car
    # 3 m/s faster behind on the left makes it risky (h4) - its gap (55.5 m) is safe.
    p = road([(-60.0, 1, 23.0)], v=20.0, here=100.0)
    assert p["lane_isEnding"] and p["backLeftVel_isBigger"] and p["backLeftGap_isSafe"]
    d = shipped.decide(p, ego(lane=0, v=20.0))
    assert d.lane_action == LLC and d.explanation.reason == "mandatory"
    assert d.explanation.winner_rule == "llc_isMandatory"
    assert d.mandatory    # the executor does not hold it off with the lane-change cooldown
    # A lane change toward it is not aborted for being risky.
    assert not shipped.decide(p, ego(lane=0, changing=True, origin=0, target=1, v=20.0)).abort
    # Far from the end (400 m) the lane is not 'ending' yet: nothing mandatory.
    assert not road([], v=20.0, here=400.0)["lane_isEnding"]


def test_rlc_mandatory_when_the_left_lane_is_missing(shipped):
    p = road([], v=20.0, left_valid=False, here=80.0)
    d = shipped.decide(p, ego(lane=2, v=20.0))
    assert d.lane_action == RLC and d.explanation.winner_rule == "rlc_isMandatory"


def test_blocked_mandatory_merge_slows_behind_the_target_lane_car(shipped):
    # A car alongside on the left: the mandatory LLC is fatal (h2); keep lane and drop behind it.
    p = road([(0.0, 1, 20.0)], v=20.0, here=150.0)
    d = shipped.decide(p, ego(lane=0, v=20.0))
    assert d.lane_action == LK and d.explanation.removed[LLC] == ("llc_isFatal", "fatal")
    v_behind = 20.0 - PP.velocity_threshold_mps
    assert d.accel_mps2 == pytest.approx((v_behind - 20.0) / LongitudinalParams().dt_s)
    assert d.explanation.limit == "merge behind v0" and "capped: merge behind v0" in str(d.explanation)


def test_lane_end_fallback_never_drives_off_the_end(shipped):
    # No lane to go to, 20 m left at 20 m/s: the speed profile sqrt(2 b (D - m)) caps a_x.
    p = road([], v=20.0, left_valid=False, right_valid=False, here=20.0)
    d = shipped.decide(p, ego(lane=0, n_lanes=1, v=20.0))
    v_end = math.sqrt(2 * LE.decel_mps2 * (20.0 - LE.stop_margin_m))
    assert d.lane_action == LK and d.accel_mps2 == pytest.approx((v_end - 20.0) / LongitudinalParams().dt_s)
    assert d.explanation.limit.startswith("lane end in 20 m")
    # Closed loop on the profile: driving the capped a_x (bounded at max_decel) stops before the end.
    from sil_sumo.sim.controllers import LongitudinalController
    lon = LongitudinalController(LongitudinalParams())
    lon.reset(20.0)
    x, v, dt = 0.0, 20.0, 0.04
    for _ in range(2000):
        dd = shipped.decide(road([], v=v, left_valid=False, right_valid=False, here=200.0 - x),
                            ego(lane=0, n_lanes=1, v=v))
        a = lon.step(dd.accel_mps2, v, dt)
        v = max(v + a * dt, 0.0)
        x += v * dt
    assert 200.0 - LE.stop_margin_m - 1.0 < x < 200.0 and v < 0.05


def test_entering_a_lane_that_ends_is_risky(shipped):
    # Overtaking wanted, left blocked, the right lane ends in 120 m: RLC removed as risky (h13).
    rows = [(40.0, 0, 20.0), (0.0, 1, 30.0), (40.0, 1, 30.0)]
    assert shipped.decide(road(rows), ego()).lane_action == RLC
    d = shipped.decide(road(rows, right=120.0), ego())
    assert d.lane_action == LK and d.explanation.removed[RLC] == ("rlcLaneEnd_isRisky", "risky")


def test_abort_when_the_gap_becomes_fatal(shipped):
    p = road([(-40.0, 1, 45.0)])          # 15 m/s faster, 35.5 m back: needs > 60 m
    assert shipped.decide(p, ego(lane=1, changing=True, origin=1, target=2)).abort


def test_escape_a_fast_car_closing_in_from_behind_in_time(policy, shipped):
    # The at-fault scene of highd_25 R2L episode 75 (seed 0), 3 s before the contact: AV at
    # 6.9 m/s in the leftmost lane behind a slower leader; h25_431 38.5 m behind, 15.35 m/s
    # faster (replayed: it never brakes); frontRight 17.4 m ahead, 2.4 m/s faster.
    v = 6.9
    p = road([(20.94 + 4.5, 0, v - 2.69), (-(38.55 + 4.5), 0, v + 15.35), (17.44 + 4.5, -1, v + 2.44)],
             v=v, left_valid=False)
    assert p["backDist_isSafe"] and not p["backGap_isSafe"]
    assert policy.decide(p, ego(lane=2, v=v)).lane_action == LK        # the paper waits until 15 m
    d = shipped.decide(p, ego(lane=2, v=v))
    assert d.lane_action == RLC and d.explanation.removed[LK] == ("lkGap_isRisky", "risky")
    assert "¬backGap_isSafe (h17)" in str(d.explanation)


def test_no_lane_change_a_follower_would_hit_before_it_completes(policy, shipped):
    # highd_25 R2L episode 75 later on: AV crawling at 1.2 m/s, h25_434 4.5 m behind and
    # 3.8 m/s faster (TTC 1.2 s < lane_clear_time_s 1.5 s): the paper escapes right and is hit
    # in the side mid-change; h18 (lc_isTooLate: backTtc_isShort) makes both changes fatal.
    v = 1.2
    p = road([(15.53 + 4.5, 0, v - 0.1), (-(4.48 + 4.5), 0, v + 3.78), (-1.0, 1, v + 1.37),
              (41.75 + 4.5, -1, v + 0.32)], v=v)
    assert p["backTtc_isShort"] and not p["backGap_isSafe"]
    assert policy.decide(p, ego(lane=1, v=v)).lane_action == RLC
    d = shipped.decide(p, ego(lane=1, v=v))
    assert d.lane_action == LK and d.explanation.removed[RLC] == ("lc_isTooLate", "fatal")
    assert "backTtc_isShort (h18)" in str(d.explanation)
    # ...but it never aborts a change in progress (an abort drives back into that follower).
    assert not shipped.decide(p, ego(lane=1, changing=True, origin=1, target=0, v=v)).abort
    # The same follower 3 s away (gap 11.4 m) leaves time to escape.
    far = road([(15.53 + 4.5, 0, v - 0.1), (-(11.4 + 4.5), 0, v + 3.78), (41.75 + 4.5, -1, v + 0.32)], v=v)
    assert not far["backTtc_isShort"] and shipped.decide(far, ego(lane=1, v=v)).lane_action != LK


def changing(origin, target, offset_m, v):
    """The AV mid lane change, its centre ``offset_m`` from the origin lane's centre (+ = left)."""
    return EgoState(speed_mps=v, lane_index=origin, n_lanes=4, changing_lanes=True, origin_lane=origin,
                    target_lane=target, lateral_offset_m=offset_m, time_s=0.0)


def test_no_abort_back_into_a_follower_or_past_the_point_of_no_return(shipped):
    # ngsim_us101 replay s1/e87 at t = 177.3 s: LLC from lane 2 at 7.7 m/s; the backLeft car
    # (11.1 m back, +0.9 m/s) makes the gap fatal by 0.2 m (h12), while n0750_381 closes in from
    # behind in the origin lane (7.9 m, +7.4 m/s: h5 and h18). Aborting drove the AV back across
    # the line into it (side-swipe); now the change goes on.
    v = 7.66
    rows = [(23.08 + 4.5, 0, v - 0.57), (-(7.88 + 4.5), 0, v + 7.36), (-(11.12 + 4.5), 1, v + 0.9),
            (31.36 + 4.5, 1, v - 0.35)]
    p = road(rows, v=v)
    assert not p["backLeftGap_isSafe"] and p["backTtc_isShort"]
    for offset in (0.3, 1.76):
        d = shipped.decide(p, changing(2, 3, offset, v))
        assert not d.abort and d.explanation.reason != "abort"
    # The same fatal gap with a safe origin lane (no follower): abort while the AV can still stay
    # in its lane (centre within AbortParams.max_offset_m = 1.0 m of the lane centre)...
    safe_origin = road([r for r in rows if r[1] != 0 or r[0] > 0], v=v)
    assert not safe_origin["backLeftGap_isSafe"] and not safe_origin["backTtc_isShort"]
    assert shipped.decide(safe_origin, changing(2, 3, 0.3, v)).abort
    # ...but not once it is 1.76 m across: the abort would carry it over the line and back.
    assert not shipped.decide(safe_origin, changing(2, 3, 1.76, v)).abort


def test_a_car_alongside_in_the_target_lane_always_aborts(shipped):
    # h2 (left_isBusy): continuing means a side-swipe, whatever the origin lane or the offset.
    v = 20.0
    p = road([(0.0, 1, v), (-(6.0 + 4.5), 0, v + 6.0)], v=v)
    assert p["left_isBusy"] and p["backTtc_isShort"]
    d = shipped.decide(p, changing(1, 2, 1.5, v))
    assert d.abort and d.explanation.removed[LLC] == ("llc_isFatal", "fatal")


def test_a_closing_follower_stops_braking_the_leader_does_not_need(shipped):
    # ngsim_us101 replay s4/e21 at t = 189.0 s: AV at 25.5 m/s keeps its lane (both changes
    # removed by h18); n0750_445 1.5 m behind, +1.2 m/s; leader 23.1 m ahead, 0.8 m/s slower.
    # The follow-up law (v_TV^2 - v^2) / (2 (D - C)) brakes at ~2.4 m/s^2 into the follower.
    v, lon = 25.5, LongitudinalParams()
    p = road([(23.1 + 4.5, 0, v - 0.8), (-(1.5 + 4.5), 0, v + 1.2)], v=v)
    assert p["backTtc_isShort"] and p["frontDist_isSafe"]
    d = shipped.decide(p, ego(v=v))
    follow = ((v - 0.8) ** 2 - v ** 2) / (2 * (23.1 - lon.critical_distance_m))
    g = PP.gap_min_m + PP.gap_headway_s * v      # the gap rules' gap for a rear vehicle: 18.75 m
    assert d.lane_action == LK and follow < -2.0
    assert d.accel_mps2 == pytest.approx(-(0.8 ** 2) / (2 * (23.1 - g)))
    assert d.explanation.limit.startswith("follower behind")
    # A faster leader: escape forward (catch-up law); a leader closer than g: the phase stands.
    d = shipped.decide(road([(30.0 + 4.5, 0, v + 1.0), (-(1.5 + 4.5), 0, v + 1.2)], v=v), ego(v=v))
    assert d.accel_mps2 == pytest.approx((lon.desired_speed_mps - v) / lon.dt_s)
    close = road([(12.0 + 4.5, 0, v - 0.8), (-(1.5 + 4.5), 0, v + 1.2)], v=v)
    d = shipped.decide(close, ego(v=v))
    alone = shipped.decide(road([(12.0 + 4.5, 0, v - 0.8)], v=v), ego(v=v))
    assert d.accel_mps2 == pytest.approx(alone.accel_mps2) and alone.accel_mps2 < 0 and not d.explanation.limit
    # No follower closing in: the paper's phase law is untouched.
    d = shipped.decide(road([(23.1 + 4.5, 0, v - 0.8)], v=v), ego(v=v))
    assert d.accel_mps2 == pytest.approx(follow) and not d.explanation.limit


def test_a_tailgater_stops_braking_the_leader_does_not_need(shipped):
    # ngsim_us101 replay s1/e95 at t = 221.9 s: a replayed car 0.4 m behind at the AV's speed
    # (not closing in: h5, h17, h18 are false), the leader 15.8 m ahead, 3 m/s slower. The paper's
    # follow-up law brakes at its bound ((v_TV^2 - v^2) / (2 (D - C)), D - C = 0.8 m) and the
    # tailgater, which never brakes, hits the AV mid lane change.
    v = 7.7
    p = road([(15.8 + 4.5, 0, v - 3.0), (-(0.4 + 4.5), 0, v - 0.2)], v=v)
    assert not (p["backTtc_isShort"] or not p["backGap_isSafe"])
    d = shipped.decide(p, ego(v=v))
    g = PP.gap_min_m + PP.gap_headway_s * v
    assert d.accel_mps2 == pytest.approx(-(3.0 ** 2) / (2 * (15.8 - g)))
    assert d.explanation.limit.startswith("follower behind")
    # The same follower 20 m behind is outside its gap (6 + 0.5 * 7.5 m): the phase law stands.
    far = shipped.decide(road([(15.8 + 4.5, 0, v - 3.0), (-(20.0 + 4.5), 0, v - 0.2)], v=v), ego(v=v))
    assert far.accel_mps2 < -5.0 and not far.explanation.limit


def test_stop_for_an_object_crossing_ahead_whatever_the_sectors_say(policy, shipped):
    # ALKS 4.2_3 at 45 km/h: a pedestrian 28.6 m ahead in the right lane walks left towards the
    # AV's lane. The front sector is empty, so h8 holds the desired speed; h21 stops the AV
    # crossing_stop_margin_m behind it with the stopping profile sqrt(2 b (D - m)).
    v = 12.5
    nb = Neighbours([28.6 + 0.5 * (4.5 + 0.5)], [-3.5], [-1], [0.0], [0.5], [0.6], ("ped",), lat_speed_mps=[1.4])
    p = perceive(Ego(v, 4.5, 1.9, True, True), nb, PP)
    assert p["crossing_isAhead"] and not p["front_isBusy"]
    d = shipped.decide(p, ego(v=v))
    v_stop = math.sqrt(2 * PP.crossing_decel_mps2 * (28.6 - PP.crossing_stop_margin_m))
    assert d.accel_mps2 == pytest.approx((v_stop - v) / LongitudinalParams().dt_s) and d.accel_mps2 < 0
    assert d.explanation.limit == "stop: object crossing ahead in 29 m (h21)"
    assert "crossing_isStop" in d.explanation.fired
    # The paper's rule base has no h21: it catches up towards the pedestrian's path.
    assert policy.decide(p, ego(v=v)).accel_mps2 >= 0.0
    # Walking away from the AV's path: nothing to stop for.
    away = perceive(Ego(v, 4.5, 1.9, True, True),
                    Neighbours(nb.ds_m, nb.dy_m, nb.rel_lane, nb.speed_mps, nb.length_m, nb.width_m, ("ped",),
                               lat_speed_mps=[-1.4]), PP)
    assert not shipped.decide(away, ego(v=v)).explanation.limit


def test_with_the_cut_in_view_only_the_longitudinal_phase_reads_it(shipped) -> None:
    """A slower car 20 m ahead in the left lane drifting right (0.5 m/s, in the AV's corridor
    within 2.2 s): with ``cut_in_view`` (opt-in) h10 brakes for it as the leader, while the lane-change
    rules still read the plain view (no h6/h7 change to get away from it)."""
    ego_p = Ego(V, 4.5, 1.9, True, True)
    nb = Neighbours([24.5], [3.5], [1], [V - 6.0], [4.5], [1.9], ids=("cut",), lat_speed_mps=[-0.5])
    plain = shipped.decide(perceive(ego_p, nb, PerceptionParams(cut_in_view=False)), ego())
    p = perceive(ego_p, nb, PP_CUT_IN)
    view = shipped.decide(p, ego())
    assert p.cut_in is not None and not p["front_isBusy"] and p.cut_in["front_isBusy"]
    assert plain.phase == CATCH_UP and view.phase in (BRAKE, FOLLOW_UP)
    assert view.accel_mps2 < 0.0 < plain.accel_mps2
    assert view.lane_action == plain.lane_action
    assert {h for h in view.explanation.fired if h not in ("brake", "reachFrontSpeed", "reachDesiredSpeed")} \
        == {h for h in plain.explanation.fired if h not in ("brake", "reachFrontSpeed", "reachDesiredSpeed")}
    assert "front_isBusy" in str(view.explanation)       # the phase rule's why, on the cut-in view


def test_a_follower_closing_in_vetoes_braking_for_a_car_not_yet_in_the_lane(shipped) -> None:
    """The same drifter with a follower 10 m behind closing at 3 m/s: 10 m <= gap_min_m + c
    (gap_reaction_s + c / (2 b)) = 10.5 m (h17) and inside gap_min_m + gap_headway_s v_TV: the
    rear-threat fallback's trigger. SIL then decides on the plain view (no braking for a car not
    yet in the AV's lane, which would drive the follower into it), and says so."""
    ego_p = Ego(V, 4.5, 1.9, True, True)
    drifter = ([24.5], [3.5], [1], [V - 6.0], [-0.5])
    follower = ([-14.5], [0.0], [0], [V + 3.0], [0.0])
    both = [a + b for a, b in zip(drifter, follower, strict=True)]
    nb = Neighbours(both[0], both[1], both[2], both[3], [4.5, 4.5], [1.9, 1.9], ids=("cut", "rear"),
                    lat_speed_mps=both[4])
    p = perceive(ego_p, nb, PP_CUT_IN)
    assert p.cut_in is not None and p.cut_in["front_isBusy"] and not p["backGap_isSafe"]
    d = shipped.decide(p, ego())
    plain = shipped.decide(perceive(ego_p, nb, PerceptionParams(cut_in_view=False)), ego())
    assert d.phase == plain.phase == CATCH_UP and d.accel_mps2 == pytest.approx(plain.accel_mps2)
    assert d.accel_mps2 >= 0.0 and d.explanation.accel_context.rear_threat
    assert d.explanation.limit == "follower behind: no braking for a car not yet in the lane"
    # The follower 40 m behind (no threat): the cut-in view is braked for again.
    far = Neighbours(both[0][:1] + [-44.5], both[1], both[2], both[3], [4.5, 4.5], [1.9, 1.9],
                     ids=("cut", "rear"), lat_speed_mps=both[4])
    d_far = shipped.decide(perceive(ego_p, far, PP_CUT_IN), ego())
    assert d_far.phase in (BRAKE, FOLLOW_UP) and d_far.accel_mps2 < 0.0 and not d_far.explanation.limit
