"""Smoke runs of ``hiddenkin prior ...`` with tiny budgets."""

import json

from hiddenkin.cli import main


def test_train_then_eval(tmp_path, capsys):
    out = tmp_path / "ck" / "tiny.npz"
    assert (
        main(["prior", "train", "--epochs", "1", "--limit", "2", "--views", "1", "--out", str(out)])
        == 0
    )
    assert out.is_file() and out.with_suffix(".json").is_file()
    assert out.with_suffix(".png").is_file()
    res = tmp_path / "eval.json"
    assert (
        main(
            [
                "prior",
                "eval",
                "--split",
                "val_drawer",
                "--limit",
                "2",
                "--checkpoint",
                str(out),
                "--particles",
                "32",
                "--out",
                str(res),
            ]
        )
        == 0
    )
    doc = json.loads(res.read_text())
    assert doc["splits"]["val_drawer"]["n"] == 2
    assert res.with_suffix(".png").is_file()
    printed = capsys.readouterr().out
    assert "ASR10" in printed


def test_eval_geometric_json_line(capsys):
    assert (
        main(
            [
                "prior",
                "eval",
                "--split",
                "train_door",
                "--prior",
                "geometric",
                "--limit",
                "2",
                "--particles",
                "32",
                "--estimate",
                "mode",
            ]
        )
        == 0
    )
    last = capsys.readouterr().out.strip().splitlines()[-1]
    doc = json.loads(last)
    assert doc["prior"] == "geometric" and doc["splits"]["train_door"]["n"] == 2


def test_eval_unknown_split_is_a_clear_error(capsys):
    assert main(["prior", "eval", "--split", "test_door", "--prior", "geometric"]) == 2
    assert "unknown split" in capsys.readouterr().err


def test_prior_without_action_prints_help(capsys):
    assert main(["prior"]) == 2
    assert "train" in capsys.readouterr().out


def test_train_flags_take_the_config_defaults():
    from hiddenkin.cli import build_parser
    from hiddenkin.priors.train import TrainConfig

    args = build_parser(["prior", "train"]).parse_args(["prior", "train"])
    d = TrainConfig()
    assert (args.epochs, args.seed, args.views, args.limit) == (d.epochs, d.seed, d.views, d.limit)
