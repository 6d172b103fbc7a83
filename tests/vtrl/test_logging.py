"""The metric loggers behind ``--logger``: TorchRL's CSV and TensorBoard loggers write what was logged, W&B
without its package is a clear error, and SB3's logger forwards its scalars to them; ``episodes.csv``
(``EpisodeLog``) keeps, for a resumed run, only the rows of the frames its checkpoint holds."""

import csv
import importlib.util

import pytest
from stable_baselines3.common.logger import Logger as SB3Logger

from vtrl.training.logging import EpisodeLog, SB3LoggerOutput, make_logger

SCALARS = [("train/loss", 0.5, 2), ("train/loss", 0.25, 4), ("eval/success_rate", 0.75, 4)]


def read_csv(log_dir, exp_name) -> dict[str, list[tuple[int, float]]]:
    """``<log_dir>/<exp_name>/scalars/<key>.csv`` -> {key: [(step, value), ...]}."""
    root = log_dir / exp_name / "scalars"
    return {str(p.relative_to(root).with_suffix("")): [(int(s), float(v)) for s, v in
                                                       (row.split(",") for row in p.read_text().split())]
            for p in sorted(root.rglob("*.csv"))}


def read_tensorboard(log_dir, exp_name) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(log_dir / exp_name)).Reload()
    return {key: [(e.step, e.value) for e in events.Scalars(key)] for key in sorted(events.Tags()["scalars"])}


EXPECTED = {"eval/success_rate": [(4, 0.75)], "train/loss": [(2, 0.5), (4, 0.25)]}


@pytest.mark.parametrize("kind, read", [("csv", read_csv), ("tensorboard", read_tensorboard)])
def test_the_logger_writes_what_was_logged(tmp_path, kind, read):
    logger = make_logger(kind, tmp_path, "bc")
    for key, value, step in SCALARS:
        logger.log_scalar(key, value, step=step)
    logger.close()
    assert read(tmp_path, "bc") == EXPECTED


def test_sb3_scalars_reach_the_torchrl_logger(tmp_path):
    logger = SB3Logger(None, [SB3LoggerOutput(make_logger("csv", tmp_path, "sb3_ppo"))])
    logger.record("train/loss", 0.5)
    logger.record("rollout/ep_len_mean", 120)
    logger.record("train/note", "not a number")  # SB3 records text too; only numbers are scalars
    logger.dump(step=256)
    logger.record("train/loss", 0.25)
    logger.dump(step=512)
    logger.close()
    assert read_csv(tmp_path, "sb3_ppo") == {"rollout/ep_len_mean": [(256, 120.0)],
                                             "train/loss": [(256, 0.5), (512, 0.25)]}


def test_a_logger_without_its_package_says_how_to_install_it(tmp_path, monkeypatch):
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "wandb" else find_spec(name, *a))
    with pytest.raises(ImportError, match=r"--logger wandb needs the wandb package.*pip install -e '\.\[wandb\]'"):
        make_logger("wandb", tmp_path, "bc")
    with pytest.raises(ValueError, match="expected one of"):
        make_logger("mlflow", tmp_path, "bc")


def test_the_wandb_logger_writes_an_offline_run(tmp_path, monkeypatch):
    """wandb (an optional extra, not in CI) logs offline under <exp dir>/wandb/, for ``wandb sync`` later."""
    pytest.importorskip("wandb", reason="wandb is optional: pip install -e '.[wandb]'")
    monkeypatch.setenv("WANDB_SILENT", "true")
    logger = make_logger("wandb", tmp_path, "bc")
    for key, value, step in SCALARS:
        logger.log_scalar(key, value, step=step)
    logger.close()
    (run,) = (tmp_path / "wandb").glob("offline-run-*/run-*.wandb")  # one run, offline: nothing was uploaded
    data = run.read_bytes()  # protobuf records: the keys and the values' JSON are stored as text
    assert all(key.encode() in data for key in EXPECTED) and b"0.25" in data and b"0.75" in data


def test_episode_log_drops_the_rows_after_a_resumed_run_s_frames(tmp_path):
    path = tmp_path / "episodes.csv"
    log = EpisodeLog(path, ("frames", "success"))
    log.write([(100, 1), (200, 0)])
    log.write([(300, 1)])  # flushed: a kill after this loses nothing written
    assert list(csv.reader(path.open())) == [["frames", "success"], ["100", "1"], ["200", "0"], ["300", "1"]]
    log.close()
    log = EpisodeLog(path, ("frames", "success"), frames=200)  # resumed from the checkpoint at 200 frames
    log.write([(250, 0)])
    log.close()
    assert list(csv.reader(path.open())) == [["frames", "success"], ["100", "1"], ["200", "0"], ["250", "0"]]
    EpisodeLog(path, ("frames", "success")).close()  # a fresh run (no checkpoint) keeps the header only
    assert list(csv.reader(path.open())) == [["frames", "success"]]
