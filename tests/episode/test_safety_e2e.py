"""End to end through libsumo: the safety observers in a short reactive episode.

The AV brakes hard in reactive traffic; the SUMO-driven vehicle behind it must brake. The row's
induced-braking count is checked against SUMO's own view (``vehicle.getFollower`` and
``getAcceleration`` read each step), and RSS (ad-rss) runs on the same episode without
changing anything else in the row."""
from __future__ import annotations

from dataclasses import replace

import pytest

from sil_sumo.core.decision import BRAKE, CATCH_UP, LK, Decision, Policy
from sil_sumo.core.names import AV_ID
from sil_sumo.core.params import SurrogateParams
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import Episode, World, run_episode

pytestmark = pytest.mark.e2e


class BrakeAt(Policy):
    """Lane keeping; from ``after_s`` on, braking at ``decel_mps2`` for ``for_s``."""

    name = "brake_at"

    def __init__(self, decel_mps2: float, after_s: float, for_s: float) -> None:
        self.decel, self.after, self.dur = decel_mps2, after_s, for_s
        self.t0: float | None = None

    def decide(self, perception, ego):
        self.t0 = ego.time_s if self.t0 is None else self.t0
        dt = ego.time_s - self.t0
        a = -self.decel if self.after <= dt < self.after + self.dur else 0.0
        return Decision(LK, BRAKE if a < 0 else CATCH_UP, a)


def _episode(path, rss: bool, seen: list) -> Episode:
    world = World.get(str(path))
    spec = EpisodeSpec(str(path), "l2r", "reactive", "keep", 3, 5, rss=rss)

    def on_step(ep, conn, traffic, av):
        fid, gap = conn.vehicle.getFollower(AV_ID, 100.0) or ("", -1.0)
        acc = conn.vehicle.getAcceleration(fid) if fid else 0.0
        seen.append((conn.simulation.getTime(), fid, acc))
    return Episode(world, spec, BrakeAt(6.0, 5.0, 2.5), on_step=on_step)


def test_induced_braking_and_rss_in_a_reactive_episode(small_highd) -> None:
    seen: list = []
    res = _episode(small_highd, rss=False, seen=seen).run()
    assert res.status == "ok" and res.steps > 200
    # Measured where SUMO drives the traffic; RSS only on request.
    assert res.tet_s is not None and res.tit_s2 is not None and res.rss_checked_steps is None
    p = SurrogateParams()
    # SUMO's own view: its follower's deceleration from the AV's brake (t0 + 5 s) to 5 s after it ends.
    t0 = seen[0][0]
    window = [(-a) for t, fid, a in seen if fid and 5.0 <= t - t0 <= 5.0 + 2.5 + p.induced_window_s]
    sumo_max = max(window, default=0.0)
    assert (res.induced_hard_brakes > 0) == (sumo_max > p.induced_decel_mps2)
    assert (res.induced_severe_brakes > 0) == (sumo_max > p.induced_severe_decel_mps2)
    assert res.induced_severe_brakes <= res.induced_hard_brakes
    assert res.induced_hard_brakes > 0, "a 6 m/s^2 brake in reactive traffic made no follower brake hard"
    assert res.max_induced_decel_mps2 == pytest.approx(sumo_max, abs=0.05)
    assert res.induced_hard_brakes_per_km == pytest.approx(res.induced_hard_brakes / (res.distance_m / 1000))

    with_rss = _episode(small_highd, rss=True, seen=[]).run()
    a, b = res.row(), with_rss.row()
    rss_fields = {k for k in b if k.startswith("rss_")}
    for k in ("wall_s",):
        a.pop(k), b.pop(k)
    assert {k: v for k, v in a.items() if k not in rss_fields} == {k: v for k, v in b.items() if k not in rss_fields}
    assert 0 < with_rss.rss_checked_steps <= with_rss.steps + 1   # observed once more than stepped
    assert with_rss.rss_dangerous_steps <= with_rss.rss_checked_steps
    # The scripted AV holds its speed (no car following) except for the brake: RSS finds it
    # dangerous to someone, and it ignores the proper responses.
    assert with_rss.rss_dangerous_steps > 0 and with_rss.rss_violations > 0


def test_replay_rows_have_no_surrogate_fields_and_rss_runs_there_too(small_highd) -> None:
    spec = EpisodeSpec(str(small_highd), "l2r", "replay", "sil", 7, 1)
    plain = run_episode(spec)
    assert plain.tet_s is None and plain.induced_hard_brakes is None and plain.rss_created is None
    judged = run_episode(replace(spec, rss=True))
    assert judged.rss_checked_steps > 0 and judged.rss_violations is not None
    assert judged.distance_m == plain.distance_m and judged.steps == plain.steps
