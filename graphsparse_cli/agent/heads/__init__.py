"""The action heads, by name (``AgentConfig.action``): a new head is one module here and one
entry in :data:`HEADS` (the interface: :mod:`.base`)."""

from __future__ import annotations

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.agent.heads.base import ActionHead
from graphsparse_cli.agent.heads.gmm import GMMHead
from graphsparse_cli.agent.heads.nodes import NodeHead

HEADS: dict[str, type[ActionHead]] = {head.name: head for head in (GMMHead, NodeHead)}


def make_head(cfg: AgentConfig) -> ActionHead:
    """The head ``cfg.action`` names."""
    return HEADS[cfg.action](cfg)
