"""Rule files that would mean something else than they say: misspelt heads,
the cut, exponential DNF expansion."""
from __future__ import annotations

import subprocess
import sys
import time
from itertools import product
from pathlib import Path

import pytest
from helpers import ROOT

from sil_sumo.core.predicates import HEADS
from sil_sumo.logic.prolog import Literal
from sil_sumo.logic.rulebase import MAX_CONJUNCTIONS, RuleError, parse_rules
from sil_sumo.policies.sil import RuleBase, RuleFileError

PAPER_RULES = ROOT / "tests" / "data" / "sil_rules_paper.pl"


def truth(rule, **values: bool) -> bool:
    return rule.holds(values)


def test_misspelt_head_names_file_line_and_known_heads(tmp_path: Path) -> None:
    text = PAPER_RULES.read_text()
    assert "rlc_isFatal(" in text or "rlc_isFatal:" in text
    lines = text.splitlines()
    n = next(i for i, line in enumerate(lines) if line.startswith("rlc_isFatal"))
    lines[n] = lines[n].replace("rlc_isFatal", "rlc_isFatall", 1)
    bad = tmp_path / "typo.pl"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(RuleFileError, match=rf"typo\.pl:{n + 1}: unknown rule head 'rlc_isFatall' "
                                            rf"\(known heads: {HEADS[0]}, "):
        RuleBase.load(bad)


def test_helper_heads_still_allowed() -> None:
    rules = parse_rules("free(X) :- not(right_isBusy(X)).\nrlc_isFatal(S) :- free(S), right_isValid(S).\n")
    assert rules["rlc_isFatal"].clauses == ((Literal("right_isBusy", False), Literal("right_isValid")),)


def test_cut_has_prologs_meaning() -> None:
    rules = parse_rules("h :- a, !, b.\nh :- c.\ng :- a, !.\ng :- b.\n", known=None)
    for a, b, c in product((False, True), repeat=3):
        assert truth(rules["h"], a=a, b=b, c=c) == ((a and b) or (not a and c))   # commits on a
        assert truth(rules["g"], a=a, b=b) == (a or b)                            # trailing cut: no effect


def test_cut_inside_a_disjunction_refused() -> None:
    with pytest.raises(RuleError, match=r"x\.pl:1:1: a cut '!' inside"):
        parse_rules("h :- (a, ! ; b).\n", "x.pl", known=None)


def test_dnf_expansion_is_bounded() -> None:
    body = ", ".join(f"(p{i} ; q{i})" for i in range(18))          # 2**18 conjunctions
    t0 = time.perf_counter()
    with pytest.raises(RuleError, match=rf"big\.pl:3:1: the rule body expands to more than {MAX_CONJUNCTIONS}"):
        parse_rules(f"% a\n\nh :- {body}.\n", "big.pl", known=None)
    assert time.perf_counter() - t0 < 5.0
    body12 = ", ".join(f"(p{i} ; q{i})" for i in range(12))        # 4096: still fine
    assert len(parse_rules(f"h :- {body12}.\n", known=None)["h"].clauses) == 4096


# ------------------------------------------------------------------ the loader bounds its work

def _with_paper_heads(extra: str) -> str:
    return PAPER_RULES.read_text() + "\n" + extra


def test_a_helper_dag_used_exponentially_often_loads_at_once(tmp_path: Path) -> None:
    lines = ["g0(S) :- front_isBusy(S)."]
    lines += [f"g{i}(S) :- g{i - 1}(S), g{i - 1}(S)." for i in range(1, 22)]    # 2^21 copies of g0
    lines.append("lkGap_isRisky(S) :- g21(S).")
    f = tmp_path / "dag.pl"
    f.write_text(_with_paper_heads("\n".join(lines)) + "\n")
    code = (f"from sil_sumo.policies.sil import RuleBase; "
            f"print(RuleBase.load({str(f)!r}).rules['lkGap_isRisky'].dnf)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)  # never a hang
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == repr(((Literal("front_isBusy"),),))


@pytest.mark.parametrize("depth", [300, 5000])
def test_a_deep_helper_chain_is_one_line_naming_file_and_line(tmp_path: Path, depth: int) -> None:
    lines = ["c0(S) :- front_isBusy(S)."] + [f"c{i}(S) :- c{i - 1}(S)." for i in range(1, depth)]
    lines.append(f"lkGap_isRisky(S) :- c{depth - 1}(S).")
    f = tmp_path / "deep.pl"
    f.write_text(_with_paper_heads("\n".join(lines)) + "\n")
    t0 = time.perf_counter()
    with pytest.raises(RuleFileError, match=r"deep\.pl:\d+:\d+: helper rules nest deeper than"):
        RuleBase.load(f)
    assert time.perf_counter() - t0 < 5.0


def test_a_modest_helper_chain_loads_fast_and_once_per_process(tmp_path: Path) -> None:
    lines = ["c0(S) :- front_isBusy(S)."] + [f"c{i}(S) :- c{i - 1}(S)." for i in range(1, 40)]
    lines.append("lkGap_isRisky(S) :- c39(S).")
    f = tmp_path / "chain.pl"
    f.write_text(_with_paper_heads("\n".join(lines)) + "\n")
    t0 = time.perf_counter()
    a = RuleBase.load(f)
    assert time.perf_counter() - t0 < 2.0
    assert RuleBase.load(f) is a                      # same content: parsed once in this process


def test_a_non_utf8_rule_file_is_one_line(tmp_path: Path) -> None:
    f = tmp_path / "latin1.pl"
    f.write_bytes(PAPER_RULES.read_bytes() + b"% caf\xe9\n")
    n = PAPER_RULES.read_bytes().count(b"\n") + 1
    with pytest.raises(RuleFileError, match=rf"latin1\.pl:{n}: not UTF-8 text"):
        RuleBase.load(f)
