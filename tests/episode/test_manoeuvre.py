"""The manoeuvre executor: a begun lane change is held until it completes; an abort goes back."""
from sil_sumo.core.decision import CATCH_UP, LK, LLC, RLC, Decision
from sil_sumo.episode.manoeuvre import AVMotion, arrive, execute_manoeuvre


def _av(lane=1):
    return AVMotion(x=0.0, y=0.0, speed=30.0, v_lat=0.0, accel=0.0, lane=lane, origin_lane=lane,
                   target_lane=lane, changing=False)


def _do(av, action, lane_now, abort=False, n_lanes=3, t=10.0):
    """One step of the executor; True when it aborted the change in progress."""
    return execute_manoeuvre(Decision(action, CATCH_UP, 0.0, abort=abort), av, lane_now, n_lanes, t, 2.0)


def test_a_begun_change_is_held_against_new_requests():
    av = _av(1)
    _do(av, LLC, 1)
    assert av.changing and (av.origin_lane, av.target_lane) == (1, 2)
    _do(av, RLC, 1)          # flip-flop request while changing: ignored
    _do(av, LK, 2)           # crossed into the target lane: still heading to lane 2
    assert av.changing and av.target_lane == 2


def test_abort_returns_to_the_origin_lane():
    av = _av(1)
    _do(av, LLC, 1)
    assert _do(av, LK, 1, abort=True)
    assert av.target_lane == 1
    assert not _do(av, LK, 1, abort=True)       # the same abort is counted once
    assert not arrive(av, 11.0)                 # back in the origin lane: no lane change counted
    assert not av.changing and av.manoeuvre_end_time == 11.0


def test_a_completed_change_is_counted_on_arrival():
    av = _av(1)
    assert not _do(av, LLC, 1)
    assert arrive(av, 12.0) and av.lc_end_time == 12.0 and av.origin_lane == 2


def test_no_change_off_the_road():
    av = _av(2)
    _do(av, LLC, 2, n_lanes=3)
    assert not av.changing and av.target_lane == 2
    av = _av(0)
    _do(av, RLC, 0)
    assert not av.changing and av.target_lane == 0


def test_no_new_change_right_after_the_last_one():
    av = _av(1)
    av.manoeuvre_end_time = 9.0
    _do(av, LLC, 1, t=10.0)       # 1 s after the last change ended: held off
    assert not av.changing
    _do(av, LLC, 1, t=11.5)
    assert av.changing and av.target_lane == 2


def test_a_mandatory_change_is_not_held_off_by_the_cooldown():
    """The lane ends: the merge begins at once (ngsim_us101 replay s0/e22 waited 2 s after an
    abort while the lane-end profile slowed the AV from 15 to 8 m/s, then merged too slowly)."""
    av = _av(1)
    av.manoeuvre_end_time = 9.0
    execute_manoeuvre(Decision(LLC, CATCH_UP, 0.0, mandatory=True), av, 1, 3, 10.0, 2.0)
    assert av.changing and av.target_lane == 2
