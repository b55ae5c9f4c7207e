"""``benchmark record``: roll out an agent and write the episodes to an MCAP file.

Channels (JSON messages with Foxglove schemas, viewable in Foxglove Studio):
``/camera/rgb`` (or ``/camera/front|left|right|back`` for panoramic tasks) and
``/goal/image`` as ``foxglove.CompressedImage`` (PNG), ``/agent/pose`` as
``foxglove.PoseInFrame``, and ``/step`` (``fgbench.Step``: episode, step, action, reward,
done and the final metrics). One step is 0.1 s of log time.
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import math
from pathlib import Path
from typing import BinaryIO

from benchmark.core.argtypes import at_least, new_file, resolution
from benchmark.core.atomic import atomic_file
from benchmark.core.errors import UsageError
from benchmark.core.registry import (
    AGENTS,
    TASKS,
    load_builtins,
    load_entry_point,
    resolve_agent,
)
from benchmark.core.seeding import stable_seed

NAME = "record"
HELP = "record agent episodes (images, poses, actions, rewards) to an MCAP file"

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
SCHEMAS = {
    "foxglove.CompressedImage": {
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string"},
        },
    },
    "foxglove.PoseInFrame": {
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "pose": {"type": "object"},
        },
    },
    "fgbench.Step": {
        "type": "object",
        "properties": {
            "episode_id": {"type": "string"},
            "step": {"type": "integer"},
            "action": {"type": "integer"},
            "reward": {"type": "number"},
            "done": {"type": "boolean"},
            "metrics": {"type": "object"},
        },
    },
}
VIEW_NAMES = ("front", "left", "right", "back")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", default="imagenav")
    parser.add_argument(
        "--agent", default="oracle", help="a reference agent: random, blind, oracle"
    )
    parser.add_argument("--episodes", type=at_least(1), default=3)
    parser.add_argument("--out", type=new_file, required=True, help="output .mcap file")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    parser.add_argument("--dataset", default="houses")
    parser.add_argument("--split", default="val")
    parser.add_argument("--resolution", type=resolution, default=128)
    parser.add_argument("--max-steps", type=at_least(1), default=500)
    parser.add_argument("--seed", type=at_least(0), default=0)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _png(img) -> str:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return base64.b64encode(buf.getvalue()).decode("ascii")


_METRICS = ("success", "spl", "soft_spl", "collisions", "distance_to_goal")


def _image(img, frame: str, t_ns: int) -> dict:
    return {"timestamp": _stamp(t_ns), "frame_id": frame, "data": _png(img), "format": "png"}


def _stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 10**9, "nsec": t_ns % 10**9}


def record(env, agent, episodes: int, out: str, seed: int = 0, progress: bool = False) -> int:
    """Write ``episodes`` episodes of ``agent`` in ``env`` to ``out``; returns messages written.

    The file is written beside ``out`` under a temporary name and renamed when complete, so
    an interrupted recording never leaves a truncated MCAP file at ``out``.
    """

    with atomic_file(Path(out)) as f:
        count = _write(f, env, agent, episodes, seed, progress)
    return count


def _write(f: BinaryIO, env, agent, episodes: int, seed: int, progress: bool) -> int:
    from mcap.writer import Writer
    from tqdm import tqdm

    count = 0
    writer = Writer(f)
    writer.start(profile="", library="fgprompt-bench")
    ids = {
        n: writer.register_schema(n, "jsonschema", json.dumps(s).encode())
        for n, s in SCHEMAS.items()
    }
    channels: dict[str, int] = {}

    def emit(topic: str, schema: str, msg: dict, t_ns: int) -> None:
        nonlocal count
        if topic not in channels:
            channels[topic] = writer.register_channel(topic, "json", ids[schema])
        writer.add_message(
            channels[topic], log_time=t_ns, data=json.dumps(msg).encode(), publish_time=t_ns
        )
        count += 1

    t_ns = 0
    for i in tqdm(range(episodes), desc="record", unit="ep", disable=not progress):
        ep_seed = stable_seed(seed, "record", i)
        obs, info = env.reset(seed=ep_seed, options={"episode_index": i % len(env.episodes)})
        agent.reset(env.unwrapped, ep_seed)
        emit(
            "/goal/image", "foxglove.CompressedImage", _image(obs["imagegoal"], "goal", t_ns), t_ns
        )
        step, done, action, reward = 0, False, -1, 0.0
        while True:
            views = obs["rgb"] if obs["rgb"].ndim == 4 else [obs["rgb"]]
            names = VIEW_NAMES if len(views) == 4 else ("rgb",)
            for name, view in zip(names, views, strict=True):
                msg = _image(view, "agent", t_ns)
                emit(f"/camera/{name}", "foxglove.CompressedImage", msg, t_ns)
            x, z, yaw = info["pose"]
            quat = {"x": 0.0, "y": math.sin(yaw / 2), "z": 0.0, "w": math.cos(yaw / 2)}
            pose = {"position": {"x": x, "y": 0.0, "z": z}, "orientation": quat}
            emit(
                "/agent/pose",
                "foxglove.PoseInFrame",
                {"timestamp": _stamp(t_ns), "frame_id": "world", "pose": pose},
                t_ns,
            )
            metrics = {k: info[k] for k in _METRICS if k in info}
            msg = {
                "episode_id": info["episode_id"],
                "step": step,
                "action": action,
                "reward": reward,
                "done": done,
                "metrics": metrics,
            }
            emit("/step", "fgbench.Step", msg, t_ns)
            if done:
                break
            action = agent.act(obs, info)
            obs, reward, terminated, truncated, info = env.step(action)
            done, step, t_ns = terminated or truncated, step + 1, t_ns + 100_000_000
        t_ns += 1_000_000_000
    writer.finish()
    return count


def main(args: argparse.Namespace) -> int:

    from tasks.configs import NavEnvConfig

    load_builtins()
    spec = TASKS.get(args.task)
    agent_spec, variant = resolve_agent(args.agent)

    navigation = [t.name for t in TASKS if issubclass(load_entry_point(t.env_config), NavEnvConfig)]
    if spec.name not in navigation:
        raise UsageError(
            f"record writes navigation episodes (poses, camera views); task "
            f"'{spec.name}' is not one; navigation tasks: {', '.join(navigation)}"
        )
    if args.out.exists() and not args.overwrite:
        raise UsageError(f"{args.out} exists; pass --overwrite to replace it")
    if agent_spec.trainable:
        raise UsageError(
            f"record takes a reference agent (random, blind, oracle), not '{args.agent}'"
        )
    agent = load_entry_point(AGENTS.get(agent_spec.name).entry_point)(variant)
    env = load_entry_point(spec.entry_point)(
        dataset=args.dataset,
        split=args.split,
        resolution=args.resolution,
        max_episode_steps=args.max_steps,
        per_difficulty=max(1, math.ceil(args.episodes / 3)),
    )
    try:
        n = record(env, agent, args.episodes, args.out, args.seed, progress=not args.no_progress)
    finally:
        env.close()
    print(f"wrote {n} messages ({args.episodes} episodes) to {args.out}")
    return 0
