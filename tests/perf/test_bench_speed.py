"""The speed report's figures (``benchmark/diagnostics/speed.py``) as pytest-benchmarks, at
its quick sizes.

Run with ``pytest tests/perf/test_bench_speed.py --benchmark-only -p no:cacheprovider
< /dev/null`` (stdin closed: ManiSkill must never wait on an asset prompt), or ``nox -s
bench``. One benchmark per figure, one round: its time is the whole figure's, start-ups
included; each row's steady rate, its limit and the ratio are in ``extra_info`` and
printed. ``python -m benchmark speed`` gives the same figures as one table.

One torch thread unless ``FGBENCH_BENCH_THREADS`` says otherwise, as in
test_bench_agents.py. Episode files come from the suite's data directory, not a temporary
one: worker processes start from a forkserver that keeps the environment of its start,
which an earlier benchmark may have made.
"""

from __future__ import annotations

import os

import pytest

from benchmark.diagnostics import speed

# ManiSkill 3.0.1 calls np.isnan on a torch action every control step (numpy 2 deprecation).
pytestmark = pytest.mark.filterwarnings("ignore:__array_wrap__:DeprecationWarning")


@pytest.mark.parametrize("figure", speed.FIGURES)
def test_bench_speed(benchmark, figure):
    from tasks.houses import data_dir

    kwargs = {
        "threads": int(os.environ.get("FGBENCH_BENCH_THREADS", "1")),
        "data_dir": data_dir(),
        "progress": False,
    }
    rows = benchmark.pedantic(
        speed.measure, args=([figure], speed.QUICK), kwargs=kwargs, rounds=1, iterations=1
    )
    print()
    for row in rows:
        key = f"{row.name} ({row.unit})"
        benchmark.extra_info[key] = round(row.rate, 2)
        line = f"{row.name}: {row.rate:.3g} {row.unit}"
        if row.ratio is not None:
            benchmark.extra_info[f"{row.name} ratio"] = round(row.ratio, 3)
            line += f", {row.ratio:.2f} of {row.limit_of} ({row.limit:.3g})"
        print(line)
    assert rows and all(row.rate > 0 for row in rows)
