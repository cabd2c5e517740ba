"""Adaptive context-modelled range coding of integer symbols.

The entropy coder behind `motion4d.apps.transform_coding.pack_levels`: a
carry-less range coder (Subbotin's 32-bit scheme, as described by Schindler
[1]_ and Martin [2]_) driven by adaptive frequency tables, one per context
(for the DCT levels: luma or chroma x coefficient position, the contexts of
`entropy_bits`). Values are folded to non-negative integers (zig-zag sign
folding); folded values below ``ESCAPE`` are coded with their context's
adaptive model, larger ones as ``ESCAPE`` followed by two uniform bytes. Every
table starts flat and adds ``INCREMENT`` to a coded symbol, halving all counts
when the total would exceed 2^16, so the coder learns each context's
distribution as it goes and the decoder, updating the same tables, stays in step.

References
----------
.. [1] M. Schindler, "A fast renormalisation for arithmetic coding", Data
   Compression Conference 1998.
.. [2] G. N. N. Martin, "Range encoding: an algorithm for removing redundancy
   from a digitised message", Video & Data Recording Conference, 1979.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["ESCAPE", "new_tables", "range_decode", "range_encode"]

ESCAPE = 40
_ALPHABET = ESCAPE + 1
_INCREMENT = 24
_MAX_TOTAL = 1 << 16


def new_tables(num_contexts: int) -> tuple[np.ndarray, np.ndarray]:
    """Fresh adaptive tables (flat counts) for `num_contexts` contexts: (freq, total).

    Pass the same tables to consecutive `range_encode` calls (and, in the same
    order, to `range_decode`) to let the models keep learning across calls.
    """
    freq = np.ones((int(num_contexts), _ALPHABET), np.int64)
    return freq, freq.sum(axis=1)


@njit(cache=True)
def _adapt(freq, total, ctx, sym):
    """Count a coded symbol in its context's table; halve the counts past 2^16."""
    freq[ctx, sym] += _INCREMENT
    total[ctx] += _INCREMENT
    if total[ctx] > _MAX_TOTAL:
        t = 0
        for s in range(freq.shape[1]):
            freq[ctx, s] = (freq[ctx, s] + 1) // 2
            t += freq[ctx, s]
        total[ctx] = t


@njit(cache=True)
def _renormalise(low, rng):
    """Subbotin's carry-less test: (shift a byte out?, the range to shift).

    A byte leaves when the top bytes of ``low`` and ``low + rng`` agree, or, when the
    range has fallen below 2^16 without that, after shrinking the range so that
    ``low + rng`` ends at the next multiple of 2^16 (the carry-less trick).
    """
    top, bot, mask = np.uint64(1 << 24), np.uint64(1 << 16), np.uint64(0xFFFFFFFF)
    if (low ^ ((low + rng) & mask)) < top:
        return True, rng
    if rng < bot:
        return True, (np.uint64(0) - low) & (bot - np.uint64(1))
    return False, rng


@njit(cache=True)
def _narrow(low, rng, c, f):
    """The sub-range of a coded symbol: start ``c`` and width ``f`` in units of ``rng``.

    The one interval update of the encoder and the decoder, which must agree to the bit.
    """
    return (low + np.uint64(c) * rng) & np.uint64(0xFFFFFFFF), rng * np.uint64(f)


@njit(cache=True)
def _encode_kernel(values, contexts, freq, total):
    mask = np.uint64(0xFFFFFFFF)
    out = np.empty(4 * len(values) + 16, np.uint8)
    n = 0
    low = np.uint64(0)
    rng = mask
    for i in range(len(values)):
        v = values[i]
        ctx = contexts[i]
        sym = v if v < ESCAPE else ESCAPE
        cum = 0
        for s in range(sym):
            cum += freq[ctx, s]
        # the coded symbol, then (for an escape) two uniform bytes of the value
        steps = 1 if sym < ESCAPE else 3
        for step in range(steps):
            if step == 0:
                c, f, t = cum, freq[ctx, sym], total[ctx]
            else:
                rest = v - ESCAPE
                c = (rest >> 8) & 255 if step == 1 else rest & 255
                f, t = 1, 256
            rng = rng // np.uint64(t)
            low, rng = _narrow(low, rng, c, f)
            while True:
                shift, rng = _renormalise(low, rng)
                if not shift:
                    break
                out[n] = np.uint8(low >> np.uint64(24))
                n += 1
                low = (low << np.uint64(8)) & mask
                rng = (rng << np.uint64(8)) & mask
        _adapt(freq, total, ctx, sym)
    for _ in range(4):
        out[n] = np.uint8(low >> np.uint64(24))
        n += 1
        low = (low << np.uint64(8)) & mask
    return out[:n]


@njit(cache=True)
def _decode_kernel(data, contexts, freq, total):
    mask = np.uint64(0xFFFFFFFF)
    values = np.empty(len(contexts), np.int64)
    pos = 0
    code = np.uint64(0)
    for _ in range(4):
        b = data[pos] if pos < len(data) else 0
        code = ((code << np.uint64(8)) | np.uint64(b)) & mask
        pos += 1
    low = np.uint64(0)
    rng = mask
    for i in range(len(contexts)):
        ctx = contexts[i]
        sym = 0
        rest = 0
        steps = 1
        step = 0
        while step < steps:
            t = total[ctx] if step == 0 else 256
            rng = rng // np.uint64(t)
            target = np.int64(((code - low) & mask) // rng)
            if target >= t:
                target = t - 1
            if step == 0:
                cum = 0
                s = 0
                while cum + freq[ctx, s] <= target:
                    cum += freq[ctx, s]
                    s += 1
                sym = s
                c, f = cum, freq[ctx, s]
                if sym == ESCAPE:
                    steps = 3
            else:
                c, f = target, 1
                rest = (rest << 8) | target
            low, rng = _narrow(low, rng, c, f)
            while True:
                shift, rng = _renormalise(low, rng)
                if not shift:
                    break
                b = data[pos] if pos < len(data) else 0
                pos += 1
                code = ((code << np.uint64(8)) | np.uint64(b)) & mask
                low = (low << np.uint64(8)) & mask
                rng = (rng << np.uint64(8)) & mask
            step += 1
        values[i] = sym if sym < ESCAPE else ESCAPE + rest
        _adapt(freq, total, ctx, sym)
    return values, pos


def range_encode(
    values: np.ndarray,
    contexts: np.ndarray,
    num_contexts: int,
    tables: tuple[np.ndarray, np.ndarray] | None = None,
) -> bytes:
    """Range-code non-negative integers (< ESCAPE + 65536), each with its context's model.

    Parameters
    ----------
    values : ndarray of shape (N,), int
    contexts : ndarray of shape (N,), int in [0, num_contexts)
    num_contexts : int
    tables : (freq, total), optional
        Adaptive tables of `new_tables`, updated in place; fresh ones by default.

    Returns
    -------
    bytes
    """
    v = np.ascontiguousarray(values, np.int64)
    if v.size and (v.min() < 0 or v.max() >= ESCAPE + 65536):
        raise ValueError(f"values must lie in [0, {ESCAPE + 65536}); got {v.min()}..{v.max()}")
    ctx = np.ascontiguousarray(contexts, np.int64)
    freq, total = tables if tables is not None else new_tables(num_contexts)
    return _encode_kernel(v, ctx, freq, total).tobytes()


def range_decode(
    data: bytes,
    contexts: np.ndarray,
    num_contexts: int,
    tables: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Inverse of `range_encode`, given the same contexts (and tables in the same state).

    Raises
    ------
    ValueError
        When the data ends more than the coder's flush length early (truncated).
    """
    buf = np.frombuffer(data, np.uint8)
    ctx = np.ascontiguousarray(contexts, np.int64)
    freq, total = tables if tables is not None else new_tables(num_contexts)
    values, used = _decode_kernel(buf, ctx, freq, total)
    if used > len(buf):
        raise ValueError("corrupt compressed data: the range-coded stream is truncated")
    return values
