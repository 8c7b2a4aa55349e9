"""Shared pieces of the node tests: a tiny hand-built world, node processes, a client fixture.

The world is written through the world/ writers, so the nodes read it exactly as they read a
generated or Matterport world. Node processes log to files under tmp so a failing test shows
what the node said.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

import numpy as np
import pytest

from crossmap_ros.world.features import write_tsv
from crossmap_ros.world.graph import write_connectivity
from crossmap_ros.world.r2r import Episode, save_r2r

FEATURE_DIM = 16
SCAN = "tinyhouse"
OTHER_SCAN = "tinyflat"
# a - b - c - d, b - e - f: a corridor with a side room.
POSITIONS = {
    "a": (0.0, 0.0, 1.5), "b": (0.0, 2.0, 1.5), "c": (0.0, 4.0, 1.5), "d": (0.0, 6.0, 1.5),
    "e": (2.0, 2.0, 1.5), "f": (4.0, 2.0, 1.5),
}
EDGES = [("a", "b"), ("b", "c"), ("c", "d"), ("b", "e"), ("e", "f")]
OTHER_POSITIONS = {"p": (0.0, 0.0, 1.5), "q": (3.0, 0.0, 1.5)}


def write_tiny_world(root: Path, feature_dim: int = FEATURE_DIM) -> Path:
    """Two scans (6 and 2 nodes), random finite features, a val_unseen split; returns `root`."""
    rng = np.random.default_rng(0)
    scans = {SCAN: (POSITIONS, EDGES), OTHER_SCAN: (OTHER_POSITIONS, [("p", "q")])}
    features = []
    for scan, (positions, edges) in scans.items():
        write_connectivity(root / "connectivity" / f"{scan}_connectivity.json", positions,
                           {vp: 1.5 for vp in positions}, edges)
        features += [(scan, vp, rng.standard_normal((36, feature_dim)).astype(np.float32)) for vp in positions]
    (root / "connectivity" / "scans.txt").write_text("\n".join(scans) + "\n")
    write_tsv(root / "features" / "panorama.tsv", features)
    episodes = [
        Episode(1, SCAN, ["a", "b", "c", "d"], 0.0, 6.0, ["walk down the corridor and stop at the end"]),
        Episode(2, SCAN, ["a", "b", "e", "f"], 0.0, 6.0, ["go forward then turn right into the room"]),
        Episode(3, OTHER_SCAN, ["p", "q"], 0.0, 3.0, ["walk to the window"]),
    ]
    save_r2r(root / "r2r" / "R2R_val_unseen.json", episodes)
    (root / "r2r" / "scans_val_unseen.txt").write_text(f"{SCAN}\n{OTHER_SCAN}\n")
    (root / "world.json").write_text(json.dumps({
        "name": "tiny", "kind": "procedural", "seed": 0, "feature_dim": feature_dim,
        "semantic_dim": feature_dim // 2, "features": "features/panorama.tsv",
    }))
    return root


def write_checkpoint(directory: Path, behaviour: str = "walk", view_dim: int = FEATURE_DIM,
                     seed: int = 0) -> Path:
    """A tiny untrained CMT saved with model/checkpoint.py, its STOP score biased for test determinism.

    `walk`: the final LayerNorm emits a constant vector v, candidate keys get +10 v and STOP -v, so
    every step moves (which edge still depends on the random weights and the features); `stop`:
    the reverse, so the first step stops. `random`: untouched random weights.
    """
    import torch

    from crossmap_ros.model.checkpoint import save_checkpoint
    from crossmap_ros.model.cmt import CrossMapTransformer
    from crossmap_ros.model.config import CMTConfig

    torch.manual_seed(seed)
    config = CMTConfig(view_dim=view_dim, hidden=32, heads=2, ff_dim=64, layers=1, word_dim=32,
                       pretrained_words=False, max_actions=12, dropout=0.0, env_dropout=0.0)
    model = CrossMapTransformer(config)
    if behaviour != "random":
        sign = {"walk": 1.0, "stop": -1.0}[behaviour]
        with torch.no_grad():
            v = torch.randn(config.hidden)
            model.action_ln.weight.zero_()
            model.action_ln.bias.copy_(v)
            model.cand_in.bias.copy_(10.0 * sign * v)
            model.stop.copy_(-sign * v)
    return save_checkpoint(directory, model)


def write_speaker_checkpoint(cmt_dir: Path) -> Path:
    """A tiny untrained CrossMap Speaker in `cmt_dir/speaker`, reading that CMT's o_a."""
    from crossmap_ros.model.checkpoint import load_model, save_checkpoint
    from crossmap_ros.model.speaker import CrossMapSpeaker
    from crossmap_ros.train.speaker.training import speaker_config

    cmt = load_model(cmt_dir)
    config = speaker_config("tiny", action_dim=cmt.config.hidden, max_actions=cmt.config.max_actions)
    return save_checkpoint(cmt_dir / "speaker", CrossMapSpeaker(config))


def start_burst_stack(nodes, tiny_world: Path, client, directory: Path, beam_size: int):
    """map_server + navigator + speaker on a walking CMT and its speaker, ready and warmed (the
    first describe call loads lazily): the stack the burst tests fire at. Returns the navigator."""
    cmt = write_checkpoint(directory / "walk")
    write_speaker_checkpoint(cmt)
    nodes.start("map_server", {"world": str(tiny_world), "scan": SCAN, "start_node": "a", "speed_mps": 20.0})
    navigator = nodes.start("navigator", {"checkpoint": str(cmt), "max_steps": 3})
    nodes.start("speaker", {"world": str(tiny_world), "checkpoint": str(cmt), "beam_size": beam_size})
    client.wait_until_ready(timeout_s=60)
    assert client.describe_path(["a", "b"]).success
    return navigator


def wait_all(futures: list, timeout_s: float) -> int:
    """Wait until every future is done or `timeout_s` passed; how many are done."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not all(f.done() for f in futures):
        time.sleep(0.05)
    return sum(f.done() for f in futures)


def wait_until(predicate: Callable[[], bool], timeout_s: float = 10.0, period_s: float = 0.05) -> bool:
    """Poll `predicate` until it holds or `timeout_s` passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()


@pytest.fixture(scope="module")
def tiny_world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_world(tmp_path_factory.mktemp("world"))


class Nodes:
    """Node processes started by one test module, all stopped (SIGTERM to each group) at the end."""

    def __init__(self, log_dir: Path) -> None:
        from crossmap_ros.nodes.launching import NodeProcess

        self._factory = NodeProcess
        self.log_dir = log_dir
        self.started: list = []

    def start(self, name: str, params: Mapping[str, object], namespace: str | None = None,
              params_file: Path | None = None):
        log_path = self.log_dir / f"{name}-{len(self.started)}.log"
        process = self._factory(name, params, params_file, log_path=log_path, namespace=namespace)
        self.started.append(process)
        return process

    def stop_all(self) -> None:
        for process in reversed(self.started):
            process.stop()


@pytest.fixture(scope="module")
def nodes(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Nodes]:
    group = Nodes(tmp_path_factory.mktemp("logs"))
    yield group
    group.stop_all()


@pytest.fixture(scope="module")
def client() -> Iterator:
    from crossmap_ros.nodes.client import CrossMapClient

    with CrossMapClient("test_client") as ros_client:
        yield ros_client
