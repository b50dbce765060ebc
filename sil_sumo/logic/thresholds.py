"""Biases built from data, not written: learned numeric thresholds, a relevance filter,
and the best-F-score objective for rare labels.

* ``learn_thresholds``: per numeric feature (``sil_sumo.core.features``), the cut points with the
  largest information gain about the label, searched among the *boundary points* (midpoints
  between consecutive distinct values whose examples disagree: Fayyad & Irani 1992 show the
  entropy-optimal cut lies on one), as Popper's numerical extensions choose constants from the
  examples. Each becomes a predicate ``<feature>_lt_<value>`` with its declared negation
  ``<feature>_ge_<value>``; values are rounded to ``ThresholdParams.grid`` of their unit.
* ``relevance_filter``: the candidate predicates (catalogue + thresholds) whose mutual information
  with the label is significant: the G-test statistic 2 N I (I in nats) against chi^2 with one
  degree of freedom at ``alpha`` / (number of candidates) (Bonferroni), best ``max_keep`` by MI.
* ``learn_fscore``: the DNF within a size bound (``max_body`` literals per clause, ``max_clauses``)
  with the best F_beta on the training examples (beam search over clauses enumerated exactly up
  to ``max_body``), for labels too rare for MDL to pay for a rule; status 'best' (not proved).
"""
from __future__ import annotations

import math
import time
from bisect import bisect_left
from dataclasses import dataclass
from typing import Sequence

from sil_sumo.core.features import FEATURE_INDEX, FEATURES, Threshold, parse_threshold
from sil_sumo.core.predicates import PREDICATES
from sil_sumo.logic.ilp import _literals, evaluate
from sil_sumo.logic.knowledge import _derived
from sil_sumo.logic.prolog import Literal
from sil_sumo.logic.result import Hypothesis, LearnResult
from sil_sumo.logic.task import Task


@dataclass(frozen=True)
class ThresholdParams:
    """How thresholds are learned and candidates filtered."""

    #: Cut points kept per feature (the best by information gain, distinct after rounding).
    cuts_per_feature: int = 2
    #: Rounding grid per unit: 0.5 m, 0.1 m/s, 0.1 s (readable thresholds; the gain is computed
    #: at the rounded value).
    grid_m: float = 0.5
    grid_mps: float = 0.1
    grid_s: float = 0.1
    #: Significance of the relevance G-test (before the Bonferroni division).
    alpha: float = 0.05
    #: At most this many candidate predicates reach the learner (best mutual information first).
    max_keep: int = 24
    #: A threshold predicate must hold on at least this fraction of the examples, and fail on as
    #: many (a cut beyond every example but a handful is an outlier test, not a rule).
    min_support: float = 0.01


@dataclass(frozen=True)
class FScoreParams:
    """The best-F-score objective (``learn_fscore``)."""

    #: F_beta: beta < 1 weighs precision more, > 1 recall (1 = F1).
    beta: float = 1.0
    max_body: int = 3
    max_clauses: int = 3
    #: Clauses kept for the program search (best single-clause F_beta first), and beam width.
    pool: int = 400
    beam: int = 12
    #: A clause must cover at least this many positive training examples.
    min_pos: int = 5
    #: If set, a clause enters the program search only when the Wilson 95 % lower bound of its
    #: training precision reaches it (for safety heads: a clause that calls a state 'safe' must
    #: be right with high confidence, not on average).
    min_precision_lb: float | None = None
    #: A negative example in ``learn_fscore``'s ``severe`` set counts this many false positives
    #: when a program covers it (cost-sensitive F_beta: calling a collision 'safe' costs more
    #: than calling a hard-braking neighbour 'safe'); 1 = every error alike.
    severe_cost: float = 1.0


# ------------------------------------------------------------------------- information
def entropy_bits(pos: int, n: int) -> float:
    """Binary entropy of ``pos`` positives among ``n``, bits."""
    if n == 0 or pos in (0, n):
        return 0.0
    p = pos / n
    return -(p * math.log2(p) + (1 - p) * math.log2(1 - p))


def mutual_information_bits(x: Sequence[bool], y: Sequence[bool]) -> float:
    """I(X; Y) of two boolean sequences, bits."""
    n = len(y)
    if n == 0:
        return 0.0
    n1 = sum(1 for v in x if v)
    p1 = sum(1 for a, b in zip(x, y) if a and b)
    pt = sum(1 for v in y if v)
    return entropy_bits(pt, n) - (n1 / n) * entropy_bits(p1, n1) \
        - ((n - n1) / n) * entropy_bits(pt - p1, n - n1)


def _chi2_1_critical(p: float) -> float:
    """Upper critical value of chi^2 with 1 degree of freedom at tail probability p
    (= z^2 for the two-sided normal quantile; bisection on erfc, no scipy)."""
    lo, hi = 0.0, 40.0
    for _ in range(80):
        mid = (lo + hi) / 2
        if math.erfc(math.sqrt(mid / 2)) > p:
            lo = mid
        else:
            hi = mid
    return hi


def _grid(feature: str, p: ThresholdParams) -> float:
    return p.grid_m if feature.endswith("_m") else p.grid_mps if feature.endswith("_mps") else p.grid_s


def _gain(h0: float, n: int, pos: int, below_n: float, below_pos: float) -> float:
    """Information gain of a cut, bits: h0 minus the weighted entropy of the two sides."""
    return h0 - (below_n / n) * entropy_bits(int(below_pos), int(below_n)) \
        - ((n - below_n) / n) * entropy_bits(int(pos - below_pos), int(n - below_n))


def learn_thresholds(values: Sequence[Sequence[float]], labels: Sequence[bool],
                     params: ThresholdParams = ThresholdParams(),
                     features: Sequence[str] = FEATURES) -> list[tuple[Threshold, float]]:
    """(threshold, information gain in bits) per feature, ``cuts_per_feature`` best boundary
    points each, as ``lt`` predicates (their negation is ``ge``). ``values[i][j]``: example i,
    feature j."""
    n = len(labels)
    total_pos = sum(labels)
    out: list[tuple[Threshold, float]] = []
    if n == 0 or total_pos in (0, n):
        return out
    h0 = entropy_bits(total_pos, n)
    min_n = max(1, math.ceil(params.min_support * n))
    for j, feat in enumerate(features):
        grid = _grid(feat, params)
        pairs = sorted((float(v[j]), bool(y)) for v, y in zip(values, labels))
        # distinct values with their positive and total counts
        distinct: list[list[float]] = []
        for x, y in pairs:
            if distinct and distinct[-1][0] == x:
                distinct[-1][1] += y
                distinct[-1][2] += 1
            else:
                distinct.append([x, float(y), 1.0])
        points: list[tuple[float, float, float, float]] = []   # (midpoint, gain, n below, pos below)
        below_pos = below_n = 0.0
        for a, b in zip(distinct, distinct[1:]):
            below_pos += a[1]
            below_n += a[2]
            frac_a, frac_b = a[1] / a[2], b[1] / b[2]
            if frac_a == frac_b and frac_a in (0.0, 1.0):
                continue   # not a boundary point
            if below_n < min_n or n - below_n < min_n:
                continue
            points.append(((a[0] + b[0]) / 2, _gain(h0, n, total_pos, below_n, below_pos),
                           below_n, below_pos))
        # the peaks of the gain curve (a cut next to the best one adds nothing), best first
        peaks = [p for i, p in enumerate(points)
                 if (i == 0 or p[1] >= points[i - 1][1]) and (i + 1 == len(points) or p[1] >= points[i + 1][1])]
        chosen: dict[float, float] = {}
        xs = [x for x, _ in pairs]
        for mid, _g, _bn, _bp in sorted(peaks, key=lambda t: (-t[1], t[0])):
            cut = round(round(mid / grid) * grid, 6)
            if cut in chosen:
                continue
            k = bisect_left(xs, cut)          # examples below the rounded cut
            kp = sum(1 for _x, y in pairs[:k] if y)
            if k < min_n or n - k < min_n:
                continue
            chosen[cut] = _gain(h0, n, total_pos, k, kp)
            if len(chosen) == params.cuts_per_feature:
                break
        out.extend((Threshold(feat, "lt", c), g) for c, g in chosen.items())
    return out


def relevance_filter(columns: dict[str, Sequence[bool]], labels: Sequence[bool],
                     params: ThresholdParams = ThresholdParams()) -> list[tuple[str, float]]:
    """(name, MI bits) of the candidates whose association with the label is significant
    (module docstring), best ``max_keep`` by MI; constant columns are dropped."""
    n = len(labels)
    if n == 0:
        return []
    crit = _chi2_1_critical(params.alpha / max(1, len(columns)))
    kept = []
    for name, col in columns.items():
        k = sum(1 for v in col if v)
        if k in (0, n):
            continue
        mi = mutual_information_bits(col, labels)
        if 2.0 * n * mi * math.log(2) > crit:
            kept.append((name, mi))
    kept.sort(key=lambda t: (-t[1], t[0]))
    return kept[: params.max_keep]


# ------------------------------------------------------------------------- F-score objective
def scores(pred: Sequence[bool], truth: Sequence[bool]) -> dict[str, float]:
    """Confusion counts, precision, recall, F1 and accuracy of predictions against labels
    (precision / recall 0 when nothing is predicted / nothing is positive)."""
    tp = sum(1 for p, t in zip(pred, truth) if p and t)
    fp = sum(1 for p, t in zip(pred, truth) if p and not t)
    fn = sum(1 for p, t in zip(pred, truth) if t and not p)
    tn = len(truth) - tp - fp - fn
    prec = tp / (tp + fp) if tp + fp else 0.0
    rec = tp / (tp + fn) if tp + fn else 0.0
    return {"tp": tp, "fp": fp, "tn": tn, "fn": fn, "precision": prec, "recall": rec,
            "f1": f_beta(tp, fp, fn, 1.0), "accuracy": (tp + tn) / len(truth) if truth else 0.0}


def f_beta(tp: int, fp: float, fn: int, beta: float) -> float:
    """F_beta of a confusion count (0 when nothing is predicted or nothing is positive)."""
    b2 = beta * beta
    den = (1 + b2) * tp + b2 * fn + fp
    return (1 + b2) * tp / den if den else 0.0


def wilson_lower(k: int, n: int, z: float = 1.96) -> float:
    """Wilson score lower bound of a proportion k / n (95 % with z = 1.96)."""
    if n == 0:
        return 0.0
    p = k / n
    den = 1 + z * z / n
    centre = p + z * z / (2 * n)
    return (centre - z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))) / den


def learn_fscore(task: Task, params: FScoreParams = FScoreParams(),
                 negation: bool = True, timeout_s: float | None = None, severe: int = 0) -> LearnResult:
    """The program with the best training F_beta within the size bound (module docstring).
    Literals: the task's body predicates and, where the bias declares it, their negations.
    ``severe``: bit i set when negative example i is a costly error (``FScoreParams.severe_cost``)."""
    t0 = time.perf_counter()
    deadline = None if timeout_s is None else t0 + timeout_s
    lits, masks, _ = _literals(task, "declared" if negation else "none")
    allm, pos = task.all_mask, task.pos
    n_pos = pos.bit_count()
    beta = params.beta
    severe &= allm & ~pos
    extra = params.severe_cost - 1.0

    def score(cov: int) -> float:
        tp = (cov & pos).bit_count()
        return f_beta(tp, cov.bit_count() - tp + extra * (cov & severe).bit_count(), n_pos - tp, beta)

    # every clause up to max_body literals (no predicate twice), pruned by positive support
    clauses: list[tuple[float, tuple[int, ...], int]] = []
    frontier: list[tuple[tuple[int, ...], int]] = [((), allm)]
    timed_out = False
    for _depth in range(params.max_body):
        nxt = []
        for body, cov in frontier:
            start = body[-1] + 1 if body else 0
            for j in range(start, len(lits)):
                if any(lits[i].predicate == lits[j].predicate for i in body):
                    continue
                c = cov & masks[j]
                if (c & pos).bit_count() < params.min_pos or c == cov:
                    continue
                nb = body + (j,)
                clauses.append((score(c), nb, c))
                nxt.append((nb, c))
            if deadline is not None and time.perf_counter() > deadline:
                timed_out = True
                break
        frontier = nxt
        if timed_out:
            break
    if params.min_precision_lb is not None:
        clauses = [c for c in clauses
                   if wilson_lower((c[2] & pos).bit_count(), c[2].bit_count()) >= params.min_precision_lb]
    clauses.sort(key=lambda t: (-t[0], len(t[1]), t[1]))
    pool = clauses[: params.pool]
    # beam search over programs (sets of clauses), best F_beta, then fewer literals
    beam: list[tuple[float, int, tuple[int, ...], int]] = [(0.0, 0, (), 0)]
    best = beam[0]
    for _k in range(params.max_clauses):
        cand: dict[tuple[int, ...], tuple[float, int, tuple[int, ...], int]] = {}
        for _s, size, prog, cov in beam:
            for ci, (_cs, body, c) in enumerate(pool):
                if prog and ci <= prog[-1]:
                    continue
                nc = cov | c
                if nc == cov:
                    continue
                key = prog + (ci,)
                cand[key] = (score(nc), size + 1 + len(body), key, nc)
        if not cand:
            break
        beam = sorted(cand.values(), key=lambda t: (-t[0], t[1]))[: params.beam]
        if (beam[0][0], -beam[0][1]) > (best[0], -best[1]):
            best = beam[0]
    bodies = sorted((tuple(sorted(pool[ci][1])) for ci in best[2]), key=lambda b: (len(b), b))
    hyp = Hypothesis(task.head, tuple(tuple(lits[j] for j in b) for b in bodies))
    tp, fp, tn, fn = evaluate(hyp, task)
    limited = [f"best F_{beta:g} within max_body={params.max_body}, max_clauses="
               f"{params.max_clauses} (beam {params.beam} over the {len(pool)} best of "
               f"{len(clauses)} clauses; not proved optimal)"]
    if timed_out:
        limited.append(f"clause enumeration stopped at the timeout ({timeout_s:g} s)")
    stats = {"objective": f"f{beta:g}", "f_beta": round(best[0], 4), "clauses_enumerated":
             len(clauses), "distinct_literals": len(lits), "examples": task.n_examples,
             "literals": 2 * len(task.body)}
    return LearnResult(hyp, task.path, True, "best", False, hyp.size + fp + fn, 0.0, tp, fp, tn, fn,
                       time.perf_counter() - t0, params.max_body, params.max_clauses, stats, [],
                       limited)


def hypothesis_literals(h: Hypothesis | None) -> list[Literal]:
    """Every literal of a program (for listing the thresholds it chose)."""
    return [] if h is None else [l for c in h.clauses for l in c]


# ------------------------------------------------------------------------- tasks with learned biases
@dataclass
class BuiltBias:
    """What ``build_task`` chose: the candidate predicates kept (with their MI, bits) and the
    thresholds among them."""

    kept: list[tuple[str, float]]
    thresholds: dict[str, Threshold]
    n_candidates: int

    def describe(self, names: Sequence[str]) -> list[str]:
        """``name = feature < value unit`` for each threshold predicate among ``names``."""
        out = []
        for n in dict.fromkeys(names):
            t = self.thresholds.get(n)
            if t is None:
                base = next((k for k, v in self.thresholds.items() if v.negation.name == n), None)
                t = self.thresholds[base].negation if base else None
            if t is not None:
                out.append(f"{n} = {t.describe()}")
        return out


def build_task(head: str, samples: Sequence[dict[str, bool]], values: Sequence[Sequence[float]],
               labels: Sequence[bool], source: str, params: ThresholdParams = ThresholdParams(),
               ) -> tuple[dict[str, str], BuiltBias]:
    """A Popper task (bias.pl, bk.pl, exs.pl) whose body predicates are built from the data:
    the catalogue's boolean predicates and learned thresholds, kept by the relevance filter.
    Each kept predicate with a negation (the catalogue's derived ones, ``_ge_`` for a threshold)
    is declared with it. ``samples``: predicate dicts; ``values``: ``FEATURES`` vectors."""
    cuts = learn_thresholds(values, labels, params)
    thresholds = {t.name: t for t, _ in cuts}
    columns: dict[str, list[bool]] = {}
    if samples:
        for name in samples[0]:
            columns[name] = [bool(s[name]) for s in samples]
    fidx = {f: j for j, f in enumerate(FEATURES)}
    for name, t in thresholds.items():
        j = fidx[t.feature]
        columns[name] = [t.holds(float(v[j])) for v in values]
    kept = relevance_filter(columns, labels, params)
    names = [n for n, _ in kept]
    neg: dict[str, str] = {}
    for n in names:
        if n in thresholds:
            neg[n] = thresholds[n].negation.name
        else:
            d = _derived(n)
            if d:
                neg[n] = d[0]
    bias = [f"% {head} from {source}: {len(labels)} states, labels from simulated outcomes or "
            f"records; body predicates built by sil_sumo.logic.thresholds (relevance filter: "
            f"{len(kept)} of {len(columns)} candidates).",
            f"head_pred({head},1)."]
    for n, mi in kept:
        t = thresholds.get(n)
        bias.append(f"body_pred({n},1).  % MI {mi:.4f} bits" + (f"; {t.describe()}" if t else ""))
    bias.extend(f"body_pred({d},1)." for d in neg.values())
    bk = [f"% {len(labels)} states (d0..d{len(labels) - 1}); facts of the kept predicates.",
          ":- style_check(-discontiguous).",
          ":- dynamic " + ", ".join(f"{n}/1" for n in names) + "." if names else "% no predicate kept"]
    exs = [f"% {head}: {sum(labels)} positive, {len(labels) - sum(labels)} negative."]
    for i, y in enumerate(labels):
        bk.append(f"state(d{i}).")
        bk.extend(f"{n}(d{i})." for n in names if columns[n][i])
        exs.append(f"{'pos' if y else 'neg'}({head}(d{i})).")
    bk.append("% Negations (negation as failure).")
    bk.extend(f"{d}(X):-not({n}(X)),!." for n, d in neg.items())
    files = {"bias.pl": "\n".join(bias) + "\n", "bk.pl": "\n".join(bk) + "\n",
             "exs.pl": "\n".join(exs) + "\n"}
    return files, BuiltBias(kept, {n: thresholds[n] for n in names if n in thresholds},
                            len(columns))


_DERIVED_BASE: dict[str, str] = {}


def literal_value(name: str, sample: dict[str, bool], features: Sequence[float]) -> bool:
    """Value of a body predicate on one state: a catalogue predicate, a catalogue derived
    negation (``right_isFree``), or a threshold predicate over ``features`` (``FEATURES``)."""
    if name in sample:
        return bool(sample[name])
    t = parse_threshold(name)
    if t is not None:
        return t.holds(float(features[FEATURE_INDEX[t.feature]]))
    if not _DERIVED_BASE:
        _DERIVED_BASE.update({d[0]: d[1] for d in map(_derived, PREDICATES) if d})
    base = _DERIVED_BASE.get(name)
    if base is None:
        raise KeyError(f"unknown body predicate {name!r}")
    return not sample[base]


def holds_on(h: Hypothesis | None, sample: dict[str, bool], features: Sequence[float]) -> bool:
    """A learned program (catalogue and threshold predicates) on one state."""
    if h is None:
        return False
    return any(all(literal_value(l.predicate, sample, features) == l.positive for l in conj)
               for conj in h.clauses)
