"""vtrl: visuotactile representation learning and RL refinement on top of the ``envs`` tasks."""

# First, before torchrl (which imports mujoco): ``envs`` chooses MuJoCo's GL backend (MUJOCO_GL).
import envs  # noqa: F401
