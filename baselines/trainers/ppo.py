"""PPO (and, with a process group, DD-PPO) for the suite's recurrent policies.

Reads top to bottom like CleanRL's ``ppo_atari.py``: build envs and policy, resume if a
checkpoint exists, then loop {collect a rollout, compute GAE, run ``ppo_epoch`` epochs
over environment-wise mini-batches, log, checkpoint}. The arithmetic lives in
:mod:`baselines.trainers.ppo_math`; hyper-parameters are FGPrompt's (docs/reference.md §1,
``benchmark/core/config.py``). Returns a picklable factory of the trained agent for evaluation.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from baselines import checkpoint as ckpt
from baselines import compute
from baselines.agents import pick_device
from baselines.policy_agent import decoding, load_agent, obs_to_tensors
from baselines.trainers import ppo_math as pm
from baselines.trainers.distributed import (
    DistContext,
    Preemption,
    average_gradients,
    sync_running_stats,
)
from baselines.trainers.envs import episode_infos, make_vector_env
from benchmark.core import config as config_mod
from benchmark.core.errors import UsageError
from benchmark.core.fields import RL_TRAINERS
from benchmark.core.progress import Progress
from benchmark.core.registry import TASKS, default_trainer, load_entry_point, resolve_agent
from benchmark.core.seeding import stable_seed


def train(
    cfg: config_mod.RunConfig,
    run: Any,
    *,
    progress: bool = True,
    dist_ctx: DistContext | None = None,
) -> Callable[[], Any]:
    """Train ``cfg.agent`` on ``cfg.task``; checkpoints into ``run``; returns an agent factory
    (picklable, so evaluation workers can rebuild the agent from the checkpoint)."""
    train_policy(cfg, run, progress=progress, dist_ctx=dist_ctx)
    if run is None:
        return lambda: None
    return functools.partial(
        load_agent, str(run.path / "checkpoint.pt"), seed=cfg.seed, **decoding(cfg)
    )


def fine_tune(
    cfg: config_mod.RunConfig,
    run: Any,
    *,
    progress: bool = True,
    dist_ctx: DistContext | None = None,
) -> Callable[[], Any]:
    """Trainer ``ppo-ft``: PPO from the policy of the same agent's finished run under the
    profile's imitation trainer (``ppo.init_from`` names another source)."""
    if not cfg.ppo.init_from:  # `benchmark run` has filled it in (and checked it) already
        cfg = with_init_source(cfg)
    return train(cfg, run, progress=progress, dist_ctx=dist_ctx)


def with_init_source(cfg: config_mod.RunConfig) -> config_mod.RunConfig:
    """``cfg`` with ``ppo.init_from`` filled in for trainer ``ppo-ft`` (the same agent's run
    under the profile's imitation trainer), checked to be there (one-line error). Only
    ``ppo-ft`` reads ``ppo.init_from``; another trainer given one is refused."""
    from benchmark.core.runs import default_init_source

    if cfg.trainer != "ppo-ft":
        if cfg.ppo.init_from:
            raise UsageError(
                f"--set ppo.init_from is read by trainer ppo-ft only, not "
                f"'{cfg.trainer}': add --trainer ppo-ft"
            )
        return cfg
    hint = ""
    if not cfg.ppo.init_from:
        imitation = default_trainer(cfg.profile, cfg.task)
        if imitation in RL_TRAINERS:
            raise UsageError(
                f"trainer ppo-ft needs an imitation run to start from; profile "
                f"'{cfg.profile}' trains {cfg.task} with {imitation}: --set "
                "ppo.init_from=RUN"
            )
        # the profile's own imitation run (not one with this run's overrides)
        source = default_init_source(cfg)
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, init_from=source))
        hint = (
            f"; make it first: python -m benchmark run --task {cfg.task} --agent "
            f"{cfg.agent} --trainer {imitation} --profile {cfg.profile} "
            f"--seed {cfg.seed}"
        )
    init_source(cfg, spaces=None, missing_hint=hint)
    return cfg


def train_policy(
    cfg: config_mod.RunConfig,
    run: Any,
    *,
    progress: bool = True,
    dist_ctx: DistContext | None = None,
) -> torch.nn.Module:
    """The training loop; returns the trained policy (``run`` may be None: no record)."""
    from baselines.agents import build

    rank, world = (dist_ctx.rank, dist_ctx.world_size) if dist_ctx else (0, 1)
    p = cfg.ppo
    torch.manual_seed(stable_seed("ppo-init", cfg.seed))  # identical init on every rank
    device = pick_device(cfg.device, dist_ctx)
    task = TASKS.get(cfg.task)
    envs = make_vector_env(task, cfg, split="train", num_envs=p.num_envs, rank=rank)
    spec, variant = resolve_agent(cfg.agent)
    spaces = (envs.single_observation_space, envs.single_action_space)
    config_dict = config_mod.to_dict(cfg)
    path = run.path / "checkpoint.pt" if run is not None else None
    payload = ckpt.load(path, expect=config_dict) if path is not None and path.exists() else None
    # A resume rebuilds what its checkpoint holds (PPO checkpoints from before the policy
    # section hold no build_kwargs: the paper's GRU, as then always built); a fine-tune's
    # first start its source's (which init_source checks against the policy section).
    init = init_source(cfg, spaces) if p.init_from and payload is None else None
    source = payload if payload is not None else init[1] if init is not None else None
    build_kwargs = cfg.policy.build_kwargs() if source is None else source.get("build_kwargs", {})
    if build_kwargs.get("frames", 1) > 1:  # the rollout storage keeps single views
        raise UsageError(
            f"PPO trains single-view policies; this one stacks {build_kwargs['frames']} "
            "frames (policy.frame_stack is for the imitation trainers bc and dagger)"
        )
    setting = compute.from_config(cfg, device)
    policy = setting.prepare(build(spec.name, variant, *spaces, **build_kwargs).to(device))
    scaler = setting.scaler()
    if run is not None and rank == 0:
        compute.record(run, setting)  # auto, resolved
    optimizer = torch.optim.Adam(policy.parameters(), lr=p.lr, eps=p.eps)

    step, update = 0, 0
    if payload is not None:
        ckpt.load_policy_state(policy, payload["policy"], path)
        optimizer.load_state_dict(payload["optimizer"])
        step, update = payload["step"], payload["update"]
        if scaler.is_enabled() and payload.get("scaler"):
            scaler.load_state_dict(payload["scaler"])  # fp16: the loss scale it had reached
    elif init is not None:
        ckpt.load_policy_state(policy, init[1]["policy"], init[0])
    if dist_ctx is not None:
        from baselines.trainers.distributed import broadcast_object, broadcast_parameters

        broadcast_parameters(policy)
        # Rank 0 alone reads the checkpoint: a resumed run's step, update and optimizer
        # state reach every rank, so all ranks resume where rank 0 does.
        state = (step, update, optimizer.state_dict(), scaler.state_dict())
        step, update, opt_state, scaler_state = broadcast_object(state, rank)
        if rank != 0:
            optimizer.load_state_dict(opt_state)
            if scaler.is_enabled():
                scaler.load_state_dict(scaler_state)
    preempt = Preemption(dist_ctx, p.sync_frac) if dist_ctx and world > 1 else None
    gen = torch.Generator().manual_seed(stable_seed("ppo-minibatch", cfg.seed, rank, update))

    def save() -> None:
        if path is None or rank != 0:
            return
        ckpt.save(
            path,
            config=config_dict,
            policy=policy,
            optimizer=optimizer.state_dict(),
            step=step,
            update=update,
            spaces=spaces,
            build_kwargs=build_kwargs,
            recent=list(recent),
            **({"scaler": scaler.state_dict()} if scaler.is_enabled() else {}),
        )

    n = p.num_envs
    restartable = hasattr(load_entry_point(task.entry_point), "restart_episodes")

    def begin(update: int) -> Carry:
        """Start (or, with ``train.exact_resume``, restart at a checkpoint) the envs' episodes
        and the policy's state; exact resume also reseeds the sampling and the minibatches, so
        that a run resumed from this checkpoint goes on exactly as this one does."""
        if cfg.train.exact_resume:
            if restartable:  # a stateful episode iterator starts afresh, as a new env's
                envs.call("restart_episodes")
            torch.manual_seed(stable_seed("ppo-sample", cfg.seed, rank, update))
            gen.manual_seed(stable_seed("ppo-minibatch", cfg.seed, rank, update))
        obs, _ = envs.reset(seed=stable_seed("ppo-envs", cfg.seed, rank, update))
        return Carry(
            obs,
            policy.initial_hidden(n),
            torch.zeros(n, dtype=torch.long, device=device),
            torch.zeros(n, device=device),
        )

    carry = begin(update)
    # The last finished episodes (the curve's success rate): kept across a resume.
    recent: deque[dict[str, float]] = deque(payload.get("recent", []) if payload else [], 100)
    bar = Progress(cfg.train.total_steps, "ppo", enabled=progress and rank == 0, initial=step)
    next_checkpoint = (step // cfg.train.checkpoint_interval + 1) * cfg.train.checkpoint_interval
    started, step0 = time.perf_counter(), step
    try:
        while step < cfg.train.total_steps:
            stop = None  # DD-PPO: the stragglers' rollouts end early
            if preempt is not None:
                stop = functools.partial(preempt.should_stop, update, num_steps=p.num_steps)
            roll = collect_rollout(policy, envs, carry, p.num_steps, recent, stop, setting)
            if preempt is not None:
                preempt.finished(update)
            T = roll.seq["r"].shape[0]
            with torch.no_grad(), setting.autocast():
                next_value = policy(
                    obs_to_tensors(carry.obs, device),
                    carry.hidden,
                    carry.prev,
                    carry.masks,
                    carry.goal,
                ).value.float()
            returns, adv = pm.gae(
                roll.seq["r"],
                roll.seq["v"],
                roll.seq["masks"],
                next_value,
                carry.masks,
                p.gamma,
                p.tau,
            )
            adv = pm.normalize_advantages(adv)
            warmup = bool(p.init_from) and update < p.critic_warmup_updates
            losses = _update(
                policy,
                optimizer,
                p,
                roll.obs,
                roll.seq,
                roll.hidden0,
                returns,
                adv,
                gen,
                world,
                critic_only=warmup,
                setting=setting,
                scaler=scaler,
            )
            if world > 1:
                sync_running_stats(policy, world)
            step += T * n * world
            update += 1
            row = _curve_row(step, step0, update, started, recent, losses)
            bar.update(step, sr=row.get("success_rate", float("nan")))
            if run is not None and rank == 0 and update % cfg.train.log_interval == 0:
                run.append_curve(row)
            if step >= next_checkpoint:
                save()
                next_checkpoint += cfg.train.checkpoint_interval
                if cfg.train.exact_resume and step < cfg.train.total_steps:
                    carry = begin(update)  # where a resume from this checkpoint starts
    finally:
        bar.close()
        envs.close()
    save()
    return policy


@dataclass
class Carry:
    """What one rollout hands the next: the envs' latest observation and the policy's
    recurrent state, previous action, episode masks and goal cache."""

    obs: Any
    hidden: torch.Tensor
    prev: torch.Tensor
    masks: torch.Tensor
    goal: Any = None


class Rollout(NamedTuple):
    """``T`` steps of ``N`` envs: observations (T, N, ...) and ``prev``, ``masks``, ``act``,
    ``logp``, ``v``, ``r`` (T, N); ``hidden0`` is the policy state at the first step."""

    obs: dict[str, torch.Tensor]
    seq: dict[str, torch.Tensor]
    hidden0: torch.Tensor


def collect_rollout(
    policy,
    envs,
    carry: Carry,
    num_steps: int,
    recent: deque,
    stop: Callable[[int], bool] | None = None,
    setting: compute.Compute | None = None,
) -> Rollout:
    """Step the vector env ``envs`` ``num_steps`` times with the policy's sampled actions
    (fewer when ``stop(t)`` says so: DD-PPO's preemption), from ``carry``, which it
    advances; finished episodes' infos go into ``recent``. The policy computes as
    ``setting`` says (default fp32); log-probabilities and values are kept in fp32."""
    policy.eval()
    setting = setting or compute.Compute(carry.hidden.device)
    device = carry.hidden.device
    buf: dict[str, list] = {k: [] for k in ("obs", "prev", "masks", "act", "logp", "v", "r")}
    hidden0 = carry.hidden.clone()
    for t in range(num_steps):
        if stop is not None and stop(t):
            break
        obs_t = obs_to_tensors(carry.obs, device)
        with torch.no_grad(), setting.autocast():
            actions, logp, value, hidden, carry.goal = policy.act(
                obs_t, carry.hidden, carry.prev, carry.masks, goal_cache=carry.goal
            )
        carry.hidden, logp, value = hidden.float(), logp.float(), value.float()
        carry.obs, reward, term, trunc, infos = envs.step(actions.cpu().numpy())
        done = np.logical_or(term, trunc)
        r = torch.as_tensor(reward, dtype=torch.float32, device=device)
        row = (obs_t, carry.prev, carry.masks, actions, logp, value, r)  # buf's keys, in order
        for k, v in zip(buf, row, strict=True):
            buf[k].append(v)
        recent.extend(episode_infos(infos, done))
        carry.masks = torch.as_tensor(~done, dtype=torch.float32, device=device)
        carry.prev = actions
    obs = {k: torch.stack([o[k] for o in buf["obs"]]) for k in buf["obs"][0]}
    seq = {k: torch.stack(v) for k, v in buf.items() if k != "obs"}
    return Rollout(obs, seq, hidden0)


def init_source(
    cfg: config_mod.RunConfig, spaces: tuple | None, missing_hint: str = ""
) -> tuple[Path, dict[str, Any]]:
    """``ppo.init_from``'s checkpoint (a run id under the results directory, or a path) and
    its payload, checked: the same agent, the same observation and action ``spaces``."""
    from benchmark.core.runs import results_root

    src = cfg.ppo.init_from
    path = Path(src) if src.endswith(".pt") else results_root() / "runs" / src / "checkpoint.pt"
    if not path.exists() or (
        not src.endswith(".pt") and not (path.parent / "summary.json").exists()
    ):
        raise UsageError(
            f"ppo.init_from={src}: no finished run's checkpoint at {path} (a "
            "finished imitation run id, or a checkpoint path)"
            f"{missing_hint}"
        )
    payload = ckpt.load(path)
    if payload["config"]["agent"] != cfg.agent:
        raise UsageError(
            f"ppo.init_from={src}: its agent is "
            f"'{payload['config']['agent']}', this run's '{cfg.agent}'"
        )
    if spaces is not None and repr(payload.get("spaces")) != repr(spaces):
        raise UsageError(
            f"ppo.init_from={src}: its observation/action spaces "
            f"{payload.get('spaces')} are not this task's {spaces}"
        )
    built, want = (
        _architecture(payload.get("build_kwargs", {})),
        _architecture(cfg.policy.build_kwargs()),
    )
    if built != want:
        raise UsageError(
            f"ppo.init_from={src}: its policy is {built}, this run's policy section "
            f"{want}; set policy.memory / policy.prev_action / policy.frame_stack to the source's"
        )
    return path, payload


def _architecture(build_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``baselines.agents.build``'s policy arguments, with the paper's defaults (the policy
    section's, which are the builder's) filled in."""
    defaults = {"frames": 1, **config_mod.PolicyConfig().build_kwargs()}
    return {k: build_kwargs.get(k, v) for k, v in defaults.items()}


def _update(
    policy,
    optimizer,
    p,
    seq_obs,
    seq,
    hidden0,
    returns,
    adv,
    gen,
    world,
    critic_only: bool = False,
    setting: compute.Compute | None = None,
    scaler: torch.amp.GradScaler | None = None,
):
    """``ppo_epoch`` epochs of environment-wise mini-batches; mean losses over them.
    ``critic_only``: only the critic head learns, from the value loss (a critic warm-up).
    The forward runs in ``setting``'s precision, the losses in fp32."""
    policy.train()
    setting = setting or compute.Compute(hidden0.device)
    totals: dict[str, float] = {}
    count = 0
    for _ in range(p.ppo_epoch):
        for idx in pm.minibatch_env_indices(seq["r"].shape[1], p.num_mini_batch, gen):
            idx = idx.to(seq["r"].device)
            with setting.autocast():
                log_probs, entropy, values = policy.evaluate_actions(
                    {k: v[:, idx] for k, v in seq_obs.items()},
                    hidden0[:, idx],
                    seq["prev"][:, idx],
                    seq["masks"][:, idx],
                    seq["act"][:, idx],
                )
            log_probs, entropy, values = log_probs.float(), entropy.float(), values.float()
            out = pm.ppo_losses(
                log_probs,
                seq["logp"][:, idx],
                adv[:, idx],
                values,
                seq["v"][:, idx],
                returns[:, idx],
                entropy,
                p.clip_param,
                p.value_loss_coef,
                p.entropy_coef,
            )
            optimizer.zero_grad(set_to_none=True)

            def before_clip() -> None:
                if world > 1:
                    average_gradients(policy, world)
                for name, param in policy.named_parameters() if critic_only else ():
                    if not name.startswith("critic."):
                        param.grad = None  # Adam skips parameters without a gradient

            loss = out.value if critic_only else out.total
            compute.clipped_step(policy, optimizer, loss, p.max_grad_norm, scaler, before_clip)
            for k, v in out._asdict().items():
                totals[k] = totals.get(k, 0.0) + float(v.detach())
            count += 1
    return {f"loss_{k}": v / max(count, 1) for k, v in totals.items()}


def _curve_row(step, step0, update, started, recent, losses) -> dict[str, float]:
    fps = (step - step0) / max(time.perf_counter() - started, 1e-9)
    row: dict[str, float] = {"step": step, "update": update, "fps": fps, **losses}
    if recent:
        for key in ("success", "spl", "return", "num_steps"):
            vals = [e[key] for e in recent if key in e]
            if vals:
                row[f"{key}_rate" if key == "success" else key] = float(np.mean(vals))
    return row
