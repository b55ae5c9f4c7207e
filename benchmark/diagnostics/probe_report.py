"""The probe's report: is the static probe an instrument that tells fusion variants apart,
and does it rank them as closed-loop navigation does (issue 36 item 6)?

From the probe's rows and each variant's predictions on the shared val pairs
(``preds/AGENT.npz``) it writes one table over every probed variant:

- each head's balanced accuracy with its 95% interval (a bootstrap over val goals) beside
  chance (1/K);
- the bearing head's paired difference to EF on the same pairs (resampling whole goals,
  the pairing kept), which says whether the probe separates two variants;
- each variant's closed-loop SR under the mini protocol (``rooms/val``), the mean over
  its recorded seeds (records made from a committed tree with the profile's own config);

then the ablation tables' rows as sections, Kendall's tau between the probe's bearing
score and the closed-loop SR over the variants that have both, and a scatter plot.
"""

from __future__ import annotations

import io
import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.core import identity, records
from benchmark.core.atomic import atomic_write_bytes
from benchmark.diagnostics.probe import BOOTSTRAP_STREAM, HEADS, goal_groups
from benchmark.report.model import TableDef
from benchmark.report.stats import balanced_accuracy, grouped_bootstrap
from benchmark.report.table_defs import TABLES

#: The reference variant of the paired differences (the paper's headline agent).
REFERENCE = "ef"
#: Closed-loop source: the mini protocol's rung, easy goals, as its ablation tables read.
CLOSED_LOOP = ("mini", "dagger", "rooms", "val")


def save_predictions(out_dir: Path, agent: str, predicted: dict, val: dict) -> Path:
    """Write one variant's val predictions (and the labels, for a self-contained file)."""
    path = out_dir / "preds" / f"{agent.replace(':', '-')}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"pred_{k}": np.asarray(v, np.int8) for k, v in predicted.items()}
    arrays |= {f"label_{k}": np.asarray(val[k], np.int8) for k in HEADS}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())
    return path


def load_predictions(out_dir: Path, agent: str) -> dict[str, np.ndarray] | None:
    path = out_dir / "preds" / f"{agent.replace(':', '-')}.npz"
    if not path.exists():
        return None
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def paired_bearing_difference(
    a: dict[str, np.ndarray], b: dict[str, np.ndarray], seed: int = 0
) -> tuple[float, float, float] | None:
    """Bearing balanced accuracy of ``a`` minus ``b`` on the same val pairs, with its 95%
    interval (whole goals resampled, the pairing kept); None if the pairs differ."""
    label = a["label_bearing"]
    if not np.array_equal(label, b["label_bearing"]):
        return None

    def diff(i):
        return balanced_accuracy(a["pred_bearing"][i], label[i]) - balanced_accuracy(
            b["pred_bearing"][i], label[i]
        )

    return grouped_bootstrap(diff, goal_groups(len(label)), seed=seed, stream=BOOTSTRAP_STREAM)


def closed_loop_sr(runs: Path, agent: str) -> tuple[float, int] | None:
    """The mean over recorded seeds of ``agent``'s mini SR on ``rooms/val`` (the profile's
    own runs, from a committed tree) and the number of seeds; None without any."""
    profile, trainer, dataset, split = CLOSED_LOOP
    name = f"imagenav__{agent.replace(':', '-')}__{trainer}__{profile}__seed"
    values = []
    for record in sorted(runs.glob(name + "*")):
        if not record.name[len(name) :].isdigit() or not (record / "summary.json").exists():
            continue
        prov = identity.provenance(record)
        if prov.dirty or prov.overrides:
            continue
        for agg in records.read_summary(record)["aggregates"]:
            if (agg["dataset"], agg["split"], agg["control"], agg["difficulty"]) == (
                dataset,
                split,
                "",
                "all",
            ):
                values.append(float(agg["success"]))
    return (float(np.mean(values)), len(values)) if values else None


def ablation_sections(tables: tuple[TableDef, ...] = TABLES) -> list[tuple[str, list[str]]]:
    """(title, the learned variants of its rows) for each ImageNav ablation table."""
    out = []
    for table in tables:
        if table.budget != "ablation":
            continue
        agents = [r.agent for r in table.rows if r.agent and not r.control and not r.trained_on]
        agents = [a for a in dict.fromkeys(agents) if a.split(":")[0] not in ("blind", "random")]
        if agents:
            out.append((table.title.split(" (")[0], agents))
    return out


def kendall(x: list[float], y: list[float]) -> tuple[float, float]:
    """Kendall's tau-b and its two-sided p (scipy)."""
    from scipy.stats import kendalltau

    result = kendalltau(x, y)
    return float(result.statistic), float(result.pvalue)


def _ci(value: float, lo: float, hi: float, digits: int = 3) -> str:
    return f"{value:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def report(table: Any, out_dir: Path, runs: Path, title: str, intro: str) -> str:
    """The markdown report (and ``probe.png``) of the probe rows in ``table`` (a DataFrame
    of :func:`benchmark.diagnostics.probe.probe` rows)."""
    rows = [
        r
        for r in table.to_dict("records")
        if isinstance(r.get("bearing_bacc"), float) and not math.isnan(r["bearing_bacc"])
    ]
    preds = {r["agent"]: load_predictions(out_dir, r["agent"]) for r in rows}
    diffs = _pairwise(preds)
    lines = [f"# {title}", "", intro, "", "## Every variant", ""]
    head = "| agent | " + " | ".join(f"{k} (chance)" for k in HEADS)
    lines += [
        head + f" | bearing - {REFERENCE} | closed-loop SR (seeds) | pairs | epochs | s |",
        "|" + " --- |" * (len(HEADS) + 6),
    ]
    points = []
    for r in rows:
        cells = [
            f"{_ci(r[f'{k}_bacc'], r[f'{k}_lo'], r[f'{k}_hi'])} ({r[f'{k}_chance']:.3f})"
            for k in HEADS
        ]
        diff = _oriented(diffs, r["agent"], REFERENCE)
        sr = closed_loop_sr(runs, r["agent"])
        if sr is not None:
            points.append((r["agent"], r["bearing_bacc"], r["bearing_lo"], r["bearing_hi"], sr[0]))
        lines.append(
            f"| {r['agent']} | "
            + " | ".join(cells)
            + f" | {_ci(*diff) if diff else '-'}"
            + f" | {f'{100 * sr[0]:.1f} ({sr[1]})' if sr else 'not run'}"
            + f" | {int(r['train_pairs'])} / {int(r['val_pairs'])} | {int(r['epochs'])}"
            + f" | {r['seconds']:.0f} |"
        )
    lines += ["", *_summary(rows, diffs, points), "", "## The ablation tables' rows", ""]
    by_agent = {r["agent"]: r for r in rows}
    for name, agents in ablation_sections():
        cells = [
            f"{a} {by_agent[a]['bearing_bacc']:.3f}" if a in by_agent else f"{a} not probed"
            for a in agents
        ]
        lines.append(f"- {name}: bearing " + "; ".join(cells))
    if points:
        lines += ["", f"![probe against closed loop]({_figure(points, out_dir).name})"]
    command = sorted({str(r.get("command", "")) for r in rows})
    lines += ["", "Made by: " + "; ".join(f"`{c}`" for c in command if c), ""]
    return "\n".join(lines)


def _pairwise(preds: dict) -> dict[tuple[str, str], tuple[float, float, float]]:
    """The bearing difference of every pair of variants (in row order) that shares pairs."""
    have = [a for a in preds if preds[a] is not None]
    out = {}
    for a, b in itertools.combinations(have, 2):
        diff = paired_bearing_difference(preds[a], preds[b])
        if diff is not None:
            out[(a, b)] = diff
    return out


def _oriented(diffs: dict, a: str, b: str) -> tuple[float, float, float] | None:
    """``a`` minus ``b`` from :func:`_pairwise` (which holds each pair one way)."""
    if (a, b) in diffs:
        return diffs[(a, b)]
    if (b, a) in diffs:
        value, lo, hi = diffs[(b, a)]
        return -value, -hi, -lo
    return None


def _summary(rows: list[dict], diffs: dict, points: list) -> list[str]:
    out = ["## Is it an instrument?", ""]
    n = len(rows)
    for k in HEADS:
        beat = sum(r[f"{k}_lo"] > r[f"{k}_chance"] for r in rows)
        out.append(f"- {k}: {beat} of {n} variants above chance (interval's lower bound)")
    separated = sum(lo > 0 or hi < 0 for _, lo, hi in diffs.values())
    total = len(diffs)
    out.append(
        f"- pairs of variants the bearing head tells apart (paired 95% interval excludes 0): "
        f"{separated} of {total}"
    )
    if len(points) >= 3:
        tau, p = kendall([q[1] for q in points], [q[4] for q in points])
        out.append(
            f"- ranking against the closed loop (bearing vs mini SR on rooms/val, "
            f"{len(points)} variants): Kendall's tau {tau:+.2f} (p = {p:.2f})"
        )
    else:
        out.append("- ranking against the closed loop: fewer than 3 variants have both")
    return out


def _figure(points: list, out_dir: Path) -> Path:
    from benchmark.report.curves import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for agent, value, lo, hi, sr in points:
        ax.errorbar(value, 100 * sr, xerr=[[value - lo], [hi - value]], fmt="o", ms=4)
        ax.annotate(agent, (value, 100 * sr), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("probe: bearing balanced accuracy (val pairs, 95% CI)")
    ax.set_ylabel("closed loop: SR % (mini, rooms/val, mean of seeds)")
    ax.axvline(1 / HEADS["bearing"], color="grey", lw=0.8, ls="--")
    fig.tight_layout()
    path = out_dir / "probe.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
