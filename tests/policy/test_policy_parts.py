"""The policy benchmark's parts: training windows, the chunked policy, the interval, the
closed-loop evaluation and the placements that match the env's reset distribution."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from demobridge.policy.chunk_mlp import ChunkConfig, ChunkPolicy, train_chunk_policy
from demobridge.policy.data import EpisodeArrays, canonical_observation
from demobridge.policy.datasets import first_variants
from demobridge.policy.evaluate import Replay, evaluate, wilson_interval
from demobridge_env.errors import InvalidConfigError


def _arrays(lengths: list[int], obs_dim: int = 15, act_dim: int = 8) -> EpisodeArrays:
    n = sum(lengths)
    obs = np.arange(n * obs_dim, dtype=np.float32).reshape(n, obs_dim)
    act = np.arange(n * act_dim, dtype=np.float32).reshape(n, act_dim)
    ends = np.cumsum(lengths)
    return EpisodeArrays(obs, act, ends - lengths, ends, np.arange(len(lengths)) + 10)


def test_canonical_observation_makes_qw_nonnegative_and_keeps_the_rotation() -> None:
    state = np.zeros(8, np.float32)
    env = np.array([0.1, 0.2, 0.3, -0.5, 0.5, -0.5, 0.5, 1, 2, 3, 0.6, 0.8, 0, 0], np.float32)
    out = canonical_observation(state, env)
    assert out.shape == (22,)
    np.testing.assert_allclose(out[8:15], [0.1, 0.2, 0.3, 0.5, -0.5, 0.5, -0.5])
    np.testing.assert_allclose(out[15:], env[7:])  # qw >= 0 already: unchanged


def test_windows_repeat_the_first_observation_and_the_last_action_at_episode_edges() -> None:
    data = _arrays([3, 4])
    x, y = data.windows(np.array([0, 2, 3, 6]), history=2, chunk=3)
    # frame 0: history (0, 0); frame 3 is the second episode's first frame: (3, 3), never 2
    np.testing.assert_array_equal(
        x[:, :, 0], data.observations[[[0, 0], [1, 2], [3, 3], [5, 6]], 0]
    )
    # frame 2 is its episode's last: its chunk holds action 2; frame 6 likewise action 6
    np.testing.assert_array_equal(
        y[:, :, 0], data.actions[[[0, 1, 2], [2, 2, 2], [3, 4, 5], [6, 6, 6]], 0]
    )


def test_subset_keeps_the_asked_episodes_in_order() -> None:
    data = _arrays([3, 4, 2])
    sub = data.subset([12, 10])
    assert sub.num_episodes == 2 and sub.num_frames == 5
    np.testing.assert_array_equal(sub.observations[:2], data.observations[7:9])
    np.testing.assert_array_equal(sub.episode_ids, [12, 10])
    with pytest.raises(Exception, match="not in the dataset"):
        data.subset([99])


def test_wilson_interval_matches_the_closed_form() -> None:
    low, high = wilson_interval(0, 20)
    assert low == 0.0 and high == pytest.approx(1.96**2 / (20 + 1.96**2), abs=1e-3)
    low, high = wilson_interval(10, 20)
    assert (low, high) == pytest.approx((0.2993, 0.7007), abs=1e-3)
    low, high = wilson_interval(95, 100)
    assert low < 0.95 < high and high < 1.0


def test_the_policy_learns_a_state_to_chunk_map_and_survives_save_and_load(tmp_path) -> None:
    rng = np.random.default_rng(0)
    episodes, length = 6, 40
    obs = rng.normal(size=(episodes * length, 15)).astype(np.float32)
    obs[:, 11] = np.abs(obs[:, 11])  # the quaternion's w: canonical already
    act = np.zeros((episodes * length, 8), np.float32)
    act[:, :7] = obs[:, :7] * 0.5  # joint targets follow the joints
    act[:, 7] = (obs[:, 8] > 0).astype(np.float32)  # the gripper closes when x > 0
    starts = np.arange(episodes) * length
    data = EpisodeArrays(obs, act, starts, starts + length, np.arange(episodes))
    config = ChunkConfig(history=1, chunk=1, steps=600, width=64, action_space="joint")
    policy = train_chunk_policy(data, config)
    assert np.mean(policy.losses[-50:]) < 0.5 * np.mean(policy.losses[:50])
    errors, gripper_right = [], []
    for i in range(0, len(obs), 7):
        policy.reset()
        a = policy.act({"agent_pos": obs[i, :8], "environment_state": obs[i, 8:]})
        errors.append(np.abs(a[:7] - act[i, :7]).max())
        gripper_right.append(a[7] == act[i, 7])
        assert a[7] in (0.0, 1.0)  # binarised, never half-closed
    assert np.median(errors) < 0.15 and np.mean(gripper_right) > 0.9
    path = tmp_path / "policy.pt"
    policy.save(path)
    again = ChunkPolicy.load(path)
    o = {"agent_pos": obs[3, :8], "environment_state": obs[3, 8:]}
    policy.reset()
    again.reset()
    np.testing.assert_array_equal(policy.act(o), again.act(o))


def test_temporal_ensembling_weights_the_oldest_chunk_most() -> None:
    import torch

    data = _arrays([20], obs_dim=15)
    config = ChunkConfig(history=1, chunk=4, steps=1, width=8, action_space="joint",
                         relative_actions=False)  # fmt: skip
    policy = train_chunk_policy(data, config)
    last = policy.net.body[-1]

    def predict(value: float) -> None:  # the network's output: every action equal to value
        with torch.no_grad():
            last.weight.zero_()
            norm = (value - policy.norm.act_mean) / policy.norm.act_std
            last.bias.copy_(torch.from_numpy(np.tile(norm, 4).astype(np.float32)))

    o = {"agent_pos": np.zeros(8, np.float32), "environment_state": np.zeros(7, np.float32)}
    policy.reset()
    predict(0.0)
    assert policy.act(o)[0] == pytest.approx(0.0, abs=1e-4)
    # step 1: the old chunk says 0 (weight 1), the new one says 1 (weight exp(-m))
    predict(1.0)
    w = np.exp(-policy.config.ensemble_decay)
    assert policy.act(o)[0] == pytest.approx(w / (1 + w), abs=1e-4)
    policy.reset()  # a new episode forgets the old chunks
    assert policy.act(o)[0] == pytest.approx(1.0, abs=1e-4)


def test_policy_config_names_the_bad_values() -> None:
    with pytest.raises(InvalidConfigError, match=r"chunk must be >= 1.*lr must be finite"):
        ChunkConfig(chunk=0, lr=float("nan"))
    with pytest.raises(InvalidConfigError, match=r"action_space 'ee'; valid: tcp, joint"):
        ChunkConfig(action_space="ee")


def test_first_variants_takes_the_same_balanced_prefix_however_the_data_grew() -> None:
    # (episode, source, variant): episodes arrive in completion order
    episodes = [(0, "a", 1), (1, "b", 0), (2, "a", 0), (3, "b", 2), (4, "a", 2), (5, "b", 1)]
    assert first_variants(episodes, 4, 2) == [2, 1, 0, 5]
    assert first_variants(episodes, 3, 2) == [2, 1, 0]  # ceil(3/2) = 2 per demo, 3 in all
    assert first_variants(episodes[:3], 4, 2) == [2, 1, 0]  # a failed variant is missing


def test_replay_holds_the_last_action() -> None:
    replay = Replay(np.arange(6, dtype=np.float32).reshape(3, 2))
    out = [replay.act({})[0] for _ in range(5)]
    assert out == [0, 2, 4, 4, 4]
    replay.reset()
    assert replay.act({})[0] == 0


def test_evaluate_scores_a_replayed_scripted_episode_as_a_success() -> None:
    import gymnasium as gym

    import demobridge_env  # noqa: F401
    from demobridge.scripted_rollouts import MUG_ON_PLATE, mug_on_plate_rollout

    rollout = mug_on_plate_rollout(4)
    actions = np.asarray(rollout.actions, np.float32)
    replays = [Replay(actions), Replay(actions[:1])]  # the episode, and standing still
    result = evaluate(lambda: gym.make(MUG_ON_PLATE), lambda i: replays[i], [4, 4])
    assert result.successes == [True, False]
    assert result.steps[0] < 600 and result.steps[1] == 600  # success ends it; else the limit
    assert result.as_dict()["successes"] == 1


def test_outcomes_name_the_phase_a_failed_episode_reached() -> None:
    import gymnasium as gym

    import demobridge_env  # noqa: F401
    from demobridge.scripted_rollouts import MUG_ON_PLATE, mug_on_plate_rollout

    actions = np.asarray(mug_on_plate_rollout(4).actions, np.float32)
    closed = np.flatnonzero(actions[:, -1] >= 0.5)
    mid_carry = int(closed[len(closed) // 2])
    let_go = actions.copy()
    let_go[mid_carry:, -1] = 0.0  # open the fingers in the air, then follow the rest
    episodes = [actions, actions[:1], actions[:mid_carry], let_go]
    result = evaluate(
        lambda: gym.make(MUG_ON_PLATE), lambda i: Replay(episodes[i]), [4] * len(episodes)
    )
    assert result.outcomes == ["success", "no_grasp", "held_at_end", "dropped"]
    assert result.as_dict()["outcomes"] == {
        "success": 1, "knocked": 0, "no_grasp": 1, "held_at_end": 1, "dropped": 1,
        "misplaced": 0,
    }  # fmt: skip


def _panda_frames(n: int, seed: int = 0) -> np.ndarray:
    """Canonical observations at random joint angles near home, one object."""
    from demobridge_env.robot import panda_constants as pc

    rng = np.random.default_rng(seed)
    obs = np.zeros((n, 15), np.float32)
    obs[:, :7] = pc.Q_HOME + rng.uniform(-0.4, 0.4, (n, 7))
    obs[:, 7] = 0.08
    obs[:, 8:11] = rng.uniform([0.3, -0.3, 0.0], [0.7, 0.3, 0.1], (n, 3))
    obs[:, 11] = 1.0
    return obs


def test_tcp_features_are_the_gripper_pose_and_the_object_relative_to_it() -> None:
    from demobridge.policy.features import policy_features, rotation_from_6d
    from demobridge_env.robot.kinematics import tcp_transform

    obs = _panda_frames(5)
    feats = policy_features(obs, "tcp")
    T = tcp_transform(obs[:, :7].astype(np.float64))
    np.testing.assert_array_equal(feats[:, :15], obs)
    np.testing.assert_allclose(feats[:, 15:18], T[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(rotation_from_6d(feats[2, 18:24]), T[2, :3, :3], atol=1e-6)
    np.testing.assert_allclose(feats[:, 24:27], obs[:, 8:11] - T[:, :3, 3], atol=1e-6)
    np.testing.assert_array_equal(policy_features(obs, "raw"), obs)


def test_relative_targets_are_offsets_from_the_frame_that_predicts_them() -> None:
    from demobridge.policy.chunk_mlp import training_arrays
    from demobridge.policy.features import tcp_positions

    obs = _panda_frames(12)
    act = np.concatenate([obs[:, :7] + 0.01, np.ones((12, 1), np.float32)], axis=1)
    data = EpisodeArrays(obs, act, np.array([0]), np.array([12]), np.array([0]))
    joint = training_arrays(data, ChunkConfig(action_space="joint", relative_actions=True))
    _, targets = joint.windows(np.array([3]), 1, 4)
    np.testing.assert_allclose(targets[0, :, :7], act[3:7, :7] - obs[3, :7], atol=1e-6)
    np.testing.assert_array_equal(targets[0, :, 7], 1.0)  # the gripper stays absolute
    tcp = training_arrays(data, ChunkConfig(action_space="tcp", relative_actions=True))
    _, targets = tcp.windows(np.array([3]), 1, 4)
    assert targets.shape == (1, 4, 10)
    expected = tcp_positions(act[3:7]) - tcp_positions(obs[3:4])
    np.testing.assert_allclose(targets[0, :, :3], expected, atol=1e-6)


def test_a_tcp_policy_commands_joints_that_put_the_gripper_where_it_predicted() -> None:
    import torch

    from demobridge.policy.chunk_mlp import ChunkNet, Normalisation
    from demobridge.policy.features import rotation_from_6d, tcp_actions, tcp_positions
    from demobridge_env.robot.kinematics import tcp_transform

    obs = _panda_frames(2, seed=3)
    goal = tcp_actions(np.concatenate([obs[1:, :7], [[1.0]]], axis=1).astype(np.float32))[0]
    goal[:3] -= tcp_positions(obs[:1])[0]  # relative to where the gripper is
    config = ChunkConfig(history=1, chunk=2, width=8, depth=1, action_space="tcp")
    net = ChunkNet(27, 10, config)
    with torch.no_grad():  # a network that always predicts the goal
        for p in net.parameters():
            p.zero_()
        net.body[-1].bias.copy_(torch.from_numpy(np.tile(goal, 2)))
    ones = np.ones(27, np.float32)
    norm = Normalisation(ones * 0, ones, np.zeros(10, np.float32), np.ones(10, np.float32))
    policy = ChunkPolicy(net, norm, config)
    action = policy.act({"agent_pos": obs[0, :8], "environment_state": obs[0, 8:]})
    assert action.shape == (8,) and action[7] == 1.0
    T = tcp_transform(action[:7].astype(np.float64))
    target = tcp_transform(obs[1, :7].astype(np.float64))
    np.testing.assert_allclose(T[:3, 3], target[:3, 3], atol=2e-3)
    np.testing.assert_allclose(T[:3, :3], rotation_from_6d(goal[3:9]), atol=2e-2)


def test_grasp_spread_separates_one_arm_configuration_from_many() -> None:
    from demobridge.policy.diagnostics import grasp_spread

    obs = np.repeat(_panda_frames(1), 20, axis=0)
    act = np.zeros((20, 8), np.float32)
    act[[3, 13], 7] = 1.0  # each episode's first grasp: frames 3 and 13
    ends = np.array([10, 20])
    same = EpisodeArrays(obs, act, ends - 10, ends, np.arange(2))
    assert grasp_spread(same) == {"grasp_joint_spread_rad": 0.0, "grasp_tcp_spread_m": 0.0}
    other = obs.copy()
    other[13, 0] += 1.0  # the second grasp with the base turned by 1 rad
    spread = grasp_spread(EpisodeArrays(other, act, ends - 10, ends, np.arange(2)))
    assert spread["grasp_joint_spread_rad"] == pytest.approx(0.5, abs=1e-3)
    assert spread["grasp_tcp_spread_m"] > 0.05


class _Track:
    """Scripted object states for the outcome classifier: (z, held) per step."""

    def __init__(self, states: list[tuple[float, bool]]) -> None:
        self.states, self.t = states, 0

    def object_position(self, name: str) -> np.ndarray:
        return np.array([0.5, 0.0, self.states[self.t][0]])

    def object_z_axis(self, name: str) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0])

    def is_grasped(self, name: str) -> bool:
        return self.states[self.t][1]


def _outcome(states: list[tuple[float, bool]]) -> str:
    from demobridge.policy.outcomes import OutcomeTracker

    view = _Track(states)
    tracker = OutcomeTracker(view, ["cup"])
    tracker.start()
    for t in range(len(states)):
        view.t = t
        tracker.step()
    return tracker.outcome(False)


def test_an_object_set_down_on_a_stack_is_misplaced_and_one_that_falls_is_dropped() -> None:
    lift = [(0.0, False), (0.0, True), (0.06, True), (0.1, True)]
    assert _outcome([*lift, (0.1, False), (0.1, False)]) == "misplaced"  # on the other cup
    assert _outcome([*lift, (0.1, False), (0.05, False), (0.0, False)]) == "dropped"
    assert _outcome([*lift, (0.1, True)]) == "held_at_end"
    assert _outcome([(0.0, False), (0.0, False)]) == "no_grasp"
