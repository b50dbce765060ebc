"""The authors' evaluation loop re-implemented in numpy from the points of docs/protocols.md, beside ours in SUMO.

Ours: ``python -m sil_sumo run --protocol paper --policy authors`` (libsumo, the episode loop).
This file: the same recording (read with the project's loader, no SUMO), driven by a loop written
from the issue's points 1-8 alone: sight to the top-left corner < 70 px on own lanes, axis-
aligned overlap with seen vehicles beyond 200 px, the unbounded lateral PI (4, 2), the lock-out
(> 5 of the last 199 steps), blind laps of 1,335 px with both integrators reset, episode 0 at
frame 1 and later ones at frame 2, the R2L sign as coded or fixed, and their hand-written policy
(a change only with the leader closer than C + 5 px and the side safe; right only below 100 px/s;
speed from the phase law with V_d = the lane maximum, clamped to [20, 120] px/s). The speed is
set directly within the 1 g bound the SUMO side also uses (their code has no bound; ours needs
one for SUMO).

    python benchmarks/authors_loop.py --scenario highd_25 --seeds 5 --episodes 20 --out /tmp/authors
      # runs ours (SUMO, --policy authors and --policy sil) into OUT/, then this loop on every
      # distinct start, and prints the comparison per direction and start lane
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sil_sumo.core.params import KMH, PaperProtocolParams
from sil_sumo.episode.episode import World

P = PaperProtocolParams()
#: eta_v of the paper (5 km/h) and the side buffer B of our perception (alongside within 5 m).
ETA_MPS, SIDE_BUFFER_M = 5.0 * KMH, 5.0
#: Vehicles count in every lane their body reaches into by more than this, m (as in perception).
BODY_OVERLAP_M = 0.3
TIME_LIMIT_S = 150.0
G_MPS2 = 9.81
GAP_RECOVERY_S, MIN_D_M = 2.0, 0.5


@dataclass
class Outcome:
    end: str
    lane_changes: int
    distance_m: float
    time_s: float
    logged_distance_m: float

    @property
    def v_kmh(self) -> float:
        return self.distance_m / self.time_s * 3.6 if self.time_s > 0 else 0.0


def _lanes_reached(seg: Any, y: np.ndarray, w: np.ndarray) -> list[set[int]]:
    lo, hi = seg.lanes_of(y - w / 2 + BODY_OVERLAP_M), seg.lanes_of(y + w / 2 - BODY_OVERLAP_M)
    centre = seg.lanes_of(y)
    out = []
    for a, b, c in zip(lo.tolist(), hi.tolist(), centre.tolist()):
        s = {c} if c >= 0 else set()
        if a >= 0 and b >= 0:
            s |= set(range(min(a, b), max(a, b) + 1))
        out.append(s)
    return out


def run_loop(world: World, direction: str, lane0: int, episode: int, r2l_sign: str = "fixed") -> Outcome:
    """One episode of the authors' loop (module docstring) from start lane ``lane0``."""
    road = world.carriageways[direction]
    seg = road.segments[0]
    sign = road.sign
    data = world.traffic_data
    s = data.schedule
    dt = data.step_length_s
    x_origin = data.window_x_m[direction][0]
    n = seg.n_lanes
    centres = seg.lane_centre_y_m
    C = P.safe_distance_m
    L, W = P.av_length_m, P.av_width_m
    x = x_origin + sign * P.entry_m
    y = float(centres[lane0])
    v = P.start_speed_mps(lane0, n)
    target = lane0
    changing = False
    i_lat = 0.0
    history: list[bool] = []
    wraps = changes = steps = 0
    dist = 0.0
    frame = P.start_frame_of(episode)
    flip = direction == "r2l" and r2l_sign == "as-coded"
    while True:
        r = s.rows(frame)
        ox, oy, ov = s.x_m[r], s.y_m[r], s.speed_mps[r]
        veh = s.row_vehicle[r]
        ol, ow = data.length_m[veh], data.width_m[veh]
        own = seg.lanes_of(oy) >= 0
        # Point 3: sight to the top-left corner (image: x left, y up = SUMO +y) < 70 px.
        dxp = (ox - ol / 2 - x) * P.px_per_m_x
        dyp = (oy + ow / 2 - y) * P.px_per_m_y
        seen = own & (np.hypot(dxp, dyp) < P.neighbour_range_px)
        ox, oy, ov, ol, ow = ox[seen], oy[seen], ov[seen], ol[seen], ow[seen]
        # Point 6: axis-aligned overlap with a seen vehicle, beyond 200 px of the lap.
        if (x - x_origin) * sign > P.collision_check_from_m:
            if np.any((np.abs(ox - x) < (L + ol) / 2) & (np.abs(oy - y) < (W + ow) / 2)):
                return Outcome("collision", changes, dist, steps * dt, wraps * P.frame_width_m + (x - x_origin) * sign)
        lane = seg.lane_at(y)
        if lane < 0:
            return Outcome("off_road", changes, dist, steps * dt, wraps * P.frame_width_m + (x - x_origin) * sign)
        if dist >= P.track_length_m:
            return Outcome("track_length", changes, min(dist, P.track_length_m), steps * dt,
                           wraps * P.frame_width_m + (x - x_origin) * sign)
        if steps * dt >= TIME_LIMIT_S or frame + 1 > s.last_step:
            return Outcome("time_limit" if steps * dt >= TIME_LIMIT_S else "data_end", changes, dist, steps * dt,
                           wraps * P.frame_width_m + (x - x_origin) * sign)
        # The policy (point 8).
        ds = (ox - x) * sign
        gap = np.abs(ds) - (ol + L) / 2
        reach = _lanes_reached(seg, oy, ow)
        in_lane = np.array([lane in rs for rs in reach], bool)
        ahead = in_lane & (ds > 0)
        lead = int(np.flatnonzero(ahead)[np.argmin(gap[ahead])]) if ahead.any() else -1

        def side_safe(k: int) -> bool:
            if not 0 <= k < n:
                return False
            m = np.array([k in rs for rs in reach], bool)
            return not np.any(gap[m] < SIDE_BUFFER_M)

        action = 0
        if lead >= 0 and gap[lead] < C + P.x_m(P.authors_change_margin_px):
            left, right = lane + 1, lane - 1
            if side_safe(left):
                action = +1
            elif v < P.x_m(P.authors_right_below_px_s) and side_safe(right):
                action = -1
        vd = P.desired_speed_mps(lane, n)
        if lead < 0:
            ax = (vd - v) / dt
        else:
            d, vt = float(gap[lead]), float(ov[lead])
            if d > C:
                ax = (vt * vt - v * v) / (2 * max(d - C, MIN_D_M))
            elif vt - v < -ETA_MPS:
                ax = -v * v / (2 * max(d, MIN_D_M))
            else:
                recover = (2 * (vt - v) - (C - d) / GAP_RECOVERY_S) / GAP_RECOVERY_S
                ax = min((vt * vt - v * v) / (2 * max(d, MIN_D_M)), recover)
        v_cmd = min(max(v + ax * dt, P.x_m(P.authors_speed_min_px_s)), P.x_m(P.authors_speed_max_px_s))
        # Point 2: the lock-out.
        if sum(history[-P.lockout_window_steps:]) > P.lockout_max_non_lk_steps:
            action = 0
        if not changing:
            if action and 0 <= lane + action < n:
                target, changing = lane + action, True
            else:
                target = lane
        history.append(changing)
        # Motion: speed within 1 g, point 1's PI on the lateral offset (+ = left), point 7's sign.
        a = min(max((v_cmd - v) / dt, -G_MPS2), G_MPS2)
        e = sign * (float(centres[target]) - y)
        i_lat += e * dt
        v_lat = P.lateral_kp * e + P.lateral_ki * i_lat
        if flip:
            v_lat = -v_lat
        v = max(v + a * dt, 0.0)
        x += sign * v * dt
        y += sign * v_lat * dt
        if changing and abs(float(centres[target]) - y) < 0.1:
            changing = False
            changes += 1
        # Point 4: a blind lap, integrators reset.
        if (x - x_origin) * sign >= P.entry_m + P.lap_m:
            x -= sign * P.lap_m
            i_lat = 0.0
            wraps += 1
        dist += v * dt
        steps += 1
        frame += 1


def ours(scenario: str, policy: str, seeds: int, episodes: int, out: Path, r2l_sign: str) -> list[dict]:
    """Rows of our SUMO loop (``run --protocol paper``), both directions, into ``out``."""
    cmd = [sys.executable, "-m", "sil_sumo", "run", "--scenario", scenario, "--policy", policy, "--protocol", "paper",
           "--direction", "both", "--seeds", *map(str, range(seeds)), "--episodes", str(episodes),
           "--paper-r2l-sign", r2l_sign, "--out", str(out), "--quiet"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines() if x.strip()]


def compare(rows: list[dict], world: World, r2l_sign: str) -> tuple[list[str], bool]:
    """Per direction and start lane: outcomes of ours and of this loop, and whether they match."""
    cache: dict[tuple, Outcome] = {}
    groups: dict[tuple, list[tuple[dict, Outcome]]] = defaultdict(list)
    for r in rows:
        key = (r["direction"], r["start_lane"], min(r["episode"], 1))
        if key not in cache:
            cache[key] = run_loop(world, r["direction"], r["start_lane"], r["episode"], r2l_sign)
        groups[(r["direction"], r["start_lane"])].append((r, cache[key]))
    ok_all = True
    lines = ["| dir | start lane | episodes | ours: ends | numpy: ends | ours: lane changes / ep | numpy | ours: V̄ km/h | numpy | ours: logged / driven | match |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (d, lane), pairs in sorted(groups.items()):
        ends_o = defaultdict(int)
        ends_n = defaultdict(int)
        match = True
        for r, o in pairs:
            end_o = "finish" if r["end_reason"] == "track_length" else r["end_reason"]
            end_n = "finish" if o.end == "track_length" else o.end
            ends_o[end_o] += 1
            ends_n[end_n] += 1
            v_o = r["mean_speed_mps"] * 3.6
            match &= end_o == end_n and abs(r["lane_changes"] - o.lane_changes) <= 1 and abs(v_o - o.v_kmh) <= 0.02 * o.v_kmh
        ok_all &= match
        lc_o = np.mean([r["lane_changes"] for r, _ in pairs])
        lc_n = np.mean([o.lane_changes for _, o in pairs])
        v_o = np.mean([r["mean_speed_mps"] * 3.6 for r, _ in pairs])
        v_n = np.mean([o.v_kmh for _, o in pairs])
        logged = np.mean([(r.get("extra") or {}).get("logged_distance_m", math.nan) / max(r["distance_m"], 1e-9)
                          for r, _ in pairs])
        fmt = lambda e: ", ".join(f"{k} {v}" for k, v in sorted(e.items()))  # noqa: E731
        lines.append(f"| {d.upper()} | {lane} | {len(pairs)} | {fmt(ends_o)} | {fmt(ends_n)} | {lc_o:.2f} | {lc_n:.2f} "
                     f"| {v_o:.1f} | {v_n:.1f} | {logged:.3f} | {'yes' if match else '**no**'} |")
    return lines, ok_all


def summary(rows: list[dict]) -> str:
    by = defaultdict(list)
    for r in rows:
        by[r["direction"]].append(r)
    out = []
    for d, rs in sorted(by.items()):
        n = len(rs)
        coll = sum(r["collided"] for r in rs)
        off = sum(r["end_reason"] == "off_road" for r in rs)
        sr_d = 100 * np.mean([min(r["distance_m"] / r["track_length_m"], 1.0) for r in rs])
        v = np.mean([r["mean_speed_mps"] * 3.6 for r in rs])
        lc = np.mean([r["lane_changes"] for r in rs])
        out.append(f"{d.upper()}: SR_c {100 * (1 - coll / n):.1f} %, off road {off}, SR_d {sr_d:.1f} %, "
                   f"V̄ {v:.1f} km/h, lane changes / episode {lc:.2f} (N = {n})")
    return "; ".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="highd_25")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--paper-r2l-sign", default="fixed", choices=("fixed", "as-coded"))
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    world = World.get(args.scenario)
    print(f"# {args.scenario}, paper protocol, R2L sign {args.paper_r2l_sign}, {args.seeds} seeds x {args.episodes}")
    rows = ours(args.scenario, "authors", args.seeds, args.episodes, args.out / "authors", args.paper_r2l_sign)
    lines, ok = compare(rows, world, args.paper_r2l_sign)
    print("\n## --policy authors (SUMO) beside the numpy loop, per start lane\n")
    print("\n".join(lines))
    print(f"\nours, --policy authors: {summary(rows)}")
    sil = ours(args.scenario, "sil", args.seeds, args.episodes, args.out / "sil", args.paper_r2l_sign)
    print(f"ours, --policy sil:     {summary(sil)}")
    print(f"\nall start lanes match: {ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
