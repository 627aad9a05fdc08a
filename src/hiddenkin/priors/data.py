"""Prior observations of benchmark objects: a ray-cast depth view of the closed object.

For each object we compile its MJCF, cast rays from a viewpoint in front of the closed
cabinet (``mujoco.mj_multiRay``: a depth camera with perfect segmentation), and split the
hits into target-part points (the target body's geoms, handle included) and the rest of
the object. Everything is then placed in the world by a random yaw (+-15 deg) and shift
(+-5 cm), and millimetre noise is added. The ground truth joint goes through the same
placement.

This module imports MuJoCo; inference (``hiddenkin.priors.learned``) does not.

Sizes: ``B`` objects (views), ``P`` part points, ``Q`` object points.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.spec import ArticulatedObject
from hiddenkin.assets.split_table import SPLITS
from hiddenkin.assets.splits import load_split
from hiddenkin.priors.base import PartObservation

__all__ = [
    "ViewConfig",
    "PriorSample",
    "PriorBatch",
    "observe_object",
    "observe_objects",
    "stack_samples",
    "load_objects",
    "edit_group",
    "edit_kind",
    "SPLITS",
]

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ViewConfig:
    """How an object is looked at and placed.

    Attributes:
        part_points: P, target-part points kept per view (NaN-padded when fewer hit).
        object_points: Q, rest-of-object points kept per view.
        rays: rays cast over the whole front of the object.
        part_rays: extra rays aimed at the target part's front.
        distance: camera distance range (m) in front of the object's front face.
        lateral: camera sideways range (m, +-) around the target part.
        height: camera height range (m) above the floor.
        yaw_deg: object yaw range (+- deg) of the world placement.
        shift: object shift range (+- m) in x, y of the world placement.
        noise: Gaussian point noise (m).
    """

    part_points: int = 384
    object_points: int = 384
    rays: int = 2500
    part_rays: int = 1200
    distance: tuple[float, float] = (0.9, 1.5)
    lateral: float = 0.3
    height: tuple[float, float] = (0.6, 1.3)
    yaw_deg: float = 15.0
    shift: float = 0.05
    noise: float = 0.001

    def __post_init__(self) -> None:
        if min(self.part_points, self.object_points, self.rays, self.part_rays) < 3:
            raise ValueError("ViewConfig: point and ray counts must be >= 3")
        if not 0 < self.distance[0] <= self.distance[1]:
            raise ValueError(f"ViewConfig.distance must be 0 < lo <= hi, got {self.distance}")
        if not self.height[0] <= self.height[1]:
            raise ValueError(f"ViewConfig.height must be lo <= hi, got {self.height}")
        if min(self.lateral, self.yaw_deg, self.shift, self.noise) < 0:
            raise ValueError("ViewConfig: lateral, yaw_deg, shift and noise must be >= 0")


@dataclass(frozen=True)
class PriorSample:
    """One observed object with its ground truth (world frame, numpy).

    Attributes:
        name: object name.
        kind: what the part looks like (``"door"`` / ``"drawer"``).
        part_points: ``(P, 3)`` part points (NaN rows where fewer hit).
        object_points: ``(Q, 3)`` rest-of-object points (NaN-padded).
        handle_pos: ``(3,)`` grasp centre.
        handle_dir: ``(3,)`` long direction of the handle.
        type: true joint type.
        axis: ``(3,)`` true signed axis.
        pivot: ``(3,)`` a point on the true axis (the part centre for prismatic joints).
        group: ArticuRiddle edit group (``""`` for unedited objects).
        edit: ArticuRiddle edit as ``"group/kind"`` (``""`` for unedited objects).
    """

    name: str
    kind: str
    part_points: np.ndarray
    object_points: np.ndarray
    handle_pos: np.ndarray
    handle_dir: np.ndarray
    type: JointType
    axis: np.ndarray
    pivot: np.ndarray
    group: str = ""
    edit: str = ""


@dataclass(frozen=True)
class PriorBatch:
    """Stacked samples: the observation and truth tensors.

    Attributes:
        names: object names, length B.
        obs: the batched observation (N = B).
        types: ``(B,)`` int64 true types.
        axis: ``(B, 3)`` true axes.
        pivot: ``(B, 3)`` true pivots.
        groups: ArticuRiddle edit group per sample (``""`` for unedited objects).
        edits: ArticuRiddle ``"group/kind"`` per sample (``""`` for unedited objects).
    """

    names: list[str]
    obs: PartObservation
    types: torch.Tensor
    axis: torch.Tensor
    pivot: torch.Tensor
    groups: list[str] = field(default_factory=list)
    edits: list[str] = field(default_factory=list)


def _quat_z(q: np.ndarray) -> np.ndarray:
    """Local z axis of a wxyz quaternion."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def _yaw(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _pick(points: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """``(k, 3)`` random subset (without replacement), NaN-padded when fewer."""
    out = np.full((k, 3), np.nan)
    if len(points) == 0:
        return out
    idx = rng.permutation(len(points))[:k]
    out[: len(idx)] = points[idx]
    return out


def observe_object(
    obj: ArticulatedObject, seed: int | Sequence[int], config: ViewConfig | None = None
) -> PriorSample:
    """Look at one closed object from a random viewpoint and place it in the world.

    Args:
        obj: the object (its MJCF is compiled here).
        seed: view, placement and noise seed (an int or a sequence of ints).
        config: view settings.

    Returns:
        The observation and ground truth.

    Raises:
        ValueError: if fewer than 3 rays hit the target part.
    """
    import mujoco

    cfg = config or ViewConfig()
    rng = np.random.default_rng(seed)
    m = mujoco.MjModel.from_xml_string(obj.mjcf)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    target = m.body(obj.target_body).id

    # World bounding box of the object from each geom's local box.
    rot_g = d.geom_xmat.reshape(-1, 3, 3)
    centre_g = d.geom_xpos + np.einsum("gij,gj->gi", rot_g, m.geom_aabb[:, :3])
    half_g = np.einsum("gij,gj->gi", np.abs(rot_g), m.geom_aabb[:, 3:])
    lo, hi = (centre_g - half_g).min(0), (centre_g + half_g).max(0)
    pc, pe = np.asarray(obj.part_center, float), np.asarray(obj.part_extent, float)
    cam = np.array(
        [
            hi[0] + rng.uniform(*cfg.distance),
            pc[1] + rng.uniform(-cfg.lateral, cfg.lateral),
            rng.uniform(*cfg.height),
        ]
    )
    # Aim at uniform points on the whole front and, more densely, on the part's front.
    front_x = hi[0]
    tgt_all = np.stack(
        [
            np.full(cfg.rays, front_x),
            rng.uniform(lo[1], hi[1], cfg.rays),
            rng.uniform(lo[2], hi[2], cfg.rays),
        ],
        -1,
    )
    ph = pe + 0.02
    tgt_part = np.stack(
        [
            np.full(cfg.part_rays, pc[0] + pe[0]),
            rng.uniform(pc[1] - ph[1], pc[1] + ph[1], cfg.part_rays),
            rng.uniform(pc[2] - ph[2], pc[2] + ph[2], cfg.part_rays),
        ],
        -1,
    )
    vec = np.concatenate([tgt_all, tgt_part]) - cam
    vec /= np.linalg.norm(vec, axis=-1, keepdims=True)
    nray = len(vec)
    geomid = np.full(nray, -1, dtype=np.int32)
    dist = np.full(nray, -1.0)
    mujoco.mj_multiRay(m, d, cam, vec.reshape(-1), None, True, -1, geomid, dist, None, nray, 10.0)
    hit = geomid >= 0
    pts = cam + vec * dist[:, None]
    body = np.where(hit, m.geom_bodyid[np.clip(geomid, 0, None)], -1)
    on_part = hit & (body == target)
    on_obj = hit & (body != target)
    if on_part.sum() < 3:
        raise ValueError(f"{obj.name}: only {int(on_part.sum())} rays hit the target part")
    part = _pick(pts[on_part], cfg.part_points, rng)
    rest = _pick(pts[on_obj], cfg.object_points, rng)

    rot = _yaw(math.radians(rng.uniform(-cfg.yaw_deg, cfg.yaw_deg)))
    shift = np.array([*rng.uniform(-cfg.shift, cfg.shift, 2), 0.0])
    place = lambda x: x @ rot.T + shift  # noqa: E731
    part_w = place(part) + rng.normal(0.0, cfg.noise, part.shape)
    rest_w = place(rest) + rng.normal(0.0, cfg.noise, rest.shape)
    j = obj.joint
    return PriorSample(
        name=obj.name,
        kind=obj.kind,
        part_points=part_w,
        object_points=rest_w,
        handle_pos=place(np.asarray(obj.handle.pos, float)),
        handle_dir=_quat_z(np.asarray(obj.handle.quat, float)) @ rot.T,
        type=JointType(int(j.type)),
        axis=np.asarray(j.axis, float) @ rot.T,
        pivot=place(np.asarray(j.pivot, float)),
        group=edit_group(obj),
        edit=edit_kind(obj),
    )


def stack_samples(samples: Sequence[PriorSample], dtype: torch.dtype = torch.float32) -> PriorBatch:
    """Stack samples into one batched observation and truth tensors."""
    if not samples:
        raise ValueError("no samples to stack")
    t = lambda name: torch.as_tensor(  # noqa: E731
        np.stack([getattr(s, name) for s in samples]), dtype=dtype
    )
    obs = PartObservation(t("part_points"), t("object_points"), t("handle_pos"), t("handle_dir"))
    types = torch.tensor([int(s.type) for s in samples], dtype=torch.int64)
    return PriorBatch(
        [s.name for s in samples],
        obs,
        types,
        t("axis"),
        t("pivot"),
        [s.group for s in samples],
        [s.edit for s in samples],
    )


def observe_objects(
    objects: Iterable[ArticulatedObject],
    views: int = 1,
    seed: int = 0,
    config: ViewConfig | None = None,
    progress: bool = False,
) -> PriorBatch:
    """Observe every object ``views`` times (view ``v`` of object ``i`` seeded by both).

    Args:
        objects: the objects.
        views: views per object.
        seed: base seed.
        config: view settings.
        progress: log a progress line every 100 views (INFO).

    Returns:
        The stacked batch (B = len(objects) * views).
    """
    if views < 1:
        raise ValueError(f"views must be >= 1, got {views}")
    objs = list(objects)
    out = []
    for i, obj in enumerate(objs):
        for v in range(views):
            out.append(observe_object(obj, seed=(seed, i, v), config=config))
            if progress and len(out) % 100 == 0:
                _log.info(f"  observed {len(out)}/{len(objs) * views} views")
    return stack_samples(out)


def load_objects(split: str, limit: int | None = None) -> list[ArticulatedObject]:
    """Objects of a benchmark split (``SPLITS``), the first ``limit`` of them
    (``hiddenkin.assets.load_split``)."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
    if limit is not None and limit < 1:
        raise ValueError(f"limit must be >= 1, got {limit}")
    return list(load_split(split, limit))


def edit_group(obj: ArticulatedObject) -> str:
    """The ArticuRiddle edit group of an object (``""`` for unedited objects)."""
    edit = (obj.params or {}).get("edit")
    return str(edit.get("group", "")) if isinstance(edit, dict) else ""


def edit_kind(obj: ArticulatedObject) -> str:
    """The ArticuRiddle edit of an object, ``"group/kind"`` (``""`` for unedited ones)."""
    edit = (obj.params or {}).get("edit")
    if not isinstance(edit, dict):
        return ""
    return f"{edit.get('group', '')}/{edit.get('kind', '')}"
