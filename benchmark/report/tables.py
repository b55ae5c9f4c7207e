"""Regenerate results tables from recorded runs, with the paper's numbers beside ours.

A :class:`TableDef` says which paper table (``results/paper/<file>.csv``, long format:
method, setting, metric, value, unit, notes) it mirrors, which of our runs fill each row,
and which of the paper's claims it tests. ``build_all`` writes Markdown, LaTeX and CSV
under ``results/tables/``. A cell of one seed is the mean of its run's episodes with a 95%
bootstrap CI over them; a cell of several seeds is the IQM of the runs' means with a 95%
stratified bootstrap CI over runs (``benchmark/report/stats.py``); the ``seeds`` column says
which. A row without a recorded run says so and names the command that fills it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd

from benchmark.core.runs import (
    atomic_write_bytes,
    paper_root,
    results_root,
)
from benchmark.report import stats
from benchmark.report.claims import by_run, collapse, decimals, run_unit, verdicts
from benchmark.report.fill import fill_commands
from benchmark.report.loading import load_runs
from benchmark.report.model import TableDef, budget_profiles, select


def build_table(
    table: TableDef, episodes: pd.DataFrame, paper_dir: Path, profile: str | None = None
) -> tuple[pd.DataFrame, list[str]]:
    """The table as a frame (one row per Row) and one verdict line per claim."""
    # Values as printed in the paper (13.0 stays "13.0").
    # all text, no NaN: rows the paper labels "N/A" (Table 4) or "1" (Table 5) are names
    paper = pd.read_csv(paper_dir / table.paper_file, dtype=str, keep_default_na=False)
    out_rows, parts = [], {}
    settings = paper["setting"].fillna("") if "setting" in paper else pd.Series("", paper.index)
    columns = {}
    for row in table.rows:
        out = {"method": row.label}
        out["seeds"] = 0  # the second and third columns; filled in once the groups are read
        out["episodes"] = "-"
        per_setting, sizes = {}, {}  # the seeds each column group reads; episodes per seed
        for setting, splits in table.groups(profile):
            splits = row.reads(splits)  # a split-B row reads each group's split B
            part = select(episodes, row, splits, table.run_profile(profile))
            if len(part):
                per_setting[setting] = sorted(int(s) for s in part["run_seed"].unique())
                sizes[setting] = _episodes_per_seed(part)
            for paper_metric, column in table.metrics:
                key = f"{paper_metric} {setting}".strip()  # what claims name: "SR MP3D"
                columns[key] = column
                scale = table.scale.get(column, 100.0)
                p = paper[
                    (paper["method"] == row.paper_method)
                    & (paper["metric"] == paper_metric)
                    & ((settings == setting) if setting else True)
                    & ((settings == row.paper_setting) if row.paper_setting is not None else True)
                ]
                out[f"{key} ({table.paper_label})"] = p["value"].iloc[0] if len(p) else "-"
                if not row.agent:  # another method's row: the paper's numbers only
                    out[f"{key} (ours)"] = "-"
                elif len(part) and column in part:
                    mean, lo, hi = _cell(part, column)
                    parts[(row.label, key)] = (part, column, (mean, lo, hi))
                    out[f"{key} (ours)"] = (
                        stats.format_ci(mean, lo, hi, scale, decimals(scale))
                        + _marks(part)
                        + (" (collapsed policy)" if collapse(part) else "")
                    )
                else:
                    out[f"{key} (ours)"] = "not run"
        out["seeds"] = _seeds_cell(per_setting)
        out["episodes"] = _episodes_cell(sizes)
        out_rows.append(out)
    scales = {c.metric: table.scale.get(columns[c.metric], 100.0) for c in table.claims}
    return pd.DataFrame(out_rows), verdicts(table.claims, parts, scales)


def _marks(part: pd.DataFrame) -> str:
    """What a cell rests on that the default tables leave out (``build_all``'s
    ``include``): a record made from an uncommitted tree, or with ``--set`` overrides."""
    marks = []
    if "run_dirty" in part and part["run_dirty"].astype(bool).any():
        marks.append("dirty tree")
    if "run_overrides" in part and (part["run_overrides"].fillna("") != "").any():
        marks.append("--set " + "; ".join(sorted(set(part["run_overrides"]) - {""})))
    return f" ({', '.join(marks)})" if marks else ""


def _episodes_per_seed(part: pd.DataFrame) -> str:
    """A cell's evaluation episodes per seed (``100``, or ``100-102`` where seeds differ)."""
    counts = part.groupby("run_seed").size()
    lo, hi = int(counts.min()), int(counts.max())
    return str(lo) if lo == hi else f"{lo}-{hi}"


def _episodes_cell(sizes: dict[str, str]) -> str:
    if not sizes:
        return "-"
    if len(set(sizes.values())) == 1:
        return next(iter(sizes.values()))
    return "; ".join(f"{s.split(' (')[0]}: {n}" for s, n in sizes.items())


def _seeds_cell(per_setting: dict[str, list[int]]) -> int | str:
    """How many seeds are behind each cell of a row: a count where every column group
    reads seeds 0..n-1; otherwise which seeds, per group where groups differ (e.g. one
    split evaluated from another seed's run), so a count is never read as more seeds
    than a cell has."""
    sets = {tuple(v) for v in per_setting.values()}
    if not sets:
        return 0
    if len(sets) == 1:
        (seeds,) = sets
        return len(seeds) if seeds == tuple(range(len(seeds))) else _seed_list(seeds)
    by_set: dict[tuple, list[str]] = {}
    for setting, seeds in per_setting.items():
        by_set.setdefault(tuple(seeds), []).append(setting.split(" (")[0])
    groups = "; ".join(
        f"{', '.join(names)}: {_seed_list(seeds)}" for seeds, names in by_set.items()
    )
    return f"per column group: {groups}"


def _seed_list(seeds: tuple) -> str:
    return f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"


def _cell(part: pd.DataFrame, column: str) -> tuple[float, float, float]:
    """The IQM of the seeds' run means (one seed: its episodes' mean) and its hierarchical
    bootstrap CI (``stats.hierarchical_ci``): seeds resampled, and the episodes, one draw
    for all seeds where every seed ran the same ones (the suite's design), else each
    seed's own."""
    matrix = by_run(part, column)
    if matrix is not None and not matrix.isna().to_numpy().any():
        return stats.hierarchical_ci(matrix.to_numpy(), shared=True)
    runs = [g[column].to_numpy(float) for _, g in part.groupby(run_unit(part), sort=True)]
    return stats.hierarchical_ci(runs)


def write_table(
    table: TableDef,
    frame: pd.DataFrame,
    verdicts: list[str],
    out_dir: Path,
    profile=None,
    root: Path | None = None,
) -> None:
    note = (
        "Columns marked *paper* are the paper's reported numbers (results/paper/"
        f"{table.paper_file}); columns marked *ours* are, over the evaluation episodes "
        f"({', '.join(table.splits_for(profile))}) of a row's runs, the interquartile mean of "
        "the seeds' means (one seed: its episodes' mean; Agarwal et al. 2021) [95% "
        "hierarchical bootstrap CI: seeds resampled, then each seed's episodes, so the "
        "interval holds both the seed and the episode variance]; the seeds and episodes "
        "columns say how many are behind each cell (episodes per seed). They come from the "
        "recorded runs in results/runs/ and their evaluation records in results/evals/ "
        "(`benchmark eval`: a trained run evaluated on another task or split; its "
        "source.json names the run; each record's meta.json holds its command line and git "
        "commit); records made from an uncommitted tree or with `--set` overrides are left "
        "out. Rows marked *shuffled goal* are the same agent and episodes with the goal "
        "image of another episode from another scene: an agent uses the goal only if it "
        "beats them. A claim compares its two rows by the paired hierarchical bootstrap of "
        "their per-episode difference on the episodes both rows' seeds share (unpaired, and "
        "said so, where they share none): it agrees or disagrees where the difference's 95% "
        "CI excludes 0, calls the rows equal (a disagreement with 'better') where the CI "
        f"lies within +-{stats.EQUIVALENCE_MARGIN:g} (2 points of SR), and is inconclusive "
        "otherwise; the Holm-corrected verdict holds the table's tested claims to a "
        "family-wise 5% (docs/statistics.md)."
    )
    missing = fill_commands(table, frame, profile, root)
    todo = (
        [
            "",
            "Not run yet (the command that fills each row):",
            *(f"- {label}: `{cmd}`" for label, cmd in missing),
        ]
        if missing
        else []
    )
    md = [f"# {table.title}", "", _markdown(frame), "", note, *todo, "", "Claims:", *verdicts, ""]
    atomic_write_bytes(out_dir / f"{table.name}.md", "\n".join(md).encode())
    atomic_write_bytes(out_dir / f"{table.name}.csv", frame.to_csv(index=False).encode())
    tex = frame.to_latex(index=False, escape=True, caption=table.title, label=f"tab:{table.name}")
    atomic_write_bytes(out_dir / f"{table.name}.tex", tex.encode())


def admitted(
    episodes: pd.DataFrame,
    include: frozenset[str] = frozenset(),
    echo: Callable[[str], None] = print,
) -> pd.DataFrame:
    """The episodes of records a table may print: not those made from an uncommitted tree
    (``"dirty"`` in ``include`` admits them) or with ``--set`` overrides beyond their
    profile's (``"overrides"``); each record left out is named once."""
    if episodes.empty:
        return episodes
    keep = pd.Series(True, index=episodes.index)
    for what, mask, flag in (
        ("made from an uncommitted tree", episodes["run_dirty"].astype(bool), "--include-dirty"),
        (
            "recorded with --set overrides",
            episodes["run_overrides"].fillna("") != "",
            "--include-overrides",
        ),
    ):
        if flag.removeprefix("--include-") in include or not mask.any():
            continue
        names = sorted({Path(d).name for d in episodes.loc[mask, "run_dir"]})
        echo(
            f"note: {len(names)} record(s) {what} left out of the tables ({', '.join(names)});"
            f" {flag} prints them, marked"
        )
        keep &= ~mask
    return episodes[keep]


def table_episodes(
    root: Path,
    profile: str | None = None,
    include: frozenset[str] = frozenset(),
    echo: Callable[[str], None] = print,
) -> pd.DataFrame:
    """The recorded episodes the tables of ``profile`` read (None: every profile's but
    smoke's), :func:`admitted`."""
    episodes = load_runs(root)
    if profile is None and not episodes.empty:
        episodes = episodes[episodes["run_profile"] != "smoke"]
    if profile is not None and not episodes.empty:  # with its tables' budget profiles
        episodes = episodes[episodes["run_profile"].isin(budget_profiles(profile))]
    return admitted(episodes, include, echo)


def tables_dir(root: Path, profile: str | None) -> Path:
    """Where :func:`build_all` writes the tables of ``profile``."""
    return root / "tables" if profile is None else root / "tables" / profile


def build_all(
    tables: tuple[TableDef, ...],
    root: Path | None = None,
    profile: str | None = None,
    echo: Callable[[str], None] = print,
    include: frozenset[str] = frozenset(),
) -> list[Path]:
    """Write every table. Without ``profile``: all runs except smoke runs (pipeline checks,
    not results) into ``results/tables/``; with one: only that profile's runs into
    ``results/tables/<profile>/`` (so ``nox -s ablations`` on smoke never replaces them).
    Records made from an uncommitted tree or with ``--set`` overrides are left out unless
    ``include`` names them (``"dirty"``, ``"overrides"``; :func:`admitted`)."""
    root = root or results_root()
    episodes = table_episodes(root, profile, include, echo)
    out_dir = tables_dir(root, profile)
    from benchmark.report.figures import curve_figure, sr_vs_params

    written = []
    for table in tables:
        frame, verdicts = build_table(table, episodes, paper_root(root), profile)
        write_table(table, frame, verdicts, out_dir, profile, root)
        try:
            curves = curve_figure(table, episodes, out_dir, profile)
        except Exception as err:  # noqa: BLE001 - the tables matter more than the picture
            echo(f"warning: no curve figure for {table.name}: {err}")
            curves = None
        if curves is not None:
            written.append(curves)
        echo(f"## {table.title}\n{_markdown(frame)}\n" + "\n".join(verdicts))
        written.append(out_dir / f"{table.name}.md")

    split = "rooms/val" if profile == "mini" else "houses/val"
    title = f"ImageNav SR against parameter count (ours, {profile or 'all'} runs, {split})"
    figure = sr_vs_params(episodes, out_dir / "sr_vs_params.png", split, title, profile)
    return written + ([figure] if figure else [])


def _markdown(frame: pd.DataFrame) -> str:
    # disable_numparse keeps the paper's numbers as printed ("13.0", not "13").
    return frame.to_markdown(index=False, disable_numparse=True)
