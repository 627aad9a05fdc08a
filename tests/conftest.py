"""Test-wide settings: single-threaded torch, headless MuJoCo, and visible skips.

Tests marked ``slow`` run only with ``--run-slow`` (``make slow``), tests marked ``bench``
(assertions on measured speed, which depend on the machine and its load) only with
``--run-bench`` (``make bench-test``); without the option they are reported as skipped
with the reason, never deselected silently. Tests marked ``gpu`` skip themselves, with a
reason, where no CUDA device is present.
"""

import os

import pytest
import torch
from hypothesis import settings

# Property tests draw the same examples on every run (CI must not depend on the draw);
# HYPOTHESIS_PROFILE=explore draws fresh ones.
settings.register_profile("repeatable", derandomize=True, deadline=None)
settings.register_profile("explore", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

# One intra-op thread: the suite's tensors are small, and on a busy 2-core machine
# OpenMP workers spinning against other processes cost far more than they gain.
torch.set_num_threads(1)
os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", help="also run tests marked slow")
    parser.addoption(
        "--run-bench", action="store_true", help="also run tests marked bench (speed checks)"
    )


_OPT_IN = {
    "slow": ("--run-slow", "slow: run with --run-slow (make slow)"),
    "bench": ("--run-bench", "bench: a speed check, run with --run-bench (make bench-test)"),
}


def pytest_collection_modifyitems(config, items):
    for marker, (option, reason) in _OPT_IN.items():
        if config.getoption(option):
            continue
        skip = pytest.mark.skip(reason=reason)
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)
