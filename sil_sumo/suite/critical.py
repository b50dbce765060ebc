"""The critical-scenario suite: families (``scenarios/critical/*.toml``) and their grids.

A family file names its builder (one of ``BUILDERS``: what the actors do), its road, a seed, the
duration, the values every case shares (``[fixed]``) and the parameter grid (``[grid]``: each
key a list of values; the cases are the product, in the file's key order, numbered from 0), and
the two parameters of its pass map (``[map] x, y``). Unknown keys, wrong types and values out
of range are ``ScenarioError``s naming the file and the key.

Builders (all on straight 3.5 m lanes, the ego's V_d the command's desired speed unless the
family sets the ego's cruise speed, ``ego_speed_kmh``):

- ``cut_in``: a vehicle ahead in the lane on ``side`` (left/right), ``dv_kmh`` slower than the
  ego, changes into the ego's lane when its TTC to the ego falls below ``ttc_s``, at a mean
  lateral speed ``lat_speed_mps`` (sinusoidal profile);
- ``cut_out``: the leader, ``thw_s`` ahead, changes lane to the left when its TTC to a vehicle
  ahead driving at ``revealed_kmh`` falls below ``reveal_ttc_s``, revealing it;
- ``lead_braking``: at ``ego_speed_kmh`` behind a leader ``thw_s`` ahead, which brakes at
  ``decel_mps2`` to a stop after 2 s;
- ``gap_acceptance``: a vehicle at ``slow_kmh`` 60 m ahead in the ego's (right) lane, and a car
  ``closing_kmh`` faster than the ego ``gap_m`` behind it in the target (left) lane: does the AV
  pull out in front of it? (scripted: the fast car never brakes);
- ``merge``: the ego's lane ends (a lane drop / on-ramp acceleration lane, 500 m from the start);
  the lane to its left carries SUMO-driven traffic at ``density_veh_km`` and ``traffic_kmh``; the
  ego starts ``dv_kmh`` faster than it;
- ``tailgater``: at ``ego_speed_kmh`` with a leader ``lead_thw_s`` ahead and a SUMO-driven
  follower (Krauss, tau = ``follower_thw_s``, reaction = its action step) closing in; the
  leader brakes at ``lead_decel_mps2`` after 3 s.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable

import tomllib

from sil_sumo.core.errors import ScenarioError
from sil_sumo.core.params import KMH
from sil_sumo.core.paths import scenarios_dir
from sil_sumo.suite.case import (
    DESIRED_SPEED_KMH,
    Actor,
    Background,
    Case,
    CaseEgo,
    LaneChangeAction,
    Maneuver,
    Road,
    SpeedAction,
    Start,
    Trigger,
)
from sil_sumo.suite.roads import KINDS, RoadSpec, build_road

SUITE = "critical"
#: Folder of the family files.
CRITICAL_DIR = scenarios_dir() / SUITE
#: Start place of the ego's centre, m from the road's start.
EGO_S_M = 150.0
#: Car size of every scripted vehicle, m.
CAR_LENGTH_M, CAR_WIDTH_M = 4.5, 1.8


@dataclass(frozen=True)
class FamilyParams:
    """Every parameter a family may set (``[fixed]`` or ``[grid]``); each builder reads its own.
    Units in the names; ranges in ``RANGES``."""

    side: str = "left"
    ttc_s: float = 2.0
    dv_kmh: float = 20.0
    lat_speed_mps: float = 1.0
    revealed_kmh: float = 0.0
    thw_s: float = 2.0
    reveal_ttc_s: float = 4.0
    ego_speed_kmh: float = 100.0
    decel_mps2: float = 6.0
    slow_kmh: float = 80.0
    closing_kmh: float = 20.0
    gap_m: float = 50.0
    density_veh_km: float = 25.0
    traffic_kmh: float = 80.0
    follower_thw_s: float = 0.5
    follower_reaction_s: float = 0.5
    lead_decel_mps2: float = 5.0
    lead_thw_s: float = 2.0


#: Allowed range of each numeric parameter (inclusive).
RANGES: dict[str, tuple[float, float]] = {
    "ttc_s": (0.1, 20.0), "dv_kmh": (-60.0, 80.0), "lat_speed_mps": (0.1, 5.0), "revealed_kmh": (0.0, 130.0),
    "thw_s": (0.3, 5.0), "reveal_ttc_s": (1.0, 20.0), "ego_speed_kmh": (20.0, 150.0), "decel_mps2": (0.5, 10.0),
    "slow_kmh": (0.0, 130.0), "closing_kmh": (0.0, 100.0), "gap_m": (0.0, 300.0), "density_veh_km": (1.0, 120.0),
    "traffic_kmh": (10.0, 150.0), "follower_thw_s": (0.1, 3.0), "follower_reaction_s": (0.0, 2.0),
    "lead_decel_mps2": (0.5, 10.0), "lead_thw_s": (0.3, 5.0),
}
SIDES = ("left", "right")


@dataclass(frozen=True)
class Family:
    """One family file: builder, road, seed, duration and grid."""

    name: str
    builder: str
    road: RoadSpec
    seed: int
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    fixed: tuple[tuple[str, Any], ...]
    map_x: str
    map_y: str
    description: str = ""
    source: Path | None = None
    extra_duration_s: float = 8.0

    @property
    def size(self) -> int:
        return math.prod(len(v) for _, v in self.grid)

    def points(self) -> list[dict[str, Any]]:
        """The grid points (parameter name -> value), in case order."""
        keys = [k for k, _ in self.grid]
        return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in self.grid))]


# --- builders -------------------------------------------------------------------------------
def _car(vid: str, lane: int, speed: float, ds: float, *maneuvers: Maneuver) -> Actor:
    return Actor(vid, Start(lane=lane, speed_mps=speed, ds_m=ds), CAR_LENGTH_M, CAR_WIDTH_M,
                 maneuvers=tuple(maneuvers))


def _cut_in(p: FamilyParams, vd: float) -> tuple[CaseEgo, tuple[Actor, ...], tuple[Background, ...], float]:
    dv = p.dv_kmh * KMH
    lane, step = (2, -1) if p.side == "left" else (0, 1)
    approach = 3.0                         # s of closing in before the trigger
    gap0 = max(dv, 0.5) * (p.ttc_s + approach)
    ds = gap0 + CAR_LENGTH_M
    cut = _car("cut_in", lane, vd - dv, ds, Maneuver("cut_in", Trigger("ttc", p.ttc_s),
                                                        LaneChangeAction(step, shape="sinusoidal", dimension="rate",
                                                                         value=p.lat_speed_mps)))
    return CaseEgo(Start(lane=1, speed_mps=vd, s_m=EGO_S_M), vd), (cut,), (), approach + p.ttc_s + 3.5 / p.lat_speed_mps


def _cut_out(p: FamilyParams, vd: float) -> tuple[CaseEgo, tuple[Actor, ...], tuple[Background, ...], float]:
    vr = p.revealed_kmh * KMH
    closing = max(vd - vr, 0.5)
    lead_ds = p.thw_s * vd + CAR_LENGTH_M
    approach = 2.0
    rev_ds = lead_ds + closing * (p.reveal_ttc_s + approach) + CAR_LENGTH_M
    lead = _car("leader", 1, vd, lead_ds, Maneuver("cut_out", Trigger("ttc", p.reveal_ttc_s, of="revealed"),
                                                   LaneChangeAction(1, shape="sinusoidal", dimension="rate", value=1.5)))
    revealed = _car("revealed", 1, vr, rev_ds)
    return (CaseEgo(Start(lane=1, speed_mps=vd, s_m=EGO_S_M), vd), (lead, revealed), (),
            approach + p.reveal_ttc_s + (vd - vr) / 7.0 + 3.0)


def _lead_braking(p: FamilyParams, vd: float) -> tuple[CaseEgo, tuple[Actor, ...], tuple[Background, ...], float]:
    v = p.ego_speed_kmh * KMH
    lead = _car("leader", 1, v, p.thw_s * v + CAR_LENGTH_M,
                Maneuver("brake", Trigger("time", 2.0),
                         SpeedAction(target_mps=0.0, shape="linear", dimension="rate", value=p.decel_mps2)))
    return CaseEgo(Start(lane=1, speed_mps=v, s_m=EGO_S_M), v), (lead,), (), 2.0 + v / p.decel_mps2


def _gap_acceptance(p: FamilyParams, vd: float) -> tuple[CaseEgo, tuple[Actor, ...], tuple[Background, ...], float]:
    slow = _car("slow", 0, p.slow_kmh * KMH, 60.0 + CAR_LENGTH_M)
    fast = _car("fast", 1, vd + p.closing_kmh * KMH, -(p.gap_m + CAR_LENGTH_M))
    return CaseEgo(Start(lane=0, speed_mps=vd, s_m=EGO_S_M + 100.0), vd), (slow, fast), (), 15.0


def _merge(p: FamilyParams, vd: float) -> tuple[CaseEgo, tuple[Actor, ...], tuple[Background, ...], float]:
    vt = p.traffic_kmh * KMH
    spacing = 1000.0 / p.density_veh_km
    bg = Background(lane=1, count=int(900.0 / spacing), spacing_m=spacing, s_from_m=900.0, speed_mps=vt,
                    jitter_m=min(0.2 * spacing, 5.0), desired_speed_mps=vt)
    v0 = max(vt + p.dv_kmh * KMH, 1.0)
    return CaseEgo(Start(lane=0, speed_mps=v0, s_m=EGO_S_M), vd), (), (bg,), 22.0


def _tailgater(p: FamilyParams, vd: float) -> tuple[CaseEgo, tuple[Actor, ...], tuple[Background, ...], float]:
    v = p.ego_speed_kmh * KMH
    lead = _car("leader", 1, v, p.lead_thw_s * v + CAR_LENGTH_M,
                Maneuver("brake", Trigger("time", 3.0),
                         SpeedAction(target_mps=0.0, shape="linear", dimension="rate", value=p.lead_decel_mps2)))
    follower = Actor("tailgater", Start(lane=1, speed_mps=v + 2.0, ds_m=-(p.follower_thw_s * v + CAR_LENGTH_M)),
                     CAR_LENGTH_M, CAR_WIDTH_M, driver="sumo", car_follow_model="Krauss", tau_s=p.follower_thw_s,
                     decel_mps2=4.5, emergency_decel_mps2=4.5, desired_speed_mps=v + 10.0 * KMH,
                     action_step_s=p.follower_reaction_s, lane_change_mode=0)
    return CaseEgo(Start(lane=1, speed_mps=v, s_m=EGO_S_M), v), (lead, follower), (), 3.0 + v / p.lead_decel_mps2


Builder = Callable[[FamilyParams, float], tuple[CaseEgo, tuple[Actor, ...], tuple[Background, ...], float]]
#: builder name -> (function, the parameters it reads).
BUILDERS: dict[str, tuple[Builder, tuple[str, ...]]] = {
    "cut_in": (_cut_in, ("side", "ttc_s", "dv_kmh", "lat_speed_mps")),
    "cut_out": (_cut_out, ("revealed_kmh", "thw_s", "reveal_ttc_s")),
    "lead_braking": (_lead_braking, ("ego_speed_kmh", "thw_s", "decel_mps2")),
    "gap_acceptance": (_gap_acceptance, ("slow_kmh", "closing_kmh", "gap_m")),
    "merge": (_merge, ("density_veh_km", "dv_kmh", "traffic_kmh")),
    "tailgater": (_tailgater, ("ego_speed_kmh", "follower_thw_s", "follower_reaction_s", "lead_decel_mps2",
                               "lead_thw_s")),
}
_TYPES = {f.name: f.type for f in fields(FamilyParams)}


# --- loading ----------------------------------------------------------------------------------
def _value(key: str, value: Any, where: str) -> Any:
    if _TYPES[key] in ("str", str):
        if not isinstance(value, str) or value not in SIDES:
            raise ScenarioError(f"{where}: must be one of {SIDES}, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: expected a finite number, got {value!r}")
    lo, hi = RANGES[key]
    if not lo <= value <= hi:
        raise ScenarioError(f"{where}: {value!r} is outside [{lo:g}, {hi:g}]")
    return float(value)


def load_family(path: str | Path) -> Family:
    """One family file, validated (errors name the file and the key)."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    known = {"family", "road", "fixed", "grid", "map"}
    for section in raw:
        if section not in known:
            raise ScenarioError(f"{path}: unknown section [{section}] (known: {', '.join(sorted(known))})")
        if not isinstance(raw[section], dict):
            raise ScenarioError(f"{path}: [{section}] must be a table")
    fam = raw.get("family")
    if fam is None:
        raise ScenarioError(f"{path}: missing section [family]")
    for key in fam:
        if key not in ("name", "builder", "description", "seed", "extra_duration_s"):
            raise ScenarioError(f"{path}: [family] {key}: unknown key (known: builder, description, "
                                f"extra_duration_s, name, seed)")
    name, builder = fam.get("name"), fam.get("builder")
    if not isinstance(name, str) or not name.replace("_", "").isalnum():
        raise ScenarioError(f"{path}: [family] name: letters, digits and '_' expected, got {name!r}")
    if builder not in BUILDERS:
        raise ScenarioError(f"{path}: [family] builder: must be one of {', '.join(BUILDERS)}, got {builder!r}")
    seed = fam.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        raise ScenarioError(f"{path}: [family] seed: an integer in [0, 2^31) expected, got {seed!r}")
    extra = fam.get("extra_duration_s", 8.0)
    if isinstance(extra, bool) or not isinstance(extra, (int, float)) or not 0 <= extra <= 120:
        raise ScenarioError(f"{path}: [family] extra_duration_s: a number in [0, 120] expected, got {extra!r}")
    reads = BUILDERS[builder][1]
    road_raw = dict(raw.get("road", {}))
    road_fields = {f.name: f.type for f in fields(RoadSpec)}
    for key, value in road_raw.items():
        where = f"{path}: [road] {key}"
        if key not in road_fields:
            raise ScenarioError(f"{where}: unknown key (known: {', '.join(road_fields)})")
        if key == "kind":
            if value not in KINDS:
                raise ScenarioError(f"{where}: must be one of {KINDS}, got {value!r}")
        elif key == "lanes":
            if isinstance(value, bool) or not isinstance(value, int) or not 2 <= value <= 6:
                raise ScenarioError(f"{where}: an integer in [2, 6] expected, got {value!r}")
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ScenarioError(f"{where}: a positive number expected, got {value!r}")
        else:
            road_raw[key] = float(value)
    road = RoadSpec(**road_raw)
    fixed: list[tuple[str, Any]] = []
    for key, value in raw.get("fixed", {}).items():
        where = f"{path}: [fixed] {key}"
        if key not in reads:
            raise ScenarioError(f"{where}: builder {builder} reads no such parameter (it reads: {', '.join(reads)})")
        fixed.append((key, _value(key, value, where)))
    grid: list[tuple[str, tuple[Any, ...]]] = []
    for key, values in raw.get("grid", {}).items():
        where = f"{path}: [grid] {key}"
        if key not in reads:
            raise ScenarioError(f"{where}: builder {builder} reads no such parameter (it reads: {', '.join(reads)})")
        if key in dict(fixed):
            raise ScenarioError(f"{where}: also in [fixed]")
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"{where}: a non-empty list of values expected")
        grid.append((key, tuple(_value(key, v, f"{where}[{i}]") for i, v in enumerate(values))))
    if not grid:
        raise ScenarioError(f"{path}: [grid]: at least one parameter with its values")
    mp = raw.get("map", {})
    keys = [k for k, _ in grid]
    mx, my = mp.get("x", keys[0]), mp.get("y", keys[1] if len(keys) > 1 else keys[0])
    for axis, key in (("x", mx), ("y", my)):
        if key not in keys:
            raise ScenarioError(f"{path}: [map] {axis}: {key!r} is not a grid parameter ({', '.join(keys)})")
    return Family(name=name, builder=builder, road=road, seed=seed, grid=tuple(grid), fixed=tuple(fixed),
                  map_x=mx, map_y=my, description=str(fam.get("description", "")), source=path,
                  extra_duration_s=float(extra))


def families(folder: Path | None = None) -> list[Family]:
    """Every family of the suite, by file name."""
    folder = folder or CRITICAL_DIR
    return [load_family(p) for p in sorted(folder.glob("*.toml"))]


def case_of(family: Family, index: int, desired_speed_kmh: float = DESIRED_SPEED_KMH) -> Case:
    """Case ``index`` of ``family`` (its road built on first use)."""
    points = family.points()
    if not 0 <= index < len(points):
        raise ScenarioError(f"{family.source}: case {index} does not exist ({len(points)} cases)")
    point = points[index]
    params = FamilyParams(**{**dict(family.fixed), **point})
    fn, reads = BUILDERS[family.builder]
    ego, actors, background, active_s = fn(params, desired_speed_kmh * KMH)
    net, _ = build_road(family.road)
    numeric = tuple((k, float(v)) for k, v in point.items() if not isinstance(v, str))
    return Case(id=f"{family.name}/{index:03d}", suite=SUITE, family=family.name, index=index, params=numeric,
                road=Road(str(net)), ego=ego, actors=actors, background=background,
                duration_s=round(active_s + family.extra_duration_s, 2), seed=family.seed,
                description=family.description)


def expand(family: Family, desired_speed_kmh: float = DESIRED_SPEED_KMH) -> list[Case]:
    """Every case of ``family``, in index order."""
    return [case_of(family, i, desired_speed_kmh) for i in range(family.size)]


_FAMILY_CACHE: dict[str, Family] = {}


def case_for_spec(family: str, index: int, inputs: dict[str, Any], seed: int) -> Case:
    """Case ``index`` of ``family`` with the desired speed of a row's inputs (``run_spec``); the
    row's ``seed`` must be the family's (a case's seed is its family file's)."""
    if family not in _FAMILY_CACHE:
        _FAMILY_CACHE[family] = find_family(family)
    fam = _FAMILY_CACHE[family]
    if seed != fam.seed:
        raise ScenarioError(f"critical {family}/{index:03d}: row seed {seed}, the family file's is {fam.seed}")
    return case_of(fam, index, float(inputs.get("desired_speed_kmh", DESIRED_SPEED_KMH)))


def find_family(name: str, folder: Path | None = None) -> Family:
    """The family called ``name``."""
    for fam in families(folder):
        if fam.name == name:
            return fam
    raise ScenarioError(f"no critical family {name!r} (known: {', '.join(f.name for f in families(folder))})")


__all__ = ["BUILDERS", "CRITICAL_DIR", "Family", "FamilyParams", "SUITE", "case_of", "expand", "families",
           "find_family", "load_family"]
