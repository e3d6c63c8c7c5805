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


def _fixed_batch(agent: Agent, n: int = 32, seed: int = 0) -> Batch:
    g = torch.Generator().manual_seed(seed)
    c = agent.cfg
    frames = torch.randint(0, 256, (n, 250, 250, c.channels), dtype=torch.uint8, generator=g)
    memory, valid = empty_memory(n, c)
    with torch.no_grad():
        s = agent.get_action_and_value(frames, memory, valid)
    adv = torch.randn(n, generator=g)
    return Batch(frames, memory, valid, s.action, s.log_prob, s.value, adv, s.value + adv)


def test_a_ppo_update_lowers_the_surrogate_loss():
    torch.manual_seed(0)
    agent = Agent(TINY.agent)
    batch = _fixed_batch(agent)
    cfg = TINY.ppo
    before = float(surrogate_loss(agent, batch, cfg)[0].detach())
    opt = torch.optim.Adam(agent.parameters(), lr=1e-3, eps=1e-5)
    stats = ppo_update(agent, opt, batch, cfg)
    after = float(surrogate_loss(agent, batch, cfg)[0].detach())
    assert after < before
    assert stats.epochs_run >= 1 and stats.approx_kl > 1e-6  # the policy moved, and the KL says so


def test_approx_kl_is_zero_when_the_policy_does_not_move():
    """The KL estimate compares the minibatch's log-probs now with those of the rollout: with a
    zero learning rate the policy stays where it was and every minibatch's estimate is 0."""
    torch.manual_seed(0)
    agent = Agent(TINY.agent)
    batch = _fixed_batch(agent)
    opt = torch.optim.SGD(agent.parameters(), lr=0.0)
    stats = ppo_update(agent, opt, batch, TINY.ppo)
    assert stats.approx_kl == pytest.approx(0.0, abs=1e-6)
    assert stats.epochs_run == TINY.ppo.epochs  # no early stop on a zero KL


def test_ppo_learns_to_put_gmm_mass_where_the_reward_is():
    """A one-step task: reward = how much of the GMM's mass sits near a target corner,
    measured as the retention score there; PPO must raise it within a few updates."""
    torch.manual_seed(0)
    cfg = TINY.agent
    agent = Agent(cfg)
    ppo = TINY.ppo
    opt = torch.optim.Adam(agent.parameters(), lr=3e-3, eps=1e-5)
    target = np.array([[0.85 * 250, 0.15 * 250]])
    frame = torch.zeros(1, 250, 250, cfg.channels, dtype=torch.uint8)
    n = 64

    def reward(actions: np.ndarray) -> np.ndarray:
        c = cfg
        pts = target / 250
        return np.array([np.log(gmm.density(pts, *gmm.decode(a, c.weight_threshold, c.sigma_min, c.sigma_max))[0] + 1e-6)
                         for a in actions])  # fmt: skip

    def mean_reward() -> float:
        with torch.no_grad():
            s = agent.get_action_and_value(frame, *empty_memory(1, cfg), deterministic=True)
        return float(reward(s.action.numpy())[0])

    start = mean_reward()
    buf = RolloutBuffer(n, 1, cfg, torch.device("cpu"))
    for _ in range(12):
        frames = frame.expand(n, -1, -1, -1)
        memory, valid = empty_memory(n, cfg)
        with torch.no_grad():
            s = agent.get_action_and_value(frames, memory, valid)
        buf.add(
            slice(None),
            frames[:, None],
            memory[:, None],
            valid[:, None],
            s.action[:, None],
            s.log_prob[:, None],
            s.value[:, None],
        )
        buf.rewards[:] = torch.tensor(reward(s.action.numpy()), dtype=torch.float32)[:, None]
        buf.dones[:] = 1.0
        buf.compute_returns_and_advantage(torch.zeros(1), ppo.gamma, ppo.gae_lambda)
        ppo_update(agent, opt, buf.flat(), ppo)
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
    from graphsparse_cli.episode import Episode
    from graphsparse_cli.train.env import GMMScores

    sim = make_sim_config("dense", moves=15)
    env = PruneEnv(sim, TINY.agent, Reward(2.0, 0.5, 7.0, -0.25))
    frame, _ = env.reset(seed=5)
    assert frame.shape == (250, 250, 1) and frame.dtype == np.uint8
    ref = Episode(sim, 5)
    scorer = GMMScores(TINY.agent)
    action = np.random.default_rng(1).normal(size=TINY.agent.action_dim) * 2.0
    scorer.action = np.clip(action, *env.bounds)  # the env clips into its finite action space
    assert not np.array_equal(scorer.action, action)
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


def test_process_and_inline_envs_agree():
    sim = make_sim_config("dense", moves=6)
    actions = np.random.default_rng(0).normal(size=(2, TINY.agent.action_dim))
    outs = []
    for processes in (False, True):
        env = VecEnv(2, sim, TINY.agent, Reward(), processes)
        try:
            first = [env.call_one(i, "reset", 100 + i) for i in range(2)]
            step = env.step(actions)
            outs.append((first, [(r, i.coverage) for _, r, i in step], [f for f, _, _ in step]))
        finally:
            env.close()
    (fa, ra, sa), (fb, rb, sb) = outs
    assert all(np.array_equal(a, b) for a, b in zip(fa + sa, fb + sb)) and ra == rb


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


def test_train_config_carries_the_rules_and_old_configs_read_as_clean():
    from graphsparse_cli.config import PROFILES
    from graphsparse_cli.train.config import ConfigError, TrainConfig, resolve
    from graphsparse_cli.train.loop import sim_config_of

    cfg = resolve("tiny", rules="clean", sets=["sim.node_clearance=3"])
    assert cfg.sim == PROFILES["clean"].override({"node_clearance": 3})
    assert sim_config_of(cfg).rules == cfg.sim
    assert resolve("tiny").sim == PROFILES["paper"]
    old = cfg.to_dict()
    del old["sim"]  # a run saved before the rule profiles existed ran the v1 rules
    assert TrainConfig.from_dict(old).sim == PROFILES["clean"]
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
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
    numeric = [c for c in whole.log.columns if c != "timesteps" and whole.log[c].dtype.is_numeric()]
    assert {f"train/{c}" for c in numeric} <= set(a) and "validation/coverage_pct" in a
    steps = whole.log["timesteps"].to_list()
    assert [s for s, _ in a["train/policy_loss"]] == steps
    assert [v for _, v in a["train/policy_loss"]] == pytest.approx(whole.log["policy_loss"].to_list(), rel=1e-6)
    for tag in ("train/policy_loss", "train/value_loss", "validation/coverage_pct"):  # the resumed run: each update once
        assert [s for s, _ in b[tag]] == [s for s, _ in a[tag]]
        assert [v for _, v in b[tag]] == pytest.approx([v for _, v in a[tag]], rel=1e-6)
