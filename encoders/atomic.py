"""Publishing files and folders atomically: what appears under a name is complete.

    write_atomic(path, text)                 # str (UTF-8) or bytes, or write(tmp_path) for other writers
    with publish_folder(path) as tmp:        # fill tmp; it replaces path when the block ends without error
        ...
    file_sha256(path)                        # what readers compare with the hash the writer recorded

Both write beside the final path, flush to disk and rename into place, so a crash or a kill leaves the
old file or folder or the new one, never a mix. A write that fails (a full disk, a read-only folder)
leaves nothing beside the path, and raises ``unwritable``'s error: the path, the cause and the fix. The
standard library only: importing this module loads no torch, so torch-free code (dataset collection)
writes through it too.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

_UNFINISHED = ".tmp-"  # publish_folder's working folder: .<name>.tmp-<pid>
#: The errors of a disk that cannot take the write, and what each one means.
_UNWRITABLE = {errno.ENOSPC: "no space left on the disk", errno.EDQUOT: "the disk quota is exceeded",
               errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
               errno.EPERM: "permission denied", errno.EFBIG: "the file size limit (ulimit -f) is exceeded"}


def write_atomic(path: str | Path, content: str | bytes | Callable[[Path], object]) -> Path:
    """Write ``content`` to ``path`` (parent folders created): text, bytes, or ``content(tmp)`` writing the
    temporary file ``tmp``. The file is flushed to disk, then renamed onto ``path`` in one step.

    ``tmp`` has ``path``'s name, for writers that choose their format by the suffix (OpenCV, NumPy), inside
    the hidden folder ``.<name>.partial-<pid>`` beside ``path``: what a kill leaves there matches no glob
    of the final names (``*.npz``)."""
    path = Path(path)
    work = path.with_name(f".{path.name}.partial-{os.getpid()}")
    shutil.rmtree(work, ignore_errors=True)
    try:
        work.mkdir(parents=True)
        tmp = work / path.name
        if callable(content):
            content(tmp)
        else:
            tmp.write_bytes(content.encode("utf-8") if isinstance(content, str) else content)
        _fsync(tmp)
        os.replace(tmp, path)
    except OSError as err:
        if err.errno not in _UNWRITABLE:
            raise
        raise unwritable(err, path) from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return path


@contextlib.contextmanager
def publish_folder(path: str | Path) -> Iterator[Path]:
    """Yield an empty folder beside ``path`` to fill; when the block ends without error it replaces ``path``
    (any folder there is removed), and on an error it is removed, leaving ``path`` as it was.

    The old folder is moved aside, the new one renamed in, the old one removed: only in the instant
    between the two renames is ``path`` absent (the old folder then waits as ``.<name>.old-<pid>``)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}{_UNFINISHED}{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.mkdir()
        yield tmp
        for file in tmp.rglob("*"):
            if file.is_file():
                _fsync(file)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        if err.errno not in _UNWRITABLE:
            raise
        raise unwritable(err, path) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if path.exists():
        old = path.with_name(f".{path.name}.old-{os.getpid()}")
        shutil.rmtree(old, ignore_errors=True)
        path.rename(old)
        tmp.rename(path)
        shutil.rmtree(old)
    else:
        tmp.rename(path)


def unfinished(path: str | Path) -> list[Path]:
    """The folders that killed ``publish_folder(path)`` calls left beside ``path``."""
    path = Path(path)
    return sorted(path.parent.glob(f".{path.name}{_UNFINISHED}*")) if path.parent.is_dir() else []


def unwritable(err: OSError, path: str | Path) -> OSError:
    """The error to raise for ``err``, a write to ``path`` that failed (``_UNWRITABLE``): the path, the cause
    and the fix, with ``err``'s errno."""
    cause = _UNWRITABLE.get(err.errno, err.strerror)
    where = f" ({err.filename})" if err.filename and str(err.filename) != str(path) else ""
    return OSError(err.errno, f"cannot write {path}{where}: {cause}. Free space on that disk or make the folder "
                              f"writable, or pass an --out on another disk; then rerun the same command (a run "
                              f"resumes from its last checkpoint)")


def file_sha256(path: Path) -> str:
    """The hex sha256 of the file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _fsync(path: Path) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())
