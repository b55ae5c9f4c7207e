"""The SR-vs-parameters figure: its points come from the recorded episodes."""

from __future__ import annotations

import pandas as pd
import pytest

from benchmark.report.figures import points, sr_vs_params


def _episodes():
    rows = []
    for agent, seeds, sr in (("ef", (0,), 0.5), ("mf", (0, 1, 2), 0.25), ("blind", (0,), 0.1)):
        for seed in seeds:
            for k in range(20):
                rows.append(
                    dict(
                        task="imagenav",
                        run_task="imagenav",
                        control="",
                        dataset="rooms",
                        split="val",
                        run_agent=agent,
                        run_seed=seed,
                        success=float(k < 20 * sr),
                    )
                )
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


def _axes(xlim=(1.0, 5.0)):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    ax.set_xscale("log")
    ax.set_xlim(*xlim)
    ax.set_ylim(0, 30)
    return fig, ax


def test_labels_of_points_at_one_spot_are_moved_apart():
    from benchmark.report.figures import _label_offsets

    _, ax = _axes()
    pts = pd.DataFrame({"params": [2e6, 2e6, 2e6, 4e6], "sr": [0.1, 0.1, 0.1, 0.2]})
    offsets = _label_offsets(ax, pts, ["mf:layer2", "mf:attention", "ef, 3 seeds", "sf"])
    assert len(set(offsets[:3])) == 3  # three labels at one point: three lines
    assert offsets[3] == 4.0  # a point alone keeps its label's usual place


@pytest.mark.parametrize("params", [0.2e6, 1.6e6, 30e6, 200e6])
def test_a_single_point_still_gets_numbered_x_ticks(tmp_path, monkeypatch, params):
    """Any parameter count, also one between the figure's fixed ticks, gets x tick labels."""
    import matplotlib.pyplot as plt

    from benchmark.report import figures

    pts = pd.DataFrame([dict(agent="ef", params=params, sr=0.2, lo=0.1, hi=0.3, seeds=1)])
    monkeypatch.setattr(figures, "points", lambda *a, **k: pts)
    seen: list[str] = []
    original = plt.Figure.savefig

    def grab(fig, *args, **kwargs):
        fig.canvas.draw()
        ax = fig.axes[0]
        lo, hi = ax.get_xlim()
        seen.extend(
            t.get_text()
            for t in ax.get_xticklabels()
            if t.get_text() and lo <= t.get_position()[0] <= hi
        )
        return original(fig, *args, **kwargs)

    monkeypatch.setattr(plt.Figure, "savefig", grab)
    assert figures.sr_vs_params(_episodes(), tmp_path / "s.png", "rooms/val", "t")
    assert seen, f"no x tick label for a point at {params:g} parameters"
