"""backend="ray" on a local 2-CPU Ray cluster: batches of the requested size, collected with the weights of the
last sync_weights and only those, the cluster the caller started reused and left running. Skipped without Ray
(an optional extra: ``pip install -e .[ray]``)."""

import importlib.util
import os

import pytest
import torch

from tests.rl.test_collectors import BIAS, CREATE_ENV, CREATE_PARALLEL_ENV, three_batches, tiny_policy
from vtrl.rl.collectors import THREADED_BACKENDS, make_collector

pytestmark = pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                                reason="ray is not installed (optional: pip install -e .[ray])")


@pytest.fixture(scope="module")
def ray_cluster():
    """A local Ray cluster of 2 CPUs; with ``RAY_ADDRESS`` set, the running cluster there (``ray start --head
    --num-cpus 2``, or a real one), which ``ray.init()`` joins."""
    import ray
    if os.environ.get("RAY_ADDRESS"):
        ray.init(log_to_driver=False)
    else:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_ray_collectors_on_a_local_cluster(ray_cluster):
    """2 collector actors of a 2-env ParallelEnv each (the env renders in its workers: ``THREADED_BACKENDS``):
    3 batches of 20 frames; a constant policy set in place reaches them only through sync_weights."""
    assert "ray" in THREADED_BACKENDS
    env = CREATE_ENV()
    proprio_dim = env.observation_spec["proprio"].shape[-1]
    env.close()
    policy = tiny_policy(proprio_dim)
    collector = make_collector(CREATE_PARALLEL_ENV, policy, frames_per_batch=20, total_frames=60, backend="ray",
                               num_collectors=2, seed=0,
                               backend_options={"remote_configs": {"num_cpus": 1, "memory": 1024**3}})
    constant = torch.tanh(torch.tensor(BIAS))
    batches = three_batches(collector, policy)
    assert ray_cluster.is_initialized()  # the caller's cluster: TorchRL did not start it, so it leaves it up
    assert [b.numel() for b in batches] == [20, 20, 20]
    assert {"proprio", "rgb", "action"} <= set(batches[0].keys())
    assert not torch.isclose(batches[1]["action"], constant).any()
    torch.testing.assert_close(batches[2]["action"], constant.expand_as(batches[2]["action"]))
