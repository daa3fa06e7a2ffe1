"""The results page and the docs tables, built from the committed ledger alone: every number links to
a record that exists, differences at p >= 0.05 are marked, the docs tables equal a regeneration, and
(slow) the page renders in headless Chromium with every image loaded and no table empty."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from atg_maniskill.harness.config import ReportConfig
from atg_maniskill.harness.ledger import all_records, read_record
from atg_maniskill.harness.results_page import write_docs_tables, write_report

REPO = Path(__file__).resolve().parents[2]
LEDGER = REPO / "results" / "ledger"


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    cfg = ReportConfig(ledger=LEDGER, cache=out / "no_cache", docs=REPO / "docs", out=out / "page")
    return write_report(cfg)


def test_the_committed_docs_tables_equal_a_regeneration_from_the_committed_ledger(tmp_path):
    written = write_docs_tables(LEDGER, tmp_path)
    committed = sorted(p.name for p in (REPO / "docs" / "results").glob("*.md"))
    assert committed == sorted(p.name for p in written), "make docs-tables, and commit docs/results"
    for path in written:
        assert (REPO / "docs" / "results" / path.name).read_text() == path.read_text(), (
            f"docs/results/{path.name} differs from the ledger's tables: run make docs-tables and commit it"
        )


def _rows(text: str):
    """(column, cell html) pairs of every body row of every table of the page."""
    for table in re.findall(r"<table>.*?</table>", text, flags=re.S):
        header = re.findall(r"<th[^>]*>([^<]*)</th>", table)
        for row in re.findall(r"<tr>(.*?)</tr>", table, flags=re.S)[1:]:
            yield list(zip(header, re.findall(r"<td[^>]*>(.*?)</td>", row, flags=re.S)))


def test_every_link_of_the_page_reaches_a_record_and_the_numbers_are_the_records(page):
    text = page.read_text()
    links = re.findall(r'href="([^"#]+\.json)"', text)
    assert links, "no number links to a record"
    recorded = {p.resolve() for p in all_records(LEDGER)}
    assert {(page.parent / link).resolve() for link in links} <= recorded
    checked = 0
    for row in _rows(text):
        for column, cell in row:
            if column == "generation_success" and (m := re.fullmatch(r'<a href="([^"]+)">([0-9.]+)</a>', cell)):
                result = read_record((page.parent / m.group(1)).resolve())["result"]
                assert m.group(2) == f"{100 * result['successes'] / result['attempts']:.1f}", cell
                checked += 1
    assert checked >= 6, "Table I's and the ablation's generation numbers link to their records"


def test_p_values_of_005_or_more_are_marked_not_distinguishable(page):
    marked = 0
    for row in _rows(page.read_text()):
        for column, cell in row:
            if column.startswith("p_") and cell:
                value = float(re.sub(r"<[^>]+>", " ", cell).split()[0])
                assert ("not distinguishable" in cell) == (value >= 0.05), (column, cell)
                marked += value >= 0.05
    assert marked, "the committed ledger has differences at p >= 0.05 (cup's generation, 0.102)"


def test_a_page_from_an_empty_ledger_names_what_fills_each_table(tmp_path):
    (tmp_path / "ledger").mkdir()
    cfg = ReportConfig(ledger=tmp_path / "ledger", cache=tmp_path / "cache", docs=tmp_path / "docs", out=tmp_path)
    text = write_report(cfg).read_text()
    assert "<table>" not in text
    # The claims, Tables I (at cpu, cpu-v4, cpu-v3, cpu-v2 and cpu-v1), II, III, III's generation side x 2,
    # ablation x 2, the selection study x 2 (with and without the protective stop), trainability, the levers
    # at cpu-v1, cpu-v2, cpu-v3 and cpu-v4, Fig. 5
    assert text.count("No records yet") == 20
    for preset in ("cpu", "cpu-v4", "cpu-v3", "cpu-v2", "cpu-v1"):
        assert f"atg table1 --preset {preset} --seeds 0 1 --tasks " in text  # the preset's episodes, per task


@pytest.mark.slow
@pytest.mark.skipif(
    shutil.which("chromium") is None,
    reason="no chromium (scripts/install/ensure_debian_package.sh chromium chromium report)",
)
def test_the_page_renders_in_headless_chromium(page, tmp_path):
    browser = ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=10000"]
    url = page.resolve().as_uri()
    dom = subprocess.run([*browser, "--dump-dom", url], capture_output=True, text=True, timeout=300).stdout
    check = json.loads(re.search(r'<pre id="page-check">([^<]*)</pre>', dom).group(1))
    assert check["broken"] == [], f"images that did not load: {check['broken']}"
    text = page.read_text()
    assert check["images"] == text.count("<img ") >= 3, check
    assert check["tables"] == text.count("<table>") >= 1 and check["empty"] == 0, check
    shot = tmp_path / "page.png"
    subprocess.run([*browser, "--window-size=1400,2400", f"--screenshot={shot}", url], capture_output=True, timeout=300)
    from PIL import Image

    pixels = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert pixels.shape == (2400, 1400)
    assert pixels.std() > 20, "the screenshot is blank"
    assert (pixels < 128).mean() > 0.01, "no text or figure drawn"
