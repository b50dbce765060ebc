"""Exact monadic learning: the smallest program consistent with every example.

Pure Python over int bitsets (bit i of a literal's mask = example i; bit j of an example's
literal set = literal j), so that ``learn --task`` never imports numpy for exact mode.

Iterative deepening on the program size over prime clauses grown from seed positives
(:func:`learn_exact`) proves optimality (status 'optimal'). When it has not finished within
``ExactParams.deepening_nodes`` search nodes, clause-by-clause covering takes over (every prime
consistent clause by body length + exact set cover, :func:`_covering`) and deepening resumes
as the proof, for ``ExactParams.proof_nodes`` more nodes (or until the caller's timeout). What
is proved is stated in ``stats['limits']`` when the proof does not finish. Budgets count
search nodes, not seconds, so the same task gives the same answer on a loaded machine.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from sil_sumo.logic.cover import CoverClause, SearchTimeout, set_cover

__all__ = ["ExactParams", "EXACT_PARAMS", "learn_exact", "literal_sets"]


@dataclass(frozen=True)
class ExactParams:
    """Search budgets of the exact learner (search nodes: deterministic, unlike seconds)."""

    #: Iterative deepening alone for this many nodes; then clause-by-clause covering.
    deepening_nodes: int = 40_000
    #: Resumed deepening proving a covering answer optimal stops after this many more nodes
    #: (with a caller's timeout: at the timeout instead). Status 'best' and ``limited_by``
    #: say when the proof stops.
    proof_nodes: int = 60_000
    #: Most clauses of one body length enumerated by covering.
    level_cap: int = 150_000


EXACT_PARAMS = ExactParams()


class _PhaseOver(Exception):
    """A phase's node budget ran out (not the caller's timeout)."""


class _Budget:
    """Node counter with a phase limit and the caller's deadline (checked every 1024 nodes)."""

    def __init__(self, deadline: float | None) -> None:
        self.deadline = deadline
        self.nodes = 0
        self.limit: int | None = None

    def phase(self, nodes: int | None) -> None:
        """Allow ``nodes`` more nodes (None: until the deadline)."""
        self.limit = None if nodes is None else self.nodes + nodes

    def check(self) -> None:
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise SearchTimeout
        if self.limit is not None and self.nodes > self.limit:
            raise _PhaseOver

    def check_deadline(self) -> None:
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise SearchTimeout


def _bits(m: int) -> list[int]:
    """Indices of the set bits of m, ascending."""
    out = []
    while m:
        b = m & -m
        out.append(b.bit_length() - 1)
        m ^= b
    return out


def literal_sets(masks: list[int], n_ex: int) -> list[int]:
    """Transpose: for each example i, the int whose bit j says literal j is true on i."""
    if not masks:
        return [0] * n_ex
    fmt = f"0{n_ex}b"
    rows = [format(m, fmt) for m in masks]          # char n_ex-1-i = bit i
    cols = ["".join(t) for t in zip(*rows)]         # cols[n_ex-1-i][j] = bit i of literal j
    return [int(c[::-1], 2) for c in reversed(cols)]


def _covering(lp: list[int], ln: list[int], pos: int, neg: int, max_body: int,
              max_clauses: int, max_literals: int | None, lower: int, ub: int,
              budget: _Budget, params: ExactParams, stats: dict):
    """Every prime consistent clause by body length k = 1, 2, ... (levelwise: a child extends
    an inconsistent parent by a later literal that excludes a further negative), and after
    each level the smallest program over the clauses so far (exact set cover). That program
    is optimal among programs whose clauses have at most k body literals; it is optimal
    outright when its size is ``lower`` (deepening proved nothing smaller exists) or at most
    k + 2 (any longer clause alone is that large). Returns (bodies, size, proved, k reached,
    why it stopped)."""
    n_l = len(lp)
    # a level: parallel lists of bodies (tuples of literal ids), positive and negative masks
    lvl_body: list[tuple[int, ...]] = [(j,) for j in range(n_l)]
    lvl_P, lvl_N = list(lp), list(ln)
    cands: list[CoverClause] = []
    best: tuple[int, list] | None = None
    stop = ""
    k = 0
    try:
        for k in range(1, max_body + 1):
            budget.check_deadline()
            for body, P, N in zip(lvl_body, lvl_P, lvl_N):
                if N or not P:
                    continue
                # prime: dropping any literal must let a negative in
                if all(_and_all(ln, body, x, neg) for x in body):
                    cands.append((1 + k, P, body))
            stats["cover_clauses"] = len(cands)
            if cands:
                r = set_cover(pos, cands, ub if best is None else best[0], max_clauses,
                              max_literals, budget.check_deadline)
                if r is not None:
                    best = r
                    ub = r[0]
            if best is not None and (best[0] <= lower or best[0] <= k + 2):
                return best[1], best[0], True, k, ""
            if best is not None:
                stop = f"covering: clauses with more than {k} body literals not enumerated"
                break
            if k == max_body:
                break
            ex = [i for i, (P, N) in enumerate(zip(lvl_P, lvl_N)) if N and P]
            if not ex:
                break
            n_children = sum(n_l - 1 - lvl_body[i][-1] for i in ex)
            if n_children > 4 * params.level_cap:
                stop = f"pool: {n_children} candidate clauses with {k + 1} body literals " \
                       f"exceed the cap ({params.level_cap})"
                break
            # children: parent x later literal, excluding a further negative, covering a positive
            nb: list[tuple[int, ...]] = []
            nP: list[int] = []
            nN: list[int] = []
            for i in ex:
                body, P, N = lvl_body[i], lvl_P[i], lvl_N[i]
                for x in range(body[-1] + 1, n_l):
                    N2 = N & ln[x]
                    if N2 == N:
                        continue
                    P2 = P & lp[x]
                    if P2:
                        nb.append(body + (x,))
                        nP.append(P2)
                        nN.append(N2)
                if len(nb) > params.level_cap:
                    break
                budget.check_deadline()
            if len(nb) > params.level_cap:
                stop = f"pool: more than {params.level_cap} clauses with {k + 1} body " \
                       f"literals exceed the cap ({params.level_cap})"
                break
            lvl_body, lvl_P, lvl_N = nb, nP, nN
            stats["cover_level_size"] = len(nb)
    except SearchTimeout:
        stop = "timeout"
    if best is None:
        return None, 0, False, k, stop or f"max_body={max_body}"
    return best[1], best[0], False, k, stop


def _and_all(ln: list[int], body: tuple[int, ...], drop: int, neg: int) -> bool:
    """True when the body without literal ``drop`` still covers a negative."""
    m = neg
    for y in body:
        if y != drop:
            m &= ln[y]
    return m != 0


def learn_exact(pos: int, neg: int, n_ex: int, masks: list[int], max_body: int,
                max_clauses: int, max_literals: int | None, deadline: float | None,
                stats: dict, params: ExactParams = EXACT_PARAMS):
    """Smallest consistent program by iterative deepening on its size B = 2, 3, ...

    For size B and positives U still uncovered: either one consistent clause covers all of U
    (its literals are true on every example of U: few candidates; smallest found by iterative
    deepening), or some clause covers the first e in U and leaves at least one more clause
    (>= 2 literals) to the rest. That clause can be shrunk to a *prime* consistent clause (no
    literal removable) still covering e: such clauses use only literals true on e and are the
    minimal hitting sets of D(e, n) = {literals true on e, false on n} over the negatives n
    (enumerated by branching on the most constrained negative, earlier branches' literals
    forbidden). Recurse with budget B - size. The first B with a solution is optimal (proof).

    Returns (bodies as tuples of literal ids or None, size, proved, lower bound); raises
    :class:`SearchTimeout` when the caller's deadline passes before any program is found.
    """
    if not neg:
        return ((),), 1, True, 1.0  # the fact h(S). covers every (positive) example
    n_l = len(masks)
    lp = [m & pos for m in masks]
    ln = [m & neg for m in masks]
    tl = literal_sets(masks, n_ex)          # tl[e]: literals true on example e
    neg_idx = _bits(neg)
    pos_idx = _bits(pos)
    # a consistent program exists iff no positive has every literal that is true on it also
    # true on some negative (the most specific clause of the positive covers the negative)
    checked: set[int] = set()
    for e in pos_idx:
        t = tl[e]
        if t in checked:
            continue
        checked.add(t)
        m = neg
        while t and m:
            b = t & -t
            m &= ln[b.bit_length() - 1]
            t ^= b
        if m:
            n = (m & -m).bit_length() - 1
            stats["inconsistent"] = (e, n)
            return None, 0, True, float("inf")
    # every clause of a smallest program is consistent and covers a positive, so it has at
    # least c_min literals with its head: 2 if one literal excludes every negative, 3 if two
    # do, else at least 4 (longer bodies are not looked for here)
    c_min = 4
    if any(not ln[j] and lp[j] for j in range(n_l)):
        c_min = 2
    elif any(not (ln[i] & ln[j]) and lp[i] & lp[j]
             for i in range(n_l) for j in range(i + 1, n_l)):
        c_min = 3
    stats["clause_size_at_least"] = c_min
    cache: dict[int, tuple[int, list[tuple[int, int, tuple[int, ...]]]]] = {}
    counters = {"cover_nodes": 0}
    budget = _Budget(deadline)
    budget.phase(params.deepening_nodes)

    def clauses_for(e: int, limit: int) -> list[tuple[int, int, tuple[int, ...]]]:
        """Prime consistent clauses covering example e with <= limit body literals, as
        (size, positives covered, literal indices), smallest first."""
        if e in cache and cache[e][0] >= limit:
            return [c for c in cache[e][1] if c[0] - 1 <= limit]
        te = tl[e]
        dsets = [te & ~tl[n] for n in neg_idx]                  # literals excluding n
        if not all(dsets):                                       # e looks like a negative
            cache[e] = (max_body, [])
            return []
        order = sorted(range(len(neg_idx)), key=lambda k: dsets[k].bit_count())
        # negatives renumbered by that order (bit r = the r-th most constrained negative), so
        # that the most constrained negative still covered is the lowest set bit
        d_sorted = [dsets[k] for k in order]
        ranked = [tl[neg_idx[k]] for k in order]
        lnr = literal_sets(ranked, n_l) if ranked else [0] * n_l   # lnr[x]: ranks x is true on
        all_r = (1 << len(order)) - 1
        d_lists: dict[int, list[int]] = {}
        found: dict[tuple[int, ...], tuple[int, int, tuple[int, ...]]] = {}

        def rec(chosen: tuple[int, ...], N: int, forbidden: int) -> None:
            budget.nodes += 1
            if budget.nodes & 1023 == 0:
                budget.check()
            if not N:
                key = tuple(sorted(chosen))
                if key in found:
                    return
                for x in chosen:  # prime: every literal excludes a negative no other does
                    rest = all_r
                    for y in chosen:
                        if y != x:
                            rest &= lnr[y]
                    if not rest:
                        return
                P = pos
                for y in chosen:
                    P &= lp[y]
                found[key] = (1 + len(key), P, key)
                return
            if len(chosen) >= limit:
                return
            k = (N & -N).bit_length() - 1
            lst = d_lists.get(k)
            if lst is None:
                lst = d_lists[k] = _bits(d_sorted[k])
            last = len(chosen) + 1 == limit
            for x in lst:
                if forbidden >> x & 1:
                    continue
                N2 = N & lnr[x]
                if last and N2:
                    forbidden |= 1 << x
                    continue
                rec(chosen + (x,), N2, forbidden)
                forbidden |= 1 << x

        rec((), all_r, 0)
        out = sorted(found.values(), key=lambda c: (c[0], -c[1].bit_count(), c[2]))
        cache[e] = (limit, out)
        return out

    single_cache: dict[tuple[int, int], tuple[int, ...] | None] = {}

    def single_cover(U: int, limit: int) -> tuple[int, ...] | None:
        """A smallest consistent clause covering every positive of U (<= limit literals):
        its literals must all be true on U, which leaves few candidates."""
        key = (U, limit)
        if key in single_cache:
            return single_cache[key]
        cands = [j for j in range(n_l) if lp[j] & U == U]
        best: list[tuple[int, ...] | None] = [None]

        def rec(chosen: tuple[int, ...], N: int, forbidden: int, depth: int) -> bool:
            budget.nodes += 1
            if budget.nodes & 1023 == 0:
                budget.check()
            if not N:
                best[0] = chosen
                return True
            if len(chosen) >= depth:
                return False
            n = (N & -N)
            # branch on the literals (true on U) that exclude the lowest covered negative
            for x in cands:
                if forbidden >> x & 1 or ln[x] & n:
                    continue
                if rec(chosen + (x,), N & ln[x], forbidden, depth):
                    return True
                forbidden |= 1 << x
            return False

        result = None
        for depth in range(min(c_min - 1, limit), limit + 1):  # deepening: first hit smallest
            if rec((), neg, 0, depth):
                result = best[0]
                break
        single_cache[key] = result
        return result

    def solve(U: int, size_left: int, left: int, chosen: list) -> list | None:
        counters["cover_nodes"] += 1
        if not U:
            return chosen
        if left == 0 or size_left < c_min:
            return None
        # finish with one clause covering everything left, if one fits the budget
        last = single_cover(U, min(max_body, size_left - 1))
        if last is not None:
            return chosen + [last]
        if left == 1 or size_left < 2 * c_min:
            return None
        # otherwise some clause covers the first uncovered positive e and leaves >= c_min for
        # the rest: enumerate e's prime clauses with at most size_left - c_min - 1 literals
        e = (U & -U).bit_length() - 1
        for size, P, body in clauses_for(e, min(max_body, size_left - c_min - 1)):
            if size > size_left - c_min:
                break
            if U & ~P == 0:
                continue  # covered everything: single_cover would have found it
            r = solve(U & ~P, size_left - size, left - 1, chosen + [body])
            if r is not None:
                return r
        return None

    def finish_stats() -> None:
        stats["states"] = budget.nodes
        stats["cover_nodes"] = counters["cover_nodes"]
        stats["clauses"] = sum(len(v[1]) for v in cache.values())
        stats["seeds"] = len(cache)

    cap = max_clauses * (1 + max_body)
    if max_literals is not None:
        cap = min(cap, max_literals)
    best = None
    B = 1
    limits: list[str] = stats.setdefault("limits", [])
    try:
        for B in range(2, cap + 1):
            stats["size_at_least"] = B  # proved: no consistent program is smaller
            budget.check()
            best = solve(pos, B, max_clauses, [])
            if best is not None:
                break
    except _PhaseOver:
        # many clauses: clause-by-clause covering, then resumed deepening as the proof
        stats["covering"] = True
        bodies, S, proved, k, why = _covering(lp, ln, pos, neg, max_body, max_clauses,
                                              max_literals, B, cap + 1, budget, params, stats)
        stats["covering_body"] = k
        top = 1
        if bodies is not None and proved:
            finish_stats()
            return tuple(bodies), S, True, float(S)
        if bodies is None and why == f"max_body={max_body}":
            best = None  # every clause within max_body enumerated: no program exists
            top = 0
        budget.phase(None if deadline is not None else params.proof_nodes)
        top = (S if bodies is not None else cap + 1) if top else 0
        try:
            for B in range(B, top):
                stats["size_at_least"] = B
                budget.check()
                best = solve(pos, B, max_clauses, [])
                if best is not None:
                    cost = sum(1 + len(b) for b in best)
                    finish_stats()
                    return tuple(best), cost, True, float(cost)
        except (_PhaseOver, SearchTimeout) as exc:
            finish_stats()
            if bodies is None:
                if why and why != f"max_body={max_body}":
                    limits.append(why)
                if isinstance(exc, _PhaseOver):
                    raise SearchTimeout from None  # reported as the search budget
                raise
            spent = "timeout" if isinstance(exc, SearchTimeout) else \
                f"proof budget ({params.proof_nodes} search nodes)"
            plural = "s" if k != 1 else ""
            limits.append(f"proof: optimal among programs whose clauses have at most {k} "
                          f"body literal{plural} (proved); no consistent program is smaller "
                          f"than {B} (proved); the rest of the proof stopped at the {spent}"
                          + (f"; {why}" if why else ""))
            return tuple(bodies), S, False, float(B)
        if bodies is not None:
            finish_stats()
            return tuple(bodies), S, True, float(S)
    except SearchTimeout:
        finish_stats()
        raise
    if best is None:  # which bound hides the answer (one exists: the examples are consistent)
        stats["size_at_least"] = cap + 1
        other = "max_literals" if max_literals is not None and cap == max_literals \
            else "max_clauses"
        if max_body >= n_l:  # every positive has a consistent clause (its most specific one)
            stats["no_solution_cause"] = other
        else:  # does some positive need a longer clause? (prime clauses of <= max_body)
            budget.phase(params.proof_nodes)
            try:
                short = next(([e] for e in pos_idx if not clauses_for(e, max_body)), [])
                stats["body_bound_excludes"] = short
                stats["no_solution_cause"] = "max_body" if short else other
            except (_PhaseOver, SearchTimeout):
                stats["no_solution_cause"] = f"max_body/{other}"
    finish_stats()
    if best is None:
        return None, 0, True, float("inf")
    cost = sum(1 + len(b) for b in best)
    return tuple(best), cost, True, float(cost)
