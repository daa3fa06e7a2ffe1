"""Policy comparisons with a baseline (the data-trainability and lever tables), from synthetic records:
pooled rates, the difference from the baseline with its p, and the data's properties beside them."""

import numpy as np
import pytest

from atg_maniskill.harness.campaign import LEVER_BASELINE, LEVERS, lever_plan, trainability_plan
from atg_maniskill.harness.campaign import TRAINABILITY_BASELINE as BASELINE
from atg_maniskill.harness.comparison import comparison_frame
from atg_maniskill.harness.jobs import POLICY_SETTINGS_ADDED_LATER
from atg_maniskill.harness.ledger import make_record, write_record
from atg_maniskill.stats import bootstrap_difference_p

TASK = "mouse_placement"


def _generation(ledger, gen, steps):
    outcomes = [
        dict(index=i, seed=i, success=True, reason=None, steps=s, skills=[], smoothness=4.0)
        for i, s in enumerate(steps)
    ]
    result = dict(attempts=len(steps), successes=len(steps), success_rate=1.0)
    write_record(ledger, make_record(gen, result, outcomes, made={}))


def _evaluation(ledger, job, wins):
    outcomes = [
        dict(episode=i, seed=i, success_once=w, success_at_end=w and i % 2 == 0, steps=9) for i, w in enumerate(wins)
    ]
    write_record(ledger, make_record(job, dict(success_once=float(np.mean(wins))), outcomes, made={}))


def test_each_source_is_pooled_and_compared_with_autotrialgens_own_data(tmp_path):
    plan = {k: v for k, v in trainability_plan([TASK]).items() if k[1] in (BASELINE, "random x MimicGen's")}
    wins = {
        BASELINE: [[True] * 30 + [False] * 20, [True] * 40 + [False] * 10],
        "random x MimicGen's": [[True] * 48 + [False] * 2, [True] * 45 + [False] * 5],
    }
    for (_, source), (gen, evals) in plan.items():
        _generation(tmp_path, gen, [100, 120])
        for job, w in zip(evals, wins[source]):
            _evaluation(tmp_path, job, w)
    table = comparison_frame(plan, tmp_path, BASELINE).set_index("variant")
    base, mimic = table.loc[BASELINE], table.loc["random x MimicGen's"]
    assert base.policy_success == 70.0 and mimic.policy_success == 93.0 and mimic.episodes == 100 and mimic.seeds == 2
    assert base.policy_ci95_low < 70 < base.policy_ci95_high
    diff, p = bootstrap_difference_p(wins[BASELINE], wins["random x MimicGen's"])
    assert mimic.diff_vs_baseline_pts == pytest.approx(100 * diff) == pytest.approx(23.0)
    assert mimic.p_vs_baseline == p < 0.05 and np.isnan(base.p_vs_baseline)
    at_end = {v: [[w and i % 2 == 0 for i, w in enumerate(seed)] for seed in wins[v]] for v in wins}
    diff, p = bootstrap_difference_p(at_end[BASELINE], at_end["random x MimicGen's"])
    assert mimic.at_end_diff_vs_baseline_pts == pytest.approx(100 * diff) and mimic.p_at_end_vs_baseline == p
    assert base.policy_success_at_end == pytest.approx(100 * sum(map(sum, at_end[BASELINE])) / 100)
    assert mimic.mean_demo_steps == 110.0 and mimic.smoothness_deg_s == 4.0
    assert "evaluate/" in mimic.records and "generate/" in mimic.records


def test_a_source_without_records_has_no_row(tmp_path):
    assert comparison_frame(trainability_plan([TASK]), tmp_path, BASELINE).empty


@pytest.mark.parametrize("preset", sorted(LEVERS))
def test_each_lever_changes_only_its_own_setting_against_its_presets_recipe(preset):
    """Against Table I's ``autotrialgen`` cell at the lever's preset: its data, and its training but
    for the lever's own settings."""
    from atg_maniskill.harness import campaign

    plan, table1 = lever_plan(preset), campaign.table1_plan(preset=preset)
    for name, lever in LEVERS[preset].items():
        demos = lever.demos or campaign.HARNESS_PRESETS[preset].demos
        for task in lever.tasks:
            base_gen, (base_eval,) = plan[(task, LEVER_BASELINE)]
            gen, (evaluation,) = plan[(task, name)]
            cell_gen, cell_evals = table1[(task, "autotrialgen")]
            assert base_gen == cell_gen and base_eval == cell_evals[0]  # Table I's data, policy seed 0
            recipe_data = base_gen.params.get("settings", {})
            assert (gen == base_gen) == (not lever.data and not lever.demos)
            assert gen.params.get("settings", {}) == {**recipe_data, **lever.data} and gen.params["num"] == demos
            base_training, training = base_eval.needs[0], evaluation.needs[0]
            assert training.params["demos"] == demos
            # a setting at its value from before it existed is left out of a key (jobs.train_job)
            base_recipe, recipe = (
                {**POLICY_SETTINGS_ADDED_LATER, **t.params["policy"]} for t in (base_training, training)
            )
            assert {k: v for k, v in recipe.items() if base_recipe.get(k) != v} == lever.policy


def test_the_300_demo_lever_on_cup_trains_on_fig_5s_300_demo_data():
    """Generated once, read by both: the `cpu-v3` lever's 300 demos on cup are Fig. 5's generated
    300-demo cell's (its policy is trained at the current recipe, the lever's at `cpu-v3`)."""
    from atg_maniskill.harness import campaign

    lever = lever_plan(campaign.THIRD_PRESET, ["300 demos"])[("cup_hanging", "300 demos")][1][0]
    fig5 = campaign.fig5_plan(["cup_hanging"])[("cup_hanging", "generated", 300)][0]
    assert lever.needs[0].needs[0] == fig5.needs[0].needs[0]
    assert lever.needs[0] != fig5.needs[0]


def test_the_second_cpu_data_recipe_lever_is_table_1s_cpu_v2_cell():
    """The lever's training is Table I's at the `cpu-v2` recipe: measured once, read by both. On button,
    whose press lasts only while held, the recipe records nothing after success: its cell is the
    noise lever's."""
    from atg_maniskill.harness import campaign

    both = "noise 0.05 on the approach, hold 10 steps and rise 5 cm after success"
    levers = lever_plan(campaign.COMPARISON_PRESET, [both, "noise 0.05 on the approach"])
    table1 = campaign.table1_plan(["button_pressing", "mouse_placement"], preset=campaign.SECOND_PRESET)
    assert levers[("mouse_placement", both)][1][0] == table1[("mouse_placement", "autotrialgen")][1][0]
    button = table1[("button_pressing", "autotrialgen")][1][0]
    assert levers[("button_pressing", "noise 0.05 on the approach")][1][0] == button
    assert levers[("button_pressing", both)][1][0] != button


def test_the_data_recipe_holds_after_a_press_without_the_rise():
    from atg_maniskill.envs.spec import load_spec, task_names
    from atg_maniskill.harness.config import NOISE_ON_APPROACH, PRESETS

    assert [t for t in task_names() if load_spec(t).success_needs_contact] == ["button_pressing"]
    cpu, v4 = PRESETS["cpu"], PRESETS["cpu-v4"]
    assert cpu.data_for("autotrialgen", "button_pressing") == {**NOISE_ON_APPROACH, "hold_after_success": 10}
    assert cpu.data_for("mimicgen", "button_pressing") == {"hold_after_success": 10}
    assert v4.data_for("autotrialgen", "button_pressing") == NOISE_ON_APPROACH  # nothing after a press
    assert v4.data_for("mimicgen", "button_pressing") is None  # MimicGen's own data, as at cpu-v1
    assert cpu.data_for("autotrialgen", "mouse_placement") == cpu.data["autotrialgen"]
    assert cpu.data_for("autotrialgen", "mouse_placement", attempts=100) is None


def test_the_cpu_data_recipe_carries_mimicgens_own_noise_and_the_comparisons_stay_at_the_first_recipe():
    from atg_maniskill.generate.methods import METHODS
    from atg_maniskill.harness import campaign
    from atg_maniskill.harness.config import NOISE_ON_APPROACH, PRESETS

    assert NOISE_ON_APPROACH["action_noise"] == METHODS["mimicgen"].action_noise
    assert PRESETS["cpu"].data["autotrialgen"] == {**campaign.NOISE_ON_APPROACH, **campaign.HOLD_AND_RISE}
    assert PRESETS[campaign.COMPARISON_PRESET] == PRESETS["cpu-v1"] and not PRESETS["cpu-v1"].data


def test_the_20000_iteration_lever_is_table_1s_cpu_v3_cell_and_cpu_v2_keeps_the_keys_of_8000():
    """`cpu-v3` is `cpu-v2` with 20 000 iterations: the lever measured at `cpu-v2` trained Table I's
    `cpu-v3` cells for our method on its tasks, and `cpu-v2`'s trainings are those the `cpu` preset had
    before the change (a record's key, from the ledger: tea's Table I training at 8000 iterations)."""
    from dataclasses import replace

    from atg_maniskill.harness import campaign
    from atg_maniskill.harness.config import CPU_ITERATIONS, PRESETS

    assert PRESETS[campaign.THIRD_PRESET] == replace(PRESETS[campaign.SECOND_PRESET], recipe=dict(iters=CPU_ITERATIONS))
    tasks, _, policy, _ = campaign.LEVERS[campaign.SECOND_PRESET]["20 000 iterations"]
    assert policy == dict(iters=CPU_ITERATIONS)
    levers = lever_plan(campaign.SECOND_PRESET, ["20 000 iterations"])
    v3 = campaign.table1_plan(list(tasks), preset=campaign.THIRD_PRESET)
    v2 = campaign.table1_plan(list(tasks), preset=campaign.SECOND_PRESET)
    for task in tasks:
        assert levers[(task, "20 000 iterations")][1][0] == v3[(task, "autotrialgen")][1][0]
        assert levers[(task, campaign.LEVER_BASELINE)][1][0] == v2[(task, "autotrialgen")][1][0]
    assert v2[("tea_pouring", "autotrialgen")][1][0].needs[0].key == "fabc36bcb23ca024"


def test_the_subtask_lever_is_table_1s_cpu_v4_cell_and_cpu_v3_keeps_the_keys_of_world_frame_actions():
    """`cpu-v4` is `cpu-v3` with the phase cue and object-frame actions: the lever measured at `cpu-v3`
    trained Table I's `cpu-v4` cells (and `cpu`'s, on every task but button) for our method on its tasks,
    and `cpu-v3`'s trainings are those the `cpu` preset had before that change (records' keys, from the
    ledger: cup's and beverage's Table I trainings at 20 000 iterations)."""
    from dataclasses import replace

    from atg_maniskill.harness import campaign
    from atg_maniskill.harness.config import CPU_ITERATIONS, PRESETS, SUBTASK_IN_PROGRESS

    assert PRESETS[campaign.FOURTH_PRESET] == replace(
        PRESETS[campaign.THIRD_PRESET], recipe=dict(iters=CPU_ITERATIONS, **SUBTASK_IN_PROGRESS)
    )
    lever = "phase cue + object-frame actions"
    tasks, _, policy, _ = campaign.LEVERS[campaign.THIRD_PRESET][lever]
    assert policy == SUBTASK_IN_PROGRESS
    levers = lever_plan(campaign.THIRD_PRESET, [lever])
    cpu, v3 = campaign.table1_plan(list(tasks)), campaign.table1_plan(list(tasks), preset=campaign.THIRD_PRESET)
    for task in tasks:
        assert levers[(task, lever)][1][0] == cpu[(task, "autotrialgen")][1][0]
        assert levers[(task, campaign.LEVER_BASELINE)][1][0] == v3[(task, "autotrialgen")][1][0]
    assert v3[("cup_hanging", "autotrialgen")][1][0].needs[0].key == "d450c908e23eb253"
    assert v3[("beverage_placement", "autotrialgen")][1][0].needs[0].key == "f15f1e4b55e674fb"


def test_the_hold_after_the_press_lever_is_table_1s_cpu_cell_and_cpu_v4_keeps_the_keys_of_nothing_after_it():
    """`cpu` is `cpu-v4` with a hold after a press: the lever measured at `cpu-v4` trained Table I's `cpu`
    cell for our method on button, and `cpu-v4`'s are those the `cpu` preset had before the change (records'
    keys, from the ledger: button's Table I data for both methods); every other task's cells are unchanged."""
    from dataclasses import replace

    from atg_maniskill.envs.spec import task_names
    from atg_maniskill.harness import campaign
    from atg_maniskill.harness.config import HOLD_AFTER_PRESS, PRESETS

    assert PRESETS["cpu"] == replace(PRESETS[campaign.FOURTH_PRESET], kept_after_press=HOLD_AFTER_PRESS)
    lever = "hold 10 steps after the press"
    levers = lever_plan(campaign.FOURTH_PRESET, [lever])
    cpu, v4 = campaign.table1_plan(), campaign.table1_plan(preset=campaign.FOURTH_PRESET)
    assert levers[("button_pressing", lever)][1][0] == cpu[("button_pressing", "autotrialgen")][1][0]
    assert levers[("button_pressing", campaign.LEVER_BASELINE)][1][0] == v4[("button_pressing", "autotrialgen")][1][0]
    assert v4[("button_pressing", "autotrialgen")][0].key == "f33a0b6bd257784f"
    assert v4[("button_pressing", "mimicgen")][0].key == "25adb958181d83be"
    assert cpu[("button_pressing", "mimicgen")][0].key != "25adb958181d83be"
    for task in task_names():
        if task != "button_pressing":
            for method in ("autotrialgen", "mimicgen"):
                assert cpu[(task, method)][1] == v4[(task, method)][1]
