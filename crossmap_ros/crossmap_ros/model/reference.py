"""The CMT's step encoder written the straightforward way: every token through every layer,
nothing shared between the steps of an episode.

It is the oracle that the optimised `CrossMapTransformer._encode_step` is tested against (equal
outputs in fp32) and the baseline that `bench/bench_model.py` measures the fast path against.
"""

from __future__ import annotations

import types
from collections.abc import Iterator
from contextlib import contextmanager

import torch

from .cmt import CrossMapTransformer, TextMemory
from .layers import key_mask


def reference_encode_step(
    model: CrossMapTransformer, text: TextMemory, views: torch.Tensor, view_angles: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """N step contexts -> (h_l0, h_v0), each (N, D), computing every token of every layer."""
    n = views.shape[0]
    v = model.view_in(torch.cat([views, view_angles], dim=-1))
    v = model.drop(torch.cat([model.view_cls.expand(n, 1, -1), v], dim=1))
    tmask = key_mask(text.mask)
    lang = text.states
    for i, (lang_layer, vis_layer) in enumerate(zip(model.lang_layers, model.vis_layers)):
        if i > 0:
            lang = lang_layer.self_attend(lang, tmask)
        v = vis_layer.self_attend(v, None)
        lang, v = lang_layer.cross_attend(lang, v, None), vis_layer.cross_attend(v, lang, tmask)
    return model.lang_ln(lang[:, 0]), model.vis_ln(v[:, 0])


@contextmanager
def reference_encoder(model: CrossMapTransformer) -> Iterator[CrossMapTransformer]:
    """Within the block, `model` encodes steps with `reference_encode_step` and keeps every
    instruction's padding columns."""
    model.__dict__["_encode_step"] = types.MethodType(reference_encode_step, model)
    model.__dict__["_drop_padding_columns"] = lambda input_ids, mask: (input_ids, mask)
    try:
        yield model
    finally:
        del model.__dict__["_encode_step"], model.__dict__["_drop_padding_columns"]
