"""The clingo BK engine: Prolog clauses written as an ASP program, grounded by clingo (for BK
the python engine cannot evaluate, and relational BK with rules)."""
from __future__ import annotations

import re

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
    Term,
    Var,
)
from sil_sumo.logic.task_bias import BUILTIN_GOALS
from sil_sumo.logic.task_model import TaskError, UnsupportedTaskError, constants_in

_ASP_ID = re.compile(r"^[a-z][A-Za-z0-9_]*$")
_ASP_CMP = {"=": "=", "\\=": "!=", "==": "=", "\\==": "!=", "<": "<", ">": ">", "=<": "<=",
            ">=": ">=", "is": "=", "=:=": "=", "=\\=": "!="}
_ASP_ARITH = {"+": "+", "-": "-", "*": "*", "//": "/", "/": "/", "mod": "\\"}


class AspWriter:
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
        if a.predicate in BUILTIN_GOALS:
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


def clingo_eval(prog: Program, domain: list, consts: set, preds: list[str],
                warn: list[str]) -> dict[str, int]:
    import clingo  # noqa: PLC0415  # lazy: 0.02 s; only a BK our evaluator cannot handle needs it

    w = AspWriter(prog.filename, warn)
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


def clingo_facts(prog: Program, preds: dict[str, int], examples: list[tuple],
                 warn: list[str]) -> dict[str, list[tuple]]:
    """Ground the BK with clingo; the atoms of the body predicates as tuples."""
    import clingo  # noqa: PLC0415  # lazy: 0.02 s; only relational BKs with rules need it

    w = AspWriter(prog.filename, warn)
    for c in prog.clauses:
        w.clause(c)
    consts: set = set()
    for c in prog.clauses:
        constants_in(c.head, consts)
        constants_in(c.body, consts)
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
