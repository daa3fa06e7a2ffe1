"""The end-to-end check of the policy: trained on expert demos of the easiest task, it must press the button."""

import pytest

from atg_maniskill.demos.collect import collect_retargeted
from atg_maniskill.policy.config import EvaluateConfig, TrainConfig
from atg_maniskill.policy.rollout import evaluate
from atg_maniskill.policy.train import train

DEMOS = 50
EPISODES = 20
MIN_SUCCESS = 0.8
"""Measured 0.95 (19/20, success_once) with these settings; 1500 iterations gave 0.40 (docs/policy.md)."""


@pytest.mark.slow
def test_cpu_preset_policy_presses_the_button(tmp_path):
    collect_retargeted("button_pressing", DEMOS, seed=0, out=tmp_path / "demos", progress=False)
    train(TrainConfig(tmp_path / "demos", tmp_path / "policy", preset="cpu", iters=4000, progress=False))
    report = evaluate(EvaluateConfig(tmp_path / "policy", episodes=EPISODES, progress=False))
    assert report["success_once"] >= MIN_SUCCESS, report
