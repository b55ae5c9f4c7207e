"""``benchmark compare``: two recipes' recorded runs, paired on their shared episodes."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
RUNS = REPO / "results" / "runs"
EF = [RUNS / f"imagenav__ef__dagger__mini__seed{s}" for s in (0, 1, 2)]
BLIND = RUNS / "imagenav__blind__none__mini__seed0"


def _rows(out: str) -> dict[str, list[str]]:
    """The printed table's rows by split."""
    rows = {}
    for line in out.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if line.startswith("| `"):
            rows[cells[0].strip("`")] = cells
    return rows


@pytest.mark.skipif(not all(p.is_dir() for p in [*EF, BLIND]), reason="recorded mini runs")
def test_compare_pairs_the_recorded_runs_and_is_antisymmetric(cli, tmp_path):
    argv = ("compare", *(a for p in EF for a in ("--a", str(p))), "--b", str(BLIND))
    code, out, err = cli(*argv, "--label-a", "EF", "--label-b", "blind", "--out",
                         str(tmp_path / "c.md"))  # fmt: skip
    assert code == 0, err
    rows = _rows(out)
    assert set(rows) == {"rooms/val", "houses/val"}
    for cells in rows.values():
        assert cells[5].startswith("paired, 100 episodes, 3 / 1 seeds")
        diff, lo, hi = (float(x) for x in cells[3].replace("[", " ").replace("]", " ")
                        .replace(",", " ").split())  # fmt: skip
        assert lo <= diff <= hi and 0.0 <= float(cells[4]) <= 1.0
        # the EF cell's mean is the mean of its per-seed means
        mean, seeds = cells[1].split(" ", 1)
        per_seed = [float(x) for x in seeds.strip("()").split(" / ")]
        assert len(per_seed) == 3 and float(mean) == pytest.approx(sum(per_seed) / 3, abs=0.06)
    assert (tmp_path / "c.md").read_text().count("| `") == 2
    code, swapped, _ = cli("compare", "--a", str(BLIND), *(a for p in EF for a in ("--b", str(p))))
    assert code == 0
    for split, cells in _rows(swapped).items():
        assert float(cells[3].split()[0]) == pytest.approx(-float(rows[split][3].split()[0]))


@pytest.mark.skipif(not all(p.is_dir() for p in EF), reason="recorded mini runs")
def test_compare_refuses_one_run_on_a_side_twice(cli):
    code, _, err = cli("compare", "--a", str(EF[0]), "--a", str(EF[0]), "--b", str(EF[1]))
    assert code == 2 and "one run given twice on a side" in err
