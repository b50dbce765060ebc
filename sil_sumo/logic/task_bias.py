"""The language bias of a Popper task (``bias.pl``): head and body declarations, types,
directions and settings, with unsupported declarations named by file and line."""
from __future__ import annotations

import re
from dataclasses import dataclass, field

from sil_sumo.logic.prolog import (
    TRUE,
    Clause,
    Struct,
    Term,
    parse_program,
)
from sil_sumo.logic.task_model import TaskError, UnsupportedTaskError

#: An ASP directive line (``#show``...), blanked before parsing.
_ASP_LINE = re.compile(r"^[ \t]*#.*$", re.MULTILINE)

#: Goals the engines treat as built-ins, never as body predicates of the BK.
BUILTIN_GOALS = {"=", "\\=", "==", "\\==", "<", ">", "=<", ">=", "is", "=:=", "=\\=", "@<",
                 "@>", "@=<", "@>=", "member", "call", "findall", "length", "succ", "plus",
                 "between", "atom", "number", "integer", "var", "nonvar"}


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
class Bias:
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


def parse_bias(text: str, fname: str) -> Bias:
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
            if name in ("body_pred", "modeb") and pname in BUILTIN_GOALS:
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
    bias = Bias(heads[0], uniq, settings.get("max_body"), settings.get("max_clauses"),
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
