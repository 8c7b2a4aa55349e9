"""Auto precision: bf16 only where the hardware has bf16 units, and every run says what it used.

Both kinds of CPU are faked through their /proc/cpuinfo flags, so the rule is tested on whichever
machine runs the suite; nothing here trains in bf16 (on a CPU without bf16 units that is emulated).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from test_model_cmt import tiny_config
from train_worlds import make_grid_world

from crossmap_ros.cli import main
from crossmap_ros.model import hardware
from crossmap_ros.model.cmt import CrossMapTransformer
from crossmap_ros.model.inference import NavigationPolicy
from crossmap_ros.model.precision import autocast, resolve_precision

AMX_XEON = ("Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz",
            frozenset({"fpu", "avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile"}))
EPYC = ("AMD EPYC 7B13", frozenset({"fpu", "avx2", "fma", "sse4_2"}))
ICE_LAKE = ("Intel(R) Xeon(R) Processor @ 2.60GHz", frozenset({"avx2", "avx512f", "avx512_vnni"}))


def _fake_cpu(monkeypatch: pytest.MonkeyPatch, cpu: tuple[str, frozenset[str]]) -> None:
    monkeypatch.setattr(hardware, "cpu_model_and_flags", lambda: cpu)


def test_cpuinfo_is_parsed_for_model_and_flags() -> None:
    text = ("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 7B13\n"
            "flags\t\t: fpu avx2 fma\n\nprocessor\t: 1\nmodel name\t: other\nflags\t\t: amx_bf16\n")
    assert hardware.parse_cpuinfo(text) == ("AMD EPYC 7B13", frozenset({"fpu", "avx2", "fma"}))
    assert hardware.bf16_units(AMX_XEON[1]) == ["amx_bf16", "avx512_bf16"]
    assert hardware.bf16_units(frozenset({"avx512_bf16"})) == ["avx512_bf16"]
    assert hardware.bf16_units(EPYC[1]) == [] and hardware.bf16_units(ICE_LAKE[1]) == []


@pytest.mark.parametrize("cpu, used", [(AMX_XEON, "bf16"), (EPYC, "fp32"), (ICE_LAKE, "fp32")])
def test_auto_picks_bf16_only_with_bf16_units(monkeypatch: pytest.MonkeyPatch, cpu, used: str) -> None:
    _fake_cpu(monkeypatch, cpu)
    choice = resolve_precision("auto", "cpu")
    assert (choice.requested, choice.used, choice.warning, choice.cpu) == ("auto", used, "", cpu[0])
    assert choice.reason.startswith("auto:") and choice.reason.endswith(f"-> {used}")
    assert ("no bf16 units" in choice.reason) == (used == "fp32")
    assert resolve_precision("auto", "cpu", cpu_flags=cpu[1]).used == used  # the flags argument alone


def test_explicit_choices_run_as_asked(monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_cpu(monkeypatch, EPYC)
    emulated = resolve_precision("bf16", "cpu")
    assert emulated.used == "bf16"
    assert "emulated" in emulated.warning and "slower" in emulated.warning and "GFLOP/s" in emulated.warning
    assert resolve_precision("fp32", "cpu") == resolve_precision("fp32", "cpu", AMX_XEON[1])
    assert resolve_precision("fp32", "cpu").warning == ""
    _fake_cpu(monkeypatch, AMX_XEON)
    assert resolve_precision("bf16", "cpu").warning == ""  # real bf16 units: nothing to warn about
    with pytest.raises(ValueError, match="unknown precision 'int8'"):
        resolve_precision("int8", "cpu")
    with pytest.raises(ValueError, match="fp16 needs a CUDA device"):
        resolve_precision("fp16", "cpu")
    with pytest.raises(ValueError, match="resolved precision"):
        autocast("auto", "cpu")  # the unresolved request never reaches torch


def test_the_choice_is_announced_with_its_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_cpu(monkeypatch, EPYC)
    lines: list[str] = []
    resolve_precision("bf16", "cpu").announce(lines.append)
    assert lines[0] == "precision bf16 (bf16: asked for)" and lines[1].startswith("warning: bf16 on this CPU")


def _tiny_policy_model() -> CrossMapTransformer:
    torch.manual_seed(0)
    return CrossMapTransformer(tiny_config(vocab_size=30522, word_dim=16, max_actions=8))


def test_robot_policy_auto_is_fp32_without_bf16_units(monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_cpu(monkeypatch, EPYC)
    policy = NavigationPolicy(_tiny_policy_model())
    assert policy.precision.used == "fp32" and policy.dtype == torch.float32
    assert "measured" not in policy.precision.reason  # no probe where bf16 cannot win


def test_robot_policy_auto_times_both_where_bf16_units_exist(monkeypatch: pytest.MonkeyPatch) -> None:
    """With bf16 units the step is timed in both and the faster kept (inference only, tiny model)."""
    _fake_cpu(monkeypatch, AMX_XEON)
    policy = NavigationPolicy(_tiny_policy_model())
    assert policy.precision.used in ("fp32", "bf16")
    assert "measured fp32 torch" in policy.precision.reason and ", bf16 torch" in policy.precision.reason
    assert policy.dtype == {"fp32": torch.float32, "bf16": torch.bfloat16}[policy.precision.used]
    assert all(p.dtype == policy.dtype for p in policy.model.parameters() if p.is_floating_point())
    assert policy.probe_step_ms() > 0  # the chosen model still steps


@pytest.fixture(scope="module")
def world_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_grid_world(tmp_path_factory.mktemp("grid"))


def test_a_tiny_run_records_its_precision(world_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    _fake_cpu(monkeypatch, EPYC)
    out = tmp_path / "run"
    assert main(["train", "--world", str(world_dir), "--out", str(out), "--config", "tiny", "--no-progress",
                 "--updates", "4", "--pretrain-updates", "2"]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["train_config"]["precision"] == "auto"  # the recipe asks; the record says what ran
    expected = {"requested": "auto", "used": "fp32", "cpu": EPYC[0], "warning": "",
                "reason": "auto: no bf16 units on this CPU (no amx_bf16, avx512_bf16) -> fp32"}
    assert run["precision"] == expected
    assert json.loads((out / "results.json").read_text())["precision"] == expected
    assert "precision fp32 (auto: no bf16 units" in capsys.readouterr().err
    trajectories = tmp_path / "eval.json"
    assert main(["eval", "--checkpoint", str(out / "best"), "--world", str(world_dir), "--split", "val_unseen",
                 "--out", str(trajectories)]) == 0
    metrics = json.loads(trajectories.with_name("eval.metrics.json").read_text())
    assert metrics["precision"] == expected
