"""The ``atg`` command: one subcommand per pipeline step (see docs/architecture.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _envs(args: argparse.Namespace) -> int:
    """List the registered ATG environments."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    import atg_maniskill  # noqa: F401  (registers the envs)

    for env_id, spec in sorted(REGISTERED_ENVS.items()):
        if env_id.startswith("ATG-"):
            doc = (spec.cls.__doc__ or "").strip().splitlines()
            print(f"{env_id:32s} {doc[0].replace('**Task Description:**', '').strip() if doc else ''}")
    return 0


def _check(args: argparse.Namespace) -> int:
    """Check that SAPIEN finds a render device and an env steps."""
    import gymnasium as gym
    import sapien

    import atg_maniskill  # noqa: F401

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


def _demos(args: argparse.Namespace) -> int:
    """Record expert demonstrations: the task's source demos, or --num re-targeted ones."""
    from atg_maniskill.demos.collect import collect_retargeted, collect_source

    if args.num is None:
        out = Path(args.out or f"runs/{args.task}/source")
        episodes = collect_source(args.task, out, args.style, args.seed)
        print(f"wrote {len(episodes)} source demos to {out}")
        return 0
    out = Path(args.out or f"runs/{args.task}/expert-n{args.num}-s{args.seed}")
    episodes, failures = collect_retargeted(args.task, args.num, args.seed, out, randomize_dynamics=args.dynamics)
    attempts = len(episodes) + sum(failures.values())
    print(f"wrote {len(episodes)} expert demos to {out} ({attempts} attempts; failures: {failures or 'none'})")
    return 0 if len(episodes) == args.num else 1


def _import_demos(args: argparse.Namespace) -> int:
    """Import real-robot teleoperation logs (NPZ/CSV) by replaying them in the twin."""
    from atg_maniskill.demos.teleop_log import import_logs
    from atg_maniskill.envs.spec import load_spec

    out = Path(args.out or f"runs/{args.task}/imported")
    for report in import_logs([Path(f) for f in args.files], load_spec(args.task), out):
        print(
            f"{report['file']}: {report['steps']} steps, success={report['success']}, drift from the log "
            f"max {report['max_mm']:.1f} mm / {report['max_deg']:.1f} deg, mean {report['mean_mm']:.1f} mm"
        )
    print(f"wrote {len(args.files)} imported demos to {out}")
    return 0


def _decompose(args: argparse.Namespace) -> int:
    """Decompose the source demos into subtask discriminators and an object-centric skill library."""
    from atg_maniskill.decompose.pipeline import VLMConfig, decompose
    from atg_maniskill.envs.spec import load_spec

    spec = load_spec(args.task)
    source = Path(args.source or f"runs/{args.task}/source")
    out = Path(args.out or f"runs/{args.task}/skills")
    vlm = None
    if args.backend == "vlm":
        if not (args.vlm_url and args.vlm_model):
            raise ValueError("--backend vlm needs --vlm-url and --vlm-model")
        vlm = VLMConfig(args.vlm_url, args.vlm_model, args.vlm_timeout, fallback=not args.no_fallback)
    result = decompose(spec, source, out, args.backend, vlm)
    if result["note"]:
        print(f"note: {result['note']}", file=sys.stderr)
    ends = "; ".join(str(s["subtask_ends"]) for s in result["segmentation"])
    print(
        f"{args.task}: {result['backend']} discriminators segment {result['demos']} demos (ends {ends}); "
        f"{result['skills']} skills written to {out}"
    )
    return 0


def _export(args: argparse.Namespace) -> int:
    """Export a dataset for another library's loaders (robomimic's HDF5 layout)."""
    from atg_maniskill.demos.export import export_dataset

    path = export_dataset(Path(args.dataset), args.to, Path(args.out))
    print(f"wrote {path}")
    return 0


def _convert_checkpoint(args: argparse.Namespace) -> int:
    """Convert an earlier version's pickle checkpoint (policy.pt) to safetensors + JSON."""
    from atg_maniskill.policy.checkpoint import convert_legacy_checkpoint

    print(f"wrote {convert_legacy_checkpoint(Path(args.checkpoint), args.trust)}")
    return 0


def _replay(argv: list[str]) -> int:
    """ManiSkill's replay tool with our envs registered, every flag passed through; with --save-traj,
    each saved trajectory is checked against its source episode."""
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


def _generate(argv: list[str]) -> int:
    """Generate demonstrations by trial and error from the skill library (see `atg generate --help`)."""
    import tyro

    from atg_maniskill.generate.runner import GenerateConfig, default_out, generate
    from atg_maniskill.stats import rate_text

    cfg = tyro.cli(GenerateConfig, args=argv, prog="atg generate")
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


def _train(argv: list[str]) -> int:
    """Train a Diffusion Policy on a dataset (see `atg train --help`)."""
    import tyro

    from atg_maniskill.policy.train import TrainConfig, train

    summary = train(tyro.cli(TrainConfig, args=argv, prog="atg train"))
    print(
        f"trained on {summary['episodes']} demos ({summary['samples']} windows) in {summary['train_s']:.0f} s; "
        f"loss {summary['loss_first']:.3f} -> {summary['loss_last']:.4f}"
    )
    return 0


def _evaluate(argv: list[str]) -> int:
    """Roll a trained policy out in its task (see `atg evaluate --help`)."""
    import tyro

    from atg_maniskill.policy.rollout import EvaluateConfig, evaluate
    from atg_maniskill.stats import rate_text

    report = evaluate(tyro.cli(EvaluateConfig, args=argv, prog="atg evaluate"))
    n = report["episodes"]
    print(
        f"{report['task']}: success_once {rate_text(round(report['success_once'] * n), n)}, success_at_end "
        f"{rate_text(round(report['success_at_end'] * n), n)} (95 % Wilson intervals)"
        + (f" ({report['crashed']} crashed the simulator, counted as failures)" if report["crashed"] else "")
    )
    return 0


def _open_loop(argv: list[str]) -> int:
    """Compare a policy's predicted action chunks with a dataset's, no simulation (see `atg open-loop --help`)."""
    import tyro

    from atg_maniskill.policy.diagnose import OpenLoopConfig, open_loop_error

    r = open_loop_error(tyro.cli(OpenLoopConfig, args=argv, prog="atg open-loop"))
    print(
        f"{r['windows']} windows of {r['episodes']} episodes: first action off by "
        f"{100 * r['first_action']['position_m']['mean']:.2f} cm / {r['first_action']['rotation_deg']['mean']:.1f} deg "
        f"(mean), whole chunk {100 * r['chunk']['position_m']['mean']:.2f} cm; the draws' mean "
        f"{100 * r['mean_of_draws_chunk']['position_m']['mean']:.2f} cm, spread between draws "
        f"{100 * r['draw_spread_m']['mean']:.2f} cm"
    )
    return 0


def _selection_report(argv: list[str]) -> int:
    """Recompute a weighted run's choices offline at every Table III ratio, both readings of eq. 1."""
    import tyro

    from atg_maniskill.generate.selection_report import SelectionReportConfig, run_selection_report

    cfg = tyro.cli(SelectionReportConfig, args=argv, prog="atg selection-report")
    run_selection_report(cfg)
    out = cfg.out or cfg.run
    print((out / "selection_report.md").read_text(), end="")
    print("written to " + ", ".join(str(p) for p in sorted(out.glob("selection_report.*"))))
    return 0


def _harness(name: str, argv: list[str]) -> int:
    """One table or figure: its config from the flags, its jobs run, then the table printed and the files named."""
    import importlib

    import tyro

    module = importlib.import_module(f"atg_maniskill.harness.{name}")
    cfg = tyro.cli(getattr(module, f"{name.capitalize()}Config"), args=argv, prog=f"atg {name}")
    getattr(module, f"run_{name}")(cfg)
    print((cfg.out / f"{name}.md").read_text(), end="")
    print("written to " + ", ".join(str(p) for p in sorted(cfg.out.glob(f"{name}.*"))))
    return 0


HARNESS_COMMANDS = {
    "table1": "Reproduce Table I: policy, generation and smoothness for the mimicgen vs autotrialgen methods.",
    "table2": "Table II as a simulation proxy: Table I's policies in a held-out twin (dynamics, pose noise).",
    "table3": "Reproduce Table III: the lambda_1 : lambda_2 ablation of weighted selection.",
    "fig5": "Fig. 5: policy success against data scale, generated vs expert demos.",
    "ablation": "Selection {random, weighted} x pipeline {MimicGen's, ours}: which part of the gain comes from which.",
}


TYPED_COMMANDS = {
    "generate": _generate,
    "train": _train,
    "evaluate": _evaluate,
    "open-loop": _open_loop,
    "selection-report": _selection_report,
}
"""Subcommands with typed dataclass configs: tyro parses their flags."""


def build_parser() -> argparse.ArgumentParser:
    from atg_maniskill.demos.export import EXPORT_FORMATS

    parser = argparse.ArgumentParser(prog="atg", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("envs", help=_envs.__doc__).set_defaults(func=_envs)
    sub.add_parser("check", help=_check.__doc__).set_defaults(func=_check)
    demos = sub.add_parser("demos", help=_demos.__doc__)
    demos.add_argument("task", help="task name (a file stem in tasks/)")
    demos.add_argument("--out", help="output folder (default runs/<task>/source, or runs/<task>/expert-n<N>-s<S>)")
    demos.add_argument("--num", type=int, help="re-target the expert to N random layouts instead")
    demos.add_argument(
        "--seed", type=int, default=0, help="first seed of the random layouts, or of the teleop style's draws"
    )
    demos.add_argument(
        "--style",
        choices=["scripted", "teleop"],
        default="scripted",
        help="source demos: scripted (min-jerk moves), or teleop (uneven speed, hesitations, 1 mm "
        "tremor, approaches from different sides; docs/architecture.md)",
    )
    demos.add_argument("--dynamics", action="store_true", help="randomize friction and mass per episode")
    demos.set_defaults(func=_demos)
    imp = sub.add_parser("import-demos", help=_import_demos.__doc__)
    imp.add_argument("files", nargs="+", help="teleoperation logs (.npz or .csv; format in docs/teleop_logs.md)")
    imp.add_argument("--task", required=True, help="task name (a file stem in tasks/)")
    imp.add_argument("--out", help="output folder (default runs/<task>/imported)")
    imp.set_defaults(func=_import_demos)
    dec = sub.add_parser("decompose", help=_decompose.__doc__)
    dec.add_argument("task", help="task name (a file stem in tasks/)")
    dec.add_argument(
        "--backend",
        choices=["synth", "vlm"],
        default="synth",
        help="synth: write discriminators from the demos offline; vlm: ask a VLM endpoint",
    )
    dec.add_argument("--source", help="source demos folder (default runs/<task>/source)")
    dec.add_argument("--out", help="output folder (default runs/<task>/skills)")
    dec.add_argument("--vlm-url", help="OpenAI-compatible base URL (…/v1); the key is read from ATG_VLM_API_KEY")
    dec.add_argument("--vlm-model", help="model name sent to the endpoint")
    dec.add_argument(
        "--vlm-timeout",
        type=float,
        default=120.0,
        help="seconds the whole exchange with the endpoint may take (one deadline)",
    )
    dec.add_argument("--no-fallback", action="store_true", help="fail instead of falling back to synth")
    dec.set_defaults(func=_decompose)
    exp = sub.add_parser("export", help=_export.__doc__)
    exp.add_argument(
        "dataset", help="dataset folder (trajectory.h5 + trajectory.json from atg demos, generate or import-demos)"
    )
    exp.add_argument(
        "--to",
        choices=EXPORT_FORMATS,
        required=True,
        help="robomimic: data/demo_<i> with obs, next_obs, actions, rewards, dones (docs/envs.md)",
    )
    exp.add_argument("--out", required=True, help="output folder (gets dataset.hdf5)")
    exp.set_defaults(func=_export)
    conv = sub.add_parser("convert-checkpoint", help=_convert_checkpoint.__doc__)
    conv.add_argument("checkpoint", help="checkpoint folder holding policy.pt")
    conv.add_argument(
        "--trust",
        action="store_true",
        help="you trust where the file came from (it is read with torch's restricted unpickler even so)",
    )
    conv.set_defaults(func=_convert_checkpoint)
    sub.add_parser("replay", help=_replay.__doc__ + " (see `atg replay --help`)", add_help=False)
    for name, run in TYPED_COMMANDS.items():
        sub.add_parser(name, help=run.__doc__, add_help=False)
    for name, about in HARNESS_COMMANDS.items():
        sub.add_parser(name, help=about, add_help=False)
    return parser


EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT, as shells report it)."""
RESUME_HINTS = {
    "generate": "every attempt committed so far is kept: run the same command again to resume",
    "train": "run the same command again with --resume to go on from the last training state",
    "evaluate": "episodes finished so far are kept: run the same command again to resume",
}


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. A bad input file is one line on stderr and exit status 2
    (``inputs.EXIT_BAD_INPUT``); any other known failure is one line and status 1."""
    from atg_maniskill.decompose.pipeline import DecompositionError
    from atg_maniskill.demos.collect import DemoError
    from atg_maniskill.demos.replay import ReplayMismatchError
    from atg_maniskill.harness.jobs import JobError
    from atg_maniskill.inputs import EXIT_BAD_INPUT, InputError
    from atg_maniskill.process_pool import WorkerStartError

    argv = sys.argv[1:] if argv is None else argv
    command = argv[0] if argv else ""
    try:
        if argv[:1] == ["replay"]:  # ManiSkill's own parser takes every flag after it
            return _replay(argv[1:])
        if argv[:1] and argv[0] in TYPED_COMMANDS:
            return TYPED_COMMANDS[argv[0]](argv[1:])
        if argv[:1] and argv[0] in HARNESS_COMMANDS:
            return _harness(argv[0], argv[1:])
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (InputError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (DemoError, DecompositionError, WorkerStartError, JobError, ReplayMismatchError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\ninterrupted; {RESUME_HINTS.get(command, 'nothing was left half-written')}", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
