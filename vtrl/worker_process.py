"""Worker processes that die with their parent: a kill -9 of a run leaves nothing computing behind.

    with worker_pool(n) as pool:     # a spawn ProcessPoolExecutor whose workers die with this process
        ...
    die_with_parent()                # in code that runs inside a worker some library started (TorchRL's)

A worker killed with its parent stops at once instead of finishing its task (tens of seconds of physics)
and competing with the resumed run; it also lets go of the pipes that keep multiprocessing's resource
tracker alive. Linux only (``PR_SET_PDEATHSIG``); elsewhere ``die_with_parent`` does nothing. The standard
library only: collection's workers stay torch-free.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent() -> None:
    """In a multiprocessing child: have the kernel SIGKILL this process when its parent dies (and exit now if
    it died already). In a process that multiprocessing did not start (a recipe's own), nothing."""
    parent = multiprocessing.parent_process()
    if parent is None or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)  # this process's symbols: libc's among them
    if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != parent.pid:  # the parent died before the prctl: nobody will signal us
        os._exit(1)


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """``workers`` spawned worker processes (nothing of the parent's state is forked) that die with this one."""
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=die_with_parent)
