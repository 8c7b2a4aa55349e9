"""Command outputs: checked before the work starts, written under a temporary name, then renamed.

A command that runs for an hour must not end in a traceback because its `--out` was unwritable,
and one that is interrupted must leave the previous output whole (or nothing), never a torn file
that a later loader half-accepts. Torch-free, so every command can use it.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path


class OutputPathError(ValueError):
    """An output path that cannot be written; the message names the path and the reason."""


def _existing_ancestor(path: Path) -> Path:
    """The nearest folder above `path` that exists (a file there blocks the path)."""
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputPathError(f"cannot write {path}: {parent} is a file, not a folder")
            return parent
    raise OutputPathError(f"cannot write {path}: no existing folder above it")


def _probe(folder: Path, path: Path) -> None:
    """Create and remove a file in `folder`: the only test that also holds for root and read-only mounts."""
    try:
        fd, name = tempfile.mkstemp(prefix=".write-test-", dir=folder)
    except OSError as error:
        raise OutputPathError(f"cannot write {path}: {folder}: {error.strerror or error}") from None
    os.close(fd)
    os.unlink(name)


def check_output_file(path: str | Path) -> Path:
    """Fail now, with the reason, if `path` cannot be written as a file later."""
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"cannot write {path}: it is a folder, a file is expected")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"cannot write {path}: permission denied")
    _probe(_existing_ancestor(path), path)
    return path


def check_output_dir(path: str | Path) -> Path:
    """Fail now, with the reason, if the folder `path` cannot be created or written later."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"cannot write {path}: it is a file, a folder is expected")
    _probe(path if path.is_dir() else _existing_ancestor(path), path)
    return path


class OutputWriteError(OSError):
    """Writing an output failed (disk full, I/O error ...); the message names the output."""


def _umask() -> int:
    """The process umask, read without changing it where /proc says it (Linux 4.7+)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # elsewhere: the classic read, which sets it for an instant
    os.umask(mask)
    return mask


def _temp_name(path: Path) -> str:
    """Prefix of this process's temporary names beside `path`: `.NAME.PID.` (see clean_stale)."""
    return f".{path.name}.{os.getpid()}."


def _named(path: Path, error: OSError) -> OutputWriteError:
    if isinstance(error, OutputWriteError):
        return error
    return OutputWriteError(error.errno, f"cannot write {path}: {error.strerror or error}")


@contextlib.contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """Yield a new temporary path beside `path` to write; renamed over `path` only if the block succeeds.

    The temporary file is created exclusively under an unpredictable name (mkstemp: O_EXCL, so a
    link planted there is never followed) and given the mode a plain open() would (0666 less the
    umask, not mkstemp's 0600), so a checkpoint or eval output can be served to other accounts.
    An OSError (a full disk, ...) comes out as OutputWriteError naming `path`.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        clean_stale(path)
        fd, name = tempfile.mkstemp(prefix=_temp_name(path), suffix=".tmp", dir=path.parent)
        try:
            os.fchmod(fd, 0o666 & ~_umask())
        finally:
            os.close(fd)
    except OSError as error:
        raise _named(path, error) from error
    tmp = Path(name)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as error:
        raise _named(path, error) from error
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write `text` to a temporary file beside `path`, then rename it over `path` (atomic_file)."""
    path = Path(path)
    with atomic_file(path) as tmp:
        with tmp.open("w") as handle:
            handle.write(text)
    return path


def clean_stale(final: Path) -> None:
    """Remove temporary files and folders left beside `final` by processes that no longer run.

    A killed run leaves `.NAME.PID.*tmp` behind (a world's is up to ~160 MB); one whose PID is alive
    (this process's or another writer's) is left alone.
    """
    pattern = re.compile(rf"^\.{re.escape(final.name)}\.(\d+)\.(?:[A-Za-z0-9_]+\.)?tmp$")
    try:
        entries = list(final.parent.iterdir())
    except OSError:
        return
    for entry in entries:
        match = pattern.match(entry.name)
        if match and not _alive(int(match.group(1))):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    entry.unlink()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another account's process
        return True
    return True


_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where that is not offered."""
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):  # old kernel, or a filesystem without it
        return False
    raise OSError(code, os.strerror(code), str(b))


def replace_dir(tmp: Path, final: Path) -> None:
    """Swap a fully written folder into place; something whole is at `final` at every instant.

    An existing folder is exchanged with the new one in one step (renameat2), then removed. Only
    where the kernel or filesystem cannot exchange does it fall back to two renames (old aside,
    new in), with an instant between them when nothing is at `final`.
    """
    if not final.exists():
        tmp.rename(final)
        return
    if _exchange(tmp, final):
        shutil.rmtree(tmp, ignore_errors=True)  # now the old folder
        return
    old = final.with_name(final.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_dir(final: str | Path) -> Iterator[Path]:
    """Yield an empty temporary folder beside `final`; it replaces `final` only if the block succeeds.

    Created exclusively (mkdtemp) with the mode a plain mkdir would give; stale ones of dead
    processes are removed first (clean_stale).
    """
    final = Path(final).resolve()
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        clean_stale(final)
        tmp = Path(tempfile.mkdtemp(prefix=_temp_name(final), suffix=".tmp", dir=final.parent))
        os.chmod(tmp, 0o777 & ~_umask())
    except OSError as error:
        raise _named(final, error) from error
    try:
        yield tmp
        replace_dir(tmp, final)
    except OSError as error:
        raise _named(final, error) from error
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
