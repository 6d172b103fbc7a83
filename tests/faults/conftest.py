"""What several fault tests run a recipe on."""

from pathlib import Path

from vtrl.data import build_dataset, write_episode

from ..data.conftest import make_steps
from ..recipes.test_bc import TINY_ACT, TINY_BC


def tiny_bc_inputs(root: Path, steps: int) -> tuple[Path, Path]:
    """A two-episode InsertHole dataset (16 px camera, 8x8 tactile) and a BC preset of ``steps`` steps on the tiny
    ACT (chunks of 4, batches of 4, a checkpoint every 2 steps): (data folder, preset file)."""
    files = [write_episode(root / f"e{i}.npz", make_steps(10, seed=i, image=16, tactile=8), "InsertHole", i)
             for i in range(2)]
    data = build_dataset(files, root / "data", ["InsertHole"], bc_per_task=2, heldout_per_task=0)
    (root / "act.toml").write_text(TINY_ACT)
    (root / "bc.toml").write_text(TINY_BC.format(act=root / "act.toml", steps=steps))
    return data, root / "bc.toml"
