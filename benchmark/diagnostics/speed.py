"""The speed report: each training loop's rate beside the rate it should approach.

A loop far below what its environment (or its model) can do loses time somewhere: process
start-up, data movement, logging. Each figure runs the suite's own code path at a small
size on the mini profile's config, resolved as ``benchmark run --profile mini`` does, and
is compared with a limit (``ratio`` = rate / limit):

* ``env``: ``ImageNavEnv`` alone in this process (mini training split, step cap, scene
  grouping), random non-STOP actions, resets included, at 64 and 128 px: the limits.
* ``demos``: DART-noised oracle demos into a LeRobotDataset (``imitation.record``) with 2
  recorders (limit 2 x env 64 px) and 1 (limit env 64 px).
* ``dagger``: ``record`` with a freshly built EF policy acting (beta 0), 2 recorders.
* ``bc``: one epoch of ``imitation.fit`` on those demos, beside the policy's own BC step
  (forward, cross-entropy, backward, Adam) on random frames at the same batch; then that
  step for EF, MF and late fusion in each compute mode (``baselines/compute.py``: bf16
  autocast, channels-last, and for EF ``torch.compile``), each beside the same agent's
  fp32 eager rate measured in the same call (``ratio``: the mode's speed-up).
* ``eval``: ``evaluation.evaluate`` of a fresh EF policy on rooms/val with 1 worker and with
  2 (limit: 2 x the 1-worker rate), the same episodes.
* ``rearrange``: DART-noised oracle decisions at 128 px recorded by 1 recorder, beside the
  env's own rate for the same episodes and decisions.
* ``ppo``: ``ppo.train_policy`` for EF, late fusion and MF (mini PPO settings); limits env
  64 px and the model's own bound: a rollout forward at ``num_envs`` per step plus
  ``ppo_epoch`` training steps per sample (``speed_rates.ppo_model_bound``); on 2 CPU
  cores the model, not the env, is what PPO can approach. EF again with
  ``train.precision=bf16`` (``ppo ef bf16``; not in ``--quick``).
* ``matchers``: the same PPO loop for skip fusion with OpenCV SIFT (``sf``) and with
  kornia's batched SIFT (``sf:torch``, on the GPU when there is one): the training frames/s
  of supp. Table 1 (``benchmark tables`` puts them beside the paper's).

Rates are steady-state. Recording and evaluation start processes and build envs (~20 s
for 2 recorders on a busy 2-core machine): they are timed by their per-episode callbacks
(``speed_rates.Ticks``) from when each process has finished its first episode, and the
rest of a call is ``overhead_s``. Env rates exclude the build and first reset, BC's is
``fit``'s own figure, PPO's comes from its curve between its first and last update. All
files go to a temporary directory (episode files too, unless ``data_dir`` is given).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmark.core import graphics
from benchmark.core.errors import UnknownNameError
from benchmark.core.progress import Progress
from benchmark.core.registry import resolve_agent
from benchmark.diagnostics.speed_rates import (
    bc_step_rate,
    env_steps_per_s,
    eval_rate,
    mini_config,
    ppo_model_bound,
    ppo_rate,
    rearrange_env_rate,
    record_rate,
)

#: Agents whose BC step the report times in every compute mode (``baselines/compute.py``).
BC_AGENTS = ("ef", "mf", "baseline")
#: The compute modes timed for each (fp32 eager first: the others' reference).
MODES: tuple[dict[str, object], ...] = (
    {},
    {"precision": "bf16"},
    {"channels_last": True},
    {"precision": "bf16", "channels_last": True},
)
COMPILED: tuple[dict[str, object], ...] = (
    {"compile": True},
    {"precision": "bf16", "compile": True},
)
"""Compiled modes, timed only for ``Sizes.compile``'s agents (a compilation takes a minute
or more on a CPU)."""

FIGURES = ("env", "demos", "dagger", "bc", "eval", "rearrange", "ppo", "matchers")
PPO_AGENTS = ("ef", "baseline", "mf")
MATCHER_AGENTS = ("sf", "sf:torch")
"""Skip fusion with per-image OpenCV SIFT and with kornia's batched SIFT (paper supp.
Table 1 compares the training FPS of SIFT with batched SuperPoint + SuperGlue)."""


@dataclass(frozen=True)
class Sizes:
    """How much work each figure does (each must give a loop more items than processes)."""

    env_steps: int = 1500
    demo_episodes: int = 40  # 2 recorders; 1 recorder records half as many
    # 2 recorders x 8 envs in lockstep, each env running whole scene blocks (10 episodes
    # of one scene): 16 blocks per recorder, as mini's 1,000-episode round has 50
    dagger_episodes: int = 320
    bc_steps: int = 5  # timed batches of the BC-step limit
    eval_episodes: int = 48  # evaluation hands out jobs of 4 episodes
    rearrange_episodes: int = 10
    ppo_updates: int = 10
    compile: tuple[str, ...] = ("ef",)  # agents whose compiled BC step is timed
    ppo_modes: tuple[str, ...] = ("bf16",)  # EF's PPO loop also in these precisions


DEFAULT = Sizes()
QUICK = Sizes(
    env_steps=300,
    demo_episodes=10,
    dagger_episodes=32,
    bc_steps=2,
    eval_episodes=24,
    rearrange_episodes=4,
    ppo_updates=3,
    compile=(),
    ppo_modes=(),
)


@dataclass
class Row:
    """One line of the report; ``limit`` is None for the limits themselves."""

    name: str
    rate: float
    unit: str
    limit: float | None = None
    limit_of: str = ""
    overhead_s: float | None = None
    note: str = ""

    @property
    def ratio(self) -> float | None:
        return self.rate / self.limit if self.limit else None


def check_figures(names: Sequence[str]) -> list[str]:
    """``names`` in report order, without repeats; an unknown one is a one-line error."""
    for name in names:
        if name not in FIGURES:
            raise UnknownNameError("figure", name, FIGURES, where="in --only")
    return [f for f in FIGURES if f in names]


class _Report:
    """One measurement: rows by name, and the pieces figures share (configs, the demos,
    imitation sessions), each made once, when a figure first needs it."""

    def __init__(self, scratch: Path, sizes: Sizes):
        self.scratch, self.sizes, self.rows = scratch, sizes, {}
        self.nav = mini_config()
        self._sessions: dict[str, Any] = {}

    def add(self, *args: Any, **kwargs: Any) -> None:
        row = Row(*args, **kwargs)
        self.rows.setdefault(row.name, row)

    def env(self, resolution: int = 64) -> float:
        name = f"env {resolution}px"
        if name not in self.rows:
            rate = env_steps_per_s(self.nav, resolution, self.sizes.env_steps)
            self.add(name, rate, "steps/s", limit_of="(a limit)")
        return self.rows[name].rate

    def session(self, tag: str):
        """A fresh EF imitation session (policy, optimizer, spaces) with its own run."""
        if tag not in self._sessions:
            from baselines.trainers.common import ImitationSession
            from benchmark.core.runs import Run

            run = Run.open(self.nav, root=self.scratch / f"runs-{tag}")
            self._sessions[tag] = ImitationSession(self.nav, run, progress=False)
        return self._sessions[tag]

    def demos(self):
        """The mini demos of ``fig_demos`` (2 recorders; recorded untimed if it did not run)."""
        from baselines.trainers import demos as demo_io
        from baselines.trainers import imitation

        root = self.scratch / f"demos-{self.nav.il.record_workers}-proc"
        if not root.exists():
            imitation.record(
                self.nav,
                root,
                self.sizes.demo_episodes,
                tag="demos",
                noise=self.nav.il.demo_noise,
                progress=False,
            )
        return demo_io.load(root, f"fgbench/{self.nav.task}-demos")

    def fig_env(self) -> None:
        self.env(64)
        self.env(128)

    def record(
        self,
        name: str,
        cfg,
        episodes: int,
        limit: float,
        limit_of: str,
        unit: str = "frames/s",
        **record_kwargs: Any,
    ) -> None:
        root = self.scratch / name.replace(" ", "-")
        rate, overhead, per = record_rate(cfg, root, episodes, **record_kwargs)
        self.add(name, rate, unit, limit, limit_of, overhead, f"{per:.1f} {unit[:-2]}/episode")

    def fig_demos(self) -> None:
        env = self.env(64)
        for workers in (2, 1):
            cfg = mini_config(overrides=[f"il.record_workers={workers}"])
            n = max(self.sizes.demo_episodes * workers // 2, 2)
            self.record(
                f"demos {workers} proc",
                cfg,
                n,
                workers * env,
                f"{workers} x env 64px",
                tag="demos",
                noise=cfg.il.demo_noise,
            )

    def fig_dagger(self) -> None:
        env, s, workers = self.env(64), self.session("il"), self.nav.il.record_workers
        # The untrained policy drives (beta 0) and never STOPs (its STOP logit offset by
        # -30), so each rollout runs to the step cap as a learning policy's early ones do;
        # without the offset a random policy STOPs after ~4 steps and resets dominate.
        never_stop = [-30.0] + [0.0] * (s.policy.num_actions - 1)
        learner = {"policy": s.policy, "build": (s.spaces, s.build_kwargs), "beta": 0.0}
        # mini's recorders step il.record_envs envs in lockstep; 1 env each = the old loop
        for envs in dict.fromkeys((self.nav.il.record_envs, 1)):
            cfg = mini_config(overrides=[f"il.record_envs={envs}"])
            self.record(
                f"dagger {workers} proc x {envs} env",
                cfg,
                self.sizes.dagger_episodes,
                workers * env,
                f"{workers} x env 64px",
                tag="dagger1",
                logit_offset=never_stop,
                **learner,
            )

    def fig_bc(self) -> None:
        from baselines.trainers import imitation

        s, il, data = self.session("il"), self.nav.il, self.demos()
        fit = imitation.fit(
            s.policy,
            data,
            il,
            seed=self.nav.seed,
            epochs=1,
            stage="speed",
            progress=False,
            optimizer=s.optimizer,
        )
        limit = bc_step_rate(s.policy, s.spaces[0], il.batch_episodes, il.lr, self.sizes.bc_steps)
        step = f"bc step b{il.batch_episodes}"
        self.add(f"{step} (random frames)", limit, "samples/s", limit_of="(a limit)")
        self.add("bc fit", fit["samples_per_s"], "samples/s", limit, step)
        self.bc_modes(s)

    def bc_modes(self, s) -> None:
        """Each agent's BC step (random frames, the mini batch) in each compute mode, beside
        its fp32 eager rate measured here: the speed-up a setting buys (``bc ef bf16``...)."""
        from baselines.agents import build
        from baselines.compute import cpu_has_bf16, resolve

        il, device = self.nav.il, s.policy.device
        bf16 = "native bf16" if cpu_has_bf16() else "bf16 emulated: no AVX512-BF16/AMX"
        if device.type != "cpu":
            bf16 = f"on {device}"
        for agent in BC_AGENTS:
            spec, variant = resolve_agent(agent)
            policy = build(spec.name, variant, *s.spaces, **s.build_kwargs).to(device)
            modes = MODES + (COMPILED if agent in self.sizes.compile else ())
            fp32 = None
            for mode in modes:
                setting = resolve(device, **mode)
                args = (policy, s.spaces[0], il.batch_episodes, il.lr, self.sizes.bc_steps)
                rate = bc_step_rate(*args, setting)
                name, note = f"bc {agent} {setting.label}", ""
                if setting.precision == "bf16":
                    note = bf16
                if fp32 is None:
                    fp32 = rate
                    self.add(name, rate, "samples/s", limit_of="(fp32 eager)", note=note)
                else:
                    self.add(name, rate, "samples/s", fp32, f"bc {agent} fp32", note=note)

    def fig_eval(self) -> None:
        cfg = mini_config(overrides=["eval.splits=rooms/val"])
        make_agent = self.session("eval").finish()  # a checkpoint of the fresh policy
        n = self.sizes.eval_episodes  # the same episodes (and steps) for both
        one, overhead, steps = eval_rate(cfg, make_agent, 1, n)
        self.add(
            "eval 1 proc",
            one,
            "episodes/s",
            None,
            "(a limit)",
            overhead,
            f"{steps:.1f} steps/episode",
        )
        two, overhead, steps = eval_rate(cfg, make_agent, 2, n)
        self.add(
            "eval 2 proc",
            two,
            "episodes/s",
            2 * one,
            "2 x eval 1 proc",
            overhead,
            f"{steps:.1f} steps/episode",
        )

    def fig_rearrange(self) -> None:
        cfg = mini_config("rearrange", overrides=["il.record_workers=1"])
        env = rearrange_env_rate(cfg, self.sizes.rearrange_episodes)
        self.add("rearrange env 128px", env, "decisions/s", limit_of="(a limit)")
        self.record(
            "rearrange demos 1 proc",
            cfg,
            self.sizes.rearrange_episodes,
            env,
            "rearrange env",
            unit="decisions/s",
            tag="demos",
            noise=cfg.il.demo_noise,
        )

    def fig_matchers(self) -> None:
        import torch

        self.fig_ppo(MATCHER_AGENTS, "cuda" if torch.cuda.is_available() else "cpu")

    def fig_ppo(self, agents: Sequence[str] = PPO_AGENTS, device: str = "") -> None:
        env, base = self.env(64), mini_config(trainer="ppo")
        total = self.sizes.ppo_updates * base.ppo.num_steps * base.ppo.num_envs
        runs = [(agent, "") for agent in agents]
        if device == "":  # the main PPO figure: EF also in the other precisions
            runs += [("ef", mode) for mode in self.sizes.ppo_modes if "ef" in agents]
        for agent, mode in runs:
            sets = [f"train.total_steps={total}", "train.log_interval=1"]
            sets += [f"train.precision={mode}"] if mode else []
            cfg = mini_config(agent=agent, trainer="ppo", overrides=sets)
            name = f"ppo {agent}" + (f" {mode}" if mode else "")
            bound = ppo_model_bound(cfg, self.sizes.ppo_updates * 10)
            self.add(f"{name} model bound", bound, "steps/s", limit_of="(a limit)")
            rate, overhead = ppo_rate(cfg, self.scratch / "ppo")
            note = f"{rate / bound:.2f} of its model bound" + (f"; {device}" if device else "")
            self.add(name, rate, "steps/s", env, "env 64px", overhead, note)


@contextlib.contextmanager
def _env_var(name: str, value: str):
    """Set environment variable ``name`` for the block, then restore it."""
    before = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = before


def measure(
    figures: Sequence[str] = FIGURES,
    sizes: Sizes = DEFAULT,
    *,
    threads: int = 0,
    data_dir: str | None = None,
    progress: bool = True,
) -> list[Row]:
    """The rows of ``figures`` (names in :data:`FIGURES`), with every limit they are
    compared with. ``threads``: torch threads of this process meanwhile (0: as they are;
    recorders and eval workers use 1 each). ``data_dir``: the ``FGBENCH_DATA`` to use
    (default: a temporary one; pass the current one where subprocesses have run already:
    a forkserver keeps the environment it started with)."""
    import torch

    figures = check_figures(figures)
    graphics.require("egl")  # fail before minutes of measuring, as `benchmark run` does
    if "rearrange" in figures:
        graphics.require("vulkan")
    with (
        tempfile.TemporaryDirectory(prefix="fgbench-speed-") as tmp,
        _env_var("FGBENCH_DATA", data_dir or str(Path(tmp) / "data")),
    ):
        report, before = _Report(Path(tmp), sizes), torch.get_num_threads()
        bar = Progress(len(figures), "speed", enabled=progress, unit="figure")
        try:
            torch.set_num_threads(threads or before)
            for done, name in enumerate(figures, 1):
                getattr(report, f"fig_{name}")()
                bar.update(done, last=name)
        finally:
            torch.set_num_threads(before)
            bar.close()
    return list(report.rows.values())
