"""The plant's inner loop compiled with numba, when numba is there; else the same loop in CPython.

An adapter, like I/O: the physics is sim_backend/plant_kernel.py, pure and runnable without numba.
Compiled, it gives the same bits as in CPython: fastmath stays off (no reassociation, no fused
multiply-add), and every ``math`` function it calls is the C library's, as CPython's are, or
exact (sqrt, copysign), or the same multiplication (degrees). numba has no ``math.remainder``: it
gets libm's ``remainder`` (exact in IEEE 754, as CPython's own implementation is). The machine code
is cached next to the source (numba falls back to a user cache directory when that is not writable,
and to no cache when neither is), so that only the first process compiles (4-6 s) and later ones,
such as each emulator, load it (about 0.5 s, at the first Plant).

``CATENARY_PLANT_PURE=1`` in the environment skips numba: the fallback, e.g. to compare the two.
"""

from __future__ import annotations

import logging
import os

from sim_backend import plant_kernel

log = logging.getLogger(__name__)


def _compile():
    import ctypes
    import ctypes.util
    import math

    import numba
    from llvmlite import binding, ir
    from numba.core import cgutils, types
    from numba.extending import intrinsic, overload

    # libm's remainder by name, so that the cached machine code refers to the symbol (a ctypes
    # function pointer would be an address, which numba cannot cache), bound here to its address.
    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    binding.add_symbol("remainder", ctypes.cast(libm.remainder, ctypes.c_void_p).value)

    @intrinsic
    def libm_remainder(typingctx, x, y):
        def codegen(context, builder, signature, args):
            double = ir.DoubleType()
            fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(double, [double, double]), "remainder")
            return builder.call(fn, args)

        return types.float64(types.float64, types.float64), codegen

    @overload(math.remainder)
    def _remainder(x, y):
        if isinstance(x, types.Float) and isinstance(y, types.Float):
            return lambda x, y: libm_remainder(x, y)

    try:
        return numba.njit(cache=True)(plant_kernel.run)
    except RuntimeError as exc:  # nowhere writable to cache: compile in each process (seconds)
        log.warning("plant loop not cached: %s", exc)
        return numba.njit(plant_kernel.run)


def _select():
    """(run, compiled): ``run(steps, initial, s, c)`` on float64 arrays, as ``plant_kernel.run``."""
    if os.environ.get("CATENARY_PLANT_PURE") == "1":
        return plant_kernel.run_on_lists, False
    try:
        return _compile(), True
    except ImportError as exc:
        log.info("numba unavailable (%s): the plant runs in CPython, 20-50x slower", exc)
        return plant_kernel.run_on_lists, False


run, COMPILED = _select()
