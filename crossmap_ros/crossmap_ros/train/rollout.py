"""Step-by-step rollouts of a navigation policy in NavEnv (greedy for evaluation, sampled for training).

The policy runs with its KV cache (`model.step`), only on the episodes still running. With
`record=True` the observations, action tokens and teacher actions of every visited node are kept
as a StepRecord, so fine-tuning can replay the visited trajectory teacher-forced in one batched
forward. In eval mode a causal model's replay gives the same per-step distributions as the
rollout; in train mode the replay draws new dropout and environment-dropout masks, so it scores
the visited nodes under another draw of the same stochastic policy. The loss (cross-entropy
against the shortest-path teacher at each visited node) needs neither: it asks for no gradient
through the sampling, only for the nodes visited.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from crossmap_ros.train.data import InstructionDataset, StepRecord
from crossmap_ros.train.env import STOP, NavEnv


@torch.no_grad()
def rollout(
    model: nn.Module,
    env: NavEnv,
    data: InstructionDataset,
    rows: np.ndarray,
    device: torch.device,
    sample: bool = False,
    generator: torch.Generator | None = None,
    record: bool = False,
    teacher_mix: float = 0.0,
) -> tuple[list[dict], StepRecord | None]:
    """Run B episodes to STOP or env.max_steps; returns R2R trajectories (and the record).

    `teacher_mix` > 0 (with `sample`) executes the teacher's action instead of the sampled one
    with that probability per agent and step (DAgger's mixture policy): the agent still leaves
    the reference path, but reaches the goal often enough for STOP to stay a target."""
    obs = env.reset(data.starts(rows))
    b = len(rows)
    input_ids, attention_mask = data.text(rows, device)
    text_all = model.encode_text(input_ids, attention_mask)
    rec = StepRecord.empty(b, env.max_steps, env.tables) if record else None
    action_in = np.zeros((b, env.tables.feature_dim + 5), dtype=np.float32)
    active = np.arange(b)
    text, cache = text_all, None
    while len(active):
        t = env.steps
        sub = obs.take(active)
        teacher = env.teacher()[active] if rec is not None or teacher_mix > 0 else None
        if rec is not None:
            rec.put(active, np.full(len(active), t), sub)
            rec.targets[active, t] = teacher
        logits, _, cache = model.step(
            text, *(torch.from_numpy(a).to(device) for a in (
                sub.views, sub.view_angles, sub.cand_feats, sub.cand_angles, sub.cand_mask,
                action_in[active])),
            cache,
        )
        if sample:
            probs = torch.softmax(logits.float(), dim=-1).cpu()
            chosen = torch.multinomial(probs, 1, generator=generator).squeeze(1).numpy()
            if teacher_mix > 0:
                follow = torch.rand(len(active), generator=generator).numpy() < teacher_mix
                chosen = np.where(follow, teacher, chosen)
        else:
            chosen = logits.argmax(dim=-1).cpu().numpy()
        actions = np.zeros(b, dtype=np.int64)
        actions[active] = chosen
        action_in[active] = sub.action_inputs(chosen)
        if rec is not None and t + 1 < env.max_steps:
            rec.action_inputs[active, t + 1] = action_in[active]
        obs = env.step(np.where(env.done, STOP, actions))
        still = ~env.done[active]
        if not still.all():
            keep = torch.from_numpy(np.flatnonzero(still)).to(device)
            text, cache = text.select(keep), cache.select(keep)
            active = active[still]
    if rec is not None:
        rec = _trim(rec, int(rec.step_mask.sum(axis=1).max()))
    return env.trajectories(), rec


def _trim(rec: StepRecord, steps: int) -> StepRecord:
    return StepRecord(*(getattr(rec, f)[:, :steps] for f in StepRecord.__dataclass_fields__))
