"""The deployment loop: no simulator imported, its state readable, replay bit for bit."""

import shutil
import subprocess
import sys

import numpy as np
import pytest

from hiddenkin.cli import main


def test_import_deploy_imports_no_mujoco():
    code = (
        "import sys, hiddenkin.deploy, hiddenkin.learning.policy, hiddenkin.learning.observation; "
        "bad = [m for m in sys.modules if m == 'mujoco' or m.split('.')[:2] in "
        "(['hiddenkin', 'sim'], ['hiddenkin', 'envs'], ['hiddenkin', 'eval'])]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


_NO_SIMULATOR = """
import sys

ALLOWED = ("hiddenkin.sim", "hiddenkin.sim.joint_tables", "hiddenkin.sim.transforms")
BANNED = (["hiddenkin", "eval"], ["hiddenkin", "sim"])

class NoSimulator:
    def find_spec(self, name, path=None, target=None):
        banned = name.split(".")[:2] in BANNED and name not in ALLOWED
        if name == "mujoco" or banned:
            raise ImportError(f"{name} is not installed on this robot")
        return None

sys.meta_path.insert(0, NoSimulator())
from hiddenkin.deploy.record import replay
res = replay(sys.argv[1])
print(res)
sys.exit(0 if res.first_mismatch is None and res.replayed == res.steps > 0 else 1)
"""


def test_the_loop_runs_where_no_simulator_is_installed(recorded_run):
    """A robot's computer without MuJoCo: the recorded run's reset and every step run
    (the run is replayed), and its commands come out bit for bit."""
    r = subprocess.run(
        [sys.executable, "-c", _NO_SIMULATOR, str(recorded_run["root"])],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]


def test_commands_and_state(recorded_run):
    cmds, states = recorded_run["commands"], recorded_run["states"]
    for c in cmds:
        assert c.position.shape == (3,) and c.quaternion.shape == (4,)
        assert abs(np.linalg.norm(c.quaternion) - 1) < 1e-9 and c.gripper in (0.0, 1.0)
        assert c.target().shape == (9,) and np.isfinite(c.target()).all()
    for s in states:
        assert np.isfinite(s.entropy) and s.estimate.type.shape == (1,)
        assert s.flow.shape == s.points.shape == (256, 3) and s.part_mask.sum() == 128
        assert np.abs(s.flow[~s.part_mask]).max() == 0 and np.abs(s.flow[s.part_mask]).max() > 0
    assert {"segment", "fps", "belief", "flow", "policy"} <= set(states[0].ms)
    assert {"icp", "fps", "belief", "flow", "policy", "total"} <= set(states[-1].ms)
    # the hand heads for the handle: each target within the safety layer's 4 cm of the hand
    first = recorded_run["first"]["proprio"]
    assert np.linalg.norm(cmds[0].position - first[25:28]) <= 0.04 + 1e-12


def test_replay_is_bit_exact_and_names_a_tampered_step(recorded_run, tmp_path, capsys):
    from hiddenkin.deploy import replay

    root = recorded_run["root"]
    names = sorted(p.name for p in root.iterdir())
    assert names == ["config.json", "mask.npz", "run.bag", "run.json", "steps"], names
    res = replay(root)
    assert res.identical and res.steps == 8, res.line()
    assert main(["replay", str(root)]) == 0
    assert "identical" in capsys.readouterr().out
    bad = tmp_path / "tampered"
    shutil.copytree(root, bad)
    f = bad / "steps" / "000003.npz"
    with np.load(f) as z:
        rec = {k: z[k] for k in z.files}
    rec["action"] = rec["action"].copy()
    rec["action"][0] = np.nextafter(rec["action"][0], np.inf)  # one ulp
    np.savez(f, **rec)
    res = replay(bad)
    assert res.first_mismatch == 3 and "action" in res.detail
    assert main(["replay", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "step 3: the action differs" in err and len(err.strip().splitlines()) == 1


def test_replay_refuses_another_checkpoint(recorded_run, tmp_path):
    from hiddenkin.deploy import replay
    from hiddenkin.learning.policy import shipped_policy_path

    other = tmp_path / "other.pt"
    other.write_bytes(shipped_policy_path().read_bytes() + b"\0")
    with pytest.raises(ValueError, match="is not the recorded checkpoint"):
        replay(recorded_run["root"], checkpoint=other)
    with pytest.raises(ValueError, match="no config.json"):
        replay(tmp_path)


def _first(recorded_run, **change):
    f = {**recorded_run["first"], **change}
    return f["rgb"], f["depth"], f["pixel"], f["intr"], f["pose"], f["proprio"]


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda f: {"rgb": f["rgb"][:, :-1]}, "rgb must be (240, 320, 3)"),
        (lambda f: {"depth": f["depth"][None]}, "depth must be (240, 320)"),
        (lambda f: {"depth": np.full(f["depth"].shape, np.nan)}, "no reading anywhere"),
        (lambda f: {"pixel": (400, 10)}, "handle pixel (400, 10) is outside the 320 x 240"),
        (lambda f: {"depth": _hole(f), "pixel": f["pixel"]}, "no depth reading at or near"),
        (lambda f: {"proprio": f["proprio"][:-1]}, "proprio must be the robot's 32 entries"),
        (lambda f: {"pose": np.eye(3)}, "camera_pose must be a finite 4x4"),
    ],
)
def test_bad_input_is_one_line(recorded_run, change, message):
    from hiddenkin.deploy import Deployment

    dep = Deployment()
    args = _first(recorded_run, **change(recorded_run["first"]))
    with pytest.raises(ValueError) as e:
        dep.reset(*args)
    assert message in str(e.value) and "\n" not in str(e.value)


def _hole(f):
    d = f["depth"].copy()
    x, y = f["pixel"]
    d[max(y - 10, 0) : y + 10, max(x - 10, 0) : x + 10] = 0
    return d


def test_act_before_reset():
    from hiddenkin.deploy import Deployment

    with pytest.raises(RuntimeError, match="before reset"):
        Deployment().act(np.zeros((2, 2, 3), np.uint8), np.zeros((2, 2)), np.zeros(32))


def test_bag_recording_needs_rosbags(tmp_path):
    from hiddenkin.deploy import RunRecorder

    try:
        import rosbags  # noqa: F401
    except ImportError:
        with pytest.raises(ValueError, match="pip install rosbags"):
            RunRecorder(tmp_path / "run", bag=True)
    else:
        RunRecorder(tmp_path / "run", bag=True)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(ValueError, match="is not empty"):
        RunRecorder(tmp_path / "full")


def test_the_recorded_bag_holds_the_run_as_a_camera_would(recorded_run):
    """``run.bag`` is a ROS 1 bag on RealSense's topics that the offline RGB-D path reads
    back: every step's frame, the depth in millimetres, the intrinsics."""
    pytest.importorskip("rosbags")
    from hiddenkin.perception.bag import DEFAULT_TOPICS, open_bag

    seq = open_bag(recorded_run["root"] / "run.bag", *DEFAULT_TOPICS)
    assert len(seq) == len(recorded_run["commands"])
    first = recorded_run["first"]
    assert seq.intrinsics.width == first["rgb"].shape[1]
    np.testing.assert_array_equal(seq.color(0), first["rgb"])
    depth = seq.depth_m(0)
    assert depth.shape == first["depth"].shape[:2]
    sent = np.asarray(first["depth"], np.float64)
    if np.issubdtype(first["depth"].dtype, np.integer):
        sent = sent * first["intr"].depth_scale
    both = (depth > 0) & np.isfinite(sent) & (sent > 0)
    assert both.mean() > 0.5
    np.testing.assert_allclose(depth[both], sent[both], atol=0.001)


def test_the_cue_is_the_handle_the_simulator_has(recorded_run):
    """The handle cue the student reads (trained on the simulator's exact handle frame):
    the clicked pixel's lift within 2 cm, the front's normal and the bar's direction
    within 2 degrees (unsnapped, the noisy depth tilted the bar by 9 and more)."""
    from hiddenkin.deploy.loop import _quat_to_mat

    (hp, hq), (tp, tq) = recorded_run["handle"], recorded_run["true_handle"]
    assert np.linalg.norm(hp - tp) < 0.02
    r, t = _quat_to_mat(hq), _quat_to_mat(np.asarray(tq, float))
    for k in (0, 2):
        assert r[:, k] @ t[:, k] > np.cos(np.deg2rad(2.0)), (k, r[:, k], t[:, k])


def test_the_mask_and_the_pixel_start_the_deployment(recorded_run):
    """The @rgbd rows' start (the part's mask, the clicked pixel for the cue) is recorded
    and replayed; the mask is the part's pixels that have depth."""
    import json

    first = recorded_run["first"]
    mask = first["mask"]
    assert mask.shape == first["depth"].shape and mask.any() and (first["depth"][mask] > 0).all()
    x, y = first["pixel"]
    assert mask[max(y - 3, 0) : y + 4, max(x - 3, 0) : x + 4].any()  # the click is on it
    tgt = json.loads((recorded_run["root"] / "config.json").read_text())["target"]
    assert tgt["mask"] == "mask.npz" and tgt["handle_pixel"] == [float(x), float(y)]
