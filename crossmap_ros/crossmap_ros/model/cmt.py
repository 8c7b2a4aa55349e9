"""CrossMap Transformer (CMT): language encoder, visual encoder and causal action decoder.

Interface (stable; changes are listed at the end of this docstring). B batch, T steps, C padded
candidate edges, F view feature size, L = 42 tokens, D = config.hidden.

    NavBatch(input_ids (B,L) long, attention_mask (B,L) bool, views (B,T,36,F),
             view_angles (B,T,36,4), cand_feats (B,T,C,F), cand_angles (B,T,C,5),
             cand_mask (B,T,C) bool, action_inputs (B,T,F+5), step_mask (B,T) bool)
    model = CrossMapTransformer(config, pretrained_words=None)
    model(batch, mask_actions=None) -> NavOutput(logits (B,T,1+C), o_a (B,T,D), mask_logits)
    model.encode_text(input_ids, attention_mask) -> TextMemory
    model.step(text, views (B,36,F), view_angles (B,36,4), cand_feats (B,C,F),
               cand_angles (B,C,5), cand_mask (B,C), action_input (B,F+5), cache=None)
        -> (logits (B,1+C), o_a (B,D), ActionCache)
    model.action_features(action_inputs (B,T,F+5), step_mask (B,T), trainable=False) -> o_a (B,T,D)

Logits: index 0 = STOP, 1 + j = candidate j; padded candidates are -inf. `step_mask` must be a
prefix (steps 0..len-1 valid); the encoders only run on valid steps, and outputs at padded steps
are not meaningful (targets there must be -100). action_inputs[:, t] is the token of the action
taken at step t-1 (view feature toward the traversed edge ++ [cos th, sin th, cos ph, sin ph,
rho] relative to the heading at step t-1); action_inputs[:, 0] is zeros (start). All angle
inputs are encoded by `world.geometry` (view_angle_features_batch, candidate_angle_features_batch),
the one encoder that the training env, the robot's step and the speaker's path tokens share.

Cross-modal path masking (pre-training), precisely: the action token at position m >= 1 is the
ground-truth action a(m-1) = targets[:, m-1] taken at step m-1. Masking replaces that token's
projected feature by a learned [MASK] vector (the position embedding stays). The output h_a(m)
at the masked position sees, through the causal mask, the earlier actions a(0..m-2), [MASK], and
the language/visual context of step m (the node reached by the masked action). It predicts a(m-1)
by dot product against STOP and the candidates of step m-1 (cand_feats[:, m-1]), i.e.
mask_logits[:, m] = scores of h_a(m) over step m-1's 1+C options, target targets[:, m-1].
Eligible positions m: 1 <= m, step m valid and targets[:, m-1] a candidate (>= 1). Each eligible
position is masked with probability mask_prob (independently; an episode may have none), and the
output at a masked position is scored only on the masked action (train/losses.pretrain_loss).

Environment dropout (Table 1, 0.4): one feature-channel mask per episode, shared by all views,
candidates and action tokens of that episode (as in EnvDrop: the same "environment" is seen
differently); in `step` the mask is drawn in `encode_text` and kept in TextMemory.

Changes since the first commit: class attribute `supports_path_masking` (True here, False on
the Seq2Seq baseline, which has the same interface otherwise); public `action_features` (o_a of
an action-token sequence alone, what the speaker reads), which the speaker used to rebuild from
the decoder's private parts; its `trainable` switch (DBT's mutual training); `sample_path_mask`
no longer forces one mask per episode; `masked_path_loss` removed (it never trained: the one
path-masking loss is `train/losses.path_masking_loss`, which scores masking and teacher forcing in
one forward); the `word_attention` option (the decoder also attends
to the word states; off by default, so the paper's model and old checkpoints are unchanged) and
its `word_attention_layer` (where in the decoder; old checkpoints keep the second layer); the
`init_std` and `normalize_features` options (issue 24; off by default, so old checkpoints load and
run unchanged): with the latter every view-feature input (views, cand_feats, the first F channels
of action tokens, in `forward`, `step` and `action_features`) is standardised by the buffers
`view_norm.mean`/`view_norm.std` before environment dropout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch
import torch.nn.functional as F
from torch import nn

from ..world.geometry import EDGE_ANGLE_DIM, VIEW_ANGLE_DIM
from .config import CMTConfig
from .language import SubwordEmbedding
from .layers import CrossBlock, CrossModalBlock, FeatureNorm, KeyValue, SelfBlock, causal_mask, init_normal, key_mask


@dataclass
class NavBatch:
    """A teacher-forced batch of B episodes of up to T steps (see module docstring)."""

    input_ids: torch.Tensor
    attention_mask: torch.Tensor
    views: torch.Tensor
    view_angles: torch.Tensor
    cand_feats: torch.Tensor
    cand_angles: torch.Tensor
    cand_mask: torch.Tensor
    action_inputs: torch.Tensor
    step_mask: torch.Tensor

    def to(self, device: torch.device | str) -> NavBatch:
        return NavBatch(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})


@dataclass
class NavOutput:
    logits: torch.Tensor  # (B, T, 1+C)
    o_a: torch.Tensor  # (B, T, D) first action-decoder layer output (the speaker's input)
    mask_logits: torch.Tensor | None  # (B, T, 1+C) over step t-1's options; None unless masking


@dataclass
class TextMemory:
    """What depends on the instruction alone, computed once per episode and reused every step:
    the word states after layer 1's self-attention, their layer-1 cross-attention queries (of
    [CLS] only when layer 1 is the last layer) and their keys/values for the views' layer-1
    cross-attention."""

    states: torch.Tensor  # (B, L, D)
    mask: torch.Tensor  # (B, L) bool
    env_mask: torch.Tensor | None  # (B, F) environment-dropout scale, None in eval
    queries: torch.Tensor  # (B, H, L or 1, D/H)
    memory: KeyValue  # (B, H, L, D/H) each
    word_memory: KeyValue | None = None
    """The decoder's word keys/values (B, H, L, D/H) each; None unless config.word_attention."""

    def select(self, index: torch.Tensor) -> TextMemory:
        """Rows `index` (e.g. the episodes still running, or the episode of each step)."""
        env = None if self.env_mask is None else self.env_mask[index]
        memory = (self.memory[0][index], self.memory[1][index])
        words = None if self.word_memory is None else (self.word_memory[0][index], self.word_memory[1][index])
        return TextMemory(self.states[index], self.mask[index], env, self.queries[index], memory, words)


@dataclass
class ActionCache:
    """Keys/values of both action-decoder layers for steps 0..length-1."""

    layers: list[KeyValue]

    @property
    def length(self) -> int:
        return self.layers[0][0].shape[2]

    def select(self, index: torch.Tensor) -> ActionCache:
        return ActionCache([(k[index], v[index]) for k, v in self.layers])


def apply_env_mask(x: torch.Tensor, env: torch.Tensor | None, view_dim: int) -> torch.Tensor:
    """Scale the first `view_dim` channels of x (B, ..., F[+k]) by the episode's env mask (B, F).

    Shared by the CMT and the Seq2Seq baseline, so both see the same environment dropout."""
    if env is None:
        return x
    env = env.to(x.dtype).view(env.shape[0], *([1] * (x.dim() - 2)), view_dim)
    return torch.cat([x[..., :view_dim] * env, x[..., view_dim:]], dim=-1)


def _shift(x: torch.Tensor) -> torch.Tensor:
    """x[:, t-1] at position t along the step axis (zeros at t = 0)."""
    return torch.cat([torch.zeros_like(x[:, :1]), x[:, :-1]], dim=1)


class CrossMapTransformer(nn.Module):
    """The CMT of Magassouba, Sugiura and Kawai; see the module docstring for the contract."""

    supports_path_masking = True

    def __init__(self, config: CMTConfig, pretrained_words: bool | None = None) -> None:
        """`pretrained_words` overrides config.pretrained_words (False when loading weights)."""
        super().__init__()
        self.config = c = config
        d = c.hidden
        self.words = SubwordEmbedding.for_config(c, d, pretrained_words)
        self.view_in = nn.Linear(c.view_dim + VIEW_ANGLE_DIM, d)
        self.view_cls = nn.Parameter(torch.zeros(d))
        self.lang_layers = nn.ModuleList(
            CrossModalBlock(d, c.heads, c.ff_dim, c.dropout) for _ in range(c.layers)
        )
        self.vis_layers = nn.ModuleList(
            CrossModalBlock(d, c.heads, c.ff_dim, c.dropout) for _ in range(c.layers)
        )
        self.lang_ln = nn.LayerNorm(d)
        self.vis_ln = nn.LayerNorm(d)

        self.action_in = nn.Linear(c.view_dim + EDGE_ANGLE_DIM, d)
        self.action_pos = nn.Embedding(c.max_actions, d)
        self.mask_token = nn.Parameter(torch.zeros(d))
        self.action_layer1 = SelfBlock(d, c.heads, c.ff_dim, c.dropout)
        self.fuse = nn.Linear(3 * d, d)
        self.action_layer2 = SelfBlock(d, c.heads, c.ff_dim, c.dropout)
        self.word_attention = CrossBlock(d, c.heads, c.ff_dim, c.dropout) if c.word_attention else None
        self.action_ln = nn.LayerNorm(d)
        self.cand_in = nn.Linear(c.view_dim + EDGE_ANGLE_DIM, d)
        self.stop = nn.Parameter(torch.zeros(d))
        self.drop = nn.Dropout(c.dropout)
        for p in (self.view_cls, self.mask_token, self.stop):
            nn.init.normal_(p, std=0.02)
        self.view_norm = FeatureNorm(c.view_dim) if c.normalize_features else None
        if c.init_std > 0:
            init_normal(self, c.init_std, keep=self.words.pretrained_parts())

    # ----- encoders -------------------------------------------------------------------------
    def encode_text(self, input_ids: torch.Tensor, attention_mask: torch.Tensor) -> TextMemory:
        """Embed the instruction and run layer 1's self-attention (it does not see the views)."""
        input_ids, mask = self._drop_padding_columns(input_ids, attention_mask.bool())
        first_lang, first_vis = self.lang_layers[0], self.vis_layers[0]
        states = first_lang.self_attend(self.words(input_ids), key_mask(mask))
        queries = first_lang.cross_queries(states[:, :1] if self.config.layers == 1 else states)
        env = None
        if self.training and self.config.env_dropout > 0:
            keep = 1.0 - self.config.env_dropout
            shape = (input_ids.shape[0], self.config.view_dim)
            env = torch.bernoulli(torch.full(shape, keep, device=states.device)) / keep
        words = None if self.word_attention is None else self.word_attention.cross_memory(states)
        return TextMemory(states, mask, env, queries, first_vis.cross_memory(states), words)

    @staticmethod
    def _drop_padding_columns(
        input_ids: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Drop the token columns that are padding in every row: no query reads them and every
        key mask hides them, so outputs are unchanged, and a short spoken command costs a
        fraction of a 42-token one at every step."""
        used = mask.any(dim=0).nonzero()
        length = int(used.max()) + 1 if len(used) else 1
        return input_ids[:, :length], mask[:, :length]

    def _encode_step(
        self, text: TextMemory, views: torch.Tensor, view_angles: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """N step contexts -> (h_l0, h_v0), each (N, D): co-attention between words and views.

        Layer i: self-attention in each modality (layer 1's over the words is in `text`), then
        each attends to the other's self-attended states, then feed-forward. Only the [CLS]
        outputs of the last layer are read, so its cross-attention and feed-forward run for
        [CLS] alone (its self-attention still runs over all tokens: they are the memory)."""
        n = views.shape[0]
        v = self.view_in(torch.cat([views, view_angles], dim=-1))
        v = self.drop(torch.cat([self.view_cls.expand(n, 1, -1), v], dim=1))
        tmask = key_mask(text.mask)
        lang = text.states
        last = self.config.layers - 1
        for i, (lang_layer, vis_layer) in enumerate(zip(self.lang_layers, self.vis_layers)):
            v = vis_layer.self_attend(v, None)
            if i == 0:
                lang_queries, lang_memory = text.queries, text.memory
            else:
                lang = lang_layer.self_attend(lang, tmask)
                lang_queries = lang_layer.cross_queries(lang[:, :1] if i == last else lang)
                lang_memory = vis_layer.cross_memory(lang)
            lang_in, v_in = (lang[:, :1], v[:, :1]) if i == last else (lang, v)
            lang, v = (
                lang_layer.cross_from(lang_in, lang_queries, lang_layer.cross_memory(v), None),
                vis_layer.cross_from(v_in, vis_layer.cross_queries(v_in), lang_memory, tmask),
            )
        return self.lang_ln(lang[:, 0]), self.vis_ln(v[:, 0])

    def _normalize(self, x: torch.Tensor) -> torch.Tensor:
        """View features (..., F[+k]) standardised by the train split's statistics when
        config.normalize_features (unchanged otherwise)."""
        return x if self.view_norm is None else self.view_norm(x)

    def _visual(self, x: torch.Tensor, env: torch.Tensor | None) -> torch.Tensor:
        """A view-feature input as the model reads it: normalised, then environment dropout (a
        dropped channel reads as the train mean)."""
        return apply_env_mask(self._normalize(x), env, self.config.view_dim)

    # ----- action decoder -------------------------------------------------------------------
    def _score(
        self, h: torch.Tensor, cand_feats: torch.Tensor, cand_angles: torch.Tensor,
        cand_mask: torch.Tensor,
    ) -> torch.Tensor:
        """h (..., D) dot [STOP, candidates] (..., 1+C, D), scaled; padded candidates -inf."""
        cands = self.cand_in(torch.cat([cand_feats, cand_angles], dim=-1))
        keys = torch.cat([self.stop.expand(*cands.shape[:-2], 1, -1), cands], dim=-2)
        logits = (keys @ h.unsqueeze(-1)).squeeze(-1) / math.sqrt(h.shape[-1])
        valid = F.pad(cand_mask.bool(), (1, 0), value=True)  # STOP is always valid
        return logits.masked_fill(~valid, float("-inf"))

    def _attend_words(self, y: torch.Tensor, text: TextMemory, layer: int) -> torch.Tensor:
        """y (B, T, D) after action-decoder layer `layer` (1: the fuse, 2: the second causal
        layer), cross-attending to the instruction's layer-1 word states when config.word_attention
        places it there (unchanged otherwise)."""
        if self.word_attention is None or layer != self.config.word_attention_layer:
            return y
        assert text.word_memory is not None
        return self.word_attention.cross_from(
            y, self.word_attention.cross_queries(y), text.word_memory, key_mask(text.mask)
        )

    def _action_tokens(
        self, action_inputs: torch.Tensor, start: int, mask_actions: torch.Tensor | None
    ) -> torch.Tensor:
        x = self.action_in(action_inputs)
        if mask_actions is not None:
            x = torch.where(mask_actions.unsqueeze(-1), self.mask_token.to(x.dtype), x)
        pos = torch.arange(start, start + x.shape[1], device=x.device)
        return self.drop(x + self.action_pos(pos))

    def _first_action_layer(
        self, action_inputs: torch.Tensor, mask_actions: torch.Tensor | None
    ) -> torch.Tensor:
        """o_a (B, T, D): the causal first action-decoder layer over a whole action sequence."""
        x = self._action_tokens(action_inputs, 0, mask_actions)
        o_a, _ = self.action_layer1(x, mask=causal_mask(x.shape[1], x.device))
        return o_a

    def action_features(
        self, action_inputs: torch.Tensor, step_mask: torch.Tensor, trainable: bool = False
    ) -> torch.Tensor:
        """o_a (B, T, D) of action tokens (B, T, F+5), zero at padded steps.

        The speaker's input. o_a depends on the action tokens only (the layer is causal
        self-attention over them), so no instruction or panorama is needed: a path's tokens
        (`describe.path_action_tokens`, or a training rollout's action_inputs) are enough.
        By default in eval mode and without gradient (describing; the training mode is restored
        afterwards). `trainable=True` keeps the model's mode and the graph, so a loss on o_a
        trains the CMT's first action layer (DBT's mutual training); environment dropout, drawn
        per instruction in `encode_text`, does not apply to it."""
        action_inputs = self._normalize(action_inputs)
        if trainable:
            o_a = self._first_action_layer(action_inputs, None)
        else:
            was_training = self.training
            self.eval()
            try:
                with torch.no_grad():
                    o_a = self._first_action_layer(action_inputs, None)
            finally:
                self.train(was_training)
        return o_a * step_mask.unsqueeze(-1)

    def forward(self, batch: NavBatch, mask_actions: torch.Tensor | None = None) -> NavOutput:
        """Teacher-forced: all T steps at once, encoders on the valid B*T step contexts."""
        b, t = batch.step_mask.shape
        if t > self.config.max_actions:
            raise ValueError(f"{t} steps exceed config.max_actions={self.config.max_actions}")
        text = self.encode_text(batch.input_ids, batch.attention_mask)
        views = self._visual(batch.views, text.env_mask)
        cand_feats = self._visual(batch.cand_feats, text.env_mask)
        actions = self._visual(batch.action_inputs, text.env_mask)

        bi, ti = batch.step_mask.bool().nonzero(as_tuple=True)
        h_l, h_v = self._encode_step(text.select(bi), views[bi, ti], batch.view_angles[bi, ti])
        valid_context = torch.cat([h_l, h_v], dim=-1)
        context = valid_context.new_zeros(b * t, valid_context.shape[-1])
        context = context.index_copy(0, bi * t + ti, valid_context).view(b, t, -1)

        o_a = self._first_action_layer(actions, mask_actions)
        fused = self._attend_words(self.fuse(torch.cat([o_a, context], dim=-1)), text, 1)
        y, _ = self.action_layer2(fused, mask=causal_mask(t, views.device))
        h_a = self.action_ln(self._attend_words(y, text, 2))
        logits = self._score(h_a, cand_feats, batch.cand_angles, batch.cand_mask)
        mask_logits = None
        if mask_actions is not None:  # position m scores the options of step m-1
            mask_logits = self._score(
                h_a, _shift(cand_feats), _shift(batch.cand_angles), _shift(batch.cand_mask)
            )
        return NavOutput(logits, o_a, mask_logits)

    def sample_path_mask(
        self, batch: NavBatch, targets: torch.Tensor, mask_prob: float,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """(B, T) bool positions to mask: Bernoulli(mask_prob) over the eligible positions (see
        module docstring). None is forced (an episode may have none): a forced one per episode
        masked short episodes far above mask_prob."""
        b, t = targets.shape
        eligible = torch.zeros_like(batch.step_mask, dtype=torch.bool)
        eligible[:, 1:] = batch.step_mask[:, 1:].bool() & (targets[:, :-1] >= 1)
        r = torch.rand(b, t, generator=generator, device=generator.device if generator else None)
        return eligible & (r.to(targets.device) < mask_prob)

    # ----- step-by-step rollout -------------------------------------------------------------
    def step(
        self,
        text: TextMemory,
        views: torch.Tensor,
        view_angles: torch.Tensor,
        cand_feats: torch.Tensor,
        cand_angles: torch.Tensor,
        cand_mask: torch.Tensor,
        action_input: torch.Tensor,
        cache: ActionCache | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, ActionCache]:
        """One step for B episodes; the action decoder reuses the cached keys/values."""
        t = 0 if cache is None else cache.length
        if t >= self.config.max_actions:
            raise ValueError(f"step {t} exceeds config.max_actions={self.config.max_actions}")
        views = self._visual(views, text.env_mask)
        cand_feats = self._visual(cand_feats, text.env_mask)
        action_input = self._visual(action_input, text.env_mask)
        h_l, h_v = self._encode_step(text, views, view_angles)
        x = self._action_tokens(action_input.unsqueeze(1), t, None)
        o_a, kv1 = self.action_layer1(x, past=None if cache is None else cache.layers[0])
        y = self._attend_words(self.fuse(torch.cat([o_a[:, 0], h_l, h_v], dim=-1)).unsqueeze(1), text, 1)
        y, kv2 = self.action_layer2(y, past=None if cache is None else cache.layers[1])
        y = self._attend_words(y, text, 2)
        logits = self._score(self.action_ln(y[:, 0]), cand_feats, cand_angles, cand_mask)
        return logits, o_a[:, 0], ActionCache([kv1, kv2])
