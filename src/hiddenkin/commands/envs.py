"""Commands of the environments: ``hiddenkin demo`` and ``hiddenkin env check``."""

from __future__ import annotations

import argparse
import time

__all__ = ["register", "check_all"]


def _demo(args: argparse.Namespace) -> int:
    from hiddenkin.commands.demo import run_demo

    summary = run_demo(
        out=args.out,
        robot=args.robot,
        seed=args.seed,
        episode_length=args.steps,
        num_points=args.points,
        num_particles=args.particles,
        use_belief=not args.no_belief,
        belief_every=args.belief_every,
        rerun=args.rerun,
    )
    for role, o in summary["objects"].items():
        extra = ""
        if "belief" in o:
            extra = f", belief: {o['belief']['estimate']['type']}"
        print(
            f"  {role:8s} {o['name']}: looks {o['looks']}, {o['joint_type']} joint, "
            f"success={o['success']}, final q={o['final_q']:.3f} {o['final_q_unit']}{extra}"
        )
    if args.policy != "none":
        from hiddenkin.commands.demo import joint_edit_pair
        from hiddenkin.learning.demo import run_policy_demo

        original, edited, _ = joint_edit_pair(args.seed)
        ck = None if args.policy == "shipped" else args.policy
        expert_q = {role: o["q_curve"][1:] for role, o in summary["objects"].items()}
        pol = run_policy_demo(
            args.out,
            [original, edited],
            ["original", "edited"],
            checkpoint=ck,
            seed=args.seed,
            expert_q=expert_q,
        )
        for role, o in pol["objects"].items():
            print(
                f"  student  {role:8s} {o['name']}: success={o['success']}, final q="
                f"{o['final_q']:.3f}, belief: {o['estimate']['type']}"
            )
        summary["files"] += pol["files"]
    print(f"demo report: {args.out} ({', '.join(summary['files'])})")
    return 0


def check_all(
    robot: str = "gripper", ids: list[str] | None = None, verbose: bool = True
) -> dict[str, str]:
    """Run ``gymnasium.utils.env_checker.check_env`` on every registered id.

    Small clouds and short episodes keep it quick; the checks are about the API.

    Args:
        robot: robot of the checked environments.
        ids: check only these ids (default: every registered one).
        verbose: print one line per id.

    Returns:
        ``{env_id: "ok" | error message}``.
    """
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from hiddenkin.envs.registry import ENV_IDS
    from hiddenkin.sim.tracking import TrackerConfig

    ids = list(ENV_IDS) if not ids else list(ids)
    unknown = [i for i in ids if i not in ENV_IDS]
    if unknown:
        raise ValueError(f"unknown env id(s) {unknown}; registered: {sorted(ENV_IDS)}")
    from hiddenkin.envs.task import rendering_available

    skip_render = not rendering_available()
    if skip_render and verbose:
        print("no display and MUJOCO_GL is not egl/osmesa: skipping the render checks")
    results = {}
    for env_id in ids:
        for mode in ("pointcloud", "state"):
            t0 = time.perf_counter()
            key = f"{env_id} [{mode}]"
            try:
                # an exact tracker: NaN != NaN would fail the checker's determinism test
                env = gym.make(
                    env_id,
                    robot=robot,
                    obs_mode=mode,
                    max_objects=2,
                    num_points=256,
                    num_tracks=16,
                    camera_size=32,
                    episode_length=4,
                    tracker=TrackerConfig.exact(16),
                )
                with warnings.catch_warnings():
                    warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
                    check_env(env.unwrapped, skip_render_check=skip_render)
                env.close()
                results[key] = "ok"
            except Exception as e:  # report every failure, keep checking the others
                results[key] = f"{type(e).__name__}: {e}"
            if verbose:
                print(f"{key:42s} {results[key]}  ({time.perf_counter() - t0:.1f} s)", flush=True)
    return results


def _check(args: argparse.Namespace) -> int:
    results = check_all(args.robot, args.id)
    bad = [k for k, v in results.items() if v != "ok"]
    print(f"{len(results) - len(bad)}/{len(results)} environment checks passed")
    return 1 if bad else 0


def register(subparsers) -> None:
    """Add ``demo`` and ``env`` to the ``hiddenkin`` command line."""
    demo = subparsers.add_parser(
        "demo",
        help="open an ArticuRiddle joint-edit pair with the expert; write a report folder",
        description="Generate an ArticuRiddle pair that looks the same and moves differently, "
        "open both with the privileged expert in the environment, run the articulation "
        "belief on the tracks, and write point-cloud snapshots, opening curves, belief "
        "plots and a JSON summary.",
    )
    demo.add_argument("--out", default="runs/demo", help="report folder (default runs/demo)")
    demo.add_argument("--robot", choices=("gripper", "franka"), default="gripper")
    demo.add_argument("--seed", type=int, default=0, help="picks the pair and seeds episodes")
    demo.add_argument("--steps", type=int, default=200, help="control steps per episode")
    demo.add_argument("--points", type=int, default=4000, help="P, points per cloud")
    demo.add_argument("--particles", type=int, default=200, help="K, belief particles")
    demo.add_argument("--no-belief", action="store_true", help="skip the articulation belief")
    demo.add_argument(
        "--policy",
        default="none",
        help="also run a learned student on the pair: 'shipped' (the packaged "
        "policy), a checkpoint path, or 'none' (default)",
    )
    demo.add_argument(
        "--belief-every",
        type=int,
        default=1,
        help="update the belief on every this many frames (default 1)",
    )
    demo.add_argument(
        "--rerun",
        default=None,
        metavar="FILE.rrd",
        help="also write a Rerun recording of both episodes: clouds, tracks, the belief's "
        "hypotheses and flow, entropy and type probabilities per step (needs pip install "
        "'hiddenkin[viz]'; view with `rerun FILE.rrd`)",
    )
    demo.set_defaults(func=_demo)

    env = subparsers.add_parser("env", help="environment utilities")
    env_sub = env.add_subparsers(dest="env_command", metavar="ENV_COMMAND", required=True)
    check = env_sub.add_parser("check", help="run gymnasium's env checker on every registered id")
    check.add_argument("--robot", choices=("gripper", "franka"), default="gripper")
    check.add_argument(
        "--id",
        action="append",
        default=None,
        metavar="ENV_ID",
        help="check only this id (repeatable; default: all registered ids)",
    )
    check.set_defaults(func=_check)
