"""Output folders written whole or not at all: a job writes into a temporary folder beside its output folder,
which replaces the old folder only when everything is written (so a killed run leaves the previous results
untouched and a finished run leaves no stale files of an earlier one); a lock file beside the folder makes a
second run into the same folder refuse at once."""
from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

from padopt.errors import InputError


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def output_lock(out: Path):
    """Hold `.<name>.lock` beside `out` (the writer's pid inside); InputError if a live run holds it."""
    out = Path(out)
    lock = out.parent / f".{out.name}.lock"
    out.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            break
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and _alive(pid):
                raise InputError(f"another padopt run (pid {pid}) is writing here; wait for it or choose another "
                                 f"--out (lock file {lock})", source=str(out)) from None
            lock.unlink(missing_ok=True)  # a stale lock of a run that was killed
    else:
        raise InputError(f"cannot take the lock file {lock}", source=str(out))
    try:
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        yield
    finally:
        lock.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_folder(out: Path):
    """Yield a temporary folder beside `out`; on success it replaces `out` (old contents removed), on any
    error or interrupt it is removed and `out` stays as it was."""
    out = Path(out)
    with output_lock(out):
        tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        try:
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        if out.exists():
            os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
