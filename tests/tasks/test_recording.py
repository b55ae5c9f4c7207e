"""MCAP recording: what ``benchmark record`` writes can be read back with mcap's reader."""

from __future__ import annotations

import base64
import io
import json

import numpy as np
from mcap.reader import make_reader
from PIL import Image

from baselines.reference import RandomAgent
from benchmark.commands.record import record
from tasks import episodes as E
from tasks.imagenav import ImageNavEnv


def test_record_and_read_back(tmp_path):
    eps = E.eval_episodes("houses", "val", 1, progress=False)
    env = ImageNavEnv("houses", "val", 32, max_episode_steps=6, episodes=eps)
    out = tmp_path / "ep.mcap"
    n = record(env, RandomAgent(), 2, str(out), seed=0)
    env.close()
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.name for s in summary.schemas.values()}
        topics = {c.topic for c in summary.channels.values()}
        messages = list(reader.iter_messages())
    assert {"foxglove.CompressedImage", "foxglove.PoseInFrame", "fgbench.Step"} <= schemas
    assert {"/camera/rgb", "/goal/image", "/agent/pose", "/step"} <= topics
    assert len(messages) == n
    steps = [json.loads(m.data) for _, c, m in messages if c.topic == "/step"]
    assert sum(s["done"] for s in steps) == 2 and all("reward" in s for s in steps)
    img = next(json.loads(m.data) for _, c, m in messages if c.topic == "/goal/image")
    decoded = np.asarray(Image.open(io.BytesIO(base64.b64decode(img["data"]))))
    assert decoded.shape == (32, 32, 3) and img["format"] == "png"
