"""The SIL driving policy (paper §3.3): the learned rules (h1–h10 the paper's, ours after) filter and rank lane
changes and pick the longitudinal phase; every decision carries its explanation. Order: docs/sil_policy.md.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from sil_sumo.core.decision import BRAKE, CATCH_UP, FOLLOW_UP, LK, LLC, MATCH, RLC, Decision, EgoState, Policy
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.features import Threshold, feature_vector, parse_threshold, threshold_values
from sil_sumo.core.params import AbortParams, LaneEndParams, LongitudinalParams, PerceptionParams
from sil_sumo.core.paths import default_rules
from sil_sumo.core.perception import Perception
from sil_sumo.core.predicates import (
    ALL_HEADS,
    BACK,
    FRONT,
    HEADS,
    INDEX,
    OPTIONAL_HEADS,
    PREDICATES,
    SECTOR_INDEX,
    SECTORS,
)
from sil_sumo.logic.prolog import And, Atom, IfThenElse, Literal, Not, Or, Program, parse_program
from sil_sumo.logic.rulebase import rules_from_program
from sil_sumo.policies.longitudinal import phase_acceleration

#: The shipped rule base, produced by ``python -m sil_sumo learn --all`` (package data).
DEFAULT_RULES = default_rules()

#: Labels of the heads: the paper's h1–h10 (§3.2 text order), then ours h11–h21.
LABEL: dict[str, str] = {h: f"h{i + 1}" for i, h in enumerate(ALL_HEADS)}

FATAL = {RLC: "rlc_isFatal", LLC: "llc_isFatal"}
RISKY = {RLC: "rlc_isRisky", LLC: "llc_isRisky", LK: "lk_isRisky"}
BETTER = ((LLC, "llc_isBetter"), (RLC, "rlc_isBetter"))
PHASE_RULES = ((BRAKE, "brake"), (FOLLOW_UP, "reachFrontSpeed"), (CATCH_UP, "reachDesiredSpeed"))
#: The heads of the longitudinal phase (h8-h10), which read the cut-in view, and their indices.
PHASE_HEADS = frozenset(h for _, h in PHASE_RULES)
_PHASE_HEAD_INDEX = frozenset(i for i, h in enumerate(ALL_HEADS) if h in PHASE_HEADS)
#: The heads that make the follower a threat (h5, h17, h18): the rear-threat fallback's trigger.
REAR_HEADS = ("lk_isRisky", "lkGap_isRisky", "lc_isTooLate")
_REAR_HEAD_INDEX = tuple(ALL_HEADS.index(h) for h in REAR_HEADS)
_SECT = SECTOR_INDEX
#: Target-lane sectors a blocked mandatory change merges behind: (alongside, ahead) per action.
_MERGE_BEHIND = {LLC: (_SECT["left"], _SECT["frontLeft"]), RLC: (_SECT["right"], _SECT["frontRight"])}


class RuleFileError(SilSumoError):
    """A rule base cannot be used; the message names the file (and line)."""


#: A rule file larger than this is refused before it is read (the shipped one is ~20 KB).
MAX_RULE_FILE_BYTES = 4 << 20


def read_rules_file(path: str | Path) -> bytes:
    """The bytes of a rule file (a missing, non-regular or oversized file is a ``RuleFileError``)."""
    path = Path(path)
    if not path.exists() or path.is_dir():
        raise RuleFileError(f"{path}: rule base not found")
    with open(path, "rb") as f:
        data = f.read(MAX_RULE_FILE_BYTES + 1)
    if len(data) > MAX_RULE_FILE_BYTES:
        raise RuleFileError(f"{path}: larger than {MAX_RULE_FILE_BYTES >> 20} MiB; not a rule base")
    return data


# --- rules over the predicate vector -------------------------------------------------------------
#: A rule body in disjunctive normal form: clauses (conjunctions) of ``Literal``s, as
#: ``sil_sumo.logic.rulebase`` reads them from the rule file.
DNF = tuple[tuple[Literal, ...], ...]


def _lit(l: Literal) -> str:
    return l.predicate if l.positive else f"¬{l.predicate}"


@dataclass
class CompiledRule:
    """One head: its DNF over base predicates, a fast evaluator, and where it came from."""

    head: str
    dnf: DNF
    line: int
    source: str
    evaluate: Callable[[Sequence[bool]], bool] = field(repr=False, default=lambda p: False)
    #: Position of each predicate in the vector the rule is evaluated on (``RuleBase.vector``).
    index: dict[str, int] = field(repr=False, default_factory=lambda: INDEX)

    def fired_clause(self, p: Sequence[bool]) -> tuple[Literal, ...] | None:
        """The first conjunction that holds on ``p`` (for explanations)."""
        index = self.index
        for conj in self.dnf:
            if all(bool(p[index[l.predicate]]) == l.positive for l in conj):
                return conj
        return None


def _compile(dnf: DNF, index: dict[str, int] = INDEX) -> Callable[[Sequence[bool]], bool]:
    """A closure evaluating the DNF on an indexable of booleans (built from the AST, not text)."""
    if not dnf:
        return lambda p: False
    terms = []
    for conj in dnf:
        if not conj:
            return lambda p: True
        terms.append(" and ".join(f"{'' if l.positive else 'not '}p[{index[l.predicate]}]" for l in conj))
    code = "lambda p: " + " or ".join(f"({t})" for t in terms)
    return eval(compile(code, "<sil rules>", "eval"), {"__builtins__": {}})  # noqa: S307 - generated from the AST


def _expr(dnf: DNF, index: dict[str, int] = INDEX) -> str:
    if not dnf:
        return "False"
    terms = []
    for conj in dnf:
        if not conj:
            return "True"
        terms.append("(" + " and ".join(f"{'' if l.positive else 'not '}p[{index[l.predicate]}]" for l in conj) + ")")
    return "bool(" + " or ".join(terms) + ")"


def _compile_all(dnfs: Sequence[DNF], index: dict[str, int] = INDEX) -> Callable[[Sequence[bool]], tuple[bool, ...]]:
    """One closure returning every head's value at once (built from the AST, not from text)."""
    code = "lambda p: (" + ", ".join(_expr(d, index) for d in dnfs) + ",)"
    return eval(compile(code, "<sil rules>", "eval"), {"__builtins__": {}, "bool": bool})  # noqa: S307


def _extended_index(thresholds: Sequence[Threshold]) -> dict[str, int]:
    """Positions in ``RuleBase.vector``: the perception predicates, then the thresholds."""
    if not thresholds:
        return INDEX
    return {**INDEX, **{t.name: len(INDEX) + i for i, t in enumerate(thresholds)}}


def _thresholds_of(program: Program) -> tuple[Threshold, ...]:
    """The threshold predicates (``sil_sumo.core.features``) a rule file's bodies use."""
    names: dict[str, Threshold] = {}

    def walk(f: Any) -> None:
        if isinstance(f, Atom):
            t = parse_threshold(f.predicate) if f.predicate not in INDEX else None
            if t is not None:
                names.setdefault(t.name, t)
        elif isinstance(f, Not):
            walk(f.formula)
        elif isinstance(f, (And, Or)):
            for x in f.items:
                walk(x)
        elif isinstance(f, IfThenElse):
            for x in (f.cond, f.then, f.orelse):
                walk(x)

    for c in program.clauses:
        walk(c.body)
    return tuple(names.values())


class RuleBase:
    """The heads of a SIL rule file, compiled: the paper's ten are required; our h11-h20
    (``OPTIONAL_HEADS``) are optional, a missing one is never true (``missing`` lists them), so
    a paper-only rule base still runs as the paper's SIL."""

    def __init__(self, rules: dict[str, CompiledRule], path: Path,
                 thresholds: tuple[Threshold, ...] = ()) -> None:
        self.rules = rules
        self.path = path
        self.missing = tuple(h for h in OPTIONAL_HEADS if not rules[h].dnf and rules[h].line < 0)
        #: Learned threshold predicates the rules use (``sil_sumo.core.features``), evaluated
        #: after the perception predicates (``vector``); none in the shipped rule base.
        self.thresholds = thresholds
        self.index = _extended_index(thresholds)
        self._all = _compile_all([rules[h].dnf for h in ALL_HEADS], self.index)

    def vector(self, perception: Perception) -> list[bool]:
        """The predicate vector the rules are evaluated on: the perception predicates, then
        the threshold predicates computed from the same perception's numeric features."""
        p = perception.predicates.tolist()
        if self.thresholds:
            p.extend(threshold_values(self.thresholds, feature_vector(perception)))
        return p

    #: Rule bases parsed in this process: (path, sha256 of the text) -> RuleBase.
    _parsed: dict[tuple[str, str], "RuleBase"] = {}

    @classmethod
    def load(cls, path: str | Path) -> "RuleBase":
        """The rule base of the file ``path`` (read now; parsed once per process per content)."""
        return cls.from_bytes(read_rules_file(path), path)

    @classmethod
    def from_bytes(cls, data: bytes, path: str | Path) -> "RuleBase":
        """The rule base of ``data`` (the bytes of the file ``path``, read once by the command and
        sent to the workers): parsed once per process for each content (sha256)."""
        path = Path(path)
        key = (str(path), hashlib.sha256(data).hexdigest())
        if key not in cls._parsed:
            try:
                text = data.decode("utf-8")
            except UnicodeDecodeError as exc:
                line = data[:exc.start].count(b"\n") + 1
                raise RuleFileError(f"{path}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at "
                                    f"offset {exc.start})") from None
            try:
                cls._parsed[key] = cls.from_program(parse_program(text, str(path)), path)
            except SilSumoError as exc:
                raise RuleFileError(str(exc)) from None
            except RecursionError:
                raise RuleFileError(f"{path}: nested too deeply to read") from None
        return cls._parsed[key]

    @classmethod
    def from_program(cls, program: Program, path: Path) -> "RuleBase":
        thresholds = _thresholds_of(program)
        try:
            hyps = rules_from_program(program, (*PREDICATES, *(t.name for t in thresholds)),
                                      heads=ALL_HEADS) if thresholds else rules_from_program(program)
        except SilSumoError as exc:
            raise RuleFileError(str(exc)) from None
        lines = {}
        for c in program.clauses:
            lines.setdefault(c.head.predicate, c.line)
        dnfs = {h: (hyp.clauses, lines[h]) for h, hyp in hyps.items()}
        missing = [h for h in HEADS if h not in dnfs]
        if missing:
            raise RuleFileError(f"{path}: no rule for head(s) {', '.join(missing)} "
                                f"(a SIL rule base defines all of {', '.join(HEADS)})")
        for h in OPTIONAL_HEADS:
            dnfs.setdefault(h, ((), -1))
        index = _extended_index(thresholds)
        rules = {h: CompiledRule(h, dnfs[h][0], dnfs[h][1], str(path), _compile(dnfs[h][0], index), index)
                 for h in ALL_HEADS}
        return cls(rules, path, thresholds)

    def evaluate(self, p: Sequence[bool]) -> tuple[bool, ...]:
        """Truth value of every head (ALL_HEADS order) on the predicate vector ``p`` (a list is fastest)."""
        return self._all(p)


@dataclass
class Explanation:
    """Why the SIL policy decided what it did: fired rules, removed actions, the winner's reason."""

    chosen: str
    reason: str                                   #: 'efficient', 'mandatory', 'default', 'fallback', 'abort'
    winner_rule: str | None                       #: the head that chose it (h6/h7/h15/h16), if any
    removed: dict[str, tuple[str, str]]           #: action -> (head, 'fatal'|'risky')
    truth: tuple[bool, ...]                       #: every head's value, ALL_HEADS order
    phase: str
    phase_rule: str | None
    predicates: np.ndarray = field(repr=False, default=None)
    rulebase: RuleBase | None = field(repr=False, default=None)
    #: The lane-end fallback that capped a_x this step ('' if none): 'lane end' or 'merge'.
    limit: str = ""
    #: What fixed a_x (``SILPolicy.acceleration`` re-evaluates it along a long step).
    accel_context: "AccelContext | None" = field(repr=False, default=None)
    #: The cut-in view's predicates, which the phase rules (h8-h10) read; None: ``predicates``.
    phase_predicates: np.ndarray | None = field(repr=False, default=None)

    @property
    def fired(self) -> tuple[str, ...]:
        """The heads that hold (rule labels h1-h18 in ``LABEL``)."""
        return tuple(h for h, v in zip(ALL_HEADS, self.truth) if v)

    def _why(self, head: str) -> str:
        if self.rulebase is None or self.predicates is None:
            return LABEL.get(head, head)
        p = self.phase_predicates if self.phase_predicates is not None and head in PHASE_HEADS else self.predicates
        conj = self.rulebase.rules[head].fired_clause(p)
        body = " ∧ ".join(_lit(l) for l in conj) if conj else "true"
        return f"{body} ({LABEL.get(head, head)})"

    def as_dict(self) -> dict[str, Any]:
        return {"chosen": self.chosen, "reason": self.reason, "winner_rule": self.winner_rule,
                "removed": {a: {"rule": h, "as": kind, "because": self._why(h)} for a, (h, kind) in self.removed.items()},
                "fired": list(self.fired), "phase": self.phase, "phase_rule": self.phase_rule,
                **({"limit": self.limit} if self.limit else {})}

    def __str__(self) -> str:
        if self.winner_rule:
            head = f"{self.chosen}: {self._why(self.winner_rule)}"
        elif self.reason == "abort":
            head = f"{self.chosen}: lane change aborted"
        else:
            head = f"{self.chosen}: {self.reason}"
        parts = [head]
        for action, (rule, kind) in self.removed.items():
            parts.append(f"{action} removed ({kind}): {self._why(rule)}")
        phase = f"{self.phase}"
        if self.phase_rule:
            phase += f": {self._why(self.phase_rule)}"
        if self.limit:
            phase += f"; capped: {self.limit}"
        parts.append(phase)
        return "; ".join(parts)


@dataclass(frozen=True)
class AccelContext:
    """What a decision fixed for its a_x (``SILPolicy.acceleration``): the phase, whether the
    rear-threat fallback applies, and the target-lane sector a blocked mandatory change merges
    behind (-1: none)."""

    phase: str
    rear_threat: bool
    merge_sector: int
    #: h19 holds: stop at the next signal's line (``SILPolicy.acceleration``).
    signal_stop: bool = False
    #: h21 holds: stop behind the object crossing ahead (``SILPolicy.acceleration``).
    crossing_stop: bool = False


class SILPolicy(Policy):
    """Rule aggregation over a learned rule base (see the module docstring)."""

    name = "sil"

    def __init__(self, rulebase: RuleBase, perception_params: PerceptionParams,
                 longitudinal: LongitudinalParams, lane_end: LaneEndParams | None = None,
                 abort: AbortParams | None = None) -> None:
        self.rules = rulebase
        self.pp = perception_params
        self.lon = longitudinal
        self.lane_end = lane_end or LaneEndParams()
        self.abort = abort or AbortParams()

    @classmethod
    def from_scenario(cls, scenario: Any, rules: str | Path | None = None, rules_bytes: bytes | None = None,
                      **_: Any) -> "SILPolicy":
        """SIL with the rule file ``rules`` (default: the shipped one); ``rules_bytes``: its content
        as read once at the run's start (the file is then not read again)."""
        path = rules or DEFAULT_RULES
        base = RuleBase.load(path) if rules_bytes is None else RuleBase.from_bytes(rules_bytes, path)
        return cls(base, scenario.perception, scenario.longitudinal)

    def _tailgated(self, perception: Perception) -> bool:
        """A vehicle behind in the AV's lane is inside the gap the gap rules demand of a rear
        vehicle (gap_min_m + gap_headway_s v_TV), closing in or not."""
        if not perception.present[BACK]:
            return False
        v_tv = float(perception.speed_mps[BACK])
        return float(perception.gap_m[BACK]) < self.pp.gap_min_m + self.pp.gap_headway_s * v_tv

    def _escape_acceleration(self, perception: Perception, v: float, front_gap_m: float) -> float:
        """a_x, m/s^2, that closes on the leader only down to the gap the gap rules demand of a
        rear vehicle at speed v (gap_min_m + gap_headway_s v): -(v - v_TV)^2 / (2 (D - g)) when
        closing in, the catch-up law when not (or nobody ahead); -inf when already closer than g."""
        catch_up = (self.lon.desired_speed_mps - v) / self.lon.dt_s
        if not perception.present[FRONT]:
            return catch_up
        v_tv = float(perception.speed_mps[FRONT])
        room = front_gap_m - (self.pp.gap_min_m + self.pp.gap_headway_s * v)
        if room <= 0.0:
            return -math.inf
        if v <= v_tv:
            return catch_up
        return -((v - v_tv) ** 2) / (2.0 * room)

    def acceleration(self, perception: Perception, speed_mps: float, ctx: "AccelContext",
                     front_gap_m: float | None = None, travelled_m: float = 0.0) -> tuple[float, str]:
        """a_x, m/s^2, of the decided phase and fallbacks (module docstring) at speed
        ``speed_mps`` and, when given, another front gap (m) than the perception's and
        ``travelled_m`` nearer to the lane end and signal: a controller that integrates a long
        step in sub-steps re-evaluates the same decision along the step. Returns (a_x, the
        fallback that capped it or '')."""
        gap = float(perception.gap_m[FRONT]) if front_gap_m is None else front_gap_m
        a_x = phase_acceleration(ctx.phase, speed_mps, float(perception.speed_mps[FRONT]), gap, self.lon)
        limit = ""
        if ctx.rear_threat:
            # Rear-threat fallback (module docstring): brake no harder than the leader requires.
            a_esc = self._escape_acceleration(perception, speed_mps, gap)
            if a_esc > a_x:
                a_x, limit = a_esc, "follower behind: no braking the leader does not need"
        remaining = perception.lane_remaining_m - travelled_m
        if remaining != math.inf:
            # Lane-end fallback (module docstring): never faster than a stop before the end allows.
            le = self.lane_end
            v_end = math.sqrt(2.0 * le.decel_mps2 * max(remaining - le.stop_margin_m, 0.0))
            a_end = (v_end - speed_mps) / self.lon.dt_s
            if a_end < a_x:
                a_x, limit = a_end, f"lane end in {remaining:.0f} m (v <= {v_end:.1f} m/s)"
        k = ctx.merge_sector
        if k >= 0:
            # Blocked mandatory change: drop behind the target lane's vehicle alongside or ahead.
            v_behind = float(perception.speed_mps[k]) - self.pp.velocity_threshold_mps
            a_merge = (max(v_behind, 0.0) - speed_mps) / self.lon.dt_s
            if a_merge < a_x:
                a_x, limit = a_merge, f"merge behind {perception.vehicle_id(SECTORS[k]) or SECTORS[k]}"
        pp = self.pp
        if ctx.signal_stop:
            # Signal stop (h19): the stopping profile to the line.
            a_sig = self._stop_acceleration(perception.signal_distance_m - travelled_m, pp.signal_stop_margin_m,
                                            pp.signal_decel_mps2, speed_mps)
            if a_sig < a_x:
                state = {"r": "red", "y": "yellow"}.get(perception.signal_state, perception.signal_state)
                a_x, limit = a_sig, f"stop: signal {state} in {perception.signal_distance_m:.0f} m (h19)"
        if ctx.crossing_stop:
            # Crossing stop (h21): the same profile, to crossing_stop_margin_m behind the object
            # (it stands on the road: the AV's travel along the step brings it nearer).
            a_cross = self._stop_acceleration(perception.crossing_gap_m - travelled_m, pp.crossing_stop_margin_m,
                                              pp.crossing_decel_mps2, speed_mps)
            if a_cross < a_x:
                a_x, limit = a_cross, f"stop: object crossing ahead in {perception.crossing_gap_m:.0f} m (h21)"
        return a_x, limit

    def _stop_acceleration(self, distance_m: float, margin_m: float, decel_mps2: float, speed_mps: float) -> float:
        """a_x, m/s^2, of the stopping profile v_stop = sqrt(2 b max(D - m, 0)) at distance D (m):
        (v_stop - v) / dt, so the AV can always stop m before the point (signal line, crossing)."""
        v_stop = math.sqrt(2.0 * decel_mps2 * max(distance_m - margin_m, 0.0))
        return (v_stop - speed_mps) / self.lon.dt_s

    def _truth(self, perception: Perception) -> tuple[np.ndarray, tuple[bool, ...]]:
        """The predicate vector the rules read and every head's value on it (ALL_HEADS order)."""
        p = perception.predicates
        if self.rules.thresholds:
            p = self.rules.vector(perception)
            return p, tuple(self.rules.evaluate(p))
        return p, tuple(self.rules.evaluate(p.tolist()))

    def _rear_threat(self, perception: Perception, truth: Sequence[bool]) -> bool:
        """The follower in the AV's lane makes braking a risk: h5, h17 or h18 holds, or it
        follows inside the gap the gap rules demand (``_tailgated``); the rear-threat fallback."""
        return any(truth[i] for i in _REAR_HEAD_INDEX) or self._tailgated(perception)

    def decide(self, perception: Perception, ego: EgoState) -> Decision:
        p, truth = self._truth(perception)
        rear_threat = self._rear_threat(perception, truth)
        view, phase_p = perception, None
        cut_in_dropped = perception.cut_in is not None and rear_threat
        if perception.cut_in is not None and not rear_threat:
            # A vehicle cutting in is already the leader of the longitudinal phase (h8-h10 and
            # the a_x law read the cut-in view); the lane-change rules read the plain view. Not
            # under a rear threat: braking for a car not yet in the lane would drive the
            # follower into the AV (it is braked for once it is in the lane, the plain view).
            view = perception.cut_in
            phase_p, cut_truth = self._truth(view)
            truth = tuple(cut_truth[i] if i in _PHASE_HEAD_INDEX else t for i, t in enumerate(truth))
        (rlc_fatal, llc_fatal, rlc_risky, llc_risky, lk_risky, llc_better, rlc_better,
         catch_up, follow_up, brake, rlc_gap, llc_gap, rlc_end, llc_end, llc_must, rlc_must,
         lk_gap, too_late, signal_stop, rlc_blocked, crossing_stop) = truth
        removed: dict[str, tuple[str, str]] = {}
        if rlc_fatal:
            removed[RLC] = ("rlc_isFatal", "fatal")
        elif rlc_gap:
            removed[RLC] = ("rlcGap_isFatal", "fatal")
        if llc_fatal:
            removed[LLC] = ("llc_isFatal", "fatal")
        elif llc_gap:
            removed[LLC] = ("llcGap_isFatal", "fatal")
        if too_late and not ego.changing_lanes:
            # h18 forbids beginning a change; it never aborts one (module docstring).
            for a in (RLC, LLC):
                removed.setdefault(a, ("lc_isTooLate", "fatal"))
        risky = {LK: "lk_isRisky" if lk_risky else ("lkGap_isRisky" if lk_gap else None),
                 LLC: "llc_isRisky" if llc_risky else ("llcLaneEnd_isRisky" if llc_end else None),
                 RLC: "rlc_isRisky" if rlc_risky else ("rlcLaneEnd_isRisky" if rlc_end else None)}
        allowed = [a for a in (LK, LLC, RLC) if a not in removed]
        safe = [a for a in allowed if not risky[a]]
        mandatory = LLC if llc_must else (RLC if rlc_must else None)
        if mandatory is not None and mandatory not in removed:
            chosen, reason = mandatory, "mandatory"
            winner = "llc_isMandatory" if mandatory == LLC else "rlc_isMandatory"
            for a in allowed:
                if risky[a] and a != chosen:
                    removed[a] = (risky[a], "risky")
        else:
            for a in allowed:
                if risky[a]:
                    removed[a] = (risky[a], "risky")
            pool, reason = (safe, "") if safe else (allowed, "fallback")
            if LLC in pool and llc_better:
                chosen, winner, reason = LLC, "llc_isBetter", reason or "efficient"
            elif RLC in pool and rlc_better:
                chosen, winner, reason = RLC, "rlc_isBetter", reason or "efficient"
            elif RLC in pool and rlc_blocked:
                chosen, winner, reason = RLC, "rlcBlocked_isBetter", reason or "efficient"
            else:
                winner = None
                chosen = LK if LK in pool else (LLC if LLC in pool else RLC)
                reason = reason or ("default" if chosen == LK else "only safe action")
            if not safe:
                removed.pop(chosen, None)   # the risky fallback that was kept
        abort = False
        if ego.changing_lanes and ego.lane_index == ego.origin_lane:
            # Still in the origin lane: give the change up when the safety rules now remove it
            # (module docstring): always for h1/h2 (a car alongside, no lane); for a gap rule
            # (h11/h12) or a risky rule (not of a mandatory change) only while the AV can still
            # stay in the origin lane and staying there is safe (no h5, h17, h18).
            toward = LLC if ego.target_lane > ego.origin_lane else RLC
            rule, kind = removed.get(toward, (None, None))
            if rule == FATAL[toward]:
                abort = True
            elif kind is not None and abs(ego.lateral_offset_m) <= self.abort.max_offset_m \
                    and not risky[LK] and not too_late:
                abort = kind == "fatal" or toward != mandatory
            if abort:
                reason, winner = "abort", None
                chosen = LK
        if brake:
            phase, phase_rule = BRAKE, "brake"
        elif follow_up:
            phase, phase_rule = FOLLOW_UP, "reachFrontSpeed"
        elif catch_up:
            phase, phase_rule = CATCH_UP, "reachDesiredSpeed"
        else:
            phase, phase_rule = MATCH, None
        merge_sector = -1
        if mandatory is not None and mandatory in removed and chosen != mandatory:
            side, ahead = _MERGE_BEHIND[mandatory]
            merge_sector = side if perception.present[side] else (ahead if perception.present[ahead] else -1)
        ctx = AccelContext(phase, rear_threat, merge_sector, bool(signal_stop), bool(crossing_stop))
        a_x, limit = self.acceleration(view, ego.speed_mps, ctx)
        if cut_in_dropped and not limit:
            limit = "follower behind: no braking for a car not yet in the lane"
        expl = Explanation(chosen=chosen, reason=reason, winner_rule=winner, removed=removed,
                           truth=truth, phase=phase, phase_rule=phase_rule, predicates=p,
                           rulebase=self.rules, limit=limit, accel_context=ctx,
                           phase_predicates=phase_p)
        return Decision(lane_action=chosen, phase=phase, accel_mps2=a_x, abort=abort, explanation=expl,
                        mandatory=reason == "mandatory")
