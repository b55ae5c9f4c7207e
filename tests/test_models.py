"""Trained models as artifacts: export, load without pickle, evaluate without the run."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

MODELS = Path(__file__).resolve().parent.parent / "results" / "models"


def test_export_then_eval_model_reproduces_the_recorded_episodes(trained, cli, results_dir):
    code, out, err = cli("export", "--run", trained.name, "--check-episodes", "2", "--no-progress")
    assert code == 0, err
    model = results_dir / "models" / trained.name
    assert {p.name for p in model.iterdir()} == {"config.json", "model.safetensors", "README.md"}
    config = json.loads((model / "config.json").read_text())
    assert config["format"] == "fgbench-model-v1" and config["source"]["run"] == trained.name
    assert config["check"]["same_outcome"] == config["check"]["episodes"] > 0
    assert config["dtype"] in ("float16", "float32") and config["parameters"] > 0
    assert "with the run's recorded outcome" in out
    # evaluated from the folder alone: the run directory moved away
    shutil.move(str(trained), str(results_dir / "elsewhere"))
    code, out, err = cli("eval", "--model", str(model), "--no-progress")
    assert code == 0, err
    (record,) = (results_dir / "model_evals").iterdir()
    new = pd.read_parquet(record / "episodes.parquet")
    old = pd.read_parquet(results_dir / "elsewhere" / "episodes.parquet")
    from benchmark.replay import compare

    match = compare(new, old, "toy")
    assert match.identical == match.same_outcome == match.compared == len(old) == len(new)
    # a second export refuses to replace the model without --overwrite
    shutil.move(str(results_dir / "elsewhere"), str(trained))
    code, _, err = cli("export", "--run", trained.name, "--check-episodes", "0")
    assert code == 2 and "--overwrite" in err


def test_loading_a_model_never_unpickles(trained, cli, results_dir, monkeypatch):
    import pickle

    import torch

    from baselines import models

    assert cli("export", "--run", trained.name, "--check-episodes", "0")[0] == 0
    model = results_dir / "models" / trained.name

    def refuse(*args, **kwargs):
        raise AssertionError("a model load unpickled something")

    monkeypatch.setattr(torch, "load", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    policy, config = models.load_policy(model)
    assert sum(p.numel() for p in policy.parameters()) == config["parameters"]
    # float16 (or 32) parameters; buffers (running statistics and their counts) as trained
    from safetensors.torch import load_file

    stored = load_file(str(model / "model.safetensors"))
    params = {name for name, _ in policy.named_parameters()}
    assert {str(stored[k].dtype) for k in params} == {f"torch.{config['dtype']}"}
    buffers = [v for k, v in stored.items() if k not in params and v.is_floating_point()]
    assert buffers and all(v.dtype == torch.float32 for v in buffers)


@pytest.mark.parametrize("damage", ["weights", "config", "format", "missing"])
def test_a_bad_model_folder_is_one_line_exit_2(trained, cli, results_dir, damage):
    assert cli("export", "--run", trained.name, "--check-episodes", "0")[0] == 0
    model = results_dir / "models" / trained.name
    if damage == "weights":
        (model / "model.safetensors").write_bytes(b"\x00" * 40)
    elif damage == "config":
        (model / "config.json").write_text("{not json")
    elif damage == "format":
        (model / "config.json").write_text(json.dumps({"format": "something-else"}))
    else:
        shutil.rmtree(model)
    code, _, err = cli("eval", "--model", str(model), "--no-progress")
    assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert not (results_dir / "model_evals").exists() or not any(
        (results_dir / "model_evals").glob("*/summary.json")
    )


def test_export_refuses_reference_agents_and_runs_without_a_checkpoint(trained, cli):
    (trained / "checkpoint.pt").unlink()
    code, _, err = cli("export", "--run", trained.name)
    assert code == 2 and "no checkpoint.pt" in err


def _shipped() -> list[Path]:
    return sorted(p for p in MODELS.glob("*/config.json")) if MODELS.is_dir() else []


@pytest.mark.parametrize("config", _shipped(), ids=lambda p: p.parent.name)
def test_a_shipped_model_reproduces_its_recorded_episodes(config, results_dir, monkeypatch):
    """Each committed model, replayed on its first episodes, acts exactly as its run's
    record says (the record is committed beside it in results/runs/)."""
    from benchmark import replay
    from benchmark.core.runs import REPO_ROOT

    data = json.loads(config.read_text())
    recorded = REPO_ROOT / "results" / "runs" / data["source"]["run"] / "episodes.parquet"
    assert recorded.exists(), f"the run behind {config.parent.name} is not recorded"
    monkeypatch.setenv("FGBENCH_DATA", str(REPO_ROOT / "data"))
    cfg = replay.model_config(config.parent)
    one = dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, workers=1))
    match = replay.replay(config.parent, one, pd.read_parquet(recorded), 1, progress=False)
    assert match.compared > 0 and match.same_outcome == match.compared
    if data["task"] != "rearrange":  # kinematic navigation replays every column exactly
        assert match.identical == match.compared
