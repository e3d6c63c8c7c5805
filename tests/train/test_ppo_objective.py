"""PPO's objective mended (issue 31): the potential-based coverage reward, the episode-level
advantage against the teacher's return on the same world, and the defaults that keep every
earlier run as it was."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from graphsparse_cli.config import PROFILES, make_sim_config
from graphsparse_cli.episode import Episode, run_episode
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.explore.tree import NONE as EMPTY
from graphsparse_cli.train import loop
from graphsparse_cli.train.config import PPOConfig, RunConfig, TrainConfig, resolve
from graphsparse_cli.train.env import PruneEnv, VecEnv, pruner_return
from graphsparse_cli.train.gae import episode_advantages
from graphsparse_cli.train.imitation import teacher_keys
from graphsparse_cli.train.reward import PotentialReward, Reward
from graphsparse_cli.train.welford import Welford

FAIR = PROFILES["fair"]
#: The three options on, on a tiny node-head run (dense 15 moves: episodes of a few timesteps,
#: so a rollout of 16 timesteps per environment ends some and cuts one).
MENDED = ["agent.action=nodes", "run.imitate_teacher=tipsdest", "run.reward=potential", "ppo.advantage=teacher",
          "ppo.temperature=0.3", "run.moves=15", "ppo.critic_only_updates=0"]  # fmt: skip


def _play(env: PruneEnv, seed: int, teacher: str = "tips") -> tuple[float, list[float], list[float]]:
    """(coverage at the first decision, the rewards, the coverage after each timestep) of an
    episode in which the node head's keys are ``teacher``'s choice."""
    env.reset(seed=seed)
    start, rewards, coverage = env.episode.coverage, [], []
    while not env.episode.done:
        ids, feats = env.extra
        keys = teacher_keys(teacher, torch.from_numpy(feats), torch.from_numpy(ids != EMPTY)).double().numpy()
        _, r, _, _, info = env.step(keys)
        rewards.append(r)
        coverage.append(info["coverage"])
    return start, rewards, coverage


@pytest.mark.parametrize("seed", [3, 8])
def test_the_potential_reward_s_return_is_the_coverage_gained_times_the_scale(seed):
    sim = make_sim_config("dense", 20, rules=FAIR)
    agent = replace(resolve("tiny").agent, action="nodes")
    start, rewards, coverage = _play(PruneEnv(sim, agent, PotentialReward(scale=2.5)), seed)
    assert len(rewards) > 2 and coverage[-1] > start
    # undiscounted, it telescopes: no constant per timestep, no terminal bonus
    assert sum(rewards) == pytest.approx(2.5 * 100.0 * (coverage[-1] - start), abs=1e-9)
    before = [start, *coverage[:-1]]
    assert rewards == pytest.approx([2.5 * 100.0 * (c - b) for b, c in zip(before, coverage)], abs=1e-9)
    # Ng et al.'s discount in the shaping: the discounted return telescopes instead
    g = 0.9
    start, rewards, coverage = _play(PruneEnv(sim, agent, PotentialReward(scale=2.5, gamma=g)), seed)
    discounted = sum(g**t * r for t, r in enumerate(rewards))
    assert discounted == pytest.approx(2.5 * 100.0 * (g ** len(rewards) * coverage[-1] - start), abs=1e-9)


def test_the_potential_reward_s_attempts_term_is_off_unless_set_and_the_config_builds_it():
    p = PotentialReward()
    assert (p.scale, p.gamma, p.lambda_a) == (1.0, 1.0, 0.0)
    assert p(0.0, 7.0, True, 0.4) == 0.0  # no gain, no penalty, no bonus at the end
    assert PotentialReward(lambda_a=0.5)(0.01, 2.0, False, 0.3) == pytest.approx(1.0 - 1.0, abs=1e-12)
    run = resolve("tiny", sets=["run.reward=potential", "run.potential_scale=0.5", "run.potential_lambda_a=0.1"]).run
    assert run.make_reward() == PotentialReward(0.5, 1.0, 0.1)
    assert resolve("tiny").run.make_reward() == Reward()
    for bad, match in (("run.reward=shaped", "run.reward takes one of paper, potential"),
                       ("run.potential_scale=0", "run.potential_scale must be > 0"),
                       ("run.potential_gamma=1.5", r"run.potential_gamma must be in \[0, 1\]")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            resolve("tiny", sets=[bad])


def test_welford_centres_the_paper_reward_and_only_scales_the_potential_one():
    assert Reward.centred and not PotentialReward.centred
    xs = [3.0, 1.0, 4.0, 1.0, 5.0]
    a, b = Welford(), Welford()
    for x in xs:
        centred, scaled = a.normalise(x), b.rescale(x)
        assert scaled == pytest.approx(x / a.std(), abs=1e-12) and centred == pytest.approx((x - a.mean) / a.std(), abs=1e-12)
    assert (a.count, a.mean, a.m2) == (b.count, b.mean, b.m2)  # the same statistics, saved the same way


def test_episode_advantages_give_each_ended_episode_its_gap_and_leave_out_the_cut_one():
    dones = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    adv, kept = episode_advantages(dones, [[2.0, -1.0], [0.5]])
    torch.testing.assert_close(adv, torch.tensor([[2.0, 0.5], [2.0, 0.5], [-1.0, 0.5], [-1.0, 0.0], [0.0, 0.0]]))
    assert kept.tolist() == [[True, True], [True, True], [True, True], [True, False], [False, False]]
    with pytest.raises(ValueError, match="environment 1 ended 1 episodes in the rollout, but 0 gaps"):
        episode_advantages(dones, [[2.0, -1.0], []])


def test_a_pruner_s_return_is_what_the_env_pays_an_agent_that_deletes_what_it_deletes():
    sim = make_sim_config("moderate", 40, rules=FAIR)
    agent = replace(resolve("tiny").agent, action="nodes")
    for reward in (Reward(), PotentialReward(scale=1.5)):
        env = PruneEnv(sim, agent, reward)
        for seed in (4, 5):
            _, rewards, _ = _play(env, seed, "tipsdest")
            total = 0.0
            for r in rewards:
                total += r
            assert pruner_return(sim, reward, make_pruner("tipsdest"), seed) == total
    vec = VecEnv(2, sim, agent, PotentialReward(), processes=True)
    try:
        got = vec.pruner_returns("tipsdest", [[4], [5, 4]])
    finally:
        vec.close()
    want = {s: pruner_return(sim, PotentialReward(), make_pruner("tipsdest"), s) for s in (4, 5)}
    assert got == [[want[4]], [want[5], want[4]]]


def test_the_teacher_advantage_is_the_episode_s_return_less_the_teacher_s_for_every_step(tmp_path, monkeypatch):
    cfg = resolve("tiny", sets=MENDED, rules="fair")
    sim = loop.sim_config_of(cfg)
    seen = []  # per update: (dones, the ended episodes' (world, return), gaps, advantages, kept, the batch)
    real_gaps, real_adv, real_ppo = loop.teacher_gaps, loop.episode_advantages, loop.ppo_update

    def spy_gaps(envs, teacher, ended, cache):
        out = real_gaps(envs, teacher, ended, cache)
        seen.append({"ended": [list(e) for e in ended], "gaps": out})
        return out

    def spy_adv(dones, gaps):
        adv, kept = real_adv(dones, gaps)
        seen[-1].update(dones=dones.clone(), adv=adv, kept=kept)
        return adv, kept

    def spy_ppo(agent, optimizer, batch, store, ppo, critic_only=False):
        seen[-1]["batch"] = batch
        return real_ppo(agent, optimizer, batch, store, ppo, critic_only=critic_only)

    monkeypatch.setattr(loop, "teacher_gaps", spy_gaps)
    monkeypatch.setattr(loop, "episode_advantages", spy_adv)
    monkeypatch.setattr(loop, "ppo_update", spy_ppo)
    log = loop.train(cfg, tmp_path / "run", device="cpu", progress=False, processes=False).log
    assert len(seen) == 2
    cut = 0
    for u in seen:
        dones, adv, kept, batch, n = u["dones"], u["adv"], u["kept"], u["batch"], cfg.run.envs
        for i in range(n):
            ends = dones[:, i].nonzero(as_tuple=True)[0].tolist()
            assert len(ends) == len(u["ended"][i]) >= 1
            start = 0
            for end, (world, ret), gap in zip(ends, u["ended"][i], u["gaps"][i]):
                steps = adv[start : end + 1, i]
                assert bool(kept[start : end + 1, i].all()) and bool((steps == steps[0]).all())  # one number per episode
                # under the potential reward (scale 1) the teacher's return is the coverage it gained, in pp
                row = run_episode(sim, make_pruner("tipsdest"), world).row
                teacher = row["coverage_final_pct"] - 100.0 * Episode(sim, world).coverage
                assert gap == pytest.approx(ret - teacher, abs=1e-9) and float(steps[0]) == pytest.approx(gap, abs=1e-6)
                start = end + 1
            cut += int(start < dones.shape[0])
            assert not kept[start:, i].any()
        # the update trained on the kept samples only, with those advantages (normalised in the loss)
        rows = kept.reshape(-1).nonzero(as_tuple=True)[0]
        assert torch.equal(batch.index, rows) and torch.equal(batch.advantages, adv.reshape(-1)[rows])
        assert log["kept_frac"][seen.index(u)] == pytest.approx(float(kept.float().mean()))
    assert cut >= 1  # some episode was cut by a rollout's end, and left out
    assert np.isfinite(log["teacher_gap"].to_numpy()).all() and (log["approx_kl"].to_numpy() > 0).all()


@pytest.fixture
def one_torch_thread():
    """The PPO update on one thread: with two, torch's CPU reductions in the update are not
    bit-reproducible from one run to the next within a process (two identical tiny runs differ
    in their losses, whatever the options), and resume equality must not depend on that."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_a_run_with_every_option_on_resumes_exactly(tmp_path, one_torch_thread):
    cfg = resolve("tiny", sets=[*MENDED, "run.timesteps=96"], rules="fair")
    whole = loop.train(cfg, tmp_path / "whole", device="cpu", progress=False, processes=True)
    with pytest.raises(KeyboardInterrupt):
        loop.train(cfg, tmp_path / "cut", device="cpu", progress=False, processes=True, interrupt_at=48)
    resumed = loop.train(cfg, tmp_path / "cut", resume=True, device="cpu", progress=False, processes=True)
    drop = ["wall_s", "sps"]
    assert whole.updates == 3 and resumed.log.drop(drop).equals(whole.log.drop(drop))
    assert whole.log["teacher_gap"].null_count() == 0


def test_the_defaults_are_the_earlier_objective_and_a_config_saved_before_the_options_reads_so(tmp_path):
    ppo, run = PPOConfig(), RunConfig()
    assert (ppo.advantage, ppo.temperature, run.reward) == ("gae", 1.0, "paper")
    assert run.make_reward() == Reward(run.gain_coef, run.lambda_a, run.lambda_b, run.reward_constant)
    cfg = resolve("tiny", sets=["agent.action=nodes", "run.timesteps=32"], rules="fair")
    path = tmp_path / "run"
    loop.train(cfg, path, device="cpu", progress=False, processes=False)
    saved = torch.load(path / loop.LATEST, weights_only=False)
    config = json.loads(saved["config"])
    for section, name in (("ppo", "advantage"), ("ppo", "temperature"), ("run", "reward"), ("run", "potential_scale"),
                          ("run", "potential_gamma"), ("run", "potential_lambda_a")):  # fmt: skip
        del config[section][name]  # as saved before the options existed
    assert TrainConfig.from_dict(config) == cfg
    saved["config"] = json.dumps(config)
    torch.save(saved, path / loop.LATEST)
    loop.check_resume(cfg, path)  # resumes under today's defaults
    with pytest.raises(Exception, match="advantage"):
        loop.check_resume(resolve("tiny", sets=["agent.action=nodes", "ppo.advantage=teacher"], rules="fair"), path)


@pytest.mark.parametrize(
    "sets, match",
    [
        (["ppo.advantage=critic"], "ppo.advantage takes one of gae, teacher"),
        (["agent.action=nodes", "ppo.temperature=0"], "ppo.temperature must be a finite number > 0"),
        (["agent.action=nodes", "ppo.temperature=-1"], "ppo.temperature must be a finite number > 0"),
        (["agent.action=nodes", "ppo.temperature=inf"], "ppo.temperature must be a finite number > 0"),
        (["ppo.temperature=0.5"], "ppo.temperature tempers the node head's draws; it needs agent.action=nodes"),
    ],
)
def test_bad_options_are_one_line_errors(sets, match):
    with pytest.raises(ValueError, match=match):
        resolve("tiny", sets=sets)
