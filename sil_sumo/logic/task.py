"""A Popper task folder (``bias.pl``, ``bk.pl``, ``exs.pl``) read into per-predicate coverage bitsets.

Monadic tasks (head and body predicates of arity 1 over the example variable, as every SIL
task) become a :class:`Task`; tasks with relations a :class:`RelTask` (examples as tuples, the
BK ground into facts). Unsupported declarations raise :class:`UnsupportedTaskError` naming the
file and line. The monadic BK is evaluated once, either by our bitset evaluator (facts and
rules over one variable with ``,``/``;``/``->``/negation/cut, exact Prolog semantics for ground
queries; ground facts read by a line scan, ``split_unary_facts``) or, for anything else
(several variables, other arities, comparisons, recursion), by clingo. Bit ``i`` of every mask
is example ``i`` in ``exs.pl`` order.

This module loads; the parts live beside it: ``task_model`` (``Task``, ``RelTask``, the errors,
the file and example readers), ``task_bias`` (``bias.pl``), ``task_pyengine`` (the bitset
evaluator), ``task_asp`` (the ASP writer and clingo) and ``task_relational`` (``RelTask`` loading).
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from sil_sumo.logic.prolog import (
    TRUE,
    And,
    Atom,
    Clause,
    Cut,
    Not,
    Program,
    PrologSyntaxError,
    Struct,
    Var,
    parse_program,
)
from sil_sumo.logic.task_asp import clingo_eval
from sil_sumo.logic.task_bias import parse_bias
from sil_sumo.logic.task_model import (
    BK_ENGINES,
    RelTask,
    Task,
    TaskError,
    UnsupportedTaskError,
    constants_in,
    read_examples,
    read_task_file,
)
from sil_sumo.logic.task_pyengine import NeedsClingo, PyEngine, split_unary_facts
from sil_sumo.logic.task_relational import load_relational

__all__ = ["TaskError", "UnsupportedTaskError", "Task", "RelTask", "load_task", "read_examples", "BK_ENGINES"]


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
        text, raw = read_task_file(root / name)
        texts[name] = text
        digest.update(name.encode() + b"\0" + text.encode("utf-8") + b"\0")
    bk_name = str(root / "bk.pl")
    try:
        bias = parse_bias(texts["bias.pl"], str(root / "bias.pl"))
        split = None if bias.relational else split_unary_facts(texts["bk.pl"])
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
        return load_relational(root, bias, bk, exs, warn, engine, digest.hexdigest())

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
        constants_in(c.head, known)
        constants_in(c.body, known)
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
        py = PyEngine(bk, domain, warn, facts)
        try:
            dom_cov = {p: py.pred(p, 1) for p in body}
        except NeedsClingo as exc:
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
        raw = clingo_eval(bk, domain, consts, body, warn)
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
