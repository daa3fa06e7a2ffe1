import pytest

from atg_maniskill.policy.train import TrainConfig, train


@pytest.fixture(scope="session")
def smoke_checkpoint(source, tmp_path_factory):
    """A 20-iteration smoke policy on button pressing's source demos: (folder, summary)."""
    out = tmp_path_factory.mktemp("ckpt")
    summary = train(TrainConfig(source["button_pressing"], out, preset="smoke", iters=20, progress=False))
    return out, summary
