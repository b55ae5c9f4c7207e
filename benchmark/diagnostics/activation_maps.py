"""EigenCAM activation maps of a fusion layer on held-out frames (the paper's heat maps).

The paper shows where FGPrompt's fusion responds with activation maps of the fused
features. EigenCAM (Muhammad & Yeasin, IJCNN 2020) needs neither a gradient nor a target
class: the map is the projection of a layer's activations (h*w positions x C channels,
centred over positions) onto their first principal component, as pytorch-grad-cam's
``EigenCAM`` computes it (``get_2d_projection``). SVD leaves the component's sign
arbitrary; it is fixed here so that the map correlates positively with the activations'
norm (high = strongly activated), then clipped at 0, scaled to [0, 1] and resized to the
image. Layers (:func:`fusion_layer`): EF's first ResNet stage, where observation and goal
are already one input; MF's first FiLM-modulated activation (the input of the stage after
the first FiLM layer).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from baselines.reference import OracleAgent
from benchmark.core.errors import UsageError


def eigencam(activations: Tensor) -> Tensor:
    """(B, C, h, w) activations -> (B, h, w) EigenCAM maps in [0, 1]."""
    b, c, h, w = activations.shape
    x = activations.detach().float().reshape(b, c, h * w).transpose(1, 2)  # (B, hw, C)
    centred = x - x.mean(dim=1, keepdim=True)
    _, _, vh = torch.linalg.svd(centred, full_matrices=False)
    proj = (centred @ vh[:, 0, :].unsqueeze(-1)).squeeze(-1)  # (B, hw)
    norm = x.norm(dim=2)
    agree = ((proj - proj.mean(1, keepdim=True)) * (norm - norm.mean(1, keepdim=True))).sum(1)
    proj = proj * torch.where(agree < 0, -1.0, 1.0).unsqueeze(1)
    proj = proj.clamp(min=0)
    return (proj / proj.amax(dim=1, keepdim=True).clamp(min=1e-12)).reshape(b, h, w)


def fusion_layer(fusion: nn.Module) -> tuple[nn.Module, str, str]:
    """(module, ``"output"`` or ``"input"`` of it, description) for a fusion block."""
    from baselines.fusion.early import EarlyFusion
    from baselines.fusion.mid import MidFusion

    if isinstance(fusion, EarlyFusion) and fusion.mode != "stack3d":
        return fusion.trunk.backbone.layers[0], "output", "EF: first ResNet stage"
    if isinstance(fusion, MidFusion):
        i = fusion.layers[0]
        layers = fusion.obs_net.layers
        module = layers[i + 1] if i + 1 < len(layers) else fusion.compression
        return module, "input", f"MF: FiLM-modulated stage {i + 1}"
    raise UsageError(
        f"activation maps are drawn for EF (channel or edge) and MF agents; "
        f"this policy's fusion block is {type(fusion).__name__}"
    )


def activation_maps(policy: Any, rgb: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """EigenCAM of ``policy``'s fusion layer for (N, H, W, 3) uint8 views and goals:
    (N, H, W) maps in [0, 1] at the image size."""
    if policy.fusion.num_views != 1:
        raise UsageError("activation maps are drawn for single-camera agents")
    module, where, _ = fusion_layer(policy.fusion)
    captured: list[Tensor] = []
    if where == "output":
        handle = module.register_forward_hook(lambda _m, _a, out: captured.append(out))
    else:
        handle = module.register_forward_pre_hook(lambda _m, args: captured.append(args[0]))
    was_training = policy.training
    policy.eval()
    try:
        with torch.no_grad():
            obs = {"rgb": torch.as_tensor(rgb), "imagegoal": torch.as_tensor(goal)}
            policy.fusion(policy._views(obs["rgb"]), policy.encode_goal(obs))
    finally:
        handle.remove()
        policy.train(was_training)
    cam = eigencam(captured[-1])
    if where == "output" and getattr(policy.fusion, "mode", "") == "edge":
        cam = cam[..., : cam.shape[-1] // 2]  # side by side: the observation's half
    up = F.interpolate(
        cam[:, None], size=tuple(rgb.shape[1:3]), mode="bilinear", align_corners=False
    )[:, 0]
    up = up.clamp(min=0)
    return (up / up.flatten(1).amax(1).clamp(min=1e-12)[:, None, None]).cpu().numpy()


def held_out_frames(cfg: Any, task_spec: Any, count: int) -> list[dict]:
    """``count`` frames of the task's first evaluation split, one per episode spread over
    the plan: the view halfway along the oracle's path, its goal image and ids."""
    from benchmark import evaluation

    dataset, split = evaluation.eval_splits(cfg, task_spec)[0]
    plan = evaluation.episode_plan(cfg, task_spec, dataset, split)
    picks = sorted({i * len(plan) // count for i in range(min(count, len(plan)))})
    env = evaluation.make_eval_env(cfg, task_spec, dataset, split, plan)
    frames = []
    try:
        for index in picks:
            obs, info = env.reset(
                seed=0, options=plan[index].get("reset") or {"episode_index": index}
            )
            oracle = OracleAgent()
            oracle.reset(env.unwrapped, 0)
            path, done = [obs], False
            while not done:
                obs, _, terminated, truncated, info = env.step(oracle.act(obs, info))
                done = terminated or truncated
                path.append(obs)
            mid = path[len(path) // 2]
            frames.append(
                {
                    "rgb": mid["rgb"],
                    "goal": mid["imagegoal"],
                    "episode_id": plan[index]["episode_id"],
                    "where": f"{dataset}/{split}",
                }
            )
    finally:
        env.close()
    return frames
