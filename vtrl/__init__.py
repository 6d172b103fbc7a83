"""vtrl: visuotactile representation learning and RL refinement on top of the ``envs`` tasks."""
