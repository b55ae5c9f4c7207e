"""Run records under ``results/runs/<run id>/``.

A run is (task, agent[:variant], trainer, profile, seed) and its whole resolved config: a
run whose ``--set`` overrides change the config away from the profile's is another run,
named with a short hash of those overrides (:func:`run_id`, :func:`overrides`). Its
directory holds:

``config.json``     the resolved config (profile + ``--set`` applied)
``meta.json``       git commit, package versions, python, platform, command line, times
``curve.csv``       the training curve, one row per log interval
``episodes.parquet`` one row per evaluation episode
``summary.json``    aggregates; written last, so its presence means "finished"
``checkpoint.pt``   trainer state for ``--resume`` (git-ignored, like other large files)
``tb/``             the curve as TensorBoard event files (git-ignored)

Every file is written atomically (``benchmark/core/atomic.py``), so an interrupted run
never leaves a half-written record. A finished run is never replaced unless the caller
asks (``overwrite=True``); the replacement is then written beside it and takes its place
only once finished (:class:`Run`), and the old record is moved aside, not deleted. The
run id and a record's provenance are ``benchmark/core/identity.py``'s.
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
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from benchmark.core import config as config_mod
from benchmark.core import records
from benchmark.core.atomic import atomic_write_bytes, atomic_write_json, file_mode
from benchmark.core.errors import UsageError, reason
from benchmark.core.identity import (
    EXECUTION_KEYS,
    TRAINING_EVAL_KEYS,
    Provenance,
    default_init_source,
    overrides,
    overrides_tag,
    profile_config,
    provenance,
    run_id,
)
from benchmark.core.locks import hold_lock, rekey_lock, release_lock
from benchmark.core.training_log import log_row

#: What other modules import from here (run identity and atomic writes live in their own
#: modules: ``benchmark/core/identity.py``, ``benchmark/core/atomic.py``).
__all__ = [
    "EXECUTION_KEYS",
    "TRAINING_EVAL_KEYS",
    "Provenance",
    "Run",
    "atomic_write_bytes",
    "atomic_write_json",
    "default_init_source",
    "file_mode",
    "git_commit",
    "hold_lock",
    "overrides",
    "overrides_tag",
    "paper_root",
    "profile_config",
    "provenance",
    "release_lock",
    "results_root",
    "run_id",
    "set_aside",
    "source_started",
]

REPO_ROOT = Path(__file__).resolve().parents[2]  # benchmark/core/runs.py -> the repository
# The installed packages a run's results can depend on, recorded in its meta.json. rliable
# (the optional `analysis` extra) is not among them: no code path uses it yet, and once the
# tables use it, it is the tables', not a run's, dependency.
PACKAGES = (
    "torch",
    "numpy",
    "gymnasium",
    "miniworld",
    "mani-skill",
    "sapien",
    "lerobot",
    "pandas",
    "opencv-python",
    "kornia",
    "mcap",
)


def results_root() -> Path:
    """``results/`` of the checkout; ``FGBENCH_RESULTS`` overrides (tests use a tmp dir).
    Set but empty is an error, not the current directory."""
    value = os.environ.get("FGBENCH_RESULTS")
    if value is None:
        return REPO_ROOT / "results"
    if not value.strip():
        raise UsageError(
            "FGBENCH_RESULTS is set but empty; unset it (results/ of the "
            "checkout) or name a directory"
        )
    return Path(value)


def paper_root(root: Path | None = None) -> Path:
    """The paper's transcribed numbers: ``paper/`` under ``root`` (default
    :func:`results_root`), or the checkout's ``results/paper/`` when that one has none (a
    new or empty ``FGBENCH_RESULTS``)."""
    own = (root or results_root()) / "paper"
    return own if own.is_dir() else REPO_ROOT / "results" / "paper"


def git_commit() -> dict[str, Any]:
    def git(*args: str) -> str:
        out = subprocess.run(
            ["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, check=False
        )
        return out.stdout.strip() if out.returncode == 0 else ""

    commit = git("rev-parse", "HEAD")
    # results/ (records, tables, models) is data, not code: a run recorded or a table
    # rebuilt since the last commit does not make the next run's code uncommitted
    status = git("status", "--porcelain", "-uno", "--", ".", ":(exclude)results")
    return {"commit": commit or None, "dirty": bool(status)}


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


def _stamp() -> str:
    return _dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")


def set_aside(path: Path, folder: str, runs: Path | None = None) -> Path:
    """Move the record directory ``path`` to ``<runs>/<folder>/<name>.<stamp>`` (``runs``:
    default its parent; one rename: it needs no free space) and drop this process's lock
    on it."""
    aside = (runs or path.parent) / folder / f"{path.name}.{_stamp()}"
    aside.parent.mkdir(parents=True, exist_ok=True)
    shutil.move(str(path), str(aside))
    release_lock(path)
    return aside


@dataclass
class Run:
    """An open run directory. Create with :meth:`open`.

    ``path`` is where the run's files are written. A replacement (``overwrite=True`` over
    an existing record) is written in ``runs/.replacing/<id>/`` while ``home``, the
    record's own place, keeps the old record untouched: :meth:`finish` swaps them (the old
    record then moves to ``runs/.replaced/``), and a replacement that does not finish
    (:meth:`abandon`, or a killed process) never touched the old record.
    """

    path: Path
    cfg: config_mod.RunConfig
    home: Path | None = None
    on_swap: list[Callable[[], None]] = field(default_factory=list)
    """Called after a finished replacement took the record's place (a trainer moves the
    data it keeps under the run's id: ``baselines/trainers/common.py``)."""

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
        held and before anything is written; it raises to refuse. A start whose first
        writes fail (a full disk) leaves nothing in the way of the same command: its
        directory moves to ``.failed/``."""
        if resume and overwrite:
            raise UsageError("--resume and --overwrite exclude each other")
        runs = root or results_root() / "runs"
        for folder in (runs.parent, runs):
            if folder.exists() and not folder.is_dir():
                raise UsageError(
                    f"{folder} is a file, not a results directory; move it, or "
                    "point FGBENCH_RESULTS at a directory"
                )
        path = runs / (name or run_id(cfg))
        _check_name(path)
        run = cls(path, cfg)
        try:
            return run._open(resume, overwrite, check)
        except BaseException:
            for held in (run.path, path):
                release_lock(held)  # a refused or failed open holds nothing
            raise

    def _open(self, resume: bool, overwrite: bool, check) -> Run:
        path = self.path
        staging = path.parent / ".replacing" / path.name
        if not path.exists() and (staging / "summary.json").exists():
            hold_lock(staging)  # killed between the swap's two renames: finish the swap
            os.replace(staging, path)
            rekey_lock(staging, path)
            print(f"a finished replacement of {path.name} was moved into place at {path}")
        if resume and staging.is_dir() and (path / "summary.json").exists():
            self.home, self.path = path, staging  # continue an interrupted replacement
            path = staging
            hold_lock(self.home)
        if path.exists():
            if (path / "summary.json").exists() and not overwrite:  # before any lock: a
                raise UsageError(  # read-only checkout still says what is there
                    f"run {path.name} is already recorded at {path}; pass --overwrite to "
                    "replace it (the old record moves to runs/.replaced/ once the new one "
                    "is finished)"
                )
            hold_lock(path)  # refuses a run that a live process is writing
            if overwrite:
                self._stage()
            elif not resume:
                raise UsageError(
                    f"an unfinished run {path.name} exists at {path}; pass --resume to continue "
                    "it or --overwrite to start over"
                )
            else:
                self._check_readable()
                if check is not None:
                    check(path)
                self._check_config_matches()  # (may rewrite config.json: checks come first)
        elif resume:
            raise UsageError(f"nothing to resume: no run {path.name} at {path}{_siblings(path)}")
        new = not self.path.exists()
        try:
            self._start(resume)
        except BaseException:
            if new or self.home is not None:  # nothing of it is worth resuming
                self._set_aside_quietly()
            raise
        return self

    def _stage(self) -> None:
        """Write the replacement of the record at ``path`` beside it, in ``.replacing/``;
        a replacement left there by a killed process moves to ``.failed/`` first."""
        staging = self.path.parent / ".replacing" / self.path.name
        if staging.exists():
            hold_lock(staging)
            aside = set_aside(staging, ".failed", self.path.parent)
            print(
                f"an earlier replacement of {self.path.name} that did not finish was moved "
                f"to {aside}"
            )
        self.home, self.path = self.path, staging

    def _start(self, resume: bool) -> None:
        path = self.path
        path.mkdir(parents=True, exist_ok=True)
        hold_lock(path)
        if not (path / "config.json").exists():
            atomic_write_json(path / "config.json", config_mod.to_dict(self.cfg))
        meta = self.read_json("meta.json") if (path / "meta.json").exists() else {}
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

    def _set_aside_quietly(self) -> Path | None:
        try:
            runs = (self.home or self.path).parent
            return set_aside(self.path, ".failed", runs) if self.path.exists() else None
        except OSError:
            return None

    def abandon(self, quiet: bool = False) -> None:
        """The run stopped with an error or a signal: a replacement moves to ``.failed/``
        (the record it was to replace stays where it is, as it was); a new run with no
        checkpoint to resume from moves there too, so the same command can simply be run
        again. Never raises: the original error (and its exit code) is what the user
        must see."""
        if self.finished and self.home is None:
            return
        replacing = self.home is not None
        if any(self.path.glob("checkpoint*.pt")):  # for --resume
            if replacing:
                release_lock(self.home)
                print(
                    f"the replacement did not finish: the recorded run {self.id} stays at "
                    f"{self.home}; the replacement, at {self.path}, continues with --resume "
                    "(or starts over with --overwrite)"
                )
            return
        try:
            aside = set_aside(self.path, ".failed", (self.home or self.path).parent)
        except Exception as err:  # noqa: BLE001 - see the docstring
            print(
                f"warning: could not move the failed attempt {self.path} aside: {err}",
                file=sys.stderr,
            )
            return
        if replacing:
            release_lock(self.home)
            print(
                f"the replacement did not finish: the recorded run {self.id} stays at "
                f"{self.home}; the attempt was moved to {aside}"
            )
        elif not quiet:  # on stdout: stderr keeps the one line that says what went wrong
            print(f"the failed attempt had no checkpoint to resume from; it was moved to {aside}")

    def _check_config_matches(self) -> None:
        """A resume of the same id with another resolved config (the profile's defaults
        changed since it was recorded): refused unless only evaluation settings or a
        larger step budget differ."""
        stored = self._read_for_resume(records.read_config)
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
        training = [
            k
            for k in diff
            if (not k.startswith("eval.") or k in TRAINING_EVAL_KEYS)
            and not (k == steps and longer)
        ]
        if training:
            raise UsageError(
                f"cannot resume {self.id}: its recorded config differs in {', '.join(training)}; "
                "use the same --profile/--set (a larger train.total_steps is allowed), or "
                "--overwrite"
            )
        if diff:
            self.write_json("config.json", now)
            print(f"resuming {self.id} with new settings: {', '.join(diff)}")

    def _read_for_resume(self, read: Callable[[Path], Any]) -> Any:
        try:
            return read(self.path)
        except records.RecordError as err:
            raise UsageError(
                f"cannot resume {self.id}: {err.path} is unreadable ({err.why}); "
                "repair or delete it, or --overwrite"
            ) from None

    def _check_readable(self) -> None:
        """Before a resume writes anything: the files it will read or append to read back,
        with the shape the suite writes (``benchmark/core/records.py``)."""
        self._read_for_resume(records.read_config)
        if (self.path / "meta.json").exists():
            self._read_for_resume(records.read_meta)
        path = self.path / "curve.csv"
        if path.exists():
            try:
                pd.read_csv(path)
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
        """Append a training-curve row (rewrites the small CSV atomically) and log it to
        TensorBoard (``benchmark/core/training_log.py``)."""
        path = self.path / "curve.csv"
        old = pd.read_csv(path) if path.exists() else pd.DataFrame()
        new = pd.concat([old, pd.DataFrame([row])], ignore_index=True)
        atomic_write_bytes(path, new.to_csv(index=False).encode())
        log_row(self.path, row, len(new) - 1, self.id)  # TensorBoard: <run dir>/tb/

    def finish(self, summary: dict[str, Any]) -> None:
        """Write ``summary.json`` (with the run's :func:`overrides` unless ``summary``
        names them, as an evaluation record does): the run is then finished."""
        meta = self.read_json("meta.json")
        meta["finished"] = _now()
        self.write_json("meta.json", meta)
        summary = {"run": self.id, **summary}
        summary.setdefault("overrides", overrides(self.cfg))
        self.write_json("summary.json", summary)
        if self.home is not None:
            self._swap()

    def _swap(self) -> None:
        """A finished replacement takes the record's place; the old record moves to
        ``.replaced/`` (two renames, both on the same file system)."""
        home, staging = self.home, self.path
        aside = set_aside(home, ".replaced")
        try:
            os.replace(staging, home)
        except BaseException:
            os.replace(aside, home)  # the old record back in its place
            raise
        rekey_lock(staging, home)  # the lock moved with its directory: still held
        self.path, self.home = home, None
        for hook in self.on_swap:
            try:
                hook()
            except Exception as err:  # noqa: BLE001 - the record itself is in place
                print(f"warning: after replacing {home.name}: {err}", file=sys.stderr)


def _check_name(path: Path) -> None:
    """A record's name must be one directory entry the file system can hold."""
    name = path.name
    if name in ("", ".", "..") or "/" in name or "\0" in name:
        raise UsageError(f"'{name}' is not a record name")
    # less the ".<stamp>" (23 bytes) that a set-aside (.failed/, .replaced/) appends
    limit = (os.pathconf(path.parent, "PC_NAME_MAX") if path.parent.is_dir() else 255) - 24
    if len(os.fsencode(name)) > limit:
        raise UsageError(
            f"record name {name[:40]}... is {len(os.fsencode(name))} bytes; a "
            f"record name may have {limit} (the file system's limit, less the "
            "stamp a set-aside adds)"
        )


def _siblings(path: Path) -> str:
    """For "nothing to resume": the runs of the same (task, agent, trainer, profile, seed)
    under other ``--set`` overrides, which are other runs."""
    base = path.name.split("__set-")[0]
    others = sorted(
        p.name
        for p in path.parent.glob(f"{base}*")
        if p.is_dir() and p.name.split("__set-")[0] == base
    )
    if not others:
        return ""
    return (
        f"; this (task, agent, trainer, profile, seed) is recorded as {', '.join(others)}: "
        "--set values that change the config are part of a run's id, so resume it with "
        "the --set it was started with (config.json)"
    )


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
