"""make_rl_env's device path on the CPU: with ``amp="bf16"`` the frozen encoder and base policy run under bfloat16
autocast and write float32 observations close to float32's; a base already on the device is used, not copied."""

import numpy as np
import torch

import envs
from vtrl.evaluation import PolicyActor, load_policy
from vtrl.policies import ACTPolicy
from vtrl.rl import make_rl_env

from .conftest import TASK


def rollout(bc_dir, tiny_encoder, env_kwargs, amp):
    """A seeded 7-step rollout of 2 envs (random actions), the env, its base policy, and the dtypes its ACT
    network predicted chunks in."""
    base = ACTPolicy.from_pretrained(bc_dir)
    dtypes = []
    base.network.register_forward_hook(lambda module, args, out: dtypes.append(out[0].dtype))
    env = make_rl_env(TASK, tiny_encoder, 2, env_kwargs, base=base, parallel=False, device="cpu", amp=amp)
    env.set_seed(0)
    torch.manual_seed(0)
    try:
        td = env.rollout(7, break_when_any_done=False)
    finally:
        env.close()
        torch.set_num_threads(1)  # the batched env gives its workers' threads back at close()
    return td, env, base, set(dtypes)


def test_bf16_env_runs_the_frozen_networks_in_bf16_and_writes_float32(bc_dir, tiny_encoder, env_kwargs):
    reference, _, _, ref_dtypes = rollout(bc_dir, tiny_encoder, env_kwargs, "none")
    td, env, base, dtypes = rollout(bc_dir, tiny_encoder, env_kwargs, "bf16")
    assert ref_dtypes == {torch.float32} and dtypes == {torch.bfloat16}  # chunks at the reset and at step 5
    vt_muse, base_action = env.transform[0], env.transform[1]
    assert vt_muse.amp == base_action.amp == "bf16" and base_action.policy is base  # on the device already
    for key in ("vt_feature", "base_action"):
        assert td[key].dtype == torch.float32 and td["next", key].dtype == torch.float32
        assert not torch.equal(td[key], reference[key])
        torch.testing.assert_close(td[key], reference[key], atol=0.1, rtol=0.1)


def test_evaluation_under_bf16_acts_with_float32_actions_close_to_float32s(bc_dir, tiny_encoder, env_kwargs):
    """``PolicyActor(..., amp="bf16")`` (what ``evaluate(amp=...)`` runs): the policy predicts in bfloat16, the
    env gets float32 NumPy actions near the float32 actor's on the same observations."""
    env = envs.make_env(TASK, **env_kwargs)
    obs, _ = env.reset(seed=0)
    actions = {}
    for amp in ("none", "bf16"):
        policy = load_policy(bc_dir)
        dtypes = []
        policy.network.register_forward_hook(lambda module, args, out: dtypes.append(out[0].dtype))
        actor = PolicyActor(policy, TASK, tiny_encoder, "cpu", amp=amp)
        actor.reset()
        actions[amp] = actor(obs)
        assert dtypes == [torch.bfloat16 if amp == "bf16" else torch.float32]
    env.close()
    assert actions["bf16"].dtype == np.float32 and actions["bf16"].shape == env.action_space.shape
    assert not np.array_equal(actions["bf16"], actions["none"])
    np.testing.assert_allclose(actions["bf16"], actions["none"], atol=0.1)
