"""The python BK engine: monadic BK evaluated into bitsets over the example constants (exact
Prolog semantics for ground queries), and the line scan of ground unary facts."""
from __future__ import annotations

import re
from typing import Iterable

from sil_sumo.logic.prolog import (
    TRUE,
    And,
    Atom,
    Clause,
    Cut,
    Formula,
    IfThenElse,
    Not,
    Or,
    Program,
    Var,
    has_cut,
)
from sil_sumo.logic.task_bias import BUILTIN_GOALS

#: One ground unary fact alone on its line: ``p(c).`` (c an atom or an integer; not a clause
#: head the parser rejects, ``not(c).``).
_FACT_LINE = re.compile(
    r"^[ \t]*(?!not\()([a-z][A-Za-z0-9_]*)\([ \t]*([a-z][A-Za-z0-9_]*|[0-9]+)[ \t]*\)[ \t]*\.[ \t\r]*$",
    re.MULTILINE)


def split_unary_facts(text: str) -> tuple[dict[str, list], str] | None:
    """The ground unary facts of a BK (``p(c).``, one per line) by predicate, and the text
    with those lines emptied (so the rest parses with unchanged line numbers). A fact line
    counts only after a line that ends a clause (else None: parse the file whole), and files
    with quotes or block comments (where a line's meaning depends on more than its
    neighbours) return None too. Reading 10^4 facts this way takes a few ms (regex scans)
    instead of a full parse."""
    if "/*" in text or "'" in text or '"' in text or "`" in text:
        return None
    pairs = _FACT_LINE.findall(text)
    if not pairs:
        return None
    rest = _FACT_LINE.sub("", text)
    # every line of the rest that does not end a clause must not be followed by a fact line
    lines, orig = rest.split("\n"), None
    for i, line in enumerate(lines):
        t = line.strip()
        if not t or t.startswith("%") or (t.endswith(".") and "%" not in t):
            continue
        orig = orig or text.split("\n")
        for j in range(i + 1, len(lines)):
            u = lines[j].strip()
            if u and not u.startswith("%"):
                break
            if not u and orig[j].strip():
                return None  # a fact-looking line inside a clause that spans lines
    facts: dict[str, list] = {}
    for p, c in pairs:
        lst = facts.get(p)
        if lst is None:
            lst = facts[p] = []
        lst.append(int(c) if c[0] <= "9" else c)
    return facts, rest


class NeedsClingo(Exception):
    """The python evaluator cannot handle a construct; the message says which."""


class PyEngine:
    """Bitset evaluation of monadic BK over the example constants (exact for ground queries)."""

    def __init__(self, prog: Program, domain: list, warn: list[str],
                 facts: dict[str, list] | None = None) -> None:
        self.index: dict[tuple[str, int], list[Clause]] = {}
        for c in prog.clauses:
            self.index.setdefault((c.head.predicate, c.head.arity), []).append(c)
        self.dynamic = prog.dynamic()
        self.fname = prog.filename
        self.dom = {c: i for i, c in enumerate(domain)}
        self.all = (1 << len(domain)) - 1
        self.memo: dict[tuple[str, int], int] = {}
        # predicates given only by ground unary facts (``split_unary_facts``): their masks
        dom, n_bytes = self.dom, (len(domain) + 8) // 8
        for name, consts in (facts or {}).items():
            b = bytearray(n_bytes)   # bits set in bytes, then one int: no big-int per fact
            for c in consts:
                i = dom.get(c)
                if i is not None:
                    b[i >> 3] |= 1 << (i & 7)
            self.memo[(name, 1)] = int.from_bytes(b, "little")
            self.index.setdefault((name, 1), [])
        self.busy: set[tuple[str, int]] = set()
        self.warn = warn
        self.undefined_warned: set[tuple[str, int]] = set()

    def pred(self, name: str, arity: int) -> int:
        key = (name, arity)
        if key in self.memo:
            return self.memo[key]
        if key in self.busy:
            raise NeedsClingo(f"recursive predicate {name}/{arity}")
        self.busy.add(key)
        clauses = self.index.get(key, [])
        if arity not in (0, 1):
            raise NeedsClingo(f"predicate {name}/{arity}")
        result, remaining = 0, self.all
        dom, allm = self.dom, self.all
        for c in clauses:
            if arity == 1:
                a = c.head.args[0]
                if isinstance(a, Var):
                    if a.name == "_":
                        hmask, var = allm, None
                    else:
                        hmask, var = allm, a.name
                elif isinstance(a, (str, int, float)) and not isinstance(a, bool):
                    i = dom.get(a)
                    hmask, var = (0 if i is None else 1 << i), None
                else:
                    raise NeedsClingo(f"{self.fname}:{c.line}: compound argument in {name}/1")
            else:
                hmask, var = allm, None
            if c.body == TRUE:
                result |= remaining & hmask
                continue
            items = c.body.items if isinstance(c.body, And) else (c.body,)
            if any(isinstance(x, Cut) for x in items):
                k = next(i for i, x in enumerate(items) if isinstance(x, Cut))
                pre = self.conj(items[:k], var, c)
                post = self.conj([x for x in items[k + 1:] if not isinstance(x, Cut)], var, c)
                result |= remaining & hmask & pre & post
                remaining &= ~(hmask & pre)
            else:
                result |= remaining & hmask & self.formula(c.body, var, c)
        self.busy.discard(key)
        if arity == 0:
            result = allm if result else 0
        self.memo[key] = result
        return result

    def conj(self, items: Iterable[Formula], var: str | None, c: Clause) -> int:
        m = self.all
        for x in items:
            m &= self.formula(x, var, c)
            if not m:
                break
        return m

    def formula(self, f: Formula, var: str | None, c: Clause) -> int:
        if isinstance(f, Atom):
            if f.predicate in BUILTIN_GOALS:
                raise NeedsClingo(f"{self.fname}:{c.line}: builtin {f.predicate}/{f.arity}")
            if f.arity == 0:
                self._check_defined(f.predicate, 0, c)
                return self.pred(f.predicate, 0)
            if f.arity == 1:
                a = f.args[0]
                if isinstance(a, Var) and var is not None and a.name == var:
                    self._check_defined(f.predicate, 1, c)
                    return self.pred(f.predicate, 1)
                if isinstance(a, (str, int)) and not isinstance(a, bool) and a in self.dom:
                    self._check_defined(f.predicate, 1, c)
                    return self.all if self.pred(f.predicate, 1) >> self.dom[a] & 1 else 0
            raise NeedsClingo(f"{self.fname}:{c.line}: goal {f.predicate}/{f.arity} over "
                               f"other variables or constants")
        if isinstance(f, And):
            return self.conj(f.items, var, c)
        if isinstance(f, Or):
            m = 0
            for x in f.items:
                if has_cut(x):
                    self._warn_cut(c)
                m |= self.formula(x, var, c)
            return m
        if isinstance(f, Not):
            return self.all & ~self.formula(f.formula, var, c)
        if isinstance(f, IfThenElse):
            cond = self.formula(f.cond, var, c)
            return (cond & self.formula(f.then, var, c)) | \
                (self.all & ~cond & self.formula(f.orelse, var, c))
        if isinstance(f, Cut):
            self._warn_cut(c)
            return self.all
        raise NeedsClingo(f"unsupported goal {f!r}")

    def _warn_cut(self, c: Clause) -> None:
        """Warn once per clause that a cut inside ';' or not(...) is taken as true."""
        msg = f"{self.fname}:{c.line}:{c.column}: cut inside a disjunction or negation treated as true"
        if msg not in self.warn:
            self.warn.append(msg)

    def _check_defined(self, name: str, arity: int, c: Clause) -> None:
        key = (name, arity)
        if key not in self.index and key not in self.dynamic and key not in self.undefined_warned:
            self.undefined_warned.add(key)
            self.warn.append(f"{self.fname}:{c.line}:{c.column}: {name}/{arity} is called but "
                             f"never defined: false everywhere")

