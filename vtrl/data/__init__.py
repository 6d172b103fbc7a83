"""Demonstration datasets: collection, storage, import and sampling."""

from vtrl.data.collect import CollectConfig, collect
from vtrl.data.dataset import Dataset, DatasetError, build_dataset, open_dataset
from vtrl.data.episode_file import EpisodeFileError, read_episode, write_episode
from vtrl.data.samplers import ChunkLoader, WindowLoader

__all__ = [
    "ChunkLoader", "CollectConfig", "Dataset", "DatasetError", "EpisodeFileError", "WindowLoader",
    "build_dataset", "collect", "open_dataset", "read_episode", "write_episode",
]
