"""One run per run folder: a recipe holds an exclusive lock on its ``--out`` while it writes there.

    @locks_out                                   # on a recipe's main(args): args.out is locked for the call
    def main(args): ...

    with lock_folder(path): ...                  # the same lock, for code that is not a recipe's main

The lock is ``flock`` on ``.<name>.lock`` beside the folder (beside, not inside: collection publishes its
``--out`` as a whole). It holds the holder's pid, for the refusal's message. The kernel drops a ``flock``
when its holder dies, kill -9 included, so a lock a killed run left behind never blocks: the next run takes
it and says so. The file is removed on release; a run that acquired it checks that the file it locked is
still the one under the name, so that a concurrent release cannot hand two runs the lock.

Under torchrun, rank 0 holds the lock for the job: the other ranks of the same job write into the same
folder by design (``RANK`` > 0 takes none). The standard library only: collection stays torch-free.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

from encoders.atomic import unwritable

T = TypeVar("T")


class FolderLocked(RuntimeError):
    """Another run (or another call in this process) holds the run folder."""


def lock_path(folder: str | Path) -> Path:
    """The lock file of ``folder``: ``.<name>.lock`` beside it."""
    folder = Path(folder).resolve()
    return folder.with_name(f".{folder.name}.lock")


@contextlib.contextmanager
def lock_folder(folder: str | Path) -> Iterator[Path]:
    """Hold the exclusive lock of the run folder ``folder`` for the block (its parents are created); raise
    ``FolderLocked``, naming the holder's pid and what to do, if another run holds it."""
    path = lock_path(folder)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise unwritable(err, path) from None
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise unwritable(err, path) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            who = "this process" if holder == str(os.getpid()) else f"the process with pid {holder}"
            raise FolderLocked(f"{folder} is in use: {who} holds its lock {path}. Two runs writing into one run folder "
                               f"would mix their checkpoints and logs: wait for that run to finish (or stop it: "
                               f"kill {holder}), or pass another --out") from None
        if _same_file(fd, path):
            break
        os.close(fd)  # a releasing run removed the file between our open and our lock: take the new one
    previous = os.pread(fd, 64, 0).decode(errors="replace").strip()
    if previous:
        print(f"{folder}: taking over the lock a stopped run (pid {previous}) left behind")
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    try:
        yield path
    finally:
        path.unlink(missing_ok=True)
        os.close(fd)


def locks_out(main: Callable[..., T]) -> Callable[..., T]:
    """Decorate a recipe's ``main(args)`` to hold the lock of ``args.out`` while it runs (rank 0 only under
    torchrun)."""

    @functools.wraps(main)
    def locked(args, *rest, **kwargs) -> T:
        if int(os.environ.get("RANK", "0")) > 0:
            return main(args, *rest, **kwargs)
        with lock_folder(args.out):
            return main(args, *rest, **kwargs)

    return locked


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False

