"""Rollouts: DAgger's teacher mixture executes the teacher's actions at the requested rate."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from train_worlds import tiny_cmt_on_grid

from crossmap_ros.train.data import InstructionDataset
from crossmap_ros.train.env import NavEnv
from crossmap_ros.train.rollout import rollout


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[NavEnv, InstructionDataset, torch.nn.Module]:
    return tiny_cmt_on_grid(tmp_path_factory.mktemp("grid"), max_steps=10)


def _goal_reached(data: InstructionDataset, rows: np.ndarray, trajectories: list[dict]) -> float:
    goals = {e.instr_id: e.goal for e in data.starts(rows)}
    return float(np.mean([t["trajectory"][-1][0] == goals[t["instr_id"]] for t in trajectories]))


def test_full_teacher_mix_walks_the_shortest_path(setup) -> None:
    env, data, model = setup
    rows = np.arange(min(32, len(data)))
    trajectories, rec = rollout(model, env, data, rows, torch.device("cpu"), sample=True,
                                generator=torch.Generator().manual_seed(0), record=True, teacher_mix=1.0)
    assert _goal_reached(data, rows, trajectories) == 1.0
    assert rec is not None
    for b, t in enumerate(trajectories):  # one recorded step per visited node, the last is STOP
        assert int(rec.step_mask[b].sum()) == len(t["trajectory"])
        assert rec.targets[b, len(t["trajectory"]) - 1] == 0


def test_partial_teacher_mix_still_explores(setup) -> None:
    """An untrained policy alone rarely stops at the goal; half the steps from the teacher help."""
    env, data, model = setup
    rows = np.arange(min(64, len(data)))
    rates = []
    for mix in (0.0, 0.5):
        gen = torch.Generator().manual_seed(1)
        trajectories, _ = rollout(model, env, data, rows, torch.device("cpu"), sample=True,
                                  generator=gen, teacher_mix=mix)
        rates.append(_goal_reached(data, rows, trajectories))
    assert rates[1] > rates[0]
    assert rates[1] < 1.0
