"""Output directories: checked before the work, claimed by one process, never half-written.

A command that writes into ``--out DIR`` goes through three steps:

1. :func:`check_out_dir` before any work: DIR must not be empty text (an unset shell variable), must
   not be an existing file (``/dev/null``) or lie under one, and the places that will be written (DIR if
   it exists, its parent for the staging folder, or the nearest existing ancestor that will hold the
   created folders) must accept a file. Each refusal is a :class:`~teleop_mj.errors.ConfigError` naming
   ``--out`` (exit 2), raised before anything is written.
2. :func:`claimed` around the work: an exclusive ``fcntl.flock`` on the hidden sibling lock file
   ``.DIR.lock`` (holding the owner's pid); a second run or sweep into the same DIR is refused with an
   :class:`~teleop_mj.errors.OutputError` (exit 1) naming the owner. The kernel drops the lock of a dead
   process, and the lock file is removed when the work ends.
3. ``with staged(out_dir) as tmp:`` writes into a hidden sibling staging folder
   ``.DIR.staging-PID-START.XXXXXXXX`` (the owner's pid and process start time in the name); only when
   the block completes are the files moved into DIR (created if needed, same file system, each move
   atomic). On any exception (SIGTERM included: the CLI turns it into one) the staging folder and the
   folders created for it are removed and DIR is left as it was; a full disk (ENOSPC, EDQUOT) becomes
   a one-line :class:`~teleop_mj.errors.OutputError`. Staging folders of dead processes (SIGKILL, a
   crash) are removed by the next ``staged`` into the same DIR.
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from teleop_mj.errors import ConfigError, OutputError

__all__ = ["staged", "default_out", "check_out_dir", "claimed", "check_free_space",
           "stale_staging", "FULL_ERRNOS"]

#: errno values that mean the file system is full.
FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


def default_out(name: str) -> Path:
    """``runs/<name>/`` in the current directory."""
    return Path("runs") / name


def _probe(directory: Path, out_dir: Path, option: str) -> None:
    """Create and remove a file in ``directory``: the only check that a read-only mount, a full disk's
    reserved blocks or an ACL cannot fool (``os.access`` says yes to root everywhere)."""
    try:
        fd, name = tempfile.mkstemp(prefix=".teleop-mj-probe.", dir=directory)
    except OSError as exc:
        raise ConfigError(f"{option} {out_dir}: cannot write in {directory} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(name)


def check_out_dir(out_dir: str | Path, *, option: str = "--out") -> Path:
    """Refuse an output directory that cannot be written, before any work (see the module docstring).

    Raises:
        ConfigError: one line naming ``option`` and the path.
    """
    if str(out_dir).strip() == "":
        raise ConfigError(f"{option}: empty path (an unset shell variable?); give a directory")
    path = Path(out_dir)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {path}: exists and is not a directory")
    anc = Path(os.path.abspath(path))
    while not anc.exists() and not anc.is_symlink():
        anc = anc.parent
    if not anc.is_dir():
        raise ConfigError(f"{option} {path}: {anc} is not a directory")
    if path.exists():
        parent = path.resolve().parent
        _probe(path, path, option)
        if parent != path.resolve():
            _probe(parent, path, option)  # the staging folder is a sibling of DIR
    else:
        _probe(anc, path, option)
    return path


def check_free_space(out_dir: str | Path, needed: int, *, option: str = "--out") -> None:
    """Refuse to start a run whose outputs (``needed`` bytes, estimated) cannot fit where they go.

    Raises:
        OutputError: the file system holding ``out_dir`` has less than ``needed`` bytes available.
    """
    anc = Path(os.path.abspath(out_dir))
    while not anc.exists():
        anc = anc.parent
    st = os.statvfs(anc)
    free = st.f_bavail * st.f_frsize
    if free < needed:
        raise OutputError(f"{option} {out_dir}: not enough space, the outputs need ~{needed / 2**20:.3g} MB and "
                          f"{free / 2**20:.3g} MB are free")


# --------------------------------------------------------------------------------------------------------
# Created folders (removed again when the work fails)


def _make_parents(directory: Path) -> list[Path]:
    """``mkdir -p directory``; returns the folders it created, deepest first."""
    created = []
    d = directory
    while not d.exists():
        created.append(d)
        d = d.parent
    directory.mkdir(parents=True, exist_ok=True)
    return created


def _remove_empty(created: list[Path]) -> None:
    for d in created:  # deepest first
        try:
            d.rmdir()
        except OSError:
            return  # not empty (someone else's file) or gone: leave it


# --------------------------------------------------------------------------------------------------------
# Lock


def _lock_path(out_dir: Path) -> Path:
    out_dir = Path(os.path.abspath(out_dir))
    return out_dir.parent / f".{out_dir.name}.lock"


@contextlib.contextmanager
def claimed(out_dir: str | Path, *, option: str = "--out") -> Iterator[Path]:
    """Hold the exclusive lock of ``out_dir`` for the block; refuse if another process holds it.

    Raises:
        OutputError: another live process holds the lock (the message names its pid).
    """
    import fcntl

    out_dir = Path(out_dir)
    path = _lock_path(out_dir)
    created = _make_parents(path.parent)
    ok = False
    try:
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise OutputError(f"{option} {out_dir}: in use by another teleop-mj process (pid {owner}); "
                                  "wait for it to finish or choose another --out") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the previous owner removed the file between our open and our lock: retry
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        try:
            yield out_dir
            ok = True
        finally:
            with contextlib.suppress(OSError):
                os.unlink(path)  # while still holding it: a waiter re-checks the inode
            os.close(fd)
    finally:
        if not ok:
            _remove_empty(created)


# --------------------------------------------------------------------------------------------------------
# Staging


def _start_time(pid: int) -> int:
    """The process start time (clock ticks since boot, /proc/PID/stat field 22); 0 where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0
    return int(stat.rsplit(")", 1)[1].split()[19])


def _alive(pid: int, start: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # someone else's live process
    return start == 0 or _start_time(pid) in (0, start)  # another start time: the pid was reused


def _staging_pattern(name: str) -> re.Pattern:
    return re.compile(rf"^\.{re.escape(name)}\.staging-(\d+)-(\d+)\.[A-Za-z0-9_]{{8}}$")


def stale_staging(out_dir: str | Path) -> list[Path]:
    """The staging folders of ``out_dir`` whose owner process is gone."""
    out_dir = Path(os.path.abspath(out_dir))
    pattern = _staging_pattern(out_dir.name)
    try:
        entries = list(out_dir.parent.iterdir())
    except OSError:
        return []
    stale = []
    for entry in entries:
        m = pattern.match(entry.name)
        if m and entry.is_dir() and not entry.is_symlink() and not _alive(int(m.group(1)), int(m.group(2))):
            stale.append(entry)
    return stale


def _full(exc: BaseException, where: Path) -> bool:
    """Whether ``exc`` comes from a full file system: an ENOSPC/EDQUOT OSError, or a writer that hides it
    (Rerun's file writer raises RuntimeError) while the file system has no space left."""
    if isinstance(exc, OSError) and exc.errno in FULL_ERRNOS:
        return True
    if isinstance(exc, RuntimeError):
        try:
            st = os.statvfs(where)
        except OSError:
            return False
        return st.f_bavail * st.f_frsize < 64 * 1024
    return False


@contextlib.contextmanager
def staged(out_dir: str | Path, *, replaces: tuple[str, ...] = ()) -> Iterator[Path]:
    """Stage outputs for ``out_dir``. ``replaces``: the command's output names; those it did not write
    this time are removed from ``out_dir`` (a recording of an earlier run must not sit beside a new
    trace). Other files in ``out_dir`` are never touched.

    Raises:
        OutputError: the file system filled up (nothing is left behind).
    """
    out_dir = Path(out_dir)
    parent = out_dir.resolve().parent
    created = _make_parents(parent)
    for stale in stale_staging(out_dir):
        shutil.rmtree(stale, ignore_errors=True)
    pid = os.getpid()
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.staging-{pid}-{_start_time(pid)}.", dir=parent))
    done = False
    try:
        yield tmp
        out_created = _make_parents(out_dir)
        try:
            produced = {item.name for item in tmp.iterdir()}
            for name in replaces:
                stale = out_dir / name
                if name not in produced and stale.is_file():
                    stale.unlink()
            for item in sorted(tmp.iterdir()):
                target = out_dir / item.name
                if target.is_dir() and not target.is_symlink():
                    shutil.rmtree(target)
                os.replace(item, target)
        except BaseException:
            _remove_empty(out_created)
            raise
        done = True
    except BaseException as exc:
        if _full(exc, tmp):
            raise OutputError(f"{out_dir}: no space left on device while writing; the directory is left as it was "
                              "(free some space and run again)") from None
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if not done:
            _remove_empty(created)
