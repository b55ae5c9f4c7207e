"""Checks on results/paper/: the FGPrompt paper's own reported numbers, transcribed by hand.

These CSVs are never produced by this suite. The tests check their shape, and, where the
paper's LaTeX source can be found, that every row matches the printed cell (same row, same
column, same digits) and that every number printed in every table has exactly one row.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PAPER_DIR = REPO / "results" / "paper"
MANIFEST = PAPER_DIR / "tables.json"
COLUMNS = ["method", "setting", "metric", "value", "unit", "notes"]
UNITS = {"%", "M", "fps", ""}
TEX_NAME = "FGPrompt-NeurIPS2023.tex"
SOURCE_RE = re.compile(r"^FGPrompt NeurIPS 2023, (supp\. )?Table (\d+) \(LaTeX line (\d+)\)$")
REL = "_rel_improvement"
# setting keys (key=value pairs) -> the printed header of the column they come from
SETTING_KEYS = {
    "backbone": "Backbone",
    "pretrain": "Pretrain",
    "sensors": "Sensor(s)",
    "memory": "Memory",
    "split": "Split",
    "device": "Device",
}
NUMERIC_CELL = re.compile(r"^(?P<v>\d+(?:\.\d+)?)(?P<pct>%)?(?:\s*\(\+(?P<rel>\d+(?:\.\d+)?)%\))?$")


def _find_tex() -> Path | None:
    env = os.environ.get("FGPROMPT_PAPER_TEX")
    candidates = [Path(env)] if env else []
    candidates += [
        REPO / "shared" / "paper" / TEX_NAME,
        REPO.parent / "shared" / "paper" / TEX_NAME,
    ]
    return next((p for p in candidates if p.is_file()), None)


TEX_PATH = _find_tex()
needs_tex = pytest.mark.skipif(TEX_PATH is None, reason="paper LaTeX source not found")


def _manifest() -> list[dict]:
    return json.loads(MANIFEST.read_text(encoding="utf-8"))


def _rows(entry: dict) -> list[dict[str, str]]:
    with open(PAPER_DIR / entry["file"], newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _tex_lines() -> list[str]:
    assert TEX_PATH is not None
    return TEX_PATH.read_text(encoding="utf-8").splitlines()


def _clean(text: str) -> str:
    """Printed text of a LaTeX/markdown cell: no citations, bold, macros or braces."""
    text = re.sub(r"~?\\cite\{[^}]*\}", "", text)
    text = re.sub(r"\s\[\d+(?:,\s*\d+)*\]", "", text)  # markdown citations "[5]"
    text = text.replace("\\sexyname", "FGPrompt").replace("\\%", "%")
    text = text.replace("\\tiny\\XSolidBrush", "no").replace("\\checkmark", "yes")
    text = text.replace("✓", "yes").replace("✗", "no")
    text = re.sub(r"\\(textbf|camrdy|textit)\{", "", text)
    text = text.replace("**", "").replace("{", "").replace("}", "")
    return re.sub(r"\s+", " ", text).strip()


def _header_name(cell: str) -> str:
    return _clean(cell).replace("↑", "").replace("↓", "").strip()


def _parse_table(lines: list[str], first: int, last: int):
    """Return (columns, data) for source lines first..last (1-based, inclusive).

    columns: list of (header name, column group or ""); data: list of (line number, cells).
    """
    raw: list[tuple[int, list[str], bool]] = []  # (line, cells, ends the header)
    for no in range(first, last + 1):
        line = lines[no - 1].strip()
        if line.startswith("%"):
            continue
        if "&" in line:  # LaTeX row
            body, _, tail = line.partition("\\\\")
            raw.append((no, [c.strip() for c in body.split("&")], "\\midrule" in tail))
        elif line.startswith("|"):  # markdown row
            cells = [c.strip() for c in line.strip("|").split("|")]
            if all(re.fullmatch(r":?-+:?", c) for c in cells):
                continue
            raw.append((no, cells, not raw))
    n_header = next(i for i, r in enumerate(raw) if r[2]) + 1
    names: list[str] = []
    groups: list[str] = []
    for _, cells, _ in raw[:n_header]:
        expanded: list[tuple[str, bool]] = []
        for cell in cells:
            multi = re.match(r"\\multicolumn\{(\d+)\}\{[^}]*\}\{(.*)\}$", cell)
            if multi:
                expanded += [(_header_name(multi.group(2)), True)] * int(multi.group(1))
            else:
                cell = re.sub(r"\\multirow\{\d+\}\{\*\}\{(.*)\}$", r"\1", cell)
                expanded.append((_header_name(cell), False))
        if not names:
            names = [n for n, _ in expanded]
            groups = [n if is_group else "" for n, is_group in expanded]
        else:
            assert len(expanded) == len(names)
            names = [new or old for (new, _), old in zip(expanded, names, strict=True)]
    data = [(no, [_clean(c) for c in cells]) for no, cells, _ in raw[n_header:]]
    for no, cells in data:
        assert len(cells) == len(names), f"line {no}: {len(cells)} cells, header {len(names)}"
    return list(zip(names, groups, strict=True)), data


def _numeric_cells(columns, data):
    """Every printed number: {(line, column index, 'value' | 'rel'): (digits, has %)}."""
    found = {}
    for no, cells in data:
        for j, cell in enumerate(cells[1:], start=1):
            m = NUMERIC_CELL.match(cell)
            if m:
                found[(no, j, "value")] = (m.group("v"), bool(m.group("pct")))
                if m.group("rel"):
                    found[(no, j, "rel")] = (m.group("rel"), True)
    return found


# ---------------------------------------------------------------- manifest and CSV shape


def test_manifest_entries():
    entries = _manifest()
    assert isinstance(entries, list) and len(entries) >= 17
    keys = {"file", "label", "caption", "source", "paper_section", "kind", "lines"}
    for e in entries:
        assert keys <= e.keys(), e
        assert e["kind"] == "paper-reported"
        m = SOURCE_RE.match(e["source"])
        assert m, e["source"]
        assert int(m.group(3)) == e["lines"][0]
        assert e["lines"][0] <= e["lines"][1]
        assert e["caption"].strip() and e["paper_section"].strip()
    for key in ("file", "label", "source"):
        values = [e[key] for e in entries]
        assert len(values) == len(set(values)), f"duplicate {key}"
    numbers = [SOURCE_RE.match(e["source"]).group(1, 2) for e in entries]
    assert sorted(int(n) for s, n in numbers if not s) == list(range(1, 11))
    assert sorted(int(n) for s, n in numbers if s) == list(range(1, 8))


def test_every_csv_is_listed_and_readme_names_them():
    listed = {e["file"] for e in _manifest()}
    assert {p.name for p in PAPER_DIR.glob("*.csv")} == listed
    readme = (PAPER_DIR / "README.md").read_text(encoding="utf-8")
    assert "reported" in readme and "never produced" in readme
    for name in listed:
        assert name in readme


@pytest.mark.parametrize("entry", _manifest(), ids=lambda e: e["file"])
def test_csv_shape(entry):
    path = PAPER_DIR / entry["file"]
    assert path.is_file()
    with open(path, newline="", encoding="utf-8") as f:
        assert next(csv.reader(f)) == COLUMNS
    rows = _rows(entry)
    assert rows
    keys = set()
    for row in rows:
        assert list(row) == COLUMNS and None not in row.values()
        assert row["method"].strip() and row["metric"].strip()
        assert math.isfinite(float(row["value"])), row
        assert re.fullmatch(r"\d+(\.\d+)?", row["value"]), row  # digits as printed
        assert row["unit"] in UNITS, row
        for text in row.values():
            assert "**" not in text and "\\" not in text, row
        keys.add((row["method"], row["setting"], row["metric"]))
    assert len(keys) == len(rows), "duplicate (method, setting, metric)"


def test_spot_checks():
    def value(file, method, metric, setting=""):
        entry = next(e for e in _manifest() if e["file"] == file)
        (row,) = [
            r
            for r in _rows(entry)
            if (r["method"], r["metric"], r["setting"]) == (method, metric, setting)
        ]
        return float(row["value"]), row["unit"]

    ef = "Early Fusion via joint modeling (FGPrompt-EF)"
    assert value("fusion.csv", ef, "SR") == (78.9, "%")
    assert value("fusion.csv", ef, "SPL") == (54.7, "%")
    assert value("fusion.csv", "Later Fusion (baseline)", "SR") == (13.0, "%")
    assert value("rearrangement_ai2thor.csv", "Ours", "Success") == (10.2, "")
    assert value("rearrangement_ai2thor.csv", "Ours", "Success_rel_improvement") == (439.0, "%")
    assert value("cross_domain.csv", "FGPrompt-MF (Ours)", "SR", "HM3D") == (76.1, "%")
    sota = "backbone=ResNet50; pretrain=N/A; sensors=RGB; memory=no; split=A"
    assert value("sota_gibson.csv", "FGPrompt-EF (Ours)", "SR", sota) == (92.3, "%")
    assert value("supp_matching_speed.csv", "SIFT", "FPS", "device=CPU") == (20.0, "fps")
    rearr = next(e for e in _manifest() if e["file"] == "rearrangement_ai2thor.csv")
    assert all("AI2-THOR" in r["notes"] and "ManiSkill" in r["notes"] for r in _rows(rearr))


# ---------------------------------------------------------------- against the LaTeX source


@needs_tex
def test_every_table_in_source_is_listed():
    lines = _tex_lines()
    entries = _manifest()
    # main text: table environments, numbered by caption order (minipage tables included)
    labels, in_table = [], False
    for line in lines:
        s = line.strip()
        if s.startswith("%"):
            continue
        in_table = (in_table or "\\begin{table}" in s) and "\\end{table}" not in s
        label = re.search(r"\\label\{([^}]*)\}", s)
        if in_table and label:
            labels.append(label.group(1))
    main = {int(SOURCE_RE.match(e["source"]).group(2)): e for e in entries if e["label_in_source"]}
    assert [main[n]["label"] for n in sorted(main)] == labels
    for e in main.values():
        first, last = e["lines"]
        assert "\\begin{tabular}" in lines[first - 1] and "\\end{tabular}" in lines[last - 1]
    # supplementary: markdown tables followed by a "Table N:" caption line
    supp = [e for e in entries if not e["label_in_source"]]
    captions = [(i, m) for i, s in enumerate(lines, 1) if (m := re.match(r"Table (\d+):", s))]
    assert len(captions) == len(supp)
    for e in supp:
        n = int(SOURCE_RE.match(e["source"]).group(2))
        (line_no,) = [i for i, m in captions if int(m.group(1)) == n]
        assert e["lines"][1] + 2 == line_no  # blank line, then the caption
    text = _clean("\n".join(lines))
    for e in entries:
        assert e["caption"] in text, e["caption"]


@needs_tex
@pytest.mark.parametrize("entry", _manifest(), ids=lambda e: e["file"])
def test_value_strings_appear_in_table_source(entry):
    first, last = entry["lines"]
    block = "\n".join(_tex_lines()[first - 1 : last])
    for row in _rows(entry):
        pattern = rf"(?<![\d.]){re.escape(row['value'])}(?:\\?%)?(?![\d.])"
        assert re.search(pattern, block), row


@needs_tex
@pytest.mark.parametrize("entry", _manifest(), ids=lambda e: e["file"])
def test_rows_match_printed_cells_exactly(entry):
    columns, data = _parse_table(_tex_lines(), *entry["lines"])
    printed = _numeric_cells(columns, data)
    index = {name: j for j, (name, _) in enumerate(columns)}
    matched = []
    for row in _rows(entry):
        metric = row["metric"].removesuffix(REL)
        kind = "rel" if row["metric"].endswith(REL) else "value"
        attrs = dict(
            part.split("=", 1) for part in row["setting"].split("; ") if "=" in row["setting"]
        )
        group = "" if attrs else row["setting"]
        lines = [
            no
            for no, cells in data
            if cells[0] == row["method"]
            and all(cells[index[SETTING_KEYS[k]]] == v for k, v in attrs.items())
        ]
        cols = [j for j, (name, g) in enumerate(columns) if name == metric and g == group]
        assert len(lines) == 1 and len(cols) == 1, (row, lines, cols)
        key = (lines[0], cols[0], kind)
        assert key in printed, (row, key)
        digits, pct = printed[key]
        assert row["value"] == digits, (row, digits)
        assert (row["unit"] == "%") == pct, row
        matched.append(key)
    assert len(matched) == len(set(matched)), "two rows for one printed cell"
    assert set(matched) == set(printed), (
        f"printed but not transcribed: {set(printed) - set(matched)}"
    )
