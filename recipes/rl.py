"""Refine a BC policy with residual PPO in parallel tactile environments (ResiP's recipe, sized for a CPU).

    python -m recipes.rl --policy runs/bc_vtmuse --frames 20480 --out runs/rl

The frozen BC policy (``--policy``: its checkpoint or run folder, any variant) proposes each action; a
residual Gaussian actor reading the VT-MUSE feature, proprioception and the base action adds
a = a_base + 0.1 r (zero at the start, so the first evaluation is the BC policy's). ``--encoder`` gives the
feature for bases without one (act-vision, act-visuotactile). ``--device cuda`` (or "auto" on a GPU machine) puts
the learner and the envs' frozen encoder and base policy on the GPU; the envs and the collector's copy of the
residual actor stay on the CPU (``PPOArgs``). ``--amp bf16`` autocasts the learner's loss and the frozen
networks, ``--compile`` compiles the encoder's frame ViTs (``vtrl.training.device``).

Reads top to bottom: config -> envs (``make_rl_env``: ``ParallelEnv`` workers, ``VTMuseTransform`` and
``BaseActionTransform``) -> models (``ResidualAgent``) -> learner (``Learner``: ``GAE``, ``ClipPPOLoss``) -> collector
(``vtrl.rl.collectors``) -> the loop: collect, scale rewards (``ReturnScaler``), GAE, epochs of shuffled
minibatches, log (``train/``, ``eval/``, ``perf/``), checkpoint, periodic evaluation.

Writes ``<out>/policy/`` (the final policy, evaluable with recipes/evaluate.py), ``<out>/policies/frames_<n>/``
and ``<out>/evals/frames_<n>.json`` (evaluations on the fixed initial conditions: the learning curve),
``<out>/episodes.csv`` (training episodes), ``<out>/checkpoint/`` (after every iteration, atomically) and
``<out>/logs/``. The same command resumes after a kill, from the last iteration: the envs restart their
episodes (the partial episodes of the lost iteration are not replayed) on fresh initial conditions.

Reproducibility, on one machine: with ``--backend direct`` two runs of the same command are bit-identical
(weights, optimiser state, return statistics, ``episodes.csv``; ``tests/rl/test_ppo.py``): the envs are seeded
from ``--seed``, and the residual samples its actions from the learner's torch generator, seeded too. With
``--backend process`` (the CPU quick preset) each collector process samples from its own generator; before
``make_collector`` seeded it (``seed + i``), TorchRL's workers drew it afresh, so two runs explored with other
noise and differed from the first batch on. Seeded, two collections sample the same actions and the collectors
other ones (``tests/rl/test_collectors.py``); a batch is the concatenation of the collectors' equal shares in
collector order, collected with the weights of the last ``sync_weights``. That two whole process-backend runs
are bit-identical is not tested. Across machines, MuJoCo's and torch's floating point may differ.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from tqdm import tqdm

import envs
from encoders import ENCODER_KINDS, load_encoder
from encoders.checkpoint import check_same_config, find_checkpoint, load_optimizer, read_checkpoint, write_checkpoint
from vtrl.evaluation import evaluate, write_result
from vtrl.policies import ACTPolicy
from vtrl.policies.act_policy import CHECKPOINT_KIND as ACT_KIND
from vtrl.rl.collectors import BACKENDS, THREADED_BACKENDS, make_collector, sync_weights
from vtrl.rl.env import make_rl_env
from vtrl.rl.residual import (AGENT_KIND, LOG_PROB_KEY, OBSERVATION_KEYS, RESIDUAL_KEY, ResidualAgent,
                              ResidualConfig, ResidualPolicy)
from vtrl.rl.return_scaler import ReturnScaler
from vtrl.run_info import RunInfo
from vtrl.run_lock import locks_out
from vtrl.training.cli import PPOArgs, parse_args, torch_device
from vtrl.training.device import autocast
from vtrl.training.logging import EpisodeLog, make_logger

#: Training episodes draw their initial conditions from here on (demos use 0, 1, ...; evaluation 100000 on).
TRAIN_SEED_BASE = 200_000
#: What PPO's minibatches keep of a collected batch (the images stay out of the replay buffer).
LOSS_KEYS = [*OBSERVATION_KEYS, RESIDUAL_KEY, LOG_PROB_KEY, "advantage", "value_target", "state_value"]


@dataclass
class Args(PPOArgs):
    """Residual PPO. Sources: ResiP (anchors), TorchRL's PPO example; departures noted per field."""

    RESUMABLE = (*PPOArgs.RESUMABLE, "eval_workers")

    policy: str
    """The BC policy to refine: its checkpoint or its run folder (recipes/bc.py, any variant)."""
    out: str
    """The run folder; a folder with a checkpoint/ resumes."""
    task: str | None = None
    """Default: the task the BC policy was trained on."""
    encoder: str | None = None
    """VT-MUSE checkpoint or run folder (default: the BC policy's; required for act-vision/act-visuotactile)."""
    preset: str = "rl_cpu_quick"
    """Preset (recipes/configs/<name>.toml) or TOML path: the defaults of the settings below."""

    # --- collection
    backend: Literal[BACKENDS] = "direct"
    """Collection backend (``vtrl.rl.collectors``): "direct" (one collector in the learner, the envs in a
    ``ParallelEnv``), "process", "distributed" (torch.distributed; several machines), "ray", "rpc"."""
    num_collectors: int = 1
    """Collectors, each with ``num_envs`` envs (1 for "direct")."""

    # --- PPO, beyond the shared settings
    clip_value: bool = True
    """Clip the value loss to clip_epsilon around the old value (ResiP)."""
    normalize_reward: bool = True
    """Scale rewards by the running std of the discounted return, clipped to +-10 (SB3's VecNormalize)."""
    normalize_advantage: bool = True
    """Standardise the advantages of each minibatch (TorchRL's ``ClipPPOLoss`` option; SB3 does it too)."""

    # --- the residual (vtrl.rl.ResidualConfig; the sizes of its inputs come from the BC policy and the encoder)
    hidden_sizes: tuple[int, ...] = (256, 256)
    """MLP widths of the actor and of the critic."""
    residual_scale: float = 0.1
    """alpha in a = a_base + alpha * r: ResiP and ResFiT use 0.1."""
    log_std_init: float = -2.0
    """Initial log sigma of r. ResiP: -2 to -3.5 over 1e8 GPU frames; the top of that range for 1e4-1e5."""

    # --- evaluation
    eval_every: int = 4096
    """Frames between evaluations on the fixed initial conditions (rounded up to whole iterations), and one
    at the end; 0: none during training (``eval_at_start`` still applies)."""
    episodes: int = 20
    """Episodes per evaluation (the paper's count: 100)."""
    eval_at_start: bool = True
    """Evaluate before the first update (equal to the BC policy: the learning curve's first point)."""
    eval_workers: int = 2
    """Processes of each evaluation (1: in the learner's process)."""

    def __post_init__(self):
        super().__post_init__()
        self.hidden_sizes = tuple(self.hidden_sizes)
        envs_total = self.num_envs * self.num_collectors
        if self.frames_per_batch % envs_total:
            raise ValueError(f"frames_per_batch ({self.frames_per_batch}) must be a multiple of num_envs x "
                             f"num_collectors ({self.num_envs} x {self.num_collectors}): every env steps the same "
                             "number of times per batch")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend: expected one of {BACKENDS}, found {self.backend!r}")


class Learner:
    """PPO's learner for ``agent``, as ``args`` sets it, on ``device``: ``gae`` (GAE: the advantage and the value
    target), ``loss`` (TorchRL's ``ClipPPOLoss``: the clipped objective on ``residual``, the value loss clipped
    around the old value, the entropy bonus), ``optimizer`` (Adam), ``scaler`` (the rewards' ``ReturnScaler``) and
    ``buffer`` (the shuffled minibatches of a batch). ``update`` is one PPO update."""

    def __init__(self, agent: ResidualAgent, args: Args, device: torch.device):
        self.agent, self.args, self.device = agent, args, device
        self.gae = GAE(gamma=args.gamma, lmbda=args.gae_lambda, value_network=agent.critic, average_gae=False)
        self.loss = ClipPPOLoss(agent.actor, agent.critic, clip_epsilon=args.clip_epsilon,
                                entropy_bonus=args.entropy_coeff > 0, entropy_coeff=args.entropy_coeff,
                                critic_coeff=args.critic_coeff, normalize_advantage=args.normalize_advantage,
                                clip_value=args.clip_epsilon if args.clip_value else None)
        self.loss.set_keys(action=RESIDUAL_KEY, sample_log_prob=LOG_PROB_KEY)
        self.optimizer = torch.optim.Adam(agent.parameters(), lr=args.lr)
        self.scaler = ReturnScaler(args.gamma, args.num_envs * args.num_collectors)
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(args.frames_per_batch, device=device),
                                   sampler=SamplerWithoutReplacement(), batch_size=args.minibatch_size)

    def update(self, data, first: bool) -> dict[str, float]:
        """One PPO update on a collected batch ``data`` (E, T) (``first``: the run's first): scale its rewards (in
        place), write its advantages and value targets, then ``epochs`` passes of shuffled minibatches, each a step
        along the summed losses' gradient clipped to ``max_grad_norm``; fold its states into the agent's input
        statistics. Returns the means over the steps of the losses, clip fraction, KL, entropy and gradient norm."""
        args, agent = self.args, self.agent
        # The first batch enters the input statistics before its update (the zero-initialised actor's output did
        # not depend on them); later batches after theirs.
        if first:
            agent.update_statistics(data)
        if args.normalize_reward:
            data.set(("next", "reward"), self.scaler(data.get(("next", "reward")), data.get(("next", "done"))))
        with torch.no_grad():
            self.gae(data)  # advantage, value_target: (E, T, 1)
        self.buffer.empty()
        self.buffer.extend(data.select(*LOSS_KEYS).reshape(-1))  # (F,)
        sums: dict[str, float] = {}
        steps = args.epochs * (args.frames_per_batch // args.minibatch_size)
        for _ in range(steps):
            with autocast(self.device, args.amp):
                losses = self.loss(self.buffer.sample())
            total = losses["loss_objective"] + losses["loss_critic"] + losses.get("loss_entropy", 0.0)
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            grad = torch.nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
            self.optimizer.step()
            for key in ("loss_objective", "loss_critic", "clip_fraction", "kl_approx", "entropy"):
                if key in losses.keys():
                    sums[key] = sums.get(key, 0.0) + float(losses[key].detach().mean()) / steps
            sums["grad_norm"] = sums.get("grad_norm", 0.0) + float(grad) / steps
        if not first:
            agent.update_statistics(data)
        return sums


@locks_out
def main(args: Args) -> Path:
    """Train; returns the final policy folder ``<out>/policy``."""
    # ---------------------------------------------------------------- config
    device = torch_device(args)  # the learner's and the env transforms'; the envs and the collector's actor: the CPU
    out = Path(args.out)
    policy_dir = find_checkpoint(args.policy, ACT_KIND).resolve()
    bc_run = RunInfo.read(policy_dir)
    task = args.task or bc_run.task
    encoder = str(find_checkpoint(args.encoder, ENCODER_KINDS).resolve()) if args.encoder else bc_run.encoder
    if encoder is None:
        raise ValueError(f"the BC policy {policy_dir} ({bc_run.variant}) has no encoder: the residual reads "
                         "vt_feature, so pass the VT-MUSE encoder checkpoint (--encoder)")
    iterations = math.ceil(args.frames / args.frames_per_batch)
    eval_period = math.ceil(args.eval_every / args.frames_per_batch)  # iterations; 0: none
    run = RunInfo(stage="rl", seed=args.seed, settings={**args.settings(), "total_frames": args.frames}, task=task,
                  variant=bc_run.variant, data=bc_run.data, encoder=encoder, policy=str(policy_dir), env=bc_run.env)

    # ---------------------------------------------------------------- envs
    base = ACTPolicy.from_pretrained(policy_dir)
    # A collector process steps its own envs one after the other (a SerialEnv, the encoder batched over them): a
    # ParallelEnv there only adds a round trip per step. "direct" steps its envs in ParallelEnv workers, and the
    # backends that step the env in another thread (THREADED_BACKENDS) need it to render in a worker.
    # The Task itself, not its name: collector processes know no envs.register_task of this one.
    parallel = args.backend in THREADED_BACKENDS or (args.num_envs > 1 and args.backend == "direct")
    make_env = functools.partial(make_rl_env, envs.resolve_task(task), encoder, args.num_envs,
                                 {**bc_run.env, "reward_type": args.reward_type}, base, parallel=parallel,
                                 device=device, amp=args.amp, compile=args.compile)

    # ---------------------------------------------------------------- models
    torch.manual_seed(args.seed)
    residual = ResidualConfig(hidden_sizes=args.hidden_sizes, residual_scale=args.residual_scale,
                              log_std_init=args.log_std_init)
    agent = ResidualAgent.for_base(base, residual, vt_feature_dim=load_encoder(encoder).feature_dim).to(device)
    deployable = ResidualPolicy(base, agent)
    # The collector acts with a copy on the CPU, beside the envs, when the learner is elsewhere (the usual split).
    actor = agent.policy if device.type == "cpu" else copy.deepcopy(agent.policy).cpu()

    # ---------------------------------------------------------------- loss
    learner = Learner(agent, args, device)
    optimizer, scaler = learner.optimizer, learner.scaler

    # ---------------------------------------------------------------- resume
    frames, iteration = 0, 0
    if (out / "checkpoint").exists():
        ckpt = read_checkpoint(out / "checkpoint", AGENT_KIND)
        check_same_config(agent.config.to_dict(), ckpt.config, f"{ckpt.path} was written with another residual "
                          "config than this run's (expected)", "Use another --out, or the same preset")
        check_same_config(args.settings(), ckpt.trainer["args"], f"{ckpt.path} was written with other PPO "
                          "settings than this run's (expected)", "Use another --out, or the same preset")
        agent.load_tensors(ckpt.tensors, str(ckpt.path))
        load_optimizer(ckpt, optimizer)
        scaler.load(ckpt.trainer["reward_stats"])
        torch.set_rng_state(torch.tensor(ckpt.trainer["torch_rng"], dtype=torch.uint8))
        frames, iteration = ckpt.trainer["frames"], ckpt.trainer["iteration"]
    run = dataclasses.replace(run, resumed_at=frames)
    run.write(out)
    logger = make_logger(args.logger, out / "logs", "residual_ppo")
    episodes = EpisodeLog(out / "episodes.csv", ("frames", "success", "return", "length"), frames)
    print(f"residual PPO on {task} over {policy_dir}: {frames} of {args.frames} frames done")

    def save_policy(folder: Path) -> Path:
        return deployable.save_pretrained(folder, beside=[dataclasses.replace(run, frames=frames).write])

    def evaluate_if_due() -> None:
        """At 0 frames (``eval_at_start``), every ``eval_period`` iterations and at the end, unless that
        evaluation's file exists (a resumed run redoes only one that a kill interrupted)."""
        due = args.eval_at_start if iteration == 0 else bool(eval_period) and (
            iteration % eval_period == 0 or iteration == iterations)
        result_file = out / "evals" / f"frames_{frames:08d}.json"
        if not due or result_file.exists():
            return
        folder = save_policy(out / "policies" / result_file.stem)
        result = {**evaluate(folder, task, args.episodes, args.eval_workers), "frames": frames}
        write_result(result, result_file)
        logger.log_scalar("eval/success_rate", float(np.mean([e["success"] for e in result["episodes"]])), step=frames)

    # ---------------------------------------------------------------- collector
    evaluate_if_due()  # at 0 frames, or one a kill interrupted
    if iteration < iterations:
        collector = make_collector(make_env, actor, frames_per_batch=args.frames_per_batch,
                                   total_frames=(iterations - iteration) * args.frames_per_batch,
                                   backend=args.backend, num_collectors=args.num_collectors,
                                   seed=TRAIN_SEED_BASE + 10_000 * args.seed + 100 * iteration)
        bar = tqdm(total=iterations * args.frames_per_batch, initial=frames, desc="residual ppo", unit="frame")

        # ------------------------------------------------------------ the loop
        try:
            for data in collector:
                tic = time.perf_counter()
                if data.ndim > 2:  # (collectors, envs, time) from multi-process collectors
                    data = data.reshape(-1, data.shape[-1])  # (E, T)
                data = data.to(device)
                sums = learner.update(data, first=iteration == 0)
                frames += data.numel()
                iteration += 1
                sync_weights(collector, actor, learner=agent.policy)

                # log: one row per finished episode, then the scalars
                done = data.get(("next", "done"))[..., 0]  # (E, T)
                success = data.get(("next", "is_success"))[..., 0][done]
                returns = data.get(("next", "episode_reward"))[..., 0][done]
                lengths = data.get(("next", "step_count"))[..., 0][done]
                episodes.write([frames, int(s), f"{r:.6g}", n]
                               for s, r, n in zip(success.tolist(), returns.tolist(), lengths.tolist()))
                for key, value in sums.items():
                    logger.log_scalar(f"train/{key}", value, step=frames)
                if done.any():
                    logger.log_scalar("train/success_rate", float(success.float().mean()), step=frames)
                    logger.log_scalar("train/episode_return", float(returns.mean()), step=frames)
                logger.log_scalar("perf/update_seconds", time.perf_counter() - tic, step=frames)

                # checkpoint (atomic), then the periodic evaluation
                state = {"frames": frames, "iteration": iteration, "args": args.settings(),
                         "reward_stats": scaler.state(), "torch_rng": torch.get_rng_state().tolist()}
                write_checkpoint(out / "checkpoint", AGENT_KIND, agent.config.to_dict(), agent.tensors(),
                                 optimizer=optimizer, trainer=state)
                bar.update(data.numel())
                evaluate_if_due()
        finally:
            collector.shutdown()
            bar.close()
    logger.close()
    episodes.close()
    policy = save_policy(out / "policy")
    print(f"policy: {policy}")
    return policy


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
