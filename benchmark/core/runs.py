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

Every file is written atomically (temp file + ``os.replace``), so an interrupted run
never leaves a half-written record. A finished run is never replaced unless the caller
asks (``overwrite=True``), and even then the old record is moved aside, not deleted.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import importlib.metadata
import io
import itertools
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from benchmark.core import config as config_mod
from benchmark.core import records
from benchmark.core.errors import UsageError, reason
from benchmark.core.locks import hold_lock, rekey_lock, release_lock

REPO_ROOT = Path(__file__).resolve().parents[2]  # benchmark/core/runs.py -> the repository
# The installed packages a run's results can depend on, recorded in its meta.json. rliable
# (the optional `analysis` extra) is not among them: no code path uses it yet, and once the
# tables use it, it is the tables', not a run's, dependency.
PACKAGES = (
    "torch", "numpy", "gymnasium", "miniworld", "mani-skill", "sapien", "lerobot",
    "pandas", "opencv-python", "kornia", "mcap",
)  # fmt: skip


def results_root() -> Path:
    """``results/`` of the checkout; ``FGBENCH_RESULTS`` overrides (tests use a tmp dir).
    Set but empty is an error, not the current directory."""
    value = os.environ.get("FGBENCH_RESULTS")
    if value is None:
        return REPO_ROOT / "results"
    if not value.strip():
        raise UsageError("FGBENCH_RESULTS is set but empty; unset it (results/ of the "
                         "checkout) or name a directory")  # fmt: skip
    return Path(value)


def paper_root(root: Path | None = None) -> Path:
    """The paper's transcribed numbers: ``paper/`` under ``root`` (default
    :func:`results_root`), or the checkout's ``results/paper/`` when that one has none (a
    new or empty ``FGBENCH_RESULTS``)."""
    own = (root or results_root()) / "paper"
    return own if own.is_dir() else REPO_ROOT / "results" / "paper"


#: ``eval.*`` settings that also act during training (so a resume may not change them).
TRAINING_EVAL_KEYS = ("eval.undo_class_weighting",)


#: Settings that choose where or how fast a run executes, not what it learns or measures
#: (``il.record_envs``: the episodes and their order do not depend on it): they never make
#: a run another run.
EXECUTION_KEYS = ("device", "eval.workers", "il.record_envs", "train.checkpoint_interval")


def profile_config(cfg: config_mod.RunConfig) -> config_mod.RunConfig:
    """The config the profile alone gives ``cfg``'s (task, agent, trainer, profile, seed)."""
    from benchmark.core.registry import PROFILES

    base = config_mod.RunConfig(task=cfg.task, agent=cfg.agent, trainer=cfg.trainer,
                                profile=cfg.profile, seed=cfg.seed)  # fmt: skip
    return config_mod.apply_overrides(base, PROFILES.get(cfg.profile).resolved(cfg.task))


def overrides(cfg: config_mod.RunConfig) -> dict[str, Any]:
    """The settings in which ``cfg`` differs from its profile's config (flat keys, JSON
    values), less :data:`EXECUTION_KEYS`; ``{}``: the profile's own run. A ``ppo-ft`` run's
    ``ppo.init_from`` naming the profile's imitation run (its default) is no override."""
    from benchmark.core.registry import PROFILES, load_builtins

    load_builtins()
    if cfg.profile not in PROFILES.names():
        return {}
    base = profile_config(cfg)
    if cfg.trainer == "ppo-ft" and cfg.ppo.init_from == default_init_source(cfg):
        base.ppo.init_from = cfg.ppo.init_from
    now, then = (config_mod.flatten(json.loads(json.dumps(config_mod.to_dict(c))))
                 for c in (cfg, base))  # fmt: skip
    keys = sorted(k for k in set(now) | set(then)
                  if now.get(k) != then.get(k) and k not in EXECUTION_KEYS)  # fmt: skip
    return {k: now.get(k) for k in keys}


def default_init_source(cfg: config_mod.RunConfig) -> str:
    """The run a ``ppo-ft`` run starts from by default: the same agent's run of the
    profile's imitation trainer, as the profile makes it."""
    import dataclasses

    from benchmark.core.registry import default_trainer

    source = dataclasses.replace(cfg, trainer=default_trainer(cfg.profile, cfg.task))
    return run_id(profile_config(source))


def overrides_tag(changed: dict[str, Any]) -> str:
    """``set-`` and 8 hex digits of a stable hash of the overrides ("" for none)."""
    if not changed:
        return ""
    text = json.dumps(changed, sort_keys=True, default=str)
    return "set-" + hashlib.blake2b(text.encode(), digest_size=4).hexdigest()


def run_id(cfg: config_mod.RunConfig) -> str:
    """``task__agent__trainer__profile__seedN``, and ``__set-<hash>`` when ``--set``
    overrides make the resolved config differ from the profile's (:func:`overrides`)."""
    agent = cfg.agent.replace(":", "-")
    base = f"{cfg.task}__{agent}__{cfg.trainer}__{cfg.profile}__seed{cfg.seed}"
    tag = overrides_tag(overrides(cfg))
    return f"{base}__{tag}" if tag else base


@dataclass(frozen=True)
class Provenance:
    """What a record says of where it came from: whether any of its sessions ran from an
    uncommitted tree, and the settings it was recorded with beyond its profile's."""

    dirty: bool
    overrides: dict[str, Any]


def provenance(record: Path) -> Provenance:
    """A run's or evaluation record's :class:`Provenance`, from its ``summary.json``
    (``overrides``, written since run ids hold them) or, for older records, the ``--set``
    arguments of its sessions (``meta.json``), less :data:`EXECUTION_KEYS` and, for an
    evaluation record, ``eval.splits`` (its name holds them)."""
    try:
        meta = json.loads((record / "meta.json").read_text())
        sessions = [s for s in meta.get("sessions", []) if isinstance(s, dict)]
    except (OSError, ValueError, AttributeError):
        sessions = []
    dirty = any(s.get("dirty") for s in sessions)
    try:
        summary = json.loads((record / "summary.json").read_text())
    except (OSError, ValueError):
        summary = {}
    changed = summary.get("overrides") if isinstance(summary, dict) else None
    if not isinstance(changed, dict):
        changed = _legacy_overrides(record, sessions)
    return Provenance(dirty, dict(changed))


def _legacy_overrides(record: Path, sessions: list[dict]) -> dict[str, Any]:
    """A record written before summaries named their overrides: the keys its sessions
    passed with ``--set`` (``--set k=v`` or ``--set=k=v``) whose value in its stored
    config is not its profile's, less :data:`EXECUTION_KEYS` and, for an evaluation
    record, ``eval.splits`` (its name holds them)."""
    skip = {*EXECUTION_KEYS, *(("eval.splits",) if (record / "source.json").exists() else ())}
    keys: dict[str, str] = {}
    for session in sessions:
        argv = [str(a) for a in session.get("argv", [])]
        pairs = [(a, b) for a, b in itertools.pairwise(argv) if a == "--set"]
        pairs += [("--set", a.removeprefix("--set=")) for a in argv if a.startswith("--set=")]
        for _, value in pairs:
            key, _, raw = value.partition("=")
            if key not in skip:
                keys[key] = raw
    if not keys:
        return {}
    try:
        stored = config_mod.stored_flat(json.loads((record / "config.json").read_text()))
        cfg = config_mod.from_dict(json.loads((record / "config.json").read_text()))
        base = config_mod.flatten(json.loads(json.dumps(config_mod.to_dict(profile_config(cfg)))))
    except (OSError, ValueError, KeyError, TypeError, UsageError):
        return keys  # unreadable: every --set stands
    return {k: stored.get(k, v) for k, v in keys.items() if stored.get(k, v) != base.get(k)}


def file_mode() -> int:
    """The mode a new file gets under this process's umask (0o666 less the umask): what
    ``open()`` would give, and what the atomic writer gives its temp file (``mkstemp``
    makes it 0600 whatever the umask, so others sharing ``results/`` could not read it)."""
    try:  # Linux 4.7+: read, without setting it (os.umask sets; racy with threads)
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temp file and ``os.replace``: a reader sees the
    old content or the new, never a part. The file gets the umask's mode (:func:`file_mode`);
    a failed write leaves no temp file, and its error names ``path``."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        if err.filename is None:
            err.filename = str(path)
        raise
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), file_mode())
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError) and err.filename in (None, tmp):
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
                raise UsageError(f"{folder} is a file, not a results directory; move it, or "
                                 "point FGBENCH_RESULTS at a directory")  # fmt: skip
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
            print(f"an earlier replacement of {self.path.name} that did not finish was moved "
                  f"to {aside}")  # fmt: skip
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
                print(f"the replacement did not finish: the recorded run {self.id} stays at "
                      f"{self.home}; the replacement, at {self.path}, continues with --resume "
                      "(or starts over with --overwrite)")  # fmt: skip
            return
        try:
            aside = set_aside(self.path, ".failed", (self.home or self.path).parent)
        except Exception as err:  # noqa: BLE001 - see the docstring
            print(f"warning: could not move the failed attempt {self.path} aside: {err}",
                  file=sys.stderr)  # fmt: skip
            return
        if replacing:
            release_lock(self.home)
            print(f"the replacement did not finish: the recorded run {self.id} stays at "
                  f"{self.home}; the attempt was moved to {aside}")  # fmt: skip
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

    def _read_for_resume(self, read: Callable[[Path], Any]) -> Any:
        try:
            return read(self.path)
        except records.RecordError as err:
            raise UsageError(f"cannot resume {self.id}: {err.path} is unreadable ({err.why}); "
                             "repair or delete it, or --overwrite") from None  # fmt: skip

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
        """Append a training-curve row (rewrites the small CSV atomically)."""
        path = self.path / "curve.csv"
        old = pd.read_csv(path) if path.exists() else pd.DataFrame()
        new = pd.concat([old, pd.DataFrame([row])], ignore_index=True)
        atomic_write_bytes(path, new.to_csv(index=False).encode())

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
        raise UsageError(f"record name {name[:40]}... is {len(os.fsencode(name))} bytes; a "
                         f"record name may have {limit} (the file system's limit, less the "
                         "stamp a set-aside adds)")  # fmt: skip


def _siblings(path: Path) -> str:
    """For "nothing to resume": the runs of the same (task, agent, trainer, profile, seed)
    under other ``--set`` overrides, which are other runs."""
    base = path.name.split("__set-")[0]
    others = sorted(p.name for p in path.parent.glob(f"{base}*")
                    if p.is_dir() and p.name.split("__set-")[0] == base)  # fmt: skip
    if not others:
        return ""
    return (
        f"; this (task, agent, trainer, profile, seed) is recorded as {', '.join(others)}: "
        "--set values that change the config are part of a run's id, so resume it with "
        "the --set it was started with (config.json)"
    )


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
