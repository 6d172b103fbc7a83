"""VTMuseTransform: TorchRL's transform contract (specs on single, serial and parallel envs, compose,
no-env call, replay buffer), streaming features against offline ``encode``, resets, the token cache."""

import functools

import pytest
import torch
from tensordict import TensorDict

from tests.transforms.tiny import make_env  # first: imports vtrl (MUJOCO_GL) before torchrl
from encoders import Stage1Model, Stage2Model, load_encoder, save_model
from tests.encoders.conftest import assert_same_state, tiny_config
from tests.transforms.conftest import TASKS
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import CatTensors, Compose, ParallelEnv, SerialEnv, StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs
from vtrl.data.samplers import WindowSampler
from vtrl.transforms import FrameEncodingCounter, VTMuseTransform
from envs import PROPRIO_DIM

FRAME_KEYS = ("rgb", "tactile_left", "tactile_right")


def recorded_frames(rollout: TensorDict) -> dict[str, torch.Tensor]:
    """A rollout (B, T) with no reset after the first step -> its T + 1 frames per env, (B, T+1, ...)."""
    return {k: torch.cat([rollout[k][:, :1], rollout["next", k]], dim=1) for k in FRAME_KEYS}


def offline_features(encoder, frames: dict[str, torch.Tensor], task_id: torch.Tensor,
                     first: int = 0) -> torch.Tensor:
    """``encoder.encode`` on the window ending at every frame (B, T+1, ...) of an episode that starts at
    frame ``first``, slots t-(L-1)s, ..., t clamped to ``first`` (as the training sampler does) -> (B, T+1, Z)."""
    cfg = encoder.cfg
    offsets = torch.arange(cfg.window_length - 1, -1, -1) * cfg.stride  # (L,)
    out = []
    for t in range(frames["rgb"].shape[1]):
        slots = (t - offsets).clamp(min=first)  # (L,)
        window = {k: frames[k][:, slots] for k in FRAME_KEYS}  # (B, L, ...)
        out.append(encoder.encode({**window, "task_id": task_id}))  # (B, Z)
    return torch.stack(out, dim=1)  # (B, T+1, Z)


def close(env) -> None:
    """Closes a batched env and sets torch back to one thread: TorchRL's batched envs give their workers'
    threads back to this process at ``close()`` (2 here), and other thread counts round differently."""
    env.close()
    torch.set_num_threads(1)


def serial_env(encoder, task_id=0, n: int = 2) -> TransformedEnv:
    return TransformedEnv(SerialEnv(n, make_env), VTMuseTransform(encoder, task_id=task_id))


# --- TorchRL's contract ------------------------------------------------------------------------------------


def test_specs_single_env(encoder):
    env = TransformedEnv(make_env(), VTMuseTransform(encoder))
    check_env_specs(env)
    spec = env.observation_spec["vt_feature"]
    assert spec.shape == (encoder.feature_dim,) and spec.dtype == torch.float32


def test_specs_serial_env(encoder):
    env = serial_env(encoder)
    check_env_specs(env)
    assert env.observation_spec["vt_feature"].shape == (2, encoder.feature_dim)
    close(env)


def test_specs_parallel_env(encoder):
    """The transform runs in the main process on the batched output of both workers; its features equal
    offline ``encode`` on the recorded frames, bit for bit."""
    env = TransformedEnv(ParallelEnv(2, functools.partial(make_env, "LiftBottle")), VTMuseTransform(encoder))
    try:
        check_env_specs(env)
        assert env.observation_spec["vt_feature"].shape == (2, encoder.feature_dim)
        td = env.rollout(4)
    finally:
        close(env)
    reference = offline_features(encoder, recorded_frames(td), torch.zeros(2, dtype=torch.long))
    assert torch.equal(td["vt_feature"], reference[:, :-1])
    assert torch.equal(td["next", "vt_feature"], reference[:, 1:])


def test_compose(encoder):
    env = TransformedEnv(make_env(), Compose(
        VTMuseTransform(encoder), CatTensors(["vt_feature", "proprio"], "state", del_keys=False), StepCounter()))
    check_env_specs(env)
    td = env.rollout(3)
    assert td["state"].shape == (3, encoder.feature_dim + PROPRIO_DIM)
    # CatTensors sorts its in_keys: proprio (PROPRIO_DIM) first, then vt_feature.
    assert torch.equal(td["state"], torch.cat([td["proprio"], td["vt_feature"]], dim=-1))


def test_no_env_call_equals_env_features(encoder):
    """``forward`` on a recorded rollout gives the features the env path wrote, bit for bit."""
    env = serial_env(encoder, task_id=torch.tensor([1, 2]))
    td = env.rollout(7)
    close(env)
    offline = VTMuseTransform(encoder, task_id=torch.tensor([1, 2]))(td.exclude("vt_feature", ("next", "vt_feature")))
    assert torch.equal(offline["vt_feature"], td["vt_feature"])
    assert torch.equal(offline["next", "vt_feature"], td["next", "vt_feature"])


def test_no_env_call_starts_episodes_after_done(encoder):
    """A ``("next", "done")`` at step k makes step k+1 an episode's first step: its window is frame k+1 repeated."""
    td = TransformedEnv(make_env(), VTMuseTransform(encoder)).rollout(8)[None]  # (1, 8)
    td = td.exclude("vt_feature", ("next", "vt_feature"))
    td["next", "done"][:, 3] = True
    out = VTMuseTransform(encoder)(td.clone())
    frames = {k: td[k] for k in FRAME_KEYS}  # (1, 8, ...) root frames
    task = torch.zeros(1, dtype=torch.long)
    expected = torch.cat([offline_features(encoder, {k: v[:, :4] for k, v in frames.items()}, task),
                          offline_features(encoder, {k: v[:, 4:] for k, v in frames.items()}, task)], dim=1)
    assert torch.equal(out["vt_feature"], expected)


def test_replay_buffer_of_trajectories(encoder):
    """Stored trajectories (B, T) without features; the buffer's transform computes them at sampling time.
    (A buffer of single transitions carries no history: store trajectories, or the features themselves.)"""
    env = serial_env(encoder)
    td = env.rollout(6)  # (2, 6)
    close(env)
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(2), batch_size=2, transform=VTMuseTransform(encoder))
    rb.extend(td.exclude("vt_feature", ("next", "vt_feature")))
    sample = rb.sample()  # (2, 6), "index" (2, 6): the stored trajectory of every step
    expected = td[sample["index"][:, 0]]
    assert torch.equal(sample["vt_feature"], expected["vt_feature"])
    assert torch.equal(sample["next", "vt_feature"], expected["next", "vt_feature"])


# --- features: streaming against offline encode ---------------------------------------------------------------


def test_streaming_equals_offline_encode(encoder):
    """Cached tokens + encode_tokens equal encode() on windows built from the recorded frames, bit for bit:
    frames are encoded in batches of B in both paths, so every kernel sees the same shapes. Per-env task ids."""
    task_id = torch.tensor([3, 1])
    env = serial_env(encoder, task_id=task_id)
    env.set_seed(0)
    td = env.rollout(12)  # (2, 12): 12 > (L-1)s = 8, so the windows slide past the first frame
    close(env)
    reference = offline_features(encoder, recorded_frames(td), task_id)  # (2, 13, Z)
    assert torch.equal(td["vt_feature"], reference[:, :-1])
    assert torch.equal(td["next", "vt_feature"], reference[:, 1:])


def test_envs_batched_in_one_call_equal_each_env_encoded_alone(encoder):
    """A collector's N envs go through the ViTs and ``encode_tokens`` in one batch (what RL runs); each env's
    features equal ``encode`` on its own windows, at batch 1, to float rounding (CPU kernels round differently
    for other batch sizes). They leave the transform's inference mode: the learner trains on them."""
    env = serial_env(encoder, n=3)
    env.set_seed(0)
    td = env.rollout(10)  # (3, 10)
    reset, step = env.reset(), env.rand_step()  # the transform's own outputs, not stacked by a rollout
    close(env)
    frames = recorded_frames(td)
    for i in range(3):
        alone = offline_features(encoder, {k: v[i:i + 1] for k, v in frames.items()}, torch.tensor([0]))  # (1, 11, Z)
        torch.testing.assert_close(td["next", "vt_feature"][i], alone[0, 1:], rtol=1e-5, atol=1e-5)
    for feature in (reset["vt_feature"], step["next", "vt_feature"]):
        assert not feature.is_inference()
        torch.nn.Linear(feature.shape[-1], 1)(feature).sum().backward()  # autograd may save them for backward


def test_stage1_only_encoder(encoder):
    """The 'Stage I only' ablation's encoder (no masking, no task) plugs in the same way."""
    torch.manual_seed(0)
    stage1 = Stage1Model(tiny_config(stage1_only=True)).eval().requires_grad_(False)
    td = TransformedEnv(make_env(), VTMuseTransform(stage1)).rollout(10)[None]  # (1, 10)
    reference = offline_features(stage1, recorded_frames(td), torch.zeros(1, dtype=torch.long))
    assert td["vt_feature"].shape == (1, 10, stage1.feature_dim)
    assert torch.equal(td["next", "vt_feature"], reference[:, 1:])


class FrameIdEncoder(torch.nn.Module):
    """An encoder that shows which frames a window reads: a frame's token is its id (its first pixel), and the
    feature of a window is the ids of its L slots, oldest first."""

    def __init__(self):
        super().__init__()
        self.cfg = tiny_config()  # L = 5, s = 2
        self.feature_dim = self.cfg.window_length

    def encode_frames(self, rgb, left, right):
        ids = rgb[:, 0, 0, :1].float()  # (N, 1)
        return ids, ids

    def encode_tokens(self, visual, tactile, task_id):
        return visual[..., 0]  # (B, L)


def test_the_transform_reads_the_windows_the_sampler_draws():
    """On the same episodes, both paths of the transform (offline ``forward`` and the env path's ring buffer)
    read exactly the frames of the training sampler's windows (``WindowSampler``, which pretraining and
    BC's features use)."""
    lengths = (3, 12, 7)  # shorter than, and longer than, a window's span N = (L-1)s + 1 = 9
    T = sum(lengths)
    first = torch.tensor([sum(lengths[:i]) for i, n in enumerate(lengths) for _ in range(n)])  # (T,)
    rows = torch.arange(T)
    sampler = WindowSampler(rows, first, FrameIdEncoder().cfg.window_length, FrameIdEncoder().cfg.stride)
    expected = sampler.window_indices(rows).float()  # (T, L)
    frames = TensorDict({"rgb": rows.to(torch.uint8).reshape(1, T, 1, 1, 1).expand(1, T, 16, 16, 3),
                         "tactile_left": torch.zeros(1, T, 8, 8, 3, dtype=torch.uint8),
                         "tactile_right": torch.zeros(1, T, 8, 8, 3, dtype=torch.uint8)}, batch_size=[1, T])
    last = torch.tensor([sum(lengths[:i + 1]) - 1 for i in range(len(lengths))])  # each episode's last step
    frames["next", "done"] = (rows[:, None] == last).any(-1).reshape(1, T, 1)
    offline = VTMuseTransform(FrameIdEncoder())(frames.clone())["vt_feature"][0]  # (T, L)
    assert torch.equal(offline, expected)
    transform, online = VTMuseTransform(FrameIdEncoder()), []
    for t in range(T):
        step = frames[:, t].select(*FRAME_KEYS)  # (1,)
        out = transform._reset(step.empty(), step) if int(first[t]) == t else transform._call(step)
        online.append(out["vt_feature"][0])
    assert torch.equal(torch.stack(online), expected)


# --- resets --------------------------------------------------------------------------------------------------


def test_reset_starts_the_history_at_the_first_frame(encoder):
    transform = VTMuseTransform(encoder)
    env = TransformedEnv(SerialEnv(2, make_env), transform)
    env.rollout(5)
    td = env.reset()
    close(env)
    v, h = encoder.encode_frames(*(td[k] for k in FRAME_KEYS))  # (2, D) each
    N = (encoder.cfg.window_length - 1) * encoder.cfg.stride + 1
    assert transform.visual_history.shape == (2, N, encoder.cfg.token_dim)
    assert transform.steps.tolist() == [0, 0]
    assert torch.equal(transform.visual_history[:, 0], v) and torch.equal(transform.tactile_history[:, 0], h)
    reference = offline_features(encoder, {k: td[k][:, None] for k in FRAME_KEYS}, torch.zeros(2, dtype=torch.long))
    assert torch.equal(td["vt_feature"], reference[:, 0])


def test_partial_reset_keeps_other_env_history(encoder):
    transform = VTMuseTransform(encoder)
    env = TransformedEnv(SerialEnv(2, make_env), transform)
    before = env.rollout(5)  # the env stays where the rollout left it
    visual, tactile = transform.visual_history.clone(), transform.tactile_history.clone()
    last = before[:, -1]["next"].exclude("reward", "done", "terminated", "truncated")  # (2,) the current step
    with FrameEncodingCounter(encoder) as count:
        td = env.reset(last.clone().set("_reset", torch.tensor([[True], [False]])))
    assert (count.visual, count.tactile) == (1, 1), "only the env that resets encodes its frame"
    assert torch.equal(transform.visual_history[1], visual[1]) and torch.equal(transform.tactile_history[1], tactile[1])
    v, h = encoder.encode_frames(*(td[k][:1] for k in FRAME_KEYS))  # (1, D) each
    assert transform.steps.tolist() == [0, 5]
    assert torch.equal(transform.visual_history[0, 0], v[0]) and torch.equal(transform.tactile_history[0, 0], h[0])
    assert torch.equal(td["proprio"][1], last["proprio"][1]) and not torch.equal(td["proprio"][0], last["proprio"][0])
    # Stepping on: env 0's windows start at its new first frame, env 1's go on from its old episode.
    after = env.rollout(3, auto_reset=False, tensordict=td)
    close(env)
    task = torch.zeros(2, dtype=torch.long)
    new = offline_features(encoder, {k: torch.cat([td[k][:, None], after["next", k]], 1) for k in FRAME_KEYS}, task)
    old = offline_features(encoder, {k: torch.cat([recorded_frames(before)[k], after["next", k]], 1)
                                     for k in FRAME_KEYS}, task)
    # atol 1e-6, not bit-exact: env 0's reset frame was encoded in a batch of 1 (only that env reset), the
    # offline reference encodes it in a batch of 2, and CPU kernels round differently for other batch sizes.
    torch.testing.assert_close(after["next", "vt_feature"][0], new[0, 1:], rtol=0, atol=1e-6)
    assert torch.equal(after["next", "vt_feature"][1], old[1, -3:])


def test_a_clone_starts_fresh_and_leaves_the_original_alone(encoder):
    """TorchRL's evaluation pattern, ``TransformedEnv(eval_env, train_env.transform.clone())``: the clone of a
    transform that has run has no history, and stepping the eval env leaves the training env's features as
    they would be without it (against offline ``encode`` of the training env's frames)."""
    train_env = serial_env(encoder)
    before = train_env.rollout(4)  # the env stays where the rollout left it
    eval_env = TransformedEnv(SerialEnv(2, functools.partial(make_env, "PullOutKey")), train_env.transform.clone())
    assert eval_env.transform.visual_history is None and eval_env.transform.steps is None
    evaluated = eval_env.rollout(6)
    close(eval_env)
    torch.testing.assert_close(evaluated["next", "vt_feature"],
                               offline_features(encoder, recorded_frames(evaluated), torch.zeros(2, dtype=torch.long))[:, 1:],
                               rtol=0, atol=1e-6)
    current = before[:, -1]["next"].exclude("reward", "done", "terminated", "truncated")  # (2,)
    after = train_env.rollout(3, auto_reset=False, tensordict=current)
    close(train_env)
    frames = {k: torch.cat([recorded_frames(before)[k], after["next", k]], 1) for k in FRAME_KEYS}  # (2, 8, ...)
    reference = offline_features(encoder, frames, torch.zeros(2, dtype=torch.long))  # (2, 8, Z)
    assert train_env.transform.steps.tolist() == [7, 7]
    assert torch.equal(after["next", "vt_feature"], reference[:, -3:])


# --- the token cache -------------------------------------------------------------------------------------------


def test_each_frame_encoded_once_in_one_batch(encoder):
    env = serial_env(encoder)
    calls = []
    hook = encoder.visual.register_forward_hook(lambda m, a, out: calls.append(out.shape[0]))
    T = 10
    with FrameEncodingCounter(encoder) as count:
        env.rollout(T)
    hook.remove()
    close(env)
    assert (count.visual, count.tactile) == (2 * (T + 1), 2 * (T + 1)), "the reset frame + T frames, per env"
    assert calls == [2] * (T + 1), "one ViT call per step, both envs in its batch"


# --- the frozen encoder, construction, checkpoints ----------------------------------------------------------


def test_encoder_frozen_in_eval_mode(encoder):
    encoder.train()
    transform = VTMuseTransform(encoder.requires_grad_(True))
    assert not transform.encoder.training
    assert not any(p.requires_grad for p in transform.encoder.parameters())
    env = TransformedEnv(make_env(), transform)
    env.train()
    transform.train()
    assert transform.training and not transform.encoder.training
    td = env.rollout(2)
    assert not td["vt_feature"].requires_grad


def test_from_checkpoint(checkpoint):
    transform = VTMuseTransform.from_checkpoint(checkpoint, "InsertHole")
    assert int(transform.task_id) == TASKS.index("InsertHole")
    reference = load_encoder(checkpoint)
    assert_same_state(transform.encoder.state_dict(), reference.state_dict())
    with pytest.raises(ValueError, match=r"'Stack' is not in the task list .*expected one of \['LiftBottle'"):
        VTMuseTransform.from_checkpoint(checkpoint, "Stack")


def test_checkpoint_without_task_list(tmp_path):
    cfg = tiny_config()
    path = save_model(tmp_path / "bare", Stage2Model(cfg), cfg, stage=2)
    with pytest.raises(ValueError, match="stores no task list"):
        VTMuseTransform.from_checkpoint(path, "LiftBottle")


def test_bad_task_id_and_image_size(encoder):
    with pytest.raises(ValueError, match=r"task_id: expected values in \[0, num_tasks=4\)"):
        VTMuseTransform(encoder, task_id=4)
    with pytest.raises(ValueError, match=r"expected an int or a tensor of the env batch shape \(2,\), found shape \(3"):
        TransformedEnv(SerialEnv(2, make_env), VTMuseTransform(encoder, task_id=torch.tensor([0, 1, 2]))).reset()
    env = TransformedEnv(make_env(image_size=24), VTMuseTransform(encoder))
    with pytest.raises(ValueError, match=r"observation 'rgb': expected \(16, 16, 3\) uint8 .* found \(24, 24, 3\)"):
        env.observation_spec
    with pytest.raises(TypeError, match="expected a deployable encoder"):
        VTMuseTransform(torch.nn.Linear(2, 2))
