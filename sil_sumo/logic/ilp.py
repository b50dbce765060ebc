"""Our ILP learner for Popper tasks: optimal DNF programs over BK coverage bitsets.

A monadic program is a disjunction of clauses ``head(S) :- l1(S), ..., lk(S).`` whose literals
are body predicates or (where the bias declares it, see ``NEGATION_MODES``) their negations.
Its *size* counts literals as Popper does: each clause is ``1 + k`` (head included). Tasks with
relations (any predicate of arity > 1) go to :mod:`sil_sumo.logic.relational`. Two modes:

* exact (default, :mod:`sil_sumo.logic.exact`, pure Python): the smallest program consistent
  with every example; iterative deepening proves optimality (status 'optimal'), covering with
  exact set cover takes over for many clauses, and what is proved is stated in ``limited_by``
  when the proof does not finish (status 'best').
* noisy (:mod:`sil_sumo.logic.noisy`, numpy): the shortest two-part code (MDL,
  :class:`NoisyParams`) with a significance margin per clause; status 'best' (not proved).

Every bound that may hide an answer (max_body, max_clauses, max_literals, pool, beam, time) is
named in ``LearnResult.limited_by`` (docs/learner.md).

Module order (no cycles): prolog -> result, cover -> task -> exact, noisy, relational -> ilp.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from sil_sumo.logic.cover import NOISY_PARAMS, NoisyParams, SearchTimeout
from sil_sumo.logic.exact import EXACT_PARAMS, ExactParams, learn_exact
from sil_sumo.logic.noisy import MAX_WIDENED_CHILDREN, learn_noisy
from sil_sumo.logic.prolog import Literal
from sil_sumo.logic.relational import evaluate_relational, learn_relational
from sil_sumo.logic.result import Hypothesis, LearnResult
from sil_sumo.logic.task import Task, TaskError, load_task

__all__ = ["Hypothesis", "LearnResult", "learn", "learn_task", "evaluate", "Literal",
           "NoisyParams", "NOISY_PARAMS", "ExactParams", "EXACT_PARAMS", "NEGATION_MODES",
           "DEFAULT_NOISY_MAX_BODY"]

#: Exact mode needs no clause or body bound: iterative deepening on the program size is
#: complete and stops at the first (smallest) consistent program, so bounds from bias.pl or
#: the caller are honoured but never defaulted. Noisy mode's default body bound (its clause
#: pool grows level by level); its clause count is bounded only by the code length.
DEFAULT_NOISY_MAX_BODY = 5
#: How ``not(p)`` literals enter the language: 'declared' only for p whose negation the bias
#: declares (a body predicate the BK defines as ``q(X) :- not(p(X))``, as the SIL tasks do),
#: 'all' for every body predicate, 'none' never (Popper's definite programs), 'auto' =
#: 'declared' when the bias declares any negation, else 'all' (with a warning).
NEGATION_MODES: tuple[str, ...] = ("auto", "declared", "all", "none")


# ------------------------------------------------------------------------------ literals
def _literals(task: Task, negation: str = "auto") -> tuple[list[Literal], list[int], int]:
    """Candidate literals, one per distinct coverage (ties: facts-only predicate, positive,
    bias order), dropping those true everywhere or on no positive example. ``not(p)`` only as
    ``negation`` allows (see NEGATION_MODES)."""
    allm, pos = task.all_mask, task.pos
    if negation not in NEGATION_MODES:
        raise ValueError(f"negation must be one of {NEGATION_MODES}")
    if negation == "auto":
        negation = "declared" if task.negated else "all"
    negatable = set(task.body) if negation == "all" else \
        set(task.negated) if negation == "declared" else set()
    cands = []
    for i, p in enumerate(task.body):
        m = task.coverage.get(p, 0)
        rank = 1 if p in task.intensional else 0
        cands.append(((rank, 0, i), Literal(p, True), m))
        if p in negatable:
            cands.append(((rank, 1, i), Literal(p, False), allm & ~m))
    cands.sort(key=lambda t: t[0])
    seen: set[int] = set()
    lits, masks = [], []
    for _, lit, m in cands:
        if m == allm or not (m & pos) or m in seen:
            continue
        seen.add(m)
        lits.append(lit)
        masks.append(m)
    return lits, masks, len(task.body) + len(negatable)


def evaluate(h: Hypothesis | None, task: Task, labels_pos: int | None = None) -> tuple[int, int, int, int]:
    """(tp, fp, tn, fn) of a hypothesis on the task's examples (or on other positive labels)."""
    if getattr(task, "relational", False):
        return evaluate_relational(h, task, labels_pos)
    pos = task.pos if labels_pos is None else labels_pos
    neg = task.all_mask & ~pos if labels_pos is not None else task.neg
    cov = _coverage(h, task)
    tp = (cov & pos).bit_count()
    fp = (cov & neg).bit_count()
    return tp, fp, neg.bit_count() - fp, pos.bit_count() - tp


def _coverage(h: Hypothesis | None, task: Task) -> int:
    if h is None:
        return 0
    allm = task.all_mask
    cov = 0
    for conj in h.clauses:
        m = allm
        for l in conj:
            c = task.coverage.get(l.predicate, 0)
            m &= c if l.positive else ~c
        cov |= m
    return cov & allm


# ------------------------------------------------------------------------------ entry
def learn(task: Task, *, noisy: bool = False, max_body: int | None = None,
          max_clauses: int | None = None, timeout_s: float | None = None,
          negation: str = "auto", noisy_params: NoisyParams = NOISY_PARAMS) -> LearnResult:
    """Learn a program for a loaded task (see the module docstring).

    Bounds given here or in bias.pl are honoured; when they (or the time limit, or the noisy
    pool) may hide the answer, ``limited_by`` names which one. Exact mode has no default
    bounds (size-ordered search is complete); noisy mode widens its pool while time allows.
    """
    t0 = time.perf_counter()
    if getattr(task, "relational", False):
        return learn_relational(task, noisy=noisy, max_body=max_body, max_clauses=max_clauses,
                                timeout_s=timeout_s)
    ub = max_body if max_body is not None else task.max_body
    uc = max_clauses if max_clauses is not None else task.max_clauses
    src_b = "argument" if max_body is not None else "bias.pl"
    src_c = "argument" if max_clauses is not None else "bias.pl"
    if (ub is not None and ub < 0) or (uc is not None and uc < 0):
        raise TaskError("max_body and max_clauses must be >= 0")
    deadline = None if timeout_s is None else t0 + timeout_s
    pool_deadline = None if timeout_s is None else t0 + 0.6 * timeout_s
    lits, masks, n_lang = _literals(task, negation)
    n_pos = task.pos.bit_count()
    mb = ub if ub is not None else DEFAULT_NOISY_MAX_BODY if noisy else len(lits)
    mc = uc if uc is not None else max(1, n_pos)
    warnings = list(task.warnings)
    if negation == "auto" and not task.negated and task.body:
        warnings.append("the bias declares no negated body predicate: not(p) is allowed for "
                        "every body predicate (a larger language than Popper's definite "
                        "programs; negation 'none' restricts it)")
    stats: dict[str, Any] = {"literals": 2 * len(task.body), "language_literals": n_lang,
                             "distinct_literals": len(lits), "examples": task.n_examples,
                             "bk_engine": task.engine,
                             "bounds": {"max_body": ub, "max_clauses": uc}}
    limited: list[str] = []
    status = "optimal"
    try:
        if noisy:
            body, cost, proved, lower = learn_noisy(task, lits, masks, mb, mc, task.max_literals,
                                                    deadline, stats, pool_deadline, noisy_params)
            widen = noisy_params
            while deadline is not None and any(x.startswith(("beam", "pool"))
                                               for x in stats["limits"]):
                spent = time.perf_counter() - t0
                if t0 + 4 * spent > deadline or \
                        4 * widen.beam_width * max(1, len(lits)) > MAX_WIDENED_CHILDREN:
                    break
                widen = NoisyParams(widen.significance_bits, 4 * widen.beam_width,
                                    4 * widen.pool_per_level)
                st2: dict[str, Any] = dict(stats, limits=[])
                res2 = learn_noisy(task, lits, masks, mb, mc, task.max_literals, deadline, st2,
                                   pool_deadline, widen)
                if st2.get("timed_out"):
                    break
                if st2["mdl_bits"] <= stats["mdl_bits"]:
                    body, cost, proved, lower = res2
                    stats = st2
                stats["widened_beam"] = widen.beam_width
                stats["limits"] = st2["limits"]
            limited = list(stats.get("limits", []))
            status = "timeout" if stats.get("timed_out") else "best"
            proved = False
        else:
            body, cost, proved, lower = learn_exact(task.pos, task.neg, task.n_examples, masks,
                                                    mb, mc, task.max_literals, deadline, stats)
            limited = list(stats.get("limits", []))
            if body is not None and not proved:
                status = "best"
            if body is None:
                status = "no_solution"
                if "inconsistent" in stats:
                    e, n = stats["inconsistent"]
                    limited.append(
                        f"examples: positive #{e + 1} ({task.constants[e]}) and negative "
                        f"#{n + 1} ({task.constants[n]}) in exs.pl order agree on every "
                        f"literal of the language, so no consistent program exists (try "
                        f"noisy mode{', or negation all' if negation != 'all' else ''})")
                else:
                    vals = {"max_body": (mb, src_b), "max_clauses": (mc, src_c),
                            "max_literals": (task.max_literals, "bias.pl")}
                    cause = " or ".join(f"{c}={vals[c][0]} (from the {vals[c][1]})"
                                        for c in stats["no_solution_cause"].split("/"))
                    limited.append(f"{cause}: a consistent program exists only beyond this "
                                   f"bound")
    except SearchTimeout:
        body, cost, proved, status = None, 0, False, "timeout"
        lower = float(stats.get("size_at_least", 0))
        found = f"no consistent program of size < {stats.get('size_at_least', 0)} (proved)"
        if timeout_s is not None:
            limited.append(f"timeout after {timeout_s:g} s: {found}; a larger one was not "
                           f"reached")
        else:
            limited.append(f"search budget: {found}; deepening, covering ("
                           f"{'; '.join(stats.get('limits', [])) or 'clauses up to the pool cap'})"
                           f" and {EXACT_PARAMS.proof_nodes} nodes of resumed deepening found none — "
                           f"pass a timeout to search longer, or use noisy mode if labels may "
                           f"be wrong")
    if body is not None:  # canonical order: shorter clauses first, then literal order
        body = sorted((tuple(sorted(c)) for c in body), key=lambda c: (len(c), c))
    hyp = None if body is None else Hypothesis(
        task.head, tuple(tuple(lits[j] for j in clause) for clause in body))
    tp, fp, tn, fn = evaluate(hyp, task)
    elapsed = time.perf_counter() - t0
    return LearnResult(hyp, task.path, noisy, status, proved and status == "optimal",
                       cost, lower, tp, fp, tn, fn, elapsed, mb, mc, stats, warnings, limited)


def learn_task(folder: str | Path, *, noisy: bool = False, max_body: int | None = None,
               max_clauses: int | None = None, timeout_s: float | None = None,
               engine: str = "auto", allow_unknown_constants: bool = False,
               negation: str = "auto") -> LearnResult:
    """Load a Popper task folder and learn; ``time_s`` includes reading and BK evaluation.

    Args:
        folder: a folder with ``bias.pl``, ``bk.pl`` and ``exs.pl`` (a bad one is a ``TaskError``
            naming file:line:column).
        noisy: minimise errors + size (Popper's ``--noisy``) instead of an exact cover.
        max_body, max_clauses: bounds on literals per clause and clauses (None: the bias's, else
            the defaults).
        timeout_s: wall-clock budget for loading and search, s (None: no limit).
        engine: how the BK is evaluated, one of ``task.BK_ENGINES``.
        allow_unknown_constants: accept example constants the BK never mentions.
        negation: which ``not(p)`` literals may appear, one of ``NEGATION_MODES``.
    """
    t0 = time.perf_counter()
    task = load_task(folder, engine=engine, allow_unknown_constants=allow_unknown_constants)
    t_load = time.perf_counter() - t0
    remaining = None if timeout_s is None else max(0.0, timeout_s - t_load)
    res = learn(task, noisy=noisy, max_body=max_body, max_clauses=max_clauses,
                timeout_s=remaining, negation=negation)
    res.stats["load_s"] = round(t_load, 6)
    res.stats["search_s"] = round(res.time_s, 6)
    res.time_s = time.perf_counter() - t0
    return res
