"""Rule bases: Prolog rules over the perception predicates as monadic DNF :class:`Hypothesis`.

Accepts the learner's canonical form (``rlc_isFatal(S) :- right_isBusy(S).``, one clause per
line) and the paper's printed form (``rlc_isFatal:- right_isBusy; not(right_isValid).``, atoms
without arguments, ``;`` and nested negation), so both compile to the same evaluator.
"""
from __future__ import annotations

import time
from itertools import product
from pathlib import Path
from typing import Iterable

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.predicates import ALL_HEADS, PREDICATES
from sil_sumo.logic.prolog import (
    And,
    Atom,
    Clause,
    Cut,
    Formula,
    IfThenElse,
    Literal,
    Not,
    Or,
    Program,
    Var,
    has_cut,
    parse_file,
    parse_program,
)
from sil_sumo.logic.result import Hypothesis

__all__ = ["RuleError", "dnf", "rules_from_program", "load_rule_base", "parse_rules"]

#: A rule's body may expand to at most this many conjunctions (DNF). An AND of n two-way
#: disjunctions has 2**n; 18 of them took > 200 s and gigabytes before this bound.
MAX_CONJUNCTIONS = 4096


class RuleError(SilSumoError):
    """A rule is not a monadic rule over the perception predicates (``file:line:col: ...``)."""


#: Helper rules may nest this deep (``h :- helper1(S).  helper1(S) :- helper2(S). ...``).
MAX_HELPER_DEPTH = 64
#: Steps the expansion of one rule file may take (inlining helpers and the DNF, summed): a
#: helper used twice in each of 23 nested helpers is 2^23 copies; refused, never waited for.
MAX_EXPANSION_STEPS = 2_000_000
#: Wall time the expansion of one rule file may take, s.
MAX_EXPANSION_S = 20.0


class _Budget:
    """The work left for expanding one rule file (steps and a deadline)."""

    def __init__(self) -> None:
        self.steps = 0
        self.deadline = time.monotonic() + MAX_EXPANSION_S

    def tick(self, loc: str, n: int = 1) -> None:
        self.steps += n
        if self.steps > MAX_EXPANSION_STEPS:
            raise RuleError(f"{loc}: expanding the rules takes more than {MAX_EXPANSION_STEPS} steps "
                            f"(helper rules used many times over expand exponentially); simplify them")
        if self.steps & 1023 == 0 and time.monotonic() > self.deadline:
            raise RuleError(f"{loc}: expanding the rules took more than {MAX_EXPANSION_S:g} s; simplify them")


def _where(prog: Program, c: Clause) -> str:
    return f"{prog.filename}:{c.line}:{c.column}"


def dnf(f: Formula, var: str | None, loc: str = "<rule>", budget: _Budget | None = None
        ) -> list[tuple[Literal, ...]]:
    """Disjunctive normal form of a body over one variable (``var``; None = atoms without
    arguments); contradictory conjunctions are dropped, duplicates merged. More than
    ``MAX_CONJUNCTIONS`` conjunctions is a ``RuleError`` (the expansion is exponential), and so
    is work beyond ``budget`` (a shared sub-formula is expanded once)."""
    budget = budget or _Budget()
    #: (id of a sub-formula, sign) -> (that sub-formula, kept alive so its id stays its own; its DNF)
    memo: dict[tuple[int, bool], tuple[Formula, list[tuple[Literal, ...]]]] = {}

    def too_big() -> RuleError:
        return RuleError(f"{loc}: the rule body expands to more than {MAX_CONJUNCTIONS} conjunctions "
                         f"(an AND of many ';' alternatives); split it into helper rules or simplify it")

    def rec(g: Formula, positive: bool) -> list[tuple[Literal, ...]]:
        k = (id(g), positive)
        if k not in memo:
            budget.tick(loc)
            memo[k] = (g, rec1(g, positive))
        return memo[k][1]

    def rec1(g: Formula, positive: bool) -> list[tuple[Literal, ...]]:
        if isinstance(g, Atom):
            if g.arity == 0 or (g.arity == 1 and isinstance(g.args[0], Var)
                                and (var is None or g.args[0].name == var)):
                return [(Literal(g.predicate, positive),)]
            raise RuleError(f"{loc}: {g.predicate}/{g.arity} is not a monadic atom over the "
                            f"head variable")
        if isinstance(g, Cut):   # only reached for a cut that _split_cut did not take apart
            raise RuleError(f"{loc}: a cut '!' inside ';', '->' or not(...) is not supported "
                            f"(a cut is allowed only between the goals of a clause body)")
        if isinstance(g, Not):
            return rec(g.formula, not positive)
        if isinstance(g, IfThenElse):
            expanded = Or((And((g.cond, g.then)), And((Not(g.cond), g.orelse))))
            return rec(expanded, positive)
        if isinstance(g, (And, Or)):
            conj = isinstance(g, And) == positive  # De Morgan
            parts = [rec(x, positive) for x in g.items]
            if conj:
                out: list[tuple[Literal, ...]] = [()]
                for p in parts:
                    if len(out) * len(p) > MAX_CONJUNCTIONS:
                        raise too_big()
                    budget.tick(loc, len(out) * len(p))
                    out = list(dict.fromkeys(a + tuple(x for x in b if x not in a) for a in out for b in p))
                return out
            out = list(dict.fromkeys(c for p in parts for c in p))
            budget.tick(loc, len(out))
            if len(out) > MAX_CONJUNCTIONS:
                raise too_big()
            return out
        raise RuleError(f"{loc}: unsupported goal {g!r}")

    out: list[tuple[Literal, ...]] = []
    kept: set[tuple[Literal, ...]] = set()
    for conj in rec(f, True):
        seen: dict[str, bool] = {}
        ok = True
        for lit in conj:
            if seen.get(lit.predicate, lit.positive) != lit.positive:
                ok = False
                break
            seen[lit.predicate] = lit.positive
        if ok:
            clause = tuple(Literal(p, s) for p, s in seen.items())
            if clause not in kept:
                kept.add(clause)
                out.append(clause)
    return out


def _split_cut(body: Formula, loc: str) -> tuple[Formula, Formula] | None:
    """``(Pre, Post)`` of a clause body ``Pre, !, Post`` (first cut between its goals; later
    ones change nothing once committed); None without a cut. A cut nested in ';', '->' or
    not(...) is a ``RuleError``."""
    items = body.items if isinstance(body, And) else (body,)
    for x in items:
        if not isinstance(x, Cut) and has_cut(x):
            raise RuleError(f"{loc}: a cut '!' inside ';', '->' or not(...) is not supported "
                            f"(a cut is allowed only between the goals of a clause body)")
    cuts = [i for i, x in enumerate(items) if isinstance(x, Cut)]
    if not cuts:
        return None
    i = cuts[0]
    return And(items[:i]), And(tuple(x for x in items[i + 1:] if not isinstance(x, Cut)))


def clauses_formula(bodies: Iterable[Formula], loc: str = "<rule>") -> Formula:
    """Prolog's truth value of a predicate from its clause bodies in file order. Without cuts,
    their disjunction; a clause ``Pre, !, Post`` commits when ``Pre`` holds:
    ``(Pre -> Post ; <the later clauses>)`` (the cut's meaning for ground monadic goals)."""
    f: Formula = Or(())
    for body in reversed(list(bodies)):
        split = _split_cut(body, loc)
        f = Or((body, f)) if split is None else IfThenElse(split[0], split[1], f)
    return f


def _inline(f: Formula, defs: dict[str, list[Clause]], stack: tuple[str, ...], loc: str,
            memo: dict[str, Formula] | None = None, budget: _Budget | None = None) -> Formula:
    """``f`` with every atom of a head defined in the same file replaced by that head's bodies
    (helper predicates such as ``right_isFree(X) :- not(right_isBusy(X)).``). Each helper is
    expanded once (``memo``: shared, so a helper used many times costs once); nesting deeper
    than ``MAX_HELPER_DEPTH`` is a ``RuleError``."""
    memo = {} if memo is None else memo
    budget = budget or _Budget()
    budget.tick(loc)
    if isinstance(f, Atom):
        if f.predicate in defs and f.arity <= 1:
            if f.predicate in stack:
                raise RuleError(f"{loc}: {f.predicate} is defined in terms of itself "
                                f"({' -> '.join((*stack, f.predicate))})")
            if f.predicate not in memo:
                if len(stack) >= MAX_HELPER_DEPTH:
                    raise RuleError(f"{loc}: helper rules nest deeper than {MAX_HELPER_DEPTH} levels "
                                    f"({stack[0]} -> {stack[1] if len(stack) > 1 else ''} -> ... -> "
                                    f"{f.predicate}); flatten them")
                bodies = tuple(_inline(c.body, defs, (*stack, f.predicate), loc, memo, budget)
                               for c in defs[f.predicate])
                used = set().union(*(_body_predicates(c.body) for c in defs[f.predicate])) & set(memo)
                depth = 1 + max((memo_depth(memo, q) for q in used), default=0)
                if depth > MAX_HELPER_DEPTH:
                    raise RuleError(f"{loc}: helper rules nest deeper than {MAX_HELPER_DEPTH} levels "
                                    f"(through {f.predicate}); flatten them")
                memo[f.predicate] = clauses_formula(bodies, loc)
                memo[_DEPTH + f.predicate] = depth   # type: ignore[assignment]
            return memo[f.predicate]
        return f
    if isinstance(f, Not):
        return Not(_inline(f.formula, defs, stack, loc, memo, budget))
    if isinstance(f, (And, Or)):
        return type(f)(tuple(_inline(x, defs, stack, loc, memo, budget) for x in f.items))
    if isinstance(f, IfThenElse):
        return IfThenElse(*(_inline(x, defs, stack, loc, memo, budget) for x in (f.cond, f.then, f.orelse)))
    return f


#: Prefix of the memo entries that hold a helper's nesting depth (an int) beside its formula.
_DEPTH = "\x00depth:"


def memo_depth(memo: dict, name: str) -> int:
    """How deeply the helper ``name`` (already expanded in ``memo``) nests other helpers."""
    return int(memo.get(_DEPTH + name, 0))


def _uses_helpers(f: Formula, defs: dict[str, list[Clause]]) -> bool:
    if isinstance(f, Atom):
        return f.predicate in defs
    if isinstance(f, Not):
        return _uses_helpers(f.formula, defs)
    if isinstance(f, (And, Or)):
        return any(_uses_helpers(x, defs) for x in f.items)
    if isinstance(f, IfThenElse):
        return any(_uses_helpers(x, defs) for x in (f.cond, f.then, f.orelse))
    return False


def _body_predicates(f: Formula) -> set[str]:
    if isinstance(f, Atom):
        return {f.predicate}
    if isinstance(f, Not):
        return _body_predicates(f.formula)
    if isinstance(f, (And, Or)):
        return set().union(*(_body_predicates(x) for x in f.items)) if f.items else set()
    if isinstance(f, IfThenElse):
        return _body_predicates(f.cond) | _body_predicates(f.then) | _body_predicates(f.orelse)
    return set()


def rules_from_program(prog: Program, known: Iterable[str] | None = PREDICATES,
                       heads: Iterable[str] | None = None) -> dict[str, Hypothesis]:
    """Every head's rule as a Hypothesis (clauses in file order); ``known`` checks body names.

    Heads defined in the same file may be used in bodies (they are inlined, so every rule comes
    out over ``known`` predicates only); a head defined in terms of itself is an error.
    ``heads``: the rule heads the reader knows (default: every SIL head, ``ALL_HEADS``, when ``known``
    is the perception predicates, else any); a head that is neither known nor used in another
    rule's body (a misspelt ``rlc_isFatall`` would silently drop a safety rule) is an error.
    """
    names = None if known is None else set(known)
    if heads is None and known is PREDICATES:
        heads = ALL_HEADS
    if heads is not None:
        wanted = set(heads)
        used = set().union(*(_body_predicates(c.body) for c in prog.clauses)) if prog.clauses else set()
        for c in prog.clauses:
            if c.head.predicate not in wanted and c.head.predicate not in used:
                raise RuleError(f"{prog.filename}:{c.line}: unknown rule head {c.head.predicate!r} "
                                f"(known heads: {', '.join(heads)}; a helper must be used in a rule body)")
    defs: dict[str, list[Clause]] = {}
    for c in prog.clauses:
        if names is not None and c.head.predicate in names:
            raise RuleError(f"{_where(prog, c)}: {c.head.predicate} is a perception predicate; "
                            f"a rule base cannot redefine it")
        defs.setdefault(c.head.predicate, []).append(c)
    clauses: dict[str, list[tuple[Literal, ...]]] = {}
    with_cut = {h for h, cs in defs.items() if any(has_cut(c.body) for c in cs)}
    budget = _Budget()
    memo: dict[str, Formula] = {}
    for c in prog.clauses:
        loc = _where(prog, c)
        head = c.head
        if head.predicate in with_cut and head.predicate in clauses:
            continue   # a head with cuts is read once, from all its clauses in order
        if head.arity == 0:
            var = None
        elif head.arity == 1 and isinstance(head.args[0], Var):
            var = head.args[0].name
        else:
            raise RuleError(f"{loc}: rule head {head.predicate}/{head.arity} must be h(S) or h")
        body = c.body
        if head.predicate in with_cut:
            for x in defs[head.predicate]:
                _split_cut(x.body, _where(prog, x))   # a bad cut is named at its own clause
            body = clauses_formula([x.body for x in defs[head.predicate]], loc)
            if len({x.head.args[0].name if x.head.arity == 1 and isinstance(x.head.args[0], Var) else None
                    for x in defs[head.predicate]}) > 1:
                var = None   # the clauses name their variable differently
        if _uses_helpers(body, defs):
            body = _inline(body, defs, (head.predicate,), loc, memo, budget)
            var = None  # inlined helper clauses name their own variable
        conj = dnf(body, var, loc, budget)
        if names is not None:
            for cl in conj:
                for lit in cl:
                    if lit.predicate not in names:
                        raise RuleError(f"{loc}: unknown predicate {lit.predicate!r} (neither a "
                                        f"perception predicate of sil_sumo.core.predicates nor defined here)")
        acc = clauses.setdefault(head.predicate, [])
        acc.extend(x for x in conj if x not in acc)
    return {h: Hypothesis(h, tuple(cs)) for h, cs in clauses.items()}


def parse_rules(text: str, filename: str = "<rules>",
                known: Iterable[str] | None = PREDICATES) -> dict[str, Hypothesis]:
    """Rules from Prolog text (raises PrologSyntaxError or RuleError)."""
    return rules_from_program(parse_program(text, filename), known)


def load_rule_base(path: str | Path, known: Iterable[str] | None = PREDICATES
                   ) -> dict[str, Hypothesis]:
    """Rules from a ``.pl`` file such as ``rules/sil_rules.pl``."""
    return rules_from_program(parse_file(str(path)), known)


def truth_table_equal(a: Hypothesis, b: Hypothesis, scenarios: Iterable[dict[str, bool]]) -> bool:
    """True when both rules have the same truth value on every scenario."""
    return all(a.holds(s) == b.holds(s) for s in scenarios)


def equivalent(a: Hypothesis, b: Hypothesis) -> bool:
    """Logical equivalence over *every* assignment of the predicates the two rules mention."""
    preds = sorted({l.predicate for h in (a, b) for c in h.clauses for l in c})
    if len(preds) > 20:
        raise ValueError("too many predicates for an exhaustive check")
    for bits in product((False, True), repeat=len(preds)):
        s = dict(zip(preds, bits))
        if a.holds(s) != b.holds(s):
            return False
    return True
