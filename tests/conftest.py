"""Test-wide settings."""

import os

import torch

# One intra-op thread: the suite's tensors are small, and on a busy 2-core machine
# OpenMP workers spinning against other processes cost far more than they gain.
torch.set_num_threads(1)
os.environ.setdefault("MUJOCO_GL", "egl")
