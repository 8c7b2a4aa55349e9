"""DBT run configuration and presets (torch-free, so `crossmap train --help` stays fast)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from crossmap_ros.eval.success import SUCCESS_DISTANCE
from crossmap_ros.model.config import INITIAL_O_A, PRECISIONS
from crossmap_ros.model.contract import MAX_STEPS
from crossmap_ros.model.decoding import BEAM_SIZE, NO_REPEAT_NGRAM
from crossmap_ros.train.run_config import RunConfig
from crossmap_ros.train.speaker.config import FEATURES, MASK_SCHEDULES, SPEAKER_SIZES

DBT_FEATURES = (*FEATURES, INITIAL_O_A)

VARIANTS = ("type1", "type2", "bt", "dbt")
"""type1: no DBT, no path masking; type2: no DBT; bt: BT-only; dbt: full CMT (see train/dbt/run.py)."""
SPEAKER_ROLLOUTS = ("own", "dagger")
AUG_DRAWS = ("stream", "sample")


@dataclass
class DBTConfig(RunConfig):
    """One DBT/ablation run; `updates` = pretrain_updates + epochs * epoch_updates CMT updates.

    The CMT and the CMS each get an Adam of the shared block (lr, betas, grad_clip: RunConfig).
    """

    BEFORE_FIELD = {"mutual": False, "speaker_rollouts": "dagger", "speaker_min_ndtw": 0.0, "precision": "fp32",
                    "synthetic_share": 0.5, "synthetic_beam": 1, "synthetic_no_repeat_ngram": 0,
                    "speaker_gt_paths": False, "aug_draw": "sample"}
    """A run started before issue 12's fixes resumes frozen, on DAgger rollouts, goal-only; one
    started before the loop had a precision resumes in fp32, as it ran; one started before issue
    25 keeps half the batch as the synthetic cap and greedy decodes without n-gram blocking; one
    started before `speaker_gt_paths` trains its CMS on its own successes alone; one started
    before `aug_draw` samples its augmentation paths afresh each epoch."""

    variant: str = field(default="dbt", metadata={"choices": VARIANTS})
    """dbt (full CMT), type1 (no DBT, no path masking), type2 (no DBT), bt (BT-only: separate speaker, one augmentation)."""
    model_size: str = field(default="small", metadata={"choices": ("tiny", "small", "paper")})
    speaker_size: str = field(default="small", metadata={"choices": SPEAKER_SIZES})
    """Speaker size (default small)."""
    batch_size: int = 32
    speaker_batch_size: int = 32
    """Paths per update of BT-only's separate speaker."""
    finetune_teacher_mix: float = field(default=0.5, metadata={"parse": "probability"})
    """DAgger mixture in fine-tuning rollouts, as `TrainConfig.finetune_teacher_mix`: plain sampled
    fine-tuning unlearns STOP on the embedded world (SR 0.39 to 0.23 in 31 updates, docs/RESULTS.md)."""
    finetune_teacher_weight: float = 1.0
    """Weight of the teacher-forcing loss on the same instructions (no path masking: that is a
    pre-training objective only)."""
    mutual: bool = field(default=True, metadata={
        "flag": "--frozen-o-a", "const": False,
        "help": "read o_a without gradient, so the speaker's loss never reaches the CMT (default: mutual "
                "training through o_a)"})
    """dbt: the speaker's loss back-propagates into the CMT through o_a (the paper's mutual
    training on the common latent); one backward of CMT loss + speaker loss, each model clipped
    by its own norm. False (`--frozen-o-a`): o_a is read in eval mode without gradient, so the
    speaker never moves the CMT (the behaviour before issue 12)."""
    speaker_rollouts: str = field(default="own", metadata={"choices": SPEAKER_ROLLOUTS})
    """dbt fine-tuning, what the CMS learns from. own: an extra sampled rollout of the batch's
    human rows by the CMT alone (teacher_mix 0, no gradient); dagger: the fine-tuning DAgger
    rollouts themselves, teacher-executed steps included (the behaviour before issue 12, with
    speaker_min_ndtw 0). Either way only rows passing `speaker_rows_mask` train the CMS."""
    speaker_min_ndtw: float = 0.8
    """A rollout trains the CMS only if it reached the goal (success_radius) with nDTW to the
    reference path >= this, i.e. along the route its instruction describes (0: goal only)."""
    speaker_gt_paths: bool = True
    """dbt fine-tuning: the CMS also learns from the reference paths of the batch's human rows
    (teacher-forced, as in pre-training), beside its CMT's own successes. The default because it
    measured better: on its own successes alone (False, `--no-speaker-gt-paths`, the paper's
    text) only 2-3 of 24 rows an update pass the route filter and the CMS's val SPICE-approx fell
    in fine-tuning, ending at 21.2 +- 6.6 against 25.3 +- 2.6 with the reference paths (10 % of the
    human data, three seeds, docs/RESULTS_DBT.md)."""
    speaker_masks: str = field(default="alternating", metadata={
        "flag": "--speaker-masks", "choices": MASK_SCHEDULES,
        "help": "alternating: causal and bidirectional masks on alternate updates; causal: every update causal "
                "(default: dbt's CMS alternating; speaker: alternating for cmt_o_a, causal for raw_actions)"})
    """dbt: the CMS's masks. alternating (the paper's, as VLP/UniLM): causal generation on even
    updates, bidirectional masked-subword prediction on odd ones, so half its updates train
    generation; causal: generation every update, as BT-only's separate speaker trains."""
    speaker_features: str = field(default="cmt_o_a", metadata={
        "flag": "--speaker-features", "choices": DBT_FEATURES,
        "help": "cmt_o_a: the CMS reads the navigator's o_a (dbt: of the CMT it trains with; speaker: of --cmt); "
                "raw_actions: the path's action tokens, as Speaker-Follower's speaker; cmt_o_a_init (dbt, with "
                "--frozen-o-a): the o_a of the CMT as initialised, never trained (default cmt_o_a)"})
    """dbt: what the CMS reads. cmt_o_a (the paper's): o_a of the CMT in training, with gradient
    into it when `mutual`. raw_actions: the path's action tokens, as BT-only's separate speaker
    reads them, while the CMS still trains inside the DBT loop (its CMT's own successes beside the
    reference paths) and labels as DBT does; nothing of its loss reaches the CMT. The test of
    whether reading o_a is what puts the CMS's labels below the separate speaker's.
    cmt_o_a_init: o_a of a copy of the CMT as seeded, held fixed while the CMT trains (needs
    `mutual` False): o_a that never moves under the CMS, against the frozen run's o_a, which
    the CMT's navigation updates keep changing."""
    pretrain_updates: int = 300
    epochs: int = field(default=4, metadata={"flag": "--dbt-epochs"})
    """DBT epochs after pre-training."""
    epoch_updates: int = 150
    """CMT updates per DBT epoch."""
    mask_prob: float = field(default=0.15, metadata={"parse": "probability"})
    lam: float = 36.7
    """SPICE_approx threshold on 0..100, at the place the paper's lambda = 20 has on official SPICE:
    its gate sits at 20 / 21.9 of its trained CMS's score, and the shipped speaker's mean greedy
    SPICE_approx is 40.2, so 36.7 (bench/spice_calibration.py, docs/RESULTS_DBT.md). The
    `ablation` preset keeps the 20 its recorded study ran with."""
    gt_paths_per_epoch: int = 128
    """DBT (2): ground-truth train paths the CMS describes at the start of each epoch."""
    aug_paths_per_epoch: int = 0
    """DBT (3): augmentation paths (R2R_aug plus the train paths a human_fraction < 1 leaves
    unlabeled) the CMS labels at the start of each epoch once its gate is open; BT-only labels
    epochs x this once. 0: as many as the epoch's batches take (`synthetic_capacity`), so every
    label trains the CMT once; a count of at least the set's size labels all of it each epoch.
    The `ablation` and `tiny` presets keep their samples (128, 6)."""
    aug_draw: str = field(default="stream", metadata={"choices": AUG_DRAWS})
    """Which augmentation paths a labeling takes. stream: the next ones of one seeded permutation
    of the whole set (a cursor, `DBTState.aug_paths_used`), so every unlabeled path is labeled
    once before any twice, and each epoch's synthetic rows are drawn from one permutation of its
    pool, so each pair trains once; at this loop's budget that is what labeling the whole set
    and sampling the rows the CMT takes would give, at the cost of the rows alone. sample: a
    fresh seeded sample each epoch (0: the whole set), pairs drawn about once an epoch (the loop
    before the field)."""
    synthetic_share: float = field(default=0.5, metadata={"parse": "share"})
    """The most of each fine-tuning batch the synthetic pairs (DBT (2)+(3), BT-only's labels) may
    take: floor(synthetic_share x batch_size) rows, the rest human; fewer while the epoch's pool
    holds fewer than that many pairs per update (then each pair is drawn about once an epoch, not
    repeated). In [0, 1); 0: the CMT never trains on synthetic pairs. 0.5 is the loop before the
    field (at most half the batch), so small pools give the same rows as then."""
    synthetic_beam: int = field(default=BEAM_SIZE, metadata={"parse": "positive"})
    """Beam size of the CMS decodes that become synthetic instructions (DBT (2) and (3), BT-only's
    labels); default the shipped speaker's (model/decoding.py); 1: greedy. Evaluation scores
    (the per-epoch gate and results.json) stay greedy, as before."""
    synthetic_no_repeat_ngram: int = NO_REPEAT_NGRAM
    """No subword n-gram twice in one synthetic instruction, as the shipped speaker decodes
    (model/decoding.py); 0: off (the loop before issue 25: greedy, no blocking)."""
    human_fraction: float = field(default=1.0, metadata={"parse": "fraction"})
    """Low-resource regime: the share of the human train instructions kept, as whole paths of one
    fixed permutation (`data.human_subset`, the same for every variant and seed); the other train
    paths join R2R_aug as unlabeled paths for the speaker. 1.0: all, as before the field existed."""
    bt_speaker_updates: int = 0
    """Updates of BT-only's separate speaker (0: one per CMT update, the most the CMS gets in DBT)."""
    max_steps: int = MAX_STEPS
    eval_episodes: int = 200
    """Instructions per val split for per-epoch CMT evaluation."""
    eval_paths: int = 100
    """Paths per val split for per-epoch speaker evaluation (greedy decoding)."""
    final_episodes: int = 600
    """Instructions per val split in the final CMT evaluation."""
    final_paths: int = 200
    """Paths per val split in the final speaker evaluation."""
    success_radius: float = SUCCESS_DISTANCE
    """Metres from the goal that count as reaching it (the CMS learns only from rollouts within it)."""
    checkpoint_every: int = 50
    seed: int = 0
    """Seed of the initial weights, the batches and the sampling."""
    precision: str = field(default="auto", metadata={"choices": PRECISIONS})
    """Autocast of both models' losses and the CMT's rollouts: `auto` (bf16 only where the hardware
    has it, model/precision.py), `fp32`, `bf16` or `fp16` (CUDA); weights, optimizers and losses fp32."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.variant not in VARIANTS:
            raise ValueError(f"unknown variant {self.variant!r}; choose from {VARIANTS}")
        if self.epochs < 0 or self.epoch_updates <= 0 or self.pretrain_updates < 0:
            raise ValueError("need epochs >= 0, epoch_updates > 0, pretrain_updates >= 0")
        if not 0.0 <= self.finetune_teacher_mix <= 1.0 or self.finetune_teacher_weight < 0:
            raise ValueError("need 0 <= finetune_teacher_mix <= 1 and finetune_teacher_weight >= 0")
        if self.aug_draw not in AUG_DRAWS:
            raise ValueError(f"unknown aug_draw {self.aug_draw!r}; choose from {AUG_DRAWS}")
        if self.speaker_rollouts not in SPEAKER_ROLLOUTS:
            raise ValueError(f"unknown speaker_rollouts {self.speaker_rollouts!r}; "
                             f"choose from {SPEAKER_ROLLOUTS}")
        if not 0.0 <= self.speaker_min_ndtw <= 1.0:
            raise ValueError("need 0 <= speaker_min_ndtw <= 1")
        if self.speaker_features not in DBT_FEATURES:
            raise ValueError(f"unknown speaker_features {self.speaker_features!r}; choose from {DBT_FEATURES}")
        if self.speaker_features == INITIAL_O_A and self.mutual:
            raise ValueError(f"speaker_features {INITIAL_O_A} reads a CMT copy no loss trains: it needs "
                             "mutual False (--frozen-o-a)")
        if self.speaker_masks not in MASK_SCHEDULES:
            raise ValueError(f"unknown speaker_masks {self.speaker_masks!r}; choose from {MASK_SCHEDULES}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"unknown precision {self.precision!r}; choose from {PRECISIONS}")
        if not 0.0 < self.human_fraction <= 1.0:
            raise ValueError(f"need 0 < human_fraction <= 1, got {self.human_fraction}")
        if not 0.0 <= self.synthetic_share < 1.0:
            raise ValueError(f"need 0 <= synthetic_share < 1 (the rest of a batch is human), got {self.synthetic_share}")
        if self.synthetic_beam < 1 or self.synthetic_no_repeat_ngram < 0:
            raise ValueError(f"need synthetic_beam >= 1 and synthetic_no_repeat_ngram >= 0, got "
                             f"{self.synthetic_beam} and {self.synthetic_no_repeat_ngram}")
        if self.aug_paths_per_epoch < 0 or self.gt_paths_per_epoch < 0:
            raise ValueError(f"need aug_paths_per_epoch >= 0 (0: all) and gt_paths_per_epoch >= 0, got "
                             f"{self.aug_paths_per_epoch} and {self.gt_paths_per_epoch}")

    @property
    def updates(self) -> int:
        return self.pretrain_updates + self.epochs * self.epoch_updates

    @property
    def speaker_updates_total(self) -> int:
        return self.bt_speaker_updates or self.updates

    @property
    def synthetic_rows_max(self) -> int:
        """Rows of a fine-tuning batch the synthetic pairs may take (`synthetic_share`)."""
        return math.floor(self.synthetic_share * self.batch_size + 1e-9)

    @property
    def synthetic_capacity(self) -> int:
        """Synthetic rows one fine-tuning epoch takes at most (`synthetic_rows_max` an update)."""
        return self.synthetic_rows_max * self.epoch_updates

    def epoch_of(self, update: int) -> int:
        """0 during pre-training, then 1..epochs."""
        if update < self.pretrain_updates:
            return 0
        return 1 + (update - self.pretrain_updates) // self.epoch_updates


DBT_PRESETS: dict[str, DBTConfig] = {
    "tiny": DBTConfig(model_size="tiny", speaker_size="tiny", batch_size=6, speaker_batch_size=6,
                      pretrain_updates=4, epochs=2, epoch_updates=3, gt_paths_per_epoch=6,
                      aug_paths_per_epoch=6, max_steps=8, eval_episodes=8, eval_paths=4,
                      final_episodes=8, final_paths=4, checkpoint_every=2, lam=0.0),
    "ablation": DBTConfig(lam=20.0, batch_size=24, speaker_batch_size=24, pretrain_updates=250, epochs=3,
                          epoch_updates=40, gt_paths_per_epoch=64, aug_paths_per_epoch=128,
                          eval_episodes=100, eval_paths=48, final_episodes=300, final_paths=100,
                          checkpoint_every=50),
    "small": DBTConfig(),
    "study": DBTConfig(batch_size=24, speaker_batch_size=24, pretrain_updates=1000, epochs=3, epoch_updates=250,
                       eval_episodes=1000, final_episodes=2310, checkpoint_every=50),
}
"""`study`: issue 25's budget, 1,000 + 3 x 250 updates of the `ablation` loop's 24 episodes, where the
10 % human data has stopped gaining and 100 % still leads it by 0.13-0.15 SR (docs/RESULTS_DBT.md);
scored on 1,000 instructions a split each epoch and on the full splits at the end."""


def dbt_preset(name: str, **overrides: Any) -> DBTConfig:
    if name not in DBT_PRESETS:
        raise ValueError(f"unknown DBT config {name!r}; choose from {sorted(DBT_PRESETS)}")
    return dataclasses.replace(DBT_PRESETS[name], **overrides)
