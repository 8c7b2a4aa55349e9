"""The CMT's batch-1 robot step as an ONNX graph, run by ONNX Runtime.

Why: at batch 1 the step is a few hundred small operators, and PyTorch's per-operator dispatch
costs more than their arithmetic (the small config's step is ~50 MFLOP, 0.4 ms of matrix products,
and took 4.5 ms in torch; docs/RESULTS.md). ONNX Runtime runs the same graph, fused, with a fraction
of that overhead. Only `CrossMapTransformer.step` is exported: the instruction encoding
(`encode_text`, once per episode) stays in torch, and its outputs are the graph's inputs.

The file `step.onnx` sits beside a checkpoint's weights and names their sha256 in its metadata,
so a graph of other weights is never run (`crossmap export-model` writes it for the shipped model;
`export_step_file` for any checkpoint). Loading it needs `onnxruntime` alone; exporting also needs
`onnx` and `onnxscript` (torch.onnx's exporter).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import logging
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .checkpoint import CheckpointError, weights_digest
from .cmt import ActionCache, CrossMapTransformer, TextMemory

STEP_FILE = "step.onnx"
DIGEST_KEY = "crossmap_weights_sha256"
TEXT_INPUTS = ("states", "mask", "queries", "memory_k", "memory_v")
WORD_INPUTS = ("word_k", "word_v")
STEP_INPUTS = ("views", "view_angles", "cand_feats", "cand_angles", "cand_mask", "action_input")
CACHE_NAMES = ("k1", "v1", "k2", "v2")
OUTPUTS = ("logits", "o_a", *(f"{name}_out" for name in CACHE_NAMES))


def runtime_problem() -> str:
    """Why ONNX Runtime cannot run here ("" when it can)."""
    if importlib.util.find_spec("onnxruntime") is None:
        return "onnxruntime is not installed (pip install onnxruntime)"
    return ""


def _input_names(model: CrossMapTransformer) -> list[str]:
    words = list(WORD_INPUTS) if model.config.word_attention else []
    return [*TEXT_INPUTS, *words, *STEP_INPUTS, *CACHE_NAMES]


class _StepGraph(nn.Module):
    """`CrossMapTransformer.step` with flat tensor inputs and outputs (what an exporter needs)."""

    def __init__(self, model: CrossMapTransformer) -> None:
        super().__init__()
        self.model = model

    def forward(self, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        named = dict(zip(_input_names(self.model), tensors))
        words = (named["word_k"], named["word_v"]) if "word_k" in named else None
        text = TextMemory(named["states"], named["mask"], None, named["queries"],
                          (named["memory_k"], named["memory_v"]), words)
        cache = ActionCache([(named["k1"], named["v1"]), (named["k2"], named["v2"])])
        logits, o_a, new = self.model.step(text, *(named[n] for n in STEP_INPUTS), cache)
        (k1, v1), (k2, v2) = new.layers
        return logits, o_a, k1, v1, k2, v2


def _example_inputs(model: CrossMapTransformer) -> tuple[torch.Tensor, ...]:
    c = model.config
    heads, width, tokens, cands, past = c.heads, c.hidden // c.heads, 5, 3, 2
    text = {"states": torch.randn(1, tokens, c.hidden), "mask": torch.ones(1, tokens, dtype=torch.bool),
            "queries": torch.randn(1, heads, 1 if c.layers == 1 else tokens, width),
            **{name: torch.randn(1, heads, tokens, width) for name in ("memory_k", "memory_v", *WORD_INPUTS)}}
    step = {"views": torch.randn(1, 36, c.view_dim), "view_angles": torch.randn(1, 36, 4),
            "cand_feats": torch.randn(1, cands, c.view_dim), "cand_angles": torch.randn(1, cands, 5),
            "cand_mask": torch.ones(1, cands, dtype=torch.bool), "action_input": torch.randn(1, c.view_dim + 5)}
    cache = {name: torch.randn(1, heads, past, width) for name in CACHE_NAMES}
    named = {**text, **step, **cache}
    return tuple(named[name] for name in _input_names(model))


def _dynamic_shapes(model: CrossMapTransformer) -> tuple[dict[int, object] | None, ...]:
    from torch.export import Dim

    tokens = Dim("tokens", min=2, max=512)
    cands = Dim("candidates", min=2, max=256)
    past = Dim("past", min=2, max=max(3, model.config.max_actions - 1))
    axes = {"states": {1: tokens}, "mask": {1: tokens},
            "queries": None if model.config.layers == 1 else {2: tokens},
            **{name: {2: tokens} for name in ("memory_k", "memory_v", *WORD_INPUTS)},
            "views": None, "view_angles": None, "action_input": None,
            **{name: {1: cands} for name in ("cand_feats", "cand_angles", "cand_mask")},
            **{name: {2: past} for name in CACHE_NAMES}}
    return tuple(axes[name] for name in _input_names(model))


@contextlib.contextmanager
def _quiet_exporter() -> Iterator[None]:
    """The exporter narrates its passes on stdout, warns about its own internals and logs that
    torchvision is absent; none of it is news to our user, and its errors still raise."""
    registry_log = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registry_log.level
    registry_log.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore", (UserWarning, FutureWarning, DeprecationWarning))
            yield
    finally:
        registry_log.setLevel(level)


def export_step(model: CrossMapTransformer, weights_sha256: str) -> bytes:
    """The serialized ONNX graph of `model.step` (eval mode, fp32, batch 1) with the digest of the
    weights it was made from in its metadata."""
    import onnx

    if not isinstance(model, CrossMapTransformer):
        raise TypeError(f"only the CMT's step is exported, not a {type(model).__name__}")
    graph = _StepGraph(model.float().eval()).eval()
    with torch.no_grad(), _quiet_exporter():
        program = torch.onnx.export(graph, _example_inputs(model), input_names=_input_names(model),
                                    output_names=list(OUTPUTS), dynamic_shapes=(_dynamic_shapes(model),),
                                    dynamo=True, verbose=False)
    proto = program.model_proto
    onnx.helper.set_model_props(proto, {DIGEST_KEY: weights_sha256})
    return proto.SerializeToString()


def export_step_file(model: CrossMapTransformer, checkpoint: Path) -> Path:
    """Write `checkpoint`/step.onnx for the weights in `checkpoint` (which `model` was loaded from)."""
    from crossmap_ros.outputs import atomic_file

    path = Path(checkpoint) / STEP_FILE
    graph = export_step(model, weights_digest(checkpoint))
    with atomic_file(path) as tmp:
        tmp.write_bytes(graph)
    return path


class OnnxStep:
    """A callable with `CrossMapTransformer.step`'s signature at batch 1 (torch in, torch out)."""

    def __init__(self, graph: bytes | Path, model: CrossMapTransformer) -> None:
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = max(1, torch.get_num_threads())
        options.inter_op_num_threads = 1
        options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3  # errors only: the exporter's unused-initializer notes are not news
        source = graph if isinstance(graph, bytes) else str(graph)
        self.session = onnxruntime.InferenceSession(source, options, providers=["CPUExecutionProvider"])
        self.names = _input_names(model)
        c = model.config
        self._empty = np.zeros((1, c.heads, 0, c.hidden // c.heads), np.float32)

    @classmethod
    def beside(cls, checkpoint: Path, model: CrossMapTransformer) -> OnnxStep:
        """The step graph of `checkpoint`; CheckpointError when it is missing or of other weights."""
        import onnx

        path = Path(checkpoint) / STEP_FILE
        if not path.is_file():
            raise CheckpointError(f"{path}: no step graph beside the weights (crossmap export-model writes one)")
        try:
            proto = onnx.load(str(path), load_external_data=False)
        except Exception as error:  # a truncated or foreign file: say which and why
            raise CheckpointError(f"{path}: not a readable ONNX graph: {error}") from None
        recorded = {p.key: p.value for p in proto.metadata_props}.get(DIGEST_KEY)
        if recorded != weights_digest(checkpoint):
            raise CheckpointError(f"{path}: made from other weights than {Path(checkpoint) / 'model.safetensors'} "
                                  "(re-export it)")
        return cls(proto.SerializeToString(), model)

    def __call__(self, text: TextMemory, views: torch.Tensor, view_angles: torch.Tensor,
                 cand_feats: torch.Tensor, cand_angles: torch.Tensor, cand_mask: torch.Tensor,
                 action_input: torch.Tensor, cache: ActionCache | None = None
                 ) -> tuple[torch.Tensor, torch.Tensor, ActionCache]:
        past = [self._empty] * 4 if cache is None else [t.numpy() for kv in cache.layers for t in kv]
        words = {} if text.word_memory is None else {"word_k": text.word_memory[0], "word_v": text.word_memory[1]}
        named = {"states": text.states, "mask": text.mask, "queries": text.queries,
                 "memory_k": text.memory[0], "memory_v": text.memory[1], **words,
                 "views": views, "view_angles": view_angles, "cand_feats": cand_feats, "cand_angles": cand_angles,
                 "cand_mask": cand_mask, "action_input": action_input}
        feed = {name: (value.numpy() if isinstance(value, torch.Tensor) else value) for name, value in named.items()}
        feed.update(zip(CACHE_NAMES, past))
        logits, o_a, k1, v1, k2, v2 = (torch.from_numpy(a) for a in self.session.run(None, feed))
        return logits, o_a, ActionCache([(k1, v1), (k2, v2)])
