"""The catalogue of bad inputs (issue 14): each one as a user would type it, what the
suite must answer (one line on stderr naming what was wrong and what is valid, exit code 2,
130/143 for signals, no traceback) and a workspace of recorded runs that must come out of
it byte for byte unchanged.

``tests/test_bad_inputs.py`` runs every case; ``python -m tests.support.bad_inputs`` prints the
catalogue as a Markdown table (input, message, exit code) for docs/reliability.md.
"""

from __future__ import annotations

import shutil
import signal
from pathlib import Path

from tests.support.workspace import TOY, Case, argv_of, build_workspace, run_case, toy_id

RUN = ("run", "--task", "imagenav", "--agent", "ef", "--profile", "smoke")
REC = ("record", "--task", "imagenav", "--agent", "oracle", "--episodes", "1")


def _drop_last_demo_episode(ws: Path) -> None:
    import pyarrow.parquet as pq

    (data,) = (ws / "data" / "imitation" / "demos").glob("toy-*/data/*/*.parquet")
    table = pq.read_table(data)
    last = table.column("episode_index").to_numpy().max()
    keep = table.column("episode_index").to_numpy() != last
    pq.write_table(table.filter(keep), data)


def _corrupt_episode_file(ws: Path) -> None:
    from tasks import episodes as E

    path = Path(E.episode_path("rooms", "val", 0, str(ws / "data")))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x1f\x8b not really gzip")


def _garble(ws: Path, agent: str, name: str) -> None:
    """Garble a file of the toy bc run of ``agent``: two bytes that are not UTF-8, then its
    first 8 bytes (a truncated write gone wrong)."""
    path = ws / "results" / "runs" / toy_id(agent) / name
    path.write_bytes(b"\xff\xfe" + path.read_bytes()[:8])


def _corrupt_summary(ws: Path) -> None:
    (ws / "results" / "runs" / toy_id("oracle", "none") / "summary.json").write_text("{")


def _edit_file(ws: Path, agent: str, trainer: str, name: str, data: bytes) -> None:
    (ws / "results" / "runs" / toy_id(agent, trainer) / name).write_bytes(data)


def _edit_summary(ws: Path, **fields) -> None:
    import json

    path = ws / "results" / "runs" / toy_id("oracle", "none") / "summary.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **fields}))


def _edit_episodes(ws: Path, frame_of) -> None:
    import pandas as pd

    path = ws / "results" / "runs" / toy_id("ef") / "episodes.parquet"
    frame_of(pd.read_parquet(path)).to_parquet(path)


def _out_of_range(frame):
    frame["success"] = frame["success"].astype(float)
    frame.loc[frame.index[0], "success"] = 1.5
    return frame


def _malicious_checkpoint(ws: Path) -> None:
    import torch

    from tests.support.workspace import Evil

    torch.save(
        {"format": "fgbench-checkpoint-v1", "x": Evil(str(ws / "pwned"))},
        ws / "results" / "runs" / toy_id("mf") / "checkpoint.pt",
    )


LONG = "x" * 300
_RUNS, _EF, _MF = "{ws}/results/runs/", toy_id("ef"), toy_id("oracle", "none")


def _stopped(
    what: str, agent: str, trainer: str, stage: str, sig: int, *extra: str, slow: bool = False
) -> Case:
    """A toy run signalled at ``stage`` (tests/support/toy_cli.py): 130 for SIGINT, 143 for
    SIGTERM."""
    trainer_args = ("--trainer", trainer) if trainer != "none" else ()
    return Case(
        what,
        ("run", "--task", "toy", "--agent", agent, *trainer_args, *extra, *TOY),
        ("interrupted" if sig == signal.SIGINT else "terminated",),
        code=128 + sig,
        process=True,
        signal_at=(stage, sig),
        slow=slow,
    )


CASES: tuple[Case, ...] = (
    # --- names -------------------------------------------------------------------------
    Case("unknown command", ("frobnicate",), ("invalid choice: 'frobnicate'",)),
    Case(
        "unknown task",
        ("run", "--task", "nope", "--agent", "ef"),
        ("unknown task 'nope'", "valid tasks: imagenav"),
    ),
    Case(
        "misspelt agent",
        ("run", "--task", "imagenav", "--agent", "eff"),
        ("unknown agent 'eff'", "did you mean 'ef'"),
    ),
    Case(
        "unknown variant",
        ("run", "--task", "imagenav", "--agent", "mf:deep"),
        ("variant 'deep'", "depth2"),
    ),
    Case(
        "unknown profile",
        ("run", "--task", "imagenav", "--agent", "ef", "--profile", "huge"),
        ("unknown profile 'huge'", "mini, paper, paper-ablation, smoke"),
    ),
    Case("unknown trainer", (*RUN, "--trainer", "sgd"), ("unknown trainer 'sgd'", "dagger")),
    Case(
        "fine-tuning without its imitation run",
        ("run", "--task", "imagenav", "--agent", "ef", "--trainer", "ppo-ft", "--profile", "mini"),
        (
            "no finished run's checkpoint",
            "make it first: python -m benchmark run --task "
            "imagenav --agent ef --trainer dagger --profile mini",
        ),
    ),
    Case(
        "a fine-tune source for another trainer",
        (*RUN, "--set", "ppo.init_from=x"),
        ("ppo.init_from is read by trainer ppo-ft only", "--trainer ppo-ft"),
    ),
    Case(
        "fine-tuning from a PPO profile",
        (*RUN, "--trainer", "ppo-ft"),
        ("ppo-ft needs an imitation run", "--set ppo.init_from=RUN"),
    ),
    Case(
        "training a reference agent",
        ("run", "--task", "imagenav", "--agent", "oracle", "--trainer", "ppo"),
        ("is not trained",),
    ),
    Case("unknown option", (*RUN, "--bogus"), ("unrecognized arguments: --bogus",)),
    Case("missing option", ("run", "--task", "imagenav"), ("required: --agent",)),
    Case(
        "goal-views: unknown run",
        ("goal-views", "--run", "nope"),
        ("--run nope: no run or evaluation record",),
    ),
    Case(
        "goal-views: bad distance",
        ("goal-views", "--run", "x", "--near", "0"),
        ("--near 0.0: must be > 0",),
    ),
    Case("tables: unknown profile", ("tables", "--profile", "nope"), ("unknown profile 'nope'",)),
    Case(
        "record: a learned agent",
        (*REC[:3], "--agent", "ef", "--out", "{out}"),
        ("takes a reference agent", "not 'ef'"),
    ),
    Case(
        "record: not a navigation task",
        ("record", "--task", "rearrange", "--out", "{out}"),
        ("task 'rearrange' is not one", "imagenav-pano"),
    ),
    Case("probe: a reference agent", ("probe", "--agent", "oracle"), ("is a reference agent",)),
    Case(
        "speed: unknown figure",
        ("speed", "--only", "nope"),
        ("unknown figure 'nope'", "valid figures: bc"),
    ),
    Case(
        "episodes: unknown dataset",
        ("episodes", "--dataset", "gibson"),
        ("unknown dataset 'gibson'", "houses-large"),
    ),
    Case(
        "episodes: unknown split",
        ("episodes", "--split", "test"),
        ("unknown split 'test' of dataset 'houses'", "val-b"),
    ),
    # --- --set keys and values of every type --------------------------------------------
    Case("--set unknown key", (*RUN, "--set", "ppo.lrr=1"), ("'ppo.lrr'", "did you mean 'ppo.lr'")),
    Case("--set without '='", (*RUN, "--set", "ppo.lr"), ("key=value",)),
    Case("--set float", (*RUN, "--set", "ppo.lr=abc"), ("'abc'", "expected float")),
    Case("--set int", (*RUN, "--set", "ppo.num_steps=1.5"), ("'1.5'", "expected int")),
    Case(
        "--set bool",
        (*RUN, "--set", "ppo.use_linear_lr_decay=maybe"),
        ("'maybe'", "expected true or false"),
    ),
    Case("--set empty int", (*RUN, "--set", "eval.episodes_per_difficulty="), ("''", "int")),
    Case(
        "--set tuple item",
        (*RUN, "--set", "env.train_difficulties=easy,hrad"),
        ("unknown bin 'hrad'", "did you mean 'hard'"),
    ),
    Case("--set choice", (*RUN, "--set", "policy.memory=lstm"), ("unknown policy memory 'lstm'",)),
    Case(
        "--set precision",
        (*RUN, "--set", "train.precision=bf61"),
        ("unknown precision 'bf61'", "did you mean 'bf16'"),
    ),
    Case(
        "--set another task's key",
        (*RUN, "--set", "env.max_decisions=3"),
        ("for task 'imagenav'", "env.max_episode_steps"),
    ),
    Case(
        "--set int out of range",
        (*RUN, "--set", "env.resolution=0"),
        ("env.resolution=0: must be in [32, 1024]",),
    ),
    Case(
        "--set float out of range",
        (*RUN, "--set", "ppo.gamma=1.5"),
        ("ppo.gamma=1.5: must be in [0, 1]",),
    ),
    Case("--set zero lr", (*RUN, "--set", "il.lr=0"), ("il.lr=0.0: must be >= 1e-12",)),
    Case("negative seed", (*RUN, "--seed", "-1"), ("--seed -1: must be >= 0",)),
    Case(
        "--set unknown control",
        (*RUN, "--set", "eval.controls=nope"),
        ("unknown control 'nope'", "shuffled-goal"),
    ),
    Case("--set split format", (*RUN, "--set", "eval.splits=nope"), ("'dataset/split'",)),
    Case(
        "--set unknown split",
        (*RUN, "--set", "eval.splits=houses/test"),
        ("unknown split 'test' of dataset 'houses'",),
    ),
    Case(
        "--set unknown dataset",
        (*RUN, "--set", "env.train_dataset=gibson"),
        ("unknown dataset 'gibson'", "rooms"),
    ),
    Case(
        "instance ImageNav on one-room scenes",
        (
            "run",
            "--task",
            "instance-imagenav",
            "--agent",
            "oracle",
            "--profile",
            "smoke",
            "--set",
            "eval.splits=rooms/val",
        ),
        ("--set eval.splits: unknown dataset 'rooms' for instance ImageNav", "houses-novel"),
    ),
    Case(
        "instance ImageNav has no split B",
        (
            "run",
            "--task",
            "instance-imagenav",
            "--agent",
            "oracle",
            "--profile",
            "smoke",
            "--set",
            "eval.splits=houses/val-b",
        ),
        ("no split-B sampler", "valid splits: train, val"),
    ),
    Case(
        "goals without background need MiniWorld",
        (
            "run",
            "--task",
            "imagenav-nobg",
            "--agent",
            "oracle",
            "--profile",
            "smoke",
            "--set",
            "eval.splits=houses-pybullet/val",
        ),
        ("drawn by another renderer",),
    ),
    Case(
        "goal-wall filter on another goal camera",
        (
            "run",
            "--task",
            "imagenav-perturbed",
            "--agent",
            "ef",
            "--profile",
            "smoke",
            "--set",
            "env.train_goal_min_wall=1",
        ),
        ("env.train_goal_min_wall", "imagenav-nobg"),
    ),
    Case("--resume with --overwrite", (*RUN, "--resume", "--overwrite"), ("exclude each other",)),
    Case("nothing to resume", (*RUN, "--resume"), ("nothing to resume",)),
    # --- numbers and paths of the other commands ---------------------------------------
    Case("record: 0 episodes", (*REC[:-1], "0", "--out", "{out}"), ("--episodes: must be >= 1",)),
    Case(
        "record: resolution 0",
        (*REC, "--out", "{out}", "--resolution", "0"),
        ("--resolution: must be in [32, 1024]",),
    ),
    Case(
        "record: out in a missing directory",
        (*REC, "--out", "{ws}/no/such/x.mcap"),
        ("does not exist",),
    ),
    Case("record: out is a directory", (*REC, "--out", "{ws}"), ("is a directory",)),
    Case(
        "record: out's parent is a file", (*REC, "--out", "{file}/x.mcap"), ("is not a directory",)
    ),
    Case("record: out exists", (*REC, "--out", "{file}"), ("exists; pass --overwrite",)),
    Case(
        "demos: 0 episodes",
        ("demos", "--task", "imagenav", "--episodes", "0"),
        ("--episodes: must be >= 1",),
    ),
    Case(
        "demos: out is a file",
        ("demos", "--task", "imagenav", "--episodes", "2", "--out", "{file}"),
        ("is a file, not a directory",),
    ),
    Case("episodes: 0 workers", ("episodes", "--workers", "0"), ("--workers: must be >= 1",)),
    Case("episodes: root is a file", ("episodes", "--root", "{file}"), ("is a file",)),
    Case(
        "contact-sheet: resolution 5",
        ("contact-sheet", "--resolution", "5"),
        ("must be in [32, 1024], got 5",),
    ),
    Case("probe: 0 pairs", ("probe", "--agent", "ef", "--pairs", "0"), ("--pairs: must be >= 1",)),
    Case(
        "results/ is a file",
        ("run", "--task", "toy", "--agent", "oracle", *TOY),
        ("is a file, not a results directory",),
        extra_env={"FGBENCH_RESULTS": "{file}"},
    ),
    # --- records and caches ------------------------------------------------------------
    Case(
        "run already recorded",
        ("run", "--task", "toy", "--agent", "ef", "--trainer", "bc", *TOY),
        ("already recorded", "--overwrite"),
    ),
    Case(
        "unfinished run without --resume",
        ("run", "--task", "toy", "--agent", "sf", "--trainer", "bc", *TOY),
        ("an unfinished run", "pass --resume"),
    ),
    Case(
        "corrupt config on resume",
        ("run", "--task", "toy", "--agent", "baseline", "--trainer", "bc", "--resume", *TOY),
        ("config.json is unreadable",),
    ),
    Case(
        "corrupt meta.json on resume",
        ("run", "--task", "toy", "--agent", "sf", "--trainer", "bc", "--resume", *TOY),
        ("meta.json is unreadable", "--overwrite"),
        setup=lambda ws: _garble(ws, "sf", "meta.json"),
    ),
    Case(
        "corrupt curve.csv on resume",
        ("run", "--task", "toy", "--agent", "sf", "--trainer", "bc", "--resume", *TOY),
        ("curve.csv is unreadable",),
        setup=lambda ws: _garble(ws, "sf", "curve.csv"),
    ),
    Case(
        "corrupt checkpoint on resume",
        ("run", "--task", "toy", "--agent", "tied", "--trainer", "bc", "--resume", *TOY),
        ("is corrupt or truncated", "--overwrite"),
    ),
    Case(
        "checkpoint of another agent",
        ("run", "--task", "toy", "--agent", "mf", "--trainer", "bc", "--resume", *TOY),
        ("belongs to another run", "agent: 'ef' != 'mf'"),
    ),
    Case(
        "checkpoint of another task",
        (
            "run",
            "--task",
            "imagenav",
            "--agent",
            "ef",
            "--trainer",
            "bc",
            "--resume",
            "--profile",
            "smoke",
        ),
        ("belongs to another run", "task: 'toy' != 'imagenav'"),
    ),
    Case(
        "LeRobot dataset missing an episode",
        ("run", "--task", "toy", "--agent", "mf:depth2", "--trainer", "bc", *TOY),
        ("is unreadable", "delete it"),
        setup=_drop_last_demo_episode,
    ),
    Case(
        "corrupt episode file",
        ("episodes", "--dataset", "rooms", "--split", "val", "--root", "{ws}/data"),
        ("corrupt episode file",),
        setup=_corrupt_episode_file,
    ),
    Case(
        "tables: a corrupt summary.json",
        ("tables",),
        ("skipping run toy__oracle",),
        code=0,
        setup=_corrupt_summary,
        warn_ok=True,
    ),
    Case(
        "tables: a truncated episodes.parquet",
        ("tables",),
        ("skipping run toy__ef__bc",),
        code=0,
        setup=lambda ws: _garble(ws, "ef", "episodes.parquet"),
        warn_ok=True,
    ),
    # --- values that used to pass --set and fail later (issue 35) -----------------------
    Case(
        "--set a typo in eval.difficulties",
        (*RUN, "--set", "eval.difficulties=easy,hrad"),
        ("unknown bin 'hrad' in eval.difficulties", "did you mean 'hard'"),
    ),
    Case(
        "--set a list with a repeat",
        (*RUN, "--set", "eval.difficulties=easy,easy"),
        ("'easy' is listed more than once",),
    ),
    Case(
        "--set a side the encoders cannot take",
        (*RUN, "--set", "env.resolution=33"),
        ("env.resolution=33", "multiple of 32", "32 or 64"),
    ),
    Case(
        "--set an unknown device",
        (*RUN, "--set", "device=banana"),
        ("device=banana: not a device", "auto, cpu, cuda, cuda:N"),
    ),
    Case("--set NaN", (*RUN, "--set", "ppo.lr=nan"), ("'nan'", "expected a finite number")),
    Case("--set infinity", (*RUN, "--set", "il.lr=inf"), ("'inf'", "expected a finite number")),
    Case(
        "--set a huge integer",
        (*RUN, "--set", "train.total_steps=1e30"),
        ("train.total_steps", "must be <= 9007199254740992"),
    ),
    Case(
        "--set a control character",
        (*RUN, "--set", "policy.memory=g\nru"),
        ("policy.memory", "control character"),
    ),
    Case(
        "--set more PPO minibatches than envs",
        (*RUN, "--trainer", "ppo", "--set", "ppo.num_mini_batch=5"),
        ("ppo.num_mini_batch=5", "<= ppo.num_envs"),
    ),
    Case(
        "--set a DD-PPO rollout too short to preempt",
        (*RUN, "--trainer", "ddppo", "--set", "ppo.num_steps=3"),
        ("ppo.num_steps=3", "needs ppo.num_steps >= 4"),
    ),
    Case(
        "--set a frame stack with PPO",
        (*RUN, "--trainer", "ppo", "--set", "policy.frame_stack=3"),
        ("policy.frame_stack=3", "trainer bc or dagger"),
    ),
    Case(
        "--set a frame stack for mid fusion",
        (*RUN, "--agent", "mf", "--trainer", "dagger", "--set", "policy.frame_stack=2"),
        ("policy.frame_stack=2", "agent ef in channel mode", "not agent 'mf'"),
    ),
    Case(
        "--set an unknown expert",
        (*RUN, "--set", "il.expert=psychic"),
        ("il.expert", "psychic", "fixed-turn, geodesic"),
    ),
    Case(
        "--set the fixed-turn expert for rearrangement",
        ("run", "--task", "rearrange", "--agent", "ef", "--set", "il.expert=fixed-turn"),
        ("il.expert=fixed-turn", "navigation tasks", "task 'rearrange'"),
    ),
    Case(
        "--set the fixed-turn expert with PPO",
        (*RUN, "--trainer", "ppo", "--set", "il.expert=fixed-turn"),
        ("il.expert=fixed-turn", "trainers bc and dagger", "trainer 'ppo'"),
    ),
    Case(
        "--skip-recorded with --overwrite",
        (*RUN, "--skip-recorded", "--overwrite"),
        ("--overwrite and --skip-recorded exclude each other",),
    ),
    Case("an empty --trainer", (*RUN, "--trainer", ""), ("--trainer is empty",)),
    Case("eval --run .", ("eval", "--run", "."), ("is not a run directory",)),
    Case(
        "eval: an over-long run name",
        ("eval", "--run", LONG),
        ("longer than the file system allows",),
    ),
    Case(
        "goal-views: an over-long run name",
        ("goal-views", "--run", LONG),
        ("longer than the file system allows",),
    ),
    Case(
        "compare: a side that is not a run record",
        ("compare", "--a", _RUNS + _EF, "--b", "{ws}/nowhere"),
        ("nowhere: not a finished run record",),
    ),
    Case(
        "compare: an unknown --metric",
        ("compare", "--a", _RUNS + _EF, "--b", _RUNS + _MF, "--metric", "score"),
        ("--metric score: unknown; valid: success",),
    ),
    Case(
        "compare: a --split the two sides do not share",
        ("compare", "--a", _RUNS + _EF, "--b", _RUNS + _MF, "--split", "rooms/nope"),
        ("--split rooms/nope: not a split both sides have",),
    ),
    Case(
        "compare: the same label on both sides",
        ("compare", "--a", _RUNS + _EF, "--b", _RUNS + _MF, "--label-a", "x", "--label-b", "x"),
        ("--label-a and --label-b are both 'x'",),
    ),
    Case(
        "budget: an over-long run name",
        ("budget", "--run", LONG),
        ("longer than the file system allows",),
    ),
    Case(
        "record: an over-long --out",
        (*REC, "--out", f"{{ws}}/{LONG}.mcap"),
        ("longer than the file system allows",),
    ),
    Case(
        "episodes: a root that cannot be made",
        ("episodes", "--root", "/proc/no/such"),
        ("--root /proc/no/such: cannot create it",),
    ),
    Case(
        "FGBENCH_RESULTS set but empty",
        ("tables",),
        ("FGBENCH_RESULTS is set but empty",),
        extra_env={"FGBENCH_RESULTS": ""},
    ),
    # --- records of the wrong shape (issue 35) -------------------------------------------
    Case(
        "--skip-recorded over a 0-byte summary.json",
        ("run", "--task", "toy", "--agent", "oracle", "--skip-recorded", *TOY),
        ("summary.json is unreadable (empty file)", "--overwrite"),
        setup=lambda ws: _edit_file(ws, "oracle", "none", "summary.json", b""),
    ),
    Case(
        "resume: meta.json is a list",
        ("run", "--task", "toy", "--agent", "sf", "--trainer", "bc", "--resume", *TOY),
        ("meta.json is unreadable (not a JSON object but a list)",),
        setup=lambda ws: _edit_file(ws, "sf", "bc", "meta.json", b"[]"),
    ),
    Case(
        "resume: config.json is {}",
        ("run", "--task", "toy", "--agent", "sf", "--trainer", "bc", "--resume", *TOY),
        ("config.json is unreadable (no field 'task')",),
        setup=lambda ws: _edit_file(ws, "sf", "bc", "config.json", b"{}"),
    ),
    Case(
        "--skip-recorded: config.json is null",
        ("run", "--task", "toy", "--agent", "sf", "--trainer", "bc", "--skip-recorded", *TOY),
        ("config.json is unreadable (not a JSON object but null)",),
        setup=lambda ws: _edit_file(ws, "sf", "bc", "config.json", b"null"),
    ),
    Case(
        "tables: a summary field of the wrong type",
        ("tables",),
        ("skipping run toy__oracle", "field 'seed' is a string"),
        code=0,
        warn_ok=True,
        setup=lambda ws: _edit_summary(ws, seed="zero"),
    ),
    Case(
        "tables: an episode value out of range",
        ("tables",),
        ("skipping run toy__ef__bc", "'success'", "not in [0, 1], e.g. 1.5"),
        code=0,
        warn_ok=True,
        setup=lambda ws: _edit_episodes(ws, _out_of_range),
    ),
    Case(
        "tables: a parquet file that is no episode table",
        ("tables",),
        ("skipping run toy__ef__bc", "not an episode table of its task"),
        code=0,
        warn_ok=True,
        setup=lambda ws: _edit_episodes(ws, lambda f: f[["success"]]),
    ),
    Case(
        "a checkpoint that would run code when loaded",
        ("run", "--task", "toy", "--agent", "mf", "--trainer", "bc", "--resume", *TOY),
        ("holds 'posix.system'", "refused without loading it"),
        setup=_malicious_checkpoint,
    ),
    Case(
        "read-only results/: a recorded run again",
        ("run", "--task", "toy", "--agent", "ef", "--trainer", "bc", *TOY),
        ("already recorded",),
        process=True,
        read_only_runs=True,
    ),
    # --- processes: locks, permissions, a full disk, signals ---------------------------
    Case(
        "read-only results/",
        ("run", "--task", "toy", "--agent", "random", *TOY),
        ("permission denied on", "runs/toy__random"),
        process=True,
        read_only_runs=True,
    ),
    Case(
        "full disk (file size limit)",
        ("run", "--task", "toy", "--agent", "ef", "--trainer", "ppo", *TOY),
        ("cannot write", "checkpoint", "EFBIG"),
        process=True,
        limit_file_size=200_000,
    ),
    _stopped(
        "SIGINT while recording demos",
        "ef:edge",
        "bc",
        "demos",
        signal.SIGINT,
        "--seed",
        "2",
        slow=True,
    ),  # (seed 2: no cached demos)
    _stopped(
        "SIGTERM while recording DAgger rollouts", "ef", "dagger", "demos", signal.SIGTERM
    ),  # (the demos are cached: the first recording is a rollout)
    _stopped("SIGTERM while fitting", "mf:layer2", "bc", "fit", signal.SIGTERM, slow=True),
    _stopped("SIGTERM in a PPO rollout", "ef", "ppo", "rollout", signal.SIGTERM, slow=True),
    _stopped(
        "SIGINT before a checkpoint write", "mf", "ppo", "checkpoint", signal.SIGINT, slow=True
    ),
    _stopped("SIGINT while evaluating", "oracle", "none", "eval", signal.SIGINT, "--seed", "1"),
)


def markdown(rows) -> str:
    lines = ["| input | command | exit | stderr |", "| --- | --- | --- | --- |"]
    for case, code, err, ws in rows:
        shown = " ".join(argv_of(case, ws)).replace(str(ws), "WS")
        message = err.strip().replace(str(ws), "WS").replace("|", "\\|")
        lines.append(f"| {case.id} | `{shown}` | {code} | {message} |")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - a report, not a test
    import tempfile

    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        golden = Path(tmp) / "golden"
        build_workspace(golden)
        rows = []
        for i, case in enumerate(CASES):
            ws = Path(tmp) / f"case{i}"
            shutil.copytree(golden, ws)
            code, _, err = run_case(case, ws)
            rows.append((case, code, err, ws))
        print(markdown(rows))
