"""numpy's default bit generator, PCG64, in compiled code, for kernels that draw without
the GIL.

numpy's ``Generator`` can only be called from Python, one generator per call: a thread
filling a thousand envs' disturbance blocks would take the GIL back a thousand times per
refill and stall the thread that steps the batch. These functions step the same generator
(``PCG64``'s 128-bit LCG with the XSL-RR output, numpy's ``random_standard_uniform``
conversion) from a state held as four ``uint64`` words, so one compiled call can draw for
every env. The values are numpy's bit for bit (tested against ``Generator(PCG64(seed))``).
The 64 x 64 -> 128-bit product is one LLVM ``i128`` multiply (``_mul_high``).
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["state_words", "next_double"]

_MULT_HIGH = np.uint64(0x2360ED051FC65DA4)  # PCG's default 128-bit multiplier
_MULT_LOW = np.uint64(0x4385DF649FCCF645)
_ZERO, _ONE = np.uint64(0), np.uint64(1)
_SHIFT_DOUBLE, _SHIFT_ROTATION = np.uint64(11), np.uint64(58)
_BITS, _LAST_BIT = np.uint64(64), np.uint64(63)


@intrinsic
def _mul_high(typingctx, a, b):
    """The high 64 bits of the 128-bit product of two ``uint64``."""
    signature = types.uint64(types.uint64, types.uint64)

    def codegen(context, builder, sig, args):
        wide = ir.IntType(128)
        product = builder.mul(builder.zext(args[0], wide), builder.zext(args[1], wide))
        return builder.trunc(builder.lshr(product, ir.Constant(wide, 64)), ir.IntType(64))

    return signature, codegen


def state_words(bit_generator: np.random.PCG64) -> np.ndarray:
    """A ``PCG64``'s state as ``uint64`` words ``(state high, state low, inc high, inc low)``."""
    state = bit_generator.state["state"]
    mask = (1 << 64) - 1
    return np.array([state["state"] >> 64, state["state"] & mask, state["inc"] >> 64,
                     state["inc"] & mask], dtype=np.uint64)


@numba.njit(inline="always")
def next_double(high: np.uint64, low: np.uint64, inc_high: np.uint64, inc_low: np.uint64
                ) -> tuple[np.uint64, np.uint64, float]:
    """One step of the generator with state ``(high, low)`` and increment ``inc``: the new
    state and the ``Generator.random()`` value it gives, a multiple of ``2^-53`` in
    ``[0, 1)``."""
    product_low = low * _MULT_LOW  # state * multiplier + inc, modulo 2^128
    high = _mul_high(low, _MULT_LOW) + high * _MULT_LOW + low * _MULT_HIGH  # type: ignore[call-arg]
    low = product_low + inc_low
    high = high + inc_high + (_ONE if low < product_low else _ZERO)
    value, rotation = high ^ low, high >> _SHIFT_ROTATION  # XSL-RR
    out = (value >> rotation) | (value << ((_BITS - rotation) & _LAST_BIT))
    return high, low, (out >> _SHIFT_DOUBLE) * (1.0 / 9007199254740992.0)
