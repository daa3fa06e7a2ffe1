"""scripts/diagnostics/first_grasp.py's geometry against hand-computed cases."""

import numpy as np
import pytest

from atg_maniskill.geometry import pose_in_frame
from tests.scripts.diagnostics import load_diagnostic


@pytest.fixture(scope="module")
def first_grasp():
    return load_diagnostic("first_grasp")


def test_the_tcp_is_read_in_the_objects_frame(first_grasp):
    half = np.sqrt(0.5)
    soap = np.array([1.0, 0.0, 0.0, half, 0.0, 0.0, half])  # at x = 1, turned 90 deg about z (wxyz)
    tcp = np.array([1.0, 1.0, 0.2, 1.0, 0.0, 0.0, 0.0])  # 1 m along world y from it, not turned
    T = pose_in_frame(tcp, soap)  # as the script reads it
    np.testing.assert_allclose(T[:3, 3], [1.0, 0.0, 0.2], atol=1e-12)  # world +y is the soap's +x
    assert first_grasp.heading_deg(T) == pytest.approx(-90.0)  # world +x is the soap's -y


def test_headings_compare_across_the_wrap(first_grasp):
    assert first_grasp.angle_between(170.0, -170.0) == pytest.approx(20.0)
    assert first_grasp.angle_between(-90.0, 90.0) == pytest.approx(180.0)
    assert first_grasp.angle_between(10.0, 10.0) == 0.0


def test_close_steps_are_where_the_command_turns_to_closing(first_grasp):
    np.testing.assert_array_equal(first_grasp.close_steps(np.array([1, -1, -1, 1, 1, -1, 0, -1.0])), [1, 5, 7])
    np.testing.assert_array_equal(first_grasp.close_steps(np.array([-1, -1, 1.0])), [0])
    assert len(first_grasp.close_steps(np.array([1, 0, 1.0]))) == 0
