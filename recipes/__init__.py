"""The recipes: one top-to-bottom script per stage (``python -m recipes.<name>``), and their presets (``configs/``)."""

# First, before any recipe imports torchrl (which imports mujoco): ``envs`` chooses MuJoCo's GL backend (MUJOCO_GL).
import envs  # noqa: F401
