"""refine_hand: depth fusion, the temporal filter, gap filling and fixed bone lengths, on a
synthetic hand moving at human speed with stereo-like noise along the view ray."""

import numpy as np

from demobridge_env.pose import Pose
from perception.hands.interface import PARENTS
from perception.hands.refine import JOINT_RADIUS_M, refine_hand
from perception.hands.triangulation import RectifiedPair
from tasks.synthetic.hand import HandModel

F, W, H = 520.0, 640, 480
P1 = np.array([[F, 0.0, W / 2, 0.0], [0.0, F, H / 2, 0.0], [0.0, 0.0, 1.0, 0.0]])
P2 = P1.copy()
P2[0, 3] = -F * 0.06
PAIR = RectifiedPair.from_projections(P1, P2)


def _truth(n: int = 60) -> np.ndarray:
    """(n, 21, 3) keypoints in the camera frame: a hand 0.7 m away, moving 0.3 m/s sideways
    and closing."""
    hand = HandModel()
    out = []
    for t in range(n):
        wrist = Pose(
            np.array([-0.1 + 0.01 * t, 0.05, 0.7 + 0.002 * t]), np.array([0.7071, 0.7071, 0.0, 0.0])
        )
        out.append(hand.keypoints(wrist, min(1.0, t / n * 1.5), 0.07))
    return np.asarray(out)


def _uv(points: np.ndarray) -> np.ndarray:
    return points[..., :2] / points[..., 2:] * F + [W / 2, H / 2]


def _noisy(truth: np.ndarray, sigma_z: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ray = truth / np.linalg.norm(truth, axis=-1, keepdims=True)
    return truth + rng.normal(0.0, sigma_z, truth.shape[:2])[..., None] * ray


def _bones(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points[:, 1:] - points[:, PARENTS[1:]], axis=-1)


def test_filter_and_bones_cut_the_view_ray_noise_and_hold_bone_lengths() -> None:
    truth = _truth()
    noisy = _noisy(truth, 0.015)
    stereo = np.ones(truth.shape[:2], bool)
    refined, valid, conf = refine_hand(PAIR, noisy, stereo, _uv(truth), None)
    assert valid.all()
    before = np.median(np.linalg.norm(noisy - truth, axis=-1))
    after = np.median(np.linalg.norm(refined - truth, axis=-1))
    assert after < 0.6 * before, (before, after)
    assert _bones(refined).std(axis=0).max() < 0.002  # one length per bone over the recording
    assert np.allclose(conf, 0.6)  # triangulated, nothing fused (no depth map)


def test_depth_fusion_uses_the_skin_depth_and_ignores_an_occluder() -> None:
    truth = _truth(20)
    noisy = _noisy(truth, 0.015, seed=1)
    stereo = np.ones(truth.shape[:2], bool)
    uv = _uv(truth)

    def depth_at(t: int) -> np.ndarray:
        d = np.full((H, W), np.nan)
        px = np.round(uv[t]).astype(int)
        for k, (u, v) in enumerate(px):
            d[v, u] = truth[t, k, 2] - JOINT_RADIUS_M[k]  # the skin over the joint
        d[px[8, 1], px[8, 0]] = 0.4  # a mug in front of the index tip
        return d

    refined, _, conf = refine_hand(PAIR, noisy, stereo, uv, depth_at)
    err = np.linalg.norm(refined - truth, axis=-1)
    assert np.median(err) < 0.004
    assert (conf[:, 8] < 1.0).all() and (conf[:, 9] == 1.0).all()  # occluded tip not fused


def test_short_gaps_are_filled_and_long_ones_stay_invalid() -> None:
    truth = _truth()
    pts = truth.copy()
    pts[10:13] = np.nan  # 3 frames
    pts[30:40] = np.nan  # 10 frames, past MAX_GAP
    stereo = np.isfinite(pts).all(axis=-1)
    refined, valid, conf = refine_hand(PAIR, pts, stereo, _uv(truth), None)
    assert valid[10:13].all() and (conf[10:13] == 0.2).all()
    assert np.linalg.norm(refined[11] - truth[11], axis=-1).max() < 0.01
    assert not valid[33:37].any() and np.isnan(refined[33:37]).all()
