"""Reader and writer for the Prolog subset of Popper task folders and SIL rule bases.

Reads facts, rules, conjunction ``,``, disjunction ``;``, if-then(-else) ``->``, negation
``not(...)``/``\\+``, cuts, directives (kept, never executed), ``%`` and ``/* */`` comments, CRLF
line ends, ASP-style tuples ``(t,)`` (Popper's ``bias.pl``) and ordinary terms with the standard
operator table. Any syntax error raises :class:`PrologSyntaxError` (``file:line:column: message``).

AST (immutable named tuples, cheap to build for 10^4 facts):
  * terms: ``str`` (atom), ``int``/``float`` (number), :class:`Var`, :class:`Struct` (compound);
  * formulas (clause bodies): :class:`Atom`, :class:`Not`, :class:`And`, :class:`Or`,
    :class:`IfThenElse`, :data:`CUT`; ``TRUE = And(())`` is the body of a fact, ``FALSE = Or(())``.
"""
from __future__ import annotations

import re
from typing import Iterable, NamedTuple, Sequence, Union

from sil_sumo.core.errors import SilSumoError

__all__ = [
    "PrologSyntaxError", "Var", "Struct", "Atom", "Not", "And", "Or", "IfThenElse", "Cut", "CUT",
    "TRUE", "FALSE", "Clause", "Directive", "Program", "Term", "Formula", "parse_program",
    "parse_file", "parse_term", "format_term", "format_formula", "format_clause", "format_rule",
    "Literal", "has_cut",
]


class PrologSyntaxError(SilSumoError):
    """A file is not valid in the Prolog subset; ``str()`` is ``file:line:column: message``."""

    def __init__(self, filename: str, line: int, column: int, message: str) -> None:
        self.filename, self.line, self.column, self.message = filename, line, column, message
        super().__init__(f"{filename}:{line}:{column}: {message}")


# ----------------------------------------------------------------------------------- AST
class Var(NamedTuple):
    """A logic variable (``X``, ``_G1``; ``_`` is anonymous: each occurrence is fresh)."""
    name: str


class Struct(NamedTuple):
    """A compound term used as an argument: ``f(a, X)``; tuples ``(a, b)`` have functor ``()``,
    lists are ``'[|]'(Head, Tail)`` chains ending in the atom ``[]``."""
    functor: str
    args: tuple


Term = Union[str, int, float, Var, Struct]


class Atom(NamedTuple):
    """A goal/atom ``predicate(args...)``; a bare ``p`` has ``args == ()``."""
    predicate: str
    args: tuple = ()

    @property
    def arity(self) -> int:
        return len(self.args)


class Not(NamedTuple):
    """Negation as failure: ``not(F)`` or ``\\+ F``."""
    formula: "Formula"


class And(NamedTuple):
    """Conjunction ``A, B, ...``; ``And(())`` is ``true``."""
    items: tuple


class Or(NamedTuple):
    """Disjunction ``A ; B ; ...``; ``Or(())`` is ``fail``."""
    items: tuple


class IfThenElse(NamedTuple):
    """``(Cond -> Then ; Else)``; a bare ``Cond -> Then`` has ``orelse == FALSE``."""
    cond: "Formula"
    then: "Formula"
    orelse: "Formula"


class Cut(NamedTuple):
    """The cut ``!``."""


CUT = Cut()
TRUE = And(())
FALSE = Or(())
Formula = Union[Atom, Not, And, Or, IfThenElse, Cut]


def has_cut(f: Formula, memo: dict[int, tuple[Formula, bool]] | None = None) -> bool:
    """Whether ``f`` holds a cut anywhere, also inside ``not``, ``;`` and ``->`` (each shared
    sub-formula looked at once)."""
    memo = {} if memo is None else memo
    k = id(f)
    if k in memo:
        return memo[k][1]
    if isinstance(f, Cut):
        out = True
    elif isinstance(f, Not):
        out = has_cut(f.formula, memo)
    elif isinstance(f, (And, Or)):
        out = any(has_cut(x, memo) for x in f.items)
    elif isinstance(f, IfThenElse):
        out = has_cut(f.cond, memo) or has_cut(f.then, memo) or has_cut(f.orelse, memo)
    else:
        out = False
    memo[k] = (f, out)
    return out


class Clause(NamedTuple):
    """``head :- body.`` (a fact has ``body == TRUE``); ``line``/``column`` locate the head."""
    head: Atom
    body: Formula
    line: int
    column: int


class Directive(NamedTuple):
    """``:- goal.`` kept as parsed (never executed); e.g. ``dynamic``/``style_check``."""
    goal: Formula
    line: int
    column: int


class Program(NamedTuple):
    """A parsed file: clauses and directives in file order."""
    filename: str
    clauses: tuple
    directives: tuple

    def predicates(self) -> set[tuple[str, int]]:
        """``(name, arity)`` of every predicate with at least one clause."""
        return {(c.head.predicate, c.head.arity) for c in self.clauses}

    def dynamic(self) -> set[tuple[str, int]]:
        """Predicates declared with ``:- dynamic p/1, q/2.`` (defined, possibly without clauses)."""
        out: set[tuple[str, int]] = set()
        for d in self.directives:
            g = d.goal
            if isinstance(g, Atom) and g.predicate in ("dynamic", "discontiguous") and g.args:
                for spec in _flatten_commas(g.args[0]):
                    if isinstance(spec, Struct) and spec.functor == "/" and len(spec.args) == 2 \
                            and isinstance(spec.args[0], str) and isinstance(spec.args[1], int):
                        out.add((spec.args[0], spec.args[1]))
        return out


def _flatten_commas(t: Term) -> list[Term]:
    if isinstance(t, Struct) and t.functor in (",", "()"):
        out: list[Term] = []
        for a in t.args:
            out.extend(_flatten_commas(a))
        return out
    if isinstance(t, Struct) and t.functor == "[|]":
        out = []
        while isinstance(t, Struct) and t.functor == "[|]":
            out.append(t.args[0])
            t = t.args[1]
        return out
    return [t]


# ------------------------------------------------------------------------------ tokenizer
_SYMBOL_CHARS = "+-*/\\^<>=~:.?@#&$"
_TOKEN_RE = re.compile(r"""
  (?P<ws>[ \t\r\n\f\v\ufeff]+)
 |(?P<lcomment>%[^\n]*)
 |(?P<bcomment>/\*.*?\*/)
 |(?P<bcomment_open>/\*)
 |(?P<float>\d+\.\d+(?:[eE][+-]?\d+)?)
 |(?P<int>0'.|0x[0-9a-fA-F]+|0o[0-7]+|0b[01]+|\d+)
 |(?P<var>[A-Z_][A-Za-z0-9_]*)
 |(?P<name>[a-z][A-Za-z0-9_]*)
 |(?P<qatom>'(?:[^'\\\n]|\\.|'')*')
 |(?P<qatom_open>')
 |(?P<string>"(?:[^"\\\n]|\\.|"")*")
 |(?P<string_open>")
 |(?P<bq>`(?:[^`\\\n]|\\.)*`)
 |(?P<symbol>[+\-*/\\^<>=~:.?@#&$]+)
 |(?P<solo>[!,;|])
 |(?P<punct>[()\[\]{}])
""", re.VERBOSE | re.DOTALL)

_FAST_FACT_RE = re.compile(
    r"[ \t\r\n]*([a-z][A-Za-z0-9_]*)\(\s*([a-z][A-Za-z0-9_]*|\d+)\s*\)[ \t]*\.(?=[\s%]|\Z)")
#: ``pos(p(c)).`` / ``neg(p(c)).`` (examples), the other common shape.
_FAST_NESTED_RE = re.compile(
    r"[ \t\r\n]*([a-z][A-Za-z0-9_]*)\(\s*([a-z][A-Za-z0-9_]*)\(\s*([a-z][A-Za-z0-9_]*|\d+)\s*\)\s*\)"
    r"[ \t]*\.(?=[\s%]|\Z)")

#: Layout between clauses: blanks and ``%`` line comments (block comments handled apart).
_LAYOUT_RE = re.compile(r"(?:[ \t\r\n\f\v\ufeff]+|%[^\n]*)*")

# Operator table: name -> (priority, type). Infix and prefix tables are separate.
_INFIX: dict[str, tuple[int, str]] = {
    ":-": (1200, "xfx"), "-->": (1200, "xfx"),
    ";": (1100, "xfy"), "|": (1100, "xfy"), "->": (1050, "xfy"), "*->": (1050, "xfy"),
    ",": (1000, "xfy"),
    "=": (700, "xfx"), "\\=": (700, "xfx"), "==": (700, "xfx"), "\\==": (700, "xfx"),
    "@<": (700, "xfx"), "@>": (700, "xfx"), "@=<": (700, "xfx"), "@>=": (700, "xfx"),
    "=..": (700, "xfx"), "is": (700, "xfx"), "=:=": (700, "xfx"), "=\\=": (700, "xfx"),
    "<": (700, "xfx"), ">": (700, "xfx"), "=<": (700, "xfx"), ">=": (700, "xfx"),
    ":": (200, "xfy"),
    "+": (500, "yfx"), "-": (500, "yfx"), "/\\": (500, "yfx"), "\\/": (500, "yfx"),
    "xor": (500, "yfx"),
    "*": (400, "yfx"), "/": (400, "yfx"), "//": (400, "yfx"), "mod": (400, "yfx"),
    "rem": (400, "yfx"), "<<": (400, "yfx"), ">>": (400, "yfx"), "div": (400, "yfx"),
    "**": (200, "xfx"), "^": (200, "xfy"),
}
_PREFIX: dict[str, tuple[int, str]] = {
    ":-": (1200, "fx"), "?-": (1200, "fx"), "\\+": (900, "fy"), "dynamic": (1150, "fx"),
    "discontiguous": (1150, "fx"), "initialization": (1150, "fx"), "table": (1150, "fx"),
    "-": (200, "fy"), "+": (200, "fy"), "\\": (200, "fy"),
}


class _Tok(NamedTuple):
    kind: str      # name, var, int, float, str, punct, end, eof
    text: str
    pos: int
    value: object
    layout_before: bool  # whitespace/comment immediately before this token


class _Lexer:
    """Tokenizes one clause at a time from a shared text buffer."""

    def __init__(self, text: str, filename: str) -> None:
        self.text, self.filename = text, filename
        self._last_pos, self._last_line = 0, 1

    def where(self, pos: int) -> tuple[int, int]:
        """1-based line and column of a character offset (incremental for increasing pos)."""
        text = self.text
        if pos >= self._last_pos:
            line = self._last_line + text.count("\n", self._last_pos, pos)
            self._last_pos, self._last_line = pos, line
        else:
            line = text.count("\n", 0, pos) + 1
        return line, pos - (text.rfind("\n", 0, pos) + 1) + 1

    def error(self, pos: int, message: str) -> PrologSyntaxError:
        line, col = self.where(pos)
        return PrologSyntaxError(self.filename, line, col, message)

    def skip_layout(self, pos: int) -> int:
        text, n = self.text, len(self.text)
        while pos < n:
            pos = _LAYOUT_RE.match(text, pos).end()   # blanks and % comments
            if text.startswith("/*", pos):
                end = text.find("*/", pos + 2)
                if end < 0:
                    raise self.error(pos, "unterminated /* comment")
                pos = end + 2
            else:
                break
        return pos

    def clause_tokens(self, pos: int) -> tuple[list[_Tok], int]:
        """Tokens of the clause starting at ``pos`` (up to and including its end ``.``)."""
        toks: list[_Tok] = []
        text, n = self.text, len(self.text)
        layout = True
        depth = 0
        while True:
            if pos >= n:
                if toks:
                    raise self.error(toks[0].pos, "clause not terminated by '.' (reached the "
                                                  "end of the file)")
                return toks, pos
            m = _TOKEN_RE.match(text, pos)
            if m is None:
                raise self.error(pos, f"unexpected character {text[pos]!r}")
            kind = m.lastgroup
            s = m.group()
            if kind in ("ws", "lcomment", "bcomment"):
                layout = True
                pos = m.end()
                continue
            if kind == "bcomment_open":
                raise self.error(pos, "unterminated /* comment")
            if kind in ("qatom_open", "string_open"):
                raise self.error(pos, "unterminated quoted atom or string")
            start = pos
            pos = m.end()
            if kind == "symbol":
                # An end token is a lone '.' followed by layout, '%' or end of file.
                if s == "." and (pos >= n or text[pos] in " \t\r\n\f\v%"):
                    toks.append(_Tok("end", ".", start, None, layout))
                    return toks, pos
                if s.endswith(".") and len(s) > 1 and (pos >= n or text[pos] in " \t\r\n\f\v%") \
                        and depth == 0:
                    # e.g. "X = a+." is rare; split the final '.' off as the end token.
                    toks.append(_Tok("name", s[:-1], start, s[:-1], layout))
                    toks.append(_Tok("end", ".", pos - 1, None, False))
                    return toks, pos
                toks.append(_Tok("name", s, start, s, layout))
            elif kind == "name":
                toks.append(_Tok("name", s, start, s, layout))
            elif kind == "var":
                toks.append(_Tok("var", s, start, s, layout))
            elif kind == "int":
                if s.startswith("0'"):
                    val: object = ord(s[2])
                elif s.startswith(("0x", "0o", "0b")):
                    val = int(s, 0)
                else:
                    val = int(s)
                toks.append(_Tok("num", s, start, val, layout))
            elif kind == "float":
                toks.append(_Tok("num", s, start, float(s), layout))
            elif kind == "qatom":
                toks.append(_Tok("qname", s, start, _unquote(s), layout))
            elif kind in ("string", "bq"):
                toks.append(_Tok("str", s, start, _unquote(s), layout))
            elif kind == "solo":
                toks.append(_Tok("punct" if s in ",|" else "name", s, start, s, layout))
            else:  # punct
                if s in "([{":
                    depth += 1
                else:
                    depth -= 1
                toks.append(_Tok("punct", s, start, s, layout))
            layout = False


def _unquote(s: str) -> str:
    q = s[0]
    body = s[1:-1].replace(q + q, q)
    if "\\" not in body:
        return body
    out, i = [], 0
    esc = {"n": "\n", "t": "\t", "r": "\r", "\\": "\\", "'": "'", '"': '"', "`": "`", "a": "\a",
           "b": "\b", "f": "\f", "v": "\v", "0": "\0", "e": "\x1b", "s": " "}
    while i < len(body):
        ch = body[i]
        if ch == "\\" and i + 1 < len(body):
            out.append(esc.get(body[i + 1], body[i + 1]))
            i += 2
        else:
            out.append(ch)
            i += 1
    return "".join(out)


# --------------------------------------------------------------------------------- parser
class _Parser:
    """Operator-precedence parser over the tokens of one clause."""

    def __init__(self, toks: list[_Tok], lexer: _Lexer) -> None:
        self.toks, self.i, self.lx = toks, 0, lexer

    def peek(self) -> _Tok:
        return self.toks[self.i]

    def next(self) -> _Tok:
        t = self.toks[self.i]
        self.i += 1
        return t

    def err(self, tok: _Tok, msg: str) -> PrologSyntaxError:
        return self.lx.error(tok.pos, msg)

    def expect(self, text: str) -> _Tok:
        t = self.next()
        if t.text != text or t.kind not in ("punct", "name"):
            raise self.err(t, f"expected {text!r}, found {_show(t)}")
        return t

    def parse(self, max_prec: int) -> Term:
        left, left_prec = self.parse_primary(max_prec)
        return self.parse_infix(left, left_prec, max_prec)

    def parse_infix(self, left: Term, left_prec: int, max_prec: int) -> Term:
        while True:
            t = self.peek()
            if t.kind == "end":
                return left
            name = t.text if t.kind in ("name", "punct") else None
            if name not in _INFIX or (t.kind == "punct" and name not in (",", "|")):
                return left
            prec, typ = _INFIX[name]
            if prec > max_prec:
                return left
            if name == "," and self.toks[self.i + 1].kind == "punct" \
                    and self.toks[self.i + 1].text == ")":
                return left  # the trailing comma of an ASP tuple "(a,)"
            la = prec - 1 if typ[0] == "x" else prec
            ra = prec - 1 if typ[2] == "x" else prec
            if left_prec > la:
                return left
            self.next()
            right = self.parse(ra)
            functor = ";" if name == "|" else name
            left, left_prec = Struct(functor, (left, right)), prec

    def parse_primary(self, max_prec: int) -> tuple[Term, int]:
        t = self.next()
        k = t.kind
        if k == "end":
            raise self.err(t, "unexpected end of clause")
        if k == "var":
            return Var(t.text), 0
        if k == "num":
            return t.value, 0  # type: ignore[return-value]
        if k == "str":
            return Struct("$string", (t.value,)), 0
        if k == "punct":
            if t.text == "(":
                inner = self.parse(1200)
                nxt = self.next()
                if nxt.text == ")" and nxt.kind == "punct":
                    return inner, 0
                if nxt.text == "," and nxt.kind == "punct":
                    # ASP tuple as written by Popper: (a,) or (a,b,) — inner was parsed at 1200,
                    # so this comma follows a complete term: collect the rest.
                    items = list(_flatten_commas(inner)) if isinstance(inner, Struct) \
                        and inner.functor == "," else [inner]
                    while not (self.peek().kind == "punct" and self.peek().text == ")"):
                        items.append(self.parse(999))
                        sep = self.next()
                        if sep.text == ")" and sep.kind == "punct":
                            return Struct("()", tuple(items)), 0
                        if not (sep.text == "," and sep.kind == "punct"):
                            raise self.err(sep, f"expected ',' or ')', found {_show(sep)}")
                    self.next()
                    return Struct("()", tuple(items)), 0
                raise self.err(nxt, f"expected ')', found {_show(nxt)}")
            if t.text == "[":
                if self.peek().kind == "punct" and self.peek().text == "]":
                    self.next()
                    return self._maybe_call("[]", t), 0
                items = [self.parse(999)]
                while self.peek().kind == "punct" and self.peek().text == ",":
                    self.next()
                    items.append(self.parse(999))
                tail: Term = "[]"
                if self.peek().kind == "punct" and self.peek().text == "|":
                    self.next()
                    tail = self.parse(999)
                self.expect("]")
                for item in reversed(items):
                    tail = Struct("[|]", (item, tail))
                return tail, 0
            if t.text == "{":
                if self.peek().kind == "punct" and self.peek().text == "}":
                    self.next()
                    return "{}", 0
                inner = self.parse(1200)
                self.expect("}")
                return Struct("{}", (inner,)), 0
            raise self.err(t, f"unexpected {_show(t)}")
        # name or quoted name
        name = t.value if k == "qname" else t.text
        assert isinstance(name, str)
        nxt = self.peek()
        if nxt.kind == "punct" and nxt.text == "(" and not nxt.layout_before:
            return self._maybe_call(name, t), 0
        if k == "name" and name == "-" and nxt.kind == "num" and not nxt.layout_before:
            self.next()
            return -nxt.value, 0  # type: ignore[operator]
        if k == "name" and name in _PREFIX:
            prec, typ = _PREFIX[name]
            # A prefix operator used as an atom: followed by an infix op, ')' ',' '|' or end.
            if nxt.kind == "end" or (nxt.kind == "punct" and nxt.text in ")]},|") or (
                    nxt.kind == "name" and nxt.text in _INFIX and nxt.text not in _PREFIX):
                return name, (prec if prec <= max_prec else 0)
            if prec > max_prec:
                prec, max_arg = 999, 999
            else:
                max_arg = prec - 1 if typ == "fx" else prec
            arg = self.parse(max_arg)
            return Struct(name, (arg,)), prec
        if k == "name" and name in _INFIX and name not in (",",):
            prec = _INFIX[name][0]
            return name, (prec if prec <= max_prec else 0)
        return name, 0

    def _maybe_call(self, name: str, tok: _Tok) -> Term:
        if not (self.peek().kind == "punct" and self.peek().text == "("):
            return name
        self.next()
        args = [self.parse(999)]
        while True:
            sep = self.next()
            if sep.kind == "punct" and sep.text == ")":
                return Struct(name, tuple(args))
            if sep.kind == "punct" and sep.text == ",":
                args.append(self.parse(999))
                continue
            raise self.err(sep, f"expected ',' or ')' in arguments of {name}, found {_show(sep)}")


def _show(t: _Tok) -> str:
    return "end of clause '.'" if t.kind == "end" else repr(t.text)


# ------------------------------------------------------------------------- term -> formula
def to_formula(t: Term, where: tuple[_Lexer, int] | None = None) -> Formula:
    """A body term as a Formula (``,``/``;``/``->``/``not``/``\\+``/``!``/``true``/``fail``)."""
    if isinstance(t, Struct):
        f, a = t.functor, t.args
        if f == "," and len(a) == 2:
            items: list[Formula] = []
            for x in (a[0], a[1]):
                g = to_formula(x, where)
                items.extend(g.items if isinstance(g, And) else [g])
            return And(tuple(items))
        if f == ";" and len(a) == 2:
            left = a[0]
            if isinstance(left, Struct) and left.functor in ("->", "*->") and len(left.args) == 2:
                return IfThenElse(to_formula(left.args[0], where), to_formula(left.args[1], where),
                                  to_formula(a[1], where))
            items = []
            for x in (a[0], a[1]):
                g = to_formula(x, where)
                items.extend(g.items if isinstance(g, Or) and g.items else [g])
            return Or(tuple(items))
        if f in ("->", "*->") and len(a) == 2:
            return IfThenElse(to_formula(a[0], where), to_formula(a[1], where), FALSE)
        if f in ("not", "\\+") and len(a) == 1:
            return Not(to_formula(a[0], where))
        if f == "()":
            raise _formula_error(where, "a tuple is not a goal")
        return Atom(f, a)
    if isinstance(t, str):
        if t == "!":
            return CUT
        if t == "true":
            return TRUE
        if t in ("fail", "false"):
            return FALSE
        return Atom(t, ())
    if isinstance(t, Var):
        raise _formula_error(where, f"a variable ({t.name}) is not supported as a goal")
    raise _formula_error(where, f"a number ({t!r}) is not a goal")


def _formula_error(where: tuple[_Lexer, int] | None, msg: str) -> Exception:
    if where is None:
        return ValueError(msg)
    return where[0].error(where[1], msg)


def _head_atom(t: Term, lx: _Lexer, pos: int) -> Atom:
    if isinstance(t, Struct) and t.functor not in ("()", ",", ";", "->", ":-", "$string", "[|]",
                                                   "{}", "\\+", "not"):
        return Atom(t.functor, t.args)
    if isinstance(t, str):
        return Atom(t, ())
    raise lx.error(pos, "clause head must be an atom or compound term")


# ------------------------------------------------------------------------------ programs
def parse_program(text: str, filename: str = "<string>", *, raw_directives: bool = False
                  ) -> Program:
    """Parse a whole file's text into a :class:`Program` (raises :class:`PrologSyntaxError`).

    ``raw_directives``: keep ``:- ...`` clauses unparsed, as ``Directive(Atom("$text",
    (source,)), line, column)`` — for Popper's ``bias.pl``, whose constraints are ASP, not Prolog.
    """
    if not isinstance(text, str):
        raise TypeError("text must be str")
    lx = _Lexer(text, filename)
    clauses: list[Clause] = []
    directives: list[Directive] = []
    pos, n = 0, len(text)
    fast = _FAST_FACT_RE.match
    fast2 = _FAST_NESTED_RE.match
    where = lx.where
    new = tuple.__new__  # named tuples without their Python-level __new__ (10^4 facts/file)
    count, rfind, append = text.count, text.rfind, clauses.append
    fline, fline_pos = 1, 0  # line tracking of the fast path
    while True:
        m = fast(text, pos)
        if m is None:
            m2 = fast2(text, pos)
            if m2 is None:
                pos = lx.skip_layout(pos)
                if pos >= n:
                    break
                m = fast(text, pos)
                if m is None:
                    m2 = fast2(text, pos)
        else:
            m2 = None
        if m is not None or m2 is not None:
            mm = m if m is not None else m2
            start = mm.start(1)
            fline += count("\n", fline_pos, start)
            fline_pos = start
            col = start - rfind("\n", 0, start)
            if m is not None:
                a = m.group(2)
                atom = new(Atom, (m.group(1), (int(a) if a[0].isdigit() else a,)))
            else:
                a = m2.group(3)
                atom = new(Atom, (m2.group(1), (new(Struct, (m2.group(2), (
                    int(a) if a[0].isdigit() else a,))),)))
            append(new(Clause, (atom, TRUE, fline, col)))
            pos = mm.end()
            continue
        toks, end = lx.clause_tokens(pos)
        if not toks:
            break
        if raw_directives and toks[0].text == ":-" and toks[0].kind == "name":
            line, col = where(toks[0].pos)
            directives.append(Directive(Atom("$text", (text[toks[0].pos:end],)), line, col))
            pos = end
            continue
        p = _Parser(toks, lx)
        try:
            term = p.parse(1200)
        except RecursionError:
            raise lx.error(toks[0].pos, "term nested too deeply") from None
        last = p.peek()
        if last.kind != "end":
            raise p.err(last, f"operator expected, found {_show(last)}")
        line, col = where(toks[0].pos)
        if isinstance(term, Struct) and term.functor == ":-" and len(term.args) == 1:
            directives.append(Directive(to_formula(term.args[0], (lx, toks[0].pos)), line, col))
        elif isinstance(term, Struct) and term.functor == "?-" and len(term.args) == 1:
            directives.append(Directive(to_formula(term.args[0], (lx, toks[0].pos)), line, col))
        elif isinstance(term, Struct) and term.functor == ":-" and len(term.args) == 2:
            head = _head_atom(term.args[0], lx, toks[0].pos)
            body = to_formula(term.args[1], (lx, toks[0].pos))
            clauses.append(Clause(head, body, line, col))
        elif isinstance(term, Struct) and term.functor == "-->":
            raise lx.error(toks[0].pos, "DCG rules (-->) are not supported")
        else:
            clauses.append(Clause(_head_atom(term, lx, toks[0].pos), TRUE, line, col))
        pos = end
    return Program(filename, tuple(clauses), tuple(directives))


def parse_file(path: str) -> Program:
    """Read and parse a file (UTF-8, BOM and CRLF accepted)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise PrologSyntaxError(str(path), 0, 0, f"cannot read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        col = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        raise PrologSyntaxError(str(path), line, col, "not valid UTF-8") from None
    return parse_program(text, str(path))


def parse_term(text: str, filename: str = "<term>") -> Term:
    """Parse one term (without the final '.')."""
    prog_text = text.rstrip() + " ."
    lx = _Lexer(prog_text, filename)
    toks, _ = lx.clause_tokens(lx.skip_layout(0))
    if not toks:
        raise lx.error(0, "empty term")
    p = _Parser(toks, lx)
    t = p.parse(1200)
    if p.peek().kind != "end":
        raise p.err(p.peek(), f"operator expected, found {_show(p.peek())}")
    return t


# -------------------------------------------------------------------------------- writer
_PLAIN_ATOM = re.compile(r"^[a-z][A-Za-z0-9_]*$")
_SYMBOL_ATOM = re.compile(r"^[+\-*/\\^<>=~:.?@#&$]+$")


def _atom_text(name: str) -> str:
    if _PLAIN_ATOM.match(name) or name in ("[]", "!", ";", "{}"):
        return name
    if _SYMBOL_ATOM.match(name) and name != ".":
        return name
    return "'" + name.replace("\\", "\\\\").replace("'", "\\'").replace("\n", "\\n") + "'"


def format_term(t: Term) -> str:
    """Canonical text of a term (functional notation; lists in brackets)."""
    if isinstance(t, Var):
        return t.name
    if isinstance(t, bool):
        return str(t).lower()
    if isinstance(t, (int, float)):
        return repr(t) if t >= 0 else f"({t!r})"
    if isinstance(t, str):
        return _atom_text(t)
    if t.functor == "$string" and len(t.args) == 1:
        return '"' + str(t.args[0]).replace("\\", "\\\\").replace('"', '\\"') + '"'
    if t.functor == "()":
        inner = ",".join(format_term(a) for a in t.args)
        return f"({inner},)" if len(t.args) == 1 else f"({inner})"
    if t.functor == "[|]" and len(t.args) == 2:
        items, tail = [], t
        while isinstance(tail, Struct) and tail.functor == "[|]" and len(tail.args) == 2:
            items.append(format_term(tail.args[0]))
            tail = tail.args[1]
        rest = "" if tail == "[]" else "|" + format_term(tail)
        return "[" + ",".join(items) + rest + "]"
    return _atom_text(t.functor) + "(" + ",".join(format_term(a) for a in t.args) + ")"


def format_formula(f: Formula) -> str:
    """Canonical text of a body formula (``not(...)`` for negation, ``;`` for disjunction)."""
    if isinstance(f, Atom):
        return _atom_text(f.predicate) + (
            "(" + ",".join(format_term(a) for a in f.args) + ")" if f.args else "")
    if isinstance(f, Cut):
        return "!"
    if isinstance(f, Not):
        return "not(" + format_formula(f.formula) + ")"
    if isinstance(f, And):
        if not f.items:
            return "true"
        return ", ".join(_paren(x, 999) for x in f.items)
    if isinstance(f, Or):
        if not f.items:
            return "fail"
        return "; ".join(_paren(x, 1099) for x in f.items)
    if isinstance(f, IfThenElse):
        core = _paren(f.cond, 1049) + " -> " + _paren(f.then, 1050)
        if f.orelse == FALSE:
            return "(" + core + ")"
        return "(" + core + " ; " + _paren(f.orelse, 1100) + ")"
    raise TypeError(f"not a formula: {f!r}")


def _prec(f: Formula) -> int:
    if isinstance(f, And) and len(f.items) > 1:
        return 1000
    if isinstance(f, Or) and len(f.items) > 1:
        return 1100
    return 0


def _paren(f: Formula, max_prec: int) -> str:
    s = format_formula(f)
    return f"({s})" if _prec(f) > max_prec else s


def format_clause(c: Clause | tuple[Atom, Formula]) -> str:
    """One clause on one line: ``head.`` or ``head :- body.``."""
    head, body = c[0], c[1]
    h = format_formula(head)
    if body == TRUE:
        return h + "."
    return f"{h} :- {format_formula(body)}."


class Literal(NamedTuple):
    """A body literal of a monadic rule: ``predicate(S)`` or ``not(predicate(S))``."""
    predicate: str
    positive: bool = True


def format_rule(head: str, clauses: Iterable[Sequence[Literal]], var: str = "S") -> str:
    """A monadic DNF rule as Prolog, one clause per line (``rlc_isFatal(S) :- right_isBusy(S).``).

    ``clauses`` is a sequence of conjunctions of :class:`Literal`; an empty conjunction is the
    fact ``head(S).``; no clauses at all gives the empty string (the head is never true).
    """
    v = Var(var)
    lines = []
    for conj in clauses:
        body: list[Formula] = []
        for lit in conj:
            a = Atom(lit.predicate, (v,))
            body.append(a if lit.positive else Not(a))
        lines.append(format_clause((Atom(head, (v,)), And(tuple(body)))))
    return "\n".join(lines)
