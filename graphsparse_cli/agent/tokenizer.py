"""ViT patch tokenizer (paper Methodology, "State"): 25 px patches, a linear projection to
``d_model`` and a learned position embedding, one per patch."""

from __future__ import annotations

import torch
from torch import nn

from graphsparse_cli.agent.config import AgentConfig


def patchify(frames: torch.Tensor, patch_size: int) -> torch.Tensor:
    """uint8[B, H, W, C] frames -> float32[B, T, C * p * p] patches in [0, 1], row-major
    patch order (token ``row * per_side + col``, the pruning rule's patch index)."""
    b, h, w, c = frames.shape
    p = patch_size
    x = frames.reshape(b, h // p, p, w // p, p, c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(b, (h // p) * (w // p), p * p * c).float().div_(255.0)


class PatchTokenizer(nn.Module):
    def __init__(self, cfg: AgentConfig) -> None:
        super().__init__()
        self.patch_size = cfg.patch_size
        self.project = nn.Linear(cfg.patch_dim, cfg.d_model)
        self.position = nn.Parameter(torch.zeros(1, cfg.tokens, cfg.d_model))
        nn.init.trunc_normal_(self.position, std=0.02)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """uint8[B, H, W, C] -> float32[B, T, d_model]."""
        return self.project(patchify(frames, self.patch_size)) + self.position
