"""``hiddenkin train``: distil the privileged teacher into the point-cloud student
(``--stage dagger``), or fine-tune a distilled student with PPO and the information
reward (``--stage ppo --init RUN/policy.pt``)."""

from __future__ import annotations

import argparse

__all__ = ["register", "train"]


def _given(args: argparse.Namespace, **keys: str) -> dict:
    """``{config field: value}`` of the flags (``flag_dest=field``) that were given."""
    return {
        key: getattr(args, flag) for flag, key in keys.items() if getattr(args, flag) is not None
    }


def _split_list(text: str) -> tuple[str, ...]:
    """``--splits``: comma-separated training split names, each a known split."""
    from hiddenkin.assets.split_table import SPLITS

    names = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [n for n in names if n not in SPLITS]
    if not names or bad:
        raise argparse.ArgumentTypeError(
            f"unknown split(s) {bad or [text]}; choose from {', '.join(SPLITS)}"
        )
    return names


def _weights(text: str) -> tuple[float, ...]:
    """``--action-weights``: seven comma-separated weights (``check_action_weights``)."""
    from hiddenkin.learning.config import check_action_weights

    try:
        w = tuple(float(t) for t in text.split(","))
        check_action_weights(w)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected 7 comma-separated weights >= 0, not all 0 (translation 3, rotation 3, "
            f"gripper 1), got {text!r}"
        ) from None
    return w


def train(args: argparse.Namespace) -> int:
    import torch

    from hiddenkin.learning.config import preset
    from hiddenkin.learning.runner import make_runner

    torch.set_num_threads(max(1, int(args.threads)))
    over: dict = {"method": args.method, "seed": args.seed, "stage": args.stage}
    over["env"] = {
        "robot": args.robot,
        **_given(
            args,
            envs="num_envs",
            points="num_points",
            max_objects="max_objects",
            episode_length="episode_length",
            splits="splits",
            stall_memory="stall_memory",
            stall_source="stall_source",
        ),
    }
    loop = _given(
        args,
        iterations="iterations",
        steps_per_env="num_steps_per_env",
        save_interval="save_interval",
    )
    ppo_only = _given(
        args,
        init="init",
        info_signal="info_signal",
        info_weight="info_weight",
        da_weight="da_weight",
        reward_scale="reward_scale",
    )
    if args.stage == "ppo" and args.action_weights is not None:
        raise ValueError("--action-weights is for --stage dagger (the behaviour loss)")
    if args.stage == "ppo":
        over["ppo"] = {**loop, **_given(args, lr="actor_lr"), **ppo_only}
    elif ppo_only:
        raise ValueError(
            "--init, --info-signal, --info-weight, --da-weight and --reward-scale are for "
            "--stage ppo"
        )
    else:
        dag = {
            **loop,
            **_given(
                args,
                updates="updates_per_iteration",
                beta_decay="beta_decay",
                buffer="buffer_size",
                lr="learning_rate",
                action_weights="action_weights",
            ),
        }
        if dag:
            over["dagger"] = dag
    if args.particles is not None:
        over["belief"] = {"num_particles": args.particles}
    if args.teacher is not None:
        over["teacher"] = args.teacher
    if args.teacher_turn_after is not None:
        over["teacher_turn_after"] = args.teacher_turn_after
    if args.device is not None:
        over["device"] = args.device
    cfg = preset(args.preset, **over)
    runner = make_runner(cfg, args.out, resume=args.resume)
    try:
        last = runner.learn()
    finally:
        runner.close()
    what = (
        f"reward {last.get('reward', float('nan')):.3f}"
        if cfg.stage == "ppo"
        else f"loss {last.get('behavior', float('nan')):.4f}"
    )
    print(f"trained {runner.iteration} iterations: {args.out}/policy.pt ({what})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train", help="train the point-cloud student (DAgger from the teacher, then PPO)"
    )
    p.add_argument(
        "--method",
        default="ours",
        choices=["ours", "partmanip", "obs-flow", "nap-wo-post", "latent"],
    )
    p.add_argument(
        "--stage",
        default="dagger",
        choices=["dagger", "ppo"],
        help="dagger: distil the teacher; ppo: fine-tune a distilled student (--init) with RL",
    )
    p.add_argument(
        "--init",
        default=None,
        help="--stage ppo: the distilled student to start from (a policy.pt, or 'shipped')",
    )
    p.add_argument(
        "--info-signal",
        dest="info_signal",
        default=None,
        choices=["info_gain", "kl", "dq", "none"],
        help="--stage ppo: the interaction term of the reward (default: info_gain, the "
        "belief's entropy drop)",
    )
    p.add_argument(
        "--info-weight", dest="info_weight", type=float, default=None, help="lambda_i (0.1)"
    )
    p.add_argument(
        "--da-weight",
        dest="da_weight",
        type=float,
        default=None,
        help="--stage ppo: weight of the teacher regulariser lambda_DA (1.0; 0: pure PPO)",
    )
    p.add_argument(
        "--reward-scale",
        dest="reward_scale",
        type=float,
        default=None,
        help="--stage ppo: factor on the reward the critic learns (1.0)",
    )
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    p.add_argument("--robot", default="franka", choices=["franka", "gripper"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--iterations", type=int, default=None, help="total iterations")
    p.add_argument("--envs", type=int, default=None, help="environments (preset's otherwise)")
    p.add_argument("--points", type=int, default=None, help="cloud points P")
    p.add_argument("--particles", type=int, default=None, help="belief particles K")
    p.add_argument(
        "--splits",
        type=_split_list,
        default=None,
        help="training splits, comma-separated (default train_door,train_drawer, the "
        "paper's; train_slider adds doors that slide sideways, outside its protocol); a "
        "split named n times is drawn from n times as often",
    )
    p.add_argument(
        "--stall-memory",
        dest="stall_memory",
        type=int,
        default=None,
        help="steps of motion (what: --stall-source) appended to the proprioception "
        "(0: off, the preset's default)",
    )
    p.add_argument(
        "--stall-source",
        dest="stall_source",
        choices=["hand", "part"],
        default=None,
        help="what the --stall-memory window remembers: the hand's commanded and achieved "
        "motion, or the tracked part's own motion and how long the fingers were closed",
    )
    p.add_argument("--max-objects", dest="max_objects", type=int, default=None)
    p.add_argument("--episode-length", dest="episode_length", type=int, default=None)
    p.add_argument("--steps-per-env", dest="steps_per_env", type=int, default=None)
    p.add_argument("--updates", type=int, default=None, help="minibatch steps per iteration")
    p.add_argument("--save-interval", dest="save_interval", type=int, default=None)
    p.add_argument(
        "--beta-decay",
        dest="beta_decay",
        type=float,
        default=None,
        help="per-iteration decay of the teacher-execution probability",
    )
    p.add_argument("--buffer", type=int, default=None, help="samples in the DAgger buffer")
    p.add_argument("--lr", type=float, default=None, help="learning rate (preset's otherwise)")
    p.add_argument(
        "--action-weights",
        dest="action_weights",
        type=_weights,
        default=None,
        help="--stage dagger: weights of the 7 action components' squared errors in the "
        "behaviour loss, comma-separated (translation 3, rotation 3, gripper 1; default all 1)",
    )
    p.add_argument(
        "--teacher",
        default=None,
        choices=["state", "scripted"],
        help="labelling teacher (default: state)",
    )
    p.add_argument(
        "--teacher-turn-after",
        dest="teacher_turn_after",
        type=float,
        default=None,
        metavar="RAD",
        help="the state teacher's holding label ramps its lead of the hand's turn in from "
        "none at the closed door to all of it at this door angle (rad; default 0: it leads "
        "from the first step)",
    )
    p.add_argument("--device", default=None, help="cpu or cuda (preset's otherwise)")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    p.set_defaults(func=train)
