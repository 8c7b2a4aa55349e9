"""Where one training update's time goes (not a test), before and after the fast path.

Runs the trainer's own pieces on the embedded world (small config, batch 32): batch assembly
(`train/data.teacher_forced` + collation), forward with both losses, backward, optimizer (clip +
Adam), and for fine-tuning the DAgger rollout (`train/rollout.rollout`, teacher mix 0.5) that
precedes its forward. "fp32" is the reference encoder in fp32 (the CMT before the fast path),
"fast" the CMT's own encoder under bf16 autocast. CPU seconds of this one-thread process,
median over the timed updates; the world must exist (`crossmap world make --out artifacts/world`).

    .venv/bin/python bench/profile_update.py [--world artifacts/world] [--updates 6] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from crossmap_ros.model.language import InstructionTokenizer
from crossmap_ros.model.precision import autocast
from crossmap_ros.model.reference import reference_encoder
from crossmap_ros.train.config import build_model, model_config, preset
from crossmap_ros.train.data import InstructionDataset, teacher_forced
from crossmap_ros.train.env import NavEnv, WorldTables
from crossmap_ros.train.losses import action_loss, path_masking_loss
from crossmap_ros.train.rollout import rollout
from crossmap_ros.world.world import World

PHASES = ("assembly", "rollout", "forward", "backward", "optimizer")


class Stopwatch:
    """CPU seconds per named phase of one update."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def phase(self, name: str):
        start = time.process_time()
        yield
        self.seconds[name] = self.seconds.get(name, 0.0) + time.process_time() - start


def pretrain_update(model, optimizer, env, data, rows, precision, watch: Stopwatch, generator) -> None:
    device = torch.device("cpu")
    with watch.phase("assembly"):
        rec = teacher_forced(env.tables, data, rows, env.max_steps, env.blind)
        batch = rec.to_batch(*data.text(rows, device), device)
        targets = torch.from_numpy(rec.targets)
    with watch.phase("forward"), autocast(precision, device):
        loss = path_masking_loss(model, batch, targets, 0.15, 1.0, generator)
    step(model, optimizer, loss, watch)


def finetune_update(model, optimizer, env, data, rows, precision, watch: Stopwatch, generator) -> None:
    device = torch.device("cpu")
    with watch.phase("rollout"), autocast(precision, device):
        _, rec = rollout(model, env, data, rows, device, sample=True, generator=generator, record=True,
                         teacher_mix=0.5)
    with watch.phase("forward"), autocast(precision, device):
        loss = action_loss(model, rec, data, rows, device)
    step(model, optimizer, loss, watch)


def step(model, optimizer, loss, watch: Stopwatch) -> None:
    with watch.phase("backward"):
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
    with watch.phase("optimizer"):
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        optimizer.step()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, default=Path("artifacts/world"))
    parser.add_argument("--updates", type=int, default=6)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    world = World.load(args.world)
    tables = WorldTables.build(world)
    data = InstructionDataset.build(world.split("train"), InstructionTokenizer())
    config = preset("small")
    env = NavEnv(tables, config.max_steps, False)
    rng = np.random.default_rng(0)
    report: dict[str, dict] = {}
    for kind, update in (("pretrain", pretrain_update), ("finetune", finetune_update)):
        for path in ("fp32", "fast"):
            torch.manual_seed(0)
            model = build_model("cmt", model_config("cmt", config, tables.feature_dim)).train()
            optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=5e-4)
            generator = torch.Generator().manual_seed(0)
            encoder = reference_encoder(model) if path == "fp32" else contextlib.nullcontext()
            precision = "fp32" if path == "fp32" else "bf16"
            samples = []
            with encoder:
                for i in range(args.updates + 1):
                    watch = Stopwatch()
                    rows = rng.choice(len(data), config.batch_size, replace=False)
                    update(model, optimizer, env, data, rows, precision, watch, generator)
                    if i:  # the first update warms up
                        samples.append(watch.seconds)
            phases = {name: statistics.median(s.get(name, 0.0) for s in samples) for name in PHASES}
            phases["total"] = sum(phases.values())
            report[f"{kind}.{path}"] = phases
    if args.json:
        print(json.dumps(report, indent=1))
        return
    print(f"CPU seconds per update (median of {args.updates}), small config, batch {config.batch_size}")
    print("| update | path | " + " | ".join(PHASES) + " | total |")
    print("|---" * (len(PHASES) + 3) + "|")
    for key, phases in report.items():
        kind, path = key.split(".")
        cells = " | ".join(f"{phases[name]:.3f} ({phases[name] / phases['total']:.0%})" for name in PHASES)
        print(f"| {kind} | {path} | {cells} | {phases['total']:.3f} |")


if __name__ == "__main__":
    main()
