"""Demonstrations (LeRobotDataset), BC and DAgger end to end on the toy task."""

from __future__ import annotations

import itertools
import json

import gymnasium
import numpy as np
import pytest
import torch

from benchmark.core import config as c
from benchmark.core.errors import UsageError
from benchmark.core.runs import Run
from benchmark.core.seeding import stable_seed
from tasks.nav_actions import RIGHT

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out


@pytest.fixture
def toy(toy_task, monkeypatch, tmp_path):
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))


def toy_cfg(trainer="bc", **over):
    cfg = c.RunConfig(task="toy", agent="ef", trainer=trainer, profile="smoke")
    base = {
        "env.resolution": 64,
        "env.max_episode_steps": 8,
        "il.demos": 12,
        "il.epochs": 2,
        "il.batch_episodes": 4,
        "il.bptt": 4,
        "il.dagger_iterations": 1,
        "il.dagger_episodes": 4,
        "il.dagger_beta0": 0.0,
        "device": "cpu",
    }
    return c.apply_overrides(cfg, {**base, **over})


def test_demos_round_trip(toy, tmp_path):
    from baselines.trainers import demos, imitation

    cfg = toy_cfg()
    stats = imitation.record(cfg, tmp_path / "d", 5, tag="demos", progress=False)
    assert stats["episodes"] == 5 and stats["success_rate"] == 1.0  # the oracle solves toy
    data = demos.load(tmp_path / "d", "fgbench/toy-demos")
    assert len(data.starts) == 5 and int(data.lengths.sum()) == stats["frames"]
    assert data.rgb.dtype == torch.uint8 and data.rgb.shape[1:] == (64, 64, 3)
    assert torch.equal(data.action, data.executed)  # pure oracle demos
    # each episode ends with the oracle's STOP, and every frame is a solid colour
    ends = data.starts + data.lengths - 1
    assert (data.action[ends] == 0).all()
    assert (data.rgb.flatten(1, 2).float().std(1) == 0).all()
    with pytest.raises(UsageError, match="exists"):
        demos.DemoWriter(tmp_path / "d", "x", (64, 64, 3), (64, 64, 3))


def test_missing_and_corrupt_dataset(tmp_path):
    from baselines.trainers import demos

    with pytest.raises(UsageError, match="no demonstration dataset"):
        demos.load(tmp_path / "none", "x")
    (tmp_path / "bad" / "meta").mkdir(parents=True)
    (tmp_path / "bad" / "meta" / "info.json").write_text("{broken")
    with pytest.raises(UsageError, match="unreadable"):
        demos.load(tmp_path / "bad", "x")


def test_bc_then_resume_does_not_refit(toy, results_dir):
    from baselines import checkpoint as ckpt
    from baselines.trainers import bc

    cfg = toy_cfg()
    run = Run.open(cfg)
    make_agent = bc.train(cfg, run, progress=False)
    curve = (run.path / "curve.csv").read_text()
    assert "record-demos" in curve and curve.count(",bc,") + curve.count("\nbc,") >= 2
    payload = ckpt.load(run.path / "checkpoint.pt", expect=c.to_dict(cfg))
    assert payload["round"] == 1
    agent = make_agent()
    assert agent.policy.prev_action_embedding is None  # imitation's default: no previous action
    before = payload["policy"]
    bc.train(cfg, Run.open(cfg, resume=True), progress=False)
    after = ckpt.load(run.path / "checkpoint.pt")["policy"]
    assert all(torch.equal(before[k], after[k]) for k in before)


def test_dagger_adds_relabelled_policy_rollouts(toy, results_dir, monkeypatch):
    from baselines.trainers import common, dagger, demos, recorders

    class ScriptedLearner(recorders.BatchPolicyAgent):
        """The trained policy runs as usual, but its proposals are replaced by a known script:
        the no-op 2 (which the oracle never takes), then FORWARD, in turn. It never STOPs,
        and in 8 steps it shows all 4 colours, so the goal's, which the oracle labels STOP."""

        def reset(self, slot, seed):
            super().reset(slot, seed)
            self.t = {**getattr(self, "t", {}), slot: 0}

        def act(self, slots, obs, infos):
            super().act(slots, obs, infos)
            for s in slots:
                self.t[s] += 1
            return [2 if self.t[s] % 2 else 1 for s in slots]

    monkeypatch.setattr(recorders, "BatchPolicyAgent", ScriptedLearner)
    cfg = toy_cfg("dagger", **{"policy.prev_action": "false"})  # beta0 = 0: the policy drives
    run = Run.open(cfg)
    dagger.train(cfg, run, progress=False)
    root = common.data_root() / "runs" / run.id / "dagger1"
    stats = json.loads((root / "complete.json").read_text())
    data = demos.load(root, "fgbench/toy-dagger1")
    # The script drove every step (no oracle action executed): no STOP, so each episode runs
    # to max_episode_steps (8) and fails.
    assert stats["episodes"] == 4 and stats["success_rate"] == 0.0
    assert data.lengths.tolist() == [8] * 4
    assert data.executed.tolist() == [2, 1] * 16
    # Every state is labelled by the oracle, recomputed here from the recorded frames
    # (solid colours): STOP (0) where the view shows the goal colour, else FORWARD (1).
    at_goal = (data.rgb[:, 0, 0] == data.goal[:, 0, 0]).all(-1)
    assert torch.equal(data.action, (~at_goal).long())
    assert (data.action == 0).view(4, 8).sum(1).tolist() == [2] * 4  # each passes the goal
    assert "dagger1" in (run.path / "curve.csv").read_text()


def test_fresh_run_ignores_rollouts_left_by_an_earlier_run_of_the_same_id(toy, results_dir):
    from baselines.trainers import common, dagger

    cfg = toy_cfg("dagger", **{"policy.prev_action": "false"})
    run = Run.open(cfg)
    stale = common.data_root() / "runs" / run.id / "dagger1"
    stale.mkdir(parents=True)
    (stale / "complete.json").write_text(json.dumps({"episodes": 999, "frames": 1}))
    dagger.train(cfg, run, progress=False)
    stats = json.loads((stale / "complete.json").read_text())
    assert stats["episodes"] == 4  # recorded again by this run's policy, not reused
    assert "record-dagger1" in (run.path / "curve.csv").read_text()


def _replay(cfg, data, episodes, *, tag="demos"):
    """Replay the executed actions of ``episodes`` (seeded as recorded) in a fresh env and
    return the views it produced, to compare with the dataset frame by frame."""
    from baselines.trainers.envs import make_env
    from benchmark.core.registry import TASKS
    from benchmark.core.seeding import stable_seed

    task = TASKS.get(cfg.task)
    env = make_env(task, cfg)
    views = []
    for k, ep in enumerate(episodes):
        obs, _ = env.reset(seed=stable_seed("demo", cfg.seed, tag, ep))
        for _ in range(int(data.lengths[k])):
            views.append(torch.as_tensor(obs["rgb"]))
            obs, *_ = env.step(int(data.executed[len(views) - 1]))
    env.close()
    return torch.stack(views)


def test_dart_demos_keep_oracle_labels_and_replay_exactly(toy, tmp_path):
    from baselines.trainers import demos, imitation

    cfg = toy_cfg(**{"il.demo_noise": 0.5})
    imitation.record(cfg, tmp_path / "d", 6, tag="demos", noise=0.5, progress=False)
    data = demos.load(tmp_path / "d", "fgbench/toy-demos")
    labels, executed = data.action.numpy(), data.executed.numpy()
    assert (labels != executed).any()  # noise executed other actions...
    assert set(np.unique(labels)) <= {0, 1}  # ...while the oracle labelled every state
    assert torch.equal(_replay(cfg, data, range(6)), data.rgb)  # no frame lost or reordered


def test_lockstep_recording_gives_the_sequential_dataset(toy, tmp_path):
    """``il.record_envs`` envs in lockstep (one batched policy call per step) record the
    dataset that one env at a time records: the same episodes in index order, frame for
    frame, with the same labels and executed actions, for DAgger rollouts of a policy and
    for DART demos (which step one env whatever ``il.record_envs`` says); each episode
    replays exactly."""
    from baselines.agents import build
    from baselines.trainers import demos, imitation
    from baselines.trainers.envs import make_env
    from benchmark.core.registry import TASKS

    one = toy_cfg(**{"il.demo_noise": 0.5})
    env = make_env(TASKS.get("toy"), one)
    spaces = (env.observation_space, env.action_space)
    env.close()
    kwargs = {"memory": "none", "prev_action": False}
    torch.manual_seed(0)
    policy = build("ef", "default", *spaces, **kwargs, device="cpu")
    learner = {"policy": policy, "build": (spaces, kwargs), "beta": 0.3}
    for tag, extra in (("demos", {}), ("dagger1", learner)):
        got = []
        for envs in (1, 3):
            cfg = toy_cfg(**{"il.demo_noise": 0.5, "il.record_envs": envs})
            root = tmp_path / f"{tag}-{envs}"
            imitation.record(cfg, root, 7, tag=tag, noise=0.5, progress=False, **extra)
            got.append(demos.load(root, f"fgbench/toy-{tag}"))
        a, b = got
        assert len(set(a.lengths.tolist())) > 1  # episodes end at different steps
        for field in ("rgb", "goal", "action", "executed", "starts", "lengths"):
            assert torch.equal(getattr(a, field), getattr(b, field)), (tag, field)
        assert torch.equal(_replay(one, b, range(7), tag=tag), b.rgb)


def test_lockstep_imagenav_rollouts_run_the_episodes_of_one_env(tmp_path, monkeypatch):
    """ImageNav's training env draws episodes in blocks of one scene (a stateful iterator):
    envs in lockstep still run the episodes that one env would have run, in its order."""
    from baselines.agents import build
    from baselines.trainers import demos, imitation, recorders
    from baselines.trainers.envs import make_env
    from benchmark.core.registry import TASKS, load_builtins

    load_builtins()
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    base = {
        "env.resolution": 32,
        "env.max_episode_steps": 12,
        "env.train_dataset": "rooms",
        "env.train_scenes": 3,
        "env.train_episodes_per_scene": 6,
        "env.train_scene_repeat_episodes": 2,
        "env.train_difficulties": "easy",
    }
    cfgs = [
        c.apply_overrides(
            c.RunConfig(task="imagenav", agent="ef", trainer="dagger", profile="smoke"),
            {**base, "il.record_envs": k},
        )
        for k in (1, 3)
    ]
    env = make_env(TASKS.get("imagenav"), cfgs[0])
    spaces = (env.observation_space, env.action_space)
    env.close()
    kwargs = {"memory": "none", "prev_action": False}
    torch.manual_seed(0)
    learner = {
        "policy": build("ef", "default", *spaces, **kwargs, device="cpu"),
        "build": (spaces, kwargs),
        "beta": 0.3,
    }
    got = []
    for k, cfg in enumerate([*cfgs, cfgs[1]]):
        if k == 2:  # no room to hold finished episodes: idle envs wait for the writer
            monkeypatch.setattr(recorders, "HELD_BYTES", 1)
        root = tmp_path / f"dagger-{k}"
        imitation.record(cfg, root, 6, tag="dagger1", progress=False, **learner)
        got.append(demos.load(root, "fgbench/imagenav-dagger1"))
    assert len(set(got[0].lengths.tolist())) > 1
    for field in ("goal", "rgb", "action", "executed", "lengths"):
        for other in got[1:]:
            assert torch.equal(getattr(got[0], field), getattr(other, field)), field


def test_fixed_turn_expert_records_its_own_demos(tmp_path, monkeypatch):
    """``il.expert=fixed-turn`` demos are the fixed-turn oracle's (no run of 3 RIGHTs, which
    the geodesic oracle's short-way turns make here), solve their episodes, and have a
    name of their own, while the geodesic demos keep theirs."""
    from baselines.trainers import demos, imitation
    from baselines.trainers.common import demo_key
    from benchmark.core.registry import load_builtins

    load_builtins()
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    base = {
        "env.resolution": 32,
        "env.train_dataset": "rooms",
        "env.train_scenes": 3,
        "env.train_episodes_per_scene": 6,
        "env.train_difficulties": "easy",
    }
    cfg = c.RunConfig(task="imagenav", agent="ef", trainer="bc", profile="smoke")
    runs = {}
    for expert in ("geodesic", "fixed-turn"):
        one = c.apply_overrides(cfg, {**base, "il.expert": expert})
        stats = imitation.record(one, tmp_path / expert, 12, tag="demos", progress=False)
        assert stats["success_rate"] == 1.0, expert
        data = demos.load(tmp_path / expert, "fgbench/imagenav-demos")
        assert torch.equal(data.action, data.executed)
        actions = "".join("R" if a == RIGHT else "." for a in data.action.tolist())
        runs[expert] = max(map(len, actions.split(".")))
    assert runs["fixed-turn"] <= 2 < runs["geodesic"]
    key = demo_key(cfg)
    assert "geodesic" not in key and "fixed-turn" not in key
    assert demo_key(c.apply_overrides(cfg, {"il.expert": "fixed-turn"})) == key.replace(
        "-env", "-fixed-turn-env"
    )


def test_scene_blocks_are_the_runs_of_one_scene_in_draw_order():
    """A recorder hands each env whole runs of one scene (a scene switch costs ~10 same-scene
    resets); the draws happen in episode order, as one env would make them."""
    from baselines.trainers.recorders import scene_blocks

    class Planner:
        def __init__(self):
            self.episodes = [{"scene_id": s} for s in ("a", "b", "c")]
            self.seeds = []

        def draw_episode_index(self, seed):
            self.seeds.append(seed)
            return [0, 0, 1, 1, 1, 0, 2][len(self.seeds) - 1]

    cfg = c.RunConfig(task="imagenav", agent="ef")
    planner = Planner()
    blocks = scene_blocks(planner, cfg, "dagger1", [10, 12, 14, 16, 18, 20, 22])
    assert [[ep for _, ep, _ in b] for b in blocks] == [[10, 12], [14, 16, 18], [20], [22]]
    assert [o for b in blocks for o, _, _ in b] == list(range(7))
    assert planner.seeds == [stable_seed("demo", 0, "dagger1", ep) for ep in range(10, 24, 2)]
    no_iterator = scene_blocks(object(), cfg, "demos", [3, 4])  # rearrange: one per block
    assert no_iterator == [[(0, 3, None)], [(1, 4, None)]]


def test_parallel_recording_writes_shards_lerobot_reads(tmp_path, monkeypatch):
    from baselines.trainers import demos, imitation
    from benchmark.core.registry import load_builtins

    load_builtins()
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    cfg = c.apply_overrides(
        c.RunConfig(task="imagenav", agent="ef", trainer="bc", profile="smoke"),
        {
            "env.resolution": 32,
            "env.max_episode_steps": 12,
            "env.train_dataset": "rooms",
            "env.train_scenes": 2,
            "env.train_episodes_per_scene": 6,
            "env.train_difficulties": "easy",
            "il.record_workers": 2,
        },
    )
    stats = imitation.record(cfg, tmp_path / "d", 4, tag="demos", noise=0.25, progress=False)
    assert stats["workers"] == 2 and sorted(p.name for p in (tmp_path / "d").iterdir()) == [
        "shard-0",
        "shard-1",
    ]
    data = demos.load(tmp_path / "d", "fgbench/imagenav-demos")
    assert len(data.starts) == 4 and int(data.lengths.sum()) == stats["frames"]
    # shard k holds episodes k, k+2, ...: each replays exactly in a fresh env of its own
    first = int(data.lengths[:2].sum())
    shard0 = demos.load(tmp_path / "d" / "shard-0", "fgbench/imagenav-demos")
    assert torch.equal(shard0.rgb, data.rgb[:first])
    assert torch.equal(_replay(cfg, shard0, [0, 2]), shard0.rgb)


def test_same_seed_same_dagger_curve_and_weights(toy, results_dir, tmp_path):
    """BC + DAgger on CPU are deterministic: the same seed gives the same curve (timing
    columns aside; the demos are recorded once, then cached) and the same weights."""
    import pandas as pd

    from baselines import checkpoint as ckpt
    from baselines.trainers import dagger

    cfg = toy_cfg("dagger", **{"policy.prev_action": "false", "il.demo_noise": 0.25})
    runs = []
    for k in range(2):
        run = Run.open(cfg, overwrite=k > 0)
        dagger.train(cfg, run, progress=False)
        curve = pd.read_csv(run.path / "curve.csv").drop(columns=["frames_per_s", "samples_per_s"])
        curve = curve[curve.stage != "record-demos"].reset_index(drop=True)  # cached the 2nd time
        runs.append((curve[sorted(curve.columns)], ckpt.load(run.path / "checkpoint.pt")["policy"]))
    pd.testing.assert_frame_equal(runs[0][0], runs[1][0])
    assert all(torch.equal(runs[0][1][k], runs[1][1][k]) for k in runs[0][1])


def test_class_weights_are_recorded_and_undone_at_decoding(toy, results_dir):
    from baselines import checkpoint as ckpt
    from baselines.trainers import bc

    cfg = toy_cfg(**{"il.class_weighting": "inv_sqrt", "eval.undo_class_weighting": "true"})
    make_agent = bc.train(cfg, Run.open(cfg), progress=False)
    weights = ckpt.load(Run.open(cfg, resume=True).path / "checkpoint.pt")["class_weights"]
    # the toy oracle labels only STOP and FORWARD: the never-seen actions weigh the most
    assert len(weights) == 4 and weights[2] == weights[3] > max(weights[0], weights[1])
    agent = make_agent()
    assert torch.allclose(agent.offset, -torch.tensor(weights).log())


def test_cosine_schedule_falls_from_lr_to_zero_and_is_applied_per_update(
    toy, results_dir, monkeypatch
):
    from baselines.trainers import dagger, imitation

    cos = toy_cfg(**{"il.lr_schedule": "cosine", "il.lr": "1e-3"}).il
    lrs = [imitation.learning_rate(cos, u, 10) for u in range(11)]
    assert lrs[0] == pytest.approx(1e-3) and lrs[5] == pytest.approx(5e-4) and lrs[10] < 1e-12
    assert all(a > b for a, b in itertools.pairwise(lrs))
    const = toy_cfg(**{"il.lr": "1e-3"}).il
    assert {imitation.learning_rate(const, u, 10) for u in range(11)} == {1e-3}
    cfg = toy_cfg("dagger", **{"il.lr_schedule": "cosine"})
    session_lrs = []
    real_step = torch.optim.Adam.step

    def step(self, *args, **kwargs):
        session_lrs.append(self.param_groups[0]["lr"])
        return real_step(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", step)
    dagger.train(cfg, Run.open(cfg), progress=False)
    # two fits (BC, then the DAgger refit), each on its own cosine from il.lr
    restart = next(i for i in range(1, len(session_lrs)) if session_lrs[i] > session_lrs[i - 1])
    for fit in (session_lrs[:restart], session_lrs[restart:]):
        assert fit[0] == pytest.approx(cfg.il.lr) and fit[-1] < 0.5 * cfg.il.lr
        assert fit == sorted(fit, reverse=True)


def test_shared_demos_wait_for_the_process_recording_them(toy, tmp_path, capsys):
    """Runs that share demos (a sweep's parallel jobs) take turns on an OS lock: one that
    finds the lock held waits, then loads the finished recording instead of deleting it."""
    import fcntl
    import threading

    from baselines.trainers.common import recorded

    cfg, root = toy_cfg(), tmp_path / "demos" / "key"
    root.parent.mkdir(parents=True)
    out: list = []
    with open(root.parent / ".key.lock", "a+") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        worker = threading.Thread(
            target=lambda: out.append(recorded(cfg, root, 3, "demos", progress=False))
        )
        worker.start()
        worker.join(timeout=2.0)
        assert worker.is_alive() and not root.exists()  # waiting, nothing written yet
    worker.join(timeout=120)
    assert not worker.is_alive() and len(out[0].starts) == 3
    assert "waiting for another process recording key" in capsys.readouterr().out
    mtime = (root / "complete.json").stat().st_mtime_ns
    (root.parent / ".key.lock").unlink()
    assert len(recorded(cfg, root, 3, "demos", progress=False).starts) == 3  # loaded, kept
    assert (root / "complete.json").stat().st_mtime_ns == mtime
    assert not (root.parent / ".key.lock").exists()  # a finished recording needs no lock
    recorded(cfg, root, 3, "demos", progress=False, redo=True)  # demos --overwrite
    assert (root / "complete.json").stat().st_mtime_ns != mtime


@pytest.mark.parametrize("name", ["ef", "mf", "baseline"])
def test_panoramic_demos_load_as_the_environments_views(tmp_path, name):
    # the writer stores a panorama side by side, (H, V*W, 3); demos.load(views=V) gives the
    # environment's (N, V, H, W, 3) back, and a policy fed either gives the same logits.
    from baselines.agents import build, nav_observation_space
    from baselines.trainers import demos

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (3, 4, 32, 32, 3), dtype=np.uint8)
    goal = rng.integers(0, 256, (3, 32, 32, 3), dtype=np.uint8)
    writer = demos.DemoWriter(
        tmp_path / "pano", "fgbench/pano-demos", rgb.shape[1:], goal.shape[1:]
    )
    for t in range(3):
        writer.add({"rgb": rgb[t], "imagegoal": goal[t]}, 1, 1, "pano")
    writer.end_episode()
    writer.finalize()
    data = demos.load(tmp_path / "pano", "fgbench/pano-demos", views=4)
    assert torch.equal(data.rgb, torch.from_numpy(rgb)) and torch.equal(
        data.goal, torch.from_numpy(goal)
    )

    space = nav_observation_space(32, views=4)
    policy = build(name, "default", space, gymnasium.spaces.Discrete(4), device="cpu").eval()
    hidden, masks = policy.initial_hidden(3), torch.zeros(1, 3)
    with torch.no_grad():
        seq, _, _ = policy.sequence_forward(
            {"rgb": data.rgb[None], "imagegoal": data.goal[None]},
            hidden,
            torch.zeros(1, 3, dtype=torch.long),
            masks,
        )
        step = policy(
            {"rgb": torch.from_numpy(rgb), "imagegoal": torch.from_numpy(goal)},
            hidden,
            torch.zeros(3, dtype=torch.long),
            masks[0],
        )
    torch.testing.assert_close(seq[0], step.logits)
