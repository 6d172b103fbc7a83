"""Residual PPO over a frozen BC policy, on TorchRL machinery (ResiP's recipe, sized for a CPU).

    trainer = ResidualPPO.from_bc(PPOConfig(), base="runs/bc/checkpoint", out="runs/rl", task="LiftBottle")
    trainer.fit(frames=20_000)      # resumes from <out>/checkpoint after a kill

One iteration: a TorchRL collector (``vtrl.rl.collectors``: in this process, or remote through TorchRL's
backends) fills ``frames_per_batch`` frames from the batched env (``make_rl_env``: ``ParallelEnv``
workers, ``VTMuseTransform`` and ``BaseActionTransform`` on the batched side); rewards are
scaled by the running std of the discounted return (Gymnasium's / SB3's ``NormalizeReward``, as ResiP);
``GAE`` writes advantages and value targets; ``ClipPPOLoss`` (ratio on the residual ``r``, clipped value
loss, advantages normalised per minibatch) is minimised for ``epochs`` passes over shuffled minibatches.

Every ``eval_every`` frames (and before the first update) the deterministic policy is saved under
``<out>/policies/frames_<n>/`` and evaluated on the fixed initial conditions (``vtrl.evaluation``), one
result file per evaluation under ``<out>/evals/``: the learning curve is computed from those files. At
0 frames the residual is zero, so that evaluation is the BC policy's, episode for episode.

Written after every iteration, atomically: ``<out>/checkpoint/`` (agent, optimiser, reward statistics,
RNG state, frames done). A killed run resumes from its last iteration: the envs restart their episodes
(the partial episodes of the lost iteration are not replayed) on fresh initial conditions.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from tqdm import tqdm

from encoders import ENCODER_KINDS, load_encoder
from encoders.checkpoint import check_same_config, find_checkpoint, load_optimizer, read_checkpoint, write_checkpoint
from vtrl.evaluation import evaluate, write_result
from vtrl.policies import ACTPolicy
from vtrl.policies.act_policy import CHECKPOINT_KIND as ACT_KIND
from vtrl.policies.normalization import RunningMeanStd
from vtrl.rl.collectors import make_collector, sync_weights
from vtrl.rl.env import make_rl_env
from vtrl.rl.residual import (AGENT_KIND, LOG_PROB_KEY, OBSERVATION_KEYS, RESIDUAL_KEY, ResidualAgent,
                              ResidualConfig, ResidualPolicy)
from vtrl.run_info import RunInfo
from vtrl.training.logging import make_logger

#: Training episodes draw their initial conditions from here on (demos use 0, 1, ...; evaluation 100000 on).
TRAIN_SEED_BASE = 200_000
#: What PPO's minibatches keep of a collected batch (the images stay out of the replay buffer).
LOSS_KEYS = [*OBSERVATION_KEYS, RESIDUAL_KEY, LOG_PROB_KEY, "advantage", "value_target", "state_value"]


@dataclass
class PPOConfig:
    """Residual PPO settings. Sources: ResiP (anchors), TorchRL's PPO example; departures noted per field."""

    num_envs: int = 2
    """Envs per collector (``ParallelEnv`` workers): one per core here. ResiP: 512-2048 GPU envs."""
    backend: str = "direct"
    """Collection backend (``vtrl.rl.collectors``): "direct" (one collector in the learner, the envs in a
    ``ParallelEnv``), "process", "distributed" (torch.distributed; several machines), "ray", "rpc"."""
    num_collectors: int = 1
    """Collectors, each with ``num_envs`` envs (1 for "direct")."""
    frames_per_batch: int = 1024
    """Frames per iteration, over all envs."""
    epochs: int = 4
    minibatch_size: int = 256
    lr: float = 3e-4
    """Adam. ResiP: 1e-4 over 1e8 frames; a 1e4-1e5 frame CPU budget needs larger steps."""
    gamma: float = 0.99
    """ResiP: 0.999 for ~1000-step episodes; ours last at most 120 steps."""
    lam: float = 0.95
    clip_epsilon: float = 0.2
    clip_value: bool = True
    """Clip the value loss to clip_epsilon around the old value (ResiP)."""
    entropy_coeff: float = 0.0
    critic_coeff: float = 0.5
    max_grad_norm: float = 0.5
    normalize_reward: bool = True
    """Scale rewards by the running std of the discounted return, clipped to +-10 (SB3's VecNormalize)."""
    normalize_advantage: bool = True
    reward_type: str = "sparse"
    """"sparse": 1 on success (ResiP); "dense": the task's documented shaping (``envs`` docstrings)."""
    eval_every: int = 4096
    """Frames between evaluations on the fixed initial conditions (rounded up to whole iterations), and one
    at the end; 0: none during training (``eval_at_start`` still applies)."""
    eval_episodes: int = 20
    eval_at_start: bool = True
    """Evaluate before the first update (equal to the BC policy: the learning curve's first point)."""
    eval_workers: int = 2
    seed: int = 0
    residual: ResidualConfig = field(default_factory=ResidualConfig)

    def __post_init__(self):
        if isinstance(self.residual, dict):
            self.residual = ResidualConfig(**self.residual)
        if self.frames_per_batch % (self.num_envs * self.num_collectors):
            raise ValueError(f"frames_per_batch ({self.frames_per_batch}) must be a multiple of num_envs x "
                             f"num_collectors ({self.num_envs} x {self.num_collectors}): every env steps the same "
                             "number of times per batch")
        if self.frames_per_batch % self.minibatch_size:
            raise ValueError(f"minibatch_size ({self.minibatch_size}) must divide frames_per_batch "
                             f"({self.frames_per_batch})")
        if self.reward_type not in ("sparse", "dense"):
            raise ValueError(f"reward_type must be 'sparse' or 'dense', got {self.reward_type!r}")

    def to_dict(self) -> dict:
        values = asdict(self)
        values["residual"] = self.residual.to_dict()
        return values


class ReturnScaler:
    """r -> r / std(G), G the per-env discounted return so far (reset at episode ends), clipped to +-clip."""

    def __init__(self, gamma: float, num_envs: int, clip: float = 10.0, eps: float = 1e-8):
        self.gamma, self.clip, self.eps = gamma, clip, eps
        self.rms = RunningMeanStd((), dtype=torch.float64, count=1e-4)  # SB3's VecNormalize start
        self.returns = np.zeros(num_envs)

    def __call__(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """``reward``, ``done``: (E, T, 1), time along dim 1 -> scaled rewards (E, T, 1)."""
        r, d = reward[..., 0].double().numpy(), done[..., 0].numpy()  # (E, T)
        seen = np.empty_like(r)
        for t in range(r.shape[1]):
            self.returns = self.returns * self.gamma + r[:, t]
            seen[:, t] = self.returns
            self.returns[d[:, t]] = 0.0
        self.rms.update(torch.from_numpy(seen))
        scaled = np.clip(r / np.sqrt(self.rms.var.item() + self.eps), -self.clip, self.clip)
        return torch.as_tensor(scaled, dtype=reward.dtype)[..., None]

    def state(self) -> dict:
        return {key: value.item() for key, value in self.rms.state_dict().items()}  # mean, var, count

    def load(self, state: dict) -> None:
        self.rms.load_state_dict({key: torch.tensor(float(value), dtype=torch.float64) for key, value in state.items()})


class ResidualPPO:
    """PPO on a residual agent in batched envs; ``from_bc`` builds it for a BC checkpoint and a task.

    Args:
        config: the PPO settings.
        agent: the residual actor and critic (``ResidualAgent``).
        make_env: zero-argument callable returning the batched TorchRL env, whose outputs hold the agent's
            observation keys, ``episode_reward`` (``RewardSum``) and ``step_count`` (``StepCounter``), as
            ``make_rl_env`` builds it.
        out: the run folder (``checkpoint/``, ``policies/``, ``evals/``, ``episodes.csv``, ``logs/``).
        save_policy: ``(agent, folder, beside) -> folder`` publishes the deployable policy with what ``beside``
            writes (``write_checkpoint``'s argument: the run.json); default: the agent alone.
        evaluate: ``folder -> result record`` evaluates a saved policy on the fixed initial conditions
            (``vtrl.evaluation.evaluate``); None: no evaluations.
        run: the run description (``RunInfo``, stage "rl"; its settings are set here) written to
            ``<out>/run.json`` and beside every saved policy.
        logger: ``"csv"`` or ``"tensorboard"``.
    """

    def __init__(self, config: PPOConfig, agent: ResidualAgent, make_env, out: str | Path, *,
                 save_policy=None, evaluate=None, run: RunInfo | None = None, logger: str = "csv"):
        self.config, self.agent, self.make_env, self.out = config, agent, make_env, Path(out)
        self._save_policy = save_policy or _save_agent
        self._evaluate = evaluate
        self.run = dataclasses.replace(run or RunInfo(stage="rl", seed=config.seed, settings={}),
                                       settings=config.to_dict())
        self.optimizer = torch.optim.Adam(agent.parameters(), lr=config.lr)
        self.scaler = ReturnScaler(config.gamma, config.num_envs * config.num_collectors)
        self.frames, self.iteration = 0, 0
        self.gae = GAE(gamma=config.gamma, lmbda=config.lam, value_network=agent.critic, average_gae=False)
        self.loss = ClipPPOLoss(agent.actor, agent.critic, clip_epsilon=config.clip_epsilon,
                                entropy_bonus=config.entropy_coeff > 0, entropy_coeff=config.entropy_coeff,
                                critic_coeff=config.critic_coeff, normalize_advantage=config.normalize_advantage,
                                clip_value=config.clip_epsilon if config.clip_value else None)
        self.loss.set_keys(action=RESIDUAL_KEY, sample_log_prob=LOG_PROB_KEY)
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(config.frames_per_batch),
                                   sampler=SamplerWithoutReplacement(), batch_size=config.minibatch_size)
        self.logger = make_logger(logger, self.out / "logs", "residual_ppo")
        if (self.out / "checkpoint").exists():
            self._resume()

    @classmethod
    def from_bc(cls, config: PPOConfig, base: str | Path, out: str | Path, task: str | None = None,
                encoder: str | Path | None = None, logger: str = "csv") -> ResidualPPO:
        """Residual PPO over the BC checkpoint ``base`` (``recipes/bc.py``, any variant; or its run folder) on
        ``task`` (default: the base's), reading the feature of ``encoder`` (default: the base's; required for
        the ``act-vision`` and ``act-visuotactile`` bases, which have none). The env's image sizes come from
        the base's run."""
        base = find_checkpoint(base, ACT_KIND).resolve()
        bc_run = RunInfo.read(base)
        task = task or bc_run.task
        encoder = str(find_checkpoint(encoder, ENCODER_KINDS).resolve()) if encoder else bc_run.encoder
        if encoder is None:
            raise ValueError(f"the base policy {base} ({bc_run.variant}) has no encoder: the residual reads "
                             "vt_feature, so pass the VT-MUSE encoder checkpoint (encoder=...)")
        policy = ACTPolicy.from_pretrained(base)
        torch.manual_seed(config.seed)
        agent = ResidualAgent.for_base(policy, config.residual, vt_feature_dim=load_encoder(encoder).feature_dim)
        env_kwargs = {**bc_run.env, "reward_type": config.reward_type}
        run = RunInfo(stage="rl", seed=config.seed, settings={}, task=task, variant=bc_run.variant,
                      data=bc_run.data, encoder=encoder, policy=str(base), env=bc_run.env)
        # One env per collector steps in the collector's own process (a ParallelEnv of one only adds a round trip).
        make_env = functools.partial(make_rl_env, task, encoder, config.num_envs, env_kwargs, policy,
                                     parallel=config.num_envs > 1)
        return cls(config, agent, make_env,
                   out, save_policy=lambda agent, folder, beside: ResidualPolicy(policy, agent).save_pretrained(
                       folder, beside),
                   evaluate=lambda folder: evaluate(folder, task, config.eval_episodes, config.eval_workers),
                   run=run, logger=logger)

    # --- checkpoints ------------------------------------------------------------------------------------
    def _resume(self) -> None:
        ckpt = read_checkpoint(self.out / "checkpoint", AGENT_KIND)
        check_same_config(self.agent.config.to_dict(), ckpt.config, f"{ckpt.path} was written with another residual "
                          f"config than this run's (expected)", "Use another --out, or the same preset")
        stored = ckpt.trainer
        check_same_config(self.config.to_dict(), stored["ppo"], f"{ckpt.path} was written with other PPO settings "
                          f"than this run's (expected)", "Use another --out, or the same preset")
        self.agent.load_tensors(ckpt.tensors, str(ckpt.path))
        load_optimizer(ckpt, self.optimizer)
        self.scaler.load(stored["reward_stats"])
        torch.set_rng_state(torch.tensor(stored["torch_rng"], dtype=torch.uint8))
        self.frames, self.iteration = stored["frames"], stored["iteration"]

    def _save(self) -> None:
        state = {"frames": self.frames, "iteration": self.iteration, "ppo": self.config.to_dict(),
                 "reward_stats": self.scaler.state(), "torch_rng": torch.get_rng_state().tolist()}
        write_checkpoint(self.out / "checkpoint", AGENT_KIND, self.agent.config.to_dict(), self.agent.tensors(),
                         optimizer=self.optimizer, trainer=state)

    def save_policy(self, folder: str | Path) -> Path:
        """Publish the deployable policy with its ``run.json`` (the frames it was trained for)."""
        return self._save_policy(self.agent, Path(folder), [dataclasses.replace(self.run, frames=self.frames).write])

    # --- evaluation ---------------------------------------------------------------------------------------
    def evaluate_now(self) -> dict | None:
        """Save the current policy and evaluate it (if an evaluator was given); returns the result record."""
        folder = self.save_policy(self.out / "policies" / f"frames_{self.frames:08d}")
        if self._evaluate is None:
            return None
        result = {**self._evaluate(folder), "frames": self.frames}
        write_result(result, self._eval_file())
        rate = float(np.mean([e["success"] for e in result["episodes"]]))
        self.logger.log_scalar("eval/success_rate", rate, step=self.frames)
        return result

    # --- training -----------------------------------------------------------------------------------------
    def fit(self, frames: int) -> Path:
        """Train until ``frames`` environment steps in all (resumed runs count what they did). Returns the
        final policy folder ``<out>/policy``."""
        cfg = self.config
        self.run = dataclasses.replace(self.run, settings={**self.config.to_dict(), "total_frames": frames})
        dataclasses.replace(self.run, resumed_at=self.frames).write(self.out)
        iterations = math.ceil(frames / cfg.frames_per_batch)
        self._evaluate_if_due(iterations)  # at 0 frames, or one a kill interrupted
        remaining = iterations - self.iteration
        if remaining > 0:
            collector = make_collector(self.make_env, self.agent.policy, frames_per_batch=cfg.frames_per_batch,
                                       total_frames=remaining * cfg.frames_per_batch, backend=cfg.backend,
                                       num_collectors=cfg.num_collectors,
                                       seed=TRAIN_SEED_BASE + 10_000 * cfg.seed + 100 * self.iteration)
            bar = tqdm(total=iterations * cfg.frames_per_batch, initial=self.frames, desc="residual ppo", unit="frame")
            try:
                for data in collector:
                    tic = time.perf_counter()
                    data = self._check(data)
                    logs = self._update(data)
                    self.frames += data.numel()
                    self.iteration += 1
                    sync_weights(collector, self.agent.policy)
                    self._save()
                    self._log(data, logs, time.perf_counter() - tic)
                    bar.update(data.numel())
                    self._evaluate_if_due(iterations)
            finally:
                collector.shutdown()
                bar.close()
        return self.save_policy(self.out / "policy")

    def _eval_file(self) -> Path:
        return self.out / "evals" / f"frames_{self.frames:08d}.json"

    def _evaluate_if_due(self, iterations: int) -> None:
        """Evaluate at 0 frames (``eval_at_start``), every ``eval_every`` frames and at the end, unless that
        evaluation's file exists (a resumed run redoes only one that a kill interrupted)."""
        cfg = self.config
        period = math.ceil(cfg.eval_every / cfg.frames_per_batch)
        if self.iteration == 0:
            due = cfg.eval_at_start
        else:
            due = bool(period) and (self.iteration % period == 0 or self.iteration == iterations)
        done = self._eval_file().exists() if self._evaluate else (self.out / "policies" / self._eval_file().stem).exists()
        if due and not done:
            self.evaluate_now()

    def _check(self, data: TensorDictBase) -> TensorDictBase:
        """A collected batch as (envs, time), with the keys the update and the logs read."""
        cfg = self.config
        envs_total = cfg.num_envs * cfg.num_collectors
        missing = {("next", "episode_reward"), ("next", "step_count")} - set(data.keys(True))
        if missing:
            raise KeyError(f"the env lacks {sorted(k[1] for k in missing)}: append RewardSum() and StepCounter() "
                           "(make_rl_env does)")
        if data.ndim > 2:  # (collectors, envs, time) from multi-process collectors
            data = data.reshape(-1, data.shape[-1])
        if data.numel() != cfg.frames_per_batch or data.shape[0] != envs_total:
            raise ValueError(f"a collected batch has shape {tuple(data.shape)}; expected ({envs_total}, "
                             f"{cfg.frames_per_batch // envs_total}) = (num_envs x num_collectors, time): make the "
                             "env's batch size equal PPOConfig.num_envs")
        return data

    def _update(self, data: TensorDictBase) -> dict[str, float]:
        """PPO epochs on one collected batch (E, T), then the input statistics take the batch in. (The first
        batch goes in first: the zero-initialised actor's output did not depend on them.)"""
        cfg = self.config
        if self.iteration == 0:
            self.agent.update_statistics(data)
        if cfg.normalize_reward:
            data.set(("next", "reward"), self.scaler(data.get(("next", "reward")), data.get(("next", "done"))))
        with torch.no_grad():
            self.gae(data)
        flat = data.select(*LOSS_KEYS).reshape(-1)  # (F,)
        buffer = self.buffer
        buffer.empty()
        buffer.extend(flat)
        sums: dict[str, float] = {}
        steps = 0
        for _ in range(cfg.epochs):
            for _ in range(flat.numel() // cfg.minibatch_size):
                out = self.loss(buffer.sample())
                total = out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", 0.0)
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                grad = torch.nn.utils.clip_grad_norm_(self.agent.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                for key in ("loss_objective", "loss_critic", "clip_fraction", "kl_approx", "entropy"):
                    if key in out.keys():
                        sums[key] = sums.get(key, 0.0) + float(out[key].detach().mean())
                sums["grad_norm"] = sums.get("grad_norm", 0.0) + float(grad)
                steps += 1
        if self.iteration > 0:
            self.agent.update_statistics(data)
        return {k: v / steps for k, v in sums.items()}

    def _log(self, data: TensorDictBase, logs: dict[str, float], update_seconds: float) -> None:
        done = data.get(("next", "done"))[..., 0]  # (E, T)
        success = data.get(("next", "terminated"))[..., 0][done]
        returns = data.get(("next", "episode_reward"))[..., 0][done]
        lengths = data.get(("next", "step_count"))[..., 0][done]
        path = self.out / "episodes.csv"
        new = not path.exists()
        with path.open("a", newline="") as f:
            writer = csv.writer(f)
            if new:
                writer.writerow(["frames", "success", "return", "length"])
            for s, r, n in zip(success.tolist(), returns.tolist(), lengths.tolist()):
                writer.writerow([self.frames, int(s), f"{r:.6g}", n])
        step = self.frames
        for key, value in logs.items():
            self.logger.log_scalar(f"train/{key}", value, step=step)
        if done.any():
            self.logger.log_scalar("train/success_rate", float(success.float().mean()), step=step)
            self.logger.log_scalar("train/episode_return", float(returns.mean()), step=step)
        self.logger.log_scalar("perf/update_seconds", update_seconds, step=step)



def _save_agent(agent: ResidualAgent, folder: Path, beside) -> Path:
    return write_checkpoint(folder, AGENT_KIND, agent.config.to_dict(), agent.tensors(), beside=beside)
