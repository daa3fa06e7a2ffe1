"""`atg report`: one static results page, ``results/report/index.html``, built from the ledger alone.

It shows every table of the campaign (``harness/campaign.py``) from the records there are, each row
with its records and the command that reproduces it, every number linked to the record it comes
from, the paper's values beside ours, and p-values of 0.05 or more marked "not distinguishable"; then
the tables' figures (drawn here from the records), learning curves and rollout videos from the local
cache when it has them, and the figures and videos committed in ``docs/``. It needs no server and no
network: images and videos are copied beside the page.
"""

from __future__ import annotations

import os
import shutil
from collections import Counter
from functools import partial
from pathlib import Path

import numpy as np

from atg_maniskill.envs.spec import task_names
from atg_maniskill.files import write_text
from atg_maniskill.harness import campaign
from atg_maniskill.harness.ablation import ablation_frame, beside_default_twin, plot_smoothness
from atg_maniskill.harness.claims import claims_frame
from atg_maniskill.harness.comparison import comparison_frame
from atg_maniskill.harness.config import ReportConfig, describe_preset
from atg_maniskill.harness.fig5 import fig5_frame, plot_fig5
from atg_maniskill.harness.ledger import all_records, episode_smoothness, find_record, has_record
from atg_maniskill.harness.page_html import Section, page_html
from atg_maniskill.harness.table1 import table1_frame
from atg_maniskill.harness.table2 import table2_frame
from atg_maniskill.harness.table3 import plot_table3, plot_table3_generation, table3_frame, table3_generation_frame
from atg_maniskill.report import histogram_grid, markdown_table, save_figure
from atg_maniskill.stats import DISTINGUISHABLE


def _policy_command(name: str, extra: str = "", preset: str = campaign.PRESET) -> str:
    return f"atg {name} --preset {preset} --seeds {' '.join(map(str, campaign.SEEDS))}{extra}"


def _draw(img: Path | None, name: str, plot) -> list[str]:
    """``plot(path)`` into ``img/name`` and ``[name]``; nothing without ``img`` (the docs tables)."""
    if img is None:
        return []
    img.mkdir(parents=True, exist_ok=True)
    return [name] if plot(img / name) is not False else []


TABLE1_DESCRIPTION = (
    "Policy success pooled over seeds and episodes (Wilson 95 % interval), generation success "
    "(Wilson) and smoothness (t-interval); differences with two-sided p (hierarchical bootstrap, "
    "Fisher, Welch). The averaged rows are over the tasks in the table."
)


def sections(ledger: Path, img: Path | None = None) -> list[Section]:
    """Every table of the campaign, from the records in ``ledger``; with ``img``, their figures drawn there."""
    out = [
        Section(
            "claims",
            "The paper's claims, row by row",
            "Per claim and task: the side the paper favours and the other, their difference (favoured minus "
            f"against) with its two-sided p, the paper's difference, and the verdict: holds or opposite below p = "
            f"{DISTINGUISHABLE}, else not distinguishable. Each row is built from the records of the tables below.",
            "atg report --tables-to docs/results",
            claims_frame(ledger),
            [],
        )
    ]
    t1 = campaign.table1_plan()
    out.append(
        Section(
            "table1",
            "Table I: MimicGen's method against AutoTrialGen",
            f"{describe_preset(campaign.PRESET)} {TABLE1_DESCRIPTION}",
            _policy_command("table1"),
            table1_frame(t1, ledger),
            task_names(),
            figures=_draw(img, "table1_smoothness.png", lambda path: _table1_smoothness(t1, ledger, path))
            + _draw(img, "table1_failures.png", lambda path: _failures(t1, ledger, path)),
        )
    )
    out.extend(
        Section(
            f"table1_{preset.replace('-', '_')}",
            f"Table I at {recipe}",
            f"{describe_preset(preset)} What the campaign measured at {recipe}: {what}. {TABLE1_DESCRIPTION}",
            _policy_command("table1", preset=preset),
            table1_frame(campaign.table1_plan(preset=preset), ledger),
            task_names(),
        )
        for preset, (recipe, what) in campaign.EARLIER_PRESETS.items()
    )
    out.append(
        Section(
            "table2",
            "Table II, simulation proxy (no real robot)",
            "Table I's policies in a held-out twin: dynamics outside the training ranges and 5 mm / 2 deg "
            "pose noise; the paper's column is its real UR10.",
            _policy_command("table2"),
            table2_frame(campaign.table2_plan(), ledger),
            campaign.policy_tasks("table2"),
            policy_only=True,
        )
    )
    t3 = table3_frame(campaign.table3_policy_plan(), ledger)
    ratios = [r for r in campaign.TABLE3_POLICY_RATIOS if r in t3.columns]
    measured = bool(ratios) and bool(t3[ratios].notna().any().any())
    out.append(
        Section(
            "table3",
            "Table III: the lambda_1 : lambda_2 ratio, policy success (%)",
            "Means over each group's tasks; empty where a task of the group has no evaluation yet.",
            _policy_command("table3", f" --ratios {' '.join(campaign.TABLE3_POLICY_RATIOS)}"),
            t3,
            campaign.policy_tasks("table3"),
            policy_only=True,
            figures=_draw(img, "table3.png", lambda path: plot_table3(t3, path)) if measured else [],
        )
    )
    for reading in campaign.READINGS:
        frame = table3_generation_frame(campaign.table3_generation_plan(reading), ledger)
        title = f"Table III, generation side, eq. 1 read {reading}"
        out.append(
            Section(
                f"table3_generation_{reading}",
                title,
                f"{campaign.GENERATION_ATTEMPTS} attempts per cell (seed 0); Fisher's p against 1:1.",
                f"atg table3 --attempts {campaign.GENERATION_ATTEMPTS} --manip-penalty {reading}",
                frame,
                task_names(),
                figures=_draw(img, f"table3_generation_{reading}.png", partial(plot_table3_generation, frame, title))
                if len(frame)
                else [],
            )
        )
    for name, plan, title, command in (
        (
            "ablation",
            campaign.ablation_policy_plan(),
            "Selection x pipeline, policy cells",
            _policy_command("ablation"),
        ),
        (
            "ablation_generation",
            campaign.ablation_generation_plan(),
            f"Selection x pipeline, generation side ({campaign.GENERATION_ATTEMPTS} attempts per cell)",
            f"atg ablation --attempts {campaign.GENERATION_ATTEMPTS}",
        ),
        (
            "selection_study",
            campaign.selection_study_plan(),
            "When selection matters: selection x pipeline from paper-style source demos in the wide layout "
            f"range ({campaign.GENERATION_ATTEMPTS} attempts per cell)",
            "python scripts/campaign/generation_side.py --part selection",
        ),
        (
            "selection_study_stop",
            campaign.selection_study_plan(protective_stop=True),
            "When selection matters, in a twin that stops near a singularity (protective stop below "
            f"{campaign.PROTECTIVE_STOP:g} of P_max): selection x pipeline from paper-style source demos in the "
            f"wide layout range ({campaign.GENERATION_ATTEMPTS} attempts per cell)",
            "python scripts/campaign/generation_side.py --part selection-stop",
        ),
    ):
        frame, smooth = ablation_frame(plan, ledger)
        note = "Selection effect: weighted - random, same pipeline; pipeline effect: ours - MimicGen's, same selection."
        if name == "ablation_generation":
            default_twin = frame  # the selection studies' cells stand beside these
        if name.startswith("selection_study"):
            frame = beside_default_twin(frame, default_twin)
            note += " The default_twin columns: the same cell from the default demos and layouts."
        figures = _draw(img, f"{name}_smoothness.png", partial(plot_smoothness, smooth)) if len(frame) else []
        tasks = dict(
            ablation=campaign.policy_tasks("ablation"),
            selection_study=campaign.SELECTION_STUDY_TASKS,
            selection_study_stop=campaign.SELECTION_STUDY_TASKS,
        ).get(name, task_names())
        out.append(Section(name, title, note, command, frame, tasks, figures=figures))
    note = (
        "Policy success (success_once) pooled over seeds and episodes (Wilson 95 % interval) and success_at_end; "
        "the differences of both from '{}' on the same task with two-sided p (hierarchical bootstrap, 10 000 "
        "resamples: 0 means below 1e-4); and the data's generation success, smoothness and mean demo length."
    )
    for name, title, baseline, plan, tasks in (
        (
            "trainability",
            "What makes generated data trainable: one policy per data source",
            campaign.TRAINABILITY_BASELINE,
            campaign.trainability_plan(),
            campaign.TRAINABILITY_TASKS,
        ),
        *(
            (
                campaign.LEVER_TABLES[preset],
                f"Levers of the `{preset}` policy recipe, each on the task where it should matter",
                campaign.LEVER_BASELINE,
                campaign.lever_plan(preset),
                sorted({task for lever in levers.values() for task in lever.tasks}),
            )
            for preset, levers in campaign.LEVERS.items()
        ),
    ):
        frame = comparison_frame(plan, ledger, baseline)
        command = f"python scripts/campaign/policy_comparisons.py {name}"
        out.append(Section(name, title, note.format(baseline), command, frame, tasks, policy_only=True))
    f5 = fig5_frame(campaign.fig5_plan(), ledger)
    out.append(
        Section(
            "fig5",
            "Fig. 5: policy success against dataset size; generated against expert demos",
            "Each policy trains on the first N episodes of one dataset per task and source.",
            _policy_command("fig5", f" --sizes {' '.join(map(str, campaign.FIG5_SIZES))}"),
            f5,
            campaign.policy_tasks("fig5"),
            policy_only=True,
            figures=_draw(img, "fig5.png", lambda path: plot_fig5(f5, path)) if len(f5) else [],
        )
    )
    return out


def _table1_smoothness(plan, ledger: Path, path: Path) -> bool:
    cells = {(task, method): gen for (task, method), (gen, _) in plan.items() if has_record(gen, ledger)}
    if not cells:
        return False
    values = {key: episode_smoothness(gen, ledger) for key, gen in cells.items()}
    colors = {"autotrialgen": "tab:blue", "mimicgen": "tab:orange"}
    histogram_grid(values, path, "smoothness (deg/s), per generated demo", colors)
    return True


def _failures(plan, ledger: Path, path: Path) -> bool:
    """Failed generation attempts by reason, per task and method."""
    counts = {}
    for (task, method), (gen, _) in plan.items():
        record = find_record(ledger, gen)
        if record is not None:
            counts[task.replace("_", " ") + f"\n{method}"] = Counter(
                o["reason"].split(":")[0] for o in record["outcomes"] if not o["success"]
            )
    if not counts:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    reasons = sorted({r for c in counts.values() for r in c})
    fig, ax = plt.subplots(figsize=(max(6, 1.8 * len(counts)), 3.8))
    bottom = np.zeros(len(counts))
    for reason in reasons:
        values = np.array([c.get(reason, 0) for c in counts.values()], dtype=float)
        ax.bar(list(counts), values, bottom=bottom, label=reason)
        bottom += values
    ax.set_ylabel("failed attempts")
    ax.set_title("Table I generation: failed attempts by reason", fontsize=9)
    ax.tick_params(axis="x", labelsize=7)
    if reasons:
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)
    return True


def learning_curves(cache: Path, img: Path) -> list[str]:
    """One loss curve per training job in the local cache (its TensorBoard log), if it has any."""
    runs = sorted(Path(cache).glob("train/*/events.out.tfevents.*"))
    if not runs:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    fig, ax = plt.subplots(figsize=(7, 4))
    for events in runs:
        acc = EventAccumulator(str(events.parent))
        acc.Reload()
        if "train/loss" in acc.Tags().get("scalars", []):
            points = acc.Scalars("train/loss")
            ax.plot([p.step for p in points], [p.value for p in points], lw=0.8, label=events.parent.name)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("training loss")
    ax.legend(fontsize=6)
    fig.tight_layout()
    save_figure(fig, img / "learning_curves.png")
    return ["learning_curves.png"]


def _copy(files: list[Path], into: Path) -> list[str]:
    """Copy ``files`` beside the page (flattened, parents in the name); returns their page paths."""
    into.mkdir(parents=True, exist_ok=True)
    out = []
    for f in files:
        name = "_".join(f.parts[-3:])
        shutil.copyfile(f, into / name)
        out.append(f"{into.name}/{name}")
    return out


def write_report(cfg: ReportConfig) -> Path:
    """Build the page into ``cfg.out``; returns the path of index.html."""
    out = Path(cfg.out)
    parts = sections(Path(cfg.ledger), out / "img")
    docs = Path(cfg.docs)
    figures = {
        "Learning curves (local cache)": [f"img/{f}" for f in learning_curves(Path(cfg.cache), out / "img")],
        "Figures committed in docs/": _copy(sorted(docs.glob("img/**/*.png")), out / "media"),
    }
    videos = _copy(sorted(docs.glob("**/*.mp4")), out / "media") + _copy(
        sorted(Path(cfg.cache).glob("evaluate/*/**/*.mp4")), out / "media"
    )
    records_href = os.path.relpath(Path(cfg.ledger).resolve(), out.resolve())
    text = page_html(parts, figures, videos, records_href, len(all_records(cfg.ledger)))
    write_text(out / "index.html", text)
    return out / "index.html"


def section_markdown(section: Section) -> str:
    """One table as a docs page: title, note, the command that reproduces it, the table (or that no
    records exist yet) and the records it stands on."""
    lines = [f"# {section.title}", "", section.note, "", f"Reproduce: `{section.command_for(section.tasks)}`", ""]
    if not section.recorded:
        return "\n".join(lines + ["No records yet.", ""])
    lines += [markdown_table(section.frame), ""]
    records = dict.fromkeys(r for cell in section.frame.records.dropna() for r in cell.split())
    lines += ["Records (in `results/ledger/`): " + ", ".join(f"`{r}`" for r in records), ""]
    return "\n".join(lines)


def write_docs_tables(ledger: Path, out: Path) -> list[Path]:
    """Every table of the campaign as ``out/<name>.md``, from the records in ``ledger``, atomically."""
    written = []
    for section in sections(ledger):
        path = out / f"{section.name}.md"
        write_text(path, section_markdown(section))
        written.append(path)
    return written
