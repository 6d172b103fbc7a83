"""Demonstration datasets: collection, storage, import and sampling.

Names are imported on first use (PEP 562), so that collection's worker processes, which re-import
the recipe that started them, load only ``envs`` and NumPy and not torch (its import cost: ``BENCHMARKS.md``, "Data layer").
"""

from encoders.lazy import lazy_exports

__getattr__, __all__ = lazy_exports(__name__, {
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
})
