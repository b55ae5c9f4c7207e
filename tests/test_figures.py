"""The SR-vs-parameters figure: its points come from the recorded episodes."""

from __future__ import annotations

import pandas as pd
import pytest

from benchmark.figures import points, sr_vs_params


def _episodes():
    rows = []
    for agent, seeds, sr in (("ef", (0,), 0.5), ("mf", (0, 1, 2), 0.25), ("blind", (0,), 0.1)):
        for seed in seeds:
            for k in range(20):
                rows.append(dict(task="imagenav", run_task="imagenav", control="", dataset="rooms",
                                 split="val", run_agent=agent, run_seed=seed,
                                 success=float(k < 20 * sr)))  # fmt: skip
    rows.append(
        dict(
            task="imagenav",
            run_task="imagenav",
            control="shuffled-goal",
            dataset="rooms",
            split="val",
            run_agent="ef",
            run_seed=0,
            success=1.0,
        )
    )
    return pd.DataFrame(rows)


def test_points_are_learned_agents_with_their_parameters_and_sr():
    pts = points(_episodes(), "rooms/val", "mini").set_index("agent")
    assert set(pts.index) == {"ef", "mf"}  # the blind agent has no parameters: a line
    # Not counted: the shuffled-goal control, a smoke run, an agent trained on another task.
    assert pts.loc["ef", "sr"] == pytest.approx(0.5)
    assert pts.loc["mf", "seeds"] == 3 and pts.loc["mf", "sr"] == pytest.approx(0.25)
    assert 1e6 < pts.loc["ef", "params"] < pts.loc["mf", "params"] < 3e6
    assert pts.loc["ef", "lo"] <= 0.5 <= pts.loc["ef", "hi"]


def test_the_figure_is_written_or_skipped(tmp_path):
    out = sr_vs_params(_episodes(), tmp_path / "f.png", "rooms/val", "t")
    assert out is not None and out.stat().st_size > 1000
    assert sr_vs_params(_episodes(), tmp_path / "g.png", "houses/val", "t") is None
