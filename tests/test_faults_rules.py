"""Rule files that would mean something else than they say (issue 13, point 7): misspelt heads,
the cut, exponential DNF expansion."""
from __future__ import annotations

import time
from itertools import product
from pathlib import Path

import pytest

from sil_sumo.logic.prolog import Literal
from sil_sumo.logic.rulebase import MAX_CONJUNCTIONS, RuleError, parse_rules
from sil_sumo.policies.sil import RuleBase, RuleFileError
from sil_sumo.core.predicates import HEADS

ROOT = Path(__file__).resolve().parents[1]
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
