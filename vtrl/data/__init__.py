"""Demonstration datasets: collection, storage, import and sampling.

Names are imported on first use (PEP 562), so that collection's worker processes, which re-import
the recipe that started them, load only ``envs`` and NumPy and not torch (its import cost: ``BENCHMARKS.md``, "Data layer").
"""

import importlib

_EXPORTS = {
    "CollectConfig": "vtrl.data.collection",
    "collect": "vtrl.data.collection",
    "Dataset": "vtrl.data.dataset",
    "DatasetError": "vtrl.data.dataset",
    "build_dataset": "vtrl.data.dataset",
    "open_dataset": "vtrl.data.dataset",
    "EpisodeFileError": "vtrl.data.episode_file",
    "read_episode": "vtrl.data.episode_file",
    "write_episode": "vtrl.data.episode_file",
    "ChunkLoader": "vtrl.data.samplers",
    "WindowLoader": "vtrl.data.samplers",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'vtrl.data' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
