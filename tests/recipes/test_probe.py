"""recipes/probe.py end to end on a tiny setting: the replays and their seeds are recorded, every given feature is
probed into its own file, and the table is the files' numbers."""

import json

import numpy as np
import pytest
import torch

import envs
from encoders import Stage1Model, Stage2Model, save_model
from recipes import probe
from vtrl.data.counterfactual import sample_hidden
from vtrl.training.cli import parse_args

from ..encoders.conftest import tiny_config as tiny_encoder_config
from ..policies.tiny_act import tiny_policy


@pytest.mark.slow
# LiftBottle: two hidden variables; InsertTube: its tube is held from reset, so no step comes before contact
@pytest.mark.parametrize("task", ["LiftBottle", "InsertTube"])
def test_the_recipe_probes_every_given_feature_on_held_out_replays(tmp_path, task):
    cfg = tiny_encoder_config()
    torch.manual_seed(0)
    encoder = save_model(tmp_path / "encoder", Stage2Model(cfg), cfg, stage=2, tasks=[task])
    stage1_cfg = tiny_encoder_config(stage1_only=True)
    stage1 = save_model(tmp_path / "stage1", Stage1Model(stage1_cfg), stage1_cfg, stage=1, tasks=[task])
    tiny_policy("act-visuotactile").save_pretrained(tmp_path / "policy")
    out = tmp_path / "probe"
    args = parse_args(probe.Args, ["--task", task, "--encoder", str(encoder), "--policy", str(tmp_path / "policy"),
                                   "--out", str(out), "--episodes", "3", "--replays", "2", "--heldout", "1",
                                   "--seed", "5", "--image-size", "16", "--tactile-shape", "8", "8", "--bins", "0", "10",
                                   "--ablation-encoders", "stage1-only", str(stage1)])
    assert probe.main(args) == out / "probes.md"

    episodes = json.loads((out / "episodes.json").read_text())
    assert episodes["settings"]["seed"] == 5 and episodes["settings"]["encoder"] == str(encoder)
    assert [(e["sequence"], e["seed"], e["replay"]) for e in episodes["episodes"]] == [
        (i, 5 + i, j) for i in range(3) for j in range(2)]
    space = envs.make_env(task).unwrapped.hidden_space
    for i in range(3):  # each sequence's draws, seeded with seed + i
        assert [e["hidden"] for e in episodes["episodes"][2 * i:2 * i + 2]] == sample_hidden(space, 2, 5 + i)

    held = task == "InsertTube"  # the tube is in the gel from reset: every replay touches at step 0
    assert all(e["first_contact"] == 0 for e in episodes["episodes"]) == held
    assert episodes["settings"]["ablation_encoders"] == {"stage1-only": str(stage1)}
    names = ["camera", "proprio", "tactile", "vt_muse", "vt_muse-stage1-only", "act_tactile_tokens"]
    assert sorted(p.stem for p in (out / "probes").glob("*.json")) == sorted(names)
    summary = json.loads((out / "probes.json").read_text())["tasks"][task]
    report = (out / "probes.md").read_text()
    for name in names:
        record = json.loads((out / "probes" / f"{name}.json").read_text())
        assert record["test_sequences"] == [2] and record["bins"] == ["before contact", "0-9", "10+"]
        assert set(record["hidden"]) == set(space.spaces) == ({"socket_dx"} if held else {"com_offset", "mass"})
        for variable, probed in record["hidden"].items():
            assert probed["bins"] and ("before contact" in probed["bins"]) != held, (name, variable)
            cells = summary["hidden"][variable]["features"][name]["bins"]
            for label, b in probed["bins"].items():
                assert {e["episode"] for e in b["episodes"]} <= {4, 5}  # sequence 2's replays only
                assert cells[label]["rate"] == pytest.approx(np.mean([e["score"] for e in b["episodes"]]))
        row = next(line for line in report.splitlines() if line.startswith(f"| {name} ({record['dim']}) |"))
        assert (row.split(" | ")[1] == "–") == held  # an empty bin is a dash, not a number
    assert (out / f"probes_{task}.png").stat().st_size > 0


def test_too_few_training_sequences_are_refused():
    with pytest.raises(ValueError, match="heldout must leave >= 2 training sequences"):
        probe.Args(task="LiftBottle", out="x", episodes=3, heldout=2)
