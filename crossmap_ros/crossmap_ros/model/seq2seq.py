"""Seq2Seq LSTM agent (Anderson et al. 2018) in the panoramic action space: the baseline.

Same interface as the CMT (NavBatch in, NavOutput out; encode_text + step for rollouts) so one
trainer trains both. Differences from the original: MiniLM subwords instead of a word vocabulary,
and candidate edges scored by dot product (panoramic action space) instead of 6 low-level actions.

  encoder:  subword embeddings -> LSTM over the instruction -> context c_1..c_L, initial (h, c)
  step t:   v_t   = attention of h_{t-1} over the 36 views (feature ++ relative angles)
            h_t   = LSTMCell([action embedding of a(t-1) ; v_t], h_{t-1})
            h~_t  = tanh(W [attention of h_t over c_1..c_L ; h_t])
            logits = h~_t . [STOP ; projected candidates]
No path masking: `supports_path_masking` is False (masking needs the CMT's causal decoder).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..world.geometry import EDGE_ANGLE_DIM, VIEW_ANGLE_DIM
from .cmt import NavBatch, NavOutput, apply_env_mask
from .config import Seq2SeqConfig
from .language import SubwordEmbedding
from .layers import FeatureNorm, init_normal


@dataclass
class Seq2SeqText:
    context: torch.Tensor  # (B, L, H) encoder outputs
    mask: torch.Tensor  # (B, L) bool
    h0: torch.Tensor  # (B, H)
    c0: torch.Tensor  # (B, H)
    env_mask: torch.Tensor | None  # (B, F) environment-dropout scale

    def select(self, index: torch.Tensor) -> Seq2SeqText:
        env = None if self.env_mask is None else self.env_mask[index]
        return Seq2SeqText(
            self.context[index], self.mask[index], self.h0[index], self.c0[index], env
        )


@dataclass
class Seq2SeqCache:
    h: torch.Tensor
    c: torch.Tensor
    length: int

    def select(self, index: torch.Tensor) -> Seq2SeqCache:
        return Seq2SeqCache(self.h[index], self.c[index], self.length)


def _attend(query: torch.Tensor, keys: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Dot-product soft attention: query (B, H), keys (B, S, H) -> (B, H)."""
    scores = (keys @ query.unsqueeze(-1)).squeeze(-1) / math.sqrt(query.shape[-1])
    if mask is not None:
        scores = scores.masked_fill(~mask, float("-inf"))
    return (scores.softmax(-1).unsqueeze(1) @ keys).squeeze(1)


class Seq2SeqAgent(nn.Module):
    supports_path_masking = False

    def __init__(self, config: Seq2SeqConfig, pretrained_words: bool | None = None) -> None:
        super().__init__()
        self.config = c = config
        h = c.hidden
        self.words = SubwordEmbedding.for_config(c, c.word_dim, pretrained_words)
        self.encoder = nn.LSTM(c.word_dim, h, batch_first=True)
        self.init_h = nn.Linear(h, h)
        self.init_c = nn.Linear(h, h)
        self.view_in = nn.Linear(c.view_dim + VIEW_ANGLE_DIM, h)
        self.action_in = nn.Linear(c.view_dim + EDGE_ANGLE_DIM, h)
        self.decoder = nn.LSTMCell(2 * h, h)
        self.out = nn.Linear(2 * h, h)
        self.cand_in = nn.Linear(c.view_dim + EDGE_ANGLE_DIM, h)
        self.stop = nn.Parameter(torch.randn(h) * 0.02)
        self.drop = nn.Dropout(c.dropout)
        self.view_norm = FeatureNorm(c.view_dim) if c.normalize_features else None
        if c.init_std > 0:
            init_normal(self, c.init_std, keep=self.words.pretrained_parts())

    def encode_text(self, input_ids: torch.Tensor, attention_mask: torch.Tensor) -> Seq2SeqText:
        mask = attention_mask.bool()
        lengths = mask.sum(1).clamp(min=1).cpu()
        packed = nn.utils.rnn.pack_padded_sequence(
            self.words(input_ids), lengths, batch_first=True, enforce_sorted=False
        )
        out, (h, c) = self.encoder(packed)
        context, _ = nn.utils.rnn.pad_packed_sequence(
            out, batch_first=True, total_length=input_ids.shape[1]
        )
        env = None
        if self.training and self.config.env_dropout > 0:
            keep = 1.0 - self.config.env_dropout
            shape = (input_ids.shape[0], self.config.view_dim)
            env = torch.bernoulli(torch.full(shape, keep, device=context.device)) / keep
        return Seq2SeqText(
            self.drop(context), mask, torch.tanh(self.init_h(h[-1])), self.init_c(c[-1]), env
        )

    def _visual(self, x: torch.Tensor, env: torch.Tensor | None) -> torch.Tensor:
        """A view-feature input as the CMT reads it: normalised when config.normalize_features,
        then environment dropout."""
        return apply_env_mask(x if self.view_norm is None else self.view_norm(x), env, self.config.view_dim)

    def step(
        self,
        text: Seq2SeqText,
        views: torch.Tensor,
        view_angles: torch.Tensor,
        cand_feats: torch.Tensor,
        cand_angles: torch.Tensor,
        cand_mask: torch.Tensor,
        action_input: torch.Tensor,
        cache: Seq2SeqCache | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, Seq2SeqCache]:
        """One decoder step; `cache` is the LSTM state. Returns logits (B,1+C), h~ (B,H), state."""
        t = 0 if cache is None else cache.length
        if t >= self.config.max_actions:
            raise ValueError(f"step {t} exceeds config.max_actions={self.config.max_actions}")
        h, c = (text.h0, text.c0) if cache is None else (cache.h, cache.c)
        views = self._visual(views, text.env_mask)
        cand_feats = self._visual(cand_feats, text.env_mask)
        action_input = self._visual(action_input, text.env_mask)
        v = _attend(h, self.drop(self.view_in(torch.cat([views, view_angles], -1))), None)
        x = torch.cat([self.drop(self.action_in(action_input)), v], dim=-1)
        h, c = self.decoder(x, (h, c))
        ctx = _attend(h, text.context, text.mask)
        h_tilde = self.drop(torch.tanh(self.out(torch.cat([ctx, h], dim=-1))))
        cands = self.cand_in(torch.cat([cand_feats, cand_angles], dim=-1))
        keys = torch.cat([self.stop.expand(cands.shape[0], 1, -1), cands], dim=1)
        logits = (keys @ h_tilde.unsqueeze(-1)).squeeze(-1) / math.sqrt(h_tilde.shape[-1])
        valid = F.pad(cand_mask.bool(), (1, 0), value=True)  # STOP is always valid
        return logits.masked_fill(~valid, float("-inf")), h_tilde, Seq2SeqCache(h, c, t + 1)

    def forward(self, batch: NavBatch, mask_actions: torch.Tensor | None = None) -> NavOutput:
        """Teacher-forced unroll over T steps (recurrent, so sequential)."""
        if mask_actions is not None:
            raise ValueError("Seq2SeqAgent has no cross-modal path masking")
        text = self.encode_text(batch.input_ids, batch.attention_mask)
        cache, logits, states = None, [], []
        for t in range(batch.step_mask.shape[1]):
            lg, s, cache = self.step(
                text, batch.views[:, t], batch.view_angles[:, t], batch.cand_feats[:, t],
                batch.cand_angles[:, t], batch.cand_mask[:, t], batch.action_inputs[:, t], cache,
            )
            logits.append(lg)
            states.append(s)
        return NavOutput(torch.stack(logits, 1), torch.stack(states, 1), None)

