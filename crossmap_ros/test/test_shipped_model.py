"""The shipped model cannot go stale silently: it loads, stays small, and keeps its SR on the fixed
200-instruction val_unseen subset (model/shipped.py's rule) within TOLERANCE of its model card.

Skipped, with the reason, while no model is shipped in crossmap_ros/weights/embedded.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from crossmap_ros.model.shipped import (
    STALE_CHECK_SPLIT, ShippedModelMissing, shipped_model_dir, stale_check_rows,
)

torch.set_num_threads(1)
TOLERANCE = 0.03
"""Greedy CPU evaluation is deterministic; this allows for other CPUs' float rounding only."""
MAX_BYTES = 15_000_000
REPO_WORLD = Path(__file__).resolve().parents[2] / "artifacts" / "world"


@pytest.fixture(scope="module")
def shipped() -> Path:
    try:
        return shipped_model_dir()
    except ShippedModelMissing as error:
        pytest.skip(f"no shipped model yet: {error}")


@pytest.fixture(scope="module")
def card(shipped: Path) -> dict:
    return json.loads((shipped / "metrics.json").read_text())


@pytest.fixture(scope="module")
def world_dir(shipped: Path, card: dict, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The world the model was measured on: artifacts/world when it is that world, else generated."""
    from crossmap_ros.world.procedural import generate_world

    meta = card["provenance"]["world"]
    digest = meta[f"{STALE_CHECK_SPLIT}_sha256"]
    split_file = REPO_WORLD / "r2r" / f"R2R_{STALE_CHECK_SPLIT}.json"
    if split_file.is_file() and hashlib.sha256(split_file.read_bytes()).hexdigest() == digest:
        return REPO_WORLD
    root = tmp_path_factory.mktemp("world") / "world"
    generate_world(root, seed=meta["seed"], houses=meta["houses"], progress=False)
    regenerated = hashlib.sha256((root / "r2r" / f"R2R_{STALE_CHECK_SPLIT}.json").read_bytes()).hexdigest()
    assert regenerated == digest, "the world generator no longer makes the world the model was trained on: re-export"
    return root


def test_shipped_model_is_small_and_documented(shipped: Path) -> None:
    size = sum(p.stat().st_size for p in shipped.rglob("*") if p.is_file())
    assert size <= MAX_BYTES, f"the shipped model takes {size / 1e6:.1f} MB (at most {MAX_BYTES / 1e6:.0f})"
    assert "## Navigator" in (shipped / "MODEL.md").read_text()


def test_shipped_model_keeps_its_success_rate(shipped: Path, card: dict, world_dir: Path) -> None:
    from crossmap_ros.model.describe import PathDescriber
    from crossmap_ros.eval.rollouts.scoring import NavigatorScorer
    from crossmap_ros.world.world import World

    world = World.load(world_dir)
    episodes = world.split(STALE_CHECK_SPLIT)
    rows = stale_check_rows(sum(len(ep.instructions) for ep in episodes))
    scores = NavigatorScorer(world, shipped / "cmt").score(episodes, np.asarray(rows))
    recorded = card["metrics"]["stale_check"]["SR"]
    assert scores["count"] == len(rows)
    assert scores["SR"] >= recorded - TOLERANCE, (
        f"shipped model SR {scores['SR']:.3f} on the fixed subset, {recorded:.3f} when exported: the model code "
        "changed under it (retrain and re-export, or fix the regression)")
    describer = PathDescriber.from_checkpoints(shipped / "cmt", shipped / "speaker")  # the pair still ties
    assert describer.describe(world, episodes[0].scan, episodes[0].path).strip()


def test_the_shipped_speaker_still_writes_its_cards_examples(shipped: Path, card: dict, world_dir: Path) -> None:
    """The card's val_unseen examples, described again at the card's beam: the speaker (and the o_a
    it reads) did not change under the card. Beam search on another CPU may round one token apart,
    hence all but one must match word for word."""
    from crossmap_ros.model.describe import PathDescriber
    from crossmap_ros.world.world import World

    world = World.load(world_dir)
    by_id = {str(ep.path_id): ep for ep in world.split("val_unseen")}
    examples = card["metrics"]["speaker"]["val_unseen"]["examples"]
    describer = PathDescriber.from_checkpoints(shipped / "cmt", shipped / "speaker")
    episodes = [by_id[str(example["path_id"])] for example in examples]
    texts = describer.describe_episodes(world, episodes, card["metrics"]["decoding"]["beam"])
    same = sum(text == example["speaker"] for text, example in zip(texts, examples))
    assert len(examples) >= 3 and same >= len(examples) - 1, (
        f"{len(examples) - same} of {len(examples)} card examples are described differently now: "
        f"{[t for t, e in zip(texts, examples) if t != e['speaker']]} (re-export, or fix the regression)")


class _Recorder:
    """A policy that remembers every episode's instruction, step inputs and decisions."""

    def __init__(self, policy) -> None:
        self.policy, self.tokenizer, self.episodes = policy, policy.tokenizer, []

    def reset(self, instruction: str):
        self.episodes.append((instruction, []))
        return self.policy.reset(instruction)

    def step(self, panorama, heading, edges):
        decision = self.policy.step(panorama, heading, edges)
        self.episodes[-1][1].append(((panorama, heading, edges), decision))
        return decision


def test_the_shipped_onnx_step_equals_torch_on_recorded_episodes(shipped: Path, world_dir: Path) -> None:
    """The navigator's default runtime where onnxruntime is installed (model/onnx_step.py)."""
    pytest.importorskip("onnxruntime", reason="onnxruntime is not installed (requirements/python.txt has it)")
    from crossmap_ros.model.inference import NavigationPolicy
    from crossmap_ros.train.data import InstructionDataset
    from crossmap_ros.train.env import WorldTables
    from crossmap_ros.eval.rollouts.scoring import robot_path
    from crossmap_ros.world.world import World

    world = World.load(world_dir)
    recorder = _Recorder(NavigationPolicy.from_checkpoint(shipped / "cmt", precision="fp32", runtime="torch"))
    tables = WorldTables.build(world)
    items = InstructionDataset.build(world.split(STALE_CHECK_SPLIT), recorder.tokenizer).items[:40]
    for item in items:
        robot_path(recorder, tables, item)
    onnx = NavigationPolicy.from_checkpoint(shipped / "cmt", runtime="onnx")
    steps = 0
    for instruction, recorded in recorder.episodes:
        onnx.reset(instruction)
        for inputs, decision in recorded:
            replayed = onnx.step(*inputs)
            assert replayed.index == decision.index
            worst = max(abs(replayed.probabilities[k] - p) for k, p in decision.probabilities.items())
            assert worst <= 1e-4, f"{instruction!r}: probabilities differ by {worst:.2e}"
            steps += 1
    assert steps >= 3 * len(items)


def test_the_navigator_as_it_runs_keeps_the_success_rate(shipped: Path, card: dict, world_dir: Path) -> None:
    """The stale check through the robot's own step and defaults (precision and runtime auto)."""
    from crossmap_ros.model.inference import NavigationPolicy
    from crossmap_ros.eval.rollouts.scoring import robot_score
    from crossmap_ros.world.world import World

    world = World.load(world_dir)
    episodes = world.split(STALE_CHECK_SPLIT)
    rows = stale_check_rows(sum(len(ep.instructions) for ep in episodes))
    policy = NavigationPolicy.from_checkpoint(shipped / "cmt")
    scores = robot_score(policy, world, episodes, rows)
    recorded = card["metrics"]["stale_check"]["SR"]
    assert scores["count"] == len(rows)
    assert scores["SR"] >= recorded - TOLERANCE, (
        f"the navigator ({policy.precision.used}, {policy.runtime}) scores SR {scores['SR']:.3f} on the fixed "
        f"subset, {recorded:.3f} when exported")
