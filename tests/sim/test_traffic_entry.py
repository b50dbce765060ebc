"""Reactive and hybrid traffic enter at their recorded state, through libsumo."""
from __future__ import annotations

import numpy as np
import pytest

from sil_sumo.core.decision import BRAKE, LK, Decision, Policy
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import Episode, World
from sil_sumo.policies import make_policy

pytestmark = pytest.mark.e2e

#: How far a SUMO-driven vehicle's speed may be from its recording when it enters, m/s.
ENTRY_TOLERANCE_MPS = 0.5
STEPS = 250


def _recorded(sched, frame: int) -> dict[str, float]:
    r = sched.rows(frame)
    return dict(zip(sched.row_id[r], sched.speed_mps[r].tolist()))


class Braking(Policy):
    """Lane keeping while braking hard (to provoke hybrid handovers)."""

    name = "braking"

    def decide(self, perception, ego):
        return Decision(LK, BRAKE, -4.0)


def _drive(world, path, mode: str, episode: int, on_step) -> Episode:
    """Up to STEPS steps of a lane-keeping episode; ``on_step(..., first=True)`` right after the
    start (the first step, which put the start frame's traffic into SUMO), then after each step."""
    spec = EpisodeSpec(str(path), "l2r", mode, "keep", 0, episode)
    ep = Episode(world, spec, make_policy("keep", world.scenario), on_step=on_step)
    obs = ep.start()
    on_step(ep, ep.conn, ep.traffic, ep.av, first=True)
    n = 0
    while obs is not None and n < STEPS:
        ep.act(ep.policy.decide(obs.perception, obs.ego))
        obs = ep.observe()
        n += 1
    return ep


@pytest.mark.parametrize("episode", [0, 3])
def test_reactive_vehicles_enter_at_their_recorded_speed(small_highd, episode):
    world = World.get(str(small_highd))
    sched = world.traffic_data.schedule
    index = world.traffic_data.index
    start_errors: list[float] = []
    entrant_errors: list[float] = []

    def check(ep, conn, traffic, av, first=False):
        rec = _recorded(sched, traffic.frame)
        for vid in conn.vehicle.getIDList():
            if vid == "av" or vid not in rec:
                continue
            err = abs(conn.vehicle.getSpeed(vid) - rec[vid])
            if first:
                start_errors.append(err)           # the first reactive step: everyone
            elif sched.first_frame[index[vid]] == traffic.frame:
                entrant_errors.append(err)         # a later entrant at its first frame

    _drive(world, small_highd, "reactive", episode, check)
    assert len(start_errors) >= 5, "no traffic at the episode's start"
    assert max(start_errors) < ENTRY_TOLERANCE_MPS
    assert entrant_errors, "no vehicle entered during the episode"
    assert max(entrant_errors) < ENTRY_TOLERANCE_MPS


def test_reactive_traffic_keeps_its_speed_after_the_start(small_highd):
    """Not held back: one second in, the mean speed is still near the recording's."""
    world = World.get(str(small_highd))
    sched = world.traffic_data.schedule
    means: list[tuple[float, float]] = []

    def check(ep, conn, traffic, av, first=False):
        if traffic.frame - ep.k0 != 25:
            return
        rec = _recorded(sched, traffic.frame)
        pairs = [(conn.vehicle.getSpeed(v), rec[v]) for v in conn.vehicle.getIDList() if v in rec]
        means.append((float(np.mean([a for a, _ in pairs])), float(np.mean([b for _, b in pairs]))))

    class Probe(Episode):
        def start(self):
            obs = super().start()
            self.k0 = self.k
            return obs

    spec = EpisodeSpec(str(small_highd), "l2r", "reactive", "keep", 0, 1)
    ep = Probe(world, spec, make_policy("keep", world.scenario), on_step=check)
    obs = ep.start()
    for _ in range(40):
        ep.act(ep.policy.decide(obs.perception, obs.ego))
        obs = ep.observe()
    assert means, "the check step was not reached"
    sim, rec = means[0]
    assert abs(sim - rec) < 2.0, f"mean speed {sim:.2f} m/s one second in, recorded {rec:.2f}"


def test_hybrid_handover_keeps_the_vehicle_s_speed(small_highd):
    world = World.get(str(small_highd))
    sched = world.traffic_data.schedule
    seen: set[str] = set()
    errors: list[float] = []

    def check(ep, conn, traffic, av, first=False):
        new = traffic.replay.released - seen
        seen.update(new)
        rec = _recorded(sched, traffic.frame - 1)     # its last replayed frame
        ids = set(conn.vehicle.getIDList())
        errors.extend(abs(conn.vehicle.getSpeed(v) - rec[v]) for v in new if v in ids and v in rec)

    for e in range(6):
        spec = EpisodeSpec(str(small_highd), "l2r", "hybrid", "keep", 0, e)
        Episode(world, spec, Braking(), on_step=check).run()
        if errors:
            break
    assert errors, "no handover happened"
    assert max(errors) < ENTRY_TOLERANCE_MPS


def test_sumo_driven_lateral_speed_is_the_centre_s_move_over_the_step(small_highd):
    """SUMO's lane changes move a car a lane sideways in one step with its heading unchanged:
    the lateral speed of a SUMO-driven vehicle is that move over the step (such a
    car landing on the AV was the AV's fault with a heading-based lateral speed of 0)."""
    world = World.get(str(small_highd))
    dt = world.step_length_s
    prev: dict[str, float] = {}
    pairs: list[tuple[float, float]] = []

    def check(ep, conn, traffic, av, first=False):
        nb = traffic.nearby(conn, av.x, av.y, 200.0, ep.road)
        now = {}
        for vid, y, lat, rep in zip(nb.ids, nb.y.tolist(), nb.lateral_speed.tolist(), nb.replayed.tolist()):
            now[vid] = y
            if not rep and vid in prev:
                pairs.append(((y - prev[vid]) / dt, lat))
        prev.clear()
        prev.update(now)

    _drive(world, small_highd, "reactive", 0, check)
    moved, reported = np.array(pairs).T
    assert len(pairs) > 100
    np.testing.assert_allclose(reported, moved, atol=1e-6)
    jumps = np.abs(moved) > 1.0 / dt          # more than 1 m in one step: a lane change
    assert jumps.any(), "no SUMO lane change in the episode"


def test_the_entry_gap_counts_a_truck_whose_body_reaches_into_the_lane(small_highd):
    """A straddling truck (highd_25 R2L s2/e50): a re-entry put the AV 0.08 m behind a truck centred in
    the next lane whose body reached 0.4 m into the AV's lane; that truck now blocks the gap."""
    from sil_sumo.episode.entry import Entry
    from sil_sumo.sim.traffic import VehiclesAround

    world = World.get(str(small_highd))
    road = world.carriageways["l2r"]
    entry = Entry(road, world.traffic_data, "l2r", world.scenario, None)
    seg = road.segment_at(entry.entry_front_x)
    x0 = entry.entry_front_x - world.scenario.av.length_m / 2
    line = float(seg.lane_centre_y_m[0] + seg.lane_width_m[0] / 2)
    speed = 28.0

    def truck(reach_m: float) -> VehiclesAround:
        # Its rear bumper 0.1 m ahead of the AV's front at x0; body 2.5 m wide.
        x = x0 + world.scenario.av.length_m / 2 + 0.1 + 6.0
        cols = (x, line + 1.25 - reach_m, 90.0, speed - 4.4, 0.0, 12.0, 2.5)
        return VehiclesAround(("truck",), *(np.array([v], float) for v in cols), np.zeros(1, bool))

    assert entry.free_x(truck(0.1), 0, x0, speed) == pytest.approx(x0)   # on its own side of the line
    placed = entry.free_x(truck(0.4), 0, x0, speed)
    assert placed is None or (placed - x0) * road.sign > 12.0        # ahead of the truck, or no room
