"""Run records under ``results/runs/<run id>/``.

A run is (task, agent[:variant], trainer, profile, seed). Its directory holds:

``config.json``     the resolved config (profile + ``--set`` applied)
``meta.json``       git commit, package versions, python, platform, command line, times
``curve.csv``       the training curve, one row per log interval
``episodes.parquet`` one row per evaluation episode
``summary.json``    aggregates; written last, so its presence means "finished"
``checkpoint.pt``   trainer state for ``--resume`` (git-ignored, like other large files)

Every file is written atomically (temp file + ``os.replace``), so an interrupted run
never leaves a half-written record. A finished run is never replaced unless the caller
asks (``overwrite=True``), and even then the old record is moved aside, not deleted.
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import io
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from benchmark.core import config as config_mod
from benchmark.core.errors import UsageError, reason

REPO_ROOT = Path(__file__).resolve().parents[2]  # benchmark/core/runs.py -> the repository
# The installed packages a run's results can depend on, recorded in its meta.json. rliable
# (the optional `analysis` extra) is not among them: no code path uses it yet, and once the
# tables use it, it is the tables', not a run's, dependency.
PACKAGES = (
    "torch", "numpy", "gymnasium", "miniworld", "mani-skill", "sapien", "lerobot",
    "pandas", "opencv-python", "kornia", "mcap",
)  # fmt: skip


def results_root() -> Path:
    """``results/`` of the checkout; ``FGBENCH_RESULTS`` overrides (tests use a tmp dir)."""
    return Path(os.environ.get("FGBENCH_RESULTS", REPO_ROOT / "results"))


#: ``eval.*`` settings that also act during training (so a resume may not change them).
TRAINING_EVAL_KEYS = ("eval.undo_class_weighting",)


def run_id(cfg: config_mod.RunConfig) -> str:
    agent = cfg.agent.replace(":", "-")
    return f"{cfg.task}__{agent}__{cfg.trainer}__{cfg.profile}__seed{cfg.seed}"


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError) and err.filename is None:
            err.filename = str(path)  # a failed write() names no file: the CLI's line does
        raise


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(
        path, (json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n").encode()
    )


def git_commit() -> dict[str, Any]:
    def git(*args: str) -> str:
        out = subprocess.run(
            ["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, check=False
        )
        return out.stdout.strip() if out.returncode == 0 else ""

    commit = git("rev-parse", "HEAD")
    return {"commit": commit or None, "dirty": bool(git("status", "--porcelain", "-uno"))}


def package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def source_started(run_dir: Path) -> str | None:
    """When the run at ``run_dir`` was started (``meta.json``): what tells an evaluation
    record of it (``benchmark eval``) that the run was retrained since (None: unknown)."""
    try:
        meta = json.loads((run_dir / "meta.json").read_text())
        return meta.get("started") if isinstance(meta, dict) else None
    except (OSError, ValueError):
        return None


@dataclass
class Run:
    """An open run directory. Create with :meth:`open`."""

    path: Path
    cfg: config_mod.RunConfig

    @property
    def id(self) -> str:
        return self.path.name

    @property
    def finished(self) -> bool:
        return (self.path / "summary.json").exists()

    @classmethod
    def open(
        cls,
        cfg: config_mod.RunConfig,
        *,
        resume: bool = False,
        overwrite: bool = False,
        root: Path | None = None,
        check: Callable[[Path], None] | None = None,
        name: str | None = None,
    ) -> Run:
        """Start, resume or (explicitly) replace the record of ``cfg``'s run (in ``root``,
        default ``results/runs/``, named ``name``, default :func:`run_id`). On a resume,
        ``check(path)`` (e.g. the checkpoints load and are this run's) runs with the lock
        held and before anything is written; it raises to refuse."""
        if resume and overwrite:
            raise UsageError("--resume and --overwrite exclude each other")
        runs = root or results_root() / "runs"
        for folder in (runs.parent, runs):
            if folder.exists() and not folder.is_dir():
                raise UsageError(f"{folder} is a file, not a results directory; move it, or "
                                 "point FGBENCH_RESULTS at a directory")  # fmt: skip
        path = runs / (name or run_id(cfg))
        run = cls(path, cfg)
        try:
            return run._open(resume, overwrite, check)
        except BaseException:
            release_lock(path)  # a refused or failed open holds nothing
            raise

    def _open(self, resume: bool, overwrite: bool, check) -> Run:
        run, path, cfg = self, self.path, self.cfg
        if path.exists():
            hold_lock(path)  # refuses a run that a live process is writing
            if overwrite:
                stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
                aside = path.parent / ".replaced" / f"{path.name}.{stamp}"
                aside.parent.mkdir(parents=True, exist_ok=True)
                shutil.move(str(path), str(aside))
                release_lock(path)
            elif run.finished:
                raise UsageError(
                    f"run {path.name} is already recorded at {path}; "
                    "pass --overwrite to replace it (the old record is moved to runs/.replaced/)"
                )
            elif not resume:
                raise UsageError(
                    f"an unfinished run {path.name} exists at {path}; pass --resume to continue "
                    "it or --overwrite to start over"
                )
            else:
                run._check_readable()
                if check is not None:
                    check(path)
                run._check_config_matches()  # (may rewrite config.json: checks come first)
        elif resume:
            raise UsageError(f"nothing to resume: no run {path.name} at {path}")
        path.mkdir(parents=True, exist_ok=True)
        hold_lock(path)
        if not (path / "config.json").exists():
            atomic_write_json(path / "config.json", config_mod.to_dict(cfg))
        meta = run.read_json("meta.json") if (path / "meta.json").exists() else {}
        meta.setdefault("started", _now())
        meta.setdefault("sessions", []).append(
            {"started": _now(), "argv": sys.argv, "resume": resume, **git_commit()}
        )
        meta.update(
            python=platform.python_version(),
            platform=platform.platform(),
            packages=package_versions(),
        )
        atomic_write_json(path / "meta.json", meta)
        return run

    def _check_config_matches(self) -> None:
        stored_path = self.path / "config.json"
        try:
            stored = json.loads(stored_path.read_text())
        except (OSError, ValueError) as err:
            raise UsageError(
                f"cannot resume {self.id}: {stored_path} is unreadable ({err})"
            ) from None
        now = json.loads(json.dumps(config_mod.to_dict(self.cfg)))
        old = config_mod.stored_flat(stored)
        new = config_mod.flatten(now)
        diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        # Evaluation settings act after training: a resumed run may change them (it is then
        # evaluated under the new ones, and config.json says so), and it may extend its step
        # budget (train.total_steps, never lowered); anything else must match.
        steps = "train.total_steps"
        old_steps = old.get(steps)
        longer = steps in diff and (old_steps is None or now["train"]["total_steps"] > old_steps)
        # eval.undo_class_weighting also sets how DAgger's rollout policy acts: training.
        training = [k for k in diff if (not k.startswith("eval.") or k in TRAINING_EVAL_KEYS)
                    and not (k == steps and longer)]  # fmt: skip
        if training:
            raise UsageError(
                f"cannot resume {self.id}: its recorded config differs in {', '.join(training)}; "
                "use the same --profile/--set (a larger train.total_steps is allowed), or "
                "--overwrite"
            )
        if diff:
            self.write_json("config.json", now)
            print(f"resuming {self.id} with new settings: {', '.join(diff)}")

    def _check_readable(self) -> None:
        """Before a resume writes anything: the files it will append to read back."""
        for name, read in (("meta.json", lambda p: json.loads(p.read_text())),
                           ("curve.csv", pd.read_csv)):  # fmt: skip
            path = self.path / name
            if path.exists():
                try:
                    read(path)
                except (OSError, ValueError) as err:
                    raise UsageError(
                        f"cannot resume {self.id}: {path} is unreadable ({reason(err)}); repair or "
                        "delete it, or --overwrite"
                    ) from None

    # --- files -----------------------------------------------------------------------
    def read_json(self, name: str) -> Any:
        return json.loads((self.path / name).read_text())

    def write_json(self, name: str, obj: Any) -> None:
        atomic_write_json(self.path / name, obj)

    def write_episodes(self, episodes: pd.DataFrame) -> Path:
        buf = io.BytesIO()
        episodes.to_parquet(buf, index=False)
        atomic_write_bytes(self.path / "episodes.parquet", buf.getvalue())
        return self.path / "episodes.parquet"

    def append_curve(self, row: dict[str, Any]) -> None:
        """Append a training-curve row (rewrites the small CSV atomically)."""
        path = self.path / "curve.csv"
        old = pd.read_csv(path) if path.exists() else pd.DataFrame()
        new = pd.concat([old, pd.DataFrame([row])], ignore_index=True)
        atomic_write_bytes(path, new.to_csv(index=False).encode())

    def finish(self, summary: dict[str, Any]) -> None:
        meta = self.read_json("meta.json")
        meta["finished"] = _now()
        self.write_json("meta.json", meta)
        self.write_json("summary.json", {"run": self.id, **summary})


#: Run locks this process holds: run directory -> its open ``.lock`` file.
_LOCKS: dict[str, Any] = {}


def hold_lock(path: Path) -> None:
    """Hold an exclusive OS lock (``flock``) on ``path/.lock`` until this process ends.

    The kernel drops it when the process dies, however it dies, so a killed run never
    blocks the next one; a live one refuses a second ``run``/``--resume``/``--overwrite``
    naming the process that holds it. Re-entrant within one process.
    """
    import fcntl

    key, lock_path = str(Path(path).resolve()), Path(path) / ".lock"
    held = _LOCKS.get(key)
    if held is not None:
        if _same_file(held, lock_path):
            return
        release_lock(path)  # the directory was moved or recreated: lock the new one
    fh = open(lock_path, "a+")  # noqa: SIM115 - held open for the process's life
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        holder = fh.read().strip() or "another process"
        fh.close()
        raise UsageError(
            f"run {Path(path).name} is in use by {holder}; let it finish or stop it before "
            "running, resuming or overwriting it"
        ) from None
    if not _same_file(fh, lock_path):  # moved aside between open and flock: retry
        fh.close()
        hold_lock(path)
        return
    fh.seek(0)
    fh.truncate()
    fh.write(f"process {os.getpid()} on {platform.node()} (since {_now()})\n")
    fh.flush()
    _LOCKS[key] = fh


def _same_file(fh: Any, path: Path) -> bool:
    try:
        return os.fstat(fh.fileno()).st_ino == os.stat(path).st_ino
    except OSError:
        return False


def release_lock(path: Path) -> None:
    fh = _LOCKS.pop(str(Path(path).resolve()), None)
    if fh is not None:
        fh.close()


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
