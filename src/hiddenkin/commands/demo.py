"""The demo job: an ArticuRiddle joint-edit pair, opened by the privileged expert.

Two objects look the same and move differently (the edit changes the joint, not the
appearance). The scripted expert opens both in ``OpenPartEnv``; the articulation belief
(``hiddenkin.articulation.belief``) watches each episode's tracks. The report folder holds:

- ``pointcloud_<role>.png``: the first and last point clouds of each object, target part
  in red;
- ``opening.png``: the joint opening ``q(t)`` of both objects with the success lines;
- ``belief.png``: belief entropy and type probabilities per step (when the belief is
  available);
- ``summary.json``: success, final opening, steps to success, rewards, belief estimates.

The belief is hooked up through :func:`track_belief` only, so another estimator can be
swapped in there.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.spec import ArticulatedObject
from hiddenkin.envs.config import OpenPartConfig
from hiddenkin.envs.task import OpenPartEnv

__all__ = [
    "EpisodeRecord",
    "joint_edit_pair",
    "run_expert_episode",
    "track_belief",
    "run_demo",
]


@dataclass
class EpisodeRecord:
    """What one expert episode produced.

    Attributes:
        name: object name; role: ``"original"`` or ``"edited"``.
        kind: what the part looks like; joint_type: what it does.
        q: ``(T + 1,)`` joint opening per step (index 0: after reset).
        success: ``(T + 1,)`` success flag per step.
        reward: ``(T,)`` reward per step.
        tracks: ``(T + 1, M, 3)`` tracked target-part points (NaN where unobserved).
        clouds: ``{step: (cloud (P, 6), mask (P,))}`` point-cloud snapshots.
        handle: handle position ``(3,)`` and long direction ``(3,)`` at reset (cues a
            prior may use).
        fault: whether a physics fault ended the episode.
        expert_phase: the expert's last phase.
    """

    name: str
    role: str
    kind: str
    joint_type: int
    q: np.ndarray
    success: np.ndarray
    reward: np.ndarray
    tracks: np.ndarray
    clouds: dict[int, tuple[np.ndarray, np.ndarray]]
    handle: tuple[np.ndarray, np.ndarray]
    fault: bool = False
    expert_phase: str = ""
    belief: dict[str, Any] | None = field(default=None)


def joint_edit_pair(seed: int = 0) -> tuple[ArticulatedObject, ArticulatedObject, str]:
    """An ArticuRiddle pair whose edit changes the joint (same look, other motion).

    Args:
        seed: picks among the joint-edit riddles (``seed % count``).

    Returns:
        ``(original, edited, edit name)``.
    """
    from hiddenkin.assets.procedural import build_object, sample_params
    from hiddenkin.assets.riddle import apply_edit, riddle_entries

    joint = [e for e in riddle_entries() if e.group == "joint"]
    if not joint:
        raise ValueError("ArticuRiddle has no joint-edit entries")
    entry = joint[seed % len(joint)]
    # build this one pair only (riddle_pairs builds every pair up to the index)
    params = sample_params(*entry.original)
    edited = apply_edit(params, entry.edit, entry.name)
    if edited is None:
        raise ValueError(f"riddle edit {entry.edit!r} does not apply to {entry.original}")
    return build_object(params), build_object(edited), entry.edit


def run_expert_episode(
    obj: ArticulatedObject,
    role: str,
    config: OpenPartConfig,
    seed: int,
    snapshot_every: int | None = None,
) -> EpisodeRecord:
    """Run the scripted expert on one object for a full episode.

    Args:
        obj: the object.
        role: label stored in the record.
        config: environment configuration (its ``objects`` is replaced by ``(obj,)``).
        seed: episode seed.
        snapshot_every: also keep the cloud every this many steps (first and last always).

    Returns:
        The episode record.
    """
    from hiddenkin.envs.episode import env_steps, run_episode
    from hiddenkin.experts.scripted import ScriptedExpert
    from hiddenkin.sim.transforms import rotate

    env = OpenPartEnv(config, objects=(obj,), max_objects=None)
    obs, info = env.reset(seed=seed)
    expert = ScriptedExpert(env.scene)
    hp, hq = env.scene.handle_world()
    handle = (np.asarray(hp, float), np.asarray(rotate(hq, np.array([0.0, 0.0, 1.0])), float))
    qs, succ, tracks = [info["q"]], [info["success"]], [obs["tracks"]]
    clouds: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    if "pointcloud" in obs:
        clouds[0] = (obs["pointcloud"], obs["pointcloud_mask"])

    def record(t: int, s) -> None:
        qs.append(qs[-1] if s.fault else s.q)  # a fault holds the last opening
        succ.append(s.success)
        tracks.append(s.obs["tracks"])
        if "pointcloud" in s.obs and snapshot_every and t % snapshot_every == 0:
            clouds[t] = (s.obs["pointcloud"], s.obs["pointcloud_mask"])

    ep = run_episode(
        env_steps(env),
        lambda _obs: np.concatenate(expert.act()),
        config.episode_length,
        obs=obs,
        observers=(record,),
    )
    if "pointcloud" in ep.obs:
        clouds[ep.steps] = (ep.obs["pointcloud"], ep.obs["pointcloud_mask"])
    rec = EpisodeRecord(
        name=obj.name,
        role=role,
        kind=obj.kind,
        joint_type=int(obj.joint.type),
        q=np.asarray(qs),
        success=np.asarray(succ),
        reward=np.asarray(ep.reward),
        tracks=np.stack(tracks),
        clouds=clouds,
        handle=handle,
        fault=ep.fault,
        expert_phase=expert.phase,
    )
    env.close()
    return rec


def track_belief(
    rec: EpisodeRecord,
    prior: str = "geometric",
    num_particles: int = 200,
    seed: int = 0,
    every: int = 1,
    on_frame: Any = None,
) -> dict[str, Any] | None:
    """Run the articulation belief over an episode's tracks.

    The prior sees the first observation: the target part's points of the first cloud
    (or the first tracks when no cloud was recorded) and the handle cue.

    Args:
        rec: the episode (its ``tracks`` drive the updates).
        prior: prior name (``hiddenkin.priors.get_prior``); the uniform prior is the fallback
            when it cannot be built.
        num_particles: ``K``.
        seed: belief randomness.
        every: update on every ``every``-th frame (the readouts are repeated in between).
        on_frame: ``on_frame(t, belief)`` after the prior (``t = 0``) and after every
            update (a Rerun recording logs the belief there).

    Returns:
        ``{"entropy": (T + 1,), "type_probs": (T + 1, 3), "estimate": {...}, "prior": name}``
        as lists, or ``None`` when the belief package is not installed.
    """
    try:
        import torch

        from hiddenkin.articulation.belief import ArticulationBelief
        from hiddenkin.priors import PartObservation, get_prior
    except ImportError:
        return None
    if 0 in rec.clouds:
        cloud, mask = rec.clouds[0]
        part = cloud[mask.astype(bool), :3]
    else:
        part = rec.tracks[0][np.isfinite(rec.tracks[0]).all(1)]
    dt = torch.float64
    obs = PartObservation(
        part_points=torch.as_tensor(part, dtype=dt)[None],
        handle_pos=torch.as_tensor(rec.handle[0], dtype=dt)[None],
        handle_dir=torch.as_tensor(rec.handle[1], dtype=dt)[None],
    )
    gen = torch.Generator().manual_seed(seed)
    try:
        p = get_prior(prior)
        hyp = p.sample(obs, num_particles, gen)
        used = prior
    except (ValueError, RuntimeError):
        p = get_prior("uniform")
        hyp = p.sample(obs, num_particles, gen)
        used = "uniform"
    belief = ArticulationBelief(hyp, seed=seed)
    ent, tp = [float(belief.entropy()[0])], [belief.type_probs()[0].tolist()]
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    if on_frame is not None:
        on_frame(0, belief)
    last = len(rec.tracks) - 1
    for t, frame in enumerate(rec.tracks[1:], start=1):
        if t % every == 0 or t == last:
            belief.update(torch.as_tensor(frame, dtype=dt)[None])
            ent.append(float(belief.entropy()[0]))
            tp.append(belief.type_probs()[0].tolist())
            if on_frame is not None:
                on_frame(t, belief)
        else:
            ent.append(ent[-1])
            tp.append(tp[-1])
    est = belief.estimate()
    return {
        "prior": used,
        "entropy": ent,
        "type_probs": tp,
        "estimate": {
            "type": JointType(int(est.type[0])).name.lower(),
            "type_probs": est.type_probs[0].tolist(),
            "axis": est.axis[0].tolist(),
            "pivot": est.pivot[0].tolist(),
        },
    }


# -- plots ---------------------------------------------------------------------------------
def _plot_clouds(rec: EpisodeRecord, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = sorted(rec.clouds)
    steps = [steps[0], steps[-1]] if len(steps) > 1 else steps
    fig = plt.figure(figsize=(5.2 * len(steps), 4.6))
    for i, t in enumerate(steps):
        cloud, mask = rec.clouds[t]
        m = mask.astype(bool)
        ax = fig.add_subplot(1, len(steps), i + 1, projection="3d")
        ax.scatter(*cloud[~m, :3].T, c=np.clip(cloud[~m, 3:], 0, 1), s=1.5, depthshade=False)
        ax.scatter(*cloud[m, :3].T, c="red", s=2.0, depthshade=False, label="target part")
        ax.set_title(
            f"{rec.role} ({rec.kind}, {JointType(rec.joint_type).name.lower()})"
            f"  t={t}  q={rec.q[min(t, len(rec.q) - 1)]:.2f}"
        )
        ax.set_box_aspect(np.maximum(np.ptp(cloud[:, :3], axis=0), 1e-3))  # true proportions
        ax.view_init(elev=25, azim=200)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_opening(recs: list[EpisodeRecord], config: OpenPartConfig, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(recs), figsize=(5 * len(recs), 3.6), squeeze=False)
    for ax, rec in zip(axes[0], recs, strict=True):
        rev = rec.joint_type == int(JointType.REVOLUTE)
        thr = config.reward.success_door if rev else config.reward.success_drawer
        ax.plot(np.arange(len(rec.q)), rec.q, lw=2)
        ax.axhline(thr, ls="--", c="gray", label="success")
        ax.set_xlabel("control step")
        ax.set_ylabel("q (rad)" if rev else "q (m)")
        ok = "success" if rec.success[-1] else "no success"
        ax.set_title(
            f"{rec.role}: looks {rec.kind}, {JointType(rec.joint_type).name.lower()} ({ok})",
            fontsize=9,
        )
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_belief(recs: list[EpisodeRecord], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(recs), figsize=(5 * len(recs), 5.6), squeeze=False)
    for j, rec in enumerate(recs):
        b = rec.belief
        if b is None:
            continue
        axes[0, j].plot(b["entropy"], lw=2)
        axes[0, j].set_ylabel("belief entropy (nats)")
        axes[0, j].set_title(
            f"{rec.role}: true {JointType(rec.joint_type).name.lower()}", fontsize=9
        )
        tp = np.asarray(b["type_probs"])
        for t in JointType:
            axes[1, j].plot(tp[:, int(t)], lw=2, label=t.name.lower())
        axes[1, j].set_ylim(-0.02, 1.02)
        axes[1, j].set_xlabel("control step")
        axes[1, j].set_ylabel("type probability")
        axes[1, j].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _first_true(x: np.ndarray) -> int | None:
    idx = np.flatnonzero(x)
    return int(idx[0]) if idx.size else None


def run_demo(
    out: str | Path = "runs/demo",
    robot: str = "gripper",
    seed: int = 0,
    episode_length: int = 200,
    num_points: int = 4000,
    num_particles: int = 200,
    use_belief: bool = True,
    belief_every: int = 1,
    progress: bool = True,
    rerun: str | Path | None = None,
) -> dict[str, Any]:
    """Run the demo and write its report folder.

    Args:
        out: report folder (created).
        robot: ``"gripper"`` or ``"franka"``.
        seed: picks the riddle pair and seeds the episodes.
        episode_length: control steps per episode.
        num_points: ``P``.
        num_particles: ``K`` of the belief.
        use_belief: run the articulation belief on the tracks.
        belief_every: update the belief on every this many frames (1: every frame).
        progress: print one line per stage.
        rerun: also write a Rerun recording (``FILE.rrd``) of both episodes: every step's
            cloud, the tracks, the belief's hypotheses, flow, entropy and type
            probabilities (:mod:`hiddenkin.perception.viz`, the ``viz`` extra).

    Returns:
        The summary (also written to ``summary.json``).
    """
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    def say(msg: str) -> None:
        if progress:
            print(f"[demo {time.perf_counter() - t0:5.1f}s] {msg}", flush=True)

    recording = None
    if rerun is not None:  # opened first: a missing rerun-sdk or a bad path fails at once
        from hiddenkin.perception.viz import open_recording

        recording = open_recording(rerun, name="hiddenkin demo")
    original, edited, edit = joint_edit_pair(seed)
    say(f"riddle pair: {original.name} vs {edited.name} (edit: {edit})")
    config = OpenPartConfig(
        robot=robot,
        objects=(original,),
        obs_mode="pointcloud",
        num_points=num_points,
        episode_length=episode_length,
    )
    recs = []
    for role, obj in (("original", original), ("edited", edited)):
        rec = run_expert_episode(
            obj, role, config, seed, snapshot_every=1 if recording is not None else None
        )
        say(
            f"{role}: {JointType(rec.joint_type).name.lower()} joint, final q = {rec.q[-1]:.3f},"
            f" success = {bool(rec.success[-1])}"
        )
        on_frame = None
        if recording is not None:
            recording.prefix = f"{role}/"
            for t, (cloud, mask) in sorted(rec.clouds.items()):
                recording.log_env_cloud(t, cloud, mask)
            for t, frame in enumerate(rec.tracks):
                recording.log_tracks(t, frame)

            def on_frame(t: int, belief, rec=rec) -> None:
                recording.log_belief(t, belief, rec.tracks[t], float(belief.entropy()[0]))

        if use_belief:
            rec.belief = track_belief(
                rec, num_particles=num_particles, seed=seed, every=belief_every, on_frame=on_frame
            )
            if rec.belief is not None:
                say(
                    f"{role}: belief says {rec.belief['estimate']['type']} "
                    f"(p = {[round(p, 3) for p in rec.belief['estimate']['type_probs']]})"
                )
        recs.append(rec)
    files = [str(_plot_clouds(r, out / f"pointcloud_{r.role}.png")) for r in recs]
    files.append(str(_plot_opening(recs, config, out / "opening.png")))
    if any(r.belief is not None for r in recs):
        files.append(str(_plot_belief(recs, out / "belief.png")))
    if recording is not None:
        recording.close()
        files.append(str(recording.path))
        say(f"Rerun recording: {recording.path} (view with `rerun {recording.path}`)")
    summary: dict[str, Any] = {
        "robot": robot,
        "seed": seed,
        "edit": edit,
        "episode_length": episode_length,
        "belief_every": belief_every if use_belief else None,
        "objects": {},
        "files": [Path(f).name for f in files] + ["summary.json"],
    }
    for r in recs:
        rev = r.joint_type == int(JointType.REVOLUTE)
        entry = {
            "name": r.name,
            "looks": r.kind,
            "joint_type": JointType(r.joint_type).name.lower(),
            "success": bool(r.success[-1]),
            "final_q": float(r.q[-1]),
            "final_q_unit": "rad" if rev else "m",
            "final_opening_deg": float(math.degrees(r.q[-1])) if rev else None,
            "steps_to_success": _first_true(r.success),
            "return": float(r.reward.sum()),
            "fault": r.fault,
            "expert_phase": r.expert_phase,
            "q_curve": [round(float(v), 5) for v in r.q],
        }
        if r.belief is not None:
            entry["belief"] = r.belief
        summary["objects"][r.role] = entry
    summary["wall_s"] = round(time.perf_counter() - t0, 2)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    say(f"report written to {out.resolve()}")
    return summary
