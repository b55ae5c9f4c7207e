"""State shared by the imitation trainers (BC, DAgger): policy, optimizer, data, resume.

Oracle demonstrations are cached by what determines them (task, dataset, resolution,
episode count, step cap, seed) under ``$FGBENCH_DATA/imitation/demos/``, so that the
agents of one comparison learn from identical demonstrations and record them once.
DAgger rounds depend on the policy and live under the run's own data directory. A
directory is used only once its ``complete.json`` exists (written after ``finalize``), so
an interrupted recording is redone, never half-read.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from baselines import checkpoint as ckpt
from baselines import compute
from baselines.agents import pick_device
from baselines.policy_agent import class_weight_offset, decoding, load_agent
from baselines.trainers import demos as demo_io
from baselines.trainers import imitation
from baselines.trainers.envs import make_env
from benchmark.core import config as config_mod
from benchmark.core.registry import TASKS, resolve_agent
from benchmark.core.runs import atomic_write_json
from benchmark.core.seeding import stable_seed
from tasks.houses import data_dir


def data_root() -> Path:

    return Path(data_dir()) / "imitation"


_LATER_ENV_DEFAULTS = {("train_goal_min_wall", 0.0)}
"""``env`` fields, at their defaults, that :func:`demo_key` leaves out of its hash."""


def demo_key(cfg: config_mod.RunConfig) -> str:
    """Name of the oracle demos a run learns from: readable fields plus a hash of the whole
    ``env`` section (difficulty bins, scenes, scene grouping all change the demos)."""
    fields = {k: v for k, v in config_mod.to_dict(cfg)["env"].items() if not k.startswith("eval_")}
    # Fields added after demos were recorded count only when set (the old names stay).
    fields = {k: v for k, v in fields.items() if (k, v) not in _LATER_ENV_DEFAULTS}
    env = hashlib.blake2b(json.dumps(fields, sort_keys=True).encode(), digest_size=4).hexdigest()
    noise = f"-dart{cfg.il.demo_noise:g}" if cfg.il.demo_noise else ""
    shards = f"-{cfg.il.record_workers}proc" if cfg.il.record_workers > 1 else ""
    expert = f"-{cfg.il.expert}" if cfg.il.expert != "geodesic" else ""
    return (
        f"{cfg.task}-{cfg.env.train_dataset}-{cfg.env.resolution}px-"
        f"{cfg.il.demos}ep-{cfg.env.train_step_cap}steps-seed{cfg.seed}{noise}{expert}{shards}-env{env}"
    )


def recorded(
    cfg: config_mod.RunConfig,
    root: Path,
    episodes: int,
    tag: str,
    *,
    run: Any = None,
    progress: bool = True,
    redo: bool = False,
    views: int = 1,
    **kwargs: Any,
) -> demo_io.DemoTensors:
    """The dataset at ``root``, recorded first (``imitation.record``) unless a finished
    recording is there (``complete.json``, written last); an interrupted one is redone.
    The recording's stats go into ``run``'s curve, if given. Runs that share the demos
    (every agent of a sweep's jobs) take turns on an OS lock beside ``root``: one records,
    the others wait and load what it recorded, none deletes a recording in progress;
    ``redo`` replaces a finished one (under the lock); ``views``: as :func:`demos.load`."""
    if (root / "complete.json").exists() and not redo:  # finished: no lock (read-only data)
        return demo_io.load(root, f"fgbench/{cfg.task}-{tag}", views)
    root.parent.mkdir(parents=True, exist_ok=True)
    with open(root.parent / f".{root.name}.lock", "a+") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"waiting for another process recording {root.name}", flush=True)
            fcntl.flock(lock, fcntl.LOCK_EX)
        if redo or not (root / "complete.json").exists():
            stats = _record_beside(
                root,
                lambda part: imitation.record(
                    cfg, part, episodes, tag=tag, progress=progress, **kwargs
                ),
            )
            if run is not None:
                run.append_curve({"stage": f"record-{tag}", **stats})
    return demo_io.load(root, f"fgbench/{cfg.task}-{tag}", views)


def _record_beside(root: Path, record: Callable[[Path], dict[str, Any]]) -> dict[str, Any]:
    """Record a dataset into ``.<name>.partial`` beside ``root`` and rename it to ``root``
    once complete (``complete.json`` written): a recording that fails (a full disk, a
    signal) leaves neither a partial dataset in ``root``'s place nor the space it took, and
    a dataset it was to replace (``--overwrite``) stays as it was."""
    partial = root.parent / f".{root.name}.partial"
    if partial.exists():
        shutil.rmtree(partial)  # an interrupted recording: redone
    try:
        stats = record(partial)
        atomic_write_json(partial / "complete.json", stats)
    except BaseException as err:
        shutil.rmtree(partial, ignore_errors=True)
        if isinstance(err, OSError) and err.filename is None:
            err.filename = str(partial)  # lerobot's and pyarrow's write errors name no file
        raise
    if root.exists():
        shutil.rmtree(root)  # the one replaced (--overwrite), or an interrupted older one
    os.replace(partial, root)
    return stats


def _move_data(src: Path, dst: Path) -> None:
    """A finished replacement's rollouts take the replaced record's place."""
    if dst.exists():
        shutil.rmtree(dst)
    if src.exists():
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)


class ImitationSession:
    """``round``: 0 = nothing trained, 1 = BC done, 1 + k = k DAgger rounds done."""

    def __init__(self, cfg: config_mod.RunConfig, run: Any, *, progress: bool = True):
        from baselines.agents import build

        self.cfg, self.run, self.progress = cfg, run, progress
        torch.manual_seed(stable_seed("il-init", cfg.seed))
        task = TASKS.get(cfg.task)
        env = make_env(task, cfg)
        self.spaces = (env.observation_space, env.action_space)
        env.close()
        rgb_shape = self.spaces[0]["rgb"].shape  # (H, W, 3) or panoramic (V, H, W, 3)
        self.views = rgb_shape[0] if len(rgb_shape) == 4 else 1
        spec, variant = resolve_agent(cfg.agent)
        self.build_kwargs = cfg.policy.build_kwargs()
        self.policy = build(spec.name, variant, *self.spaces, **self.build_kwargs)
        self.setting = compute.from_config(cfg, pick_device(cfg.device))
        self.setting.prepare(self.policy.to(self.setting.device))
        if run is not None:
            compute.record(run, self.setting)  # auto, resolved
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=cfg.il.lr)
        self.round = 0
        self.class_weights: list[float] | None = None  # of the last fit (il.class_weighting)
        self.config_dict = config_mod.to_dict(cfg)
        self.ckpt_path = run.path / "checkpoint.pt" if run is not None else None
        runs = data_root() / "runs"
        # a replacement (--overwrite) keeps its rollouts apart from the record it replaces
        # and takes their place with it (Run.on_swap)
        replacing = getattr(run, "home", None) is not None
        self.own_dir = runs / (
            f".replacing/{run.id}" if replacing else run.id if run is not None else "unrecorded"
        )
        if replacing:
            run.on_swap.append(functools.partial(_move_data, self.own_dir, runs / run.id))
        if self.ckpt_path is None or not self.ckpt_path.exists():
            # A fresh start (a new or --overwrite'n run): rollouts left by an earlier run of
            # the same id were made by another policy and must not be aggregated.
            shutil.rmtree(self.own_dir, ignore_errors=True)
        else:
            payload = ckpt.load(self.ckpt_path, expect=self.config_dict)
            ckpt.load_policy_state(self.policy, payload["policy"], self.ckpt_path)
            self.optimizer.load_state_dict(payload["optimizer"])
            self.round = payload["round"]
            self.class_weights = payload.get("class_weights")

    # --- data -------------------------------------------------------------------------
    def _recorded(self, root: Path, episodes: int, tag: str, **kwargs: Any) -> demo_io.DemoTensors:
        return recorded(
            self.cfg,
            root,
            episodes,
            tag,
            run=self.run,
            progress=self.progress,
            views=self.views,
            **kwargs,
        )

    def demos(self) -> demo_io.DemoTensors:
        """The oracle demos plus every DAgger round already finished (on resume)."""
        parts = [
            self._recorded(
                data_root() / "demos" / demo_key(self.cfg),
                self.cfg.il.demos,
                "demos",
                noise=self.cfg.il.demo_noise,
            )
        ]
        for it in range(max(self.round - 1, 0)):  # DAgger rounds already aggregated
            root = self.own_dir / f"dagger{it + 1}"
            if (root / "complete.json").exists():
                parts.append(
                    demo_io.load(root, f"fgbench/{self.cfg.task}-dagger{it + 1}", self.views)
                )
        return demo_io.DemoTensors.cat(parts) if len(parts) > 1 else parts[0]

    def rollouts(self, it: int, beta: float) -> demo_io.DemoTensors:
        undo = self.cfg.eval.undo_class_weighting  # the rollout policy acts as evaluated
        return self._recorded(
            self.own_dir / f"dagger{it + 1}",
            self.cfg.il.dagger_episodes,
            f"dagger{it + 1}",
            policy=self.policy,
            build=(self.spaces, self.build_kwargs),
            beta=beta,
            logit_offset=class_weight_offset(self.class_weights) if undo else None,
        )

    # --- training ---------------------------------------------------------------------
    def fit(self, data, *, epochs: int, stage: str, next_round: int | None = None) -> None:
        result = imitation.fit(
            self.policy,
            data,
            self.cfg.il,
            seed=self.cfg.seed,
            epochs=epochs,
            run=self.run,
            stage=stage,
            progress=self.progress,
            optimizer=self.optimizer,
            setting=self.setting,
        )
        self.class_weights = result["class_weights"]
        if next_round is not None:
            self.round = next_round
        self.save()

    def save(self) -> None:
        if self.ckpt_path is None:
            return
        ckpt.save(
            self.ckpt_path,
            config=self.config_dict,
            policy=self.policy,
            optimizer=self.optimizer.state_dict(),
            round=self.round,
            spaces=self.spaces,
            build_kwargs=self.build_kwargs,
            class_weights=self.class_weights,
        )

    def finish(self) -> Callable[[], Any]:
        self.save()
        if self.ckpt_path is None:
            return lambda: None
        if self.run is not None:
            self.run.write_json("imitation.json", {"demo_key": demo_key(self.cfg)})
        return functools.partial(
            load_agent, str(self.ckpt_path), seed=self.cfg.seed, **decoding(self.cfg)
        )
