"""OpenSCENARIO XML 1.1 logical scenarios read with ``scenariogeneration`` (ASAM's ALKS set).

What this module does, and nothing else (the runtime mapping is ``sil_sumo.alks``):

- reads a variation file (``ParameterValueDistribution``, deterministic distributions:
  ``DistributionSet``, ``DistributionRange``, ``ValueSetDistribution``) and its template's
  ``ParameterDeclarations`` with their ``ConstraintGroup``s, through
  ``scenariogeneration.xosc.ParseOpenScenario``;
- expands the grid (the cartesian product of the distributions) and keeps the combinations that
  satisfy every parameter's constraints. OpenSCENARIO 1.1: a value must satisfy at least one of its
  parameter's constraint groups, and every ``ValueConstraint`` of that group; constraint values
  may be expressions over other parameters (``${($a + $b) / 3.6}``);
- resolves a template for one assignment (OpenSCENARIO parameter resolution: ``$name`` and
  ``${expression}`` attribute values) and parses the result into ``scenariogeneration`` objects;
- imports an OpenDRIVE road with ``netconvert --opendrive-files``.

Expressions follow OpenSCENARIO 1.1's arithmetic (``+ - * / %``, unary minus, parentheses,
``sqrt round floor ceil pow``) and are evaluated through Python's ``ast`` with only those nodes
allowed. Bad input raises :class:`converters.errors.DatasetError` naming the file and the field.
"""
from __future__ import annotations

import ast
import contextlib
import functools
import io
import itertools
import math
import operator
import random
import re
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from scenariogeneration import xosc
from sumolib import checkBinary

from converters.errors import DatasetError
from converters.netbuild import NETCONVERT_OPTIONS, NetconvertError

#: A parameter reference inside an attribute value or an expression (OpenSCENARIO 1.1).
PARAM_REF = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
#: Functions an OpenSCENARIO 1.1 expression may call.
FUNCTIONS: dict[str, Any] = {"sqrt": math.sqrt, "round": round, "floor": math.floor,
                             "ceil": math.ceil, "pow": math.pow}
_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Mod: operator.mod}
_UNOPS = {ast.USub: operator.neg, ast.UAdd: operator.pos}
#: ValueConstraint rules (OpenSCENARIO 1.1 ``Rule``) as comparisons value <rule> bound.
RULES: dict[str, Any] = {"equalTo": operator.eq, "notEqualTo": operator.ne,
                         "greaterThan": operator.gt, "lessThan": operator.lt,
                         "greaterOrEqual": operator.ge, "lessOrEqual": operator.le}
#: Relative tolerance of a DistributionRange's last step (floating-point steps such as 0.25).
RANGE_EPS = 1e-9


@dataclass(frozen=True)
class ParameterDecl:
    """One declared parameter of a template: its type, default and constraint groups (each a
    tuple of (rule, value-or-expression) pairs)."""

    name: str
    type: str
    default: str
    groups: tuple[tuple[tuple[str, str], ...], ...]


@dataclass(frozen=True)
class Variation:
    """A variation file: its template and the grid's axes. Each axis is a tuple of choices; a
    choice assigns one or more parameters (a multi-parameter value set assigns several)."""

    path: Path
    template: Path
    axes: tuple[tuple[tuple[tuple[str, str], ...], ...], ...]

    @property
    def grid_size(self) -> int:
        """Combinations before the constraints."""
        return math.prod(len(a) for a in self.axes)


def _quiet_parse(path: Path) -> Any:
    """``ParseOpenScenario`` without its 'version detected' print; schema warnings pass through."""
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            return xosc.ParseOpenScenario(str(path))
        except (ET.ParseError, xosc.NotAValidElement, KeyError, ValueError) as exc:
            raise DatasetError(f"not a readable OpenSCENARIO file: {exc}", file=path) from exc


def evaluate(text: str, params: dict[str, str]) -> str:
    """Resolve one attribute value: ``$name`` -> the parameter's value, ``${expr}`` -> the
    expression's value (as text, as OpenSCENARIO substitutes it), anything else unchanged."""
    s = text.strip()
    if s.startswith("${") and s.endswith("}"):
        value = _eval_expr(s[2:-1], params)
        return repr(float(value)) if isinstance(value, float) else str(value)
    if s.startswith("$"):
        name = s[1:]
        if name not in params:
            raise KeyError(name)
        return params[name]
    return text


def _eval_expr(expr: str, params: dict[str, str]) -> float:
    """The value of an OpenSCENARIO arithmetic expression over ``params``."""
    def ref(m: re.Match[str]) -> str:
        name = m.group(1)
        if name not in params:
            raise KeyError(name)
        return f"({float(params[name])!r})"

    tree = ast.parse(PARAM_REF.sub(ref, expr), mode="eval")

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNOPS:
            return _UNOPS[type(node.op)](ev(node.operand))
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in FUNCTIONS and not node.keywords):
            return float(FUNCTIONS[node.func.id](*(ev(a) for a in node.args)))
        raise ValueError(f"not an OpenSCENARIO 1.1 arithmetic expression: {expr!r}")

    return ev(tree)


def _range_values(lower: float, upper: float, step: float) -> list[str]:
    """The values of a DistributionRange, both limits included."""
    if step <= 0 or upper < lower:
        raise ValueError(f"range {lower}..{upper} step {step}")
    n = int(math.floor((upper - lower) / step * (1 + RANGE_EPS) + RANGE_EPS)) + 1
    return [repr(round(lower + i * step, 9)) for i in range(n)]


def read_variation(path: str | Path) -> Variation:
    """The grid of a variation file (deterministic distributions only)."""
    path = Path(path)
    pvd = _quiet_parse(path)
    if not isinstance(pvd, xosc.ParameterValueDistribution):
        raise DatasetError("no ParameterValueDistribution", file=path)
    dist = pvd.parameter_distribution
    if not isinstance(dist, xosc.Deterministic):
        raise DatasetError(f"{type(dist).__name__}: only Deterministic distributions are read",
                           file=path, column="ParameterValueDistribution")
    axes: list[tuple[tuple[tuple[str, str], ...], ...]] = []
    for name, d in dist.single_distributions.items():
        if isinstance(d, xosc.DistributionSet):
            values = [str(v) for v in d.value_elements]
        elif isinstance(d, xosc.DistributionRange):
            try:
                values = _range_values(float(d.range.lower), float(d.range.upper), float(d.step_width))
            except ValueError as exc:
                raise DatasetError(str(exc), file=path, column=name) from exc
        else:
            raise DatasetError(f"{type(d).__name__} is not read", file=path, column=name)
        axes.append(tuple(((name, v),) for v in values))
    for multi in dist.multi_distributions:
        axes.append(tuple(tuple((a.parameterref, str(a.value)) for a in vs.sets) for vs in multi.sets))
    template = (path.parent / pvd.scenario_file.filename).resolve() if hasattr(
        pvd.scenario_file, "filename") else (path.parent / str(pvd.scenario_file)).resolve()
    if not template.is_file():
        raise DatasetError(f"ScenarioFile {template} not found", file=path, column="ScenarioFile")
    return Variation(path=path, template=template, axes=tuple(axes))


def read_parameters(template: str | Path) -> tuple[ParameterDecl, ...]:
    """The template's parameter declarations with their constraint groups."""
    return _read_parameters(Path(template).resolve())


@functools.lru_cache(maxsize=64)
def _read_parameters(template: Path) -> tuple[ParameterDecl, ...]:
    scenario = _quiet_parse(template)
    out = []
    for p in scenario.parameters.parameters:
        groups = tuple(tuple((c.rule.get_name(), str(c.value)) for c in g.value_constraints)
                       for g in p.constraint_groups)
        out.append(ParameterDecl(p.name, p.parameter_type.get_name(), str(p.value), groups))
    return tuple(out)


def defaults(decls: tuple[ParameterDecl, ...]) -> dict[str, str]:
    """The declared default of every parameter."""
    return {d.name: d.default for d in decls}


def _satisfies(decl: ParameterDecl, value: str, params: dict[str, str]) -> bool:
    """Whether ``value`` satisfies one of ``decl``'s constraint groups (all of its constraints)."""
    if not decl.groups:
        return True
    numeric = decl.type in ("double", "integer", "unsignedInt", "unsignedShort", "int")
    for group in decl.groups:
        ok = True
        for rule, bound_text in group:
            bound = evaluate(bound_text, params)
            a, b = (float(value), float(bound)) if numeric else (value, bound)
            if not RULES[rule](a, b):
                ok = False
                break
        if ok:
            return True
    return False


def violations(decls: tuple[ParameterDecl, ...], assignment: dict[str, str]) -> list[str]:
    """The parameters of ``assignment`` (over the defaults) outside their constraints, each as
    'name=value'; empty when the combination is valid."""
    params = {**defaults(decls), **assignment}
    return [f"{d.name}={params[d.name]}" for d in decls if not _satisfies(d, params[d.name], params)]


def grid(variation: Variation) -> Iterator[dict[str, str]]:
    """Every combination of the variation's distributions, in file order."""
    for combo in itertools.product(*variation.axes):
        yield {name: value for choice in combo for name, value in choice}


@dataclass(frozen=True)
class Expansion:
    """A variation file's valid combinations and how many the constraints discarded."""

    variation: Variation
    valid: tuple[dict[str, str], ...]
    discarded: int


def expand(variation: Variation) -> Expansion:
    """The combinations inside the template's constraints (the file comments ask a generator
    to discard the others by comparing the values to the constraints)."""
    decls = read_parameters(variation.template)
    valid, discarded = [], 0
    for a in grid(variation):
        if violations(decls, a):
            discarded += 1
        else:
            valid.append(a)
    return Expansion(variation, tuple(valid), discarded)


def sample(valid: tuple[dict[str, str], ...], n: int, seed: int) -> list[dict[str, str]]:
    """A seeded sample of ``n`` valid combinations (all of them when there are fewer), in grid
    order so that a sample reads like the grid."""
    if n >= len(valid):
        return list(valid)
    picked = sorted(random.Random(seed).sample(range(len(valid)), n))
    return [valid[i] for i in picked]


def resolve(template: str | Path, assignment: dict[str, str]) -> Any:
    """The template with every parameter reference resolved for ``assignment`` (over the
    defaults), parsed into a ``scenariogeneration`` ``Scenario``."""
    template = Path(template)
    params = {**defaults(read_parameters(template)), **assignment}
    tree = ET.parse(template)
    for el in tree.iter():
        for key, text in el.attrib.items():
            if "$" in text and el.tag != "ValueConstraint":
                try:
                    el.set(key, evaluate(text, params))
                except KeyError as exc:
                    raise DatasetError(f"undeclared parameter ${exc.args[0]}", file=template,
                                       column=f"{el.tag}@{key}") from exc
                except (ValueError, ZeroDivisionError, SyntaxError) as exc:
                    raise DatasetError(f"{text!r}: {exc}", file=template, column=f"{el.tag}@{key}") from exc
    with contextlib.redirect_stdout(io.StringIO()):
        return xosc.Scenario.parse(tree)


@dataclass(frozen=True)
class OpenDriveImportParams:
    """How an OpenDRIVE road becomes a SUMO network: the lane types kept as SUMO lanes (every
    other type, e.g. the hard shoulder 'stop' and 'border', is discarded: the ALKS drives in the
    driving lanes) and their speed limit (the ALKS files give none; the ego keeps its own set
    speed), m/s."""

    kept_lane_types: tuple[str, ...] = ("driving",)
    discarded_lane_types: tuple[str, ...] = ("stop", "border", "shoulder", "none", "median",
                                             "restricted", "sidewalk", "biking", "parking")
    speed_limit_mps: float = 130.0 / 3.6
    lane_width_m: float = 3.5


def _typemap(params: OpenDriveImportParams) -> str:
    """A netconvert type file for ``params`` (netconvert's OpenDRIVE typemap format)."""
    rows = ["<types>"]
    for t in params.kept_lane_types:
        rows.append(f'  <type id="{t}" priority="1" speed="{params.speed_limit_mps:.3f}" '
                    f'width="{params.lane_width_m}" allow="passenger truck bus delivery motorcycle ignoring"/>')
    for t in params.discarded_lane_types:
        rows.append(f'  <type id="{t}" priority="0" speed="1.39" width="0.1" disallow="all" discard="true"/>')
    return "\n".join(rows + ["</types>"]) + "\n"


def import_road(xodr: str | Path, out_net: str | Path,
                params: OpenDriveImportParams = OpenDriveImportParams()) -> Path:
    """``netconvert --opendrive-files`` of one OpenDRIVE road into ``out_net`` (written to a
    temporary name, then renamed). Lanes keep their OpenDRIVE ids as ``origId`` ('road_lane')."""
    xodr, out_net = Path(xodr).resolve(), Path(out_net).resolve()
    out_net.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_net.with_name(out_net.name + ".tmp.net.xml")
    types = out_net.with_name(out_net.name.split(".")[0] + ".typ.xml")
    types.write_text(_typemap(params), encoding="utf-8")
    cmd = [checkBinary("netconvert"), "--opendrive-files", str(xodr), "--type-files", str(types),
           "--output.original-names", "true", "--output-file", str(tmp), *NETCONVERT_OPTIONS]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or not tmp.is_file():
        raise NetconvertError(f"netconvert {xodr.name} failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    tmp.replace(out_net)
    return out_net


def opendrive_lanes(net_file: str | Path) -> dict[tuple[str, int], tuple[str, int]]:
    """(OpenDRIVE road id, lane id) -> (SUMO edge id, lane index) of an imported network."""
    out = {}
    for edge in ET.parse(net_file).getroot().iter("edge"):
        if edge.get("function") == "internal":
            continue
        for lane in edge.iter("lane"):
            orig = next((p.get("value") for p in lane.iter("param") if p.get("key") == "origId"), None)
            if orig:
                road, _, lane_id = orig.rpartition("_")
                out[(road, int(lane_id))] = (edge.get("id"), int(lane.get("index")))
    return out


@dataclass(frozen=True)
class PlanView:
    """The reference line of one OpenDRIVE road as its curvature along s: where it starts
    (x, y, m, in the file's frame) and, per geometry piece, its start s, length and the
    curvature at both ends (1/m, + = left; a line 0, an arc constant, a spiral linear)."""

    x0_m: float
    y0_m: float
    s_m: tuple[float, ...]
    length_m: tuple[float, ...]
    curv_start_per_m: tuple[float, ...]
    curv_end_per_m: tuple[float, ...]

    def turned_rad(self, s: float) -> float:
        """How far the reference line has turned from s = 0 to ``s`` (the integral of its
        curvature), rad; constant beyond its last piece."""
        total = 0.0
        for s0, L, k0, k1 in zip(self.s_m, self.length_m, self.curv_start_per_m, self.curv_end_per_m,
                                 strict=True):
            u = min(max(s - s0, 0.0), L)
            total += k0 * u + (k1 - k0) * u * u / (2.0 * L) if L > 0 else 0.0
        return total


def read_planview(xodr: str | Path, road_id: str) -> PlanView:
    """The ``PlanView`` of road ``road_id`` of an OpenDRIVE file (line, arc and spiral pieces;
    a paramPoly3 or poly3 piece raises DatasetError: no ALKS road has one)."""
    path = Path(xodr)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise DatasetError(f"not a readable OpenDRIVE file: {exc}", file=path) from exc
    road = next((r for r in root.iter("road") if r.get("id") == str(road_id)), None)
    if road is None:
        raise DatasetError(f"no road {road_id}", file=path)
    pieces = []
    for g in road.iter("geometry"):
        kind = g[0] if len(g) else None
        tag = kind.tag if kind is not None else ""
        if tag == "line":
            k0 = k1 = 0.0
        elif tag == "arc":
            k0 = k1 = float(kind.get("curvature"))
        elif tag == "spiral":
            k0, k1 = float(kind.get("curvStart")), float(kind.get("curvEnd"))
        else:
            raise DatasetError(f"road {road_id}: geometry <{tag}> at s = {g.get('s')} (read: line, arc, "
                               f"spiral)", file=path)
        pieces.append((float(g.get("s")), float(g.get("length")), k0, k1, float(g.get("x")), float(g.get("y"))))
    if not pieces:
        raise DatasetError(f"road {road_id} has no geometry", file=path)
    pieces.sort()
    return PlanView(pieces[0][4], pieces[0][5], *(tuple(p[i] for p in pieces) for i in range(4)))
