"""The pruning MDP (SPEC 5-6), in process, in the shape of a Gymnasium environment.

``reset(seed) -> frame`` starts an episode on world ``seed``; ``step(action) -> (frame, reward,
done, info)`` decodes the raw GMM action, prunes with the patch-wise rule, runs the explorer to
the next timestep and returns the paper's reward::

    R_t = gain_coef * gain - lambda_A * N_a             (+ lambda_B * (e^C - 1) at the end)

``gain`` is the fraction of free space newly observed during the timestep, ``N_a`` the growth
attempts averaged over its moves, ``C`` the final coverage fraction. Every episode end is a
termination (the budgets are part of the task), so there is no truncation.

:class:`VecEnv` steps several environments together, each in its own worker process when asked
(``processes=True``) or in this process; both give the same results. Workers talk to the
trainer over one-way OS pipes; nothing touches files or sockets.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import pickle
from dataclasses import dataclass

import numpy as np

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.agent.gmm import require_finite
from graphsparse_cli.config import SimConfig
from graphsparse_cli.experiments.episode import Episode
from graphsparse_cli.prune.gmm import GMMScores

__all__ = ["GMMScores", "PruneEnv", "Reward", "StepInfo", "VecEnv"]


@dataclass(frozen=True)
class Reward:
    gain_coef: float = 1.0
    lambda_a: float = 0.05
    lambda_b: float = 240.0


@dataclass
class StepInfo:
    coverage: float  # fraction, after the step
    done: bool
    end_reason: str | None


class PruneEnv:
    def __init__(self, sim: SimConfig, agent: AgentConfig, reward: Reward) -> None:
        if sim.world.size != agent.image_size:
            raise ValueError(f"agent.image_size {agent.image_size} must equal the world size {sim.world.size}")
        self.sim = sim
        self.reward = reward
        self.scorer = GMMScores(agent)
        self.episode: Episode | None = None
        self.state = agent.state
        self._frame = np.zeros((sim.world.size, sim.world.size, agent.channels), dtype=np.uint8)

    def reset(self, seed: int) -> np.ndarray:
        self.episode = Episode(self.sim, seed)
        self.scorer.reset(seed)
        return self.episode.frame(self._frame, self.state).copy()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, StepInfo]:
        ep = self.episode
        assert ep is not None and not ep.done, "reset() before step()"
        self.scorer.action = require_finite(action)
        ep.prune(self.scorer)
        info = ep.advance()
        r = self.reward
        reward = r.gain_coef * info.gain - r.lambda_a * info.mean_attempts
        if ep.done:
            reward += r.lambda_b * (math.exp(ep.coverage) - 1.0)
        return ep.frame(self._frame, self.state).copy(), reward, StepInfo(ep.coverage, ep.done, ep.end_reason)

    def get_state(self) -> bytes:
        return pickle.dumps((self.episode, self.scorer.rng), protocol=pickle.HIGHEST_PROTOCOL)

    def set_state(self, state: bytes) -> np.ndarray:
        self.episode, self.scorer.rng = pickle.loads(state)
        return self.episode.frame(self._frame, self.state).copy()


def _worker(conn_in, conn_out, sim: SimConfig, agent: AgentConfig, reward: Reward) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the trainer handles Ctrl-C and closes us
    env = PruneEnv(sim, agent, reward)
    while True:
        cmd, args = conn_in.recv()
        if cmd == "close":
            conn_out.send(("ok", None))
            return
        try:
            conn_out.send(("ok", getattr(env, cmd)(*args)))  # reset, step, get_state, set_state
        except Exception as err:  # noqa: BLE001 - re-raised in the trainer
            conn_out.send(("error", f"{type(err).__name__}: {err}"))


class VecEnv:
    """``n`` pruning environments stepped together; ``processes`` puts each in a worker."""

    def __init__(self, n: int, sim: SimConfig, agent: AgentConfig, reward: Reward, processes: bool) -> None:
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
            return [getattr(env, cmd)(*a) for env, a in zip(self.envs, args)]
        for i, a in enumerate(args):
            self._send(i, cmd, a)
        return [self._receive(i) for i in range(self.n)]

    def call_one(self, i: int, cmd: str, *args):
        if not self.processes:
            return getattr(self.envs[i], cmd)(*args)
        self._send(i, cmd, args)
        return self._receive(i)

    def step(self, actions: np.ndarray) -> list[tuple[np.ndarray, float, StepInfo]]:
        return self._call("step", [(a,) for a in actions])

    def get_states(self) -> list[bytes]:
        return self._call("get_state", [()] * self.n)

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
