"""Compiled kernels (Numba): random numbers: a xoshiro256+ stream per environment, normals by
the ziggurat (the torch path draws from a torch.Generator instead).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["rng_seed", "uniform", "normal", "unit_normal3", "plane_noise"]


_U64 = np.uint64


@njit(cache=True, error_model="numpy")
def _splitmix(x):
    x = x + _U64(0x9E3779B97F4A7C15)
    z = x
    z = (z ^ (z >> _U64(30))) * _U64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> _U64(27))) * _U64(0x94D049BB133111EB)
    return x, z ^ (z >> _U64(31))


@njit(cache=True, error_model="numpy")
def rng_seed(state, seed, stream):
    x = _U64(seed) * _U64(0x100000001B3) + _U64(stream)
    for i in range(4):
        x, z = _splitmix(x)
        state[i] = z


@njit(cache=True, error_model="numpy")
def _next64(s):
    """Next 64 bits of the xoshiro256+ state ``s[:4]``."""
    result = s[0] + s[3]
    t = s[1] << _U64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = (s[3] << _U64(45)) | (s[3] >> _U64(19))
    return result


@njit(cache=True, error_model="numpy")
def uniform(s):
    """Uniform on [0, 1) (53 bits)."""
    return float(_next64(s) >> _U64(11)) * (1.0 / 9007199254740992.0)


def _ziggurat_tables():
    """Marsaglia & Tsang's 128-layer ziggurat for the standard normal (2000)."""
    dn, vn, m1 = 3.442619855899, 9.91256303526217e-3, 2147483648.0
    kn, wn, fn = np.zeros(128), np.zeros(128), np.zeros(128)
    q = vn / math.exp(-0.5 * dn * dn)
    kn[0] = (dn / q) * m1
    wn[0], wn[127] = q / m1, dn / m1
    fn[0], fn[127] = 1.0, math.exp(-0.5 * dn * dn)
    tn = dn
    for i in range(126, 0, -1):
        dn = math.sqrt(-2.0 * math.log(vn / dn + math.exp(-0.5 * dn * dn)))
        kn[i + 1] = (dn / tn) * m1
        tn = dn
        fn[i] = math.exp(-0.5 * dn * dn)
        wn[i] = dn / m1
    return kn, wn, fn


_ZIG_K, _ZIG_W, _ZIG_F = _ziggurat_tables()


_ZIG_R = 3.442619855899


@njit(cache=True, error_model="numpy")
def normal(s):
    """Standard normal by the ziggurat: one 64-bit draw gives the layer (low 7 bits) and a
    signed 32-bit abscissa (high bits), so the two are independent; the rare draws outside
    a layer's rectangle take the exact wedge or tail test."""
    kn, wn, fn = _ZIG_K, _ZIG_W, _ZIG_F
    while True:
        bits = _next64(s)
        iz = int(bits & _U64(127))
        hz = float(np.int64(bits >> _U64(32))) - 2147483648.0
        if abs(hz) < kn[iz]:
            return hz * wn[iz]
        x = hz * wn[iz]
        if iz == 0:  # the tail beyond r
            while True:
                xt = -math.log(1.0 - uniform(s)) / _ZIG_R
                yt = -math.log(1.0 - uniform(s))
                if yt + yt >= xt * xt:
                    break
            return _ZIG_R + xt if hz > 0 else -_ZIG_R - xt
        if fn[iz] + uniform(s) * (fn[iz - 1] - fn[iz]) < math.exp(-0.5 * x * x):
            return x


@njit(cache=True, error_model="numpy")
def unit_normal3(rs, out):
    while True:
        g0 = normal(rs)
        g1 = normal(rs)
        g2 = normal(rs)
        n = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        if n > 1e-12:
            out[0], out[1], out[2] = g0 / n, g1 / n, g2 / n
            return


@njit(cache=True, error_model="numpy")
def plane_noise(rs, u0, u1, u2, s, out):
    g0 = normal(rs)
    g1 = normal(rs)
    g2 = normal(rs)
    d = g0 * u0 + g1 * u1 + g2 * u2
    out[0], out[1], out[2] = (g0 - d * u0) * s, (g1 - d * u1) * s, (g2 - d * u2) * s
