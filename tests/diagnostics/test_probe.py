"""The goal-prompting probe: labels, the command end to end, and its errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmark.diagnostics import probe_report
from benchmark.diagnostics.probe import _labels
from benchmark.report.stats import balanced_accuracy, grouped_bootstrap


@pytest.mark.parametrize(
    ("goal", "yaw", "bearing"),
    [
        ((1.0, 0.0), 0.0, 0),
        ((0.0, -1.0), 0.0, 2),
        ((-1.0, 0.0), 0.0, 4),
        ((0.0, 1.0), 0.0, 6),
        ((0.0, -1.0), math.pi / 2, 0),
        ((1.0, -1.0), 0.0, 1),
    ],
)
def test_bearing_bins_follow_miniworld_heading(goal, yaw, bearing):
    # MiniWorld: at yaw 0 a step moves +x; at yaw pi/2 it moves -z (left turns add yaw)
    assert _labels((0.0, 0.0), yaw, goal, 2.5) == (bearing, 2, 0)
    assert _labels((0.0, 0.0), yaw, goal, 0.4)[1:] == (0, 1)


def test_probe_command_writes_a_row_per_agent(cli, results_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    args = ("probe", "--pairs", "24", "--val-pairs", "12", "--epochs", "1", "--no-progress")
    code, _, err = cli(*args, "--agent", "ef", "--agent", "baseline")
    assert code == 0, err
    table = pd.read_csv(results_dir / "probe" / "rooms-64px" / "probe.csv")
    assert list(table["agent"]) == ["ef", "baseline"] and (table["val_pairs"] == 12).all()
    for head in ("bearing", "distance", "stop"):
        assert table[f"{head}_acc"].between(0, 1).all()
        assert (table[f"{head}_lo"] <= table[f"{head}_bacc"]).all()
        assert (table[f"{head}_bacc"] <= table[f"{head}_hi"]).all()
        assert table[f"{head}_chance"].between(0.125, 1).all()
    out = results_dir / "probe" / "rooms-64px"
    assert sorted(p.name for p in (out / "preds").iterdir()) == ["baseline.npz", "ef.npz"]
    md = (out / "probe.md").read_text()
    assert "## Is it an instrument?" in md and "| baseline |" in md
    assert "of 1\n" in md  # one pair of variants compared
    code, _, _ = cli(*args, "--agent", "ef")  # probing again replaces the row, keeps others
    assert code == 0
    again = pd.read_csv(results_dir / "probe" / "rooms-64px" / "probe.csv")
    assert sorted(again["agent"]) == ["baseline", "ef"]
    from benchmark.commands.probe import _agents

    variants = {a for _, agents in probe_report.ablation_sections() for a in agents}
    assert sorted(_agents(["ablations"])) == sorted(variants)
    code, _, err = cli(*args, "--agent", "blind")
    assert code == 2 and "reference agent" in err
    code, _, err = cli("probe", "--agent", "ef", "--pairs", "0")
    assert code == 2 and "--pairs: must be >= 1, got 0" in err


@settings(max_examples=60, deadline=None)
@given(
    labels=st.lists(st.integers(0, 7), min_size=1, max_size=60),
    constant=st.integers(0, 7),
)
def test_balanced_accuracy_scores_a_constant_answer_at_chance_and_a_perfect_one_at_1(
    labels, constant
):
    label = np.array(labels)
    present = len(np.unique(label))
    constant_score = balanced_accuracy(np.full_like(label, constant), label)
    assert constant_score == pytest.approx((constant in labels) / present)
    assert balanced_accuracy(label.copy(), label) == 1.0
    shuffled = np.random.default_rng(len(labels)).permutation(label)
    assert 0.0 <= balanced_accuracy(shuffled, label) <= 1.0


def test_the_grouped_bootstrap_keeps_groups_together_and_repeats_itself():
    x = np.repeat([0.0, 1.0, 0.0, 1.0], 4)  # four groups of four equal values
    groups = np.arange(16) // 4
    value, lo, hi = grouped_bootstrap(lambda i: x[i].mean(), groups, seed=3)
    assert value == 0.5 and 0.0 <= lo <= value <= hi <= 1.0
    # a resample of whole groups holds a multiple of 4 of each value: means in quarters
    draws = grouped_bootstrap(lambda i: x[i].mean(), groups, seed=3)
    assert draws == (value, lo, hi)
    assert {round(v * 4, 9) % 1 for v in (lo, hi)} == {0.0}


def _preds(pred, label):
    return {"pred_bearing": np.array(pred), "label_bearing": np.array(label)}


def test_paired_difference_is_antisymmetric_and_zero_for_one_variant_against_itself():
    gen = np.random.default_rng(0)
    label = gen.integers(0, 8, 80)
    a = _preds(np.where(gen.random(80) < 0.6, label, 0), label)
    b = _preds(gen.integers(0, 8, 80), label)
    ab, ba = (probe_report.paired_bearing_difference(x, y) for x, y in ((a, b), (b, a)))
    assert ab[0] == pytest.approx(-ba[0]) and ab[1] <= ab[0] <= ab[2]
    assert ab[1] > 0  # a predicts most labels, b guesses
    assert probe_report.paired_bearing_difference(a, a) == (0.0, 0.0, 0.0)
    other = _preds(a["pred_bearing"], np.roll(label, 1))
    assert probe_report.paired_bearing_difference(a, other) is None  # not the same pairs


def test_closed_loop_sr_reads_the_profiles_own_clean_records(tmp_path):
    def record(name, success, argv=()):
        path = tmp_path / name
        path.mkdir()
        agg = {"dataset": "rooms", "split": "val", "control": "", "difficulty": "all"}
        agg |= {"success": success, "success_lo": success, "success_hi": success}
        ident = dict(task="imagenav", agent="mf:depth2", trainer="dagger", profile="mini")
        summary = {**ident, "seed": 0, "episodes": 100, "wall_seconds": 1.0}
        summary |= {"metrics": ["success"], "aggregates": [agg], "overrides": {}}
        (path / "summary.json").write_text(json.dumps(summary))
        session = {"argv": list(argv), "dirty": bool(argv)}
        (path / "meta.json").write_text(json.dumps({"sessions": [session]}))

    record("imagenav__mf-depth2__dagger__mini__seed0", 0.2)
    record("imagenav__mf-depth2__dagger__mini__seed1", 0.1)
    record("imagenav__mf-depth2__dagger__mini__seed2", 0.9, argv=("run",))  # dirty tree
    record("imagenav__mf-depth2__dagger__mini__seed0__set-1234abcd", 0.9)  # another recipe
    assert probe_report.closed_loop_sr(tmp_path, "mf:depth2") == (pytest.approx(0.15), 2)
    assert probe_report.closed_loop_sr(tmp_path, "ef") is None


def test_every_ablation_table_has_a_section_of_learned_variants():
    sections = dict(probe_report.ablation_sections())
    assert sections["Goal-prompting methods on ImageNav"] == ["baseline", "sf", "mf", "ef"]
    assert sections["Table 5: how many ResNet stages FiLM modulates"][1:] == [
        "mf:depth2",
        "mf:depth4",
    ]
    assert all(agents and "blind" not in agents for agents in sections.values())


def test_kendall_ranks_agreeing_orders_at_plus_one_and_reversed_at_minus_one():
    up = [0.1, 0.2, 0.3, 0.4, 0.5]
    tau, p = probe_report.kendall(up, [1.0, 2.0, 3.0, 4.0, 5.0])
    assert tau == pytest.approx(1.0) and 0.0 <= p < 0.1
    assert probe_report.kendall(up, [5.0, 4.0, 3.0, 2.0, 1.0])[0] == pytest.approx(-1.0)
