"""The atg command: one typed path for every subcommand, and help that loads nothing heavy."""

import subprocess
import sys
from dataclasses import is_dataclass
from typing import get_args

import pytest

from atg_maniskill.cli import COMMANDS, EXIT_INTERRUPTED, main, reported

HEAVY = ("torch", "mani_skill", "sapien", "pandas", "diffusers", "h5py", "scipy")
"""What ``atg --help`` must not import: each costs seconds (torch alone about 2 s on this machine)."""


@pytest.mark.parametrize("argv", [["--help"], *([name, "--help"] for name in COMMANDS)], ids=" ".join)
def test_help_loads_no_heavy_module(argv):
    """`atg --help` and every `atg CMD --help` run without torch or the simulator (docs/architecture.md)."""
    script = (
        "import sys\nfrom atg_maniskill.cli import main\n"
        "try:\n    code = main(sys.argv[1:])\nexcept SystemExit as e:\n    code = e.code\n"
        f"heavy = sorted(m for m in {HEAVY!r} if m in sys.modules)\n"
        "print('HEAVY', *heavy)\nsys.exit(code)"
    )
    done = subprocess.run([sys.executable, "-c", script, *argv], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "usage: atg" in done.stdout
    assert done.stdout.strip().splitlines()[-1] == "HEAVY", done.stdout.splitlines()[-1]


def test_help_into_a_closed_pipe_ends_without_a_traceback():
    """`atg train --help | head -1`: the reader has gone before atg writes (here from the start, so
    that the write fails whatever the pipe's buffer holds); atg stops quietly."""
    atg = subprocess.Popen(
        [sys.executable, "-c", "import sys\nfrom atg_maniskill.cli import main\nsys.exit(main())", "train", "--help"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    atg.stdout.close()
    err = atg.stderr.read().decode()
    assert atg.wait() == 141 and err == "", err


def _config_classes(config) -> list:
    """A command's config classes: the class itself, or each subcommand's of a Union of
    ``Annotated[Config, tyro.conf.subcommand(...)]``."""
    return [get_args(option)[0] for option in get_args(config)] or [config]


def test_every_command_is_registered_with_a_typed_config_and_listed(capsys):
    assert main(["--help"]) == 0
    listing = capsys.readouterr().out
    for name, (config, run) in COMMANDS.items():
        assert f"  {name} " in listing
        assert all(is_dataclass(c) for c in _config_classes(config)) and callable(run)
    assert "  replay " in listing


def test_an_unknown_command_is_one_line_with_the_nearest_name(capsys):
    assert main(["genrate"]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("error: unknown command 'genrate'") and "generate" in last


def test_the_literal_types_name_exactly_the_tables_they_mirror():
    """Each Literal of a config is the key set of the table it names, written once."""
    from atg_maniskill.generate.config import METHOD_NAMES, STRATEGIES, ExecutorName
    from atg_maniskill.generate.executors import EXECUTORS
    from atg_maniskill.generate.methods import METHODS
    from atg_maniskill.harness.config import PRESETS as HARNESS_PRESETS
    from atg_maniskill.harness.config import HarnessPresetName
    from atg_maniskill.policy.config import PRESETS as POLICY_PRESETS
    from atg_maniskill.policy.config import PolicyPreset

    assert set(METHODS) == set(METHOD_NAMES)
    assert set(EXECUTORS) == set(get_args(ExecutorName))
    assert set(HARNESS_PRESETS) == set(get_args(HarnessPresetName))
    assert set(POLICY_PRESETS) == set(get_args(PolicyPreset))
    assert {p.policy for p in HARNESS_PRESETS.values()} <= set(POLICY_PRESETS)
    assert "weighted" in STRATEGIES


def test_an_interrupted_script_ends_with_its_resume_hint_not_a_traceback(capsys):
    """SIGTERM raises KeyboardInterrupt while a pool is open (process_pool); a bench or campaign
    script run through ``reported`` then says how to resume and exits 130."""

    def stopped() -> int:
        raise KeyboardInterrupt

    assert reported(stopped, "run it again") == EXIT_INTERRUPTED
    assert capsys.readouterr().err.strip().splitlines() == ["interrupted; run it again"]
    assert reported(lambda: None, "unused") == 0
