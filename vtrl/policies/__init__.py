"""Policies: ACT (variants ``act-vision``, ``act-visuotactile``, ``act-vt-muse``)."""

from vtrl.policies.act_config import VARIANTS, ACTConfig, Execution
from vtrl.policies.act_policy import ACTPolicy

__all__ = ["VARIANTS", "ACTConfig", "ACTPolicy", "Execution"]
