"""The sensors' noise stream, drawn inside the twin's compiled loop: numpy's PCG64 bit generator
and its ziggurat standard normal, the same numbers in the same order as
``numpy.random.Generator.standard_normal`` on the same generator.

A generator's state is carried into the loop as four unsigned 64-bit words (:func:`take`) and
handed back after it (:func:`give_back`), so the numpy generator continues exactly where a bulk
``standard_normal((n, 3))`` would have left it. Compiled inline, the draws cost a few integer
operations per tick, where the physics' chains of dependent floating-point operations leave the
processor room, instead of a pass over the whole record and a call into numpy per number.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import config as numba_config
from numba import njit, types
from numba.extending import intrinsic

# numba's copy of numpy's ziggurat tables (256 layers): the tables numpy's own draws use
from numba.np.random._constants import fi_double, ki_double, wi_double, ziggurat_nor_inv_r, ziggurat_nor_r

from rdht._validate import InputError

#: PCG64's 128-bit LCG multiplier (O'Neill's PCG_DEFAULT_MULTIPLIER_128, numpy's PCG64)
_MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645
_MASK64 = (1 << 64) - 1
_WI, _KI, _FI = wi_double.copy(), ki_double.copy(), fi_double.copy()
_NOR_R, _NOR_INV_R = float(ziggurat_nor_r), float(ziggurat_nor_inv_r)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2^-53: the top 53 bits of a draw as a double in [0, 1)


def _pcg64_next_py(hi, lo, inc_hi, inc_lo):
    """:func:`_pcg64_next` in Python integers (what runs with numba's JIT disabled)."""
    state = (((int(hi) << 64) | int(lo)) * _MULTIPLIER + ((int(inc_hi) << 64) | int(inc_lo))) & ((1 << 128) - 1)
    new_hi, new_lo = state >> 64, state & _MASK64
    xored, rot = new_hi ^ new_lo, new_hi >> 58
    out = ((xored >> rot) | (xored << (-rot & 63))) & _MASK64
    return np.uint64(new_hi), np.uint64(new_lo), np.uint64(out)


@intrinsic
def _pcg64_next(typingctx, hi, lo, inc_hi, inc_lo):
    """One PCG64 step on the 128-bit state (hi, lo) with increment (inc_hi, inc_lo): returns
    (new hi, new lo, output) with the XSL-RR output of the new state (numpy's pcg64_next64)."""
    u64 = types.uint64
    sig = types.UniTuple(u64, 3)(u64, u64, u64, u64)

    def codegen(context, builder, signature, args):
        i64, i128 = ir.IntType(64), ir.IntType(128)
        c64 = ir.Constant(i128, 64)

        def wide(h, l):
            return builder.or_(builder.shl(builder.zext(h, i128), c64), builder.zext(l, i128))

        state = builder.add(builder.mul(wide(args[0], args[1]), ir.Constant(i128, _MULTIPLIER)), wide(args[2], args[3]))
        new_hi = builder.trunc(builder.lshr(state, c64), i64)
        new_lo = builder.trunc(state, i64)
        xored = builder.xor(new_hi, new_lo)
        rot = builder.lshr(new_hi, ir.Constant(i64, 58))
        back = builder.and_(builder.sub(ir.Constant(i64, 0), rot), ir.Constant(i64, 63))
        out = builder.or_(builder.lshr(xored, rot), builder.shl(xored, back))
        return context.make_tuple(builder, signature.return_type, [new_hi, new_lo, out])

    return sig, codegen


if numba_config.DISABLE_JIT:  # an intrinsic has no Python body: the same step in Python integers
    _pcg64_next = _pcg64_next_py


@njit(cache=True, nogil=True, inline="always")
def _unit(hi, lo, inc_hi, inc_lo):
    """(hi, lo, u): one draw as a double in [0, 1) (numpy's next_double: the top 53 bits)."""
    hi, lo, r = _pcg64_next(hi, lo, inc_hi, inc_lo)
    # below 2^53: converted as a signed integer, one instruction instead of the unsigned sequence
    return hi, lo, np.float64(np.int64(r >> np.uint64(11))) * _TO_UNIT


@njit(cache=True, nogil=True)
def _tail(hi, lo, inc_hi, inc_lo, idx, rabs, x):
    """The ziggurat's rare branches (about 0.7 % of draws): the base strip's tail (idx 0) beyond
    r by Marsaglia's exponential method, the other strips' wedge by rejection against the density.
    Returns (hi, lo, accepted, x)."""
    if idx == 0:
        while True:
            hi, lo, u = _unit(hi, lo, inc_hi, inc_lo)
            xx = -_NOR_INV_R * np.log1p(-u)
            hi, lo, u = _unit(hi, lo, inc_hi, inc_lo)
            yy = -np.log1p(-u)
            if yy + yy > xx * xx:
                if (rabs >> np.uint64(8)) & np.uint64(1):
                    return hi, lo, True, -(_NOR_R + xx)
                return hi, lo, True, _NOR_R + xx
    hi, lo, u = _unit(hi, lo, inc_hi, inc_lo)
    return hi, lo, (_FI[idx - 1] - _FI[idx]) * u + _FI[idx] < np.exp(-0.5 * x * x), x


@njit(cache=True, nogil=True, inline="always")
def standard_normal(hi, lo, inc_hi, inc_lo):
    """(hi, lo, z): one standard normal draw from the PCG64 state (hi, lo) with increment
    (inc_hi, inc_lo), as numpy's ``Generator.standard_normal`` draws it (ziggurat, 256 layers:
    8 bits pick the layer, 1 the sign, 52 the position)."""
    while True:
        hi, lo, r = _pcg64_next(hi, lo, inc_hi, inc_lo)
        idx = np.intp(r & np.uint64(0xFF))
        r = r >> np.uint64(8)
        rabs = (r >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
        x = np.float64(np.int64(rabs)) * _WI[idx]  # rabs < 2^52: exact as a signed integer
        if r & np.uint64(1):
            x = -x
        if rabs < _KI[idx]:
            return hi, lo, x
        hi, lo, ok, x = _tail(hi, lo, inc_hi, inc_lo, idx, rabs, x)
        if ok:
            return hi, lo, x


def take(rng: np.random.Generator) -> np.ndarray:
    """The state of ``rng`` (a PCG64 generator) as four uint64 words: state high, low, increment
    high, low (what the compiled draws advance in place)."""
    st = rng.bit_generator.state
    if st["bit_generator"] != "PCG64":
        raise InputError(f"the compiled noise stream needs a PCG64 generator, got {st['bit_generator']}")
    s, inc = st["state"]["state"], st["state"]["inc"]
    return np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64], dtype=np.uint64)


def give_back(rng: np.random.Generator, words: np.ndarray) -> None:
    """Set ``rng``'s state from the words :func:`take` made and the compiled draws advanced."""
    st = rng.bit_generator.state
    hi, lo = int(words[0]), int(words[1])
    st["state"]["state"] = (hi << 64) | lo
    rng.bit_generator.state = st


@njit(cache=True, nogil=True)
def fill(words, out):
    """Fill ``out`` (any shape, C order) with standard normals from the state ``words``
    (advanced in place): the same numbers as ``rng.standard_normal(out=out)``."""
    hi, lo, inc_hi, inc_lo = words[0], words[1], words[2], words[3]
    flat = out.reshape(out.size)
    for i in range(flat.size):
        hi, lo, flat[i] = standard_normal(hi, lo, inc_hi, inc_lo)
    words[0], words[1] = hi, lo
