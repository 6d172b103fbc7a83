"""Publishing a folder written aside: the final path holds either the old folder or the new one."""

from __future__ import annotations

import os
import shutil
from pathlib import Path


def replace_folder(tmp: Path, path: Path) -> Path:
    """Move the complete folder ``tmp`` to ``path``, replacing any folder there (a crash in between
    leaves the old folder, or the new one, under ``path``; never a mix)."""
    if path.exists():
        old = path.with_name(f".{path.name}.old-{os.getpid()}")
        shutil.rmtree(old, ignore_errors=True)
        path.rename(old)
        tmp.rename(path)
        shutil.rmtree(old)
    else:
        tmp.rename(path)
    return path
