"""Benchmark metrics (DTW, nDTW, endpoint errors, aggregation) and the Table 1 report."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from retarget.bench.metrics import SceneResult, aggregate
from retarget.bench.report import format_table, json_summary, plot_results
from retarget.metrics import DEFAULT_D_TH_M, dtw_distance, endpoint_errors, ndtw


def naive_dtw(R: np.ndarray, Q: np.ndarray) -> float:
    D = np.full((len(R) + 1, len(Q) + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(1, len(R) + 1):
        for j in range(1, len(Q) + 1):
            cost = math.dist(R[i - 1], Q[j - 1])
            D[i, j] = cost + min(D[i - 1, j], D[i, j - 1], D[i - 1, j - 1])
    return float(D[-1, -1])


def rotation(axis: list[float], angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def transform(R: np.ndarray, p: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def line(n: int) -> np.ndarray:
    return np.stack([np.linspace(0.3, 0.7, n), np.zeros(n), np.full(n, 0.2)], axis=1)


# --- DTW and nDTW -------------------------------------------------------------------------


def test_ndtw_is_one_for_identical_paths() -> None:
    R = line(40)
    assert dtw_distance(R, R) == 0.0
    assert ndtw(R, R.copy(), DEFAULT_D_TH_M) == 1.0


def test_ndtw_falls_monotonically_with_offset() -> None:
    # A constant offset costs at least `off` per matched pair and the diagonal alignment uses
    # exactly N pairs, so DTW = N * off and nDTW = exp(-off / d_th).
    R = line(50)
    offsets = [0.0, 0.01, 0.02, 0.05]
    scores = [ndtw(R, R + [0.0, off, 0.0], 0.05) for off in offsets]
    assert all(a > b for a, b in itertools.pairwise(scores))
    np.testing.assert_allclose(scores, [1.0, np.exp(-0.2), np.exp(-0.4), np.exp(-1.0)])


def test_dtw_hand_computed_case() -> None:
    # R = (0, 1) on the x axis, Q = (0, 0.5, 1). Point costs c[i][j] = |R_i - Q_j|:
    #   row R0: 0, 0.5, 1      row R1: 1, 0.5, 0
    # Cumulative D: D[0] = 0, 0.5, 1.5; D[1][0] = 1; D[1][1] = 0.5 + min(0.5, 1, 0) = 0.5;
    # D[1][2] = 0 + min(D[0][2] = 1.5, D[1][1] = 0.5, D[0][1] = 0.5) = 0.5.
    R = [[0.0, 0, 0], [1.0, 0, 0]]
    Q = [[0.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0]]
    assert dtw_distance(R, Q) == pytest.approx(0.5, abs=1e-12)
    assert dtw_distance(Q, R) == pytest.approx(0.5, abs=1e-12)
    d_th = 0.05
    assert ndtw(R, Q, d_th) == pytest.approx(math.exp(-0.5 / (2 * d_th)), rel=1e-12)
    # Normalised by the reference's length: swapping the roles changes the score.
    assert ndtw(Q, R, d_th) == pytest.approx(math.exp(-0.5 / (3 * d_th)), rel=1e-12)


def test_dtw_warps_away_a_pause_on_a_longer_path() -> None:
    # Q traces R but lingers at the start and middle: DTW aligns the repeats at no cost,
    # whereas a lock-step comparison after resampling Q to R's length would not.
    R = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    Q = R[[0, 0, 0, 1, 1, 2]]
    assert dtw_distance(R, Q) == 0.0
    assert ndtw(R, Q) == 1.0
    lockstep = np.linalg.norm(R - Q[[0, 2, 5]], axis=1).sum()  # every other sample of Q
    assert lockstep == pytest.approx(0.1)
    # Where warping cannot hide a detour, it costs: R = (0, 2), Q = (0, 1, 1, 2) on x.
    # Each of Q's middle points is 1 m from both ends of R: DTW = 0 + 1 + 1 + 0 = 2.
    R2 = [[0.0, 0, 0], [2.0, 0, 0]]
    Q2 = [[0.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]
    assert dtw_distance(R2, Q2) == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (6, 1), (5, 5), (9, 4), (3, 13), (25, 30)])
def test_dtw_matches_naive_double_loop(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    for _ in range(5):
        R = rng.normal(size=(shape[0], 3))
        Q = rng.normal(size=(shape[1], 3))
        assert dtw_distance(R, Q) == pytest.approx(naive_dtw(R, Q), rel=1e-10, abs=1e-12)


@pytest.mark.parametrize(
    ("R", "Q", "d_th", "match"),
    [
        (np.zeros((4, 2)), np.zeros((4, 3)), 0.05, r"R must have shape \(N>=1, 3\)"),
        (np.zeros((4, 3)), np.zeros((0, 3)), 0.05, r"Q must have shape"),
        (np.zeros(3), np.zeros((4, 3)), 0.05, r"R must have shape"),
        (
            np.array([[0, 0, np.nan], [1, 0, 0]]),
            np.zeros((2, 3)),
            0.05,
            r"R has non-finite rows \[0\]",
        ),
        (
            np.zeros((2, 3)),
            np.array([[0, 0, 0], [np.inf, 0, 0]]),
            0.05,
            r"Q has non-finite rows \[1\]",
        ),
        (np.zeros((2, 3)), np.zeros((2, 3)), 0.0, r"d_th_m must be finite and > 0, got 0.0"),
        (np.zeros((2, 3)), np.zeros((2, 3)), -0.01, r"d_th_m must be finite and > 0"),
        (np.zeros((2, 3)), np.zeros((2, 3)), float("nan"), r"d_th_m must be finite and > 0"),
    ],
)
def test_ndtw_rejects_invalid_input(R: Any, Q: Any, d_th: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ndtw(R, Q, d_th)


def test_ndtw_reports_every_problem_at_once() -> None:
    with pytest.raises(ValueError, match=r"d_th_m.*R must.*Q must"):
        ndtw(np.zeros((3, 2)), np.zeros((3, 4)), 0.0)


# --- endpoint errors ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("axis", "angle"), [([0, 0, 1], 0.3), ([1, -2, 0.5], 1.2), ([0.3, 1, 1], 3.1), ([1, 0, 0], 0)]
)
def test_endpoint_errors_known_translation_and_rotation(axis: list[float], angle: float) -> None:
    A = rotation([1, 1, 0], 0.7)  # a non-trivial target orientation
    T_target = transform(A, [0.5, 0.1, 0.2])
    T_final = transform(A @ rotation(axis, angle), [0.503, 0.096, 0.2])  # 3-4-5 offset
    position_m, angle_rad = endpoint_errors(T_final, T_target)
    assert position_m == pytest.approx(0.005, abs=1e-12)
    assert angle_rad == pytest.approx(angle, abs=1e-9)
    assert endpoint_errors(T_target, T_final)[1] == pytest.approx(angle, abs=1e-9)


def test_endpoint_errors_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r"T_final must have shape \(4, 4\), got \(3, 3\)"):
        endpoint_errors(np.eye(3), np.eye(4))


# --- SceneResult and aggregate ------------------------------------------------------------


def result(split: str, setting: str, method: str, index: int, **fields: Any) -> SceneResult:
    ref = setting == "reference"
    defaults: dict[str, Any] = {
        "planned": True,
        "failure": None,
        "plan_time_s": 1.0,
        "endpoint_error_m": 0.001,
        "orientation_error_rad": 0.0,
        "plan_endpoint_error_m": 0.001,
        "plan_orientation_error_rad": 0.0,
        "collided": False,
        "max_penetration_m": 0.0,
        "plan_collided": False,
        "plan_max_penetration_m": 0.0,
        "ndtw": 0.9 if ref else None,
        "plan_ndtw": 0.9 if ref else None,
    }
    return SceneResult(split, setting, method, index, **{**defaults, **fields})


def base_goal_multi() -> list[SceneResult]:
    errors = [0.001, 0.002, 0.005, 0.008]  # 5 mm exactly is not a success
    collided = [False, True, False, True]
    times = [0.1, 0.4, 0.2, 0.3]
    orient = [0.0, 0.1, 0.2, 0.3]
    plan_errors = [0.0, 0.0, 0.001, 0.006]
    plan_collided = [False, False, False, True]
    return [
        result(
            "base",
            "goal",
            "multi",
            i,
            endpoint_error_m=errors[i],
            collided=collided[i],
            max_penetration_m=0.002 if collided[i] else 0.0,
            plan_time_s=times[i],
            orientation_error_rad=orient[i],
            plan_endpoint_error_m=plan_errors[i],
            plan_collided=plan_collided[i],
        )
        for i in range(4)
    ]


def attach_reference_single() -> list[SceneResult]:
    nan = float("nan")
    return [
        result("attach", "reference", "single", 0, endpoint_error_m=0.001, ndtw=0.9),
        result(
            "attach", "reference", "single", 1, endpoint_error_m=0.003, ndtw=0.7, plan_time_s=3.0
        ),
        result(
            "attach",
            "reference",
            "single",
            2,
            planned=False,
            failure="planning failed in stage 'seat_ik': unreachable",
            plan_time_s=0.5,
            endpoint_error_m=nan,
            orientation_error_rad=nan,
            plan_endpoint_error_m=nan,
            plan_orientation_error_rad=nan,
            ndtw=None,
            plan_ndtw=None,
        ),
    ]


def test_aggregate_counts_successes_collisions_means_and_times() -> None:
    agg = aggregate(base_goal_multi())
    g = agg["base"]["goal"]["multi"]
    assert g["n"] == 4
    assert g["success_rate"] == 0.5  # 1 and 2 mm succeed; 5 and 8 mm do not
    assert g["collisions"] == 2
    assert g["endpoint_error_mm"] == pytest.approx((1 + 2 + 5 + 8) / 4)
    assert g["orientation_error_deg"] == pytest.approx(0.15 * 180 / math.pi)
    assert g["ndtw"] is None
    assert g["plan_time_median_s"] == pytest.approx(0.25)  # between 0.2 and 0.3
    # p90 of sorted (0.1, 0.2, 0.3, 0.4), linear: rank 0.9 * 3 = 2.7 -> 0.3 + 0.7 * 0.1
    assert g["plan_time_p90_s"] == pytest.approx(0.37)
    assert g["plan"]["success_rate"] == 0.75
    assert g["plan"]["collisions"] == 1
    assert g["plan"]["endpoint_error_mm"] == pytest.approx((0 + 0 + 1 + 6) / 4)
    assert g["plan"]["ndtw"] is None
    assert g["planning_failures"] == 0


def test_aggregate_counts_planning_failures_as_unsuccessful() -> None:
    agg = aggregate(attach_reference_single())
    g = agg["attach"]["reference"]["single"]
    assert g["n"] == 3
    assert g["success_rate"] == pytest.approx(2 / 3)
    assert g["planning_failures"] == 1
    assert g["endpoint_error_mm"] == pytest.approx(2.0)  # (1 + 3) / 2 over the planned scenes
    assert g["ndtw"] == pytest.approx(0.8)  # (0.9 + 0.7) / 2
    assert g["plan"]["ndtw"] == pytest.approx(0.9)
    assert g["plan_time_median_s"] == pytest.approx(1.0)  # of (0.5, 1.0, 3.0)
    # rank 0.9 * 2 = 1.8 -> 1.0 + 0.8 * (3.0 - 1.0)
    assert g["plan_time_p90_s"] == pytest.approx(2.6)


def test_aggregate_keeps_only_present_groups_in_table_order() -> None:
    results = attach_reference_single() + base_goal_multi()
    results.append(result("base", "goal", "trajopt", 0, collided=True, max_penetration_m=0.01))
    results.insert(0, result("base", "reference", "multi", 0))
    agg = aggregate(results)
    assert list(agg) == ["base", "attach"]
    assert list(agg["base"]) == ["goal", "reference"]
    assert list(agg["attach"]) == ["reference"]
    assert list(agg["base"]["goal"]) == ["trajopt", "multi"]
    assert agg["base"]["goal"]["trajopt"]["collisions"] == 1
    assert aggregate([]) == {}


def test_scene_result_to_dict_round_trips() -> None:
    r = attach_reference_single()[0]
    d = r.to_dict()
    assert d["split"] == "attach" and d["ndtw"] == 0.9
    assert SceneResult(**d) == r
    json.dumps(d)  # plain types only


def test_scene_result_rejects_bad_fields_and_lists_them() -> None:
    with pytest.raises(ValueError, match=r"split must be one of \('base', 'attach'\).*ndtw must"):
        result("table", "goal", "multi", 0, ndtw=0.5)
    with pytest.raises(ValueError, match="must name its failure"):
        result("base", "goal", "multi", 0, planned=False)


# --- report -------------------------------------------------------------------------------


def summary(
    n: int, success: float, collisions: int, err_mm: float, ndtw_: float | None
) -> dict[str, Any]:
    return {
        "n": n,
        "success_rate": success,
        "collisions": collisions,
        "endpoint_error_mm": err_mm,
        "orientation_error_deg": 1.0,
        "ndtw": ndtw_,
        "plan_time_median_s": 0.5,
        "plan_time_p90_s": 0.9,
        "plan": {"success_rate": 1.0, "collisions": 0, "endpoint_error_mm": 0.1, "ndtw": ndtw_},
        "planning_failures": 0,
    }


def hand_aggregate() -> dict[str, Any]:
    return {
        "base": {
            "goal": {
                "multi": summary(4, 0.5, 2, 4.0, None),
                "trajopt": summary(4, 0.25, 3, 12.345, None),
            },
            "reference": {
                "single": summary(4, 0.75, 1, 2.5, 0.8),
                "multi": summary(4, 1.0, 0, 0.42, 0.912),
            },
        },
        "attach": {
            "goal": {"multi": summary(5, 0.6, 1, 3.21, None)},
            "reference": {"multi": summary(5, 0.8, 0, float("nan"), 0.7)},
        },
    }


def table_rows(table: str) -> dict[str, tuple[list[str], list[str]]]:
    rows: dict[str, tuple[list[str], list[str]]] = {}
    setting = ""
    for line in table.splitlines():
        if line.startswith(("Goal only", "With reference")):
            setting = "goal" if line.startswith("Goal") else "reference"
        elif line.startswith("  "):
            label, base, attach = line.split("|")
            rows[f"{setting}/{label.strip()}"] = (base.split(), attach.split())
    return rows


def test_format_table_has_rows_in_order_and_the_numbers() -> None:
    table = format_table(hand_aggregate(), 0.05)
    lines = table.splitlines()
    assert "Base" in lines[1] and "Attach" in lines[1]
    assert "End. err. mm" in table and "Succ. (<5mm)" in table and "nDTW" in table
    labels = [ln.split("|")[0].strip() for ln in lines]
    goal, ref = labels.index("Goal only (no reference)"), labels.index("With reference path")
    assert labels[goal + 1 : goal + 3] == ["trajopt", "multi"]
    assert labels[ref + 1 : ref + 3] == ["single", "multi"]
    rows = table_rows(table)
    assert rows["goal/trajopt"] == (["12.35", "25%", "3/4", "--"], ["--"] * 4)
    assert rows["goal/multi"] == (["4.00", "50%", "2/4", "--"], ["3.21", "60%", "1/5", "--"])
    assert rows["reference/single"] == (["2.50", "75%", "1/4", "0.800"], ["--"] * 4)
    assert rows["reference/multi"] == (
        ["0.42", "100%", "0/4", "0.912"],
        ["--", "80%", "0/5", "0.700"],
    )
    assert "d_th = 50 mm" in lines[-1] and "executed env rollouts" in lines[-1]


def test_format_table_skips_an_absent_setting() -> None:
    agg = {"base": {"goal": {"single": summary(2, 1.0, 0, 1.0, None)}}}
    table = format_table(agg, 0.02)
    assert "Goal only (no reference)" in table
    assert "With reference path" not in table
    assert "d_th = 20 mm" in table


def test_plot_results_writes_a_png(tmp_path: Path) -> None:
    path = tmp_path / "table1.png"
    plot_results(hand_aggregate(), path)
    data = path.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n")
    assert len(data) > 10_000


def test_json_summary_has_exactly_the_required_shape() -> None:
    out = json_summary(hand_aggregate(), seed=7, scenes=20, d_th_m=0.05)
    assert set(out) == {"format_version", "seed", "scenes", "d_th_m", "results"}
    assert (out["format_version"], out["seed"], out["scenes"], out["d_th_m"]) == (1, 7, 20, 0.05)
    assert {s: set(v) for s, v in out["results"].items()} == {
        "base": {"goal", "reference"},
        "attach": {"goal", "reference"},
    }
    keys = {
        "success_rate",
        "collisions",
        "endpoint_error_mm",
        "ndtw",
        "plan_time_median_s",
        "plan_time_p90_s",
    }
    for settings in out["results"].values():
        for methods in settings.values():
            for m in methods.values():
                assert set(m) == keys
                assert type(m["collisions"]) is int
    assert out["results"]["base"]["reference"]["multi"] == {
        "success_rate": 1.0,
        "collisions": 0,
        "endpoint_error_mm": 0.42,
        "ndtw": 0.912,
        "plan_time_median_s": 0.5,
        "plan_time_p90_s": 0.9,
    }
    assert out["results"]["base"]["goal"]["trajopt"]["ndtw"] is None
    assert out["results"]["attach"]["reference"]["multi"]["endpoint_error_mm"] is None  # NaN
    json.dumps(out, allow_nan=False)
