"""What a learner returns: monadic and relational programs and the :class:`LearnResult` report.

The bottom of the learner's modules (it imports only :mod:`sil_sumo.logic.prolog`): the rule
base reader, the task generator and both learners share these types without importing the
search itself.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Union

from sil_sumo.logic.prolog import Literal, format_rule

__all__ = ["Hypothesis", "RelLiteral", "RelHypothesis", "LearnResult", "VARIABLE_NAMES"]

#: Variable names of relational clauses by index (0 = A, ...).
VARIABLE_NAMES = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"


@dataclass(frozen=True)
class Hypothesis:
    """A learned monadic program: ``clauses[i]`` is the conjunction of clause i's body."""

    head: str
    clauses: tuple[tuple[Literal, ...], ...]

    @property
    def size(self) -> int:
        """Popper's size: literals including one head per clause."""
        return sum(1 + len(c) for c in self.clauses)

    def to_prolog(self, var: str = "S") -> str:
        """One clause per line, e.g. ``rlc_isFatal(S) :- right_isBusy(S).``."""
        return format_rule(self.head, self.clauses, var)

    def holds(self, values: dict[str, bool]) -> bool:
        """Truth value on one scenario given as predicate -> bool (missing = false)."""
        return any(all(values.get(l.predicate, False) == l.positive for l in c)
                   for c in self.clauses)


@dataclass(frozen=True, order=True)
class RelLiteral:
    """``predicate(args)`` over variable indices (0 = A, ...)."""

    predicate: str
    args: tuple[int, ...]

    def text(self) -> str:
        return f"{self.predicate}({','.join(VARIABLE_NAMES[a] for a in self.args)})"


@dataclass(frozen=True)
class RelHypothesis:
    """A relational program: each clause a tuple of body literals; head variables 0..n-1."""

    head: str
    head_arity: int
    clauses: tuple[tuple[RelLiteral, ...], ...]

    @property
    def size(self) -> int:
        """Popper's size: literals including one head per clause."""
        return sum(1 + len(c) for c in self.clauses)

    def to_prolog(self, var: str = "") -> str:
        head = f"{self.head}({','.join(VARIABLE_NAMES[i] for i in range(self.head_arity))})"
        return "\n".join(head + (" :- " + ", ".join(l.text() for l in c) if c else "") + "."
                         for c in self.clauses)


@dataclass
class LearnResult:
    """A learned program with its confusion counts on the task's (possibly noisy) labels."""

    hypothesis: Union[Hypothesis, RelHypothesis, None]
    task: str
    noisy: bool
    #: 'optimal' (proved), 'timeout' (best found when time ran out), 'best' (noisy: not
    #: proved), 'no_solution' (no consistent program: ``limited_by`` says whether a bound or
    #: the examples themselves are the cause).
    status: str
    optimal: bool
    #: Size (exact mode) or description length size + fp + fn (noisy mode).
    cost: int
    lower_bound: float
    tp: int
    fp: int
    tn: int
    fn: int
    time_s: float
    max_body: int
    max_clauses: int
    stats: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    #: Which bound (max_body, max_clauses, max_literals, pool, beam, timeout) may hide a
    #: better or the only answer, one sentence each; empty when none did.
    limited_by: list[str] = field(default_factory=list)

    @property
    def precision(self) -> float:
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else 0.0

    @property
    def recall(self) -> float:
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else 0.0

    @property
    def accuracy(self) -> float:
        n = self.tp + self.fp + self.tn + self.fn
        return (self.tp + self.tn) / n if n else 0.0

    @property
    def paper_accuracy(self) -> float:
        """The paper's 'accuracy': the mean of precision and recall."""
        return (self.precision + self.recall) / 2

    def to_prolog(self) -> str:
        return self.hypothesis.to_prolog() if self.hypothesis else ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task, "head": self.hypothesis.head if self.hypothesis else None,
            "program": self.to_prolog().splitlines(), "status": self.status,
            "optimal": self.optimal, "noisy": self.noisy, "cost": self.cost,
            "size": self.hypothesis.size if self.hypothesis else 0,
            "lower_bound": self.lower_bound, "tp": self.tp, "fp": self.fp, "tn": self.tn,
            "fn": self.fn, "precision": round(self.precision, 6), "recall": round(self.recall, 6),
            "accuracy": round(self.accuracy, 6), "time_s": round(self.time_s, 6),
            "max_body": self.max_body, "max_clauses": self.max_clauses,
            "limited_by": self.limited_by, "stats": self.stats, "warnings": self.warnings,
        }
