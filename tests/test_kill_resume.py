"""Kill-anywhere resume (tests/support/kill_harness.py): a run SIGKILLed at any point of any stage
resumes to a complete record, and one resumed from a checkpoint evaluates exactly as the
run that was never interrupted, with its weights (PPO with train.exact_resume: see
docs/reliability.md)."""

from __future__ import annotations

import pytest

from tests.support import kill_harness as K

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

SHORT = (K.Kill("dagger", "fit", 2),)  # after BC's checkpoint: round, dataset, optimiser


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    cache = {}

    def get(kind):
        if kind not in cache:
            cache[kind] = K.reference(kind, tmp_path_factory.mktemp(f"ref-{kind}"))
        return cache[kind]

    return get


def _check(kill, references, ws):
    what = K.kill_and_resume(kill, ws)
    assert what["killed"], f"{kill.label} was never reached"
    K.check_record(K.run_dir(ws, kill.kind))
    # PPO too: the harness's PPO runs set train.exact_resume (docs/reliability.md)
    assert K.same_run(references(kill.kind), K.run_dir(ws, kill.kind)), kill.label


@pytest.mark.parametrize("kill", SHORT, ids=[k.label for k in SHORT])
def test_a_killed_run_resumes_to_the_same_evaluation(kill, references, tmp_path):
    _check(kill, references, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("kill", K.random_kills(20), ids=[k.label for k in K.random_kills(20)])
def test_twenty_random_kills(kill, references, tmp_path):
    _check(kill, references, tmp_path)


def test_the_kill_points_cover_every_stage_of_every_run():
    kills = K.random_kills(20)
    assert len(set(kills)) == 20
    assert {(k.kind, k.stage) for k in kills} == {(k.kind, k.stage) for k in K.all_kills()}
    assert all(1 <= k.nth <= K.STAGES[k.kind][k.stage] for k in kills)


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(K.KINDS))
def test_the_stage_counts_are_what_a_run_makes(kind, tmp_path):
    """K.STAGES is what a run of each kind really calls (tests/support/toy_cli.py's count mode)."""
    from collections import Counter

    from tests.support import workspace as W

    code, out, err = W.finish(K.launch(K.argv(kind), tmp_path, pause="count"), tmp_path)
    assert code == 0, err
    calls = Counter(line.split()[1] for line in out.splitlines() if line.startswith("CALL "))
    assert dict(calls) == K.STAGES[kind]
