"""A trained Stable-Baselines3 PPO policy under the evaluation protocol, saved without pickle.

    policy = SB3Policy.from_pretrained("runs/sb3/policy")    # the evaluation protocol (vtrl.evaluation)
    policy.select_action({"vt_feature": f, "proprio": p})   # (7,) float32 in [-1, 1]

SB3's ``model.save``/``load`` pickle; they are not used. The policy is a checkpoint folder
(``encoders.checkpoint``, kind ``"sb3-ppo"``) of the ``ActorCriticPolicy`` weights and, in its config, what
rebuilds it: observation keys and sizes, action bounds, and the policy keyword arguments in JSON form
(``net_arch``, the activation by its ``torch.nn`` name, ``log_std_init``, ``ortho_init``, ``standardize``).

With ``standardize`` the policy's features extractor is ``StandardizedFeatures``: each observation entry
less its running mean, over its running std, clipped to +-10 (what the residual's inputs get, and SB3's
``VecNormalize``). Its statistics are buffers of the policy, so they travel with the weights; the training
recipe updates them between rollouts (``StandardizedFeatures.update``), so that one rollout's collection and
update see the same ones.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from encoders.checkpoint import load_weights, read_checkpoint, write_checkpoint
from vtrl.policies.normalization import RunningMeanStd
from vtrl.rl.sb3_vec_env import OBSERVATION_KEYS, TorchRLVecEnv, observation_vector

#: ``kind`` of the policy checkpoint (config.json).
CHECKPOINT_KIND = "sb3-ppo"
#: Activations that config.json may name (by their ``torch.nn`` class name).
ACTIVATIONS: dict[str, type[nn.Module]] = {
    cls.__name__: cls for cls in (nn.Tanh, nn.ReLU, nn.ELU, nn.GELU, nn.LeakyReLU, nn.SiLU)
}


class StandardizedFeatures(BaseFeaturesExtractor):
    """(N, D) observations -> (N, D): standardised by the running statistics ``stats``, clipped to +-``clip``."""

    def __init__(self, observation_space: gym.spaces.Box, clip: float = 10.0, eps: float = 1e-8):
        super().__init__(observation_space, int(observation_space.shape[0]))
        self.stats = RunningMeanStd(observation_space.shape[0])
        self.clip, self.eps = clip, eps

    def update(self, observations: np.ndarray) -> None:
        """Merge observations (*, D) (a rollout buffer's) into the running statistics."""
        self.stats.update(torch.as_tensor(observations, device=self.stats.mean.device))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        x = (observations - self.stats.mean) / (self.stats.var + self.eps).sqrt()  # (N, D)
        return x.clamp(-self.clip, self.clip)


def sb3_policy_kwargs(policy_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The JSON form of the policy kwargs (activation by name, ``standardize``) -> ``ActorCriticPolicy`` kwargs."""
    name = policy_kwargs["activation_fn"]
    if name not in ACTIVATIONS:
        raise ValueError(f"activation_fn: expected one of {sorted(ACTIVATIONS)}, found {name!r}")
    kwargs = {k: v for k, v in policy_kwargs.items() if k != "standardize"}
    if policy_kwargs.get("standardize"):
        kwargs["features_extractor_class"] = StandardizedFeatures
    return {**kwargs, "activation_fn": ACTIVATIONS[name]}


class SB3Policy(nn.Module):
    """A trained SB3 ``ActorCriticPolicy`` under the evaluation protocol (``vtrl.evaluation``): deterministic
    actions (the Gaussian's mean, clipped to the action bounds) from ``observation_keys`` of one env step.

    Args:
        policy: the SB3 actor-critic (``model.policy``) whose observation is ``concat(observation_keys)``.
        observation_keys: the keys concatenated, in order.
        observation_dims: each key's size (the last dimension).
        policy_kwargs: the architecture in JSON form (``sb3_policy_kwargs``' input; activation by name).
    """

    def __init__(self, policy: ActorCriticPolicy, observation_keys: Sequence[str], observation_dims: Sequence[int],
                 policy_kwargs: Mapping[str, Any]):
        super().__init__()
        if len(observation_keys) != len(observation_dims):
            raise ValueError(f"observation_dims: expected one size per key of {list(observation_keys)}, found "
                             f"{list(observation_dims)}")
        if policy.observation_space.shape != (sum(observation_dims),):
            raise ValueError(f"policy: expected an observation space of shape ({sum(observation_dims)},) for "
                             f"{dict(zip(observation_keys, observation_dims))}, found {policy.observation_space.shape}")
        self.policy = policy
        self.observation_keys = tuple(observation_keys)  # what select_action reads (the evaluation protocol)
        self.observation_dims = tuple(int(d) for d in observation_dims)
        self.policy_kwargs = dict(policy_kwargs)
        space, device = policy.action_space, policy.device
        self.register_buffer("action_low", torch.as_tensor(space.low, dtype=torch.float32, device=device),
                             persistent=False)  # (A,)
        self.register_buffer("action_high", torch.as_tensor(space.high, dtype=torch.float32, device=device),
                             persistent=False)  # (A,)

    def env_transforms(self) -> list:
        """Transforms evaluation appends after the VT-MUSE transform: none, SB3 reads the env's own keys."""
        return []

    def reset(self) -> None:
        """Nothing to forget: the policy is memoryless (the encoder's window lives in the env's transform)."""

    @torch.no_grad()
    def select_action(self, obs: Mapping[str, Any]) -> torch.Tensor:
        """The deterministic action, (A,) float32 for one env step (or (*B, A) for observations (*B, d_k))."""
        for key, dim in zip(self.observation_keys, self.observation_dims):
            if key in obs.keys() and torch.as_tensor(obs[key]).shape[-1:] != (dim,):
                raise ValueError(f"{key}: expected shape (..., {dim}) (the size the policy was trained on), found "
                                 f"{tuple(torch.as_tensor(obs[key]).shape)}; evaluate with the encoder and env "
                                 f"settings of the policy's run.json")
        x = observation_vector(obs, self.observation_keys)  # (*B, D)
        batch = x.shape[:-1]
        x = x.reshape(-1, x.shape[-1]).to(self.action_low.device)  # (N, D)
        action = self.policy.get_distribution(x).get_actions(deterministic=True)  # (N, A): the Gaussian's mean
        action = torch.clamp(action, self.action_low, self.action_high)  # (N, A)
        return action.reshape(*batch, -1).to(torch.float32)  # (*B, A)

    @classmethod
    def from_model(cls, model: PPO, policy_kwargs: Mapping[str, Any]) -> SB3Policy:
        """The deployable policy of ``model`` (built with ``sb3_policy_kwargs(policy_kwargs)``), sharing its weights."""
        vec_env = model.get_env()
        if not isinstance(vec_env, TorchRLVecEnv):
            raise TypeError(f"model: expected a PPO trained in a TorchRLVecEnv, found one in "
                            f"{type(vec_env).__name__}; SB3Policy feeds the policy concat{OBSERVATION_KEYS} as "
                            f"TorchRLVecEnv does (no VecNormalize or other observation wrapper)")
        return cls(model.policy, OBSERVATION_KEYS, vec_env.observation_dims, policy_kwargs)

    def checkpoint_config(self) -> dict[str, Any]:
        """The JSON config that ``from_pretrained`` rebuilds the policy from."""
        return {
            "observation_keys": list(self.observation_keys),
            "observation_dims": list(self.observation_dims),
            "action_low": self.action_low.tolist(),
            "action_high": self.action_high.tolist(),
            "policy_kwargs": self.policy_kwargs,
        }

    def save_pretrained(self, folder: str | Path, beside: Sequence[Callable[[Path], object]] = ()) -> Path:
        """Publish the checkpoint folder (``encoders.checkpoint``) of the ``ActorCriticPolicy``'s state dict, with
        what ``beside`` writes (a run.json)."""
        return write_checkpoint(folder, CHECKPOINT_KIND, self.checkpoint_config(), self.policy.state_dict(),
                                beside=beside)

    @classmethod
    def from_pretrained(cls, folder: str | Path) -> SB3Policy:
        """The policy saved in ``folder`` (by recipes/sb3_baseline.py or ``save_pretrained``), in ``eval()`` mode; raises,
        naming the missing, unexpected and mis-shaped tensors, when the weights do not fit config.json."""
        ckpt = read_checkpoint(folder, CHECKPOINT_KIND)
        config = ckpt.config
        required = ("observation_keys", "observation_dims", "action_low", "action_high", "policy_kwargs")
        missing = [k for k in required if k not in config]
        if missing:
            raise ValueError(f"{ckpt.path}/config.json lacks {missing} (expected {list(required)}); it was not written "
                             f"by SB3Policy.save_pretrained: train the policy again")
        observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(sum(config["observation_dims"]),), dtype=np.float32)
        action_space = gym.spaces.Box(np.asarray(config["action_low"], dtype=np.float32),
                                      np.asarray(config["action_high"], dtype=np.float32), dtype=np.float32)
        sb3_policy = ActorCriticPolicy(observation_space, action_space, lambda _: 0.0,  # the unused optimiser's lr
                                       **sb3_policy_kwargs(config["policy_kwargs"]))
        load_weights(sb3_policy, ckpt.tensors, str(ckpt.path))
        return cls(sb3_policy, config["observation_keys"], config["observation_dims"],
                   config["policy_kwargs"]).eval()
