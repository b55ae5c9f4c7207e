"""Regenerate results tables from recorded runs, with the paper's numbers beside ours.

A :class:`TableDef` says which paper table (``results/paper/<file>.csv``, long format:
method, setting, metric, value, unit, notes) it mirrors, which of our runs fill each row,
and which of the paper's claims it tests. ``build_all`` writes Markdown, LaTeX and CSV
under ``results/tables/``. A cell of one seed is the mean of its run's episodes with a 95%
bootstrap CI over them; a cell of several seeds is the IQM of the runs' means with a 95%
stratified bootstrap CI over runs (``benchmark/stats.py``); the ``seeds`` column says
which. A row without a recorded run says so and names the command that fills it.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from benchmark import stats
from benchmark.core import records
from benchmark.core.records import RecordError
from benchmark.core.runs import (
    atomic_write_bytes,
    paper_root,
    provenance,
    results_root,
    source_started,
)


@dataclass(frozen=True)
class Row:
    label: str
    """Our row label."""
    paper_method: str | None
    """The paper's row label (``method`` column), or None for rows the paper lacks."""
    task: str
    agent: str
    """Our agent[:variant]; ``""`` for another method's row that only the paper has."""
    control: str = ""
    """``""``: the agent as trained; ``shuffled-goal``: its shuffled-goal control rows."""
    trained_on: str = ""
    """The task the agent was trained on when it is evaluated on ``task`` without
    retraining (an evaluation record of ``benchmark eval``); ``""``: trained on ``task``."""
    paper_setting: str | None = None
    """The paper's ``setting`` of this row where its method has several (Table 1: EF with
    ResNet9 or ResNet50, 1 or 4 cameras, split A or B); None: the method's first row."""
    split_b: bool = False
    """Read the table's splits' second episode sampler (``val`` -> ``val-b``, the paper's
    split B) instead of the splits themselves."""

    def splits(self, table: TableDef, profile: str | None) -> tuple[str, ...]:
        """The 'dataset/split's this row reads under ``profile``."""
        return self.reads(table.splits_for(profile))

    def reads(self, splits: tuple[str, ...]) -> tuple[str, ...]:
        """What this row reads for a column group of ``splits``: their split-B samplers
        (``val`` -> ``val-b``) for a split-B row, else the splits themselves."""
        if not self.split_b:
            return splits
        if not all(s.endswith("/val") for s in splits):
            raise ValueError(
                f"split-B row {self.label!r}: split B exists for val splits only, "
                f"got {', '.join(splits)}"
            )
        return tuple(f"{s}-b" for s in splits)


@dataclass(frozen=True)
class Claim:
    text: str
    better: str
    """Row label that should be better..."""
    worse: str
    """...than this one,"""
    metric: str
    """on this metric (lower_is_better flips it)."""
    lower_is_better: bool = False


@dataclass(frozen=True)
class TableDef:
    name: str
    title: str
    paper_file: str
    rows: tuple[Row, ...]
    metrics: tuple[tuple[str, str], ...]
    """(paper metric name, our episode column) pairs."""
    splits: tuple[str, ...] = ("houses/val",)
    claims: tuple[Claim, ...] = ()
    paper_label: str = "paper (Gibson)"
    scale: dict[str, float] = field(default_factory=dict)
    """Our column -> factor to the paper's unit (default 100: fractions to %)."""
    profile_splits: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Profile -> the splits its tables use instead of ``splits`` (mini: its rung)."""
    settings: tuple[tuple[str, str], ...] = ()
    """Column groups ``(paper setting, our 'dataset/split')``, one per ``setting`` of the
    paper's CSV (Table 2: ``("MP3D", "houses-large/val")``); () = one group over the
    splits above."""

    def splits_for(self, profile: str | None) -> tuple[str, ...]:
        if self.settings:
            return tuple(split for _, split in self.settings)
        return self.profile_splits.get(profile or "", self.splits)

    def groups(self, profile: str | None) -> tuple[tuple[str, tuple[str, ...]], ...]:
        """``(setting, splits)`` per column group (setting ``""``: the paper has none)."""
        if self.settings:
            return tuple((setting, (split,)) for setting, split in self.settings)
        return (("", self.splits_for(profile)),)


def load_runs(root: Path | None = None) -> pd.DataFrame:
    """All finished runs' episodes, and those of the evaluation records of trained runs
    on other tasks/splits (``results/evals/``, ``benchmark eval``), one row per episode,
    with run identity columns (``run_source``: the training run of an evaluation record,
    else empty)."""
    root = root or results_root()
    frames = []
    summaries = [
        *sorted((root / "runs").glob("*/summary.json")),
        *sorted((root / "evals").glob("*/summary.json")),
    ]
    for summary_path in summaries:
        record = summary_path.parent
        try:
            summary, df = read_record(record)
        except RecordError as err:  # one bad record only: never a number of a table
            kind = "evaluation record" if record.parent.name == "evals" else "run"
            print(
                f"warning: skipping {kind} {record.name}: {err.path.name}: {err.why}; rerun it "
                "with --overwrite",
                file=sys.stderr,
            )
            continue
        if df is None:
            continue
        source = summary.get("source")
        source = source if isinstance(source, dict) else {}
        stale = _stale(source, root / "runs") if source else None
        if stale:
            print(
                f"warning: skipping evaluation record {summary_path.parent.name}: {stale}; "
                "rerun its benchmark eval with --overwrite",
                file=sys.stderr,
            )
            continue
        for key in ("agent", "trainer", "profile", "seed"):
            df[f"run_{key}"] = summary[key]
        prov = provenance(summary_path.parent)
        src_dir = root / "runs" / str(source.get("run", "")) if source else None
        src = provenance(src_dir) if src_dir and src_dir.is_dir() else None
        changed = {**(src.overrides if src else {}), **prov.overrides}  # the run's, its own
        df["run_dirty"] = prov.dirty or bool(src and src.dirty)
        df["run_overrides"] = ", ".join(f"{k}={v}" for k, v in changed.items())
        df["run_task"] = summary["task"]
        df["run_dir"] = str(summary_path.parent)
        df["run_source"] = source.get("run", "")
        df["run_source_task"] = source.get("task", "")
        frames.append(df)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def read_record(record: Path) -> tuple[dict, pd.DataFrame | None]:
    """A finished record's summary and episodes (None: it has no episode table), both
    checked (``benchmark/core/records.py``): the summary's fields and types, the episode
    table's columns, row count and metric ranges for its task."""
    from benchmark.core.registry import TASKS, load_builtins
    from tasks import contract

    summary = records.read_summary(record)
    if not (record / "episodes.parquet").exists():
        return summary, None
    load_builtins()
    if summary["task"] not in TASKS.names():
        raise RecordError(record / "summary.json", f"task '{summary['task']}' is not registered")
    cls = TASKS.load(summary["task"])
    episodes = records.read_episodes(record, cls, contract.columns(cls), summary["episodes"])
    return summary, episodes


def _stale(source: dict, runs: Path) -> str | None:
    """Why an evaluation record no longer stands for its training run (None: it does, or
    the run is not here to compare with)."""
    run_dir = runs / str(source.get("run", ""))
    if not (run_dir / "meta.json").exists():
        return None
    if source_started(run_dir) != source.get("started"):
        return f"its run {run_dir.name} was retrained after it was recorded"
    return None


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
            part = _select(episodes, row, splits, profile)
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
                    out[f"{key} (ours)"] = stats.format_ci(
                        mean, lo, hi, scale, _digits(scale)
                    ) + _marks(part)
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
    matrix = _by_run(part, column)
    if matrix is not None and not matrix.isna().to_numpy().any():
        return stats.hierarchical_ci(matrix.to_numpy(), shared=True)
    runs = [g[column].to_numpy(float) for _, g in part.groupby(_unit(part), sort=True)]
    return stats.hierarchical_ci(runs)


def _unit(part: pd.DataFrame) -> pd.Series:
    """The trained run each episode row comes from (a seed of its row): an evaluation
    record's training run, else the run's own record."""
    source = part["run_source"].fillna("") if "run_source" in part else ""
    own = part["run_dir"].map(lambda d: Path(d).name) if "run_dir" in part else part["run_seed"]
    return own.where(source == "", source) if isinstance(source, pd.Series) else own


def _by_run(part: pd.DataFrame, column: str) -> pd.DataFrame | None:
    """(training runs x episodes) of ``column``, episodes keyed by ``EPISODE_KEY`` (None:
    the rows carry no episode ids)."""
    keys = [k for k in EPISODE_KEY if k in part]
    if "episode_id" not in keys:
        return None
    frame = part.assign(_unit=_unit(part))
    return frame.pivot_table(index="_unit", columns=keys, values=column, aggfunc="mean")


def _select(episodes: pd.DataFrame, row: Row, splits: tuple[str, ...], profile: str | None):
    if episodes.empty:
        return episodes
    mask = (episodes["run_task"] == row.task) & (episodes["run_agent"] == row.agent)
    trained = episodes.get("run_source_task", pd.Series("", index=episodes.index))
    # a row evaluated elsewhere reads evaluation records of runs trained on that task; any
    # other row the runs of its task (and evaluation records of them on its task)
    mask &= (trained == row.trained_on) if row.trained_on else trained.isin(["", row.task])
    mask &= (episodes["dataset"] + "/" + episodes["split"]).isin(splits)
    control = episodes["control"].fillna("") if "control" in episodes else ""
    mask &= control == row.control
    if profile:
        mask &= episodes["run_profile"] == profile
    # each run under its profile's trainer of the task it was trained on (an evaluation
    # row's own task may have another default): e.g. not a mini PPO or PPO fine-tuning run
    # pooled with the mini DAgger run, in a profile's table or in the table of all runs
    task = row.trained_on or row.task
    for prof in episodes.loc[mask, "run_profile"].unique():
        trainer = _profile_trainer(prof, task)
        if trainer is not None:
            mask &= (episodes["run_profile"] != prof) | episodes["run_trainer"].isin(
                [trainer, "none"]
            )
    return episodes[mask]


def _profile_trainer(profile: str, task: str) -> str | None:
    """The trainer a run of ``task`` uses under ``profile`` by default (None: unknown)."""
    from benchmark.core.registry import PROFILES, TASKS, default_trainer, load_builtins

    load_builtins()
    if profile not in PROFILES.names() or task not in TASKS.names():
        return None
    trainer = default_trainer(profile, task)
    return None if trainer == "none" else trainer  # a task without a default trainer


def _digits(scale: float) -> int:
    """Decimals a cell prints: 1 for percentages, 2 for a metric in its own unit (E)."""
    return 1 if scale == 100.0 else 2


#: What pairs two rows' episodes: the same evaluation episode of the same split.
EPISODE_KEY = ("dataset", "split", "difficulty", "episode_id")


def compare(a: pd.DataFrame, b: pd.DataFrame, column: str, seed: int = 0) -> stats.Difference:
    """``a - b`` on ``column`` for two rows' episodes: the paired hierarchical bootstrap over
    the episodes every training run (seed) of both rows has (``EPISODE_KEY``), else the
    unpaired one."""
    mats = [_by_run(part, column) for part in (a, b)]
    if mats[0] is not None and mats[1] is not None:
        shared = mats[0].columns.intersection(mats[1].columns)
        x, y = (m[shared].dropna(axis=1) for m in mats)
        shared = x.columns.intersection(y.columns)
        if len(shared):
            # the same trained runs behind both rows (an agent and its control): seeds
            # drawn once for both
            same = list(x.index) == list(y.index)
            return stats.paired_difference(
                x[shared].to_numpy(), y[shared].to_numpy(), seed=seed, same_runs=same
            )
    runs = [[g[column].to_numpy(float) for _, g in part.groupby(_unit(part))] for part in (a, b)]
    return stats.unpaired_difference(*runs, seed=seed)


def verdicts(claims: tuple[Claim, ...], parts: dict, scales: dict[str, float]) -> list[str]:
    """One line per claim: the paired difference with its 95% CI and p-value, the verdict it
    gives, and the verdict after Holm's correction over the table's tested claims."""
    diffs = []
    for claim in claims:
        a, b = parts.get((claim.better, claim.metric)), parts.get((claim.worse, claim.metric))
        if a is None or b is None or any(math.isnan(v) for v in (*a[2], *b[2])):
            diffs.append(None)
            continue
        d = compare(a[0], b[0], a[1])
        if claim.lower_is_better:  # the claim's direction: positive = holds
            d = stats.Difference(-d.diff, -d.hi, -d.lo, d.p, d.paired, d.episodes, d.seeds)
        diffs.append((d, a[2][0], b[2][0]))
    adjusted = stats.holm([x[0].p if x else float("nan") for x in diffs])
    return [
        _verdict(c, x, p, scales[c.metric]) for c, x, p in zip(claims, diffs, adjusted, strict=True)
    ]


def _p(p: float) -> str:
    """A bootstrap p-value as printed: below the 4,000 replicates' resolution, a bound."""
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def _decide(d: stats.Difference, p: float | None = None) -> str:
    """``agrees`` / ``disagrees`` / ``equal`` (within the margin) / ``inconclusive`` from the
    difference's CI (``p`` given: from the corrected p-value at 0.05 instead)."""
    apart = (p < 0.05) if p is not None else (d.lo > 0 or d.hi < 0)
    if apart:
        return "agrees" if d.diff > 0 else "disagrees"
    margin = stats.EQUIVALENCE_MARGIN
    return "equal" if -margin <= d.lo and d.hi <= margin else "inconclusive"


_WORDS = {
    "agrees": "ours agrees",
    "disagrees": "ours disagrees",
    "inconclusive": "inconclusive",
    "equal": f"ours disagrees: equal within +-{stats.EQUIVALENCE_MARGIN}",
}


def _verdict(claim: Claim, result, p_holm: float, scale: float = 100.0) -> str:
    """One claim's line (``result``: (difference, better's cell, worse's cell) or None)."""
    if result is None:
        return f"- {claim.text}: untested (missing runs)"
    d, a, b = result
    digits = _digits(scale)
    raw, corrected = _decide(d), _decide(d, p_holm)
    seeds = f"{d.seeds[0]} vs {d.seeds[1]} seeds"
    how = (
        f"paired over {d.episodes} episodes x {seeds}"
        if d.paired
        else f"unpaired: the rows share no episodes; {seeds}"
    )
    sign = -1.0 if claim.lower_is_better else 1.0  # printed as better - worse, as measured
    lo, hi = sorted((sign * d.lo * scale, sign * d.hi * scale))
    nums = (
        f"({claim.metric} {a * scale:.{digits}f} vs {b * scale:.{digits}f}; difference "
        f"{sign * d.diff * scale:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}], "
        f"{_p(d.p)}, {how})"
    )
    line = f"- {claim.text}: {_WORDS[raw]}"
    if raw == "inconclusive":
        way = (
            "equal means"
            if d.diff == 0
            else f"ours points {'the same way' if d.diff > 0 else 'the other way'}"
        )
        line += f" ({way})"
    holm = f"Holm-corrected over the table's claims: {_WORDS[corrected]} ({_p(p_holm)})"
    return f"{line} {nums}; {holm}"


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


def row_commands(table: TableDef, row: Row, profile: str | None) -> list[tuple[str, ...]]:
    """The ``benchmark`` commands (argv after ``python -m benchmark``) that fill ``row``
    under ``profile``, in order: ``run`` of the agent on the task it is trained on, then,
    for a row evaluated elsewhere (``Row.trained_on``, or a table of settings' splits that
    the run's own evaluation does not cover), ``eval`` of that run on what is missing (one
    per column group of a table of settings: a group added later is one more record). A
    control row comes with its agent's run (the same commands); a row of another method
    (no agent) needs none."""
    if not row.agent:
        return []
    from benchmark.core.registry import load_builtins, resolve_agent

    load_builtins()
    spec, variant = resolve_agent(row.agent)
    agent = spec.name if variant == "default" else f"{spec.name}:{variant}"
    prof = profile or "paper"
    source = row.trained_on or row.task
    run = ("run", "--task", source, "--agent", agent, "--profile", prof)
    own = () if row.trained_on else evaluated_splits(prof, source)
    missing = [split for split in row.splits(table, profile) if split not in own]
    if not missing:  # the run's own evaluation covers the row's splits
        return [run]
    evaluate = ("eval", "--run", _profile_run_id(source, agent, prof))
    if row.trained_on:
        evaluate += ("--task", row.task)
    if table.settings:  # one evaluation record per column group (a group can come later)
        return [run, *((*evaluate, "--set", f"eval.splits={split}") for split in missing)]
    if row.split_b:
        evaluate += ("--set", "eval.splits=" + ",".join(missing))
    return [run, evaluate]


def table_commands(tables: tuple[TableDef, ...], profile: str | None) -> list[tuple[str, ...]]:
    """Every command behind ``tables`` once: all runs first, then the evaluations of them."""
    cmds = dict.fromkeys(c for t in tables for r in t.rows for c in row_commands(t, r, profile))
    return sorted(cmds, key=lambda c: c[0] == "eval")  # stable: runs, then evals


def fill_commands(
    table: TableDef, frame: pd.DataFrame, profile: str | None, root: Path | None = None
) -> list:
    """``(row label, command)`` for each of our rows with a ``not run`` cell: the record it
    reads (:func:`row_commands`' last), after the run it evaluates when that is missing."""
    runs = (root or results_root()) / "runs"
    out = []
    for row, (_, cells) in zip(table.rows, frame.iterrows(), strict=True):
        cmds = row_commands(table, row, profile)
        if row.control or not cmds or not (cells == "not run").any():
            continue
        if len(cmds) == 1 and _recorded(runs, cmds[0], profile):
            # recorded, but left out (a dirty tree, --set overrides): only a rerun fills it
            cmds = [(*cmds[0], "--overwrite")]
        if len(cmds) > 1 and (runs / cmds[-1][2] / "summary.json").exists():
            run_dir, retrain = runs / cmds[-1][2], (*cmds[0], "--overwrite")
            cmds = _missing_evaluations(table, row, cells, cmds[1:], profile)
            if not cmds:  # only a rerun of the run fills the groups left
                cmds = [retrain]
            elif (
                (run_dir / "config.json").exists()
                and not (run_dir / "checkpoint.pt").exists()
                and "__none__" not in run_dir.name
            ):
                # its checkpoint is not here (checkpoints are not committed): retrain first
                cmds = [retrain, *cmds]
        out.append((row.label, " && ".join("python -m benchmark " + " ".join(c) for c in cmds)))
    return out


def _profile_run_id(task: str, agent: str, profile: str) -> str:
    """The id of the run ``benchmark run --task T --agent A --profile P`` records (seed 0,
    the profile's trainer, no overrides)."""
    from benchmark.core.config import RunConfig
    from benchmark.core.registry import resolve_agent
    from benchmark.core.runs import profile_config, run_id

    spec, _ = resolve_agent(agent)
    trainer = (_profile_trainer(profile, task) or "none") if spec.trainable else "none"
    cfg = RunConfig(task=task, agent=agent, trainer=trainer, profile=profile)
    return run_id(profile_config(cfg))


def _recorded(runs: Path, cmd: tuple[str, ...], profile: str | None) -> bool:
    """Whether the run that ``benchmark run`` argv ``cmd`` makes has a finished record."""
    args = dict(zip(cmd[1::2], cmd[2::2], strict=False))
    run = _profile_run_id(args["--task"], args["--agent"], profile or "paper")
    return (runs / run / "summary.json").exists()


def _missing_evaluations(
    table: TableDef, row: Row, cells: pd.Series, evaluations: list, profile: str | None
) -> list:
    """The run is recorded: the evaluations still missing. One for a table of one group;
    in a table of column groups, one per group whose cells read ``not run``."""
    if not table.settings:
        return evaluations[-1:]
    wanted = {
        f"eval.splits={row.reads(splits)[0]}"
        for setting, splits in table.groups(profile)
        if any(cells.get(f"{m} {setting} (ours)") == "not run" for m, _ in table.metrics)
    }
    # none: the groups left are ones the run's own evaluation should cover (it was recorded
    # with other eval.splits), which only a rerun of it fills
    return [c for c in evaluations if c[-1] in wanted]


def evaluated_splits(profile: str, task: str, target: str | None = None) -> tuple[str, ...]:
    """The 'dataset/split's a run of ``task`` under ``profile`` evaluates on ``target``
    (default: ``task``): the profile's ``eval.splits`` for ``target`` itself when it has
    its own (mini's instance-imagenav), else those for ``task`` (which carry over to
    ``benchmark eval``), else ``target``'s own evaluation splits."""
    from benchmark.core.registry import PROFILES, TASKS, load_builtins

    load_builtins()
    target = target or task
    if profile not in PROFILES.names() or target not in TASKS.names():
        return ()
    spec = PROFILES.get(profile)
    own = spec.task_overrides.get(target, {}).get("eval.splits") if target != task else None
    splits = own or spec.resolved(task).get("eval.splits")  # as benchmark eval's eval_config
    return tuple(splits) if splits else tuple(f"{d}/{s}" for d, s in TASKS.get(target).eval_splits)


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
    episodes = load_runs(root)
    if profile is None and not episodes.empty:
        episodes = episodes[episodes["run_profile"] != "smoke"]
    if profile is not None and not episodes.empty:
        episodes = episodes[episodes["run_profile"] == profile]
    episodes = admitted(episodes, include, echo)
    out_dir = root / "tables" if profile is None else root / "tables" / profile
    from benchmark.figures import curve_figure, sr_vs_params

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
