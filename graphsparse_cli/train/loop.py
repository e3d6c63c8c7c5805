"""The training loop: warm-up, rollouts, GAE, PPO updates, validation, checkpoints, log.

Readable top to bottom in :func:`train`. One *update* is the unit of work: a rollout of
``ppo.update_timesteps`` timesteps over ``run.envs`` environments and the PPO epochs on it.
After every ``run.checkpoint_every`` updates (and the warm-up) the whole state goes to
``latest.pt`` atomically: weights, optimizer, update count, torch and world-seed RNG states, every
environment's episode in flight, the GTrXL memory and the running episode returns. A run killed
at any point loses at most the update in flight; ``resume=True`` continues from ``latest.pt`` and
produces the same rows as a run that was never stopped.

Rewards (docs/rules.md §6): with ``ppo.reward_norm = welford`` (the default, the authors'
trainer) every reward passes through an online normalisation (:mod:`.welford`, its state saved
with the run) before the critic and GAE see it; the first ``ppo.critic_only_updates`` updates
(Table II's warm-up of 15, which the authors count in PPO iterations) train the critic alone;
the learning rate falls linearly to ``ppo.lr_end_frac`` (half) of its start.

PPO's objective mended (issue 31, our rules; each off by default, and off in runs saved before
it existed): ``run.reward = potential`` pays the coverage gained as a potential difference
(:class:`~graphsparse_cli.train.reward.PotentialReward`: no per-timestep constant, no terminal
bonus; Welford only scales it, it does not centre it). ``ppo.advantage = teacher`` replaces
GAE's advantages by the episode's return less the teacher pruner's (``run.imitate_teacher``)
on the same world under the same reward, the same for every timestep of the episode; the
teacher's episodes run in the environments' workers after each rollout, once per world (a
cache by world seed, rebuilt after a resume, where it gives the same numbers); the timesteps of
an episode the rollout's end cuts are left out of that update (``kept_frac`` in the log), and
the log's ``teacher_gap`` is the mean return gap of the episodes that ended in the rollout.
``ppo.temperature`` tempers the node head's rollout draws (scores + T x Gumbel, scored over
scores / T). Details: :class:`~graphsparse_cli.train.config.PPOConfig`.

The earlier warm-up of this project (``ppo.warmup_episodes``, 0 = off by default; runs saved
before the authors' rules carry 15): before the first update the initial policy plays that
many complete episodes. The standard deviation of their
discounted returns becomes the *reward scale*: every reward the critic and GAE see afterwards is
divided by it (a constant, saved with the run), so value targets are O(1) instead of O(100) (the
terminal bonus 240 (e^C - 1)). The critic's output bias starts at their mean scaled return and
the critic alone is fitted to them (``ppo.warmup_value_epochs`` passes), so the first advantages
are measured against a critic that already knows the returns instead of a random one. Without
this a critic trained at lr 1e-4 needs on the order of a hundred updates just to reach the
returns' mean (measured: explained variance ~0 after 5 updates). Advantages are normalised per
minibatch anyway, so the constant does not change the policy gradient's direction. The warm-up's
timesteps do not count toward ``run.timesteps``; the policy is not updated by them.

The node head's imitation warm start (``run.imitate_updates``, 0 = off; issue 18, our rule):
in the first updates the teacher pruner acts (``run.imitate_teacher``: ``frontier``, ``tips`` or ``tipsdest``;
its choice handed to the environments as keys, :func:`~graphsparse_cli.train.imitation.teacher_keys`)
and the update is behaviour cloning of its draws with the critic fitted to the rollout's returns
(:func:`~graphsparse_cli.train.ppo.imitation_update`); PPO takes over from there. These updates
count toward ``run.timesteps`` and toward ``ppo.critic_only_updates`` (the critic learns during
them), and validation plays the learner's own greedy draws throughout, so the curve shows how
close the clone gets to its teacher.

Validation: every ``run.eval_every`` updates the mean action (no noise) plays
``run.eval_episodes`` episodes on the held-out worlds ``VALIDATION_SEED_BASE + i``; the best
mean coverage so far is kept as ``best.pt`` (weights only).

Files in the run folder: ``config.json`` (resolved config), ``initial.pt`` (the untrained
policy's weights, or those of ``run.init_from``, written once at the start: the paper notes the untrained model already
explores well, and its rows go beside the trained one's), ``latest.pt``, ``best.pt``,
``train_log.parquet`` (one row per update), ``learning_curve.png``.
"""

from __future__ import annotations

import math
import os
import signal
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Callable

import numpy as np
import polars as pl
import torch
from tqdm import tqdm

from graphsparse_cli import __version__
from graphsparse_cli.agent.checkpoint import (
    CheckpointError,
    agent_config_of,
    load_weights,
    model_checkpoint,
    read_checkpoint,
    save_atomic,
)
from graphsparse_cli.agent.gtrxl import empty_memory
from graphsparse_cli.agent.policy import Agent
from graphsparse_cli.config import VALIDATION_SEED_BASE, SimConfig, make_sim_config
from graphsparse_cli.train.buffer import RolloutBuffer
from graphsparse_cli.train.config import TrainConfig
from graphsparse_cli.train.env import VecEnv
from graphsparse_cli.train.gae import episode_advantages
from graphsparse_cli.train.imitation import teacher_keys
from graphsparse_cli.train.ppo import UpdateStats, imitation_update, ppo_update
from graphsparse_cli.train.reward import TrainingReward
from graphsparse_cli.train.rollout import Actors, WorldSeeds, collect, play_episodes, unzip_observations, warm_up_critic
from graphsparse_cli.train.tensorboard import ScalarLog
from graphsparse_cli.train.welford import Welford

INITIAL = "initial.pt"
LATEST = "latest.pt"
BEST = "best.pt"
CONFIG = "config.json"
LOG = "train_log.parquet"
CURVE = "learning_curve.png"
RECENT = 20  # episodes behind the "recent coverage" figures

LOG_SCHEMA = {
    "update": pl.Int64, "timesteps": pl.Int64, "wall_s": pl.Float64, "sps": pl.Float64, "learning_rate": pl.Float64,
    "policy_loss": pl.Float64, "value_loss": pl.Float64, "entropy": pl.Float64, "approx_kl": pl.Float64,
    "clip_frac": pl.Float64, "explained_variance": pl.Float64, "epochs_run": pl.Int64,
    "episodes": pl.Int64, "ep_coverage_pct": pl.Float64, "ep_return": pl.Float64, "val_coverage_pct": pl.Float64,
    "teacher_gap": pl.Float64, "kept_frac": pl.Float64,
}  # fmt: skip


def resolve_device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda was asked for but torch sees no CUDA device; accepted here: auto, cpu")
    return torch.device(device)


def sim_config_of(cfg: TrainConfig) -> SimConfig:
    return make_sim_config(cfg.run.density.value, cfg.run.moves, rules=cfg.sim)


def reward_of(cfg: TrainConfig) -> TrainingReward:
    return cfg.run.make_reward()


def teacher_gaps(
    envs: VecEnv, teacher: str, ended: list[list[tuple[int, float]]], cache: dict[int, float]
) -> list[list[float]]:
    """Per environment, each ended episode's return less the teacher pruner's on its world
    (``ppo.advantage = teacher``); ``ended[i]``: (world, return) of the episodes environment i
    ended in the rollout, in order. The teacher plays the worlds ``cache`` (world -> return)
    lacks, each environment its own at once, and they are added to it."""
    todo = [sorted({w for w, _ in eps if w not in cache}) for eps in ended]
    for worlds, returns in zip(todo, envs.pruner_returns(teacher, todo)):
        cache.update(zip(worlds, returns))
    return [[g - cache[w] for w, g in eps] for eps in ended]


@dataclass
class TrainState:
    """Everything besides tensors that a resumed run needs (saved as JSON in ``latest.pt``)."""

    update: int = 0
    timesteps: int = 0
    wall_s: float = 0.0
    warmed: bool = False
    best_coverage: float = -math.inf
    reward_scale: float = 1.0  # rewards are divided by it (set by the warm-up of warmup_episodes)
    welford: dict = field(default_factory=dict)  # the reward normaliser's state (ppo.reward_norm = welford)
    seed_rng: dict = field(default_factory=dict)
    env_seeds: list[int] = field(default_factory=list)
    ep_return: list[float] = field(default_factory=list)
    recent: list[tuple[float, float]] = field(default_factory=list)  # (coverage %, return) of finished episodes
    log: list[dict] = field(default_factory=list)


@dataclass
class TrainResult:
    run_dir: Path
    updates: int
    timesteps: int
    wall_s: float
    best_coverage: float
    log: pl.DataFrame


def validation_seeds(n: int) -> list[int]:
    return [VALIDATION_SEED_BASE + i for i in range(n)]


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _write_atomic_bytes(data: bytes, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def log_frame(log: list[dict]) -> pl.DataFrame:
    return pl.DataFrame(log, schema=LOG_SCHEMA) if log else pl.DataFrame(schema=LOG_SCHEMA)


def write_log(log: list[dict], run_dir: Path) -> pl.DataFrame:
    df = log_frame(log)
    tmp = run_dir / f".{LOG}.{os.getpid()}.tmp"
    df.write_parquet(tmp)
    os.replace(tmp, run_dir / LOG)
    return df


def learning_curve(df: pl.DataFrame, title: str, imitation_end: int = 0) -> bytes:
    """PNG bytes: recent training-episode coverage and validation coverage per timestep;
    ``imitation_end`` (timesteps, 0 = none) is marked where the imitation warm start ends."""
    from graphsparse_cli.experiments import plots

    x = df["timesteps"].to_numpy().astype(float)
    ep = df["ep_coverage_pct"].to_numpy().astype(float)
    series = [plots.Series(f"training episodes (mean of last {RECENT})", x, ep, plots.PALETTE[0])]
    val = df.filter(pl.col("val_coverage_pct").is_not_null())
    if val.height:
        series.append(plots.Series("held-out validation worlds (mean action)", val["timesteps"].to_numpy().astype(float),
                                   val["val_coverage_pct"].to_numpy().astype(float), plots.PALETTE[1]))  # fmt: skip
    fig = plots.line_plot(series, title=title, x_label="training timesteps", y_label="final explored area (%)",
                          x_range=(0.0, max(float(x.max()) if len(x) else 1.0, 1.0)),
                          marks=[(float(imitation_end), "imitation ends, PPO starts")] if imitation_end else [])  # fmt: skip
    return plots.render(fig, "png")


def _differing(old: dict, new: dict) -> list[str]:
    """The keys of ``new`` whose value ``old`` lacks or holds otherwise."""
    return [k for k in new if old.get(k) != new[k]]


def _check_resumable(saved: dict, cfg: TrainConfig, path: Path) -> None:
    """The saved run's config must equal ``cfg`` but for run.timesteps (which may be raised).
    A saved config is read as :meth:`TrainConfig.from_dict` reads it (fields it lacks take the
    values they had before they existed)."""
    old = saved["config"]
    try:
        old_train = TrainConfig.from_dict(old)
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {path} has a config this version cannot read ({err})") from None
    old_cfg, old_rules, new = old_train.to_dict(), old_train.sim.label(), cfg.to_dict()
    if old_cfg["agent"] != new["agent"]:
        diff = _differing(old_cfg["agent"], new["agent"])
        raise CheckpointError(
            f"checkpoint {path} was trained with preset {old.get('preset')!r}, whose agent differs in {', '.join(diff)}; "
            f"resume with --preset {old.get('preset')} and the same agent settings"
        )
    if old_cfg["sim"] != new["sim"]:
        diff = _differing(old_cfg["sim"], new["sim"])
        raise CheckpointError(
            f"checkpoint {path} was trained under other rules ({', '.join(diff)}); "
            f"resume with --rules {old_rules}"
        )
    for section in ("ppo", "run"):
        a = dict(old_cfg[section])
        b = dict(new[section])
        if section == "run":
            a.pop("timesteps"), b.pop("timesteps")
        if section == "ppo" and new["agent"]["action"] != "nodes":  # only the node head reads it
            a.pop("node_ratio", None), b.pop("node_ratio", None)
        if a != b:
            diff = _differing(a, b)
            raise CheckpointError(
                f"checkpoint {path} was trained with other {section} settings ({', '.join(diff)}); "
                "resume with the settings in the run's config.json"
            )


def _load_init(agent: Agent, path: Path, device: torch.device | str) -> None:
    """``run.init_from``: the weights of the checkpoint at ``path`` into ``agent``, whose agent
    settings they must have been trained with."""
    ckpt = read_checkpoint(path, device)
    theirs = agent_config_of(ckpt)
    if theirs != agent.cfg:
        diff = _differing(theirs.to_dict(), agent.cfg.to_dict())
        raise CheckpointError(f"run.init_from {path} has other agent settings ({', '.join(diff)}); start with the same ones")
    load_weights(agent, ckpt, path)


def check_resume(cfg: TrainConfig, run_dir: Path, device: torch.device | str = "cpu") -> dict:
    """The run's ``latest.pt``, checked to be a training checkpoint of the same config."""
    latest = Path(run_dir) / LATEST
    saved = read_checkpoint(latest, device)
    if saved.get("kind") != "train":
        raise CheckpointError(f"{latest} holds weights only; --resume needs the latest.pt a training run writes")
    _check_resumable(saved, cfg, latest)
    return saved


def train(
    cfg: TrainConfig,
    run_dir: Path,
    *,
    resume: bool = False,
    device: str = "auto",
    progress: bool = True,
    processes: bool | None = None,
    interrupt_at: int | None = None,
    log_fn: Callable[[dict], None] | None = None,
    timings: dict[str, float] | None = None,
) -> TrainResult:
    """Train (or, with ``resume``, continue training) the learned pruner in ``run_dir``.

    timings : filled, when given, with where the updates' wall time went, in s (the warm-up
        left out): ``policy`` (forward passes of the rollout), ``env_wait`` (the trainer
        waiting for its environments: steps and resets), ``update`` (GAE and PPO), ``other``
        (validation, checkpoints, the log), and the environments' own ``env_sim``,
        ``env_render`` and ``env_idle`` (:class:`~graphsparse_cli.train.env.EnvTimes`, summed
        over environments). ``benchmarks/bench_train.py`` reads it; nothing else changes.

    processes : run each environment in a worker process [default: when ``run.envs`` > 1].
    interrupt_at : raise KeyboardInterrupt once this many timesteps are collected (tests use it
        to kill a run part-way).
    """
    dev = resolve_device(device)
    run, ppo, acfg = cfg.run, cfg.ppo, cfg.agent
    if ppo.update_timesteps % run.envs:
        raise ValueError(f"run.envs {run.envs} must divide ppo.update_timesteps {ppo.update_timesteps}")
    sim, reward = sim_config_of(cfg), reward_of(cfg)
    if sim.world.size != acfg.image_size:
        raise ValueError(f"agent.image_size {acfg.image_size} must equal the world size {sim.world.size}")
    run_dir = Path(run_dir)
    latest = run_dir / LATEST
    saved = check_resume(cfg, run_dir, dev) if resume else None
    if not resume and latest.exists():
        raise FileExistsError(f"{run_dir} already holds a training run; pass --resume to continue it or choose another --run-dir")
    run_dir.mkdir(parents=True, exist_ok=True)
    _write_atomic_bytes(cfg.to_json().encode(), run_dir / CONFIG)  # on resume: with the new budget

    torch.manual_seed(run.seed)
    agent = Agent(acfg).to(dev)
    if saved is None and run.init_from:
        _load_init(agent, Path(run.init_from), dev)
    optimizer = torch.optim.Adam(agent.parameters(), lr=ppo.learning_rate, eps=ppo.adam_eps)
    seeds = WorldSeeds(run.seed)
    state = TrainState()
    n = run.envs
    steps = ppo.update_timesteps // n
    n_updates = max(1, math.ceil(run.timesteps / ppo.update_timesteps))
    use_processes = (n > 1) if processes is None else processes
    envs = VecEnv(n, sim, acfg, reward, use_processes)
    old_sigterm = signal.signal(signal.SIGTERM, _raise_interrupt)
    bar = tqdm(total=n_updates * ppo.update_timesteps, disable=not progress, unit="ts", dynamic_ncols=True, smoothing=0.1)
    scalars: ScalarLog | None = None
    update_threads = torch.get_num_threads()  # restored on the way out, however the run ends
    try:
        memory, valid = empty_memory(n, acfg, dev)
        frames: list[np.ndarray] = []
        extras: list = []
        if saved is not None:
            load_weights(agent, saved, latest)
            optimizer.load_state_dict(saved["optimizer"])
            meta = saved["meta"]
            state = TrainState(**{k: meta[k] for k in TrainState.__dataclass_fields__})
            state.recent = [tuple(r) for r in state.recent]
            seeds.rng.bit_generator.state = state.seed_rng
            torch.set_rng_state(saved["torch_rng"])
            if dev.type == "cuda" and "cuda_rng" in saved:
                torch.cuda.set_rng_state(saved["cuda_rng"])
            if state.warmed:
                states = (envs.call_one(i, "set_state", s.numpy().tobytes()) for i, s in enumerate(saved["envs"]))
                frames, extras = unzip_observations(states)
                memory, valid = saved["memory"].to(dev), saved["valid"].to(dev)
            bar.update(state.timesteps)
        if not state.warmed:
            if ppo.warmup_episodes > 0:
                state.reward_scale = warm_up_critic(agent, optimizer, envs, seeds, cfg, dev, bar)
            state.env_seeds = [seeds.next() for _ in range(n)]
            frames, extras = unzip_observations(envs.call_one(i, "reset", s) for i, s in enumerate(state.env_seeds))
            memory, valid = empty_memory(n, acfg, dev)
            state.ep_return = [0.0] * n
            state.warmed = True
            meta = {"update": 0, "timesteps": 0, "untrained": not run.init_from, "version": __version__,
                    **({"init_from": run.init_from} if run.init_from else {})}  # fmt: skip
            save_atomic(model_checkpoint(agent, cfg.to_json(), meta), run_dir / INITIAL)
            _save_latest(agent, optimizer, cfg, state, seeds, envs, memory, valid, dev, latest)

        welford = Welford(**state.welford)
        head = agent.head
        actors = Actors(frames, extras, memory, valid)
        buffer = RolloutBuffer(steps, n, acfg, dev)
        recent: deque = deque(state.recent, maxlen=RECENT)
        clock = _Clock(timings, envs)
        scalars = ScalarLog(run_dir, state.timesteps)
        teacher = partial(teacher_keys, run.imitate_teacher)
        teacher_returns: dict[int, float] = {}  # world seed -> the teacher's return (ppo.advantage = teacher)
        finished = 0
        ended: list[list[tuple[int, float]]] = [[] for _ in range(n)]  # (world, return) of the rollout's ended episodes

        def by_warmup_scale(r: float) -> float:
            return r / state.reward_scale

        normalise = by_warmup_scale
        if ppo.reward_norm == "welford":  # it centres the paper's reward, and only scales the potential reward (PPOConfig)
            normalise = welford.normalise if reward.centred else welford.rescale

        def on_result(i: int, r: float, done: bool, coverage: float) -> tuple[float, int]:
            nonlocal finished
            state.ep_return[i] += r
            if done:
                recent.append((100.0 * coverage, state.ep_return[i]))
                ended[i].append((state.env_seeds[i], state.ep_return[i]))
                finished += 1
                state.ep_return[i] = 0.0
                state.env_seeds[i] = seeds.next()
            return normalise(r), state.env_seeds[i]

        def on_step() -> None:
            state.timesteps += n
            bar.update(n)
            if interrupt_at is not None and state.timesteps >= interrupt_at:
                raise KeyboardInterrupt

        while state.update < n_updates:
            t_start = time.perf_counter()
            if use_processes:  # the rollout on one thread: see ROLLOUT_THREADS
                torch.set_num_threads(ROLLOUT_THREADS)
            if ppo.anneal_lr:
                optimizer.param_groups[0]["lr"] = ppo.learning_rate * (1.0 - (1.0 - ppo.lr_end_frac) * state.update / n_updates)
            finished = 0
            for eps in ended:
                eps.clear()
            store = head.new_store(steps * n, dev)
            imitating = state.update < run.imitate_updates  # the teacher pruner acts (RunConfig)
            collect(agent, envs, actors, buffer, store, on_result, dev, teacher if imitating else None, clock.lap, on_step,
                    ppo.temperature)  # fmt: skip
            frames, memory, valid = actors.frames, actors.memory, actors.valid
            with torch.no_grad():
                fr = torch.from_numpy(np.stack(frames)).to(dev)
                last_value = agent.get_value(fr, memory, valid)
            clock.lap("policy")
            torch.set_num_threads(update_threads)
            buffer.compute_returns_and_advantage(last_value, ppo.gamma, ppo.gae_lambda)
            batch, gap, kept_frac = buffer.flat(), None, None
            if ppo.advantage == "teacher" and not imitating:
                gaps = teacher_gaps(envs, run.imitate_teacher, ended, teacher_returns)
                clock.lap("env_wait")
                buffer.advantages, kept = episode_advantages(buffer.dones, gaps)
                batch = buffer.flat(kept)
                gap = float(np.mean([g for eps in gaps for g in eps])) if finished else None
                kept_frac = float(kept.float().mean())
            if imitating:
                stats = imitation_update(agent, optimizer, batch, store, ppo)
            elif batch.values.shape[0] == 0:  # no episode ended in the rollout: nothing to learn from
                stats = UpdateStats(*[float("nan")] * 6, 0)
            else:
                critic_only = state.update < ppo.critic_only_updates
                stats = ppo_update(agent, optimizer, batch, store, ppo, critic_only=critic_only)
            clock.lap("update")
            state.update += 1
            state.welford = asdict(welford)
            state.recent = list(recent)
            val = None
            if state.update % run.eval_every == 0 or state.update == n_updates:
                cov, _ = play_episodes(agent, sim, reward, validation_seeds(run.eval_episodes), dev)
                val = 100.0 * float(np.mean(cov))
                if val > state.best_coverage:
                    state.best_coverage = val
                    meta = {"update": state.update, "timesteps": state.timesteps, "val_coverage_pct": val,
                            "val_episodes": run.eval_episodes, "version": __version__}  # fmt: skip
                    save_atomic(model_checkpoint(agent, cfg.to_json(), meta), run_dir / BEST)
            elapsed = time.perf_counter() - t_start
            state.wall_s += elapsed
            cov_recent = float(np.mean([c for c, _ in recent])) if recent else float("nan")
            row = {
                "update": state.update, "timesteps": state.timesteps, "wall_s": state.wall_s,
                "sps": ppo.update_timesteps / elapsed, "learning_rate": optimizer.param_groups[0]["lr"],
                "policy_loss": stats.policy_loss, "value_loss": stats.value_loss, "entropy": stats.entropy,
                "approx_kl": stats.approx_kl, "clip_frac": stats.clip_frac, "explained_variance": stats.explained_variance,
                "epochs_run": stats.epochs_run, "episodes": finished, "ep_coverage_pct": cov_recent,
                "ep_return": float(np.mean([g for _, g in recent])) if recent else float("nan"), "val_coverage_pct": val,
                "teacher_gap": gap, "kept_frac": kept_frac,
            }  # fmt: skip
            state.log.append(row)
            scalars.add(row)
            if log_fn is not None:
                log_fn(row)
            bar.set_postfix_str(
                f"SPS {row['sps']:.0f}, coverage {cov_recent:.1f} %" + (f", val {val:.1f} %" if val is not None else "")
            )
            if state.update % run.checkpoint_every == 0 or state.update == n_updates:
                # The checkpoint first: the log on disk never runs ahead of what --resume restores.
                _save_latest(agent, optimizer, cfg, state, seeds, envs, memory, valid, dev, latest)
                df = write_log(state.log, run_dir)
                scalars.flush()
                title = (f"gsparse train: {cfg.preset} preset, {run.density.value} {run.moves} moves, "
                         f"rules {cfg.sim.label()}, seed {run.seed}")  # fmt: skip
                imitation_end = run.imitate_updates * ppo.update_timesteps
                _write_atomic_bytes(learning_curve(df, title, imitation_end), run_dir / CURVE)
            if run.keep_every and state.update % run.keep_every == 0:
                meta = {"update": state.update, "timesteps": state.timesteps, "init_from": run.init_from,
                        "version": __version__}  # fmt: skip
                save_atomic(model_checkpoint(agent, cfg.to_json(), meta), run_dir / f"update{state.update}.pt")
        clock.close()
    finally:
        torch.set_num_threads(update_threads)
        if scalars is not None:
            scalars.close()
        bar.close()
        envs.close()
        signal.signal(signal.SIGTERM, old_sigterm)
    return TrainResult(run_dir, state.update, state.timesteps, state.wall_s, state.best_coverage, log_frame(state.log))


#: Torch threads of the trainer during a rollout whose environments run in worker processes (our
#: rule): torch's idle threads spin after every operation and take the cores the environments
#: step on, while the rollout's small batched forwards gain nothing from a second thread. The PPO
#: update keeps the process's threads (its large batches do gain from them).
ROLLOUT_THREADS = 1


class _Clock:
    """Adds the time since the last lap to ``timings[name]`` (nothing when ``timings`` is None);
    :meth:`close` adds the environments' own times since the clock started."""

    def __init__(self, timings: dict[str, float] | None, envs: VecEnv) -> None:
        self.timings, self.envs = timings, envs
        if timings is not None:
            self.start_envs = envs.times()
            self.last = time.perf_counter()

    def lap(self, name: str) -> None:
        if self.timings is not None:
            now = time.perf_counter()
            self.timings[name] = self.timings.get(name, 0.0) + now - self.last
            self.last = now

    def close(self) -> None:
        if self.timings is None:
            return
        self.lap("other")
        for before, after in zip(self.start_envs, self.envs.times()):
            for key, value in after.items():
                self.timings[f"env_{key}"] = self.timings.get(f"env_{key}", 0.0) + value - before[key]


def _save_latest(
    agent, optimizer, cfg, state: TrainState, seeds: WorldSeeds, envs: VecEnv, memory, valid, dev, path: Path
) -> None:
    state.seed_rng = seeds.rng.bit_generator.state
    meta = dict(state.__dict__)
    ckpt = model_checkpoint(agent, cfg.to_json(), meta)
    ckpt.update(
        kind="train",
        optimizer=optimizer.state_dict(),
        torch_rng=torch.get_rng_state(),
        envs=[torch.frombuffer(bytearray(s), dtype=torch.uint8) for s in envs.get_states()],
        memory=memory.cpu(),
        valid=valid.cpu(),
    )
    if dev.type == "cuda":
        ckpt["cuda_rng"] = torch.cuda.get_rng_state()
    save_atomic(ckpt, path)
