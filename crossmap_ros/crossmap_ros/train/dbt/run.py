"""Double back-translation (DBT) of the CMT and the CMS, and the paper's ablations, in one loop.

Variants (Tables 2-3 of the paper), all with the same CMT updates and the same episodes per update:
  type1  CMT without DBT and without cross-modal path masking
  type2  CMT without DBT (path masking in pre-training)
  bt     BT-only: a speaker trained separately on ground truth (raw path features, generation loss
         only, as in Speaker-Follower) labels the augmentation paths once; the CMT trains type2-style
         with part of each fine-tuning batch drawn from those pairs (see `_finetune_step`)
  dbt    full CMT: mutual pre-training of CMT and CMS on ground truth (the speaker's loss
         back-propagates into the CMT through o_a, `DBTConfig.mutual`), then per epoch
         (1) the CMS learns from the o_a of the CMT's own sampled rollouts of the batch's human
             rows that reached the goal along the described route (`DBTConfig.speaker_rollouts`,
             `speaker_min_ndtw`; with `speaker_gt_paths` also from those rows' reference paths),
             still mutually,
         (2) CMS instructions for ground-truth train paths with SPICE_approx >= lambda train the CMT,
         (3) once the CMS's mean validation SPICE_approx passes lambda, it labels augmentation
             paths (R2R_aug.json and the train paths a subset leaves unlabeled) for the next
             epoch's CMT training: by default the next ones of a stream through the whole set,
             as many as the epoch's batches take (`DBTConfig.aug_paths_per_epoch`, `aug_draw`).
The CMS reads o_a unless `DBTConfig.speaker_features` is raw_actions (the path's action tokens, as
BT-only's speaker reads them: the control for what reading o_a costs its labels) or cmt_o_a_init
(o_a of the CMT as seeded, a copy no update touches: o_a that never moves under the CMS).
Synthetic instructions (DBT (2)-(3), BT-only's labels) are decoded as the shipped speaker decodes
(beam and n-gram blocking of model/decoding.py, `DBTConfig.synthetic_beam`), in batches; the
share of them that repeat another path's text is logged per epoch. They take at most
`DBTConfig.synthetic_share` of each fine-tuning batch.
Fine-tuning in every variant is DAgger-style (`DBTConfig.finetune_teacher_mix`), since plain
sampled fine-tuning unlearns STOP here. Human rows come from one stream of seeded permutations
read by a cursor (`DBTState.human_rows_used`), so no human instruction repeats before all were
used, whatever share synthetic pairs take. With `DBTConfig.human_fraction` < 1 the human rows are a
fixed subset of the train paths (`data.human_subset`) and the other train paths are unlabeled
paths beside R2R_aug. Path masking is a pre-training loss only. SPICE here
is `eval.spice_approx` (a SPICE-style tuple F-score, not official SPICE), on 0..100.

Output folder:
  run.json, train.csv (per update), epochs.csv (per epoch: filter counts, duplicate share of the
         synthetic instructions, CMS and CMT val scores)
  last/  resumable (train/driver.py): cmt/ and speaker/ (safetensors + JSON), run_state.json
         (counters, pools, RNG)
  cmt/   the final policy (`crossmap eval --checkpoint`); cmt/speaker/ its speaker (`crossmap describe`)
  results.json  final CMT metrics and speaker text scores on fixed val subsets
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from crossmap_ros.model.checkpoint import read_json, save_checkpoint, weights_digest
from crossmap_ros.model.describe import INITIAL_CMT_DIR
from crossmap_ros.model.speaker import CrossMapSpeaker
from crossmap_ros.train.checkpointing import save_policy
from crossmap_ros.train.config import TrainConfig, build_model, model_config
from crossmap_ros.train.data import InstructionDataset, StepRecord, epoch_batches, stream_rows
from crossmap_ros.train.dbt.config import INITIAL_O_A, DBTConfig
from crossmap_ros.train.driver import LegacyState, Phase, Step
from crossmap_ros.train.dbt.data import (
    HumanSubset, Synthetic, augmentation_allowed, choose, duplicate_rate, human_subset, label_pairs, labeled_rows,
    paths_dataset, speaker_rows_mask, spice_filter, success_mask, synthetic_dataset,
)
from crossmap_ros.world.r2r import Episode
from crossmap_ros.train.env import NavEnv
from crossmap_ros.eval.rollouts.agents import policy_trajectories, score
from crossmap_ros.train.losses import finetune_loss, finetune_rollout_loss, pretrain_loss
from crossmap_ros.train.rollout import rollout
from crossmap_ros.train.speaker.training import (
    CMTPathFeatures, PathFeatures, RawPathFeatures, describe_items, evaluate_speaker,
    mode_for, one_item_per_path, path_record, speaker_batch, speaker_config, speaker_loss,
)
from crossmap_ros.train.training_world import TrainingWorld

VAL_SPLITS = ("val_seen", "val_unseen")
EVAL_SEED = 0
"""Evaluation subsets are drawn with this fixed seed, so every variant and seed is scored alike."""
DECODE_BATCH = 64
"""Paths per decoding call when the speaker writes synthetic instructions (the chunk of
`generate_instructions`, so a chunk is one decode)."""
TRAIN_FIELDS = ("update", "phase", "cmt_loss", "speaker_loss", "rollout_success", "speaker_rows",
                "synthetic_rows", "train_seconds", "cpu_seconds")
EPOCH_FIELDS = ("epoch", "update", "gt_generated", "gt_passed", "gt_spice_mean", "aug_labeled",
                "synthetic_duplicates", "aug_enabled_next", "cms_val_seen_SPICE", "cms_val_unseen_SPICE", "cms_val_seen_BLEU4",
                "cms_val_unseen_BLEU4", "cmt_val_seen_SR", "cmt_val_unseen_SR", "train_seconds", "cpu_seconds")


@dataclass
class DBTState:
    """Everything besides weights, counters and RNGs that a resumed run needs (JSON; the driver
    keeps the update counter and the training time)."""

    human_rows_used: int = 0
    """Human train rows drawn so far: the cursor into one stream of seeded permutations
    (`data.stream_rows`), so a smaller human share in fine-tuning moves on to unseen rows. A
    state file written before this field derives it as update * batch_size (what pre-training
    drew; the old fine-tuning sampler had no cursor)."""
    speaker_steps: int = 0
    """Speaker optimizer updates so far (alternation of causal/bidirectional masking)."""
    epoch_prepared: int = 0
    aug_enabled: bool = False
    gt_pool: list[dict] = field(default_factory=list)
    aug_pool: list[dict] = field(default_factory=list)
    epoch_info: dict[str, Any] = field(default_factory=dict)
    speaker_seconds: float = 0.0
    """Time of BT-only's separate speaker training and labeling (outside the CMT loop)."""
    speaker_rollout_seconds: float = 0.0
    """Time of DBT's extra no-grad rollouts for the CMS (inside train_seconds)."""
    aug_paths_used: int = 0
    """Augmentation paths labeled so far: the cursor of `DBTConfig.aug_draw` "stream"."""
    synthetic_decodes: list[dict] = field(default_factory=list)
    """Per labeling (each DBT epoch; BT-only's one, as epoch 0): {"epoch", "decoded": paths the
    speaker described, "duplicate_rate": `data.duplicate_rate` of their texts} (results.json)."""


class DBTRun(Phase):
    """One run of a variant, a phase of the run driver (train/driver.py); `run()` trains (or
    resumes), checkpoints and writes results ({} when stopped before the last update)."""

    log_fields = {"train.csv": TRAIN_FIELDS, "epochs.csv": EPOCH_FIELDS}
    legacy_state = "dbt_state.json"

    def __init__(self, config: DBTConfig, world: Path, out: Path, device: str = "cpu",
                 resume: bool = False, max_minutes: float | None = None, progress: bool = True,
                 threads: int = 1) -> None:
        torch.set_num_threads(threads)
        self.name = f"dbt:{config.variant}"
        super().__init__(config, out, torch.device(device), resume, max_minutes, progress)
        self.config: DBTConfig = config
        setup = TrainingWorld.load(world, ("train", *VAL_SPLITS))
        self.world_dir, self.world, self.tables = setup.directory, setup.world, setup.tables
        self.tokenizer, self.data = setup.tokenizer, setup.data
        self.aug_episodes = self.world.splits.get("aug", [])
        self.subset: HumanSubset | None = None
        """Low-resource runs (human_fraction < 1): the human paths kept; `data["train"]` holds only
        their instructions (the CMT's human rows, the GT paths DBT (2) describes, BT-only's speaker
        data) and the other train paths join `aug_episodes`, which the speaker labels."""
        if config.human_fraction < 1.0:
            self.subset = human_subset(self.world.split("train"), config.human_fraction)
            self.data = {**self.data, "train": labeled_rows(self.data["train"], self.subset.kept_ids)}
            self.aug_episodes = [*self.aug_episodes, *self.subset.unlabeled]
        self.env = NavEnv(self.tables, config.max_steps)
        c = config
        self.cmt_config = model_config("cmt", TrainConfig(model_size=c.model_size, max_steps=c.max_steps),
                                       self.tables.feature_dim)
        torch.manual_seed(c.seed)
        self.cmt = build_model("cmt", self.cmt_config, setup).to(self.device)
        self.cmt_opt = c.make_optimizer(self.cmt)
        self.features: PathFeatures | None = None
        """What the speaker describes from (no gradient)."""
        self.train_features: PathFeatures | None = None
        """What the speaker learns from: o_a with gradient into the CMT when `mutual`."""
        self.speaker: CrossMapSpeaker | None = None
        self.initial_cmt: torch.nn.Module | None = None
        """The CMT as seeded, held fixed: what a cmt_o_a_init CMS reads (rebuilt alike on resume)."""
        if c.variant in ("dbt", "bt"):
            if self.speaker_reads == INITIAL_O_A:
                self.initial_cmt = copy.deepcopy(self.cmt).eval().requires_grad_(False)
                self.features = self.train_features = CMTPathFeatures(self.initial_cmt)
            elif self.reads_cmt:
                self.features = CMTPathFeatures(self.cmt)
                self.train_features = CMTPathFeatures(self.cmt, trainable=c.mutual)
            else:
                self.features = self.train_features = RawPathFeatures()
            dim = self.tables.feature_dim + 5 if self.speaker_reads == "raw_actions" else self.cmt_config.hidden
            self.speaker = CrossMapSpeaker(speaker_config(c.speaker_size, dim, c.max_steps)).to(self.device)
            self.speaker_opt = c.make_optimizer(self.speaker)
        torch.manual_seed(c.seed * 1000 + 1)
        self.generator = torch.Generator().manual_seed(c.seed * 1000 + 7)
        self.state = DBTState()
        self.synthetic: InstructionDataset | None = None
        self.eval_rows = {s: choose(len(self.data[s]), c.eval_episodes, [EVAL_SEED, 1]) for s in VAL_SPLITS}

    @property
    def speaker_reads(self) -> str:
        """What the speaker reads: DBT's CMS its `speaker_features`; BT-only's separate speaker,
        which trains before the CMT, raw actions."""
        return self.config.speaker_features if self.config.variant == "dbt" else "raw_actions"

    @property
    def reads_cmt(self) -> bool:
        """The speaker reads the o_a of the CMT in training, the one this run exports."""
        return self.speaker_reads == "cmt_o_a"

    @property
    def human_data(self) -> dict[str, Any]:
        """The human train data this run trains on, for run.json and results.json."""
        if self.subset is not None:
            return self.subset.summary()
        train = self.world.split("train")
        return {"fraction": 1.0, "kept_paths": len(train), "kept_instructions": len(self.data["train"]),
                "train_paths": len(train), "train_instructions": len(self.data["train"]), "unlabeled_paths": 0}

    # ----- the driver's hooks ----------------------------------------------------------------
    @property
    def total_updates(self) -> int:
        return self.config.updates

    def modules(self) -> dict[str, tuple[torch.nn.Module, torch.optim.Optimizer]]:
        """last/cmt, and last/speaker where the variant has a speaker."""
        out = {"cmt": (self.cmt, self.cmt_opt)}
        if self.speaker is not None:
            out["speaker"] = (self.speaker, self.speaker_opt)
        return out

    def run_record(self) -> dict[str, Any]:
        return {"dbt_config": self.config.to_dict(), "cmt_config": self.cmt_config.to_dict(),
                "world": str(self.world_dir.resolve()), "human_data": self.human_data,
                "precision": self.precision.to_dict()}

    def extra_state(self) -> dict[str, Any]:
        return dataclasses.asdict(self.state)

    def load_extra_state(self, state: dict[str, Any]) -> None:
        """The pools of the epoch in progress are rebuilt into its synthetic dataset. A state
        written before the human-row cursor derives it as update * batch_size (what pre-training
        drew; the old fine-tuning sampler had no cursor)."""
        state = {"human_rows_used": self.counters.update * self.config.batch_size, **state}
        self.state = DBTState(**state)
        if self.state.epoch_prepared:
            self._build_synthetic()

    def read_legacy(self, last: Path) -> LegacyState:
        """last/ before the driver: cmt/, speaker/ and dbt_state.json {"state": DBTState with the
        update and train_seconds in it, "rng"}."""
        saved = read_json(last / self.legacy_state)
        fields = dict(saved["state"])
        state = {"update": fields.pop("update"), "train_seconds": fields.pop("train_seconds"),
                 "phase": fields, "rng": saved["rng"]}
        return LegacyState(state, {name: last / name for name in self.modules()})

    def before_loop(self) -> bool:
        """BT-only trains its separate speaker first (checkpointed once it has labeled)."""
        return self.config.variant == "bt" and self._separate_speaker()

    def before_step(self) -> None:
        epoch = self.config.epoch_of(self.counters.update)
        if epoch >= 1 and self.state.epoch_prepared < epoch:
            self._prepare_epoch(epoch)

    def step(self) -> Step:
        epoch = self.config.epoch_of(self.counters.update)
        row = self._pretrain_step() if epoch == 0 else self._finetune_step()
        return Step(row, {"epoch": epoch, "loss": row["cmt_loss"]})

    def after_step(self, stop: bool) -> bool:
        """Per-epoch evaluation at each epoch's end, which is always checkpointed."""
        c, update = self.config, self.counters.update
        epoch_end = update >= c.pretrain_updates and (update - c.pretrain_updates) % c.epoch_updates == 0
        if epoch_end:
            self._end_epoch(c.epoch_of(update - 1))
        return epoch_end

    # ----- steps -----------------------------------------------------------------------------
    def _step(self, optimizer: torch.optim.Optimizer, model: torch.nn.Module, loss: torch.Tensor,
              schedule: tuple[int, int] | None = None) -> float:
        self.update_models(loss, [(model, optimizer)], schedule)
        return float(loss.item())

    def _joint_step(self, cmt_loss: torch.Tensor, speaker_loss: torch.Tensor) -> None:
        """Mutual training: one backward of both losses (the speaker's reaches the CMT through
        o_a), each model's gradients clipped by its own norm, both optimizers step."""
        assert self.speaker is not None
        self.update_models(cmt_loss + speaker_loss, [(self.cmt, self.cmt_opt), (self.speaker, self.speaker_opt)])

    def _with_speaker(self, cmt_loss: torch.Tensor, rows: np.ndarray,
                      parts: list[tuple[StepRecord, np.ndarray | None]]) -> dict[str, str]:
        """The CMT's update and the CMS's on each part's paths `rec` (its rows `keep`, None: all)
        paired with the instructions of `rows`, the parts' losses averaged by rows as one batch
        would be: one joint step when `mutual`, else the CMT first, then the speaker on the
        updated CMT's o_a (frozen, no gradient into the CMT)."""
        assert self.speaker is not None and self.train_features is not None
        c, train = self.config, self.data["train"]

        def loss() -> torch.Tensor:
            mode = mode_for(self.state.speaker_steps, c.speaker_masks == "alternating")
            whole = (speaker_batch(self.train_features, rec, train, rows, self.device) for rec, _ in parts)
            batches = [b if keep is None else b.take(torch.from_numpy(keep).to(self.device))
                       for b, (_, keep) in zip(whole, parts)]
            total = sum(b.input_ids.shape[0] for b in batches)
            return sum(speaker_loss(self.speaker, b, mode, self.generator, self.precision.used)
                       * (b.input_ids.shape[0] / total) for b in batches)

        if not c.mutual:
            cmt = self._step(self.cmt_opt, self.cmt, cmt_loss)
            spk = self._step(self.speaker_opt, self.speaker, loss())
            self.state.speaker_steps += 1
            return {"cmt_loss": f"{cmt:.4f}", "speaker_loss": f"{spk:.4f}"}
        spk_loss = loss()
        self.state.speaker_steps += 1
        self._joint_step(cmt_loss, spk_loss)
        return {"cmt_loss": f"{float(cmt_loss.item()):.4f}", "speaker_loss": f"{float(spk_loss.item()):.4f}"}

    def _human_rows(self, count: int) -> np.ndarray:
        """The next `count` rows of the human stream (advances the cursor)."""
        rows = stream_rows(len(self.data["train"]), self.state.human_rows_used, count, self.config.seed)
        self.state.human_rows_used += count
        return rows

    def _pretrain_step(self) -> dict[str, Any]:
        """Teacher forcing (+ path masking unless type1); DBT also trains the CMS on the GT paths."""
        c, train = self.config, self.data["train"]
        rows = self._human_rows(c.batch_size)
        self.cmt.train()
        with self.autocast():
            loss = pretrain_loss(self.cmt, self.env, train, rows, self.device, c.mask_prob,
                                 self._mask_weight, self.generator)
        if c.variant != "dbt":
            return {"phase": "pretrain", "cmt_loss": f"{self._step(self.cmt_opt, self.cmt, loss):.4f}"}
        rec = path_record(self.tables, train, rows, c.max_steps)
        return {"phase": "pretrain", **self._with_speaker(loss, rows, [(rec, None)]), "speaker_rows": len(rows)}

    @property
    def _mask_weight(self) -> float:
        return 0.0 if self.config.variant == "type1" else 1.0

    def _finetune_step(self) -> dict[str, Any]:
        """DAgger rollouts on GT (+ synthetic pairs); DBT (1): the CMS learns from own successes.

        Rollouts sample the policy and follow the teacher at rate `finetune_teacher_mix`; the loss
        is the teacher's cross-entropy at every visited node plus `finetune_teacher_weight` times
        teacher forcing (unmasked), on GT and synthetic pairs alike. Synthetic pairs take
        `synthetic_rows_max` rows (`DBTConfig.synthetic_share` of the batch), fewer when the epoch's
        pool is smaller than that many per update (`_synthetic_rows` says how often a pair is drawn),
        so the CMT sees as many episodes per update as without DBT; the human rows are the next
        ones of the stream.
        """
        c, train = self.config, self.data["train"]
        syn = self.synthetic
        n_syn = 0 if syn is None else min(c.synthetic_rows_max, math.ceil(len(syn) / c.epoch_updates))
        n_gt = c.batch_size - n_syn
        rows = self._human_rows(n_gt)
        self.cmt.train()
        recipe = {"teacher_weight": c.finetune_teacher_weight, "teacher_mix": c.finetune_teacher_mix}
        with self.autocast():
            loss, trajectories, rec = finetune_rollout_loss(self.cmt, self.env, train, rows, self.device,
                                                            self.generator, **recipe)
            loss = loss * (n_gt / c.batch_size)
            if syn is not None and n_syn > 0:
                loss = loss + finetune_loss(self.cmt, self.env, syn, self._synthetic_rows(n_syn), self.device,
                                            self.generator, **recipe) * (n_syn / c.batch_size)
        goals = [(train.items[r].episode.scan, train.items[r].episode.path[-1]) for r in rows]
        row: dict[str, Any] = {"phase": "finetune", "synthetic_rows": n_syn,
                               "rollout_success": int(success_mask(self.tables, trajectories, goals,
                                                                   c.success_radius).sum())}
        if c.variant == "dbt":
            trajectories, rec = self._speaker_rollouts(rows, trajectories, rec)
            ok = speaker_rows_mask(self.tables, trajectories, [train.items[r].episode for r in rows],
                                   c.success_radius, c.speaker_min_ndtw)
            parts = [(rec, np.flatnonzero(ok))] if ok.any() else []
            if c.speaker_gt_paths:
                parts.append((path_record(self.tables, train, rows, c.max_steps), None))
            row["speaker_rows"] = int(ok.sum()) + (len(rows) if c.speaker_gt_paths else 0)
            if parts:
                return {**row, **self._with_speaker(loss, rows, parts)}
        return {**row, "cmt_loss": f"{self._step(self.cmt_opt, self.cmt, loss):.4f}"}

    def _synthetic_rows(self, count: int) -> np.ndarray:
        """This update's rows of the synthetic pool. stream (`DBTConfig.aug_draw`): the pool's
        updates walk one permutation of it from their first (an epoch's pool in DBT, BT-only's one
        pool over all its epochs), so no pair trains twice before all have; sample: the stream of
        the update counter, reseeded each epoch (the loop before the field)."""
        c, s, update = self.config, self.state, self.counters.update
        if c.aug_draw == "sample":
            return epoch_batches(len(self.synthetic), count, update, c.seed + 7919 * s.epoch_prepared)
        epoch = 1 if c.variant == "bt" else s.epoch_prepared
        first = c.pretrain_updates + (epoch - 1) * c.epoch_updates
        return epoch_batches(len(self.synthetic), count, update - first, c.seed + 7919 * epoch)

    def _speaker_rollouts(self, rows: np.ndarray, trajectories: list[dict],
                          rec: StepRecord) -> tuple[list[dict], StepRecord]:
        """The rollouts of `rows` the CMS may learn from (`DBTConfig.speaker_rollouts`): the CMT's
        own, sampled without teacher and without gradient (the fine-tuning rollouts themselves
        when they had no teacher), or the DAgger rollouts `trajectories`/`rec` (dagger)."""
        c = self.config
        if c.speaker_rollouts == "dagger" or c.finetune_teacher_mix == 0:
            return trajectories, rec
        tic = time.perf_counter()
        with self.autocast():
            own, own_rec = rollout(self.cmt, self.env, self.data["train"], rows, self.device, sample=True,
                                   generator=self.generator, record=True)
        self.state.speaker_rollout_seconds += time.perf_counter() - tic
        assert own_rec is not None
        return own, own_rec

    # ----- speaker-generated data ------------------------------------------------------------
    def _decode(self, data: InstructionDataset, rows: np.ndarray, desc: str) -> list[str]:
        """Synthetic instructions for the reference paths of `rows` of `data`, decoded as the
        config says (`synthetic_beam`, `synthetic_no_repeat_ngram`), DECODE_BATCH paths a call,
        under the run's autocast: bf16 decoded beam-3 paths 2.2x faster than fp32 at equal text
        scores on an AMD EPYC Zen 5 (avx512_bf16; bench/decode_precision.py), and `auto` keeps fp32
        where bf16 is emulated."""
        c = self.config
        texts: list[str] = []
        bar = tqdm(total=len(rows), desc=desc, unit="path", mininterval=5.0, disable=not self.progress)
        for start in range(0, len(rows), DECODE_BATCH):
            chunk = rows[start:start + DECODE_BATCH]
            with self.autocast():
                texts += describe_items(self.speaker, self.features, self.tokenizer, self.tables, data, chunk,
                                        c.max_steps, self.device, c.synthetic_beam, c.synthetic_no_repeat_ngram)
            bar.update(len(chunk))
        bar.close()
        return texts

    def _label(self, episodes: list[Episode], prefix: str) -> list[Synthetic]:
        """Speaker instructions for unlabeled paths (`_decode`)."""
        if not episodes:
            return []
        texts = self._decode(paths_dataset(episodes), np.arange(len(episodes)), f"{self.name}:label {prefix}")
        return label_pairs(episodes, texts, prefix)

    def _augmentation_paths(self, epoch: int, taken: int = 0) -> list[Episode]:
        """The paths a labeling takes (`DBTConfig.aug_draw`) for the epochs it serves (DBT: one;
        BT-only: all): `aug_paths_per_epoch` of them an epoch, or, when that is 0, the synthetic
        rows those epochs take less the `taken` ones other pairs fill."""
        c, s, n = self.config, self.state, len(self.aug_episodes)
        epochs = c.epochs if c.variant == "bt" else 1
        if c.aug_draw == "sample":
            count = c.aug_paths_per_epoch * epochs
            return list(self.aug_episodes) if count == 0 else [
                self.aug_episodes[i] for i in choose(n, count, [c.seed, epoch, 3])]
        count = min(n, c.aug_paths_per_epoch * epochs or max(0, c.synthetic_capacity * epochs - taken))
        rows = stream_rows(n, s.aug_paths_used, count, c.seed * 1000 + 3)
        s.aug_paths_used += count
        return [self.aug_episodes[i] for i in rows]

    def _record_decodes(self, epoch: int, texts: list[str]) -> str:
        """Keep the duplicate share of one labeling's texts (results.json); its epochs.csv cell."""
        rate = duplicate_rate(texts)
        self.state.synthetic_decodes.append({"epoch": epoch, "decoded": len(texts), "duplicate_rate": round(rate, 4)})
        return f"{rate:.4f}"

    def _prepare_epoch(self, epoch: int) -> None:
        """DBT (2) and (3) at the start of an epoch: the synthetic pairs the CMT trains on."""
        c, s = self.config, self.state
        info: dict[str, Any] = {"gt_generated": 0, "gt_passed": 0, "gt_spice_mean": "", "aug_labeled": 0}
        if c.variant == "dbt":
            train = self.data["train"]
            path_rows, refs = one_item_per_path(train)
            rows = path_rows[choose(len(path_rows), c.gt_paths_per_epoch, [c.seed, epoch, 2])]
            texts = self._decode(train, rows, f"{self.name}:describe gt")
            keys = [str(train.items[r].episode.path_id) for r in rows]
            passed, scores = spice_filter(dict(zip(keys, texts)), {k: refs[k] for k in keys}, c.lam)
            kept = [i for i, k in enumerate(keys) if k in set(passed)]
            pairs = label_pairs([train.items[rows[i]].episode for i in kept], [texts[i] for i in kept], "gt")
            s.gt_pool = [p.to_json() for p in pairs]
            s.aug_pool = []
            if s.aug_enabled:
                paths = self._augmentation_paths(epoch, taken=len(s.gt_pool))
                s.aug_pool = [p.to_json() for p in self._label(paths, "aug")]
            info.update(gt_generated=len(rows), gt_passed=len(passed),
                        gt_spice_mean=f"{np.mean(list(scores.values())):.2f}", aug_labeled=len(s.aug_pool),
                        synthetic_duplicates=self._record_decodes(
                            epoch, [*texts, *(p["instruction"] for p in s.aug_pool)]))
        elif c.variant == "bt":
            info["aug_labeled"] = len(s.aug_pool)
            info["synthetic_duplicates"] = f"{duplicate_rate([p['instruction'] for p in s.aug_pool]):.4f}"
        s.epoch_info = info
        s.epoch_prepared = epoch
        self._build_synthetic()

    def _build_synthetic(self) -> None:
        pairs = [Synthetic(**p) for p in self.state.gt_pool + self.state.aug_pool]
        self.synthetic = synthetic_dataset(pairs, self.tokenizer)

    def _separate_speaker(self) -> bool:
        """BT-only: train the speaker on ground truth alone, then label the augmentation once;
        False when a resumed run had done both already."""
        c, s, train = self.config, self.state, self.data["train"]
        if s.speaker_steps >= c.speaker_updates_total and s.aug_pool:
            return False
        tic = time.perf_counter()
        bar = tqdm(total=c.speaker_updates_total, initial=s.speaker_steps, desc="bt:speaker",
                   mininterval=5.0, disable=not self.progress)
        while s.speaker_steps < c.speaker_updates_total:
            rows = epoch_batches(len(train), c.speaker_batch_size, s.speaker_steps, c.seed + 17)
            batch = speaker_batch(self.features, path_record(self.tables, train, rows, c.max_steps),
                                  train, rows, self.device)
            self._step(self.speaker_opt, self.speaker,
                       speaker_loss(self.speaker, batch, "causal", self.generator, self.precision.used),
                       (s.speaker_steps, c.speaker_updates_total))
            s.speaker_steps += 1  # Speaker-Follower's speaker: causal masking only
            bar.update(1)
        bar.close()
        s.aug_pool = [p.to_json() for p in self._label(
            self._augmentation_paths(0), "aug")]
        self._record_decodes(0, [p["instruction"] for p in s.aug_pool])
        s.speaker_seconds += time.perf_counter() - tic
        return True

    # ----- evaluation ------------------------------------------------------------------------
    def _cmt_scores(self, rows: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
        out = {}
        for split, split_rows in rows.items():
            with self.autocast():
                traj = policy_trajectories(self.cmt, self.env, self.data[split], self.device,
                                           self.config.batch_size * 2, split_rows)
            out[split] = score(self.world, split, traj)[0]
        return out

    def _speaker_scores(self, paths: int) -> dict[str, dict[str, float]]:
        if self.speaker is None:
            return {}
        return {split: evaluate_speaker(self.speaker, self.features, self.tokenizer, self.tables,
                                        self.data[split], self.config.max_steps, self.device,
                                        paths, seed=EVAL_SEED)[0] for split in VAL_SPLITS}

    def _end_epoch(self, epoch: int) -> None:
        """Log the epoch's counts and val scores; DBT decides whether to label augmentation next."""
        c, s = self.config, self.state
        nav = self._cmt_scores(self.eval_rows)
        text = self._speaker_scores(c.eval_paths)
        if c.variant == "dbt":
            mean_spice = float(np.mean([text[sp]["SPICE_approx_100"] for sp in VAL_SPLITS]))
            s.aug_enabled = augmentation_allowed(mean_spice, c.lam)
        row = {"epoch": epoch, "update": self.counters.update, **s.epoch_info,
               "aug_enabled_next": int(s.aug_enabled), **self.counters.logged()}
        for split in VAL_SPLITS:
            row[f"cmt_{split}_SR"] = f"{nav[split]['SR']:.4f}"
            if text:
                row[f"cms_{split}_SPICE"] = f"{text[split]['SPICE_approx_100']:.2f}"
                row[f"cms_{split}_BLEU4"] = f"{text[split]['BLEU-4']:.4f}"
        self.logs["epochs.csv"].append(row)

    def finish(self) -> dict[str, Any]:
        """Export the policy (+ speaker) and score them on the fixed final subsets."""
        c, s = self.config, self.state
        policy = self.folder.out / "cmt"
        save_policy(policy, self.cmt, {"update": self.counters.update, "ablation": "none", "max_steps": c.max_steps,
                                       "variant": c.variant},
                    (item.instruction for item in self.data["train"].items),
                    f"the human train instructions of {self.world_dir.resolve()} (fraction {c.human_fraction})")
        if self.speaker is not None:
            reads: dict[str, str] = {}
            if self.reads_cmt:
                reads = {"cmt": str(policy.resolve()), "cmt_sha256": weights_digest(policy)}
            elif self.initial_cmt is not None:  # kept beside the speaker: describing needs the same o_a
                initial = save_checkpoint(policy / "speaker" / INITIAL_CMT_DIR, self.initial_cmt,
                                          trainer_state={"update": 0, "seed": c.seed})
                reads = {"cmt": INITIAL_CMT_DIR, "cmt_sha256": weights_digest(initial)}
            save_checkpoint(policy / "speaker", self.speaker, trainer_state={
                "features": self.speaker_reads, "variant": c.variant, **reads})
        rows = {sp: choose(len(self.data[sp]), c.final_episodes, [EVAL_SEED, 2]) for sp in VAL_SPLITS}
        results = {
            "variant": c.variant, "seed": c.seed, "updates": self.counters.update,
            **self.counters.summary(), "speaker_seconds": round(s.speaker_seconds, 1),
            "speaker_rollout_seconds": round(s.speaker_rollout_seconds, 1),
            "speaker_updates": s.speaker_steps if self.speaker is not None else 0,
            "human_data": self.human_data, "precision": self.precision.to_dict(),
            "synthetic_instructions": {"beam": c.synthetic_beam, "no_repeat_ngram": c.synthetic_no_repeat_ngram,
                                       "labelings": s.synthetic_decodes},
            "navigation": self._cmt_scores(rows), "speaker": self._speaker_scores(c.final_paths),
        }
        self.folder.write_results(results)
        return results
