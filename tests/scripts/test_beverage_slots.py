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
