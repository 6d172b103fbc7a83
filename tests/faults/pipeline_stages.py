"""recipes/pipeline.py with every stage but BC stood in for, as a script (the killed-stage test runs it as a
subprocess, then again in its own process).

    python -m tests.faults.pipeline_stages DATA BC_PRESET OUT

Collection copies the prepared dataset DATA into ``<OUT>/data``; pretraining, the probes, residual PPO, SB3
and the comparison only append their names to ``<OUT>/calls.txt`` (as collection does). BC (act-vision on InsertHole,
on BC_PRESET) is the recipe's own; the stage markers and the skipping are the pipeline's.
"""

import shutil
import sys
from pathlib import Path

from recipes import collect, compare, pipeline, pretrain, probe, rl, sb3_baseline


def stand_in(patch, data: Path, out: Path) -> None:
    """Replace the recipes of every stage but BC (``patch``: ``setattr``, or pytest's ``monkeypatch.setattr``)."""

    def record(name: str, then=None):
        def main(args):
            with (out / "calls.txt").open("a") as f:
                f.write(name + "\n")
            if then is not None:
                then(args)
        return main

    patch(collect, "main", record("collect", lambda args: shutil.copytree(data, args.out)))
    for module, name in ((pretrain, "pretrain"), (probe, "probe"), (rl, "rl"), (sb3_baseline, "sb3"), (compare, "compare")):
        patch(module, "main", record(name))


def pipeline_args(bc_preset: Path, out: Path) -> pipeline.Args:
    return pipeline.Args(out=str(out), tasks=["InsertHole"], variants=["act-vision"], bc_preset=str(bc_preset),
                         threads=1)


def calls(out: Path) -> list[str]:
    return (out / "calls.txt").read_text().split()


if __name__ == "__main__":
    data, preset, out = map(Path, sys.argv[1:4])
    stand_in(setattr, data, out)
    pipeline.main(pipeline_args(preset, out))
