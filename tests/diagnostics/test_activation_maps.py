"""EigenCAM activation maps: the projection, the layers, the figure command."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

from benchmark.core.errors import UsageError
from benchmark.diagnostics.activation_maps import activation_maps, eigencam, fusion_layer

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out


def test_eigencam_peaks_where_the_dominant_pattern_is_and_fixes_the_sign():
    gen = torch.Generator().manual_seed(0)
    act = 0.01 * torch.randn(2, 8, 4, 4, generator=gen)
    pattern = torch.randn(8, generator=gen)
    act[0, :, 1, 2] += 5 * pattern  # one strongly activated position
    act[1, :, 3, 0] -= 5 * pattern  # the same with the opposite sign: SVD's sign is arbitrary
    cam = eigencam(act)
    assert cam.shape == (2, 4, 4) and float(cam.min()) >= 0.0 and float(cam.max()) == 1.0
    assert divmod(int(cam[0].argmax()), 4) == (1, 2) and divmod(int(cam[1].argmax()), 4) == (3, 0)


def _policy(name: str, variant: str = "default"):
    from baselines.agents import build

    img = spaces.Box(0, 255, (64, 64, 3), np.uint8)
    obs = spaces.Dict({"rgb": img, "imagegoal": img})
    return build(
        name, variant, obs, spaces.Discrete(4), memory="none", prev_action=False, device="cpu"
    )


@pytest.mark.parametrize(
    ("name", "variant", "layer"),
    [
        ("ef", "default", "EF: first ResNet stage"),
        ("ef", "edge", "EF: first ResNet stage"),
        ("mf", "default", "MF: FiLM-modulated stage 1"),
        ("mf", "layer2", "MF: FiLM-modulated stage 2"),
    ],
)
def test_maps_of_ef_and_mf_are_image_sized_and_leave_no_hook(name, variant, layer):
    policy = _policy(name, variant)
    module, _, where = fusion_layer(policy.fusion)
    assert where == layer
    gen = np.random.default_rng(0)
    rgb = gen.integers(0, 256, (3, 64, 64, 3), dtype=np.uint8)
    maps = activation_maps(policy, rgb, rgb[::-1].copy())
    assert maps.shape == (3, 64, 64) and maps.min() >= 0.0 and maps.max() <= 1.0
    assert np.allclose(maps.reshape(3, -1).max(axis=1), 1.0, atol=1e-3)
    assert not module._forward_hooks and not module._forward_pre_hooks
    # the goal matters to a fusion layer: another goal, another map
    other = activation_maps(policy, rgb, np.zeros_like(rgb))
    assert not np.allclose(maps, other)


def test_late_fusion_has_no_fusion_layer_to_draw():
    with pytest.raises(UsageError, match=r"EF .* and MF agents; this policy's fusion block is"):
        fusion_layer(_policy("baseline").fusion)


def test_the_command_draws_a_png_for_a_trained_run_and_refuses_others(
    toy_task, cli, results_dir, tmp_path, monkeypatch
):
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    toy = (
        "--profile",
        "smoke",
        "--set",
        "il.demos=4",
        "--set",
        "env.resolution=32",
        "--set",
        "eval.episodes_per_difficulty=2",
    )
    for agent in ("ef", "oracle"):
        trainer = ("--trainer", "bc") if agent == "ef" else ()
        code, _, err = cli("run", "--task", "toy", "--agent", agent, *trainer, *toy)
        assert code == 0, err
    out = tmp_path / "maps.png"
    from tests.support.workspace import run_id_of

    ef, oracle = (
        run_id_of("--task", "toy", "--agent", a, *t, *toy)
        for a, t in (("ef", ("--trainer", "bc")), ("oracle", ()))
    )
    code, stdout, err = cli("activation-maps", "--run", ef, "--episodes", "2", "--out", str(out))
    assert code == 0 and out.stat().st_size > 1000 and f"wrote {out}" in stdout, err
    code, _, err = cli("activation-maps", "--run", oracle)
    assert code == 2 and "has no checkpoint.pt to draw" in err
