"""Checkpoints hold no code: safetensors weights beside a JSON config, a pickle payload never runs, and an
old ``policy.pt`` is refused or, with --trust, converted through torch's restricted unpickler."""

import json
import os
import shutil
import subprocess
import sys

import pytest
import torch

from atg_maniskill.policy.checkpoint import (
    CONFIG_FILE,
    LEGACY_FILE,
    WEIGHTS_FILE,
    CheckpointError,
    convert_legacy_checkpoint,
    load_checkpoint,
)


class LeavesAFile:
    """Unpickling this runs ``touch <path>``: what a hostile checkpoint would do."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return os.system, (f"touch {self.path}",)


def atg(*args):
    return subprocess.run([sys.executable, "-m", "atg_maniskill.cli", *map(str, args)], capture_output=True, text=True)


@pytest.fixture
def hostile(tmp_path, smoke_checkpoint):
    """An old-format checkpoint folder whose policy.pt runs a command when unpickled, and the file it would leave."""
    folder, marker = tmp_path / "hostile", tmp_path / "pwned"
    folder.mkdir()
    summary = json.loads((smoke_checkpoint[0] / CONFIG_FILE).read_text())
    torch.save(dict(summary=summary, state={}, payload=LeavesAFile(marker)), folder / LEGACY_FILE)
    return folder, marker


def test_the_checkpoint_is_safetensors_and_json_and_round_trips(smoke_checkpoint):
    from safetensors.torch import load_file

    folder, summary = smoke_checkpoint
    names = sorted(p.name for p in folder.iterdir())
    # the checkpoint, and the run's TensorBoard log beside it; no pickle, no training state left over
    assert [n for n in names if not n.startswith("events.out.tfevents.")] == [CONFIG_FILE, WEIGHTS_FILE]
    state = load_file(str(folder / WEIGHTS_FILE))
    assert {"obs_norm.low", "obs_norm.high", "action_norm.low", "action_norm.high"} <= set(state)
    policy, stored = load_checkpoint(folder)
    for name, tensor in policy.state_dict().items():
        assert torch.equal(tensor, state[name]), name
    assert stored == dict(summary, checkpoint_format=2)


def test_a_pickle_payload_cannot_run_through_any_command_or_api(hostile):
    folder, marker = hostile
    with pytest.raises(CheckpointError, match="a pickle that can run code"):
        load_checkpoint(folder)
    out = atg("evaluate", folder, "--episodes", "1")
    assert out.returncode == 2 and "convert-checkpoint" in out.stderr.strip().splitlines()[-1]
    out = atg("convert-checkpoint", folder)
    assert out.returncode == 2 and "add --trust" in out.stderr
    out = atg("convert-checkpoint", folder, "--trust")  # even trusted, the restricted unpickler refuses it
    assert out.returncode == 2 and "refused even with --trust" in out.stderr and "Traceback" not in out.stderr
    with pytest.raises(CheckpointError, match="refused even with --trust"):
        convert_legacy_checkpoint(folder, trust=True)
    assert not marker.exists() and sorted(p.name for p in folder.iterdir()) == [LEGACY_FILE]
    with open(folder / LEGACY_FILE, "rb") as f:  # the payload is real: plain pickle would have run it
        assert b"system" in f.read()


def test_an_old_checkpoint_converts_with_trust_to_the_same_policy(smoke_checkpoint, tmp_path):
    folder = tmp_path / "old"
    folder.mkdir()
    new, summary = load_checkpoint(smoke_checkpoint[0])
    summary = {k: v for k, v in summary.items() if k != "checkpoint_format"}
    torch.save(dict(summary=summary, state=new.state_dict()), folder / LEGACY_FILE)  # how earlier versions saved
    with pytest.raises(CheckpointError, match="convert-checkpoint"):
        load_checkpoint(folder)
    assert atg("convert-checkpoint", folder, "--trust").returncode == 0
    converted, _ = load_checkpoint(folder)
    obs = torch.randn(2, new.cfg.obs_horizon, new.obs_dim)
    torch.testing.assert_close(
        converted.act(obs, torch.Generator().manual_seed(1)),
        new.act(obs, torch.Generator().manual_seed(1)),
        rtol=0,
        atol=0,
    )


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda f: (f / WEIGHTS_FILE).write_bytes(b""), "not a readable safetensors file"),
        (
            lambda f: (f / WEIGHTS_FILE).write_bytes((f / WEIGHTS_FILE).read_bytes()[:1000]),
            "not a readable safetensors file",
        ),
        (lambda f: (f / WEIGHTS_FILE).write_bytes(os.urandom(4096)), "not a readable safetensors file"),
        (lambda f: (f / CONFIG_FILE).write_text((f / CONFIG_FILE).read_text()[:50]), "torn"),
        (lambda f: (f / CONFIG_FILE).write_bytes(b"\xa6\x00\xff" * 10), "not a text file"),
        (lambda f: (f / CONFIG_FILE).unlink(), "no such file"),
        (lambda f: (f / CONFIG_FILE).write_text(json.dumps({"policy": {}})), "missing the field 'obs_dim'"),
        (
            lambda f: (f / CONFIG_FILE).write_text(
                json.dumps(dict(json.loads((f / CONFIG_FILE).read_text()), obs_dim=99))
            ),
            "does not fit",
        ),
        (
            lambda f: (f / CONFIG_FILE).write_text(
                json.dumps(dict(json.loads((f / CONFIG_FILE).read_text()), checkpoint_format=7))
            ),
            "checkpoint format 7",
        ),
    ],
)
def test_a_damaged_checkpoint_is_one_clear_error_naming_the_file(smoke_checkpoint, tmp_path, damage, message):
    folder = tmp_path / "ckpt"
    shutil.copytree(smoke_checkpoint[0], folder)
    damage(folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(CheckpointError, match=message) as error:
        load_checkpoint(folder)
    assert str(folder) in str(error.value) and "\n" not in str(error.value)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
