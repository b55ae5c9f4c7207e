"""Tables: ours beside the paper's, claims checked on our numbers."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

from benchmark import config as c
from benchmark import reporting
from benchmark.runs import Run
from benchmark.table_defs import FUSION
from benchmark.tables import build_all

PAPER = Path(__file__).resolve().parent.parent / "results" / "paper"


def fake_run(
    agent: str, successes: list[float], profile: str = "mini", trainer: str | None = None
) -> None:
    # the profile's own trainer for imagenav unless told: mini = dagger, smoke = ppo
    trainer = trainer or ("dagger" if profile == "mini" else "ppo")
    cfg = c.RunConfig(task="imagenav", agent=agent, profile=profile, trainer=trainer)
    n = len(successes)
    episodes = pd.DataFrame(
        {
            "task": "imagenav",
            "dataset": "houses",
            "split": "val",
            "difficulty": ["easy"] * n,
            "episode_id": [str(i) for i in range(n)],
            "success": successes,
            "spl": [s * 0.5 for s in successes],
            "soft_spl": [0.5] * n,
        }
    )
    reporting.record_evaluation(Run.open(cfg), episodes, wall_seconds=0.1)


def test_fusion_table_with_and_without_runs(results_dir, cli):
    shutil.copytree(PAPER, results_dir / "paper")
    fake_run("ef", [1.0, 1.0, 0.0, 1.0])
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
        "EF beats late fusion on SR: ours agrees, but the 95% CIs overlap (SR 75.0 vs 25.0)" in md
    )
    assert "MF beats late fusion on SR: untested (missing runs)" in md
    frame = pd.read_csv(results_dir / "tables" / "mini" / "fusion.csv")
    assert frame["method"].iloc[0] == "Late Fusion (baseline)"
    assert frame.loc[frame["method"].str.contains("MF"), "SR (ours)"].item() == "not run"
    assert frame.loc[frame["method"].str.contains("SF"), "SR (ours)"].item() == "not run"
    tex = results_dir / "tables" / "mini" / "fusion.tex"
    assert tex.read_text().startswith("\\begin{table}")
    code, out, _ = cli("tables")  # all runs but smoke ones: MF's smoke run does not count
    assert code == 0 and "MF beats late fusion on SR: untested" in out
    assert (results_dir / "tables" / "fusion.md").exists()
    assert "100.0 [" not in out
    code, out, _ = cli("tables", "--profile", "smoke")  # ...unless asked for: MF's 4/4
    assert code == 0 and "100.0 [" in out
    assert (results_dir / "tables" / "smoke" / "fusion.md").exists()
