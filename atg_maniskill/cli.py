"""The atg command: one subcommand per pipeline step (see docs/architecture.md).

Every subcommand is a typed dataclass config parsed by tyro, registered by name in ``COMMANDS`` with
the function that runs it. The configs live in light ``config.py`` modules, so ``atg --help`` and
``atg CMD --help`` load neither torch nor the simulator; a command imports what it needs when it runs.
The one exception is ``atg replay``, which hands every flag to ManiSkill's own replay tool.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

from atg_maniskill import commands
from atg_maniskill.commands import CheckConfig, EnvsConfig
from atg_maniskill.decompose.config import DecomposeConfig
from atg_maniskill.demos.config import DemosConfig, ExportConfig, ImportDemosConfig
from atg_maniskill.generate.config import GenerateConfig, SelectionReportConfig
from atg_maniskill.harness.config import (
    AblationConfig,
    Fig5Config,
    LedgerConfig,
    ReportConfig,
    Table1Config,
    Table2Config,
    Table3Config,
)
from atg_maniskill.policy.config import ConvertCheckpointConfig, EvaluateConfig, OpenLoopConfig, TrainConfig

COMMANDS: dict[str, tuple[Any, Callable[[Any], int]]] = {
    "envs": (EnvsConfig, commands.envs),
    "check": (CheckConfig, commands.check),
    "demos": (DemosConfig, commands.demos),
    "import-demos": (ImportDemosConfig, commands.import_demos),
    "decompose": (DecomposeConfig, commands.decompose),
    "generate": (GenerateConfig, commands.generate),
    "selection-report": (SelectionReportConfig, commands.selection_report),
    "export": (ExportConfig, commands.export),
    "train": (TrainConfig, commands.train),
    "evaluate": (EvaluateConfig, commands.evaluate),
    "open-loop": (OpenLoopConfig, commands.open_loop),
    "convert-checkpoint": (ConvertCheckpointConfig, commands.convert_checkpoint),
    "table1": (Table1Config, commands.harness("table1", "atg_maniskill.harness.table1")),
    "table2": (Table2Config, commands.harness("table2", "atg_maniskill.harness.table2")),
    "table3": (Table3Config, commands.harness("table3", "atg_maniskill.harness.table3")),
    "fig5": (Fig5Config, commands.harness("fig5", "atg_maniskill.harness.fig5")),
    "ablation": (AblationConfig, commands.harness("ablation", "atg_maniskill.harness.ablation")),
    "ledger": (LedgerConfig, commands.ledger),
    "report": (ReportConfig, commands.report),
}
"""Subcommand -> (its typed config, the function that runs it and returns the exit status)."""
REPLAY_HELP = (
    "ManiSkill's replay tool with our envs registered, every flag passed through; with --save-traj, each "
    "saved trajectory is checked against its source episode (see `atg replay --help`)"
)


def _summary(config: Any, run: Callable[[Any], int]) -> str:
    """The first line of the config's docstring (of the runner's, for a command with subcommands)."""
    doc = config.__doc__ if isinstance(config, type) else run.__doc__
    return (doc or "").strip().splitlines()[0]


def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = [f"  {name:{width}s}  {_summary(config, run)}" for name, (config, run) in COMMANDS.items()]
    lines.append(f"  {'replay':{width}s}  {REPLAY_HELP}")
    first = (__doc__ or "").strip().splitlines()[0]
    return f"usage: atg COMMAND [FLAGS]   (atg COMMAND --help: its flags)\n\n{first}\n\ncommands:\n" + "\n".join(lines)


EXIT_USAGE = 2
"""Exit status of a command line that names no known command (as argparse and tyro exit on bad flags)."""
EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT, as shells report it)."""
EXIT_BROKEN_PIPE = 141
"""Exit status when the reader of the output closed it (128 + SIGPIPE, as shells report it)."""
NOTHING_HALF_WRITTEN = "nothing was left half-written"
"""What an interrupted command that keeps no partial work says (every file it writes is written whole)."""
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
        return commands.replay(argv[1:])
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
    """Run one subcommand (see ``reported``)."""
    argv = sys.argv[1:] if argv is None else argv
    command = argv[0] if argv else ""
    return reported(lambda: _dispatch(argv), RESUME_HINTS.get(command, NOTHING_HALF_WRITTEN))


def reported(run: Callable[[], int | None], resume_hint: str = NOTHING_HALF_WRITTEN) -> int:
    """``run``'s exit status, its known failures made one line on stderr: a bad input file exits
    with status 2 (``inputs.EXIT_BAD_INPUT``), any other known failure with 1, Ctrl-C or SIGTERM
    with 130 and ``resume_hint``. For ``atg`` and for the long scripts (benches, campaigns) alike."""
    from atg_maniskill.inputs import EXIT_BAD_INPUT, InputError

    try:
        return run() or 0
    except (InputError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"\ninterrupted; {resume_hint}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (`atg train --help | head`): stop quietly, as `cat` does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so exit's flush cannot raise again
        return EXIT_BROKEN_PIPE
    except Exception as e:
        if not isinstance(e, _known_failures()):
            raise
        print(f"error: {e}", file=sys.stderr)
        return 1


JOBS_RESUME_HINT = "every job finished so far is kept (ledger and cache): run the same command again to resume"
"""What an interrupted harness script (a bench, a campaign) keeps: each job commits when it is done,
and a training or generation under way resumes from its saved state."""


if __name__ == "__main__":
    sys.exit(main())
