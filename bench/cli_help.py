"""How long `atg --help` and every `atg CMD --help` take, against `python -c "import torch"` on the same
machine (issue 33: under 1 s idle, at most half of torch's import). Each command runs as a whole
process ``--runs`` times; the JSON keeps every run and the medians. Run it on an idle machine.

    python bench/cli_help.py --out bench/cli_help.json
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from atg_maniskill.cli import COMMANDS
from atg_maniskill.files import write_json


def wall_times(argv: list[str], runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True)
        times.append(round(time.perf_counter() - start, 4))
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("bench/cli_help.json"))
    args = parser.parse_args()
    atg = [sys.executable, "-m", "atg_maniskill.cli"]
    torch = wall_times([sys.executable, "-c", "import torch"], args.runs)
    rows = {"atg --help": wall_times([*atg, "--help"], args.runs)}
    for name in COMMANDS:
        rows[f"atg {name} --help"] = wall_times([*atg, name, "--help"], args.runs)
    torch_median = statistics.median(torch)
    report = dict(
        machine=dict(cpus=os.cpu_count(), platform=platform.platform(), python=platform.python_version()),
        runs=args.runs,
        import_torch_s=dict(median=torch_median, runs=torch),
        commands={
            k: dict(median=statistics.median(v), ratio_to_torch=round(statistics.median(v) / torch_median, 3), runs=v)
            for k, v in rows.items()
        },
    )
    report["slowest"] = max(report["commands"], key=lambda k: report["commands"][k]["median"])
    write_json(args.out, report)
    slowest = report["commands"][report["slowest"]]
    print(f"import torch {torch_median:.2f} s; slowest help {report['slowest']} {slowest['median']:.2f} s")


if __name__ == "__main__":
    main()
