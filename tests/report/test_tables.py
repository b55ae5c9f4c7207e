"""Tables: ours beside the paper's, claims checked on our numbers."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark import reporting
from benchmark.core import config as c
from benchmark.core.runs import Run, profile_config
from benchmark.report.table_defs import FUSION
from benchmark.report.tables import build_all
from tests.support.workspace import complete_episodes

PAPER = Path(__file__).resolve().parents[2] / "results" / "paper"


def fake_run(
    agent: str,
    successes: list[float],
    profile: str = "mini",
    trainer: str | None = None,
    shuffled: list[float] | None = None,
) -> None:
    # the profile's own trainer for imagenav unless told: mini = dagger, smoke = ppo
    trainer = trainer or ("dagger" if profile == "mini" else "ppo")
    cfg = profile_config(
        c.RunConfig(task="imagenav", agent=agent, profile=profile, trainer=trainer)
    )  # as `benchmark run` makes it
    rows = [(s, "") for s in successes] + [(s, "shuffled-goal") for s in shuffled or []]
    n = len(rows)
    episodes = pd.DataFrame(
        {
            "task": "imagenav",
            # mini's fusion table reads its rung (rooms/val); the others houses/val
            "dataset": "rooms" if profile == "mini" else "houses",
            "split": "val",
            "difficulty": ["easy"] * n,
            "episode_id": [str(i % len(successes)) for i in range(n)],
            "control": [ctl for _, ctl in rows],
            "success": [s for s, _ in rows],
            "spl": [s * 0.5 for s, _ in rows],
            "soft_spl": [0.5] * n,
        }
    )
    reporting.record_evaluation(Run.open(cfg), complete_episodes(episodes), wall_seconds=0.1)


def record_eval(results_dir: Path, cfg: c.RunConfig, episodes: pd.DataFrame, name: str):
    """An evaluation record (results/evals/) of the run ``cfg`` names."""
    run = Run.open(profile_config(cfg), root=results_dir / "evals", name=name)
    source = {"source": {"run": f"imagenav__{cfg.agent}"}}
    reporting.record_evaluation(run, complete_episodes(episodes), wall_seconds=0.1, extra=source)


def cross_domain_frame(results_dir: Path) -> pd.DataFrame:
    """Table 2 under mini, built from results_dir's records and read back from its CSV."""
    from benchmark.report.table_defs import CROSS_DOMAIN

    build_all((CROSS_DOMAIN,), root=results_dir, profile="mini", echo=lambda _: None)
    return pd.read_csv(results_dir / "tables" / "mini" / "cross_domain.csv").set_index("method")


def test_fusion_table_with_and_without_runs(results_dir, cli):
    shutil.copytree(PAPER, results_dir / "paper")
    fake_run("ef", [1.0, 1.0, 0.0, 1.0], shuffled=[0.0, 0.0, 0.0, 1.0])
    fake_run("baseline", [0.0, 0.0, 1.0, 0.0])
    fake_run("mf", [1.0, 1.0, 1.0, 1.0], profile="smoke")  # filtered out below
    fake_run("sf", [0.0, 1.0, 0.0, 1.0], trainer="ppo")  # not mini's trainer: not in mini
    lines: list[str] = []
    written = build_all((FUSION,), root=results_dir, profile="mini", echo=lines.append)
    assert written[0] == results_dir / "tables" / "mini" / "fusion.md"
    md = written[0].read_text()
    assert "78.9" in md and "13.0" in md  # the paper's, as printed
    assert "75.0 [" in md and "25.0 [" in md  # ours, with a CI
    assert (
        "EF beats late fusion on SR: inconclusive (ours points the same way) (SR 75.0 vs 25.0; "
        "difference +50.0 [" in md
    )
    assert "paired over 4 episodes x 1 vs 1 seeds); Holm-corrected over the table's claims" in md
    assert "MF beats late fusion on SR: untested (missing runs)" in md
    assert "rooms/val" in md  # the note names the splits behind our numbers
    frame = pd.read_csv(results_dir / "tables" / "mini" / "fusion.csv").set_index("method")
    assert frame.loc["FGPrompt-MF (mid fusion)", "SR (ours)"] == "not run"
    assert frame.loc["FGPrompt-SF (skip fusion)", "SR (ours)"] == "not run"
    # the control row holds the same run's shuffled-goal episodes, not its own-goal ones
    assert frame.loc["FGPrompt-EF (shuffled goal)", "SR (ours)"].startswith("25.0 [")
    assert frame.loc["FGPrompt-EF (early fusion)", "SR (ours)"].startswith("75.0 [")
    assert (
        "control: FGPrompt-EF beats its shuffled-goal control on SR: inconclusive (ours points "
        "the same way)"
    ) in md
    tex = results_dir / "tables" / "mini" / "fusion.tex"
    assert tex.read_text().startswith("\\begin{table}")
    code, out, _ = cli("tables")  # all runs but smoke ones: MF's smoke run does not count
    assert code == 0 and "MF beats late fusion on SR: untested" in out
    assert (results_dir / "tables" / "fusion.md").exists()
    assert "100.0 [" not in out and "75.0 [" not in out  # houses/val: mini has none here
    code, out, _ = cli("tables", "--profile", "smoke")  # ...unless asked for: MF's 4/4
    assert code == 0 and "100.0 [" in out
    assert (results_dir / "tables" / "smoke" / "fusion.md").exists()


def test_setting_columns_read_each_setting_s_split_and_paper_only_rows(results_dir):
    """Table 2's layout: a column group per paper setting (MP3D, HM3D), each from its own
    split, evaluation records (results/evals/) read beside runs, other methods' rows the
    paper's only."""

    shutil.copytree(PAPER, results_dir / "paper")
    runs = (
        ("mf", [1.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
        ("baseline", [0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]),
    )
    for agent, large, novel in runs:
        cfg = c.RunConfig(task="imagenav", agent=agent, profile="mini", trainer="dagger")
        n = len(large) + len(novel)
        episodes = pd.DataFrame(
            {
                "task": "imagenav",
                "dataset": ["houses-large"] * 4 + ["houses-novel"] * 4,
                "split": "val",
                "difficulty": "easy",
                "episode_id": [str(i) for i in range(n)],
                "control": "",
                "success": large + novel,
                "spl": [0.0] * n,
                "soft_spl": [0.0] * n,
            }
        )
        record_eval(results_dir, cfg, episodes, f"imagenav__{agent}__dagger__mini__seed0__on__x")
    frame = cross_domain_frame(results_dir)
    mf = frame.loc["FGPrompt-MF (mid fusion)"]
    assert mf["SR MP3D (ours)"].startswith("75.0 [") and mf["SR HM3D (ours)"].startswith("25.0 [")
    paper = (mf["SR MP3D (paper (Gibson ->))"], mf["SR HM3D (paper (Gibson ->))"])
    assert tuple(float(v) for v in paper) == (77.6, 76.1)
    assert frame.loc["NRNS (the paper's row)", "SR MP3D (ours)"] == "-"
    assert float(frame.loc["NRNS (the paper's row)", "SR MP3D (paper (Gibson ->))"]) == 9.3
    md = (results_dir / "tables" / "mini" / "cross_domain.md").read_text()
    assert "MF beats ZER-style late fusion on MP3D (SR): ours agrees" in md
    # equal means (25.0 vs 25.0) over 4 episodes: far too wide an interval to call them equal
    assert "MF beats ZER-style late fusion on HM3D (SR): inconclusive (equal means)" in md


def test_column_groups_read_from_different_seeds_say_which(results_dir):
    """A row whose MP3D column comes from seed 0 and HM3D column from seed 1 has one seed
    behind each cell: the seeds column names them per group (and a lone seed other than
    0 by its number)."""
    shutil.copytree(PAPER, results_dir / "paper")
    records = [
        ("mf", 0, "houses-large"),
        ("mf", 1, "houses-novel"),  # groups differ
        ("ef", 0, "houses-large"),
        ("ef", 0, "houses-novel"),  # seed 0 in both
        ("baseline", 1, "houses-large"),
        ("baseline", 1, "houses-novel"),
    ]
    for agent, seed, dataset in records:
        cfg = c.RunConfig(task="imagenav", agent=agent, profile="mini", trainer="dagger", seed=seed)
        episodes = pd.DataFrame(
            {
                "task": "imagenav",
                "dataset": dataset,
                "split": "val",
                "difficulty": "easy",
                "episode_id": [str(i) for i in range(4)],
                "control": "",
                "success": [1.0, 0.0, 0.0, 0.0],
                "spl": 0.0,
                "soft_spl": 0.0,
            }
        )
        name = f"imagenav__{agent}__dagger__mini__seed{seed}__on__imagenav__{dataset}"
        record_eval(results_dir, cfg, episodes, name)
    frame = cross_domain_frame(results_dir)
    mf = frame.loc["FGPrompt-MF (mid fusion)"]
    assert mf["seeds"] == "per column group: MP3D: seed 0; HM3D: seed 1"
    assert str(frame.loc["FGPrompt-EF (early fusion)", "seeds"]) == "1"
    assert frame.loc["ZER-style late fusion (baseline)", "seeds"] == "seed 1"  # not seed 0
    # one seed per cell: the episodes' interval, not an IQM over seeds
    assert mf["SR MP3D (ours)"].startswith("25.0 [") and mf["SR HM3D (ours)"].startswith("25.0 [")


def test_a_split_b_row_reads_each_column_group_s_split_b(results_dir):
    """In a table of column groups, a split-B row reads every group's second sampler
    (``houses-large/val-b``), never the split-A episodes beside it, and the command that
    fills it evaluates the split-B splits."""
    import dataclasses

    from benchmark.report.fill import fill_commands, row_commands
    from benchmark.report.loading import load_runs
    from benchmark.report.model import Row
    from benchmark.report.tables import build_table
    from benchmark.report.transfer_tables import CROSS_DOMAIN

    shutil.copytree(PAPER, results_dir / "paper")
    label = "FGPrompt-EF (split B)"
    table = dataclasses.replace(
        CROSS_DOMAIN, rows=(*CROSS_DOMAIN.rows, Row(label, None, "imagenav", "ef", split_b=True))
    )
    cfg = c.RunConfig(task="imagenav", agent="ef", profile="mini", trainer="dagger")
    for split, success in (("val", 1.0), ("val-b", 0.0)):
        episodes = pd.DataFrame(
            {
                "task": "imagenav",
                "dataset": "houses-large",
                "split": split,
                "difficulty": "easy",
                "episode_id": [str(i) for i in range(4)],
                "control": "",
                "success": success,
                "spl": 0.0,
                "soft_spl": 0.0,
            }
        )
        record_eval(results_dir, cfg, episodes, f"imagenav__ef__dagger__mini__seed0__on__{split}")
    frame, _ = build_table(table, load_runs(results_dir), results_dir / "paper", "mini")
    frame = frame.set_index("method")
    assert frame.loc["FGPrompt-EF (early fusion)", "SR MP3D (ours)"].startswith("100.0")
    assert frame.loc[label, "SR MP3D (ours)"].startswith("0.0 [")  # split B's episodes only
    assert frame.loc[label, "SR HM3D (ours)"] == "not run"  # no houses-novel/val-b record
    commands = row_commands(table, table.rows[-1], "mini")
    assert ("eval.splits=houses-novel/val-b") in commands[2]
    # the run recorded (its checkpoint not here): the cells still missing name a retrain,
    # then one evaluation per group that reads "not run", each of its split B
    fake_run("ef", [1.0, 0.0])
    fill = dict(fill_commands(table, frame.reset_index(), "mini", results_dir))[label]
    assert fill.startswith("python -m benchmark run --task imagenav --agent ef")
    assert "eval.splits=houses-novel/val-b" in fill and "houses-pybullet/val-b" in fill
    assert "houses-large" not in fill  # that group's cells are filled
    with pytest.raises(ValueError, match="split B exists for val splits only"):
        table.rows[-1].reads(("houses/train",))


def test_rows_without_runs_name_the_command_that_fills_them(results_dir):
    from benchmark.report.table_defs import CAMERA_PERTURBED

    shutil.copytree(PAPER, results_dir / "paper")
    fake_run("ef", [1.0, 0.0])
    # Without its checkpoint (checkpoints are not committed) the run must be retrained
    # before it can be evaluated: the command says so.
    build_all((CAMERA_PERTURBED,), root=results_dir, profile="mini", echo=lambda _: None)
    perturbed = (results_dir / "tables" / "mini" / "camera_perturbed.md").read_text()
    assert (
        "- FGPrompt-EF (early fusion): `python -m benchmark run --task imagenav --agent ef "
        "--profile mini --overwrite && python -m benchmark eval --run "
        "imagenav__ef__dagger__mini__seed0 --task imagenav-perturbed`" in perturbed
    )
    run_dir = results_dir / "runs" / "imagenav__ef__dagger__mini__seed0"
    (run_dir / "checkpoint.pt").write_bytes(b"weights")
    build_all((FUSION, CAMERA_PERTURBED), root=results_dir, profile="mini", echo=lambda _: None)
    fusion = (results_dir / "tables" / "mini" / "fusion.md").read_text()
    assert (
        "- FGPrompt-MF (mid fusion): `python -m benchmark run --task imagenav --agent mf "
        "--profile mini`" in fusion
    )
    assert "FGPrompt-EF (early fusion): `" not in fusion  # recorded: no command
    perturbed = (results_dir / "tables" / "mini" / "camera_perturbed.md").read_text()
    assert (
        "- FGPrompt-EF (early fusion): `python -m benchmark eval --run "
        "imagenav__ef__dagger__mini__seed0 --task imagenav-perturbed`" in perturbed
    )
    assert "(shuffled goal): `" not in perturbed  # controls come with their agent's run


def test_the_sweep_runs_each_run_once_then_evaluates_what_runs_do_not_cover():
    from benchmark.report.fill import table_commands
    from benchmark.report.table_defs import TABLES

    mini = table_commands(TABLES, "mini")
    kinds = [c[0] for c in mini]
    assert kinds == sorted(kinds, key=lambda k: k == "eval") and len(set(mini)) == len(mini)
    assert ("run", "--task", "imagenav", "--agent", "ef", "--profile", "mini") in mini
    assert (
        "eval",
        "--run",
        "imagenav__ef__dagger__mini__seed0",
        "--task",
        "imagenav-perturbed",
    ) in mini
    for split in ("houses-large/val", "houses-novel/val", "houses-pybullet/val"):
        # mini evaluates its rung and houses/val only: one record per column group
        assert (
            "eval",
            "--run",
            "imagenav__blind__none__mini__seed0",
            "--set",
            f"eval.splits={split}",
        ) in mini
    assert not any(c[0] == "run" and c[2] == "imagenav-perturbed" for c in mini)
    # the paper profile's imagenav runs evaluate houses-large/novel themselves: no eval
    paper = table_commands(TABLES, "paper")
    assert not any(c[-1].startswith("eval.splits=houses-") for c in paper if c[0] == "eval")
    assert (
        "eval",
        "--run",
        "imagenav__mf__ddppo__paper__seed0",
        "--task",
        "imagenav-perturbed",
    ) in paper


def test_several_seeds_give_the_iqm_over_runs_and_its_interval(results_dir):
    from benchmark.report import stats

    shutil.copytree(PAPER, results_dir / "paper")
    per_seed = {0: [1.0, 0.0, 0.0, 0.0], 1: [1.0, 1.0, 0.0, 0.0], 2: [1.0, 1.0, 1.0, 1.0]}
    for seed, successes in per_seed.items():
        cfg = c.RunConfig(task="imagenav", agent="ef", profile="mini", trainer="dagger", seed=seed)
        episodes = pd.DataFrame(
            {
                "task": "imagenav",
                "dataset": "rooms",
                "split": "val",
                "difficulty": "easy",
                "episode_id": [str(i) for i in range(4)],
                "control": "",
                "success": successes,
                "spl": successes,
                "soft_spl": successes,
            }
        )
        reporting.record_evaluation(
            Run.open(profile_config(cfg)), complete_episodes(episodes), wall_seconds=0.1
        )
    build_all((FUSION,), root=results_dir, profile="mini", echo=lambda _: None)
    frame = pd.read_csv(results_dir / "tables" / "mini" / "fusion.csv").set_index("method")
    row = frame.loc["FGPrompt-EF (early fusion)"]
    # every seed ran the same 4 episodes: seeds and one set of episodes resampled
    mean, lo, hi = stats.hierarchical_ci(np.array(list(per_seed.values())), shared=True)
    assert row["seeds"] == 3 and row["SR (ours)"] == stats.format_ci(mean, lo, hi, 100.0, 1)
    assert str(row["episodes"]) == "4"  # per seed
    # seeds and their episodes resampled: wider than the seeds' range (0.25 to 1.0), which a
    # bootstrap over 3 run means alone returns
    assert lo < 0.25 and mean == pytest.approx(0.5833, abs=1e-3)


def test_every_table_names_the_paper_s_rows_and_claims_its_own_rows():
    from benchmark.core.registry import load_builtins, resolve_agent
    from benchmark.report.table_defs import TABLES

    load_builtins()
    assert len({t.name for t in TABLES}) == len(TABLES)
    for table in TABLES:
        paper = pd.read_csv(PAPER / table.paper_file, dtype=str, keep_default_na=False)
        labels = [r.label for r in table.rows]
        assert len(set(labels)) == len(labels), table.name
        for row in table.rows:
            if row.paper_method is not None:
                assert row.paper_method in set(paper["method"]), (table.name, row.paper_method)
            if row.paper_setting is not None:
                mine = paper[paper["method"] == row.paper_method]
                assert row.paper_setting in set(mine["setting"]), (table.name, row.label)
            if row.agent:
                resolve_agent(row.agent)  # a registered agent[:variant]
        metrics = {f"{m} {s}".strip() for m, _ in table.metrics for s, _ in table.groups(None)}
        for claim in table.claims:
            assert {claim.better, claim.worse} <= set(labels) and claim.metric in metrics, claim


def test_evaluated_splits_follow_the_target_tasks_own_settings():
    """As benchmark eval does: mini's instance-imagenav evaluates houses/val only, while an
    imagenav-perturbed evaluation keeps the run's own splits."""
    from benchmark.report.fill import evaluated_splits

    assert evaluated_splits("mini", "imagenav") == ("rooms/val", "houses/val")
    assert evaluated_splits("mini", "imagenav", "instance-imagenav") == ("houses/val",)
    assert evaluated_splits("mini", "imagenav", "imagenav-perturbed") == ("rooms/val", "houses/val")


def test_a_run_of_another_trainer_is_not_pooled_with_the_profile_s_own(results_dir):
    """A PPO fine-tune of an agent is not a seed of its run under the profile's trainer:
    neither the profile's table nor the table of all runs pools the two."""
    shutil.copytree(PAPER, results_dir / "paper")
    # the fusion table under paper reads its 50M runs: paper-ablation's trainer is DD-PPO
    fake_run("ef", [1.0, 1.0, 1.0, 1.0], profile="paper-ablation", trainer="ddppo")
    fake_run("ef", [0.0, 0.0, 0.0, 0.0], profile="paper-ablation", trainer="ppo-ft")
    for profile in (None, "paper"):
        md = build_all((FUSION,), root=results_dir, profile=profile, echo=lambda _: None)[0]
        frame = pd.read_csv(md.with_suffix(".csv")).set_index("method")
        assert frame.loc["FGPrompt-EF (early fusion)", "SR (ours)"].startswith("100.0 ["), profile


def test_verdicts_come_from_the_paired_difference_and_holm():
    """A claim reads the paired difference's interval (excludes 0: decided), calls rows whose
    interval lies within the margin equal, and prints Holm's corrected verdict beside."""
    from benchmark.report import stats
    from benchmark.report.claims import _verdict
    from benchmark.report.model import Claim

    claim = Claim("A beats B", "A", "B", "SR")
    apart = stats.Difference(0.093, 0.011, 0.18, 0.01, True, 100, (3, 3))
    line = _verdict(claim, (apart, 0.143, 0.05), 0.04)
    assert line.startswith(
        "- A beats B: ours agrees (SR 14.3 vs 5.0; difference +9.3 [+1.1, "
        "+18.0], p = 0.010, paired over 100 episodes x 3 vs 3 seeds)"
    )
    assert line.endswith("Holm-corrected over the table's claims: ours agrees (p = 0.040)")
    assert "inconclusive (p = 0.060)" in _verdict(claim, (apart, 0.143, 0.05), 0.06)
    against = stats.Difference(-0.09, -0.18, -0.01, 0.01, True, 100, (1, 1))
    assert ": ours disagrees (" in _verdict(claim, (against, 0.05, 0.14), 0.01)
    equal = stats.Difference(0.0, -0.015, 0.015, 1.0, True, 1000, (1, 1))
    assert "ours disagrees: equal within +-0.02" in _verdict(claim, (equal, 0.2, 0.2), 1.0)
    wide = stats.Difference(0.0, -0.3, 0.3, 1.0, True, 10, (1, 1))
    assert "inconclusive (equal means)" in _verdict(claim, (wide, 0.2, 0.2), 1.0)
    unpaired = stats.Difference(0.2, 0.1, 0.3, 0.001, False, 0, (1, 2))
    assert "unpaired: the rows share no episodes" in _verdict(claim, (unpaired, 0.4, 0.2), 0.01)
    # lower is better (rearrangement's E, 2 digits): printed as measured, A - B
    fewer = Claim("A needs fewer", "A", "B", "E", lower_is_better=True)
    holds = stats.Difference(0.4, 0.2, 0.6, 0.001, True, 50, (1, 1))  # B - A, as the claim reads
    line = _verdict(fewer, (holds, 0.1, 0.5), 0.001, scale=1.0)
    assert "ours agrees (E 0.10 vs 0.50; difference -0.40 [-0.60, -0.20]" in line
    assert "untested" in _verdict(fewer, None, float("nan"), scale=1.0)


def test_a_claim_pairs_the_rows_episodes_and_falls_back_when_they_share_none():
    """Pairing removes the episodes' shared difficulty: B fails exactly where A fails plus a
    few more, which the rows' own intervals cannot separate and the paired test does."""
    from benchmark.report.claims import compare

    rng = np.random.default_rng(0)
    hard = rng.random(200) < 0.5
    a = np.where(hard, 0.0, 1.0)
    b = a.copy()
    b[np.flatnonzero(a)[:12]] = 0.0  # 12 of A's successes fail for B

    def frame(v, seed=0, ids=None):
        ids = ids if ids is not None else [str(i) for i in range(len(v))]
        return pd.DataFrame(
            {
                "run_seed": seed,
                "dataset": "rooms",
                "split": "val",
                "difficulty": "easy",
                "episode_id": ids,
                "success": v,
            }
        )

    d = compare(frame(a), frame(b), "success")
    assert d.paired and d.episodes == 200 and d.diff == pytest.approx(0.06) and d.lo > 0
    # the same numbers on episodes the rows do not share: unpaired, and inconclusive
    other = frame(b, ids=[f"x{i}" for i in range(200)])
    u = compare(frame(a), other, "success")
    assert not u.paired and u.diff == pytest.approx(0.06) and u.lo < 0 < u.hi
    # several seeds: pairs on the episodes every seed of both rows has
    two = pd.concat([frame(a, 0), frame(a, 1).iloc[:150]])
    assert compare(two, frame(b), "success").episodes == 150


def test_a_collapsed_policy_is_named_and_its_claims_are_left_out():
    """A learned row whose every episode has the same length acts alike whatever it sees:
    its claims are left out (not decided, not in Holm's family), with the reason."""
    from benchmark.report.claims import COLLAPSE_MIN_EPISODES, collapse, verdicts
    from benchmark.report.model import Claim

    n = COLLAPSE_MIN_EPISODES
    rng = np.random.default_rng(1)

    def rows(trainer, lengths, success):
        return pd.DataFrame(
            {
                "run_trainer": trainer,
                "run_seed": 0,
                "dataset": "tabletop",
                "split": "val",
                "difficulty": "1 moved",
                "episode_id": [str(i) for i in range(len(lengths))],
                "num_decisions": lengths,
                "success": success,
            }
        )

    const = rows("dagger", [3] * n, rng.random(n) < 0.1)
    varied = rows("dagger", [3, 5] * (n // 2), rng.random(n) < 0.9)
    assert collapse(const) == f"every one of its {n} episodes takes 3 decisions"
    assert collapse(varied) is None
    assert collapse(rows("none", [12] * n, np.zeros(n))) is None  # a reference agent
    assert collapse(const.iloc[: n - 1]) is None  # too few episodes to tell
    assert collapse(const.drop(columns="num_decisions")) is None
    claims = (Claim("A beats B", "A", "B", "Success"), Claim("A beats C", "A", "C", "Success"))
    parts = {
        ("A", "Success"): (varied, "success", (0.9, 0.8, 1.0)),
        ("B", "Success"): (const, "success", (0.1, 0.0, 0.2)),
        ("C", "Success"): (rows("none", [12] * n, np.zeros(n)), "success", (0.0, 0.0, 0.0)),
    }
    left_out, tested = verdicts(claims, parts, {"Success": 100.0})
    assert "left out (the row 'B' is a collapsed policy: every one of its 20" in left_out
    assert "ours agrees" in tested and "Holm" in tested and "Holm" not in left_out


def test_tables_leave_out_dirty_and_overridden_records_unless_asked(results_dir, cli):
    """A record made from an uncommitted tree, or with --set overrides beyond its profile's,
    never fills a cell by default; each is named once, and the --include flags print it
    marked."""
    shutil.copytree(PAPER, results_dir / "paper")
    fake_run("ef", [1.0, 1.0, 0.0, 1.0])
    fake_run("mf", [1.0, 0.0, 0.0, 0.0])
    mf = results_dir / "runs" / "imagenav__mf__dagger__mini__seed0" / "meta.json"
    meta = json.loads(mf.read_text())
    meta["sessions"][0]["dirty"] = True
    mf.write_text(json.dumps(meta))
    base = profile_config(
        c.RunConfig(task="imagenav", agent="baseline", profile="mini", trainer="dagger")
    )
    run = Run.open(c.apply_overrides(base, {"il.demos": "10"}))
    episodes = pd.DataFrame(
        {
            "task": "imagenav",
            "dataset": "rooms",
            "split": "val",
            "difficulty": "easy",
            "episode_id": ["0", "1"],
            "control": "",
            "success": [1.0, 1.0],
            "spl": 0.5,
            "soft_spl": 0.5,
        }
    )
    reporting.record_evaluation(run, complete_episodes(episodes), wall_seconds=0.1)
    assert "__set-" in run.id
    code, out, err = cli("tables", "--profile", "mini")
    assert code == 0, err
    frame = pd.read_csv(results_dir / "tables" / "mini" / "fusion.csv").set_index("method")
    assert frame.loc["FGPrompt-EF (early fusion)", "SR (ours)"].startswith("75.0 [")
    assert frame.loc["FGPrompt-MF (mid fusion)", "SR (ours)"] == "not run"
    assert frame.loc["Late Fusion (baseline)", "SR (ours)"] == "not run"
    assert "imagenav__mf__dagger__mini__seed0); --include-dirty prints them" in out
    md = (results_dir / "tables" / "mini" / "fusion.md").read_text()
    # recorded but left out: only a rerun fills the row
    assert "`python -m benchmark run --task imagenav --agent mf --profile mini --overwrite`" in md
    assert f"({run.id}); --include-overrides prints them" in out
    code, out, err = cli("tables", "--profile", "mini", "--include-dirty", "--include-overrides")
    assert code == 0, err
    frame = pd.read_csv(results_dir / "tables" / "mini" / "fusion.csv").set_index("method")
    assert frame.loc["FGPrompt-MF (mid fusion)", "SR (ours)"].endswith("(dirty tree)")
    assert frame.loc["Late Fusion (baseline)", "SR (ours)"].endswith("(--set il.demos=10)")
    assert "left out" not in out


def test_under_paper_the_ablation_tables_read_the_50m_runs(results_dir):
    """Paper sec. 4.3: the ablations (Table 3 among them) train for 50M steps, the main
    results for 500M: under ``paper`` the fusion table reads ``paper-ablation`` runs and
    the SOTA table the ``paper`` ones, and each table's commands make those runs."""
    from benchmark.report.fill import table_commands
    from benchmark.report.table_defs import SOTA_GIBSON

    shutil.copytree(PAPER, results_dir / "paper")
    fake_run("ef", [1.0, 1.0, 1.0, 0.0], profile="paper-ablation", trainer="ddppo")
    fake_run("ef", [0.0, 0.0, 0.0, 1.0], profile="paper", trainer="ddppo")
    build_all((FUSION, SOTA_GIBSON), root=results_dir, profile="paper", echo=lambda _: None)
    fusion = pd.read_csv(results_dir / "tables" / "paper" / "fusion.csv").set_index("method")
    assert fusion.loc["FGPrompt-EF (early fusion)", "SR (ours)"].startswith("75.0 [")
    sota = (results_dir / "tables" / "paper" / "sota_gibson.md").read_text()
    assert "25.0 [" in sota and "75.0 [" not in sota
    cmds = table_commands((FUSION,), "paper")
    assert ("run", "--task", "imagenav", "--agent", "ef", "--profile", "paper-ablation") in cmds
    assert all("paper-ablation" in c for c in table_commands((FUSION,), "paper"))
    assert not any("paper-ablation" in c for c in table_commands((SOTA_GIBSON,), "paper"))
    cfg = c.RunConfig(task="imagenav", agent="ef", profile="paper-ablation", trainer="ddppo")
    assert profile_config(cfg).train.total_steps == 50_000_000
