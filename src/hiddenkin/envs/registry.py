"""Gymnasium ids of the tasks, registered on ``import hiddenkin.envs``.

Every id builds ``OpenPartEnv`` on a different object pool; keyword arguments of
``gymnasium.make`` override ``OpenPartConfig`` fields, e.g.
``gymnasium.make("hiddenkin/OpenDoor-v0", robot="gripper", num_points=1024)``.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_IDS", "register_envs"]

ENTRY_POINT = "hiddenkin.envs.task:OpenPartEnv"

ENV_IDS: dict[str, dict] = {
    "hiddenkin/OpenDoor-v0": {"splits": ("train_door",)},
    "hiddenkin/OpenDrawer-v0": {"splits": ("train_drawer",)},
    "hiddenkin/OpenPart-v0": {"splits": ("train_door", "train_drawer")},
    "hiddenkin/ArticuRiddle-v0": {"splits": ("riddle",)},
}
"""Registered ids and the ``OpenPartConfig`` fields each sets (training splits; pass
``splits=("val_door",)`` & co. for validation)."""


def register_envs() -> list[str]:
    """Register every id of :data:`ENV_IDS` (idempotent). Returns the ids."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, kwargs=dict(kwargs))
    return list(ENV_IDS)
