"""Stable-Baselines3's ``VecEnv`` interface on the batched TorchRL env that residual PPO trains in.

    vec_env = TorchRLVecEnv(make_rl_env("LiftBottle", encoder, num_envs=2))   # no base policy
    obs = vec_env.reset()                                                       # (2, D): concat(vt_feature, proprio)

Why the same env stack: the comparison with residual PPO (and the speed benchmark) must differ in the
learning machinery only. So SB3 does not get its own Gymnasium ``VecEnv``: this adapter puts SB3's
interface on ``vtrl.rl.env.make_rl_env`` (the same task env, the same frozen-encoder ``VTMuseTransform``
encoding all envs' frames in one batch, the same number of envs). SB3's policy observes
``concat(vt_feature, proprio)`` (``OBSERVATION_KEYS``); the residual actor and critic also see the base action.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

#: What the SB3 policy observes, concatenated in this order: the frozen encoder's feature, then proprioception.
OBSERVATION_KEYS: tuple[str, ...] = ("vt_feature", "proprio")


def observation_vector(obs: Mapping[str, Any] | TensorDictBase,
                       keys: Sequence[str] = OBSERVATION_KEYS) -> torch.Tensor:
    """(*B, sum of the keys' sizes) float32: the entries ``keys`` of ``obs``, each (*B, d_k), concatenated."""
    missing = [k for k in keys if k not in obs.keys()]
    if missing:
        raise KeyError(f"the SB3 policy observes {list(keys)}; the observation lacks {missing} (found "
                       f"{sorted(map(str, obs.keys()))}): build the env with the encoder (VTMuseTransform)")
    return torch.cat([torch.as_tensor(obs[k]).to(torch.float32) for k in keys], dim=-1)



class TorchRLVecEnv(VecEnv):
    """A batched TorchRL env (``make_rl_env``) as an SB3 ``VecEnv`` observing ``concat(vt_feature, proprio)``.

    SB3 semantics on top of TorchRL's: ``step`` resets the envs that finished, alone (TorchRL's
    ``step_and_maybe_reset``: a ``"_reset"`` mask of shape (num_envs, 1)), and returns their reset
    observation; the final observation is in ``infos[i]["terminal_observation"]``. At an episode's end
    ``infos[i]`` also holds ``"TimeLimit.truncated"`` (truncated and not terminated: SB3 then bootstraps from
    the terminal observation's value), ``"is_success"`` (the task's ``info["is_success"]``)
    and ``"episode"`` = {"r": return, "l": length} (the env's ``RewardSum`` and ``StepCounter``), as SB3's
    ``Monitor`` writes it, for ``ep_rew_mean``.

    Seeding: ``seed(s)`` (SB3 calls it from ``PPO(seed=s)``) makes the next ``reset`` reset env i with
    TorchRL's ``reset(seed=s + i)``, i.e. the Gymnasium env's ``reset(seed=s + i)``; later resets continue
    each env's seeded generator.

    Args:
        env: a TorchRL env of batch size (num_envs,) whose observations hold ``OBSERVATION_KEYS``,
            ``episode_reward`` and ``step_count`` (``make_rl_env``'s) and whose action spec is bounded; it is
            closed by ``close``.
    """

    def __init__(self, env: EnvBase):
        if len(env.batch_size) != 1:
            raise ValueError(f"env: expected a batched env of batch size (num_envs,), found {tuple(env.batch_size)}; "
                             f"build it with make_rl_env")
        spec = env.observation_spec
        missing = [k for k in (*OBSERVATION_KEYS, "episode_reward", "step_count") if k not in spec.keys()]
        if missing:
            raise KeyError(f"env: the SB3 baseline observes {list(OBSERVATION_KEYS)} and reads the episodes' return "
                           f"and length; its observation spec lacks {missing}: build it with make_rl_env(task, "
                           f"encoder=...)")
        self.observation_dims = tuple(int(spec[k].shape[-1]) for k in OBSERVATION_KEYS)
        action_spec = env.action_spec
        if not hasattr(action_spec, "space") or not hasattr(action_spec.space, "low"):
            raise TypeError(f"env: expected a bounded continuous action spec, found {type(action_spec).__name__}")
        low, high = action_spec.space.low[0].numpy(), action_spec.space.high[0].numpy()  # (A,) each
        self.env = env
        self._td: TensorDictBase | None = None  # the current observations (the envs' root tensordict)
        self._actions: torch.Tensor | None = None  # (num_envs, A) float32, set by step_async
        num_envs = int(env.batch_size[0])
        observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(sum(self.observation_dims),), dtype=np.float32)
        action_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        super().__init__(num_envs, observation_space, action_space)

    def reset(self) -> VecEnvObs:
        """Reset every env (with the seeds and options set by ``seed``/``set_options``, once); (num_envs, D)."""
        per_env = [{**({"seed": s} if s is not None else {}), **({"options": o} if o else {})}
                   for s, o in zip(self._seeds, self._options)]
        self._td = self.env.reset(list_of_kwargs=per_env) if any(per_env) else self.env.reset()
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return observation_vector(self._td).numpy()  # (num_envs, D)

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions, (num_envs, A) floats (SB3 sends them float32, clipped to the action Box)."""
        actions = np.asarray(actions)
        expected = (self.num_envs, *self.action_space.shape)
        if actions.shape != expected or not np.issubdtype(actions.dtype, np.floating):
            raise ValueError(f"actions: expected a float array of shape {expected}, found {actions.dtype} "
                             f"{actions.shape}")
        self._actions = torch.as_tensor(actions, dtype=torch.float32)

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env, reset those that finished; (obs (num_envs, D), reward (num_envs,), done, infos)."""
        if self._td is None or self._actions is None:
            raise RuntimeError("step_wait: call reset() once, then step_async(actions) before each step_wait()")
        self._td["action"] = self._actions
        self._actions = None
        stepped, self._td = self.env.step_and_maybe_reset(self._td)
        following = stepped["next"]
        n = self.num_envs
        reward = following["reward"].reshape(n).numpy().astype(np.float32)  # (n,)
        terminated = following["terminated"].reshape(n).numpy()  # (n,) bool
        truncated = following["truncated"].reshape(n).numpy()  # (n,) bool
        done = following["done"].reshape(n).numpy().copy()  # (n,) bool
        success = following["is_success"].reshape(n).numpy()  # (n,) bool: the step info's (make_task_env)
        final_obs = observation_vector(following).numpy()  # (n, D): before any reset
        obs = observation_vector(self._td).numpy()  # (n, D): the reset observation where done
        returns, lengths = following["episode_reward"].reshape(n), following["step_count"].reshape(n)  # (n,) each
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        for i in np.flatnonzero(done):
            infos[i] = {
                "terminal_observation": final_obs[i],
                "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                "is_success": bool(success[i]),
                "episode": {"r": float(returns[i]), "l": int(lengths[i])},
            }
        return obs, reward, done, infos

    def close(self) -> None:
        """Close the TorchRL env (its worker processes)."""
        if not self.env.is_closed:
            self.env.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Only ``render_mode`` (None: nothing renders through SB3); the workers' attributes are out of reach."""
        if attr_name == "render_mode":
            return [None for _ in self._get_indices(indices)]
        raise AttributeError(f"TorchRLVecEnv does not reach the attributes of the TorchRL workers (asked for "
                             f"{attr_name!r}); read them from the batched TorchRL env, vec_env.env")

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Not supported: the TorchRL workers' attributes are out of reach."""
        raise NotImplementedError(f"TorchRLVecEnv cannot set {attr_name!r} on the TorchRL workers; configure "
                                  f"the env through make_rl_env's env_kwargs")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Not supported: the TorchRL workers' methods are out of reach."""
        raise NotImplementedError(f"TorchRLVecEnv cannot call {method_name!r} on the TorchRL workers; call the "
                                  f"batched TorchRL env, vec_env.env")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """False for every env: the task envs carry no Gymnasium wrapper of SB3's (this class writes the
        ``"episode"`` info itself)."""
        return [False for _ in self._get_indices(indices)]
