"""Pictures of objects: an offscreen MuJoCo render, or a matplotlib view of the geoms.

The offscreen path needs an OpenGL backend (set ``MUJOCO_GL=egl`` on a headless machine);
``render_png`` falls back to the matplotlib wireframe when no context can be created.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hiddenkin.assets.spec import ArticulatedObject

__all__ = ["render_object", "plot_object", "render_png", "compile_object", "set_open"]


def compile_object(obj: ArticulatedObject, scene: bool = False):
    """Compile an object alone (welded at the origin).

    Args:
        obj: the object.
        scene: add a light and a floor (for pictures).

    Returns:
        ``(model, data)`` after ``mj_forward``.
    """
    import mujoco

    spec = mujoco.MjSpec.from_string(obj.mjcf)
    if scene:
        spec.worldbody.add_light(pos=[2.0, 1.0, 3.0], dir=[-0.5, -0.25, -1.0], diffuse=[0.8] * 3)
        spec.worldbody.add_light(pos=[2.0, -1.5, 2.0], dir=[-1.0, 0.6, -0.6], diffuse=[0.4] * 3)
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[3, 3, 0.1],
            rgba=[0.82, 0.82, 0.8, 1],
            contype=0,
            conaffinity=0,
        )
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def set_open(obj: ArticulatedObject, m, d, fraction: float) -> None:
    """Set the target joint to ``fraction`` of its range and run forward kinematics."""
    import mujoco

    j = m.joint(obj.target_joint)
    d.qpos[m.jnt_qposadr[j.id]] = obj.joint.lower + fraction * (obj.joint.upper - obj.joint.lower)
    mujoco.mj_forward(m, d)


def _ensure_gl() -> None:
    """Pick EGL when nothing was chosen; refuse GLFW without a display.

    MuJoCo reads ``MUJOCO_GL`` once, at its first import. GLFW without a display does not
    fail cleanly (a second attempt aborts the process), so it is refused up front.
    """
    import os
    import sys

    chosen = os.environ.get("MUJOCO_GL", "")
    if "mujoco" not in sys.modules:
        if not chosen:
            os.environ["MUJOCO_GL"] = "egl"
            return
    else:  # what mujoco picked at import, whatever the variable says now
        ctx = getattr(sys.modules["mujoco"], "GLContext", None)
        chosen = getattr(ctx, "__module__", "mujoco.glfw").rsplit(".", 1)[-1]
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if chosen.lower() in ("", "glfw") and not has_display and sys.platform.startswith("linux"):
        raise RuntimeError(
            "offscreen rendering needs MUJOCO_GL=egl (or osmesa) set before "
            "mujoco is imported, or a display for GLFW"
        )


def render_object(
    obj: ArticulatedObject, open_fraction: float = 0.0, width: int = 640, height: int = 480
) -> np.ndarray:
    """Offscreen RGB image of the object seen from the front-left, above.

    Args:
        obj: the object.
        open_fraction: target joint position as a fraction of its range.
        width: image width (pixels).
        height: image height (pixels).

    Returns:
        ``(height, width, 3)`` uint8 image.
    """
    _ensure_gl()
    import mujoco

    m, d = compile_object(obj, scene=True)
    set_open(obj, m, d, open_fraction)
    m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
    m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
    cam = mujoco.MjvCamera()
    lo = d.geom_xpos.min(0)
    hi = d.geom_xpos.max(0)
    cam.lookat[:] = (lo + hi) / 2
    cam.distance = 1.4 * float(np.linalg.norm(hi - lo)) + 0.4
    cam.azimuth = 205.0
    cam.elevation = -22.0
    with mujoco.Renderer(m, height, width) as r:
        r.update_scene(d, camera=cam)
        return r.render().copy()


def _box_corners(center: np.ndarray, half: np.ndarray, rot: np.ndarray) -> np.ndarray:
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return center + (s * half) @ rot.T


def plot_object(obj: ArticulatedObject, path: str | Path, open_fraction: float = 0.0) -> Path:
    """Matplotlib 3D view of the geoms' boxes (target part in red), written as PNG.

    Args:
        obj: the object.
        path: output file.
        open_fraction: target joint position as a fraction of its range.

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    m, d = compile_object(obj)
    set_open(obj, m, d, open_fraction)
    tb = m.body(obj.target_body).id
    faces_idx = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for g in range(m.ngeom):
        half = m.geom_aabb[g, 3:]
        c = d.geom_xpos[g] + d.geom_xmat[g].reshape(3, 3) @ m.geom_aabb[g, :3]
        corners = _box_corners(c, half, d.geom_xmat[g].reshape(3, 3))
        target = int(m.geom_bodyid[g]) == tb
        colour = (0.85, 0.2, 0.2, 0.6) if target else tuple(m.geom_rgba[g, :3]) + (0.25,)
        ax.add_collection3d(
            Poly3DCollection(
                [corners[f] for f in faces_idx],
                facecolor=colour,
                edgecolor=(0, 0, 0, 0.3),
                linewidth=0.3,
            )
        )
    lo, hi = d.geom_xpos.min(0) - 0.1, d.geom_xpos.max(0) + 0.1
    mid, r = (lo + hi) / 2, float((hi - lo).max()) / 2
    ax.set_xlim(mid[0] - r, mid[0] + r)
    ax.set_ylim(mid[1] - r, mid[1] + r)
    ax.set_zlim(max(0.0, mid[2] - r), mid[2] + r)
    ax.set_xlabel("x (front)")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.view_init(elev=20, azim=25)
    j = obj.joint
    p = j.pivot
    ax.quiver(*p, *(0.3 * j.axis), color="b")
    ax.set_title(f"{obj.name} ({obj.kind}, {j.type.name.lower()})", fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def render_png(
    obj: ArticulatedObject, path: str | Path, open_fraction: float = 0.0, backend: str = "auto"
) -> Path:
    """Write a picture of the object: offscreen render, or matplotlib when GL is missing.

    Args:
        obj: the object.
        path: output PNG.
        open_fraction: target joint position as a fraction of its range.
        backend: ``"auto"``, ``"mujoco"`` or ``"matplotlib"``.

    Returns:
        The path written.
    """
    path = Path(path)
    if backend not in ("auto", "mujoco", "matplotlib"):
        raise ValueError(f"backend must be auto, mujoco or matplotlib, got {backend!r}")
    if backend != "matplotlib":
        try:
            img = render_object(obj, open_fraction)
        except Exception:  # no GL context on this machine
            if backend == "mujoco":
                raise
        else:
            import matplotlib.image

            path.parent.mkdir(parents=True, exist_ok=True)
            matplotlib.image.imsave(path, img)
            return path
    return plot_object(obj, path, open_fraction)


def contact_sheet(
    objs: list[ArticulatedObject], path: str | Path, cols: int = 4, open_fraction: float = 0.5
) -> Path:
    """One PNG with each object closed (left) and opened (right), ``cols`` objects a row.

    Needs offscreen rendering (raises when no OpenGL context can be made).

    Args:
        objs: the objects (keep it to a few dozen).
        path: output PNG.
        cols: objects per row.
        open_fraction: opening of the right-hand view, fraction of the joint range.

    Returns:
        The path written.
    """
    import matplotlib.image

    if not objs:
        raise ValueError("contact_sheet needs at least one object")
    if cols < 1:
        raise ValueError(f"cols must be >= 1, got {cols}")
    tiles = [
        np.concatenate(
            [render_object(o, 0.0, 240, 200), render_object(o, open_fraction, 240, 200)], 1
        )
        for o in objs
    ]
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (-len(tiles) % cols)
    rows = [np.concatenate(tiles[i : i + cols], 1) for i in range(0, len(tiles), cols)]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(path, np.concatenate(rows, 0))
    return path
