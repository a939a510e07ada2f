"""How the compiled inner-loop kernels are compiled: :func:`kernel`.

The simulator's and the observer bank's kernels run tens of thousands of times a flight on small arrays.
numba's runtime counts references to every array a compiled function touches, and passing a named tuple of
arrays (a state, the constants) from one compiled function to another costs an atomic increment and decrement
per array, about 20 ns each: more than the arithmetic of most of these functions. A kernel that allocates no
array and returns none needs no counting (its caller, compiled or Python, holds every array it is given), so
:func:`kernel` compiles it without numba's runtime (``_nrt=False``, an option of ``numba.njit`` since numba 0.4x
that numba's own tests use). numba then refuses, when it compiles the function, any allocation in it or in what
it calls, and any array returned that is not one of its arguments: such a function cannot be a kernel, and the
mistake shows at the first call, not as a leak. The arithmetic is untouched (the same machine instructions for
the same expressions), so results are the same bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def kernel(fn):
    """Compile ``fn`` as an allocation-free kernel (see the module's docstring); cached like every njit here."""
    return njit(cache=True, _nrt=False)(fn)


@njit(cache=True)
def nan_scratch(size: int) -> np.ndarray:
    """A kernel's scratch array of ``size`` floats, every entry NaN: its cache keys say "never computed"
    (a NaN equals nothing, :func:`onboard.flight.geometry.same_float`)."""
    work = np.empty(size)
    work[:] = np.nan
    return work
