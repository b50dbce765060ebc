"""The import graph follows the pipeline (docs/architecture.md): arrows point down, no cycles.

Every ``import`` statement of ``sil_sumo/`` and ``converters/`` is read with ``ast`` (module- and
function-level alike, no exemptions). A module may import from its own layer or below; the
graph of project imports has no cycle; a function-level import is allowed only for a heavy,
optional dependency (``LAZY``) or a project module that loads one at import time, and carries a
``# lazy: <reason>`` comment.
"""
from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Layers, bottom first: (layer, module prefixes). The most specific prefix decides.
LAYERS: tuple[tuple[int, tuple[str, ...]], ...] = (
    (0, ("sil_sumo.core",)),
    (1, ("converters", "sil_sumo.logic", "sil_sumo.metrics")),
    (2, ("sil_sumo.sim", "sil_sumo.cache")),
    (3, ("sil_sumo.policies",)),
    (4, ("sil_sumo.episode",)),
    (5, ("sil_sumo.envs", "sil_sumo.training", "sil_sumo.plugin", "sil_sumo.suite")),
    (6, ("sil_sumo.experiments",)),
    (7, ("sil_sumo.commands", "sil_sumo.cli", "sil_sumo.__main__", "sil_sumo")),
)
#: Dependencies that may be imported inside functions, each for the reason its comment gives:
#: they cost 0.2-2 s to import (measured with ``python -X importtime``: torch 1.8 s, scipy.signal
#: 2.1 s, matplotlib.pyplot 0.5 s, pandas 0.25-0.45 s, libsumo 0.3 s, traci 0.17 s) and the
#: fast commands (``--help``, ``learn``, ``stats``, ``explain``) must not pay for them.
#: numpy (0.1-0.15 s), clingo and sumolib (0.02-0.15 s) too: the rule learner's exact mode needs
#: none of them, and ``learn --task`` must finish faster than Popper's whole process (0.29 s).
#: ad_rss (0.11 s, a C++ library and its boost converters): the RSS judge is opt-in (--rss).
LAZY: frozenset[str] = frozenset({"torch", "ray", "matplotlib", "scipy", "traci", "pandas", "libsumo",
                                  "numpy", "clingo", "sumolib", "ad_rss"})


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in ("sil_sumo", "converters"):
        for p in (ROOT / pkg).rglob("*.py"):
            name = ".".join(p.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = p
    return out


MODULES = _modules()


def layer(module: str) -> int:
    best = (-1, -1)
    for n, prefixes in LAYERS:
        for pre in prefixes:
            if module == pre or module.startswith(pre + "."):
                best = max(best, (len(pre), n))
    assert best[1] >= 0, f"{module} is in no layer: add it to LAYERS (and to docs/architecture.md)"
    return best[1]


def _imports(module: str, path: Path | None = None) -> list[tuple[str, int, bool, str]]:
    """(imported name, line, function-level, the line's text) of every import in ``module``."""
    path = path or MODULES[module]
    text = path.read_text()
    tree = ast.parse(text)
    lines = text.splitlines()
    top = {id(n) for n in tree.body}
    for node in tree.body:   # `if TYPE_CHECKING:` / try blocks at module level count as top level
        if isinstance(node, (ast.If, ast.Try)):
            top |= {id(n) for n in ast.walk(node)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
                base = ".".join(pkg[: len(pkg) - node.level + 1] + ([base] if base else []))
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        for name in names:
            out.append((name, node.lineno, id(node) not in top, lines[node.lineno - 1]))
    return out


def _project(name: str) -> str | None:
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _graph() -> dict[str, set[str]]:
    g: dict[str, set[str]] = defaultdict(set)
    for m in MODULES:
        for name, *_ in _imports(m):
            target = _project(name)
            if target and target != m:
                g[m].add(target)
    return g


def _heavy() -> set[str]:
    """Project modules that load a ``LAZY`` dependency when imported (directly or through others)."""
    top: dict[str, set[str]] = defaultdict(set)
    heavy = set()
    for m in MODULES:
        for name, _, fn, _ in _imports(m):
            if fn:
                continue
            if name.split(".")[0] in LAZY:
                heavy.add(m)
            elif (t := _project(name)) and t != m:
                top[m].add(t)
    changed = True
    while changed:
        changed = False
        for m, targets in top.items():
            if m not in heavy and targets & heavy:
                heavy.add(m)
                changed = True
    return heavy


def test_every_module_is_in_a_layer() -> None:
    for m in MODULES:
        layer(m)


def test_no_module_imports_a_layer_above_it() -> None:
    upward = [f"{MODULES[m].relative_to(ROOT)}:{line}: {m} (layer {layer(m)}) imports {t} (layer {layer(t)})"
              for m in MODULES for name, line, _, _ in _imports(m)
              if (t := _project(name)) and layer(t) > layer(m)]
    assert not upward, "\n".join(upward)


def test_the_import_graph_has_no_cycle() -> None:
    g = _graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:   # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in list(MODULES):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_function_level_imports_are_only_for_heavy_optional_dependencies() -> None:
    heavy = _heavy()
    bad = []
    for m in MODULES:
        for name, line, fn, text in _imports(m):
            if not fn:
                continue
            target = _project(name)
            ok = (name.split(".")[0] in LAZY) if target is None else (target in heavy)
            if not ok or "# lazy:" not in text:
                bad.append(f"{MODULES[m].relative_to(ROOT)}:{line}: {text.strip()}")
    assert not bad, "function-level imports that are not of a heavy optional dependency, or lack " \
                    "a '# lazy: reason' comment:\n" + "\n".join(bad)


def test_a_function_level_import_is_found(tmp_path: Path) -> None:
    """The checks above can fail: function-level imports and an upward import are seen."""
    probe = tmp_path / "probe.py"
    probe.write_text("import os\n\n\ndef f():\n    import json\n    from sil_sumo.commands import COMMANDS\n")
    found = _imports("sil_sumo.core.probe", probe)
    assert [(n, fn) for n, _, fn, _ in found] == [("os", False), ("json", True), ("sil_sumo.commands", True)]
    assert layer(_project("sil_sumo.commands")) > layer("sil_sumo.core.probe")
