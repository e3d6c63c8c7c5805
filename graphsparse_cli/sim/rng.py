"""Explicit, seeded random state for kernels: xoshiro256** over a ``uint64[4]`` array.

Kernels never touch a hidden global RNG: every random draw takes the state array, mutates it in
place, and is therefore reproducible from the seed that made the state. States are derived from
``numpy.random.SeedSequence`` so that independent streams (world, tree samples, pruner) of one
episode seed never overlap.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_U64 = np.uint64


def make_state(seed_seq: np.random.SeedSequence) -> np.ndarray:
    """A fresh xoshiro state (``uint64[4]``, never all zero) from a seed sequence."""
    state = seed_seq.generate_state(4, dtype=np.uint64)
    if not state.any():
        state[0] = 1
    return state


@njit(cache=True, inline="always")
def _rotl(x, k):
    return (x << _U64(k)) | (x >> _U64(64 - k))


@njit(cache=True)
def next_u64(state):
    """Next 64-bit output; mutates ``state`` (uint64[4])."""
    s0, s1, s2, s3 = state[0], state[1], state[2], state[3]
    result = _rotl(s1 * _U64(5), 7) * _U64(9)
    t = s1 << _U64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    state[0], state[1], state[2], state[3] = s0, s1, s2, s3
    return result


@njit(cache=True)
def uniform(state):
    """Uniform float64 in [0, 1) from the top 53 bits; mutates ``state``."""
    return float(next_u64(state) >> _U64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def uniform_array(state, out):
    """Fill ``out`` (float64[n], mutated) with uniform [0, 1) draws."""
    for i in range(out.shape[0]):
        out[i] = uniform(state)
