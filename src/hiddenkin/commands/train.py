"""``hiddenkin train`` and ``hiddenkin recipes``: train a named recipe, or a setup of flags.

``hiddenkin train --recipe NAME --seed N --out DIR`` trains the recipe
(:mod:`hiddenkin.learning.recipes`); every flag below overrides one field of it. Without
``--recipe`` the flags describe the run over the preset (``--method``, ``--stage``, ...).
``hiddenkin train --out DIR --resume`` continues the run in ``DIR`` to the target it was
started with; a flag given there changes its stored configuration only where it may
(the iteration target, the checkpoint interval, the device) and is refused elsewhere.

The flags are derived from the configuration dataclasses (their types, defaults and help
come from the fields), so each field is described in one place.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hiddenkin.commands.argtypes import (
    ROBOT_HELP,
    add_override_flags,
    given_overrides,
    int_range,
)

__all__ = ["register", "train", "recipes", "train_config"]

_RESUMABLE = {
    "ppo.iterations",
    "dagger.iterations",
    "ppo.save_interval",
    "dagger.save_interval",
    "eval_interval",
    "eval_objects",
}
"""Fields a ``--resume`` may change: how far the run goes, how often it checkpoints and
evaluates (the device and the threads are not part of what it trains either)."""

_DESTS: dict[str, dict[str, str]] = {}
"""``{section: {argparse dest: field}}`` of the derived flags (filled by ``register``)."""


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


def _nested(args: argparse.Namespace, stage: str) -> dict:
    """The given flags as nested ``TrainConfig`` overrides; the stage-loop flags
    (``--iterations``, ``--steps-per-env``, ``--save-interval``, ``--lr``) go to ``stage``."""
    over: dict = {}
    for section, dests in _DESTS.items():
        got = given_overrides(args, dests)
        if not got:
            continue
        if section == "top":
            over.update(got)
            continue
        if section == "loop":
            section = stage
            if "learning_rate" in got and stage == "ppo":
                got["actor_lr"] = got.pop("learning_rate")
        other = {"dagger": "ppo", "ppo": "dagger"}.get(section)
        if other == stage:
            flags = ", ".join("--" + f.replace("_", "-") for f in got)
            verb = "is" if len(got) == 1 else "are"
            raise ValueError(f"{flags} {verb} for --stage {section}")
        over.setdefault(section, {}).update(got)
    ee, grip = getattr(args, "ee_site", None), getattr(args, "gripper_actuators", None)
    if "robot" in over.get("env", {}) or ee or grip:
        from hiddenkin.sim.robots import check_robot, robot_spec

        robot = over.get("env", {}).get("robot")
        if robot is None:
            raise ValueError(
                "--ee-site and --gripper-actuators are an arm's: give --robot PATH.xml"
            )
        over["env"]["robot"] = check_robot(robot_spec(robot, ee, grip))
    return over


def _top(args: argparse.Namespace, name: str):
    """A given ``TrainConfig`` top-level flag (``None``: not given)."""
    return getattr(args, f"top.{name}", None)


def _resumed_config(args: argparse.Namespace):
    """The stored configuration of the run in ``--out`` with the given flags applied
    (only :data:`_RESUMABLE` fields may change)."""
    from hiddenkin.learning.config import config_from_dict, config_to_dict
    from hiddenkin.learning.recipes import flat_fields

    stored_path = Path(args.out) / "config.json"
    if not stored_path.is_file():
        raise FileNotFoundError(f"--resume: {args.out} holds no run (no config.json)")
    stored = config_from_dict(json.loads(stored_path.read_text()), stored=True)
    if args.recipe is not None:
        from hiddenkin.learning.recipes import get_recipe

        tag = get_recipe(args.recipe).tag
        if tag != stored.recipe:
            raise ValueError(f"--resume: {args.out} is a run of {stored.recipe or 'no recipe'!r}")
    if args.seed is not None and args.seed != stored.seed:
        raise ValueError(f"--resume: {args.out} is a run of seed {stored.seed}, not {args.seed}")
    if args.preset is not None and args.preset != stored.preset:
        raise ValueError(f"--resume: {args.out} is a {stored.preset}-preset run")
    over = _nested(args, _top(args, "stage") or stored.stage)
    have = flat_fields(config_to_dict(stored))
    given = flat_fields(json.loads(json.dumps(over)))
    changed = {k: v for k, v in given.items() if have.get(k) != v}
    refused = sorted(set(changed) - _RESUMABLE - {"device"})
    if refused:
        what = ", ".join(f"{k} ({have.get(k)!r} stored, {changed[k]!r} given)" for k in refused)
        raise ValueError(
            f"--resume keeps the run's configuration; these flags change it: {what}. "
            f"Start a new run in another --out instead"
        )
    d = config_to_dict(stored)
    for k, v in changed.items():
        if "." in k:
            section, name = k.split(".")
            d[section][name] = v
        else:
            d[k] = v
    return config_from_dict(d)


def train_config(args: argparse.Namespace):
    """The configuration ``hiddenkin train`` runs with these arguments."""
    from hiddenkin.learning.config import preset
    from hiddenkin.learning.recipes import get_recipe, parent_checkpoint, recipe_config

    if args.resume:
        return _resumed_config(args)
    seed = 0 if args.seed is None else args.seed
    preset_name = args.preset or "cpu"
    if args.recipe is None:
        stage = _top(args, "stage") or "dagger"
        over = _nested(args, stage)
        over.setdefault("stage", stage)
        return preset(preset_name, **over, seed=seed)
    r = get_recipe(args.recipe)
    if _top(args, "stage") not in (None, r.stage):
        raise ValueError(f"--stage {_top(args, 'stage')}: recipe {r.name!r} is a {r.stage} recipe")
    if _top(args, "method") not in (None, r.config.get("method", "ours")):
        raise ValueError(f"--method {_top(args, 'method')}: recipe {r.name!r} trains another")
    over = _nested(args, r.stage)
    if r.stage == "ppo" and "init" not in over.get("ppo", {}):
        from hiddenkin.learning.policy import SHIPPED_POLICY

        init = parent_checkpoint(r, seed)
        shipped = Path(init).resolve() == SHIPPED_POLICY.resolve()
        over.setdefault("ppo", {})["init"] = "shipped" if shipped else init
    return recipe_config(r, seed, preset_name=preset_name, overrides=over)


def train(args: argparse.Namespace) -> int:
    import torch

    from hiddenkin.learning.runner import make_runner

    torch.set_num_threads(max(1, int(args.threads)))
    cfg = train_config(args)
    rollout = None
    if args.rollout_workers is not None:
        if args.backend != "ray":
            raise ValueError("--rollout-workers needs --backend ray")
        from hiddenkin.learning.rollout import RolloutSpec, require_ray

        require_ray()
        rollout = RolloutSpec(workers=args.rollout_workers, address=args.address)
    elif args.address is not None:
        raise ValueError("--address needs --backend ray --rollout-workers N")
    runner = make_runner(cfg, args.out, resume=args.resume, rollout=rollout)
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


def recipes(args: argparse.Namespace) -> int:
    """List the recipes: name, version, protocol, stage, parent, committed seeds."""
    from hiddenkin.learning.recipes import committed, get_recipe, recipe_names

    if args.check:
        from hiddenkin.learning.recipes import check_manifest, load_manifest

        problems = check_manifest(args.manifest)
        for p in problems:
            print(p)
        n = len(load_manifest(args.manifest))
        print(f"{n} committed checkpoint(s), {len(problems)} problem(s)")
        return 1 if problems else 0
    rows = []
    for name in recipe_names():
        r = get_recipe(name)
        seeds = sorted(committed(name, args.manifest))
        rows.append(
            {
                "name": r.name,
                "version": r.version,
                "protocol": r.protocol,
                "stage": r.stage,
                "parent": r.parent,
                "committed_seeds": seeds,
                "summary": r.summary,
            }
        )
    if args.json:
        for row in rows:
            print(json.dumps(row))
        return 0
    w = max(len(r["name"]) for r in rows)
    print(f"{'recipe':<{w}}  ver  protocol  stage   seeds  summary")
    for r in rows:
        seeds = ",".join(map(str, r["committed_seeds"])) or "-"
        print(
            f"{r['name']:<{w}}  {r['version']:>3}  {r['protocol']:<8}  {r['stage']:<6}  "
            f"{seeds:<5}  {r['summary']}"
        )
    print(
        "\ntrain one: hiddenkin train --recipe NAME --seed N --out DIR "
        "(seeds: the committed checkpoints, results/manifest.json)"
    )
    return 0


def _add_flags(p: argparse.ArgumentParser) -> None:
    """The configuration flags, derived from the dataclasses (one place per field)."""
    from hiddenkin.learning.config import (
        DEPTH_SENSORS,
        INFO_SIGNALS,
        METHODS,
        STAGES,
        STALL_SOURCES,
        TEACHERS,
        BeliefSettings,
        DaggerConfig,
        EnvSettings,
        PPOConfig,
        TrainConfig,
    )

    top = p.add_argument_group("the run (over the recipe or the preset)")
    _DESTS["top"] = add_override_flags(
        top,
        TrainConfig,
        {
            "method": {"choices": METHODS},
            "stage": {
                "choices": STAGES,
                "help": "dagger: distil the teacher; ppo: fine-tune a distilled student "
                "(--init) with RL",
            },
            "teacher": {"choices": TEACHERS},
            "teacher_turn_after": {"metavar": "RAD"},
            "device": {},
            "eval_interval": {},
            "eval_objects": {},
        },
        dest_prefix="top.",
    )
    env = p.add_argument_group("environments (EnvSettings)")
    _DESTS["env"] = add_override_flags(
        env,
        EnvSettings,
        {
            "robot": {"metavar": "NAME|PATH.xml", "help": ROBOT_HELP},
            "num_envs": {"aliases": ["--envs"]},
            "num_points": {"aliases": ["--points"]},
            "max_objects": {},
            "episode_length": {},
            "splits": {
                "type": _split_list,
                "help": "training splits, comma-separated (train_slider adds doors that "
                "slide sideways, train_edit ArticuRiddle's edits of other training "
                "objects; both outside the paper's protocol); a split named n times is "
                "drawn from n times as often",
            },
            "stall_memory": {},
            "stall_source": {"choices": STALL_SOURCES},
            "depth_sensor": {"choices": DEPTH_SENSORS},
        },
        dest_prefix="env.",
    )
    env.add_argument(
        "--ee-site", default=None, metavar="SITE", help="with --robot PATH.xml: its ee site"
    )
    env.add_argument(
        "--gripper-actuators",
        default=None,
        metavar="A[,B]",
        help="with --robot PATH.xml: its gripper's actuators (docs/robots.md)",
    )
    belief = p.add_argument_group("belief (BeliefSettings)")
    _DESTS["belief"] = add_override_flags(
        belief,
        BeliefSettings,
        {"num_particles": {"aliases": ["--particles"]}},
        dest_prefix="belief.",
    )
    loop = p.add_argument_group("the stage's loop (DaggerConfig or PPOConfig)")
    _DESTS["loop"] = add_override_flags(
        loop,
        DaggerConfig,
        {
            "iterations": {
                "help": "total iterations of the stage, its target (default: the recipe's, "
                "else DAgger 600, PPO 100)"
            },
            "num_steps_per_env": {"aliases": ["--steps-per-env"]},
            "save_interval": {},
            "learning_rate": {
                "aliases": ["--lr"],
                "help": "learning rate (DAgger's Adam, default 1e-3; PPO: the actor's, 1e-4)",
            },
        },
        dest_prefix="loop.",
    )
    dag = p.add_argument_group("--stage dagger (DaggerConfig)")
    _DESTS["dagger"] = add_override_flags(
        dag,
        DaggerConfig,
        {
            "updates_per_iteration": {"aliases": ["--updates"]},
            "beta_decay": {},
            "buffer_size": {"aliases": ["--buffer"]},
            "action_weights": {
                "type": _weights,
                "help": "weights of the 7 action components' squared errors in the "
                "behaviour loss, comma-separated (translation 3, rotation 3, gripper 1)",
            },
        },
        dest_prefix="dagger.",
    )
    from hiddenkin.learning.actions import DeltaActionConfig

    act = p.add_argument_group("the action (DeltaActionConfig)")
    _DESTS["actions"] = add_override_flags(
        act,
        DeltaActionConfig,
        {
            "pull": {
                "action": "store_const",
                "const": True,
                "help": "an eighth action component: a pull along the belief's predicted "
                "motion at the hand",
            }
        },
        dest_prefix="actions.",
    )
    ppo = p.add_argument_group("--stage ppo (PPOConfig)")
    _DESTS["ppo"] = add_override_flags(
        ppo,
        PPOConfig,
        {
            "init": {
                "help": "the distilled student to start from: a policy.pt, or 'shipped' "
                "(a recipe's default: its parent's committed checkpoint of the same seed)"
            },
            "info_signal": {"choices": INFO_SIGNALS},
            "info_weight": {},
            "da_weight": {},
            "da_decay": {},
            "reward_scale": {},
        },
        dest_prefix="ppo.",
    )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train the point-cloud student: a named recipe (hiddenkin recipes), or flags",
        description="Train a recipe (hiddenkin train --recipe NAME --seed N --out DIR; every "
        "flag overrides one field), or a setup of flags over the preset. --resume continues "
        "the run in --out to the target it was started with.",
    )
    p.add_argument(
        "--recipe",
        default=None,
        help="a recipe name (hiddenkin recipes) or a recipe file PATH.toml",
    )
    p.add_argument("--seed", type=int, default=None, help="seed of the run (default 0)")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out to the target it was started with",
    )
    p.add_argument("--preset", default=None, choices=["cpu", "paper"], help="default: cpu")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    p.add_argument(
        "--rollout-workers",
        dest="rollout_workers",
        type=int_range(1, 1024),
        default=None,
        help="--backend ray: step the environments in N Ray actors (the policy and the "
        "learner stay here; pip install 'hiddenkin[dist]')",
    )
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="rollouts")
    p.add_argument(
        "--address",
        default=None,
        metavar="auto|HOST:PORT",
        help="--backend ray: the Ray cluster to join (default: start a local one)",
    )
    _add_flags(p)
    p.set_defaults(func=train)

    r = sub.add_parser("recipes", help="list the training recipes and their checkpoints")
    r.add_argument("--json", action="store_true", help="one JSON line per recipe")
    r.add_argument(
        "--check",
        action="store_true",
        help="check the manifest: every file there with its sha256, trained by its recipe",
    )
    r.add_argument(
        "--manifest", default=None, help="results manifest (default: results/manifest.json)"
    )
    r.set_defaults(func=recipes)
