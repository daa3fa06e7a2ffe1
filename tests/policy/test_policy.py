"""Diffusion Policy: network shapes per preset, features, checkpoint round trip, clear errors."""

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from atg_maniskill.demos.dataset import DatasetError
from atg_maniskill.geometry import features_to_matrix, pose_features
from atg_maniskill.policy.checkpoint import CheckpointError, load_checkpoint
from atg_maniskill.policy.config import PRESETS, TrainConfig
from atg_maniskill.policy.data import ACTION_DIM, PolicyDataError
from atg_maniskill.policy.model import DiffusionPolicy
from atg_maniskill.policy.network import NETWORK_PRESETS, build_network
from atg_maniskill.policy.train import train


@pytest.mark.parametrize("network", sorted(NETWORK_PRESETS))
def test_network_output_matches_the_action_sequence_shape(network):
    cfg = replace(PRESETS["cpu"], network=network)
    obs_dim = 35
    net = build_network(network, ACTION_DIM, cfg.pred_horizon, cfg.obs_horizon * obs_dim)
    x = torch.randn(3, cfg.pred_horizon, ACTION_DIM)
    out = net(x, torch.randint(0, cfg.train_timesteps, (3,)), torch.randn(3, cfg.obs_horizon * obs_dim))
    assert out.shape == (3, cfg.pred_horizon, ACTION_DIM)
    policy = DiffusionPolicy(cfg, obs_dim)
    assert policy.act(torch.randn(2, cfg.obs_horizon, obs_dim)).shape == (2, cfg.action_horizon, ACTION_DIM)


def test_network_sizes_grow_from_smoke_to_paper():
    count = {p: sum(t.numel() for t in build_network(p, 10, 16, 70).parameters()) for p in ("smoke", "cpu", "paper")}
    assert count["smoke"] < count["cpu"] < count["paper"]
    assert 3e6 < count["cpu"] < 6e6 and count["paper"] > 50e6


def test_cpu_inference_runs_a_fused_trace_that_matches_the_eager_network():
    torch.manual_seed(0)
    policy = DiffusionPolicy(PRESETS["cpu"], 27).eval()
    x, k, cond = torch.randn(1, 16, ACTION_DIM), torch.tensor([7]), torch.randn(1, 54)
    fused = policy._denoiser(x, k, cond)
    assert isinstance(fused, torch.jit.ScriptModule)
    with torch.no_grad():
        for step in (99, 50, 0):
            k = torch.tensor([step])
            torch.testing.assert_close(fused(x, k, cond), policy.net(x, k, cond), atol=1e-5, rtol=1e-4)
    assert policy.train()._denoiser(x, k, cond) is policy.net  # training (and new weights) drop the trace


def test_pose_features_round_trip_through_the_6d_rotation():
    rng = np.random.default_rng(0)
    q = Rotation.random(20, random_state=1).as_quat(scalar_first=True)
    poses = np.concatenate([rng.normal(size=(20, 3)), q], axis=1)
    feats = pose_features(poses)
    assert feats.shape == (20, 9)
    for p, f in zip(poses, feats):
        T = features_to_matrix(f)
        np.testing.assert_allclose(T[:3, :3], Rotation.from_quat(p[3:], scalar_first=True).as_matrix(), atol=1e-9)
        np.testing.assert_allclose(T[:3, 3], p[:3])


def test_a_checkpoint_round_trip_gives_identical_actions(smoke_checkpoint):
    out, summary = smoke_checkpoint
    assert summary["obs_dim"] == 8 + 9 + 1 + 9 and summary["episodes"] == 4
    a, _ = load_checkpoint(out)
    b, stored = load_checkpoint(out)
    assert stored == json.loads((out / "config.json").read_text())
    obs = torch.randn(2, a.cfg.obs_horizon, a.obs_dim)
    actions = [p.act(obs, torch.Generator().manual_seed(5)) for p in (a, b)]
    torch.testing.assert_close(actions[0], actions[1], rtol=0, atol=0)
    assert torch.all(a.action_norm.high > a.action_norm.low)  # the normalizer travels in the checkpoint
    assert a.gripper_levels == stored["gripper_levels"] == [-1.0]  # button is pressed with the gripper closed


def test_the_demos_gripper_levels_are_found_and_the_prediction_snaps_to_the_nearest():
    from atg_maniskill.policy.data import Demos, gripper_levels

    def demos(grip):
        return Demos(
            [np.zeros((len(grip), 27), np.float32)],
            [np.c_[np.zeros((len(grip), 9)), grip].astype(np.float32)],
            ["button"],
            "ATG-ButtonPressing-v1",
            "x",
        )

    assert gripper_levels(demos([1, 1, -0.15, -0.15, -1, 1])) == [-1.0, -0.15, 1.0]
    assert gripper_levels(demos(np.linspace(-1, 1, 50))) is None  # a continuous signal is not snapped
    torch.manual_seed(0)
    policy = DiffusionPolicy(PRESETS["smoke"], 27).eval()
    obs = torch.randn(64, 2, 27)
    raw = policy.act(obs, torch.Generator().manual_seed(1))[..., -1]
    policy.gripper_levels = [-1.0, -0.15, 1.0]
    snapped = policy.act(obs, torch.Generator().manual_seed(1))[..., -1]
    levels = torch.tensor(policy.gripper_levels)
    assert torch.isin(snapped, levels).all() and len(torch.unique(raw)) > 3
    torch.testing.assert_close(snapped, levels[(raw[..., None] - levels).abs().argmin(-1)])


def test_a_checkpoint_with_bad_gripper_levels_is_one_clear_error(smoke_checkpoint, tmp_path):
    out = tmp_path / "ckpt"
    shutil.copytree(smoke_checkpoint[0], out)
    config = json.loads((out / "config.json").read_text())
    (out / "config.json").write_text(json.dumps(dict(config, gripper_levels="open")))
    with pytest.raises(CheckpointError, match="gripper_levels must be a list of numbers"):
        load_checkpoint(out)


def test_bad_inputs_are_clear_errors(source, smoke_checkpoint, tmp_path):
    with pytest.raises(DatasetError, match="no dataset in"):
        train(TrainConfig(tmp_path / "nothing", tmp_path / "out", preset="smoke", iters=1, progress=False))
    empty = tmp_path / "empty"
    empty.mkdir()
    shutil.copy(source["button_pressing"] / "trajectory.h5", empty)
    info = json.loads((source["button_pressing"] / "trajectory.json").read_text())
    (empty / "trajectory.json").write_text(json.dumps(dict(info, episodes=[])))
    with pytest.raises(PolicyDataError, match="holds no episodes"):
        train(TrainConfig(empty, tmp_path / "out", preset="smoke", iters=1, progress=False))
    with pytest.raises(PolicyDataError, match="no checkpoint in"):
        load_checkpoint(tmp_path)
    policy, _ = load_checkpoint(smoke_checkpoint[0])
    with pytest.raises(PolicyDataError, match=r"this policy takes \(2, 27\)"):
        policy.act(torch.randn(1, policy.cfg.obs_horizon, policy.obs_dim + 9))  # another task's obs size


@pytest.mark.slow
def test_on_one_demo_the_loss_falls_tenfold_in_a_few_hundred_iterations(source):
    from atg_maniskill.policy.config import PolicyConfig
    from atg_maniskill.policy.data import load_demos
    from atg_maniskill.policy.train import fit

    demos = load_demos(source["button_pressing"], ["button"], limit=1)
    cfg = PolicyConfig(network="cpu", iters=400, batch_size=64, lr=1e-3, warmup_steps=20)
    _, losses, _ = fit(demos, cfg, seed=0)
    assert np.mean(losses[:10]) > 10 * np.mean(losses[-20:])


def test_the_tcp_in_an_objects_frame_is_the_hand_computed_pose():
    from atg_maniskill.geometry import relative_features

    yaw90 = Rotation.from_euler("z", 90, degrees=True).as_quat(scalar_first=True)
    obj = np.r_[1.0, 2.0, 0.0, yaw90]
    tcp = np.r_[1.0, 3.0, 0.5, yaw90]  # 1 m along the world's y = the object's x, same orientation
    np.testing.assert_allclose(relative_features(tcp, obj), [1, 0, 0.5, 1, 0, 0, 0, 1, 0], atol=1e-12)


def test_a_policy_with_object_frame_features_trains_and_acts(source, tmp_path):
    from atg_maniskill.policy.config import EvaluateConfig
    from atg_maniskill.policy.rollout import evaluate

    summary = train(
        TrainConfig(
            source["button_pressing"], tmp_path, preset="smoke", iters=10, progress=False, tcp_in_object_frames=True
        )
    )
    assert summary["policy"]["tcp_in_object_frames"] and summary["obs_dim"] == 8 + 9 + 1 + 9 + 9
    report = evaluate(EvaluateConfig(tmp_path, episodes=1, progress=False))
    assert report["per_episode"][0]["steps"] == report["max_steps"]
