"""The ILP learner: paper-equivalent rules, noise, bad input, robustness, clingo end to end, CLI."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import ROOT

from sil_sumo.cli import main as cli_main
from sil_sumo.core.predicates import ALL_HEADS, HEADS
from sil_sumo.logic.ilp import Hypothesis, evaluate, learn, learn_task
from sil_sumo.logic.knowledge import SPECS, make_dataset, scenarios
from sil_sumo.logic.prolog import Literal
from sil_sumo.logic.rulebase import equivalent, load_rule_base, parse_rules, truth_table_equal
from sil_sumo.logic.task import TaskError, UnsupportedTaskError, load_task

#: h1-h10 transcribed from the paper's rule boxes (§3.2), used ONLY to check equivalence.
PAPER_RULES = """
rlc_isFatal:- right_isBusy; not(right_isValid).
llc_isFatal:- left_isBusy; not(left_isValid).
rlc_isRisky:-
  backRight_isBusy, backRightVel_isBigger;
  frontRight_isBusy, frontRightVel_isLower.
llc_isRisky:-
  backLeft_isBusy, backLeftVel_isBigger;
  frontLeft_isBusy, frontLeftVel_isLower.
lk_isRisky:- back_isBusy, not(backDist_isSafe), backVel_isBigger.
llc_isBetter:- front_isBusy, not(left_isBusy), not(frontLeft_isBusy).
rlc_isBetter:-
  front_isBusy, left_isBusy,
  frontLeft_isBusy, not(right_isBusy), not(frontRight_isBusy).
reachDesiredSpeed:-not(front_isBusy).
reachFrontSpeed:- front_isBusy, frontDist_isSafe.
brake:- front_isBusy, frontVel_isLower, not(frontDist_isSafe).
"""
PAPER = parse_rules(PAPER_RULES, "paper.pl")


def _write(folder: Path, bias: str, bk: str, exs: str, newline: str = "\n") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in (("bias.pl", bias), ("bk.pl", bk), ("exs.pl", exs)):
        (folder / name).write_bytes(text.replace("\n", newline).encode())
    return folder


@pytest.fixture(scope="module")
def tasks(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("tasks")
    out = {}
    for head in HEADS:
        out[head] = make_dataset(head).write(root / head)
        out[head + "_full"] = make_dataset(head, full_bias=True).write(root / f"{head}_full")
    for head in ("rlc_isRisky", "rlc_isBetter", "brake"):
        out[head + "_noise20"] = make_dataset(head, noise=0.20).write(root / f"{head}_n20")
        out[head + "_drop"] = make_dataset(head, inconsistent="drop").write(root / f"{head}_d")
    return out


def test_paper_fixture_has_all_ten_heads():
    assert set(PAPER) == set(HEADS)


@pytest.mark.parametrize("head", HEADS)
@pytest.mark.parametrize("variant", ["", "_full"])
def test_clean_rules_exact_and_equivalent_to_paper(tasks, head, variant):
    res = learn_task(tasks[head + variant])
    assert res.status == "optimal" and res.optimal
    assert (res.fp, res.fn) == (0, 0) and res.accuracy == 1.0 and res.paper_accuracy == 1.0
    ds = make_dataset(head)
    assert truth_table_equal(res.hypothesis, PAPER[head], ds.scenarios)
    # ... and as formulas: the same function of the predicates, not just on the dataset.
    assert equivalent(res.hypothesis, PAPER[head])
    assert res.hypothesis.size == PAPER[head].size  # the paper's rules are the smallest


@pytest.mark.parametrize("head", ["rlc_isRisky", "rlc_isBetter", "brake"])
def test_noisy_20_percent_recovers_true_rule(tasks, head):
    res = learn_task(tasks[head + "_noise20"], noisy=True)
    ds = make_dataset(head)
    clean_pos = sum(1 << i for i, y in enumerate(ds.clean_labels) if y)
    task = load_task(tasks[head + "_noise20"])
    tp, fp, tn, fn = evaluate(res.hypothesis, task, clean_pos)
    assert fp == 0 and fn == 0
    assert equivalent(res.hypothesis, PAPER[head])
    # the description length it reports is what it says
    assert res.cost == res.hypothesis.size + res.fp + res.fn
    assert res.lower_bound <= res.cost
    # the exact learner cannot fit noisy labels with a small rule
    exact = learn(task, max_body=3, max_clauses=2)
    assert exact.status == "no_solution"


@pytest.mark.parametrize("head", ["rlc_isRisky", "rlc_isBetter", "brake"])
def test_dropping_inconsistent_scenarios_gives_rules_equivalent_on_them(tasks, head):
    res = learn_task(tasks[head + "_drop"])
    assert res.optimal and res.fp == res.fn == 0
    consistent = scenarios(SPECS[head], inconsistent="drop")
    assert truth_table_equal(res.hypothesis, PAPER[head], consistent)
    assert res.hypothesis.size <= PAPER[head].size


def test_noisy_mode_on_clean_data_matches_exact(tasks):
    res = learn_task(tasks["lk_isRisky"], noisy=True)
    assert res.cost == res.hypothesis.size == 4 and res.fp == res.fn == 0


# ------------------------------------------------------------------- robustness
BIAS = "head_pred(h,1).\nbody_pred(a,1).\nbody_pred(b,1).\nbody_pred(c,1).\n"
BK = "a(e1). a(e2). b(e2). b(e3). c(e4).\nscenario(e1). scenario(e2). scenario(e3). scenario(e4).\n"
EXS = "pos(h(e1)).\npos(h(e3)).\nneg(h(e2)).\nneg(h(e4)).\n"


def test_small_task_learns_xor_like_rule(tmp_path):
    res = learn_task(_write(tmp_path / "t", BIAS, BK, EXS))
    # h = a xor b on these examples: (a, not b) ; (b, not a) -- or an equally small program
    assert res.optimal and res.fp == res.fn == 0
    assert res.hypothesis.size == 6


def test_bias_predicate_without_bk_clause_is_false_with_warning(tmp_path):
    res = learn_task(_write(tmp_path / "t", BIAS + "body_pred(ghost,1).\n", BK, EXS))
    assert res.fp == res.fn == 0
    assert any("ghost/1 has no clause in bk.pl" in w for w in res.warnings)
    assert all(l.predicate != "ghost" for c in res.hypothesis.clauses for l in c)


def test_directives_comments_crlf_literal_order(tmp_path):
    bias = (":- style_check(-discontiguous).\n% comment\nbody_pred(b,1).\n\n"
            "/* block */ head_pred(h,1).\nbody_pred(a,1). max_vars(3). allow_singletons.\n")
    bk = (":- dynamic c/1.\n:- style_check(-singleton).\nb(e2). a(e1).\n"
          "d(X) :- a(X), \\+ b(X).  % derived, not in bias\n"
          "b(e3). a(e2). scenario(e4).\n")
    folder = _write(tmp_path / "t", bias, bk, EXS, newline="\r\n")
    res = learn_task(folder)
    assert res.optimal and res.fp == res.fn == 0
    assert any("max_vars" in w for w in res.warnings)


def test_derived_predicates_with_cut_and_if_then_else(tmp_path):
    bias = "head_pred(h,1).\nbody_pred(f,1).\nbody_pred(g,1).\n"
    bk = ("a(e1). a(e2). b(e2). scenario(e3).\n"
          "f(X) :- a(X), !, b(X).\nf(X) :- scenario(X).\n"   # cut commits: f = a&b | ~a&scen
          "g(X) :- ( a(X) -> fail ; true ).\n")
    exs = "pos(h(e2)).\npos(h(e3)).\nneg(h(e1)).\n"
    task = load_task(_write(tmp_path / "t", bias, bk, exs))
    # bits in exs order (e2, e3, e1): f holds on e2 (a & b) and e3 (no a); e1 is cut off
    assert task.coverage["f"] == 0b011
    assert task.coverage["g"] == 0b010
    res = learn(task)
    assert res.hypothesis.to_prolog() == "h(S) :- f(S)."


@pytest.mark.e2e
def test_clingo_engine_end_to_end(tasks, tmp_path):
    """clingo grounds the BK: same coverage as our evaluator on a real dataset, and a BK with
    two-variable rules and comparisons (only clingo can evaluate) still learns."""
    py = load_task(tasks["brake"], engine="python")
    cl = load_task(tasks["brake"], engine="clingo")
    assert cl.engine == "clingo" and py.coverage == cl.coverage
    res = learn(cl)
    assert equivalent(res.hypothesis, PAPER["brake"])
    bias = "head_pred(fast,1).\nbody_pred(speeding,1).\nbody_pred(has_car,1).\n"
    bk = ("speed(c1, 130). speed(c2, 90). speed(c3, 121).\nlimit(120).\n"
          "speeding(X) :- speed(X, V), limit(L), V > L.\n"
          "has_car(X) :- speed(X, _).\n")
    exs = "pos(fast(c1)).\npos(fast(c3)).\nneg(fast(c2)).\n"
    task = load_task(_write(tmp_path / "c", bias, bk, exs))
    assert task.engine == "clingo"
    assert learn(task).hypothesis.to_prolog() == "fast(S) :- speeding(S)."
    with pytest.raises(UnsupportedTaskError, match="python BK engine"):
        load_task(tmp_path / "c", engine="python")


# ------------------------------------------------------------------- bad input
@pytest.mark.parametrize("bias,bk,exs,match", [
    (BIAS, BK + "a(e5\n", EXS, r"bk.pl:3:1: clause not terminated by '\.'"),
    (BIAS + "body_pred(x y,1).\n", BK, EXS, r"bias.pl:5:13: expected ',' or '\)' in arguments of body_pred"),
    (BIAS, BK, EXS + "pos(h(e1)) oops.\n", r"exs.pl:5:12: operator expected"),
    (BIAS, BK, EXS + "pos(other(e1)).\n", r"exs.pl:5:1: example over undeclared predicate "
                                          r"other/1"),
    (BIAS, BK, EXS + "pos(h(e9)).\n", r"exs.pl:5: example over constant 'e9' that bk.pl "
                                      r"never mentions"),
    (BIAS, BK, "neg(h(e1)).\nneg(h(e2)).\n", r"no positive examples"),
    (BIAS, BK, EXS + "pos(h(X)).\n", r"exs.pl:5:1: .*over a constant, not a variable"),
    (BIAS, BK, EXS + "foo(h(e1)).\n", r"exs.pl:5:1: expected pos\(...\) or neg\(...\)"),
    ("body_pred(a,1).\n", BK, EXS, r"no head_pred"),
])
def test_bad_input_errors(tmp_path, bias, bk, exs, match):
    with pytest.raises(TaskError, match=match):
        load_task(_write(tmp_path / "t", bias, bk, exs))


@pytest.mark.parametrize("extra,match", [
    ("body_pred(succ,2).\n", r"bias.pl:5:1: unsupported: body_pred\(succ,2\)"),
    ("head_pred(g,1).\n", r"unsupported: more than one head_pred"),
    ("numerical_pred(geq,2).\n", r"unsupported bias declaration numerical_pred/2"),
])
def test_unsupported_declarations_are_named(tmp_path, extra, match):
    with pytest.raises(UnsupportedTaskError, match=match):
        load_task(_write(tmp_path / "t", BIAS + extra, BK, EXS))


def test_unknown_constant_allowed_on_request(tmp_path):
    folder = _write(tmp_path / "t", BIAS, BK, EXS + "neg(h(e9)).\n")
    task = load_task(folder, allow_unknown_constants=True)
    assert any("e9" in w for w in task.warnings)
    assert all(not (m >> 4) & 1 for m in task.coverage.values())


def test_no_solution_and_limits(tmp_path):
    folder = _write(tmp_path / "t", BIAS, BK, EXS)
    assert learn_task(folder, max_clauses=1).status == "no_solution"
    assert learn_task(folder, max_body=1).status == "no_solution"
    res = learn_task(folder, timeout_s=1e-9)
    assert res.status == "timeout" and res.hypothesis is None


# ------------------------------------------------------------------- CLI
def test_cli_learn_text_json_and_errors(tasks, tmp_path, capsys):
    assert cli_main(["learn", "--task", str(tasks["reachFrontSpeed"])]) == 0
    assert capsys.readouterr().out.strip() == \
        "reachFrontSpeed(S) :- front_isBusy(S), frontDist_isSafe(S)."
    assert cli_main(["learn", "--task", str(tasks["brake_noise20"]), "--noisy", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    for key in ("tp", "fp", "tn", "fn", "precision", "recall", "time_s", "stats", "cost"):
        assert key in rep
    assert rep["cost"] == rep["size"] + rep["fp"] + rep["fn"]
    bad = _write(tmp_path / "bad", BIAS, BK + "a(\n", EXS)
    assert cli_main(["learn", "--task", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "bk.pl:3:" in err and "Traceback" not in err
    assert cli_main(["learn", "--task", str(tmp_path / "missing")]) == 2
    assert cli_main(["learn", "--task", str(bad), "--max-body", "-1"]) == 2


def test_cli_all_regenerates_rule_base(tmp_path, capsys):
    out = tmp_path / "rules" / "sil_rules.pl"
    assert cli_main(["learn", "--all", "--out", str(out)]) == 0
    capsys.readouterr()
    text = out.read_text()
    assert text.count("% dataset sha256=") == len(ALL_HEADS)
    rules = load_rule_base(out)
    assert set(rules) == set(ALL_HEADS)
    for head in HEADS:
        assert equivalent(rules[head], PAPER[head])


def test_committed_rule_base_is_the_learned_one():
    path = ROOT / "rules" / "sil_rules.pl"
    rules = load_rule_base(path)
    for head in HEADS:
        assert equivalent(rules[head], PAPER[head]), head
    shas = {make_dataset(h).sha256() for h in ALL_HEADS}
    for line in path.read_text().splitlines():
        if "dataset sha256=" in line:
            assert line.split("sha256=")[1].split()[0] in shas


def test_hypothesis_api():
    h = Hypothesis("h", ((Literal("a"), Literal("b", False)), (Literal("c"),)))
    assert h.size == 5
    assert h.holds({"a": True}) and not h.holds({"a": True, "b": True}) and h.holds({"c": True})
    assert h.to_prolog() == "h(S) :- a(S), not(b(S)).\nh(S) :- c(S)."


# ------------------------------------------------------------------- fuzzing the task reader
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_BIAS_LINES = ["head_pred(h,1).", "head_pred(h,2).", "head_pred(g,1).", "body_pred(a,1).",
               "body_pred(b,1).", "body_pred(z,1).", "body_pred(r,2).", "modeb(*, c(+t)).",
               "max_body(2).", "max_clauses(1).", "max_body(x).", "type(h,(t,)).",
               "enable_recursion.", ":- not body_literal(0,a,_,_).", "#show h/1.", "foo.",
               "body_pred(a 1).", "% c", ""]
_BK_LINES = ["a(e1).", "a(e2).", "b(e2).", "c(e3).", "scenario(e1). scenario(e2). scenario(e3).",
             "d(X) :- a(X), \\+ b(X).", "b(X) :- c(X).", "r(e1,e2).", "q(X) :- r(X, Y), a(Y).",
             ":- dynamic z/1.", "c(X) :- c(X).", "a(", "x :- 1.", "b(X) :- X > 3.",
             "a(1.5).", "'Q'(e1).", "a(X) :- 'Q'(X) ; (b(X) -> c(X) ; fail).", "b(f(e1)).",
             "a(X) :- b(X), !, c(X).", "c(X) :- not((a(X), b(X))).", ""]
_EXS_LINES = ["pos(h(e1)).", "pos(h(e2)).", "neg(h(e3)).", "neg(h(e2)).", "pos(h(X)).",
              "pos(g(e1)).", "neg(h(e9)).", "pos(h(e1,e2)).", "foo(h(e1)).", ":- x.", ""]


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.lists(st.sampled_from(_BIAS_LINES), max_size=8),
       st.lists(st.sampled_from(_BK_LINES), max_size=8),
       st.lists(st.sampled_from(_EXS_LINES), max_size=6), st.booleans())
def test_fuzz_task_folders_only_task_errors(tmp_path_factory, bias, bk, exs, noisy):
    folder = _write(tmp_path_factory.mktemp("fz") / "t", "\n".join(bias) + "\n",
                    "\n".join(bk) + "\n", "\n".join(exs) + "\n")
    try:
        task = load_task(folder)
    except TaskError:
        return
    res = learn(task, noisy=noisy, timeout_s=5)
    assert res.status in ("optimal", "best", "no_solution", "timeout")
    if res.hypothesis is not None:
        assert (res.tp, res.fp, res.tn, res.fn) == evaluate(res.hypothesis, task)


def test_popper_asp_constraints_in_bias_are_skipped(tmp_path):
    bias = (BIAS + ":- not body_literal(0,a,_,_).\n"
            ":- #count{V : body_literal(R,b,_,(V,))} > 1, clause(R).\n"
            ":- body_literal(R,a,_,_), body_literal(R,c,_,_), R != 0.\n")
    res = learn_task(_write(tmp_path / "t", bias, BK, EXS))
    assert res.optimal and res.fp == res.fn == 0
    assert sum("constraint" in w for w in res.warnings) == 3


def test_only_positive_examples_give_the_fact(tmp_path):
    res = learn_task(_write(tmp_path / "t", BIAS, BK, "pos(h(e1)).\npos(h(e2)).\n"))
    assert res.hypothesis.to_prolog() == "h(S)." and res.cost == 1 and res.fn == 0


def test_noisy_mode_can_choose_the_fact(tmp_path):
    # e2 is labelled both ways (noise): the fact costs 1 + 1 fp = 2; excluding the negative e2
    # also loses the positive e2, so every rule over a/b/c costs at least 2 + 1 fn
    exs = "".join(f"pos(h(e{i})).\n" for i in (1, 2, 3, 4)) + "neg(h(e2)).\n"
    res = learn_task(_write(tmp_path / "t", BIAS, BK, exs), noisy=True)
    assert res.hypothesis.to_prolog() == "h(S)." and res.cost == 2


def test_noisy_time_out_still_returns_a_program(tasks):
    # 0.01 s: less than reading the task plus one pool level, however fast the machine
    res = learn_task(tasks["rlc_isBetter_noise20"], noisy=True, timeout_s=0.01)
    assert res.status == "timeout" and not res.optimal
    assert res.hypothesis is not None
    assert res.cost == res.hypothesis.size + res.fp + res.fn
