"""The C extension ``envs._sensor`` (the gel sensor's per-step chains); everything else is in pyproject.toml.

IEEE arithmetic only (no fast-math, no FMA contraction), so that an observation is bit-identical in
every process; ``-fno-math-errno`` only lets ``sqrtf`` compile to its instruction, and
``-fno-trapping-math`` lets comparisons vectorise (no floating-point traps are ever enabled).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension("envs._sensor", ["envs/_sensor.c"], extra_compile_args=["-O3", "-fno-math-errno", "-fno-trapping-math", "-ffp-contract=off", "-std=c11"]),
    ]
)
