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

Caching (``cache=True``, every kernel and njit of the project): numba keys a function's cached machine code on
its own source file only (a documented limitation of its cache: a change to a function defined in another file
and compiled in is not seen). A kernel that calls another file's compiled functions holds its own copy of them:
the simulator's advance (``onboard.sim.vehicle``) compiles in ``onboard.sim.dynamics``, ``onboard.flight.control``
and what they call (allocation, rotations), and the bank's per-sample rule (``onboard.fdi.bank.fdi_feed_one``).
So after editing a file of compiled functions, delete the caches (``__pycache__/*.nbi``, ``*.nbc``) of that file
and of every file that calls into it (for ``onboard/fdi/bank.py``: ``onboard/sim/vehicle``'s too); a fresh
checkout (CI) has none.
The guard where the two would part: ``tests/test_lockstep_exact.py`` and ``tests/test_fdi.py`` compare the
vehicle's call that feeds the bank with ``FdiBank.step`` on each sample, which fails on a stale copy of the rule.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def kernel(fn):
    """Compile ``fn`` as an allocation-free kernel (see the module's docstring); cached like every njit here (and
    like them not recompiled when only another file's function it calls changes: the module's docstring)."""
    return njit(cache=True, _nrt=False)(fn)


@njit(cache=True)
def nan_scratch(size: int) -> np.ndarray:
    """A kernel's scratch array of ``size`` floats, every entry NaN: its cache keys say "never computed"
    (a NaN equals nothing, :func:`onboard.flight.geometry.same_float`)."""
    work = np.empty(size)
    work[:] = np.nan
    return work
