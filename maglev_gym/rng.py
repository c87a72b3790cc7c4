"""A small seeded generator per batch member, for the compiled env step's measurement noise.

Each member carries one 64-bit state (``MEMBER_DTYPE``'s ``rng``) that its episode's seed
starts, so a member's noise depends on its own episode alone: the single env and a batched
env of one member draw the same numbers, members can be stepped in any order (or in
parallel), and a seed reproduces every run.

The generator is SplitMix64 (G. L. Steele, D. Lea, C. H. Flood, "Fast splittable pseudorandom
number generators", OOPSLA 2014; the generator of Java's ``SplittableRandom``), which passes
BigCrush; normals come two at a time from Marsaglia's polar method (G. Marsaglia, T. A. Bray,
SIAM Review 6, 1964): the Box-Muller transform without its sine and cosine.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit

__all__ = ["next_u64", "uniform", "normal_pair"]

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)


@jit(wraps_around=True)
def next_u64(state):
    """``(new state, 64 random bits)``: one SplitMix64 step."""
    state = state + _GAMMA
    z = state
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return state, z ^ (z >> _S31)


@jit
def uniform(state):
    """``(new state, u)`` with ``u`` uniform on ``[0, 1)`` (53 bits)."""
    state, bits = next_u64(state)
    return state, float(bits >> _S11) * (1.0 / 9007199254740992.0)


@jit
def normal_pair(state):
    """``(new state, n1, n2)``: two independent standard normals (polar method: a point
    uniform in the unit disc, accepted with probability pi / 4)."""
    while True:
        state, u1 = uniform(state)
        state, u2 = uniform(state)
        x, y = 2.0 * u1 - 1.0, 2.0 * u2 - 1.0
        r2 = x * x + y * y
        if 0.0 < r2 < 1.0:
            scale = math.sqrt(-2.0 * math.log(r2) / r2)
            return state, x * scale, y * scale
