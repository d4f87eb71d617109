"""Tracking through the hand: its silhouette, the free-space test, the hand-rigid prediction
and bridging, on synthetic depth rendered by splatting surface samples into a z-buffer."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from perception.config import TrackingConfig
from perception.geometry.icp import ObjectModel
from perception.hand_mask import hand_silhouette
from perception.hand_motion import hand_frames
from perception.pipeline import _notes
from perception.tracking import track_object
from perception.visibility import FrameView, visibility

F, W, H = 500.0, 320, 240
K = np.array([[F, 0.0, W / 2], [0.0, F, H / 2], [0.0, 0.0, 1.0]])
# The camera 0.6 m from the origin, looking along +y and 40 degrees down (OpenCV axes).
_R = Rotation.from_euler("x", -90.0 - 40.0, degrees=True).as_matrix()
T_WORLD_CAM = np.eye(4)
T_WORLD_CAM[:3, :3] = _R
T_WORLD_CAM[:3, 3] = -_R[:, 2] * 0.6 + [0.0, 0.0, 0.05]
T_CAM_WORLD = np.linalg.inv(T_WORLD_CAM)


def _cup() -> trimesh.Trimesh:
    body = trimesh.creation.cylinder(radius=0.04, height=0.09, sections=48)
    handle = trimesh.creation.box((0.03, 0.015, 0.06))
    handle.apply_translation((0.05, 0.0, 0.0))
    mug = trimesh.util.concatenate([body, handle])
    mug.apply_translation((0.0, 0.0, 0.045))
    return mug


def _pose(xyz, yaw=0.3) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = xyz
    return T


def _render(meshes: list[tuple[trimesh.Trimesh, np.ndarray]], table: bool = True) -> np.ndarray:
    """Depth (H, W) of a table at z = 0 and the posed meshes, by a z-buffer of samples."""
    depth = np.full((H, W), np.nan)
    if table:
        v, u = np.mgrid[0:H, 0:W]
        rays = np.stack([(u - K[0, 2]) / F, (v - K[1, 2]) / F, np.ones_like(u, float)], -1)
        d_world = rays @ T_WORLD_CAM[:3, :3].T
        s = -T_WORLD_CAM[2, 3] / d_world[..., 2]
        depth = np.where(s > 0, s, np.nan)
    for mesh, T in meshes:
        pts = trimesh.sample.sample_surface_even(mesh, 30000, seed=0)[0]
        cam = (pts @ T[:3, :3].T + T[:3, 3]) @ T_CAM_WORLD[:3, :3].T + T_CAM_WORLD[:3, 3]
        u = np.round(F * cam[:, 0] / cam[:, 2] + K[0, 2]).astype(int)
        v = np.round(F * cam[:, 1] / cam[:, 2] + K[1, 2]).astype(int)
        ok = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        flat = np.where(np.isfinite(depth), depth, np.inf).ravel()
        np.minimum.at(flat, v[ok] * W + u[ok], cam[ok, 2])
        depth = np.where(np.isfinite(flat), flat, np.nan).reshape(H, W)
    return depth


def _points(depth: np.ndarray, hidden: np.ndarray | None = None) -> np.ndarray:
    d = depth.copy()
    if hidden is not None:
        d[hidden] = np.nan
    v, u = np.nonzero(np.isfinite(d))
    z = d[v, u]
    cam = np.stack([(u - K[0, 2]) * z / F, (v - K[1, 2]) * z / F, z], axis=1)
    return cam @ T_WORLD_CAM[:3, :3].T + T_WORLD_CAM[:3, 3]


def test_hand_silhouette_covers_the_bones_and_the_forearm_and_nothing_without_landmarks() -> None:
    uv = np.zeros((21, 2))
    uv[0] = (100, 150)
    for finger, base in enumerate((1, 5, 9, 13, 17)):
        for k in range(4):
            uv[base + k] = (80 + 12 * finger, 130 - 12 * k)
    mask = hand_silhouette(uv, (240, 320))
    for a, b in ((5, 8), (9, 12), (0, 9)):
        mid = np.round((uv[a] + uv[b]) / 2).astype(int)
        assert mask[mid[1], mid[0]]
    assert mask[185, 110]  # the forearm, beyond the wrist away from the knuckles
    assert not mask[20, 300] and mask.mean() < 0.2
    assert not hand_silhouette(np.full((21, 2), np.nan), (240, 320)).any()


def test_a_floating_pose_fails_the_free_space_test_and_the_true_pose_passes() -> None:
    mesh = _cup()
    model = ObjectModel.from_mesh(mesh, 3000)
    truth = _pose((0.0, 0.0, 0.0))
    view = FrameView(_render([(mesh, truth)]).astype(np.float32), K, T_CAM_WORLD)
    floating = _pose((0.0, 0.0, 0.04))
    shifted = _pose((0.03, 0.0, 0.0))
    assert visibility(model, truth, view).violation < 0.05
    assert visibility(model, floating, view).violation > 0.3
    assert visibility(model, shifted, view).violation > 0.15
    # pixels an occluder covers are not evidence either way
    hidden = FrameView(view.depth, K, T_CAM_WORLD, np.ones((H, W), bool))
    assert visibility(model, floating, hidden).checked == 0


def _carry(n: int, lift_from: int) -> tuple[np.ndarray, np.ndarray]:
    """A cup lifted from ``lift_from`` by a hand that holds it rigidly: (poses, keypoints)."""
    z = np.clip((np.arange(n) - lift_from) * 0.006, 0.0, 0.12)
    x = np.clip((np.arange(n) - lift_from) * 0.004, 0.0, None)
    poses = np.stack(
        [_pose((x[i], 0.0, z[i]), 0.3 + 0.01 * max(0, i - lift_from)) for i in range(n)]
    )
    kp_obj = np.zeros((21, 3))  # a rigid "hand" gripping the cup's far side
    kp_obj[:, 0] = np.linspace(-0.03, 0.03, 21)
    kp_obj[:, 1] = 0.045 + 0.02 * (np.arange(21) % 4) / 3
    kp_obj[:, 2] = 0.05 + 0.03 * (np.arange(21) // 7)
    kp_obj[0] = (0.0, 0.09, 0.05)  # wrist
    kp_obj[9] = (0.0, 0.05, 0.08)  # middle knuckle
    kp_obj[5], kp_obj[17] = (-0.02, 0.05, 0.07), (0.02, 0.05, 0.07)
    kp = np.einsum("tij,kj->tki", poses[:, :3, :3], kp_obj) + poses[:, None, :3, 3]
    return poses, kp


def _track(mesh, poses, kp, hidden_frames, config):
    model = ObjectModel.from_mesh(mesh, 3000)
    depth = {i: _render([(mesh, poses[i])]) for i in range(len(poses))}
    empty = np.zeros((H, W), bool)

    def points_at(i: int) -> np.ndarray:
        return _points(depth[i], ~empty if i in hidden_frames else None)

    def view_at(i: int) -> FrameView:
        return FrameView(
            depth[i].astype(np.float32), K, T_CAM_WORLD, ~empty if i in hidden_frames else None
        )

    return track_object(
        model,
        poses[0],
        0,
        len(poses),
        points_at,
        lambda i: kp[i],
        config,
        0.008,
        view_at=view_at,
        hand_frames=hand_frames(kp),
        fps=30.0,
    )


def test_a_held_object_hidden_briefly_follows_the_hand_and_stays_valid() -> None:
    n = 34
    poses, kp = _carry(n, lift_from=6)
    hidden = set(range(18, 26))  # 8 frames with no object point at all, mid-carry
    track = _track(_cup(), poses, kp, hidden, TrackingConfig(bridge_s=0.5))
    assert track.valid.all()
    assert set(np.flatnonzero(track.bridged)) == hidden
    err = np.linalg.norm(track.T_world_object[:, :3, 3] - poses[:, :3, 3], axis=1)
    assert err.max() < 0.01, err.round(3)


def test_a_hold_hidden_longer_than_bridge_s_goes_invalid_with_a_note() -> None:
    n = 34
    poses, kp = _carry(n, lift_from=6)
    hidden = set(range(14, 30))  # 16 frames (0.53 s) against a 0.2 s bridge
    track = _track(_cup(), poses, kp, hidden, TrackingConfig(bridge_s=0.2))
    assert set(np.flatnonzero(track.bridged)) == set(range(14, 20))
    assert not track.valid[20:30].any()
    assert track.valid[31:].all()  # found again once it is seen
    (note,) = _notes({"cup": track}, 30.0, 0.2)
    assert "cup" in note and "20-29" in note and "bridge_s" in note


def test_the_first_fit_stands_on_the_table_when_biased_depth_lifts_it_far() -> None:
    from perception.config import GeometryConfig
    from perception.geometry.fit import fit_on_table
    from perception.visibility import VIOLATION_SLACK

    mesh = _cup()
    model = ObjectModel.from_mesh(mesh, 3000)
    truth = _pose((0.0, 0.0, 0.0), yaw=0.8)
    depth = _render([(mesh, truth)])
    pts = _points(depth)
    cup = pts[(np.linalg.norm(pts[:, :2], axis=1) < 0.08) & (pts[:, 2] > 0.004)]
    cup[:, 2] += 0.025  # a plain scan's depth read nearer the camera: the cup seems 2.5 cm up
    view = FrameView(depth.astype(np.float32), K, T_CAM_WORLD)

    def penalty(T: np.ndarray) -> float:
        return max(0.0, visibility(model, T, view).violation - VIOLATION_SLACK)

    fit = fit_on_table(model, cup, GeometryConfig(), "cup", penalty=penalty)
    assert abs(fit.T_world_object[2, 3]) < 1e-6  # standing on the table
    assert np.linalg.norm(fit.T_world_object[:2, 3]) < 0.006
    free = fit_on_table(model, cup, GeometryConfig(), "cup")  # without the free-space test
    assert free.T_world_object[2, 3] > 0.015


def test_the_scene_table_holds_every_tracked_object_with_a_margin() -> None:
    from perception.outputs import TABLE_MARGIN_M, table_extent

    size, centre = table_extent((1.2, 0.8), np.array([[0.1, 0.2, 0.0], [0.0, -0.43, 0.04]]))
    low_y = centre[1] - size[1] / 2
    assert low_y == pytest.approx(-0.43 - TABLE_MARGIN_M)  # the near cup stays on the table
    assert centre[1] + size[1] / 2 == pytest.approx(0.4)  # the far edge is where it was
    assert size[0] == pytest.approx(1.2) and centre[0] == pytest.approx(0.0)
    assert table_extent((1.2, 0.8), np.full((2, 3), np.nan)) == ((1.2, 0.8), (0.0, 0.0))


def test_a_hand_frame_that_jumps_faster_than_a_hand_moves_does_not_carry_the_object() -> None:
    n = 34
    poses, kp = _carry(n, lift_from=6)
    hidden = set(range(18, 22))  # hidden mid-carry: only the hand's motion can place it
    flip = Rotation.from_euler("x", 180.0, degrees=True).as_matrix()
    bad = kp.copy()  # the detector reads the hand upside down (about its wrist) for 5 frames
    bad[19:24] = np.einsum("tkj,ij->tki", kp[19:24] - kp[19:24, :1], flip) + kp[19:24, :1]
    track = _track(_cup(), poses, bad, hidden, TrackingConfig(bridge_s=0.5))
    err = np.linalg.norm(track.T_world_object[:, :3, 3] - poses[:, :3, 3], axis=1)
    # carried by those hand frames, it jumps 19 cm and stays 9 cm off, every frame valid
    assert err[track.valid].max() < 0.03, err.round(3)
    assert err[26:].max() < 0.01, err.round(3)


def test_the_scene_places_an_object_lost_at_the_reference_frame_where_it_was_next_tracked() -> None:
    from perception.pipeline import _scene_pose
    from perception.tracking import ObjectTrack

    poses = np.stack([_pose((0.01 * i, 0.0, 0.0), 0.0) for i in range(6)])
    first = _pose((0.3, 0.2, 0.25), 1.0)  # a first fit on the hand, 25 cm up
    valid = np.array([False, False, True, True, False, True])
    track = ObjectTrack(poses, valid, np.ones(6), np.zeros(6))
    assert np.allclose(_scene_pose(track, 0, first), poses[2])  # not the first fit
    assert np.allclose(_scene_pose(track, 4, first), poses[3])  # the nearest, earlier on a tie
    assert np.allclose(_scene_pose(track, 5, first), poses[5])
    lost = ObjectTrack(poses, np.zeros(6, bool), np.ones(6), np.zeros(6))
    assert np.allclose(_scene_pose(lost, 0, first), first)
