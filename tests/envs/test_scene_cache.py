"""Compiled scenes: one model per object per process, shared by the environments, each
keeping its own data and placement; the cache bounded in bytes; memory per environment."""

from __future__ import annotations

import gc
import os
import sys

import numpy as np
import pytest

from hiddenkin.envs.task import CompiledScenes, OpenPartEnv, compiled_scenes
from hiddenkin.sim.tracking import TrackerConfig

SMALL = dict(
    robot="gripper",
    splits=("train_drawer",),
    max_objects=2,
    num_points=128,
    num_tracks=16,
    camera_size=16,
    episode_length=8,
    tracker=TrackerConfig.exact(16),
)


def _rollout(envs, seeds, index, steps=6):
    """Reset every env on object ``index`` with its seed, then step them in turn (each
    one step, round robin) with the same scripted actions; every observation, flattened."""
    out = [[] for _ in envs]
    obs = [
        e.reset(seed=s, options={"object_index": index})[0]
        for e, s in zip(envs, seeds, strict=True)
    ]
    for t in range(steps):
        for i, e in enumerate(envs):
            out[i].append(
                np.concatenate([np.nan_to_num(v, nan=-9).ravel() for v in obs[i].values()])
            )
            a = np.zeros(9, np.float32)
            a[:3] = e.part_frame()[0] - 0.02 * t  # towards the handle
            a[3] = 1.0
            a[7:] = 0.04
            obs[i] = e.step(a)[0]
    return [np.stack(o) for o in out]


def test_environments_share_one_model_per_object_and_keep_their_placements():
    compiled_scenes().clear()
    a, b = OpenPartEnv(**SMALL), OpenPartEnv(**SMALL)
    lone = OpenPartEnv(**SMALL)
    try:
        together = _rollout([a, b], [1, 2], index=1)
        assert a.scene.model is b.scene.model  # one compiled model for the object
        assert a.scene.data is not b.scene.data
        assert not np.allclose(a.scene.placement.pos, b.scene.placement.pos)
        # each environment's episode is what it is alone: the shared model's object pose
        # is the stepping environment's own
        for env_obs, seed in zip(together, [1, 2], strict=True):
            alone = _rollout([lone], [seed], index=1)[0]
            np.testing.assert_array_equal(env_obs, alone)
        builds = compiled_scenes().builds
        a.reset(seed=3, options={"object_index": 0})
        a.reset(seed=4, options={"object_index": 1})
        assert compiled_scenes().builds == builds  # both objects compiled once already
        # only the current scene of an environment holds a model and data
        attached = [s for s, *_ in a._scenes.values() if s.model is not None]
        assert attached == [a.scene]
    finally:
        for e in (a, b, lone):
            e.close()


def test_the_cache_is_bounded_in_bytes():
    cache = CompiledScenes(max_bytes=250)

    class Entry:
        def __init__(self, n):
            self.nbytes = n

    for k in range(5):
        cache.get(k, lambda: Entry(100))
    assert len(cache) == 2 and cache.nbytes == 200
    cache.get(3, lambda: Entry(100))  # a hit: the most recent again
    assert cache.hits == 1 and cache.builds == 5
    cache.get(9, lambda: Entry(1000))  # alone above the bound: kept while alone
    assert len(cache) == 1 and cache.nbytes == 1000


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_environments_over_one_object_add_little_memory():
    # the Franka scene's model is ~25 MB; a model per environment would add that each
    compiled_scenes().clear()
    cfg = {**SMALL, "robot": "franka", "max_objects": 1}
    first = [OpenPartEnv(**cfg)]
    first[0].reset(seed=0)
    gc.collect()
    model_mb = compiled_scenes().nbytes / 2**20
    assert model_mb > 10
    before = _rss_mb()
    envs = [OpenPartEnv(**cfg) for _ in range(8)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    gc.collect()
    grown = _rss_mb() - before
    assert compiled_scenes().builds == 1
    assert grown < 2 * model_mb, f"8 environments added {grown:.0f} MB (model {model_mb:.0f} MB)"
    for e in first + envs:
        e.close()


@pytest.mark.skipif("HIDDENKIN_SCENE_CACHE_MB" in os.environ, reason="a bound set outside")
def test_the_default_bound_is_256_mib():
    from hiddenkin.envs.task import _cache_bytes

    assert _cache_bytes() == 256 * 2**20
