"""Episode files and datasets: exact round trips, atomic publishing, refusal of damaged data, splits."""

import datetime
import hashlib
import json
import os
import re
import shutil

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from encoders.atomic import unfinished
from vtrl.data import DatasetError, EpisodeFileError, build_dataset, open_dataset, read_episode, write_episode

from .conftest import make_steps


def build(tmp_path, files, **kw):
    return build_dataset(files, tmp_path / "ds", ["A", "B"], meta={"note": "test"}, **kw)


def test_episode_file_round_trip(tmp_path):
    steps = make_steps(4, seed=0)
    path = write_episode(tmp_path / "e.npz", steps, "A", 7, hidden={"com_offset": -0.0125, "mass": 1.25})
    back, task, seed, hidden = read_episode(path)
    assert task == "A" and seed == 7
    assert hidden == {"com_offset": -0.0125, "mass": 1.25}
    assert read_episode(write_episode(tmp_path / "f.npz", steps, "A", 8))[3] == {}
    for k, v in steps.items():
        np.testing.assert_array_equal(back[k], v)
    assert not list(tmp_path.glob(".*partial"))


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda s: s.pop("action"), "missing keys"),
        (lambda s: s.__setitem__("wrist", s["rgb"]), "'wrist' is not a feature"),
        (lambda s: s.__setitem__("rgb", s["rgb"].astype(np.float32)), "rgb must be uint8"),
        (lambda s: s.__setitem__("action", s["action"][:, 0].copy()), r"action must have shape \(T, \*\)"),
        (lambda s: s.__setitem__("rgb_wrist", s["tactile_depth_left"]), "rgb_wrist must be uint8"),
        (lambda s: s.__setitem__("proprio", s["proprio"][:3].copy()), "same number of steps"),
        (lambda s: s["tactile_depth_left"].__setitem__((0, 0, 0), np.nan), "NaN"),
        (lambda s: s["tactile_shear_right"].__setitem__((0, 0, 0, 1), np.inf), "tactile_shear_right holds NaN"),
    ],
)
def test_bad_episodes_are_refused(tmp_path, damage, message):
    steps = make_steps(4, seed=0)
    damage(steps)
    with pytest.raises(EpisodeFileError, match=message):
        write_episode(tmp_path / "e.npz", steps, "A", 0)


def test_unreadable_episode_file_is_refused(tmp_path):
    path = write_episode(tmp_path / "e.npz", make_steps(3, 0), "A", 0)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(EpisodeFileError, match="not a readable episode file"):
        read_episode(path)


def test_a_pickled_array_in_a_later_episode_is_refused_naming_the_file(tmp_path):
    """The dataset's first pass reads only each file's action length: a pickled (object) ``action`` there gets
    the episode-file error that names the file and the fix, not NumPy's bare one, and nothing is published."""
    good = write_episode(tmp_path / "a.npz", make_steps(3, 0), "A", 0)
    steps = make_steps(2, 1)
    bad = tmp_path / "b.npz"
    np.savez(bad, **{**steps, "action": np.array([list(row) for row in steps["action"]], dtype=object)},
             task="A", seed=1)
    with pytest.raises(EpisodeFileError, match=rf"{bad}: not a readable episode file.*object arrays are refused"):
        build_dataset([good, bad], tmp_path / "ds", ["A"], bc_per_task=1, heldout_per_task=0)
    assert not (tmp_path / "ds").exists()


def test_dataset_round_trip_is_exact(tmp_path, episode_files):
    files, steps = episode_files
    ds = open_dataset(build(tmp_path, files), verify="full")
    assert len(ds) == sum(len(s["action"]) for s in steps) == ds.meta["n_rows"]
    start = 0
    for i, s in enumerate(steps):
        n = len(s["action"])
        rows = slice(start, start + n)
        for key, value in s.items():
            np.testing.assert_array_equal(ds.td[key][rows].numpy(), value, err_msg=key)
        assert (ds.td["episode"][rows] == i).all() and (ds.td["step"][rows] == torch.arange(n)).all()
        assert ds.td["is_first"][rows].tolist() == [True] + [False] * (n - 1)
        assert ds.td["is_last"][rows].tolist() == [False] * (n - 1) + [True]
        assert (ds.td["task_id"][rows] == ("AAABB"[i] == "B")).all()
        start += n
    assert ds.meta["note"] == "test" and ds.meta["episodes"][1]["success"] is False


def test_the_episode_table_holds_each_file_s_task_seed_rows_success_and_hidden_values(tmp_path):
    files = [write_episode(tmp_path / "a.npz", make_steps(3, seed=0), "B", 42, hidden={"mass": 1.5}),
             write_episode(tmp_path / "b.npz", make_steps(2, seed=1), "A", 7)]
    before = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0)
    ds = open_dataset(build(tmp_path, files))
    assert sorted((e.__dict__ for e in ds.episodes()), key=lambda e: e["episode"]) == [
        {"episode": 0, "task": "B", "seed": 42, "start": 0, "length": 3, "success": True, "hidden": {"mass": 1.5}},
        {"episode": 1, "task": "A", "seed": 7, "start": 3, "length": 2, "success": True, "hidden": {}}]
    created = datetime.datetime.strptime(ds.meta["created"], "%Y-%m-%dT%H:%M:%S%z")  # when it was built
    assert before <= created <= datetime.datetime.now(datetime.timezone.utc)


def test_publishing_is_atomic_and_refuses_to_overwrite(tmp_path, episode_files):
    files, _ = episode_files
    out = build(tmp_path, files)
    assert not unfinished(out)
    with pytest.raises(DatasetError, match="exists already"):
        build(tmp_path, files)
    with pytest.raises(DatasetError, match="^no episodes to write: collect or convert at least one episode$"):
        build_dataset([], tmp_path / "ds3", ["A"])
    broken = [files[0], tmp_path / "missing.npz"]
    with pytest.raises(EpisodeFileError, match="missing.npz.*No such file"):
        build_dataset(broken, tmp_path / "ds2", ["A", "B"])
    assert not (tmp_path / "ds2").exists()  # nothing visible under the final name
    assert out.is_dir()


def test_an_unfinished_dataset_is_named_as_such(tmp_path):
    """The refusal names the unfinished folder a killed build left (and says nothing of one where there is none;
    the test's own folder name holds "unfinished", so the match is on the folder's name)."""
    with pytest.raises(DatasetError, match=r"no dataset at \S+ds$"):
        open_dataset(tmp_path / "ds")
    (tmp_path / ".ds.tmp-123").mkdir()  # what a killed build leaves
    with pytest.raises(DatasetError, match=r"\(\.ds\.tmp-123 exists: an unfinished collection"):
        open_dataset(tmp_path / "ds")


def _damage_truncate(out):
    f = out / "td" / "rgb.memmap"
    f.write_bytes(f.read_bytes()[:-10])


def _damage_meta_json(out):
    (out / "meta.json").write_text("{not json")


def _damage_rows(out):
    meta = json.loads((out / "meta.json").read_text())
    meta["n_rows"] += 1
    (out / "meta.json").write_text(json.dumps(meta))


def _damage_missing_key(out):
    (out / "td" / "proprio.memmap").unlink()


def _damage_episode_table(out):
    meta = json.loads((out / "meta.json").read_text())
    meta["episodes"][0]["length"] += 1
    meta["episodes"][1]["start"] += 1
    meta["episodes"][1]["length"] -= 1
    (out / "meta.json").write_text(json.dumps(meta))


def _damage_task(out):
    meta = json.loads((out / "meta.json").read_text())
    meta["episodes"][0]["task"] = "B"
    (out / "meta.json").write_text(json.dumps(meta))


def _edit_meta(out, edit):
    meta = json.loads((out / "meta.json").read_text())
    edit(meta)
    (out / "meta.json").write_text(json.dumps(meta))


def _damage_column(out, key, row, value):
    """Overwrite one row of a memmap file in place (sizes intact: only the quick structural checks can see it)."""
    meta = json.loads((out / "meta.json").read_text())
    column = np.memmap(out / "td" / f"{key}.memmap", dtype=meta["features"][key]["dtype"], mode="r+")
    column[row] = value
    column.flush()


def _damage_no_meta(out):
    (out / "meta.json").unlink()


def _damage_episode_count(out):
    _edit_meta(out, lambda m: m.__setitem__("n_episodes", m["n_episodes"] + 1))


def _damage_first_start(out):  # every start moved by one row: contiguous, but not from row 0
    _edit_meta(out, lambda m: [e.__setitem__("start", e["start"] + 1) for e in m["episodes"]])


def _damage_empty_episode(out):  # a 0-step episode appended: the starts and the row count still agree
    def edit(m):
        m["episodes"].append({**m["episodes"][-1], "episode": 5, "start": m["n_rows"], "length": 0})
        m["n_episodes"] += 1
    _edit_meta(out, edit)


def _damage_last_length(out):  # only the sum of the lengths disagrees with n_rows
    _edit_meta(out, lambda m: m["episodes"][-1].__setitem__("length", m["episodes"][-1]["length"] - 1))


def _damage_extra_first(out):  # every episode's first row marked, and one more
    _damage_column(out, "is_first", 1, True)


def _damage_task_id(out):  # a task index past the task list (2 of ["A", "B"])
    _damage_column(out, "task_id", 0, 2)


def _damage_index_keys(out):  # a bookkeeping key dropped from the declared features
    _edit_meta(out, lambda m: m["features"].pop("step"))


def _damage_dtype(out):
    _edit_meta(out, lambda m: m["features"]["rgb"].__setitem__("dtype", "uint9"))


def _damage_td_index(out):  # tensordict's own index of the memmap files
    (out / "td" / "meta.json").write_text("{not json")


def _damage_td_key(out):  # the file is there, tensordict's index no longer lists it
    index = json.loads((out / "td" / "meta.json").read_text())
    index.pop("proprio")
    (out / "td" / "meta.json").write_text(json.dumps(index))


def _damage_td_shape(out):  # tensordict's index gives proprio another shape of the same size
    index = json.loads((out / "td" / "meta.json").read_text())
    index["proprio"]["shape"] = [20, 11, 2]
    (out / "td" / "meta.json").write_text(json.dumps(index))


def _damage_pickle(out):
    """A non-tensor entry that tensordict can only store by pickling: the project loads no pickle."""
    td = TensorDict.load_memmap(out / "td").clone()
    td.set_non_tensor("note", {"a", "b"})
    shutil.rmtree(out / "td")
    td.memmap_(out / "td")


@pytest.mark.parametrize(
    "damage, message",
    [
        (_damage_truncate, "truncated"),
        (_damage_meta_json, "not valid JSON"),
        (_damage_rows, "bytes"),
        (_damage_missing_key, "proprio.memmap is missing"),
        (_damage_episode_table, "row 5 belongs to episode 1, the episode table says 0"),
        (_damage_task, "task_id"),
        (_damage_no_meta, "meta.json is missing"),
        (_damage_episode_count, "lists 5 episodes but says n_episodes=6"),
        (_damage_first_start, "does not tile the 20 rows"),
        (_damage_empty_episode, "does not tile the 20 rows"),
        (_damage_last_length, "does not tile the 20 rows"),
        (_damage_extra_first, "is_first does not mark exactly"),
        (_damage_task_id, "task_id of the rows disagrees"),
        (_damage_index_keys, r"the keys \['step'\] are missing from 'features'"),
        (_damage_dtype, "feature 'rgb' has dtype 'uint9', not a torch dtype"),
        (_damage_td_index, "td cannot be loaded as a memory-mapped TensorDict"),
        (_damage_td_key, "td has no 'proprio'"),
        (_damage_td_shape, r"proprio is \(20, 11, 2\) torch.float32, expected \(20, 22\) torch.float32"),
        (_damage_pickle, "td cannot be loaded as a memory-mapped TensorDict: .*pickle"),
    ],
)
def test_damaged_datasets_are_refused(tmp_path, episode_files, damage, message):
    out = build(tmp_path, episode_files[0])
    damage(out)
    with pytest.raises(DatasetError, match=message) as refused:
        open_dataset(out)
    assert str(out) in str(refused.value)  # it names the dataset


def test_full_verification_catches_flipped_bytes(tmp_path, episode_files):
    out = build(tmp_path, episode_files[0])
    f = out / "td" / "action.memmap"
    data = bytearray(f.read_bytes())
    data[5] ^= 0xFF
    f.write_bytes(bytes(data))
    open_dataset(out)  # sizes and structure are intact
    recorded = json.loads((out / "meta.json").read_text())["checksums"]["action"]
    found = hashlib.sha256(bytes(data)).hexdigest()  # the message names both digests, so they can be compared
    with pytest.raises(DatasetError, match=f"action.memmap does not match its checksum in meta.json .sha256 expected "
                                           f"{recorded[:16]}\\.\\.\\., found {found[:16]}\\.\\.\\.\\)"):
        open_dataset(out, verify="full")


def test_splits(tmp_path, episode_files):
    ds = open_dataset(build(tmp_path, episode_files[0], bc_per_task=1, heldout_per_task=1))
    ids = lambda task, split: [e.episode for e in ds.episodes(task, split)]  # noqa: E731
    assert ids("A", "bc") == [0]  # the first successful episode
    assert ids("A", "heldout") == [2] and ids("A", "pretrain") == [1]  # the failure is kept for pretraining
    assert ids("B", "bc") == [3] and ids("B", "heldout") == [4] and ids("B", "pretrain") == []
    assert ids(None, "bc") == [0, 3]
    assert ds.rows("A", "bc").tolist() == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="split"):
        ds.episodes("A", "train")
    with pytest.raises(ValueError, match="not in this dataset"):
        ds.episodes("C")


def test_the_split_sizes_default_to_the_papers_fifty_demonstrations_and_ten_held_out(tmp_path, episode_files):
    """A build without split sizes (an import that leaves them out) records the documented defaults, which
    ``Dataset.episodes`` then applies."""
    assert open_dataset(build(tmp_path, episode_files[0])).meta["splits"] == {"bc_per_task": 50, "heldout_per_task": 10}


def test_the_suites_rows_are_the_documented_vocabulary(tmp_path, episode_files):
    ds = open_dataset(build(tmp_path, episode_files[0]))
    assert set(ds.features) == {
        "rgb", "tactile_left", "tactile_right", "tactile_depth_left", "tactile_depth_right",
        "tactile_shear_left", "tactile_shear_right", "proprio",
        "action", "success", "task_id", "episode", "step", "is_first", "is_last",
    }
    assert ds.features["action"] == {"shape": [7], "dtype": "float32"} and ds.meta["format_version"] == 2


def test_features_are_read_from_the_data(tmp_path):
    """No depth or shear, a wrist camera and 9-D joint-space actions: the dataset declares what it holds
    (a consumer that needs a missing feature names it: ``tests/data/test_samplers.py``)."""
    files = []
    for i in range(2):
        steps = {k: v for k, v in make_steps(3, seed=i).items() if "depth" not in k and "shear" not in k}
        steps["rgb_wrist"] = steps["rgb"][:, ::2, ::2].copy()  # (T, 4, 4, 3)
        steps["action"] = np.random.default_rng(i).uniform(-1, 1, (3, 9)).astype(np.float32)
        files.append(write_episode(tmp_path / f"j{i}.npz", steps, "A", i))
    ds = open_dataset(build(tmp_path, files), verify="full")
    assert ds.features["action"]["shape"] == [9] and ds.features["rgb_wrist"]["shape"] == [4, 4, 3]
    assert "tactile_depth_left" not in ds.features and "tactile_depth_left" not in ds.td.keys()
    np.testing.assert_array_equal(ds.td["action"][3:].numpy(), read_episode(files[1])[0]["action"])


def test_episodes_with_different_features_shapes_or_an_unlisted_task_are_refused(tmp_path, episode_files):
    """Each refusal names the episode file and what differs from the first episode (or the task list)."""
    first = episode_files[0][0]
    steps = make_steps(3, seed=9)
    steps.pop("tactile_shear_left")
    odd = write_episode(tmp_path / "odd.npz", steps, "A", 9)
    features = sorted(make_steps(1, seed=0))
    with pytest.raises(DatasetError, match=re.escape(
            f"{odd}: has the features {sorted(steps)}, the first episode {features}; every episode of a dataset must "
            "have the same ones")):
        build(tmp_path, [first, odd])
    wide = write_episode(tmp_path / "wide.npz", make_steps(3, seed=9, image=6), "A", 9)
    with pytest.raises(DatasetError, match=re.escape(f"{wide}: rgb has shape (6, 6, 3) per step, the first episode "
                                                     "(8, 8, 3)")):
        build(tmp_path, [first, wide])
    other = write_episode(tmp_path / "other.npz", make_steps(3, seed=9), "C", 9)
    with pytest.raises(DatasetError, match=re.escape(f"{other}: task 'C' is not in the task list ['A', 'B']")):
        build(tmp_path, [first, other])
    assert not (tmp_path / "ds").exists()


def test_an_episode_file_holding_a_pickle_is_refused_unread(tmp_path, episode_files):
    """An object array (a pickle, which runs code when loaded) in a later episode file: refused, never unpickled."""
    ran = tmp_path / "the pickle ran"
    steps = make_steps(3, seed=9)
    steps["action"] = np.array([_Runs(ran)], dtype=object)
    evil = tmp_path / "evil.npz"
    np.savez(evil, **steps, task="A", seed=9)
    with pytest.raises(ValueError, match="allow_pickle=False"):
        build(tmp_path, [episode_files[0][0], evil])
    assert not ran.exists() and not (tmp_path / "ds").exists()


class _Runs:
    """Unpickled, makes the folder ``path``."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return os.mkdir, (self.path,)


def test_a_format_1_dataset_still_opens(tmp_path, episode_files):
    """Format 1 listed its (then fixed) features under "keys"."""
    out = build(tmp_path, episode_files[0])
    meta = json.loads((out / "meta.json").read_text())
    meta["format_version"], meta["keys"] = 1, meta.pop("features")
    (out / "meta.json").write_text(json.dumps(meta))
    ds = open_dataset(out, verify="full")
    assert ds.features["rgb"]["shape"] == [8, 8, 3] and len(ds) == 20
    meta["format_version"] = 0
    (out / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match=r"format_version 0, this vtrl reads \[1, 2\]: collect or import"):
        open_dataset(out)


def test_rows_are_the_rows_of_the_chosen_episodes(tmp_path, episode_files):
    """``rows(task, split)`` against the rows' own ``episode`` column: the rows of exactly the chosen episodes, in
    storage order, as int64 indices; an empty split gives an empty index (rows 12-17 of B's pretrain set are not
    all rows from 0)."""
    out = build(tmp_path, episode_files[0], bc_per_task=1, heldout_per_task=1)
    ds = open_dataset(out)
    assert ds.path == out
    column = ds.td["episode"].tolist()
    for task in (None, "A", "B"):
        for split in (None, "bc", "pretrain", "heldout"):
            chosen = {e.episode for e in ds.episodes(task, split)}
            rows = ds.rows(task, split)
            assert rows.dtype == torch.int64 and rows.tolist() == [r for r, ep in enumerate(column) if ep in chosen]
    assert ds.rows("B", "bc").tolist() == [12, 13, 14, 15, 16, 17]
    empty = ds.rows("B", "pretrain")
    assert empty.shape == (0,) and empty.dtype == torch.int64 and ds.td[empty].batch_size == torch.Size([0])


def test_a_missing_feature_is_named_with_what_the_dataset_has(tmp_path, episode_files):
    """The refusal says what is missing and what the dataset holds instead (its features, not the bookkeeping
    keys), so that the user can pick the right data."""
    ds = open_dataset(build(tmp_path, episode_files[0]))
    ds.require(["rgb", "action"], "a test")  # present: no error
    with pytest.raises(DatasetError, match=r"a test needs the features \['rgb_wrist'\]") as refused:
        ds.require(["rgb", "rgb_wrist"], "a test")
    have = sorted(set(ds.features) - {"task_id", "episode", "step", "is_first", "is_last"})
    assert f"it has {have})" in str(refused.value) and str(ds.path) in str(refused.value)


def test_each_row_knows_its_episode_bounds(tmp_path, episode_files):
    """``episode_start`` and ``episode_end`` (what windows and chunks clamp to) against the rows' own ``episode``
    column; a one-step episode is a valid episode (its first row is its last)."""
    files = [*episode_files[0], write_episode(tmp_path / "one.npz", make_steps(1, seed=7), "B", 7)]
    ds = open_dataset(build(tmp_path, files))
    column = ds.td["episode"].tolist()
    first = [column.index(ep) for ep in column]
    last = [len(column) - 1 - column[::-1].index(ep) for ep in column]
    assert ds.episode_start.tolist() == first and ds.episode_end.tolist() == last
    assert first[-1] == last[-1] == 20 and ds.meta["episodes"][-1]["length"] == 1


def test_verify_takes_quick_or_full(tmp_path, episode_files):
    out = build(tmp_path, episode_files[0])
    with pytest.raises(ValueError, match=r"'quick' or 'full'.*'fast'"):
        open_dataset(out, verify="fast")
