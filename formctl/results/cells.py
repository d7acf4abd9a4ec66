"""Compiled CSV cells: ``%.9g`` of float64 values and whole rows, as bytes.

Python's ``"%.9g" % x`` costs about half a microsecond a value; a column3 run writes 680,000
of them. `write_rows` formats them in compiled code, the same bytes as Python's:

* **digits.** For finite x with 1e-290 < |x| < 1e290, with e = ⌊log10 |x|⌋ (corrected so that
  y = |x|·10^(8−e) lies in [1e8, 1e9)), the nine significant digits are D = ⌊y + ½⌋ (and
  D = 10⁸, e + 1 when that carries to 10⁹). y is within 4·10⁻⁷ of the exact |x|·10^(8−e)
  (two roundings of relative size 2⁻⁵³ on a number below 10⁹), so when y's fraction is
  farther than `TIE_WINDOW` from ½ this D is the correctly rounded one that Python gives.
  Values nearer a tie, below 1e-290 (subnormals too) or above 1e290 are
  *flagged* (`float_digits`) and formatted by Python itself (`formctl.results.table`).
* **layout** (C's ``%g`` with precision 9): exponent −4 ≤ e < 9 in fixed notation, else
  ``d.dddddddde±XX``; trailing zeros and a bare point removed; ``-`` for negatives and −0;
  ``inf``, ``-inf``; NaN is an empty cell (pandas' ``na_rep``).

Kernels here call nothing from `formctl.kernels` (numba's cache watches each file on its own;
see the note there), and are compiled once like those (``formctl compile``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from formctl import kernels

_CACHE = kernels._CACHE  # the same test of a writable numba cache
#: Distance of y's fraction from ½ below which Python formats the value [units of the 9th digit].
TIE_WINDOW = 1e-5
#: Widest ``%.9g`` cell: ``-1.23456789e-100`` [bytes].
FLOAT_WIDTH = 16
#: Widest int64 cell [bytes].
INT_WIDTH = 20

_POW10 = np.array([10.0**k for k in range(-300, 301)])


@njit(cache=_CACHE)
def _digits(x, pow10):
    """(D, e) of |x|: D the 9 significant digits, e the decimal exponent; D < 0: flagged."""
    a = abs(x)
    if not (a > 1e-290 and a < 1e290):
        return -1, 0
    e = int(math.floor(math.log10(a)))
    for _ in range(4):
        y = a * pow10[300 + 8 - e]
        if y >= 1e9:
            e += 1
        elif y < 1e8:
            e -= 1
        else:
            break
    y = a * pow10[300 + 8 - e]
    if y < 1e8 or y >= 1e9:
        return -1, 0
    f = math.floor(y)
    if abs(y - f - 0.5) < TIE_WINDOW:
        return -1, 0
    d = int(f) + (1 if y - f > 0.5 else 0)
    if d == 1_000_000_000:
        d = 100_000_000
        e += 1
    return d, e


@njit(cache=_CACHE)
def float_digits(values, pow10):
    """(K, n) float64 → (digits, exponents), both (K, n) int64: the 9 significant digits D and
    the decimal exponent e of each finite non-zero value; D = −1 for those Python must format
    (flagged), D = 0 for zero, NaN and ±inf (written by `_put_float` from the value)."""
    K, n = values.shape
    digits = np.zeros((K, n), np.int64)
    exps = np.zeros((K, n), np.int64)
    for k in range(K):
        for i in range(n):
            x = values[k, i]
            if x == x and x != 0.0 and abs(x) != np.inf:
                digits[k, i], exps[k, i] = _digits(x, pow10)
    return digits, exps


@njit(cache=_CACHE)
def _put_float(x, d, e, buf, p, digs):
    """Write ``%.9g`` of x (not flagged; D = d, exponent e from `float_digits`) at buf[p];
    returns the new end (digs: 9 bytes of scratch)."""
    if x != x:
        return p
    if x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0):
        buf[p] = 45  # -
        p += 1
    if x == 0.0:
        buf[p] = 48
        return p + 1
    if abs(x) == np.inf:
        buf[p] = 105  # inf
        buf[p + 1] = 110
        buf[p + 2] = 102
        return p + 3
    for j in range(8, -1, -1):
        digs[j] = 48 + d % 10
        d //= 10
    last = 8  # index of the last digit kept (trailing zeros dropped)
    while last > 0 and digs[last] == 48:
        last -= 1
    if -4 <= e < 9:
        if e >= 0:
            for j in range(e + 1):
                buf[p] = digs[j]
                p += 1
            if last > e:
                buf[p] = 46  # .
                p += 1
                for j in range(e + 1, last + 1):
                    buf[p] = digs[j]
                    p += 1
        else:
            buf[p] = 48
            buf[p + 1] = 46
            p += 2
            for _ in range(-e - 1):
                buf[p] = 48
                p += 1
            for j in range(last + 1):
                buf[p] = digs[j]
                p += 1
        return p
    buf[p] = digs[0]
    p += 1
    if last > 0:
        buf[p] = 46
        p += 1
        for j in range(1, last + 1):
            buf[p] = digs[j]
            p += 1
    buf[p] = 101  # e
    buf[p + 1] = 45 if e < 0 else 43
    p += 2
    a = -e if e < 0 else e
    if a >= 100:
        buf[p] = 48 + a // 100
        p += 1
    buf[p] = 48 + (a // 10) % 10
    buf[p + 1] = 48 + a % 10
    return p + 2


@njit(cache=_CACHE)
def _put_int(v, buf, p, tmp):
    if v < 0:
        buf[p] = 45
        p += 1
        v = -v
    n = 0
    while True:
        tmp[n] = 48 + v % 10
        n += 1
        v //= 10
        if v == 0:
            break
    for j in range(n - 1, -1, -1):
        buf[p] = tmp[j]
        p += 1
    return p


@njit(cache=_CACHE)
def write_rows(kinds, slots, floats, digits, exps, ints, codes, words, word_start, extra,
               extra_start, buf):  # fmt: skip
    """Write n CSV rows into ``buf`` (uint8, large enough); returns the bytes written.

    Column c is of kind 0 (float: row ``slots[c]`` of ``floats`` (Kf, n)), 1 (int64: of
    ``ints``) or 2 (text: codes into ``words``, the cells' bytes concatenated, cell w at
    ``words[word_start[w]:word_start[w + 1]]``). ``digits``, ``exps``: `float_digits` of
    ``floats``, where a flagged value's digit −1 has been replaced by −1 − j, j the index of
    its Python-formatted bytes in ``extra``/``extra_start`` (the layout of words).
    """
    n = floats.shape[1] if floats.shape[0] else (ints.shape[1] if ints.shape[0] else codes.shape[1])
    C = kinds.shape[0]
    p = 0
    scratch = np.empty(INT_WIDTH, np.uint8)
    for i in range(n):
        for c in range(C):
            if c:
                buf[p] = 44  # ,
                p += 1
            k = kinds[c]
            s = slots[c]
            if k == 0:
                d = digits[s, i]
                if d >= 0:
                    p = _put_float(floats[s, i], d, exps[s, i], buf, p, scratch)
                else:
                    f = -1 - d
                    for j in range(extra_start[f], extra_start[f + 1]):
                        buf[p] = extra[j]
                        p += 1
            elif k == 1:
                p = _put_int(ints[s, i], buf, p, scratch)
            else:
                w = codes[s, i]
                for j in range(word_start[w], word_start[w + 1]):
                    buf[p] = words[j]
                    p += 1
        buf[p] = 10
        p += 1
    return p


def pow10() -> np.ndarray:
    """10^k for k = −300 … 300 (index k + 300), as the kernels take it."""
    return _POW10


kernels.light_cache_loads(globals())
