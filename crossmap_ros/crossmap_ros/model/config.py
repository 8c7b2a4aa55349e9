"""Model configurations as dataclasses, with paper and CPU presets and a validated JSON round-trip.

Every model is built from exactly one config object, and checkpoints store it as JSON, so a
config must survive `from_dict(to_dict())` unchanged and reject anything it does not understand.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, TypeVar

MINILM_VOCAB_SIZE = 30522
MINILM_DIM = 384
MAX_TOKENS = 42  # 40 subwords + CLS + SEP(EOS)
COMPUTE_PRECISIONS = ("fp32", "bf16", "fp16")  # what the matrix products run in; weights stay fp32
PRECISIONS = ("auto", *COMPUTE_PRECISIONS)  # what a user asks for (model/precision.py resolves auto)
INITIAL_O_A = "cmt_o_a_init"
"""Speaker features: the o_a of a CMT as seeded and never trained (DBT's control of an input that
never moves; the speaker keeps that CMT beside it, model/describe.py)."""
MINILM_POSITIONS = 512  # MiniLM's position embeddings: the longest instruction it can start from

T = TypeVar("T", bound="_JsonConfig")


class _JsonConfig:
    """to_dict/from_dict shared by all configs; from_dict names unknown and missing fields."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls: type[T], data: dict[str, Any]) -> T:
        if not isinstance(data, dict):
            raise ValueError(f"{cls.__name__}: expected a JSON object, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        required = {
            f.name
            for f in dataclasses.fields(cls)  # type: ignore[arg-type]
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        }
        unknown = sorted(set(data) - names)
        missing = sorted(required - set(data))
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown field(s) {unknown}")
        if missing:
            raise ValueError(f"{cls.__name__}: missing field(s) {missing}")
        return cls(**data)


def _check_heads(name: str, hidden: int, heads: int) -> None:
    if hidden <= 0 or heads <= 0 or hidden % heads:
        raise ValueError(f"{name}: hidden ({hidden}) must be a positive multiple of heads ({heads})")


def _check_words(name: str, config: Any) -> None:
    """MiniLM's pretrained subwords fix the vocabulary and width of the word embedding."""
    limit = MINILM_POSITIONS if config.pretrained_words else None
    if config.max_tokens < 3 or (limit and config.max_tokens > limit):
        raise ValueError(f"{name}: max_tokens must be in [3, {limit or 'inf'}] (CLS, a subword, SEP), got {config.max_tokens}")
    if config.pretrained_words and (
        config.word_dim != MINILM_DIM or config.vocab_size != MINILM_VOCAB_SIZE
    ):
        raise ValueError(
            f"{name}: MiniLM embeddings are {MINILM_VOCAB_SIZE}x{MINILM_DIM}, "
            f"config asks for {config.vocab_size}x{config.word_dim}"
        )


def _check_recipe(name: str, config: Any) -> None:
    """The optional training-recipe fields of issue 24 (init_std, normalize_features)."""
    std = config.init_std
    if isinstance(std, bool) or not isinstance(std, (int, float)) or not 0.0 <= std < 1.0:
        raise ValueError(f"{name}: init_std must be a number in [0, 1) (0: PyTorch's initialisation), got {std!r}")
    if not isinstance(config.normalize_features, bool):
        raise ValueError(f"{name}: normalize_features must be true or false, got {config.normalize_features!r}")


@dataclass
class CMTConfig(_JsonConfig):
    """CrossMap Transformer hyper-parameters (Table 1 of the paper for `paper()`)."""

    view_dim: int  # F: per-view feature size (semantic ++ low-level features)
    hidden: int = 384
    heads: int = 12
    ff_dim: int = 1534  # "1534" as printed in Table 1
    layers: int = 2  # layers of the language and of the visual encoder
    dropout: float = 0.1
    env_dropout: float = 0.4  # feature-channel dropout on visual inputs, one mask per episode
    max_tokens: int = MAX_TOKENS
    max_actions: int = 20  # action-sequence positions (steps) per episode
    vocab_size: int = MINILM_VOCAB_SIZE
    word_dim: int = MINILM_DIM  # subword embedding size; projected to `hidden` when different
    pretrained_words: bool = True  # initialise subword/position embeddings from MiniLM
    freeze_words: bool = False
    word_attention: bool = False
    """The action decoder also cross-attends to the instruction's word states after each step's
    self-attention (an option of issue 13, off in every preset): in the paper it reads only one
    [CLS] summary per step, which nothing ties to progress through the instruction."""
    word_attention_layer: int = 2
    """Where that cross-attention sits: 2, after the second causal layer (the first variant
    measured: a step cannot see what earlier steps read); 1, between the fuse and the second
    causal layer, so each step's self-attention sees the words every earlier step attended to,
    as a recurrent decoder carries its attention forward."""
    init_std: float = 0.0
    """Initialise every Linear and Embedding weight from N(0, init_std), biases to 0 and LayerNorms
    to 1/0 (layers.init_normal; 0.02 in HAMT and DUET); the pretrained MiniLM tables are kept.
    0: PyTorch's default initialisation, as before the field existed."""
    normalize_features: bool = False
    """Standardise every view-feature input (panorama views, candidates, the feature part of action
    tokens) by the train split's per-channel mean and std, stored as the model's buffers
    `view_norm.mean`/`view_norm.std` (train/config.build_model computes them), so every loader and
    the ONNX step apply them. False: raw features, as before the field existed."""

    def __post_init__(self) -> None:
        _check_heads("CMTConfig", self.hidden, self.heads)
        if self.view_dim <= 0 or self.layers <= 0 or self.max_actions <= 0:
            raise ValueError("CMTConfig: view_dim, layers and max_actions must be positive")
        if not 0.0 <= self.dropout < 1.0 or not 0.0 <= self.env_dropout < 1.0:
            raise ValueError("CMTConfig: dropout rates must lie in [0, 1)")
        if self.word_attention_layer not in (1, 2):
            raise ValueError(f"CMTConfig: word_attention_layer must be 1 or 2, not {self.word_attention_layer}")
        _check_words("CMTConfig", self)
        _check_recipe("CMTConfig", self)

    @classmethod
    def paper(cls, view_dim: int) -> CMTConfig:
        """Table 1: 2 layers, d=384, 12 heads, ff 1534, dropout 0.1, env dropout 0.4."""
        return cls(view_dim=view_dim)

    @classmethod
    def small(cls, view_dim: int) -> CMTConfig:
        """CPU-sized: d=128, 4 heads, ff 512, frozen MiniLM words projected 384 -> 128."""
        return cls(view_dim=view_dim, hidden=128, heads=4, ff_dim=512, freeze_words=True)


@dataclass
class Seq2SeqConfig(_JsonConfig):
    """Seq2Seq LSTM baseline (Anderson et al. 2018) in the panoramic action space."""

    view_dim: int
    hidden: int = 512
    dropout: float = 0.5
    env_dropout: float = 0.4
    max_tokens: int = MAX_TOKENS
    max_actions: int = 20
    vocab_size: int = MINILM_VOCAB_SIZE
    word_dim: int = MINILM_DIM
    pretrained_words: bool = True
    freeze_words: bool = False
    init_std: float = 0.0
    """As CMTConfig.init_std; the LSTMs keep PyTorch's uniform initialisation."""
    normalize_features: bool = False
    """As CMTConfig.normalize_features."""

    def __post_init__(self) -> None:
        if self.view_dim <= 0 or self.hidden <= 0 or self.max_actions <= 0:
            raise ValueError("Seq2SeqConfig: view_dim, hidden and max_actions must be positive")
        _check_words("Seq2SeqConfig", self)
        _check_recipe("Seq2SeqConfig", self)

    @classmethod
    def paper(cls, view_dim: int) -> Seq2SeqConfig:
        return cls(view_dim=view_dim)

    @classmethod
    def small(cls, view_dim: int) -> Seq2SeqConfig:
        return cls(view_dim=view_dim, hidden=256, freeze_words=True)


@dataclass
class SpeakerConfig(_JsonConfig):
    """CrossMap Speaker: 2-layer transformer over the path's o_a(t) that writes the instruction."""

    action_dim: int  # D of the CMT whose o_a(t) the speaker reads
    scene_dim: int = 0
    """Width of each path node's scene appended to its token (model/scene.node_scene: the mean and
    the max of the node's 36 views, 2F); 0: none, the paper's CMS, which sees one view per move
    and none at the goal."""
    hidden: int = 384
    heads: int = 12
    ff_dim: int = 1534
    layers: int = 2
    dropout: float = 0.1
    max_tokens: int = MAX_TOKENS
    max_actions: int = 20
    vocab_size: int = MINILM_VOCAB_SIZE
    word_dim: int = MINILM_DIM
    pretrained_words: bool = True
    freeze_words: bool = False
    cls_id: int = 101  # MiniLM [CLS], [SEP], [PAD], [MASK]
    sep_id: int = 102
    pad_id: int = 0
    mask_id: int = 103

    def __post_init__(self) -> None:
        _check_heads("SpeakerConfig", self.hidden, self.heads)
        if self.action_dim <= 0 or self.layers <= 0 or self.scene_dim < 0:
            raise ValueError("SpeakerConfig: action_dim and layers must be positive, scene_dim not negative")
        _check_words("SpeakerConfig", self)

    @classmethod
    def paper(cls, action_dim: int = 384) -> SpeakerConfig:
        return cls(action_dim=action_dim)

    @classmethod
    def small(cls, action_dim: int = 128) -> SpeakerConfig:
        return cls(action_dim=action_dim, hidden=128, heads=4, ff_dim=512, freeze_words=True)
