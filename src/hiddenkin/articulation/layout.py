"""Named layouts of the arrays the belief's two paths exchange, and the constants they share.

The compiled kernels (:mod:`hiddenkin.articulation.fused`) take and return flat float64
arrays and tuples; the names below say what each position holds, and both the kernels and
their Python callers (:mod:`hiddenkin.articulation.fit`, :mod:`hiddenkin.articulation.belief`)
index with them. Numeric constants that the torch, NumPy and Numba paths must agree on
live here once.

Numba freezes these module-level values into a kernel when it compiles it, and its on-disk
cache is keyed on the kernel's own source file: after changing a value here, delete the
``__pycache__`` folders of ``hiddenkin/articulation/fused`` (or touch its modules) so the
kernels recompile.
"""

from __future__ import annotations

import math

__all__ = [
    "CHI2_3_MEDIAN",
    "TRIM_CHI2",
    "LOG_2PI",
    "OCCAM_CODES",
    "STATS_WIDTH",
    "PARAMS_WIDTH",
    "PULL_PARAMS_WIDTH",
    "BIRTH_LOGLIK",
]

# --- shared constants --------------------------------------------------------------------

CHI2_3_MEDIAN = 2.365974
"""Median of the chi-square distribution with 3 degrees of freedom: residuals of std ``s``
per coordinate have ``median |r|^2 = CHI2_3_MEDIAN s^2`` (the trimming's robust scale)."""

TRIM_CHI2 = 16.27
"""Default trimming cut in units of the robust scale squared: the 99.9% quantile of chi2_3."""

LOG_2PI = math.log(2 * math.pi)

OCCAM_CODES = {"none": 0, "laplace": 1, "bic": 2}
"""``BeliefConfig.occam`` as the kernels receive it."""

# --- a packed row of sufficient statistics (float64, one per environment) ----------------
# m, sx(3), sy(3), sxy(9, row-major), wxy(3), sxx, syy, origin(3)

ST_M, ST_SX, ST_SY, ST_SXY, ST_WXY, ST_SXX, ST_SYY, ST_ORIGIN = 0, 1, 4, 7, 16, 19, 20, 21
STATS_WIDTH = 24

# --- the update kernel's numeric parameters (``fparams``, float64) ------------------------

P_TEMPERATURE = 0  # likelihood exponent tau
P_OCCAM = 1  # OCCAM_CODES[BeliefConfig.occam]
P_LOG_DQ_REV = 2  # log of the revolute displacement range (rad)
P_LOG_DQ_PRI = 3  # log of the prismatic displacement range (m)
P_OPENING_ONLY = 4  # 1.0 or 0.0
P_ESS_THRESHOLD = 5
P_TEMPERING_ESS = 6
P_MIN_TYPE_FRACTION = 7
P_RW_AXIS = 8  # random-walk axis step (rad)
P_RW_PIVOT = 9  # random-walk pivot step (m)
P_WIDE = 10  # proposal_wide
P_WIDE_PIVOT = 11  # proposal_wide_pivot (m)
P_PIVOT_REACH = 12  # pivot_reach (m); 0 = no far-pivot prior
PARAMS_WIDTH = 13

# --- the still-pull settings the update kernels receive (``pparams``, float64) -------------

PULL_FLOOR = 0  # StillPullConfig.floor (eps)
PULL_WIDTH = 1  # StillPullConfig.width (s)
PULL_GIRDLE = 2  # girdle spread of the births' axes (rad)
PULL_LEVER = 3  # StillPullConfig.lever (m)
PULL_PARAMS_WIDTH = 4

BIRTH_LOGLIK = math.log(0.5)
"""A particle whose still-pull log-likelihood is at most this (the pulls halve its
likelihood or worse) is contradicted: a still-pull update may redraw it (a birth)."""

# --- the update kernel's outputs (a tuple) ------------------------------------------------
# the trimmed fit (as trimmed_stats_kernel returns it), the usability test, then the belief

O_STATS, O_ROTATION, O_TRANSLATION, O_RESIDUAL, O_INLIERS, O_SCALE, O_COUNT = range(7)
TRIM_OUTPUTS = 7
O_USABLE, O_SIGMA, O_INLIER_FRACTION = 7, 8, 9
O_TYPES, O_AXIS, O_PIVOT, O_LOG_WEIGHTS, O_LOGLIK = 10, 11, 12, 13, 14
O_FIRST_ESS, O_RESAMPLED, O_ACCEPT_RW, O_ACCEPT_DATA = 15, 16, 17, 18
UPDATE_OUTPUTS = 19
