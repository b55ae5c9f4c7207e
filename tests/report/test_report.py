"""``benchmark report``: the HTML page of every table, its verdicts, records and videos, and
that page opened in a real browser (Debian's Chromium, driven by Playwright)."""

from __future__ import annotations

import os
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from benchmark.report import html
from benchmark.report.table_defs import FUSION, TABLES
from tests.report.test_tables import PAPER, fake_run

CHROMIUM = Path("/usr/bin/chromium")
#: As the machine's probe starts it: no sandbox as root, no GPU, no network chatter.
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links, self.ids = [], set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.ids.add(a.get("id"))
        for key in ("src", "href"):
            if a.get(key):
                self.links.append(a[key])


def _page(results_dir: Path) -> Path:
    shutil.copytree(PAPER, results_dir / "paper")
    fake_run("ef", [1.0, 1.0, 0.0, 1.0], shuffled=[0.0, 0.0, 0.0, 1.0])
    fake_run("baseline", [0.0, 0.0, 1.0, 0.0])
    figures = results_dir / "figures"
    figures.mkdir()
    import cv2

    cv2.imwrite(str(figures / "square.png"), np.full((20, 30, 3), 128, np.uint8))
    return html.build((FUSION,), results_dir, "mini", echo=lambda _: None)


def test_the_page_holds_each_table_its_claims_and_working_links(results_dir):
    page = _page(results_dir)
    assert page == results_dir / "report" / "mini" / "index.html"
    text = page.read_text()
    parser = _Links()
    parser.feed(text)
    assert {"tables", FUSION.name, "figures"} <= parser.ids
    assert "78.9" in text and "75.0 [" in text  # the paper's number beside ours
    assert text.count('<li class="inconclusive">') + text.count('<li class="agrees">') >= 2
    assert '<li class="untested">' in text  # MF's claims: no runs
    local = [link for link in parser.links if not link.startswith("#")]
    assert any(link.endswith("config.json") for link in local)
    for link in local:  # every relative link resolves to a file under results/
        assert (page.parent / link).resolve().is_file(), link


def test_the_report_command_writes_the_page(results_dir, cli):
    shutil.copytree(PAPER, results_dir / "paper")
    code, _, err = cli("report", "--profile", "mini")
    assert code == 0, err
    assert (results_dir / "report" / "mini" / "index.html").exists()
    text = (results_dir / "report" / "mini" / "index.html").read_text()
    assert all(f'id="{t.name}"' in text for t in TABLES)
    code, _, err = cli("report", "--profile", "nope")
    assert code == 2 and "nope" in err


@given(
    st.sampled_from(html.VERDICTS),
    st.sampled_from(("ours agrees", "ours disagrees", "inconclusive")),
    st.text(alphabet=st.characters(blacklist_characters=":"), max_size=30),
)
def test_a_claim_lines_verdicts_read_back(raw, holm, claim):
    line = f"- {claim}: {raw} (SR 1 vs 2); Holm-corrected over the table's claims: {holm} (p = 1)"
    assert html.verdict(line) == (raw, holm)


@pytest.mark.e2e
def test_the_page_loads_in_a_real_browser(results_dir, tmp_path):
    missing = "no /usr/bin/chromium (Debian's chromium: bash scripts/setup-system.sh)"
    if not CHROMIUM.exists():
        if os.environ.get("FGBENCH_REQUIRE_BROWSER") == "1":  # CI (.ci/run): never skipped
            pytest.fail(missing)
        pytest.skip(missing)
    from playwright import sync_api  # a dev dependency: missing is a failure

    page_path = _page(results_dir)
    errors: list[str] = []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS, headless=True)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: errors.append(f"failed: {r.url}"))
            page.goto(page_path.as_uri())
            page.wait_for_load_state("load")
            assert page.title().startswith("FGPrompt Bench")
            assert page.locator("section table.results").count() == 1
            broken = page.evaluate(
                "[...document.images].filter(i => !i.complete || i.naturalWidth == 0)"
                ".map(i => i.getAttribute('src'))"
            )
            assert page.locator("img").count() >= 1 and broken == []
            page.click(f"a[href='#{FUSION.name}']")
            assert re.search(FUSION.name, page.url)
            shot = tmp_path / "report.png"
            page.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    assert errors == []
    assert shot.stat().st_size > 10_000
