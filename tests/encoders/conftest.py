"""Tiny configs and random window batches for the encoder tests."""

import pytest
import torch

from encoders import VTMuseConfig

TINY = dict(image_size=16, tactile_size=(8, 8), tactile_image_size=16, patch_size=8, vit_dim=32, vit_depth=4,
            vit_heads=2, token_dim=32, num_heads=2, memory_depth=1, latent_depth=1, latent_dim=16,
            decoder_channels=8)


def tiny_config(**overrides) -> VTMuseConfig:
    return VTMuseConfig(**{**TINY, **overrides})


def make_batch(cfg: VTMuseConfig, batch_size: int = 4, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    L, S, (h, w) = cfg.window_length, cfg.image_size, cfg.tactile_size
    depth = torch.rand(batch_size, L, h, w, generator=g)
    return {
        "rgb": torch.randint(0, 256, (batch_size, L, S, S, 3), generator=g, dtype=torch.uint8),
        "tactile_left": torch.randint(0, 256, (batch_size, L, h, w, 3), generator=g, dtype=torch.uint8),
        "tactile_right": torch.randint(0, 256, (batch_size, L, h, w, 3), generator=g, dtype=torch.uint8),
        "tactile_depth_left": depth,
        "tactile_depth_right": depth.flip(-1),
        "delta_depth_left": depth[:, 1:] - depth[:, :-1],
        "delta_depth_right": (depth[:, 1:] - depth[:, :-1]).flip(-1),
        "task_id": torch.randint(0, cfg.num_tasks, (batch_size,), generator=g),
        "proprio": torch.randn(batch_size, L, 15, generator=g),
    }


def assert_same_state(found: dict, expected: dict) -> None:
    """Two state dicts hold the same names and, name by name, equal tensors (bit for bit)."""
    assert list(found) == list(expected), (sorted(set(expected) - set(found)), sorted(set(found) - set(expected)))
    for name, tensor in expected.items():
        assert found[name].dtype == tensor.dtype and torch.equal(found[name], tensor), name


@pytest.fixture
def cfg() -> VTMuseConfig:
    return tiny_config()


@pytest.fixture(autouse=True)
def _seed_and_one_thread():
    """Tiny tensors gain nothing from intra-op threads, and on a shared 2-core machine the threads'
    spin-waits make each op up to 100x slower when another process holds a core."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    yield
    torch.set_num_threads(threads)
