"""scripts/diagnostics/first_place.py's choice of subtask and its reading of the demos' releases,
against hand-made cases."""

import numpy as np
import pytest

from atg_maniskill.envs.spec import load_spec
from atg_maniskill.inputs import InputError
from tests.scripts.diagnostics import load_diagnostic


@pytest.fixture(scope="module")
def first_place():
    return load_diagnostic("first_place")


def test_the_release_is_the_first_opening_after_the_nth_close(first_place):
    #             0  1   2   3  4  5   6   7  8
    cmd = np.array([1, 1, -1, -1, 1, 1, -1, -1, 1.0])
    assert first_place.release_step(cmd, 1) == 4
    assert first_place.release_step(cmd, 2) == 8
    assert first_place.release_step(cmd, 3) is None  # no third close
    assert first_place.release_step(np.array([1, -1, -1.0]), 1) is None  # closed to the end
    assert first_place.release_step(np.array([-1, -1, 0.0]), 1) == 2  # closed from the start; 0 opens


def test_the_place_subtask_follows_a_grasp(first_place):
    t0 = load_spec("storage_box_t0")
    assert first_place.place_subtask(t0, None) == 1
    assert first_place.place_subtask(t0, 3) == 3
    with pytest.raises(InputError, match="subtask 2 is a grasp"):
        first_place.place_subtask(t0, 2)
    with pytest.raises(InputError, match="no place subtask 8"):
        first_place.place_subtask(t0, 8)
    with pytest.raises(InputError, match="no place subtask"):
        first_place.place_subtask(load_spec("button_pressing"), None)
