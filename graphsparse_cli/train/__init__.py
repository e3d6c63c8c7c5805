"""PPO training of the learned pruner: the pruning MDP, rollout buffer, GAE, PPO, the loop."""
