"""Gymnasium environments: the part-opening task, its registry and a batched vector env.

Importing this package registers the ids of ``hiddenkin.envs.registry.ENV_IDS``. Without a
display, and when MuJoCo is not imported yet, it selects headless EGL rendering
(``MUJOCO_GL=egl``; MuJoCo reads the variable once, at its import).
"""

import os
import sys

if "mujoco" not in sys.modules and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

from hiddenkin.envs.config import OpenPartConfig, RandomizationConfig, RewardConfig
from hiddenkin.envs.registry import ENV_IDS, register_envs
from hiddenkin.envs.task import OpenPartEnv, default_config

register_envs()

__all__ = [
    "ENV_IDS",
    "OpenPartConfig",
    "OpenPartEnv",
    "RandomizationConfig",
    "RewardConfig",
    "default_config",
    "register_envs",
]
