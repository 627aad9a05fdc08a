"""Gymnasium ids of the tasks, registered on ``import hiddenkin.envs``.

Every id builds ``OpenPartEnv`` on a different object pool; keyword arguments of
``gymnasium.make`` override ``OpenPartConfig`` fields, e.g.
``gymnasium.make("hiddenkin/OpenDoor-v0", robot="gripper", num_points=1024)``.

``hiddenkin/OpenOwnObject-v0`` (:data:`OWN_OBJECT_ID`) opens a user's own object: the
arguments of ``hiddenkin open`` (``path``, ``joint``, ``handle``, ``open_direction``,
``pose``) or ``objects_file`` (an objects file, ``hiddenkin eval manipulation
--objects-file``), and ``OpenPartConfig`` fields, e.g. ``gymnasium.make(OWN_OBJECT_ID,
path="cabinet.xml", joint="door_hinge")``.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_IDS", "OWN_OBJECT_ID", "make_own_object_env", "register_envs"]

ENTRY_POINT = "hiddenkin.envs.task:OpenPartEnv"

ENV_IDS: dict[str, dict] = {
    "hiddenkin/OpenDoor-v0": {"splits": ("train_door",)},
    "hiddenkin/OpenDrawer-v0": {"splits": ("train_drawer",)},
    "hiddenkin/OpenPart-v0": {"splits": ("train_door", "train_drawer")},
    "hiddenkin/ArticuRiddle-v0": {"splits": ("riddle",)},
}
"""Registered ids and the ``OpenPartConfig`` fields each sets (training splits; pass
``splits=("val_door",)`` & co. for validation)."""


OWN_OBJECT_ID = "hiddenkin/OpenOwnObject-v0"
"""The id of a user's own object (not in :data:`ENV_IDS`: it needs a file)."""


def make_own_object_env(
    path: str | None = None,
    joint: str | None = None,
    handle: str | None = None,
    open_direction: int | None = None,
    pose: tuple[float, float, float, float] | str | None = None,
    objects_file: str | None = None,
    **overrides,
):
    """``OpenPartEnv`` on a user's object (``path`` + ``joint``) or on the objects of an
    objects file; ``overrides``: ``OpenPartConfig`` fields (``render_mode`` too).

    Raises:
        ValueError: neither or both of ``path`` and ``objects_file``, no ``joint``, or the
            object does not load (:func:`hiddenkin.assets.user.load_user_object`).
    """
    from hiddenkin.assets.user import load_objects_file, load_user_object, parse_pose
    from hiddenkin.envs.task import OpenPartEnv

    if (path is None) == (objects_file is None):
        raise ValueError(f"{OWN_OBJECT_ID}: give path= (with joint=) or objects_file=")
    if objects_file is not None:
        objs = tuple(load_objects_file(objects_file))
    else:
        if not joint:
            raise ValueError(f"{OWN_OBJECT_ID}: joint= names the target joint of {path}")
        if isinstance(pose, str):
            pose = parse_pose(pose)
        objs = (load_user_object(path, joint, handle, open_direction=open_direction, pose=pose),)
    render_mode = overrides.pop("render_mode", None)
    return OpenPartEnv(render_mode=render_mode, objects=objs, **overrides)


def register_envs() -> list[str]:
    """Register every id of :data:`ENV_IDS` and :data:`OWN_OBJECT_ID` (idempotent).
    Returns the ids of :data:`ENV_IDS`."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, kwargs=dict(kwargs))
    if OWN_OBJECT_ID not in gym.registry:
        gym.register(id=OWN_OBJECT_ID, entry_point="hiddenkin.envs.registry:make_own_object_env")
    return list(ENV_IDS)
