"""NavigationPolicy: the robot-side wrapper that turns panoramas and edges into waypoint choices.

It keeps the instruction encoding and the action decoder's key/value cache between steps, so one
step costs one encoder pass over the current views plus one cached decoder position. Headings are
absolute (radians clockwise from +y); after a move the robot's heading is the heading of the
traversed edge (`Decision.heading`), which the caller passes back as `robot_heading`.
"""

from __future__ import annotations

import copy
import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from ..world.geometry import NUM_VIEWS, candidate_angle_features, view_angle_features, view_indices
from .contract import InferenceContract
from .interface import NavigationModel
from .language import InstructionTokenizer, blank_instructions
from .lexicon import Lexicon, Reading
from .policy_loader import load_policy
from .precision import PrecisionChoice, dtype_of, resolve_precision

if TYPE_CHECKING:
    from .onnx_step import OnnxStep


RUNTIMES = ("auto", "torch", "onnx")
"""Where the batch-1 step runs: ONNX Runtime (model/onnx_step.py) or torch; auto: the faster here."""


def check_runtime(runtime: str) -> None:
    """ValueError for a runtime NavigationPolicy does not know."""
    if runtime not in RUNTIMES:
        raise ValueError(f"unknown runtime {runtime!r}; choose from {RUNTIMES}")


@dataclass(frozen=True)
class CandidateEdge:
    target_id: str
    heading: float  # absolute heading of the edge, radians
    elevation: float  # radians
    distance: float  # metres


@dataclass(frozen=True)
class ResetInfo:
    truncated: bool  # the instruction had more than `max_subwords` subwords and was cut
    num_tokens: int  # including CLS and SEP
    max_subwords: int  # what this model reads: its contract's max_tokens less CLS and SEP
    read_as: str = ""  # the instruction as the model read it (misheard words mapped by the lexicon)
    unknown_words: tuple[str, ...] = ()  # words neither the lexicon nor its rule could place


@dataclass(frozen=True)
class Decision:
    stop: bool
    target_id: str | None  # None when stopping
    index: int  # 0 = STOP, 1 + j = edge j
    probabilities: dict[str, float]  # by target_id, plus "STOP"
    heading: float | None = None  # the robot heading after the move (the edge's heading)
    forced: bool = False  # STOP forced because the episode reached the contract's max_steps


class NavigationPolicy:
    """Greedy CMT (or Seq2Seq) policy with a per-episode cache; one instance per robot.

    It runs the model under its checkpoint's InferenceContract, as `crossmap eval` does: a
    `no_language` policy reads a blanked instruction, a `no_vision` one zeroed views, and STOP is
    forced after `max_steps` model calls.
    """

    def __init__(
        self, model: NavigationModel, device: str | torch.device = "cpu", precision: str = "auto",
        contract: InferenceContract | None = None, runtime: str = "auto", checkpoint: str | Path | None = None,
        lexicon: Lexicon | None = None,
    ) -> None:
        """`precision` bf16 (or fp16 on CUDA) converts the weights themselves: at batch 1 an
        autocast region would re-cast every weight at every step. The model is moved here, once.
        `runtime` runs the step in torch or in ONNX Runtime (model/onnx_step.py: a fp32 CMT on the
        CPU, from the `step.onnx` beside `checkpoint`'s weights that `crossmap export-model` writes).
        `auto` (both): every candidate that can win here (fp32 torch; bf16 torch where the CPU has
        bf16 units; ONNX Runtime where it is installed and a step graph of these weights exists) is
        timed on a few steps and the fastest kept, since at batch 1 the step is bound by operator
        overhead more than by arithmetic. `self.precision` and `self.runtime_reason` say what was
        chosen and why. Without a `contract`, the one of a checkpoint without training info."""
        check_runtime(runtime)
        choice = resolve_precision(precision, device)
        self.device = torch.device(device)
        self.config = model.config
        self.contract = contract or InferenceContract.of(self.config, {})
        self.tokenizer = InstructionTokenizer(self.contract.max_tokens)
        self.lexicon = lexicon
        """Maps misheard words onto the training words before the model reads them (model/lexicon.py)."""
        self._checkpoint = None if checkpoint is None else Path(checkpoint)
        self._text = None
        self._cache = None
        self._action = None
        self._finished = True
        candidates, self.runtime_reason = self._candidates(model, choice, runtime)
        graph = None
        if len(candidates) > 1:
            candidates, choice, graph = self._fastest(model, candidates, choice)
        self.precision: PrecisionChoice = choice
        self.runtime = candidates[0][1]
        self._use(model, *candidates[0], graph)

    def _candidates(self, model: NavigationModel, choice: PrecisionChoice,
                    runtime: str) -> tuple[list[tuple[str, str]], str]:
        """(precision, runtime) pairs worth timing here, and why ONNX Runtime is or is not one."""
        precisions = [choice.used] if choice.requested != "auto" or choice.used == "fp32" else ["fp32", choice.used]
        onnx_unusable = self._onnx_problem(model, precisions)
        if runtime == "onnx":
            if onnx_unusable:
                raise ValueError(f"runtime onnx: {onnx_unusable}")
            return [("fp32", "onnx")], "runtime onnx: asked for"
        if runtime == "torch":
            return [(p, "torch") for p in precisions], "runtime torch: asked for"
        pairs = [(p, "torch") for p in precisions]
        if onnx_unusable:
            return pairs, f"runtime auto: torch ({onnx_unusable})"
        return [*pairs, ("fp32", "onnx")], "runtime auto: the faster of torch and onnx"

    def _onnx_problem(self, model: NavigationModel, precisions: list[str]) -> str:
        from .cmt import CrossMapTransformer
        from .onnx_step import STEP_FILE, runtime_problem

        if not isinstance(model, CrossMapTransformer):
            return f"only the CMT's step is exported, not {type(model).__name__}'s"
        if self.device.type != "cpu" or "fp32" not in precisions:
            return "the step graph is fp32 on the CPU"
        if self._checkpoint is None or not (self._checkpoint / STEP_FILE).is_file():
            return f"no {STEP_FILE} beside the weights (crossmap export-model writes one)"
        return runtime_problem()

    def _use(self, model: NavigationModel, precision: str, runtime: str, graph: OnnxStep | None = None) -> None:
        """Run `model` in `precision` on `runtime`; `graph`: the step graph already loaded for it."""
        self.dtype = dtype_of(precision)
        self.model = model.to(self.device, self.dtype).eval()
        self._model_step = self.model.step
        if runtime == "onnx":
            from .onnx_step import OnnxStep

            self._model_step = graph or OnnxStep.beside(self._checkpoint, self.model)

    def _fastest(self, model: NavigationModel, candidates: list[tuple[str, str]], choice: PrecisionChoice
                 ) -> tuple[list[tuple[str, str]], PrecisionChoice, OnnxStep | None]:
        """`candidates` fastest first, by the median of a few timed steps on this machine, and the
        step graph loaded for the probe (so the winner does not load and verify it again)."""
        medians, graph = {}, None
        for candidate in candidates:
            self._use(copy.deepcopy(model), *candidate)
            medians[candidate] = self.probe_step_ms()
            if candidate[1] == "onnx":
                graph = self._model_step
        ranked = sorted(candidates, key=medians.get)
        timing = ", ".join(f"{p} {r} {ms:.2f} ms" for (p, r), ms in medians.items())
        self.runtime_reason += f"; batch-1 step measured {timing} -> {ranked[0][1]}"
        if len({p for p, _ in candidates}) > 1:
            choice = PrecisionChoice("auto", ranked[0][0], f"{choice.reason}; measured {timing} -> {ranked[0][0]}",
                                     cpu=choice.cpu)
        return ranked, choice, graph

    def probe_step_ms(self, steps: int = 6, rounds: int = 2) -> float:
        """Median CPU milliseconds of one step on random panoramas and four edges (ends the episode)."""
        rng = np.random.default_rng(0)
        edges = [CandidateEdge(f"probe{j}", j * math.pi / 2, 0.0, 2.0) for j in range(4)]
        times = []
        for _ in range(rounds):
            self.reset("walk past the table and stop at the door")
            for _ in range(steps):
                pano = rng.standard_normal((NUM_VIEWS, self.config.view_dim)).astype(np.float32)
                tic = time.process_time()
                decision = self.step(pano, 0.0, edges)
                times.append(1000 * (time.process_time() - tic))
                if decision.stop:
                    self.reset("walk past the table and stop at the door")
        self._finished = True
        return statistics.median(times)

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, device: str | torch.device = "cpu", precision: str = "auto", runtime: str = "auto"
    ) -> NavigationPolicy:
        """Load on the CPU (load_policy); __init__ moves it to `device` in `precision` in one step."""
        loaded = load_policy(path)
        return cls(loaded.model, device, precision, loaded.contract, runtime, checkpoint=path, lexicon=loaded.lexicon)

    @property
    def reading_note(self) -> str:
        """How instructions are read before the model sees them (for startup logs)."""
        if self.lexicon is None:
            return "as heard (the checkpoint has no lexicon.json)"
        return f"{len(self.lexicon.words)}-word lexicon, {self.lexicon.knowledge_note}"

    @property
    def steps_taken(self) -> int:
        return 0 if self._cache is None else self._cache.length

    @torch.no_grad()
    def reset(self, instruction: str) -> ResetInfo:
        """Start a new episode; ValueError for an empty instruction."""
        reading = self.lexicon.read(instruction) if self.lexicon is not None else Reading(instruction, ())
        enc = self.tokenizer.encode(reading.text)
        if self.contract.blank_language:
            enc = blank_instructions(enc, self.tokenizer)
        self._text = self.model.encode_text(
            enc.input_ids.to(self.device), enc.attention_mask.to(self.device)
        )
        self._cache = None
        self._action = torch.zeros(1, self.config.view_dim + 5, device=self.device, dtype=self.dtype)
        self._finished = False
        return ResetInfo(enc.truncated[0], enc.num_tokens[0], self.contract.max_tokens - 2, reading.text,
                         reading.unknown)

    def _check(self, panorama: np.ndarray, robot_heading: float, edges: Sequence[CandidateEdge]):
        f = self.config.view_dim
        pano = np.asarray(panorama)
        if pano.shape != (NUM_VIEWS, f):
            raise ValueError(f"panorama must have shape ({NUM_VIEWS}, {f}), got {pano.shape}")
        if not np.isfinite(pano).all():
            raise ValueError(f"panorama of shape {pano.shape} contains NaN or inf")
        if not math.isfinite(robot_heading):
            raise ValueError(f"robot_heading must be finite, got {robot_heading}")
        ids = [e.target_id for e in edges]
        if len(set(ids)) != len(ids) or "STOP" in ids:
            raise ValueError(f"edge target ids must be unique and not 'STOP', got {ids}")
        for e in edges:
            values = (e.heading, e.elevation, e.distance)
            if not all(math.isfinite(v) for v in values) or e.distance < 0:
                raise ValueError(f"edge to {e.target_id!r} has invalid geometry {values}")
        return pano.astype(np.float32)

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        """(...) numpy -> (1, ...) in the policy's device and precision."""
        return torch.from_numpy(array).to(self.device, self.dtype)[None]

    @torch.no_grad()
    def step(
        self, panorama: np.ndarray, robot_heading: float, edges: Sequence[CandidateEdge]
    ) -> Decision:
        """Choose STOP or one of `edges` (greedy) from the panorama (36, F) at the current node."""
        if self._finished:
            raise RuntimeError("no episode running: call reset(instruction) first")
        pano = self._check(panorama, robot_heading, edges)
        if self.contract.blind:
            pano = np.zeros_like(pano)
        if self.steps_taken >= self.contract.max_steps:
            self._finished = True
            return Decision(True, None, 0, {"STOP": 1.0}, None, forced=True)
        # The env's encoding (world.geometry): the view toward each edge ++ its angle features.
        edge_heading = np.array([e.heading for e in edges], dtype=np.float64)
        edge_elevation = np.array([e.elevation for e in edges], dtype=np.float64)
        cand_feats = pano[view_indices(edge_heading, edge_elevation)]
        cand_angles = candidate_angle_features(
            robot_heading, edge_heading, edge_elevation, [e.distance for e in edges]
        )
        feats, angles = self._tensor(cand_feats), self._tensor(cand_angles)
        logits, _, self._cache = self._model_step(
            self._text,
            self._tensor(pano),
            self._tensor(view_angle_features(robot_heading)),
            feats,
            angles,
            torch.ones(1, len(edges), dtype=torch.bool, device=self.device),
            self._action,
            self._cache,
        )
        probs = logits[0].float().softmax(-1).cpu().tolist()
        probabilities = {"STOP": probs[0], **{e.target_id: p for e, p in zip(edges, probs[1:])}}
        index = int(np.argmax(probs))
        if index == 0:
            self._finished = True
            return Decision(True, None, 0, probabilities)
        self._action = torch.cat([feats[:, index - 1], angles[:, index - 1]], dim=-1)
        edge = edges[index - 1]
        return Decision(False, edge.target_id, index, probabilities, edge.heading % (2 * math.pi))
