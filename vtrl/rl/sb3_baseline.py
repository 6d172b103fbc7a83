"""The Stable-Baselines3 PPO-from-scratch baseline, trained in the same batched TorchRL env stack as residual PPO.

    policy_dir = train_sb3_ppo("LiftBottle", "runs/enc/checkpoint", "runs/sb3/LiftBottle", frames=100_000)
    policy = SB3Policy.from_pretrained(policy_dir)          # the evaluation protocol (vtrl.evaluation)
    policy.select_action({"vt_feature": f, "proprio": p})   # (7,) float32 in [-1, 1]

Why the same env stack: the comparison with residual PPO (and the speed benchmark) must differ in the
learning machinery only. So SB3 does not get its own Gymnasium ``VecEnv``: ``TorchRLVecEnv`` puts the SB3
``VecEnv`` interface on the env that residual PPO trains in (``vtrl.rl.env.make_rl_env``: the same task env,
the same frozen-encoder ``VTMuseTransform`` encoding all envs' frames in one batch, the same number of
envs), without the BC base policy. SB3's policy observes ``concat(vt_feature, proprio)``
(``OBSERVATION_KEYS``); the residual actor and critic additionally observe the base action.

The trained policy is saved without pickle (SB3's ``model.save``/``load`` pickle; they are not used): a
checkpoint folder (``encoders.checkpoint``, kind ``"sb3-ppo"``) of the ``ActorCriticPolicy`` weights and, in
its config, what rebuilds it (observation keys and sizes, action bounds, ``net_arch`` and activation).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn
from tensordict import TensorDictBase
from torch import nn
from torchrl.envs import EnvBase

from encoders.build import ENCODER_KINDS
from encoders.checkpoint import find_checkpoint, load_weights, read_checkpoint, write_checkpoint
from vtrl.rl.env import make_rl_env
from vtrl.run_info import RunInfo

#: What the SB3 policy observes, concatenated in this order: the frozen encoder's feature, then proprioception.
OBSERVATION_KEYS: tuple[str, ...] = ("vt_feature", "proprio")
#: ``kind`` of the policy checkpoint (config.json).
CHECKPOINT_KIND = "sb3-ppo"
EPISODES_FILE, POLICY_FOLDER = "episodes.csv", "policy"
#: Columns of ``episodes.csv``: one row per finished episode.
EPISODE_COLUMNS = ("frames", "env", "success", "return", "length")

#: SB3 ``PPO`` settings for 10^4 - 10^5 frames on a CPU (``n_steps`` is added per run: see ``ppo_settings``).
DEFAULT_PPO_KWARGS: dict[str, Any] = {
    "learning_rate": 3e-4,  # SB3's default Adam step size
    "batch_size": 256,  # 4 minibatches of the 1024-frame rollout
    "n_epochs": 4,  # passes over each rollout (SB3: 10; fewer, since 10^4 frames give only ~10 rollouts)
    "gamma": 0.99,  # a 120-step horizon: a sparse success reward ~100 steps ahead is discounted to ~0.37
    "gae_lambda": 0.95,  # SB3's default
    "clip_range": 0.2,  # SB3's default
    "ent_coef": 0.0,  # SB3's default: exploration from the Gaussian's learnt std only
    "device": "cpu",  # a 64 x 64 MLP is faster on the CPU than behind GPU transfers
    "verbose": 0,  # progress goes to <out>/progress.csv and <out>/episodes.csv, not stdout
}
#: Frames per PPO rollout, over all envs: ``n_steps = ROLLOUT_FRAMES // num_envs``.
ROLLOUT_FRAMES = 1024
#: ``ActorCriticPolicy`` architecture (SB3's MlpPolicy defaults, written out so that config.json records them).
DEFAULT_POLICY_KWARGS: dict[str, Any] = {
    "net_arch": {"pi": [64, 64], "vf": [64, 64]},
    "activation_fn": "Tanh",
    "log_std_init": 0.0,
    "ortho_init": True,
}
#: Activations that config.json may name (by their ``torch.nn`` class name).
ACTIVATIONS: dict[str, type[nn.Module]] = {
    cls.__name__: cls for cls in (nn.Tanh, nn.ReLU, nn.ELU, nn.GELU, nn.LeakyReLU, nn.SiLU)
}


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
    the terminal observation's value), ``"is_success"`` (terminated: the tasks terminate only on success)
    and ``"episode"`` = {"r": return, "l": length}, as SB3's ``Monitor`` writes it, for ``ep_rew_mean``.

    Seeding: ``seed(s)`` (SB3 calls it from ``PPO(seed=s)``) makes the next ``reset`` reset env i with
    TorchRL's ``reset(seed=s + i)``, i.e. the Gymnasium env's ``reset(seed=s + i)``; later resets continue
    each env's seeded generator.

    Args:
        env: a TorchRL env of batch size (num_envs,) whose observations hold ``OBSERVATION_KEYS`` and whose
            action spec is bounded; it is closed by ``close``.
    """

    def __init__(self, env: EnvBase):
        if len(env.batch_size) != 1:
            raise ValueError(f"env: expected a batched env of batch size (num_envs,), found {tuple(env.batch_size)}; "
                             f"build it with make_rl_env")
        spec = env.observation_spec
        missing = [k for k in OBSERVATION_KEYS if k not in spec.keys()]
        if missing:
            raise KeyError(f"env: the SB3 baseline observes {list(OBSERVATION_KEYS)}; its observation spec lacks "
                           f"{missing}: build it with make_rl_env(task, encoder=...)")
        self.observation_dims = tuple(int(spec[k].shape[-1]) for k in OBSERVATION_KEYS)
        action_spec = env.action_spec
        if not hasattr(action_spec, "space") or not hasattr(action_spec.space, "low"):
            raise TypeError(f"env: expected a bounded continuous action spec, found {type(action_spec).__name__}")
        low, high = action_spec.space.low[0].numpy(), action_spec.space.high[0].numpy()  # (A,) each
        self.env = env
        self._td: TensorDictBase | None = None  # the current observations (the envs' root tensordict)
        self._actions: torch.Tensor | None = None  # (num_envs, A) float32, set by step_async
        num_envs = int(env.batch_size[0])
        self._returns = np.zeros(num_envs, dtype=np.float64)  # (num_envs,) running episode returns
        self._lengths = np.zeros(num_envs, dtype=np.int64)  # (num_envs,) running episode lengths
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
        self._returns[:] = 0.0
        self._lengths[:] = 0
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
        final_obs = observation_vector(following).numpy()  # (n, D): before any reset
        obs = observation_vector(self._td).numpy()  # (n, D): the reset observation where done
        self._returns += reward
        self._lengths += 1
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        for i in np.flatnonzero(done):
            infos[i] = {
                "terminal_observation": final_obs[i],
                "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                "is_success": bool(terminated[i]),
                "episode": {"r": float(self._returns[i]), "l": int(self._lengths[i])},
            }
            self._returns[i], self._lengths[i] = 0.0, 0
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


def _policy_kwargs_to_sb3(policy_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The JSON form of the policy kwargs (activation by name) -> ``ActorCriticPolicy`` kwargs."""
    name = policy_kwargs["activation_fn"]
    if name not in ACTIVATIONS:
        raise ValueError(f"activation_fn: expected one of {sorted(ACTIVATIONS)}, found {name!r}")
    return {**policy_kwargs, "activation_fn": ACTIVATIONS[name]}


def _policy_kwargs_to_json(policy_kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    """``DEFAULT_POLICY_KWARGS`` updated with ``policy_kwargs`` (activation as a class or its name), JSON-ready."""
    policy_kwargs = dict(policy_kwargs or {})
    unknown = sorted(set(policy_kwargs) - set(DEFAULT_POLICY_KWARGS))
    if unknown:
        raise ValueError(f"policy_kwargs: the saved policy can rebuild only {sorted(DEFAULT_POLICY_KWARGS)}, found "
                         f"{unknown}; drop them")
    activation = policy_kwargs.get("activation_fn", DEFAULT_POLICY_KWARGS["activation_fn"])
    if isinstance(activation, type):
        activation = activation.__name__
    merged = {**DEFAULT_POLICY_KWARGS, **policy_kwargs, "activation_fn": activation}
    _policy_kwargs_to_sb3(merged)  # validates the activation's name
    return json.loads(json.dumps(merged))  # tuples -> lists, as config.json will read back


def ppo_settings(num_envs: int, ppo_kwargs: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``PPO`` keyword arguments: ``DEFAULT_PPO_KWARGS``, ``n_steps = ROLLOUT_FRAMES // num_envs``, then
    ``ppo_kwargs``; ``policy_kwargs`` in JSON form (``DEFAULT_POLICY_KWARGS`` updated)."""
    settings = {**DEFAULT_PPO_KWARGS, "n_steps": max(1, ROLLOUT_FRAMES // num_envs), **(ppo_kwargs or {})}
    for key in ("policy", "env", "seed"):
        if key in settings:
            raise ValueError(f"ppo_kwargs: {key!r} is set by train_sb3_ppo; remove it")
    if settings.get("use_sde"):
        raise ValueError("ppo_kwargs: use_sde=True is not supported; the baseline's policy is the diagonal Gaussian")
    settings["policy_kwargs"] = _policy_kwargs_to_json(settings.get("policy_kwargs"))
    try:
        json.dumps(settings)
    except TypeError as err:
        raise TypeError(f"ppo_kwargs: expected JSON-ready values (run.json records them), found {err}; pass "
                        f"numbers, strings and lists (a constant learning_rate, not a schedule)") from err
    return settings


class EpisodeLog(BaseCallback):
    """Writes one CSV row per finished episode (``EPISODE_COLUMNS``; ``frames``: env steps of all envs so far)."""

    def __init__(self, file: TextIO):
        super().__init__()
        self.writer = csv.writer(file)
        self.file = file

    def _on_training_start(self) -> None:
        self.writer.writerow(EPISODE_COLUMNS)

    def _on_step(self) -> bool:
        for i, info in enumerate(self.locals["infos"]):
            if "episode" in info:
                episode = info["episode"]
                self.writer.writerow((self.num_timesteps, i, int(info["is_success"]), episode["r"], episode["l"]))
        return True

    def _on_rollout_end(self) -> None:
        self.file.flush()


def learn_sb3_ppo(vec_env: TorchRLVecEnv, out: str | Path, frames: int, seed: int = 0,
                  ppo_kwargs: Mapping[str, Any] | None = None) -> PPO:
    """SB3 ``PPO("MlpPolicy")`` (``ppo_settings``) trained from scratch in ``vec_env`` for ``frames`` env steps,
    rounded up to whole rollouts of ``n_steps * num_envs``. Writes ``<out>/episodes.csv`` (``EPISODE_COLUMNS``,
    one row per finished episode: the learning curve) and ``<out>/progress.csv`` (SB3's logger: losses,
    ``rollout/ep_rew_mean`` and ``rollout/success_rate`` per rollout). ``vec_env`` stays open."""
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    settings = ppo_settings(vec_env.num_envs, ppo_kwargs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model = PPO("MlpPolicy", vec_env, seed=seed,
                **{**settings, "policy_kwargs": _policy_kwargs_to_sb3(settings["policy_kwargs"])})
    logger = configure(str(out), ["csv"])
    model.set_logger(logger)
    try:
        with open(out / EPISODES_FILE, "w", newline="") as file:
            model.learn(total_timesteps=frames, callback=EpisodeLog(file))
    finally:
        logger.close()  # SB3 never closes the files of a logger it is given
    return model


def train_sb3_ppo(task: str, encoder: str | Path, out: str | Path, frames: int, num_envs: int = 2,
                  env_kwargs: dict | None = None, seed: int = 0, ppo_kwargs: dict | None = None,
                  reward_type: str = "sparse", parallel: bool = True) -> Path:
    """Train SB3 PPO from scratch on ``task`` (``learn_sb3_ppo``) in ``make_rl_env(task, encoder, num_envs,
    env_kwargs + reward_type, parallel=parallel)``, the env stack of residual PPO without its base policy
    (``encoder``: a VT-MUSE checkpoint, or the pretraining run folder that holds it).

    Writes under ``out``: ``episodes.csv``, ``progress.csv`` (see ``learn_sb3_ppo``) and ``policy/``
    (a checkpoint folder with its run.json, loadable by ``SB3Policy.from_pretrained`` and evaluation) and the
    same ``run.json`` (``RunInfo``, stage "sb3"). ``ppo_kwargs`` override ``DEFAULT_PPO_KWARGS``
    (``policy_kwargs``: ``DEFAULT_POLICY_KWARGS``). run.json's ``env`` holds ``env_kwargs`` without the reward
    type (in ``settings``), so that evaluation scores every method with the tasks' default (sparse) return.
    Returns the policy folder.
    """
    env_kwargs = dict(env_kwargs or {})
    if "reward_type" in env_kwargs:
        raise ValueError(f"env_kwargs: pass reward_type as train_sb3_ppo's own argument, found "
                         f"env_kwargs['reward_type'] = {env_kwargs['reward_type']!r}")
    settings = ppo_settings(num_envs, ppo_kwargs)  # validated before the env's workers start
    encoder = find_checkpoint(encoder, ENCODER_KINDS).resolve()
    vec_env = TorchRLVecEnv(make_rl_env(task, str(encoder), num_envs, {**env_kwargs, "reward_type": reward_type},
                                        parallel=parallel))
    try:
        model = learn_sb3_ppo(vec_env, out, frames, seed, ppo_kwargs)
    finally:
        vec_env.close()
    run = RunInfo(stage="sb3", seed=seed, settings={**settings, "num_envs": num_envs, "reward_type": reward_type},
                  task=task, encoder=str(encoder), env=env_kwargs, frames=int(model.num_timesteps))
    run.write(out)
    return SB3Policy.from_model(model).save_pretrained(Path(out) / POLICY_FOLDER, beside=[run.write])


def _constant_schedule(progress_remaining: float) -> float:
    """The learning-rate schedule a rebuilt policy's (unused) optimiser gets."""
    return 0.0


class SB3Policy(nn.Module):
    """A trained SB3 ``ActorCriticPolicy`` under the evaluation protocol (``vtrl.evaluation``): deterministic
    actions (the Gaussian's mean, clipped to the action bounds) from ``observation_keys`` of one env step.

    Args:
        policy: the SB3 actor-critic (``model.policy``) whose observation is ``concat(observation_keys)``.
        observation_keys: the keys concatenated, in order.
        observation_dims: each key's size (the last dimension).
        policy_kwargs: the architecture in JSON form (``DEFAULT_POLICY_KWARGS``' keys; activation by name).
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
        self._observation_keys = tuple(observation_keys)
        self.observation_dims = tuple(int(d) for d in observation_dims)
        self.policy_kwargs = dict(policy_kwargs)
        space, device = policy.action_space, policy.device
        self.register_buffer("action_low", torch.as_tensor(space.low, dtype=torch.float32, device=device),
                             persistent=False)  # (A,)
        self.register_buffer("action_high", torch.as_tensor(space.high, dtype=torch.float32, device=device),
                             persistent=False)  # (A,)

    @property
    def observation_keys(self) -> tuple[str, ...]:
        """The observation keys ``select_action`` reads (the evaluation protocol, ``vtrl.evaluation``)."""
        return self._observation_keys

    def env_transforms(self) -> list:
        """Transforms evaluation appends after the VT-MUSE transform: none, SB3 reads the env's own keys."""
        return []

    def reset(self) -> None:
        """Nothing to forget: the policy is memoryless (the encoder's window lives in the env's transform)."""

    @torch.no_grad()
    def select_action(self, obs: Mapping[str, Any]) -> torch.Tensor:
        """The deterministic action, (A,) float32 for one env step (or (*B, A) for observations (*B, d_k))."""
        for key, dim in zip(self._observation_keys, self.observation_dims):
            if key in obs.keys() and torch.as_tensor(obs[key]).shape[-1:] != (dim,):
                raise ValueError(f"{key}: expected shape (..., {dim}) (the size the policy was trained on), found "
                                 f"{tuple(torch.as_tensor(obs[key]).shape)}; evaluate with the encoder and env "
                                 f"settings of the policy's run.json")
        x = observation_vector(obs, self._observation_keys)  # (*B, D)
        batch = x.shape[:-1]
        x = x.reshape(-1, x.shape[-1]).to(self.action_low.device)  # (N, D)
        action = self.policy.get_distribution(x).get_actions(deterministic=True)  # (N, A): the Gaussian's mean
        action = torch.clamp(action, self.action_low, self.action_high)  # (N, A)
        return action.reshape(*batch, -1).to(torch.float32)  # (*B, A)

    @classmethod
    def from_model(cls, model: PPO) -> SB3Policy:
        """The deployable policy of ``model`` (trained by ``learn_sb3_ppo``), sharing its weights."""
        vec_env = model.get_env()
        if not isinstance(vec_env, TorchRLVecEnv):
            raise TypeError(f"model: expected a PPO trained in a TorchRLVecEnv, found one in "
                            f"{type(vec_env).__name__}; SB3Policy feeds the policy concat{OBSERVATION_KEYS} as "
                            f"TorchRLVecEnv does (no VecNormalize or other observation wrapper)")
        return cls(model.policy, OBSERVATION_KEYS, vec_env.observation_dims,
                   _policy_kwargs_to_json(model.policy_kwargs))

    def checkpoint_config(self) -> dict[str, Any]:
        """The JSON config that ``from_pretrained`` rebuilds the policy from."""
        return {
            "observation_keys": list(self._observation_keys),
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
        """The policy saved in ``folder`` (by ``train_sb3_ppo``/``save_pretrained``), in ``eval()`` mode; raises,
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
        sb3_policy = ActorCriticPolicy(observation_space, action_space, _constant_schedule,
                                       **_policy_kwargs_to_sb3(config["policy_kwargs"]))
        load_weights(sb3_policy, ckpt.tensors, str(ckpt.path))
        return cls(sb3_policy, config["observation_keys"], config["observation_dims"],
                   config["policy_kwargs"]).eval()
