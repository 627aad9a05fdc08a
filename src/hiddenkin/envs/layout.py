"""Named slices of the task's flat observation groups: ``privileged`` and ``proprio``.

The task (:class:`hiddenkin.envs.task.OpenPartEnv`) writes both groups with these slices
and every reader takes its fields by name, as dm_control's named accessors do, instead of
by number::

    from hiddenkin.envs.layout import PRIVILEGED, ProprioLayout

    q = obs["privileged"][:, PRIVILEGED.q]              # (N,) joint coordinate
    handle = obs["privileged"][:, PRIVILEGED.handle_pos]  # (N, 3)
    ee = obs["proprio"][:, ProprioLayout.for_robot("franka").ee_pos]  # (N, 3)

``privileged`` ``(18,)`` is the same for every robot; its slices come from
:data:`PRIVILEGED_NAMES`. ``proprio`` ``(2 J + 13,)`` depends on the robot's joint count
``J`` (:func:`num_joints`, no simulator imported for a builtin robot): the robot's
own ``2 J + 10`` entries (:meth:`hiddenkin.sim.robots.Robot.proprio`), then the target
part's centre.
"""

from __future__ import annotations

from dataclasses import dataclass

from hiddenkin.sim.joint_tables import BUILTIN_JOINTS

__all__ = ["PRIVILEGED_NAMES", "PrivilegedLayout", "PRIVILEGED", "ProprioLayout", "num_joints"]


def num_joints(kind: str) -> int:
    """``J``, the joint count of robot ``kind`` (gripper 8, Franka 11, ``ur6`` 10): from
    :data:`hiddenkin.sim.joint_tables.BUILTIN_JOINTS` for a builtin robot (no simulator
    imported); an arm's MJCF file is compiled to count its joints."""
    if kind in BUILTIN_JOINTS:
        return len(BUILTIN_JOINTS[kind])
    from hiddenkin.sim.robots import num_joints as compiled

    return compiled(kind)


PRIVILEGED_NAMES = (
    ["type/revolute", "type/prismatic", "type/fixed"]
    + ["axis/x", "axis/y", "axis/z", "pivot/x", "pivot/y", "pivot/z", "q", "dq"]
    + ["handle_pos/x", "handle_pos/y", "handle_pos/z"]
    + ["handle_quat/w", "handle_quat/x", "handle_quat/y", "handle_quat/z"]
)
"""Names of the 18 ``privileged`` dimensions, in order."""


def _span(names: list[str], prefix: str) -> slice:
    """The contiguous run of ``names`` that start with ``prefix + "/"``."""
    idx = [i for i, n in enumerate(names) if n.startswith(prefix + "/")]
    if not idx or idx != list(range(idx[0], idx[-1] + 1)):
        raise ValueError(f"no contiguous {prefix!r} block in {names}")
    return slice(idx[0], idx[-1] + 1)


@dataclass(frozen=True)
class PrivilegedLayout:
    """Where each field of the ``privileged`` group sits (:data:`PRIVILEGED`).

    Attributes:
        joint_type: the true type, one-hot (revolute, prismatic, fixed) ``(3,)``.
        revolute: its revolute entry as a one-wide slice ``(1,)`` (1 for a revolute joint).
        axis: the signed unit axis (world; positive opens) ``(3,)``.
        pivot: revolute: the axis point nearest the closed part's centre; prismatic: that
            centre ``(3,)``.
        joint: type, axis and pivot together, the static part of an episode ``(9,)``.
        q: the joint coordinate (rad or m), an index.
        dq: its velocity, an index.
        joint_state: ``q`` and ``dq`` ``(2,)``.
        handle_pos: the handle's centre (world) ``(3,)``.
        handle_quat: the handle frame's orientation, wxyz with ``w >= 0`` ``(4,)``.
        size: the group's width.
    """

    joint_type: slice
    revolute: slice
    axis: slice
    pivot: slice
    joint: slice
    q: int
    dq: int
    joint_state: slice
    handle_pos: slice
    handle_quat: slice
    size: int

    @classmethod
    def from_names(cls, names: list[str]) -> PrivilegedLayout:
        """The layout of a group whose dimensions are ``names`` (:data:`PRIVILEGED_NAMES`)."""
        rev, q, dq = (names.index(n) for n in ("type/revolute", "q", "dq"))
        if dq != q + 1:
            raise ValueError("dq must follow q")
        pivot = _span(names, "pivot")
        return cls(
            joint_type=_span(names, "type"),
            revolute=slice(rev, rev + 1),
            axis=_span(names, "axis"),
            pivot=pivot,
            joint=slice(0, pivot.stop),
            q=q,
            dq=dq,
            joint_state=slice(q, dq + 1),
            handle_pos=_span(names, "handle_pos"),
            handle_quat=_span(names, "handle_quat"),
            size=len(names),
        )


PRIVILEGED = PrivilegedLayout.from_names(PRIVILEGED_NAMES)
"""The ``privileged`` group's layout."""


@dataclass(frozen=True)
class ProprioLayout:
    """Where each field of the ``proprio`` group sits, for a robot of ``J`` joints.

    Args:
        joints: ``J`` (:func:`num_joints`; :meth:`for_robot` looks it
            up by the robot's name).

    The slices follow the order of ``OpenPartEnv.proprio_names``: ``qpos`` ``(J,)``,
    ``qvel`` ``(J,)``, ``base_pos`` ``(3,)``, ``ee_pos`` ``(3,)``, ``ee_quat`` ``(4,)``
    wxyz, ``part_center`` ``(3,)``; ``ee_pose`` is ``ee_pos`` and ``ee_quat`` together
    ``(7,)`` and ``fingers`` the two finger joints' openings, the last two of ``qpos``.
    """

    joints: int

    def __post_init__(self) -> None:
        if self.joints < 2:
            raise ValueError(f"a robot has its two finger joints at least, got J={self.joints}")

    @classmethod
    def for_robot(cls, robot: str) -> ProprioLayout:
        """The layout of robot ``robot`` (``"gripper"``, ``"franka"``, an arm)."""
        return cls(num_joints(robot))

    @property
    def qpos(self) -> slice:
        return slice(0, self.joints)

    @property
    def fingers(self) -> slice:
        return slice(self.joints - 2, self.joints)

    @property
    def qvel(self) -> slice:
        return slice(self.joints, 2 * self.joints)

    @property
    def base_pos(self) -> slice:
        return slice(2 * self.joints, 2 * self.joints + 3)

    @property
    def ee_pos(self) -> slice:
        return slice(2 * self.joints + 3, 2 * self.joints + 6)

    @property
    def ee_quat(self) -> slice:
        return slice(2 * self.joints + 6, 2 * self.joints + 10)

    @property
    def ee_pose(self) -> slice:
        return slice(self.ee_pos.start, self.ee_quat.stop)

    @property
    def robot_size(self) -> int:
        """The robot's own entries, ``2 J + 10`` (:meth:`hiddenkin.sim.robots.Robot.proprio`)."""
        return 2 * self.joints + 10

    @property
    def part_center(self) -> slice:
        return slice(self.robot_size, self.robot_size + 3)

    @property
    def size(self) -> int:
        """The group's width, ``2 J + 13``."""
        return self.part_center.stop
