"""The learner on generated tasks: noise with distractors (MDL + significance), bounds that name themselves,
many-clause programs (covering), relational rules, declared negation, fast CLI start."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT

from sil_sumo.cli import main as cli_main
from sil_sumo.logic.ilp import evaluate, learn, learn_task
from sil_sumo.logic.rulebase import equivalent
from sil_sumo.logic.task import TaskError, UnsupportedTaskError, load_task
from sil_sumo.logic.taskgen import generate_monadic, generate_trains

REPO = ROOT


def _write(folder: Path, bias: str, bk: str, exs: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in (("bias.pl", bias), ("bk.pl", bk), ("exs.pl", exs)):
        (folder / name).write_text(text)
    return folder


def _clean_check(g, folder, res):
    task = load_task(folder)
    tp, fp, tn, fn = evaluate(res.hypothesis, task, g.clean_pos)
    return fp == fn == 0 and equivalent(res.hypothesis, g.rule)


def test_twenty_percent_noise_with_distractors_gives_the_true_rule(tmp_path):
    g = generate_monadic(3, 2, noise=0.20, seed=3)
    folder = g.write(tmp_path / g.name)
    res = learn_task(folder, noisy=True)
    assert _clean_check(g, folder, res), res.to_prolog()
    # the reported cost is Popper's size + fp + fn; the objective itself is in bits
    assert res.cost == res.hypothesis.size + res.fp + res.fn
    assert res.stats["mdl_bits"] < res.stats["mdl_bits_empty"]
    # and the pool limits it worked under are named, not hidden
    assert all(x.split(":")[0] in ("beam", "pool", "max_body", "max_clauses", "timeout")
               for x in res.limited_by)


def test_pure_noise_labels_learn_nothing(tmp_path):
    """Labels independent of every attribute: no clause is significant (the empty program or
    the fact), although size + fp + fn alone would buy chance clauses."""
    import random
    g = generate_monadic(1, 2, seed=5)
    rng = random.Random(7)
    exs = "".join(f"{'pos' if rng.random() < 0.3 else 'neg'}(h(s{i})).\n" for i in range(1024))
    folder = _write(tmp_path / "rand", g.files["bias.pl"], g.files["bk.pl"], exs)
    res = learn_task(folder, noisy=True)
    assert res.hypothesis.size <= 1, res.to_prolog()


def test_many_clauses_clean_exact(tmp_path):
    for c, b in ((5, 1), (4, 2)):
        g = generate_monadic(c, b, seed=1)
        folder = g.write(tmp_path / g.name)
        res = learn_task(folder)
        assert res.fp == res.fn == 0 and _clean_check(g, folder, res), g.name
        assert res.status in ("optimal", "best")
        if res.status == "best":  # what is proved is said
            assert any(x.startswith("proof: optimal among programs whose clauses")
                       for x in res.limited_by)
            assert res.lower_bound <= res.hypothesis.size


def test_bounds_name_the_cause(tmp_path):
    g = generate_monadic(2, 2, seed=2)
    folder = g.write(tmp_path / g.name)
    res = learn_task(folder, max_clauses=1)
    assert res.status == "no_solution" and res.limited_by[0].startswith("max_clauses=1")
    res = learn_task(folder, max_body=1)
    assert res.status == "no_solution" and res.limited_by[0].startswith("max_body=1")
    # the default bounds never hide an answer: none is needed in exact mode
    assert learn_task(folder).status == "optimal"
    res = learn_task(folder, timeout_s=1e-6)
    assert res.status == "timeout" and "timeout" in res.limited_by[0]
    # inconsistent labels: the examples are named
    folder = _write(tmp_path / "n", "head_pred(h,1).\nbody_pred(a,1).\nbody_pred(b,1).\n",
                    "a(e1). a(e2). b(e3).\n", "pos(h(e1)).\npos(h(e3)).\nneg(h(e2)).\n")
    res = learn_task(folder)
    assert res.status == "no_solution"
    assert res.limited_by[0].startswith("examples: positive #1 (e1) and negative #3 (e2)")


def test_negation_only_where_declared(tmp_path):
    bias = ("head_pred(h,1).\nbody_pred(a,1).\nbody_pred(b,1).\nbody_pred(not_b,1).\n")
    bk = ("a(e1). a(e2). b(e2). b(e3). c(e4).\nnot_b(X) :- not(b(X)), !.\n"
          "s(e1). s(e2). s(e3). s(e4).\n")
    exs = "pos(h(e1)).\nneg(h(e2)).\nneg(h(e3)).\nneg(h(e4)).\n"
    folder = _write(tmp_path / "t", bias, bk, exs)
    task = load_task(folder)
    assert task.negated == frozenset({"b"})
    res = learn(task)  # a, not(b): b's negation is declared (not_b)
    assert res.to_prolog() == "h(S) :- a(S), not(b(S))."
    # not(a) is not in the language: a task needing it has no consistent program
    exs2 = "pos(h(e3)).\nneg(h(e2)).\nneg(h(e1)).\n"
    folder2 = _write(tmp_path / "t2", bias, bk, exs2)
    assert learn_task(folder2, negation="none").status == "no_solution"
    assert learn_task(folder2, negation="all").to_prolog() == "h(S) :- not(a(S))."


GRANDPARENT = (
    "head_pred(grandparent,2).\nbody_pred(parent,2).\nbody_pred(male,1).\n"
    "type(grandparent,(person,person)).\ntype(parent,(person,person)).\n"
    "type(male,(person,)).\nmax_vars(3).\nmax_body(3).\n",
    "mother(ann,amy). mother(amy,amelia). father(steve,amy). father(gavin,amelia).\n"
    "father(andy,spongebob). mother(ann,andy). male(steve). male(gavin). male(andy).\n"
    "parent(X,Y) :- mother(X,Y).\nparent(X,Y) :- father(X,Y).\n",
    "pos(grandparent(ann,amelia)).\npos(grandparent(steve,amelia)).\n"
    "pos(grandparent(ann,spongebob)).\nneg(grandparent(amy,amelia)).\n"
    "neg(grandparent(ann,amy)).\nneg(grandparent(amelia,ann)).\n")


def test_relational_rule_learned_exactly(tmp_path, capsys):
    folder = _write(tmp_path / "gp", *GRANDPARENT)
    res = learn_task(folder)
    assert res.status == "optimal" and res.fp == res.fn == 0
    assert res.to_prolog() == "grandparent(A,B) :- parent(A,C), parent(C,B)."
    assert res.stats["bk_engine"] == "clingo"  # parent/2 is a rule: clingo grounds it
    assert evaluate(res.hypothesis, load_task(folder)) == (res.tp, res.fp, res.tn, res.fn)
    assert cli_main(["learn", "--task", str(folder)]) == 0
    assert capsys.readouterr().out.strip() == res.to_prolog()


def test_relational_two_clause_trains(tmp_path):
    g = generate_trains(2, seed=1)
    res = learn_task(g.write(tmp_path / g.name), timeout_s=60)
    assert res.fp == res.fn == 0 and res.status == "optimal"
    assert len(res.hypothesis.clauses) == 2
    got = {frozenset(l.text() for l in c) for c in res.hypothesis.clauses}
    want = {frozenset(x.strip() + ("" if x.strip().endswith(")") else ")")
                      for x in line.split(":-")[1].rstrip(".").replace("),", ");").split(";"))
            for line in g.rule.splitlines()}
    assert got == want


@pytest.mark.parametrize("extra,match", [
    ("enable_recursion.\n", r"bias.pl:9:1: unsupported bias declaration enable_recursion"),
    ("body_pred(grandparent,2).\n", r"bias.pl:9:1: unsupported: head predicate grandparent"),
    ("foo(1).\n", r"bias.pl:9:1: unsupported bias declaration foo/1"),
    ("direction(parent,(in,sideways)).\n", r"bias.pl:9:1: direction arguments"),
])
def test_relational_unsupported_declarations_name_file_and_line(tmp_path, extra, match):
    bias, bk, exs = GRANDPARENT
    folder = _write(tmp_path / "gp", bias + extra, bk, exs)
    with pytest.raises(TaskError, match=match):
        load_task(folder)


def test_relational_no_solution_names_bounds(tmp_path):
    bias, bk, exs = GRANDPARENT
    folder = _write(tmp_path / "gp", bias.replace("max_body(3)", "max_body(1)"), bk, exs)
    res = learn_task(folder)
    assert res.status == "no_solution" and res.limited_by[0].startswith("max_body=1")


def test_builtin_body_predicate_is_rejected(tmp_path):
    bias, bk, exs = GRANDPARENT
    with pytest.raises(UnsupportedTaskError, match=r"succ/2 is a Prolog builtin"):
        load_task(_write(tmp_path / "gp", bias + "body_pred(succ,2).\n", bk, exs))


@pytest.mark.parametrize("kind", ["relational", "monadic"])
def test_learn_command_starts_without_heavy_imports(tmp_path, kind):
    """Exact learning needs neither numpy (pure-Python bitsets) nor clingo (ground facts and
    simple monadic rules are evaluated by our own engine; clingo only grounds other rules)."""
    if kind == "relational":
        g = generate_trains(1, seed=0)
        folder = g.write(tmp_path / g.name)
    else:
        g = generate_monadic(2, 2, seed=0)
        folder = g.write(tmp_path / g.name)
    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "sil_sumo", "learn", "--task",
                        str(folder)], cwd=REPO, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "optimal" in subprocess.run(
        [sys.executable, "-m", "sil_sumo", "learn", "--task", str(folder), "--json"], cwd=REPO,
        capture_output=True, text=True).stdout
    mods = {line.split("|")[-1].strip() for line in p.stderr.splitlines()
            if line.startswith("import time:")}
    for heavy in ("numpy", "clingo", "pandas", "scipy", "torch", "libsumo", "converters.ngsim"):
        assert heavy not in mods, heavy


def test_logic_package_imports_point_down_without_cycles():
    """sil_sumo.logic: no import cycle between its modules, and every import of a project
    module at module level (none hidden inside a function)."""
    import ast

    logic = REPO / "sil_sumo" / "logic"
    graph: dict[str, set[str]] = {}
    for path in sorted(logic.glob("*.py")):
        tree = ast.parse(path.read_text())
        top = {id(n) for n in tree.body}
        graph[path.stem] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("sil_sumo"):
                assert id(node) in top, f"{path.name}:{node.lineno}: function-level import"
                if node.module.startswith("sil_sumo.logic."):
                    graph[path.stem].add(node.module.rsplit(".", 1)[1])
            elif isinstance(node, ast.Import):
                for a in node.names:
                    assert not a.name.startswith("sil_sumo") or id(node) in top, \
                        f"{path.name}:{node.lineno}: function-level import"
    done: set[str] = set()

    def visit(m: str, stack: tuple[str, ...]) -> None:
        assert m not in stack, f"import cycle: {' -> '.join(stack + (m,))}"
        if m in done:
            return
        for n in graph.get(m, ()):
            visit(n, stack + (m,))
        done.add(m)

    for m in graph:
        visit(m, ())


def test_bk_read_by_fact_scan_equals_full_parse(tmp_path):
    """Ground facts read by the line scan give the same coverage as the full parser,
    including a fact-looking line that continues a clause (which disables the scan)."""
    bias = "head_pred(h,1).\nbody_pred(p,1).\nbody_pred(q,1).\nbody_pred(r,1).\n"
    exs = "".join(f"{'pos' if i % 2 else 'neg'}(h(e{i})).\n" for i in range(6))
    bks = [
        "p(e1).\np(e3).\n% comment\nq(e1). q(e2).\n  p(e5).\nr(X) :- p(X), \\+ q(X).\n",
        "p(e1).\nq(X) :- ex(X),\n  p(e3).\np(e3).\nr(e5).\n",  # p(e3). continues a clause
        "p(e1).\nq(X) :- p(X), !.\nq(e4).\nr(7).\np(e3). % trailing\np(e5).\n",
    ]
    for i, bk in enumerate(bks):
        bk = "".join(f"ex(e{j}).\n" for j in range(6)) + bk
        fast = load_task(_write(tmp_path / f"a{i}", bias, bk, exs))
        # a quote anywhere turns the scan off: the whole file goes through the parser
        slow = load_task(_write(tmp_path / f"b{i}", bias, bk + "% it's parsed whole\n", exs))
        assert fast.coverage == slow.coverage, bk
        assert fast.intensional == slow.intensional and fast.negated == slow.negated


def test_relational_noisy_mode_on_clean_labels_gives_the_true_rule(tmp_path):
    g = generate_trains(1, seed=0)
    res = learn_task(g.write(tmp_path / g.name), noisy=True, timeout_s=60)
    assert res.fp == res.fn == 0
    assert res.to_prolog() == g.rule
    assert res.cost == res.hypothesis.size
