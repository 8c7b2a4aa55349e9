"""Benchmark of the CMT (not a test): the fp32 path as it was against the fast path, side by side.

- fp32: the straightforward step encoder (`model/reference.py`: every token through every layer,
  padding columns kept) in fp32, i.e. the CMT before the fast path.
- fast: the CMT's own encoder ([CLS]-only last layer, word queries and memory once per episode,
  padding columns dropped) under bf16 autocast for training, and with bf16 weights for the
  batch-1 robot step (`NavigationPolicy(precision="bf16")`).

Training: one pre-training update as the trainer runs it (teacher forcing and path masking in one
forward, backward, Adam) on random tensors of the embedded world's shapes; the fp32 and fast
updates alternate round by round so both see the same machine. Step: `NavigationPolicy.step` at
batch 1, i.e. everything the robot runs per step (view and candidate features, angle features,
encoder, cached decoder, probabilities), over episodes that cycle through a short spoken command,
a medium and a long instruction; reset: encoding the instruction. Times are CPU seconds of this
one-thread process, which other processes on a shared VM inflate far less than wall time; wall
medians are printed beside them.

    .venv/bin/python bench/bench_model.py [--json] [--configs paper small] [--updates 5]
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from crossmap_ros.model.cmt import CrossMapTransformer, NavBatch
from crossmap_ros.model.config import CMTConfig
from crossmap_ros.model.inference import CandidateEdge, NavigationPolicy
from crossmap_ros.model.precision import autocast
from crossmap_ros.model.reference import reference_encoder
from crossmap_ros.train.losses import path_masking_loss

REPO = Path(__file__).resolve().parents[1]
NUM_CANDIDATES = 6
TOKENS = 42
PATHS = ("fp32", "fast")
INSTRUCTIONS = (
    "go to the kitchen",
    "walk out of the bedroom, turn left into the hallway and stop at the top of the stairs",
    "exit the bathroom and turn right, walk past the sofa in the living room, go through the door "
    "on your left into the dining room, continue past the long table and wait by the window next "
    "to the plant in the corner of the kitchen",
)


def reset_peak_rss() -> None:
    """Reset the kernel's peak-RSS counter (VmHWM) so each section reports its own peak."""
    with open("/proc/self/clear_refs", "w") as handle:
        handle.write("5")


def peak_rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("VmHWM not found in /proc/self/status")


def random_batch(batch: int, steps: int, view_dim: int, seed: int) -> tuple[NavBatch, torch.Tensor]:
    """A full-length batch (every step valid) with valid teacher targets ending in STOP."""
    g = torch.Generator().manual_seed(seed)
    n_tok = torch.randint(20, TOKENS, (batch,), generator=g)
    attention = torch.arange(TOKENS)[None] < n_tok[:, None]
    ids = torch.randint(1000, 30000, (batch, TOKENS), generator=g).masked_fill(~attention, 0)
    targets = torch.randint(1, NUM_CANDIDATES + 1, (batch, steps), generator=g)
    targets[:, -1] = 0
    actions = torch.randn(batch, steps, view_dim + 5, generator=g)
    actions[:, 0] = 0
    nav = NavBatch(
        input_ids=ids, attention_mask=attention,
        views=torch.randn(batch, steps, 36, view_dim, generator=g),
        view_angles=torch.randn(batch, steps, 36, 4, generator=g),
        cand_feats=torch.randn(batch, steps, NUM_CANDIDATES, view_dim, generator=g),
        cand_angles=torch.randn(batch, steps, NUM_CANDIDATES, 5, generator=g),
        cand_mask=torch.ones(batch, steps, NUM_CANDIDATES, dtype=torch.bool), action_inputs=actions,
        step_mask=torch.ones(batch, steps, dtype=torch.bool),
    )
    return nav, targets


class TrainingCase:
    """One model + optimizer + batch; `update()` is one pre-training update on its path."""

    def __init__(self, config: CMTConfig, path: str, batch: NavBatch, targets: torch.Tensor) -> None:
        torch.manual_seed(0)
        self.model = CrossMapTransformer(config, pretrained_words=False).train()
        self.optimizer = torch.optim.Adam([p for p in self.model.parameters() if p.requires_grad], lr=5e-4)
        self.path, self.batch, self.targets = path, batch, targets

    def update(self) -> None:
        if self.path == "fp32":
            with reference_encoder(self.model):
                self._update("fp32")
        else:
            self._update("bf16")

    def _update(self, precision: str) -> None:
        model, batch, targets = self.model, self.batch, self.targets
        with autocast(precision, "cpu"):
            loss = path_masking_loss(model, batch, targets, mask_prob=0.15, mask_weight=1.0)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()


def timed(fn: Callable[[], object]) -> tuple[float, float]:
    """(CPU seconds, wall seconds) of one call."""
    cpu, wall = time.process_time(), time.perf_counter()
    fn()
    return time.process_time() - cpu, time.perf_counter() - wall


def time_training(config: CMTConfig, args: argparse.Namespace) -> dict[str, dict[str, float]]:
    batch, targets = random_batch(args.batch, args.steps, config.view_dim, seed=0)
    cases, out = {}, {}
    for path in PATHS:
        reset_peak_rss()
        cases[path] = TrainingCase(config, path, batch, targets)
        cases[path].update()  # warm-up
        out[path] = {"peak_rss_mib": peak_rss_mib()}
    samples: dict[str, list[tuple[float, float]]] = {path: [] for path in PATHS}
    for _ in range(args.updates):
        for path in PATHS:
            samples[path].append(timed(cases[path].update))
    for path in PATHS:
        cpu = statistics.median(s[0] for s in samples[path])
        out[path].update({"s_per_update": cpu, "episodes_per_s": args.batch / cpu,
                          "wall_s_per_update": statistics.median(s[1] for s in samples[path])})
    return out


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def robot_episode(policy: NavigationPolicy, instruction: str, steps: int, rng: np.random.Generator,
                  view_dim: int) -> tuple[float, list[float]]:
    """(reset ms, per-step ms) of one episode of random panoramas and edges."""
    reset_ms = 1000 * timed(lambda: policy.reset(instruction))[0]
    heading, step_ms = 0.0, []
    for t in range(steps):
        pano = rng.standard_normal((36, view_dim)).astype(np.float32)
        edges = [CandidateEdge(f"n{t}_{j}", float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(-0.4, 0.4)),
                               float(rng.uniform(0.5, 3.0))) for j in range(NUM_CANDIDATES)]
        cpu = time.process_time()
        decision = policy.step(pano, heading, edges)
        step_ms.append(1000 * (time.process_time() - cpu))
        if decision.stop:  # an untrained model stops at random: start over, untimed
            policy.reset(instruction)
    return reset_ms, step_ms


def time_robot_step(config: CMTConfig, args: argparse.Namespace) -> dict[str, dict[str, float]]:
    torch.manual_seed(0)
    model = CrossMapTransformer(config, pretrained_words=False)
    policies = {"fp32": NavigationPolicy(copy.deepcopy(model)),
                "fast": NavigationPolicy(copy.deepcopy(model), precision="bf16")}
    resets: dict[str, list[float]] = {path: [] for path in PATHS}
    steps: dict[str, list[float]] = {path: [] for path in PATHS}
    rng = np.random.default_rng(0)
    with reference_encoder(policies["fp32"].model):
        for episode in range(args.episodes + 1):  # episode 0 warms up
            for path in PATHS:
                reset_ms, step_ms = robot_episode(policies[path], INSTRUCTIONS[episode % len(INSTRUCTIONS)],
                                                  args.steps, rng, config.view_dim)
                if episode:
                    resets[path].append(reset_ms)
                    steps[path] += step_ms
    return {path: {"p50_ms": percentile(steps[path], 0.5), "p95_ms": percentile(steps[path], 0.95),
                   "reset_p50_ms": percentile(resets[path], 0.5)} for path in PATHS}


def default_view_dim() -> int:
    meta = REPO / "artifacts" / "world" / "world.json"
    return int(json.loads(meta.read_text())["feature_dim"]) if meta.is_file() else 128


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--view-dim", type=int, default=None,
                        help="view feature size F (default: the embedded world's, else 128)")
    parser.add_argument("--configs", nargs="+", default=["paper", "small"], choices=["paper", "small"])
    parser.add_argument("--batch", type=int, default=16, help="episodes per training update")
    parser.add_argument("--steps", type=int, default=8, help="actions per episode")
    parser.add_argument("--updates", type=int, default=5, help="timed training updates per path")
    parser.add_argument("--episodes", type=int, default=12, help="batch-1 episodes per path")
    parser.add_argument("--json", action="store_true", help="print one JSON object and nothing else")
    args = parser.parse_args()
    torch.set_num_threads(1)
    view_dim = args.view_dim or default_view_dim()
    setup = {
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                    "torch": torch.__version__, "threads": 1,
                    "amx_bf16": "amx_bf16" in Path("/proc/cpuinfo").read_text()},
        "inputs": {"view_dim": view_dim, "batch": args.batch, "steps": args.steps,
                   "candidates": NUM_CANDIDATES, "tokens": TOKENS, "timer": "process CPU time"},
    }
    results: dict[str, dict] = {"train_eps": {}, "train_peak_rss_mib": {}, "step_ms_p50": {},
                                "step_ms_p95": {}, "reset_ms_p50": {}, "ratios": {}}
    for name in args.configs:
        config = getattr(CMTConfig, name)(view_dim)
        training = time_training(config, args)
        robot = time_robot_step(config, args)
        results["train_eps"][name] = {p: training[p]["episodes_per_s"] for p in PATHS}
        results["train_peak_rss_mib"][name] = {p: training[p]["peak_rss_mib"] for p in PATHS}
        results["step_ms_p50"][name] = {p: robot[p]["p50_ms"] for p in PATHS}
        results["step_ms_p95"][name] = {p: robot[p]["p95_ms"] for p in PATHS}
        results["reset_ms_p50"][name] = {p: robot[p]["reset_p50_ms"] for p in PATHS}
        results["ratios"][name] = {
            "train_fast_over_fp32": training["fast"]["episodes_per_s"] / training["fp32"]["episodes_per_s"],
            "train_wall_fast_over_fp32": training["fp32"]["wall_s_per_update"] / training["fast"]["wall_s_per_update"],
            "step_fp32_over_fast": robot["fp32"]["p50_ms"] / robot["fast"]["p50_ms"],
        }
        if not args.json:
            print(json.dumps({name: {"training": training, "robot_step": robot,
                                     "ratios": results["ratios"][name]}}, indent=1), flush=True)
    if args.json:
        print(json.dumps({**setup, **results}, indent=1))
    else:
        print(json.dumps(setup, indent=1))


if __name__ == "__main__":
    main()
