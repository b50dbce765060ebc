"""The synthetic US-101 generator's parameters, its version and cache-key digest, and the US-101
periods: standard library only.

``converters.synth_ngsim`` (which loads pandas, libsumo, lxml and numpy) generates the recording
from these; ``sil_sumo.cache`` reads them to name and check a cached synthetic recording, so that a
command on an already-converted scenario (``stats``) does not import the generator. ``PERIODS`` is
a fact of the dataset (``converters.ngsim`` reads it from here too): ``period_params`` needs it.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, replace

#: The module that generates the recording: the ``generator`` field of its marker and cache key.
GENERATOR = "converters.synth_ngsim"

#: The three US-101 periods -> start time of day (local time, s after midnight).
PERIODS: dict[str, int] = {
    "0750am-0805am": (7 * 60 + 50) * 60,
    "0805am-0820am": (8 * 60 + 5) * 60,
    "0820am-0835am": (8 * 60 + 20) * 60,
}

#: 2.0.0: congestion builds up over the three periods (``SynthParams.period_slow_zone_mps``) and
#: is an explicit option (``CONGESTION_FACTORS``); the cache key of the stand-in includes both.
GENERATOR_VERSION = "2.0.0"

#: ``congestion`` option -> factor on the period's slow-zone speed. US-101 07:50-08:35 is congested
#: by nature, so 'none' means the periods' own build-up (no extra congestion); 'light' and 'jam'
#: slow the downstream queue further.
CONGESTION_FACTORS: dict[str, float] = {"none": 1.0, "light": 0.75, "jam": 0.45}


@dataclass(frozen=True)
class DriverType:
    """One kind of driver/vehicle: SUMO vType parameters (IDM + LC2013)."""

    name: str
    vclass: str  #: 'car', 'truck', 'motorcycle'
    lengths_m: tuple[float, ...]  #: one vType per length (NGSIM lengths vary per vehicle)
    width_m: float
    share: float  #: of all vehicles
    speed_factor: str  #: SUMO distribution of desired speed / limit
    tau_s: float
    accel_mps2: float
    decel_mps2: float
    min_gap_m: float
    lc_speed_gain: float
    lc_assertive: float
    max_speed_mps: float = 40.0


#: Shares from the FHWA US-101 analysis of 07:50-08:05 (2,169 vehicles: 96.2 % automobiles,
#: 2.4 % trucks and buses, 1.4 % motorcycles; docs/traffic_data.md). Headways (tau, minGap) are
#: ours, shortened in 2.0.0 so the congested flow comes closer to the reported ~8,600 veh/h.
DRIVERS: tuple[DriverType, ...] = (
    DriverType("calm", "car", (4.3, 4.8, 5.3), 1.8, share=0.36,
               speed_factor="normc(0.90,0.08,0.6,1.2)", tau_s=1.3, accel_mps2=1.6,
               decel_mps2=3.5, min_gap_m=2.0, lc_speed_gain=0.5, lc_assertive=1.0),
    DriverType("normal", "car", (4.2, 4.6, 5.0), 1.8, share=0.43,
               speed_factor="normc(1.00,0.10,0.6,1.3)", tau_s=1.1, accel_mps2=2.2,
               decel_mps2=4.0, min_gap_m=1.5, lc_speed_gain=1.0, lc_assertive=1.0),
    DriverType("eager", "car", (4.0, 4.5, 4.9), 1.8, share=0.171,
               speed_factor="normc(1.10,0.10,0.7,1.4)", tau_s=0.8, accel_mps2=2.8,
               decel_mps2=4.5, min_gap_m=1.2, lc_speed_gain=2.0, lc_assertive=1.8),
    DriverType("truck", "truck", (9.5, 13.5), 2.5, share=0.025,
               speed_factor="normc(0.85,0.05,0.6,1.0)", tau_s=1.5, accel_mps2=1.0,
               decel_mps2=3.0, min_gap_m=2.5, lc_speed_gain=0.3, lc_assertive=1.0,
               max_speed_mps=27.0),
    DriverType("moto", "motorcycle", (2.2,), 0.8, share=0.014,
               speed_factor="normc(1.10,0.10,0.7,1.4)", tau_s=1.0, accel_mps2=3.5,
               decel_mps2=6.0, min_gap_m=1.5, lc_speed_gain=2.0, lc_assertive=2.0),
)


@dataclass(frozen=True)
class SynthParams:
    """Traffic and measurement settings of the synthetic US-101 (ours, tuned for 5-lane
    congested-to-moderate flow like the 07:50-08:35 periods)."""

    upstream_m: float = 300.0  #: road simulated before the study area (traffic forms), m
    downstream_m: float = 200.0  #: road simulated after it, m
    warmup_s: float = 240.0  #: simulated before the first recorded frame (queue forms), s
    main_flow_vph_per_lane: float = 1900.0  #: mainline demand, veh/h/lane
    on_ramp_flow_vph: float = 550.0  #: Ventura on-ramp demand, veh/h (FHWA 07:50-08:05: 137 in 15 min)
    #: SUMO departSpeed of mainline vehicles ("desired": only where the desired speed is safe;
    #: "max": the fastest safe speed, which lets dense demand in).
    main_depart_speed: str = "desired"
    exit_share: float = 0.12  #: mainline vehicles that leave at Cahuenga
    ramp_exit_share: float = 0.08  #: on-ramp vehicles that leave at Cahuenga
    slow_zone_speed_mps: float = 7.0  #: speed limit past the study area (forms the queue), m/s
    #: The slow-zone speed per period, m/s: congestion builds up from 07:50 to 08:35 (FHWA: the
    #: periods show the build-up, the transition and full congestion). Our values, not measured ones.
    period_slow_zone_mps: tuple[tuple[str, float], ...] = (("0750am-0805am", 7.0), ("0805am-0820am", 5.5),
                                                           ("0820am-0835am", 4.0))
    lane_change_duration_s: float = 2.5  #: continuous lateral motion of a lane change, s
    noise_longitudinal_ft: float = 0.5  #: sd of the position measurement noise along travel, ft
    noise_lateral_ft: float = 0.25  #: sd across travel, ft
    noise_accel_ftps2: float = 5.5  #: sd added to v_Acc, ft/s^2 (NGSIM's accelerations are noisy)
    #: State-plane origin of Local (0, 0) and bearing of travel for Global_X/Global_Y, ft / deg.
    global_origin_ft: tuple[float, float] = (6451100.0, 1873350.0)
    travel_bearing_deg: float = 152.0


def period_params(period: str, congestion: str = "none", params: SynthParams = SynthParams()) -> SynthParams:
    """``params`` with the slow-zone speed of ``period`` and ``congestion`` (``CONGESTION_FACTORS``)."""
    if period not in PERIODS:
        raise ValueError(f"unknown US-101 period {period!r} ({', '.join(PERIODS)})")
    if congestion not in CONGESTION_FACTORS:
        raise ValueError(f"unknown congestion level {congestion!r} ({', '.join(CONGESTION_FACTORS)})")
    speed = dict(params.period_slow_zone_mps).get(period, params.slow_zone_speed_mps)
    return replace(params, slow_zone_speed_mps=speed * CONGESTION_FACTORS[congestion])


def params_digest(params: SynthParams) -> str:
    """sha256 of the parameters and the driver types (part of the synthetic recording's cache key)."""
    blob = {"params": asdict(params), "drivers": [asdict(d) for d in DRIVERS]}
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()
