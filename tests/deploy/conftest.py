"""Simulated RGB-D frames fed to a deployment as if they came from a camera."""

import numpy as np
import pytest


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory):
    """A deployment of the shipped student on a Franka before a validation door, 8 steps
    of rendered RGB-D (D455 errors; the recording camera and the environment's three
    configured ones), recorded to a run folder and a ROS bag; with the first frame. It
    starts as the ``@rgbd`` rows do: the part's mask, the clicked pixel for the cue."""
    from hiddenkin.deploy import Deployment, RunRecorder
    from hiddenkin.eval.harness import HarnessConfig, _make_env, episode_seed, split_objects
    from hiddenkin.perception.live import SimulatedCamera

    objs = split_objects("val", "door", 1)
    env = _make_env(objs, HarnessConfig(robot="franka", steps=20))
    seed = episode_seed(objs[0].name, 0)
    env.reset(seed=seed, options={"object_index": 0})
    true_handle = env.scene.handle_world()
    cam = SimulatedCamera()
    rgb, raw, pixel, intr, pose, views = cam.start(env, np.random.default_rng([seed, 2]))
    root = tmp_path_factory.mktemp("deploy") / "run"
    dep = Deployment(recorder=RunRecorder(root, bag=True))

    def proprio():
        p = env.proprioception()
        return p[: len(p) - 3]  # the robot's own entries; the part centre is perceived

    first = {"rgb": rgb, "depth": raw, "pixel": pixel, "intr": intr, "pose": pose, "views": views}
    first["proprio"] = proprio()
    first["mask"] = mask = cam.part_mask
    cmds = [
        dep.reset(rgb, raw, mask, intr, pose, first["proprio"], views=views, handle_pixel=pixel)
    ]
    states = [dep.state]
    for _ in range(7):
        env.step(cmds[-1].target())
        rgb, raw, vf = cam.frame(env)
        cmds.append(dep.act(rgb, raw, proprio(), vf))
        states.append(dep.state)
    dep.close()
    cam.close()
    env.close()
    return {
        "root": root,
        "first": first,
        "commands": cmds,
        "states": states,
        "handle": dep.handle,
        "true_handle": true_handle,
    }
