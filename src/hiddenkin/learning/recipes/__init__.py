"""Training recipes: every trainable setup of the tables is a named, versioned TOML file.

A recipe is a small TOML file in this folder (``ours.toml``, ``ours-ppo-dh.toml``, ...):

.. code-block:: toml

    version = 1                 # bumped whenever the setup changes
    protocol = "paper"          # "paper": the paper's training objects; "extended": not
    parent = "ours"             # PPO recipes: the distilled student they start from
    summary = "one line"

    [config]                    # TrainConfig fields over the preset (nested tables for
    method = "ours"             # env, belief, network, dagger, ppo, ...)
    stage = "ppo"
    [config.ppo]
    iterations = 200

``hiddenkin train --recipe NAME --seed N --out DIR`` trains it; flags override single
fields. The run's configuration records ``recipe = "NAME@VERSION"``. A PPO recipe's
``ppo.init`` is its parent's committed checkpoint of the same seed (the results manifest,
:func:`committed`), unless ``--init`` names another. A recipe's file name is its name;
``--recipe PATH.toml`` trains a recipe file of the user's own.

The results manifest (``results/manifest.json`` of a source checkout) lists every
committed checkpoint with its recipe, seed, sha256, the command that trains it and the
commit that added it; the tables' learned rows named by recipe load their checkpoints
from it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hiddenkin.learning.config import TrainConfig, config_from_dict, config_to_dict, preset

__all__ = [
    "Recipe",
    "RECIPE_DIR",
    "PROTOCOLS",
    "recipe_names",
    "get_recipe",
    "recipe_config",
    "MANIFEST_FORMAT",
    "default_manifest",
    "load_manifest",
    "committed",
    "parent_checkpoint",
    "sha256",
    "config_differences",
    "flat_fields",
    "replace_init",
    "manifest_entry",
    "write_manifest",
    "check_manifest",
]

RECIPE_DIR = Path(__file__).resolve().parent
"""Where the package's recipes live (one ``NAME.toml`` each)."""

PROTOCOLS = ("paper", "extended")
"""``paper``: trained on the paper's objects (the headline rows); ``extended``: a pool or
input outside the paper's protocol (its own rows)."""

MANIFEST_FORMAT = "hiddenkin-results-manifest/1"

_KEYS = {"version", "protocol", "parent", "summary", "config"}


@dataclass(frozen=True)
class Recipe:
    """One named training setup.

    Attributes:
        name: the file's stem (``ours-ppo-dh``).
        version: bumped whenever the setup changes.
        protocol: one of :data:`PROTOCOLS`.
        summary: one line for ``hiddenkin recipes``.
        config: ``TrainConfig`` fields over the preset, nested as in ``config_to_dict``.
        parent: the recipe whose student a PPO recipe starts from (``""``: none).
        path: the TOML file.
    """

    name: str
    version: int
    protocol: str
    summary: str
    config: dict[str, Any]
    parent: str = ""
    path: Path | None = None

    @property
    def stage(self) -> str:
        return str(self.config.get("stage", "dagger"))

    @property
    def tag(self) -> str:
        """``NAME@VERSION``, what a run's configuration records."""
        return f"{self.name}@{self.version}"


def _read(path: Path) -> Recipe:
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ValueError(f"recipe {path}: {e}") from None
    bad = sorted(set(data) - _KEYS)
    if bad:
        raise ValueError(f"recipe {path}: unknown key(s) {bad}; known: {sorted(_KEYS)}")
    version = data.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ValueError(f"recipe {path}: version must be an integer >= 1, got {version!r}")
    protocol = data.get("protocol", "paper")
    if protocol not in PROTOCOLS:
        raise ValueError(f"recipe {path}: protocol must be one of {PROTOCOLS}, got {protocol!r}")
    config = data.get("config", {})
    if not isinstance(config, dict):
        raise ValueError(f"recipe {path}: [config] must be a table")
    for k in ("seed", "recipe", "preset"):
        if k in config:
            raise ValueError(f"recipe {path}: [config] must not set {k!r} (given at training)")
    r = Recipe(
        name=path.stem,
        version=version,
        protocol=protocol,
        summary=str(data.get("summary", "")),
        config=config,
        parent=str(data.get("parent", "")),
        path=path,
    )
    if (r.stage == "ppo") != bool(r.parent):
        raise ValueError(f"recipe {path}: a PPO recipe names its parent, a DAgger one none")
    recipe_config(r, 0)  # validates every field now, not at training time
    return r


@functools.cache
def recipe_names() -> tuple[str, ...]:
    """The package's recipes, sorted (read once per process)."""
    return tuple(sorted(p.stem for p in RECIPE_DIR.glob("*.toml")))


@functools.cache
def _package_recipe(name: str) -> Recipe:
    """A package recipe, read and validated once per process (rows of the tables name
    them for every record)."""
    return _read(RECIPE_DIR / f"{name}.toml")


def get_recipe(name: str | Path) -> Recipe:
    """A package recipe by name, or a recipe file (``*.toml``) by path.

    Raises:
        ValueError: an unknown name (listing the known ones) or a malformed file.
    """
    text = str(name)
    if text.endswith(".toml"):
        path = Path(text)
        if not path.is_file():
            raise ValueError(f"recipe file {path} does not exist")
        return _read(path)
    if text not in recipe_names():
        raise ValueError(f"unknown recipe {text!r}; choose from {', '.join(recipe_names())}")
    return _package_recipe(text)


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def recipe_config(
    recipe: Recipe | str,
    seed: int,
    *,
    preset_name: str = "cpu",
    overrides: dict[str, Any] | None = None,
) -> TrainConfig:
    """The configuration a recipe trains at ``seed``: the preset, then the recipe's fields,
    then ``overrides`` (nested dicts of single fields, e.g. ``{"ppo": {"iterations": 5}}``).
    ``ppo.init`` is left to the caller (:func:`parent_checkpoint`)."""
    r = recipe if isinstance(recipe, Recipe) else get_recipe(recipe)
    fields = _merge(r.config, overrides or {})
    return preset(preset_name, **fields, seed=seed, recipe=r.tag)


# -- the results manifest ---------------------------------------------------------------------


def default_manifest() -> Path:
    """``results/manifest.json`` of the source checkout this package runs from."""
    return RECIPE_DIR.parents[3] / "results" / "manifest.json"


def sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_manifest(path: str | Path | None = None) -> list[dict[str, Any]]:
    """The manifest's entries, each with ``file`` made absolute (``path``: the manifest;
    default :func:`default_manifest`). An absent manifest is an empty list."""
    path = Path(path) if path is not None else default_manifest()
    if not path.is_file():
        return []
    data = json.loads(path.read_text())
    if data.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{path} is not a {MANIFEST_FORMAT} file")
    root = path.resolve().parent.parent
    return [{**e, "path": str(root / e["file"])} for e in data["checkpoints"]]


def committed(name: str, manifest: str | Path | None = None) -> dict[int, str]:
    """``{seed: checkpoint path}`` of a recipe's committed checkpoints."""
    return {int(e["seed"]): e["path"] for e in load_manifest(manifest) if e["recipe"] == name}


def parent_checkpoint(recipe: Recipe, seed: int, manifest: str | Path | None = None) -> str:
    """The checkpoint a PPO recipe starts from at ``seed``: its parent's committed one.

    Raises:
        ValueError: none is committed at that seed (train the parent and pass ``--init``).
    """
    have = committed(recipe.parent, manifest)
    if seed not in have:
        seeds = ", ".join(map(str, sorted(have))) or "none"
        raise ValueError(
            f"recipe {recipe.name!r} starts from {recipe.parent!r} at seed {seed}, and no such "
            f"checkpoint is committed (seeds: {seeds}); train it (hiddenkin train --recipe "
            f"{recipe.parent} --seed {seed} --out DIR) and pass --init DIR/policy.pt"
        )
    return have[seed]


_RECORD_ONLY = ("recipe", "ppo.init", "device", "eval_interval", "eval_objects")
"""Fields that record where a run came from or what it logs, not what it trains."""


def flat_fields(d: dict, pre: str = "") -> dict[str, Any]:
    """``{"section.field": value}`` of a nested configuration dict (``config_to_dict``)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat_fields(v, f"{pre}{k}."))
        else:
            out[f"{pre}{k}"] = v
    return out


def config_differences(stored: dict[str, Any] | TrainConfig, want: TrainConfig) -> dict:
    """``{field: (stored, recipe's)}`` for every field that differs between a run's stored
    configuration (missing fields at the values of their time) and a recipe's, the
    record-only fields (``recipe``, ``ppo.init``, ``device``) aside. The stage a run did
    not train is compared too only where it ran (a DAgger run's ``ppo`` is unused)."""
    if isinstance(stored, TrainConfig):
        cfg = stored
    else:
        cfg = config_from_dict(stored, stored=True)
    a, b = flat_fields(config_to_dict(cfg)), flat_fields(config_to_dict(want))
    unused = {"ppo"} if want.stage == "dagger" else set()
    if want.method != "latent":
        unused.add("latent")
    return {
        k: (a.get(k), b.get(k))
        for k in sorted(set(a) | set(b))
        if k not in _RECORD_ONLY and k.split(".")[0] not in unused and a.get(k) != b.get(k)
    }


def replace_init(cfg: TrainConfig, init: str) -> TrainConfig:
    """``cfg`` with ``ppo.init`` set."""
    return dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, init=init))


def manifest_entry(path: str | Path, recipe: str, seed: int, root: str | Path) -> dict[str, Any]:
    """One manifest entry for the checkpoint ``path`` (``root``: the checkout the entry's
    ``file`` is relative to): its sha256, recipe, seed, the command that trains it and the
    commit that added the file (``""`` outside git)."""
    import subprocess

    path, root = Path(path).resolve(), Path(root).resolve()
    rel = path.relative_to(root).as_posix()
    try:
        git = subprocess.run(
            ["git", "log", "--diff-filter=A", "--follow", "--format=%H", "-1", "--", rel],
            cwd=root,
            capture_output=True,
            text=True,
            check=False,
        ).stdout.strip()
    except OSError:
        git = ""
    r = get_recipe(recipe)
    return {
        "file": rel,
        "sha256": sha256(path),
        "recipe": r.name,
        "version": r.version,
        "seed": int(seed),
        "command": f"hiddenkin train --recipe {r.name} --seed {seed} --out runs/{r.name}_s{seed}",
        "git": git,
    }


def write_manifest(entries: list[dict[str, Any]], path: str | Path) -> Path:
    """Write the manifest atomically (entries sorted by recipe and seed)."""
    path = Path(path)
    entries = sorted(entries, key=lambda e: (e["recipe"], e["seed"]))
    body = {"format": MANIFEST_FORMAT, "checkpoints": [{**e} for e in entries]}
    for e in body["checkpoints"]:
        e.pop("path", None)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(body, indent=1) + "\n")
    tmp.replace(path)
    return path


def check_manifest(manifest: str | Path | None = None) -> list[str]:
    """Problems of the manifest: a missing file, a wrong sha256, a stored configuration
    that is not its recipe's, a PPO checkpoint whose parent is not committed. Empty: sound."""
    import torch

    problems: list[str] = []
    entries = load_manifest(manifest)
    have = {(e["recipe"], int(e["seed"])) for e in entries}
    for e in entries:
        p = Path(e["path"])
        if not p.is_file():
            problems.append(f"{e['file']}: missing")
            continue
        if sha256(p) != e["sha256"]:
            problems.append(f"{e['file']}: sha256 differs from the manifest's")
        r = get_recipe(e["recipe"])
        if r.version != e.get("version"):
            problems.append(f"{e['file']}: recipe {r.name} is at version {r.version}")
        ck = torch.load(p, map_location="cpu", weights_only=True)
        stored = json.loads(ck["config"])
        want = recipe_config(r, int(e["seed"]))
        diff = config_differences(stored, want)
        if diff:
            problems.append(f"{e['file']}: not recipe {r.name}'s configuration: {diff}")
        if int(ck.get("iteration", -1)) != want.iterations:
            problems.append(
                f"{e['file']}: {ck.get('iteration')} iterations, recipe {want.iterations}"
            )
        if r.parent and (r.parent, int(e["seed"])) not in have:
            problems.append(f"{e['file']}: its parent {r.parent} seed {e['seed']} is not listed")
    return problems
