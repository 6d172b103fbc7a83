"""The main job's plan: which stages the encoder ablations add, what each trains on, and how the report names them
(built without running anything)."""

from pathlib import Path

import pytest

import envs
from envs.registry import BUILTIN_TASKS
from recipes import pipeline
from vtrl.training.cli import parse_args
from recipes.compare import methods


def _plan(tmp_path, ablations):
    args = pipeline.Args(out=str(tmp_path), tasks=["LiftBottle"], variants=["act-vision", "act-vt-muse"],
                         encoder_ablations=ablations, stage1_steps=3, stage2_steps=4)
    return {name: stage_args for name, _, stage_args in pipeline.plan(args)}


def test_without_ablations_the_plan_is_the_main_job(tmp_path):
    stages = _plan(tmp_path, [])
    assert list(stages) == ["collect", "stage1", "stage2", "bc-LiftBottle-act-vision", "bc-LiftBottle-act-vt-muse",
                            "probe-LiftBottle", "rl-LiftBottle", "sb3-LiftBottle", "compare"]
    assert stages["probe-LiftBottle"].encoder == str(tmp_path / "encoder" / "stage2")
    assert stages["probe-LiftBottle"].policy is None  # act-visuotactile not cloned: no tokens to probe
    assert stages["bc-LiftBottle-act-vt-muse"].encoder == str(tmp_path / "encoder" / "stage2")
    assert stages["bc-LiftBottle-act-vision"].encoder is None
    assert stages["sb3-LiftBottle"].encoder == str(tmp_path / "encoder" / "stage2")
    assert (stages["stage1"].ablation, stages["stage2"].ablation) == ("none", "none")


def test_each_ablation_pretrains_only_what_it_changes_and_is_cloned_on_its_own_encoder(tmp_path):
    stages = _plan(tmp_path, ["no-visual-reconstruction", "no-temporal-contrast", "stage1-only", "window-3"])
    enc = tmp_path / "encoder"
    # Stage II ablations start from the encoder's own Stage I.
    assert "stage1-no-visual-reconstruction" not in stages
    s2 = stages["stage2-no-visual-reconstruction"]
    assert (s2.stage, s2.ablation, s2.encoder, s2.steps) == (2, "no-visual-reconstruction", str(enc / "stage1"), 4)
    # A Stage I ablation trains its own Stage I, then its Stage II from that.
    s1 = stages["stage1-no-temporal-contrast"]
    assert (s1.stage, s1.ablation, s1.out, s1.steps) == (1, "no-temporal-contrast", str(enc / "no-temporal-contrast" / "stage1"), 3)
    assert stages["stage2-no-temporal-contrast"].encoder == s1.out
    # "Stage I only" deploys the encoder's own Stage I (saved again, not trained again): no Stage II.
    s1 = stages["stage1-stage1-only"]
    assert (s1.ablation, s1.encoder, s1.out) == ("stage1-only", str(enc / "stage1"), str(enc / "stage1-only" / "stage1"))
    assert "stage2-stage1-only" not in stages
    # The window ablation changes L in both stages.
    assert stages["stage1-window-3"].window_length == 3 and stages["stage2-window-3"].window_length == 3
    assert stages["stage1-window-3"].ablation == "none"
    # One act-vt-muse clone per ablation, on that ablation's deployed encoder.
    expected = {"no-visual-reconstruction": enc / "no-visual-reconstruction" / "stage2",
                "no-temporal-contrast": enc / "no-temporal-contrast" / "stage2",
                "stage1-only": enc / "stage1-only" / "stage1", "window-3": enc / "window-3" / "stage2"}
    for name, encoder in expected.items():
        bc = stages[f"bc-LiftBottle-act-vt-muse-{name}"]
        assert (bc.variant, bc.encoder, bc.out) == ("act-vt-muse", str(encoder), str(tmp_path / "LiftBottle" / "bc" / f"act-vt-muse-{name}"))
    # The probes read the job's own encoder as vt_muse, and each ablation's deployed encoder beside it.
    assert stages["probe-LiftBottle"].encoder == str(enc / "stage2")
    assert stages["probe-LiftBottle"].ablation_encoders == {name: str(e) for name, e in expected.items()}
    # Every pretraining stage writes its own folder, and the comparison is told about the ablations.
    outs = [a.out for n, a in stages.items() if n.startswith("stage")]
    assert len(outs) == len(set(outs)) == 2 + 1 + 2 + 1 + 2
    assert stages["compare"].ablations == ["no-visual-reconstruction", "no-temporal-contrast", "stage1-only", "window-3"]


@pytest.mark.parametrize("name", ["no-such-ablation", "window-1", "window-x", "none"])
def test_an_unknown_ablation_is_refused_with_the_names_it_takes(tmp_path, name):
    with pytest.raises(SystemExit, match=r"expected one of \['no-depth-prediction'.*or window-<L>"):
        _plan(tmp_path, [name])


def test_the_report_names_the_ablations_as_the_paper_and_gives_each_its_own_files():
    table = methods(["no-depth-prediction", "no-visual-reconstruction", "no-temporal-contrast", "stage1-only", "window-6"])
    assert {label: folder for label, (folder, _) in list(table.items())[5:]} == {
        "act-vt-muse w/o Tac (BC)": "bc/act-vt-muse-no-depth-prediction",
        "act-vt-muse w/o Vis (BC)": "bc/act-vt-muse-no-visual-reconstruction",
        "act-vt-muse w/o TempLoss (BC)": "bc/act-vt-muse-no-temporal-contrast",
        "act-vt-muse Stage I only (BC)": "bc/act-vt-muse-stage1-only",
        "act-vt-muse L = 6 (BC)": "bc/act-vt-muse-window-6",
    }
    stems = [stem for _, stem in table.values()]
    assert len(stems) == len(set(stems))
    # The fixed methods keep the result files earlier reports wrote.
    assert stems[:5] == ["act-vision", "act-visuotactile", "act-vt-muse", "act-vt-muse-tuned", "SB3"]
    assert Path(table["act-vt-muse + residual PPO"][0]) == Path("rl")


def test_the_paper_preset_runs_every_built_in_task_end_to_end_on_the_paper_presets(tmp_path):
    args = parse_args(pipeline.Args, ["--preset", "pipeline_paper", "--out", str(tmp_path)])
    assert args.tasks == list(BUILTIN_TASKS)  # a task added to the suite is added to the paper preset
    stages = {name: stage_args for name, _, stage_args in pipeline.plan(args)}
    per_task = ["bc-{}-act-vision", "bc-{}-act-visuotactile", "bc-{}-act-vt-muse", "probe-{}", "rl-{}", "sb3-{}"]
    assert list(stages) == ["collect", "stage1", "stage2", *(s.format(t) for t in args.tasks for s in per_task),
                            "compare"]
    assert stages["collect"].tasks == stages["compare"].tasks == args.tasks and stages["compare"].episodes == 100
    assert (stages["stage1"].steps, stages["stage2"].steps, stages["stage2"].preset) == (50000, 50000, "pretrain_paper")
    for task in args.tasks:
        bc, rl = stages[f"bc-{task}-act-vt-muse"], stages[f"rl-{task}"]
        assert (bc.task, bc.steps, bc.act_preset) == (task, 20000, "act_paper")
        assert (rl.task, rl.frames, rl.num_envs, rl.policy) == (task, 2_000_000, 16, bc.out)
        assert (stages[f"probe-{task}"].task, stages[f"sb3-{task}"].task) == (task, task)
        envs.make_env(task).close()  # the name resolves to a task that builds


def test_the_seed_reaches_every_training_stage_and_nothing_else(tmp_path):
    """``--seed`` seeds pretraining, BC, residual PPO and SB3; the demonstrations, the probes' sequences and the
    evaluation's conditions stay those of seed 0, so that runs of two seeds are paired."""
    base = {name: a for name, _, a in pipeline.plan(pipeline.Args(out=str(tmp_path), tasks=["LiftBottle"]))}
    seeded = {name: a for name, _, a in pipeline.plan(pipeline.Args(out=str(tmp_path), tasks=["LiftBottle"], seed=7))}
    trained = [n for n in seeded if n.startswith(("stage", "bc-", "rl-", "sb3-"))]
    assert len(trained) == 7  # two stages, three BC variants, RL and SB3
    for name in trained:
        assert (base[name].seed, seeded[name].seed) == (0, 7), name
    for name in set(seeded) - set(trained):
        assert seeded[name] == base[name], name  # collect, probe, compare: untouched


def test_policy_tasks_pretrain_on_every_task_and_run_policies_on_the_chosen_ones(tmp_path):
    args = pipeline.Args(out=str(tmp_path), tasks=["LiftBottle", "InsertHole", "PressToaster"],
                         policy_tasks=["PressToaster"], variants=["act-vision"])
    stages = {name: a for name, _, a in pipeline.plan(args)}
    assert stages["collect"].tasks == ["LiftBottle", "InsertHole", "PressToaster"]  # the encoder's data: all three
    assert list(stages) == ["collect", "stage1", "stage2", "bc-PressToaster-act-vision", "probe-PressToaster",
                            "rl-PressToaster", "sb3-PressToaster", "compare"]
    assert stages["compare"].tasks == ["PressToaster"]


@pytest.mark.parametrize("chosen", [["WipeBoard"], []])
def test_policy_tasks_outside_tasks_are_refused_naming_both(tmp_path, chosen):
    args = pipeline.Args(out=str(tmp_path), tasks=["LiftBottle"], policy_tasks=chosen)
    with pytest.raises(SystemExit, match=r"subset of tasks \['LiftBottle'\].*add the task to tasks"):
        pipeline.plan(args)


def test_the_study_preset_pretrains_on_every_task_and_studies_a_univtac_and_a_real_robot_task(tmp_path):
    args = parse_args(pipeline.Args, ["--preset", "pipeline_cpu_study", "--out", str(tmp_path)])
    assert args.tasks == list(BUILTIN_TASKS)  # multi-task pretraining on the whole suite, as the paper
    univtac, real_robot = ("LiftBottle", "PullOutKey", "InsertHole", "InsertHDMI"), ("InsertTube", "WipeBoard",
                                                                                     "PullOutDrawer", "PressToaster")
    assert any(t in univtac for t in args.policy_tasks) and any(t in real_robot for t in args.policy_tasks)
    stages = {name: a for name, _, a in pipeline.plan(args)}
    assert stages["collect"].tasks == list(BUILTIN_TASKS) and stages["compare"].tasks == args.policy_tasks
    # The paper's ablations: w/o Vis, w/o Tac, Stage I only, w/o TempLoss (Tables 3-4) and a window length (Table 5).
    labels = {pipeline.pretrain.study_ablation(name)[2] for name in args.encoder_ablations}
    assert {"w/o Vis", "w/o Tac", "Stage I only", "w/o TempLoss"} <= labels and any(l.startswith("L = ") for l in labels)
    for task in args.policy_tasks:
        clones = [n for n in stages if n.startswith(f"bc-{task}-")]
        assert len(clones) == 3 + len(args.encoder_ablations)  # the three variants and act-vt-muse per ablation
        assert {f"probe-{task}", f"rl-{task}", f"sb3-{task}"} <= set(stages)
    assert not any(n.startswith(f"bc-{t}-") for t in set(args.tasks) - set(args.policy_tasks) for n in stages)
