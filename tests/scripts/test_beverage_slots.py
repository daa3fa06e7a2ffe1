"""scripts/diagnostics/beverage_slots.py's slot reading and its nearest-neighbour guess, against
hand-made cases."""

import numpy as np
import pytest

from tests.scripts.diagnostics import load_diagnostic


@pytest.fixture(scope="module")
def beverage_slots():
    return load_diagnostic("beverage_slots")


def test_the_slot_is_the_nearest_centre(beverage_slots):
    slots = np.array([[-0.078, -0.039], [0.0, -0.039], [0.078, 0.039]])
    assert beverage_slots.slot_index(np.array([-0.070, -0.030]), slots) == 0
    assert beverage_slots.slot_index(np.array([0.030, -0.039]), slots) == 1  # 30 mm from 1, 48+ from 0 and 2
    assert beverage_slots.slot_index(np.array([0.070, 0.045]), slots) == 2


def test_nearest_neighbour_accuracy_leaves_each_sample_out(beverage_slots):
    # two clusters, each labelled by its side: every sample's nearest other sample shares its label
    features = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0], [5.1, 5.0]])
    assert beverage_slots.nearest_neighbour_accuracy(features, np.array([0, 0, 1, 1])) == 1.0
    # labels crossing the clusters: every nearest other sample has the other label
    assert beverage_slots.nearest_neighbour_accuracy(features, np.array([0, 1, 0, 1])) == 0.0
    # a constant column is left as it is, not divided by zero
    constant = np.column_stack([features[:, 0], np.ones(4)])
    assert beverage_slots.nearest_neighbour_accuracy(constant, np.array([0, 0, 1, 1])) == 1.0


def test_the_descent_is_the_first_held_step_below_the_line_after_a_carry_above_it(beverage_slots):
    line = beverage_slots.DESCENT_MM
    heights = np.array([10, 10, 50, 120, 150, 90, 70, 40, 60])
    held = np.array([False, True, True, True, True, True, True, True, True])
    assert beverage_slots.descent_step(heights, held) == 6  # 70 < 75, after the carry to 150
    assert beverage_slots.descent_step(heights, held & (np.arange(9) != 6)) == 7  # not held at 6: the next
    assert beverage_slots.descent_step(np.minimum(heights, line - 1), held) is None  # never carried above
    assert beverage_slots.descent_step(heights, held & (np.arange(9) < 5)) is None  # let go before coming down


def test_the_can_in_the_tcps_frame_turns_with_the_tcp(beverage_slots):
    # tcp at (1, 0, 0), turned 90 deg about z (w, x, y, z = cos 45, 0, 0, sin 45); the can 2 cm along world +y
    tcp = np.array([1.0, 0.0, 0.0, np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    can = np.array([1.0, 0.02, 0.0, 1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(beverage_slots.can_in_tcp_mm(can, tcp), [20.0, 0.0, 0.0], atol=1e-9)  # tcp's +x
