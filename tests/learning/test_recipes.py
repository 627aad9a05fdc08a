"""Recipes: every recipe loads and validates, ``hiddenkin train --recipe R`` reproduces the
stored configuration of every committed checkpoint, the manifest is sound, and a resumed
run keeps its target and its configuration."""

import json
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from hiddenkin.learning.config import config_to_dict  # noqa: E402
from hiddenkin.learning.recipes import (  # noqa: E402
    check_manifest,
    config_differences,
    default_manifest,
    get_recipe,
    load_manifest,
    recipe_config,
    recipe_names,
)

PAPER_ROWS = ("ours", "partmanip", "nap-wo-post", "obs-flow", "latent", "ours-ppo-dh")


def test_every_recipe_loads_and_the_paper_rows_are_there():
    names = recipe_names()
    assert set(PAPER_ROWS) <= set(names)
    for n in names:
        r = get_recipe(n)
        cfg = recipe_config(r, 3)
        assert cfg.seed == 3 and cfg.recipe == f"{n}@{r.version}" and cfg.stage == r.stage
        if r.parent:
            assert r.parent in names and get_recipe(r.parent).stage == "dagger"
        if r.protocol == "paper":
            assert cfg.env.splits == ("train_door", "train_drawer"), n


def test_recipe_errors_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="unknown recipe 'nope'; choose from .*ours"):
        get_recipe("nope")
    bad = tmp_path / "mine.toml"
    bad.write_text('version = 1\n[config]\nmethod = "ours"\n[config.env]\nnum_envz = 3\n')
    with pytest.raises(ValueError, match="num_envz"):
        get_recipe(bad)
    bad.write_text('version = 1\nsummary = "x"\ncolour = "red"\n')
    with pytest.raises(ValueError, match="unknown key"):
        get_recipe(bad)
    bad.write_text('version = 1\n[config]\nstage = "ppo"\n')
    with pytest.raises(ValueError, match="names its parent"):
        get_recipe(bad)


def _manifest_or_skip():
    entries = load_manifest()
    if not entries:
        pytest.skip("not a source checkout (no results/manifest.json)")
    return entries


def test_the_manifest_is_sound():
    """Every listed file exists with its sha256, is its recipe's configuration at its
    recipe's iterations, and a PPO checkpoint's parent is listed at the same seed."""
    _manifest_or_skip()
    assert check_manifest() == []
    text = default_manifest().read_text()
    for e in json.loads(text)["checkpoints"]:
        assert set(e) == {"file", "sha256", "recipe", "version", "seed", "command", "git"}
        assert e["command"].startswith(f"hiddenkin train --recipe {e['recipe']} --seed")


def test_train_recipe_reproduces_every_committed_checkpoint():
    """The configuration ``hiddenkin train --recipe R --seed N`` would train equals the one
    stored in R's committed checkpoint of seed N (the record-only fields aside)."""
    import torch

    from hiddenkin.cli import build_parser
    from hiddenkin.commands.train import train_config

    entries = _manifest_or_skip()
    for e in entries:
        argv = ["train", "--recipe", e["recipe"], "--seed", str(e["seed"]), "--out", "unused"]
        cfg = train_config(build_parser(argv).parse_args(argv))
        stored = json.loads(torch.load(e["path"], weights_only=True)["config"])
        assert config_differences(stored, cfg) == {}, e["file"]
        if cfg.stage == "ppo":
            parent = {x["path"] for x in entries if x["recipe"] == get_recipe(e["recipe"]).parent}
            assert cfg.ppo.init == "shipped" or cfg.ppo.init in parent


def test_recipe_flags_override_single_fields():
    from hiddenkin.cli import build_parser
    from hiddenkin.commands.train import train_config

    argv = ["train", "--recipe", "ours-stallpart-turn", "--seed", "2", "--out", "x"]
    argv += ["--iterations", "7", "--envs", "3", "--init", "unused"]
    with pytest.raises(ValueError, match="--init is for --stage ppo"):
        train_config(build_parser(argv).parse_args(argv))
    argv = argv[:-2]
    cfg = train_config(build_parser(argv).parse_args(argv))
    base = recipe_config("ours-stallpart-turn", 2)
    d, b = config_to_dict(cfg), config_to_dict(base)
    assert d["dagger"]["iterations"] == 7 and d["env"]["num_envs"] == 3
    d["dagger"]["iterations"], d["env"]["num_envs"] = b["dagger"]["iterations"], 8
    assert d == b


from .test_commands import TINY  # noqa: E402


def test_resume_continues_to_the_target_it_was_started_with(tmp_path, capsys):
    """A run started with --iterations 3 and killed after 2, then resumed without
    --iterations, trains to 3 (not the preset's 600) and keeps its stored configuration;
    its weights equal a straight run's; a flag that would change it is refused."""
    pytest.importorskip("rsl_rl")
    import torch

    from hiddenkin.cli import build_parser, main
    from hiddenkin.commands.train import train_config
    from hiddenkin.learning.runner import make_runner

    run, straight = tmp_path / "run", tmp_path / "straight"
    argv = ["train", "--recipe", "ours", "--out", str(run), "--iterations", "3", *TINY]
    cfg = train_config(build_parser(argv).parse_args(argv))
    runner = make_runner(cfg, run)
    try:
        runner.learn(2)  # the process is killed after iteration 2
    finally:
        runner.close()
    stored = (run / "config.json").read_text()
    assert main(["train", "--out", str(run), "--resume"]) == 0
    assert "trained 3 iterations" in capsys.readouterr().out
    assert (run / "config.json").read_text() == stored
    assert json.loads(stored)["recipe"] == "ours@1"
    argv = ["train", "--recipe", "ours", "--out", str(straight), "--iterations", "3", *TINY]
    assert main(argv) == 0
    a = torch.load(run / "policy.pt", weights_only=True)["student_state_dict"]
    b = torch.load(straight / "policy.pt", weights_only=True)["student_state_dict"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert main(["train", "--out", str(run), "--resume", "--lr", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "--resume keeps the run's configuration" in err and "learning_rate" in err
    assert main(["train", "--out", str(run), "--resume", "--seed", "4"]) == 2
    assert "seed 0, not 4" in capsys.readouterr().err
    # the target may grow when asked for
    assert main(["train", "--out", str(run), "--resume", "--iterations", "4"]) == 0
    assert json.loads((run / "config.json").read_text())["dagger"]["iterations"] == 4
