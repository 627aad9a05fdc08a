"""H-SAUR (Ota et al., ICRA 2023): hypothesise, simulate, act, update, repeat.

A small set of articulation hypotheses (``K``, drawn from the same prior as every method)
is kept with weights. At each decision:

1. **Simulate.** One MuJoCo model holds ``K`` copies of the target part, each a box (the
   oriented bounding box of the part's first-cloud points, moved to the part's current
   pose by the tracked motion) attached to the world by its hypothesis's joint (hinge
   about ``(u, p)``, slide along ``u``, or welded for fixed); copies do not collide and
   there is no gravity. For each of ``D`` candidate contact actions (a force at the grasp
   point along a candidate direction: the front normal, tilted by +-45 deg about the
   vertical and the side axes, and the four in-plane directions) the copies are pushed
   for ``sim_steps`` steps and the grasp point's displacement under every hypothesis is
   recorded (``(D, K, 3)``, all hypotheses at once).
2. **Act.** The action with the largest predicted displacement, averaged over the
   hypotheses with their weights, is executed for ``act_steps`` control steps (the
   grasp point is moved along that direction, the hand turning with the part).
3. **Update.** Each hypothesis is re-weighted by a Gaussian on the observed grasp-point
   displacement against its prediction for the executed action (the prediction's scale
   is free: the simulated force and the robot's stiffness differ; a fixed hypothesis
   predicts no motion):
   ``log w_k += -|d_obs - s_k d_k|^2 / (2 sigma^2)``, ``s_k = max(0, d_obs.d_k/|d_k|^2)``.

The estimate is the belief's point estimate (MAP type, weighted mean axis and pivot of
the hypotheses). Hypotheses are not moved (no rejuvenation), as in the original's fixed
particle set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import torch

from hiddenkin.articulation.entropy import belief_entropy
from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.articulation.metrics import JointEstimate, point_estimate
from hiddenkin.controllers.motion import (
    MotionFollower,
    MotionLoopConfig,
    initial_part_observation,
)
from hiddenkin.priors import get_prior

__all__ = ["HSaurConfig", "HSaur", "candidate_directions", "oriented_box", "simulate_pushes"]

_DT = torch.float64


@dataclass(frozen=True)
class HSaurConfig(MotionLoopConfig):
    """Settings of H-SAUR (motion fields as the flow follower's)."""

    prior: str = "geometric"
    """Prior of the hypotheses (``hiddenkin.priors.get_prior``)."""
    num_hypotheses: int = 32
    """``K``."""
    sim_steps: int = 25
    """Physics steps per simulated push."""
    sim_timestep: float = 0.004
    """Timestep of the hypothesis simulation (s)."""
    push_force: float = 20.0
    """Force of a simulated push (N)."""
    part_mass: float = 2.0
    """Mass of each simulated part (kg)."""
    joint_damping: float = 2.0
    """Damping of the simulated joints."""
    act_steps: int = 4
    """Control steps an action is executed before the next decision."""
    sigma: float = 0.01
    """Std of the displacement likelihood (m)."""
    probe_steps: int = 1
    """One probe step per direction: H-SAUR chooses its pushes from the first step."""
    stall_steps: int = 12
    """A longer stall window than the loop's: each decision lasts several control steps."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.num_hypotheses < 1 or self.sim_steps < 1 or self.act_steps < 1:
            raise ValueError("HSaurConfig: num_hypotheses, sim_steps, act_steps >= 1")
        for f in (
            "sim_timestep",
            "push_force",
            "part_mass",
            "sigma",
            "step",
            "door_goal",
            "drawer_goal",
            "lost_dist",
        ):
            if not getattr(self, f) > 0:
                raise ValueError(f"HSaurConfig.{f} must be > 0")
        if self.joint_damping < 0:
            raise ValueError("HSaurConfig.joint_damping must be >= 0")


def candidate_directions(normal: np.ndarray) -> np.ndarray:
    """``(D, 3)`` unit contact-action directions around the outward ``normal``."""
    n = normal / np.linalg.norm(normal)
    up = np.array([0.0, 0.0, 1.0])
    side = np.cross(up, n)
    if np.linalg.norm(side) < 1e-6:
        side = np.array([1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    up = np.cross(n, side)
    c = math.cos(math.pi / 4)
    dirs = [
        n,
        c * n + c * side,
        c * n - c * side,
        c * n + c * up,
        c * n - c * up,
        side,
        -side,
        up,
        -up,
    ]
    return np.stack(dirs)


def oriented_box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Oriented bounding box of ``(P, 3)`` points: centre, rotation (columns), half sizes."""
    c = points.mean(0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    r = vt.T
    if np.linalg.det(r) < 0:
        r[:, 2] = -r[:, 2]
    local = (points - c) @ r
    lo, hi = local.min(0), local.max(0)
    centre = c + r @ ((lo + hi) / 2)
    return centre, r, np.maximum((hi - lo) / 2, 0.005)


def _model_xml(
    h: Hypotheses, centre: np.ndarray, rot: np.ndarray, half: np.ndarray, cfg: HSaurConfig
) -> str:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot.reshape(-1)))
    f = lambda v: " ".join(f"{x:.6g}" for x in v)  # noqa: E731
    bodies = []
    types = h.types[0].numpy()
    axes = h.axis[0].numpy()
    piv = h.pivot[0].numpy()
    for k in range(h.num_particles):  # model building, once per decision
        jt = int(types[k])
        if jt == int(JointType.REVOLUTE):
            joint = (
                f'<joint type="hinge" pos="{f(piv[k])}" axis="{f(axes[k])}" '
                f'damping="{cfg.joint_damping}"/>'
            )
        elif jt == int(JointType.PRISMATIC):
            joint = f'<joint type="slide" axis="{f(axes[k])}" damping="{cfg.joint_damping}"/>'
        else:
            joint = ""
        bodies.append(
            f'<body name="h{k}">{joint}<geom type="box" pos="{f(centre)}" quat="{f(q)}" '
            f'size="{f(half)}" mass="{cfg.part_mass}" contype="0" conaffinity="0"/></body>'
        )
    return (
        f'<mujoco><option timestep="{cfg.sim_timestep}" gravity="0 0 0"/>'
        f"<worldbody>{''.join(bodies)}</worldbody></mujoco>"
    )


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` for ``(K, 3)`` rows and one ``(3,)`` vector (``np.cross`` costs ~10x more
    at this size)."""
    return np.stack(
        [
            a[:, 1] * b[2] - a[:, 2] * b[1],
            a[:, 2] * b[0] - a[:, 0] * b[2],
            a[:, 0] * b[1] - a[:, 1] * b[0],
        ],
        -1,
    )


def simulate_pushes(
    h: Hypotheses,
    part_points: np.ndarray,
    grasp_point: np.ndarray,
    dirs: np.ndarray,
    cfg: HSaurConfig,
) -> np.ndarray:
    """Grasp-point displacement under every hypothesis and push direction.

    Args:
        h: hypotheses (``N = 1``, world frame).
        part_points: ``(P, 3)`` current part points (their box is the simulated part).
        grasp_point: ``(3,)`` where the force is applied.
        dirs: ``(D, 3)`` unit push directions.
        cfg: simulation settings.

    Returns:
        ``(D, K, 3)`` displacements (m).
    """
    centre, rot, half = oriented_box(part_points)
    model = mujoco.MjModel.from_xml_string(_model_xml(h, centre, rot, half, cfg))
    data = mujoco.MjData(model)
    k = h.num_particles
    ids = np.arange(1, k + 1)
    out = np.zeros((len(dirs), k, 3))
    for i, d in enumerate(dirs):
        mujoco.mj_resetData(model, data)
        mujoco.mj_forward(model, data)
        force = cfg.push_force * d
        for _ in range(cfg.sim_steps):
            # the grasp point moves with each body (body frames start at the world origin)
            g = data.xpos[ids] + np.einsum(
                "kij,j->ki", data.xmat[ids].reshape(-1, 3, 3), grasp_point
            )
            data.xfrc_applied[ids, :3] = force
            data.xfrc_applied[ids, 3:] = _cross(g - data.xipos[ids], force)
            mujoco.mj_step(model, data)
        g = data.xpos[ids] + np.einsum("kij,j->ki", data.xmat[ids].reshape(-1, 3, 3), grasp_point)
        out[i] = g - grasp_point
    return out


class HSaur(MotionFollower):
    """Simulate hypotheses, push where they predict most motion, re-weight (docstring).

    Args:
        config: settings.
    """

    name = "hsaur"
    probe = False

    def __init__(self, config: HSaurConfig | None = None):
        super().__init__(config or HSaurConfig())

    def start(self, obs: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        c = self.config
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        po = initial_part_observation(obs, self.grasp)
        self.h = get_prior(c.prior).sample(po, c.num_hypotheses, gen).to(dtype=_DT)
        self.part0 = po.part_points[0].numpy()
        self.dirs0 = candidate_directions(self.grasp.normal0)
        self.current: tuple[np.ndarray, np.ndarray] | None = None  # (dir, predictions)
        self.t_action = 0
        self.g_start: np.ndarray | None = None
        self._readouts: dict[str, Any] = {}  # estimate and entropy of the current weights

    def _update(self, g: np.ndarray) -> None:
        if self.current is None or self.g_start is None:
            return
        d_obs = g - self.g_start
        pred = self.current[1]  # (K, 3)
        nn = (pred * pred).sum(-1)
        s = np.where(nn > 1e-12, np.maximum(0.0, pred @ d_obs) / np.maximum(nn, 1e-12), 0.0)
        r2 = ((d_obs[None] - s[:, None] * pred) ** 2).sum(-1)
        lw = self.h.log_weights + torch.as_tensor(-r2 / (2 * self.config.sigma**2), dtype=_DT)[None]
        self.h = self.h.replace(log_weights=lw - torch.logsumexp(lw, -1, keepdim=True))
        self._readouts = {}

    def _decide(self, g: np.ndarray) -> None:
        pts = self.motion.apply(self.part0)
        dirs = self.dirs0 @ self.motion.rotation.T
        pred = simulate_pushes(self.h, pts, g, dirs, self.config)  # (D, K, 3)
        w = self.h.weights[0].numpy()
        score = (np.linalg.norm(pred, axis=-1) * w[None]).sum(-1)
        i = int(score.argmax())
        self.current = (dirs[i], pred[i])
        self.g_start = g.copy()
        self.t_action = 0

    def direction(self, grasp_point: np.ndarray, obs: dict[str, Any]) -> np.ndarray:
        if self.current is None or self.t_action >= self.config.act_steps:
            self._update(grasp_point)
            self._decide(grasp_point)
        self.t_action += 1
        return self.current[0]

    def estimate(self) -> JointEstimate:
        if "estimate" not in self._readouts:
            self._readouts["estimate"] = point_estimate(self.h)
        return self._readouts["estimate"]

    def readout(self) -> dict[str, Any]:
        if "entropy" not in self._readouts:
            self._readouts["entropy"] = float(belief_entropy(self.h)[0])
        return {"entropy": self._readouts["entropy"], "phase": self.phase}
