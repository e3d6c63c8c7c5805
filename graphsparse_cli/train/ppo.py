"""One PPO update (clipped surrogate, optional clipped value loss, entropy bonus), CleanRL-style."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from graphsparse_cli.agent.heads.base import RolloutStore
from graphsparse_cli.agent.policy import Agent
from graphsparse_cli.train.buffer import Batch
from graphsparse_cli.train.config import PPOConfig


@dataclass
class UpdateStats:
    policy_loss: float
    value_loss: float
    entropy: float
    approx_kl: float
    clip_frac: float
    explained_variance: float
    epochs_run: int


def explained_variance(pred: torch.Tensor, target: torch.Tensor) -> float:
    var = float(target.var())
    return float("nan") if var == 0 else 1.0 - float((target - pred).var()) / var


def surrogate_loss(
    agent: Agent, mb: Batch, stored: object, cfg: PPOConfig, critic_only: bool = False
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(total loss, policy loss, value loss, entropy, approx KL, clip fraction) on a minibatch
    whose stored actions are ``stored`` (the head's :meth:`~graphsparse_cli.agent.heads.base.RolloutStore.batch`);
    ``critic_only``: the total loss is the value term alone (the authors' warm-up). A head with
    parts (the node head under ``cfg.node_ratio = patch``) has one ratio per part that acted,
    each clipped on its own with the state's advantage; the losses, KL and clip fraction are
    then means over those parts. The stored actions are re-scored at ``cfg.temperature``, the
    temperature they were drawn at."""
    ev = agent.head.evaluate(
        agent, mb.frames, mb.memory, mb.valid, stored, per_part=cfg.node_ratio == "patch", temperature=cfg.temperature
    )
    new_log_prob, old_log_prob, value, entropy_all, counts = ev.new_log_prob, ev.old_log_prob, ev.value, ev.entropy, ev.weights
    log_ratio = new_log_prob - old_log_prob
    ratio = log_ratio.exp()
    adv = mb.advantages
    if cfg.norm_adv and adv.numel() > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    if counts is not None:
        adv = adv[:, None]

    def mean(x: torch.Tensor) -> torch.Tensor:
        return x.mean() if counts is None else (x * counts).sum() / counts.sum().clamp(min=1.0)

    with torch.no_grad():
        approx_kl = mean((ratio - 1) - log_ratio)
        clip_frac = mean(((ratio - 1.0).abs() > cfg.clip_coef).float())
    pg_loss = mean(torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1 - cfg.clip_coef, 1 + cfg.clip_coef)))
    if cfg.clip_vloss:
        v_clipped = mb.values + torch.clamp(value - mb.values, -cfg.clip_coef, cfg.clip_coef)
        v_loss = 0.5 * torch.max((value - mb.returns) ** 2, (v_clipped - mb.returns) ** 2).mean()
    else:
        v_loss = 0.5 * ((value - mb.returns) ** 2).mean()
    entropy = entropy_all.mean()
    loss = cfg.vf_coef * v_loss if critic_only else pg_loss - cfg.ent_coef * entropy + cfg.vf_coef * v_loss
    return loss, pg_loss, v_loss, entropy, approx_kl, clip_frac


def minibatches(size: int, mb_size: int, device: torch.device) -> Iterator[torch.Tensor]:
    """One epoch's shuffled minibatch indices over ``size`` samples (one ``randperm`` per epoch)."""
    order = torch.randperm(size, device=device)
    for start in range(0, size, mb_size):
        yield order[start : start + mb_size]


def descend(agent: Agent, optimizer: torch.optim.Optimizer, loss: torch.Tensor, max_grad_norm: float) -> None:
    """One gradient step on ``loss``, the gradient's norm clipped to ``max_grad_norm``."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(agent.parameters(), max_grad_norm)
    optimizer.step()


def ppo_update(
    agent: Agent, optimizer: torch.optim.Optimizer, batch: Batch, store: RolloutStore, cfg: PPOConfig, critic_only: bool = False
) -> UpdateStats:
    """``cfg.epochs`` passes over ``batch`` in ``cfg.minibatches`` shuffled minibatches; stops
    after an epoch whose approximate KL exceeds ``cfg.target_kl``. ``critic_only``: only the
    value loss is minimised (the policy's weights get no gradient)."""
    size = batch.values.shape[0]
    mb_size = max(size // cfg.minibatches, 1)
    sums = np.zeros(6)
    count = 0
    epochs = 0
    for _ in range(cfg.epochs):
        epochs += 1
        kls = []
        for idx in minibatches(size, mb_size, batch.values.device):
            mb = Batch(*(x[idx] for x in batch))
            loss, pg, vl, ent, kl, cf = surrogate_loss(agent, mb, store.batch(mb.index), cfg, critic_only)
            descend(agent, optimizer, loss, cfg.max_grad_norm)
            sums += [float(x.detach()) for x in (pg, vl, ent, kl, cf)] + [0.0]
            kls.append(float(kl))
            count += 1
        if cfg.target_kl is not None and np.mean(kls) > cfg.target_kl:
            break
    m = sums / max(count, 1)
    return UpdateStats(m[0], m[1], m[2], m[3], m[4], explained_variance(batch.values, batch.returns), epochs)


def imitation_update(
    agent: Agent, optimizer: torch.optim.Optimizer, batch: Batch, store: RolloutStore, cfg: PPOConfig
) -> UpdateStats:
    """Behaviour cloning (``run.imitate_updates``, the node head): ``cfg.epochs`` passes in
    ``cfg.minibatches`` shuffled minibatches minimising minus the Plackett-Luce log-probability
    of the expert's draws (reported as the policy loss) plus ``cfg.vf_coef`` x the value loss
    on the rollout's returns. No clipping, no KL stop: the draws are the expert's, not the
    policy's."""
    size = batch.values.shape[0]
    mb_size = max(size // cfg.minibatches, 1)
    sums = np.zeros(2)
    count = 0
    for _ in range(cfg.epochs):
        for idx in minibatches(size, mb_size, batch.values.device):
            mb = Batch(*(x[idx] for x in batch))
            nll, value = agent.head.imitation_loss(agent, mb.frames, mb.memory, mb.valid, store.batch(mb.index))
            v_loss = 0.5 * ((value - mb.returns) ** 2).mean()
            descend(agent, optimizer, nll + cfg.vf_coef * v_loss, cfg.max_grad_norm)
            sums += [float(nll.detach()), float(v_loss.detach())]
            count += 1
    m = sums / max(count, 1)
    return UpdateStats(m[0], m[1], 0.0, 0.0, 0.0, explained_variance(batch.values, batch.returns), cfg.epochs)


def fit_value(
    agent: Agent,
    optimizer: torch.optim.Optimizer,
    frames: torch.Tensor,
    memory: torch.Tensor,
    valid: torch.Tensor,
    returns: torch.Tensor,
    epochs: int,
    minibatch: int,
    max_grad_norm: float,
) -> float:
    """Critic-only regression of states (as in :class:`Batch`) onto ``returns`` [B] (the
    warm-up); returns the last epoch's mean loss."""
    size = returns.shape[0]
    loss_sum = 0.0
    for _ in range(epochs):
        losses = []
        for idx in minibatches(size, minibatch, returns.device):
            loss = 0.5 * ((agent.get_value(frames[idx], memory[idx], valid[idx]) - returns[idx]) ** 2).mean()
            descend(agent, optimizer, loss, max_grad_norm)
            losses.append(float(loss.detach()))
        loss_sum = float(np.mean(losses)) if losses else 0.0
    return loss_sum
