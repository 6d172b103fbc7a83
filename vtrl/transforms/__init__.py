"""TorchRL transforms of vtrl: the frozen VT-MUSE encoder as ``VTMuseTransform`` (writes ``vt_feature``) and
a frozen BC policy as ``BaseActionTransform`` (writes ``base_action``, for residual RL).

    env = TransformedEnv(ParallelEnv(2, make_env), VTMuseTransform.from_checkpoint(path, "LiftBottle"))
    td = env.rollout(100)                       # td["vt_feature"]: (2, 100, Z)

Import ``vtrl`` (or ``envs``) before torchrl: ``envs`` chooses MuJoCo's GL backend before mujoco loads.
"""

import vtrl  # noqa: F401  (first: sets MUJOCO_GL before torchrl imports mujoco)
from vtrl.transforms.base_action import BaseActionTransform
from vtrl.transforms.vt_muse import OUT_KEY, FrameEncodingCounter, VTMuseTransform, encoder_task_id

__all__ = ["OUT_KEY", "BaseActionTransform", "FrameEncodingCounter", "VTMuseTransform", "encoder_task_id"]
