"""Table II's simulation proxy: the same trained policies, evaluated in a held-out twin."""

import numpy as np

from atg_maniskill.envs.spec import load_spec
from atg_maniskill.harness.config import Table1Config, Table2Config
from atg_maniskill.harness.table1 import table1_jobs
from atg_maniskill.harness.table2 import table2_jobs
from atg_maniskill.policy.rollout import HELD_OUT_MARGIN, held_out_dynamics


def test_table2_evaluates_table1s_trained_policies_under_noise_and_held_out_dynamics():
    t1 = table1_jobs(Table1Config(tasks=["cup_hanging"], seeds=[0, 1]))
    t2 = table2_jobs(Table2Config(tasks=["cup_hanging"], seeds=[0, 1]))
    for key, evals in t2.items():
        _, evals1 = t1[key]
        assert [e.needs[0].key for e in evals] == [e.needs[0].key for e in evals1]  # same trainings
        assert all(e.key != e1.key for e, e1 in zip(evals, evals1))
        assert all(e.params["dynamics"] == "held_out" and e.params["obs_noise_m"] == 0.005 for e in evals)


def test_held_out_dynamics_lie_outside_the_training_ranges_and_near_them():
    spec = load_spec("storage_box_t0")
    rng = np.random.default_rng(0)
    randomized = {n for n, o in spec.objects.items() if o.friction or o.mass_scale}
    for _ in range(50):
        drawn = held_out_dynamics(spec, rng)
        assert set(drawn) == randomized
        for name, values in drawn.items():
            o = spec.objects[name]
            for key, (lo, hi) in (("friction", o.friction), ("mass_scale", o.mass_scale)):
                v = values[key]
                assert (lo * (1 - HELD_OUT_MARGIN) <= v <= lo) or (hi <= v <= hi * (1 + HELD_OUT_MARGIN)), (key, v)
