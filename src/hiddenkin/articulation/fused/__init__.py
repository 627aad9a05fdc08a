"""Fused CPU kernels of the belief (Numba), one pass of compiled code per environment.

The tensor implementation (:mod:`hiddenkin.articulation.fit`, ``resampling``, ``moves``,
``update``, ``entropy``, ``flow``) is written as batched torch operations, which on a CPU
costs a few microseconds of dispatch per operation: an anchored update issues about a
thousand of them, so at K = 200 it is bound by overhead, not arithmetic. The kernels here
compute the same quantities with the same formulas, particle by particle in compiled
loops:

* :func:`trimmed_stats_kernel`: the trimmed rigid fit and the inliers' sufficient
  statistics (:func:`hiddenkin.articulation.fit.trimmed_stats`). The rotation comes from
  Horn's quaternion method (the top eigenvector of a symmetric 4x4 matrix, by Jacobi
  sweeps), which gives the same optimal proper rotation as the SVD with the reflection
  fix, without needing LAPACK.
* :func:`update_kernel` (and :func:`update_kernel_parallel`, the environments spread over
  threads): the trimming, then the re-weighting with adaptive tempering, stratified
  resampling, and the Metropolis-Hastings sweeps of the anchored mode
  (:func:`hiddenkin.articulation.update.update_belief`).
* :func:`pull_update_kernel`: an update that folds in a pull that moved nothing
  (:mod:`hiddenkin.articulation.pulls`): the same re-weighting, tempering, resampling and
  moves, the still pulls in every particle's target, and births of prismatic axes the
  pulls leave open; the pull term also enters every :func:`update_kernel` once a still
  pull is remembered.
* :func:`entropy_kernel` and :func:`flow_kernel`: the belief entropy (each pair's kernel
  evaluated once) and the flow (axis distances by direct cross products).

What differs from the tensor path, by design:

* Random numbers come from a xoshiro256+ generator per environment (normals by the
  ziggurat), seeded from one integer the caller draws from its ``torch.Generator``: the
  same seed gives the same result, on any number of threads, and an environment's update
  does not depend on which other environments share the batch.
* Each environment runs its own number of tempering levels and sweeps (the tensor path
  takes the batch's largest); for ``N = 1`` the two are the same algorithm.
* Trimming residuals are float64 (the tensor path uses float32), which can only move points
  that lie within round-off of the cut.

Each module here is the compiled twin of the torch module of the same name:
``fused/fit.py`` of ``articulation/fit.py`` (statistics, trimmed rigid fit, likelihood,
screw axis), ``fused/resampling.py``, ``fused/moves.py`` (the proposal's density),
``fused/update.py`` (the whole anchored update), ``fused/pulls.py`` (the still-pull
likelihood and births), ``fused/entropy.py``, ``fused/flow.py``;
``fused/rng.py`` holds the random streams and ``fused/common.py`` the joint-type codes.
Parameters and outputs travel in the named layouts of :mod:`hiddenkin.articulation.layout`.

The kernels are compiled on first use and cached on disk (``cache=True``), so later
processes load them in well under a second. Sizes: ``N`` environments, ``K`` particles,
``M`` points.
"""

from __future__ import annotations

from hiddenkin.articulation.fused.entropy import entropy_kernel
from hiddenkin.articulation.fused.fit import (
    kabsch_kernel,
    log_likelihood_kernel,
    screw_kernel,
    trimmed_stats_kernel,
)
from hiddenkin.articulation.fused.flow import flow_kernel
from hiddenkin.articulation.fused.moves import proposal_log_density_kernel
from hiddenkin.articulation.fused.pulls import pull_log_likelihood_kernel, pull_sample_kernel
from hiddenkin.articulation.fused.resampling import stratified_resample_kernel
from hiddenkin.articulation.fused.update import (
    pull_update_kernel,
    update_kernel,
    update_kernel_parallel,
)

__all__ = [
    "trimmed_stats_kernel",
    "update_kernel",
    "update_kernel_parallel",
    "log_likelihood_kernel",
    "stratified_resample_kernel",
    "kabsch_kernel",
    "screw_kernel",
    "entropy_kernel",
    "flow_kernel",
    "proposal_log_density_kernel",
    "pull_update_kernel",
    "pull_log_likelihood_kernel",
    "pull_sample_kernel",
]
