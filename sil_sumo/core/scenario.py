"""Scenario definitions (``scenarios/*.toml``) loaded into typed, validated dataclasses.

A scenario names its dataset and recording, the episode protocol (directions, track length L,
AV start ranges, time limit) and any parameter overrides (perception thresholds, controller
gains). Unknown keys, wrong types and out-of-range values raise ``ScenarioError`` naming the
file and the key.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

import tomllib

from sil_sumo.core.errors import ScenarioError
from sil_sumo.core.params import AVParams, LateralParams, LongitudinalParams, PerceptionParams, problems
from sil_sumo.core.paths import scenarios_dir
from sil_sumo.core.safe_io import write_text
from sil_sumo.core.schema import DIRECTIONS

#: Folder of the shipped scenario definitions (package data, see sil_sumo.core.paths).
SCENARIOS_DIR = scenarios_dir()

DATASETS = ("highd", "ngsim")
#: Congestion levels of the synthetic stand-in recordings ([data] synthetic_congestion).
SYNTHETIC_CONGESTION = ("none", "light", "jam")

#: Seeds (``[data] synthetic_seed``, ``[traffic] thinning_seed``): SUMO's and numpy's 32-bit range.
SEED_RANGE: tuple[int, int] = (0, 2**31 - 1)
#: Longest synthetic recording, s: 2 h (a HighD recording lasts ~17 min, an NGSIM period 15).
MAX_SYNTHETIC_DURATION_S = 7200.0
#: Largest entry / exit margin, m: well inside the shortest road (HighD's ~420 m section).
MAX_MARGIN_M = 200.0
#: Plausible AV sizes, m (a car to a truck; HighD's own plausibility limits for vehicle sizes).
AV_LENGTH_RANGE_M: tuple[float, float] = (1.0, 40.0)
AV_WIDTH_RANGE_M: tuple[float, float] = (0.5, 5.0)
#: Highest AV speed, m/s (360 km/h).
MAX_AV_SPEED_MPS = 100.0

#: A scenario name becomes a folder name (sumo_nets/<name>/): letters, digits, '_', '-', '.',
#: starting with a letter or digit; never a path ('/', '..') or empty.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


@dataclass(frozen=True)
class ScenarioInfo:
    """[scenario]: what the scenario is."""

    name: str
    dataset: str
    description: str = ""
    #: HighD recording number (01..60).
    recording: int = 25
    #: NGSIM US-101 period, e.g. '0750am-0805am'.
    period: str = "0750am-0805am"


@dataclass(frozen=True)
class DataParams:
    """[data]: the synthetic stand-in used when no real data folder is configured."""

    synthetic_seed: int = 0
    #: Length of the synthetic recording, s.
    synthetic_duration_s: float = 600.0
    #: Congestion of the synthetic recording: 'none' (free flow, calibrated to the published
    #: figures), 'light' (denser, near capacity) or 'jam' (a stop-and-go phase); see
    #: docs/traffic_data.md. For NGSIM US-101, 'none' means the generator's default build-up.
    synthetic_congestion: str = "none"


@dataclass(frozen=True)
class EpisodeParams:
    """[episode]: the evaluation protocol (paper §5)."""

    directions: tuple[str, ...] = ("l2r", "r2l")
    #: L: distance the AV must cover for a complete episode, m (paper: 2100 m).
    track_length_m: float = 2100.0
    #: An episode that has not reached L by then ends (counted as not completed), s.
    time_limit_s: float = 150.0
    #: AV start speed is drawn uniformly from this range, m/s.
    start_speed_mps: tuple[float, float] = (22.0, 33.0)
    #: Earliest AV start time in the recording, s (traffic has filled the road by then).
    start_time_min_s: float = 20.0
    #: The AV enters / re-enters this far from the road's start, m.
    entry_margin_m: float = 30.0
    #: The AV wraps back to the start when its front is this far from the road's end, m.
    exit_margin_m: float = 30.0


@dataclass(frozen=True)
class TrafficParams:
    """[traffic]: how much of the recorded traffic is put on the road."""

    #: Fraction of the recorded vehicles kept (a fixed, seeded choice per scenario). The paper
    #: thinned the congested NGSIM traffic "to create feasible driving space for the AV".
    vehicle_fraction: float = 1.0
    #: Seed of that choice.
    thinning_seed: int = 0


@dataclass(frozen=True)
class Scenario:
    """A whole scenario definition (``scenarios/*.toml``): one typed section per table.

    ``info`` names the dataset and recording; ``data`` the synthetic stand-in (seed, duration s);
    ``episode`` the starts, track length (m) and time limit (s); ``traffic`` the other vehicles;
    ``perception``, ``longitudinal``, ``lateral`` and ``av`` the AV's parameters (m, m/s, m/s²).
    """

    info: ScenarioInfo
    data: DataParams = field(default_factory=DataParams)
    episode: EpisodeParams = field(default_factory=EpisodeParams)
    traffic: TrafficParams = field(default_factory=TrafficParams)
    perception: PerceptionParams = field(default_factory=PerceptionParams)
    longitudinal: LongitudinalParams = field(default_factory=LongitudinalParams)
    lateral: LateralParams = field(default_factory=LateralParams)
    av: AVParams = field(default_factory=AVParams)
    #: The file it was read from.
    source: Path | None = None

    def __post_init__(self) -> None:
        # C, the paper's one critical distance, is [perception] safe_distance_m: the controllers'
        # copy (LongitudinalParams.critical_distance_m) always follows it, also through replace().
        c = self.perception.safe_distance_m
        if self.longitudinal.critical_distance_m != c:
            object.__setattr__(self, "longitudinal", dataclasses.replace(self.longitudinal, critical_distance_m=c))

    @property
    def name(self) -> str:
        return self.info.name


_SECTIONS: dict[str, type] = {
    "scenario": ScenarioInfo, "data": DataParams, "episode": EpisodeParams, "traffic": TrafficParams,
    "perception": PerceptionParams, "longitudinal": LongitudinalParams,
    "lateral": LateralParams, "av": AVParams,
}
_FIELD_OF_SECTION = {"scenario": "info"}


def _coerce(value: Any, hint: Any, where: str) -> Any:
    """Check ``value`` against a simple type hint (str/int/float/bool/tuple[...])."""
    origin = getattr(hint, "__origin__", None)
    if origin is tuple:
        args = hint.__args__
        if not isinstance(value, list):
            raise ScenarioError(f"{where}: expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], where) for v in value)
        if len(value) != len(args):
            raise ScenarioError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, where) for v, a in zip(value, args))
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ScenarioError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: expected a string, got {value!r}")
        return value
    raise ScenarioError(f"{where}: unsupported type {hint}")  # pragma: no cover


def _section(cls: type, raw: dict[str, Any], file: Path, section: str) -> Any:
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in raw.items():
        where = f"{file}: [{section}] {key}"
        if key not in names:
            raise ScenarioError(f"{where}: unknown key (known: {', '.join(sorted(names))})")
        kwargs[key] = _coerce(value, hints[key], where)
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ScenarioError(f"{file}: [{section}]: {exc}") from None


def _validate(s: Scenario, file: Path) -> None:
    def bad(key: str, msg: str) -> ScenarioError:
        return ScenarioError(f"{file}: {key}: {msg}")

    if not NAME_PATTERN.fullmatch(s.info.name) or ".." in s.info.name:
        raise bad("[scenario] name", f"must be 1-64 letters, digits, '_', '-' or '.' (it names the "
                                     f"folder sumo_nets/<name>/), got {s.info.name!r}")
    if s.info.dataset not in DATASETS:
        raise bad("[scenario] dataset", f"must be one of {DATASETS}, got {s.info.dataset!r}")
    if s.data.synthetic_congestion not in SYNTHETIC_CONGESTION:
        raise bad("[data] synthetic_congestion",
                  f"must be one of {SYNTHETIC_CONGESTION}, got {s.data.synthetic_congestion!r}")
    if not 1 <= s.info.recording <= 60:
        raise bad("[scenario] recording", f"HighD recordings are 1..60, got {s.info.recording}")
    e = s.episode
    if not e.directions or any(d not in DIRECTIONS for d in e.directions):
        raise bad("[episode] directions", f"each must be one of {DIRECTIONS}, got {list(e.directions)}")
    if e.track_length_m <= 0:
        raise bad("[episode] track_length_m", "must be > 0")
    if e.time_limit_s <= 0:
        raise bad("[episode] time_limit_s", "must be > 0")
    lo, hi = e.start_speed_mps
    if not 0 <= lo <= hi <= s.av.max_speed_mps:
        raise bad("[episode] start_speed_mps", f"need 0 <= min <= max <= {s.av.max_speed_mps}")
    for key in ("start_time_min_s", "entry_margin_m", "exit_margin_m"):
        if getattr(e, key) < 0:
            raise bad(f"[episode] {key}", "must be >= 0")
    if not 0.0 < s.traffic.vehicle_fraction <= 1.0:
        raise bad("[traffic] vehicle_fraction", "must be in (0, 1]")
    for key, value in (("[data] synthetic_seed", s.data.synthetic_seed),
                       ("[traffic] thinning_seed", s.traffic.thinning_seed)):
        if not SEED_RANGE[0] <= value <= SEED_RANGE[1]:
            raise bad(key, f"must be in [{SEED_RANGE[0]}, {SEED_RANGE[1]}], got {value}")
    if not 0.0 < s.data.synthetic_duration_s <= MAX_SYNTHETIC_DURATION_S:
        raise bad("[data] synthetic_duration_s", f"must be in (0, {MAX_SYNTHETIC_DURATION_S:g}] s, "
                                                 f"got {s.data.synthetic_duration_s:g}")
    for key in ("entry_margin_m", "exit_margin_m"):
        if getattr(e, key) > MAX_MARGIN_M:
            raise bad(f"[episode] {key}", f"must be <= {MAX_MARGIN_M:g} m (inside the road), got {getattr(e, key):g}")
    for key, (lo, hi) in (("length_m", AV_LENGTH_RANGE_M), ("width_m", AV_WIDTH_RANGE_M),
                          ("max_speed_mps", (1.0, MAX_AV_SPEED_MPS))):
        if not lo <= getattr(s.av, key) <= hi:
            raise bad(f"[av] {key}", f"must be in [{lo:g}, {hi:g}], got {getattr(s.av, key):g}")
    for section, group in (("perception", s.perception), ("longitudinal", s.longitudinal), ("lateral", s.lateral)):
        for key, msg in problems(group):
            raise bad(f"[{section}] {key}", msg)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario by name (``scenarios/<name>.toml``), as ``highd_NN`` (the highd_25
    protocol on HighD recording NN) or from a ``.toml`` path. An unknown key, a wrong type or an
    out-of-range value is a ``ScenarioError`` naming the file and the key."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = SCENARIOS_DIR / f"{name_or_path}.toml"
        m = re.fullmatch(r"highd_(\d{1,2})", str(name_or_path))
        if not path.is_file() and m:
            # Any HighD recording: the highd_25 protocol with another recording number.
            base = load_scenario(SCENARIOS_DIR / "highd_25.toml")
            info = dataclasses.replace(base.info, name=f"highd_{int(m.group(1)):02d}",
                                       recording=int(m.group(1)),
                                       description=f"HighD recording {int(m.group(1)):02d}")
            scenario = dataclasses.replace(base, info=info)
            _validate(scenario, base.source or path)
            return scenario
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SCENARIOS_DIR.glob("*.toml")))
        raise ScenarioError(f"{path}: no such scenario (known: {known})")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    unknown = set(raw) - set(_SECTIONS)
    if unknown:
        raise ScenarioError(f"{path}: unknown section [{sorted(unknown)[0]}] "
                            f"(known: {', '.join(_SECTIONS)})")
    if "scenario" not in raw:
        raise ScenarioError(f"{path}: missing section [scenario]")
    if "critical_distance_m" in (raw.get("longitudinal") or {}):
        raise ScenarioError(f"{path}: [longitudinal] critical_distance_m: C is one parameter, "
                            f"[perception] safe_distance_m (the controllers read the same value)")
    parts: dict[str, Any] = {}
    for section, cls in _SECTIONS.items():
        if section in raw:
            if not isinstance(raw[section], dict):
                raise ScenarioError(f"{path}: [{section}] must be a table")
            parts[_FIELD_OF_SECTION.get(section, section)] = _section(cls, raw[section], path, section)
    scenario = Scenario(**parts, source=path)
    _validate(scenario, path)
    return scenario


def _toml_value(value: Any) -> str:
    """One TOML value: a string, bool, int, float (repr round-trips it exactly) or a list of those."""
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(value)


def scenario_toml(s: Scenario) -> str:
    """The scenario as the text of a ``.toml`` file that ``load_scenario`` reads back equal.

    Every field of every section is written (C once, as ``[perception] safe_distance_m``), so a
    scenario built with ``dataclasses.replace`` can be given to the CLI as a file.
    """
    lines: list[str] = []
    for section, cls in _SECTIONS.items():
        group = getattr(s, _FIELD_OF_SECTION.get(section, section))
        lines.append(f"[{section}]")
        for f in dataclasses.fields(cls):
            if section == "longitudinal" and f.name == "critical_distance_m":
                continue
            lines.append(f"{f.name} = {_toml_value(getattr(group, f.name))}")
        lines.append("")
    return "\n".join(lines)


def save_scenario(s: Scenario, path: str | Path) -> Path:
    """Write ``s`` to ``path`` (a ``.toml``, written to a temporary file and renamed) and return it."""
    path = Path(path)
    if path.suffix != ".toml":
        raise ScenarioError(f"{path}: a scenario file must end in .toml")
    write_text(path, scenario_toml(s))
    return path


def available_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in SCENARIOS_DIR.glob("*.toml"))
