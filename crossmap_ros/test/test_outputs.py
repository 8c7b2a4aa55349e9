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
    assert main(["eval", "--connectivity", str(tmp_path), "--episodes", str(tmp_path / "R2R_x.json"),
                 "--trajectories", str(traj), "--out", str(blocker / "eval.json")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    monkeypatch.setattr("crossmap_ros.eval.rollouts.agents.run_agent_eval", _never)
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


def test_a_link_planted_at_the_temporary_name_is_not_followed(tmp_path: Path) -> None:
    """The old temporary name was predictable (.NAME.PID.tmp): a link there overwrote its target."""
    from crossmap_ros.outputs import atomic_file

    victim, out = tmp_path / "victim", tmp_path / "model.safetensors"
    victim.write_text("precious")
    (tmp_path / f".{out.name}.{os.getpid()}.tmp").symlink_to(victim)
    with atomic_file(out) as tmp:
        tmp.write_text("weights")
    assert victim.read_text() == "precious"
    assert out.read_text() == "weights" and not out.is_symlink()


def test_outputs_respect_the_umask(tmp_path: Path) -> None:
    """mkstemp's 0600 made checkpoints and eval outputs unreadable to every other account."""
    from crossmap_ros.outputs import atomic_dir, atomic_file

    previous = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "eval.json", "{}")
        with atomic_file(tmp_path / "model.safetensors") as tmp:
            tmp.write_bytes(b"x")
        with atomic_dir(tmp_path / "run") as folder:
            (folder / "config.json").write_text("{}")
        os.umask(0o077)
        write_text_atomic(tmp_path / "private.json", "{}")
    finally:
        os.umask(previous)
    modes = {name: (tmp_path / name).stat().st_mode & 0o777
             for name in ("eval.json", "model.safetensors", "run", "run/config.json", "private.json")}
    assert modes == {"eval.json": 0o644, "model.safetensors": 0o644, "run": 0o755, "run/config.json": 0o644,
                     "private.json": 0o600}


def test_replace_dir_always_leaves_a_folder_at_the_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Whenever the swap touches the file system, something whole is at the final path."""
    import shutil

    from crossmap_ros.outputs import atomic_dir

    final = tmp_path / "world"
    with atomic_dir(final) as tmp:
        (tmp / "world.json").write_text("old")
    seen: list[bool] = []
    real_rename, real_rmtree = Path.rename, shutil.rmtree

    def rename(self: Path, target: object) -> Path:
        seen.append((final / "world.json").is_file())
        return real_rename(self, target)

    def rmtree(path: object, *args: object, **kwargs: object) -> None:
        seen.append((final / "world.json").is_file())
        real_rmtree(path, *args, **kwargs)

    monkeypatch.setattr(Path, "rename", rename)
    monkeypatch.setattr(shutil, "rmtree", rmtree)
    with atomic_dir(final) as tmp:
        (tmp / "world.json").write_text("new")
    assert (final / "world.json").read_text() == "new"
    assert seen and all(seen), seen
    assert sorted(p.name for p in tmp_path.iterdir()) == ["world"]


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path: Path) -> None:
    from crossmap_ros.outputs import atomic_dir

    dead = 2**22 + 12345  # above Linux's largest pid (pid_max <= 2^22): no such process
    stale = [tmp_path / f".world.{dead}.tmp", tmp_path / f".world.{dead}.abc_123.tmp"]
    for folder in stale:
        folder.mkdir()
        (folder / "features.npy").write_bytes(b"x" * 1000)
    alive = tmp_path / f".world.{os.getppid()}.tmp"  # a running writer's: left alone
    alive.mkdir()
    other = tmp_path / f".other.{dead}.tmp"  # another output's: not this one's to clean
    other.mkdir()
    with atomic_dir(tmp_path / "world") as tmp:
        (tmp / "world.json").write_text("{}")
    assert not any(folder.exists() for folder in stale) and alive.is_dir() and other.is_dir()


def test_a_full_disk_names_the_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from crossmap_ros.outputs import OutputWriteError

    def full(*args: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "replace", full)
    out = tmp_path / "val_unseen.json"
    with pytest.raises(OutputWriteError, match=rf"cannot write {out}: No space left on device") as info:
        write_text_atomic(out, "{}")
    assert info.value.errno == errno.ENOSPC
