"""Rules from real demonstrations (beyond the paper, §6): recorded drivers' actions -> ILP tasks.

From a converted scenario's ``tracks.parquet`` every recorded vehicle is, in turn, the 'AV':
once per ``sample_period_s`` its perception predicate vector is computed with the simulation's
own ``sil_sumo.core.perception`` from the other vehicles of that frame, and labelled with what the
driver then did: a left or right lane change starting within ``lane_change_horizon_s`` (SUMO's
lane index grows leftwards), or braking harder than ``brake_decel_mps2``. Each label becomes a
Popper task over all 36 predicates, learned with the noisy (MDL) learner, and compared with what
the paper's rules h1-h10 would have done in the same states.
"""
from __future__ import annotations

import random
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.features import feature_vector
from sil_sumo.core.perception import Ego, neighbours_from_frame, perceive
from sil_sumo.core.predicates import PREDICATES
from sil_sumo.core.schema import ScenarioFiles, ScenarioMeta
from sil_sumo.logic.ilp import Hypothesis, LearnResult, learn_task
from sil_sumo.logic.knowledge import files_sha256, write_task
from sil_sumo.logic.task import load_task
from sil_sumo.logic.thresholds import FScoreParams, build_task, holds_on, learn_fscore, scores

#: Replay step of a folder without meta.json (HighD's 25 Hz frame period), s.
DEFAULT_STEP_S = 0.04


@dataclass(frozen=True)
class DemoParams:
    """How recorded tracks become labelled examples."""

    #: One sample per vehicle every this many seconds (decorrelates consecutive frames), s.
    sample_period_s: float = 1.0
    #: A lane change is 'taken' in a state if the lane index changes within this horizon, s.
    lane_change_horizon_s: float = 2.0
    #: Braking: the recorded longitudinal acceleration is below minus this, m/s^2 (ours: a firm,
    #: deliberate deceleration; engine braking stays above it).
    brake_decel_mps2: float = 1.0
    #: At most this many samples per task (seeded subsample), to bound learning time.
    max_samples: int = 4000
    seed: int = 42
    #: Learner bounds for these tasks (demonstrations are noisy: the MDL mode is used).
    max_body: int = 3
    max_clauses: int = 2
    timeout_s: float = 20.0


#: Demonstration heads and the paper's decision they correspond to.
DEMO_HEADS: dict[str, str] = {
    "llc_taken": "LLC chosen by h2/h4/h6 (llc_isBetter, not fatal, not risky)",
    "rlc_taken": "RLC chosen by h1/h3/h7 (rlc_isBetter, not fatal, not risky)",
    "brake_taken": "brake phase h10",
}


def _paper_decisions(p: dict[str, bool]) -> dict[str, bool]:
    """What the paper's printed rules h1-h10 and aggregation would do (for comparison only)."""
    busy = lambda s: p[f"{s}_isBusy"]  # noqa: E731
    llc_fatal = busy("left") or not p["left_isValid"]
    rlc_fatal = busy("right") or not p["right_isValid"]
    llc_risky = (busy("backLeft") and p["backLeftVel_isBigger"]) or \
        (busy("frontLeft") and p["frontLeftVel_isLower"])
    rlc_risky = (busy("backRight") and p["backRightVel_isBigger"]) or \
        (busy("frontRight") and p["frontRightVel_isLower"])
    llc_better = busy("front") and not busy("left") and not busy("frontLeft")
    rlc_better = busy("front") and busy("left") and busy("frontLeft") and not busy("right") \
        and not busy("frontRight")
    llc = llc_better and not llc_fatal and not llc_risky
    rlc = rlc_better and not rlc_fatal and not rlc_risky and not llc
    brake = busy("front") and p["frontVel_isLower"] and not p["frontDist_isSafe"]
    return {"llc_taken": llc, "rlc_taken": rlc, "brake_taken": brake}


def _lane_counts(files: ScenarioFiles, tracks) -> dict[str, int]:
    """Lanes per edge: from the .net.xml when sumolib can read it, else the recorded maximum."""
    try:
        import sumolib  # noqa: PLC0415  # lazy: SUMO tools, only to read a network file

        net = sumolib.net.readNet(str(files.net))
        return {e.getID(): e.getLaneNumber() for e in net.getEdges()}
    except Exception:  # noqa: BLE001 - fall back to what the tracks show
        return (tracks.groupby("edge_id")["lane_index"].max() + 1).to_dict()


def extract_samples(folder: str | Path, params: DemoParams = DemoParams()
                    ) -> tuple[list[dict[str, bool]], dict[str, list[bool]], dict[str, Any]]:
    """(predicate dicts, labels per demo head, info) from a converted scenario folder."""
    d = extract_demonstrations(folder, params)
    return d.samples, d.labels, d.info


@dataclass
class Demonstrations:
    """Recorded states: predicates, numeric features (``sil_sumo.core.features.FEATURES``), the
    recorded vehicle each state belongs to (for held-out splits), labels per demo head."""

    samples: list[dict[str, bool]]
    features: list[list[float]]
    vehicles: list[str]
    labels: dict[str, list[bool]]
    info: dict[str, Any]
    #: The recorded direction of travel of each state's vehicle ('l2r' / 'r2l'; empty: unknown).
    directions: list[str] = field(default_factory=list)

    def of_direction(self, direction: str) -> Demonstrations:
        """The states of the vehicles travelling ``direction`` (held-out figures per carriageway)."""
        keep = [i for i, d in enumerate(self.directions) if d == direction]
        return Demonstrations([self.samples[i] for i in keep], [self.features[i] for i in keep],
                              [self.vehicles[i] for i in keep],
                              {h: [v[i] for i in keep] for h, v in self.labels.items()},
                              {**self.info, "direction": direction, "samples": len(keep),
                               "vehicles": len({self.vehicles[i] for i in keep})},
                              [direction] * len(keep))


def extract_demonstrations(folder: str | Path, params: DemoParams = DemoParams()) -> Demonstrations:
    """The states of a converted scenario folder (module docstring)."""
    import pandas as pd  # noqa: PLC0415  # lazy: 0.25-0.45 s, only to read recorded tracks

    files = ScenarioFiles(Path(folder))
    if not files.tracks.is_file():
        raise SilSumoError(f"{files.tracks}: no converted tracks (convert the scenario first)")
    meta = ScenarioMeta.read(files) if files.meta.is_file() else ScenarioMeta()
    step = meta.step_length_s or DEFAULT_STEP_S
    t = pd.read_parquet(files.tracks)
    lanes = _lane_counts(files, t)
    widths = meta.lane_widths_m()
    lane_width = float(np.mean(widths)) if widths else 3.75
    every = max(1, round(params.sample_period_s / step))
    horizon = max(1, round(params.lane_change_horizon_s / step))
    t = t.sort_values(["vehicle_id", "frame"], kind="stable").reset_index(drop=True)
    # future lane index of the same vehicle, `horizon` frames later (NaN when it has left)
    key = t["vehicle_id"].astype(str) + "#" + (t["frame"] + horizon).astype(str)
    lane_at = pd.Series(t["lane_index"].to_numpy(), index=t["vehicle_id"].astype(str) + "#"
                        + t["frame"].astype(str))
    future = lane_at.reindex(key.to_numpy()).to_numpy()
    edge_future = pd.Series(t["edge_id"].astype(str).to_numpy(), index=lane_at.index).reindex(
        key.to_numpy()).to_numpy()
    cand = np.flatnonzero((t["frame"].to_numpy() % every == 0) & ~pd.isna(future)
                          & (edge_future == t["edge_id"].astype(str).to_numpy()))
    rng = random.Random(params.seed)
    if len(cand) > params.max_samples:
        cand = np.array(sorted(rng.sample(list(cand), params.max_samples)))
    col = {c: t[c].to_numpy() for c in ("frame", "x_m", "y_m", "heading_deg", "speed_mps",
                                        "accel_mps2", "length_m", "width_m", "lane_index")}
    vid = t["vehicle_id"].astype(str).to_numpy()
    edge = t["edge_id"].astype(str).to_numpy()
    dirn = t["direction"].astype(str).to_numpy()
    by_frame = np.argsort(col["frame"], kind="stable")
    fr_sorted = col["frame"][by_frame]
    samples: list[dict[str, bool]] = []
    feats: list[list[float]] = []
    owners: list[str] = []
    dirs: list[str] = []
    labels: dict[str, list[bool]] = {h: [] for h in DEMO_HEADS}
    for i in cand:
        lo, hi = np.searchsorted(fr_sorted, col["frame"][i], "left"), \
            np.searchsorted(fr_sorted, col["frame"][i], "right")
        g = by_frame[lo:hi]
        g = g[(dirn[g] == dirn[i]) & (vid[g] != vid[i])]
        n_lanes = int(lanes.get(edge[i], 1))
        li = int(col["lane_index"][i])
        ego = Ego(float(col["speed_mps"][i]), float(col["length_m"][i]), float(col["width_m"][i]),
                  left_valid=li < n_lanes - 1, right_valid=li > 0)
        nb = neighbours_from_frame(
            (float(col["x_m"][i]), float(col["y_m"][i])), float(col["heading_deg"][i]), li,
            np.column_stack((col["x_m"][g], col["y_m"][g])), col["lane_index"][g],
            edge[g] == edge[i], lane_width, col["speed_mps"][g], col["length_m"][g],
            col["width_m"][g], col["heading_deg"][g])
        perc = perceive(ego, nb)
        samples.append(perc.as_dict())
        feats.append(feature_vector(perc))
        owners.append(str(vid[i]))
        dirs.append(str(dirn[i]))
        d_lane = int(future[i]) - li
        labels["llc_taken"].append(d_lane > 0)
        labels["rlc_taken"].append(d_lane < 0)
        labels["brake_taken"].append(float(col["accel_mps2"][i]) < -params.brake_decel_mps2)
    info = {"scenario": files.name, "rows": int(len(t)), "samples": len(samples),
            "vehicles": int(t["vehicle_id"].nunique()), "params": asdict(params),
            "synthetic": meta.synthetic}
    return Demonstrations(samples, feats, owners, labels, info, dirs)


def task_files(head: str, samples: list[dict[str, bool]], labels: list[bool],
               source: str) -> dict[str, str]:
    """A Popper task over all 36 predicates for one demonstration head."""
    bias = [f"% Rules from demonstrations: {head} in {source} ({len(samples)} states).",
            f"head_pred({head},1)."] + [f"body_pred({p},1)." for p in PREDICATES]
    bk = [":- dynamic " + ", ".join(f"{p}/1" for p in PREDICATES) + "."]
    exs = []
    for i, (s, y) in enumerate(zip(samples, labels)):
        bk.append(f"state(d{i}).")
        bk.extend(f"{p}(d{i})." for p in PREDICATES if s[p])
        exs.append(f"{'pos' if y else 'neg'}({head}(d{i})).")
    return {"bias.pl": "\n".join(bias) + "\n", "bk.pl": "\n".join(bk) + "\n",
            "exs.pl": "\n".join(exs) + "\n"}


@dataclass
class DemoResult:
    head: str
    learned: LearnResult
    n_pos: int
    n_neg: int
    #: Agreement of the paper's decision with the recorded actions on the same states.
    paper_tp: int
    paper_fp: int
    paper_fn: int
    sha256: str

    def to_dict(self) -> dict[str, Any]:
        pp = self.paper_tp / (self.paper_tp + self.paper_fp) if self.paper_tp + self.paper_fp else 0.0
        pr = self.paper_tp / (self.paper_tp + self.paper_fn) if self.paper_tp + self.paper_fn else 0.0
        return {"head": self.head, "paper_counterpart": DEMO_HEADS[self.head],
                "n_pos": self.n_pos, "n_neg": self.n_neg, "dataset_sha256": self.sha256,
                "learned": self.learned.to_dict(),
                "paper_precision": round(pp, 4), "paper_recall": round(pr, 4)}


def learn_from_tracks(folder: str | Path, tasks_dir: str | Path,
                      params: DemoParams = DemoParams(), demo: Demonstrations | None = None
                      ) -> tuple[list[DemoResult], dict]:
    """Extract demonstrations (or use ``demo``), write one task per head under ``tasks_dir``,
    learn each."""
    d = demo if demo is not None else extract_demonstrations(folder, params)
    samples, labels, info = d.samples, d.labels, d.info
    if not samples:
        raise SilSumoError(f"{folder}: no usable states in the tracks")
    paper = [_paper_decisions(s) for s in samples]
    out = []
    for head in DEMO_HEADS:
        ys = labels[head]
        if not any(ys):
            info.setdefault("skipped", []).append(f"{head}: no positive example")
            continue
        files = task_files(head, samples, ys, info["scenario"])
        path = write_task(Path(tasks_dir) / head, files)
        res = learn_task(path, noisy=True, max_body=params.max_body,
                         max_clauses=params.max_clauses, timeout_s=params.timeout_s)
        tp = sum(1 for y, d in zip(ys, paper) if y and d[head])
        fp = sum(1 for y, d in zip(ys, paper) if not y and d[head])
        fn = sum(1 for y, d in zip(ys, paper) if y and not d[head])
        out.append(DemoResult(head, res, sum(ys), len(ys) - sum(ys), tp, fp, fn,
                              files_sha256(files)))
    return out, info


# ----------------------------------------------------------------------------- held-out vehicles
@dataclass(frozen=True)
class HeldOutParams:
    """Held-out evaluation of rules from demonstrations."""

    #: Folds over the recorded vehicles: every state of a vehicle is in the same fold.
    folds: int = 5
    seed: int = 42
    #: The learner: best F_beta within the size bound (labels too rare for MDL, see docs).
    beta: float = 1.0
    max_body: int = 3
    max_clauses: int = 2


def _mean_ci(xs: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % t-interval over folds."""
    n = len(xs)
    m = sum(xs) / n if n else 0.0
    if n < 2:
        return m, 0.0
    sd = (sum((x - m) ** 2 for x in xs) / (n - 1)) ** 0.5
    t = {2: 12.71, 3: 4.30, 4: 3.18, 5: 2.78, 6: 2.57, 7: 2.45, 8: 2.36, 9: 2.31, 10: 2.26}.get(n, 2.0)
    return m, t * sd / n ** 0.5


def vehicle_folds(vehicles: list[str], folds: int, seed: int) -> dict[str, int]:
    """Fold of each recorded vehicle (seeded shuffle, round robin): a vehicle's states are all
    in one fold, so a rule is never scored on a vehicle it was learned from."""
    ids = sorted(set(vehicles))
    random.Random(seed).shuffle(ids)
    return {v: i % folds for i, v in enumerate(ids)}


def heldout_evaluation(demo: Demonstrations, tasks_dir: str | Path,
                       params: HeldOutParams = HeldOutParams()) -> dict[str, Any]:
    """Per demo head: rules learned on the vehicles of k-1 folds (thresholds and relevance
    filter from those vehicles only), scored on the held-out fold's vehicles, beside the paper's
    h1-h10 decision and the majority-class baseline on the same states; mean +- 95 % CI over
    folds of precision, recall and F1; and the rule learned from every vehicle."""
    fold_of = vehicle_folds(demo.vehicles, params.folds, params.seed)
    vehicles = list(fold_of)
    paper = [_paper_decisions(s) for s in demo.samples]
    fp = FScoreParams(beta=params.beta, max_body=params.max_body, max_clauses=params.max_clauses)
    out: dict[str, Any] = {"folds": params.folds, "vehicles": len(vehicles), "heads": {}}
    for head in DEMO_HEADS:
        ys = demo.labels[head]
        if not any(ys):
            out["heads"][head] = {"n_pos": 0, "n": len(ys), "skipped": "no positive example"}
            continue
        per: dict[str, list[dict[str, float]]] = {"learned": [], "paper": [], "majority": []}
        for k in range(params.folds):
            tr = [i for i, v in enumerate(demo.vehicles) if fold_of[v] != k]
            te = [i for i, v in enumerate(demo.vehicles) if fold_of[v] == k]
            ytr = [ys[i] for i in tr]
            if not any(ytr) or not te:
                continue
            files, _ = build_task(head, [demo.samples[i] for i in tr], [demo.features[i] for i in tr],
                                  ytr, f"{demo.info['scenario']} fold {k}")
            res = learn_fscore(load_task(write_task(Path(tasks_dir) / f"{head}_fold{k}", files)), fp)
            yte = [ys[i] for i in te]
            majority = sum(ytr) * 2 >= len(ytr)
            per["learned"].append(scores([holds_on(res.hypothesis, demo.samples[i], demo.features[i])
                                          for i in te], yte))
            per["paper"].append(scores([paper[i][head] for i in te], yte))
            per["majority"].append(scores([majority] * len(te), yte))
        files, bias = build_task(head, demo.samples, demo.features, ys, demo.info["scenario"])
        full = learn_fscore(load_task(write_task(Path(tasks_dir) / f"{head}_all", files)), fp)
        used = [l.predicate for c in (full.hypothesis.clauses if full.hypothesis else ()) for l in c]
        out["heads"][head] = {
            "n_pos": sum(ys), "n": len(ys), "rule": full.to_prolog(), "thresholds": bias.describe(used),
            **{name: {m: dict(zip(("mean", "ci95"), _mean_ci([x[m] for x in sc])))
                      for m in ("precision", "recall", "f1", "accuracy")}
               for name, sc in per.items()}}
    return out


__all__ = ["DemoParams", "HeldOutParams", "Demonstrations", "extract_demonstrations",
           "heldout_evaluation", "vehicle_folds", "DEMO_HEADS", "DemoResult", "extract_samples", "task_files",
           "learn_from_tracks", "Hypothesis"]
