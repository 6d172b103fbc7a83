"""robomimic's HDF5 datasets (one file, every demonstration in it) into a vtrl dataset.

robomimic's layout (https://robomimic.github.io/docs/datasets/overview.html)::

    data/                           attrs: env_args (JSON, with "env_name"), total
    data/demo_0/                    attrs: num_samples
    data/demo_0/actions             (T, A) float
    data/demo_0/dones, rewards      (T,)
    data/demo_0/obs/<key>           (T, ...) per observation: images (T, H, W, 3) uint8, states (T, d)
    mask/                           named subsets of the demos (not read: vtrl splits by its own rule)

Demonstrations are read in their number's order. A key map names which arrays (an observation's key, or
``actions``, ``dones``, ``rewards``) become which vtrl feature (``vtrl.data.convert.map_keys``: several
states concatenated into ``proprio``). ``success`` comes from ``dones`` by default: robomimic's demos are
successful human demonstrations, done at their end. Reading needs ``h5py`` (``pip install h5py``).
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

from vtrl.data.convert import map_keys, publish_episodes
from vtrl.data.dataset import DatasetError

#: robomimic's names in its image datasets (robosuite's cameras and the Panda's state) -> vtrl features.
DEFAULT_KEYS = {
    "agentview_image": "rgb",
    "robot0_eye_in_hand_image": "rgb_wrist",
    "robot0_eef_pos": "proprio",
    "robot0_eef_quat": "proprio",
    "robot0_gripper_qpos": "proprio",
    "actions": "action",
    "dones": "success",
}


def import_robomimic(path: str | Path, out: str | Path, key_map: dict[str, str] | None = None,
                     task: str | None = None, tasks: list[str] | None = None, **split_sizes) -> Path:
    """Build a vtrl dataset at ``out`` from the robomimic HDF5 file ``path``.

    Args:
        path: a robomimic ``.hdf5`` file.
        out: dataset folder to publish (must not exist).
        key_map: robomimic name -> vtrl feature; None: ``DEFAULT_KEYS``. Names absent from the file are
            skipped; ``action`` and ``success`` must be found.
        task: the task's name; None: ``env_name`` of the file's ``env_args``, else the file's stem.
        tasks: the task list; None: [task].
        split_sizes: ``bc_per_task`` and ``heldout_per_task`` (see ``vtrl.data.build_dataset``).
    """
    if importlib.util.find_spec("h5py") is None:
        raise ImportError(f"reading {path} needs h5py: pip install h5py")
    import h5py

    path = Path(path)
    key_map = DEFAULT_KEYS if key_map is None else key_map
    with h5py.File(path, "r") as f:
        if "data" not in f:
            raise DatasetError(f"{path}: no 'data' group; a robomimic file holds data/demo_<n>/...")
        demos = sorted((name for name in f["data"] if re.fullmatch(r"demo_\d+", name)), key=lambda n: int(n[5:]))
        if not demos:
            raise DatasetError(f"{path}: 'data' holds no demo_<n> groups")
        if task is None:
            env_args = f["data"].attrs.get("env_args")
            task = json.loads(env_args).get("env_name", path.stem) if env_args is not None else path.stem

        def episodes():
            for name in demos:
                demo = f["data"][name]
                arrays = {k: demo[k][()] for k in demo if isinstance(demo[k], h5py.Dataset)}
                arrays.update({k: demo["obs"][k][()] for k in demo.get("obs", {})})
                steps = map_keys(arrays, key_map, f"{path} {name}")
                missing = sorted({"action", "success"} - set(steps))
                if missing:
                    raise DatasetError(f"{path} {name}: nothing maps to {missing} (its arrays: {sorted(arrays)}; the "
                                       f"key map: {key_map}); name them in the key map")
                yield steps, task, -1, {}

        return publish_episodes(episodes(), out, tasks, {"path": str(path.resolve()), "format": "robomimic",
                                                         "demos": demos, "keys": dict(key_map)}, **split_sizes)
