"""The pruning MDP (docs/rules.md §5-6): one class, :class:`PruneEnv`, with the Gymnasium API.

``reset(seed=s) -> (frame, info)`` starts an episode on world ``s`` (the world ``gsparse eval``
runs as episode ``s - seed``; without a seed, a training world is drawn from the env's own
generator); ``step(action) -> (frame, reward, terminated, truncated, info)`` hands the action to
the agent's action head (:mod:`graphsparse_cli.agent.heads`: the GMM head clips its float[5K]
into the action space, the node head takes a key per node-table slot), prunes with the
patch-wise rule, runs the explorer to the next timestep and returns the reward (docs/rules.md §6)::

    R_t = gain_coef * gain - lambda_A * N_a + c         (+ lambda_B * (e^C - 1) at the end)

``gain`` is the fraction of free space newly observed during the timestep, ``N_a`` the growth
attempts averaged over its moves, ``c`` the authors' constant (-2), ``C`` the final coverage
fraction; or, with the potential reward the env was built with
(:class:`~graphsparse_cli.train.reward.PotentialReward`, ``run.reward = potential``),
``gamma_Phi Phi(s') - Phi(s)`` for ``Phi = scale x coverage in pp``. Every episode end (docs/rules.md §5:
the budget, the coverage goal, a step that gave up) is a termination: the budgets are part of
the task; only the opt-in wall-clock limit (``time_limit_s``) ends an episode as ``truncated``.
``info``: ``coverage`` (fraction), ``nodes`` (alive), ``pruned`` (this timestep),
``growth_attempts`` (episode total), ``end_reason``, ``world``.

With the optional ``[gym]`` extra installed, :class:`PruneEnv` *is* a ``gymnasium.Env`` (its
base class); under a head with a fixed action shape (the GMM head) ``observation_space`` is a
uint8 Box of the state image (H, W, 1) and ``action_space`` the head's finite float32 Box
(:func:`graphsparse_cli.agent.gmm.action_bounds`: the squashed ranges widened by 1, so
Stable-Baselines3 and its ``check_env`` accept it; an action outside is clipped);
``gymnasium.make("graphsparse/Prune-v0", ...)`` builds it (:mod:`graphsparse_cli.gym`). Without
the extra it is the same class on ``object``; ``gsparse train`` steps it either way.

:class:`VecEnv` steps several environments together, each in its own worker process when asked
(``processes=True``) or in this process; both give the same results. Workers talk to the
trainer over one-way OS pipes; nothing touches files or sockets. :meth:`VecEnv.pruner_returns`
plays a zero-training pruner's episodes there too (:func:`pruner_return`: the teacher's return
of ``ppo.advantage = teacher``).
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import time
from dataclasses import asdict, dataclass

import numpy as np

from graphsparse_cli.agent.config import STATE, AgentConfig
from graphsparse_cli.agent.heads import make_head
from graphsparse_cli.config import TRAIN_SEED_BASE, TRAIN_SEED_END, SimConfig
from graphsparse_cli.episode import END_TIME, Episode
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.prune.base import Pruner
from graphsparse_cli.train.reward import Reward, TrainingReward
from graphsparse_cli.workers import single_threaded_children

try:  # the optional [gym] extra
    import gymnasium
    from gymnasium import spaces
except ImportError:  # pragma: no cover - exercised by installs without the extra
    gymnasium = None
    spaces = None

__all__ = ["PruneEnv", "StepInfo", "VecEnv", "pruner_return"]

#: Worlds of unseeded resets: the training range (``train.config.TRAIN_SEED_BASE`` and up).
UNSEEDED_WORLDS = (TRAIN_SEED_BASE, TRAIN_SEED_END)


@dataclass
class EnvTimes:
    """Where an environment's time went, in s: ``sim`` (pruning and exploring, episode starts
    included), ``render`` (the state image), ``idle`` (a worker waiting for the trainer's next
    command; 0 in process). Read by ``benchmarks/bench_train.py``; results do not depend on it."""

    sim: float = 0.0
    render: float = 0.0
    idle: float = 0.0


@dataclass
class StepInfo:
    coverage: float  # fraction, after the step
    done: bool
    end_reason: str | None
    #: The head's (feedback on this step's action, extra observation of the next decision), so
    #: that the trainer needs no second round trip per step (:mod:`graphsparse_cli.agent.heads`).
    head: tuple | None = None


class PruneEnv(gymnasium.Env if gymnasium is not None else object):
    """The pruning MDP on one simulation config (module docstring)."""

    metadata = {"render_modes": []}

    def __init__(self, sim: SimConfig, agent: AgentConfig, reward: TrainingReward = Reward()) -> None:
        if sim.world.size != agent.image_size:
            raise ValueError(f"agent.image_size {agent.image_size} must equal the world size {sim.world.size}")
        self.sim = sim
        self.reward = reward
        self.head = make_head(agent)
        self.scorer = self.head.scorer()
        #: The head's extra observation of the next decision (the node head's node table, None
        #: under the GMM head: :meth:`~graphsparse_cli.agent.heads.base.ActionHead.observe`).
        self.extra = None
        #: The head's feedback on the last step's action (:meth:`~graphsparse_cli.agent.heads.base.ActionHead.feedback`).
        self.feedback = None
        self.episode: Episode | None = None
        self._frame = np.zeros((sim.world.size, sim.world.size, agent.channels), dtype=np.uint8)
        self._worlds = np.random.default_rng()
        self.times = EnvTimes()
        box = self.head.action_box()
        if spaces is not None and box is not None:  # a head whose action shape varies has no Box (gym.NodeHeadEnv)
            self.observation_space = spaces.Box(0, 255, self._frame.shape, np.uint8)
            self.action_space = spaces.Box(*box, box[0].shape, np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode on world ``seed`` (None: a training world from the env's generator,
        itself seeded by the first seeded reset, as Gymnasium asks)."""
        if gymnasium is not None:
            super().reset(seed=seed)
        if seed is None:
            world = int(self._worlds.integers(*UNSEEDED_WORLDS))
        else:
            world = int(seed)
            self._worlds = np.random.default_rng([world, 0x9E37])
        t0 = time.perf_counter()
        self.episode = Episode(self.sim, world)
        self.scorer.reset(world)
        return self._observe(t0), self._info(0)

    def _observe(self, t0: float) -> np.ndarray:
        """The state image of the episode now (and the head's extra observation); the time
        since ``t0`` was simulation."""
        if self.head.observes and not self.episode.done:
            self.extra = self.head.observe(self.episode.decision_view())
        t1 = time.perf_counter()
        frame = self.episode.frame(self._frame, STATE).copy()
        self.times.sim += t1 - t0
        self.times.render += time.perf_counter() - t1
        return frame

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        ep = self.episode
        if ep is None or ep.done:
            raise RuntimeError("reset() before step(): the episode has ended")
        t0 = time.perf_counter()
        extra = self.extra
        self.scorer.set_action(action, extra)
        _, pruned = ep.prune(self.scorer)
        self.feedback = self.head.feedback(ep.tree.alive, extra)
        info = ep.advance()
        reward = self.reward(info.gain, info.mean_attempts, ep.done, ep.coverage)
        # A wall-clock limit (opt-in, time_limit_s) cuts the task short: truncated; every other end is the task's.
        cut = ep.end_reason == END_TIME
        return self._observe(t0), float(reward), ep.done and not cut, cut, self._info(pruned)

    def _info(self, pruned: int) -> dict:
        ep = self.episode
        ex = ep.explorer
        return {
            "coverage": float(ep.coverage), "nodes": int(ex.tree.n_alive), "pruned": int(pruned),
            "growth_attempts": int(ex.growth_attempts), "end_reason": ep.end_reason, "world": ep.seed,
        }  # fmt: skip

    def get_state(self) -> bytes:
        return pickle.dumps(self.episode, protocol=pickle.HIGHEST_PROTOCOL)

    def set_state(self, state: bytes) -> tuple[np.ndarray, object]:
        """Restore an episode of :meth:`get_state`: (frame, the head's extra observation)."""
        self.episode = pickle.loads(state)
        return self._observe(time.perf_counter()), self.extra


def pruner_return(sim: SimConfig, reward: TrainingReward, pruner: Pruner, world: int) -> float:
    """The return under ``reward`` of ``pruner``'s episode on world ``world``: what
    :meth:`PruneEnv.step` pays an agent that deletes what the pruner deletes, summed in the
    same order (the episode as :func:`graphsparse_cli.episode.run_episode` plays it)."""
    pruner.reset(world)
    ep = Episode(sim, world)
    total = 0.0
    while not ep.done:
        ep.prune(pruner)
        info = ep.advance()
        total += float(reward(info.gain, info.mean_attempts, ep.done, ep.coverage))
    return total


def step_info(info: dict, done: bool) -> StepInfo:
    """The trainer's view of a step's ``info`` (``done``: terminated or truncated)."""
    return StepInfo(info["coverage"], done, info["end_reason"])


def _reset(env: PruneEnv, seed: int) -> tuple[np.ndarray, object]:
    """(frame, the head's extra observation) of a new episode on world ``seed``."""
    return env.reset(seed=seed)[0], env.extra


def _step(env: PruneEnv, action: np.ndarray) -> tuple[np.ndarray, float, StepInfo]:
    frame, reward, terminated, truncated, info = env.step(action)
    out = step_info(info, terminated or truncated)
    out.head = (env.feedback, env.extra)
    return frame, reward, out


def _times(env: PruneEnv) -> dict[str, float]:
    return asdict(env.times)


def _pruner_returns(env: PruneEnv, name: str, worlds: list[int]) -> list[float]:
    """The returns of pruner ``name`` on ``worlds`` under the env's simulation and reward
    (their time counts as the env's ``sim``)."""
    t0 = time.perf_counter()
    out = [pruner_return(env.sim, env.reward, make_pruner(name), w) for w in worlds]
    env.times.sim += time.perf_counter() - t0
    return out


#: What the trainer asks of an environment, by name (the same in a worker and in process).
_COMMANDS = {
    "reset": _reset, "step": _step, "get_state": PruneEnv.get_state, "set_state": PruneEnv.set_state, "times": _times,
    "pruner_returns": _pruner_returns,
}  # fmt: skip


def _worker(conn_in, conn_out, sim: SimConfig, agent: AgentConfig, reward: TrainingReward) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the trainer handles Ctrl-C and closes us
    env = PruneEnv(sim, agent, reward)
    while True:
        t0 = time.perf_counter()
        cmd, args = conn_in.recv()
        env.times.idle += time.perf_counter() - t0
        if cmd == "close":
            conn_out.send(("ok", None))
            return
        try:
            conn_out.send(("ok", _COMMANDS[cmd](env, *args)))
        except Exception as err:  # noqa: BLE001 - re-raised in the trainer
            conn_out.send(("error", f"{type(err).__name__}: {err}"))


class VecEnv:
    """``n`` pruning environments stepped together; ``processes`` puts each in a worker."""

    def __init__(self, n: int, sim: SimConfig, agent: AgentConfig, reward: TrainingReward, processes: bool) -> None:
        self.n = n
        self.processes = processes
        if not processes:
            self.envs = [PruneEnv(sim, agent, reward) for _ in range(n)]
            return
        ctx = mp.get_context("spawn")
        self._to, self._from, self._procs = [], [], []
        for _ in range(n):
            cmd_r, cmd_w = ctx.Pipe(duplex=False)
            res_r, res_w = ctx.Pipe(duplex=False)
            p = ctx.Process(target=_worker, args=(cmd_r, res_w, sim, agent, reward), daemon=True)
            with single_threaded_children():  # one core per worker: see graphsparse_cli.workers
                p.start()
            self._to.append(cmd_w)
            self._from.append(res_r)
            self._procs.append(p)

    def _send(self, i: int, cmd: str, args: tuple) -> None:
        self._to[i].send((cmd, args))

    def _receive(self, i: int):
        status, value = self._from[i].recv()
        if status == "error":
            raise RuntimeError(f"environment worker failed: {value}")
        return value

    def _call(self, cmd: str, args: list[tuple]) -> list:
        """``cmd`` on every environment (all workers first, then every answer)."""
        if not self.processes:
            return [_COMMANDS[cmd](env, *a) for env, a in zip(self.envs, args)]
        for i, a in enumerate(args):
            self._send(i, cmd, a)
        return [self._receive(i) for i in range(self.n)]

    def call_one(self, i: int, cmd: str, *args):
        if not self.processes:
            return _COMMANDS[cmd](self.envs[i], *args)
        self._send(i, cmd, args)
        return self._receive(i)

    def step(self, actions: np.ndarray) -> list[tuple[np.ndarray, float, StepInfo]]:
        return self._call("step", [(a,) for a in actions])

    def pruner_returns(self, name: str, worlds: list[list[int]]) -> list[list[float]]:
        """Environment i plays pruner ``name`` on each world of ``worlds[i]`` (all environments
        at once) and returns the episodes' returns under its reward (:func:`pruner_return`)."""
        return self._call("pruner_returns", [(name, w) for w in worlds])

    def get_states(self) -> list[bytes]:
        return self._call("get_state", [()] * self.n)

    def times(self) -> list[dict[str, float]]:
        """Each environment's :class:`EnvTimes` so far, as a dict."""
        return self._call("times", [()] * self.n)

    def close(self) -> None:
        if self.processes:
            for conn, p in zip(self._to, self._procs):
                try:
                    conn.send(("close", ()))
                except (BrokenPipeError, OSError):
                    pass
                p.join(timeout=5)
                if p.is_alive():
                    p.terminate()
