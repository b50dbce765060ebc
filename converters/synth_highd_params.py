"""The synthetic HighD generator's parameters, its version and cache-key digest: standard library only.

``converters.synth_highd`` (which loads pandas, libsumo, lxml and numpy) generates the recording
from these; ``sil_sumo.cache`` reads them to name and check a cached synthetic recording, so that a
command on an already-converted scenario (``stats``) does not import the generator.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, replace
from typing import Any

#: The module that generates the recording: the ``generator`` field of its marker and cache key.
GENERATOR = "converters.synth_highd"

#: 2.0.0: free-flowing default calibrated to the published highD figures; congestion is an explicit
#: option (``CONGESTION_LEVELS``) instead of a hidden bottleneck in every recording.
GENERATOR_VERSION = "2.0.0"

#: ``--congestion`` levels: ``none`` free flow (the default), ``light`` denser near-capacity flow
#: without a jam, ``jam`` the downstream bottleneck that makes a stop-and-go phase.
CONGESTION_LEVELS: tuple[str, ...] = ("none", "light", "jam")


@dataclass(frozen=True)
class SynthHighDParams:
    """Geometry, traffic and sampling of the synthetic recording (units in the names).

    The defaults are free flow calibrated to the highD paper (Krajewski et al., ITSC 2018): 110,000
    vehicles in 16.5 h over 2 directions = 3,333 veh/h per direction, 5,600 lane changes / 110,000
    vehicles = 0.051 per vehicle, cars ~120 km/h on the left lane, trucks ~80-90 km/h on the right
    (docs/traffic_data.md lists the figures and what the calibration measured)."""

    #: Lane markings (HighD y-down, m): 2 x 3 lanes of ~3.9 m with a ~4 m median, as at location 1.
    upper_markings_m: tuple[float, ...] = (8.51, 12.42, 16.31, 20.23)
    lower_markings_m: tuple[float, ...] = (24.31, 28.22, 32.11, 36.02)
    window_m: float = 420.0             #: observed road length (x = 0 .. window_m)
    approach_m: float = 500.0           #: simulated road before the window (traffic forms here)
    exit_m: float = 700.0               #: simulated road after the window (bottleneck lives here)
    frame_rate_hz: float = 25.0
    warmup_s: float = 60.0              #: simulated before frame 1 so the window is already filled
    edge_speed_mps: float = 130.0 / 3.6  # 130 km/h; / 3.6, not * KMH: bit-exact in the generator's digest  #: SUMO edge speed; desired speeds are speedFactor x this
    #: Share of trucks among the vehicles. No published highD or location-1 figure was found
    #: (docs/traffic_data.md); cars are "the large majority", so this is our choice.
    truck_share: float = 0.18
    #: Car desired speed = speedFactor x edge speed: normal(mean, std) clipped to [min, max].
    car_speed_factor_mean: float = 0.93
    car_speed_factor_std: float = 0.10
    car_speed_factor_range: tuple[float, float] = (0.70, 1.25)
    #: Truck desired speed (their maxSpeed), m/s: normal(mean, std) clipped to [min, max].
    truck_max_speed_mean_mps: float = 23.6
    truck_max_speed_std_mps: float = 0.9
    truck_max_speed_range_mps: tuple[float, float] = (21.0, 26.0)
    #: Departure lane (0 = rightmost) of a car by its speedFactor: below the first bound lane 0,
    #: below the second lane 1, else lane 2 (drivers are already sorted when they enter the window,
    #: as on a real motorway upstream of a camera).
    car_lane_speed_factor_bounds: tuple[float, float] = (0.75, 0.91)
    #: SUMO departLane of cars: "sorted" = the lane from the bounds above, else a SUMO value
    #: ("free", "best", ...; the lane-change model then sorts drivers on the approach).
    car_depart_lane: str = "sorted"
    #: Share of cars that depart on a uniformly drawn lane instead (they sort themselves by lane
    #: changes; with the approach length this sets the lane-change rate in the window).
    car_random_lane_share: float = 0.2
    #: SUMO departPos: "base" = the start of the approach; "random_free" = a free place anywhere on
    #: the approach edge (more vehicles can be inserted per second).
    depart_pos: str = "base"
    #: Share of trucks departing on lane 1 (the rest on lane 0).
    truck_middle_lane_share: float = 0.15
    #: IDM desired time headway (SUMO tau) per driver, uniform in these ranges, s.
    car_tau_range_s: tuple[float, float] = (0.6, 1.4)
    truck_tau_range_s: tuple[float, float] = (1.2, 2.0)
    #: LC2013 eagerness, uniform per driver in these ranges (SUMO defaults 1 / 1 / 1).
    lc_speed_gain_range: tuple[float, float] = (1.0, 3.0)
    lc_keep_right_range: tuple[float, float] = (0.5, 1.5)
    lc_assertive_range: tuple[float, float] = (0.8, 1.3)
    #: Demand per carriageway, veh/h, piecewise linear over the recording's fraction of time.
    #: Calibrated: SUMO inserts fewer than demanded (a vehicle waits for a safe gap on its lane),
    #: so ~3,900 veh/h demanded gives the measured ~3,300 veh/h of highD.
    demand_profile: tuple[tuple[float, float], ...] = ((0.0, 3700.0), (0.35, 4100.0), (0.7, 3900.0),
                                                       (1.0, 3800.0))
    #: Bottleneck: exit-edge speed, m/s, over this fraction of the recording (None = no bottleneck).
    bottleneck_speed_mps: float = 2.0
    bottleneck_window: tuple[float, float] | None = None
    lane_change_duration_s: float = 3.0
    lateral_wander_max_m: float = 0.25
    lateral_smoothing_s: float = 0.4     #: Gaussian sigma applied to the lateral trajectory
    speed_limit_mps: float = -1.0        #: written to recordingMeta (-1 = none, as at many locations)
    location_id: int = 1


#: Demand and bottleneck of the congestion levels other than ``none`` (the dataclass defaults).
CONGESTION_PRESETS: dict[str, dict[str, Any]] = {
    "none": {},
    # near capacity, no bottleneck: dense and slower, but no jam (vehicles are inserted at free
    # places along the approach, which lets SUMO insert the whole demand)
    "light": {"demand_profile": ((0.0, 4600.0), (0.5, 5000.0), (1.0, 4800.0)), "depart_pos": "random_free"},
    # the 1.x generator's demand profile and bottleneck (on the 2.x drivers and road): light ->
    # heavy demand and a stop-and-go phase
    "jam": {"demand_profile": ((0.0, 1400.0), (0.3, 2800.0), (0.55, 4200.0), (0.75, 3000.0), (1.0, 1800.0)),
            "bottleneck_window": (0.50, 0.62)},
}


def params_for(congestion: str = "none", **overrides: Any) -> SynthHighDParams:
    """The generator's parameters for a congestion level (``CONGESTION_LEVELS``)."""
    if congestion not in CONGESTION_PRESETS:
        raise ValueError(f"unknown congestion level {congestion!r} (one of {', '.join(CONGESTION_LEVELS)})")
    return replace(SynthHighDParams(), **{**CONGESTION_PRESETS[congestion], **overrides})


def params_digest(params: SynthHighDParams) -> str:
    """sha256 of the parameters (the cache key of a synthetic recording includes it, so a changed
    parameter is never served from an older cached recording)."""
    return hashlib.sha256(json.dumps(asdict(params), sort_keys=True).encode()).hexdigest()
