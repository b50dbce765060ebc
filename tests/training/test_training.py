"""Neural baselines' training: state-action extraction, BC/MDN/GAIL training, checkpoints."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch
from conftest import private_dir

from sil_sumo.core.decision import LANE_ACTIONS
from sil_sumo.core.perception import FEATURE_NAMES, Ego, FeatureScale, Neighbours, perceive
from sil_sumo.policies.checkpoint import load_checkpoint, save_checkpoint
from sil_sumo.policies.networks import BCMDN, DNNIL, ActorCritic
from sil_sumo.training.bc import BCParams, class_weights, classification_report, mean_loss, split_by_vehicle, train_bc
from sil_sumo.training.dataset import (
    ACTION_INDEX,
    ExtractionParams,
    extract_pairs,
    label_actions,
    load_or_extract,
    road_lanes,
)
from sil_sumo.training.gail import GAILParams, gae, train_gail

LK, LLC, RLC = (ACTION_INDEX[a] for a in LANE_ACTIONS)


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory):
    """A private SIL_SUMO_MODELS (the repository's models/ is never touched)."""
    yield from private_dir(tmp_path_factory, "SIL_SUMO_MODELS", "models")


@pytest.fixture(scope="module")
def small(small_highd, models_dir):
    from sil_sumo.cache import ensure_converted
    from sil_sumo.core.scenario import load_scenario

    sc = load_scenario(small_highd)
    files = ensure_converted(sc, None, quiet=True)
    return sc, files


@pytest.fixture(scope="module")
def pairs(small):
    sc, files = small
    return load_or_extract(files, sc.perception)


def test_label_actions_compares_lane_at_t_plus_h():
    veh = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1])
    frame = np.array([0, 1, 2, 3, 4, 0, 1, 3, 4])      # vehicle 1 misses frame 2
    lane = np.array([0, 0, 1, 1, 1, 2, 2, 1, 1])
    got = label_actions(veh, frame, lane, 2)
    # t=0 -> lane(2)=1 > 0: LLC; t=1 -> 1: LLC; t=2 -> 1: LK; t=3,4 no t+2 row
    assert got[:5].tolist() == [LLC, LLC, LK, -1, -1]
    # vehicle 1: frame 0 -> no frame 2 row (-1); frame 1 -> frame 3 lane 1 < 2: RLC
    assert got[5:].tolist() == [-1, RLC, -1, -1]
    lane_off = lane.copy()
    lane_off[2] = -1
    assert label_actions(veh, frame, lane_off, 2)[0] == -1   # off every lane at t+H


def test_road_lanes_match_the_simulations_lane_rule(small):
    from sil_sumo.sim.road import read_carriageways

    _, files = small
    road = read_carriageways(files.net)["l2r"]
    seg = road.segments[0]
    rng = np.random.default_rng(0)
    y = rng.uniform(seg.lane_centre_y_m.min() - 4, seg.lane_centre_y_m.max() + 4, 300)
    x = np.full(300, (seg.x_start_m + seg.x_end_m) / 2)
    lanes, n = road_lanes(road, x, y)
    assert lanes.tolist() == [seg.lane_at(v) for v in y]
    assert set(n.tolist()) == {seg.n_lanes}


def test_features_of_a_hand_made_frame_equal_perceive(small):
    from sil_sumo.sim.road import read_carriageways

    sc, files = small
    roads = read_carriageways(files.net)
    seg = roads["l2r"].segments[0]
    y0, y1 = float(seg.lane_centre_y_m[0]), float(seg.lane_centre_y_m[1])
    xm = (seg.x_start_m + seg.x_end_m) / 2
    rows = []
    # ego 'a' in lane 0; 'b' 40 m ahead in lane 0; 'c' 20 m behind in lane 1; 'a' moves to lane 1.
    for f in range(30):
        ya = y0 if f < 20 else y1
        for vid, x, y, v in (("a", xm + f, ya, 30.0), ("b", xm + 40 + f, y0, 25.0), ("c", xm - 20 + f, y1, 33.0)):
            rows.append(dict(vehicle_id=vid, frame=f, x_m=x, y_m=y, speed_mps=v, length_m=4.5,
                             width_m=1.8, direction="l2r"))
    tracks = pd.DataFrame(rows)
    got = extract_pairs(tracks, roads, 0.04, ExtractionParams(horizon_s=0.4), sc.perception)
    assert len(got) == 3 * 20          # the last H = 10 frames of each vehicle have no label
    a = got[got.vehicle_id == "a"].set_index("frame")
    assert (a.loc[range(10, 20), "action"] == LLC).all() and (a.loc[range(0, 10), "action"] == LK).all()
    feats = a.loc[0, list(FEATURE_NAMES)].to_numpy(np.float32)
    nb = Neighbours(np.array([40.0, -20.0]), np.array([0.0, y1 - y0]), np.array([0, 1]),
                    np.array([25.0, 33.0]), np.full(2, 4.5), np.full(2, 1.8))
    want = perceive(Ego(30.0, 4.5, 1.8, left_valid=True, right_valid=False), nb, sc.perception).features()
    np.testing.assert_array_equal(feats, want)
    scale = FeatureScale()
    assert feats[FEATURE_NAMES.index("front_ds")] == pytest.approx(40 / scale.distance_m)
    assert feats[FEATURE_NAMES.index("backLeft_ds")] == pytest.approx(-20 / scale.distance_m)
    assert feats[FEATURE_NAMES.index("ego_speed")] == pytest.approx(30 / scale.speed_mps)
    assert feats[FEATURE_NAMES.index("left_ds")] == 1.0 and feats[FEATURE_NAMES.index("back_ds")] == -1.0



def test_a_vehicle_on_the_lane_line_is_perceived_in_both_lanes(small):
    """As in the simulation: 'c', centred in lane 1 but 0.5 m into lane 0, is both
    behind 'a' in its lane and behind-left; with a larger overlap margin it is behind-left only."""
    from dataclasses import replace

    from sil_sumo.sim.road import read_carriageways

    sc, files = small
    roads = read_carriageways(files.net)
    seg = roads["l2r"].segments[0]
    y0 = float(seg.lane_centre_y_m[0])
    line = y0 + float(seg.lane_width_m[0]) / 2
    xm = (seg.x_start_m + seg.x_end_m) / 2
    rows = [{"vehicle_id": vid, "frame": f, "x_m": x + f, "y_m": y, "speed_mps": 30.0, "length_m": 4.5,
             "width_m": 1.8, "direction": "l2r"}
            for f in range(15) for vid, x, y in (("a", xm, y0), ("c", xm - 20, line + 0.9 - 0.5))]
    scale = FeatureScale()
    for overlap, in_back in ((sc.perception.body_overlap_m, True), (0.6, False)):
        got = extract_pairs(pd.DataFrame(rows), roads, 0.04, ExtractionParams(horizon_s=0.2),
                            replace(sc.perception, body_overlap_m=overlap))
        a = got[got.vehicle_id == "a"].set_index("frame")
        assert a.loc[0, "backLeft_ds"] == pytest.approx(-20 / scale.distance_m)
        assert a.loc[0, "back_ds"] == (pytest.approx(-20 / scale.distance_m) if in_back else -1.0)

def test_extraction_from_the_recording_is_stored_with_its_source_hash(small, pairs):
    import pyarrow.parquet as pq

    from converters.scenario_files import read_tracks
    from sil_sumo.training.dataset import file_sha256

    sc, files = small
    tracks = read_tracks(files.tracks, columns=["direction"])
    n_l2r = int((tracks["direction"] == "l2r").sum())
    assert 0.85 * n_l2r < len(pairs.table) <= n_l2r        # every L2R row with a row at t+H
    assert set(pairs.table["direction"]) == {"l2r"}
    x = pairs.states
    assert x.shape == (len(pairs.table), len(FEATURE_NAMES)) and x.dtype == np.float32
    assert np.all(x >= -1) and np.all(x <= 1) and np.all(x[:, -1] >= 0)
    bal = pairs.class_balance()
    assert sum(bal.values()) == len(pairs.table) and bal["LK"] > 0.9 * len(pairs.table)
    assert bal["LLC"] > 0 and bal["RLC"] > 0
    meta = pq.read_schema(pairs.path).metadata[b"sil_sumo"].decode()
    assert file_sha256(files.tracks) in meta and pairs.source_sha256 == file_sha256(files.tracks)
    again = load_or_extract(files, sc.perception)          # cached: same file, same table
    assert again.path == pairs.path and again.data_hash == pairs.data_hash
    pd.testing.assert_frame_equal(again.table, pairs.table)
    other = load_or_extract(files, sc.perception, ExtractionParams(horizon_s=0.5, frame_stride=5))
    assert other.data_hash != pairs.data_hash and len(other.table) < len(pairs.table) / 4


def test_split_is_by_vehicle_and_weights_counter_imbalance(pairs):
    v = pairs.table["vehicle_id"].to_numpy(dtype=object)
    tr, va = split_by_vehicle(v, 0.2, 0)
    assert not set(v[tr]) & set(v[va]) and len(tr) + len(va) == len(v)
    y = np.array([0] * 90 + [1] * 9 + [2] * 1)
    w = class_weights(y, 1.0)
    assert w[2] > w[1] > w[0] and np.isclose(w[y].mean(), 1.0)
    np.testing.assert_allclose(w[0] * 90, w[2] * 1, rtol=1e-9)   # balanced: equal class mass
    assert np.allclose(class_weights(y, 0.0), 1.0)
    rep = classification_report(np.array([0, 0, 1, 2]), np.array([0, 1, 1, 0]))
    assert rep["accuracy"] == 0.5 and rep["LLC"]["precision"] == 0.5 and rep["RLC"]["f1"] == 0.0


@pytest.mark.parametrize("kind", ["dnnil", "bcmdn"])
def test_a_few_steps_reduce_the_loss_and_seed_fixes_the_weights(pairs, kind):
    x, y = pairs.states, pairs.actions
    v = pairs.table["vehicle_id"].to_numpy(dtype=object)
    cfg = BCParams(epochs=1, lr=1e-3, seed=3)
    torch.manual_seed(3)
    from sil_sumo.training.bc import build_model

    fresh = build_model(kind, x.shape[1], cfg)
    if kind == "bcmdn":  # the same action standardisation train_bc fits
        oh = torch.nn.functional.one_hot(torch.as_tensor(y), 3).float()
        fresh.a_mean.copy_(oh.mean(0))
        fresh.a_std.copy_(oh.std(0))
    before = mean_loss(fresh, kind, x[:20000], y[:20000], cfg)
    res = train_bc(kind, x, y, v, cfg, max_steps=60)
    after = mean_loss(res.model, kind, x[:20000], y[:20000], cfg)
    assert after < before - 0.05 * abs(before)
    again = train_bc(kind, x, y, v, cfg, max_steps=60)
    for (n1, p1), (n2, p2) in zip(res.model.state_dict().items(), again.model.state_dict().items()):
        assert n1 == n2 and torch.equal(p1, p2), n1
    other = train_bc(kind, x, y, v, BCParams(epochs=1, lr=1e-3, seed=4), max_steps=60)
    assert not all(torch.equal(p1, p2) for p1, p2 in zip(res.model.state_dict().values(),
                                                         other.model.state_dict().values()))
    assert set(res.report) >= {"accuracy", "LK", "LLC", "RLC", "macro_f1"}


def test_mdn_inference_deterministic_and_stochastic():
    torch.manual_seed(0)
    m = BCMDN(17, n_components=4)
    x = torch.rand(5, 17)
    out = m(x)
    assert out.pi.shape == (5, 4) and out.mu.shape == (5, 4, 3) and torch.all(out.sigma >= m.sigma_eps)
    assert torch.allclose(out.pi.sum(-1), torch.ones(5))
    s = x[0].numpy()
    a, mean = m.act(s)
    assert a == int(np.argmax(mean)) and np.allclose(mean, m.mean_action(x[:1])[0].detach().numpy())
    g1, g2 = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    seq1 = [m.act(s, True, g1)[0] for _ in range(30)]
    seq2 = [m.act(s, True, g2)[0] for _ in range(30)]
    assert seq1 == seq2 and set(seq1) <= {0, 1, 2}


@pytest.mark.parametrize("model", [DNNIL(17), BCMDN(17), ActorCritic(17)], ids=["dnnil", "bcmdn", "gail"])
def test_checkpoint_round_trip_gives_identical_actions(tmp_path, model):
    kind = {DNNIL: "dnnil", BCMDN: "bcmdn", ActorCritic: "gail"}[type(model)]
    args = {"n_in": 17, "hidden": [128, 128]}
    if kind == "bcmdn":
        model.a_mean.copy_(torch.tensor([0.9, 0.05, 0.05]))
        args.update(n_components=model.k, temperature=1.0, sigma_eps=model.sigma_eps)
    path = save_checkpoint(tmp_path / f"{kind}.pt", kind, model, args, data_hash="abc", config={"seed": 0})
    loaded, meta = load_checkpoint(path)
    assert meta["kind"] == kind and meta["data_hash"] == "abc"
    states = np.random.default_rng(0).uniform(-1, 1, (300, 17)).astype(np.float32)
    for s in states:
        a1, o1 = model.act(s)
        a2, o2 = loaded.act(s)
        assert a1 == a2 and np.array_equal(o1, o2)


def test_bad_checkpoint_is_a_clear_error(tmp_path):
    from sil_sumo.core.errors import SilSumoError

    bad = tmp_path / "x.pt"
    bad.write_text("not torch")
    with pytest.raises(SilSumoError, match="x.pt: not a sil_sumo checkpoint"):
        load_checkpoint(bad)
    with pytest.raises(SilSumoError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


def test_gae_matches_a_hand_computation():
    r = np.array([1.0, 1.0, 1.0], np.float32)
    v = np.array([0.5, 0.5, 0.5], np.float32)
    done = np.array([False, True, False])
    adv, ret = gae(r, v, done, last_value=2.0, gamma=0.9, lam=0.5)
    d2 = 1 + 0.9 * 2.0 - 0.5
    d1 = 1 - 0.5                     # terminal: no bootstrap
    d0 = 1 + 0.9 * 0.5 - 0.5
    np.testing.assert_allclose(adv, [d0 + 0.45 * d1, d1, d2], rtol=1e-6)
    np.testing.assert_allclose(ret, adv + v)


@pytest.mark.e2e
def test_gail_trains_by_rollouts_in_the_env_and_is_seeded(small_highd, pairs):
    from sil_sumo.envs.highway import HighwayReplayEnv

    x, y = pairs.states[:20000], pairs.actions[:20000]
    cfg = GAILParams(iterations=2, steps_per_iteration=192, minibatch_size=64, bc_init_epochs=1, seed=5)
    env = HighwayReplayEnv(scenario=str(small_highd), seed=5)
    try:
        r1 = train_gail(env, x, y, cfg)
        r2 = train_gail(env, x, y, cfg)
    finally:
        env.close()
    assert [h["iteration"] for h in r1.history] == [1, 2]
    assert all(0 < h["d_expert"] < 1 and h["mean_reward"] > 0 for h in r1.history)
    for p1, p2 in zip(r1.policy.state_dict().values(), r2.policy.state_dict().values()):
        assert torch.equal(p1, p2)
    assert r1.history == r2.history
