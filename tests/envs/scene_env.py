"""A base for the sensor tests' probe envs: a scene with no task (never succeeds, no reward, no state
for an expert); subclasses write their MJCF and place the probe in ``_reset_task``."""

from envs.base import VisuoTactileEnv


class SceneEnv(VisuoTactileEnv):
    def _is_success(self):
        return False

    def _dense_reward(self):
        return 0.0

    def privileged_state(self):
        return {}
