"""The paper's aggregate metrics computed from episode rows."""
import math

from sil_sumo.core.params import SafetyParams
from sil_sumo.experiments.tables import result_rows, run_table
from sil_sumo.metrics import EpisodeResult, aggregate, cell_metrics, mean_ci


def _row(ep, seed=0, collided=False, dist=2100.0, t=70.0, lc=1, status="ok", direction="l2r"):
    r = EpisodeResult("highd_25", direction, "replay", "sil", seed, ep, status=status, collided=collided,
                      distance_m=dist, time_s=t, lane_changes=lc, track_length_m=2100.0)
    return r.row()


def test_cell_metrics_follow_the_paper_definitions():
    rows = [_row(0), _row(1, collided=True, dist=1050.0, t=35.0, lc=0), _row(2, lc=3),
            _row(3, status="failed")]
    m = cell_metrics(rows)
    assert m["N"] == 3 and m["failed"] == 1
    assert math.isclose(m["SR_c"], (1 - 1 / 3) * 100)
    d_mean = (2100 + 1050 + 2100) / 3
    assert math.isclose(m["SR_d"], d_mean / 2100 * 100)
    assert math.isclose(m["T_s"], (70 + 35 + 70) / 3)
    assert math.isclose(m["V_kmh"], d_mean / ((70 + 35 + 70) / 3) * 3.6)
    assert m["N_LC"] == 4


def test_distance_capped_at_track_length():
    m = cell_metrics([_row(0, dist=2500.0)])
    assert m["SR_d"] == 100.0


def test_aggregate_over_seeds_with_ci():
    rows = [_row(e, seed=s, collided=(s == 1 and e == 0)) for s in range(3) for e in range(4)]
    agg = aggregate(rows)
    assert len(agg) == 1 and agg[0]["seeds"] == 3 and agg[0]["episodes"] == 12
    vals = [100.0, 75.0, 100.0]
    mean, ci = mean_ci(vals)
    assert math.isclose(agg[0]["SR_c"], mean) and math.isclose(agg[0]["SR_c_ci"], ci)
    assert ci > 0
    table = run_table(rows)
    assert "SR_c" in table and "paper 100.0" in table


def test_row_round_trip():
    r = EpisodeResult("s", "l2r", "replay", "keep", 0, 1, min_ttc_s=math.inf)
    row = r.row()
    assert row["min_ttc_s"] is None
    assert EpisodeResult.from_row(row) == r


def _r(ep, regime="free", collided=False, at_fault=False, end="track_length", ttc=None, thw=None, seed=0,
       protocol="strict"):
    return EpisodeResult("highd_25", "l2r", "replay", "sil", seed, ep, protocol=protocol, collided=collided,
                         at_fault=at_fault, end_reason="collision" if collided else end, distance_m=2100.0,
                         time_s=70.0, track_length_m=2100.0, regime=regime,
                         min_ttc_s=math.inf if ttc is None else ttc,
                         min_thw_s=math.inf if thw is None else thw).row()


def test_at_fault_rate_and_regime_split():
    rows = [_r(0), _r(1, collided=True), _r(2, collided=True, at_fault=True),
            _r(3, "congested"), _r(4, "congested", collided=True, at_fault=True)]
    m = cell_metrics(rows)
    assert m["N"] == 5 and m["N_free"] == 3 and m["N_congested"] == 2
    assert math.isclose(m["SR_c"], 40.0) and math.isclose(m["SR_c_AV"], 60.0)
    assert math.isclose(m["SR_c_free"], 100 / 3) and math.isclose(m["SR_c_AV_free"], 200 / 3)
    assert m["SR_c_congested"] == 50.0 and m["SR_c_AV_congested"] == 50.0


def test_recording_end_is_counted_apart_not_as_a_failed_mission():
    rows = [_r(0), _r(1, end="data_end"), _r(2, end="data_end", collided=True), _r(3, end="time_limit")]
    m = cell_metrics(rows)
    # data_end without a collision: out of N (a collision before the end still counts).
    assert m["N"] == 3 and m["N_data_end"] == 1 and m["failed"] == 0
    assert math.isclose(m["SR_c"], 100 * 2 / 3)
    agg = aggregate(rows)
    assert agg[0]["N_data_end"] == 1
    assert "1 cut by the recording's end (not counted)" in run_table(rows)


def test_surrogate_safety_measures():
    rows = [_r(0, ttc=0.8, thw=0.3), _r(1, ttc=2.0, thw=0.9), _r(2, ttc=None, thw=1.2), _r(3, ttc=1.2, thw=0.4)]
    m = cell_metrics(rows)
    assert m["min_TTC_median_s"] == 1.6              # median of 0.8, 1.2, 2.0, inf (never closing in)
    assert m["share_TTC_below"] == 50.0              # 0.8 and 1.2 < 1.5 s
    assert math.isclose(m["min_THW_median_s"], 0.65)
    assert m["share_THW_below"] == 50.0              # 0.3 and 0.4 < 0.5 s


def test_protocol_is_a_key_and_old_rows_are_strict():
    old = _r(0)
    old.pop("protocol")                              # a row written before the field existed
    rows = [old, _r(0, protocol="paper", collided=True)]
    agg = aggregate(rows)
    assert {a["protocol"]: a["SR_c"] for a in agg} == {"strict": 100.0, "paper": 0.0}
    assert "replay-paper sil" in run_table(rows)


def test_threshold_labels_come_from_the_params():
    labels = {r.metric: r.label for r in result_rows(SafetyParams(critical_ttc_s=2.25, critical_headway_s=0.8))}
    assert labels["share_TTC_below"] == "episodes with min TTC < 2.25 s (%)"
    assert labels["share_THW_below"] == "episodes with min THW < 0.8 s (%)"
