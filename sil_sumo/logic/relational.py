"""Relational (non-recursive) rules for Popper tasks whose predicates are not all monadic.

A clause ``h(A,B) :- p(A,C), q(C,B).`` may introduce variables in its body. The language is
Popper's: definite clauses (no negation), body predicates from ``body_pred``, argument
``type``/``direction`` declarations respected, at most ``max_vars`` variables, ``max_body``
body literals and ``max_clauses`` clauses, no singleton variable (every variable occurs at
least twice in the clause), no recursion. The BK is ground once into facts (directly, or by
clingo when it has rules), and a clause's coverage is computed by joining its literals over
those facts, example by example.

Exact mode enumerates every clause by body length (iterative deepening, pruning prefixes that
cover no positive example; a consistent prefix is recorded and not extended) and picks the
smallest program by exact set cover (``cover.set_cover``): optimal within the bounds searched,
which ``limited_by`` names. Noisy mode picks clauses from the same enumeration (consistent or
not) by the MDL code of :class:`sil_sumo.logic.cover.NoisyParams`.
"""
from __future__ import annotations

import time
from typing import Any

from sil_sumo.logic.cover import NOISY_PARAMS, MdlCode, SearchTimeout, set_cover
from sil_sumo.logic.result import LearnResult, RelHypothesis, RelLiteral
from sil_sumo.logic.task import RelTask, TaskError

__all__ = ["RelTask", "RelLiteral", "RelHypothesis", "learn_relational", "evaluate_relational",
           "DEFAULT_MAX_VARS", "DEFAULT_MAX_BODY_REL", "MAX_BINDINGS", "MAX_CLAUSE_NODES"]

#: Popper's defaults are 6 and 6; the body bound is raised level by level while time allows.
DEFAULT_MAX_VARS = 6
DEFAULT_MAX_BODY_REL = 6
#: Variable bindings one clause may hold across all examples (a join larger is cut off and
#: reported); clause prefixes enumerated in one run.
MAX_BINDINGS = 200_000
MAX_CLAUSE_NODES = 300_000

class _Index:
    """Facts of each predicate indexed by the positions bound in a lookup."""

    def __init__(self, facts: dict[str, list[tuple]]) -> None:
        self.facts = facts
        self.idx: dict[tuple[str, tuple[int, ...]], dict[tuple, list[tuple]]] = {}

    def table(self, pred: str, bound: tuple[int, ...]) -> dict[tuple, list[tuple]]:
        """The facts of ``pred`` by the values at positions ``bound`` (built once)."""
        k = (pred, bound)
        d = self.idx.get(k)
        if d is None:
            d = self.idx[k] = {}
            for f in self.facts.get(pred, ()):
                d.setdefault(tuple(f[i] for i in bound), []).append(f)
        return d


def _new_values(facts: list[tuple], args: tuple[int, ...], nv: int) -> list[tuple]:
    """The values each fact gives the literal's new variables (>= nv, introduced in order; a
    repeated new variable, ``p(A,C,C)``, must match), for facts matching the bound ones."""
    out = []
    for f in facts:
        new: list = []
        for i, a in enumerate(args):
            if a < nv:
                continue
            k = a - nv
            if k < len(new):
                if new[k] != f[i]:
                    break
            else:
                new.append(f[i])
        else:
            out.append(tuple(new))
    return out


def _extend(bindings: list[tuple[int, tuple]], lit: RelLiteral, nv: int, index: _Index,
            cap: int) -> list[tuple[int, tuple]] | None:
    """Join: every binding (example, values of variables 0..nv-1) extended by the facts
    matching ``lit`` (new variables >= nv). None when the result would exceed ``cap``
    bindings. The new values depend only on the bound ones, so they are computed once per
    distinct lookup key."""
    args = lit.args
    bound = tuple(i for i, a in enumerate(args) if a < nv)
    bvars = tuple(args[i] for i in bound)
    table = index.table(lit.predicate, bound)
    ext_of: dict[tuple, list[tuple]] = {}
    out: list[tuple[int, tuple]] = []
    seen: set[tuple[int, tuple]] = set()
    one = bvars[0] if len(bvars) == 1 else None
    for ex, vals in bindings:
        key = (vals[one],) if one is not None else tuple([vals[a] for a in bvars])
        ext = ext_of.get(key)
        if ext is None:
            ext = ext_of[key] = _new_values(table.get(key, ()), args, nv)
        for e in ext:
            item = (ex, vals + e)
            if item not in seen:
                seen.add(item)
                out.append(item)
                if len(out) > cap:
                    return None
    return out


def _coverage(bindings: list[tuple[int, tuple]]) -> int:
    m = 0
    for ex, _ in bindings:
        m |= 1 << ex
    return m


def _clause_coverage(task: RelTask, body: tuple[RelLiteral, ...], index: _Index) -> int:
    nv = task.head_arity
    b = [(i, tuple(e)) for i, e in enumerate(task.examples)]
    for lit in body:
        b = _extend(b, lit, nv, index, 10 * MAX_BINDINGS) or []
        nv = max([nv] + [a + 1 for a in lit.args])
    return _coverage(b) & task.all_mask


def evaluate_relational(h: RelHypothesis | None, task: RelTask,
                        labels_pos: int | None = None) -> tuple[int, int, int, int]:
    """(tp, fp, tn, fn) of a relational program on the task's examples."""
    pos = task.pos if labels_pos is None else labels_pos
    neg = task.all_mask & ~pos if labels_pos is not None else task.neg
    cov = 0
    if h is not None:
        index = _Index(task.facts)
        for c in h.clauses:
            cov |= _clause_coverage(task, c, index)
    tp, fp = (cov & pos).bit_count(), (cov & neg).bit_count()
    return tp, fp, neg.bit_count() - fp, pos.bit_count() - tp


def _enumerate(task: RelTask, max_body: int, max_vars: int, deadline: float | None,
               stats: dict, limits: list[str], keep_inconsistent: bool):
    """Clauses by body length: yields after each level k the list of (size, pos mask, neg
    mask, body) of the safe clauses of body length k found (consistent ones only unless
    ``keep_inconsistent``)."""
    index = _Index(task.facts)
    preds = list(task.body.items())
    n_head = task.head_arity
    head_types = task.types.get(task.head)
    start = [(i, tuple(e)) for i, e in enumerate(task.examples)]
    # a prefix: (body, n vars, var types, bindings)
    level = [((), n_head, tuple(head_types) if head_types else (None,) * n_head, start)]
    nodes = 0
    seen_bodies: set[frozenset] = set()
    for k in range(1, max_body + 1):
        out: list[tuple[int, int, int, tuple[RelLiteral, ...]]] = []
        nxt = []
        for body, nv, vtypes, bnd in level:
            for p, ar in preds:
                ptypes = task.types.get(p)
                pdirs = task.directions.get(p)
                for args in _arg_choices(ar, nv, max_vars, vtypes, ptypes, pdirs):
                    nodes += 1
                    if nodes % 256 == 0 and deadline is not None and \
                            time.perf_counter() > deadline:
                        limits.append(f"timeout: clauses with {k} body literals only partly "
                                      f"searched")
                        stats["timed_out"] = True
                        yield k, out
                        return
                    if nodes > MAX_CLAUSE_NODES:
                        limits.append(f"pool: more than {MAX_CLAUSE_NODES} clause prefixes; "
                                      f"clauses with {k} body literals only partly searched")
                        yield k, out
                        return
                    lit = RelLiteral(p, args)
                    if lit in body:
                        continue
                    nb = body + (lit,)
                    key = frozenset(nb)
                    if key in seen_bodies:
                        continue
                    seen_bodies.add(key)
                    b2 = _extend(bnd, lit, nv, index, MAX_BINDINGS)
                    if b2 is None:
                        if not any(x.startswith("bindings") for x in limits):
                            limits.append(f"bindings: a clause joins more than {MAX_BINDINGS} "
                                          f"variable bindings and was not extended")
                        continue
                    cov = _coverage(b2)
                    P, N = cov & task.pos, cov & task.neg
                    if not P and not keep_inconsistent:
                        continue
                    if not cov:
                        continue
                    nv2 = max([nv] + [a + 1 for a in args])
                    vt2 = list(vtypes) + [None] * (nv2 - nv)
                    if ptypes:
                        for a, t in zip(args, ptypes):
                            if vt2[a] is None:
                                vt2[a] = t
                    safe = task.allow_singletons or _safe(nb, n_head)
                    if safe and (keep_inconsistent or not N):
                        out.append((1 + k, P, N, nb))
                    if N or not safe:
                        nxt.append((nb, nv2, tuple(vt2), b2))
        stats["clause_nodes"] = nodes
        yield k, out
        level = nxt
        if not level:
            return


def _arg_choices(ar: int, nv: int, max_vars: int, vtypes, ptypes, pdirs):
    """Argument tuples: existing variables or new ones introduced in order, respecting
    types (a variable keeps the type of its first occurrence) and 'in' directions."""
    def rec(i: int, cur: tuple[int, ...], n: int):
        if i == ar:
            yield cur
            return
        t = ptypes[i] if ptypes and i < len(ptypes) else None
        d = pdirs[i] if pdirs and i < len(pdirs) else None
        for v in range(n):
            vt = vtypes[v] if v < len(vtypes) else None
            if t is not None and vt is not None and vt != t:
                continue
            yield from rec(i + 1, cur + (v,), n)
        if d != "in" and n < max_vars:
            yield from rec(i + 1, cur + (n,), n + 1)

    for args in rec(0, (), nv):
        if any(a < nv for a in args) or nv == 0:  # connected to the clause so far
            yield args


def _safe(body: tuple[RelLiteral, ...], n_head: int) -> bool:
    """No singleton: every variable (head ones included) occurs at least twice."""
    count: dict[int, int] = {i: 1 for i in range(n_head)}
    for l in body:
        for a in l.args:
            count[a] = count.get(a, 0) + 1
    return all(c >= 2 for c in count.values())


def learn_relational(task: RelTask, *, noisy: bool = False, max_body: int | None = None,
                     max_clauses: int | None = None, timeout_s: float | None = None):
    """Learn a relational program (see the module docstring); returns a LearnResult."""

    t0 = time.perf_counter()
    deadline = None if timeout_s is None else t0 + timeout_s
    ub = max_body if max_body is not None else task.max_body
    uc = max_clauses if max_clauses is not None else task.max_clauses
    if (ub is not None and ub < 0) or (uc is not None and uc < 0):
        raise TaskError("max_body and max_clauses must be >= 0")
    mb = ub if ub is not None else DEFAULT_MAX_BODY_REL
    mv = task.max_vars if task.max_vars is not None else DEFAULT_MAX_VARS
    n_pos = task.pos.bit_count()
    mc = uc if uc is not None else max(1, n_pos)
    stats: dict[str, Any] = {"examples": task.n_examples, "bk_engine": task.engine,
                             "relational": True, "max_vars": mv}
    limits: list[str] = []
    status, proved, best = "optimal", False, None
    clauses: list[tuple[int, int, int, tuple]] = []
    k_done = 0

    def check_time() -> None:
        if deadline is not None and time.perf_counter() > deadline:
            raise SearchTimeout

    if noisy:
        code = MdlCode(task.n_examples, n_pos, max(1, sum(task.body.values()) * mv), mb,
                     NOISY_PARAMS.significance_bits)
        for k, out in _enumerate(task, mb, mv, deadline, stats, limits, True):
            clauses.extend(out)
            k_done = k
        sel: list[int] = []

        def bits(sel: list[int]) -> float:
            c = 0
            for j in sel:
                c |= clauses[j][1] | clauses[j][2]
            return code.program(len(sel)) + sum(float(code.clause[clauses[j][0] - 1])
                                                for j in sel) + \
                float(code.data((c & task.pos).bit_count(), (c & task.neg).bit_count()))

        cur = bits(sel)
        while len(sel) < mc:
            cand = [(bits(sel + [j]), j) for j in range(len(clauses)) if j not in sel]
            if not cand:
                break
            c, j = min(cand)
            if c >= cur - 1e-9:
                break
            sel, cur = sel + [j], c
        while True:  # drop clauses that no longer pay
            drops = [(bits([x for x in sel if x != j]), j) for j in sel]
            if not drops or min(drops)[0] >= cur - 1e-9:
                break
            cur, j = min(drops)
            sel = [x for x in sel if x != j]
        best = [clauses[j][3] for j in sel]
        stats["mdl_bits"] = round(cur, 3)
        status = "timeout" if stats.get("timed_out") else "best"
    else:
        try:
            for k, out in _enumerate(task, mb, mv, deadline, stats, limits, False):
                k_done = k
                clauses.extend(out)
                if clauses:
                    r = set_cover(task.pos, [(s, P, b) for s, P, _, b in clauses],
                                   best[0] + 1 if best else 10 ** 9, mc, task.max_literals,
                                   check_time)
                    if r is not None and (best is None or r[0] < best[0]):
                        best = r
                if best is not None and best[0] <= k + 2:
                    proved = True  # any clause longer than k alone is at least this large
                    break
        except SearchTimeout:
            limits.append("timeout: set cover stopped")
            stats["timed_out"] = True
        if best is not None:
            best_size, best = best
            if not proved and not stats.get("timed_out") and not any(
                    x.startswith(("pool", "bindings")) for x in limits):
                proved = k_done >= mb  # every clause within the bounds was enumerated
            if not proved:
                status = "timeout" if stats.get("timed_out") else "best"
                limits.append(f"optimal among programs whose clauses have at most {k_done} "
                              f"body literals (and {mv} variables)")
        else:
            status = "timeout" if stats.get("timed_out") else "no_solution"
            if status == "no_solution":
                limits.append(f"max_body={mb}, max_vars={mv}"
                              f"{'' if ub is not None else ' (defaults)'}: no consistent "
                              f"program within these bounds (or the examples are "
                              f"inconsistent); raise them in bias.pl or try noisy mode")
        if best is not None and proved and (ub is None or task.max_vars is None):
            limits.append(f"optimal within max_vars={mv}"
                          f"{' (default)' if task.max_vars is None else ''}")
    stats["clauses"] = len(clauses)
    stats["body_levels"] = k_done
    hyp = None if best is None else RelHypothesis(
        task.head, task.head_arity, tuple(sorted((tuple(b) for b in best),
                                                 key=lambda c: (len(c), repr(c)))))
    tp, fp, tn, fn = evaluate_relational(hyp, task)
    cost = (hyp.size if hyp else 0) + ((fp + fn) if noisy else 0)
    if noisy and hyp is None:
        cost = n_pos
    return LearnResult(hyp, task.path, noisy, status, proved and status == "optimal", cost,
                       float(cost) if proved else 0.0, tp, fp, tn, fn,
                       time.perf_counter() - t0, mb, mc, stats, list(task.warnings), limits)
