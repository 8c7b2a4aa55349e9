"""Benchmark of the CMT (not a test): training throughput, batch-1 step latency, peak memory.

Prints, side by side from one run (this machine is noisy, so only ratios measured together mean
much): training episodes/s for the paper and small configs; batch-1 navigation-step latency
p50/p95 at the paper config with the KV-cached path and with a full recompute of the history;
peak resident memory of each section. Inputs are random tensors of the shapes the embedded world
produces (F from its world.json when present), so the figures measure the model, not the data.

    .venv/bin/python bench/bench_model.py [--view-dim F] [--batch 16] [--steps 8] [--episodes 20]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch

from crossmap_ros.model.cmt import CrossMapTransformer, NavBatch
from crossmap_ros.model.config import CMTConfig

REPO = Path(__file__).resolve().parents[1]
NUM_CANDIDATES = 6
TOKENS = 42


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
    cand_mask = torch.ones(batch, steps, NUM_CANDIDATES, dtype=torch.bool)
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
        cand_mask=cand_mask, action_inputs=actions,
        step_mask=torch.ones(batch, steps, dtype=torch.bool),
    )
    return nav, targets


def training_update(model: CrossMapTransformer, optimizer: torch.optim.Optimizer,
                    batch: NavBatch, targets: torch.Tensor) -> None:
    """One pre-training update: teacher-forced cross-entropy + path masking, backward, Adam."""
    logits = model(batch).logits
    loss = torch.nn.functional.cross_entropy(logits.flatten(0, 1), targets.flatten())
    loss = loss + model.masked_path_loss(batch, targets, 0.15)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()


def time_training(config: CMTConfig, args: argparse.Namespace) -> dict[str, float]:
    reset_peak_rss()
    model = CrossMapTransformer(config, pretrained_words=False).train()
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=5e-4)
    batch, targets = random_batch(args.batch, args.steps, config.view_dim, seed=0)
    training_update(model, optimizer, batch, targets)  # warm-up
    seconds = []
    for _ in range(args.updates):
        start = time.perf_counter()
        training_update(model, optimizer, batch, targets)
        seconds.append(time.perf_counter() - start)
    median = statistics.median(seconds)
    return {"s_per_update": median, "episodes_per_s": args.batch / median,
            "peak_rss_mib": peak_rss_mib()}


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def time_inference(config: CMTConfig, args: argparse.Namespace) -> dict[str, dict[str, float]]:
    """Per-step latency, cached vs full recompute, on the same episodes; also their agreement."""
    reset_peak_rss()
    model = CrossMapTransformer(config, pretrained_words=False).eval()
    cached_ms: list[float] = []
    full_ms: list[float] = []
    worst_gap = 0.0
    with torch.inference_mode():
        for episode in range(args.episodes):
            batch, _ = random_batch(1, args.steps, config.view_dim, seed=100 + episode)
            text = model.encode_text(batch.input_ids, batch.attention_mask)
            cache = None
            for t in range(args.steps):
                start = time.perf_counter()
                logits, _, cache = model.step(
                    text, batch.views[:, t], batch.view_angles[:, t], batch.cand_feats[:, t],
                    batch.cand_angles[:, t], batch.cand_mask[:, t], batch.action_inputs[:, t],
                    cache,
                )
                cached_ms.append(1000 * (time.perf_counter() - start))
                prefix = NavBatch(**{
                    name: value if name in ("input_ids", "attention_mask") else value[:, : t + 1]
                    for name, value in vars(batch).items()
                })
                start = time.perf_counter()
                full = model(prefix).logits[:, t]
                full_ms.append(1000 * (time.perf_counter() - start))
                gap = (logits.softmax(-1) - full.softmax(-1)).abs().max().item()
                worst_gap = max(worst_gap, gap)
    summary = {
        name: {"p50_ms": percentile(values, 0.5), "p95_ms": percentile(values, 0.95)}
        for name, values in (("cached", cached_ms), ("full_recompute", full_ms))
    }
    summary["agreement"] = {"max_prob_diff": worst_gap}
    summary["memory"] = {"peak_rss_mib": peak_rss_mib()}
    return summary


def default_view_dim() -> int:
    meta = REPO / "artifacts" / "world" / "world.json"
    return int(json.loads(meta.read_text())["feature_dim"]) if meta.is_file() else 176


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--view-dim", type=int, default=None,
                        help="view feature size F (default: the embedded world's, else 176)")
    parser.add_argument("--batch", type=int, default=16, help="episodes per training update")
    parser.add_argument("--steps", type=int, default=8, help="actions per episode")
    parser.add_argument("--updates", type=int, default=5, help="timed training updates")
    parser.add_argument("--episodes", type=int, default=20, help="batch-1 episodes for latency")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    view_dim = args.view_dim or default_view_dim()
    configs: dict[str, Callable[[int], CMTConfig]] = {
        "paper": CMTConfig.paper, "small": CMTConfig.small}
    print(json.dumps({
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                    "torch": torch.__version__, "threads": args.threads},
        "inputs": {"view_dim": view_dim, "batch": args.batch, "steps": args.steps,
                   "candidates": NUM_CANDIDATES, "tokens": TOKENS},
    }, indent=2))
    training = {name: time_training(make(view_dim), args) for name, make in configs.items()}
    training["ratio_small_over_paper"] = {
        "episodes_per_s": training["small"]["episodes_per_s"] / training["paper"]["episodes_per_s"]}
    print(json.dumps({"training": training}, indent=2))
    latency = time_inference(CMTConfig.paper(view_dim), args)
    latency["ratio_full_over_cached"] = {
        key: latency["full_recompute"][key] / latency["cached"][key] for key in ("p50_ms", "p95_ms")}
    print(json.dumps({"batch1_step_latency_paper": latency}, indent=2))


if __name__ == "__main__":
    main()
