"""Imitation from the oracle: demonstrations, behaviour cloning over episode chunks, DAgger.

* :func:`record` rolls out episodes on a task's training split and writes them as a
  LeRobotDataset (``baselines/trainers/demos.py``): the oracle's action labels every
  visited state; with a ``policy`` and ``beta < 1`` the executed action is the policy's
  with probability ``1 - beta`` (DAgger's mixture), otherwise the oracle's.
* :func:`fit` trains a recurrent policy by cross-entropy on chunks of ``il.bptt`` steps
  (truncated BPTT from a zero state at each chunk, masked at episode starts), holding out
  10% of the episodes for a teacher-forced validation accuracy and keeping the best. Each
  epoch's curve row also carries ``prior_val_loss``, the held-out loss of the training
  labels' marginal: a policy below it has learned something from its inputs.
* BC = record + fit; DAgger (Ross et al. 2011) = BC, then ``il.dagger_iterations`` rounds
  of {record with the current policy, aggregate, fit}. The paper's rearrangement IL
  baseline (ai2thor-rearrangement) is DAgger-trained; REFERENCE.md 8 measured that plain
  BC memorises a few hundred navigation demos.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch
import torch.nn.functional as F

from baselines.policy_agent import PolicyAgent
from baselines.reference import OracleAgent
from baselines.trainers import demos as demo_io
from baselines.trainers.envs import env_kwargs
from benchmark import config as config_mod
from benchmark.progress import Progress
from benchmark.registry import TASKS
from benchmark.seeding import rng, stable_seed

VAL_FRACTION = 0.1


def record(
    cfg: config_mod.RunConfig,
    root: Path,
    episodes: int,
    *,
    tag: str,
    policy: torch.nn.Module | None = None,
    beta: float = 1.0,
    progress: bool = True,
) -> dict[str, float]:
    """Roll out ``episodes`` on the training split into a new dataset at ``root``."""
    task = TASKS.get(cfg.task)
    env = gymnasium.make(task.gym_id, **env_kwargs(task, cfg, "train"))
    base = env.unwrapped
    oracle = OracleAgent()
    learner = PolicyAgent(policy, deterministic=False, seed=cfg.seed) if policy else None
    space = env.observation_space
    writer = demo_io.DemoWriter(
        root, f"fgbench/{cfg.task}-{tag}", space["rgb"].shape, space["imagegoal"].shape
    )
    mix = rng("dagger-mix", cfg.seed, tag)
    bar = Progress(episodes, f"demos {tag}", enabled=progress, unit="ep")
    successes, started = [], time.perf_counter()
    try:
        for ep in range(episodes):
            seed = stable_seed("demo", cfg.seed, tag, ep)
            obs, info = env.reset(seed=seed)
            oracle.reset(base, seed)
            if learner is not None:
                learner.reset(base, seed)
            done = False
            while not done:
                label = oracle.act(obs, info)
                act = label
                if learner is not None:
                    proposal = learner.act(obs, info)
                    act = label if mix.random() < beta else proposal
                    learner.executed(act)
                writer.add(obs, label, act, cfg.task)
                obs, _, term, trunc, info = env.step(act)
                done = term or trunc
            writer.end_episode()
            successes.append(float(info.get("success", 0.0)))
            bar.update(ep + 1, sr=float(np.mean(successes)), fps=writer.frames / _since(started))
    finally:
        bar.close()
        env.close()
    writer.finalize()
    return {
        "episodes": episodes,
        "frames": writer.frames,
        "success_rate": float(np.mean(successes)),
        "frames_per_s": writer.frames / _since(started),
    }


def _since(t0: float) -> float:
    return max(time.perf_counter() - t0, 1e-9)


def _chunks(data: demo_io.DemoTensors, episodes: np.ndarray, bptt: int) -> np.ndarray:
    out = []
    for e in episodes:
        s, n = int(data.starts[e]), int(data.lengths[e])
        out.extend((s + k, s, s + n) for k in range(0, n, bptt))
    return np.array(out, dtype=np.int64).reshape(-1, 3)


def _batch(data, chunks: np.ndarray, bptt: int, device):
    """(T, B) tensors for a batch of chunks (start, episode start, episode end)."""
    t = torch.arange(bptt)[:, None]
    start = torch.as_tensor(chunks[:, 0])[None]
    ep_start, ep_end = torch.as_tensor(chunks[:, 1])[None], torch.as_tensor(chunks[:, 2])[None]
    idx = start + t
    valid = idx < ep_end
    idx = torch.minimum(idx, ep_end - 1)
    prev_idx = (idx - 1).clamp_min(0)
    obs = {"rgb": data.rgb[idx].to(device), "imagegoal": data.goal[idx].to(device)}
    masks = (idx != ep_start).float()
    prev = data.executed[prev_idx] * masks.long()
    return obs, prev.to(device), masks.to(device), data.action[idx].to(device), valid.to(device)


def _pass(policy, data, chunks, il, device, optimizer=None, gen=None):
    """One epoch (train when ``optimizer`` is given): mean loss, accuracy, frames."""
    order = torch.randperm(len(chunks), generator=gen).numpy() if gen is not None else None
    chunks = chunks[order] if order is not None else chunks
    total_loss, correct, frames = 0.0, 0, 0
    for i in range(0, len(chunks), il.batch_episodes):
        obs, prev, masks, labels, valid = _batch(data, chunks[i : i + il.batch_episodes], il.bptt,
                                                 device)  # fmt: skip
        with torch.set_grad_enabled(optimizer is not None):
            hidden = policy.initial_hidden(labels.shape[1])
            logits, _, _ = policy.sequence_forward(obs, hidden, prev, masks)
            loss = F.cross_entropy(logits[valid], labels[valid])
        if optimizer is not None:
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
            optimizer.step()
        n = int(valid.sum())
        total_loss += float(loss.detach()) * n
        correct += int((logits.argmax(-1)[valid] == labels[valid]).sum())
        frames += n
    return total_loss / max(frames, 1), correct / max(frames, 1), frames


def _frames(data, chunks: np.ndarray, bptt: int) -> np.ndarray:
    if not len(chunks):
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([np.arange(s, min(s + bptt, e)) for s, _, e in chunks])


def _prior_loss(data, train_chunks, val_chunks, bptt: int, num_actions: int) -> float:
    """Held-out cross-entropy of the training labels' marginal: the loss of a policy that
    ignores its inputs. A model that learned anything from images goes below it."""
    labels = data.action.numpy()
    train = labels[_frames(data, train_chunks, bptt)]
    val = labels[_frames(data, val_chunks, bptt)] if len(val_chunks) else train
    freq = (np.bincount(train, minlength=num_actions) + 1.0) / (len(train) + num_actions)
    return float(-np.log(freq[val]).mean())


def fit(
    policy: torch.nn.Module,
    data: demo_io.DemoTensors,
    il: config_mod.ImitationConfig,
    *,
    seed: int,
    epochs: int,
    run: Any = None,
    stage: str = "bc",
    progress: bool = True,
    optimizer: torch.optim.Optimizer | None = None,
) -> dict[str, float]:
    """Train on ``data``; keep the parameters with the best held-out accuracy."""
    device = policy.device
    gen = torch.Generator().manual_seed(stable_seed("il-fit", seed, stage))
    n_ep = len(data.starts)
    perm = rng("il-split", seed).permutation(n_ep)
    n_val = max(1, round(VAL_FRACTION * n_ep)) if n_ep > 1 else 0
    val_chunks = _chunks(data, perm[:n_val], il.bptt)
    train_chunks = _chunks(data, perm[n_val:], il.bptt)
    optimizer = optimizer or torch.optim.Adam(policy.parameters(), lr=il.lr)
    prior = _prior_loss(data, train_chunks, val_chunks, il.bptt, policy.num_actions)
    best = (-1.0, copy.deepcopy(policy.state_dict()))
    bar = Progress(epochs, stage, enabled=progress, unit="epoch")
    row: dict[str, float] = {}
    for epoch in range(epochs):
        t0 = time.perf_counter()
        policy.train()
        loss, acc, frames = _pass(policy, data, train_chunks, il, device, optimizer, gen)
        policy.eval()
        val_loss, val_acc, _ = (
            _pass(policy, data, val_chunks, il, device) if n_val else (loss, acc, 0)
        )
        row = {"stage": stage, "epoch": epoch + 1, "train_loss": loss, "train_acc": acc,
               "val_loss": val_loss, "val_acc": val_acc, "prior_val_loss": prior, "frames": frames,
               "samples_per_s": frames / _since(t0)}  # fmt: skip
        if run is not None:
            run.append_curve(row)
        if val_acc > best[0]:
            best = (val_acc, copy.deepcopy(policy.state_dict()))
        bar.update(epoch + 1, acc=acc, val_acc=val_acc, sps=row["samples_per_s"])
    bar.close()
    policy.load_state_dict(best[1])
    return {**row, "best_val_acc": best[0]}
