"""scripts/diagnostics/phase_coverage.py's count of the phases a policy trains on, against hand-made cases."""

import numpy as np
import pytest

from tests.scripts.diagnostics import load_diagnostic


@pytest.fixture(scope="module")
def phase_coverage():
    return load_diagnostic("phase_coverage")


def test_a_demo_ending_at_its_success_never_shows_the_done_phase_to_training(phase_coverage):
    # one subtask; observations 0..4 (the last follows the last action): done only at the final one
    pressed = np.array([0, 0, 0, 0, 1])
    # a demo that holds after success: done from observation 3, with actions after it
    held = np.array([0, 0, 0, 1, 1, 1, 1])
    got = phase_coverage.coverage([pressed, held], [4, 6], subtasks=1)
    assert got == dict(observations=[7, 3], demos=[2, 1], last_training_observation=[1, 1])
