"""A static HTML report of the results (``benchmark report``): one page, no server.

``results/report/index.html`` (``--profile P``: ``results/report/P/index.html``) holds the
table of tables (each with its claims' verdicts counted), then every table as the tables
command builds it (``benchmark/report/tables.py``: the paper beside ours, the same cells
and claims), its curves, the records behind each row (their ``config.json``,
``meta.json`` with the command and commit, ``curve.csv``) and the row's episode videos
(``benchmark videos``), then the suite's figures. Pictures, videos and records are linked
by relative paths into ``results/``, so the page opens from the file system (``file://``)
as well as from any static host of the results folder.
"""

from __future__ import annotations

import html
import json
import os
import re
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from benchmark.core.atomic import atomic_write_bytes
from benchmark.core.runs import paper_root
from benchmark.report.model import TableDef, select
from benchmark.report.tables import build_table, table_episodes, tables_dir

#: The verdict words of a claim line (``benchmark/report/claims.py``), in the report's order.
VERDICTS = ("ours agrees", "ours disagrees", "inconclusive", "untested", "left out")
_RAW = re.compile(r": (ours agrees|ours disagrees|inconclusive|untested|left out)")
_HOLM = re.compile(
    r"Holm-corrected over the table's claims: (ours agrees|ours disagrees|inconclusive)"
)
#: Folders under results/ whose pictures the report shows after the tables.
FIGURE_DIRS = ("figures", "imitation_gap", "goal_views", "probe", "speed")

_CSS = """
body{font:14px/1.45 system-ui,sans-serif;margin:0 auto;max-width:1200px;padding:0 16px;color:#222}
h1{margin-top:24px} h2{margin-top:40px;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:8px 0;font-size:13px}
th,td{border:1px solid #ddd;padding:3px 7px;text-align:left;vertical-align:top}
th{background:#f3f3f3} td.num{text-align:right}
li.agrees{color:#17632a} li.disagrees{color:#9b1c1c} li.inconclusive{color:#6b5a00}
li.untested,li.left-out{color:#777}
.tag{display:inline-block;padding:0 6px;border-radius:8px;font-size:12px;margin-right:4px}
.tag.agrees{background:#dcf5e3} .tag.disagrees{background:#fbe0e0}
.tag.inconclusive{background:#fbf3cc} .tag.untested,.tag.left-out{background:#eee}
img{max-width:100%;border:1px solid #eee} video{width:360px}
figure{display:inline-block;margin:4px} figcaption{font-size:12px;color:#555}
.records{font-size:12px} .paper{color:#555}
"""


def verdict(line: str) -> tuple[str, str]:
    """(raw verdict, Holm-corrected verdict or "") of a claim line."""
    raw = _RAW.search(line)
    holm = _HOLM.search(line)
    return (raw.group(1) if raw else "untested"), (holm.group(1) if holm else "")


_SHOWN = {"ours agrees": "agree", "ours disagrees": "disagree"}


def _shown(word: str) -> str:
    return _SHOWN.get(word, word)


def _css_class(word: str) -> str:
    return word.removeprefix("ours ").replace(" ", "-")


def _rel(target: Path, page_dir: Path) -> str:
    return Path(os.path.relpath(target, page_dir)).as_posix()


def _records(table: TableDef, episodes: pd.DataFrame, profile: str | None) -> dict[str, list[Path]]:
    """Each row label's record directories (runs and evaluation records)."""
    out: dict[str, list[Path]] = {}
    for row in table.rows:
        dirs: set[str] = set()
        if row.agent and not episodes.empty:
            for _, splits in table.groups(profile):
                part = select(episodes, row, row.reads(splits), table.run_profile(profile))
                dirs.update(part["run_dir"].astype(str))
        out[row.label] = sorted(Path(d) for d in dirs)
    return out


def _clips(root: Path, record: Path) -> list[dict]:
    index = root / "videos" / record.name / "index.json"
    try:
        data = json.loads(index.read_text()) if index.exists() else {}
    except (OSError, ValueError):
        return []
    return data.get("clips", []) if isinstance(data, dict) else []


def _video(clip: dict, folder: Path, page: Path) -> str:
    e = html.escape
    where = f"{clip['dataset']}/{clip['split']} {clip['episode_id']}"
    return (
        f'<figure><video controls preload="metadata" src="{_rel(folder / clip["file"], page)}">'
        f"</video><figcaption>{e(clip['kind'])}: {e(where)}</figcaption></figure>"
    )


def _table_section(
    table: TableDef,
    frame: pd.DataFrame,
    lines: list[str],
    records: dict[str, list[Path]],
    root: Path,
    page: Path,
    profile: str | None,
) -> str:
    e = html.escape
    parts = [f'<section id="{e(table.name)}"><h2>{e(table.title)}</h2>']
    parts.append(frame.to_html(index=False, border=0, escape=True, classes="results"))
    parts.append('<h3>Claims</h3><ul class="claims">')
    for line in lines:
        raw, holm = verdict(line)
        tag = f'<span class="tag {_css_class(holm)}">Holm: {e(holm)}</span>' if holm else ""
        parts.append(f'<li class="{_css_class(raw)}">{tag}{e(line.removeprefix("- "))}</li>')
    parts.append("</ul>")
    md = tables_dir(root, profile) / f"{table.name}.md"
    curves = md.with_name(f"{table.name}_curves.png")
    if curves.exists():
        parts.append(f'<img src="{_rel(curves, page)}" alt="training curves of {e(table.name)}">')
    written = (
        f'<a href="{_rel(md, page)}">{e(md.name)}</a> (with the definitions); '
        if md.exists()
        else "not written yet (benchmark tables); "
    )
    parts.append(
        f'<p class="paper">The table as Markdown: {written}the paper\'s numbers: '
        f"results/paper/{e(table.paper_file)}</p>"
    )
    parts.append('<details class="records"><summary>Records behind each row</summary><ul>')
    controls = {row.label for row in table.rows if row.control}  # clips show the agent itself
    for label, dirs in records.items():
        links = []
        for d in dirs:
            files = " ".join(
                f'<a href="{_rel(d / f, page)}">{f}</a>'
                for f in ("config.json", "meta.json", "curve.csv")
                if (d / f).exists()
            )
            clips = _clips(root, d) if label not in controls else []
            videos = "".join(_video(c, root / "videos" / d.name, page) for c in clips)
            links.append(f"<li>{e(d.name)}: {files}{'<br>' + videos if videos else ''}</li>")
        body = "<ul>" + "".join(links) + "</ul>" if links else " (no recorded runs)"
        parts.append(f"<li>{e(label)}{body}</li>")
    parts.append("</ul></details></section>")
    return "\n".join(parts)


def build(
    tables: tuple[TableDef, ...],
    root: Path,
    profile: str | None = None,
    include: frozenset[str] = frozenset(),
    echo: Callable[[str], None] = print,
) -> Path:
    """Write the report page; returns its path."""
    page_dir = root / "report" if profile is None else root / "report" / profile
    episodes = table_episodes(root, profile, include, echo)
    sections, summary, tally = [], [], Counter()
    for table in tables:
        frame, lines = build_table(table, episodes, paper_root(root), profile)
        records = _records(table, episodes, profile)
        sections.append(_table_section(table, frame, lines, records, root, page_dir, profile))
        counts = Counter(verdict(line)[0] for line in lines)
        holm = Counter(verdict(line)[1] for line in lines)
        tally.update(counts)
        tags = " ".join(
            f'<span class="tag {_css_class(w)}">{counts[w]} {_shown(w)}</span>'
            for w in VERDICTS
            if counts[w]
        )
        summary.append(
            f'<tr><td><a href="#{html.escape(table.name)}">{html.escape(table.title)}</a></td>'
            f'<td>{tags}</td><td class="num">{holm["ours agrees"]}</td></tr>'
        )
    figures = [
        p for d in FIGURE_DIRS for p in sorted((root / d).glob("*.png")) if (root / d).is_dir()
    ]
    params = tables_dir(root, profile) / "sr_vs_params.png"
    figures += [params] if params.exists() else []
    figure_html = "\n".join(
        f'<figure><img src="{_rel(p, page_dir)}" alt="{html.escape(p.stem)}">'
        f"<figcaption>{html.escape(_rel(p, root))}</figcaption></figure>"
        for p in figures
    )
    total = ", ".join(f"{tally[w]} {_shown(w)}" for w in VERDICTS if tally[w])
    scope = f"the {profile} profile's runs" if profile else "all recorded runs (smoke runs aside)"
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>FGPrompt Bench: results ({html.escape(profile or "all")})</title>
<style>{_CSS}</style></head><body>
<h1>FGPrompt Bench: the paper's tables beside ours</h1>
<p>From {html.escape(scope)} under results/; the paper's numbers are transcribed in
results/paper/ and labelled as the paper's in every table. Claims: {html.escape(total)}
(raw verdicts; the Holm column counts the claims that still agree after Holm's correction
over each table's claims, docs/statistics.md).</p>
<table id="tables"><tr><th>table</th><th>claims</th><th>agree after Holm</th></tr>
{"".join(summary)}</table>
{"".join(sections)}
<section id="figures"><h2>Figures</h2>{figure_html}</section>
</body></html>
"""  # fmt: skip
    path = page_dir / "index.html"
    atomic_write_bytes(path, doc.encode())
    return path
