"""What the experiments share: where the repository's outputs live, the students of a row
(named by recipe, through the results manifest, or given as checkpoint paths), and
episodes started the way the evaluation harness starts them.

A row is named by its training recipe (``hiddenkin recipes``): ``ours``, ``ours-stall8``,
``partmanip-sliders24``. Its students are the recipe's committed checkpoints
(:func:`hiddenkin.learning.recipes.committed`, one per training seed), unless the command
line gives them (``--checkpoint ROW=PATH[,PATH...]``, each a ``policy.pt``, a run folder
or ``shipped``). A row whose recipe has no committed checkpoint at a seed it needs stops
the script before any work, with the ``hiddenkin train --recipe ...`` commands that train
them. In the tables and episode folders of the evaluation a row is its harness name,
``METHOD@VARIANT`` (:func:`harness_row`: ``ours-stall8`` runs as ``ours@stall8``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from hiddenkin.eval.manipulation import episode_seed
from hiddenkin.eval.rows import LEARNED
from hiddenkin.learning.policy import shipped_policy_path
from hiddenkin.learning.recipes import committed, get_recipe, recipe_names

__all__ = [
    "ROOT",
    "RESULTS",
    "RUNS",
    "SEEDS",
    "Row",
    "harness_row",
    "recipe_name",
    "checkpoint_path",
    "parse_checkpoints",
    "parse_row_checkpoints",
    "row_checkpoints",
    "objects_with_handles",
    "eval_config",
    "start_episodes",
    "append_line",
]

ROOT = Path(__file__).resolve().parents[1]
"""The repository root (``experiments/`` sits at its top)."""

RESULTS = ROOT / "results" / "manipulation_cpu"
"""Where the experiments' recorded outputs (``.md``, ``.jsonl``) live."""

RUNS = ROOT / "runs"
"""Where their episodes and caches go (not kept)."""

SEEDS = (0, 1, 2)
"""The training seeds of a row; evaluation seed ``s`` runs the student of training ``s``."""


@dataclass(frozen=True)
class Row:
    """A row of students: a recipe, or a recipe trained with flags over it.

    Attributes:
        name: the row's name (a recipe's name, or a name of its own for ``train``).
        train: for a row that is no recipe of its own, how its students are trained
            (shown when they are not given); empty: the recipe ``name``.
    """

    name: str
    train: str = ""

    @property
    def harness(self) -> str:
        return harness_row(self.name)


def harness_row(name: str) -> str:
    """The evaluation harness's row of a recipe-named row: the learned method it starts with,
    then ``@`` and the rest (``ours`` -> ``ours``, ``ours-stall8`` -> ``ours@stall8``,
    ``partmanip-sliders24`` -> ``partmanip@sliders24``). A name already of that form is
    kept.

    Raises:
        ValueError: the name starts with no learned method.
    """
    if "@" in name:
        return name
    for method in sorted(LEARNED, key=len, reverse=True):
        if name == method:
            return name
        if name.startswith(method + "-"):
            return f"{method}@{name[len(method) + 1 :]}"
    raise ValueError(f"row {name!r} starts with none of the learned methods {', '.join(LEARNED)}")


def recipe_name(row: str) -> str:
    """The recipe-style name of a row given as ``METHOD@VARIANT`` (``ours@stall8`` ->
    ``ours-stall8``); a recipe-style name is kept."""
    return row.replace("@", "-", 1)


def checkpoint_path(spec: str | Path) -> Path:
    """A student's checkpoint: ``shipped`` (the package's), a run folder (its
    ``policy.pt``) or a checkpoint file.

    Raises:
        SystemExit: there is no checkpoint there.
    """
    if str(spec) == "shipped":
        return shipped_policy_path()
    path = Path(spec)
    if path.is_dir():
        path = path / "policy.pt"
    if not path.is_file():
        raise SystemExit(f"no checkpoint at {path} (give a policy.pt, a run folder or 'shipped')")
    return path


def parse_checkpoints(text: str) -> list[Path]:
    """``PATH[,PATH...]``: one checkpoint per training seed (:func:`checkpoint_path`)."""
    return [checkpoint_path(t.strip()) for t in text.split(",") if t.strip()]


def parse_row_checkpoints(items: Iterable[str]) -> dict[str, list[Path]]:
    """``ROW=PATH[,PATH...]`` items (``--checkpoint``) as ``{row: [checkpoint per seed]}``
    (rows in recipe style: ``ours@stall8=...`` is the row ``ours-stall8``)."""
    out: dict[str, list[Path]] = {}
    for item in items:
        row, eq, paths = item.partition("=")
        if not eq or not row or not paths:
            raise SystemExit(f"--checkpoint {item!r}: expected ROW=PATH[,PATH...]")
        out[recipe_name(row.strip())] = parse_checkpoints(paths)
    return out


def _train_commands(recipe: str, seeds: Sequence[int]) -> list[str]:
    """The commands that train ``recipe`` at ``seeds`` (a PPO recipe's parent first where
    its checkpoint is not committed)."""
    r = get_recipe(recipe)
    lines = []
    init = ""
    if r.parent:
        parent = committed(r.parent)
        if any(s not in parent for s in seeds):
            lines += _train_commands(r.parent, [s for s in seeds if s not in parent])
            init = f" --init runs/{r.parent}_sN/policy.pt"
    lines.append(f"hiddenkin train --recipe {r.name} --seed N --out runs/{r.name}_sN{init}")
    return lines


def row_checkpoints(
    rows: Sequence[Row], given: dict[str, list[Path]] | None = None, seeds: Sequence[int] = SEEDS
) -> dict[str, list[Path]]:
    """``{row: [checkpoint of seed 0, 1, ...]}`` for every row: the ones ``given``, else its
    recipe's committed checkpoints at ``seeds``.

    Raises:
        SystemExit: a row has no checkpoints at some seed (the message names, for every
            such row, the commands that train them and how to pass them).
    """
    given = given or {}
    out: dict[str, list[Path]] = {}
    missing: list[str] = []
    for row in rows:
        if row.name in given:
            out[row.name] = given[row.name]
            continue
        if row.train:
            missing.append(f"{row.name} (no recipe of its own): {row.train}")
            continue
        if row.name not in recipe_names():
            raise SystemExit(
                f"row {row.name!r} is no recipe (hiddenkin recipes) and has no --checkpoint"
            )
        have = committed(row.name)
        lack = [s for s in seeds if s not in have]
        if lack:
            cmds = "; ".join(_train_commands(row.name, lack))
            missing.append(
                f"{row.name}: no committed checkpoint at seed(s) {', '.join(map(str, lack))}; "
                f"train them (N = {', '.join(map(str, lack))}): {cmds}"
            )
            continue
        out[row.name] = [Path(have[s]) for s in seeds]
    if missing:
        seeds_text = ",".join(f"runs/ROW_s{s}" for s in seeds)
        raise SystemExit(
            "\n".join(
                [
                    "these rows have no students here:",
                    *(f"- {m}" for m in missing),
                    f"then pass each as --checkpoint ROW={seeds_text} (run folders or "
                    "policy.pt files, one per seed), or leave the row out",
                ]
            )
        )
    return out


def objects_with_handles(split: str, kinds: Iterable[str]) -> list:
    """The objects of a split whose target part's handle is of one of ``kinds``
    (``bar``, ``knob``, ``edge``), in split order."""
    from hiddenkin.assets import load_split

    kinds = set(kinds)
    return [o for o in load_split(split) if o.handle.kind in kinds]


def eval_config(config, num_envs: int, steps: int | None = None):
    """A student's training configuration for evaluation: ``num_envs`` environments on the
    CPU (and ``steps`` per episode, default the configuration's)."""
    env = dataclasses.replace(
        config.env, num_envs=num_envs, episode_length=steps or config.env.episode_length
    )
    return dataclasses.replace(config, env=env, device="cpu")


def start_episodes(config, objects: list, seed: int, *, teacher=None):
    """One episode per object, seeded as the harness seeds it (:func:`episode_seed` of the
    object's name and the evaluation ``seed``), never ending on success.

    Args:
        config: the configuration of :func:`eval_config` (``num_envs = len(objects)``).
        objects: the objects, environment ``i`` on ``objects[i]``.
        seed: the evaluation seed.
        teacher: ``None`` (no labels), ``"state"`` / ``"scripted"`` (the wrapper's), or a
            teacher object (e.g. a ``StateTeacher`` with its own ``TeacherParams``) whose
            labels fill the observation's ``"teacher"`` group.

    Returns:
        ``(env, observation)``: the ``BeliefVecEnv`` (close it) and its first observation.
    """
    from hiddenkin.learning.wrapper import BeliefVecEnv

    kind = teacher if teacher is None or isinstance(teacher, str) else None
    env = BeliefVecEnv(config, seed=seed, objects=objects, terminate_on_success=False, teacher=kind)
    if kind is None and teacher is not None:
        env.teacher = teacher
    n = len(objects)
    td = env.reset_to(list(range(n)), [episode_seed(o.name, seed) for o in objects])
    return env, td


def append_line(line: str, path: str | Path) -> None:
    """Print ``line`` and append it, as a paragraph, to the file ``path``."""
    print(line, flush=True)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        f.write(line + "\n\n")
