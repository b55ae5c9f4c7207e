"""What a results table is made of: its rows, the paper's claims it tests, its definition, and
which recorded episodes fill a row (:func:`select`).

``benchmark/report/table_defs.py`` defines the paper's tables with these;
``benchmark/report/tables.py`` builds them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pandas as pd

from benchmark.core.registry import PROFILES, TASKS, default_trainer, load_builtins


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


#: (profile, table budget) -> the profile whose runs such a table reads under it.
BUDGETS = {("paper", "ablation"): "paper-ablation"}
#: A budget's profile -> the profile it derives from (its splits are that profile's).
BASE_PROFILE = {to: frm for (frm, _), to in BUDGETS.items()}


def budget_profiles(profile: str | None) -> set[str]:
    """``profile`` and the profiles its tables' budgets map to."""
    return {profile, *(to for (frm, _), to in BUDGETS.items() if frm == profile)} - {None}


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
    budget: str = "main"
    """``main`` or ``ablation``: the paper trains its ablations (sec. 4.3, Tables 3-7 and
    supp. Tables 2-5) for 50M steps and its main results for 500M; under ``paper`` an
    ablation table's runs are those of the ``paper-ablation`` profile (:data:`BUDGETS`)."""

    def run_profile(self, profile: str | None) -> str | None:
        """The profile of the runs this table reads (and its commands make) under
        ``profile``: the profile itself, or its budget's (``paper`` -> ``paper-ablation``)."""
        return BUDGETS.get((profile, self.budget), profile)

    def splits_for(self, profile: str | None) -> tuple[str, ...]:
        if self.settings:
            return tuple(split for _, split in self.settings)
        return self.profile_splits.get(BASE_PROFILE.get(profile, profile) or "", self.splits)

    def groups(self, profile: str | None) -> tuple[tuple[str, tuple[str, ...]], ...]:
        """``(setting, splits)`` per column group (setting ``""``: the paper has none)."""
        if self.settings:
            return tuple((setting, (split,)) for setting, split in self.settings)
        return (("", self.splits_for(profile)),)


def select(episodes: pd.DataFrame, row: Row, splits: tuple[str, ...], profile: str | None):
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
        trainer = profile_trainer(prof, task)
        if trainer is not None:
            mask &= (episodes["run_profile"] != prof) | episodes["run_trainer"].isin(
                [trainer, "none"]
            )
    return episodes[mask]


def profile_trainer(profile: str, task: str) -> str | None:
    """The trainer a run of ``task`` uses under ``profile`` by default (None: unknown)."""
    load_builtins()
    if profile not in PROFILES.names() or task not in TASKS.names():
        return None
    trainer = default_trainer(profile, task)
    return None if trainer == "none" else trainer  # a task without a default trainer
