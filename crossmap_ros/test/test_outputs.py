"""Outputs (issue 16): unwritable `--out` paths fail at once with the reason, before any work, and
files are replaced atomically (an interrupted write leaves the old file whole)."""

from __future__ import annotations

import errno
import json
import os
import tempfile
from pathlib import Path

import pytest

from crossmap_ros.cli import main
from crossmap_ros.outputs import OutputPathError, check_output_dir, check_output_file, write_text_atomic


def _never(*args: object, **kwargs: object) -> None:
    raise AssertionError("the work started before the output path was checked")


def test_checks_name_the_path_and_reason(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputPathError, match=r"cannot write .*file/a/b\.json: .*file is a file, not a folder"):
        check_output_file(blocker / "a" / "b.json")
    with pytest.raises(OutputPathError, match="it is a folder, a file is expected"):
        check_output_file(tmp_path)
    with pytest.raises(OutputPathError, match="it is a file, a folder is expected"):
        check_output_dir(blocker)
    assert check_output_file(tmp_path / "new" / "out.json") == tmp_path / "new" / "out.json"
    assert not (tmp_path / "new").exists()  # checking creates nothing

    def read_only(*args: object, **kwargs: object) -> None:  # root ignores modes; a read-only mount does not
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    with pytest.raises(OutputPathError, match="Read-only file system"):
        check_output_dir(tmp_path / "run")


def test_interrupted_write_leaves_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "eval.json"
    write_text_atomic(out, "old")

    def die(*args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", die)
    with pytest.raises(KeyboardInterrupt):
        write_text_atomic(out, "new")
    assert out.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["eval.json"]


def test_eval_checks_out_before_scoring(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    traj = tmp_path / "t.json"
    traj.write_text(json.dumps([]))
    monkeypatch.setattr("crossmap_ros.commands.eval.load_submission", _never)
    assert main(["eval", "--connectivity", str(tmp_path), "--split", str(tmp_path / "R2R_x.json"),
                 "--trajectories", str(traj), "--out", str(blocker / "eval.json")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    monkeypatch.setattr("crossmap_ros.train.evaluate.run_agent_eval", _never)
    (tmp_path / "taken.metrics.json").mkdir()
    assert main(["eval", "--agent", "shortest", "--world", str(tmp_path), "--split", "val_unseen",
                 "--out", str(tmp_path / "taken.json")]) == 2
    assert "taken.metrics.json: it is a folder" in capsys.readouterr().err


def test_describe_checks_out_before_loading(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    from crossmap_ros.world.world import World

    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setattr(World, "load", _never)
    assert main(["describe", "--checkpoint", str(tmp_path), "--world", str(tmp_path), "--all",
                 "--out", str(blocker / "spoken.json")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_unreadable_input_is_a_message_not_a_traceback(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "world.json").write_text("{}")

    def denied(self: Path, *args: object, **kwargs: object) -> str:
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))

    monkeypatch.setattr(Path, "read_text", denied)
    assert main(["world", "stats", "--world", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "Permission denied" in err and "world.json" in err
