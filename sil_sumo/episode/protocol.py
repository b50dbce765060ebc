"""The evaluation protocols (docs/protocols.md): a scenario's parameters under each.

``strict`` (ours, the default) keeps the scenario's parameters; ``paper`` is the authors' own
loop (``PaperProtocolParams``): their C, AV box, sight, track length (laps x lap), acceleration
bounds and unbounded lateral PI. What the loop does per step under ``paper`` (sight, the
axis-aligned collision test, the lock-out, laps, starts) is in the episode; the geometry of
sight is here (``seen``).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import PROTOCOLS
from sil_sumo.core.params import KMH, PaperProtocolParams
from sil_sumo.core.scenario import Scenario
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.sim.road import Segment
from sil_sumo.sim.traffic import VehiclesAround


def protocol_scenario(scenario: Scenario, protocol: str,
                      params: PaperProtocolParams = PaperProtocolParams()) -> Scenario:
    """The scenario's parameters under ``protocol``: unchanged for 'strict'; for 'paper' the
    authors' C, AV box, track length (laps x lap), acceleration bounds and lateral PI (point 1:
    gains 4, 2, no bounds, no cooldown, integral kept). Their sight (point 3) is not a range of
    the sectors: the episode passes only the vehicles ``seen`` to perception, so the sectors'
    and the gap rules' ranges are opened up to the empty-sector distance."""
    if protocol not in PROTOCOLS:
        raise SilSumoError(f"unknown protocol {protocol!r} (known: {', '.join(PROTOCOLS)})")
    if protocol == "strict":
        return scenario
    c = params.safe_distance_m
    reach = scenario.perception.empty_distance_m
    perception = replace(scenario.perception, safe_distance_m=c, radar_range_m=reach, gap_range_m=reach,
                         side_buffer_m=min(scenario.perception.side_buffer_m, params.neighbour_range_m))
    lon = replace(scenario.longitudinal, critical_distance_m=c, max_accel_mps2=params.max_accel_mps2,
                  max_decel_mps2=params.max_decel_mps2, max_jerk_mps3=params.max_jerk_mps3)
    lat = replace(scenario.lateral, kp=params.lateral_kp, ki=params.lateral_ki, kd=0.0,
                  max_lateral_speed_mps=math.inf, max_lateral_accel_mps2=math.inf,
                  integral_limit_m_s=math.inf, lane_change_cooldown_s=0.0, settle_resets_integral=False)
    av = replace(scenario.av, length_m=params.av_length_m, width_m=params.av_width_m)
    ep = replace(scenario.episode, track_length_m=params.track_length_m)
    return replace(scenario, perception=perception, longitudinal=lon, lateral=lat, av=av, episode=ep)


def seen(params: PaperProtocolParams, av_x_m: float, av_y_m: float, nearby: VehiclesAround, seg: Segment) -> np.ndarray:
    """Point 3, the authors' sight: which of ``nearby`` the AV sees (bool per vehicle). Seen =
    the Euclidean distance, in the video frame's pixels, from the AV's centre to the vehicle's
    top-left bounding-box corner is below ``neighbour_range_px``, and its centre is in a lane
    of the AV's carriageway (``seg``). The frame's x is the SUMO x; its y is -y (top = +y), so
    the corner is (x - length/2, y + width/2): an L2R vehicle's rear, an R2L vehicle's front."""
    dx = (nearby.x - 0.5 * nearby.length - av_x_m) * params.px_per_m_x
    dy = (nearby.y + 0.5 * nearby.width - av_y_m) * params.px_per_m_y
    return (np.hypot(dx, dy) < params.neighbour_range_px) & (seg.lanes_of(nearby.y) >= 0)


def subset(nearby: VehiclesAround, keep: np.ndarray) -> VehiclesAround:
    """The vehicles of ``nearby`` where ``keep`` holds."""
    idx = np.flatnonzero(keep)
    return VehiclesAround(tuple(nearby.ids[i] for i in idx.tolist()) if nearby.ids else (), nearby.x[idx],
                          nearby.y[idx], nearby.heading[idx], nearby.speed[idx], nearby.lateral_speed[idx],
                          nearby.length[idx], nearby.width[idx], nearby.replayed[idx])


#: Key of the AV's desired speed in a row's inputs, km/h (set only when it differs from the
#: scenario file's V_d, so stores made before it existed still resume).
DESIRED_SPEED_INPUT = "desired_speed_kmh"


def spec_scenario(scenario: Scenario, spec: EpisodeSpec) -> Scenario:
    """The parameters an episode of ``spec`` runs with: ``protocol_scenario``, and V_d from the
    spec's inputs when it sets one (``--desired-speed-kmh``; the paper protocol's per-lane V_d
    still replaces it lane by lane)."""
    sc = protocol_scenario(scenario, spec.protocol)
    kmh = dict(spec.inputs).get(DESIRED_SPEED_INPUT)
    if kmh is None:
        return sc
    return replace(sc, longitudinal=replace(sc.longitudinal, desired_speed_mps=float(kmh) * KMH))


def start_window_note(scenario: Scenario, duration_s: float, protocol: str = "strict") -> str:
    """One line when the recording is too short for the episode's time limit and start window
    (then starts are drawn from a narrower window and episodes may end with the recording);
    '' when it is long enough."""
    ep = scenario.episode
    first = 0.0 if protocol == "paper" else ep.start_time_min_s
    need = first + ep.time_limit_s
    if duration_s >= need:
        return ""
    return (f"{scenario.name}: the recording ({duration_s:.0f} s) is shorter than the {protocol} protocol's "
            f"earliest start {first:.0f} s + time limit {ep.time_limit_s:.0f} s = {need:.0f} s: starts are "
            f"drawn from a narrower window and episodes may end with the recording ('data_end', not counted)")
