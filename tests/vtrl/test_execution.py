"""Closed-loop execution chosen at evaluation (``vtrl.policies.Execution``): ``n_action_steps`` and temporal
ensembling change the executed actions as documented, leave the checkpoint as it was, and bad values are refused
with what to pass."""

import hashlib

import pytest
import torch

from vtrl.bc import save_training_state
from vtrl.evaluation import evaluate, load_policy
from vtrl.policies import ACTPolicy, Execution
from vtrl.rl.residual import ResidualAgent, ResidualPolicy
from vtrl.run_info import RunInfo
from vtrl.training.cli import parse_args

from ..policies.tiny_act import CHUNK, observations, tiny_config, tiny_policy
from .dense_reward import dense, returns_vary

STEPS = 2 * CHUNK


def stream(config, steps: int = STEPS) -> list[dict]:
    """``steps`` distinct single observations, one per control step."""
    return [observations(config, batch=None, seed=t) for t in range(steps)]


def executed(policy: ACTPolicy, obs: list[dict]) -> torch.Tensor:
    policy.reset()
    return torch.stack([policy.select_action(o) for o in obs])  # (T, A)


def test_n_action_steps_decides_when_the_policy_replans():
    """n actions of each chunk, then a new chunk from the current observation: computed here from predict_chunk."""
    policy = tiny_policy("act-vision").eval()
    obs = stream(policy.config)
    chunks = [policy.predict_chunk(o) for o in obs]  # (K, A) planned at each step
    for n in (1, 2, CHUNK):
        expected = torch.stack([chunks[t - t % n][t % n] for t in range(STEPS)])
        assert torch.equal(executed(policy.with_execution(Execution(n_action_steps=n)), obs), expected), n
    assert policy.config.n_action_steps == CHUNK


def test_an_override_executes_as_a_policy_saved_with_that_setting():
    """The override against the policy's own chunk queue (or ensembler), built with that config and the same
    weights; and it differs from the saved execution."""
    saved = tiny_policy("act-vision").eval()
    obs = stream(saved.config)
    as_saved = executed(saved, obs)
    replanning, ensembling = {"n_action_steps": 1}, {"n_action_steps": 1, "temporal_ensembling": True}
    for execution, config in ((Execution(n_action_steps=1), replanning),
                              (Execution(temporal_ensembling=True), ensembling)):
        own = ACTPolicy(tiny_config("act-vision", **config))
        own.load_state_dict(saved.state_dict())
        override = tiny_policy("act-vision").eval().with_execution(execution)
        assert torch.equal(executed(override, obs), executed(own.eval(), obs)), execution
        assert not torch.allclose(executed(override, obs), as_saved), execution
    back = tiny_policy("act-vision").eval().with_execution(Execution(temporal_ensembling=True))
    back.with_execution(Execution(n_action_steps=CHUNK, temporal_ensembling=False))
    assert torch.equal(executed(back, obs), as_saved)


def _hashes(folder) -> dict:
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_evaluation_with_an_override_records_it_and_leaves_the_checkpoint_untouched(tmp_path):
    policy = tiny_policy("act-vision").eval()
    run = dense(RunInfo(stage="bc", seed=0, settings={}, task="PullOutKey", variant="act-vision"))
    folder = save_training_state(tmp_path / "checkpoint", policy, policy.make_optimizer(), run, {"step": 0})
    before = _hashes(folder)
    replanning = evaluate(folder, episodes=1, workers=1, execution=Execution(n_action_steps=1))
    assert _hashes(folder) == before  # every file's bytes and modification time
    assert replanning["execution"] == {"n_action_steps": 1, "temporal_ensembling": False}
    assert replanning["execution_override"] == {"n_action_steps": 1}
    as_saved = evaluate(folder, episodes=1, workers=1)
    assert as_saved["execution"] == {"n_action_steps": CHUNK, "temporal_ensembling": False}
    assert as_saved["execution_override"] is None
    assert returns_vary(as_saved) and replanning["episodes"] != as_saved["episodes"]  # other actions were executed
    assert load_policy(folder).config.n_action_steps == CHUNK


@pytest.mark.parametrize("execution, match", [
    (Execution(n_action_steps=0), r"n_action_steps: expected an integer in \[1, chunk_size = 5\].*found 0"),
    (Execution(n_action_steps=CHUNK + 1), r"in \[1, chunk_size = 5\].*found 6"),
    (Execution(n_action_steps=3, temporal_ensembling=True), r"needs n_action_steps = 1, found 3: pass"),
])
def test_bad_values_are_refused_with_what_to_pass(execution, match):
    policy = tiny_policy("act-vision")
    with pytest.raises(ValueError, match=match):
        policy.with_execution(execution)
    assert policy.config.n_action_steps == CHUNK and not policy.config.temporal_ensembling  # unchanged


def test_an_rl_tuned_policy_takes_n_action_steps_but_not_ensembling():
    base = tiny_policy("act-vt-muse")
    policy = ResidualPolicy(base, ResidualAgent.for_base(base))
    assert policy.with_execution(Execution(n_action_steps=2)).execution() == {"n_action_steps": 2,
                                                                              "temporal_ensembling": False}
    assert policy.env_transforms()[0].n_action_steps == 2  # the base's transform executes 2 actions per chunk
    with pytest.raises(ValueError, match="BaseActionTransform, which executes action chunks"):
        policy.with_execution(Execution(temporal_ensembling=True))


def test_the_evaluation_flags():
    from recipes import compare, evaluate as evaluate_recipe

    required = {evaluate_recipe.Args: ["--policy", "p", "--out", "o"],
                compare.Args: ["--root", "r", "--tasks", "LiftBottle", "--out", "o"]}
    for cls, argv in required.items():
        assert parse_args(cls, argv).execution() is None  # as each checkpoint saved it
        args = parse_args(cls, [*argv, "--n-action-steps", "1", "--temporal-ensembling", "True"])
        assert args.execution() == Execution(n_action_steps=1, temporal_ensembling=True)
