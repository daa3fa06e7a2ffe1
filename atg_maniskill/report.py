"""Writing tables and figures: every table as csv + markdown, every figure as png, atomically
(``files.py``).

On the ground floor so that whatever makes a table (the harness, ``atg selection-report``) writes
it the same way without importing the harness.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from atg_maniskill.files import replacing, write_text

CSV_ONLY = ("records",)
"""Columns the csv keeps and the markdown leaves out (a row's ledger records, by kind/key)."""


def with_averaged_row(table: pd.DataFrame, per_task_only: tuple[str, ...] = ()) -> pd.DataFrame:
    """The table with one "averaged" row per method appended; the ``per_task_only`` columns
    (intervals, p-values: meaningless as means) are left empty there, and so is a column that some
    task lacks (a partial campaign's mean would be over other tasks than the paper's)."""
    if table.empty:
        return table
    numeric = [c for c in table.select_dtypes("number").columns]
    averaged = (table.groupby("method", sort=False)[numeric].agg(lambda x: x.mean(skipna=False)).reset_index()).assign(
        task="averaged"
    )
    for column in per_task_only:
        averaged[column] = float("nan")
    return pd.concat([table, averaged.reindex(columns=table.columns)], ignore_index=True)


def markdown_table(table: pd.DataFrame) -> str:
    """A table as markdown: one decimal, p-values (``p_*`` columns) to three significant digits, empty
    cells where there is no value, without the ``CSV_ONLY`` columns."""
    shown = table.drop(columns=[c for c in CSV_ONLY if c in table.columns])
    shown = shown.round({c: 1 for c in shown.columns if not c.startswith("p_")}).astype(object)
    shown = shown.assign(**{c: table[c].map(lambda v: f"{v:.3g}") for c in shown.columns if c.startswith("p_")})
    return shown.where(pd.notna(shown) & (shown.astype(str) != "nan"), "").to_markdown(index=False)


def write_tables(table: pd.DataFrame, out: Path, name: str, title: str = "") -> None:
    """``name``.csv and ``name``.md (ours beside the paper's; ``title`` heads the markdown), atomically."""
    markdown = (f"{title}\n\n" if title else "") + markdown_table(table) + "\n"
    write_text(out / f"{name}.csv", table.to_csv(index=False))
    write_text(out / f"{name}.md", markdown)


def save_figure(fig, path: Path) -> None:
    """Write a matplotlib figure atomically (its folder made if missing) and close it."""
    import matplotlib.pyplot as plt

    with replacing(path, ".tmp.png") as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


def histogram_grid(values: dict[tuple[str, str], list[float]], path: Path, xlabel: str, colors=None) -> None:
    """One histogram per (row, column) key: rows and columns in first-seen order, each titled with its
    key and count; ``colors`` maps a column to its colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(dict.fromkeys(r for r, _ in values))
    columns = list(dict.fromkeys(c for _, c in values))
    fig, axes = plt.subplots(
        len(rows), len(columns), figsize=(3.2 * len(columns), 2.4 * len(rows)), squeeze=False, sharex="row"
    )
    for i, row in enumerate(rows):
        for j, column in enumerate(columns):
            ax, cell = axes[i, j], values.get((row, column), [])
            if cell:
                ax.hist(cell, bins=20, color=(colors or {}).get(column, "tab:blue"))
            ax.set_title(f"{row}\n{column}, n = {len(cell)}", fontsize=8)
            ax.set_xlabel(xlabel, fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
