"""The atg command: one subcommand per pipeline step (see docs/architecture.md).

Every subcommand is a typed dataclass config parsed by tyro, registered by name in ``COMMANDS`` with
the function that runs it. The configs live in light ``config.py`` modules, so ``atg --help`` and
``atg CMD --help`` load neither torch nor the simulator; a command imports what it needs when it runs.
The one exception is ``atg replay``, which hands every flag to ManiSkill's own replay tool.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from atg_maniskill.decompose.config import DecomposeConfig
from atg_maniskill.demos.config import DemosConfig, ExportConfig, ImportDemosConfig
from atg_maniskill.generate.config import GenerateConfig, SelectionReportConfig
from atg_maniskill.harness.config import AblationConfig, Fig5Config, Table1Config, Table2Config, Table3Config
from atg_maniskill.policy.config import ConvertCheckpointConfig, EvaluateConfig, OpenLoopConfig, TrainConfig


@dataclass
class EnvsConfig:
    """List the registered ATG environments."""


@dataclass
class CheckConfig:
    """Check that SAPIEN finds a render device and an env steps."""


def _envs(cfg: EnvsConfig) -> int:
    from mani_skill.utils.registration import REGISTERED_ENVS

    from atg_maniskill import load_envs

    load_envs()
    for env_id, spec in sorted(REGISTERED_ENVS.items()):
        if env_id.startswith("ATG-"):
            doc = (spec.cls.__doc__ or "").strip().splitlines()
            print(f"{env_id:32s} {doc[0].replace('**Task Description:**', '').strip() if doc else ''}")
    return 0


def _check(cfg: CheckConfig) -> int:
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


def _demos(cfg: DemosConfig) -> int:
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


def _import_demos(cfg: ImportDemosConfig) -> int:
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


def _decompose(cfg: DecomposeConfig) -> int:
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


def _export(cfg: ExportConfig) -> int:
    from atg_maniskill.demos.export import export_dataset

    print(f"wrote {export_dataset(cfg.dataset, cfg.to, cfg.out)}")
    return 0


def _convert_checkpoint(cfg: ConvertCheckpointConfig) -> int:
    from atg_maniskill.policy.checkpoint import convert_legacy_checkpoint

    print(f"wrote {convert_legacy_checkpoint(cfg.checkpoint, cfg.trust)}")
    return 0


def _generate(cfg: GenerateConfig) -> int:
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


def _train(cfg: TrainConfig) -> int:
    from atg_maniskill.policy.train import train

    summary = train(cfg)
    print(
        f"trained on {summary['episodes']} demos ({summary['samples']} windows) in {summary['train_s']:.0f} s; "
        f"loss {summary['loss_first']:.3f} -> {summary['loss_last']:.4f}"
    )
    return 0


def _evaluate(cfg: EvaluateConfig) -> int:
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


def _open_loop(cfg: OpenLoopConfig) -> int:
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


def _selection_report(cfg: SelectionReportConfig) -> int:
    from atg_maniskill.generate.selection_report import run_selection_report

    run_selection_report(cfg)
    return _printed("selection_report", cfg.out or cfg.run)


def _harness(name: str, runner: str) -> Callable[[Any], int]:
    """A table or figure: ``runner`` (``module:function``) plans and runs its jobs and writes
    ``name``.md and its other files into ``cfg.out``, which are then printed and named."""

    def run(cfg: Any) -> int:
        import importlib

        module, function = runner.split(":")
        getattr(importlib.import_module(module), function)(cfg)
        return _printed(name, cfg.out)

    return run


COMMANDS: dict[str, tuple[type, Callable[[Any], int]]] = {
    "envs": (EnvsConfig, _envs),
    "check": (CheckConfig, _check),
    "demos": (DemosConfig, _demos),
    "import-demos": (ImportDemosConfig, _import_demos),
    "decompose": (DecomposeConfig, _decompose),
    "generate": (GenerateConfig, _generate),
    "selection-report": (SelectionReportConfig, _selection_report),
    "export": (ExportConfig, _export),
    "train": (TrainConfig, _train),
    "evaluate": (EvaluateConfig, _evaluate),
    "open-loop": (OpenLoopConfig, _open_loop),
    "convert-checkpoint": (ConvertCheckpointConfig, _convert_checkpoint),
    "table1": (Table1Config, _harness("table1", "atg_maniskill.harness.table1:run_table1")),
    "table2": (Table2Config, _harness("table2", "atg_maniskill.harness.table2:run_table2")),
    "table3": (Table3Config, _harness("table3", "atg_maniskill.harness.table3:run_table3")),
    "fig5": (Fig5Config, _harness("fig5", "atg_maniskill.harness.fig5:run_fig5")),
    "ablation": (AblationConfig, _harness("ablation", "atg_maniskill.harness.ablation:run_ablation")),
}
"""Subcommand -> (its typed config, the function that runs it and returns the exit status)."""
REPLAY_HELP = (
    "ManiSkill's replay tool with our envs registered, every flag passed through; with --save-traj, each "
    "saved trajectory is checked against its source episode (see `atg replay --help`)"
)


def _replay(argv: list[str]) -> int:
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


def _summary(config: type) -> str:
    return (config.__doc__ or "").strip().splitlines()[0]


def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = [
        f"  {name:{width}s}  {(config.__doc__ or '').strip().splitlines()[0]}" for name, (config, _) in COMMANDS.items()
    ]
    lines.append(f"  {'replay':{width}s}  {REPLAY_HELP}")
    first = (__doc__ or "").strip().splitlines()[0]
    return f"usage: atg COMMAND [FLAGS]   (atg COMMAND --help: its flags)\n\n{first}\n\ncommands:\n" + "\n".join(lines)


EXIT_USAGE = 2
"""Exit status of a command line that names no known command (as argparse and tyro exit on bad flags)."""
EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT, as shells report it)."""
RESUME_HINTS = {
    "generate": "every attempt committed so far is kept: run the same command again to resume",
    "train": "run the same command again with --resume to go on from the last training state",
    "evaluate": "episodes finished so far are kept: run the same command again to resume",
}


def _dispatch(argv: list[str]) -> int:
    import tyro

    command = argv[0] if argv else ""
    if command in ("", "-h", "--help"):
        print(_usage(), file=sys.stdout if command else sys.stderr)
        return 0 if command else EXIT_USAGE
    if command == "replay":
        return _replay(argv[1:])
    if command not in COMMANDS:
        from atg_maniskill.inputs import nearest

        print(f"{_usage()}\n\nerror: unknown command {command!r}{nearest(command, COMMANDS)}", file=sys.stderr)
        return EXIT_USAGE
    config, run = COMMANDS[command]
    return run(tyro.cli(config, args=argv[1:], prog=f"atg {command}"))


def _known_failures() -> tuple[type[Exception], ...]:
    """The failures that are one line and exit status 1. Imported only once one has happened (the
    module that raised it is loaded by then), so that starting ``atg`` loads none of them."""
    from atg_maniskill.decompose.pipeline import DecompositionError
    from atg_maniskill.demos.collect import DemoError
    from atg_maniskill.demos.replay import ReplayMismatchError
    from atg_maniskill.harness.jobs import JobError
    from atg_maniskill.process_pool import WorkerStartError

    return DemoError, DecompositionError, WorkerStartError, JobError, ReplayMismatchError, ValueError


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. A bad input file is one line on stderr and exit status 2
    (``inputs.EXIT_BAD_INPUT``); any other known failure is one line and status 1."""
    from atg_maniskill.inputs import EXIT_BAD_INPUT, InputError

    argv = sys.argv[1:] if argv is None else argv
    command = argv[0] if argv else ""
    try:
        return _dispatch(argv)
    except (InputError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"\ninterrupted; {RESUME_HINTS.get(command, 'nothing was left half-written')}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:
        if not isinstance(e, _known_failures()):
            raise
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
