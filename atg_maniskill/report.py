"""Writing tables and figures: every table as csv + markdown, every figure as png, atomically.

On the ground floor so that whatever makes a table (the harness, ``atg selection-report``) writes
it the same way without importing the harness.
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd


def with_averaged_row(table: pd.DataFrame, per_task_only: tuple[str, ...] = ()) -> pd.DataFrame:
    """The table with one "averaged" row per method appended; the ``per_task_only`` columns
    (intervals, p-values: meaningless as means) are left empty there."""
    averaged = table.groupby("method", sort=False).mean(numeric_only=True).reset_index().assign(task="averaged")
    for column in per_task_only:
        averaged[column] = float("nan")
    return pd.concat([table, averaged[table.columns]], ignore_index=True)


def write_tables(table: pd.DataFrame, out: Path, name: str, title: str = "") -> None:
    """``name``.csv and ``name``.md (ours beside the paper's; ``title`` heads the markdown), atomically.
    The markdown rounds to one decimal, p-values (``p_*`` columns) to three significant digits."""
    out.mkdir(parents=True, exist_ok=True)
    shown = table.round({c: 1 for c in table.columns if not c.startswith("p_")})  # p-values keep 3 digits
    shown = shown.assign(**{c: table[c].map(lambda v: f"{v:.3g}") for c in table.columns if c.startswith("p_")})
    markdown = (f"{title}\n\n" if title else "") + shown.to_markdown(index=False) + "\n"
    for suffix, text in ((".csv", table.to_csv(index=False)), (".md", markdown)):
        tmp = out / f".{name}{suffix}.tmp"
        tmp.write_text(text)
        os.replace(tmp, out / f"{name}{suffix}")


def save_figure(fig, path: Path) -> None:
    """Write a matplotlib figure atomically and close it."""
    import matplotlib.pyplot as plt

    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)
