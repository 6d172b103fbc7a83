"""make_collector / sync_weights on every local backend: batch sizes and keys, weight sync (workers use
new weights after sync_weights and only then), seeding, and the argument errors."""

import copy
import functools
import importlib.util

import pytest
import torch
from torch import nn

import vtrl  # noqa: F401  (first: MUJOCO_GL before torchrl imports mujoco)
from tensordict.nn import TensorDictModule
from vtrl.rl.collectors import BACKENDS, make_collector, sync_weights
from vtrl.rl.env import make_rl_env, make_task_env

ENV_KWARGS = {"image_size": 16, "tactile_shape": (8, 8)}
#: One cheap LiftBottle env (16 px camera, 8x8 touch); picklable, for collector workers.
CREATE_ENV = functools.partial(make_task_env, "LiftBottle", ENV_KWARGS)
#: What "direct" is meant for: a ParallelEnv of 2 such envs inside one collector.
CREATE_PARALLEL_ENV = functools.partial(make_rl_env, "LiftBottle", None, 2, ENV_KWARGS)
BIAS = 0.5


@pytest.fixture(scope="module")
def env_keys() -> tuple[int, set]:
    """The cheap env's proprio size and its observation keys."""
    env = CREATE_ENV()
    spec = env.observation_spec
    env.close()
    return spec["proprio"].shape[-1], set(spec.keys())


def tiny_policy(proprio_dim: int) -> TensorDictModule:
    """A deterministic linear policy: action = tanh(W proprio + b), 7-d."""
    torch.manual_seed(0)
    return TensorDictModule(nn.Sequential(nn.Linear(proprio_dim, 7), nn.Tanh()), in_keys=["proprio"],
                            out_keys=["action"])


def set_constant(policy: TensorDictModule, bias: float) -> None:
    """Zero weights and a constant bias, in place: every action becomes tanh(bias)."""
    linear = policy.module[0]
    with torch.no_grad():
        linear.weight.zero_()
        linear.bias.fill_(bias)


def three_batches(collector, policy: TensorDictModule) -> list:
    """Collect 3 batches and shut down: a constant policy set in place after batch 0 (so batch 1 is collected
    before any sync), ``sync_weights`` after batch 1 (batch 2 after it)."""
    try:
        batches = []
        for i, batch in enumerate(collector):
            batches.append(batch)
            if i == 0:
                set_constant(policy, BIAS)
            elif i == 1:
                sync_weights(collector, policy)
    finally:
        collector.shutdown()
    return batches


CASES = {  # backend -> env factory, num_collectors, whether in-place changes reach it without sync_weights
    "direct": (CREATE_PARALLEL_ENV, 1, True),
    "process": (CREATE_ENV, 2, False),
    "distributed": (CREATE_ENV, 2, False),
    "rpc": (CREATE_PARALLEL_ENV, 2, False),  # RPC's threads cannot render with EGL: envs in ParallelEnv workers
}


@pytest.mark.timeout(120)
@pytest.mark.parametrize("backend", ["direct", "process", "distributed", pytest.param("rpc", marks=pytest.mark.slow)])
def test_batches_and_weight_sync(backend, env_keys):
    """3 batches of exactly 20 frames with the env's keys; a constant policy set in place is used
    after sync_weights, and before it only by the in-process direct collector; shutdown() leaves no
    process group behind."""
    proprio_dim, keys = env_keys
    create_env, num_collectors, shares_policy = CASES[backend]
    policy = tiny_policy(proprio_dim)
    collector = make_collector(create_env, policy, frames_per_batch=20, total_frames=60, backend=backend,
                               num_collectors=num_collectors, seed=0)
    constant = torch.tanh(torch.tensor(BIAS))
    batches = three_batches(collector, policy)
    assert not torch.distributed.is_initialized()  # the next distributed collector of this process can start
    assert [b.numel() for b in batches] == [20, 20, 20]
    assert keys | {"action", "done", "terminated", "truncated"} <= set(batches[0].keys())
    assert keys <= set(batches[0]["next"].keys())
    assert batches[0]["action"].shape == (*batches[0].shape, 7)
    uses_new = torch.isclose(batches[1]["action"], constant)
    assert uses_new.all() if shares_policy else not uses_new.any()
    torch.testing.assert_close(batches[2]["action"], constant.expand_as(batches[2]["action"]))


def test_seed_reproduces_direct_collection(env_keys):
    """The same seed gives the same frames; another seed other frames."""
    policy = tiny_policy(env_keys[0])

    def first_batch(seed):
        collector = make_collector(CREATE_ENV, policy, frames_per_batch=10, total_frames=10, seed=seed)
        try:
            return next(iter(collector))
        finally:
            collector.shutdown()

    a, b, c = first_batch(3), first_batch(3), first_batch(4)
    assert torch.equal(a["next", "rgb"], b["next", "rgb"]) and torch.equal(a["proprio"], b["proprio"])
    assert not torch.equal(a["next", "rgb"], c["next", "rgb"])


class Noise(nn.Module):
    """A policy that samples its 7-d action from the torch generator of the process it runs in."""

    def __init__(self):
        super().__init__()
        self.bias = nn.Parameter(torch.zeros(7))

    def forward(self, proprio: torch.Tensor) -> torch.Tensor:
        return 0.1 * torch.tanh(torch.randn(*proprio.shape[:-1], 7)) + self.bias


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_seed_reproduces_the_sampling_of_process_collectors():
    """Each collector process seeds its torch generator from ``seed + i`` (TorchRL's workers drew theirs afresh:
    two runs sampled other actions): the same seed samples the same actions, and the collectors other ones."""
    def actions():
        policy = TensorDictModule(Noise(), in_keys=["proprio"], out_keys=["action"])
        collector = make_collector(CREATE_ENV, policy, frames_per_batch=20, total_frames=20, backend="process",
                                   num_collectors=2, seed=5)
        try:
            return next(iter(collector))["action"].reshape(2, -1, 7)  # (collectors, steps, A)
        finally:
            collector.shutdown()

    first, second = actions(), actions()
    assert torch.equal(first, second)
    assert not torch.allclose(first[0], first[1])


@pytest.mark.parametrize("kwargs, match", [
    ({"backend": "threads"}, r"backend: expected one of .*'distributed'.*, found 'threads'"),
    ({"total_frames": 50}, r"total_frames \(50\) is not a multiple of frames_per_batch \(20\).*total_frames=40"),
    ({"frames_per_batch": 0}, r"expected positive counts, found 0 and 60"),
    ({"num_collectors": 2}, r"backend='direct' runs one collector, found num_collectors=2.*backend='process'"),
    ({"backend": "process", "num_collectors": 3, "total_frames": 60, "frames_per_batch": 20},
     r"frames_per_batch \(20\) is not a multiple of num_collectors \(3\)"),
    ({"backend": "process", "num_collectors": 0}, r"num_collectors: expected a positive count, found 0"),
])
def test_bad_arguments(kwargs, match, env_keys):
    """Each bad argument is refused before any env or worker is built, saying what to pass instead."""
    args = {"frames_per_batch": 20, "total_frames": 60, **kwargs}
    with pytest.raises(ValueError, match=match):
        make_collector(CREATE_ENV, tiny_policy(env_keys[0]), **args)


def test_frames_not_dividing_into_env_batches(env_keys):
    """A collector's share of a batch must be a whole number of steps of its ParallelEnv."""
    with pytest.raises(ValueError, match=r"= 15 frames per collector is not a multiple of the env's batch size "
                                         r"\(2 envs\).*frames_per_batch=16"):
        make_collector(CREATE_PARALLEL_ENV, tiny_policy(env_keys[0]), frames_per_batch=15, total_frames=30)


def test_ray_missing_says_how_to_install(env_keys):
    """backend='ray' without Ray: an ImportError naming the install command, before anything starts."""
    if importlib.util.find_spec("ray") is not None:
        pytest.skip("ray is installed")
    assert "ray" in BACKENDS
    with pytest.raises(ImportError, match=r"pip install ray"):
        make_collector(CREATE_ENV, tiny_policy(env_keys[0]), frames_per_batch=20, total_frames=60, backend="ray",
                       num_collectors=2)


def test_sync_weights_first_copies_the_learners_weights_into_the_collectors_copy():
    """A learner on another device than the envs (``--device cuda``): the collector acts with a copy, which
    ``sync_weights(collector, copy, learner=...)`` brings up to date, in place, before sending it."""
    learner = tiny_policy(3)
    collectors_copy = copy.deepcopy(learner)
    with torch.no_grad():
        learner.module[0].weight.add_(1.0)
    weight = collectors_copy.module[0].weight  # updated in place: the collector keeps running the same tensors
    sent = []

    class Collector:  # what sync_weights calls on a collector
        update_policy_weights_ = staticmethod(sent.append)

    sync_weights(Collector(), collectors_copy, learner=learner)
    assert collectors_copy.module[0].weight is weight and torch.equal(weight, learner.module[0].weight)
    assert torch.equal(sent[0]["module", "0", "weight"], learner.module[0].weight)
