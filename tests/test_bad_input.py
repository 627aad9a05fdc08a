"""The estimation path under bad input: a one-line error or a documented status, never a
traceback and never a confident type for data that cannot support one."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch

from hiddenkin.articulation.belief import ArticulationBelief
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.evidence import assess_motion
from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.synthetic import (
    TrackNoise,
    make_tracks,
    random_joint,
    random_panel,
    random_walk_tracks,
    two_part_tracks,
)
from hiddenkin.articulation.tracks import Tracks, TracksError, load_tracks
from hiddenkin.cli import main
from hiddenkin.estimate import estimate_from_tracks
from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.uniform import UniformPrior

TRACKER = TrackNoise(sigma=0.0015, glitch_prob=0.1, missing_prob=0.2)


def _joint_tracks(jt: JointType, seed: int = 0, steps: int = 10, m: int = 200, noise=TRACKER):
    rng = np.random.default_rng(seed)
    pts, frame = random_panel(rng, m)
    joint = random_joint(rng, pts, frame, jt)
    total = 0.6 if jt == JointType.REVOLUTE else 0.2
    return make_tracks(pts, joint, np.linspace(0, total, steps + 1), noise, rng), pts


@pytest.fixture(scope="module")
def rev(tmp_path_factory):
    pts, part = _joint_tracks(JointType.REVOLUTE, seed=1)
    path = tmp_path_factory.mktemp("tracks") / "rev.npz"
    np.savez(path, points=pts, part_points=part)
    return path, pts, part


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        rc = main(["estimate", *argv])
    except SystemExit as e:  # argparse usage errors
        rc = int(e.code)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _one_line_error(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("usage", " "))]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# --- files that are not usable tracks ------------------------------------------------


def _write_bad(kind: str, d, good: np.ndarray):
    p = d / f"{kind}.npz"
    if kind == "empty":
        p.write_bytes(b"")
    elif kind == "truncated":
        np.savez(d / "full.npz", points=good)
        data = (d / "full.npz").read_bytes()
        p.write_bytes(data[: len(data) // 2])
    elif kind == "directory":
        p.mkdir()
    elif kind == "npy":
        np.save(d / "a.npy", good)
        (d / "a.npy").rename(p)
    elif kind == "text":
        p.write_text("x y z\n0 0 0\n")
    elif kind == "pickle":
        p.write_bytes(pickle.dumps({"points": good}))
    elif kind == "objects":
        np.savez(p, points=np.array([None, 1.0], dtype=object))
    elif kind == "bool":
        np.savez(p, points=good > 0)
    elif kind == "complex":
        np.savez(p, points=good.astype(complex))
    elif kind == "strings":
        np.savez(p, points=np.array(["a", "b"]))
    elif kind == "one_frame":
        np.savez(p, points=good[:1])
    elif kind == "no_points":
        np.savez(p, other=good)
    elif kind == "millimetres":
        np.savez(p, points=good * 1000)
    elif kind == "mm_points_m_part":
        np.savez(p, points=good * 1000, part_points=good[0])
    elif kind == "m_points_mm_part":
        np.savez(p, points=good, part_points=good[0] * 1000)
    return p


BAD_FILES = {
    "empty": "empty (0 bytes)",
    "truncated": "truncated or corrupt",
    "directory": "is a directory",
    "npy": "single .npy array",
    "text": "not an .npz archive",
    "pickle": "pickle",
    "objects": "Python objects",
    "bool": "dtype bool",
    "complex": "dtype complex",
    "strings": "real numbers",
    "one_frame": "at least 2 frames",
    "no_points": "no 'points' array",
    "millimetres": "--units mm",
    "mm_points_m_part": "--units mm",
    "m_points_mm_part": "--units mm",
}


@pytest.mark.parametrize("kind", sorted(BAD_FILES))
def test_bad_file_is_one_line_error(kind, tmp_path, rev, capsys):
    path = _write_bad(kind, tmp_path, np.nan_to_num(rev[1]))
    rc, out, err = _run(capsys, str(path), "--particles", "30")
    assert rc == 2 and out == ""
    line = _one_line_error(err)
    assert BAD_FILES[kind] in line, line
    assert "allow_pickle" not in line and "unsafe" not in line.lower()


def test_missing_file(tmp_path, capsys):
    rc, _, err = _run(capsys, str(tmp_path / "none.npz"))
    assert rc == 2 and "no tracks file" in _one_line_error(err)


def test_units_mm_reads_millimetres(tmp_path, rev, capsys):
    path = tmp_path / "mm.npz"
    np.savez(path, points=rev[1] * 1000, part_points=rev[2] * 1000)
    t = load_tracks(path, units="mm")
    np.testing.assert_allclose(t.points, rev[1], rtol=1e-12, equal_nan=True)
    rc, out, _ = _run(capsys, str(path), "--units", "mm", "--particles", "60")
    res = json.loads(out)
    assert rc == 0 and res["status"] == "ok" and res["type"] == "revolute"


# --- command-line numbers ------------------------------------------------------------


@pytest.mark.parametrize(
    "args, name",
    [
        (["--seed", "1e23"], "--seed"),
        (["--seed", "100000000000000000000000"], "--seed"),
        (["--seed", "-1"], "--seed"),
        (["--particles", "2"], "--particles"),
        (["--particles", "100000"], "--particles"),
        (["--particles", "many"], "--particles"),
        (["--sigma", "inf"], "--sigma"),
        (["--sigma", "nan"], "--sigma"),
        (["--sigma", "0"], "--sigma"),
        (["--temperature", "0"], "--temperature"),
        (["--temperature", "1.5"], "--temperature"),
        (["--units", "cm"], "--units"),
    ],
)
def test_cli_numbers_are_range_checked(args, name, rev, capsys):
    rc, out, err = _run(capsys, str(rev[0]), *args)
    assert rc == 2 and out == ""
    assert name in _one_line_error(err)


def test_bad_plot_path_fails_before_the_run(rev, tmp_path, capsys):
    rc, out, err = _run(capsys, str(rev[0]), "--plot", str(tmp_path / "est.notanimage"))
    assert rc == 2 and out == "" and "unknown image type" in _one_line_error(err)
    rc, out, err = _run(capsys, str(rev[0]), "--plot", str(tmp_path))
    assert rc == 2 and out == "" and "is a directory" in _one_line_error(err)


def test_json_is_printed_before_a_failing_plot(rev, tmp_path, capsys, monkeypatch):
    import hiddenkin.estimate as est

    def broken(result, path):
        raise OSError("disk full")

    monkeypatch.setattr(est, "plot_estimate", broken)
    rc, out, err = _run(capsys, str(rev[0]), "--particles", "30", "--plot", str(tmp_path / "p.png"))
    assert rc == 2 and json.loads(out)["type"] == "revolute"
    assert "disk full" in _one_line_error(err)


# --- nothing observed ----------------------------------------------------------------


def _nothing_cases(good: np.ndarray, part: np.ndarray) -> dict[str, tuple]:
    nan = np.full_like(good, np.nan)
    anchor_lost = good.copy()
    anchor_lost[0] = np.nan
    return {
        "all_nan": (nan, part),
        "zero_points": (good[:, :0], part),
        "two_points": (good[:, :2], part),
        "anchor_unobserved": (anchor_lost, part),
        "coincident": (np.zeros_like(good), part),
    }


@pytest.mark.parametrize(
    "case", ["all_nan", "zero_points", "two_points", "anchor_unobserved", "coincident"]
)
def test_nothing_observed_gives_no_type(case, rev, tmp_path, capsys):
    pts, part = _nothing_cases(rev[1], rev[2])[case]
    path = tmp_path / f"{case}.npz"
    np.savez(path, points=pts, part_points=part)
    rc, out, err = _run(capsys, str(path), "--particles", "30")
    res = json.loads(out)
    assert rc == 3, err
    assert res["status"] == "insufficient_points" and res["type"] is None
    assert res["axis"] is None and res["pivot"] is None
    assert res["frames_used"] == 0 and res["points_used"] == 0 and res["steps"] == 10
    assert "insufficient_points" in _one_line_error(err)


def test_update_info_reports_usage():
    b, pts = _belief()
    info = b.update(pts[0][None])
    assert info.frames_used.tolist() == [0] and info.points_used.tolist() == [0]
    info = b.update(np.full((1, pts.shape[1], 3), np.nan, np.float32))
    assert bool(info.skipped.all()) and "fewer than" in info.reason
    assert info.frames_used.tolist() == [0] and info.points_used.tolist() == [0]
    assert b.evidence()[0].status == "insufficient_points"
    info = b.update(pts[3][None])
    assert info.frames_used.tolist() == [1] and 0 < int(info.points_used[0]) <= pts.shape[1]


# --- the adequacy check --------------------------------------------------------------


def _estimate(pts: np.ndarray, part: np.ndarray, **kw):
    return estimate_from_tracks(Tracks(pts, part), particles=60, seed=0, **kw)


@pytest.mark.parametrize("seed", [0, 1])
def test_random_walk_is_poor_fit(seed):
    pts, part = random_walk_tracks(np.random.default_rng(seed), 200, 10)
    for mode in ("anchored", "pairs"):
        r = _estimate(pts, part, config=BeliefConfig(mode=mode))
        assert r.status == "poor_fit" and r.cause.startswith("not one rigid part"), r.cause
        assert r.sigma > 0.015


@pytest.mark.parametrize("share", [0.5, 0.8])
def test_two_parts_are_poor_fit(share):
    pts, part = two_part_tracks(np.random.default_rng(3), 200, 10, share=share)
    r = _estimate(pts, part)
    assert r.status == "poor_fit" and r.cause.startswith("several parts"), r.cause


def test_configured_sigma_far_below_the_residuals_is_poor_fit():
    pts, part = _joint_tracks(JointType.PRISMATIC, noise=TrackNoise(sigma=0.006))
    assert _estimate(pts, part).status == "ok"
    r = _estimate(pts, part, sigma=0.001)
    assert r.status == "poor_fit" and "not one rigid part" in r.cause


def test_units_in_the_api_name_the_option():
    pts, part = _joint_tracks(JointType.REVOLUTE)
    with pytest.raises(TracksError, match="--units mm"):
        _estimate(pts * 1000, part * 1000)
    with pytest.raises(TracksError, match="--units mm"):
        _estimate(pts * 1000, part)
    ev = assess_motion(pts[0] * 1000, pts[-1] * 1000, 1)
    assert ev.status == "poor_fit" and ev.cause.startswith("units")


@pytest.mark.parametrize("jt", list(JointType))
def test_tracker_like_joints_stay_ok(jt, capsys, tmp_path):
    for seed in range(3):
        pts, part = _joint_tracks(jt, seed=seed)
        r = _estimate(pts, part)
        want = "no_motion_observed" if jt == JointType.FIXED else "ok"
        assert r.status == want, (seed, r.cause)
        assert r.type == jt.name.lower()
        assert 0.6 < r.inlier_fraction <= 1 and 0.001 <= r.sigma < 0.004
    path = tmp_path / "t.npz"
    np.savez(path, points=pts, part_points=part)
    rc, out, _ = _run(capsys, str(path), "--particles", "30")
    assert rc == 0 and json.loads(out)["status"] == want


# --- the API's array arguments -------------------------------------------------------


def _belief(k: int = 30):
    pts, part = _joint_tracks(JointType.REVOLUTE, steps=4, m=80)
    obs = PartObservation(torch.tensor(part[None], dtype=torch.float32))
    gen = torch.Generator().manual_seed(0)
    h = UniformPrior().sample(obs, k, gen)
    return ArticulationBelief(h, BeliefConfig(), generator=gen), pts.astype(np.float32)


def test_numpy_points_give_the_torch_result():
    a, pts = _belief()
    b, _ = _belief()
    for f in pts:
        a.update(torch.from_numpy(f[None]))
        b.update(f[None])
    assert torch.equal(a.hypotheses.axis, b.hypotheses.axis)
    assert torch.equal(a.hypotheses.log_weights, b.hypotheses.log_weights)
    cloud = np.nan_to_num(pts[-1][None])
    fa = a.flow(torch.from_numpy(cloud))
    fb = b.flow(cloud.astype(np.float64), np.ones((1, pts.shape[1]), bool))
    assert torch.equal(fa, fb)


@pytest.mark.parametrize(
    "value, match",
    [
        (torch.zeros(1, 80, 3, dtype=torch.int64), "float32 or float64"),
        (np.zeros((1, 80, 3), dtype=bool), "float32 or float64"),
        ([[[0.0, 0.0, 0.0]]], "torch.Tensor or numpy.ndarray"),
        (torch.zeros(1, 80, 3, dtype=torch.complex64), "real floating"),
    ],
)
def test_api_rejects_other_types_with_type_error(value, match):
    b, _ = _belief()
    with pytest.raises(TypeError, match=match):
        b.update(value)
    with pytest.raises(TypeError, match=match):
        PartObservation(value)
    with pytest.raises(TypeError, match=match):
        b.flow(value)


def test_part_observation_accepts_numpy():
    part = np.random.default_rng(0).normal(size=(1, 20, 3))
    obs = PartObservation(part)
    assert isinstance(obs.part_points, torch.Tensor) and obs.part_points.dtype == torch.float64
    h = UniformPrior().sample(obs, 9, torch.Generator().manual_seed(0))
    assert h.axis.shape == (1, 9, 3)


def test_api_ranges():
    pts, part = _joint_tracks(JointType.REVOLUTE, steps=2, m=30)
    t = Tracks(pts, part)
    with pytest.raises(ValueError, match="particles"):
        estimate_from_tracks(t, particles=10**6)
    with pytest.raises(ValueError, match="seed"):
        estimate_from_tracks(t, particles=30, seed=10**23)
    with pytest.raises(ValueError, match="sigma"):
        estimate_from_tracks(t, particles=30, sigma=float("inf"))
    with pytest.raises(ValueError, match="sigma"):
        BeliefConfig(sigma=float("inf"))


def test_progress_is_reported_every_frame():
    pts, part = _joint_tracks(JointType.PRISMATIC, steps=3, m=40)
    seen = []
    estimate_from_tracks(
        Tracks(pts, part), particles=30, progress=lambda i, n, s: seen.append((i, n))
    )
    assert seen == [(i, 4) for i in range(1, 5)]


# --- the command line itself ---------------------------------------------------------


def _fresh(code: str) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    return proc.stdout + proc.stderr


def test_help_imports_no_heavy_library():
    out = _fresh(
        "import sys, contextlib, io\n"
        "from hiddenkin.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n        main(['--help'])\n    except SystemExit:\n        pass\n"
        "    try:\n        main(['estimate', '--help'])\n    except SystemExit:\n        pass\n"
        "print(sorted(m for m in ('torch', 'mujoco', 'numba', 'matplotlib') if m in sys.modules))"
    )
    # A command module that imports these at import time slows every `hiddenkin --help`:
    # list its commands in hiddenkin.cli.COMMANDS and import inside the command.
    assert out.strip().splitlines()[-1] == "[]", out


def test_particle_cap_is_one_number():
    from hiddenkin import estimate
    from hiddenkin.commands import articulation as commands

    assert commands._MAX_PARTICLES == estimate.MAX_PARTICLES


def test_command_listing_matches_the_modules():
    import argparse
    import importlib

    from hiddenkin import cli

    for name, (mod, text) in cli.COMMANDS.items():
        p = argparse.ArgumentParser()
        sub = p.add_subparsers()
        importlib.import_module(mod).register(sub)
        helps = {a.dest: a.help for a in sub._choices_actions}
        assert helps.get(name) == text, (name, mod)


def test_franka_assets_import_prints_no_notice():
    out = _fresh("from hiddenkin.sim.robots import franka_asset_dir; franka_asset_dir()")
    assert "AdroitHand" not in out


# --- evaluation: seeds and the moved footnote ----------------------------------------


def test_episode_seed_depends_on_object_and_seed_only():
    from hiddenkin.eval.harness import episode_seed

    a = episode_seed("riddle_013", 0)
    assert a == episode_seed("riddle_013", 0) and 0 <= a < 2**63
    assert len({a, episode_seed("riddle_016", 0), episode_seed("riddle_013", 1)}) == 3


def test_moved_footnote(tmp_path):
    from hiddenkin.eval.table import moved_rates, to_latex, to_markdown, write_tables

    recs = []
    for i in range(4):
        recs.append(
            {
                "method": "ours",
                "split": "train",
                "kind": "door",
                "seed": 0,
                "object": f"o{i}",
                "type_correct": True,
                "asr10": True,
                "asr20": True,
                "moved": i < 3,
                "per_step": {},
            }
        )
    recs.append(
        {
            "method": "ours",
            "split": "val",
            "kind": "door",
            "seed": 0,
            "object": "old",
            "type_correct": True,
            "asr10": True,
            "asr20": True,
            "true": {"type": "revolute"},
            "per_step": {"q": [0.0, 0.0, 0.001]},
        }
    )
    (tmp_path / "r.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    from hiddenkin.eval.table import aggregate, collect

    cells, moved = aggregate(collect(tmp_path)), moved_rates(collect(tmp_path))
    assert moved[("door", "ours", "train")].mean == 75.0
    assert moved[("door", "ours", "val")].mean == 0.0
    md = to_markdown(cells, moved)
    assert "- Door, Ours: Train 75.0, Val 0.0" in md
    assert "Train 75.0" in to_latex(cells, moved)
    write_tables(tmp_path)
    assert "Part moved" in (tmp_path / "table.md").read_text()


def test_icp_tracker_without_gl_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    """``--tracker icp`` renders a camera: with neither a display nor MUJOCO_GL it says so
    instead of MuJoCo's fatal GL error."""
    pytest.importorskip("mujoco")
    pytest.importorskip("small_gicp")
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    argv = ["eval", "estimation", "--split", "train", "--objects", "drawer", "--seeds", "1"]
    argv += ["--methods", "ours", "--limit", "1", "--steps", "2", "--workers", "1"]
    assert main([*argv, "--tracker", "icp", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "MUJOCO_GL=egl" in err and "Traceback" not in err
