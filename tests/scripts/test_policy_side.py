"""scripts/campaign/policy_side.py: which of the campaign's evaluations it runs, and in what order."""

import subprocess
import sys
from pathlib import Path

from atg_maniskill.harness import campaign

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "campaign" / "policy_side.py"


def test_a_dry_run_lists_the_selected_cells_short_tasks_and_seed_0_first(tmp_path):
    cmd = [sys.executable, str(SCRIPT), "--tables", "table1", "--tasks", "storage_box_t0", "button_pressing"]
    cmd += ["--methods", "mimicgen", "--dry-run", "--cache", str(tmp_path), "--ledger", str(tmp_path / "ledger")]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    listed = [line.split()[-1] for line in done.stdout.splitlines() if "evaluate/" in line]
    plan = campaign.table1_plan(["button_pressing", "storage_box_t0"])
    cells = [("button_pressing", 0), ("button_pressing", 1), ("storage_box_t0", 0), ("storage_box_t0", 1)]
    expected = [f"evaluate/{plan[(task, 'mimicgen')][1][seed].key}" for task, seed in cells]
    assert listed == expected
    assert not (tmp_path / "ledger").exists()  # nothing ran


def test_a_damaged_ledger_record_is_one_line_naming_it_not_a_traceback(tmp_path):
    """The campaign scripts report as ``atg`` does (``cli.reported``): a bad input file, one line, status 2."""
    key = campaign.table1_plan(["button_pressing"])[("button_pressing", "mimicgen")][1][0].key
    record = tmp_path / "ledger" / "evaluate" / f"{key}.json"
    record.parent.mkdir(parents=True)
    record.write_text('{"kind": "evalu')  # torn by a kill mid-write
    cmd = [sys.executable, str(SCRIPT), "--tables", "table1", "--tasks", "button_pressing", "--methods", "mimicgen"]
    cmd += ["--dry-run", "--cache", str(tmp_path), "--ledger", str(tmp_path / "ledger")]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {record}: torn"), done.stderr[-2000:]
