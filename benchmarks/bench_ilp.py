"""ILP learner benchmark: SIL tasks, generated distractor tasks, relational tasks, whole process.

    python benchmarks/bench_ilp.py [--json OUT] [--repeat N] [--seeds N] [--only generated,...]

Sections (``--only``): ``sil`` (the paper's ten heads: clean / full bias / noisy 2-20 %),
``generated`` (1024 scenarios = 2^10 base attributes + 20 random distractors, random
unate DNF targets of 1-6 clauses, noise 0/5/10/20 %; clean-label accuracy, equivalence to the
true rule, time), ``relational`` (Popper-style tasks with variables introduced in the body),
``process`` (whole-process ``python -m sil_sumo learn --task DIR`` wall time). Popper itself is
not pip-installable here (PyPI has no ``popper-ilp``; ``popper`` is an unrelated tool), so the
Popper column shows the figures measured earlier instead of a side-by-side run.

Times are whole-task wall clock on one process (read bias/bk/exs, evaluate the BK, search);
the search alone is shown beside it. Targets: all ten clean rules < 1 s total;
every candidate predicate in the bias < 1 s per task; 20 % flipped labels: the true rule
(clean-label accuracy 1.00) in < 2 s per task. The noisy table prints precision/recall on the
clean labels and on the noisy labels beside the paper's Appendix table (Popper, seed 42).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sil_sumo.core.predicates import HEADS  # noqa: E402
from sil_sumo.logic.ilp import evaluate, learn_task  # noqa: E402
from sil_sumo.logic.knowledge import NOISE_LEVELS, make_dataset  # noqa: E402
from sil_sumo.logic.rulebase import equivalent, parse_rules  # noqa: E402
from sil_sumo.logic.task import load_task  # noqa: E402
from sil_sumo.logic.taskgen import generate_monadic, generate_trains  # noqa: E402

#: Paper Table 'rules': Popper's induction time T_i per head, s.
PAPER_TI = {"rlc_isFatal": 0.365, "llc_isFatal": 0.345, "lk_isRisky": 0.762,
            "rlc_isRisky": 0.416, "llc_isRisky": 1.007, "rlc_isBetter": 4.108,
            "llc_isBetter": 0.892, "reachDesiredSpeed": 0.336, "reachFrontSpeed": 0.703,
            "brake": 0.326}
#: Paper Appendix noisy table (precision, recall, T_i) per head and noise level. The table's
#: risky block lists RLC, LLC, LLC: the third is read as LK (lk_isRisky).
PAPER_NOISY = {
    "rlc_isFatal": [(0.98, 0.99, 0.24), (0.95, 0.98, 0.25), (0.90, 0.97, 0.27), (0.79, 0.94, 0.36)],
    "llc_isFatal": [(0.98, 0.99, 0.24), (0.95, 0.98, 0.26), (0.91, 0.95, 0.28), (0.82, 0.91, 0.36)],
    "rlc_isRisky": [(0.99, 0.82, 1.52), (0.97, 0.64, 1.83), (0.90, 0.46, 1.90), (0.78, 0.27, 2.20)],
    "llc_isRisky": [(0.98, 0.96, 1.88), (0.95, 0.90, 2.31), (0.92, 0.80, 2.92), (0.82, 0.64, 0.49)],
    "lk_isRisky": [(0.98, 0.95, 1.82), (0.94, 0.90, 2.82), (0.91, 0.79, 2.71), (0.82, 0.63, 0.53)],
    "rlc_isBetter": [(0.97, 0.62, 0.82), (0.97, 0.38, 1.41), (0.91, 0.23, 2.80), (0.88, 0.12, 3.80)],
    "llc_isBetter": [(0.98, 0.88, 1.91), (0.97, 0.73, 2.67), (0.88, 0.56, 3.58), (0.80, 0.36, 4.72)],
    "reachDesiredSpeed": [(0.98, 0.98, 2.80), (0.94, 0.96, 0.48), (0.91, 0.89, 1.62),
                          (0.79, 0.80, 0.26)],
    "reachFrontSpeed": [(0.98, 0.94, 18.84), (0.95, 0.86, 21.87), (0.92, 0.74, 40.08),
                        (0.83, 0.57, 79.55)],
    "brake": [(0.98, 0.95, 2.07), (0.95, 0.86, 2.72), (0.91, 0.75, 38.54), (0.84, 0.56, 0.92)],
}
#: The paper's printed h1-h10, only to check that what we learn is equivalent.
PAPER_RULES = parse_rules("""
rlc_isFatal:- right_isBusy; not(right_isValid).
llc_isFatal:- left_isBusy; not(left_isValid).
rlc_isRisky:- backRight_isBusy, backRightVel_isBigger; frontRight_isBusy, frontRightVel_isLower.
llc_isRisky:- backLeft_isBusy, backLeftVel_isBigger; frontLeft_isBusy, frontLeftVel_isLower.
lk_isRisky:- back_isBusy, not(backDist_isSafe), backVel_isBigger.
llc_isBetter:- front_isBusy, not(left_isBusy), not(frontLeft_isBusy).
rlc_isBetter:- front_isBusy, left_isBusy, frontLeft_isBusy, not(right_isBusy), not(frontRight_isBusy).
reachDesiredSpeed:-not(front_isBusy).
reachFrontSpeed:- front_isBusy, frontDist_isSafe.
brake:- front_isBusy, frontVel_isLower, not(frontDist_isSafe).
""", "paper")


def _best_of(folder: Path, repeat: int, **kw):
    best = None
    for _ in range(repeat):
        r = learn_task(folder, **kw)
        if best is None or r.time_s < best.time_s:
            best = r
    return best


#: Generated cases (clauses, body literals): the issue's 5 x 1 and 6 x 2 and sizes up to 16.
GEN_CASES: tuple[tuple[int, int], ...] = ((1, 2), (1, 3), (2, 2), (2, 3), (3, 1), (3, 2),
                                          (3, 3), (4, 2), (5, 1), (6, 1), (6, 2), (4, 3))
GEN_NOISE: tuple[float, ...] = (0.0, 0.05, 0.10, 0.20)
#: Popper's figures measured earlier on tasks of this kind (v2.1.0 / v3.1.0 --noisy,
#: medians of 3): Popper is not installable here, so these stand in for a side-by-side run.
POPPER_ISSUE16 = {"clean whole process, 14 tasks": "0.29-4.4 s each",
                  "3 clauses x 3 literals": "303 s", "5 clauses x 1 literal": "found in 300 s",
                  "4 x 2 at 5 % noise": "301 s, one clause (accuracy 0.63)",
                  "5 % noise": "17 s to > 330 s", "20 % noise": "true rule on 3 of 4",
                  "relational body": "0.11 s"}


def _generated(root: Path, args, rows) -> bool:
    """Generated distractor tasks: exact on clean labels, MDL (--noisy) on noisy ones."""
    print("\n== generated tasks: 2^10 base attributes + 20 random distractors (1024 scenarios),"
          " random unate DNF, labels flipped ==")
    print("targets: clean -> equivalent to the true rule in < 1 s; 20 % noise, <= 3 clauses "
          "-> the true rule in < 2 s")
    print(f"{'task':28s} {'mode':6s} {'status':8s} {'search s':>8s} {'total s':>7s} "
          f"{'clean acc':>9s} {'equiv':>5s} {'size':>4s} {'true':>4s}  limited by")
    from sil_sumo.logic.rulebase import equivalent as eqv  # noqa: PLC0415

    ok = True
    for noise in GEN_NOISE:
        for c, b in GEN_CASES:
            for seed in range(args.seeds):
                g = generate_monadic(c, b, noise=noise, seed=seed)
                folder = g.write(root / "gen" / g.name)
                r = _best_of(folder, args.repeat, noisy=noise > 0)
                task = load_task(folder)
                tp, fp, tn, fn = evaluate(r.hypothesis, task, g.clean_pos)
                acc = (tp + tn) / g.n_examples
                preds = {l.predicate for h in (r.hypothesis, g.rule) if h for cl in h.clauses
                         for l in cl}
                eq = r.hypothesis is not None and len(preds) <= 20 and eqv(r.hypothesis, g.rule)
                target = (noise == 0 and r.time_s < 1.0 and eq) or \
                    (noise == 0.20 and c <= 3 and eq and r.time_s < 2.0) or \
                    (noise > 0 and not (noise == 0.20 and c <= 3))
                ok &= target
                lim = "; ".join(x for x in r.limited_by if not x.startswith(("beam", "pool")))
                print(f"{g.name:28s} {'noisy' if noise else 'exact':6s} {r.status:8s} "
                      f"{r.stats['search_s']:8.3f} {r.time_s:7.3f} {acc:9.3f} "
                      f"{'yes' if eq else 'NO':>5s} {r.hypothesis.size if r.hypothesis else 0:4d} "
                      f"{g.rule.size:4d}  {lim[:110]}{'' if target else '  <- target missed'}")
                rows["generated"].append(r.to_dict() | {
                    "name": g.name, "noise": noise, "clauses": c, "body": b, "seed": seed,
                    "clean_accuracy": acc, "equivalent": eq, "true_size": g.rule.size})
    for noise in GEN_NOISE:
        sel = [x for x in rows["generated"] if x["noise"] == noise]
        n_eq = sum(x["equivalent"] for x in sel)
        worst = max(x["time_s"] for x in sel)
        print(f"noise {noise:4.0%}: true rule {n_eq}/{len(sel)}, worst total {worst:.3f} s, "
              f"mean clean accuracy {sum(x['clean_accuracy'] for x in sel) / len(sel):.3f}")
    print(f"generated targets -> {'PASS' if ok else 'FAIL'}")
    return ok


#: Hand-written relational tasks in the style of Popper's examples (our own data).
REL_TASKS: dict[str, tuple[str, str, str, str]] = {
    "grandparent": (
        "head_pred(grandparent,2).\nbody_pred(mother,2).\nbody_pred(father,2).\n"
        "body_pred(parent,2).\ntype(grandparent,(person,person)).\n"
        "type(parent,(person,person)).\ntype(mother,(person,person)).\n"
        "type(father,(person,person)).\nmax_vars(4).\nmax_body(3).\n",
        "mother(ann,amy). mother(ann,andy). mother(amy,amelia). mother(linda,gavin).\n"
        "father(steve,amy). father(steve,andy). father(gavin,amelia). father(andy,spongebob).\n"
        "parent(X,Y) :- mother(X,Y).\nparent(X,Y) :- father(X,Y).\n",
        "pos(grandparent(ann,amelia)).\npos(grandparent(steve,amelia)).\n"
        "pos(grandparent(ann,spongebob)).\npos(grandparent(steve,spongebob)).\n"
        "pos(grandparent(linda,amelia)).\nneg(grandparent(amy,amelia)).\n"
        "neg(grandparent(ann,amy)).\nneg(grandparent(amelia,ann)).\n"
        "neg(grandparent(gavin,amelia)).\nneg(grandparent(steve,andy)).\n",
        "grandparent(A,B) :- parent(A,C), parent(C,B)."),
    "bird": (
        "head_pred(bird,1).\nbody_pred(has_covering,2).\nbody_pred(feathers,1).\n"
        "body_pred(scales,1).\nbody_pred(fur,1).\nbody_pred(lays_eggs,1).\n"
        "body_pred(flies,1).\n",
        "feathers(feathers). scales(scales). fur(fur).\n"
        "has_covering(robin,feathers). has_covering(emu,feathers). has_covering(owl,feathers).\n"
        "has_covering(cat,fur). has_covering(bat,fur). has_covering(gecko,scales).\n"
        "has_covering(cobra,scales). has_covering(salmon,scales).\n"
        "lays_eggs(robin). lays_eggs(emu). lays_eggs(owl). lays_eggs(gecko).\n"
        "lays_eggs(cobra). lays_eggs(salmon). flies(robin). flies(owl). flies(bat).\n",
        "pos(bird(robin)).\npos(bird(emu)).\npos(bird(owl)).\nneg(bird(cat)).\n"
        "neg(bird(bat)).\nneg(bird(gecko)).\nneg(bird(cobra)).\nneg(bird(salmon)).\n",
        "bird(A) :- has_covering(A,B), feathers(B)."),
    "uncle": (
        "head_pred(uncle,2).\nbody_pred(parent,2).\nbody_pred(brother,2).\n"
        "body_pred(male,1).\nmax_vars(3).\nmax_body(2).\n",
        "parent(ann,bob). parent(ann,carl). parent(bob,dora). parent(bob,ed).\n"
        "parent(carl,fay). parent(gus,hal). parent(gus,ian). parent(hal,jo).\n"
        "brother(carl,bob). brother(bob,carl). brother(ian,hal). brother(ed,dora).\n"
        "male(bob). male(carl). male(ed). male(gus). male(hal). male(ian).\n",
        "pos(uncle(carl,dora)).\npos(uncle(carl,ed)).\npos(uncle(bob,fay)).\n"
        "pos(uncle(ian,jo)).\nneg(uncle(bob,dora)).\nneg(uncle(ann,dora)).\n"
        "neg(uncle(hal,jo)).\nneg(uncle(carl,fay)).\nneg(uncle(ed,dora)).\n"
        "neg(uncle(gus,jo)).\n",
        "uncle(A,B) :- brother(A,C), parent(C,B)."),
}


def _same_program(text: str, rule: str) -> bool:
    """The same clauses up to literal order (variables are named in introduction order)."""
    def norm(t: str) -> set[frozenset[str]]:
        out = set()
        for line in t.strip().splitlines():
            body = line.split(":-", 1)[1].rstrip(". ") if ":-" in line else ""
            lits = [x.strip() for x in body.replace("),", ");").split(";") if x.strip()]
            out.add(frozenset(x if x.endswith(")") else x + ")" for x in lits))
        return out
    return norm(text) == norm(rule)


def _rel_tasks(root: Path) -> list[tuple[str, Path, str]]:
    """The relational task folders under root/rel (written once): name, folder, true rule."""
    tasks: list[tuple[str, Path, str]] = []
    for name, (bias, bk, exs, rule) in REL_TASKS.items():
        d = root / "rel" / name
        d.mkdir(parents=True, exist_ok=True)
        for fn, text in (("bias.pl", bias), ("bk.pl", bk), ("exs.pl", exs)):
            (d / fn).write_text(text)
        tasks.append((name, d, rule))
    for n in (1, 2):
        for seed in range(3):
            g = generate_trains(n, seed=seed)
            tasks.append((g.name, g.write(root / "rel" / g.name), g.rule))
    return tasks


def _relational(root: Path, rows) -> bool:
    """Relational tasks: learned exactly (the true rule, up to literal order)."""
    print("\n== relational tasks (body literals introduce variables; Popper bias) ==")
    print("target: every task learned exactly")
    tasks = _rel_tasks(root)
    ok = True
    for name, d, rule in tasks:
        r = learn_task(d, timeout_s=60)
        same = r.hypothesis is not None and r.fp == r.fn == 0 and \
            _same_program(r.to_prolog(), rule)
        ok &= same
        print(f"{name:14s} {r.status:8s} {r.time_s:6.3f} s  tp/fp/tn/fn {r.tp}/{r.fp}/{r.tn}/"
              f"{r.fn}  {'exact' if same else 'NOT the true rule'}  "
              f"{r.to_prolog().replace(chr(10), ' ')}")
        rows["relational"].append(r.to_dict() | {"name": name, "exact": same})
    print(f"relational -> {'PASS' if ok else 'FAIL'}")
    return ok


#: Popper v2.1's figure per generated shape where the earlier measurement gives one (s; clean labels). The
#: issue gives 0.29-4.4 s for its 14 clean 1-3-clause tasks without saying which is which,
#: so the other 1-3-clause shapes are compared with the fastest, 0.29 s (the strictest
#: reading); 3 x 3 took 303 s and 5 x 1 300 s; the other 4-6-clause shapes were not timed
#: (None: no comparison).
POPPER_WHOLE_S: dict[str, float | None] = {"dnf3x3": 303.0, "dnf5x1": 300.0, "dnf4x2": None,
                                           "dnf6x1": None, "dnf6x2": None, "dnf4x3": None}
POPPER_FASTEST_S = 0.29
#: Popper on the issue's relational-body task (0.11 s). The issue does not say whether that
#: is a whole process, so it is compared with our in-process time (the weaker claim); the
#: whole-process column is printed beside it.
POPPER_RELATIONAL_S = 0.11


def _wall(cmd: list[str], repo: Path, repeat: int) -> tuple[float, int]:
    """Best wall time of ``repeat`` runs of a command (s) and the last exit code."""
    import subprocess  # noqa: PLC0415
    import time  # noqa: PLC0415

    best, code = float("inf"), 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        p = subprocess.run(cmd, cwd=repo, capture_output=True, text=True)
        best = min(best, time.perf_counter() - t0)
        code = p.returncode
    return best, code


def _startup(repo: Path) -> dict:
    """Import time of ``learn --help`` (``python -X importtime``: the project's modules and
    all they pull in, beyond the interpreter's own start-up) and which heavy modules load."""
    import subprocess  # noqa: PLC0415

    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "sil_sumo", "learn", "--help"],
                       cwd=repo, capture_output=True, text=True)
    total_us, heavy = 0, []
    for line in p.stderr.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and not parts[2].startswith("  ") and parts[1].strip().isdigit():
            name = parts[2].strip()
            if name not in ("site", "encodings", "_frozen_importlib_external", "zipimport",
                            "codecs", "io", "abc", "_signal", "encodings.utf_8", "time"):
                total_us += int(parts[1])
            if name.split(".")[0] in ("numpy", "clingo", "pandas", "scipy", "torch"):
                heavy.append(name)
    return {"imports_s": total_us / 1e6, "heavy": heavy}


def _process(root: Path, rows, repeat: int) -> bool:
    """Whole-process wall time of ``python -m sil_sumo learn --task DIR`` (start-up included)."""
    import compileall  # noqa: PLC0415

    print("\n== whole process: python -m sil_sumo learn --task DIR (best of "
          f"{max(3, repeat)}) ==")
    print("target: learn starts in < 0.3 s; faster than Popper v2.1's whole process on the same "
          "task (Popper not installable here: its figures measured earlier)")
    repo = Path(__file__).resolve().parents[1]
    # bytecode as `pip install` leaves it (this machine sets PYTHONDONTWRITEBYTECODE, so
    # without this every run would recompile the package: +0.1 s)
    compileall.compile_dir(repo / "sil_sumo", quiet=1)
    compileall.compile_dir(repo / "converters", quiet=1)
    n = max(3, repeat)
    bare, _ = _wall([sys.executable, "-c", "pass"], repo, n)
    helpt, _ = _wall([sys.executable, "-m", "sil_sumo", "learn", "--help"], repo, n)
    st = _startup(repo)
    start_ok = helpt < 0.3 and not st["heavy"]
    print(f"start-up: 'learn --help' {helpt:.3f} s whole process (bare 'python -c pass' "
          f"{bare:.3f} s); imports after the interpreter's own {st['imports_s']:.3f} s; "
          f"numpy/clingo/pandas/scipy imported: {', '.join(st['heavy']) or 'none'} -> "
          f"{'PASS' if start_ok else 'FAIL'} (< 0.3 s)")
    rows["process"].append({"task": "learn --help", "wall_s": helpt, "bare_python_s": bare,
                            "imports_s": st["imports_s"], "heavy_imports": st["heavy"]})
    folders = []
    for c, b in GEN_CASES:
        g = generate_monadic(c, b, seed=0)
        folders.append(g.write(root / "proc" / g.name))
    folders += [d for _, d, _ in _rel_tasks(root)]
    print(f"{'task':28s} {'wall s':>7s} {'in-process s':>12s} {'status':8s} {'Popper s':>9s}  "
          f"ratio")
    ok = start_ok
    for d in folders:
        wall, code = _wall([sys.executable, "-m", "sil_sumo", "learn", "--task", str(d)],
                           repo, n)
        r = _best_of(d, n)
        shape = d.name.split("_")[0]
        rel = not d.name.startswith("dnf")
        popper = POPPER_RELATIONAL_S if rel else POPPER_WHOLE_S.get(shape, POPPER_FASTEST_S)
        ours = r.time_s if rel else wall
        beat = code == 0 and (popper is None or ours < popper)
        ok &= beat
        ratio = "  n/a (Popper not timed on this shape)" if popper is None else \
            f"{ours / popper:6.3f} ({'in-process' if rel else 'whole process'})"
        print(f"{d.name:28s} {wall:7.3f} {r.time_s:12.3f} {r.status:8s} "
              f"{'-' if popper is None else f'{popper:.2f}':>9s}  {ratio}"
              f"{'' if beat else '  <- not faster'}")
        rows["process"].append({"task": d.name, "wall_s": wall, "in_process_s": r.time_s,
                                "status": r.status, "exit": code, "popper_s": popper})
    print(f"whole process -> {'PASS' if ok else 'FAIL'} (every task faster than Popper's figure; "
          f"clean 1-3-clause shapes against Popper's fastest, {POPPER_FASTEST_S} s)")
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="OUT", help="also write every figure as JSON")
    ap.add_argument("--repeat", type=int, default=3, help="best of N runs per task (default 3)")
    ap.add_argument("--seeds", type=int, default=2, help="generated tasks per case (default 2)")
    ap.add_argument("--only", default="sil,generated,relational,process",
                    help="comma-separated sections (default: all)")
    args = ap.parse_args(argv)
    sections = set(args.only.split(","))
    rows: dict[str, list] = {"clean": [], "full": [], "stress": [], "noisy": [], "generated": [],
                             "relational": [], "process": []}
    ok = True
    with tempfile.TemporaryDirectory(prefix="bench_ilp_") as tmp:
        root = Path(tmp)
        learn_task(make_dataset("brake").write(root / "warmup"))  # imports, caches

        if "sil" in sections:
            print("== clean datasets, task bias (target: all ten < 1 s total) ==")
            print(f"{'head':18s} {'N+':>4s} {'N-':>4s} {'NBP':>4s} {'load s':>7s} {'search s':>8s} "
                  f"{'total s':>7s} {'Popper T_i':>10s}  equivalent  rule")
            total = 0.0
            for head in HEADS:
                ds = make_dataset(head)
                r = _best_of(ds.write(root / head), args.repeat)
                eq = equivalent(r.hypothesis, PAPER_RULES[head]) and r.fp == r.fn == 0
                ok &= eq and r.optimal
                total += r.time_s
                print(f"{head:18s} {ds.n_pos:4d} {ds.n_neg:4d} {r.stats['literals'] // 2:4d} "
                      f"{r.stats['load_s']:7.3f} {r.stats['search_s']:8.4f} {r.time_s:7.3f} "
                      f"{PAPER_TI[head]:10.3f}  {'yes' if eq else 'NO':10s}  "
                      f"{r.to_prolog().replace(chr(10), ' ')}")
                rows["clean"].append(r.to_dict() | {"equivalent": eq})
            pass_clean = total < 1.0
            ok &= pass_clean
            print(f"TOTAL {total:.3f} s (Popper in the paper: {sum(PAPER_TI.values()):.2f} s) -> "
                  f"{'PASS' if pass_clean else 'FAIL'} (< 1 s)\n")

            for key, fill, title in (("full", "road", "every base predicate + derived negations "
                                      "in the bias (72 candidates)"),
                                     ("stress", "random", "same, and every non-enumerated predicate "
                                      "random (all 72 literals vary)")):
                print(f"== full bias: {title} (target < 1 s per task) ==")
                worst = 0.0
                for head in HEADS:
                    ds = make_dataset(head, full_bias=True, fill=fill)
                    r = _best_of(ds.write(root / f"{head}_{key}"), args.repeat, timeout_s=60)
                    eq = r.hypothesis is not None and r.fp == r.fn == 0 and \
                        equivalent(r.hypothesis, PAPER_RULES[head])
                    ok &= eq
                    worst = max(worst, r.time_s)
                    print(f"{head:18s} distinct literals {r.stats['distinct_literals']:3d}  "
                          f"search {r.stats.get('search_s', 0):.4f} s  total {r.time_s:.3f} s  "
                          f"search nodes {r.stats.get('states', 0):6d}  "
                          f"{'equivalent' if eq else 'NOT EQUIVALENT'}")
                    rows[key].append(r.to_dict() | {"equivalent": eq})
                good = worst < 1.0
                ok &= good
                print(f"WORST {worst:.3f} s -> {'PASS' if good else 'FAIL'} (< 1 s per task)\n")

            print("== noisy datasets (labels flipped, seed 42); --noisy (MDL) ==")
            print(f"{'head':18s} {'noise':>5s} {'time s':>6s} {'cost':>5s} {'LB':>6s} "
                  f"{'clean P/R':>11s} {'noisy P/R':>11s} {'Popper P/R':>11s} {'Popper s':>8s} "
                  f"true rule")
            worst20 = 0.0
            for head in HEADS:
                ds_clean = make_dataset(head)
                clean_pos = sum(1 << i for i, y in enumerate(ds_clean.clean_labels) if y)
                for k, noise in enumerate(NOISE_LEVELS):
                    ds = make_dataset(head, noise=noise)
                    folder = ds.write(root / f"{head}_n{k}")
                    r = _best_of(folder, args.repeat, noisy=True)
                    task = load_task(folder)
                    tp, fp, tn, fn = evaluate(r.hypothesis, task, clean_pos)
                    cp = tp / (tp + fp) if tp + fp else 0.0
                    cr = tp / (tp + fn) if tp + fn else 0.0
                    true_rule = fp == 0 and fn == 0
                    pp, pr, pt = PAPER_NOISY[head][k]
                    print(f"{head:18s} {noise:5.0%} {r.time_s:6.3f} {r.cost:5d} {r.lower_bound:6.1f} "
                          f"{cp:5.2f}/{cr:5.2f} {r.precision:5.2f}/{r.recall:5.2f} "
                          f"{pp:5.2f}/{pr:5.2f} {pt:8.2f} {'yes' if true_rule else 'NO'}")
                    ok &= true_rule and r.time_s < 2.0
                    if noise == 0.20:
                        worst20 = max(worst20, r.time_s)
                    rows["noisy"].append(r.to_dict() | {
                        "noise": noise, "clean_precision": cp, "clean_recall": cr,
                        "true_rule": true_rule, "paper_precision": pp, "paper_recall": pr,
                        "paper_time_s": pt})
            n_true = sum(x["true_rule"] for x in rows["noisy"])
            print(f"true rule recovered {n_true}/{len(rows['noisy'])}; worst time at 20 %: "
                  f"{worst20:.3f} s -> {'PASS' if worst20 < 2 and n_true == len(rows['noisy']) else 'FAIL'}"
                  f" (< 2 s, clean-label accuracy 1.00)")
            print("\n== beyond the targets: 200 random body predicates, 1024 examples, target "
                  "p0 & not p1 ; p2 & p3 & p4 ==")
            import random  # noqa: PLC0415
            rng = random.Random(0)
            n, k = 1024, 200
            vals = [[rng.random() < 0.5 for _ in range(k)] for _ in range(n)]
            lab = [(v[0] and not v[1]) or (v[2] and v[3] and v[4]) for v in vals]
            d = root / "random200"
            d.mkdir()
            (d / "bias.pl").write_text("head_pred(h,1).\n" + "".join(
                f"body_pred(p{j},1).\n" for j in range(k)))
            (d / "bk.pl").write_text("".join(f"ex(e{i}).\n" + "".join(
                f"p{j}(e{i}).\n" for j in range(k) if vals[i][j]) for i in range(n)))
            (d / "exs.pl").write_text("".join(f"{'pos' if y else 'neg'}(h(e{i})).\n"
                                              for i, y in enumerate(lab)))
            r = learn_task(d, timeout_s=120)
            print(f"{r.status}: {r.to_prolog().replace(chr(10), ' ')}  total {r.time_s:.2f} s "
                  f"(search {r.stats.get('search_s', 0):.2f} s, {r.stats.get('states', 0)} nodes)")
            rows["random200"] = r.to_dict()
        if "generated" in sections:
            ok &= _generated(root, args, rows)
        if "relational" in sections:
            ok &= _relational(root, rows)
        if "process" in sections:
            ok &= _process(root, rows, args.repeat)
    print(f"\nOVERALL {'PASS' if ok else 'FAIL'}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
