"""Windows for the encoder and action chunks for ACT, checked against direct indexing."""

import numpy as np
import pytest
import torch

from vtrl.data import ChunkLoader, WindowLoader, build_dataset, open_dataset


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
    with pytest.raises(ValueError, match="no rows"):
        WindowLoader(ds, torch.zeros(0, dtype=torch.int64), 3, 1, 4)
