"""The results campaign (issue 31): every table and figure at the scope the committed ledger is filled
for, planned in one place, so that the script that runs the campaign
(``scripts/campaign/generation_side.py``), the results page (``atg report``) and the docs tables
(``make docs``) name the same jobs.

Policy tables at the ``cpu`` preset, policy seeds 0 and 1, 50 evaluation episodes (30 on the two
largest storage boxes); the generation side of the ablation and of Table III at 100 attempts per cell.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

from atg_maniskill.envs.spec import task_names
from atg_maniskill.generate.methods import METHODS
from atg_maniskill.harness.ablation import PIPELINES, SELECTIONS, ablation_job, ablation_jobs
from atg_maniskill.harness.config import (
    FIG5_TASKS,
    HOLD_AND_RISE,
    NOISE_ON_APPROACH,
    TABLE2_TASKS,
    AblationConfig,
    Fig5Config,
    HarnessConfig,
    Table1Config,
    Table2Config,
    Table3Config,
)
from atg_maniskill.harness.config import PRESETS as HARNESS_PRESETS
from atg_maniskill.harness.fig5 import fig5_jobs
from atg_maniskill.harness.jobs import Job, generation_job, plan_jobs, policy_jobs
from atg_maniskill.harness.table1 import method_job, table1_jobs
from atg_maniskill.harness.table2 import table2_jobs
from atg_maniskill.harness.table3 import table3_jobs

PRESET = "cpu"
SEEDS = list(HARNESS_PRESETS[PRESET].seeds)


ABLATION_POLICY_TASKS = ["mouse_placement", "cup_hanging"]
TABLE3_POLICY_TASKS = ["button_pressing", "mouse_placement", "cup_hanging", "storage_box_t0"]
TABLE3_POLICY_RATIOS = ["0:1", "1:1", "1:0"]
FIG5_SIZES = [50, 100, 300]
TRAINABILITY_TASKS = ["mouse_placement", "cup_hanging"]
TRAINABILITY_BASELINE = "weighted x ours"
"""The data source every other is compared with: ``autotrialgen``'s own data."""


def _mimicgen(*settings: str) -> dict[str, Any]:
    """These settings of MimicGen's method (``generate/methods.py``), as ``generation_job`` settings."""
    return {name: getattr(METHODS["mimicgen"], name) for name in settings}


_SEGMENTS = ("segments", "term_offset")
_TRANSITIONS = ("transition", "interpolation_steps", "fixed_steps")
MIMICGEN_NOISE = _mimicgen("action_noise")
"""``autotrialgen`` with MimicGen's action noise: the data-trainability table's fifth source."""
COMPARISON_PRESET = "cpu-v1"
"""Issue 30's first comparisons (the data-trainability table and the first lever table) were measured at
the first ``cpu`` recipe, against its Table I ``autotrialgen`` data; they stay there. Levers of later
recipes are measured at theirs (``LEVERS``)."""
SECOND_PRESET = "cpu-v2"
"""The second ``cpu`` recipe (the data recipe of 2026-12-20, 8000 iterations), where the lever that made
the third (20 000 iterations) was measured."""
THIRD_PRESET = "cpu-v3"
"""The third ``cpu`` recipe (that data recipe, 20 000 iterations, world-frame actions without the phase
cue), where the lever that made the current one (the phase cue and object-frame actions) was measured."""
FOURTH_PRESET = "cpu-v4"
"""The fourth ``cpu`` recipe (the third with the phase cue and object-frame actions; nothing recorded
after a press), where the lever that made the current one (a hold after a press) was measured."""
EARLIER_PRESETS = {
    FOURTH_PRESET: (
        "the fourth CPU recipe",
        "the current recipe with nothing recorded after a press, where the lever that added the hold was measured",
    ),
    THIRD_PRESET: (
        "the third CPU recipe",
        "the current data and training length without the phase cue and object-frame actions, where the lever "
        "that added them was measured",
    ),
    SECOND_PRESET: (
        "the second CPU recipe",
        "the current data recipe at the policy preset's 8000 iterations, where the 20 000-iteration lever was measured",
    ),
    COMPARISON_PRESET: (
        "the first CPU recipe",
        "each method's own data at 8000 iterations, where issue 30's first comparisons stand",
    ),
}
"""The ``cpu`` recipes before ``PRESET``, newest first: (its name in titles, what it was). Their Table I
records stay in the ledger, and the results page and the claims show them beside the current one."""
LEVER_BASELINE = "current recipe"


class Lever(NamedTuple):
    """One change to a recipe, measured against it on the tasks where it should matter."""

    tasks: tuple[str, ...]
    data: dict[str, Any]
    """Generation settings over the recipe's."""
    policy: dict[str, Any]
    """Training settings over the recipe's."""
    demos: int | None = None
    """Demos generated and trained on, where not the preset's."""


LEVERS: dict[str, dict[str, Lever]] = {
    COMPARISON_PRESET: {
        "phase cue": Lever(("storage_box_t0",), {}, dict(phase_cue=True)),
        # on T0, because its policy closes on the demos' schedule far from the soap
        # (scripts/diagnostics/first_grasp.py), and in the soap's frame every demo grasps at one point
        "object-frame actions": Lever(("beverage_placement", "storage_box_t0"), {}, dict(action_frame="object")),
        # on T0, because with object-frame actions alone its policy opens the gripper 8 to 40 steps into
        # the place, as the place's last steps do in the box's frame, by the soap's start
        # (scripts/diagnostics/first_place.py): the cue says which frame the chunk is in
        "phase cue + object-frame actions": Lever(
            ("cup_hanging", "storage_box_t0"), {}, dict(phase_cue=True, action_frame="object")
        ),
        # on button too, to tell which of the new `cpu` data recipe's two settings costs it its press
        "noise 0.05 on the approach": Lever(
            ("mouse_placement", "cup_hanging", "button_pressing"), NOISE_ON_APPROACH, {}
        ),
        "hold 10 steps and rise 5 cm after success": Lever(("mouse_placement", "button_pressing"), HOLD_AND_RISE, {}),
        "noise 0.05 on the approach, hold 10 steps and rise 5 cm after success": Lever(
            ("mouse_placement", "button_pressing"), {**NOISE_ON_APPROACH, **HOLD_AND_RISE}, {}
        ),
    },
    SECOND_PRESET: {
        # within issue 30's budget: 45 minutes at two idle threads train 22 751 iterations
        # (bench/training_throughput.json), where the preset's 8000 take 16; on the tasks below their
        # targets, tea first: its curve still rises at 8000 (bench/learning.json). Kept: it is the `cpu`
        # and `cpu-v3` recipes' training length (config.CPU_ITERATIONS), so these trainings are Table I's
        # `cpu-v3` cells for our method on these tasks at policy seed 0
        "20 000 iterations": Lever(
            ("tea_pouring", "beverage_placement", "cup_hanging", "storage_box_t0"), {}, dict(iters=20_000)
        )
    },
    THIRD_PRESET: {
        # on T0, where at `cpu-v1` object-frame actions fixed the first grasp (29/50 against 4/50) and the
        # cue with them the first place (13/50 against 2/50), with T0 still at 0/50: measured again on the
        # data and training length of this recipe; on beverage and cup, since on beverage the two on the
        # approach-only data placed 40/50 against those data's 9/50 (below): on the recipe's own data they
        # say whether the policy change alone does it, and so whether it can be every task's recipe. Kept
        # (docs/policy.md): they are the `cpu` recipe's policy options (config.SUBTASK_IN_PROGRESS), so
        # these trainings are Table I's `cpu` cells for our method on these tasks at policy seed 0
        "phase cue + object-frame actions": Lever(
            ("storage_box_t0", "beverage_placement", "cup_hanging"), {}, dict(phase_cue=True, action_frame="object")
        ),
        # on beverage, whose policy brings the can down 3 to 13 mm off a slot with 3 mm of clearance
        # (scripts/diagnostics/beverage_failures.py): precision, which more demos of the same place
        # may buy; on cup, Fig. 5's 300-demo cell at policy seed 0 (the same jobs)
        "300 demos": Lever(("beverage_placement", "cup_hanging"), {}, {}, demos=300),
        "500 demos": Lever(("beverage_placement",), {}, {}, demos=500),
        # on beverage and cup, whose places need millimetres: the recipe's noise (2.5 mm and 1.4 degrees
        # per step) lands on the contact segments too, where generation already loses places to it
        # (beverage: 23 of 124 attempts, against 2 of 102 without noise at `cpu-v1`), and the policy learns
        # that spread; the approach keeps it, which is what made mouse's data trainable
        "noise on the approach only": Lever(("beverage_placement", "cup_hanging"), dict(noise_in_segments=False), {}),
        # on beverage, whose approach-only policy misses its slots by 9.3 mm (median) even where its grasp
        # is the demos' (beverage_failures.py --demos): every demo's place is one path in the rack's frame,
        # which object-frame actions predict, and the cue says which frame a chunk is in (on T0 at `cpu-v1`
        # the two together fixed the first place where object-frame actions alone did not); its data are
        # those of "noise on the approach only", so that lever's policy is the like-for-like comparison
        "noise on the approach only + phase cue + object-frame actions": Lever(
            ("beverage_placement",), dict(noise_in_segments=False), dict(phase_cue=True, action_frame="object")
        ),
    },
    FOURTH_PRESET: {
        # on button, whose policy at this recipe presses in 50/50 but holds the cap down at the end in
        # 35/50, where the `cpu-v2` policy on the same data held it in 50/50: the demos end at the press,
        # so the cue's last phase ("every subtask done") is in 1 of their 8597 training observations
        # (scripts/diagnostics/phase_coverage.py). Without the cue the policy never sees that phase change;
        # with a hold after the press (and no rise, which lets the cap up) the demos show it with the cap down
        "no phase cue": Lever(("button_pressing",), {}, dict(phase_cue=False)),
        # Kept (docs/policy.md): it is the `cpu` recipe's data on a press (config.HOLD_AFTER_PRESS), so its
        # training is Table I's `cpu` cell for our method on button at policy seed 0
        "hold 10 steps after the press": Lever(("button_pressing",), dict(hold_after_success=10), {}),
    },
}
"""Preset -> lever -> its tasks and settings. Each lever is measured against the preset's recipe (Table I's
``autotrialgen`` cell) on each of its tasks: issue 30's lever tables, at the first recipe (``cpu-v1``), the
second (``cpu-v2``), the third (``cpu-v3``) and the fourth (``cpu-v4``); the current one (``cpu``) has
none yet."""
LEVER_TABLES = {
    COMPARISON_PRESET: "levers",
    SECOND_PRESET: "levers_cpu_v2",
    THIRD_PRESET: "levers_cpu_v3",
    FOURTH_PRESET: "levers_cpu_v4",
}
"""Preset -> the name of its lever table (docs/results/<name>.md, the results page's section, the
``policy_comparisons.py`` table)."""
LEVER_SEEDS = [0]
MIMICGEN_PARTS: dict[str, dict[str, Any]] = {
    "contiguous segments": _mimicgen(*_SEGMENTS),
    "interpolated transitions": _mimicgen(*_TRANSITIONS),
    "clipped-delta executor": _mimicgen("executor"),
    "no subtask checks": _mimicgen("checks"),
    "contiguous segments and interpolated transitions": _mimicgen(*_SEGMENTS, *_TRANSITIONS),
    "contiguous segments, interpolated transitions and the clipped-delta executor": _mimicgen(
        *_SEGMENTS, *_TRANSITIONS, "executor"
    ),
    "contiguous segments, interpolated transitions, the clipped-delta executor and action noise": _mimicgen(
        *_SEGMENTS, *_TRANSITIONS, "executor", "action_noise"
    ),
    "clipped-delta executor and action noise": _mimicgen("executor", "action_noise"),
}
"""The rest of MimicGen's pipeline (``generate/methods.py``), one part at a time on ``autotrialgen``'s
data, then the parts together, adding one at a time up to all but the checks; and its noise under its
executor alone, the one pairing of noise and our segments that leaves corrections in the demos: which
of them makes MimicGen's data train the better policy (issue 30)."""
SAME_DEMOS_TOLERANCE = 1e-3
"""A data source whose demos differ from the baseline's by less than this everywhere
(``demo_difference``: metres, radians, quaternion units) gives a policy the baseline's own demos; its
policy is not trained (``scripts/campaign/policy_comparisons.py``): it could not tell the part apart."""
SELECTION_STUDY_TASKS = ["mouse_placement", "cup_hanging", "storage_box_t0"]
"""Issue 35's tasks, with paper-style source demos in the wide layout range (T0 has no wider range than its
default one, which already moves objects by the paper's 20-30 cm)."""
SELECTION_STUDY_SCENE = {"layout": "wide"}
PROTECTIVE_STOP = 0.1
"""The selection study's second twin: a commanded configuration below this fraction of P_max stops the
attempt as ``singular``, as a real UR10's controller stops near a singularity (``AttemptOptions.protective_stop``;
chosen before any run with it: the paper gives no number)."""
GENERATION_ATTEMPTS = 100
"""Attempts per cell of the generation-side ablation and Table III."""
READINGS = ("normalized", "printed")
"""Table III's generation side runs in both readings of eq. 1."""


def _merged(make, config: type, tasks: list[str], preset: str = PRESET, **settings: Any) -> dict:
    """``make``'s plan over ``tasks`` at ``preset``, at the campaign's seeds and the preset's episodes."""
    return make(config(preset=preset, tasks=tasks, seeds=SEEDS, **settings))


def policy_tasks(table: str) -> list[str]:
    """The tasks of a policy table or figure of the campaign."""
    return dict(
        table1=task_names(),
        table2=list(TABLE2_TASKS),
        table3=TABLE3_POLICY_TASKS,
        ablation=ABLATION_POLICY_TASKS,
        fig5=list(FIG5_TASKS),
    )[table]


def table1_plan(tasks: list[str] | None = None, preset: str = PRESET) -> dict:
    return _merged(table1_jobs, Table1Config, tasks or task_names(), preset)


def table2_plan(tasks: list[str] | None = None) -> dict:
    return _merged(table2_jobs, Table2Config, [t for t in tasks or task_names() if t in TABLE2_TASKS])


def ablation_policy_plan(tasks: list[str] | None = None) -> dict:
    return _merged(ablation_jobs, AblationConfig, [t for t in tasks or task_names() if t in ABLATION_POLICY_TASKS])


def ablation_generation_plan(tasks: list[str] | None = None) -> dict:
    return ablation_jobs(AblationConfig(preset=PRESET, tasks=tasks or task_names(), attempts=GENERATION_ATTEMPTS))


def table3_policy_plan(tasks: list[str] | None = None) -> dict:
    return _merged(
        table3_jobs,
        Table3Config,
        [t for t in tasks or task_names() if t in TABLE3_POLICY_TASKS],
        ratios=TABLE3_POLICY_RATIOS,
    )


def table3_generation_plan(reading: str, tasks: list[str] | None = None) -> dict:
    cfg = Table3Config(preset=PRESET, tasks=tasks or task_names(), attempts=GENERATION_ATTEMPTS, manip_penalty=reading)
    return table3_jobs(cfg)


def fig5_plan(tasks: list[str] | None = None) -> dict:
    return _merged(fig5_jobs, Fig5Config, [t for t in tasks or task_names() if t in FIG5_TASKS], sizes=FIG5_SIZES)


def trainability_plan(tasks: list[str] | None = None) -> dict[tuple[str, str], tuple[Job, list[Job]]]:
    """(task, data source) -> (its generation job, its evaluations at policy seeds 0 and 1): what makes
    generated data trainable (issue 30). The sources are the 2 x 2 ablation's cells ("weighted x
    ours" is ``autotrialgen``, "random x MimicGen's" is ``mimicgen``), the jobs Table I and the
    ablation's policy cells train on, ``autotrialgen`` with MimicGen's action noise, and with each other
    part of MimicGen's pipeline (``MIMICGEN_PARTS``)."""
    preset = HARNESS_PRESETS[COMPARISON_PRESET]
    plan = {}
    for task in tasks or TRAINABILITY_TASKS:
        sources = {
            f"{selection} x {pipeline}": ablation_job(task, selection, pipeline, preset.demos)
            for pipeline in PIPELINES
            for selection in SELECTIONS
        }
        sources["weighted x ours + noise 0.05"] = generation_job(
            task, "weighted", preset.demos, settings=MIMICGEN_NOISE
        )
        sources["weighted x ours + noise 0.05, transitions too"] = generation_job(
            task, "weighted", preset.demos, settings=NOISE_ON_APPROACH
        )
        for part, settings in MIMICGEN_PARTS.items():
            sources[f"weighted x ours + MimicGen's {part}"] = generation_job(
                task, "weighted", preset.demos, settings=settings
            )
        for name, gen in sources.items():
            episodes = preset.episodes_for(task)
            plan[(task, name)] = (gen, policy_jobs(gen, preset, SEEDS, episodes))
    return plan


def lever_plan(
    preset_name: str = COMPARISON_PRESET, levers: list[str] | None = None
) -> dict[tuple[str, str], tuple[Job, list[Job]]]:
    """(task, lever or ``LEVER_BASELINE``) -> (its generation job, its evaluations at ``LEVER_SEEDS``):
    each lever of ``LEVERS[preset_name]`` on each of its tasks, and the preset's recipe on the same data
    (Table I's ``autotrialgen`` jobs at that preset) beside it."""
    preset = HARNESS_PRESETS[preset_name]
    plan = {}
    for name in levers or LEVERS[preset_name]:
        lever = LEVERS[preset_name][name]
        demos = lever.demos or preset.demos
        for task in lever.tasks:
            episodes = preset.episodes_for(task)
            recipe_data = preset.data_for("autotrialgen", task) or {}
            base = method_job(task, "autotrialgen", preset.demos, recipe_data)
            plan[(task, LEVER_BASELINE)] = (base, policy_jobs(base, preset, LEVER_SEEDS, episodes))
            changed = lever.data or demos != preset.demos
            gen = method_job(task, "autotrialgen", demos, {**recipe_data, **lever.data}) if changed else base
            plan[(task, name)] = (gen, policy_jobs(gen, preset, LEVER_SEEDS, episodes, demos, lever.policy))
    return plan


def selection_study_plan(
    tasks: list[str] | None = None, protective_stop: bool = False
) -> dict[tuple[str, str, str], tuple[Job, list[Job]]]:
    """When selection matters (issue 35): the 2 x 2 ablation's generation side at
    ``GENERATION_ATTEMPTS`` attempts per cell, from paper-style source demos in the wide layout
    range, keyed like ``ablation_jobs``' plan; with ``protective_stop``, in the twin that stops near a
    singularity (``PROTECTIVE_STOP``)."""
    scene = dict(SELECTION_STUDY_SCENE, **({"protective_stop": PROTECTIVE_STOP} if protective_stop else {}))
    return {
        (task, selection, pipeline): (
            ablation_job(
                task, selection, pipeline, GENERATION_ATTEMPTS, GENERATION_ATTEMPTS, demo_style="paper", scene=scene
            ),
            [],
        )
        for task in tasks or SELECTION_STUDY_TASKS
        for pipeline in PIPELINES
        for selection in SELECTIONS
    }


POLICY_PLANS = dict(
    table1=table1_plan, ablation=ablation_policy_plan, table3=table3_policy_plan, fig5=fig5_plan, table2=table2_plan
)
"""The campaign's policy tables and figure, in the order the campaign runs them (Table II's evaluations
read Table I's trainings)."""


def policy_side_jobs(tasks: list[str]) -> list[Job]:
    """The jobs of every policy table and figure of the campaign on ``tasks``."""
    return [j for make in POLICY_PLANS.values() for j in plan_jobs(make(tasks))]


def data_jobs(tasks: list[str]) -> list[Job]:
    """The skills, generate and expert jobs the campaign's policy tables read, each once, inputs first."""
    seen, out = set(), []

    def visit(job: Job) -> None:
        for need in job.needs:
            visit(need)
        if job.kind in ("skills", "generate", "expert") and job.key not in seen:
            seen.add(job.key)
            out.append(job)

    for job in policy_side_jobs(tasks):
        visit(job)
    return out


def generation_side_jobs(tasks: list[str]) -> list[Job]:
    """The generation-side tables' jobs (ablation and Table III at ``GENERATION_ATTEMPTS``)."""
    plans = [ablation_generation_plan(tasks)] + [table3_generation_plan(r, tasks) for r in READINGS]
    return list({j.key: j for plan in plans for j in plan_jobs(plan)}.values())


def harness_config(
    tasks: list[str],
    workers: int,
    cache: Path,
    ledger: Path,
    accept_rebuilt_elsewhere: bool = False,
    rebuild_successes_only: bool = False,
) -> HarnessConfig:
    return HarnessConfig(
        preset=PRESET,
        tasks=tasks,
        workers=workers,
        cache=cache,
        ledger=ledger,
        accept_rebuilt_elsewhere=accept_rebuilt_elsewhere,
        rebuild_successes_only=rebuild_successes_only,
    )


SUCCESSES_ONLY_HELP = (
    "a recorded generation rebuilt for its data runs again only its recorded successes, its failures taken "
    "from its record (HarnessConfig.rebuild_successes_only)"
)
ACCEPT_REBUILT_HELP = (
    "go on when a recorded job rebuilt here differs from its record made on another machine: the rebuild's "
    "record goes under LEDGER/rebuilt/ and the jobs made from it name it (HarnessConfig.accept_rebuilt_elsewhere)"
)
