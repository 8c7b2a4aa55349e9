"""The training loop: pre-training (teacher forcing + path masking), then sampled fine-tuning.

One process or many under torchrun (gradients averaged, rank 0 logs and saves). Output folder:
  run.json            what was trained (model, ablation, configs, world)
  train.csv eval.csv  losses / greedy-evaluation metrics per update; curves.png plots both
  last/               resumable state (`--resume`), written every `checkpoint_every` updates
  best/               the policy with the best val_unseen `select_metric` (periodic evaluation)
  results.json        full-split metrics of best/ at the end; trajectories_<split>.json
"""

from __future__ import annotations

import json
import os
import signal
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from crossmap_ros.model.policy_loader import load_policy
from crossmap_ros.model.precision import autocast, grad_scaler, resolve_precision
from crossmap_ros.train import distributed as dist_utils
from crossmap_ros.train.checkpointing import STATE_FILE, load_state, save_policy, save_state
from crossmap_ros.train.config import TrainConfig, build_model, model_config
from crossmap_ros.train.curves import EVAL_FIELDS, TRAIN_FIELDS, plot_curves
from crossmap_ros.train.augment import augment_dataset, for_update, lexicon_texts
from crossmap_ros.train.data import epoch_batches
from crossmap_ros.train.env import NavEnv
from crossmap_ros.eval.rollouts.agents import policy_trajectories, score
from crossmap_ros.train.losses import finetune_loss, pretrain_loss
from crossmap_ros.train.run_folder import RunFolder
from crossmap_ros.train.time_budget import TimeBudget
from crossmap_ros.train.training_world import TrainingWorld

VAL_SPLITS = ("val_seen", "val_unseen")


@dataclass
class RunOptions:
    """Per-invocation choices that are not part of the experiment's config."""

    world: Path
    out: Path
    model: str = "cmt"
    ablation: str = "none"
    device: str = "cpu"
    resume: bool = False
    max_minutes: float | None = None
    """Stop cleanly (save, final evaluation) once training has run this long in this invocation."""
    threads: int = 1
    progress: bool = True


def resolve_device(name: str) -> torch.device:
    """`cuda` under torchrun means this rank's GPU (LOCAL_RANK)."""
    device = torch.device(name)
    if device.type == "cuda" and device.index is None:
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    return device


def train(config: TrainConfig, options: RunOptions) -> dict[str, Any]:
    """Run (or resume) one training run; returns the final metrics (on every rank)."""
    torch.set_num_threads(options.threads)
    device = resolve_device(options.device)
    info = dist_utils.setup(device)
    try:
        return Trainer(config, options, device, info).run()
    finally:
        dist_utils.teardown(info)


class Trainer:
    """State of one run; `run()` trains, checkpoints, evaluates and writes the results."""

    def __init__(self, config: TrainConfig, options: RunOptions, device: torch.device,
                 info: dist_utils.DistInfo) -> None:
        self.config, self.options, self.device, self.info = config, options, device, info
        self.out = Path(options.out)
        self.folder = RunFolder(self.out, {"train.csv": TRAIN_FIELDS, "eval.csv": EVAL_FIELDS}, STATE_FILE)
        setup = TrainingWorld.load(options.world, ("train",), options.ablation, config.max_tokens,
                                   optional_splits=VAL_SPLITS)
        self.world, self.tables, self.data = setup.world, setup.tables, setup.data
        self.model_config = model_config(options.model, config, self.tables.feature_dim)
        self.data["train"] = augment_dataset(self.data["train"], setup.tokenizer, config.language_augment,
                                             config.seed, options.ablation)
        blind = options.ablation == "no_vision"
        self.env = NavEnv(self.tables, config.max_steps, blind)
        torch.manual_seed(config.seed)  # identical initial weights on every rank
        self.model = build_model(options.model, self.model_config).to(device)
        dist_utils.broadcast_parameters(self.model, info)
        torch.manual_seed(config.seed * 1000 + 1 + info.rank)  # per-rank dropout streams
        self.generator = torch.Generator().manual_seed(config.seed * 1000 + 7 + info.rank)
        self.optimizer = config.adam(self.model)
        self.precision = resolve_precision(config.precision, device)
        """What `config.precision` computes in on this machine (run.json and results.json say it)."""
        if info.is_main:
            self.precision.announce()
        self.scaler = grad_scaler(self.precision.used, device)
        self.update = 0
        self.train_seconds = 0.0
        self.best = -1.0
        self.eval_rows = {split: self._eval_rows(len(self.data[split])) for split in VAL_SPLITS
                          if split in self.data}

    def _eval_rows(self, n: int) -> np.ndarray:
        """A fixed subset for periodic evaluation (the same every time, so curves compare)."""
        k = self.config.eval_episodes
        if k <= 0 or k >= n:
            return np.arange(n)
        return np.sort(np.random.default_rng(self.config.seed).choice(n, k, replace=False))

    @property
    def select_split(self) -> str:
        return "val_unseen" if "val_unseen" in self.data else "val_seen"

    # ----- lifecycle ---------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        if self.folder.resumable(self.options.resume):
            self._resume()
        elif self.info.is_main:
            self.folder.clear()
        self.train_log = self.eval_log = None
        if self.info.is_main:  # the effective config (a resume may extend updates or phases)
            self._write_run_json()
            logs = self.folder.open_logs()
            self.train_log, self.eval_log = logs["train.csv"], logs["eval.csv"]
        self._loop()
        return self._final_evaluation()

    def _write_run_json(self) -> None:
        run = {
            "model": self.options.model, "ablation": self.options.ablation,
            "world": str(Path(self.options.world).resolve()), "world_size": self.info.world_size,
            "train_config": self.config.to_dict(), "model_config": self.model_config.to_dict(),
            "precision": self.precision.to_dict(),
        }
        self.folder.write_run(run)

    def _resume(self) -> None:
        counters = load_state(self.folder.last, self.model, self.optimizer, self.generator,
                              self.info.rank, self.device)
        self.config.apply_adam_settings(self.optimizer)
        self.update = counters["update"]
        self.train_seconds = counters["train_seconds"]
        self.best = counters["best"]
        if self.info.is_main:
            self.folder.truncate_logs(self.update)

    def _checkpoint(self) -> None:
        counters = {"update": self.update, "train_seconds": self.train_seconds, "best": self.best}
        if not self.info.is_main:  # other ranks' RNG files first: rank 0 moves them into place
            save_state(self.folder.last, self.model, self.optimizer, counters, self.generator, self.info.rank)
        dist_utils.barrier(self.info)
        if self.info.is_main:
            save_state(self.folder.last, self.model, self.optimizer, counters, self.generator, 0)
        dist_utils.barrier(self.info)

    # ----- training ----------------------------------------------------------------------
    def _loop(self) -> None:
        """Train until `updates`, the time budget, or SIGTERM/SIGINT (all end with a checkpoint)."""
        c = self.config
        budget = TimeBudget(self.options.max_minutes)
        interrupted = []
        previous = {sig: signal.signal(sig, lambda *_: interrupted.append(True))
                    for sig in (signal.SIGTERM, signal.SIGINT)}
        bar = tqdm(total=c.updates, initial=self.update, desc="train", mininterval=5.0,
                   disable=not (self.info.is_main and self.options.progress))
        self.model.train()
        while self.update < c.updates:
            tic = time.perf_counter()
            loss, phase = self._train_step()
            self.update += 1
            seconds = time.perf_counter() - tic
            self.train_seconds += seconds
            loss = dist_utils.all_mean(loss, self.info, self.device)
            bar.update(1)
            bar.set_postfix(phase=phase, loss=f"{loss:.3f}")
            if self.train_log is not None and (self.update % c.log_every == 0 or self.update == c.updates):
                eps = c.batch_size * self.info.world_size / max(seconds, 1e-9)
                self.train_log.append({"update": self.update, "phase": phase, "loss": f"{loss:.5f}",
                                       "episodes_per_s": f"{eps:.2f}", "train_seconds": f"{self.train_seconds:.1f}"})
            out_of_time = budget.spent()
            stop = dist_utils.any_true(out_of_time or bool(interrupted), self.info, self.device)
            if self.update % c.eval_every == 0 or self.update == c.updates or stop:
                self._periodic_evaluation()
            if self.update % c.checkpoint_every == 0 or self.update == c.updates or stop:
                self._checkpoint()
            if stop:
                break
        bar.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    def _train_step(self) -> tuple[float, str]:
        c, info = self.config, self.info
        data = for_update(self.data["train"], self.update)
        rows = epoch_batches(len(data), c.batch_size * info.world_size, self.update, c.seed)
        rows = rows[info.rank * c.batch_size : (info.rank + 1) * c.batch_size]
        phase = "pretrain" if self.update < c.pretrain_updates else "finetune"
        with autocast(self.precision.used, self.device):
            if phase == "pretrain":
                loss = pretrain_loss(self.model, self.env, data, rows, self.device, c.mask_prob,
                                     c.mask_weight, self.generator)
            else:
                loss = finetune_loss(self.model, self.env, data, rows, self.device, self.generator,
                                     c.finetune_teacher_weight, c.finetune_teacher_mix)
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(loss).backward()
        dist_utils.average_gradients(self.model, info)
        self.scaler.unscale_(self.optimizer)
        c.clip_gradients(self.model)
        self.scaler.step(self.optimizer)
        self.scaler.update()
        return float(loss.item()), phase

    # ----- evaluation --------------------------------------------------------------------
    def _evaluate(self, model: torch.nn.Module, rows: dict[str, np.ndarray | None]) -> dict[str, Any]:
        """Greedy metrics (and trajectories) per split; every rank takes part."""
        out = {}
        for split, split_rows in rows.items():
            with autocast(self.precision.used, self.device):
                trajectories = policy_trajectories(model, self.env, self.data[split], self.device,
                                                   self.config.eval_batch_size, split_rows, self.info)
            summary, _ = score(self.world, split, trajectories)
            out[split] = {"metrics": summary, "trajectories": trajectories}
        return out

    def _periodic_evaluation(self) -> None:
        results = self._evaluate(self.model, dict(self.eval_rows))
        metric = results[self.select_split]["metrics"][self.config.select_metric]
        improved = metric > self.best
        if improved:
            self.best = metric
        if self.info.is_main:
            for split, res in results.items():
                self.eval_log.append({"update": self.update, "split": split,
                                      "train_seconds": f"{self.train_seconds:.1f}",
                                      **{k: f"{v:.4f}" for k, v in res["metrics"].items()}})
            if improved:
                save_policy(self.out / "best", self.model,
                            {"update": self.update, "split": self.select_split,
                             "metrics": results[self.select_split]["metrics"],
                             "ablation": self.options.ablation, "max_steps": self.config.max_steps},
                            *self._lexicon_source)
            plot_curves(self.out / "train.csv", self.out / "eval.csv", self.out / "curves.png")
        dist_utils.barrier(self.info)

    @cached_property
    def _lexicon_source(self) -> tuple[list[str], str]:
        """The instructions the model learns words from and their description, for every best
        checkpoint's lexicon.json (made once: the augmentation's rewrites are not free)."""
        texts = [text for ep in self.world.split("train") for text in ep.instructions]
        augment = self.config.language_augment
        return (lexicon_texts(texts, augment, self.config.seed),
                f"R2R_train.json of {Path(self.options.world).resolve()}"
                + (f" with language augmentation {augment}" if augment > 0 else ""))

    def _final_evaluation(self) -> dict[str, Any]:
        """Full val splits with the best policy; writes results.json and the trajectories."""
        dist_utils.barrier(self.info)
        best = load_policy(self.out / "best", self.device)
        results = self._evaluate(best.model, {split: None for split in self.eval_rows})
        summary = {
            "model": self.options.model, "ablation": self.options.ablation,
            "best_update": best.train_info["update"],
            "updates": self.update, "train_seconds": round(self.train_seconds, 1),
            "world_size": self.info.world_size, "batch_size": self.config.batch_size,
            "precision": self.precision.to_dict(),
            "splits": {split: res["metrics"] for split, res in results.items()},
        }
        if self.info.is_main:
            for split, res in results.items():
                (self.out / f"trajectories_{split}.json").write_text(json.dumps(res["trajectories"]))
            self.folder.write_results(summary)
        return summary

