"""The per-node head: its Plackett-Luce log-probability and Gumbel-top-k draws, the node table,
the head through the agent, the environment, the learned pruner, training and imitation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from graphsparse_cli.agent.heads.nodes import NodeScorer
from graphsparse_cli.agent.plackett_luce import NOT_DRAWN, gumbel_top_k, plackett_luce_log_prob
from graphsparse_cli.explore.tree import NONE as EMPTY  # the node table's empty slot


def brute_force_log_prob(scores: list[float], sequence: tuple[int, ...]) -> float:
    """log p of drawing ``sequence`` in order, without replacement, p(j) proportional to exp s_j."""
    remaining = list(range(len(scores)))
    total = 0.0
    for c in sequence:
        total += scores[c] - math.log(sum(math.exp(scores[j]) for j in remaining))
        remaining.remove(c)
    return total


def ranks_of(sequence: tuple[int, ...], slots: int) -> torch.Tensor:
    rank = torch.full((slots,), NOT_DRAWN, dtype=torch.long)
    for i, c in enumerate(sequence):
        rank[c] = i
    return rank


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_plackett_luce_equals_brute_force_enumeration_on_a_4_node_patch(k):
    scores = [0.3, -1.2, 2.0, 0.7]
    s = torch.tensor(scores, dtype=torch.float64)[None, :]  # one patch
    total = 0.0
    for sequence in itertools.permutations(range(4), k):
        got = float(plackett_luce_log_prob(s, ranks_of(sequence, 4)[None, :]))
        want = brute_force_log_prob(scores, sequence)
        assert got == pytest.approx(want, abs=1e-12)
        total += math.exp(got)
    assert total == pytest.approx(1.0, abs=1e-12)  # a distribution over ordered draws of k


def test_empty_slots_and_other_patches_do_not_enter_a_patch_s_denominators():
    # patch 0: nodes 0..2 and an empty slot; patch 1: two nodes, one drawn
    scores = torch.tensor([[0.5, 1.5, -0.5, float("-inf")], [2.0, 0.0, float("-inf"), float("-inf")]], dtype=torch.float64)
    rank = torch.tensor([[1, 0, NOT_DRAWN, NOT_DRAWN], [NOT_DRAWN, 0, NOT_DRAWN, NOT_DRAWN]])
    want = brute_force_log_prob([0.5, 1.5, -0.5], (1, 0)) + brute_force_log_prob([2.0, 0.0], (1,))
    assert float(plackett_luce_log_prob(scores, rank)) == pytest.approx(want, abs=1e-12)
    batch = plackett_luce_log_prob(scores.expand(3, -1, -1), rank.expand(3, -1, -1))
    assert batch.shape == (3,) and torch.allclose(batch, torch.full((3,), want, dtype=torch.float64))


def test_the_log_prob_has_a_gradient_in_the_scores():
    scores = torch.tensor([[0.3, -1.2, 2.0, 0.7]], dtype=torch.float64, requires_grad=True)
    plackett_luce_log_prob(scores, ranks_of((2, 0), 4)[None, :]).backward()
    assert torch.isfinite(scores.grad).all() and scores.grad[0, 2] > 0 and scores.grad[0, 1] < 0


def test_gumbel_top_k_respects_the_patch_shares():
    gen = torch.Generator().manual_seed(0)
    valid_counts = [5, 3, 0, 4]
    scores = torch.full((4, 6), float("-inf"))
    for t, n in enumerate(valid_counts):
        scores[t, :n] = torch.randn(n, generator=gen)
    shares = torch.tensor([2, 3, 1, 6])  # patch 2 holds nothing, patch 3 fewer than asked
    for _ in range(50):
        rank = gumbel_top_k(scores, shares, gen)
        for t, n in enumerate(valid_counts):
            drawn = rank[t][rank[t] != NOT_DRAWN]
            assert sorted(drawn.tolist()) == list(range(min(int(shares[t]), n)))  # ranks 0..k-1, once each
            assert (rank[t, n:] == NOT_DRAWN).all()  # never an empty slot


def test_gumbel_top_k_samples_the_plackett_luce_distribution():
    gen = torch.Generator().manual_seed(1)
    scores_list = [0.3, -1.2, 2.0, 0.7]
    scores = torch.tensor(scores_list)[None, :].expand(20000, 1, 4).contiguous()
    rank = gumbel_top_k(scores, torch.full((20000, 1), 2), gen)[:, 0]
    counts: dict[tuple[int, int], int] = {}
    for r in rank.tolist():
        seq = (r.index(0), r.index(1))
        counts[seq] = counts.get(seq, 0) + 1
    for seq in itertools.permutations(range(4), 2):
        p = math.exp(brute_force_log_prob(scores_list, seq))
        se = math.sqrt(p * (1 - p) / 20000)
        assert abs(counts.get(seq, 0) / 20000 - p) < 4 * se + 1e-3, seq


def test_without_a_generator_the_draw_is_the_best_k_in_order():
    scores = torch.tensor([[0.3, -1.2, 2.0, 0.7, float("-inf")]])
    rank = gumbel_top_k(scores, torch.tensor([3]))
    assert rank.tolist() == [[2, NOT_DRAWN, 0, 1, NOT_DRAWN]]


def test_node_scorer_masks_empty_slots():
    torch.manual_seed(0)
    scorer = NodeScorer(d_model=8, features=6)
    tokens = torch.randn(2, 3, 8)
    feats = torch.randn(2, 3, 4, 6)
    valid = torch.rand(2, 3, 4) > 0.3
    s = scorer(tokens, feats, valid)
    assert s.shape == (2, 3, 4) and torch.isinf(s[~valid]).all() and torch.isfinite(s[valid]).all()
    np.testing.assert_allclose(  # a node's score depends on its own patch's token only
        scorer(tokens, feats, valid)[:, 1].detach().numpy(),
        scorer(torch.cat([tokens[:, :1] * 5, tokens[:, 1:2], tokens[:, 2:] * 5], 1), feats, valid)[:, 1].detach().numpy(),
    )


def test_the_node_table_groups_by_patch_with_features_computed_by_hand():
    from graphsparse_cli.config import PATCH_SIZE, make_sim_config
    from graphsparse_cli.episode import Episode
    from graphsparse_cli.explore.frontiers import hash_priorities
    from graphsparse_cli.prune.base import Pruner, patch_of
    from graphsparse_cli.prune.node_table import node_table

    class Capture(Pruner):
        name = "capture"

        def observe(self, view):
            self.view = view

        def retention_scores(self, view):
            return np.zeros(len(view.node_ids))

    ep = Episode(make_sim_config("dense", 100), 3)
    pruner = Capture()
    for _ in range(6):
        ep.prune(pruner)
        ep.advance()
    ep.prune(pruner)
    view, g = pruner.view, pruner.view.graph
    robot = (float(ep.explorer.robot[0]), float(ep.explorer.robot[1]))
    n_total = ep.explorer.tree.n_total
    table, feats = node_table(view, robot, PATCH_SIZE, n_total)
    assert table.shape[0] == (250 // PATCH_SIZE) ** 2 and feats.shape == (*table.shape, 7)
    assert sorted(table[table != EMPTY].tolist()) == sorted(view.node_ids.tolist())  # every node once
    patch = dict(zip(view.node_ids.tolist(), patch_of(view.node_xy, PATCH_SIZE, 250 // PATCH_SIZE).tolist()))
    for t, m in zip(*np.nonzero(table != EMPTY)):
        i = int(table[t, m])
        assert patch[i] == t
        kids, c = 0, g.first_child[i]
        while c != -1:
            kids, c = kids + 1, g.next_sibling[c]
        depth, p = 0, g.parent[i]
        while p != -1:
            depth, p = depth + 1, g.parent[p]
        want = [min(kids / 8, 1), min(depth / 100, 1), (n_total - 1 - i) / (n_total - 1),
                math.hypot(g.xy[i, 0] - robot[0], g.xy[i, 1] - robot[1]) / math.hypot(250, 250),
                int(hash_priorities(np.array([i]), ep.explorer.salt)[0]) / 2**64]  # fmt: skip
        np.testing.assert_allclose(feats[t, m, 2:], want, rtol=1e-6, atol=1e-6)
        assert 0.0 <= feats[t, m, 0] <= 1.0 and feats[t, m, 1] in (0.0, 1.0)
    assert (feats[table == EMPTY] == 0).all()
    # the persistent tie order (the sticky pruner's) deletes the explorer's last destination first
    order = view.destination(view.node_ids)
    assert (np.argsort(-order, kind="stable") == np.argsort(ep.tie_key(view.node_ids), kind="stable")).all()


def test_an_agent_with_the_node_head_scores_each_patch_s_nodes():
    from dataclasses import replace

    from graphsparse_cli.agent.config import AgentConfig
    from graphsparse_cli.agent.gtrxl import empty_memory
    from graphsparse_cli.agent.heads.base import GREEDY
    from graphsparse_cli.agent.policy import Agent
    from graphsparse_cli.prune.node_table import NODE_FEATURES
    from graphsparse_cli.train.config import PRESETS

    cfg = replace(PRESETS["tiny"].agent, action="nodes")
    torch.manual_seed(0)
    agent = Agent(cfg)
    frames = torch.randint(0, 255, (2, cfg.image_size, cfg.image_size, cfg.channels), dtype=torch.uint8)
    memory, valid = empty_memory(2, cfg)
    feats = torch.rand(2, cfg.tokens, 5, len(NODE_FEATURES))
    node_valid = torch.rand(2, cfg.tokens, 5) > 0.5
    scores, value, entered = agent.head.scores(agent, frames, memory, valid, (feats, node_valid), with_value=True)
    assert scores.shape == (2, cfg.tokens, 5) and value.shape == (2,) and entered.shape[2] == cfg.tokens
    assert torch.isinf(scores[~node_valid]).all() and torch.isfinite(scores[node_valid]).all()
    rank = gumbel_top_k(scores.detach(), torch.full((2, cfg.tokens), 2), torch.Generator().manual_seed(0))
    log_prob = plackett_luce_log_prob(scores, rank)
    log_prob.sum().backward()
    assert all(p.grad is not None for p in agent.node_scorer.parameters())
    # the greedy decision: the scores as keys (0 on empty slots), the same encoder and critic
    with torch.no_grad():
        d = agent.head.decide(agent, frames, memory, valid, (feats, node_valid), GREEDY, with_value=True)
        want = agent.head.scores(agent, frames, memory, valid, (feats, node_valid), with_value=True)
    assert torch.equal(d.action, want[0].masked_fill(~node_valid, 0.0)) and torch.equal(d.scores, want[0])
    assert torch.equal(d.value, want[1])
    torch.testing.assert_close(d.value, agent.get_value(frames, memory, valid).detach(), rtol=1e-5, atol=1e-5)
    assert d.log_prob is None  # the node head's log-probability needs the environment's feedback (record)
    keys = agent.head.env_actions(d, [(np.zeros((cfg.tokens, 3)), None), (np.zeros((cfg.tokens, 5)), None)])
    assert [k.shape for k in keys] == [(cfg.tokens, 3), (cfg.tokens, 5)]  # each environment's own slots
    with pytest.raises(ValueError, match="agent.action takes one of gmm, nodes"):
        AgentConfig(action="pixels")
    gmm = Agent(PRESETS["tiny"].agent)  # the GMM head: no node scorer, no teacher, no imitation
    assert not hasattr(gmm, "node_scorer")
    with pytest.raises(ValueError, match="the gmm head has no imitation teacher"):
        gmm.head.decide(gmm, frames, memory, valid, None, teacher=lambda f, v: torch.zeros(f.shape[:3]))
    with pytest.raises(ValueError, match="the gmm head has no imitation warm start"):
        gmm.head.imitation_loss(gmm, frames, memory, valid, None)


def test_the_learned_pruner_with_a_node_head_deletes_the_budget_deterministically(tmp_path):
    from dataclasses import replace

    from graphsparse_cli.agent.checkpoint import model_checkpoint, save_atomic
    from graphsparse_cli.agent.policy import Agent
    from graphsparse_cli.agent.pruner import LearnedPruner
    from graphsparse_cli.config import PROFILES, make_sim_config
    from graphsparse_cli.episode import run_episode
    from graphsparse_cli.train.config import PRESETS

    cfg = replace(PRESETS["tiny"], agent=replace(PRESETS["tiny"].agent, action="nodes"))
    torch.manual_seed(3)
    agent = Agent(cfg.agent)
    with torch.no_grad():
        agent.node_scorer.net[-1].weight.normal_(0, 1.0)  # scores that differ between nodes
    save_atomic(model_checkpoint(agent, cfg.to_json(), {"update": 0}), tmp_path / "nodes.pt")
    sim = make_sim_config("dense", 30, rules=PROFILES["fair"])
    rows = [run_episode(sim, LearnedPruner(tmp_path / "nodes.pt"), 2).row for _ in range(2)]
    assert rows[0]["nodes_pruned"] == rows[0]["budget_sum"] > 0  # fair: exactly the budget
    keys = ("coverage_pct", "nodes_end", "nodes_pruned", "moves")
    assert [rows[0][k] for k in keys] == [rows[1][k] for k in keys]  # deterministic


def test_the_env_with_the_node_head_deletes_the_largest_keys_of_each_patch():
    from dataclasses import replace

    from graphsparse_cli.config import PROFILES, make_sim_config
    from graphsparse_cli.train.config import PRESETS
    from graphsparse_cli.train.env import PruneEnv

    env = PruneEnv(make_sim_config("dense", 30, rules=PROFILES["fair"]), replace(PRESETS["tiny"].agent, action="nodes"))
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(12):
        ids, feats = env.extra
        keys = rng.normal(size=ids.shape)
        _, _, terminated, truncated, info = env.step(keys)
        drawn = env.feedback
        assert int(drawn.sum()) == info["pruned"] and not drawn[ids == EMPTY].any()
        for t in range(ids.shape[0]):
            valid = ids[t] != EMPTY
            if drawn[t].any() and (valid & ~drawn[t]).any():
                assert keys[t][drawn[t]].min() > keys[t][valid & ~drawn[t]].max()  # the largest keys go
                checked += 1
        if terminated or truncated:
            break
    assert checked > 10
    env.reset(seed=6)
    with pytest.raises(ValueError, match="a key per slot"):
        env.step(np.zeros(3))


def test_ranks_from_keys_order_the_drawn_slots_by_key_and_padding_keeps_slots():
    from graphsparse_cli.agent.plackett_luce import pad_slots, ranks_from_keys

    keys = torch.tensor([[0.5, 2.0, -1.0, 1.0]])
    drawn = torch.tensor([[True, True, False, True]])
    assert ranks_from_keys(keys, drawn).tolist() == [[2, 0, NOT_DRAWN, 1]]
    a, b = torch.ones(2, 3), torch.ones(2, 1) * 2
    padded = pad_slots([a, b], 0.0)
    assert padded.shape == (2, 2, 3) and padded[1, :, 1:].eq(0).all() and padded[1, :, 0].eq(2).all()


@pytest.mark.parametrize("processes", [False, True])
def test_training_with_the_node_head_runs_and_resumes_exactly(tmp_path, processes):
    from graphsparse_cli.agent.checkpoint import read_checkpoint
    from graphsparse_cli.train.config import resolve
    from graphsparse_cli.train.loop import LATEST, train

    cfg = resolve("tiny", sets=["agent.action=nodes", "run.timesteps=96", "run.density=moderate"], rules="fair")
    whole = train(cfg, tmp_path / "whole", device="cpu", progress=False, processes=processes)
    assert whole.updates == 3 and np.isfinite(whole.log["policy_loss"].to_numpy()).all()
    assert (whole.log["approx_kl"].to_numpy() >= 0).all()
    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path / "cut", device="cpu", progress=False, processes=processes, interrupt_at=48)
    resumed = train(cfg, tmp_path / "cut", resume=True, device="cpu", progress=False, processes=processes)
    drop = ["wall_s", "sps"]
    assert resumed.log.drop(drop).equals(whole.log.drop(drop))
    a = read_checkpoint(tmp_path / "whole" / LATEST)["model"]
    b = read_checkpoint(tmp_path / "cut" / LATEST)["model"]
    assert any(k.startswith("node_scorer") for k in a) and all(torch.equal(a[k], b[k]) for k in a)
    first = read_checkpoint(tmp_path / "whole" / "initial.pt")["model"]
    assert not torch.equal(first["node_scorer.net.0.weight"], a["node_scorer.net.0.weight"])  # the head learned


@pytest.mark.parametrize("teacher", ["frontier", "tips", "tipsdest"])
def test_teacher_keys_make_the_env_delete_what_the_teacher_pruner_deletes(teacher):
    from dataclasses import replace

    from graphsparse_cli.config import PROFILES, make_sim_config
    from graphsparse_cli.episode import run_episode
    from graphsparse_cli.experiments.pruners import make_pruner
    from graphsparse_cli.train.config import PRESETS
    from graphsparse_cli.train.env import PruneEnv
    from graphsparse_cli.train.imitation import teacher_keys

    sim = make_sim_config("moderate", 60, rules=PROFILES["fair"])
    env = PruneEnv(sim, replace(PRESETS["tiny"].agent, action="nodes"))
    for seed in (3, 4):
        env.reset(seed=seed)
        pruned = 0
        while not env.episode.done:
            ids, feats = env.extra
            keys = teacher_keys(teacher, torch.from_numpy(feats), torch.from_numpy(ids != EMPTY)).double().numpy()
            pruned += env.step(keys)[4]["pruned"]
        row = run_episode(sim, make_pruner(teacher), seed).row
        assert pruned == row["nodes_pruned"] > 0
        assert env.episode.coverage * 100 == pytest.approx(row["coverage_final_pct"], abs=1e-9)
        assert env.episode.tree.n_alive == row["nodes_end"]


def test_imitation_warm_start_fits_the_frontier_draws_then_hands_over_to_ppo(tmp_path):
    from graphsparse_cli.agent.checkpoint import load_weights, read_checkpoint
    from graphsparse_cli.agent.gtrxl import empty_memory
    from graphsparse_cli.agent.plackett_luce import node_batch, ranks_from_keys
    from graphsparse_cli.agent.policy import Agent
    from graphsparse_cli.train.config import resolve
    from graphsparse_cli.train.env import PruneEnv
    from graphsparse_cli.train.imitation import frontier_keys
    from graphsparse_cli.train.loop import sim_config_of, train

    sets = ["agent.action=nodes", "run.timesteps=224", "run.density=moderate", "run.imitate_updates=6", "ppo.epochs=4"]
    cfg = resolve("tiny", sets=sets, rules="fair")
    log = train(cfg, tmp_path / "run", device="cpu", progress=False, processes=False).log
    assert (log["approx_kl"].to_numpy()[:6] == 0).all() and log["approx_kl"][6] > 0  # imitation, then PPO
    # On states of a world training never saw: minus the log-probability of the frontier
    # pruner's draws (the loss imitation minimises) under the untrained and the cloned head.
    env = PruneEnv(sim_config_of(cfg), cfg.agent)
    frame, _ = env.reset(seed=11)
    states = []
    while not env.episode.done and len(states) < 20:
        ids, feats = env.extra
        keys = frontier_keys(torch.from_numpy(feats), torch.from_numpy(ids != EMPTY))
        nxt = env.step(keys.double().numpy())[0]
        states.append((frame, (ids, feats), ranks_from_keys(keys, torch.from_numpy(env.feedback))))
        frame = nxt

    def nll(weights: str) -> float:
        agent = Agent(cfg.agent)
        load_weights(agent, read_checkpoint(tmp_path / "run" / weights), weights)
        total = 0.0
        with torch.no_grad():
            for fr, table, rank in states:
                memory, valid = empty_memory(1, cfg.agent, "cpu")
                scores, _, _ = agent.head.scores(agent, torch.from_numpy(fr[None]), memory, valid, node_batch([table]), False)
                total -= float(plackett_luce_log_prob(scores[0], rank))
        return total / len(states)

    before, after = nll("initial.pt"), nll("latest.pt")
    assert after < 0.96 * before  # measured: 191.0 -> 179.0
    with pytest.raises(ValueError, match="agent.action=nodes"):
        resolve("tiny", sets=["run.imitate_updates=2"], rules="fair")
    with pytest.raises(ValueError, match="run.imitate_teacher takes one of frontier, tips, tipsdest"):
        resolve("tiny", sets=["agent.action=nodes", "run.imitate_teacher=sticky"], rules="fair")


def test_per_patch_log_probs_sum_to_the_draw_s_and_patches_without_draws_give_0():
    torch.manual_seed(2)
    scores = torch.randn(3, 5, 4)
    scores[:, :, 3] = float("-inf")  # an empty slot in every patch
    shares = torch.tensor([[2, 0, 1, 3, 0]] * 3)
    rank = gumbel_top_k(scores, shares, torch.Generator().manual_seed(5))
    per_patch = plackett_luce_log_prob(scores, rank, per_patch=True)
    assert per_patch.shape == (3, 5) and (per_patch[:, [1, 4]] == 0).all() and (per_patch[:, [0, 2, 3]] < 0).all()
    torch.testing.assert_close(per_patch.sum(-1), plackett_luce_log_prob(scores, rank))


@pytest.mark.parametrize("ratio", ["joint", "patch"])
def test_both_node_ratios_train_and_a_bad_one_is_refused(tmp_path, ratio):
    from graphsparse_cli.train.config import ConfigError, resolve
    from graphsparse_cli.train.loop import train

    sets = ["agent.action=nodes", "run.timesteps=64", "run.density=moderate", "ppo.critic_only_updates=0",
            f"ppo.node_ratio={ratio}"]  # fmt: skip
    log = train(resolve("tiny", sets=sets, rules="fair"), tmp_path / "run", device="cpu", progress=False, processes=False).log
    assert log.height == 2 and (log["approx_kl"].to_numpy() > 0).all() and (log["clip_frac"].to_numpy() >= 0).all()
    with pytest.raises((ConfigError, ValueError), match="ppo.node_ratio takes one of patch, joint"):
        resolve("tiny", sets=["ppo.node_ratio=slot"], rules="fair")


def test_a_gmm_run_saved_before_node_ratio_resumes_and_a_node_run_must_keep_its_ratio(tmp_path):
    import json

    from graphsparse_cli.agent.checkpoint import CheckpointError
    from graphsparse_cli.train.config import resolve
    from graphsparse_cli.train.loop import LATEST, check_resume, train

    for action in ("gmm", "nodes"):
        sets = [f"agent.action={action}", "run.timesteps=32", "ppo.critic_only_updates=0"]
        run = tmp_path / action
        train(resolve("tiny", sets=sets, rules="fair"), run, device="cpu", progress=False, processes=False)
        saved = torch.load(run / LATEST, weights_only=False)
        config = json.loads(saved["config"])
        del config["ppo"]["node_ratio"]  # as saved before the field existed: read as joint
        saved["config"] = json.dumps(config)
        torch.save(saved, run / LATEST)
        if action == "gmm":
            check_resume(resolve("tiny", sets=sets, rules="fair"), run)  # the field does not apply
        else:
            with pytest.raises(CheckpointError, match="node_ratio"):
                check_resume(resolve("tiny", sets=sets, rules="fair"), run)
            check_resume(resolve("tiny", sets=[*sets, "ppo.node_ratio=joint"], rules="fair"), run)


def _node_agent_on_a_state(seed: int = 11):
    """An agent with the node head (scores that differ between nodes) and a real state six
    timesteps into a fair dense episode: (agent, env, frame [1, H, W, C], memory, valid,
    inputs, extras)."""
    from dataclasses import replace

    from graphsparse_cli.agent.gtrxl import empty_memory
    from graphsparse_cli.agent.policy import Agent
    from graphsparse_cli.config import PROFILES, make_sim_config
    from graphsparse_cli.train.config import PRESETS
    from graphsparse_cli.train.env import PruneEnv

    cfg = replace(PRESETS["tiny"].agent, action="nodes")
    torch.manual_seed(seed)
    agent = Agent(cfg)
    with torch.no_grad():
        agent.node_scorer.net[-1].weight.normal_(0, 1.0)
    env = PruneEnv(make_sim_config("dense", 30, rules=PROFILES["fair"]), cfg)
    frame, _ = env.reset(seed=4)
    for _ in range(6):  # into the episode, where the patches have nodes to delete
        frame = env.step(np.zeros(env.extra[0].shape))[0]
    memory, valid = empty_memory(1, cfg)
    extras = [env.extra]
    return agent, env, torch.from_numpy(frame[None]), memory, valid, agent.head.batch(extras, "cpu"), extras


def test_tempered_gumbel_keys_are_a_plackett_luce_draw_over_the_scores_divided_by_the_temperature():
    from graphsparse_cli.agent.plackett_luce import gumbel_keys

    scores = torch.randn(3, 6, 5, generator=torch.Generator().manual_seed(1))
    scores[:, :, 4] = float("-inf")
    shares = torch.tensor([[2, 0, 1, 3, 4, 1]] * 3)
    # the untempered keys are the formula's to the bit (runs at the default are unchanged)
    u = torch.rand(scores.shape, generator=torch.Generator().manual_seed(7), dtype=scores.dtype).clamp_(1e-20, 1.0)
    assert torch.equal(gumbel_keys(scores, torch.Generator().manual_seed(7)), scores - torch.log(-torch.log(u)))
    for t in (0.3, 2.0):
        keys = gumbel_keys(scores, torch.Generator().manual_seed(7), temperature=t)
        same_noise = gumbel_keys(scores / t, torch.Generator().manual_seed(7))  # scores / T + standard Gumbel
        torch.testing.assert_close(keys / t, same_noise)
        tempered = gumbel_top_k(keys, shares)  # the draw the keys make (greedy over the keys)
        assert torch.equal(tempered, gumbel_top_k(same_noise, shares))
    # T -> 0: the draw is the greedy one, the k best scores in order
    keys = gumbel_keys(scores, torch.Generator().manual_seed(7), temperature=1e-6)
    assert torch.equal(gumbel_top_k(keys, shares), gumbel_top_k(scores, shares))


def test_the_node_head_s_tempered_draw_is_scored_over_scores_divided_by_the_temperature():
    from graphsparse_cli.agent.heads.base import GREEDY, SAMPLE
    from graphsparse_cli.agent.plackett_luce import ranks_from_keys

    agent, env, fr, memory, valid, inputs, extras = _node_agent_on_a_state()
    head = agent.head
    with torch.no_grad():
        raw = head.scores(agent, fr, memory, valid, inputs, with_value=False)[0]
        greedy = head.decide(agent, fr, memory, valid, inputs, GREEDY, with_value=True)
        cold = head.decide(agent, fr, memory, valid, inputs, SAMPLE, with_value=True, temperature=1e-7)
    occupied = inputs[1]
    # T -> 0: the sampled keys order every patch as the greedy keys do
    order = lambda k: torch.argsort(k.masked_fill(~occupied, float("-inf")), dim=-1, descending=True, stable=True)  # noqa: E731
    first = occupied.sum(-1, keepdim=True) > torch.arange(occupied.shape[-1])  # the occupied ranks of each patch
    assert torch.equal(order(cold.action)[first], order(greedy.action)[first])
    for t in (0.3, 1.0, 3.0):
        with torch.no_grad():
            d = head.decide(agent, fr, memory, valid, inputs, SAMPLE, with_value=True, temperature=t)
        torch.testing.assert_close(d.scores, raw / t)  # the logits of the draw's distribution
        keys = head.env_actions(d, extras)[0]
        env_copy = env.get_state()
        env.step(keys)
        store = head.new_store(1, "cpu")
        recorded = head.record(store, 0, d, 0, inputs, env.feedback)
        rank = ranks_from_keys(d.action[0], torch.from_numpy(env.feedback))
        assert (rank != NOT_DRAWN).any()
        torch.testing.assert_close(recorded, plackett_luce_log_prob(raw[0] / t, rank))
        with torch.no_grad():
            same = head.evaluate(agent, fr, memory, valid, store.batch(torch.arange(1)), per_part=True, temperature=t)
            other = head.evaluate(agent, fr, memory, valid, store.batch(torch.arange(1)), per_part=False, temperature=2 * t)
        torch.testing.assert_close(same.new_log_prob, same.old_log_prob, rtol=1e-5, atol=1e-4)  # PPO's first ratio is 1
        torch.testing.assert_close(other.new_log_prob, plackett_luce_log_prob(raw / (2 * t), rank[None]), rtol=1e-5, atol=1e-4)
        env.set_state(env_copy)


def test_the_gmm_head_samples_at_temperature_1_only():
    from graphsparse_cli.agent.gtrxl import empty_memory
    from graphsparse_cli.agent.heads.base import SAMPLE
    from graphsparse_cli.agent.policy import Agent
    from graphsparse_cli.train.config import PRESETS

    cfg = PRESETS["tiny"].agent
    agent = Agent(cfg)
    frames = torch.zeros(1, cfg.image_size, cfg.image_size, cfg.channels, dtype=torch.uint8)
    memory, valid = empty_memory(1, cfg)
    with pytest.raises(ValueError, match="the gmm head samples at temperature 1 only"):
        agent.head.decide(agent, frames, memory, valid, None, SAMPLE, temperature=0.5)
    with pytest.raises(ValueError, match="ppo.temperature needs agent.action=nodes"):
        agent.head.evaluate(agent, frames, memory, valid, (torch.zeros(1, cfg.action_dim), torch.zeros(1)), False, 0.5)
