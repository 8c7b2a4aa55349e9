"""Benchmark of the CMT (not a test): every path this CPU has, side by side, and the one `auto` picks.

Paths (all in one process, alternating round by round so each sees the same machine):
- reference: the straightforward step encoder (`model/reference.py`: every token through every
  layer, padding columns kept) in fp32, i.e. the CMT before the fast path;
- fp32: the CMT's own encoder ([CLS]-only last layer, word queries and memory once per episode,
  padding columns dropped) in fp32;
- bf16: the same under bf16 autocast (training) or with bf16 weights (robot step), timed only where
  the CPU has bf16 units (amx_bf16 or avx512_bf16) unless `--emulated-bf16` asks for it anyway;
- onnx (robot step): the fp32 step graph in ONNX Runtime (model/onnx_step.py), where installed.
`fast` in the JSON is what the defaults pick on this machine: `--precision auto` for training
(model/precision.py), and for the step what `NavigationPolicy.from_checkpoint` (precision and
runtime auto, as the navigator node runs it) picks for a checkpoint with its step graph.

Training: one pre-training update as the trainer runs it (teacher forcing and path masking in one
forward, backward, Adam) on random tensors of the embedded world's shapes. Step:
`NavigationPolicy.step` at batch 1, i.e. everything the robot runs per step (view and candidate
features, angle features, encoder, cached decoder, probabilities), over episodes that cycle
through a short spoken command, a medium and a long instruction; reset: encoding the
instruction. The step's compute floor is its counted floating-point operations
(torch.utils.flop_counter, matrix products) divided by this core's measured fp32 matrix-product
rate at the step's own shapes; the output shows the arithmetic. Times are CPU seconds of this
one-thread process, which other processes on a shared VM inflate far less than wall time; wall
medians are printed beside them.

    .venv/bin/python bench/bench_model.py [--json] [--configs paper small] [--updates 5] [--emulated-bf16]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from crossmap_ros.model import hardware
from crossmap_ros.model.checkpoint import save_checkpoint
from crossmap_ros.model.cmt import CrossMapTransformer, NavBatch
from crossmap_ros.model.config import CMTConfig
from crossmap_ros.model.inference import CandidateEdge, NavigationPolicy
from crossmap_ros.model.onnx_step import export_step_file, runtime_problem
from crossmap_ros.model.policy_loader import load_policy
from crossmap_ros.model.precision import autocast, resolve_precision
from crossmap_ros.model.reference import reference_encoder
from crossmap_ros.train.losses import path_masking_loss

REPO = Path(__file__).resolve().parents[1]
NUM_CANDIDATES = 6
TOKENS = 42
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
        if self.path == "reference":
            with reference_encoder(self.model):
                self._update("fp32")
        else:
            self._update(self.path)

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


def time_training(config: CMTConfig, paths: list[str], args: argparse.Namespace) -> dict[str, dict[str, float]]:
    batch, targets = random_batch(args.batch, args.steps, config.view_dim, seed=0)
    cases, out = {}, {}
    for path in paths:
        reset_peak_rss()
        cases[path] = TrainingCase(config, path, batch, targets)
        cases[path].update()  # warm-up
        out[path] = {"peak_rss_mib": peak_rss_mib()}
    samples: dict[str, list[tuple[float, float]]] = {path: [] for path in paths}
    for _ in range(args.updates):
        for path in paths:
            samples[path].append(timed(cases[path].update))
    for path in paths:
        cpu = statistics.median(s[0] for s in samples[path])
        out[path].update({"s_per_update": cpu, "episodes_per_s": args.batch / cpu,
                          "wall_s_per_update": statistics.median(s[1] for s in samples[path])})
    return out


def train_compute_floor(config: CMTConfig, args: argparse.Namespace) -> dict[str, float]:
    """FLOPs of one fp32 update of the pruned model (forward and backward), the core's fp32
    matrix rate at the batch's feed-forward shape, and the episodes/s no fp32 update can beat."""
    batch, targets = random_batch(args.batch, args.steps, config.view_dim, seed=0)
    case = TrainingCase(config, "fp32", batch, targets)
    counter = FlopCounterMode(display=False)
    with counter:
        case.update()
    flops = counter.get_total_flops()
    shape = (args.batch * args.steps * 37, config.hidden, config.ff_dim)
    rate = hardware.matmul_gflops("fp32", *shape, seconds=0.5)
    floor_s = flops / (rate * 1e9)
    return {"update_gflop": flops / 1e9, "fp32_gflops": rate, "rate_shape_mkn": list(shape),
            "floor_episodes_per_s": args.batch / floor_s}


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def random_step_inputs(rng: np.random.Generator, view_dim: int, t: int) -> tuple[np.ndarray, list[CandidateEdge]]:
    pano = rng.standard_normal((36, view_dim)).astype(np.float32)
    edges = [CandidateEdge(f"n{t}_{j}", float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(-0.4, 0.4)),
                           float(rng.uniform(0.5, 3.0))) for j in range(NUM_CANDIDATES)]
    return pano, edges


def robot_episode(policy: NavigationPolicy, instruction: str, steps: int, rng: np.random.Generator,
                  view_dim: int) -> tuple[float, list[float]]:
    """(reset ms, per-step ms) of one episode of random panoramas and edges."""
    reset_ms = 1000 * timed(lambda: policy.reset(instruction))[0]
    heading, step_ms = 0.0, []
    for t in range(steps):
        pano, edges = random_step_inputs(rng, view_dim, t)
        cpu = time.process_time()
        decision = policy.step(pano, heading, edges)
        step_ms.append(1000 * (time.process_time() - cpu))
        if decision.stop:  # an untrained model stops at random: start over, untimed
            policy.reset(instruction)
    return reset_ms, step_ms


def step_checkpoint(config: CMTConfig, folder: Path) -> Path:
    """A checkpoint of a random CMT with its ONNX step graph (when onnxruntime can run it)."""
    torch.manual_seed(0)
    checkpoint = save_checkpoint(folder / config_name(config), CrossMapTransformer(config, pretrained_words=False))
    if not runtime_problem():
        export_step_file(load_policy(checkpoint).model, checkpoint)
    return checkpoint


def config_name(config: CMTConfig) -> str:
    return f"cmt_{config.hidden}"


def step_policies(checkpoint: Path, paths: list[str]) -> dict[str, NavigationPolicy]:
    """One policy per path: reference and fp32 in torch fp32, bf16 in torch bf16, onnx in ONNX Runtime."""
    settings = {"reference": ("fp32", "torch"), "fp32": ("fp32", "torch"), "bf16": ("bf16", "torch"),
                "onnx": ("fp32", "onnx")}
    return {path: NavigationPolicy.from_checkpoint(checkpoint, "cpu", *settings[path]) for path in paths}


def time_robot_step(checkpoint: Path, config: CMTConfig, paths: list[str],
                    args: argparse.Namespace) -> dict[str, dict[str, float]]:
    policies = step_policies(checkpoint, paths)
    resets: dict[str, list[float]] = {path: [] for path in paths}
    steps: dict[str, list[float]] = {path: [] for path in paths}
    rng = np.random.default_rng(0)
    with reference_encoder(policies["reference"].model):
        for episode in range(args.episodes + 1):  # episode 0 warms up
            for path in paths:
                reset_ms, step_ms = robot_episode(policies[path], INSTRUCTIONS[episode % len(INSTRUCTIONS)],
                                                  args.steps, rng, config.view_dim)
                if episode:
                    resets[path].append(reset_ms)
                    steps[path] += step_ms
    return {path: {"p50_ms": percentile(steps[path], 0.5), "p95_ms": percentile(steps[path], 0.95),
                   "reset_p50_ms": percentile(resets[path], 0.5)} for path in paths}


def step_compute_floor(config: CMTConfig) -> dict[str, float]:
    """FLOPs of one fp32 batch-1 step (the long instruction, step 4 of its episode), the core's fp32
    matrix rate at the step's widest shapes, and their quotient: no fp32 step can be faster."""
    torch.manual_seed(0)
    policy = NavigationPolicy(CrossMapTransformer(config, pretrained_words=False), precision="fp32")
    rng = np.random.default_rng(1)
    policy.reset(INSTRUCTIONS[2])
    for t in range(3):
        pano, edges = random_step_inputs(rng, config.view_dim, t)
        if policy.step(pano, 0.0, edges).stop:
            policy.reset(INSTRUCTIONS[2])
    pano, edges = random_step_inputs(rng, config.view_dim, 3)
    counter = FlopCounterMode(display=False)
    with counter:
        policy.step(pano, 0.0, edges)
    flops = counter.get_total_flops()
    shape = (37, config.hidden, config.ff_dim)  # the views + [CLS] through a feed-forward layer
    rate = hardware.matmul_gflops("fp32", *shape, seconds=0.5)
    return {"step_mflop": flops / 1e6, "fp32_gflops": rate, "rate_shape_mkn": list(shape),
            "floor_ms": flops / (rate * 1e9) * 1000}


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
    parser.add_argument("--emulated-bf16", action="store_true",
                        help="also time bf16 on a CPU without bf16 units (where it is emulated)")
    parser.add_argument("--json", action="store_true", help="print one JSON object and nothing else")
    args = parser.parse_args()
    torch.set_num_threads(1)
    view_dim = args.view_dim or default_view_dim()
    auto = resolve_precision("auto", "cpu")
    paths = ["reference", "fp32"]
    if auto.used == "bf16" or args.emulated_bf16:
        paths.append("bf16")
    step_paths = [*paths, *(["onnx"] if not runtime_problem() else [])]
    setup = {
        "machine": hardware.machine_summary(),
        "auto": auto.to_dict(),
        "paths": {"train": paths, "step": step_paths},
        "onnxruntime": runtime_problem() or "installed",
        "inputs": {"view_dim": view_dim, "batch": args.batch, "steps": args.steps,
                   "candidates": NUM_CANDIDATES, "tokens": TOKENS, "timer": "process CPU time"},
    }
    results: dict[str, dict] = {"train_eps": {}, "train_peak_rss_mib": {}, "step_ms_p50": {},
                                "step_ms_p95": {}, "reset_ms_p50": {}, "step_floor": {}, "train_floor": {},
                                "ratios": {}}
    for name in args.configs:
        config = getattr(CMTConfig, name)(view_dim)
        training = time_training(config, paths, args)
        with tempfile.TemporaryDirectory() as folder:
            checkpoint = step_checkpoint(config, Path(folder))
            auto_policy = NavigationPolicy.from_checkpoint(checkpoint)  # what the navigator node runs
            step_fast = {("fp32", "torch"): "fp32", ("bf16", "torch"): "bf16", ("fp32", "onnx"): "onnx"}[
                (auto_policy.precision.used, auto_policy.runtime)]
            robot = time_robot_step(checkpoint, config, step_paths, args)
        floor = step_compute_floor(config)
        train_floor = train_compute_floor(config, args)
        reference_eps = training["reference"]["episodes_per_s"]
        results["train_floor"][name] = {
            **train_floor, "max_ratio_over_reference": train_floor["floor_episodes_per_s"] / reference_eps,
            "arithmetic": f"{args.batch} episodes / ({train_floor['update_gflop']:.2f} GFLOP / "
                          f"{train_floor['fp32_gflops']:.1f} GFLOP/s) = {train_floor['floor_episodes_per_s']:.1f} "
                          f"episodes/s, {train_floor['floor_episodes_per_s'] / reference_eps:.2f}x the reference"}
        fast = {"train": auto.used, "step": step_fast, "step_reason": auto_policy.runtime_reason}
        results["train_eps"][name] = {"fp32": training["reference"]["episodes_per_s"],
                                      "fast": training[fast["train"]]["episodes_per_s"],
                                      **{f"path_{p}": training[p]["episodes_per_s"] for p in paths}}
        results["train_peak_rss_mib"][name] = {p: training[p]["peak_rss_mib"] for p in paths}
        for key, field in (("step_ms_p50", "p50_ms"), ("step_ms_p95", "p95_ms"), ("reset_ms_p50", "reset_p50_ms")):
            results[key][name] = {"fp32": robot["reference"][field], "fast": robot[fast["step"]][field],
                                  **{f"path_{p}": robot[p][field] for p in step_paths}}
        results["step_floor"][name] = {**floor, "fast_over_floor": robot[fast["step"]]["p50_ms"] / floor["floor_ms"],
                                       "arithmetic": f"{floor['step_mflop']:.1f} MFLOP / {floor['fp32_gflops']:.1f} "
                                                     f"GFLOP/s = {floor['floor_ms']:.2f} ms"}
        results["ratios"][name] = {
            "fast_is": fast,
            "train_fast_over_reference": training[fast["train"]]["episodes_per_s"] / training["reference"]["episodes_per_s"],
            "train_fp32_over_reference": training["fp32"]["episodes_per_s"] / training["reference"]["episodes_per_s"],
            "train_wall_fast_over_reference": training["reference"]["wall_s_per_update"]
            / training[fast["train"]]["wall_s_per_update"],
            "step_reference_over_fast": robot["reference"]["p50_ms"] / robot[fast["step"]]["p50_ms"],
            "step_fp32_over_fast": robot["fp32"]["p50_ms"] / robot[fast["step"]]["p50_ms"],
            **({"train_bf16_over_fp32": training["bf16"]["episodes_per_s"] / training["fp32"]["episodes_per_s"],
                "step_fp32_over_bf16": robot["fp32"]["p50_ms"] / robot["bf16"]["p50_ms"]} if "bf16" in paths else {}),
        }
        if not args.json:
            print(json.dumps({name: {"training": training, "robot_step": robot, "step_floor": results["step_floor"][name],
                                     "train_floor": results["train_floor"][name], "ratios": results["ratios"][name]}},
                             indent=1), flush=True)
    if args.json:
        print(json.dumps({**setup, **results}, indent=1))
    else:
        print(json.dumps(setup, indent=1))


if __name__ == "__main__":
    main()
