"""The policy's action: a bounded change of the end-effector pose and a gripper command.

A policy outputs ``a`` in ``[-1, 1]^7`` per environment: ``a[0:3]`` the translation of the
``ee`` site (world axes) in units of ``max_translation``, ``a[3:6]`` its rotation as an
axis-angle vector (world axes, applied on the left: ``q' = exp(a[3:6] max_rotation) q``) in
units of ``max_rotation``, and ``a[6]`` the gripper (``+1`` fully open, ``-1`` closed, both
fingers alike; by default executed as a decision at 0,
``DeltaActionConfig.binary_gripper``). :func:`delta_to_absolute` turns it into the
environment's absolute target (``pos (3), quat wxyz (4), fingers (2)``) relative to the
*measured* current pose, and :func:`absolute_to_delta` does the inverse for a teacher's
absolute label, clipping it to the same box, so the student regresses exactly what it
could have sent.

Each component is clipped on its own (a box, not a ball): the box is what a ``tanh`` or a
clipped Gaussian policy can reach, and a component at its bound means "as fast as allowed
along this axis".

**The pull along the belief** (``DeltaActionConfig.pull``). The action then has an eighth
component ``s``: a displacement of ``s * max_translation`` metres of the grasp point
along the direction the belief predicts there, with the hand turned as the belief
predicts for that travel (:func:`hiddenkin.articulation.grasp.grasp_motion`: ``d`` with
``|d| <= 1``, ``omega`` in rad/m). :func:`pull_to_delta` adds it to the other seven
(``t + s d``, ``r + s omega max_translation / max_rotation``, then the box), so a policy
that pulls says only how fast, and the way it pulls is the belief's: on an object whose
look suggests one joint and whose motion shows another, the pull follows the motion as
soon as the belief does. :func:`delta_to_pull` splits a teacher's seven-component label
the same way: while its fingers are closed, ``s`` is the label's translation projected on
``d`` (ridge-regularised, so that an unsure belief, ``|d|`` small, takes little of it) and
the first seven components are what remains; before, ``s = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ACTION_DIM",
    "PULL_ACTION_DIM",
    "DeltaActionConfig",
    "delta_to_absolute",
    "absolute_to_delta",
    "pull_to_delta",
    "delta_to_pull",
]

ACTION_DIM = 7
"""Translation (3), rotation (3), gripper (1)."""

PULL_ACTION_DIM = 8
"""With ``DeltaActionConfig.pull``: the seven, then the pull ``s`` along the belief."""


@dataclass(frozen=True)
class DeltaActionConfig:
    """Scale of the policy's action box."""

    max_translation: float = 0.06
    """Largest commanded ``ee`` displacement per step along each world axis (m); the
    scripted expert moves at most 0.05 m per step while reaching."""
    max_rotation: float = 0.2
    """Largest commanded rotation per step about each world axis (rad); the expert turns
    at most 0.15 rad per step while reaching."""

    binary_gripper: bool = True
    """Execute the gripper command as a decision: ``a[6] >= 0`` opens the fingers fully,
    ``a[6] < 0`` closes them (``False``: the opening is linear in ``a[6]``). The teacher's
    labels are fully open or closed, and a student that regresses them is unsure where
    the grasp pose begins: measured, its command there averaged to about +0.5, a
    three-quarter open hand that neither straddles the handle nor holds it."""
    pull: bool = False
    """Add the eighth component ``s``, a pull along the belief's predicted motion at the
    grasp point (module docstring); the policy's observation then also holds that
    prediction. ``False``: the paper's seven components."""
    pull_ridge: float = 0.25
    """Ridge of the label's projection on the belief's direction ``d``:
    ``s = (t . d) / (|d|^2 + pull_ridge)``; 0.25 leaves 80% of a pull along a certain
    belief's direction to ``s`` and a third of it along a direction of norm 0.5."""

    pull_residual: float | None = None
    """The *held* pull (with ``pull``): while the fingers are commanded closed
    (``a[6] < 0``), the other six components are scaled by this factor, so that the hand
    moves along the belief's prediction and departs from it by at most
    ``pull_residual * max_translation`` per step; the pull ``s`` acts only then, and the
    observation shows the belief's motion at the hand only after a closed command. While
    the fingers are open the seven components act as without the pull. The look of a part
    can then start an opening but not steer it: the way the held hand goes is the belief's
    (measured with ``None``, the student's pull residual copied the motion the look
    suggests, docs/studies/held_pull.md). ``None``: the pull as above, at every step."""

    hold_grip: bool = False
    """Keep the fingers closed while they hold the handle: in a step where the hand's
    fingers are closed on the handle with contact (the gripper's contact reading,
    :func:`hiddenkin.controllers.grasp.scene_gripping`), the gripper command is closed
    (``a[6] = -1``) whatever the policy's; the policy opens the hand only once the handle
    is out of it. The flow-following controller's rule ("keep closed while the hand holds
    the part"); the rest of the action stays the policy's. With the held pull the pull
    ``s`` then acts in every held step. ``False``: the gripper is the policy's alone."""

    @property
    def dim(self) -> int:
        """Components of the policy's action."""
        return PULL_ACTION_DIM if self.pull else ACTION_DIM

    def __post_init__(self) -> None:
        r = self.pull_residual
        if r is not None and not (isinstance(r, int | float) and 0 < r <= 1):
            raise ValueError(
                f"DeltaActionConfig.pull_residual must be None or in (0, 1], got {r!r}"
            )
        if r is not None and not self.pull:
            raise ValueError("DeltaActionConfig.pull_residual needs pull = true")
        if not (np.isfinite(self.pull_ridge) and self.pull_ridge > 0):
            raise ValueError(
                f"DeltaActionConfig.pull_ridge must be finite and > 0, got {self.pull_ridge!r}"
            )
        for f in ("max_translation", "max_rotation"):
            v = getattr(self, f)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"DeltaActionConfig.{f} must be finite and > 0, got {v!r}")


def _exp(v: np.ndarray) -> np.ndarray:
    """``(..., 3)`` axis-angle vectors to unit quaternions ``(..., 4)``."""
    ang = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * ang
    # sin(x/2)/x without the 0/0 at x = 0 (its limit 1/2)
    s = np.where(ang > 1e-9, np.sin(half) / np.maximum(ang, 1e-12), 0.5 - ang**2 / 48.0)
    return np.concatenate([np.cos(half), v * s], -1)


def _log(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` to axis-angle ``(..., 3)`` (the shorter rotation)."""
    q = np.where(q[..., :1] < 0, -q, q)
    w = np.clip(q[..., :1], -1.0, 1.0)
    xyz = q[..., 1:]
    s = np.linalg.norm(xyz, axis=-1, keepdims=True)
    ang = 2.0 * np.arctan2(s, w)
    return np.where(s > 1e-9, xyz * (ang / np.maximum(s, 1e-12)), 2.0 * xyz)


def _check(name: str, a: np.ndarray, width: int) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must be (N, {width}), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite")
    return a


def delta_to_absolute(
    delta: np.ndarray, ee_pos: np.ndarray, ee_quat: np.ndarray, cfg: DeltaActionConfig
) -> np.ndarray:
    """The environment's absolute targets for policy actions.

    Args:
        delta: ``(N, 7)`` policy actions (clipped to ``[-1, 1]`` here).
        ee_pos: ``(N, 3)`` measured ``ee`` positions (world, m).
        ee_quat: ``(N, 4)`` measured ``ee`` orientations (wxyz).
        cfg: the action box.

    Returns:
        ``(N, 9)`` targets: position, unit quaternion wxyz, two finger openings (m).
    """
    from hiddenkin.sim.joint_tables import FINGER_MAX
    from hiddenkin.sim.transforms import quat_mul

    d = np.clip(_check("delta", delta, ACTION_DIM), -1.0, 1.0)
    p = _check("ee_pos", ee_pos, 3)
    q = _check("ee_quat", ee_quat, 4)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    pos = p + d[:, 0:3] * cfg.max_translation
    quat = quat_mul(_exp(d[:, 3:6] * cfg.max_rotation), q)
    quat = np.where(quat[:, :1] < 0, -quat, quat)
    g = np.where(d[:, 6:7] >= 0.0, 1.0, -1.0) if cfg.binary_gripper else d[:, 6:7]
    fingers = np.repeat(0.5 * (g + 1.0) * FINGER_MAX, 2, axis=1)
    return np.concatenate([pos, quat, fingers], 1)


def absolute_to_delta(
    action: np.ndarray, ee_pos: np.ndarray, ee_quat: np.ndarray, cfg: DeltaActionConfig
) -> np.ndarray:
    """Policy actions that come closest to absolute targets (each component clipped).

    Args:
        action: ``(N, 9)`` absolute targets (position, quaternion wxyz, fingers).
        ee_pos: ``(N, 3)`` measured ``ee`` positions.
        ee_quat: ``(N, 4)`` measured ``ee`` orientations (wxyz).
        cfg: the action box.

    Returns:
        ``(N, 7)`` actions in ``[-1, 1]``; a target within the box maps back to itself
        through :func:`delta_to_absolute`.
    """
    from hiddenkin.sim.joint_tables import FINGER_MAX
    from hiddenkin.sim.transforms import quat_mul

    a = _check("action", action, 9)
    p = _check("ee_pos", ee_pos, 3)
    q = _check("ee_quat", ee_quat, 4)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    tq = a[:, 3:7] / np.maximum(np.linalg.norm(a[:, 3:7], axis=-1, keepdims=True), 1e-12)
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    rot = _log(quat_mul(tq, conj))
    out = np.empty((len(a), ACTION_DIM))
    out[:, 0:3] = (a[:, 0:3] - p) / cfg.max_translation
    out[:, 3:6] = rot / cfg.max_rotation
    out[:, 6] = 2.0 * a[:, 7:9].mean(1) / FINGER_MAX - 1.0
    return np.clip(out, -1.0, 1.0)


def _pull_inputs(direction: np.ndarray, turn: np.ndarray, n: int) -> tuple:
    d = _check("direction", direction, 3)
    w = _check("turn", turn, 3)
    if len(d) != n or len(w) != n:
        raise ValueError(f"direction and turn must be ({n}, 3), got {d.shape} and {w.shape}")
    return d, w


def pull_to_delta(
    action: np.ndarray, direction: np.ndarray, turn: np.ndarray, cfg: DeltaActionConfig
) -> np.ndarray:
    """The seven-component actions that an eight-component pull action commands.

    Args:
        action: ``(N, 8)`` policy actions (clipped to ``[-1, 1]`` here).
        direction: ``(N, 3)`` the belief's direction at the grasp point (``|d| <= 1``).
        turn: ``(N, 3)`` the belief's turn per metre of grasp-point travel (rad/m).
        cfg: the action box.

    Returns:
        ``(N, 7)`` actions in ``[-1, 1]``.
    """
    a = np.clip(_check("action", action, PULL_ACTION_DIM), -1.0, 1.0)
    d, w = _pull_inputs(direction, turn, len(a))
    s = a[:, 7:8]
    out = a[:, :ACTION_DIM].copy()
    if cfg.pull_residual is not None:  # the held pull: s only while closed
        closed = (a[:, 6:7] < 0.0).astype(np.float64)
        s = s * closed
        out[:, 0:6] *= 1.0 + closed * (cfg.pull_residual - 1.0)
    out[:, 0:3] += s * d
    out[:, 3:6] += s * w * (cfg.max_translation / cfg.max_rotation)
    return np.clip(out, -1.0, 1.0)


def delta_to_pull(
    label: np.ndarray,
    direction: np.ndarray,
    turn: np.ndarray,
    cfg: DeltaActionConfig,
) -> np.ndarray:
    """Split seven-component labels into the pull along the belief and the rest.

    While a label's fingers are closed (``label[:, 6] < 0``) its pull is
    ``s = clip((t . d) / (|d|^2 + pull_ridge), -1, 1)`` and the first seven components are
    the label less ``s`` times the belief's motion (divided by ``pull_residual`` for the
    held pull, then clipped to the box); otherwise ``s = 0`` and the label is unchanged. A
    label inside the box maps back to itself through :func:`pull_to_delta` unless the
    remainder leaves the box.

    Args:
        label: ``(N, 7)`` actions in ``[-1, 1]`` (e.g. :func:`absolute_to_delta`).
        direction, turn: as for :func:`pull_to_delta`.
        cfg: the action box.

    Returns:
        ``(N, 8)`` actions in ``[-1, 1]``.
    """
    a = np.clip(_check("label", label, ACTION_DIM), -1.0, 1.0)
    d, w = _pull_inputs(direction, turn, len(a))
    closed = a[:, 6] < 0.0
    proj = (a[:, 0:3] * d).sum(1) / ((d * d).sum(1) + cfg.pull_ridge)
    s = np.where(closed, np.clip(proj, -1.0, 1.0), 0.0)[:, None]
    out = np.empty((len(a), PULL_ACTION_DIM))
    out[:, :ACTION_DIM] = a
    out[:, 0:3] -= s * d
    out[:, 3:6] -= s * w * (cfg.max_translation / cfg.max_rotation)
    if cfg.pull_residual is not None:  # the held pull: the remainder before its scale
        out[closed, 0:6] /= cfg.pull_residual
    out[:, 7:8] = s
    return np.clip(out, -1.0, 1.0)
