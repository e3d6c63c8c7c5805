"""The bounds-checked rerun of the kernel tests is real (README test command, second pytest)."""

from __future__ import annotations

import os

import numba
import numpy as np
import pytest
from numba import njit

CHECKED = os.environ.get("NUMBA_BOUNDSCHECK") == "1"


@pytest.mark.skipif(not CHECKED, reason="runs in the NUMBA_BOUNDSCHECK=1 pass of the test command")
def test_kernels_are_compiled_with_bounds_checks_into_their_own_cache():
    @njit
    def read(a, i):
        return a[i]

    with pytest.raises(IndexError):
        read(np.zeros(3), 5)
    # Numba's cache index does not key on the bounds-check flag: the checked pass must compile
    # into a cache folder of its own, or it would load the unchecked machine code.
    assert numba.config.BOUNDSCHECK and numba.config.CACHE_DIR
    assert os.path.abspath(numba.config.CACHE_DIR) != os.path.abspath("graphsparse_cli")
