"""A Popper task as the learners see it: ``Task`` (monadic, coverage bitsets), ``RelTask``
(relations), their errors, and the readers every part of task loading shares (files, examples)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from sil_sumo.core.errors import SilSumoError
from sil_sumo.logic.prolog import (
    TRUE,
    And,
    Atom,
    IfThenElse,
    Not,
    Or,
    Program,
    Struct,
    Var,
)

#: How the BK is evaluated: our bitset evaluator, clingo, or the first when it can.
BK_ENGINES: tuple[str, ...] = ("auto", "python", "clingo")


class TaskError(SilSumoError):
    """A task folder is invalid (the message names file:line:column where it can)."""


class UnsupportedTaskError(TaskError):
    """A task uses a declaration or construct outside monadic ILP (the message names it)."""


@dataclass
class Task:
    """Examples and the coverage of every candidate body predicate, as int bitsets."""

    path: str
    head: str
    #: Candidate body predicates in bias order (arity 1).
    body: tuple[str, ...]
    #: The example constants in exs.pl order (may repeat).
    constants: tuple[object, ...]
    #: Bit i set when example i is positive / negative.
    pos: int
    neg: int
    #: Bit i set when body predicate p holds for example i's constant.
    coverage: dict[str, int]
    #: Body predicates defined by rules in the BK (not only facts).
    intensional: frozenset[str]
    #: Settings from bias.pl (None when absent).
    max_body: int | None = None
    max_clauses: int | None = None
    max_literals: int | None = None
    engine: str = "python"
    sha256: str = ""
    warnings: list[str] = field(default_factory=list)
    #: Body predicates p whose negation the bias declares: another body predicate q that the
    #: BK defines by the one clause ``q(X) :- not(p(X))`` (``\\+``, a trailing cut allowed).
    negated: frozenset[str] = frozenset()

    @property
    def n_examples(self) -> int:
        return len(self.constants)

    @property
    def all_mask(self) -> int:
        return (1 << len(self.constants)) - 1


@dataclass
class RelTask:
    """A Popper task with relations: examples as argument tuples, the BK as ground facts."""

    path: str
    head: str
    head_arity: int
    #: body predicate -> arity, in bias order
    body: dict[str, int]
    types: dict[str, tuple[str, ...]]
    directions: dict[str, tuple[str, ...]]
    examples: list[tuple]
    pos: int
    neg: int
    facts: dict[str, list[tuple]]
    max_vars: int | None = None
    max_body: int | None = None
    max_clauses: int | None = None
    max_literals: int | None = None
    engine: str = "python"
    sha256: str = ""
    warnings: list[str] = field(default_factory=list)
    allow_singletons: bool = False
    relational: bool = True

    @property
    def n_examples(self) -> int:
        return len(self.examples)

    @property
    def all_mask(self) -> int:
        return (1 << len(self.examples)) - 1

    @property
    def constants(self) -> list[tuple]:
        return self.examples


def read_task_file(path: Path) -> tuple[str, bytes]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise TaskError(f"{path}: file not found (a Popper task folder needs bias.pl, bk.pl "
                        f"and exs.pl)") from None
    except OSError as exc:
        raise TaskError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        return raw.decode("utf-8-sig"), raw
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise TaskError(f"{path}:{line}: not valid UTF-8") from None


def constants_in(t: object, out: set) -> None:
    if isinstance(t, (Atom, Struct)):
        for a in t.args:
            constants_in(a, out)
    elif isinstance(t, (And, Or)):
        for a in t.items:
            constants_in(a, out)
    elif isinstance(t, Not):
        constants_in(t.formula, out)
    elif isinstance(t, IfThenElse):
        constants_in(t.cond, out)
        constants_in(t.then, out)
        constants_in(t.orelse, out)
    elif isinstance(t, (str, int, float)) and not isinstance(t, bool):
        out.add(t)


def read_examples(exs: Program, exs_name: str, head: str, arity: int) -> tuple[list[tuple], int, int]:
    """The examples of ``exs.pl``: their argument tuples in file order and the bitmasks of the
    positive and the negative ones; a clause that is not ``pos(head(c1, ...))`` or
    ``neg(...)`` over constants is an error naming file:line:column."""
    examples: list[tuple] = []
    pos = neg = 0
    for c in exs.clauses:
        loc = f"{exs_name}:{c.line}:{c.column}"
        kind = c.head.predicate
        if kind not in ("pos", "neg") or c.head.arity != 1 or c.body != TRUE:
            raise TaskError(f"{loc}: expected pos(...) or neg(...), found "
                            f"{kind}/{c.head.arity}{' with a body' if c.body != TRUE else ''}")
        ex = c.head.args[0]
        if isinstance(ex, Struct):
            pname, args = ex.functor, ex.args
        elif isinstance(ex, str):
            pname, args = ex, ()
        else:
            raise TaskError(f"{loc}: an example must be an atom such as {head}(s1)")
        if pname != head or len(args) != arity:
            raise TaskError(f"{loc}: example over undeclared predicate {pname}/{len(args)} "
                            f"(bias.pl declares head_pred({head},{arity}))")
        for a in args:
            if not isinstance(a, (str, int)) or isinstance(a, bool):
                raise TaskError(f"{loc}: example {head}(...) must be over a constant, not "
                                f"{'a variable' if isinstance(a, Var) else 'a compound term'}")
        bit = 1 << len(examples)
        examples.append(tuple(args))
        if kind == "pos":
            pos |= bit
        else:
            neg |= bit
    return examples, pos, neg
