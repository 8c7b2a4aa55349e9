"""PathDescriber: a path of node ids -> an instruction, from a CMT checkpoint and its speaker.

What the ROS speaker node calls (no rclpy here). The path is turned into the CMT's action tokens
exactly as training walks a reference path (view toward each traversed edge ++ [cos th, sin th,
cos ph, sin ph, rho] relative to the heading before the move, by world.geometry's batched
encoders, the ones the training env and the robot use; zeros at the start), then into o_a(t) by
`CrossMapTransformer.action_features` (or kept raw for a speaker trained without a CMT),
and the speaker decodes the instruction (beam search, or greedy with beam_size 1, with n-gram
repetition blocking and a length penalty: model/decoding.py, which DBT's synthetic instructions
share).
The robot's heading at the first node, when not given, is the heading of the episode whose path
this is (any split of the world), else 0 (facing +y). It used to be the first edge's heading,
which made every first move read "straight ahead".
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..world.geometry import EDGE_ANGLE_DIM, candidate_angle_features_batch, view_indices
from .checkpoint import CheckpointError, load_model, load_trainer_state, weights_digest
from .cmt import CrossMapTransformer
from .config import INITIAL_O_A
from .decoding import BEAM_SIZE, LENGTH_PENALTY, NO_REPEAT_NGRAM
from .instruction_text import readable_instruction
from .language import InstructionTokenizer
from .policy_loader import load_policy
from .scene import node_scene
from .speaker import CrossMapSpeaker

FEATURE_KINDS = ("cmt_o_a", "raw_actions", INITIAL_O_A)
INITIAL_CMT_DIR = "initial_cmt"
"""A cmt_o_a_init speaker's folder keeps the never-trained CMT whose o_a it reads here."""
UNKNOWN_HEADING = 0.0


def path_action_tokens(graph: Any, features: Any, path: Sequence[str], heading: float | None = None) -> np.ndarray:
    """(len(path), F+5) float32 action tokens of a path; ValueError naming a bad node or step."""
    if not path:
        raise ValueError("the path is empty")
    for vp in path:
        if vp not in graph:
            raise ValueError(f"unknown node id {vp!r} in scan {graph.scan}")
    for i, (a, b) in enumerate(zip(path[:-1], path[1:])):
        if not graph.has_edge(a, b):
            raise ValueError(f"step {i}: {a} -> {b} is not an edge of scan {graph.scan}")
    moves = np.asarray([graph.relative(a, b) for a, b in zip(path[:-1], path[1:])], dtype=np.float64)
    edge_heading, edge_elevation, edge_distance = moves.reshape(-1, 3).T
    start = UNKNOWN_HEADING if heading is None else float(heading)
    before = np.concatenate([[start], edge_heading])[:-1]  # after a move, the robot faces the edge
    f = features.feature_dim
    tokens = np.zeros((len(path), f + EDGE_ANGLE_DIM), dtype=np.float32)
    tokens[1:, f:] = candidate_angle_features_batch(
        before, edge_heading[:, None], edge_elevation[:, None], edge_distance[:, None]
    )[:, 0]
    for t, (node, view) in enumerate(zip(path[:-1], view_indices(edge_heading, edge_elevation)), start=1):
        tokens[t, :f] = features.get(graph.scan, node)[view]
    return tokens


def path_scenes(graph: Any, features: Any, path: Sequence[str]) -> np.ndarray:
    """(len(path), 2F) float32 scene of each node (model/scene.py), for a speaker that reads them."""
    return node_scene(np.stack([features.get(graph.scan, node) for node in path]))


class PathDescriber:
    """A speaker (and the CMT whose o_a it reads) ready to describe paths on any world.

    Setting `stop` (from any thread) ends the describe under way, and every later one, with
    model.decoding.DecodingStopped: what a node shutting down does to a decode it cannot wait for.
    """

    def __init__(self, speaker: CrossMapSpeaker, cmt: CrossMapTransformer | None,
                 device: str | torch.device = "cpu", no_repeat_ngram: int = NO_REPEAT_NGRAM,
                 length_penalty: float = LENGTH_PENALTY) -> None:
        self.device = torch.device(device)
        self.no_repeat_ngram, self.length_penalty = no_repeat_ngram, length_penalty
        self.speaker = speaker.to(self.device).eval()
        self.cmt = None if cmt is None else cmt.to(self.device).eval()
        self.tokenizer = InstructionTokenizer(speaker.config.max_tokens)
        self.stop = threading.Event()

    @classmethod
    def from_checkpoints(cls, cmt_dir: str | Path, speaker_dir: str | Path | None = None,
                         device: str = "cpu", no_repeat_ngram: int = NO_REPEAT_NGRAM,
                         length_penalty: float = LENGTH_PENALTY) -> PathDescriber:
        """Load the CMT from `cmt_dir` (model/policy_loader.py) and the speaker from `speaker_dir`
        (default cmt_dir/speaker), on the CPU: __init__ moves both to `device`, once."""
        speaker_dir = Path(speaker_dir) if speaker_dir is not None else Path(cmt_dir) / "speaker"
        speaker = load_model(speaker_dir)
        if not isinstance(speaker, CrossMapSpeaker):
            raise CheckpointError(f"{speaker_dir}: not a speaker checkpoint")
        state = load_trainer_state(speaker_dir) or {}
        kind = state.get("features", "cmt_o_a")
        if kind not in FEATURE_KINDS:
            raise CheckpointError(f"{speaker_dir}: unknown speaker features {kind!r}")
        # Read and checked whatever the speaker reads: `--checkpoint X` must never pass unread.
        cmt = load_policy(cmt_dir).model
        if kind == "raw_actions":
            return cls(speaker, None, device, no_repeat_ngram, length_penalty)
        o_a_dir = Path(cmt_dir)
        if kind == INITIAL_O_A:  # o_a of the never-trained CMT kept beside the speaker
            o_a_dir = speaker_dir / INITIAL_CMT_DIR
            cmt = load_model(o_a_dir)
        if not isinstance(cmt, CrossMapTransformer):
            raise CheckpointError(f"{o_a_dir}: the speaker reads CMT o_a, but this is not a CMT")
        if cmt.config.hidden != speaker.config.action_dim:
            raise CheckpointError(f"{speaker_dir}: speaker reads {speaker.config.action_dim}-d o_a, "
                                  f"CMT {o_a_dir} has hidden {cmt.config.hidden}")
        expected = state.get("cmt_sha256")
        if expected and expected != weights_digest(o_a_dir):
            raise CheckpointError(f"{speaker_dir}: speaker learned the o_a of another CMT "
                                  f"({state.get('cmt', 'unknown')}), not of {o_a_dir}")
        return cls(speaker, cmt, device, no_repeat_ngram, length_penalty)

    def path_inputs(self, graph: Any, features: Any, path: Sequence[str], heading: float | None = None) -> np.ndarray:
        """What this describer reads of a path: its action tokens (T, F+5), with each node's scene
        appended (T, F+5+2F) when the speaker was trained with scenes."""
        tokens = path_action_tokens(graph, features, path, heading)
        if self.speaker.config.scene_dim == 0:
            return tokens
        return np.concatenate([tokens, path_scenes(graph, features, path)], axis=1)

    def describe_tokens(self, tokens: np.ndarray, beam_size: int = BEAM_SIZE) -> str:
        """Instruction for one path given as `path_inputs` (T, F+5 [+ scene])."""
        return self.describe_token_batch([tokens], beam_size)[0]

    def describe_token_batch(self, paths: Sequence[np.ndarray], beam_size: int = BEAM_SIZE) -> list[str]:
        """Instructions for several paths (`path_inputs`, padded together): one decode for all."""
        limit = self.speaker.config.max_actions
        for tokens in paths:
            if len(tokens) > limit:
                raise ValueError(f"path of {len(tokens)} nodes exceeds the speaker's {limit}")
        longest = max(len(tokens) for tokens in paths)
        x = torch.zeros(len(paths), longest, paths[0].shape[1], device=self.device)
        mask = torch.zeros(len(paths), longest, dtype=torch.bool, device=self.device)
        for i, tokens in enumerate(paths):
            x[i, :len(tokens)] = torch.from_numpy(tokens)
            mask[i, :len(tokens)] = True
        scene = self.speaker.config.scene_dim
        tokens, scenes = (x[..., :-scene], x[..., -scene:]) if scene else (x, None)
        feats = self.cmt.action_features(tokens, mask) if self.cmt is not None else tokens
        if scenes is not None:
            feats = torch.cat([feats, scenes], dim=-1)
        texts = self.speaker.generate(feats, mask, self.tokenizer, beam_size, None, self.length_penalty,
                                      self.no_repeat_ngram, self.stop)
        return [readable_instruction(text) for text in texts]

    def describe_episodes(self, world: Any, episodes: Sequence[Any], beam_size: int = BEAM_SIZE,
                          batch: int = 32) -> list[str]:
        """One instruction per episode's path (from its own start heading), decoded in batches."""
        texts: list[str] = []
        for start in range(0, len(episodes), batch):
            chunk = episodes[start:start + batch]
            tokens = [self.path_inputs(world.graphs[ep.scan], world.features, ep.path, ep.heading) for ep in chunk]
            texts += self.describe_token_batch(tokens, beam_size)
        return texts

    def describe_on(self, graph: Any, features: Any, path: Sequence[str], beam_size: int = BEAM_SIZE,
                    heading: float | None = None) -> str:
        """Instruction for `path` on one NavGraph with its FeatureStore; ValueError for a path that
        cannot be described (one node has no move: the speaker, trained on routes, would invent one)."""
        if len(path) == 1:
            raise ValueError(f"the path is one node ({path[0]!r}): it has no move to describe (the robot stays "
                             "where it is); a path to describe needs at least two nodes")
        return self.describe_tokens(self.path_inputs(graph, features, path, heading), beam_size)

    def describe(self, world: Any, scan: str, path: Sequence[str], beam_size: int = BEAM_SIZE,
                 heading: float | None = None) -> str:
        """Instruction for `path` in `scan` of a World (anything with .graphs and .features)."""
        if scan not in world.graphs:
            raise ValueError(f"unknown scan {scan!r}")
        if heading is None:
            heading = episode_heading(world, scan, path)
        return self.describe_on(world.graphs[scan], world.features, path, beam_size, heading)


def episode_heading(world: Any, scan: str, path: Sequence[str]) -> float | None:
    """Start heading of the episode (any split of `world`) whose path is `path`, else None."""
    for episodes in getattr(world, "splits", {}).values():
        for ep in episodes:
            if ep.scan == scan and list(ep.path) == list(path):
                return float(ep.heading)
    return None
