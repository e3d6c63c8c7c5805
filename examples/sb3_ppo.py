"""Stable-Baselines3's PPO on graphsparse/Prune-v0 for a few hundred steps (docs/guides/gym.md).
Needs the [gym] extra and ``pip install stable-baselines3``."""

import gymnasium
from stable_baselines3 import PPO

import graphsparse_cli.gym  # noqa: F401  (registers graphsparse/Prune-v0)

env = gymnasium.make("graphsparse/Prune-v0", density="dense", moves=100)
model = PPO("CnnPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=0, verbose=1)
model.learn(total_timesteps=384)
