"""Training: GAE, the PPO update, a synthetic learning task, resume, the MDP, config, CLI."""

from __future__ import annotations

import json
import time

import numpy as np
import polars as pl
import pytest
import torch

from graphsparse_cli.agent import gmm
from graphsparse_cli.agent.checkpoint import load_agent, read_checkpoint
from graphsparse_cli.agent.gtrxl import empty_memory
from graphsparse_cli.agent.heads.base import GREEDY, SAMPLE, Decision, RolloutStore
from graphsparse_cli.agent.policy import Agent
from graphsparse_cli.config import make_sim_config
from graphsparse_cli.train.buffer import Batch, RolloutBuffer
from graphsparse_cli.train.config import PRESETS, ConfigError, TrainConfig, resolve
from graphsparse_cli.train.env import PruneEnv, VecEnv
from graphsparse_cli.train.gae import compute_gae
from graphsparse_cli.train.loop import BEST, CONFIG, CURVE, LATEST, LOG, train
from graphsparse_cli.train.ppo import ppo_update, surrogate_loss
from graphsparse_cli.train.reward import Reward

TINY = PRESETS["tiny"]


def test_gae_equals_a_hand_computed_case():
    # One env, 3 steps; the episode ends at step 1, a new one starts at step 2.
    r = torch.tensor([[1.0], [2.0], [3.0]])
    v = torch.tensor([[0.5], [1.0], [1.5]])
    d = torch.tensor([[0.0], [1.0], [0.0]])
    last = torch.tensor([2.0])
    g, lam = 0.9, 0.8
    d2 = 3.0 + g * 2.0 - 1.5  # bootstraps from last_value
    d1 = 2.0 - 1.0  # terminal: no bootstrap, no carry
    d0 = 1.0 + g * 1.0 - 0.5
    a2, a1 = d2, d1
    a0 = d0 + g * lam * a1
    adv, ret = compute_gae(r, v, d, last, g, lam)
    torch.testing.assert_close(adv, torch.tensor([[a0], [a1], [a2]]))
    torch.testing.assert_close(ret, adv + v)


def _sample(agent: Agent, frames: torch.Tensor, memory: torch.Tensor, valid: torch.Tensor) -> tuple[Decision, RolloutStore]:
    """A sampled decision of the GMM head for each row, and the head's store holding it (sample k = row k)."""
    head = agent.head
    with torch.no_grad():
        s = head.decide(agent, frames, memory, valid, None, SAMPLE, with_value=True)
    store = head.new_store(frames.shape[0], "cpu")
    for k in range(frames.shape[0]):
        head.record(store, k, s, k, None, None)
    return s, store


def _fixed_batch(agent: Agent, n: int = 32, seed: int = 0) -> tuple[Batch, RolloutStore]:
    g = torch.Generator().manual_seed(seed)
    c = agent.cfg
    frames = torch.randint(0, 256, (n, 250, 250, c.channels), dtype=torch.uint8, generator=g)
    memory, valid = empty_memory(n, c)
    s, store = _sample(agent, frames, memory, valid)
    adv = torch.randn(n, generator=g)
    return Batch(frames, memory, valid, torch.arange(n), s.value, adv, s.value + adv), store


def test_a_ppo_update_lowers_the_surrogate_loss():
    torch.manual_seed(0)
    agent = Agent(TINY.agent)
    batch, store = _fixed_batch(agent)
    cfg = TINY.ppo
    stored = store.batch(batch.index)
    before = float(surrogate_loss(agent, batch, stored, cfg)[0].detach())
    opt = torch.optim.Adam(agent.parameters(), lr=1e-3, eps=1e-5)
    stats = ppo_update(agent, opt, batch, store, cfg)
    after = float(surrogate_loss(agent, batch, stored, cfg)[0].detach())
    assert after < before
    assert stats.epochs_run >= 1 and stats.approx_kl > 1e-6  # the policy moved, and the KL says so


def test_approx_kl_is_zero_when_the_policy_does_not_move():
    """The KL estimate compares the minibatch's log-probs now with those of the rollout: with a
    zero learning rate the policy stays where it was and every minibatch's estimate is 0."""
    torch.manual_seed(0)
    agent = Agent(TINY.agent)
    batch, store = _fixed_batch(agent)
    opt = torch.optim.SGD(agent.parameters(), lr=0.0)
    stats = ppo_update(agent, opt, batch, store, TINY.ppo)
    assert stats.approx_kl == pytest.approx(0.0, abs=1e-6)
    assert stats.epochs_run == TINY.ppo.epochs  # no early stop on a zero KL


def test_ppo_learns_to_put_gmm_mass_where_the_reward_is():
    """A one-step task: reward = how much of the GMM's mass sits near a target corner,
    measured as the retention score there (the authors' density of the action); PPO must
    raise it within a few updates. (The squashed action moves slower than the v1 actor's raw
    one did: 20 updates at lr 1e-2 gain 2.2-2.9 in log-density over seeds 0-2, measured.)"""
    torch.manual_seed(0)
    cfg = TINY.agent
    agent = Agent(cfg)
    ppo = TINY.ppo
    opt = torch.optim.Adam(agent.parameters(), lr=1e-2, eps=1e-5)
    target = np.array([[0.85 * 250, 0.15 * 250]])
    frame = torch.zeros(1, 250, 250, cfg.channels, dtype=torch.uint8)
    n = 64

    def reward(actions: np.ndarray) -> np.ndarray:
        bounds = gmm.action_bounds(cfg.components)  # as the environment scores an action: clipped into its Box
        return np.array([np.log(gmm.authors_scores(np.clip(a, *bounds), target, 250, cfg.weight_threshold)[0] + 1e-6)
                         for a in actions])  # fmt: skip

    def mean_reward() -> float:
        with torch.no_grad():
            s = agent.head.decide(agent, frame, *empty_memory(1, cfg), None, GREEDY)
        return float(reward(s.action.numpy())[0])

    start = mean_reward()
    buf = RolloutBuffer(n, 1, cfg, torch.device("cpu"))
    for _ in range(20):
        frames = frame.expand(n, -1, -1, -1)
        memory, valid = empty_memory(n, cfg)
        s, store = _sample(agent, frames, memory, valid)  # step k of the one environment = sample k
        buf.add(slice(None), frames[:, None], memory[:, None], valid[:, None], s.value[:, None])
        buf.rewards[:] = torch.tensor(reward(s.action.numpy()), dtype=torch.float32)[:, None]
        buf.dones[:] = 1.0
        buf.compute_returns_and_advantage(torch.zeros(1), ppo.gamma, ppo.gae_lambda)
        ppo_update(agent, opt, buf.flat(), store, ppo)
    end = mean_reward()
    assert end > start + 1.0, (start, end)


def test_the_reward_has_the_papers_constants_and_formula():
    """Hand-computed: R = 1 * gain - 0.05 * N_a - 2 (the authors' constant), + 240 (e^C - 1) at the end."""
    paper = Reward()
    assert (paper.gain_coef, paper.lambda_a, paper.lambda_b, paper.constant) == (1.0, 0.05, 240.0, -2.0)
    assert paper(0.01, 2.0, False, 0.5) == pytest.approx(-2.09, abs=1e-12)
    assert paper(0.01, 2.0, True, 0.5) == pytest.approx(-2.09 + 155.69310497, abs=1e-6)  # 240 * (e^0.5 - 1)
    assert Reward(2.0, 0.5, 10.0, 0.0)(0.1, 1.0, True, 0.0) == pytest.approx(-0.3, abs=1e-12)  # e^0 - 1 = 0
    run = TrainConfig("t").run
    assert (run.lambda_b, run.lambda_a, run.reward_constant) == (240.0, 0.05, -2.0)


def test_env_reward_uses_its_coefficients():
    """R_t = 2 gain - 0.5 N_a - 0.25 each timestep, + 7 (e^C - 1) at the end (not the paper's numbers,
    so a constant written into the env instead of its Reward fails), against an Episode driven
    by hand with the same GMM scores."""
    from graphsparse_cli.agent.heads.gmm import GMMScores
    from graphsparse_cli.episode import Episode

    sim = make_sim_config("dense", moves=15)
    env = PruneEnv(sim, TINY.agent, Reward(2.0, 0.5, 7.0, -0.25))
    frame, _ = env.reset(seed=5)
    assert frame.shape == (250, 250, 1) and frame.dtype == np.uint8
    ref = Episode(sim, 5)
    scorer = GMMScores(TINY.agent.components, TINY.agent.weight_threshold)
    action = np.random.default_rng(1).normal(size=TINY.agent.action_dim) * 2.0
    scorer.set_action(action, None)  # clipped into the finite action space, as the env clips it
    assert np.array_equal(scorer.action, np.clip(action, *env.head.action_box())) and not np.array_equal(scorer.action, action)
    assert env.extra is None and env.feedback is None  # the GMM head observes nothing else and reports nothing
    done, steps = False, 0
    while not done:
        frame, r, terminated, truncated, info = env.step(action)
        ref.prune(scorer)
        t = ref.advance()
        want = 2.0 * t.gain - 0.5 * t.mean_attempts - 0.25 + (7.0 * (np.exp(ref.coverage) - 1.0) if ref.done else 0.0)
        assert r == pytest.approx(want, abs=1e-12)
        assert np.array_equal(frame, ref.frame(state="gray"))
        assert truncated is False and terminated == ref.done and info["coverage"] == ref.coverage
        done, steps = terminated, steps + 1
    assert ref.done and info["end_reason"] == ref.end_reason and steps > 2
    with pytest.raises(ValueError, match="non-finite"):
        env.reset(seed=5)
        env.step(np.full(TINY.agent.action_dim, np.nan))


def _same(a, b) -> bool:
    """Equal nested tuples / lists of arrays, numbers and None."""
    if isinstance(a, (tuple, list)):
        return isinstance(b, (tuple, list)) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("action", ["gmm", "nodes"])
def test_process_and_inline_envs_agree(action):
    """A worker gives what an environment in process gives: the reset's (frame, the head's extra
    observation), the step's frame, reward and the head's (feedback, next extra)."""
    from dataclasses import replace

    agent = replace(TINY.agent, action=action)
    sim = make_sim_config("dense", moves=6)
    outs = []
    for processes in (False, True):
        env = VecEnv(2, sim, agent, Reward(), processes)
        try:
            first = [env.call_one(i, "reset", 100 + i) for i in range(2)]
            if action == "gmm":
                actions = list(np.random.default_rng(0).normal(size=(2, agent.action_dim)))
            else:  # a key per slot of each environment's node table
                actions = [np.random.default_rng(i).normal(size=extra[0].shape) for i, (_, extra) in enumerate(first)]
            step = env.step(actions)
            outs.append((first, [(f, r, i.coverage, i.done, i.head) for f, r, i in step]))
        finally:
            env.close()
    (first_a, step_a), (first_b, step_b) = outs
    assert _same(first_a, first_b) and _same(step_a, step_b)
    for (_, extra), (_, _, _, _, (feedback, after)) in zip(first_a, step_a):
        if action == "gmm":
            assert extra is None and feedback is None and after is None
        else:
            assert feedback.shape == extra[0].shape and feedback.dtype == bool and after[0].ndim == 2


def test_tiny_run_writes_its_files(tmp_path):
    result = train(TINY, tmp_path / "run", device="cpu", progress=False, processes=False)
    for name in (LATEST, BEST, CONFIG, LOG, CURVE):
        assert (tmp_path / "run" / name).is_file()
    log = pl.read_parquet(tmp_path / "run" / LOG)
    assert log.height == result.updates == 2
    assert {"sps", "policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac", "explained_variance",
            "ep_coverage_pct", "ep_return"} <= set(log.columns)  # fmt: skip
    assert json.loads((tmp_path / "run" / CONFIG).read_text())["preset"] == "tiny"
    agent, ckpt = load_agent(tmp_path / "run" / BEST)
    assert ckpt["kind"] == "model" and ckpt["meta"]["val_episodes"] == TINY.run.eval_episodes
    with pytest.raises(FileExistsError):
        train(TINY, tmp_path / "run", device="cpu", progress=False, processes=False)


def test_init_from_starts_a_run_from_another_run_s_weights_and_refuses_other_agent_settings(tmp_path):
    from graphsparse_cli.agent.checkpoint import CheckpointError

    train(TINY, tmp_path / "a", device="cpu", progress=False, processes=False)
    source = read_checkpoint(tmp_path / "a" / LATEST)["model"]
    cfg = resolve("tiny", sets=[f"run.init_from={tmp_path / 'a' / LATEST}"])
    train(cfg, tmp_path / "b", device="cpu", progress=False, processes=False)
    initial = read_checkpoint(tmp_path / "b" / "initial.pt")
    assert all(torch.equal(initial["model"][k], source[k]) for k in source)  # not a fresh init
    assert initial["meta"]["init_from"] == str(tmp_path / "a" / LATEST) and not initial["meta"]["untrained"]
    fresh = read_checkpoint(tmp_path / "a" / "initial.pt")["model"]
    assert not all(torch.equal(fresh[k], source[k]) for k in source)
    other = resolve("tiny", sets=[f"run.init_from={tmp_path / 'a' / LATEST}", "agent.action=nodes"])
    with pytest.raises(CheckpointError, match="other agent settings"):
        train(other, tmp_path / "c", device="cpu", progress=False, processes=False)


def test_keep_every_keeps_the_weights_of_every_nth_update(tmp_path):
    cfg = resolve("tiny", sets=["run.timesteps=96", "run.keep_every=2"])
    result = train(cfg, tmp_path / "run", device="cpu", progress=False, processes=False)
    assert result.updates == 3
    assert sorted(p.name for p in (tmp_path / "run").glob("update*.pt")) == ["update2.pt"]
    kept = read_checkpoint(tmp_path / "run" / "update2.pt")
    assert kept["kind"] == "model" and kept["meta"]["update"] == 2 and kept["meta"]["timesteps"] == 64
    final = read_checkpoint(tmp_path / "run" / LATEST)["model"]
    assert not all(torch.equal(kept["model"][k], final[k]) for k in final)  # update 2's, not the last
    with pytest.raises(ValueError, match="run.keep_every must be >= 0"):
        resolve("tiny", sets=["run.keep_every=-1"])


@pytest.mark.parametrize("processes", [False, True])  # in process, and workers with the thread rules
def test_killed_and_resumed_run_matches_an_uninterrupted_one(tmp_path, processes):
    cfg = resolve("tiny", sets=["run.timesteps=96"])
    whole = train(cfg, tmp_path / "whole", device="cpu", progress=False, processes=processes)
    with pytest.raises(KeyboardInterrupt):  # killed in the middle of the second update's rollout
        train(cfg, tmp_path / "cut", device="cpu", progress=False, processes=processes, interrupt_at=48)
    saved = read_checkpoint(tmp_path / "cut" / LATEST)
    assert saved["meta"]["update"] == 1
    resumed = train(cfg, tmp_path / "cut", resume=True, device="cpu", progress=False, processes=processes)
    drop = ["wall_s", "sps"]
    assert resumed.log.drop(drop).equals(whole.log.drop(drop))
    a = read_checkpoint(tmp_path / "whole" / LATEST)["model"]
    b = read_checkpoint(tmp_path / "cut" / LATEST)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("processes", [False, True])
def test_timings_split_the_updates_and_change_nothing(tmp_path, processes):
    cfg = resolve("tiny", sets=["run.timesteps=64"])
    plain = train(cfg, tmp_path / "plain", device="cpu", progress=False, processes=processes)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    timed = train(cfg, tmp_path / "timed", device="cpu", progress=False, processes=processes, timings=timings)
    outer = time.perf_counter() - t0
    drop = ["wall_s", "sps"]
    assert timed.log.drop(drop).equals(plain.log.drop(drop))
    assert set(timings) == {"policy", "env_wait", "update", "other", "env_sim", "env_render", "env_idle"}
    assert all(v >= 0.0 for v in timings.values())
    assert timings["policy"] > 0 and timings["update"] > 0 and timings["env_sim"] > 0 and timings["env_render"] > 0
    assert (timings["env_idle"] > 0) == processes  # only a worker waits for the trainer
    split = timings["policy"] + timings["env_wait"] + timings["update"] + timings["other"]
    # the parts cover the updates (whose logged wall time stops before the checkpoint is written),
    # and not the warm-up or the start
    assert 0.95 * timed.wall_s <= split < outer


@pytest.mark.parametrize("action", ["gmm", "nodes"])
def test_the_warm_up_of_warmup_episodes_sets_the_reward_scale_for_either_head(tmp_path, action):
    """``ppo.warmup_episodes``: the initial policy plays whole episodes through the head, the std
    of their discounted returns becomes the reward scale and the critic's bias starts at their mean."""
    sets = [f"agent.action={action}", "ppo.warmup_episodes=2", "ppo.warmup_value_epochs=1", "ppo.reward_norm=none",
            "run.timesteps=32"]  # fmt: skip
    cfg = resolve("tiny", sets=sets, rules="fair")
    train(cfg, tmp_path / "run", device="cpu", progress=False, processes=False)
    initial = read_checkpoint(tmp_path / "run" / "initial.pt")
    scale = read_checkpoint(tmp_path / "run" / LATEST)["meta"]["reward_scale"]
    assert np.isfinite(scale) and scale > 0 and scale != 1.0
    torch.manual_seed(cfg.run.seed)
    fresh = Agent(cfg.agent).state_dict()
    assert not torch.equal(initial["model"]["critic.2.bias"], fresh["critic.2.bias"])  # fitted before the first update


def test_config_overrides_and_errors(tmp_path):
    cfg = resolve("cpu", sets=["ppo.learning_rate=3e-4", "agent.hidden=64,32", "run.density=moderate", "ppo.target_kl=none"])
    assert cfg.ppo.learning_rate == 3e-4 and cfg.agent.hidden == (64, 32) and cfg.run.density.value == "moderate"
    assert cfg.ppo.target_kl is None
    toml = tmp_path / "o.toml"
    toml.write_text("[ppo]\nepochs = 2\n[run]\nmoves = 50\n")
    cfg = resolve("tiny", toml)
    assert cfg.ppo.epochs == 2 and cfg.run.moves == 50
    for bad in (["ppo.nope=1"], ["ppo.epochs=0"], ["ppo.epochs=1.5"], ["x.y=1"], ["epochs=1"], ["run.density=foggy"]):
        with pytest.raises(ConfigError):
            resolve("tiny", sets=bad)
    with pytest.raises(ConfigError, match="accepted: paper, cpu, tiny"):
        resolve("huge")


def test_train_config_carries_the_rules_and_a_checkpoint_without_them_is_retired(tmp_path):
    from graphsparse_cli.agent.checkpoint import CheckpointError, model_checkpoint, save_atomic
    from graphsparse_cli.config import PROFILES, RETIRED_IN
    from graphsparse_cli.train.config import ConfigError, TrainConfig, resolve
    from graphsparse_cli.train.loop import sim_config_of

    cfg = resolve("tiny", rules="clean", sets=["sim.node_clearance=3"])
    assert cfg.sim == PROFILES["clean"].override({"node_clearance": 3})
    assert sim_config_of(cfg).rules == cfg.sim
    assert resolve("tiny").sim == PROFILES["paper"]
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    old = cfg.to_dict()
    del old["sim"]  # saved before the rule profiles existed (it ran the v1 rules): retired
    save_atomic(model_checkpoint(Agent(cfg.agent), json.dumps(old), {}), tmp_path / "old.pt")
    with pytest.raises(CheckpointError, match=f"graphsparse {RETIRED_IN} is the last release to read") as err:
        read_checkpoint(tmp_path / "old.pt")
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="accepted: paper, clean"):
        resolve("tiny", rules="fancy")
    with pytest.raises(ConfigError, match="unknown setting sim.warp"):
        resolve("tiny", sets=["sim.warp=1"])


def _scalars(run_dir) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir / "tensorboard"))
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_tensorboard_scalars_hold_every_logged_field_once_across_a_resume(tmp_path):
    pytest.importorskip("tensorboard")
    # checkpoints every 2nd update: the run killed in update 4 has logged update 3 past its checkpoint
    cfg = resolve("tiny", sets=["run.timesteps=128", "run.eval_every=1", "run.checkpoint_every=2"])
    whole = train(cfg, tmp_path / "whole", device="cpu", progress=False, processes=False)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path / "cut", device="cpu", progress=False, processes=False, interrupt_at=112)
    assert [s for s, _ in _scalars(tmp_path / "cut")["train/policy_loss"]] == [32, 64, 96]
    train(cfg, tmp_path / "cut", resume=True, device="cpu", progress=False, processes=False)
    a, b = _scalars(tmp_path / "whole"), _scalars(tmp_path / "cut")
    # every column that holds a number (teacher_gap and kept_frac are null under ppo.advantage = gae)
    log = whole.log
    numeric = [c for c in log.columns if c != "timesteps" and log[c].dtype.is_numeric() and log[c].null_count() < log.height]
    assert {f"train/{c}" for c in numeric} <= set(a) and "validation/coverage_pct" in a
    steps = whole.log["timesteps"].to_list()
    assert [s for s, _ in a["train/policy_loss"]] == steps
    assert [v for _, v in a["train/policy_loss"]] == pytest.approx(whole.log["policy_loss"].to_list(), rel=1e-6)
    for tag in ("train/policy_loss", "train/value_loss", "validation/coverage_pct"):  # the resumed run: each update once
        assert [s for s, _ in b[tag]] == [s for s, _ in a[tag]]
        assert [v for _, v in b[tag]] == pytest.approx([v for _, v in a[tag]], rel=1e-6)
