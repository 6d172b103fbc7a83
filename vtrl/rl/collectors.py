"""TorchRL collectors for residual PPO, through TorchRL's own backends, behind one factory.

    create_env = functools.partial(make_rl_env, task, encoder, num_envs, env_kwargs, base)
    collector = make_collector(create_env, actor, frames_per_batch=2048, total_frames=500 * 2048)
    for batch in collector:                 # batch.numel() == frames_per_batch, whatever the backend
        ...                                 # PPO epochs: in-place optimizer steps on ``actor``
        sync_weights(collector, actor)      # the next batch is collected with the new weights
    collector.shutdown()

Collection is synchronous (``sync=True``): each batch is the concatenation of one equal share from every
collector, collected with the weights of the last ``sync_weights``, which is what on-policy PPO needs.

Which backend
-------------
``"direct"`` (one machine): one ``Collector`` in the training process over ``create_env()``. The
parallelism is the ``ParallelEnv`` inside ``make_rl_env``: its ``num_envs`` workers step the physics and
render, while the training process runs the encoder and base policy once per step for all envs, in one
batch: one copy of each network, batched inference (what a GPU encoder wants). The simplest layout.

``"process"`` (one machine): ``num_collectors`` worker processes, each with its own ``create_env()``
(so ``num_collectors * num_envs`` envs) and its own copy of the encoder and policies (TorchRL's
``MultiSyncCollector``; weights travel through shared memory with ``SharedMemWeightSyncScheme(atomic=True)``,
so a worker sees new weights only at ``sync_weights``). With ``make_rl_env(..., parallel=False)`` each
collector process steps its ``num_envs`` envs itself, one after the other (a ``SerialEnv``), and runs the
encoder and base policy once per step in one batch over them; it talks to the trainer once per batch, where a
``ParallelEnv`` pays a round trip per step. On this CPU-only machine that is the fastest layout (BENCHMARKS.md,
"Residual PPO loop against Stable-Baselines3 PPO"), at the price of one encoder copy per collector. Each
collector's env and torch generator (the policy's sampling) are seeded from ``seed`` (``seed + i``).

``"distributed"`` (several machines, torch.distributed): TorchRL's ``DistributedCollector``: the
training process is rank 0 of a ``gloo`` process group and each collector is one more rank running
``create_env()``, so ``num_envs`` is the env count per collector node and a batch holds
``num_collectors * num_envs`` envs' frames. ``backend_options`` go to ``DistributedCollector``; by
default ``launcher="mp"`` (the collectors are local processes: how it is tested here) and a free local
``tcp_port``.

``"ray"`` (several machines, Ray cluster): TorchRL's ``RayCollector``, one Ray actor per collector; Ray is
an optional dependency (``pip install -e .[ray]``). Tested on a local 2-CPU cluster (``ray.init(num_cpus=2)``,
``tests/rl/test_ray_collector.py``); without a running cluster TorchRL starts a local one (``ray.init()``, or
``backend_options={"ray_init_config": {...}}``). ``"rpc"``: TorchRL's ``RPCCollector`` (torch.distributed.rpc;
the launchers and defaults of ``"distributed"``, one port). Both step the collector in a thread pool (Ray:
TorchRL gives its actors concurrency groups), where an env that renders with EGL in that process fails
(EGL_BAD_ACCESS): with ``THREADED_BACKENDS``, keep ``make_rl_env``'s ``ParallelEnv`` (``parallel=True``),
whose workers render; both are tested so.

Launching on several machines (what TorchRL 0.15 needs, from its code)
---------------------------------------------------------------------
- ``"distributed"`` with ``backend_options={"launcher": "submitit", "slurm_kwargs": {...}}`` (SLURM,
  ``pip install submitit``): the training job is rank 0 and TorchRL submits one SLURM job per collector
  (``slurm_kwargs`` update ``torchrl.collectors.distributed.DEFAULT_SLURM_CONF``: 10 min, partition
  "train", 32 CPUs, no GPU). Rank 0's address is ``socket.gethostbyname(socket.gethostname())`` on the
  training node; its port P is ``tcp_port``, else the ``TCP_PORT`` env var, else 10003. TorchRL sets
  ``MASTER_ADDR``/``MASTER_PORT`` itself on every rank. The collector nodes must reach the training node
  on P (process-group rendezvous), P+1 (TorchRL's instruction ``TCPStore``) and P+2 (the weight-sync
  ``TCPStore``); the last two fall back to a random free port, sent to the workers, when taken. With
  several network interfaces, torch's gloo reads ``GLOO_SOCKET_IFNAME``.
- ``launcher="submitit_delayed"``, where jobs cannot submit jobs: decorate the training entry point
  with ``torchrl.collectors.distributed.submitit_delayed_launcher(num_jobs=num_collectors,
  backend="gloo", tcpport=P)``, which submits it, finds its node's address (``squeue``/``sinfo``) and
  submits the collector jobs; give ``make_collector`` the same ``tcp_port`` (TorchRL: a mismatch hangs
  without an error). Without SLURM, TorchRL has no public way to start torch.distributed collector
  nodes: use Ray.
- ``"ray"``: ``ray start --head --port=6379`` on one node, ``ray start --address=<head>:6379`` on the
  others, then in the training process ``ray.init(address="<head>:6379")`` (or ``"auto"`` on a cluster node)
  before ``make_collector``, which then uses that cluster (TorchRL calls ``ray.init`` only when Ray is not
  initialised), or ``backend_options={"ray_init_config": {"address": "auto"}}``. ``backend_options=
  {"remote_configs": {"num_cpus": num_envs + 1, "memory": ...}}`` sizes each collector actor (TorchRL's
  default: 1 CPU, 2 GiB, and 0.2 GPU when the training process sees CUDA). Every node needs this repository
  installed (``pip install -e .[ray]``): the actors unpickle ``create_env`` and the policy.

Every backend but ``"direct"`` gets a copy of the policy: TorchRL's ``"mp"`` launcher pickles the policy
through torch.multiprocessing, which moves the caller's parameters into shared memory, so that on one
machine the collectors would follow every in-place optimizer step without any weight sync, and on
several they would not. With the copy, workers use new weights only after ``sync_weights(collector,
policy)``, on every backend. Do not call ``collector.update_policy_weights_()`` without weights: it
would send the copy's initial ones.

Start-up, throughput, weight-sync and shutdown cost of each layout on this machine: ``BENCHMARKS.md``,
"Collectors" (``benchmarks/collectors.py``).

``"distributed"`` also builds one ``create_env()`` in the training process and collects one batch share
there before it starts (TorchRL's ``DistributedCollector`` reads the batch layout from it), makes the
training process rank 0 of a process group (one such collector at a time per process, and none in a
process that already uses torch.distributed), and its ``shutdown()`` waits for each worker to join
its weight-sync receiver thread, blocked in a ``TCPStore.get`` with a 5 s timeout.
"""

from __future__ import annotations

import copy
import functools
import importlib.util
import multiprocessing
import socket
from collections.abc import Callable

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import BaseCollector, Collector
from torchrl.envs import EnvBase
from torchrl.weight_update import SharedMemWeightSyncScheme

#: The ``backend`` values of ``make_collector``.
BACKENDS = ("direct", "process", "distributed", "ray", "rpc")
#: Backends that step each collector's env in another thread than the one that built it: the env must render in
#: worker processes (``make_rl_env(..., parallel=True)``), since an EGL context is bound to its thread.
THREADED_BACKENDS = ("ray", "rpc")


def make_collector(create_env: Callable[[], EnvBase], policy: TensorDictModuleBase, *, frames_per_batch: int,
                   total_frames: int, backend: str = "direct", num_collectors: int = 1,
                   backend_options: dict | None = None, seed: int | None = None) -> BaseCollector:
    """A synchronous TorchRL collector of ``policy`` in ``create_env()`` envs, yielding ``total_frames //
    frames_per_batch`` batches of exactly ``frames_per_batch`` frames (``batch.numel()``).

    Args:
        create_env: a picklable zero-argument callable returning a TorchRL env (e.g. a ``functools.partial``
            of ``make_rl_env``); each collector builds one. Built once here too, to read its batch size.
        policy: the actor, a ``TensorDictModule`` writing ``"action"``. After changing its weights in place,
            call ``sync_weights(collector, policy)``.
        frames_per_batch: frames per batch, all collectors together: a multiple of ``num_collectors`` times
            the env's batch size (``num_envs``).
        total_frames: frames in all; a multiple of ``frames_per_batch``.
        backend: one of ``BACKENDS`` (see the module docstring).
        num_collectors: collectors, each with its own env; 1 for ``"direct"``.
        backend_options: keyword arguments of TorchRL's collector class for that backend (``MultiSyncCollector``,
            ``DistributedCollector``, ``RayCollector``, ``RPCCollector``); none for ``"direct"``.
        seed: seeds collector i's env with ``seed + i`` (TorchRL derives the seeds of a ``ParallelEnv``'s
            workers from it) and, in a collector process, its torch generator; ``None``: unseeded.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {BACKENDS}, found {backend!r}")
    if frames_per_batch < 1 or total_frames < 1:
        raise ValueError(f"frames_per_batch and total_frames: expected positive counts, found {frames_per_batch} "
                         f"and {total_frames}")
    if total_frames % frames_per_batch:
        raise ValueError(f"total_frames ({total_frames}) is not a multiple of frames_per_batch ({frames_per_batch}): "
                         f"TorchRL would collect a partial last batch; use total_frames="
                         f"{total_frames // frames_per_batch * frames_per_batch or frames_per_batch}")
    if num_collectors < 1:
        raise ValueError(f"num_collectors: expected a positive count, found {num_collectors}")
    if backend == "direct" and num_collectors != 1:
        raise ValueError(f"backend='direct' runs one collector, found num_collectors={num_collectors}: give "
                         f"create_env more envs (make_rl_env's num_envs), or use backend='process'")
    if frames_per_batch % num_collectors:
        raise ValueError(f"frames_per_batch ({frames_per_batch}) is not a multiple of num_collectors "
                         f"({num_collectors}): each collector collects an equal share")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise ImportError("backend='ray' needs Ray, which is not installed: pip install ray (pip install -e .[ray], "
                          "on every node), or use backend='distributed', which needs only torch")

    env = create_env()
    n_env = env.batch_size.numel()
    share = frames_per_batch // num_collectors
    if share % n_env:
        env.close(raise_if_closed=False)
        raise ValueError(f"frames_per_batch ({frames_per_batch}) / num_collectors ({num_collectors}) = {share} frames "
                         f"per collector is not a multiple of the env's batch size ({n_env} envs): TorchRL would "
                         f"collect more; use frames_per_batch={-(-share // n_env) * n_env * num_collectors}")
    kwargs = {"frames_per_batch": frames_per_batch, "total_frames": total_frames}
    if backend == "direct":
        if seed is not None:
            env.set_seed(seed)
        # The env has the transforms it needs (make_rl_env): TorchRL 0.15 would warn about InitTracker.
        return Collector(env, policy, backend="direct", backend_options=backend_options,
                         auto_register_policy_transforms=False, **kwargs)
    env.close(raise_if_closed=False)

    options = dict(backend_options or {})
    if backend == "process":
        options.setdefault("weight_sync_schemes", {"policy": SharedMemWeightSyncScheme(atomic=True)})
    elif backend in ("distributed", "rpc"):
        options.setdefault("launcher", "mp")
        if options["launcher"] == "mp":
            options.setdefault("tcp_port", _free_port())
    env_fns = create_env if seed is None else [functools.partial(_seeded_env, create_env, seed + i)
                                               for i in range(num_collectors)]
    return Collector(env_fns, copy.deepcopy(policy), backend=backend, num_collectors=num_collectors, sync=True,
                     backend_options=options, **kwargs)


def sync_weights(collector: BaseCollector, policy: TensorDictModuleBase,
                 learner: TensorDictModuleBase | None = None) -> None:
    """Make every collector of ``collector`` act with ``policy``'s current weights from its next batch on
    (the policy given to ``make_collector``, after in-place updates). With ``learner``, the policy being trained
    on another device (``policy`` is its copy on the envs' device), its weights are first copied into ``policy``.

    The weights go as a ``TensorDict``: TorchRL 0.15's direct ``Collector.update_policy_weights_(module)``
    fails (``'Sequential' object has no attribute 'data'``); on the direct backend this copies the weights
    onto themselves, since that collector runs ``policy`` itself."""
    if learner is not None and learner is not policy:
        with torch.no_grad():
            TensorDict.from_module(policy).update_(TensorDict.from_module(learner))
    collector.update_policy_weights_(TensorDict.from_module(policy))


def _seeded_env(create_env: Callable[[], EnvBase], seed: int) -> EnvBase:
    """``create_env()`` seeded with ``seed``; in a collector process, its torch generator too (the policy samples
    its actions there; TorchRL's workers otherwise start from a fresh random state in every run). A module-level
    function: collector workers unpickle it."""
    if multiprocessing.parent_process() is not None:  # not the trainer ("distributed" builds one env there too)
        torch.manual_seed(seed)
    env = create_env()
    env.set_seed(seed)
    return env


def _free_port() -> int:
    """A TCP port that is free on this machine now (for rank 0 of a local torch.distributed group)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]
