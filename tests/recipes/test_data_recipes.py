"""The collection and import recipes, run as subprocesses with tiny budgets."""

import subprocess
import sys
from pathlib import Path

from vtrl.data import open_dataset, write_episode

from ..data.conftest import make_steps

ROOT = Path(__file__).resolve().parents[2]


def run(*args):
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, check=True, capture_output=True, text=True, timeout=300)


def test_collect_recipe(tmp_path):
    out = tmp_path / "demos"
    result = run("recipes.collect", "--tasks", "InsertHDMI", "--episodes", "2", "--out", str(out), "--image-size", "32",
                 "--bc-per-task", "1", "--heldout-per-task", "0")
    ds = open_dataset(out, verify="full")
    assert ds.meta["n_episodes"] == 2 and ds.td["rgb"].shape[1:] == (32, 32, 3)
    assert ds.meta["collect"]["image_size"] == 32 and str(out) in result.stdout


def test_import_recipe(tmp_path):
    src = tmp_path / "rec"
    src.mkdir()
    for i in range(3):
        write_episode(src / f"{i}.npz", make_steps(4, seed=i), "PullOutKey", seed=-1)
    run("recipes.import_episodes", str(src), "--out", str(tmp_path / "ds"), "--bc-per-task", "2")
    ds = open_dataset(tmp_path / "ds")
    assert ds.tasks == ["PullOutKey"] and [e.episode for e in ds.episodes(split="bc")] == [0, 1]


def test_export_and_import_lerobot_recipes(tmp_path, capsys):
    """The README's two commands, through the recipes' command lines (in this process: one torch import):
    a dataset out to LeRobot v3.0 and back."""
    from recipes import export, import_episodes
    from vtrl.training.cli import parse_args

    src = tmp_path / "rec"
    src.mkdir()
    for i in range(2):
        write_episode(src / f"{i}.npz", make_steps(3, seed=i), "PullOutKey", seed=i)
    import_episodes.main(parse_args(import_episodes.Args, [str(src), "--out", str(tmp_path / "ds")]))
    export.main(parse_args(export.Args, ["--format", "lerobot", "--data", str(tmp_path / "ds"), "--out", str(tmp_path / "lr"),
                                         "--fps", "10", "--video.crf", "0"]))
    import_episodes.main(parse_args(import_episodes.Args, ["--format", "lerobot", str(tmp_path / "lr"), "--out",
                                                           str(tmp_path / "back"), "--keys", "observation.images.rgb", "rgb_top"]))
    back, ds = open_dataset(tmp_path / "back", verify="full"), open_dataset(tmp_path / "ds")
    assert "rgb_top" in capsys.readouterr().out and "rgb" not in back.features
    assert back.features["rgb_top"]["shape"] == [8, 8, 3] and [e.seed for e in back.episodes()] == [0, 1]
    for key in ("action", "proprio", "tactile_shear_left", "success"):
        assert (back.td[key] == ds.td[key]).all(), key
