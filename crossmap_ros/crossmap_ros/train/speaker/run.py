"""`crossmap train --phase speaker`: a speaker trained on ground truth for a fixed, trained navigator.

Why apart from DBT: the DBT loop trains its CMS on a CMT that is itself still learning, for no
more updates than the CMT gets. The speaker a robot ships (`crossmap describe`, the speaker node)
should read the o_a of the navigator it ships with, and may need many more updates than the
navigator. This run keeps the CMT frozen and trains only the speaker:
  cmt_o_a      the CMS on o_a(t) of the given CMT, causal and bidirectional masks alternating
  raw_actions  a Speaker-Follower-style speaker on the raw action tokens, causal loss only
(`--speaker-masks` sets the schedule apart from the features: the o_a CMS causal-only, or the
raw speaker alternating, for comparisons at equal causal updates. `--speaker-scene` appends each
path node's pooled panorama, model/scene.py, so the speaker sees the goal it names.)
The best checkpoint by mean val SPICE-approx (of val_seen and val_unseen subsets) is kept.

Output folder:
  run.json, train.csv (per update), eval.csv (per evaluation)
  last/     resumable: the speaker with its optimizer, speaker_state.json (counters, RNG)
  speaker/  the best speaker; its trainer_state names the CMT and that CMT's weights digest
  results.json  the best speaker's text scores on fixed val subsets
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from crossmap_ros.model.checkpoint import (
    CheckpointError, load_model, load_optimizer_state, load_trainer_state, load_weights, save_checkpoint,
    weights_digest,
)
from crossmap_ros.model.cmt import CrossMapTransformer
from crossmap_ros.model.precision import resolve_precision
from crossmap_ros.model.scene import scene_dim
from crossmap_ros.model.speaker import CrossMapSpeaker
from crossmap_ros.train.checkpointing import rng_state, save_policy, set_rng_state
from crossmap_ros.train.data import epoch_batches
from crossmap_ros.train.run_folder import RunFolder
from crossmap_ros.train.time_budget import TimeBudget
from crossmap_ros.train.speaker.config import SpeakerRunConfig
from crossmap_ros.train.speaker.training import (
    CMTPathFeatures, PathFeatures, RawPathFeatures, evaluate_speaker, mode_for, path_record,
    speaker_batch, speaker_config, speaker_update,
)
from crossmap_ros.train.training_world import TrainingWorld

VAL_SPLITS = ("val_seen", "val_unseen")
TRAIN_FIELDS = ("update", "mode", "loss", "train_seconds")
EVAL_FIELDS = ("update", "val_seen_SPICE", "val_unseen_SPICE", "val_seen_BLEU4", "val_unseen_BLEU4",
               "val_seen_CIDEr", "val_unseen_CIDEr", "best", "train_seconds")


class SpeakerRun:
    """Train (or resume) one speaker; `run()` returns results.json's content, {} when out of time."""

    def __init__(self, config: SpeakerRunConfig, world: Path, out: Path, cmt: Path | None,
                 device: str = "cpu", resume: bool = False, max_minutes: float | None = None,
                 progress: bool = True, threads: int = 1) -> None:
        torch.set_num_threads(threads)
        self.config, self.resume = config, resume
        self.max_minutes, self.progress = max_minutes, progress
        self.folder = RunFolder(out, {"train.csv": TRAIN_FIELDS, "eval.csv": EVAL_FIELDS}, "speaker_state.json")
        self.device = torch.device(device)
        self.precision = resolve_precision(config.precision, self.device)
        """What `config.precision` computes the speaker's updates in here (run.json, results.json)."""
        self.precision.announce()
        setup = TrainingWorld.load(world, ("train", *VAL_SPLITS), max_tokens=config.max_tokens)
        self.world_dir, self.tables = setup.directory, setup.tables
        self.tokenizer, self.data = setup.tokenizer, setup.data
        self.cmt_dir, self.cmt_digest = None, None
        self.features: PathFeatures = RawPathFeatures()
        dim = self.tables.feature_dim + 5
        if config.features == "cmt_o_a":
            self.cmt_dir, model = _load_cmt(cmt, self.tables.feature_dim, self.device)
            self.cmt_digest = weights_digest(self.cmt_dir)
            self.features, dim = CMTPathFeatures(model), model.config.hidden
        torch.manual_seed(config.seed)
        scenes = scene_dim(self.tables.feature_dim) if config.node_scene else 0
        self.speaker = CrossMapSpeaker(speaker_config(config.size, dim, config.max_steps, config.max_tokens,
                                                      scenes)).to(self.device)
        self.optimizer = config.adam(self.speaker)
        self.generator = torch.Generator().manual_seed(config.seed * 1000 + 7)
        self.update, self.train_seconds, self.best = 0, 0.0, -1.0

    def run(self) -> dict[str, Any]:
        if self.folder.resumable(self.resume):
            self._load()
        else:
            self.folder.clear()
            self.folder.write_run({"speaker_config": self.config.to_dict(), "world": str(self.world_dir.resolve()),
                                   "cmt": None if self.cmt_dir is None else str(self.cmt_dir.resolve()),
                                   "cmt_sha256": self.cmt_digest, "precision": self.precision.to_dict()})
        logs = self.folder.open_logs()
        self.train_log, self.eval_log = logs["train.csv"], logs["eval.csv"]
        return self._finish() if self._loop() else {}

    def _loop(self) -> bool:
        c, train = self.config, self.data["train"]
        budget = TimeBudget(self.max_minutes)
        bidirectional = c.mask_schedule == "alternating"
        bar = tqdm(total=c.updates, initial=self.update, desc=f"speaker:{c.features}", mininterval=5.0,
                   disable=not self.progress)
        while self.update < c.updates:
            tic = time.perf_counter()
            rows = epoch_batches(len(train), c.batch_size, self.update, c.seed)
            batch = speaker_batch(self.features, path_record(self.tables, train, rows, c.max_steps),
                                  train, rows, self.device, scene=c.node_scene)
            mode = mode_for(self.update, bidirectional)
            loss = speaker_update(self.speaker, self.optimizer, batch, mode, self.generator, c.grad_clip,
                                  self.precision.used)
            if not np.isfinite(loss):
                raise FloatingPointError(f"speaker loss is {loss} at update {self.update + 1}; lower --lr")
            self.update += 1
            self.train_seconds += time.perf_counter() - tic
            self.train_log.append({"update": self.update, "mode": mode, "loss": f"{loss:.4f}",
                                   "train_seconds": f"{self.train_seconds:.1f}"})
            bar.update(1)
            bar.set_postfix(loss=f"{loss:.3f}", best_spice=f"{self.best:.2f}")
            if self.update % c.eval_every == 0 or self.update == c.updates:
                self._evaluate()
            out_of_time = budget.spent()
            if self.update % c.checkpoint_every == 0 or out_of_time or self.update == c.updates:
                self._checkpoint()
            if out_of_time and self.update < c.updates:
                bar.close()
                return False
        bar.close()
        return True

    def _scores(self, paths: int) -> dict[str, dict[str, float]]:
        return {split: evaluate_speaker(self.speaker, self.features, self.tokenizer, self.tables,
                                        self.data[split], self.config.max_steps, self.device, paths)[0]
                for split in VAL_SPLITS}

    def _evaluate(self) -> None:
        """Score on fixed val subsets; a new best (mean SPICE-approx) replaces speaker/."""
        text = self._scores(self.config.eval_paths)
        mean_spice = float(np.mean([text[s]["SPICE_approx_100"] for s in VAL_SPLITS]))
        improved = mean_spice > self.best
        if improved:
            self.best = mean_spice
            self._save_speaker(self.folder.out / "speaker")
        row: dict[str, Any] = {"update": self.update, "best": int(improved),
                               "train_seconds": f"{self.train_seconds:.1f}"}
        for s in VAL_SPLITS:
            row.update({f"{s}_SPICE": f"{text[s]['SPICE_approx_100']:.2f}",
                        f"{s}_BLEU4": f"{text[s]['BLEU-4']:.4f}", f"{s}_CIDEr": f"{text[s]['CIDEr']:.4f}"})
        self.eval_log.append(row)

    def _save_speaker(self, directory: Path) -> None:
        save_policy(directory, self.speaker, {
            "features": self.config.features, "update": self.update,
            "cmt": None if self.cmt_dir is None else str(self.cmt_dir.resolve()), "cmt_sha256": self.cmt_digest})

    def _finish(self) -> dict[str, Any]:
        """Scores of the best speaker on the final (larger) fixed subsets."""
        evaluated = self.eval_log.rows()
        if not evaluated or int(evaluated[-1]["update"]) < self.update:  # ended between evaluations
            self._evaluate()
        best = self.folder.out / "speaker"
        load_weights(best, self.speaker)
        results = {"features": self.config.features, "updates": self.update,
                   "best_update": load_trainer_state(best)["update"],
                   "train_seconds": round(self.train_seconds, 1), "precision": self.precision.to_dict(),
                   "speaker": self._scores(self.config.final_paths)}
        self.folder.write_results(results)
        return results

    def _checkpoint(self) -> None:
        state = {"update": self.update, "train_seconds": self.train_seconds, "best": self.best,
                 "rng": rng_state(self.generator)}
        with self.folder.replacing_last() as tmp:
            save_checkpoint(tmp, self.speaker, self.optimizer)
            (tmp / "speaker_state.json").write_text(json.dumps(state))

    def _load(self) -> None:
        last = self.folder.last
        load_weights(last, self.speaker)
        load_optimizer_state(last, self.optimizer, self.device)
        self.config.apply_adam_settings(self.optimizer)
        state = json.loads((last / "speaker_state.json").read_text())
        self.update, self.train_seconds, self.best = state["update"], state["train_seconds"], state["best"]
        set_rng_state(state["rng"], self.generator)
        self.folder.truncate_logs(self.update)


def _load_cmt(cmt: Path | None, feature_dim: int, device: torch.device) -> tuple[Path, CrossMapTransformer]:
    """The navigator whose o_a the CMS reads; errors name the folder and what is wrong."""
    if cmt is None:
        raise ValueError("--cmt CHECKPOINT is required for cmt_o_a features (or use --speaker-features raw_actions)")
    model = load_model(cmt, device)
    if not isinstance(model, CrossMapTransformer):
        raise CheckpointError(f"{cmt}: the CMS reads CMT o_a, but this checkpoint is not a CMT")
    if model.config.view_dim != feature_dim:
        raise CheckpointError(f"{cmt}: CMT reads {model.config.view_dim}-d views, the world has {feature_dim}")
    return Path(cmt), model
