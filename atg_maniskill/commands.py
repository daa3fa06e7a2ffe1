"""What each ``atg`` subcommand does and prints: one function per command, taking its parsed config
and returning the exit status (``cli.py`` registers them). Heavy modules are imported inside each
function, so that importing this module costs nothing."""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from atg_maniskill.decompose.config import DecomposeConfig
from atg_maniskill.demos.config import DemosConfig, ExportConfig, ImportDemosConfig
from atg_maniskill.generate.config import GenerateConfig, SelectionReportConfig
from atg_maniskill.harness.config import LedgerMergeConfig, ReportConfig
from atg_maniskill.policy.config import ConvertCheckpointConfig, EvaluateConfig, OpenLoopConfig, TrainConfig


@dataclass
class EnvsConfig:
    """List the registered ATG environments."""


@dataclass
class CheckConfig:
    """Check that SAPIEN finds a render device and an env steps."""


def envs(cfg: EnvsConfig) -> int:
    from mani_skill.utils.registration import REGISTERED_ENVS

    from atg_maniskill import load_envs

    load_envs()
    for env_id, spec in sorted(REGISTERED_ENVS.items()):
        if env_id.startswith("ATG-"):
            doc = (spec.cls.__doc__ or "").strip().splitlines()
            print(f"{env_id:32s} {doc[0].replace('**Task Description:**', '').strip() if doc else ''}")
    return 0


def check(cfg: CheckConfig) -> int:
    import gymnasium as gym
    import sapien

    summary = sapien.render.get_device_summary()
    if "Supported: 1" not in summary:
        print("error: SAPIEN finds no supported Vulkan device; run `make install`", file=sys.stderr)
        return 1
    env = gym.make("ATG-EmptyTable-v1")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
    print("ok: render device found and ATG-EmptyTable-v1 steps")
    return 0


def demos(cfg: DemosConfig) -> int:
    from atg_maniskill.demos.collect import collect_retargeted, collect_source

    if cfg.num is None:
        out = Path(cfg.out or f"runs/{cfg.task}/source")
        episodes = collect_source(cfg.task, out, cfg.style, cfg.seed)
        print(f"wrote {len(episodes)} source demos to {out}")
        return 0
    out = Path(cfg.out or f"runs/{cfg.task}/expert-n{cfg.num}-s{cfg.seed}")
    episodes, failures = collect_retargeted(cfg.task, cfg.num, cfg.seed, out, randomize_dynamics=cfg.dynamics)
    attempts = len(episodes) + sum(failures.values())
    print(f"wrote {len(episodes)} expert demos to {out} ({attempts} attempts; failures: {failures or 'none'})")
    return 0 if len(episodes) == cfg.num else 1


def import_demos(cfg: ImportDemosConfig) -> int:
    from atg_maniskill.demos.teleop_log import import_logs
    from atg_maniskill.envs.spec import load_spec

    out = Path(cfg.out or f"runs/{cfg.task}/imported")
    for report in import_logs(list(cfg.files), load_spec(cfg.task), out):
        print(
            f"{report['file']}: {report['steps']} steps, success={report['success']}, drift from the log "
            f"max {report['max_mm']:.1f} mm / {report['max_deg']:.1f} deg, mean {report['mean_mm']:.1f} mm"
        )
    print(f"wrote {len(cfg.files)} imported demos to {out}")
    return 0


def decompose(cfg: DecomposeConfig) -> int:
    from atg_maniskill.decompose.pipeline import VLMConfig, decompose
    from atg_maniskill.envs.spec import load_spec

    spec = load_spec(cfg.task)
    source = Path(cfg.source or f"runs/{cfg.task}/source")
    out = Path(cfg.out or f"runs/{cfg.task}/skills")
    vlm = None
    if cfg.backend == "vlm":
        if not (cfg.vlm_url and cfg.vlm_model):
            raise ValueError("--backend vlm needs --vlm-url and --vlm-model")
        vlm = VLMConfig(cfg.vlm_url, cfg.vlm_model, cfg.vlm_timeout, fallback=cfg.fallback)
    result = decompose(spec, source, out, cfg.backend, vlm)
    if result["note"]:
        print(f"note: {result['note']}", file=sys.stderr)
    ends = "; ".join(str(s["subtask_ends"]) for s in result["segmentation"])
    print(
        f"{cfg.task}: {result['backend']} discriminators segment {result['demos']} demos (ends {ends}); "
        f"{result['skills']} skills written to {out}"
    )
    return 0


def export(cfg: ExportConfig) -> int:
    from atg_maniskill.demos.export import export_dataset

    print(f"wrote {export_dataset(cfg.dataset, cfg.to, cfg.out, video=cfg.video, camera=cfg.camera)}")
    return 0


def convert_checkpoint(cfg: ConvertCheckpointConfig) -> int:
    from atg_maniskill.policy.checkpoint import convert_legacy_checkpoint

    print(f"wrote {convert_legacy_checkpoint(cfg.checkpoint, cfg.trust)}")
    return 0


def generate(cfg: GenerateConfig) -> int:
    from atg_maniskill.generate.runner import default_out, generate
    from atg_maniskill.stats import rate_text

    stats = generate(cfg)
    failures = ", ".join(f"{k} {v}" for k, v in stats["failures"].items()) or "none"
    smooth = "n/a" if stats["smoothness_deg_s"] is None else f"{stats['smoothness_deg_s']:.1f} deg/s"
    print(
        f"{cfg.task} {stats['method']} ({stats['strategy']}): "
        f"{stats['successes']}/{stats['attempts']} attempts succeeded "
        f"({rate_text(stats['successes'], stats['attempts'])}); failures: {failures}; smoothness {smooth}; "
        f"written to {cfg.out or default_out(cfg, stats['strategy'])}"
    )
    return 0 if stats["successes"] >= cfg.num else 1


def train(cfg: TrainConfig) -> int:
    from atg_maniskill.policy.train import train

    summary = train(cfg)
    print(
        f"trained on {summary['episodes']} demos ({summary['samples']} windows) in {summary['train_s']:.0f} s; "
        f"loss {summary['loss_first']:.3f} -> {summary['loss_last']:.4f}"
    )
    return 0


def evaluate(cfg: EvaluateConfig) -> int:
    from atg_maniskill.policy.rollout import evaluate
    from atg_maniskill.stats import rate_text

    report = evaluate(cfg)
    n = report["episodes"]
    print(
        f"{report['task']}: success_once {rate_text(round(report['success_once'] * n), n)}, success_at_end "
        f"{rate_text(round(report['success_at_end'] * n), n)} (95 % Wilson intervals)"
        + (f" ({report['crashed']} crashed the simulator, counted as failures)" if report["crashed"] else "")
    )
    return 0


def open_loop(cfg: OpenLoopConfig) -> int:
    from atg_maniskill.policy.diagnose import open_loop_error

    r = open_loop_error(cfg)
    print(
        f"{r['windows']} windows of {r['episodes']} episodes: first action off by "
        f"{100 * r['first_action']['position_m']['mean']:.2f} cm / {r['first_action']['rotation_deg']['mean']:.1f} deg "
        f"(mean), whole chunk {100 * r['chunk']['position_m']['mean']:.2f} cm; the draws' mean "
        f"{100 * r['mean_of_draws_chunk']['position_m']['mean']:.2f} cm, spread between draws "
        f"{100 * r['draw_spread_m']['mean']:.2f} cm"
    )
    return 0


def _printed(name: str, out: Path) -> int:
    """Print the markdown table ``name``.md written into ``out`` and name every file written beside it."""
    print((out / f"{name}.md").read_text(), end="")
    print("written to " + ", ".join(str(p) for p in sorted(out.glob(f"{name}.*"))))
    return 0


def selection_report(cfg: SelectionReportConfig) -> int:
    from atg_maniskill.generate.selection_report import run_selection_report

    run_selection_report(cfg)
    return _printed("selection_report", cfg.out or cfg.run)


def harness(name: str, module: str) -> Callable[[Any], int]:
    """A table or figure: ``module``'s ``run_<name>`` plans and runs its jobs and writes ``name``.md and
    its other files into ``cfg.out``, which are then printed and named; with ``--dry-run``, its
    ``<name>_jobs`` plan is priced instead (``harness.estimate``) and nothing runs."""

    def run(cfg: Any) -> int:
        import importlib

        table = importlib.import_module(module)
        if cfg.dry_run:
            from atg_maniskill.harness.estimate import describe_plan
            from atg_maniskill.harness.jobs import plan_jobs

            jobs = plan_jobs(getattr(table, f"{name}_jobs")(cfg))
            print(describe_plan(jobs, cfg.cache, cfg.ledger, f"atg {name} --preset {cfg.preset}"))
            print("nothing ran (--dry-run)")
            return 0
        getattr(table, f"run_{name}")(cfg)
        return _printed(name, cfg.out)

    return run


def ledger(cfg: Any) -> int:
    """Merge other machines' ledgers into this one, or verify a sample of records by rerunning them."""
    if isinstance(cfg, LedgerMergeConfig):
        from atg_maniskill.harness.ledger import merge

        report = merge(cfg.ledger, list(cfg.sources))
        for line in report["conflicts"]:
            print(f"conflict: {line}", file=sys.stderr)
        print(
            f"{cfg.ledger}: {len(report['added'])} records added, {len(report['same'])} already there and equal, "
            f"{len(report['conflicts'])} conflicts (not written)"
        )
        return 1 if report["conflicts"] else 0
    from atg_maniskill.harness.ledger import ALIKE_REL
    from atg_maniskill.harness.verify import verify

    report = verify(cfg)
    for name in report["picks"]:
        print(f"{name}: recorded cost {report['cost_s'][name]:.0f} s, inputs included")
    for name, diff in report["checked"].items():
        against = " (held against its rebuild filed for this environment)" if name in report["against_rebuilt"] else ""
        if not diff:
            print(f"same: {name}{against}")
            continue
        where = report["elsewhere"].get(name)
        place = f"in another environment ({'; '.join(where)})" if where else "in this same environment"
        if name in report["alike"]:
            print(
                f"ALIKE: {name}{against} {place}: every outcome the same, numbers within "
                f"{ALIKE_REL:.0%} (largest relative difference {report['alike'][name]:.1e}): " + "; ".join(diff)
            )
            continue
        print(f"DIFFERENT: {name}{against} {place}: {'; '.join(diff)}")
    alike = [n for n in report["failed"] if not report["elsewhere"].get(n)]
    scope = "within the budget and measured here" if cfg.made_here else "within the budget"
    print(
        f"{len(report['checked'])} records rerun from {len(report['picks'])} picks among {report['within_budget']} "
        f"of {report['records']} {scope}; {len(report['failed'])} differ, {len(alike)} of them in the "
        f"same environment as their record; {len(report['alike'])} more are alike (every outcome the same, "
        "numbers within " + f"{ALIKE_REL:.0%}), in another environment"
    )
    return 1 if report["failed"] else 0


def report(cfg: ReportConfig) -> int:
    from atg_maniskill.harness.results_page import write_docs_tables, write_report

    if cfg.tables_to is not None:
        print(f"{len(write_docs_tables(cfg.ledger, cfg.tables_to))} tables written to {cfg.tables_to}")
    else:
        print(f"written to {write_report(cfg)}")
    return 0


def replay(argv: list[str]) -> int:
    """``atg replay``: ManiSkill's own parser takes every flag after it."""
    from atg_maniskill.demos.replay import replay

    report = replay(argv)
    if report is not None:
        failed = [e["episode_id"] for e in report["episodes"] if not e["success"]]
        print(
            f"{report['output']}: {report['saved']}/{report['replayed']} episodes replayed to success and saved, "
            f"each checked against its source; not replayed: {failed or 'none'}; per episode in "
            f"{Path(report['output']).with_suffix('.replay.json')}"
        )
    return 0
