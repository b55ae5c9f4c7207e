"""Every bad input of the catalogue (tests/support/bad_inputs.py) as a user would type it: one line
on stderr naming what was wrong and what is valid, exit code 2 (130/143 for signals), no
traceback, and every recorded run of the workspace byte for byte unchanged."""

from __future__ import annotations

import shutil

import pytest

from tests.support import bad_inputs as B
from tests.support import workspace as W

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out


@pytest.fixture(scope="module")
def golden(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad-inputs")
    W.build_workspace(root / "golden")
    return root


def test_the_catalogue_has_at_least_40_inputs():
    assert len(B.CASES) >= 40 and len({c.id for c in B.CASES}) == len(B.CASES)


@pytest.mark.parametrize(
    "case", [pytest.param(c, id=c.id, marks=[pytest.mark.slow] if c.slow else []) for c in B.CASES]
)
def test_bad_input(case, golden):
    ws = golden / case.id.replace(" ", "_").replace("/", "_").replace("'", "")
    shutil.copytree(golden / "golden", ws)
    if case.setup:
        case.setup(ws)
    before = W.fingerprint(ws / "results")
    code, _, err = W.run_case(case, ws, prepared=True)
    after = W.fingerprint(ws / "results")
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == case.code, (code, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("warning: " if case.warn_ok else "error: "), lines[0]
    for needle in case.needles:
        assert needle in lines[0], (needle, lines[0])
    assert {k: after.get(k) for k in before} == before  # every recorded file unchanged
    new = sorted(set(after) - set(before))
    allowed = ("runs/.failed/", "tables/")  # a failed attempt set aside; tables rebuilt
    if case.code in (130, 143):  # a stopped run keeps its own new record if it checkpointed
        allowed += tuple(
            f"runs/{p.name}/"
            for p in (ws / "results" / "runs").iterdir()
            if p.name not in {k.split("/")[1] for k in before}
        )
    assert [k for k in new if not k.startswith(allowed)] == []
    assert not list(ws.glob("*.mcap")) and not list(ws.glob(".*.tmp"))  # no output written
    shutil.rmtree(ws, ignore_errors=True)
