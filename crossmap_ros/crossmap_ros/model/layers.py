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
        k, v = self.keys_values(x if memory is None else memory)
        if past is not None:
            k, v = torch.cat([past[0], k], dim=2), torch.cat([past[1], v], dim=2)
        return self.attend(self.queries(x), (k, v), mask), (k, v)

    # The three stages, separately, so a caller can compute queries or keys/values once and
    # reuse them (the CMT does so for everything that depends only on the instruction).
    def queries(self, x: torch.Tensor) -> torch.Tensor:
        """(B, S, D) -> (B, H, S, D/H)."""
        return self._split(self.query(x))

    def keys_values(self, memory: torch.Tensor) -> KeyValue:
        """(B, S, D) -> keys and values, each (B, H, S, D/H)."""
        k, v = self.key_value(memory).chunk(2, -1)
        return self._split(k), self._split(v)

    def attend(self, q: torch.Tensor, kv: KeyValue, mask: torch.Tensor | None) -> torch.Tensor:
        """Attention of queries (B, H, S, D/H) over `kv`, projected back to (B, S, D)."""
        b, h, s, e = q.shape
        y = F.scaled_dot_product_attention(
            q, kv[0], kv[1], attn_mask=mask, dropout_p=self.dropout if self.training else 0.0
        )
        return self.drop(self.out(y.transpose(1, 2).reshape(b, s, h * e)))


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


class CrossBlock(nn.Module):
    """Cross-attention to a memory, then feed-forward (pre-norm, residual).

    Split into queries, memory and the rest so that a memory which depends only on the
    instruction is projected once per episode, not once per step."""

    def __init__(self, hidden: int, heads: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        self._add_cross(hidden, heads, ff_dim, dropout)

    def _add_cross(self, hidden: int, heads: int, ff_dim: int, dropout: float) -> None:
        self.ln_cross = nn.LayerNorm(hidden)
        self.ln_memory = nn.LayerNorm(hidden)
        self.cross_attn = Attention(hidden, heads, dropout)
        self.ln_ff = nn.LayerNorm(hidden)
        self.ff = FeedForward(hidden, ff_dim, dropout)

    def cross_attend(
        self, x: torch.Tensor, memory: torch.Tensor, memory_mask: torch.Tensor | None
    ) -> torch.Tensor:
        return self.cross_from(x, self.cross_queries(x), self.cross_memory(memory), memory_mask)

    def cross_queries(self, x: torch.Tensor) -> torch.Tensor:
        return self.cross_attn.queries(self.ln_cross(x))

    def cross_memory(self, memory: torch.Tensor) -> KeyValue:
        return self.cross_attn.keys_values(self.ln_memory(memory))

    def cross_from(
        self, x: torch.Tensor, queries: torch.Tensor, memory: KeyValue,
        memory_mask: torch.Tensor | None,
    ) -> torch.Tensor:
        """`cross_attend` from precomputed queries (of x) and memory keys/values."""
        x = x + self.cross_attn.attend(queries, memory, memory_mask)
        return x + self.ff(self.ln_ff(x))


class CrossModalBlock(CrossBlock):
    """Self-attention within a modality, then cross-attention to the other, then feed-forward.

    Split into `self_attend` and `cross_attend` (and that into queries, memory and the rest) so
    the CMT can compute what depends only on the instruction once per episode, not once per
    step, and run the last layer's cross-attention and feed-forward for the [CLS] token alone.
    """

    def __init__(self, hidden: int, heads: int, ff_dim: int, dropout: float) -> None:
        nn.Module.__init__(self)  # self-attention first: the parameter (and init) order of old runs
        self.ln_self = nn.LayerNorm(hidden)
        self.self_attn = Attention(hidden, heads, dropout)
        self._add_cross(hidden, heads, ff_dim, dropout)

    def self_attend(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        return x + self.self_attn(self.ln_self(x), mask=mask)[0]


class FeatureNorm(nn.Module):
    """(x - mean) / std over the first `dim` channels of x (..., dim[+k]); the rest (angles) pass.

    Why: view features of different sources live on different scales (sparse geometry channels,
    ResNet activations), and a transformer trained from scratch starts best from inputs of mean 0
    and variance 1. The statistics are buffers, so they travel in the checkpoint's safetensors, are
    restored by every loader and are constants of the exported ONNX step. Until `set_statistics`
    they are 0 and 1 (the identity); train/config.build_model sets the train split's.
    """

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def set_statistics(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Use per-channel `mean` and `std` (dim,); ValueError for another shape, non-finite values
        or a std that is not positive."""
        for name, value in (("mean", mean), ("std", std)):
            if tuple(value.shape) != tuple(self.mean.shape) or not bool(torch.isfinite(value).all()):
                raise ValueError(f"FeatureNorm: {name} must be {tuple(self.mean.shape)} and finite, "
                                 f"got shape {tuple(value.shape)}")
        if not bool((std > 0).all()):
            raise ValueError("FeatureNorm: std must be > 0 in every channel")
        with torch.no_grad():
            self.mean.copy_(mean)
            self.std.copy_(std)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        dim = self.mean.shape[0]
        normed = (x[..., :dim] - self.mean) / self.std
        return normed if x.shape[-1] == dim else torch.cat([normed, x[..., dim:]], dim=-1)


def init_normal(model: nn.Module, std: float, keep: tuple[nn.Module, ...] = ()) -> None:
    """Re-initialise `model`: Linear and Embedding weights ~ N(0, std), Linear biases 0, LayerNorm
    weight 1 and bias 0 (BERT's, HAMT's and DUET's initialisation, std 0.02), except the modules in
    `keep` (pretrained tables); other modules (LSTMs, learned vectors) keep theirs."""
    kept = {id(module) for module in keep}
    with torch.no_grad():
        for module in model.modules():
            if id(module) in kept:
                continue
            if isinstance(module, (nn.Linear, nn.Embedding)):
                nn.init.normal_(module.weight, std=std)
                if isinstance(module, nn.Linear) and module.bias is not None:
                    nn.init.zeros_(module.bias)
            elif isinstance(module, nn.LayerNorm) and module.elementwise_affine:
                nn.init.ones_(module.weight)
                if module.bias is not None:
                    nn.init.zeros_(module.bias)


def key_mask(valid: torch.Tensor) -> torch.Tensor:
    """(B, S) bool valid keys -> (B, 1, 1, S) attention mask broadcast over heads and queries."""
    return valid[:, None, None, :]


def causal_mask(length: int, device: torch.device) -> torch.Tensor:
    """(S, S) lower-triangular bool: position i attends to positions 0..i."""
    return torch.ones(length, length, dtype=torch.bool, device=device).tril()
