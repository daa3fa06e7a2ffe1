"""The typed settings of the harness, with no heavy imports: its scale presets, the settings every
table shares (``HarnessConfig``), and each table's and figure's own config, whose ``--help`` is read
without loading pandas, torch or the simulator."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

from atg_maniskill.envs.spec import SpecError, load_spec, task_names
from atg_maniskill.generate.config import DEFAULT_MANIP_PENALTY, TABLE3_RATIOS, ManipPenalty
from atg_maniskill.policy.config import PolicyPreset

HarnessPresetName = Literal["smoke", "cpu", "cpu-v4", "cpu-v3", "cpu-v2", "cpu-v1", "paper"]
"""The keys of ``PRESETS``."""


@dataclass(frozen=True)
class HarnessPreset:
    demos: int
    """Generated demos per task and method."""
    policy: PolicyPreset
    """Policy preset (see docs/policy.md)."""
    seeds: tuple[int, ...]
    """Policy seeds."""
    episodes: int
    """Evaluation episodes per policy seed."""
    episodes_by_task: dict[str, int] = field(default_factory=dict)
    """Evaluation episodes per policy seed of the tasks whose count differs from ``episodes``."""
    fig5_sizes: tuple[int, ...] = (50, 100)
    """Fig. 5's dataset sizes where ``--sizes`` names none."""
    data: dict[str, dict[str, Any]] = field(default_factory=dict)
    """The data recipe: per method (``generate/methods.py``), generation settings over the method's own,
    for every dataset a policy trains on (generation-only runs, ``--attempts``, keep the method's)."""
    recipe: dict[str, Any] = field(default_factory=dict)
    """Policy settings over the ``policy`` preset's (``atg train``'s options), for every training."""
    kept_after_press: tuple[str, ...] = ()
    """The data recipe's after-success settings that a task whose success lasts only while pressed keeps
    (the others are dropped there: a rise lets the button up)."""

    def episodes_for(self, task: str) -> int:
        return self.episodes_by_task.get(task, self.episodes)

    def data_for(self, method: str, task: str, attempts: int | None = None) -> dict[str, Any] | None:
        """The data recipe's settings for ``method``'s datasets of ``task``, or none for a
        generation-only run (``attempts``): that run measures the method as ``generate/methods.py``
        defines it. Where the task's success lasts only while pressed (``success_needs_contact``),
        the recipe keeps of what follows success only ``kept_after_press``: a rise would teach the
        policy to let the button up, where a hold shows it the button held down (issue 30's button
        levers, docs/policy.md)."""
        if attempts:
            return None
        settings = self.data.get(method)
        if settings and load_spec(task).success_needs_contact:
            dropped = AFTER_SUCCESS - set(self.kept_after_press)
            settings = {k: v for k, v in settings.items() if k not in dropped} or None
        return settings


NOISE_ON_APPROACH = dict(action_noise=0.05, noise_in_transitions=True)
"""MimicGen's action noise (0.05 of the unit delta action) on our segments and on our transitions, which
carry our demos' free-space approach: where MimicGen's data have it (issue 30; the paper gives none)."""
HOLD_AND_RISE = dict(hold_after_success=10, retreat_after_success_m=0.05)
"""After the first successful step, a demo holds 10 steps and rises 5 cm: what to do after success."""
AFTER_SUCCESS = frozenset(HOLD_AND_RISE)
"""The generation settings that record what follows success."""

CPU_DATA = {"autotrialgen": {**NOISE_ON_APPROACH, **HOLD_AND_RISE}, "mimicgen": HOLD_AND_RISE}
"""The CPU data recipe (since 2026-12-20): noise on our approach, and for both methods a hold and a rise."""
CPU_ITERATIONS = 20_000
"""The CPU recipe's training length (since 2026-12-21): 45 minutes at two idle threads train 22 751
iterations (bench/training_throughput.json); on tea, 20 000 placed 37/50 against 8000's 20/50 (issue 30)."""

SUBTASK_IN_PROGRESS = dict(phase_cue=True, action_frame="object")
"""The CPU recipe's policy options (since 2026-12-21): the phase cue, and each chunk's tcp poses in the
frame of the subtask's reference object (policy/phase.py). On the `cpu-v3` recipe's own data, policy seed
0: beverage 38/50 against 3/50 (Fisher p = 2e-13), cup 49/50 against 39/50 (p = 0.0038) (issue 30's
`cpu-v3` levers, docs/policy.md)."""

HOLD_AFTER_PRESS = ("hold_after_success",)
"""The CPU recipe's after-success settings on a press (since 2026-12-25): the hold, without the rise. On
button, the `cpu-v4` recipe with a 10-step hold after the press held the button down at the end in 50/50
against 35/50 without it (Fisher p = 1.8e-5), every press kept (issue 30's `cpu-v4` levers)."""

CPU_EVALUATION = dict(seeds=(0, 1), episodes=50, episodes_by_task={"storage_box_t1": 30, "storage_box_t2": 30})
"""The CPU presets' evaluation (issue 31's campaign): policy seeds 0 and 1, 50 episodes each, 30 on the
long T1 and T2."""

PRESETS: dict[HarnessPresetName, HarnessPreset] = {
    "smoke": HarnessPreset(demos=10, policy="smoke", seeds=(0,), episodes=4, fig5_sizes=(5, 10)),
    "cpu": HarnessPreset(
        demos=100,
        policy="cpu",
        **CPU_EVALUATION,
        data=CPU_DATA,
        recipe=dict(iters=CPU_ITERATIONS, **SUBTASK_IN_PROGRESS),
        kept_after_press=HOLD_AFTER_PRESS,
    ),
    # the fourth `cpu` recipe: the same with nothing recorded after a press
    "cpu-v4": HarnessPreset(
        demos=100,
        policy="cpu",
        **CPU_EVALUATION,
        data=CPU_DATA,
        recipe=dict(iters=CPU_ITERATIONS, **SUBTASK_IN_PROGRESS),
    ),
    # the third `cpu` recipe: its data and training length, world-frame actions without the phase cue
    "cpu-v3": HarnessPreset(
        demos=100, policy="cpu", **CPU_EVALUATION, data=CPU_DATA, recipe=dict(iters=CPU_ITERATIONS)
    ),
    # the second `cpu` recipe: its data, the `cpu` policy preset's 8000 iterations
    "cpu-v2": HarnessPreset(demos=100, policy="cpu", **CPU_EVALUATION, data=CPU_DATA),
    # the first `cpu` recipe: each method's data as generate/methods.py has it, the `cpu` policy
    "cpu-v1": HarnessPreset(demos=100, policy="cpu", **CPU_EVALUATION),
    "paper": HarnessPreset(demos=500, policy="paper", seeds=(0, 1, 2), episodes=50, fig5_sizes=(50, 100, 500, 1000)),
}


def describe_preset(name: HarnessPresetName) -> str:
    """The preset's data and policy recipe in one sentence, for the tables that use it."""
    p = PRESETS[name]
    data = "; ".join(f"{method} with {settings}" for method, settings in p.data.items()) or "each method's own"
    if any(AFTER_SUCCESS & set(settings) for settings in p.data.values()):
        presses = ", ".join(t for t in task_names() if load_spec(t).success_needs_contact)
        kept = f"only {', '.join(p.kept_after_press)}" if p.kept_after_press else "nothing"
        data += f" ({kept} recorded after success where it lasts only while pressed: {presses})"
    return f"Preset `{name}`: data: {data}; policy `{p.policy}`{f' with {p.recipe}' if p.recipe else ''}."


@dataclass
class HarnessConfig:
    """The settings every table and figure shares; each adds its own fields."""

    preset: HarnessPresetName = "smoke"
    """smoke: minutes (CI); cpu: one 2-core machine, hours to days, with the CPU data recipe (noise on our
    approach, a hold and a rise after success, the hold alone after a press), 20 000 training iterations,
    the phase cue and object-frame actions (docs/policy.md); cpu-v4: the same with nothing recorded after a
    press (the recipe of 2026-12-21 to 12-25); cpu-v3: that without the cue and object-frame actions
    (the recipe of 2026-12-21 before them); cpu-v2: that with the policy preset's 8000 iterations (the
    recipe of 2026-12-20); cpu-v1: 8000 iterations on each method's own data (the recipe before 2026-12-20);
    paper: the paper's scale and recipe (GPU / cluster)."""
    tasks: list[str] = field(default_factory=task_names)
    """Task variants to run (default: all eight)."""
    seeds: list[int] | None = None
    """Policy seeds (default: the preset's)."""
    episodes: int | None = None
    """Evaluation episodes per seed, on every task (default: the preset's, per task)."""
    workers: int = 2
    """Worker processes inside each generation and each evaluation job."""
    parallel: int = 1
    """Jobs run at once, each in its own process (or Ray task)."""
    ray_address: str | None = None
    """Run the jobs as Ray tasks on the cluster at this address; every node must see the cache folder."""
    cache: Path = Path("results/cache")
    """Job cache: each job's artifacts (datasets, checkpoints, videos), content-hashed; not committed."""
    ledger: Path = Path("results/ledger")
    """Results ledger: one small JSON record per finished job, committed (docs/reproducing.md). Tables
    read it first, and a job with a record is not run again to print one."""
    out: Path = Path("results")
    """Where the tables (csv, md) and plots go."""
    accept_rebuilt_elsewhere: bool = False
    """Go on when a recorded job rebuilt here (a later job needs its artifacts) measures something else
    than its record made on another machine (another CPU or package versions): its rebuild's record goes
    under LEDGER/rebuilt/, and each job made from it names it in ``made.rebuilt_inputs``. Off, such a job
    stops the harness, as any difference in the same environment does."""
    rebuild_successes_only: bool = False
    """A recorded generation rebuilt here for its data runs again only the attempts its record says
    succeeded, and takes its failures from the record: T1's MimicGen data would cost 100 attempts
    instead of its record's 340. Its rebuild is then held against its record on its successes alone.
    Off, every attempt runs again. (A generation stopped elsewhere always resumes from its progress
    record.)"""
    dry_run: bool = False
    """Say which jobs the command would run and about how long they would take at the ledger's pace,
    and stop: nothing runs and no table is written."""

    def settings(self) -> tuple[HarnessPreset, list[int]]:
        """The preset and the policy seeds (this config's own, else the preset's)."""
        check_tasks(self.tasks)
        preset = PRESETS[self.preset]
        return preset, list(self.seeds or preset.seeds)

    def episodes_for(self, task: str) -> int:
        """Evaluation episodes per seed of ``task``: this config's, else the preset's."""
        return self.episodes or PRESETS[self.preset].episodes_for(task)


def check_tasks(tasks: list[str]) -> None:
    unknown = sorted(set(tasks) - set(task_names()))
    if unknown:
        raise SpecError(f"unknown task(s) {', '.join(unknown)}; known tasks: {', '.join(task_names())}")


@dataclass
class Table1Config(HarnessConfig):
    """Reproduce Table I: train and evaluate policies on datasets of the mimicgen and autotrialgen methods."""


TABLE2_TASKS = [
    "button_pressing",
    "mouse_placement",
    "cup_hanging",
    "beverage_placement",
    "storage_box_t0",
    "tea_pouring",
]


@dataclass
class Table2Config(HarnessConfig):
    """Table II, simulation proxy: Table I's policies in a held-out twin (dynamics, pose noise)."""

    tasks: list[str] = field(default_factory=lambda: list(TABLE2_TASKS))
    """Task variants to run (default: the six of the paper's Table II)."""
    obs_noise_m: float = 0.005
    """Std of the noise on observed object positions (m), like a pose estimator's."""
    obs_noise_deg: float = 2.0
    """Std of the noise on observed object rotations (deg)."""


@dataclass
class Table3Config(HarnessConfig):
    """Reproduce Table III: weighted selection at seven lambda_1 : lambda_2 ratios."""

    manip_penalty: ManipPenalty = DEFAULT_MANIP_PENALTY
    """Reading of eq. 1 at every ratio (docs/generation.md). 0:1 and 1:0 choose alike in both readings and
    share their jobs."""
    attempts: int | None = None
    """Generation side only: every cell runs exactly this many attempts (seed 0), and no policy is trained."""
    ratios: list[str] | None = None
    """Ratios to run, as l1:l2 (default: the paper's seven)."""

    def ratio_pairs(self) -> list[tuple[int, int]]:
        known = {f"{a}:{b}": (a, b) for a, b in TABLE3_RATIOS}
        unknown = sorted(set(self.ratios or []) - set(known))
        if unknown:
            raise ValueError(f"unknown ratio(s) {', '.join(unknown)}; Table III's are {', '.join(known)}")
        return [known[r] for r in self.ratios] if self.ratios else list(TABLE3_RATIOS)


FIG5_TASKS = ["button_pressing", "cup_hanging", "tea_pouring"]


@dataclass
class Fig5Config(HarnessConfig):
    """Fig. 5: success vs data scale, and generated vs expert data of equal size."""

    tasks: list[str] = field(default_factory=lambda: list(FIG5_TASKS))
    """Task variants to run (default: the paper's three)."""
    sizes: list[int] | None = None
    """Dataset sizes (default: the preset's: smoke 5, 10; cpu 50, 100; paper 50, 100, 500, 1000)."""


@dataclass
class AblationConfig(HarnessConfig):
    """Selection {random, weighted} x pipeline {MimicGen's, ours} on every task."""

    attempts: int | None = None
    """Generation side only: every cell runs exactly this many attempts (seed 0), and no policy is trained."""


@dataclass
class LedgerMergeConfig:
    """Add the records of other ledgers (other machines, a cluster's nodes) to this one."""

    sources: Annotated[tuple[Path, ...], tyro.conf.Positional, tyro.conf.arg(metavar="LEDGER_DIR")]
    """Ledger folders to take records from."""
    ledger: Path = Path("results/ledger")
    """The ledger that receives them."""


@dataclass
class LedgerVerifyConfig:
    """Rerun a random sample of recorded jobs from nothing and compare them with their records."""

    sample: int = 3
    """Records to rerun (with their inputs)."""
    budget_min: float = 10.0
    """Sample only among records whose recorded cost, inputs included, is at most this many minutes."""
    seed: int = 0
    """Seed of the draw."""
    workers: int = 2
    """Worker processes inside each rerun generation or evaluation."""
    ledger: Path = Path("results/ledger")
    made_here: bool = False
    """Sample only records of jobs measured in this machine's environment (CPU, package versions): made
    here, or rebuilt here and filed under LEDGER/rebuilt/; hold each rerun against what this
    environment measured. Off, every record is held against itself, wherever it was made."""


LedgerConfig = (
    Annotated[LedgerMergeConfig, tyro.conf.subcommand("merge")]
    | Annotated[LedgerVerifyConfig, tyro.conf.subcommand("verify")]
)
"""``atg ledger merge|verify``."""


@dataclass
class ReportConfig:
    """Write the results page (results/report/index.html) from the ledger: every table of the campaign,
    its figures and the videos there are; static, opens without a server or network."""

    ledger: Path = Path("results/ledger")
    """The results ledger the tables are read from."""
    cache: Path = Path("results/cache")
    """Job cache, read only for what the ledger does not hold: learning curves and rollout videos."""
    docs: Path = Path("docs")
    """The committed figures and videos shown beside the tables."""
    out: Path = Path("results/report")
    """Folder of the page (index.html, img/, media/)."""
    tables_to: Path | None = None
    """Instead of the page, write every table as markdown into this folder (``make docs``: docs/results,
    which a test holds equal to a regeneration from the committed ledger)."""
