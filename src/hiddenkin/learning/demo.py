"""The learned policy on an ArticuRiddle pair: opening curves and the flow on the cloud.

Both objects of a joint-edit pair (same look, other joint) are opened side by side by the
student of a checkpoint (the shipped ``cpu``-preset ``ours`` policy by default), each in
its own environment of the policy's wrapper, with its belief updated from the tracks.
Written next to the expert demo's files:

- ``policy_opening.png``: the joint opening against the step, both objects, with the
  scripted expert's curves when given;
- ``policy_flow.png``: the cloud the policy sees (robot-base frame, seen from above) at a
  few steps, with the flow channels drawn as arrows on the target part;
- ``policy_summary.json``: success, final opening and the belief's final estimate.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["run_policy_demo"]


def run_policy_demo(
    out: str | Path,
    objects: list,
    roles: list[str],
    checkpoint: str | Path | None = None,
    seed: int = 0,
    steps: int | None = None,
    expert_q: dict[str, list[float]] | None = None,
    snapshots: int = 4,
) -> dict[str, Any]:
    """Run the student on ``objects`` (one environment each) and write the report files.

    Args:
        out: report folder.
        objects: the objects (an ArticuRiddle pair).
        roles: a name per object (``"original"``, ``"edited"``).
        checkpoint: a policy checkpoint (default: the shipped policy).
        seed: episode seed.
        steps: control steps (default: the policy's episode length).
        expert_q: the expert's opening curves per role, drawn for comparison.
        snapshots: cloud snapshots per object in ``policy_flow.png``.

    Returns:
        The summary (also in ``policy_summary.json``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hiddenkin.articulation.joints import JointType
    from hiddenkin.learning.policy import StudentPolicy, shipped_policy_path
    from hiddenkin.learning.wrapper import BeliefVecEnv

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ck = Path(checkpoint) if checkpoint is not None else shipped_policy_path()
    policy = StudentPolicy.load(ck)
    cfg = policy.config
    n = len(objects)
    t_max = int(steps or cfg.env.episode_length)
    cfg = dataclasses.replace(
        cfg,
        env=dataclasses.replace(cfg.env, num_envs=n, episode_length=t_max),
        belief=cfg.belief.evaluated(),
    )
    env = BeliefVecEnv(
        cfg, seed=seed, objects=list(objects), terminate_on_success=False, teacher=None
    )
    td = env.reset_to(list(range(n)), [seed + i for i in range(n)])
    keep = set(np.linspace(0, t_max - 1, snapshots).round().astype(int).tolist())
    shots: dict[int, Any] = {}
    records: dict[int, Any] = {}
    for t in range(t_max):
        if t in keep:
            shots[t] = (td["points"].numpy().copy(), env._raw["pointcloud_mask"].copy())
        td, _, _, extras = env.step(policy.act(td))
        for r in extras["episodes"]:
            records.setdefault(r.env, r)
    env.close()
    summary: dict[str, Any] = {
        "checkpoint": str(ck),
        "method": cfg.method,
        "iteration": policy.iteration,
        "objects": {},
    }
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for i, role in enumerate(roles):
        r = records[i]
        rev = r.joint_type == int(JointType.REVOLUTE)
        scale, unit = (180 / math.pi, "deg") if rev else (100.0, "cm")
        ax.plot(
            np.array(r.q_trace) * scale,
            label=f"{role} ({'door' if rev else 'drawer'}, {unit}): student",
        )
        if expert_q and role in expert_q:
            ax.plot(np.array(expert_q[role]) * scale, ls=":", label=f"{role}: expert")
        est = r.estimate
        summary["objects"][role] = {
            "name": r.object,
            "joint_type": JointType(r.joint_type).name.lower(),
            "success": r.success,
            "final_q": r.opening,
            "estimate": {
                "type": JointType(int(est.type[0])).name.lower(),
                "type_probs": [round(float(v), 4) for v in est.type_probs[0]],
            },
        }
    ax.axhline(30.0, c="k", ls="--", lw=0.8)
    ax.axhline(20.0, c="gray", ls="--", lw=0.8)
    ax.set_xlabel("step")
    ax.set_ylabel("opening (deg for doors, cm for drawers)")
    ax.legend(fontsize=7)
    ax.set_title(f"student ({cfg.method}) on the riddle pair")
    fig.tight_layout()
    fig.savefig(out / "policy_opening.png", dpi=110)
    plt.close(fig)
    ts = sorted(shots)
    fig, axes = plt.subplots(n, len(ts), figsize=(3.2 * len(ts), 3.2 * n), squeeze=False)
    for j, t in enumerate(ts):
        pts, mask = shots[t]
        for i in range(n):
            a = axes[i, j]
            p = pts[i]
            m = mask[i].astype(bool)
            a.scatter(p[~m, 0], p[~m, 1], s=2, c=np.clip(p[~m, 3:6], 0, 1))
            a.scatter(p[m, 0], p[m, 1], s=4, c="tab:red")
            if p.shape[1] == 9:
                a.quiver(
                    p[m, 0], p[m, 1], p[m, 6], p[m, 7], color="tab:blue", scale=12, width=0.004
                )
            a.set_title(f"{roles[i]}, step {t}", fontsize=8)
            a.set_aspect("equal")
            a.tick_params(labelsize=6)
    fig.suptitle("policy input O'_t from above: part in red, flow arrows in blue", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "policy_flow.png", dpi=100)
    plt.close(fig)
    (out / "policy_summary.json").write_text(json.dumps(summary, indent=1))
    summary["files"] = ["policy_opening.png", "policy_flow.png", "policy_summary.json"]
    return summary
