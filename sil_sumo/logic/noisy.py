"""Noisy monadic learning: the shortest two-part code (MDL, :class:`NoisyParams`).

A clause pool grown level by level over body length with a beam (numpy, vectorised over the
pool: tens of thousands of clauses), then a beam search over programs and local search by
add/remove/replace moves, minimising the code length with a significance margin per clause. ``cost`` reports Popper's
``size + fp + fn`` for comparison; the code length is ``stats['mdl_bits']``. Status 'best'
(not proved); the lower bound reported is only the trivial one.
"""
from __future__ import annotations

import time
from typing import Any

from sil_sumo.logic.cover import NOISY_PARAMS, MdlCode, NoisyParams
from sil_sumo.logic.prolog import Literal
from sil_sumo.logic.task import Task

__all__ = ["learn_noisy", "MAX_WIDENED_CHILDREN", "NOISY_STARTS"]


class _LazyNumpy:
    """numpy on first use (0.15 s to import): exact learning and start-up never pay for it."""

    def __getattr__(self, name: str):
        import numpy  # noqa: PLC0415  # lazy: numpy takes 0.1-0.15 s; only noisy mode needs it

        globals()["np"] = numpy
        return getattr(numpy, name)


np: Any = _LazyNumpy()


class _VecCode:
    """:class:`MdlCode` vectorised over numpy arrays of counts (same tables, same bits)."""

    def __init__(self, code: MdlCode) -> None:
        self.scalar = code
        self.n_ex, self.n_pos = code.n_ex, code.n_pos
        self.lf = np.array(code.lf)
        self.log2 = np.array(code.log2)
        self.clause = np.array(code.clause)

    def region(self, n, e):
        """Bits for the labels of n examples of which e contradict the prediction."""
        n = np.asarray(n, dtype=np.int64)
        e = np.asarray(e, dtype=np.int64)
        half = n // 2
        lf = self.lf
        ok = 1.0 + self.log2[half + 1] + lf[n] - lf[e] - lf[n - e]
        return np.where(e <= half, ok, 1.0 + n)

    def data(self, tp, fp):
        """Bits for all labels when the program covers tp positives and fp negatives."""
        tp = np.asarray(tp, dtype=np.int64)
        fp = np.asarray(fp, dtype=np.int64)
        return self.region(tp + fp, fp) + self.region(self.n_ex - tp - fp, self.n_pos - tp)

    def program(self, n_clauses: int) -> float:
        return self.scalar.program(n_clauses)


#: Widening the noisy beam (a timeout leaves time) stops before a level would hold more
#: children than this (memory: 2 x 8 bytes x words per example block each).
MAX_WIDENED_CHILDREN = 400_000
#: Local-search starts besides the empty program: the best single clauses.
NOISY_STARTS = 4
#: Width of the beam search over programs, and how many of its shortest programs start a
#: local search.
NOISY_BEAM = 8
NOISY_BEAM_STARTS = 2


def _words(mask: int, n_words: int) -> np.ndarray:
    return np.frombuffer(mask.to_bytes(n_words * 8, "little"), dtype="<u8")


def _popc(a: np.ndarray) -> np.ndarray:
    return np.bitwise_count(a).sum(axis=-1, dtype=np.int64)


def _row_hash(P: np.ndarray, N: np.ndarray, mul: np.ndarray) -> np.ndarray:
    """A 64-bit hash per row of (P, N) words (multiply-add with odd constants, wrapping)."""
    w = P.shape[1]
    with np.errstate(over="ignore"):
        a = (P * mul[:w]).sum(axis=1, dtype=np.uint64)
        b = (N * mul[w:]).sum(axis=1, dtype=np.uint64)
        return a ^ (b * np.uint64(0x9E3779B97F4A7C15)) ^ (a >> np.uint64(29))


def learn_noisy(task: Task, lits: list[Literal], masks: list[int], max_body: int,
                max_clauses: int, max_literals: int | None, deadline: float | None, stats: dict,
                pool_deadline: float | None = None, params: NoisyParams = NOISY_PARAMS):
    """MDL search (see :class:`NoisyParams`): a clause pool grown level by level over body
    length with numpy (beam-limited: the limit is reported in ``stats['limits']``), then
    a beam search over programs and add/remove/replace moves minimising the code length
    (from the empty program, the best single clauses and the beam's best). Returns the
    program, Popper's cost size + fp + fn, whether that cost is proved minimal, and a lower
    bound on it (valid only when the pool is complete)."""
    pos, neg = task.pos, task.neg
    n_pos, n_ex = pos.bit_count(), task.n_examples
    n_words = (n_ex + 63) // 64
    pos_w, neg_w = _words(pos, n_words), _words(neg, n_words)
    code = _VecCode(MdlCode(n_ex, n_pos, len(lits), max_body, params.significance_bits))
    limits: list[str] = stats.setdefault("limits", [])
    LP = np.stack([_words(m & pos, n_words) for m in masks]) if masks else \
        np.zeros((0, n_words), dtype="<u8")
    LN = np.stack([_words(m & neg, n_words) for m in masks]) if masks else LP
    # pool rows: P, N words; body = (parent row, literal) chains
    pool_P = [pos_w[None, :]]
    pool_N = [neg_w[None, :]]
    parent = [np.array([-1])]
    lit_of = [np.array([-1])]
    level_P, level_N = pos_w[None, :], neg_w[None, :]
    level_rows = np.array([0])
    n_rows = 1
    hmul = np.random.default_rng(0).integers(1, 2 ** 63, size=2 * n_words,
                                             dtype=np.uint64) | np.uint64(1)
    seen_arr = _row_hash(pos_w[None, :], neg_w[None, :], hmul)
    states = 0
    for k in range(1, max_body + 1):
        if not len(level_P) or not len(lits):
            break
        if pool_deadline is not None and time.perf_counter() > pool_deadline:
            limits.append(f"timeout: clauses with more than {k - 1} body literals not searched")
            stats["timed_out"] = True
            break
        cP = (level_P[:, None, :] & LP[None, :, :]).reshape(-1, n_words)
        cN = (level_N[:, None, :] & LN[None, :, :]).reshape(-1, n_words)
        par = np.repeat(level_rows, len(lits))
        lit = np.tile(np.arange(len(lits)), len(level_P))
        tp, fp = _popc(cP), _popc(cN)
        fp_parent = np.repeat(_popc(level_N), len(lits))
        keep = (tp >= 1 + k) & (fp < fp_parent)
        states += len(cP)
        cP, cN, par, lit, tp, fp = cP[keep], cN[keep], par[keep], lit[keep], tp[keep], fp[keep]
        # distinct coverage (first occurrence; rows compared by a 64-bit hash, collisions
        # ~n^2 / 2^64) and not seen at a smaller body length
        h = _row_hash(cP, cN, hmul)
        _, first = np.unique(h, return_index=True)
        first.sort()
        idx = first[~np.isin(h[first], seen_arr)]
        if not len(idx):
            break
        cP, cN, par, lit, tp, fp = cP[idx], cN[idx], par[idx], lit[idx], tp[idx], fp[idx]
        gain = code.data(0, 0) - code.data(tp, fp) - code.clause[k]
        order = np.argsort(-gain, kind="stable")
        if len(order) > params.pool_per_level:
            limits.append(f"pool: kept the {params.pool_per_level} most compressing of "
                          f"{len(order)} clauses with {k} body literals")
            order = order[:params.pool_per_level]
        cP, cN, par, lit = cP[order], cN[order], par[order], lit[order]
        tp, fp = tp[order], fp[order]
        seen_arr = np.concatenate([seen_arr, h[idx][order]])
        rows = np.arange(n_rows, n_rows + len(cP))
        n_rows += len(cP)
        pool_P.append(cP)
        pool_N.append(cN)
        parent.append(par)
        lit_of.append(lit)
        # expand: clauses that still cover a negative and can still pay for a literal more
        ex = np.flatnonzero((fp > 0) & (tp >= 2 + k))
        if len(ex) > params.beam_width and k < max_body:
            limits.append(f"beam: specialised the {params.beam_width} most compressing of "
                          f"{len(ex)} clauses with {k} body literals")
            ex = ex[:params.beam_width]
        level_P, level_N, level_rows = cP[ex], cN[ex], rows[ex]
    PW = np.concatenate(pool_P)
    NW = np.concatenate(pool_N)
    par_all = np.concatenate(parent)
    lit_all = np.concatenate(lit_of)

    def body_of(r: int) -> tuple[int, ...]:
        out = []
        while r > 0:
            out.append(int(lit_all[r]))
            r = int(par_all[r])
        return tuple(sorted(out))

    bodies_len = np.zeros(len(PW), dtype=np.int64)
    for r in range(1, len(PW)):
        bodies_len[r] = bodies_len[par_all[r]] + 1
    size = 1 + bodies_len
    cbits = code.clause[bodies_len]
    cbits[0] = 1.0  # the fact h(S). is the default label, not chosen from the language
    stats["states"] = states
    stats["clauses"] = int(len(PW))

    def bits_of(sel: list[int]) -> float:
        if not sel:
            return code.program(0) + float(code.data(0, 0))
        C = np.bitwise_or.reduce(PW[sel] | NW[sel], axis=0)
        return code.program(len(sel)) + float(cbits[sel].sum()) + \
            float(code.data(_popc(C & pos_w), _popc(C & neg_w)))

    def add_costs(sel: list[int]) -> np.ndarray:
        """Code length of sel plus each pool clause (inf where not allowed)."""
        if sel:
            C = np.bitwise_or.reduce(PW[sel] | NW[sel], axis=0)
            notc = ~C
            tp0, fp0 = int(_popc(C & pos_w)), int(_popc(C & neg_w))
            base = float(cbits[sel].sum())
        else:
            notc = np.full(n_words, np.uint64(0xFFFFFFFFFFFFFFFF))
            tp0 = fp0 = 0
            base = 0.0
        tp1, fp1 = tp0 + _popc(PW & notc), fp0 + _popc(NW & notc)
        tot = code.program(len(sel) + 1) + base + cbits + code.data(tp1, fp1)
        # a program covering every example is the fact in disguise (compared at the end)
        tot = np.where(tp1 + fp1 >= n_pos + task.neg.bit_count(), np.inf, tot)
        if max_literals is not None:
            lits_used = (int(size[sel].sum()) if sel else 0) + size
            tot = np.where(lits_used <= max_literals, tot, np.inf)
        tot[0] = np.inf  # the fact is compared on its own at the end (it absorbs any clause)
        return tot

    def best_add(sel: list[int]) -> tuple[float, int]:
        tot = add_costs(sel)
        j = int(np.argmin(tot))
        return float(tot[j]), j

    def beam_programs(width: int) -> list[tuple[float, list[int]]]:
        """Beam search over programs: from the empty one, each of the ``width`` shortest
        programs so far extended by each of its ``width`` best clauses; the shortest
        programs met, shortest first (greedy addition is the width-1 case)."""
        beam: list[tuple[float, tuple[int, ...]]] = [(bits_of([]), ())]
        met: dict[tuple[int, ...], float] = {}
        best_c, stale = beam[0][0], 0
        while beam and stale < 2:
            if deadline is not None and time.perf_counter() > deadline:
                stats["timed_out"] = True
                break
            cand: dict[tuple[int, ...], float] = {}
            for _, sel in beam:
                if len(sel) >= max_clauses:
                    continue
                tot = add_costs(list(sel))
                top = np.argpartition(tot, width)[:width] if len(tot) > width else \
                    np.arange(len(tot))
                for j in top.tolist():
                    if np.isfinite(tot[j]) and j not in sel:
                        key = tuple(sorted(sel + (j,)))
                        if key not in met:
                            cand[key] = float(tot[j])
            beam = sorted((c, k) for k, c in cand.items())[:width]
            met.update((k, c) for c, k in beam)
            stale = 0 if beam and beam[0][0] < best_c - 1e-9 else stale + 1
            best_c = min([best_c] + [c for c, _ in beam])
        return sorted((c, list(k)) for k, c in met.items())[:width]

    def improve(sel: list[int], force: bool = False) -> tuple[list[int], float]:
        cur = bits_of(sel)
        moves = 0
        while True:
            if deadline is not None and time.perf_counter() > deadline and \
                    not (force and moves < 2 * max(1, min(max_clauses, 8))):
                stats["timed_out"] = True
                return sel, cur
            cand: list[tuple[float, list[int]]] = []
            if len(sel) < max_clauses:
                c, j = best_add(sel)
                if j not in sel:
                    cand.append((c, sel + [j]))
            for i in range(len(sel)):
                rest = sel[:i] + sel[i + 1:]
                cand.append((bits_of(rest), rest))
                c, j = best_add(rest)
                if j not in rest:
                    cand.append((c, rest + [j]))
            if not cand:
                return sel, cur
            c, new = min(cand, key=lambda t: t[0])
            if c >= cur - 1e-9:
                stats["moves"] = stats.get("moves", 0) + moves
                return sel, cur
            sel, cur = new, c
            moves += 1

    single = code.program(1) + cbits + code.data(_popc(PW), _popc(NW))
    single[0] = np.inf
    starts = [[]] + [[int(j)] for j in np.argsort(single, kind="stable")[:NOISY_STARTS]
                     if len(PW) > j > 0]
    # the shortest programs of a beam search over programs (several clauses chosen together
    # escape the local minima of one-clause moves)
    starts += [sel for _, sel in beam_programs(NOISY_BEAM)[:NOISY_BEAM_STARTS]]
    best_sel, best_bits = [], bits_of([])
    for n_start, st in enumerate(starts):
        if n_start and deadline is not None and time.perf_counter() > deadline:
            stats["timed_out"] = True
            break
        sel, c = improve(list(st), force=n_start == 0)
        if c < best_bits - 1e-9 or (abs(c - best_bits) <= 1e-9 and len(sel) < len(best_sel)):
            best_sel, best_bits = sel, c
    if bits_of([0]) < best_bits - 1e-9:  # the fact: every example predicted true
        best_sel, best_bits = [0], bits_of([0])
    if best_sel:
        C = np.bitwise_or.reduce(PW[best_sel] | NW[best_sel], axis=0)
        tp_b, fp_b = int(_popc(C & pos_w)), int(_popc(C & neg_w))
    else:
        tp_b = fp_b = 0
    cost = int(size[best_sel].sum()) + fp_b + (n_pos - tp_b) if best_sel else n_pos
    stats["mdl_bits"] = round(best_bits, 3)
    stats["mdl_bits_empty"] = round(bits_of([]), 3)
    stats["pool_words"] = n_words
    if len(best_sel) >= max_clauses and max_clauses < n_pos:
        limits.append(f"max_clauses={max_clauses}: the program uses every clause allowed")
    if any(bodies_len[j] >= max_body for j in best_sel):
        limits.append(f"max_body={max_body}: a clause uses every body literal allowed")
    lower = min(float(cost), 2.0) if n_pos else 0.0
    body = tuple(body_of(j) for j in best_sel)
    return body, int(cost), False, lower
