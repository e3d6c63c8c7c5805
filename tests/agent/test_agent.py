"""The agent: shapes, memory, GMM scoring, the Gaussian policy, the action-head interface,
checkpoints (and the retired variants), the learned pruner."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from graphsparse_cli.agent import gmm
from graphsparse_cli.agent.checkpoint import CheckpointError, load_agent, model_checkpoint, read_checkpoint, save_atomic
from graphsparse_cli.agent.config import ACTIONS, AgentConfig
from graphsparse_cli.agent.gtrxl import biased_attention, empty_memory, roll_memory
from graphsparse_cli.agent.heads import HEADS, make_head
from graphsparse_cli.agent.heads.base import GREEDY, SAMPLE
from graphsparse_cli.agent.heads.gmm import GMMScores, check_finite, gaussian_entropy, gaussian_log_prob
from graphsparse_cli.agent.policy import Agent, parameter_count, squash
from graphsparse_cli.agent.pruner import LearnedPruner
from graphsparse_cli.agent.shipped import SHIPPED_LABEL
from graphsparse_cli.agent.tokenizer import patchify
from graphsparse_cli.config import PATCH_SIZE, PROFILES, RETIRED_IN, RetiredError, make_rules, make_sim_config
from graphsparse_cli.episode import run_episode
from graphsparse_cli.prune.base import Pruner, PruneView, patch_of
from graphsparse_cli.train.config import PRESETS

TINY = PRESETS["tiny"].agent


def frames(batch: int, seed: int = 0, channels: int = TINY.channels) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (batch, 250, 250, channels), dtype=torch.uint8, generator=g)


def decide(agent: Agent, x, memory, valid, how: str = SAMPLE, with_value: bool = True):
    """A decision of the GMM head (no extra observation)."""
    return agent.head.decide(agent, x, memory, valid, None, how, with_value=with_value)


def rescore(agent: Agent, x, memory, valid, decision):
    """The GMM head's re-scoring of ``decision``'s actions under the current weights (PPO's)."""
    return agent.head.evaluate(agent, x, memory, valid, (decision.action, decision.log_prob), per_part=False)


def test_the_actions_of_the_config_are_the_heads():
    """``AgentConfig.action`` validates against ACTIONS; ``Agent`` builds from HEADS: one list."""
    assert list(ACTIONS) == list(HEADS)
    for name, cls in HEADS.items():
        assert cls.name == name
        head = make_head(replace(TINY, action=name))
        assert isinstance(head, cls) and isinstance(Agent(replace(TINY, action=name)).head, cls)
    with pytest.raises(ValueError, match="agent.action takes one of gmm, nodes"):
        AgentConfig(action="pixels")


def test_shapes_through_every_stage_tiny():
    torch.manual_seed(0)
    agent = Agent(TINY)
    b, c = 3, TINY
    x = frames(b)
    patches = patchify(x, c.patch_size)
    assert patches.shape == (b, 100, 1 * 25 * 25)  # gray: one channel
    tokens = agent.tokenizer(x)
    assert tokens.shape == (b, 100, c.d_model)
    memory, valid = empty_memory(b, c)
    assert memory.shape == (b, c.layers, c.mem_len, c.d_model) and valid.shape == (b, c.mem_len) and not valid.any()
    h, entered = agent.encoder(tokens, memory, valid)
    assert h.shape == (b, 100, c.d_model) and entered.shape == (b, c.layers, 100, c.d_model)
    encoded, entered = agent.encode(x, memory, valid)
    assert encoded.shape == (b, 100, c.d_model) and entered.shape == (b, c.layers, 100, c.d_model)
    assert agent.features(encoded).shape == (b, 100 * c.d_comp)
    step = decide(agent, x, memory, valid)
    assert step.action.shape == (b, 5 * c.components)
    assert step.log_prob.shape == step.value.shape == (b,)
    ev = rescore(agent, x, memory, valid, step)
    assert ev.new_log_prob.shape == ev.entropy.shape == ev.value.shape == (b,) and ev.weights is None
    memory2, valid2 = roll_memory(memory, valid, step.entered)
    assert memory2.shape == memory.shape and valid2.all()


@pytest.mark.parametrize("seed", [0, 1])
def test_patch_order_matches_the_pruning_patches(seed):
    """A node's pruning patch (``patch_of``, on its rounded pixel) is the token that holds that
    pixel (``patchify``): token row * 10 + col holds y in [25 row, 25 row + 25), x likewise.
    Node positions include the patch edges (x.5 rounds up) and the far border."""
    rng = np.random.default_rng(seed)
    xy = np.concatenate([rng.uniform(0.0, 249.9, (40, 2)), [[24.5, 0.0], [24.49, 49.5], [249.7, 249.2], [0.0, 0.4]]])
    patches = patch_of(xy, PATCH_SIZE, 250 // PATCH_SIZE)
    for (x, y), patch in zip(xy, patches):
        frame = torch.zeros(1, 250, 250, 1, dtype=torch.uint8)
        frame[0, min(int(y + 0.5), 249), min(int(x + 0.5), 249)] = 255
        lit = patchify(frame, PATCH_SIZE)[0].sum(dim=1).nonzero().ravel().tolist()
        assert lit == [int(patch)], (x, y)
    assert patches[-4:].tolist() == [1, 20, 99, 0]  # 24.5 -> pixel 25 -> column 1; 49.5 -> row 2


def test_parameter_counts_of_the_presets():
    assert 100e6 < parameter_count(Agent(PRESETS["paper"].agent)) < 130e6  # ~117 M as Table II's architecture
    assert parameter_count(Agent(PRESETS["cpu"].agent)) < 2e6
    assert parameter_count(Agent(TINY)) < 1e5


def test_memory_carries_no_gradient_and_changes_the_output():
    torch.manual_seed(1)
    agent = Agent(TINY)
    x = frames(2)
    memory = torch.randn(2, TINY.layers, TINY.mem_len, TINY.d_model, requires_grad=True)
    valid = torch.ones(2, TINY.mem_len, dtype=torch.bool)
    step = decide(agent, x, memory, valid)
    (step.value.sum() + step.action.sum()).backward()
    assert memory.grad is None
    assert not step.entered.requires_grad
    # Valid memory is attended to; masked memory is not.
    empty, none_valid = empty_memory(2, TINY)
    with torch.no_grad():
        base = agent.get_value(x, empty, none_valid)
        masked = agent.get_value(x, memory.detach(), none_valid)
        seen = agent.get_value(x, memory.detach(), valid)
    assert torch.allclose(base, masked)
    assert not torch.allclose(base, seen)


def test_biased_attention_equals_the_mask_form_in_value_and_gradient():
    """The training forward's attention (lag bias in an extra key dimension) is the mask form's
    function: the same outputs and the same gradients for q, k, v and the bias, to float32."""
    gen = torch.Generator().manual_seed(3)
    b, h, t, keys, hd = 3, 2, 5, 9, 4
    q, k, v = (torch.randn(b, h, n, hd, generator=gen, requires_grad=True) for n in (t, keys, keys))
    bias = torch.randn(h, keys, generator=gen, requires_grad=True)
    blocked = torch.zeros(b, 1, 1, keys)
    blocked[0, ..., :3] = float("-inf")  # invalid memory slots of one row
    upstream = torch.randn(b, h, t, hd, generator=gen)

    def run(form):
        for x in (q, k, v, bias):
            x.grad = None
        if form == "mask":
            y = torch.nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=bias[None, :, None, :] + blocked)
        else:
            y = biased_attention(q, k, v, bias, blocked)
        y.backward(upstream)
        return y.detach(), [x.grad.clone() for x in (q, k, v, bias)]

    y_mask, g_mask = run("mask")
    y_ext, g_ext = run("extended")
    torch.testing.assert_close(y_ext, y_mask, rtol=1e-5, atol=1e-6)
    for a, e in zip(g_ext, g_mask):
        torch.testing.assert_close(a, e, rtol=1e-5, atol=1e-5)
    assert g_ext[3].abs().sum() > 0  # the bias learns
    assert torch.all(g_ext[1][0, :, :3] == 0)  # nothing flows into blocked keys


def test_the_training_forward_and_the_rollout_forward_agree():
    """The gradient path (biased_attention) and the no-grad path (mask) give the same action
    and value to float32 rounding, so the first PPO epoch's ratio starts at 1."""
    torch.manual_seed(0)
    cfg = PRESETS["tiny"].agent
    agent = Agent(cfg)
    with torch.no_grad():
        agent.actor[-1].weight.normal_(0, 0.1)
        for layer in agent.encoder.layers:
            layer.lag_bias.normal_()
    frames = torch.randint(0, 255, (2, cfg.image_size, cfg.image_size, cfg.channels), dtype=torch.uint8)
    memory, valid = empty_memory(2, cfg)
    memory.normal_()
    valid[1] = True
    with torch.no_grad():
        rollout = decide(agent, frames, memory, valid, GREEDY)
    train = rescore(agent, frames, memory, valid, rollout)
    assert train.value.requires_grad  # the gradient path
    torch.testing.assert_close(train.value.detach(), rollout.value, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(train.new_log_prob.detach(), rollout.log_prob, rtol=1e-5, atol=1e-4)
    assert torch.equal(train.old_log_prob, rollout.log_prob)


def test_roll_memory_keeps_the_last_mem_len_states():
    mem, valid = empty_memory(1, TINY)
    a = torch.full((1, TINY.layers, 100, TINY.d_model), 1.0)
    b = torch.full((1, TINY.layers, 100, TINY.d_model), 2.0)
    mem, valid = roll_memory(*roll_memory(mem, valid, a), b)
    assert valid.all() and torch.all(mem == 2.0)  # mem_len 100 = exactly the previous timestep


def test_deactivated_components_contribute_nothing():
    """A component with w < lambda_w is off (mixture logit -1e10): added right on top of active
    mass it leaves every score as it was; switched on, it changes them."""
    rng = np.random.default_rng(3)
    active = np.column_stack([rng.uniform(0.2, 0.8, (3, 2)), np.full((3, 2), -2.0), np.full(3, 0.9)])
    off = active[:2].copy()
    off[:, gmm.MU] += 0.01
    off[:, gmm.WEIGHT] = 0.3  # < 0.5: deactivated
    xy = rng.uniform(0, 250, size=(500, 2))
    without = gmm.authors_scores(active.ravel(), xy, 250, 0.5)
    with_off = gmm.authors_scores(np.concatenate([active, off]).ravel(), xy, 250, 0.5)
    assert (without > 0).all()
    np.testing.assert_allclose(with_off, without, rtol=1e-6, atol=0)
    on = off.copy()
    on[:, gmm.WEIGHT] = 0.9
    assert np.max(np.abs(gmm.authors_scores(np.concatenate([active, on]).ravel(), xy, 250, 0.5) - without) / without) > 0.1


class EqualScores(Pruner):
    """Every node the same score: the patch rule's tie order alone decides."""

    name = "equal"

    def retention_scores(self, view: PruneView) -> np.ndarray:
        return np.zeros(len(view.node_ids))


@pytest.mark.parametrize("profile", ["paper", "fair", "clean"])
def test_the_untrained_authors_policy_prunes_by_the_tie_order(tmp_path, profile):
    """Every component starts off, so every node scores the same: the untrained policy prunes
    exactly as a pruner of equal scores does, under each profile's count and tie order (K = 32:
    w starts at sigmoid(log(1/K) + 2), below 0.5 only from K = 8 on)."""
    torch.manual_seed(7)
    cfg = replace(PRESETS["tiny"], agent=replace(TINY, components=32))
    save_atomic(model_checkpoint(Agent(cfg.agent), cfg.to_json(), {"update": 0}), tmp_path / "m.pt")
    sim = make_sim_config("dense", moves=12, rules=make_rules(profile))
    learned = run_episode(sim, LearnedPruner(str(tmp_path / "m.pt")), 31).row
    equal = run_episode(sim, EqualScores(), 31).row
    assert learned["nodes_pruned"] > 0
    keys = ("coverage_pct", "nodes_end", "nodes_pruned", "budget_sum")
    assert [learned[k] for k in keys] == [equal[k] for k in keys]


def test_the_authors_gmm_with_every_component_off_scores_all_nodes_equal():
    rng = np.random.default_rng(3)
    action = squash(torch.from_numpy(rng.normal(size=32 * 5))).numpy()
    action.reshape(-1, 5)[:, gmm.WEIGHT] = rng.uniform(-0.5, 0.499, 32)  # all below lambda_w
    scores = gmm.authors_scores(action, rng.uniform(0, 250, (500, 2)), 250, 0.5)
    assert len(np.unique(scores)) == 1 and scores[0] > 0
    action.reshape(-1, 5)[7, gmm.WEIGHT] = 0.8  # one on: a peak at its mean, zeros far away
    action.reshape(-1, 5)[7, gmm.SIGMA] = -4.0
    mean = action.reshape(-1, 5)[7, gmm.MU] * 250
    scores = gmm.authors_scores(action, np.array([mean, mean + 5.0, [mean[0] + 200.0, mean[1]]]), 250, 0.5)
    assert scores[0] > scores[1] > 0.0 and scores[2] == 0.0  # float32 underflow: a tie at 0


def test_authors_scores_against_torch_mixture():
    """The float32 density equals torch's MixtureSameFamily exp(log_prob), as the authors build it."""
    rng = np.random.default_rng(8)
    action = squash(torch.from_numpy(rng.normal(size=8 * 5) + np.tile([0, 0, 0, 0, 1.0], 8))).numpy()
    p = torch.from_numpy(action.reshape(-1, 5)).float()
    w = p[:, gmm.WEIGHT]
    log_std = torch.where((w < 0.5)[:, None], torch.tensor(13.0), p[:, gmm.SIGMA])
    mix = torch.distributions.MixtureSameFamily(
        torch.distributions.Categorical(logits=torch.where(w < 0.5, torch.tensor(-1e10), w)),
        torch.distributions.MultivariateNormal(p[:, gmm.MU], scale_tril=torch.diag_embed(log_std.exp())),
    )
    xy = rng.uniform(0, 250, (200, 2))
    want = mix.log_prob(torch.from_numpy(xy / 250).float()).exp().double().numpy()
    np.testing.assert_allclose(gmm.authors_scores(action, xy, 250, 0.5), want, rtol=2e-5, atol=1e-30)


def test_the_authors_initial_action_is_all_off_on_a_4_by_8_grid():
    torch.manual_seed(0)
    agent = Agent(PRESETS["cpu"].agent)
    assert torch.count_nonzero(agent.actor[-1].weight) == 0
    memory, valid = empty_memory(2, agent.cfg)
    with torch.no_grad():
        mean = decide(agent, frames(2, channels=1), memory, valid, GREEDY, with_value=False).action
    p = mean[0].double().numpy().reshape(-1, 5)
    assert torch.equal(mean[0], mean[1])  # zero output weights: the same action for every state
    np.testing.assert_allclose(p[:, gmm.WEIGHT], 1 / (1 + math.exp(-(math.log(1 / 32) + 2))), rtol=1e-6)
    cols, rows = np.floor(p[:, 0] * 8), np.floor(p[:, 1] * 4)
    assert sorted(zip(rows, cols)) == [(r, c) for r in range(4) for c in range(8)]  # one mean per cell
    np.testing.assert_allclose(np.exp(p[:, gmm.SIGMA]).mean(), 0.1875, rtol=0.1)
    assert math.isclose(float(agent.log_std[0]), -1.0)


def test_non_finite_action_is_an_error_and_the_scorer_clips_into_the_action_space():
    action = np.zeros(10)
    action[3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        gmm.authors_scores(action, np.zeros((1, 2)), 250, 0.5)
    with pytest.raises(ValueError, match="non-finite"):
        GMMScores(2, 0.5).set_action(action, None)
    with pytest.raises(ValueError, match="non-finite"):
        check_finite(torch.from_numpy(action))
    big = np.random.default_rng(0).normal(size=10) * 10.0
    scorer = GMMScores(2, 0.5)
    scorer.set_action(big, None)
    low, high = gmm.action_bounds(2)
    assert low.shape == (10,) and np.array_equal(scorer.action, np.clip(big, low, high))
    assert not np.array_equal(big, scorer.action)


def test_log_prob_and_entropy_match_torch_normal():
    torch.manual_seed(5)
    mean = torch.randn(6, 20)
    log_std = torch.randn(20) * 0.3
    action = mean + torch.randn(6, 20)
    ref = torch.distributions.Normal(mean, log_std.exp())
    torch.testing.assert_close(gaussian_log_prob(action, mean, log_std), ref.log_prob(action).sum(-1))
    torch.testing.assert_close(gaussian_entropy(log_std, 6), ref.entropy().sum(-1))


def test_sampled_and_rescored_log_probs_agree():
    torch.manual_seed(6)
    agent = Agent(TINY)
    x = frames(4)
    memory, valid = empty_memory(4, TINY)
    with torch.no_grad():
        s = decide(agent, x, memory, valid, SAMPLE)
        r = rescore(agent, x, memory, valid, s)
        d = decide(agent, x, memory, valid, GREEDY)
    torch.testing.assert_close(s.log_prob, r.new_log_prob)
    torch.testing.assert_close(r.entropy, gaussian_entropy(agent.log_std, 4))
    assert torch.all(d.log_prob > s.log_prob)  # the mean is the mode


def test_the_evaluation_decision_is_the_greedy_one_without_the_critic():
    """The learned pruner's decision (greedy, no critic, inference mode) is the rollout's greedy
    decision: the same action and memory entries."""
    torch.manual_seed(8)
    agent = Agent(TINY)
    x = frames(2)
    memory, valid = empty_memory(2, TINY)
    with torch.inference_mode():
        plain = decide(agent, x, memory, valid, GREEDY, with_value=False)
    with torch.no_grad():
        d = decide(agent, x, memory, valid, GREEDY, with_value=True)
    assert plain.value is None and d.value.shape == (2,)
    assert torch.equal(plain.action, d.action) and torch.equal(plain.entered, d.entered)
    assert torch.equal(d.action, agent.mean_action(agent.features(agent.encode(x, memory, valid)[0])))


def _save_tiny(path, seed=7):
    torch.manual_seed(seed)
    agent = Agent(TINY)
    save_atomic(model_checkpoint(agent, PRESETS["tiny"].to_json(), {"update": 0}), path)
    return agent


def test_checkpoint_round_trip_gives_identical_actions(tmp_path):
    agent = _save_tiny(tmp_path / "m.pt")
    loaded, _ = load_agent(tmp_path / "m.pt")
    x = frames(2)
    memory, valid = empty_memory(2, TINY)
    agent.eval()
    with torch.no_grad():
        a = decide(agent, x, memory, valid, GREEDY)
        b = decide(loaded, x, memory, valid, GREEDY)
    assert torch.equal(a.action, b.action) and torch.equal(a.value, b.value)


def test_bad_checkpoints_are_reported(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        read_checkpoint(tmp_path / "none.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not readable"):
        read_checkpoint(tmp_path / "junk.pt")
    torch.save({"weights": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a graphsparse checkpoint"):
        read_checkpoint(tmp_path / "other.pt")
    # Weights of the tiny agent under the cpu preset's architecture.
    agent = Agent(TINY)
    save_atomic(model_checkpoint(agent, PRESETS["cpu"].to_json(), {}), tmp_path / "mismatch.pt")
    with pytest.raises(CheckpointError, match="does not match the agent architecture"):
        load_agent(tmp_path / "mismatch.pt")


@pytest.mark.parametrize(
    "retired, names",
    [
        ({"actor": "v1"}, "the v1 actor"),
        ({"state": "rgb"}, "the RGB state"),
        ({"actor": "v1", "state": "rgb", "sigma_min": 0.01, "sigma_max": 0.5}, "the v1 actor and the RGB state"),
        ({"actor": None, "state": None}, "the v1 actor and the RGB state"),  # saved before the fields existed: both
    ],
)
def test_a_checkpoint_of_a_retired_variant_is_one_line_naming_the_last_release_to_read_it(tmp_path, retired, names):
    config = PRESETS["tiny"].to_dict()
    assert (config["agent"]["actor"], config["agent"]["state"]) == ("authors", "gray")  # what this release writes
    assert AgentConfig.from_dict(config["agent"]) == TINY
    for key, value in retired.items():
        if value is None:
            del config["agent"][key]
        else:
            config["agent"][key] = value
    with pytest.raises(RetiredError, match=names):
        AgentConfig.from_dict(config["agent"])
    path = tmp_path / "old.pt"
    save_atomic(model_checkpoint(Agent(TINY), json.dumps(config), {"update": 0}), path)
    assert RETIRED_IN == "0.1.0"
    for load in (read_checkpoint, load_agent, LearnedPruner):
        with pytest.raises(CheckpointError) as err:
            load(path)
        assert str(err.value) == f"checkpoint {path} holds {names}, which graphsparse 0.1.0 is the last release to read"


def test_the_clean_rules_default_to_the_paper_checkpoint_and_flag_its_rows():
    """``clean`` has no shipped checkpoint of its own: it loads ``paper``'s, whose rows under
    ``clean`` are flagged as run under other rules."""
    from graphsparse_cli.agent.shipped import SHIPPED_CHECKPOINT

    pruner = LearnedPruner(rules=PROFILES["clean"])
    assert pruner.checkpoint == SHIPPED_LABEL == "shipped:learned-dense-paper-authors-cpu.pt"
    assert pruner.trained_rules == PROFILES["paper"]
    paper, _ = load_agent(SHIPPED_CHECKPOINT)
    assert all(torch.equal(v, paper.state_dict()[k]) for k, v in pruner.agent.state_dict().items())
    row = run_episode(make_sim_config("dense", 12, rules=PROFILES["clean"]), pruner, 3).row
    assert (row["checkpoint"], row["checkpoint_rules"], row["rules_mismatch"]) == (SHIPPED_LABEL, "paper", True)
    own = run_episode(make_sim_config("dense", 12, rules=PROFILES["paper"]), LearnedPruner(rules=PROFILES["paper"]), 3).row
    assert (own["checkpoint"], own["checkpoint_rules"], own["rules_mismatch"]) == (SHIPPED_LABEL, "paper", False)


@pytest.mark.parametrize("how", [GREEDY, SAMPLE])
@pytest.mark.parametrize("action", list(HEADS))
def test_a_recorded_decision_rescores_to_the_log_prob_record_returned(action, how):
    """The whole head interface on real states: decide, env_actions, the environment prunes and
    reports its feedback, record; evaluate then re-scores the stored actions of the same
    states under the same weights and gives what record returned (PPO's first ratio is 1),
    for the joint ratio and, where the head has parts, per part."""
    from graphsparse_cli.train.env import PruneEnv

    cfg = replace(TINY, action=action)
    torch.manual_seed(11)
    agent = Agent(cfg)
    if action == "nodes":
        with torch.no_grad():
            agent.node_scorer.net[-1].weight.normal_(0, 1.0)  # scores that differ between nodes
    head = agent.head
    env = PruneEnv(make_sim_config("dense", 30, rules=PROFILES["fair"]), cfg)
    frame, _ = env.reset(seed=4)
    memory, valid = empty_memory(1, cfg)
    steps = 6
    store = head.new_store(steps, "cpu")
    seen, recorded, pruned = [], [], 0
    for k in range(steps):
        fr = torch.from_numpy(frame[None])
        extras = [env.extra]
        inputs = head.batch(extras, "cpu")
        with torch.no_grad():
            decision = head.decide(agent, fr, memory, valid, inputs, how, with_value=True)
        seen.append((fr, memory, valid))
        frame, _, terminated, truncated, info = env.step(head.env_actions(decision, extras)[0])
        recorded.append(head.record(store, k, decision, 0, inputs, env.feedback))
        memory, valid = roll_memory(memory, valid, decision.entered)
        pruned += info["pruned"]
        assert not (terminated or truncated)
    assert pruned > 0
    fr, mem, val = (torch.cat(x) for x in zip(*seen))
    want = torch.stack(recorded)
    with torch.no_grad():
        joint = head.evaluate(agent, fr, mem, val, store.batch(torch.arange(steps)), per_part=False)
        parts = head.evaluate(agent, fr, mem, val, store.batch(torch.arange(steps)), per_part=True)
    assert joint.weights is None and joint.new_log_prob.shape == (steps,)
    torch.testing.assert_close(joint.old_log_prob, want, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(joint.new_log_prob, want, rtol=1e-5, atol=1e-4)
    if action == "nodes":
        assert parts.weights.shape == parts.new_log_prob.shape == (steps, cfg.tokens) and parts.weights.sum() > 0
        torch.testing.assert_close(parts.new_log_prob, parts.old_log_prob, rtol=1e-5, atol=1e-4)
        torch.testing.assert_close(parts.old_log_prob.sum(-1), want, rtol=1e-6, atol=1e-5)
        assert (parts.new_log_prob[parts.weights == 0] == 0).all()  # a patch that deleted nothing has no ratio
    else:
        assert parts.weights is None  # the GMM action has no parts
        torch.testing.assert_close(parts.new_log_prob, joint.new_log_prob)


SIM = make_sim_config("dense", moves=12)


def test_learned_pruner_is_deterministic_and_resets_its_memory(tmp_path):
    _save_tiny(tmp_path / "m.pt")
    pruner = LearnedPruner(str(tmp_path / "m.pt"))
    first = run_episode(SIM, pruner, 21).row
    run_episode(SIM, pruner, 22)  # memory of another episode must not leak into the next
    again = run_episode(SIM, pruner, 21).row
    fresh = run_episode(SIM, LearnedPruner(str(tmp_path / "m.pt")), 21).row
    keys = ("coverage_pct", "nodes_end", "nodes_pruned", "moves")
    assert [first[k] for k in keys] == [again[k] for k in keys] == [fresh[k] for k in keys]
    assert first["nodes_pruned"] > 0 and first["checkpoint"] == str(tmp_path / "m.pt")
    assert pruner.valid.any()  # memory filled during the episode
    pruner.reset(0)
    assert not pruner.valid.any()


def test_nan_actor_raises_instead_of_pruning(tmp_path):
    agent = _save_tiny(tmp_path / "m.pt")
    with torch.no_grad():
        agent.actor[-1].bias[0] = float("nan")
    save_atomic(model_checkpoint(agent, PRESETS["tiny"].to_json(), {}), tmp_path / "nan.pt")
    with pytest.raises(ValueError, match="non-finite GMM parameters"):
        run_episode(SIM, LearnedPruner(str(tmp_path / "nan.pt")), 21)


@pytest.mark.parametrize("seed", range(4))
def test_authors_scores_equal_the_full_mixture_to_the_bit(seed):
    """Evaluating only the components that are on (or, with all off, one node) gives exactly
    the full computation over every component: with 0, some and all components on."""
    from naive import authors_scores_full

    rng = np.random.default_rng(seed)
    for on_count in (0, 1, 5, 32):
        action = np.zeros((32, 5))
        action[:, gmm.MU] = rng.uniform(0, 1, (32, 2))
        action[:, gmm.SIGMA] = rng.uniform(-4, -0.5, (32, 2))
        action[:, gmm.WEIGHT] = rng.uniform(0, 0.499, 32)
        action[rng.choice(32, on_count, replace=False), gmm.WEIGHT] = rng.uniform(0.5, 1, on_count)
        for n in (0, 1, 300):
            xy = rng.uniform(0, 250, (n, 2))
            want = authors_scores_full(action.ravel(), xy, 250, 0.5)
            assert np.array_equal(gmm.authors_scores(action.ravel(), xy, 250, 0.5), want), (on_count, n)


def test_all_off_scores_are_one_constant_whatever_the_means_and_stds():
    """With every component off the full mixture gives every node :func:`all_off_score`, for
    means and stds anywhere in the action space (clipped bounds) and nodes anywhere on the map."""
    from naive import authors_scores_full

    rng = np.random.default_rng(5)
    low, high = gmm.action_bounds(32)
    xy = np.concatenate([rng.uniform(0, 250, (400, 2)), [[0, 0], [249.9, 249.9], [0, 249.9]]])
    for _ in range(20):
        action = rng.uniform(low, high).reshape(32, 5)
        action[:, gmm.WEIGHT] = rng.uniform(low[gmm.WEIGHT], 0.5, 32) * rng.uniform(0, 1)
        for corner in (low, high):  # the extreme means and stds too
            extreme = action.copy()
            extreme[:, :4] = corner.reshape(32, 5)[:, :4]
            want = authors_scores_full(extreme.ravel(), xy, 250, 0.5)
            assert np.all(want == gmm.all_off_score(32))
        assert np.array_equal(gmm.authors_scores(action.ravel(), xy, 250, 0.5), authors_scores_full(action.ravel(), xy, 250, 0.5))


@pytest.mark.parametrize("action", ["gmm", "nodes"])
def test_the_traced_encoder_gives_the_eager_values_and_keeps_the_state_dict(action):
    torch.manual_seed(3)
    agent = Agent(replace(TINY, action=action)).eval()
    keys = set(agent.state_dict())
    x = frames(1, channels=1)
    memory, valid = empty_memory(1, agent.cfg)
    memory, valid = torch.randn_like(memory), valid | (torch.rand(valid.shape) < 0.5)
    with torch.inference_mode():
        eager = agent.encode(x, memory, valid)
        agent.trace_encoder()
        traced = agent.encode(x, memory, valid)
        assert agent.__dict__.get("_traced") is not None
    assert all(torch.equal(a, b) for a, b in zip(eager, traced))
    assert set(agent.state_dict()) == keys
