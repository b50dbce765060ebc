"""Loading a Popper task with relations (``RelTask``): examples as tuples, the BK as ground facts."""
from __future__ import annotations

from pathlib import Path

from sil_sumo.logic.prolog import (
    TRUE,
    Program,
)
from sil_sumo.logic.task_asp import clingo_facts
from sil_sumo.logic.task_bias import Bias
from sil_sumo.logic.task_model import RelTask, TaskError, UnsupportedTaskError, read_examples


def load_relational(root: Path, bias: Bias, bk: Program, exs: Program, warn: list[str],
                    engine: str, sha: str) -> RelTask:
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
        facts = clingo_facts(bk, preds, examples, warn)
    for p in facts:
        facts[p] = list(dict.fromkeys(facts[p]))
    return RelTask(str(root), head, h_ar, preds, dict(bias.types), dict(bias.directions),
                   examples, pos, neg, facts, bias.max_vars, bias.max_body, bias.max_clauses,
                   bias.max_literals, used, sha, warn,
                   allow_singletons=bias.allow_singletons)
