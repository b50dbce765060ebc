"""ASAM's OpenSCENARIO interpretation of the UN R157 (ALKS) test scenarios, as suite cases.

The 15 concrete scenarios (``scenarios/alks/concrete_scenarios``) and their variation files are
read by ``converters.openscenario`` (scenariogeneration); this module maps one resolved scenario
onto the case model (``sil_sumo.suite.case``), or says why it cannot (:class:`Unsupported`):

- road: the OpenDRIVE file through ``netconvert --opendrive-files``; OpenDRIVE lane ids map to
  SUMO lanes through their ``origId``. A curved road is one SUMO edge per direction, a
  carriageway in its Frenet frame (``sil_sumo.sim.road``: s along the lanes' centre line, d
  across it); a positive lane id on these right-hand-traffic roads is unsupported (the files'
  own comment: that needs the road changed to rule="LHT");
- entities: the object whose ``ObjectController`` is the ALKS controller is the ego, which our
  policy drives (its ``ActivateControllerAction`` is dropped: the policy drives from the start);
  the others are scripted actors with their catalog entry's bounding box (rotated by the start
  heading) and vehicle category; a pedestrian is a scripted box of its own size;
- init: ``TeleportAction`` (``LanePosition``, ``RelativeLanePosition``: + dLane = left),
  ``AbsoluteTargetSpeed``, ``RelativeTargetSpeed``, ``LongitudinalDistanceAction`` (the bumper gap
  of its time gap); positions are entity reference points, shifted to box centres;
- events: ``SpeedAction`` (shape, dimension, rate capped by the catalog's Performance),
  ``LaneChangeAction`` (``RelativeTargetLane``; the ALKS files' 'rate' is the MAXIMUM lateral
  speed, BMW's interpretation, openMSL/sl-3-1-osc-alks-scenarios#56, converted to the case
  model's mean rate), ``LaneOffsetAction`` (``maxLateralAcc`` -> the sinusoid's duration),
  ``FollowTrajectoryAction`` on a lateral polyline; conditions ``SimulationTime``,
  ``RelativeDistance``, ``TimeHeadway``, ``TimeToCollision``, ``StoryboardElementState`` with
  their delays; stop triggers on time or on a storyboard element.
"""
from __future__ import annotations

import functools
import hashlib
import math
import random
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import sumolib
from scenariogeneration import xosc

from converters import openscenario as osc
from converters.errors import DatasetError
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.paths import nets_root, scenarios_dir
from sil_sumo.core.scenario import load_scenario
from sil_sumo.sim.road import read_carriageways
from sil_sumo.suite.case import (
    Actor,
    Case,
    CaseEgo,
    LaneChangeAction,
    LaneOffsetAction,
    Maneuver,
    Road,
    SpeedAction,
    Start,
    Trigger,
)
from sil_sumo.suite.roads import write_vtypes

#: Where the vendored ALKS files are (scenarios/alks/, shipped as package data).
ALKS_DIR = scenarios_dir() / "alks"
SUITE = "alks"
#: The name of esmini's ALKS controller in the files' controller catalog.
ALKS_CONTROLLER = "ALKSController"
#: SUMO vehicle class of each OpenSCENARIO vehicle category (pedestrians and objects: 'ignoring',
#: which any lane admits, since a scripted box is moved by moveToXY anyway).
VCLASS_OF_CATEGORY: dict[str, str] = {"car": "passenger", "van": "delivery", "truck": "truck",
                                      "semitrailer": "truck", "trailer": "truck", "bus": "bus",
                                      "motorbike": "motorcycle", "bicycle": "bicycle"}
#: Peak / mean of a unit transition's rate, per shape (sinusoid: pi/2, cubic: 1.5, linear: 1).
PEAK_OVER_MEAN: dict[str, float] = {"sinusoidal": math.pi / 2, "cubic": 1.5, "linear": 1.0}
_FILE = re.compile(r"alks_scenario_(\d)_(\d)_(\d)_(.+?)_(template|variation|variation_reference)\.xosc$")


@dataclass(frozen=True)
class AlksParams:
    """The ALKS suite's own parameters."""

    #: Variations drawn per scenario for the default run (seeded), at least 20.
    sample_per_scenario: int = 20
    #: Cap of a case whose stop trigger waits for a storyboard element that may never end, s.
    event_stop_cap_s: float = 120.0
    #: The AV parameter set (perception, controllers, AV box) the ego drives with.
    av_scenario: str = "highd_25"
    #: Combinations tried per scenario before the sample gives up (a grid whose combinations
    #: mostly cannot run, e.g. all on a curved road); the full grid tries them all.
    max_tries_per_scenario: int = 200


class Unsupported(SilSumoError):
    """A construct of a scenario that the runtime cannot run; the message is the reason."""


@dataclass(frozen=True)
class AlksScenario:
    """One ALKS scenario: its key ('4.4_1'), name, concrete file and variation file (None when
    the file has none; 4.4_2's parameter sets are in 4.4_1's variation file, which says so)."""

    key: str
    name: str
    template: Path
    variation: Path | None


def catalogue(root: Path = ALKS_DIR) -> tuple[AlksScenario, ...]:
    """The 15 concrete scenarios with their variation files, and 4.3_2's Annex-4 reference
    variation as its own entry ('4.3_2ref'), in regulation order."""
    templates, variations = {}, {}
    for p in sorted((root / "concrete_scenarios").glob("*_template.xosc")):
        m = _FILE.search(p.name)
        if m:
            templates[f"{m[1]}.{m[2]}_{m[3]}"] = (m[4], p)
    for p in sorted(root.glob("*_variation*.xosc")):
        m = _FILE.search(p.name)
        if m:
            variations[f"{m[1]}.{m[2]}_{m[3]}" + ("ref" if m[5] == "variation_reference" else "")] = p
    out = []
    for key, (name, tpl) in templates.items():
        var = variations.get(key) or (variations.get("4.4_1") if key == "4.4_2" else None)
        out.append(AlksScenario(key, name, tpl, var))
        if key + "ref" in variations:
            out.append(AlksScenario(key + "ref", name + "_reference", tpl, variations[key + "ref"]))
    return tuple(out)


# --- roads -----------------------------------------------------------------------------------
_ROADS: dict[Path, tuple[Path, dict[tuple[str, int], tuple[str, int]], dict]] = {}


def road_net(xodr: Path) -> tuple[Path, dict[tuple[str, int], tuple[str, int]], dict]:
    """The SUMO network of an OpenDRIVE road (imported once, cached under nets_root()/alks/),
    its lane map (OpenDRIVE (road, lane) -> (edge, index)) and its carriageways."""
    xodr = xodr.resolve()
    if xodr not in _ROADS:
        digest = hashlib.sha256(xodr.read_bytes() + repr(osc.OpenDriveImportParams()).encode()).hexdigest()[:12]
        folder = nets_root() / SUITE / f"{xodr.stem}_{digest}"
        net = folder / "road.net.xml"
        if not net.is_file():
            osc.import_road(xodr, net)
        write_vtypes(folder)
        _ROADS[xodr] = (net, osc.opendrive_lanes(net), read_carriageways(net, curved=True))
    return _ROADS[xodr]


@functools.lru_cache(maxsize=16)
def _net_offset(net: Path) -> tuple[float, float]:
    """netconvert's offset of a network from its input's frame (``location/netOffset``), m."""
    ox, oy = sumolib.net.readNet(str(net), withInternal=False).getLocationOffset()
    return float(ox), float(oy)


def station_map(xodr: Path, net: Path, carriageways: dict) -> Callable[[str, float], float]:
    """OpenDRIVE (road id, s) -> station s of the road's curved carriageway (its Frenet frame,
    ``sil_sumo.sim.road``; the identity on a straight one). The frame's reference line is the
    driving lanes' centre line, at lateral offset t_ref of OpenDRIVE's reference line; a line
    offset by t has arc length s - t * (how far the reference line has turned by s): exact for
    lines, arcs and spirals (``converters.openscenario.PlanView``)."""
    cw = carriageways.get("l2r")
    frame = cw.frame if cw is not None else None
    if frame is None:
        return lambda road, s: s
    ox, oy = _net_offset(net)
    views: dict[str, tuple[osc.PlanView, float]] = {}

    def station(road: str, s: float) -> float:
        if road not in views:
            pv = osc.read_planview(xodr, road)
            # OpenDRIVE's reference line at s = 0, in the frame: t_ref = minus its offset d.
            views[road] = (pv, -frame.of_xy(pv.x0_m + ox, pv.y0_m + oy)[1])
        pv, t_ref = views[road]
        return s - t_ref * pv.turned_rad(s)
    return station


# --- entities --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Box:
    """An entity's catalog entry: bounding box (along its heading), centre offset from its
    reference point, category and performance limits (m, m/s^2)."""

    length_m: float
    width_m: float
    centre_x_m: float
    category: str
    max_accel_mps2: float = math.inf
    max_decel_mps2: float = math.inf
    controller: str = ""


def _box(scenario: Any, obj: Any, base: Path) -> Box:
    """The catalog entry of a ScenarioObject."""
    ref = obj.entityobject
    if not isinstance(ref, xosc.CatalogReference):
        raise Unsupported(f"{obj.name}: only catalog entities are read")
    entry = None
    for folder in scenario.catalog.catalogs.values():
        if (base / folder / f"{ref.catalogname}.xosc").is_file():
            entry = xosc.CatalogReader(ref, str(base / folder))
            break
    if entry is None:
        raise Unsupported(f"{obj.name}: catalog {ref.catalogname}/{ref.entryname} not found")
    bb = entry.boundingbox
    dims, centre = bb.boundingbox, bb.center
    if isinstance(entry, xosc.Vehicle):
        cat = entry.vehicle_type.get_name() if hasattr(entry.vehicle_type, "get_name") else str(entry.vehicle_type)
        dyn = entry.dynamics
        acc = float(dyn.max_acceleration) if dyn.max_acceleration is not None else math.inf
        dec = float(dyn.max_deceleration) if dyn.max_deceleration is not None else math.inf
    else:
        cat, acc, dec = "pedestrian" if isinstance(entry, xosc.Pedestrian) else "object", math.inf, math.inf
    ctl = ""
    for c in obj.controller or []:
        ctl = getattr(c, "entryname", "") or getattr(c, "name", "")
    return Box(float(dims.length), float(dims.width), float(centre.x), cat, acc, dec, ctl)


# --- the mapping -----------------------------------------------------------------------------
@dataclass
class _Placed:
    """Where an entity starts: lane index, lateral offset, centre s or ds from the ego, speed."""

    lane: int
    offset: float
    speed: float
    s: float | None = None
    ds: float | None = None
    length: float = 0.0
    width: float = 0.0
    centre_dy: float = 0.0   #: lateral shift from the reference point to the box centre, m
    road: str = ""           #: the OpenDRIVE road of the position, and its s there, m
    s_file: float = 0.0


def _condition(cond: Any, actor: str, names: dict[str, str]) -> Trigger:
    """One OpenSCENARIO condition as a Trigger of ``actor``'s maneuver."""
    delay = float(cond.delay or 0.0)
    if isinstance(cond, xosc.ValueTrigger):
        c = cond.valuecondition
        if isinstance(c, xosc.SimulationTimeCondition):
            rule = c.rule.get_name()
            if rule not in ("greaterOrEqual", "greaterThan"):
                raise Unsupported(f"SimulationTimeCondition rule {rule}")
            return Trigger("time", float(c.value), delay_s=delay)
        if isinstance(c, xosc.StoryboardElementStateCondition):
            state = c.state.get_name()
            if c.element.get_name() != "action" or state not in ("endTransition", "completeState"):
                raise Unsupported(f"StoryboardElementStateCondition {c.element.get_name()}/{state}")
            if names.get(c.reference) != actor:
                raise Unsupported(f"{actor}: waits for {c.reference}, an action of another entity")
            return Trigger("after", maneuver=c.reference, delay_s=delay)
        raise Unsupported(f"condition {type(c).__name__}")
    if isinstance(cond, xosc.EntityTrigger):
        c = cond.entitycondition
        ents = [e.entity for e in cond.triggerentity.entity]
        if len(ents) != 1:
            raise Unsupported("a condition with several triggering entities")
        pair = {ents[0], c.entity}
        if actor not in pair:
            raise Unsupported(f"{actor}: triggered by {ents[0]}/{c.entity}, a pair without it")
        other = (pair - {actor}).pop() if len(pair) == 2 else actor
        of = "ego" if other == names.get("__ego__") else other
        rule = {"lessThan": "lt", "lessOrEqual": "lt", "greaterThan": "gt", "greaterOrEqual": "gt"}.get(c.rule.get_name())
        if rule is None:
            raise Unsupported(f"rule {c.rule.get_name()}")
        if isinstance(c, xosc.RelativeDistanceCondition):
            if not c.freespace or c.dist_type.get_name() != "longitudinal":
                raise Unsupported("RelativeDistanceCondition other than the longitudinal free space")
            return Trigger("distance", float(c.value), rule, of, delay_s=delay)
        if isinstance(c, xosc.TimeHeadwayCondition):
            if not c.freespace:
                raise Unsupported("TimeHeadwayCondition between reference points")
            return Trigger("headway", float(c.value), rule, of, delay_s=delay)
        if isinstance(c, xosc.TimeToCollisionCondition):
            return Trigger("ttc", float(c.value), rule, of, delay_s=delay)
        raise Unsupported(f"condition {type(c).__name__}")
    raise Unsupported(f"condition {type(cond).__name__}")


def _one_condition(trigger: Any, what: str) -> Any | None:
    """The single condition of a trigger (None for an empty trigger)."""
    groups = trigger.conditiongroups if trigger is not None else []
    if not groups:
        return None
    if len(groups) != 1 or len(groups[0].conditions) != 1:
        raise Unsupported(f"{what}: a trigger with several conditions")
    return groups[0].conditions[0]


def _lateral_time_s(shape: str, distance_m: float, max_lat_acc_mps2: float) -> float:
    """Duration of a lateral move of ``distance_m`` whose peak lateral acceleration is
    ``max_lat_acc_mps2``: sinusoid d/2 (1 - cos(pi u)) peaks at d pi^2 / (2 T^2), the cubic
    smoothstep at 6 d / T^2."""
    if distance_m <= 0:
        return 0.0
    if shape == "sinusoidal":
        return math.pi * math.sqrt(distance_m / (2.0 * max_lat_acc_mps2))
    if shape == "cubic":
        return math.sqrt(6.0 * distance_m / max_lat_acc_mps2)
    raise Unsupported(f"LaneOffsetAction shape {shape} with maxLateralAcc")


def _dyn(td: Any) -> tuple[str, str, float]:
    return td.shape.get_name(), td.dimension.get_name(), float(td.value)


def to_case(sc: AlksScenario, assignment: dict[str, str], index: int, seed: int,
            params: AlksParams = AlksParams()) -> Case:
    """The case of one parameter assignment of ``sc`` (raises :class:`Unsupported`)."""
    s = osc.resolve(sc.template, assignment)
    base = sc.template.parent
    xodr = (base / s.roadnetwork.road_file).resolve()
    net, lanes, carriageways = road_net(xodr)
    station = station_map(xodr, net, carriageways)
    objs = {o.name: o for o in s.entities.scenario_objects}
    boxes = {n: _box(s, o, base) for n, o in objs.items()}
    egos = [n for n, b in boxes.items() if b.controller == ALKS_CONTROLLER]
    if len(egos) != 1:
        raise Unsupported(f"{len(egos)} entities under the ALKS controller")
    ego = egos[0]
    av = load_scenario(params.av_scenario).av
    init = s.storyboard.init.initactions
    placed: dict[str, _Placed] = {}
    direction = None

    def lane_index(road_id: str, lane_id: int) -> int:
        nonlocal direction
        if lane_id > 0:
            raise Unsupported(f"left-hand-traffic lane: lane {lane_id} needs the road changed to "
                              f"rule=\"LHT\" (the file's own comment); {xodr.name} is right-hand traffic")
        got = lanes.get((str(road_id), int(lane_id)))
        if got is None:
            raise Unsupported(f"lane {road_id}/{lane_id} is not a driving lane of {xodr.name}")
        edge, idx = got
        d = next((k for k, cw in carriageways.items() if any(g.edge_id == edge for g in cw.segments)), None)
        if d is None:
            raise Unsupported(f"curved road of several edges: {xodr.name} (a curved carriageway is one "
                              f"SUMO edge in its Frenet frame, sil_sumo.sim.road)")
        direction = direction or d
        return idx

    order = [ego] + [n for n in init if n != ego] + [n for n in objs if n not in init and n != ego]
    for name in order:
        box = boxes[name]
        acts = init.get(name, [])
        p = None
        speed = 0.0
        gap_action = None
        for a in acts:
            if isinstance(a, xosc.TeleportAction):
                pos = a.position
                h = float(pos.orient.h or 0.0) if getattr(pos, "orient", None) is not None else 0.0
                length = abs(box.length_m * math.cos(h)) + abs(box.width_m * math.sin(h))
                width = abs(box.length_m * math.sin(h)) + abs(box.width_m * math.cos(h))
                cx, cy = box.centre_x_m * math.cos(h), box.centre_x_m * math.sin(h)
                if isinstance(pos, xosc.LanePosition):
                    p = _Placed(lane_index(pos.road_id, int(pos.lane_id)), float(pos.offset or 0.0) + cy, 0.0,
                                s=station(str(pos.road_id), float(pos.s)) + cx, length=length, width=width,
                                centre_dy=cy, road=str(pos.road_id), s_file=float(pos.s))
                elif isinstance(pos, xosc.RelativeLanePosition):
                    refp = placed.get(pos.entity)
                    if refp is None or pos.entity != ego:
                        raise Unsupported(f"{name}: placed relative to {pos.entity}, not the ego")
                    if pos.dsLane is not None:
                        raise Unsupported(f"{name}: RelativeLanePosition by dsLane")
                    # ds along the file's road, as a difference of stations (the same on a straight road)
                    ds = station(refp.road, refp.s_file + float(pos.ds)) - station(refp.road, refp.s_file)
                    p = _Placed(refp.lane + int(pos.lane_id), float(pos.offset or 0.0) + cy, 0.0,
                                ds=ds + cx - boxes[ego].centre_x_m, length=length, width=width,
                                centre_dy=cy, road=refp.road, s_file=refp.s_file + float(pos.ds))
                else:
                    raise Unsupported(f"{name}: position {type(pos).__name__}")
            elif isinstance(a, xosc.AbsoluteSpeedAction):
                speed = float(a.speed)
            elif isinstance(a, xosc.RelativeSpeedAction):
                ref_speed = placed[a.entity].speed if a.entity in placed else None
                if ref_speed is None:
                    raise Unsupported(f"{name}: speed relative to {a.entity}, set later")
                vt = a.valuetype.get_name() if hasattr(a.valuetype, "get_name") else str(a.valuetype)
                speed = ref_speed + float(a.speed) if vt == "delta" else ref_speed * float(a.speed)
            elif isinstance(a, xosc.LongitudinalDistanceAction):
                gap_action = a
            else:
                raise Unsupported(f"{name}: init action {type(a).__name__}")
        if p is None:
            raise Unsupported(f"{name}: no start position")
        p.speed = speed
        if name == ego:
            p.length, p.width = av.length_m, av.width_m
        if gap_action is not None:
            if gap_action.target != ego or gap_action.displacement.get_name() not in ("leadingReferencedEntity", "any"):
                raise Unsupported(f"{name}: LongitudinalDistanceAction other than ahead of the ego")
            gap = (float(gap_action.timeGap) * placed[ego].speed if gap_action.timeGap is not None
                   else float(gap_action.distance))
            if not gap_action.freespace:
                gap -= 0.5 * (p.length + placed[ego].length)
            p.ds, p.s = gap + 0.5 * (p.length + placed[ego].length), None
        placed[name] = p
    for name, p in placed.items():
        seg = carriageways[direction].segments[0]
        if not 0 <= p.lane < seg.n_lanes:
            raise Unsupported(f"{name}: lane index {p.lane} outside the {seg.n_lanes} driving lanes")

    # events -> maneuvers
    names: dict[str, str] = {"__ego__": ego}
    events: list[tuple[str, Any, Any]] = []
    for story in s.storyboard.stories:
        for act in story.acts:
            c = _one_condition(act._starttrigger, f"act {act.name}")
            if c is not None and not (isinstance(c, xosc.ValueTrigger)
                                      and isinstance(c.valuecondition, xosc.SimulationTimeCondition)
                                      and float(c.valuecondition.value) <= 0.0):
                raise Unsupported(f"act {act.name}: a start trigger other than at time 0")
            if _one_condition(act.stoptrigger, f"act {act.name}") is not None:
                raise Unsupported(f"act {act.name}: a stop trigger")
            for mg in act.maneuvergroup:
                actors = [e.entity for e in mg.actors.actors]
                if len(actors) != 1:
                    raise Unsupported(f"maneuver group {mg.name}: {len(actors)} actors")
                for man in mg.maneuvers:
                    for ev in man.events:
                        for a in ev.action:
                            names[a.name] = actors[0]
                        events.append((actors[0], ev, ev.trigger))
    maneuvers: dict[str, list[Maneuver]] = {n: [] for n in objs if n != ego}
    lateral_now = {n: (p.lane, p.offset) for n, p in placed.items()}
    speed_now = {n: p.speed for n, p in placed.items()}   # each actor's speed after its last action
    lane_w = float(carriageways[direction].segments[0].lane_width_m[0])
    dropped: list[str] = []
    for actor, ev, trig in events:
        cond = _one_condition(trig, f"event {ev.name}")
        trigger = Trigger("start") if cond is None else _condition(cond, actor, names)
        for a in ev.action:
            act = a.action
            if actor == ego:
                if isinstance(act, xosc.ControllerAction):
                    dropped.append(f"{a.name} (the policy drives the ego from the start)")
                    continue
                raise Unsupported(f"ego action {type(act).__name__}: the policy drives the ego")
            box = boxes[actor]
            if isinstance(act, (xosc.AbsoluteSpeedAction, xosc.RelativeSpeedAction)):
                shape, dim, value = _dyn(act.transition_dynamics)
                target = (float(act.speed) if isinstance(act, xosc.AbsoluteSpeedAction)
                          else placed[act.entity].speed + float(act.speed))
                if dim == "rate":
                    value = abs(value)
                    if value == 0.0:
                        dropped.append(f"{a.name} (rate 0: the speed stays)")
                        continue
                    # the catalog's Performance: braking at most maxDeceleration, else maxAcceleration
                    value = min(value, box.max_decel_mps2 if target < speed_now[actor] else box.max_accel_mps2)
                speed_now[actor] = target
                if isinstance(act, xosc.AbsoluteSpeedAction):
                    action = SpeedAction(target_mps=float(act.speed), shape=shape, dimension=dim, value=value)
                else:
                    if act.valuetype.get_name() != "delta":
                        raise Unsupported(f"{a.name}: RelativeTargetSpeed as a factor")
                    ref = "ego" if act.entity == ego else act.entity
                    action = SpeedAction(relative_to=ref, delta_mps=float(act.speed), shape=shape,
                                         dimension=dim, value=value)
            elif isinstance(act, xosc.RelativeLaneChangeAction):
                shape, dim, value = _dyn(act.transition_dynamics)
                if dim == "rate":
                    value = value / PEAK_OVER_MEAN.get(shape, 1.0)
                ref = "ego" if act.target == ego else act.target
                base_lane = placed[act.target].lane
                lateral_now[actor] = (base_lane + int(act.lane), float(act.target_lane_offset or 0.0))
                action = LaneChangeAction(target_lane=int(act.lane), relative_to=ref,
                                          target_offset_m=float(act.target_lane_offset or 0.0),
                                          shape=shape, dimension=dim, value=value)
            elif isinstance(act, (xosc.AbsoluteLaneOffsetAction, xosc.RelativeLaneOffsetAction)):
                shape = act.dynshape.get_name()
                lane0, off0 = lateral_now[actor]
                if isinstance(act, xosc.AbsoluteLaneOffsetAction):
                    d = abs(float(act.value) - off0)
                    action = LaneOffsetAction(float(act.value), shape, "time",
                                              _lateral_time_s(shape, d, float(act.maxlatacc)))
                    lateral_now[actor] = (lane0, float(act.value))
                else:
                    ref_lane = placed[act.target].lane
                    d = abs((ref_lane - lane0) * lane_w + float(act.value) - off0)
                    action = LaneChangeAction(0, relative_to="ego" if act.target == ego else act.target,
                                              target_offset_m=float(act.value), shape=shape, dimension="time",
                                              value=_lateral_time_s(shape, d, float(act.maxlatacc)))
                    lateral_now[actor] = (ref_lane, float(act.value))
            elif isinstance(act, xosc.FollowTrajectoryAction):
                action = _polyline(act, actor, placed[actor], lane_index)
            else:
                raise Unsupported(f"{a.name}: action {type(act).__name__}")
            maneuvers[actor].append(Maneuver(a.name, trigger, action))

    # stop trigger
    stop = _one_condition(s.storyboard.stoptrigger, "StopTrigger")
    duration, stop_after, stop_delay = params.event_stop_cap_s, "", 0.0
    if isinstance(stop, xosc.ValueTrigger) and isinstance(stop.valuecondition, xosc.SimulationTimeCondition):
        duration = float(stop.valuecondition.value) + float(stop.delay or 0.0)
    elif isinstance(stop, xosc.ValueTrigger) and isinstance(stop.valuecondition, xosc.StoryboardElementStateCondition):
        ref = stop.valuecondition.reference
        if ref not in names or names[ref] == ego:
            raise Unsupported(f"StopTrigger on {ref}")
        stop_after, stop_delay = f"{names[ref]}/{ref}", float(stop.delay or 0.0)
    elif stop is not None:
        raise Unsupported(f"StopTrigger {type(stop).__name__}")

    pe = placed[ego]
    actors = []
    for name, mans in maneuvers.items():
        p, box = placed[name], boxes[name]
        start = Start(lane=p.lane, speed_mps=p.speed, s_m=p.s, ds_m=p.ds, offset_m=p.offset)
        actors.append(Actor(id=name, start=start, length_m=p.length, width_m=p.width,
                            vclass=VCLASS_OF_CATEGORY.get(box.category, "ignoring"), driver="script",
                            maneuvers=tuple(mans)))
    values = tuple((k, _number(v)) for k, v in sorted(assignment.items()))
    return Case(id=f"{SUITE}/{sc.key}/{index}", suite=SUITE, family=sc.key, index=index, params=values,
                road=Road(str(net), direction), ego=CaseEgo(Start(pe.lane, pe.speed, s_m=pe.s, offset_m=pe.offset),
                                                        desired_speed_mps=max(pe.speed, 0.1)),
                actors=tuple(actors), duration_s=duration, seed=seed, av_scenario=params.av_scenario,
                stop_after=stop_after, stop_delay_s=stop_delay,
                description=f"{sc.key} {sc.name} {dict(values)}",
                extra={"template": sc.template.name, "assignment": dict(assignment), "dropped": dropped})


def _number(v: str) -> float | str:
    try:
        return float(v)
    except ValueError:
        return v


def _polyline(act: Any, actor: str, p: _Placed, lane_index: Any) -> LaneChangeAction:
    """A FollowTrajectoryAction whose polyline moves only sideways (its vertices share road, lane
    and s, as the crossing pedestrian's): a linear lane change in the vertices' times."""
    shapes = act.trajectory.shapes
    if not isinstance(shapes, xosc.Polyline) or len(shapes.positions) != 2:
        raise Unsupported(f"{actor}: a trajectory other than a two-vertex polyline")
    a, b = shapes.positions
    if not (isinstance(a, xosc.LanePosition) and isinstance(b, xosc.LanePosition)
            and (a.road_id, a.lane_id, float(a.s)) == (b.road_id, b.lane_id, float(b.s))):
        raise Unsupported(f"{actor}: a trajectory that moves along the road")
    tr = act.timeref
    if tr is None or tr.reference_domain.get_name() != "relative" or float(tr.scale) != 1.0:
        raise Unsupported(f"{actor}: a trajectory timing other than relative, scale 1")
    lane = lane_index(a.road_id, int(a.lane_id))
    if lane != p.lane or abs(float(a.offset) + p.centre_dy - p.offset) > 1e-6:
        raise Unsupported(f"{actor}: a trajectory that does not start where the actor stands")
    t0, t1 = (float(t) for t in shapes.time)
    return LaneChangeAction(target_lane=lane, relative=False, target_offset_m=float(b.offset) + p.centre_dy,
                            shape="linear", dimension="time", value=t1 - t0)


# --- variations --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Selection:
    """The cases of one scenario: the valid grid's size, what the constraints discarded, the
    cases built and the combinations tried that cannot run (assignment index, reason)."""

    scenario: AlksScenario
    grid: int
    discarded: int
    valid: int
    cases: tuple[Case, ...]
    unsupported: tuple[tuple[int, str], ...]


@functools.lru_cache(maxsize=2)
def _expanded(sc: AlksScenario) -> tuple[int, osc.Expansion]:
    """The grid size and the constraint-expanded variation grid of ``sc`` (read once per
    process for the last two scenarios asked: a batch asks for one scenario's cases in a row)."""
    assert sc.variation is not None
    var = osc.read_variation(sc.variation)
    if var.template != sc.template.resolve():
        var = replace(var, template=sc.template.resolve())
    return var.grid_size, osc.expand(var)


def case_at(sc: AlksScenario, index: int, seed: int, params: AlksParams = AlksParams()) -> Case:
    """Case ``index`` of ``sc`` as ``select`` numbers them: 0 the concrete file (its declared
    defaults), k >= 1 combination k-1 of the expanded valid grid (raises :class:`Unsupported`)."""
    if index == 0:
        return to_case(sc, {}, 0, seed, params)
    valid = _expanded(sc)[1].valid if sc.variation is not None else ()
    if not 1 <= index <= len(valid):
        raise SilSumoError(f"ALKS {sc.key}: no case {index} (cases 0..{len(valid)})")
    return to_case(sc, valid[index - 1], index, seed, params)


def case_for_spec(family: str, index: int, inputs: dict[str, Any], seed: int) -> Case:
    """The case of an ALKS row (``runtime.case_for``): scenario ``family`` ('4.4_1'), case
    ``index``, built with the row's ``seed`` (a worker rebuilds it from the files)."""
    return case_at(load(family), index, seed)


def select(sc: AlksScenario, seed: int, full_grid: bool = False, params: AlksParams = AlksParams()) -> Selection:
    """The concrete file itself (index 0, its declared defaults) and a seeded sample of the
    variation grid's valid combinations (or all of them) that run: combinations are drawn in a
    seeded order until ``sample_per_scenario`` cases are built or the grid is exhausted."""
    cases: list[Case] = []
    bad: list[tuple[int, str]] = []
    try:
        cases.append(case_at(sc, 0, seed, params))
    except Unsupported as exc:
        bad.append((0, str(exc)))
    if sc.variation is None:
        return Selection(sc, 1, 0, 1, tuple(cases), tuple(bad))
    grid_size, exp = _expanded(sc)
    order = list(range(len(exp.valid)))
    if not full_grid:
        random.Random(seed).shuffle(order)
    want = len(order) if full_grid else params.sample_per_scenario
    n = 0
    for tried, i in enumerate(order):
        if n >= want or (not full_grid and tried >= params.max_tries_per_scenario):
            break
        try:
            cases.append(case_at(sc, i + 1, seed, params))
            n += 1
        except Unsupported as exc:
            bad.append((i + 1, str(exc)))
    return Selection(sc, grid_size, exp.discarded, len(exp.valid), tuple(cases), tuple(bad))


def load(path: str | Path) -> AlksScenario:
    """One scenario by key ('4.4_1') or by a template path."""
    for sc in catalogue():
        if str(path) in (sc.key, sc.template.name, str(sc.template)):
            return sc
    raise DatasetError(f"no ALKS scenario {path!r} (known: {', '.join(s.key for s in catalogue())})")
