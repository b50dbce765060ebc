"""Search pieces shared by the monadic and the relational learner: exact set cover over
clauses, the two-part (MDL) code of the noisy mode, and the timeout signal.

Pure Python over int bitsets (bit i = example i), so that exact learning never needs numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

__all__ = ["SearchTimeout", "set_cover", "MdlCode", "NoisyParams", "NOISY_PARAMS"]


class SearchTimeout(Exception):
    """The caller's time limit ran out (caught by the learner, reported as status 'timeout')."""


#: A clause for set cover: (size = 1 + body literals, positives covered, body as literal ids).
CoverClause = tuple[int, int, tuple]


def set_cover(pos: int, cands: list[CoverClause], ub: int, max_clauses: int,
              max_literals: int | None, check_time: Callable[[], None]
              ) -> tuple[int, list] | None:
    """Smallest total size of clauses (size, positives covered, body) covering ``pos``,
    below ``ub``; branch and bound on the positive with the fewest covering clauses, with a
    lower bound from positives no single clause covers together."""
    by_mask: dict[int, tuple[int, int, tuple[int, ...]]] = {}
    for c in cands:
        if c[1] and (c[1] not in by_mask or c[0] < by_mask[c[1]][0]):
            by_mask[c[1]] = c
    cl = sorted(by_mask.values(), key=lambda c: (c[0], -c[1].bit_count(), c[2]))
    # drop clauses dominated by a no-larger clause covering a superset
    kept: list[tuple[int, int, tuple[int, ...]]] = []
    for c in cl:
        if not any(k[0] <= c[0] and c[1] & k[1] == c[1] for k in kept):
            kept.append(c)
    # positives covered by the same clauses are interchangeable: one element each
    sig: dict[int, list[int]] = {}
    m = pos
    while m:
        b = m & -m
        e = b.bit_length() - 1
        m ^= b
        sig[e] = [i for i, c in enumerate(kept) if c[1] >> e & 1]
        if not sig[e]:
            return None  # a positive no candidate covers
    elem: dict[tuple[int, ...], int] = {}
    for e, lst in sig.items():
        elem.setdefault(tuple(lst), len(elem))
    masks = [0] * len(kept)
    for lst, x in elem.items():
        for i in lst:
            masks[i] |= 1 << x
    kept = [(c[0], masks[i], c[2]) for i, c in enumerate(kept)]
    covers: dict[int, list[int]] = {x: list(lst) for lst, x in elem.items()}
    U0 = (1 << len(elem)) - 1
    cap = ub if max_literals is None else min(ub, max_literals + 1)
    best: list = [cap, None]
    union_of = {e: 0 for e in covers}
    for e, lst in covers.items():
        u = 0
        for i in lst:
            u |= kept[i][1]
        union_of[e] = u
    minsize = {e: min(kept[i][0] for i in lst) for e, lst in covers.items()}
    nodes = [0]

    def lower(U: int) -> tuple[int, int]:
        """(bound, most constrained positive) for covering U."""
        lb, R, pick, fewest = 0, 0, -1, 1 << 30
        m = U
        while m:
            b = m & -m
            e = b.bit_length() - 1
            m ^= b
            n = len(covers[e])
            if n < fewest:
                fewest, pick = n, e
            if not R >> e & 1:
                lb += minsize[e]
                R |= union_of[e]
        return lb, pick

    def rec(U: int, cost: int, chosen: list[int], left: int) -> None:
        nodes[0] += 1
        if nodes[0] % 256 == 0:
            check_time()
        if not U:
            if cost < best[0]:
                best[0], best[1] = cost, list(chosen)
            return
        if left == 0:
            return
        lb, e = lower(U)
        if cost + lb >= best[0]:
            return
        for i in covers[e]:
            c = kept[i]
            if cost + c[0] >= best[0]:
                continue
            chosen.append(i)
            rec(U & ~c[1], cost + c[0], chosen, left - 1)
            chosen.pop()

    rec(U0, 0, [], max_clauses)
    if best[1] is None:
        return None
    return best[0], [kept[i][2] for i in best[1]]


@dataclass(frozen=True)
class NoisyParams:
    """The noisy (MDL) learner's objective and search limits.

    The objective is a two-part code length in bits: the program (each clause: its length
    and which literals, uniform over the language) plus the labels given the program (per
    region, predicted true / predicted false, the number of exceptions and which ones).
    Every clause must in addition shorten the code by ``significance_bits``, so that by the
    no-hypercompression inequality a clause that only fits noise is kept with probability
    about ``2 ** -significance_bits`` (see docs/learner.md for what this does and does not
    guarantee).
    """

    #: Extra bits each clause must save; 4.32 bits = a 5 % chance level (-log2 0.05).
    significance_bits: float = 4.32
    #: Clauses of each body length kept for specialisation (ranked by compression alone).
    beam_width: int = 400
    #: Clauses of each body length kept as candidates for programs (ranked likewise).
    pool_per_level: int = 8000


NOISY_PARAMS = NoisyParams()


class MdlCode:
    """Code lengths in bits (:class:`NoisyParams`): labels given a program, and clauses.

    ``lf[n]`` = log2(n!) and ``log2[n]`` = log2(n) are tables (the vectorised noisy search
    indexes the same tables, so both learners compute identical code lengths).
    """

    def __init__(self, n_ex: int, n_pos: int, n_lits: int, max_body: int, sig_bits: float):
        self.n_ex, self.n_pos = n_ex, n_pos
        top = max(n_ex, n_lits, max_body) + 2
        self.log2 = [0.0] + [math.log2(i) for i in range(1, top + 1)]
        lf, acc = [0.0], 0.0
        for i in range(1, top):
            acc += self.log2[i]
            lf.append(acc)
        self.lf = lf
        # clause with k body literals: its length (uniform in 0..max_body) and which
        # literals (uniform over the k-subsets of the language), plus the significance margin
        head = self.log2[max_body + 1]
        self.clause = [head + (lf[n_lits] - lf[min(k, n_lits)] - lf[max(n_lits - k, 0)])
                       + sig_bits for k in range(max_body + 1)]

    def region(self, n: int, e: int) -> float:
        """Bits for the labels of n examples of which e contradict the prediction: a flag,
        then (e <= n/2) the count and which ones, else every label verbatim."""
        half = n // 2
        if e <= half:
            lf = self.lf
            return 1.0 + self.log2[half + 1] + lf[n] - lf[e] - lf[n - e]
        return 1.0 + n

    def data(self, tp: int, fp: int) -> float:
        """Bits for all labels when the program covers tp positives and fp negatives."""
        return self.region(tp + fp, fp) + self.region(self.n_ex - tp - fp, self.n_pos - tp)

    def program(self, n_clauses: int) -> float:
        """Bits for the clause count (uniform up to n_pos) minus their order (a set)."""
        return self.log2[self.n_pos + 1] - self.lf[n_clauses]
