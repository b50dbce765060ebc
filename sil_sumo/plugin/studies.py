"""Two small SUMO studies of the kind users bring, built with SUMO's own tools (not our converters).

``grid_study``: a netgenerate grid (two lanes per direction, traffic lights) with randomTrips.py
demand; ``merge_study``: a curved three-lane highway built with netconvert from plain XML, with
an on-ramp merging through an acceleration lane that ends (a lane drop) and an off-ramp;
``interchange_study``: two motorways crossing on a bridge with four slip ramps, written the way an
OpenStreetMap import describes it (one-way carriageways, OSM highway types from SUMO's own
typemap) in plain nodes/edges/connections XML for netconvert. Each
writes a ``.sumocfg`` and returns it with the id of the vehicle meant for SIL ("ego"). Used by
the tests and by the README example ("Plug SIL into your SUMO study"); every random source is seeded.
"""
from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import sumo
from sumolib import checkBinary

from sil_sumo.core.errors import SilSumoError

__all__ = ["Study", "grid_study", "merge_study", "interchange_study", "INTERCHANGE_EGO_ROUTE"]


@dataclass(frozen=True)
class Study:
    """A generated study: its configuration file and the vehicle SIL should drive."""

    sumocfg: Path
    vehicle_id: str


def _run(cmd: list[str]) -> None:
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SilSumoError(f"{Path(cmd[0]).name} failed ({done.returncode}): {done.stderr.strip()[-400:]}")


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _sumocfg(folder: Path, name: str, net: str, routes: list[str], step_length_s: float,
             seed: int, end_s: float) -> Path:
    cfg = folder / f"{name}.sumocfg"
    _write(cfg, f"""<configuration>
  <input>
    <net-file value="{net}"/>
    <route-files value="{','.join(routes)}"/>
  </input>
  <time><begin value="0"/><end value="{end_s:g}"/><step-length value="{step_length_s:g}"/></time>
  <random_number><seed value="{seed}"/></random_number>
  <processing><time-to-teleport value="-1"/><collision.action value="warn"/></processing>
  <report><no-step-log value="true"/><no-warnings value="true"/><duration-log.disable value="true"/></report>
</configuration>
""")
    return cfg


#: The ego's loop through the 4 x 4 grid: straight runs, right and left turns (edge ids of netgenerate).
GRID_EGO_ROUTE: tuple[str, ...] = (
    "A0A1", "A1B1", "B1B2", "B2C2", "C2C3", "C3D3", "D3D2", "D2D1", "D1C1", "C1C0", "C0B0",
    "B0A0", "A0A1", "A1A2")


def grid_study(folder: str | Path, seed: int = 1, step_length_s: float = 0.2,
               trips_period_s: float = 1.5, ego_depart_s: float = 30.0,
               end_s: float = 900.0, grid_number: int = 4) -> Study:
    """A ``grid_number`` x ``grid_number`` netgenerate grid (default 4; 250 m blocks, 2 lanes each
    way, 50 km/h, traffic lights); the ego's loop (``GRID_EGO_ROUTE``) needs at least 4."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    net = folder / "grid.net.xml"
    _run([checkBinary("netgenerate"), "--grid", "--grid.number", str(grid_number), "--grid.length", "250",
          "--default.lanenumber", "2", "--default.speed", "13.89",
          "--default-junction-type", "traffic_light", "--no-turnarounds", "true",
          "--seed", str(seed), "-o", str(net)])

    random_trips = Path(sumo.SUMO_HOME) / "tools" / "randomTrips.py"
    trips = folder / "traffic.trips.xml"
    # -r: randomTrips also writes routes (duarouter); keep them in the study folder, not the cwd.
    _run([sys.executable, str(random_trips), "-n", str(net), "-o", str(trips), "-r", str(folder / "traffic.rou.xml"),
          "--seed", str(seed),
          "-b", "0", "-e", str(end_s), "-p", str(trips_period_s), "--fringe-factor", "5",
          "--min-distance", "300", "--prefix", "t",
          "--trip-attributes", 'departLane="best" departSpeed="max"'])
    ego = folder / "ego.rou.xml"
    _write(ego, f"""<routes>
  <vType id="sil_car" length="4.5" width="1.9" maxSpeed="50" color="0,200,0"/>
  <vehicle id="ego" type="sil_car" depart="{ego_depart_s:g}" departLane="best" departSpeed="max">
    <route edges="{' '.join(GRID_EGO_ROUTE)}"/>
  </vehicle>
</routes>
""")
    return Study(_sumocfg(folder, "grid", net.name, [trips.name, ego.name], step_length_s, seed,
                          end_s), "ego")


def _arc(x0: float, y0: float, heading_rad: float, length_m: float, radius_m: float,
         n: int = 24) -> tuple[list[tuple[float, float]], float, float, float]:
    """Points of a circular arc (+radius turns left), and its end point and heading."""
    pts = []
    k = 1.0 / radius_m
    for i in range(1, n + 1):
        s = length_m * i / n
        th = heading_rad + s * k
        x = x0 + (math.sin(th) - math.sin(heading_rad)) / k
        y = y0 - (math.cos(th) - math.cos(heading_rad)) / k
        pts.append((x, y))
    x, y = pts[-1]
    return pts[:-1], x, y, heading_rad + length_m * k


def merge_study(folder: str | Path, seed: int = 1, step_length_s: float = 0.1,
                main_veh_per_hour: float = 1800.0, ramp_veh_per_hour: float = 360.0,
                ego_route: str = "ramp acc down on", ego_depart_lane: str = "best",
                ego_depart_s: float = 20.0,
                end_s: float = 600.0) -> Study:
    """A curved 3-lane highway (120 km/h) with an on-ramp, a 250 m acceleration lane that ends
    (4 -> 3 lanes) and an off-ramp 2 km later. ``ego_route``: the ego's edges, from "ramp" or
    "up" to "on" (stays on the highway) or "exit" (takes the off-ramp); ``ego_depart_lane`` a SUMO departLane value."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fmt = lambda pts: " ".join(f"{x:.2f},{y:.2f}" for x, y in pts)  # noqa: E731
    # Upstream 1.2 km curving left (R = 900 m), acceleration lane 250 m straight, then 2 km
    # curving right (R = 1200 m) to the off-ramp split, then 1.5 km on.
    up_shape, mx, my, h = _arc(0.0, 0.0, 0.0, 1200.0, 900.0)
    ax, ay = mx + 250.0 * math.cos(h), my + 250.0 * math.sin(h)
    down_shape, dx, dy, h2 = _arc(ax, ay, h, 2000.0, -1200.0)
    ex, ey = dx + 1500.0 * math.cos(h2), dy + 1500.0 * math.sin(h2)
    # The ramp joins from the right at 15 degrees, 400 m long.
    rh = h - math.radians(15.0)
    rx, ry = mx - 400.0 * math.cos(rh), my - 400.0 * math.sin(rh)
    oh = h2 - math.radians(20.0)
    ox, oy = dx + 300.0 * math.cos(oh), dy + 300.0 * math.sin(oh)
    nodes = folder / "merge.nod.xml"
    _write(nodes, f"""<nodes>
  <node id="start" x="0" y="0"/>
  <node id="merge" x="{mx:.2f}" y="{my:.2f}" type="priority"/>
  <node id="drop" x="{ax:.2f}" y="{ay:.2f}" type="priority"/>
  <node id="split" x="{dx:.2f}" y="{dy:.2f}" type="priority"/>
  <node id="end" x="{ex:.2f}" y="{ey:.2f}"/>
  <node id="ramp_start" x="{rx:.2f}" y="{ry:.2f}"/>
  <node id="exit_end" x="{ox:.2f}" y="{oy:.2f}"/>
</nodes>
""")
    edges = folder / "merge.edg.xml"
    _write(edges, f"""<edges>
  <edge id="up" from="start" to="merge" numLanes="3" speed="33.33" width="3.5" shape="0,0 {fmt(up_shape)} {mx:.2f},{my:.2f}"/>
  <edge id="ramp" from="ramp_start" to="merge" numLanes="1" speed="22.22" width="3.5"/>
  <edge id="acc" from="merge" to="drop" numLanes="4" speed="33.33" width="3.5"/>
  <edge id="down" from="drop" to="split" numLanes="3" speed="33.33" width="3.5" shape="{ax:.2f},{ay:.2f} {fmt(down_shape)} {dx:.2f},{dy:.2f}"/>
  <edge id="on" from="split" to="end" numLanes="3" speed="33.33" width="3.5"/>
  <edge id="exit" from="split" to="exit_end" numLanes="1" speed="22.22" width="3.5"/>
</edges>
""")
    cons = folder / "merge.con.xml"
    _write(cons, """<connections>
  <connection from="ramp" to="acc" fromLane="0" toLane="0"/>
  <connection from="up" to="acc" fromLane="0" toLane="1"/>
  <connection from="up" to="acc" fromLane="1" toLane="2"/>
  <connection from="up" to="acc" fromLane="2" toLane="3"/>
  <connection from="acc" to="down" fromLane="1" toLane="0"/>
  <connection from="acc" to="down" fromLane="2" toLane="1"/>
  <connection from="acc" to="down" fromLane="3" toLane="2"/>
  <connection from="down" to="on" fromLane="0" toLane="0"/>
  <connection from="down" to="on" fromLane="1" toLane="1"/>
  <connection from="down" to="on" fromLane="2" toLane="2"/>
  <connection from="down" to="exit" fromLane="0" toLane="0"/>
</connections>
""")
    net = folder / "merge.net.xml"
    _run([checkBinary("netconvert"), "-n", str(nodes), "-e", str(edges), "-x", str(cons),
          "--no-turnarounds", "true", "--offset.disable-normalization", "true",
          "--precision", "3", "-o", str(net)])
    routes = folder / "merge.rou.xml"
    _write(routes, f"""<routes>
  <vType id="car" length="4.5" width="1.9" maxSpeed="40" speedDev="0.1" sigma="0.5"/>
  <vType id="truck" vClass="truck" length="12" width="2.5" maxSpeed="25" speedDev="0.05"/>
  <vType id="sil_car" length="4.5" width="1.9" maxSpeed="50" color="0,200,0"/>
  <route id="main_on" edges="up acc down on"/>
  <route id="main_exit" edges="up acc down exit"/>
  <route id="ramp_on" edges="ramp acc down on"/>
  <route id="ego" edges="{ego_route}"/>
  <flow id="cars" type="car" route="main_on" begin="0" end="{end_s:g}" vehsPerHour="{main_veh_per_hour * 0.75:g}" departLane="random" departSpeed="max"/>
  <flow id="exiting" type="car" route="main_exit" begin="0" end="{end_s:g}" vehsPerHour="{main_veh_per_hour * 0.1:g}" departLane="random" departSpeed="max"/>
  <flow id="trucks" type="truck" route="main_on" begin="0" end="{end_s:g}" vehsPerHour="{main_veh_per_hour * 0.15:g}" departLane="0" departSpeed="max"/>
  <flow id="ramp" type="car" route="ramp_on" begin="0" end="{end_s:g}" vehsPerHour="{ramp_veh_per_hour:g}" departSpeed="max"/>
  <vehicle id="ego" type="sil_car" route="ego" depart="{ego_depart_s:g}" departLane="{ego_depart_lane}" departSpeed="max"/>
</routes>
""")
    return Study(_sumocfg(folder, "merge", net.name, [routes.name], step_length_s, seed, end_s),
                 "ego")


#: Approach directions of ``interchange_study`` in the order of a 90 degree left rotation:
#: eastbound and westbound on the 3-lane motorway, northbound and southbound on the 2-lane one.
_APPROACHES = ("E", "N", "W", "S")
#: The ego's route through the interchange: eastbound, the deceleration lane, the slip ramp
#: onto the southbound motorway, its acceleration lane (a lane that ends), on.
INTERCHANGE_EGO_ROUTE: tuple[str, ...] = ("E_in", "E_dec", "ramp_E", "S_acc", "S_out")


@dataclass(frozen=True)
class InterchangeLayout:
    """Geometry and demand of ``interchange_study``: m, m/s, vehicles per hour."""

    approach_m: float = 1500.0       #: carriageway length either side of the crossing
    ramp_offset_m: float = 350.0     #: diverge and merge nodes from the crossing
    decel_lane_m: float = 200.0      #: deceleration lane before each diverge
    accel_lane_m: float = 250.0      #: acceleration lane after each merge (then it ends)
    carriageway_offset_m: float = 10.0  #: each carriageway's axis from the motorway's centre
    ew_lanes: int = 3
    ns_lanes: int = 2
    ew_speed_mps: float = 33.33
    ns_speed_mps: float = 27.78
    ramp_speed_mps: float = 22.22
    ew_through_veh_per_hour: float = 1300.0
    ns_through_veh_per_hour: float = 800.0
    turning_veh_per_hour: float = 250.0
    truck_share: float = 0.1


def _rotate(x: float, y: float, quarter_turns: int) -> tuple[float, float]:
    for _ in range(quarter_turns % 4):
        x, y = -y, x
    return x, y


def interchange_study(folder: str | Path, seed: int = 1, step_length_s: float = 0.5,
                      end_s: float = 600.0, layout: InterchangeLayout = InterchangeLayout(),
                      ego_depart_s: float = 20.0) -> Study:
    """Two motorways crossing on a bridge (3 lanes east-west, 2 north-south, separate one-way
    carriageways as OSM maps them, ``highway.motorway``/``highway.motorway_link`` from SUMO's
    ``osmNetconvert.typ.xml``), a slip ramp for each right turn: a deceleration lane that
    appears before the diverge, a 1-lane link, an acceleration lane after the merge that ends
    (lane drop). Built from plain .nod/.edg/.con XML with netconvert; demand: through and
    turning flows per approach routed by SUMO (``from``/``to``), cars and trucks, seeded."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    g = layout
    big, near, c = g.approach_m, g.ramp_offset_m, g.carriageway_offset_m
    right = {d: _APPROACHES[(i - 1) % 4] for i, d in enumerate(_APPROACHES)}   # E -> S, ...
    into = {r: d for d, r in right.items()}                                     # S <- E, ...
    nodes, edges, cons, flows = [], [], [], []
    fmt = lambda pts: " ".join(f"{x:.2f},{y:.2f}" for x, y in pts)  # noqa: E731
    for k, d in enumerate(_APPROACHES):
        n = g.ew_lanes if d in ("E", "W") else g.ns_lanes
        v = g.ew_speed_mps if d in ("E", "W") else g.ns_speed_mps
        # The eastbound carriageway (y = -c, driving +x), rotated k quarter turns.
        for name, x in (("start", -big), ("dec", -near - g.decel_lane_m), ("div", -near),
                        ("mrg", near), ("drop", near + g.accel_lane_m), ("end", big)):
            px, py = _rotate(x, -c, k)
            kind = ' type="priority"' if name in ("dec", "div", "mrg", "drop") else ""
            nodes.append(f'  <node id="{d}_{name}" x="{px:.2f}" y="{py:.2f}"{kind}/>')
        mw = f'type="highway.motorway" speed="{v:g}"'
        edges += [f'  <edge id="{d}_in" from="{d}_start" to="{d}_dec" numLanes="{n}" {mw}/>',
                  f'  <edge id="{d}_dec" from="{d}_dec" to="{d}_div" numLanes="{n + 1}" {mw}/>',
                  f'  <edge id="{d}_mid" from="{d}_div" to="{d}_mrg" numLanes="{n}" {mw}/>',
                  f'  <edge id="{d}_acc" from="{d}_mrg" to="{d}_drop" numLanes="{n + 1}" {mw}/>',
                  f'  <edge id="{d}_out" from="{d}_drop" to="{d}_end" numLanes="{n}" {mw}/>']
        # The slip ramp to the right: a quarter circle from this diverge to the merge of the
        # carriageway to the right (centre (-near, -near) before rotation).
        r = near - c
        arc = [_rotate(-near + r * math.sin(t), -near + r * math.cos(t), k)
               for t in (math.pi / 2 * i / 12 for i in range(1, 12))]
        shape = [_rotate(-near, -c, k), *arc, _rotate(-c, -near, k)]
        edges.append(f'  <edge id="ramp_{d}" from="{d}_div" to="{right[d]}_mrg" numLanes="1" '
                     f'type="highway.motorway_link" speed="{g.ramp_speed_mps:g}" shape="{fmt(shape)}"/>')
        cons += [f'  <connection from="{d}_in" to="{d}_dec" fromLane="0" toLane="0"/>']
        cons += [f'  <connection from="{d}_in" to="{d}_dec" fromLane="{i}" toLane="{i + 1}"/>' for i in range(n)]
        cons += [f'  <connection from="{d}_dec" to="ramp_{d}" fromLane="0" toLane="0"/>']
        cons += [f'  <connection from="{d}_dec" to="{d}_mid" fromLane="{i + 1}" toLane="{i}"/>' for i in range(n)]
        cons += [f'  <connection from="{d}_mid" to="{d}_acc" fromLane="{i}" toLane="{i + 1}"/>' for i in range(n)]
        cons += [f'  <connection from="ramp_{into[d]}" to="{d}_acc" fromLane="0" toLane="0"/>']
        cons += [f'  <connection from="{d}_acc" to="{d}_out" fromLane="{i + 1}" toLane="{i}"/>' for i in range(n)]
        through = g.ew_through_veh_per_hour if d in ("E", "W") else g.ns_through_veh_per_hour
        for vtype, share in (("car", 1.0 - g.truck_share), ("truck", g.truck_share)):
            flows.append(f'  <flow id="{d}_through_{vtype}" type="{vtype}" from="{d}_in" to="{d}_out" '
                         f'begin="0" end="{end_s:g}" vehsPerHour="{through * share:g}" '
                         'departLane="best" departSpeed="max"/>')
        flows.append(f'  <flow id="{d}_right" type="car" from="{d}_in" to="{right[d]}_out" begin="0" '
                     f'end="{end_s:g}" vehsPerHour="{g.turning_veh_per_hour:g}" departLane="best" departSpeed="max"/>')
    stem = folder / "interchange"
    _write(stem.with_suffix(".nod.xml"), "<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    _write(stem.with_suffix(".edg.xml"), "<edges>\n" + "\n".join(edges) + "\n</edges>\n")
    _write(stem.with_suffix(".con.xml"), "<connections>\n" + "\n".join(cons) + "\n</connections>\n")
    net = folder / "interchange.net.xml"
    typemap = Path(sumo.SUMO_HOME) / "data" / "typemap" / "osmNetconvert.typ.xml"
    _run([checkBinary("netconvert"), "-n", str(stem.with_suffix(".nod.xml")),
          "-e", str(stem.with_suffix(".edg.xml")), "-x", str(stem.with_suffix(".con.xml")),
          "-t", str(typemap), "--no-turnarounds", "true", "--offset.disable-normalization", "true",
          "--precision", "3", "-o", str(net)])
    routes = folder / "interchange.rou.xml"
    _write(routes, "<routes>\n"
           '  <vType id="car" length="4.5" width="1.9" maxSpeed="40" speedDev="0.1" sigma="0.5"/>\n'
           '  <vType id="truck" vClass="truck" length="12" width="2.5" maxSpeed="25" speedDev="0.05"/>\n'
           '  <vType id="sil_car" length="4.5" width="1.9" maxSpeed="50" color="0,200,0"/>\n'
           + "\n".join(flows) + "\n"
           f'  <vehicle id="ego" type="sil_car" depart="{ego_depart_s:g}" departLane="best" departSpeed="max">\n'
           f'    <route edges="{" ".join(INTERCHANGE_EGO_ROUTE)}"/>\n  </vehicle>\n</routes>\n')
    return Study(_sumocfg(folder, "interchange", net.name, [routes.name], step_length_s, seed, end_s), "ego")
