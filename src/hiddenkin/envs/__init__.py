"""Gymnasium environments: the part-opening task, its registry and a batched vector env.

Importing this package registers the ids of ``hiddenkin.envs.registry.ENV_IDS``. Without a
display, and when MuJoCo is not imported yet, it selects headless EGL rendering
(``MUJOCO_GL=egl``; MuJoCo reads the variable once, at its import). The task and its
configuration load on first use (PEP 562), so that ``hiddenkin.envs.layout`` (the
observation's slices, which a deployment reads) imports no simulator.
"""

import os
import sys
from typing import TYPE_CHECKING

from hiddenkin import lazy_names

if "mujoco" not in sys.modules and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

from hiddenkin.envs.registry import ENV_IDS, register_envs

if TYPE_CHECKING:
    from hiddenkin.envs.config import OpenPartConfig, RandomizationConfig, RewardConfig
    from hiddenkin.envs.task import OpenPartEnv, default_config

register_envs()

_LAZY = {
    "OpenPartConfig": "hiddenkin.envs.config",
    "RandomizationConfig": "hiddenkin.envs.config",
    "RewardConfig": "hiddenkin.envs.config",
    "OpenPartEnv": "hiddenkin.envs.task",
    "default_config": "hiddenkin.envs.task",
}

__all__ = [
    "ENV_IDS",
    "OpenPartConfig",
    "OpenPartEnv",
    "RandomizationConfig",
    "RewardConfig",
    "default_config",
    "register_envs",
]


__getattr__, __dir__ = lazy_names("hiddenkin.envs", _LAZY, globals())
