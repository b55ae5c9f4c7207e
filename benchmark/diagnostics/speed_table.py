"""Supp. Table 1, matcher speed: the paper's training FPS beside the suite's own measurement.

The paper reports frames per second during training with SIFT on a CPU (20) and with
batched SuperPoint + SuperGlue on a GPU (400). Ours are the ``matchers`` rows of
``benchmark speed --only matchers`` (``results/speed/speed-matchers.csv``, else the full
``speed.csv``: PPO on the mini profile with skip fusion,
OpenCV SIFT per image and kornia's batched SIFT), with the command, commit and machine
that ``speed.md`` records. SuperPoint/SuperGlue weights cannot be downloaded here, so the
batched row is a batched SIFT: the comparison is per-image against batched matching, as
the paper's, not the same matcher. Written by ``benchmark tables`` as
``supp_matching_speed.{md,csv,tex}``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from benchmark.core.runs import paper_root

ROWS = (
    # (our label, the paper's method, our speed row, device when not the GPU's)
    ("SIFT, OpenCV per image (sf)", "SIFT", "ppo sf"),
    ("SIFT, kornia batched (sf:torch)", "SuperPoint + SuperGlue", "ppo sf:torch"),
)
CLAIM = "batched matching trains faster than per-image SIFT"


def _paper(root: Path) -> dict[str, tuple[str, str]]:
    paper = pd.read_csv(
        paper_root(root) / "supp_matching_speed.csv", dtype=str, keep_default_na=False
    )
    return {
        r["method"]: (r["value"], r["setting"].replace("device=", "")) for _, r in paper.iterrows()
    }


def build(root: Path, out_dir: Path) -> list[Path]:
    """Write the table under ``out_dir``; ours are ``not run`` without a speed record."""
    paper = _paper(root)
    # The newest speed report that has the matcher rows (the full one or a part of it).
    found = (
        [
            (p.stat().st_mtime, p)
            for p in (root / "speed").glob("speed*.csv")
            if "ppo sf:torch" in set(pd.read_csv(p)["name"])
        ]
        if (root / "speed").is_dir()
        else []
    )
    csv = max(found)[1] if found else root / "speed" / "speed.csv"
    stem = csv.stem
    ours = pd.read_csv(csv) if found else pd.DataFrame(columns=["name", "rate", "note"])
    rates = dict(zip(ours["name"], ours["rate"], strict=True))
    notes = dict(
        zip(ours["name"], ours.get("note", pd.Series("", index=ours.index)).fillna(""), strict=True)
    )
    cpus = f"{int(ours['cpus'].iloc[0])} CPU cores" if "cpus" in ours and len(ours) else ""
    rows = []
    for label, method, name in ROWS:
        value, device = paper[method]
        rate = rates.get(name)
        on_gpu = str(notes.get(name, "")).endswith("cuda")
        rows.append(
            {
                "method (ours)": label,
                "paper's method": method,
                "device (paper)": device,
                "FPS (paper)": value,
                "FPS (ours)": "not run" if rate is None else f"{rate:.1f}",
                "device (ours)": "" if rate is None else "GPU" if on_gpu else cpus,
            }
        )
    frame = pd.DataFrame(rows)
    a, b = (rates.get(r[2]) for r in ROWS)
    if a is None or b is None:
        verdict = f"- {CLAIM}: untested (missing `python -m benchmark speed --only matchers`)"
    else:
        ratio = b / a
        word = "agree" if ratio > 1.1 else "disagree" if ratio < 0.9 else "inconclusive"
        verdict = f"- {CLAIM}: {word} (ours: batched / per-image = {ratio:.2f}; paper 20x)"
    md_in = root / "speed" / f"{stem}.md"
    source = md_in.read_text().splitlines()[2] if md_in.exists() else "no speed record yet"
    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / "supp_matching_speed.md"
    md.write_text(
        "\n".join(
            [
                "# Supp. Table 1: matcher speed, frames per second during training",
                "",
                frame.to_markdown(index=False, disable_numparse=True),
                "",
                "*paper* columns: results/paper/supp_matching_speed.csv (the paper's GPU row "
                "is SuperPoint + SuperGlue, whose weights cannot be downloaded here; ours is a "
                "batched SIFT). *ours*: PPO env steps/s of the mini profile's skip-fusion "
                "agents, from "
                f"results/speed/{stem}.csv ({source})",
                "",
                verdict,
                "",
            ]
        )
    )
    frame.to_csv(out_dir / "supp_matching_speed.csv", index=False)
    (out_dir / "supp_matching_speed.tex").write_text(frame.to_latex(index=False))
    return [md]
