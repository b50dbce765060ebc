"""The evaluation protocols (docs/protocols.md): a scenario's parameters under each.

``strict`` (ours, the default) keeps the scenario's parameters; ``paper`` is the authors' own
loop (``PaperProtocolParams``): their C, AV box, neighbour range, track length (laps x lap)
and acceleration bounds.
"""
from __future__ import annotations

from dataclasses import replace

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import PROTOCOLS
from sil_sumo.core.params import KMH, PaperProtocolParams
from sil_sumo.core.scenario import Scenario
from sil_sumo.core.spec import EpisodeSpec


def protocol_scenario(scenario: Scenario, protocol: str,
                      params: PaperProtocolParams = PaperProtocolParams()) -> Scenario:
    """The scenario's parameters under ``protocol``: unchanged for 'strict'; for 'paper' the
    authors' C, AV box, neighbour range, track length (laps x lap) and acceleration bounds."""
    if protocol not in PROTOCOLS:
        raise SilSumoError(f"unknown protocol {protocol!r} (known: {', '.join(PROTOCOLS)})")
    if protocol == "strict":
        return scenario
    c = params.safe_distance_m
    reach = params.neighbour_range_m
    perception = replace(scenario.perception, safe_distance_m=c, radar_range_m=reach,
                         side_buffer_m=min(scenario.perception.side_buffer_m, reach))
    lon = replace(scenario.longitudinal, critical_distance_m=c, max_accel_mps2=params.max_accel_mps2,
                  max_decel_mps2=params.max_decel_mps2, max_jerk_mps3=params.max_jerk_mps3)
    av = replace(scenario.av, length_m=params.av_length_m, width_m=params.av_width_m)
    ep = replace(scenario.episode, track_length_m=params.track_length_m)
    return replace(scenario, perception=perception, longitudinal=lon, av=av, episode=ep)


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
