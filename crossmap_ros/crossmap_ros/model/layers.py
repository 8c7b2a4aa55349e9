"""Small hand-written transformer blocks (pre-LayerNorm) shared by the CMT and the CMS.

Written out instead of nn.TransformerEncoderLayer because (a) the CMT needs cross-attention and a
key/value cache for step-by-step rollouts, and (b) on the 2-core CPU these were ~4x faster per
update than the built-in layers with dropout. Boolean masks: True = may attend.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

KeyValue = tuple[torch.Tensor, torch.Tensor]  # (B, H, S, head_dim) each


class Attention(nn.Module):
    """Multi-head attention of `x` over `memory` (self-attention when memory is None).

    `past` holds earlier keys/values (self-attention only) so a decoder step attends to its
    history without recomputing it; the new keys/values are returned for the cache.
    """

    def __init__(self, hidden: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.heads = heads
        self.query = nn.Linear(hidden, hidden)
        self.key_value = nn.Linear(hidden, 2 * hidden)
        self.out = nn.Linear(hidden, hidden)
        self.dropout = dropout
        self.drop = nn.Dropout(dropout)

    def _split(self, x: torch.Tensor) -> torch.Tensor:
        b, s, d = x.shape
        return x.view(b, s, self.heads, d // self.heads).transpose(1, 2)

    def forward(
        self,
        x: torch.Tensor,
        memory: torch.Tensor | None = None,
        mask: torch.Tensor | None = None,
        past: KeyValue | None = None,
    ) -> tuple[torch.Tensor, KeyValue]:
        b, s, d = x.shape
        q = self._split(self.query(x))
        k, v = (self._split(t) for t in self.key_value(x if memory is None else memory).chunk(2, -1))
        if past is not None:
            k, v = torch.cat([past[0], k], dim=2), torch.cat([past[1], v], dim=2)
        y = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0
        )
        return self.drop(self.out(y.transpose(1, 2).reshape(b, s, d))), (k, v)


class FeedForward(nn.Module):
    """Position-wise Linear-ReLU-Linear (ReLU as in Table 1)."""

    def __init__(self, hidden: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        self.fc = nn.Linear(hidden, ff_dim)
        self.proj = nn.Linear(ff_dim, hidden)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.drop(self.proj(F.relu(self.fc(x))))


class SelfBlock(nn.Module):
    """Self-attention + feed-forward; with `past`, a cached causal decoder step."""

    def __init__(self, hidden: int, heads: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        self.ln_attn = nn.LayerNorm(hidden)
        self.attn = Attention(hidden, heads, dropout)
        self.ln_ff = nn.LayerNorm(hidden)
        self.ff = FeedForward(hidden, ff_dim, dropout)

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor | None = None, past: KeyValue | None = None
    ) -> tuple[torch.Tensor, KeyValue]:
        a, kv = self.attn(self.ln_attn(x), mask=mask, past=past)
        x = x + a
        return x + self.ff(self.ln_ff(x)), kv


class CrossModalBlock(nn.Module):
    """Self-attention within a modality, then cross-attention to the other, then feed-forward.

    Split into `self_attend` and `cross_attend` so the CMT can run the view-independent first
    self-attention over the instruction once per episode instead of once per step.
    """

    def __init__(self, hidden: int, heads: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        self.ln_self = nn.LayerNorm(hidden)
        self.self_attn = Attention(hidden, heads, dropout)
        self.ln_cross = nn.LayerNorm(hidden)
        self.ln_memory = nn.LayerNorm(hidden)
        self.cross_attn = Attention(hidden, heads, dropout)
        self.ln_ff = nn.LayerNorm(hidden)
        self.ff = FeedForward(hidden, ff_dim, dropout)

    def self_attend(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        return x + self.self_attn(self.ln_self(x), mask=mask)[0]

    def cross_attend(
        self, x: torch.Tensor, memory: torch.Tensor, memory_mask: torch.Tensor | None
    ) -> torch.Tensor:
        x = x + self.cross_attn(self.ln_cross(x), self.ln_memory(memory), mask=memory_mask)[0]
        return x + self.ff(self.ln_ff(x))


def key_mask(valid: torch.Tensor) -> torch.Tensor:
    """(B, S) bool valid keys -> (B, 1, 1, S) attention mask broadcast over heads and queries."""
    return valid[:, None, None, :]


def causal_mask(length: int, device: torch.device) -> torch.Tensor:
    """(S, S) lower-triangular bool: position i attends to positions 0..i."""
    return torch.ones(length, length, dtype=torch.bool, device=device).tril()
