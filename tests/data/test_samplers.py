"""Windows for the encoder and action chunks for ACT, checked against direct indexing."""

import numpy as np
import pytest
import torch

from vtrl.data import ChunkLoader, DatasetError, WindowLoader, build_dataset, open_dataset, write_episode
from vtrl.data.samplers import window_rows

from .conftest import make_steps


@pytest.fixture
def ds(tmp_path, episode_files):
    return open_dataset(build_dataset(episode_files[0], tmp_path / "ds", ["A", "B"]))


def expected_window(ds, t, L, s):
    start = int(ds.episode_start[t])
    return [max(t - (L - 1 - i) * s, start) for i in range(L)]


def test_window_edges_pad_with_the_first_frame(ds):
    loader = WindowLoader(ds, ds.rows(), window=3, stride=2, batch_size=1)
    idx = loader.sampler.window_indices(torch.tensor([5, 6, 7, 10, 0, 4]))
    # Episode 1 starts at row 5: t=5 and t=6 (< (L-1)*s into the episode) repeat row 5.
    assert idx.tolist() == [[5, 5, 5], [5, 5, 6], [5, 5, 7], [8, 8, 10], [0, 0, 0], [0, 2, 4]]
    for t in range(len(ds)):
        assert loader.sampler.window_indices(torch.tensor([t]))[0].tolist() == expected_window(ds, t, 3, 2)


def test_window_batches_hold_the_rows_and_depth_changes(ds):
    loader = WindowLoader(ds, ds.rows(), window=4, stride=1, batch_size=16, seed=3)
    batch = next(loader)
    assert batch.batch_size == torch.Size([16])
    assert batch["rgb"].shape == (16, 4, 8, 8, 3) and batch["delta_depth_left"].shape == (16, 3, 4, 4)
    for b in range(16):
        rows = batch["index"][b]
        t = int(rows[-1])
        assert rows.tolist() == expected_window(ds, t, 4, 1)
        np.testing.assert_array_equal(batch["rgb"][b].numpy(), ds.td["rgb"][rows].numpy())
        depth = ds.td["tactile_depth_right"][rows]
        torch.testing.assert_close(batch["delta_depth_right"][b], depth[1:] - depth[:-1])
        assert int(batch["task_id"][b]) == int(ds.td["task_id"][t])
        assert (ds.td["episode"][rows] == ds.td["episode"][t]).all()  # never crosses episodes


def test_padded_slots_have_zero_depth_change(ds):
    loader = WindowLoader(ds, torch.tensor([5]), window=3, stride=2, batch_size=2)
    batch = next(loader)
    assert (batch["delta_depth_left"] == 0).all()


def test_chunks_mask_the_steps_past_the_episode_end(ds):
    loader = ChunkLoader(ds, ds.rows(), chunk=4, batch_size=1)
    rows, pad = loader.chunk_indices(torch.tensor([2, 4, 5, 9, 19]))
    # Episodes (lengths 5, 3, 4, 6, 2) span rows 0-4, 5-7, 8-11, 12-17, 18-19.
    assert rows.tolist() == [[2, 3, 4, 4], [4, 4, 4, 4], [5, 6, 7, 7], [9, 10, 11, 11], [19, 19, 19, 19]]
    assert pad.tolist() == [[0, 0, 0, 1], [0, 1, 1, 1], [0, 0, 0, 1], [0, 0, 0, 1], [0, 1, 1, 1]]


def test_chunk_batches(ds):
    loader = ChunkLoader(ds, ds.rows("A", "bc"), chunk=3, batch_size=8, seed=1)
    batch = next(loader)
    assert batch["action"].shape == (8, 3, 7) and batch["action_is_pad"].shape == (8, 3)
    assert batch["rgb"].shape == (8, 8, 8, 3)
    for b in range(8):
        t = int(batch["index"][b])
        assert t in ds.rows("A", "bc").tolist()
        np.testing.assert_array_equal(batch["rgb"][b].numpy(), ds.td["rgb"][t].numpy())
        end = int(ds.episode_end[t])
        for k in range(3):
            src = min(t + k, end)
            torch.testing.assert_close(batch["action"][b, k], ds.td["action"][src])
            assert bool(batch["action_is_pad"][b, k]) == (t + k > end)


def test_sampling_is_reproducible_and_resumable(ds):
    a = WindowLoader(ds, ds.rows(), 3, 1, 8, seed=5)
    b = WindowLoader(ds, ds.rows(), 3, 1, 8, seed=5)
    assert torch.equal(next(a)["index"], next(b)["index"])
    state = a.sampler.state_dict()
    first = next(a)["index"]
    a.sampler.load_state_dict(state)
    assert torch.equal(next(a)["index"], first)


def test_empty_selection_is_refused(ds):
    with pytest.raises(ValueError, match="^no rows to sample from: the chosen task/split holds no episodes$"):
        WindowLoader(ds, torch.zeros(0, dtype=torch.int64), 3, 1, 4)


@pytest.mark.parametrize("window, stride", [(0, 1), (3, 0), (-1, -1)])
def test_windows_need_a_slot_and_a_stride(ds, window, stride):
    with pytest.raises(ValueError, match=f"window and stride must be >= 1, got window={window}, stride={stride}"):
        WindowLoader(ds, ds.rows(), window=window, stride=stride, batch_size=2)


def test_a_one_slot_window_is_the_target_and_a_one_step_chunk_its_action(ds):
    """The smallest window and chunk are valid: the target row alone, its own action (never padding)."""
    windows = WindowLoader(ds, ds.rows(), window=1, stride=1, batch_size=4, seed=2)
    batch = next(windows)
    assert batch["index"].shape == (4, 1) and batch["delta_depth_left"].shape == (4, 0, 4, 4)
    np.testing.assert_array_equal(batch["rgb"][:, 0].numpy(), ds.td["rgb"][batch["index"][:, 0]].numpy())
    chunks = ChunkLoader(ds, ds.rows(), chunk=1, batch_size=4, seed=2)
    batch = next(chunks)
    torch.testing.assert_close(batch["action"][:, 0], ds.td["action"][batch["index"]])
    assert not batch["action_is_pad"].any()
    with pytest.raises(ValueError, match="chunk must be >= 1, got 0"):
        ChunkLoader(ds, ds.rows(), chunk=0, batch_size=4)


def test_targets_are_drawn_uniformly_from_the_chosen_rows_by_the_seed(ds):
    """Only the chosen rows, each about equally often; another seed, another draw."""
    rows = ds.rows("B")  # rows 12-19
    draws = [WindowLoader(ds, rows, 2, 1, 4000, seed=s).sampler.draw(4000) for s in (0, 1)]
    counts = torch.bincount(draws[0], minlength=len(ds))
    assert set(draws[0].tolist()) == set(rows.tolist())
    assert counts[rows].min() > 400 and counts[rows].max() < 600  # 500 expected each
    assert not torch.equal(draws[0], draws[1])
    chunks = [next(ChunkLoader(ds, rows, chunk=2, batch_size=64, seed=s))["index"] for s in (0, 1, 1)]
    assert not torch.equal(chunks[0], chunks[1]) and torch.equal(chunks[1], chunks[2])


def test_the_rows_may_come_in_any_integer_dtype(ds):
    """Rows given as uint8 (which torch would read as a mask if used to index) pick the same windows and chunks."""
    rows = ds.rows("A")
    for loader, kw in ((WindowLoader, {"window": 3, "stride": 2}), (ChunkLoader, {"chunk": 3})):
        want = next(loader(ds, rows, batch_size=8, seed=4, **kw))
        got = next(loader(ds, rows.to(torch.uint8), batch_size=8, seed=4, **kw))
        assert set(got.keys()) == set(want.keys()) and (got == want).all()


def test_loaders_read_the_keys_asked_for_and_name_a_missing_one(tmp_path):
    """A dataset without depth maps: ACT reading only the camera and proprioception gets batches of those keys;
    ACT asking for depth, or the encoder's windows (which need it), name it and who needs it."""
    files = []
    for i in range(2):
        steps = {k: v for k, v in make_steps(3, seed=i).items() if "depth" not in k}
        files.append(write_episode(tmp_path / f"e{i}.npz", steps, "A", i))
    ds = open_dataset(build_dataset(files, tmp_path / "ds", ["A"]))
    batch = next(ChunkLoader(ds, ds.rows(), chunk=2, batch_size=3, keys=("rgb", "proprio", "task_id")))
    assert set(batch.keys()) == {"rgb", "proprio", "task_id", "action", "action_is_pad", "index"}
    with pytest.raises(DatasetError, match=r"ACT's observations needs the features \['tactile_depth_left', "
                                           r"'tactile_depth_right'\]"):
        ChunkLoader(ds, ds.rows(), chunk=2, batch_size=3)
    with pytest.raises(DatasetError, match=r"the encoder's windows needs the features \['tactile_depth_left', "):
        WindowLoader(ds, ds.rows(), window=2, stride=1, batch_size=2)


def test_the_window_rule_runs_on_its_inputs_device():
    """The online transform applies the rule to tensors on the policy's device; the meta device stands in for a
    GPU here: no tensor of the rule's own may land on the CPU."""
    targets, first = torch.tensor([5, 6, 7]), torch.tensor([5, 5, 5])
    rows = window_rows(targets.to("meta"), first.to("meta"), 3, 2)
    assert rows.device.type == "meta" and rows.shape == (3, 3)
    assert window_rows(targets, first, 3, 2).tolist() == [[5, 5, 5], [5, 5, 6], [5, 5, 7]]
