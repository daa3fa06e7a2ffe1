"""The results page's HTML: each table with its numbers linked to their records, a records and a
command column per row, the paper's columns shaded and p-values of 0.05 or more marked not
distinguishable; and a check that the page runs on load (its images loaded, no table empty), which
the headless-browser test reads."""

from __future__ import annotations

import html
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from atg_maniskill.stats import DISTINGUISHABLE

POLICY_WORDS = ("policy", "seeds", "episodes", "crashed")
"""A column whose name has one of these comes from evaluation records; the others from generation's."""
DATA_WORDS = ("generation", "smoothness", "demo_steps")
"""In a policy table, the columns that describe the data: these come from generation records."""


@dataclass
class Section:
    """One table: its frame, the campaign's tasks for it, the command that reproduces it, whether every
    number comes from evaluation records, and the figures drawn beside it (file names in the page's img/)."""

    name: str
    title: str
    note: str
    command: str
    frame: pd.DataFrame
    tasks: list[str]
    policy_only: bool = False
    figures: list[str] = field(default_factory=list)

    @property
    def recorded(self) -> bool:
        """Whether any row stands on a record of what the table measures: an evaluation's for a policy
        table, a generation's otherwise (Table III's group rows exist, empty, before any)."""
        kind = "evaluate/" if self.policy_only else "generate/"
        return bool(len(self.frame)) and bool(self.frame["records"].fillna("").str.contains(kind).any())

    def command_for(self, tasks: list[str]) -> str:
        """The command that reproduces ``tasks``' rows; the bare command for a section of no tasks of its
        own (the claims, read from the other tables' records)."""
        return f"{self.command} --tasks {' '.join(tasks)}" if tasks else self.command


def _row_records(records: str, kind: str) -> str | None:
    return next((r for r in records.split() if r.startswith(f"{kind}/")), None)


def _cell(value, column: str) -> str:
    if isinstance(value, float) and np.isnan(value):
        return ""
    if column.startswith("p_"):
        marked = value >= DISTINGUISHABLE
        return f"{value:.3g}" + (' <span class="nd">not distinguishable</span>' if marked else "")
    if isinstance(value, (float, np.floating)):
        return f"{value:.1f}"
    return html.escape(str(value))


def _is_paper(column: str) -> bool:
    return column.startswith("paper")


def table_html(section: Section, records_href: str) -> str:
    """The section's frame as an HTML table: numbers linked to their records, a records and a command
    column per row, the paper's columns marked."""
    frame = section.frame
    columns = [c for c in frame.columns if c != "records"]
    head = "".join(f'<th class="{"paper" if _is_paper(c) else ""}">{html.escape(c)}</th>' for c in columns)
    rows = []
    for _, row in frame.iterrows():
        records = row.get("records") if isinstance(row.get("records"), str) else ""
        cells = []
        for c in columns:
            text = _cell(row[c], c)
            policy_column = (
                any(w in c for w in POLICY_WORDS) or section.policy_only and not any(w in c for w in DATA_WORDS)
            )
            kind = "evaluate" if policy_column else "generate"
            target = _row_records(records, kind)
            numeric = isinstance(row[c], (int, float, np.integer, np.floating)) and not _is_paper(c)
            if text and numeric and target:
                text = f'<a href="{records_href}/{target}.json">{text}</a>'
            cells.append(f'<td class="{"paper" if _is_paper(c) else ""}">{text}</td>')
        links = " ".join(f'<a href="{records_href}/{r}.json">{r}</a>' for r in records.split())
        task = row.get("task")
        command = section.command_for([task] if task in section.tasks else section.tasks)
        cells.append(f'<td class="records">{links}</td><td class="command"><code>{html.escape(command)}</code></td>')
        rows.append("<tr>" + "".join(cells) + "</tr>")
    head += "<th>records</th><th>reproduce</th>"
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


STYLE = """
body { font-family: sans-serif; margin: 2em; max-width: 110em; }
table { border-collapse: collapse; font-size: 12px; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 2px 5px; text-align: right; vertical-align: top; }
th { background: #eee; position: sticky; top: 0; }
.paper { background: #fff7e0; }
.nd { color: #777; font-size: 10px; }
td.records { font-size: 9px; text-align: left; max-width: 24em; word-break: break-all; }
td.command code { font-size: 10px; white-space: nowrap; }
.empty { color: #a00; }
img { max-width: 100%; border: 1px solid #ddd; margin: .5em 0; }
video { width: 32em; margin: .5em; }
"""
CHECK = """
window.addEventListener('load', () => {
  const images = [...document.images];
  const broken = images.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'));
  const tables = [...document.querySelectorAll('table')];
  const empty = tables.filter(t => t.tBodies[0].rows.length === 0).length;
  document.getElementById('page-check').textContent =
    JSON.stringify({images: images.length, broken: broken, tables: tables.length, empty: empty});
});
"""


def page_html(
    parts: list[Section], figures: dict[str, list[str]], videos: list[str], records_href: str, count: int
) -> str:
    """The whole page: a contents list, each section (its table, or the command that fills it), the
    other figures and the videos, and the load check's output line."""
    body = [
        "<h1>atg_maniskill: results</h1>",
        f"<p>Built from {count} records of the results ledger (<code>results/ledger/</code>). Every number links "
        "to its record; each row gives the command that reproduces it. The paper's values are shaded; "
        f"p &ge; {DISTINGUISHABLE} is marked not distinguishable.</p>",
        "<ul>" + "".join(f'<li><a href="#{s.name}">{html.escape(s.title)}</a></li>' for s in parts) + "</ul>",
    ]
    for s in parts:
        body.append(f'<h2 id="{s.name}">{html.escape(s.title)}</h2><p>{html.escape(s.note)}</p>')
        if s.recorded:
            body.append(table_html(s, records_href))
        else:
            command = s.command_for(s.tasks)
            body.append(f'<p class="empty">No records yet: <code>{html.escape(command)}</code> fills it.</p>')
        body += [f'<img src="img/{f}" alt="{f}">' for f in s.figures]
    for title, images in figures.items():
        if images:
            body.append(f"<h2>{html.escape(title)}</h2>" + "".join(f'<img src="{f}" alt="{f}">' for f in images))
    if videos:
        body.append("<h2>Videos</h2>")
        body += [
            f'<figure><video controls muted src="{v}"></video><figcaption>{v}</figcaption></figure>' for v in videos
        ]
    body.append('<pre id="page-check"></pre>')
    return (
        f'<!doctype html><html><head><meta charset="utf-8"><title>atg_maniskill results</title>'
        f"<style>{STYLE}</style><script>{CHECK}</script></head><body>{''.join(body)}</body></html>\n"
    )
