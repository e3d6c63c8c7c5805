"""The learned pruner's network (docs/rules.md §6): ViT patch tokens -> GTrXL -> GMM actor and a critic.

Nothing here knows about PPO; :mod:`graphsparse_cli.train` trains it and
:mod:`graphsparse_cli.agent.pruner` prunes with it.
"""
