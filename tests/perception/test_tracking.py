"""Object tracking on synthetic depth: a mug-like model (a round body and a handle) whose
points are the camera-facing side of its true pose."""

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from perception.config import TrackingConfig
from perception.geometry.icp import ObjectModel, icp
from perception.track_steps import redetect
from perception.tracking import track_object

VIEW = np.array([0.0, 0.8, -0.6])  # the camera looks along +y and down


def _mug() -> trimesh.Trimesh:
    body = trimesh.creation.cylinder(radius=0.04, height=0.09, sections=48)
    handle = trimesh.creation.box((0.03, 0.015, 0.06))
    handle.apply_translation((0.05, 0.0, 0.0))
    mug = trimesh.util.concatenate([body, handle])
    mug.apply_translation((0.0, 0.0, 0.045))  # standing on z = 0
    return mug


def _pose(yaw: float, xyz: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = xyz
    return T


def _seen(mesh: trimesh.Trimesh, T: np.ndarray, handle: bool = True, seed: int = 1) -> np.ndarray:
    pts, faces = trimesh.sample.sample_surface_even(mesh, 4000, seed=seed)
    keep = mesh.face_normals[faces] @ T[:3, :3].T @ VIEW < -0.1
    if not handle:
        keep &= faces < len(mesh.faces) - 12  # the handle box's 12 faces come last
    world = pts[keep] @ T[:3, :3].T + T[:3, 3]
    return world + np.random.default_rng(seed).normal(0.0, 0.0015, world.shape)


def _yaw(T: np.ndarray) -> float:
    return float(np.arctan2(T[1, 0], T[0, 0]))


def test_rotation_prior_holds_a_yaw_the_points_do_not_observe() -> None:
    mesh = _mug()
    model = ObjectModel.from_mesh(mesh, 3000)
    truth = _pose(1.9, (0.1, 0.2, 0.08))
    obs = _seen(mesh, truth, handle=False)  # the round body only: yaw is free
    start = truth.copy()
    start[:3, 3] += (0.004, -0.003, 0.002)
    held = icp(model, obs, start, 30, 0.015, rotation_prior_m2=(0.003 / np.radians(3.0)) ** 2)
    assert abs(_yaw(held.T_world_object) - 1.9) < np.radians(1.0)
    assert np.abs(held.T_world_object[:3, 3] - truth[:3, 3]).max() < 0.002
    seen = _seen(mesh, truth)  # with the handle, the prior does not stop a real correction
    turned = _pose(1.9 + np.radians(8.0), tuple(truth[:3, 3]))
    fixed = icp(model, seen, turned, 30, 0.015, rotation_prior_m2=(0.003 / np.radians(3.0)) ** 2)
    assert abs(_yaw(fixed.T_world_object) - 1.9) < np.radians(2.0)


def test_redetection_refuses_a_hidden_handle_and_finds_a_visible_one() -> None:
    mesh = _mug()
    model = ObjectModel.from_mesh(mesh, 3000)
    config = TrackingConfig()
    truth = _pose(0.7, (0.0, 0.3, 0.0))
    last = _pose(0.7 + 2.0, (0.03, 0.28, 0.0))  # a lost track: wrong yaw, offset
    assert redetect(model, _seen(mesh, truth, handle=False), last, config) is None
    found = redetect(model, _seen(mesh, truth), last, config)
    assert found is not None
    assert abs(np.angle(np.exp(1j * (_yaw(found.T_world_object) - 0.7)))) < np.radians(4.0)


def test_track_keeps_the_yaw_through_a_lift_with_the_handle_hidden() -> None:
    mesh = _mug()
    model = ObjectModel.from_mesh(mesh, 3000)
    n = 40
    heights = np.concatenate([np.zeros(10), np.linspace(0.0, 0.12, 20), np.full(10, 0.12)])
    truths = [_pose(0.5, (0.01 * i / n, 0.3, float(h))) for i, h in enumerate(heights)]
    hidden = range(12, 34)  # the hand covers the handle while it lifts

    def points_at(i: int) -> np.ndarray:
        return _seen(mesh, truths[i], handle=i not in hidden, seed=i)

    track = track_object(model, truths[0], 0, n, points_at, lambda i: None, TrackingConfig(), 0.008)
    assert track.valid.mean() > 0.9
    yaw_err = [
        abs(_yaw(T) - 0.5) for T, ok in zip(track.T_world_object, track.valid, strict=True) if ok
    ]
    assert max(yaw_err) < np.radians(8.0)  # without the prior: 18 degrees
    lift_err = np.abs(track.T_world_object[-1, :3, 3] - truths[-1][:3, 3]).max()
    assert lift_err < 0.004


def test_untouched_object_is_tracked_standing_on_the_table_despite_biased_depth() -> None:
    mesh = _mug()
    model = ObjectModel.from_mesh(mesh, 3000)
    truth = _pose(0.3, (0.0, 0.3, 0.0))

    def points_at(i: int) -> np.ndarray:
        pts = _seen(mesh, truth, seed=i)
        inside_top = pts[:, 2] > 0.05
        pts[inside_top, 2] += 0.012  # plain upper part read nearer the camera (higher)
        return pts

    track = track_object(model, truth, 0, 5, points_at, lambda i: None, TrackingConfig(), 0.008)
    assert track.valid.all()
    assert np.abs(track.T_world_object[:, 2, 3]).max() < 1e-9  # on the table exactly
    hand = np.array([[0.0, 0.3, 0.06]])  # a hand on the mug: it may be lifting it
    held = track_object(model, truth, 0, 5, points_at, lambda i: hand, TrackingConfig(), 0.008)
    assert np.abs(held.T_world_object[1:, 2, 3]).max() > 1e-3


def test_an_object_lost_in_the_air_is_found_again_standing_where_it_was_set_down() -> None:
    mesh = _mug()
    model = ObjectModel.from_mesh(mesh, 3000)
    truth = _pose(0.7, (0.0, 0.3, 0.0))
    last = _pose(0.6, (-0.03, 0.33, 0.16))  # lost 16 cm up, carried and a little tilted
    last[:3, :3] = Rotation.from_euler("x", 0.5).as_matrix() @ last[:3, :3]
    rng = np.random.default_rng(3)
    arm = np.column_stack(  # the hand and forearm above it, which no pose of the mug explains
        [rng.uniform(-0.09, 0.05, 900), rng.uniform(0.26, 0.34, 900), rng.uniform(0.1, 0.25, 900)]
    )
    pts = np.vstack([_seen(mesh, truth), arm])
    found = redetect(model, pts, last, TrackingConfig())
    assert found is not None
    assert np.abs(found.T_world_object[:3, 3] - truth[:3, 3]).max() < 0.004
    assert abs(np.angle(np.exp(1j * (_yaw(found.T_world_object) - 0.7)))) < np.radians(4.0)
    assert found.T_world_object[2, 2] > np.cos(np.radians(1.0))  # standing upright


def test_the_turn_gate_measures_from_the_last_pose_not_from_a_wrongly_turned_prediction() -> None:
    from perception.track_steps import step

    mesh = _mug()
    model = ObjectModel.from_mesh(mesh, 3000)
    truth = _pose(0.5, (0.0, 0.3, 0.12))  # carried in the air
    pts = _seen(mesh, truth)
    pred = _pose(0.5 + np.radians(14.0), (0.004, 0.303, 0.118))  # a hand frame turned 14 deg
    config = TrackingConfig(max_rotation_step_deg=10.0)
    assert step(model, pts, pred, None, config) == []  # the true fit turns 14 deg from it
    fits = step(model, pts, pred, None, config, reference=truth)
    assert fits, "the fit turns nothing from where the object last was"
    best = fits[0][0].T_world_object
    assert abs(np.angle(np.exp(1j * (_yaw(best) - 0.5)))) < np.radians(2.0)


def test_a_standing_mug_first_fit_with_a_wrong_yaw_is_turned_round_once_its_handle_shows() -> None:
    mesh = _mug()
    model = ObjectModel.from_mesh(mesh, 3000)
    truth = _pose(0.7, (0.0, 0.3, 0.0))
    first = _pose(0.7 + 2.0, (0.0, 0.3, 0.0))  # fitted while a hand hid the handle
    n = 40

    def points_at(i: int) -> np.ndarray:
        return _seen(mesh, truth, handle=i >= 10, seed=i)

    track = track_object(model, first, 0, n, points_at, lambda i: None, TrackingConfig(), 0.008)
    assert track.valid.all()
    err = [abs(np.angle(np.exp(1j * (_yaw(T) - 0.7)))) for T in track.T_world_object]
    assert max(err[25:]) < np.radians(4.0), np.degrees(err).round(1)  # kept wrong: 115 deg
