"""A Popper task folder (``bias.pl``, ``bk.pl``, ``exs.pl``) read into per-predicate coverage bitsets.

Monadic tasks (head and body predicates of arity 1 over the example variable, as every SIL
task) become a :class:`Task`; tasks with relations a :class:`RelTask` (examples as tuples, the
BK ground into facts). Unsupported declarations raise :class:`UnsupportedTaskError` naming the
file and line. The monadic BK is evaluated once, either by our bitset evaluator (facts and
rules over one variable with ``,``/``;``/``->``/negation/cut, exact Prolog semantics for ground
queries; ground facts read by a line scan, ``_split_unary_facts``) or, for anything else
(several variables, other arities, comparisons, recursion), by clingo. Bit ``i`` of every mask
is example ``i`` in ``exs.pl`` order.
"""
from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from sil_sumo.core.errors import SilSumoError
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
    PrologSyntaxError,
    Struct,
    Term,
    Var,
    has_cut,
    parse_program,
)

__all__ = ["TaskError", "UnsupportedTaskError", "Task", "RelTask", "load_task", "BK_ENGINES"]

#: How the BK is evaluated: our bitset evaluator, clingo, or the first when it can.
BK_ENGINES: tuple[str, ...] = ("auto", "python", "clingo")


class TaskError(SilSumoError):
    """A task folder is invalid (the message names file:line:column where it can)."""


class UnsupportedTaskError(TaskError):
    """A task uses a declaration or construct outside monadic ILP (the message names it)."""


@dataclass
class Task:
    """Examples and the coverage of every candidate body predicate, as int bitsets."""

    path: str
    head: str
    #: Candidate body predicates in bias order (arity 1).
    body: tuple[str, ...]
    #: The example constants in exs.pl order (may repeat).
    constants: tuple[object, ...]
    #: Bit i set when example i is positive / negative.
    pos: int
    neg: int
    #: Bit i set when body predicate p holds for example i's constant.
    coverage: dict[str, int]
    #: Body predicates defined by rules in the BK (not only facts).
    intensional: frozenset[str]
    #: Settings from bias.pl (None when absent).
    max_body: int | None = None
    max_clauses: int | None = None
    max_literals: int | None = None
    engine: str = "python"
    sha256: str = ""
    warnings: list[str] = field(default_factory=list)
    #: Body predicates p whose negation the bias declares: another body predicate q that the
    #: BK defines by the one clause ``q(X) :- not(p(X))`` (``\\+``, a trailing cut allowed).
    negated: frozenset[str] = frozenset()

    @property
    def n_examples(self) -> int:
        return len(self.constants)

    @property
    def all_mask(self) -> int:
        return (1 << len(self.constants)) - 1


@dataclass
class RelTask:
    """A Popper task with relations: examples as argument tuples, the BK as ground facts."""

    path: str
    head: str
    head_arity: int
    #: body predicate -> arity, in bias order
    body: dict[str, int]
    types: dict[str, tuple[str, ...]]
    directions: dict[str, tuple[str, ...]]
    examples: list[tuple]
    pos: int
    neg: int
    facts: dict[str, list[tuple]]
    max_vars: int | None = None
    max_body: int | None = None
    max_clauses: int | None = None
    max_literals: int | None = None
    engine: str = "python"
    sha256: str = ""
    warnings: list[str] = field(default_factory=list)
    allow_singletons: bool = False
    relational: bool = True

    @property
    def n_examples(self) -> int:
        return len(self.examples)

    @property
    def all_mask(self) -> int:
        return (1 << len(self.examples)) - 1

    @property
    def constants(self) -> list[tuple]:
        return self.examples


# ---------------------------------------------------------------------------- reading
def _read(path: Path) -> tuple[str, bytes]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise TaskError(f"{path}: file not found (a Popper task folder needs bias.pl, bk.pl "
                        f"and exs.pl)") from None
    except OSError as exc:
        raise TaskError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        return raw.decode("utf-8-sig"), raw
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise TaskError(f"{path}:{line}: not valid UTF-8") from None


_ASP_LINE = re.compile(r"^[ \t]*#.*$", re.MULTILINE)

#: One ground unary fact alone on its line: ``p(c).`` (c an atom or an integer; not a clause
#: head the parser rejects, ``not(c).``).
_FACT_LINE = re.compile(
    r"^[ \t]*(?!not\()([a-z][A-Za-z0-9_]*)\([ \t]*([a-z][A-Za-z0-9_]*|[0-9]+)[ \t]*\)[ \t]*\.[ \t\r]*$",
    re.MULTILINE)


def _split_unary_facts(text: str) -> tuple[dict[str, list], str] | None:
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


def _int_arg(t: Term) -> int | None:
    return t if isinstance(t, int) and not isinstance(t, bool) else None


def _pred_spec(args: tuple) -> tuple[str, int] | None:
    """(name, arity) from ``p, 1`` / ``p/1`` / Progol mode ``N, p(+t)`` arguments."""
    if len(args) == 2 and isinstance(args[0], str) and _int_arg(args[1]) is not None:
        return args[0], args[1]
    if len(args) == 1 and isinstance(args[0], Struct) and args[0].functor == "/" \
            and isinstance(args[0].args[0], str) and _int_arg(args[0].args[1]) is not None:
        return args[0].args[0], args[0].args[1]
    if len(args) == 2 and isinstance(args[1], Struct):  # modeh(*, p(+t))
        return args[1].functor, len(args[1].args)
    if len(args) == 2 and isinstance(args[1], str):      # modeh(*, p) : arity 0
        return args[1], 0
    return None


_IGNORED_FLAGS = {
    "allow_singletons", "non_datalog", "enable_recursion", "enable_pi", "max_vars",
    "recall", "bounded", "non_magic", "singleton_vars", "max_ho", "functional", "irreflexive",
    "asymmetric", "antitransitive", "antitriangular", "unique_in", "unique_out", "countk",
    "direction", "type", "determination", "max_rules_body", "body_size",
}
_UNSUPPORTED_BIAS = {"numerical_pred", "magic_value_type", "magic_type", "constant",
                     "invented", "lazy_body_pred"}


#: Declarations that change what a program means (recursion, invented predicates, constants,
#: numbers): an error for relational tasks, which are learned non-recursively without them.
_SEMANTIC_FLAGS = {"enable_recursion", "enable_pi", "non_datalog", "max_ho"}


@dataclass
class _Bias:
    head: tuple[str, int, Clause]
    body: list[tuple[str, int, Clause]]
    max_body: int | None
    max_clauses: int | None
    max_literals: int | None
    warnings: list[str]
    types: dict[str, tuple[str, ...]] = field(default_factory=dict)
    directions: dict[str, tuple[str, ...]] = field(default_factory=dict)
    max_vars: int | None = None
    #: (flag name, file:line:column) of every flag seen, judged once the task's kind is known
    flags: list[tuple[str, str]] = field(default_factory=list)
    allow_singletons: bool = False

    @property
    def relational(self) -> bool:
        return self.head[1] != 1 or any(b[1] != 1 for b in self.body)


def _tuple_items(t: Term) -> tuple | None:
    """``(a,b)`` / ``(a,)`` / ``a`` -> ('a', 'b') / ('a',) / ('a',); None if not atoms."""
    if isinstance(t, Struct) and t.functor in (",", "()"):
        out: list = []
        for a in t.args:
            sub = _tuple_items(a) if isinstance(a, Struct) else (a,)
            if sub is None:
                return None
            out.extend(sub)
        items = tuple(out)
    else:
        items = (t,)
    return items if all(isinstance(x, str) for x in items) else None


def _parse_bias(text: str, fname: str) -> _Bias:
    warns: list[str] = []
    # ASP directives (#show, #defined...) are not Prolog; blank them, keep line numbers.
    def blank(m: re.Match) -> str:
        ln = text.count("\n", 0, m.start()) + 1
        warns.append(f"{fname}:{ln}: ignored ASP directive {m.group().strip()!r}")
        return ""
    text = _ASP_LINE.sub(blank, text)
    prog = parse_program(text, fname, raw_directives=True)
    heads: list[tuple[str, int, Clause]] = []
    body: list[tuple[str, int, Clause]] = []
    settings: dict[str, int] = {}
    types: dict[str, tuple[str, ...]] = {}
    dirs: dict[str, tuple[str, ...]] = {}
    flags: list[tuple[str, str]] = []
    for d in prog.directives:
        warns.append(f"{fname}:{d.line}:{d.column}: ignored directive/constraint "
                     f"(hypothesis constraints are not supported)")
    for c in prog.clauses:
        name, args = c.head.predicate, c.head.args
        loc = f"{fname}:{c.line}:{c.column}"
        if c.body != TRUE:
            warns.append(f"{loc}: ignored rule for {name}/{len(args)} in bias")
            continue
        if name in ("head_pred", "modeh", "body_pred", "modeb"):
            spec = _pred_spec(args)
            if spec is None:
                raise TaskError(f"{loc}: cannot read declaration {name}/{len(args)} "
                                f"(expected {name}(name,arity))")
            pname, arity = spec
            if arity < 1:
                raise UnsupportedTaskError(f"{loc}: unsupported: {name}({pname},{arity}) — "
                                           f"predicates need at least one argument")
            if name in ("body_pred", "modeb") and pname in _BUILTIN_GOALS:
                raise UnsupportedTaskError(
                    f"{loc}: unsupported: {name}({pname},{arity}) — {pname}/{arity} is a "
                    f"Prolog builtin; body predicates must be defined in bk.pl")
            (heads if name in ("head_pred", "modeh") else body).append((pname, arity, c))
        elif name in ("max_body", "max_clauses", "max_rules", "max_literals", "max_size",
                      "max_vars"):
            if len(args) != 1 or _int_arg(args[0]) is None or args[0] < 0:
                raise TaskError(f"{loc}: {name} needs one non-negative integer")
            key = {"max_rules": "max_clauses", "max_size": "max_literals"}.get(name, name)
            settings[key] = args[0]
            if name == "max_vars":
                flags.append((name, loc))
        elif name in ("type", "direction"):
            items = _tuple_items(args[1]) if len(args) == 2 and isinstance(args[0], str) \
                else None
            if items is None:
                raise TaskError(f"{loc}: cannot read {name}/{len(args)} (expected "
                                f"{name}(pred,(a,b,...)))")
            if name == "direction" and any(x not in ("in", "out") for x in items):
                raise TaskError(f"{loc}: direction arguments must be 'in' or 'out'")
            (types if name == "type" else dirs)[args[0]] = items
        elif name in _UNSUPPORTED_BIAS:
            raise UnsupportedTaskError(f"{loc}: unsupported bias declaration {name}/{len(args)}"
                                       f" (numerical/constant learning is not supported)")
        elif name in _IGNORED_FLAGS:
            flags.append((name, loc))
        else:
            flags.append(("?" + name + f"/{len(args)}", loc))
    if not heads:
        raise TaskError(f"{fname}: no head_pred/2 declaration (e.g. head_pred(rlc_isFatal,1).)")
    names = {h[0] for h in heads}
    if len(names) > 1:
        c = heads[1][2]
        raise UnsupportedTaskError(f"{fname}:{c.line}:{c.column}: unsupported: more than one "
                                   f"head_pred ({', '.join(sorted(names))}); one target per task")
    seen: set[str] = set()
    uniq = []
    recursive = None
    for b in body:
        if b[0] == heads[0][0]:
            recursive = b
            continue
        if b[0] not in seen:
            seen.add(b[0])
            uniq.append(b)
    bias = _Bias(heads[0], uniq, settings.get("max_body"), settings.get("max_clauses"),
                 settings.get("max_literals"), warns, types, dirs, settings.get("max_vars"),
                 flags, any(f[0] == "allow_singletons" for f in flags))
    rel = bias.relational or (recursive is not None and recursive[1] != 1)
    if recursive is not None:
        loc = f"{fname}:{recursive[2].line}:{recursive[2].column}"
        if rel:
            raise UnsupportedTaskError(f"{loc}: unsupported: head predicate {recursive[0]} as "
                                       f"a body predicate (recursion); relational rules are "
                                       f"learned non-recursively")
        warns.append(f"{loc}: head predicate {recursive[0]} as a body predicate (recursion) "
                     f"has no effect on monadic tasks (ignored)")
    for flag, loc in flags:
        if flag.startswith("?"):
            if rel:
                raise UnsupportedTaskError(f"{loc}: unsupported bias declaration {flag[1:]}")
            warns.append(f"{loc}: ignored unknown bias declaration {flag[1:]}")
        elif rel and flag in _SEMANTIC_FLAGS:
            raise UnsupportedTaskError(f"{loc}: unsupported bias declaration {flag} (relational "
                                       f"rules are learned non-recursively, without invented "
                                       f"predicates)")
        elif rel and flag in ("max_vars", "allow_singletons"):
            continue
        elif rel:
            warns.append(f"{loc}: {flag} is a pruning hint only; ignored (the search is "
                         f"complete without it)")
        else:
            warns.append(f"{loc}: {flag} has no effect on monadic tasks (ignored)")
    return bias


# ----------------------------------------------------------------------- BK evaluation
class _NeedsClingo(Exception):
    """The python evaluator cannot handle a construct; the message says which."""


def _constants_in(t: object, out: set) -> None:
    if isinstance(t, (Atom, Struct)):
        for a in t.args:
            _constants_in(a, out)
    elif isinstance(t, (And, Or)):
        for a in t.items:
            _constants_in(a, out)
    elif isinstance(t, Not):
        _constants_in(t.formula, out)
    elif isinstance(t, IfThenElse):
        _constants_in(t.cond, out)
        _constants_in(t.then, out)
        _constants_in(t.orelse, out)
    elif isinstance(t, (str, int, float)) and not isinstance(t, bool):
        out.add(t)


class _PyEngine:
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
        # predicates given only by ground unary facts (``_split_unary_facts``): their masks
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
            raise _NeedsClingo(f"recursive predicate {name}/{arity}")
        self.busy.add(key)
        clauses = self.index.get(key, [])
        if arity not in (0, 1):
            raise _NeedsClingo(f"predicate {name}/{arity}")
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
                    raise _NeedsClingo(f"{self.fname}:{c.line}: compound argument in {name}/1")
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
            if f.predicate in _BUILTIN_GOALS:
                raise _NeedsClingo(f"{self.fname}:{c.line}: builtin {f.predicate}/{f.arity}")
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
            raise _NeedsClingo(f"{self.fname}:{c.line}: goal {f.predicate}/{f.arity} over "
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
        raise _NeedsClingo(f"unsupported goal {f!r}")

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


_BUILTIN_GOALS = {"=", "\\=", "==", "\\==", "<", ">", "=<", ">=", "is", "=:=", "=\\=", "@<",
                  "@>", "@=<", "@>=", "member", "call", "findall", "length", "succ", "plus",
                  "between", "atom", "number", "integer", "var", "nonvar"}


# ----------------------------------------------------------------------- clingo engine
_ASP_ID = re.compile(r"^[a-z][A-Za-z0-9_]*$")
_ASP_CMP = {"=": "=", "\\=": "!=", "==": "=", "\\==": "!=", "<": "<", ">": ">", "=<": "<=",
            ">=": ">=", "is": "=", "=:=": "=", "=\\=": "!="}
_ASP_ARITH = {"+": "+", "-": "-", "*": "*", "//": "/", "/": "/", "mod": "\\"}


class _AspWriter:
    """Prolog clauses -> an ASP program (stratified negation; cuts dropped)."""

    def __init__(self, fname: str, warn: list[str]) -> None:
        self.fname, self.warn = fname, warn
        self.aux = 0
        self.rules: list[str] = []
        self.pred_names: dict[str, str] = {}

    def pname(self, name: str) -> str:
        if _ASP_ID.match(name) and not name.startswith("sil_"):
            return name
        if name not in self.pred_names:
            self.pred_names[name] = f"sil_p{len(self.pred_names)}"
        return self.pred_names[name]

    def term(self, t: Term, c: Clause, renames: dict[str, str]) -> str:
        if isinstance(t, Var):
            if t.name == "_":
                self.aux += 1
                v = f"Sil_anon{self.aux}"
                renames[v] = v
                return v
            return renames.setdefault(t.name, "V" + t.name.lstrip("_"))
        if isinstance(t, bool):
            return str(t).lower()
        if isinstance(t, int):
            return str(t)
        if isinstance(t, float):
            if t.is_integer():
                return str(int(t))
            raise UnsupportedTaskError(f"{self.fname}:{c.line}:{c.column}: non-integer number "
                                       f"{t!r}: clingo has integers only")
        if isinstance(t, str):
            return t if _ASP_ID.match(t) else '"' + t.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if t.functor in _ASP_ARITH and len(t.args) == 2:
            return f"({self.term(t.args[0], c, renames)}{_ASP_ARITH[t.functor]}" \
                   f"{self.term(t.args[1], c, renames)})"
        if t.functor == "-" and len(t.args) == 1:
            return f"-({self.term(t.args[0], c, renames)})"
        if t.functor == "$string":
            return '"' + str(t.args[0]).replace("\\", "\\\\").replace('"', '\\"') + '"'
        fn = t.functor if _ASP_ID.match(t.functor) else self.pname(t.functor)
        return fn + "(" + ",".join(self.term(a, c, renames) for a in t.args) + ")"

    def atom(self, a: Atom, c: Clause, renames: dict[str, str]) -> tuple[str, bool]:
        """ASP text of a goal and whether it binds its variables (a positive ordinary atom)."""
        if a.predicate in _ASP_CMP and a.arity == 2:
            l, r = (self.term(x, c, renames) for x in a.args)
            return f"{l}{_ASP_CMP[a.predicate]}{r}", a.predicate in ("=", "is", "==", "=:=")
        if a.predicate in _BUILTIN_GOALS:
            raise UnsupportedTaskError(f"{self.fname}:{c.line}:{c.column}: unsupported builtin "
                                       f"{a.predicate}/{a.arity} in the BK")
        if not a.args:
            return self.pname(a.predicate), True
        return self.pname(a.predicate) + "(" + ",".join(
            self.term(x, c, renames) for x in a.args) + ")", True

    def dnf(self, f: Formula, c: Clause, renames: dict[str, str]) -> list[list[tuple[str, bool, bool]]]:
        """Disjunctive normal form: list of conjunctions of (text, positive, binds)."""
        if isinstance(f, Atom):
            txt, binds = self.atom(f, c, renames)
            return [[(txt, True, binds)]]
        if isinstance(f, Cut):
            return [[]]
        if isinstance(f, And):
            out: list[list[tuple[str, bool, bool]]] = [[]]
            for x in f.items:
                out = [a + b for a in out for b in self.dnf(x, c, renames)]
            return out
        if isinstance(f, Or):
            out = []
            for x in f.items:
                out.extend(self.dnf(x, c, renames))
            return out
        if isinstance(f, Not):
            g = f.formula
            if isinstance(g, Atom) and g.predicate not in _ASP_CMP:
                txt, _ = self.atom(g, c, renames)
                return [[(txt, False, False)]]
            return [[(self.aux_pred(g, c, renames), False, False)]]
        if isinstance(f, IfThenElse):
            cond = f.cond
            return self.dnf(And((cond, f.then)), c, renames) + \
                self.dnf(And((Not(cond), f.orelse)), c, renames)
        raise UnsupportedTaskError(f"{self.fname}:{c.line}: unsupported goal in the BK")

    def aux_pred(self, g: Formula, c: Clause, renames: dict[str, str]) -> str:
        """A fresh predicate true when ``g`` holds, over the variables ``g`` shares."""
        self.aux += 1
        sub: dict[str, str] = dict(renames)
        conjs = self.dnf(g, c, sub)
        shared = sorted(v for v in set(sub.values()) if v in set(renames.values()))
        name = f"sil_aux{self.aux}"
        head = name + ("(" + ",".join(shared) + ")" if shared else "")
        for conj in conjs:
            self.rules.append(self._rule(head, conj, set(sub.values())))
        return head

    def _rule(self, head: str, conj: list[tuple[str, bool, bool]], variables: set[str]) -> str:
        body = [("" if pos else "not ") + txt for txt, pos, _ in conj]
        bound: set[str] = set()
        for txt, pos, binds in conj:
            if pos and binds:
                bound.update(re.findall(r"\b(V[A-Za-z0-9_]*|Sil_anon\d+)\b", txt))
        need = set(re.findall(r"\b(V[A-Za-z0-9_]*|Sil_anon\d+)\b", head + " " + " ".join(body)))
        for v in sorted(need - bound):
            body.append(f"sil_dom({v})")
        return head + (" :- " + ", ".join(body) if body else "") + "."

    def clause(self, c: Clause) -> None:
        renames: dict[str, str] = {}
        head_txt, _ = self.atom(c.head, c, renames)
        if c.body == TRUE:
            self.rules.append(self._rule(head_txt, [], set()))
            return
        items = c.body.items if isinstance(c.body, And) else (c.body,)
        if any(isinstance(x, Cut) for x in items[:-1]):
            self.warn.append(f"{self.fname}:{c.line}:{c.column}: cut before the end of a body: "
                             f"clingo treats it as true (Prolog commit semantics not modelled)")
        for conj in self.dnf(c.body, c, renames):
            self.rules.append(self._rule(head_txt, conj, set(renames.values())))


def _clingo_eval(prog: Program, domain: list, consts: set, preds: list[str],
                 warn: list[str]) -> dict[str, int]:
    import clingo  # noqa: PLC0415  # lazy: 0.02 s; only a BK our evaluator cannot handle needs it

    w = _AspWriter(prog.filename, warn)
    for c in prog.clauses:
        w.clause(c)
    where = Clause(Atom("sil_dom"), TRUE, 0, 0)
    for k in consts:
        if isinstance(k, float) and not k.is_integer():
            continue  # not a domain element clingo can represent
        w.rules.append(f"sil_dom({w.term(k, where, {})}).")
    text = "\n".join(w.rules)
    msgs: list[str] = []
    ctl = clingo.Control(["--models=2", "--warn=none"], logger=lambda code, msg: msgs.append(msg))
    try:
        ctl.add("base", [], text)
        ctl.ground([("base", [])])
    except RuntimeError as exc:
        raise TaskError(f"{prog.filename}: clingo could not ground the BK: "
                        f"{(msgs[-1] if msgs else str(exc)).strip()}") from None
    models: list[list] = []
    with ctl.solve(yield_=True) as handle:
        for m in handle:
            models.append(m.symbols(atoms=True))
            if len(models) >= 2:
                break
    if not models:
        raise TaskError(f"{prog.filename}: the BK has no answer set (inconsistent)")
    if len(models) > 1:
        warn.append(f"{prog.filename}: the BK has several answer sets (non-stratified "
                    f"negation); the first is used")
    dom_index: dict[object, list[int]] = {}
    for i, c in enumerate(domain):
        dom_index.setdefault(c, []).append(i)
    want = {w.pname(p): p for p in preds}
    out = {p: 0 for p in preds}
    for sym in models[0]:
        if sym.name in want and len(sym.arguments) == 1:
            a = sym.arguments[0]
            if a.type == clingo.SymbolType.Number:
                key: object = a.number
            elif a.type == clingo.SymbolType.String:
                key = a.string
            elif a.type == clingo.SymbolType.Function and not a.arguments:
                key = a.name
            else:
                continue
            for i in dom_index.get(key, ()):
                out[want[sym.name]] |= 1 << i
    return out


def _load_relational(root: Path, bias: _Bias, bk: Program, exs: Program, warn: list[str],
                     engine: str, sha: str):
    """A task with relations: examples as tuples, the BK ground into facts per predicate."""
    head, h_ar = bias.head[0], bias.head[1]
    exs_name = str(root / "exs.pl")
    examples, pos, neg = read_examples(exs, exs_name, head, h_ar)
    if not pos:
        raise TaskError(f"{exs_name}: no positive examples (pos({head}(...)).) — nothing to "
                        f"learn")
    for p, types in bias.types.items():
        ar = h_ar if p == head else next((b[1] for b in bias.body if b[0] == p), None)
        if ar is not None and len(types) != ar:
            raise TaskError(f"{root / 'bias.pl'}: type({p},...) has {len(types)} types for "
                            f"arity {ar}")
    preds = {b[0]: b[1] for b in bias.body}
    defined = bk.predicates() | bk.dynamic()
    for b in bias.body:
        if (b[0], b[1]) not in defined:
            warn.append(f"{root / 'bias.pl'}:{b[2].line}:{b[2].column}: body predicate "
                        f"{b[0]}/{b[1]} has no clause in bk.pl: false everywhere")
    facts: dict[str, list[tuple]] = {p: [] for p in preds}
    ground = all(c.body == TRUE and all(isinstance(a, (str, int)) and not isinstance(a, bool)
                                         for a in c.head.args)
                 for c in bk.clauses if c.head.predicate in preds)
    used = "python"
    if ground and engine != "clingo":
        for c in bk.clauses:
            if c.head.predicate in preds and c.head.arity == preds[c.head.predicate]:
                facts[c.head.predicate].append(tuple(c.head.args))
    else:
        if engine == "python":
            raise UnsupportedTaskError(f"{root / 'bk.pl'}: the python BK engine reads ground "
                                       f"facts only for relational tasks; use engine 'clingo'")
        used = "clingo"
        facts = _clingo_facts(bk, preds, examples, warn)
    for p in facts:
        facts[p] = list(dict.fromkeys(facts[p]))
    return RelTask(str(root), head, h_ar, preds, dict(bias.types), dict(bias.directions),
                   examples, pos, neg, facts, bias.max_vars, bias.max_body, bias.max_clauses,
                   bias.max_literals, used, sha, warn,
                   allow_singletons=bias.allow_singletons)


def _clingo_facts(prog: Program, preds: dict[str, int], examples: list[tuple],
                  warn: list[str]) -> dict[str, list[tuple]]:
    """Ground the BK with clingo; the atoms of the body predicates as tuples."""
    import clingo  # noqa: PLC0415  # lazy: 0.02 s; only relational BKs with rules need it

    w = _AspWriter(prog.filename, warn)
    for c in prog.clauses:
        w.clause(c)
    consts: set = set()
    for c in prog.clauses:
        _constants_in(c.head, consts)
        _constants_in(c.body, consts)
    for ex in examples:
        consts.update(ex)
    where = Clause(Atom("sil_dom"), TRUE, 0, 0)
    for k in consts:
        if isinstance(k, float) and not k.is_integer():
            continue
        w.rules.append(f"sil_dom({w.term(k, where, {})}).")
    msgs: list[str] = []
    ctl = clingo.Control(["--models=1", "--warn=none"], logger=lambda code, msg: msgs.append(msg))
    try:
        ctl.add("base", [], "\n".join(w.rules))
        ctl.ground([("base", [])])
    except RuntimeError as exc:
        raise TaskError(f"{prog.filename}: clingo could not ground the BK: "
                        f"{(msgs[-1] if msgs else str(exc)).strip()}") from None
    want = {w.pname(p): p for p in preds}
    out: dict[str, list[tuple]] = {p: [] for p in preds}
    found = False
    with ctl.solve(yield_=True) as handle:
        for m in handle:
            found = True
            for sym in m.symbols(atoms=True):
                p = want.get(sym.name)
                if p is None or len(sym.arguments) != preds[p]:
                    continue
                vals = []
                for a in sym.arguments:
                    if a.type == clingo.SymbolType.Number:
                        vals.append(a.number)
                    elif a.type == clingo.SymbolType.String:
                        vals.append(a.string)
                    elif a.type == clingo.SymbolType.Function and not a.arguments:
                        vals.append(a.name)
                    else:
                        vals = None
                        break
                if vals is not None:
                    out[p].append(tuple(vals))
            break
    if not found:
        raise TaskError(f"{prog.filename}: the BK has no answer set (inconsistent)")
    return out


def _declared_negations(bk: Program, body: list[str]) -> frozenset[str]:
    """Body predicates p with a body predicate q defined only by ``q(X) :- not(p(X))``."""
    declared = set(body)
    by_head: dict[str, list[Clause]] = {}
    for c in bk.clauses:
        by_head.setdefault(c.head.predicate, []).append(c)
    out = set()
    for q in body:
        cl = by_head.get(q, [])
        if len(cl) != 1 or cl[0].head.arity != 1 or not isinstance(cl[0].head.args[0], Var):
            continue
        c = cl[0]
        items = [x for x in (c.body.items if isinstance(c.body, And) else (c.body,))
                 if not isinstance(x, Cut)]
        if len(items) == 1 and isinstance(items[0], Not) and isinstance(items[0].formula, Atom):
            a = items[0].formula
            if a.arity == 1 and a.args[0] == c.head.args[0] and a.predicate in declared \
                    and a.predicate != q:
                out.add(a.predicate)
    return frozenset(out)


# ----------------------------------------------------------------------------- loading
def load_task(folder: str | Path, *, engine: str = "auto",
              allow_unknown_constants: bool = False) -> Task:
    """Read a Popper task folder and evaluate its BK into coverage bitsets.

    Raises :class:`TaskError` (bad folder, with file:line:column) or
    :class:`UnsupportedTaskError` (a non-monadic declaration or construct).
    """
    if engine not in BK_ENGINES:
        raise ValueError(f"engine must be one of {BK_ENGINES}")
    root = Path(folder)
    if not root.is_dir():
        raise TaskError(f"{root}: not a task folder (expected a directory with bias.pl, bk.pl, "
                        f"exs.pl)")
    texts, digest = {}, hashlib.sha256()
    for name in ("bias.pl", "bk.pl", "exs.pl"):
        text, raw = _read(root / name)
        texts[name] = text
        digest.update(name.encode() + b"\0" + text.encode("utf-8") + b"\0")
    bk_name = str(root / "bk.pl")
    try:
        bias = _parse_bias(texts["bias.pl"], str(root / "bias.pl"))
        split = None if bias.relational else _split_unary_facts(texts["bk.pl"])
        bk = parse_program(texts["bk.pl"] if split is None else split[1], bk_name)
        facts = {} if split is None else split[0]
        if facts and any(c.head.arity == 1 and c.head.predicate in facts for c in bk.clauses):
            # a predicate with facts and rules: clause order matters (cuts); parse it whole
            bk, facts = parse_program(texts["bk.pl"], bk_name), {}
        exs = parse_program(texts["exs.pl"], str(root / "exs.pl"))
    except PrologSyntaxError as exc:
        raise TaskError(str(exc)) from None
    warn = list(bias.warnings)
    head = bias.head[0]
    body = [b[0] for b in bias.body]
    if bias.relational:
        return _load_relational(root, bias, bk, exs, warn, engine, digest.hexdigest())

    # examples
    exs_name = str(root / "exs.pl")
    rows, pos, neg = read_examples(exs, exs_name, head, 1)
    constants: list[object] = [r[0] for r in rows]
    for d in exs.directives:
        warn.append(f"{exs_name}:{d.line}:{d.column}: directive ignored")
    if not pos:
        raise TaskError(f"{exs_name}: no positive examples (pos({head}(...)).) — nothing to learn")
    if pos & neg:
        warn.append(f"{exs_name}: an example is both positive and negative")

    # unknown constants: the BK must mention every example constant
    known: set = set()
    for consts_of_p in facts.values():
        known.update(consts_of_p)
    for c in bk.clauses:
        args = c.head.args
        if c.body == TRUE and len(args) == 1 and isinstance(args[0], (str, int)):
            known.add(args[0])  # the common ground fact, without the recursive walk
            continue
        _constants_in(c.head, known)
        _constants_in(c.body, known)
    unknown = [c for c in dict.fromkeys(constants) if c not in known]
    if unknown:
        line = next(c.line for c in exs.clauses if c.head.args and isinstance(
            c.head.args[0], Struct) and c.head.args[0].args[0] == unknown[0])
        msg = (f"{exs_name}:{line}: example over constant {unknown[0]!r} that bk.pl never "
               f"mentions ({len(unknown)} such constant(s)); declare it, e.g. "
               f"scenario({unknown[0]}).")
        if not allow_unknown_constants:
            raise TaskError(msg + " — or pass allow_unknown_constants / "
                                  "--allow-unknown-constants to treat it as all-false")
        warn.append(msg)

    # BK evaluation
    domain = list(dict.fromkeys(constants))
    defined = bk.predicates() | bk.dynamic() | {(p, 1) for p in facts}
    for b in bias.body:
        if (b[0], 1) not in defined:
            warn.append(f"{root / 'bias.pl'}:{b[2].line}:{b[2].column}: body predicate "
                        f"{b[0]}/1 has no clause in bk.pl: false everywhere")
    negated = _declared_negations(bk, body)
    intensional = frozenset(c.head.predicate for c in bk.clauses
                            if c.body != TRUE and c.head.arity == 1)
    used = "python"
    dom_cov: dict[str, int] = {}
    if engine in ("auto", "python"):
        py = _PyEngine(bk, domain, warn, facts)
        try:
            dom_cov = {p: py.pred(p, 1) for p in body}
        except _NeedsClingo as exc:
            if engine == "python":
                raise UnsupportedTaskError(f"{root / 'bk.pl'}: the python BK engine does not "
                                           f"support {exc}; use engine 'clingo'") from None
            used = "clingo"
    else:
        used = "clingo"
    if used == "clingo":
        consts: set = set(known) | set(domain)
        if facts:  # clingo needs the whole program
            try:
                bk = parse_program(texts["bk.pl"], bk_name)
            except PrologSyntaxError as exc:
                raise TaskError(str(exc)) from None
        raw = _clingo_eval(bk, domain, consts, body, warn)
        dom_cov = raw
        # clingo's result is already over examples (handles repeated constants)
        coverage = raw
    else:
        index = {c: i for i, c in enumerate(domain)}
        if len(domain) == len(constants):
            coverage = dom_cov
        else:
            coverage = {}
            for p, m in dom_cov.items():
                bits = 0
                for i, c in enumerate(constants):
                    if m >> index[c] & 1:
                        bits |= 1 << i
                coverage[p] = bits
    return Task(str(root), head, tuple(body), tuple(constants), pos, neg, coverage,
                intensional & set(body), bias.max_body, bias.max_clauses, bias.max_literals,
                used, digest.hexdigest(), warn, negated)


def read_examples(exs: Program, exs_name: str, head: str, arity: int) -> tuple[list[tuple], int, int]:
    """The examples of ``exs.pl``: their argument tuples in file order and the bitmasks of the
    positive and the negative ones; a clause that is not ``pos(head(c1, ...))`` or
    ``neg(...)`` over constants is an error naming file:line:column."""
    examples: list[tuple] = []
    pos = neg = 0
    for c in exs.clauses:
        loc = f"{exs_name}:{c.line}:{c.column}"
        kind = c.head.predicate
        if kind not in ("pos", "neg") or c.head.arity != 1 or c.body != TRUE:
            raise TaskError(f"{loc}: expected pos(...) or neg(...), found "
                            f"{kind}/{c.head.arity}{' with a body' if c.body != TRUE else ''}")
        ex = c.head.args[0]
        if isinstance(ex, Struct):
            pname, args = ex.functor, ex.args
        elif isinstance(ex, str):
            pname, args = ex, ()
        else:
            raise TaskError(f"{loc}: an example must be an atom such as {head}(s1)")
        if pname != head or len(args) != arity:
            raise TaskError(f"{loc}: example over undeclared predicate {pname}/{len(args)} "
                            f"(bias.pl declares head_pred({head},{arity}))")
        for a in args:
            if not isinstance(a, (str, int)) or isinstance(a, bool):
                raise TaskError(f"{loc}: example {head}(...) must be over a constant, not "
                                f"{'a variable' if isinstance(a, Var) else 'a compound term'}")
        bit = 1 << len(examples)
        examples.append(tuple(args))
        if kind == "pos":
            pos |= bit
        else:
            neg |= bit
    return examples, pos, neg
