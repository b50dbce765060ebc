"""The Prolog-subset reader/writer: syntax coverage, error positions, round trips, fuzzing."""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sil_sumo.core.errors import SilSumoError
from sil_sumo.logic.prolog import (
    CUT,
    FALSE,
    TRUE,
    And,
    Atom,
    IfThenElse,
    Literal,
    Not,
    Or,
    PrologSyntaxError,
    Struct,
    Var,
    format_clause,
    format_rule,
    has_cut,
    parse_file,
    parse_program,
    parse_term,
)
from sil_sumo.logic.rulebase import dnf, parse_rules


def test_facts_rules_and_operators():
    p = parse_program(
        "right_isBusy(s17).\n"
        "right_isFree(X):-not(right_isBusy(X)),!.\n"
        "h(X) :- a(X), \\+ b(X) ; c(X), (d(X) -> e(X) ; f(X)).\n"
        "g :- true, fail.\n", "bk.pl")
    c0, c1, c2, c3 = p.clauses
    assert c0.head == Atom("right_isBusy", ("s17",)) and c0.body == TRUE
    assert c1.body == And((Not(Atom("right_isBusy", (Var("X"),))), CUT))
    assert isinstance(c2.body, Or) and len(c2.body.items) == 2
    assert c2.body.items[0] == And((Atom("a", (Var("X"),)), Not(Atom("b", (Var("X"),)))))
    assert isinstance(c2.body.items[1].items[1], IfThenElse)
    assert c3.body == And((FALSE,))  # 'true' is the empty conjunction
    assert [c.line for c in p.clauses] == [1, 2, 3, 4]


def test_directives_comments_crlf_and_bom():
    text = ("\ufeff% line comment\r\n:- style_check(-singleton).\r\n:- dynamic p/1, q/1.\r\n"
            "/* block\r\n comment */ p(a). % trailing\r\nq(b).\r\n")
    p = parse_program(text, "bk.pl")
    assert [c.head for c in p.clauses] == [Atom("p", ("a",)), Atom("q", ("b",))]
    assert p.dynamic() == {("p", 1), ("q", 1)}
    assert len(p.directives) == 2
    assert (p.clauses[0].line, p.clauses[0].column) == (5, 13)


def test_popper_bias_tuples_and_terms():
    p = parse_program("head_pred(f,1).\ntype(f,(scenario,)).\ntype(g,(a,b,)).\n"
                      "direction(f,(in,)).\nmax_body(3).\n", "bias.pl")
    assert p.clauses[1].head.args[1] == Struct("()", ("scenario",))
    assert p.clauses[2].head.args[1] == Struct("()", ("a", "b"))
    assert parse_term("[a, b | T]") == Struct("[|]", ("a", Struct("[|]", ("b", Var("T")))))
    times = Struct("*", (2, Var("Y")))
    assert parse_term("X is -3 + 2*Y") == Struct("is", (Var("X"), Struct("+", (-3, times))))
    assert parse_term("'Hello world'") == "Hello world"


@pytest.mark.parametrize("text,line,col,fragment", [
    ("p(a).\nq(X :- r.\n", 2, 5, "expected ','"),
    ("p(a).\n\n  q(b)", 3, 3, "not terminated"),
    ("p :- .\n", 1, 6, "unexpected end of clause"),
    ("a :- b :- c.\n", 1, 8, "operator expected"),
    ("x. 'oops\n", 1, 4, "unterminated quoted"),
    ("p. /* never closed\n", 1, 4, "unterminated /*"),
    ("X.\n", 1, 1, "head must be"),
    ("p :- 3.\n", 1, 1, "not a goal"),
    ("p(a) q(b).\n", 1, 6, "operator expected"),
    ("p :- é.\n", 1, 6, "unexpected character"),
])
def test_syntax_errors_name_file_line_column(text, line, col, fragment):
    with pytest.raises(PrologSyntaxError) as e:
        parse_program(text, "bk.pl")
    assert (e.value.filename, e.value.line, e.value.column) == ("bk.pl", line, col)
    assert fragment in str(e.value) and str(e.value).startswith(f"bk.pl:{line}:{col}: ")
    assert isinstance(e.value, SilSumoError)


def test_parse_file_reports_bad_utf8(tmp_path):
    f = tmp_path / "bk.pl"
    f.write_bytes(b"p(a).\nq(\xff).\n")
    with pytest.raises(PrologSyntaxError, match=r"bk.pl:2:3: not valid UTF-8"):
        parse_file(str(f))


def test_format_rule_canonical_one_clause_per_line():
    text = format_rule("rlc_isFatal", [[Literal("right_isBusy")],
                                       [Literal("right_isValid", False)]])
    assert text == ("rlc_isFatal(S) :- right_isBusy(S).\n"
                    "rlc_isFatal(S) :- not(right_isValid(S)).")
    assert format_rule("h", [[]]) == "h(S)."
    back = parse_program(text, "r.pl")
    assert [format_clause(c) for c in back.clauses] == text.splitlines()


def test_paper_syntax_dnf():
    rules = parse_rules("rlc_isFatal:- right_isBusy; not(right_isValid).\n"
                        "x:- not((a, b)).\n", known=None)
    assert rules["rlc_isFatal"].clauses == ((Literal("right_isBusy"),),
                                            (Literal("right_isValid", False),))
    assert rules["x"].clauses == ((Literal("a", False),), (Literal("b", False),))


# ----------------------------------------------------------------------------- fuzzing
_PIECES = ["p", "q(X)", "(", ")", ",", ";", ".", " . ", ":-", "not(", "\\+", "!", "X", "_",
           "'a b'", "\"s\"", "[", "]", "|", "->", "%c\n", "/*", "*/", "\r\n", "\n", " ", "3",
           "-", "0'", "1.5e3", "{", "}", "#", "é", "\t", "p(a).", "q(X):-p(X).", "=", ">=",
           "dynamic", "((((", "))))", "a" * 3]


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(_PIECES), max_size=30))
def test_fuzz_tokens_only_documented_error(pieces):
    text = "".join(pieces)
    try:
        parse_program(text, "fuzz.pl")
    except PrologSyntaxError as e:
        assert e.line >= 1 and e.column >= 1


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
def test_fuzz_arbitrary_text_only_documented_error(text):
    try:
        parse_program(text, "fuzz.pl")
    except PrologSyntaxError:
        pass


def test_deep_nesting_is_a_syntax_error_not_a_crash():
    with pytest.raises(PrologSyntaxError, match="nested too deeply"):
        parse_program("p :- " + "(" * 5000 + "q" + ")" * 5000 + ".", "deep.pl")


_names = st.sampled_from(["a", "b", "c", "d", "e"])
_lits = st.tuples(_names, st.booleans()).map(lambda t: Literal(*t))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.lists(_lits, max_size=4), min_size=1, max_size=4))
def test_fuzz_round_trip_monadic_rules(clauses):
    text = format_rule("h", clauses)
    rules = parse_rules(text, known=None)
    got = rules["h"].clauses
    # Same DNF up to merging duplicate literals and dropping contradictory clauses.
    def norm(cl):
        d = {}
        for l in cl:
            if d.get(l.predicate, l.positive) != l.positive:
                return None
            d[l.predicate] = l.positive
        return tuple(Literal(p, s) for p, s in d.items())
    want = []
    for cl in clauses:
        n = norm(cl)
        if n is not None and n not in want:
            want.append(n)
    assert list(got) == want
    first = norm(clauses[0])
    assert dnf(parse_program(text, "r.pl").clauses[0].body, "S") == ([first] if first is not None else [])


_LINES = {"fact": "p(a).", "nested": "pos(h(s1)).", "rule": "q(X) :- p(X), \\+ r(X).",
          "directive": ":- dynamic r/1.", "comment": "% note", "blank": "",
          "two": "p(b).  p(c)."}


@settings(max_examples=150, deadline=None)
@given(st.lists(st.sampled_from(sorted(_LINES)), max_size=25), st.sampled_from(["\n", "\r\n"]))
def test_fuzz_clause_line_numbers(kinds, newline):
    text = newline.join(_LINES[k] for k in kinds) + newline
    expected = []
    for i, k in enumerate(kinds, start=1):
        if k in ("fact", "nested", "rule"):
            expected.append((i, 1))
        elif k == "two":
            expected += [(i, 1), (i, 8)]
    got = [(c.line, c.column) for c in parse_program(text, "x.pl").clauses]
    assert got == expected


@pytest.mark.parametrize("body, cut", [
    ("a(X), !, b(X)", True), ("(a(X) ; !)", True), ("not((a(X), !))", True),
    ("(a(X) -> ! ; b(X))", True), ("(a(X) -> b(X) ; c(X))", False), ("not(a(X))", False)])
def test_has_cut_looks_inside_every_connective(body, cut):
    """One cut test for the rule base and the BK engine: a cut under not/->/; counts too."""
    clause = parse_program(f"h(X) :- {body}.").clauses[0]
    assert has_cut(clause.body) is cut
