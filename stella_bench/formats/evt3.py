"""Prophesee EVT 3.0: 16-bit stateful words (type in bits 15-12), decoded by OpenEB's rules.

Decoding (facts in the project's notes, event-formats.md):

- Words before the first TIME_HIGH are skipped, whatever their type.
- t = loops * 2^24 + TIME_HIGH * 4096 + TIME_LOW. A loop is counted when a TIME_HIGH is smaller
  than the previous one by at least 2048 (half its range); a smaller backward step is taken
  literally, and so is a TIME_LOW that steps back.
- When TIME_HIGH changes, TIME_LOW counts as 0 until the next TIME_LOW word; a repeated TIME_HIGH of
  the same value changes nothing.
- ADDR_Y (type 0) sets y for CD events; type 1 (EM) makes the following events non-CD (dropped).
  ADDR_X is one event; VECT_BASE_X sets the base x and the polarity of the vectors after it;
  each VECT_12 / VECT_8 is decoded on its own (bit i: an event at base + i; then base += 12 / 8), a
  superset of OpenEB's 12-12-8 triplets. Events outside the sensor are dropped.
- EXT_TRIGGER (0xA): bit 0 edge, bits 11-8 channel, at the current time. Other types are skipped.

The decoder is a state machine carried across chunks (`Evt3State`), so a file is read in pieces.
The numba kernel is the fast path; `decode_numpy` is a pure-numpy path that gives the same events
(a test holds them equal on random streams) for where numba is not wanted.

Encoding (`encode`) writes what OpenEB's production decoder reads correctly: a TIME_HIGH at every
4096 us step, TIME_LOW when the low part changes, ADDR_Y when y changes, and per (t, y, p) run
either an aligned 12-12-8 vector triplet (VECT_BASE_X, VECT_12, VECT_12, VECT_8: 32 pixels,
base + 32 <= width) for two or more pixels within 32, or ADDR_X for a single pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["Evt3State", "decode", "decode_numpy", "encode"]

# State vector indices (int64): carried from one chunk to the next. The last three count what a
# real stream does not hold (see `stella_bench.formats.plausibility`), from the first TIME_HIGH on:
# words of a reserved type, coordinates beyond the sensor, and TIME_HIGH jumps.
HAVE, HIGH, LOW, LOOPS, Y, CD, BASE, POL, RESERVED, OUTSIDE, JUMPS = range(11)
#: Types no EVT 3.0 stream uses.
RESERVED_TYPES = (0x9, 0xB, 0xC, 0xD)
#: A TIME_HIGH that moves more than this forward (units of 4096 us: about 1 s) or more than
#: `JUMP_BACK` backward (a loop at 2^24 us is a step of +1 modulo 4096) is a jump. A camera sends a
#: TIME_HIGH every few us even when the scene is still, so real streams step by 0 or 1.
JUMP_FORWARD = 256
JUMP_BACK = 16


@dataclass
class Evt3State:
    """The decoder's state between chunks."""

    values: np.ndarray

    @classmethod
    def new(cls) -> Evt3State:
        return cls(np.zeros(11, np.int64))

    def anomalies(self) -> tuple[int, int, int]:
        """(reserved words, coordinates outside the sensor, time jumps) decoded so far."""
        return int(self.values[RESERVED]), int(self.values[OUTSIDE]), int(self.values[JUMPS])


@numba.njit(cache=True)
def _decode_kernel(words, start, state, width, height, x, y, t, p, n, trig, m):  # pragma: no cover - compiled
    """Decode words[start:] into the buffers from positions n (events) and m (triggers); stops
    early, before the word that could overflow a buffer. Returns (n, m, the next word)."""
    have, high, low, loops = state[0], state[1], state[2], state[3]
    cy, cd, base, pol = state[4], state[5], state[6], state[7]
    reserved, outside, jumps = state[8], state[9], state[10]
    cap, trig_cap = len(t), len(trig)
    i = start
    while i < len(words):
        w = np.int64(words[i])
        typ = w >> 12
        c = w & 0xFFF
        if have == 0:
            if typ == 8:
                have, high, low, loops = 1, c, 0, 0
            i += 1
            continue
        if (typ == 2 or typ == 4 or typ == 5) and n + 12 > cap:
            break
        if typ == 0xA and m >= trig_cap:
            break
        if typ == 9 or typ == 0xB or typ == 0xC or typ == 0xD:
            reserved += 1
        if typ == 0 or typ == 1:
            cy = c & 0x7FF
            cd = 1 if typ == 0 else 0
            if typ == 0 and cy >= height:
                outside += 1
        elif typ == 2:
            xx = c & 0x7FF
            if xx >= width:
                outside += 1
            if cd == 1 and cy < height and xx < width:
                x[n], y[n], p[n] = xx, cy, (c >> 11) & 1
                t[n] = (loops << 24) | (high << 12) | low
                n += 1
        elif typ == 3:
            base, pol = c & 0x7FF, (c >> 11) & 1
            if base >= width:
                outside += 1
        elif typ == 4 or typ == 5:
            bits = 12 if typ == 4 else 8
            if cd == 1 and cy < height:
                now = (loops << 24) | (high << 12) | low
                for b in range(bits):
                    if (c >> b) & 1 and base + b < width:
                        x[n], y[n], p[n], t[n] = base + b, cy, pol, now
                        n += 1
            base += bits
        elif typ == 6:
            low = c
        elif typ == 8:
            step = (c - high) & 0xFFF
            if JUMP_FORWARD < step < 4096 - JUMP_BACK:
                jumps += 1
            if high >= 2048 + c:
                loops += 1
            if c != high:
                low = 0
            high = c
        elif typ == 0xA:
            trig[m, 0] = (loops << 24) | (high << 12) | low
            trig[m, 1] = (c >> 8) & 0xF
            trig[m, 2] = c & 1
            m += 1
        i += 1
    state[0], state[1], state[2], state[3] = have, high, low, loops
    state[4], state[5], state[6], state[7] = cy, cd, base, pol
    state[8], state[9], state[10] = reserved, outside, jumps
    return n, m, i


def _grown(array: np.ndarray, used: int, size: int) -> np.ndarray:
    out = np.empty((size, *array.shape[1:]), array.dtype)
    out[:used] = array[:used]
    return out


def decode(words: np.ndarray, state: Evt3State, width: int, height: int):
    """Decode a chunk of uint16 words, updating ``state``.

    Returns
    -------
    (x, y, t, p), triggers
        Event columns (uint16, uint16, int64 us, int8) in stream order, and triggers as an
        (M, 3) int64 array of (t us, channel, edge).

    Buffers start at one event per word (real streams need fewer: vectors pack many events into
    few words, and time words hold none) and double when a chunk needs more.
    """
    words = np.ascontiguousarray(words, np.uint16)
    size = len(words) + 12
    x, y = np.empty(size, np.uint16), np.empty(size, np.uint16)
    t, p = np.empty(size, np.int64), np.empty(size, np.int8)
    trig = np.empty((64, 3), np.int64)
    n = m = i = 0
    while True:
        n, m, i = _decode_kernel(words, i, state.values, width, height, x, y, t, p, n, trig, m)
        if i >= len(words):
            break
        if n + 12 > len(t):
            size = 2 * len(t)
            x, y, t, p = (_grown(a, n, size) for a in (x, y, t, p))
        if m >= len(trig):
            trig = _grown(trig, m, 2 * len(trig))
    return (x[:n], y[:n], t[:n], p[:n]), trig[:m]


def _fill(mask: np.ndarray, values: np.ndarray, initial) -> np.ndarray:
    """At each position, ``values`` at the last position where ``mask`` holds (inclusive), else
    ``initial``."""
    index = np.arange(len(mask))
    last = np.maximum.accumulate(np.where(mask, index, -1))
    return np.where(last >= 0, values[np.maximum(last, 0)], initial)


def decode_numpy(words: np.ndarray, state: Evt3State, width: int, height: int):
    """`decode` without numba: the same state machine as whole-array operations."""
    s = state.values
    w = np.asarray(words, np.uint16).astype(np.int64)
    typ, c = w >> 12, w & 0xFFF
    empty = (np.empty(0, np.uint16), np.empty(0, np.uint16), np.empty(0, np.int64), np.empty(0, np.int8))
    if s[HAVE] == 0:
        first = np.flatnonzero(typ == 8)
        if not len(first):
            return empty, np.empty((0, 3), np.int64)
        s[HAVE], s[HIGH], s[LOW], s[LOOPS] = 1, c[first[0]], 0, 0
        typ, c = typ[first[0] :], c[first[0] :]  # that TIME_HIGH repeats the state: no effect
    if len(typ) == 0:
        return empty, np.empty((0, 3), np.int64)
    # Time: TIME_HIGH values, loops and TIME_LOW resets, each carried forward to every word.
    is_th = typ == 8
    th = c[is_th]
    previous = np.concatenate([[s[HIGH]], th[:-1]])
    # What a real stream does not hold, counted as the kernel counts it.
    s[RESERVED] += int(np.isin(typ, RESERVED_TYPES).sum())
    coord = c & 0x7FF
    s[OUTSIDE] += int(
        (((typ == 0) & (coord >= height)) | (((typ == 2) | (typ == 3)) & (coord >= width))).sum()
    )
    th_step = (th - previous) & 0xFFF
    s[JUMPS] += int(((th_step > JUMP_FORWARD) & (th_step < 4096 - JUMP_BACK)).sum())
    th_loops = s[LOOPS] + np.cumsum(previous >= 2048 + th)
    changed = np.zeros(len(typ), bool)
    changed[np.flatnonzero(is_th)[th != previous]] = True
    loops_at = np.zeros(len(typ), np.int64)
    loops_at[is_th] = th_loops
    high = _fill(is_th, c, s[HIGH])
    loops = _fill(is_th, loops_at, s[LOOPS])
    low = _fill((typ == 6) | changed, np.where(typ == 6, c, 0), s[LOW])
    now = (loops << 24) | (high << 12) | low
    # y, CD flag, vector base and polarity.
    is_y = (typ == 0) | (typ == 1)
    cy = _fill(is_y, c & 0x7FF, s[Y])
    cd = _fill(is_y, (typ == 0).astype(np.int64), s[CD])
    is_base = typ == 3
    step = np.where(typ == 4, 12, np.where(typ == 5, 8, 0))
    done = np.cumsum(step) - step  # vector steps before each word
    base = _fill(is_base, (c & 0x7FF) - done, s[BASE]) + done  # base value + steps since it was set
    pol = _fill(is_base, (c >> 11) & 1, s[POL])
    ok_row = (cd == 1) & (cy < height)
    # Events: ADDR_X words, then vector bits, ordered by (word, bit).
    word_of, bit_of, xs, ps = [], [], [], []
    single = np.flatnonzero((typ == 2) & ok_row)
    word_of.append(single)
    bit_of.append(np.zeros(len(single), np.int64))
    xs.append(c[single] & 0x7FF)
    ps.append((c[single] >> 11) & 1)
    for kind, bits in ((4, 12), (5, 8)):
        vec = np.flatnonzero((typ == kind) & ok_row)
        hit = (c[vec, None] >> np.arange(bits)) & 1
        row, col = np.nonzero(hit)
        word_of.append(vec[row])
        bit_of.append(col.astype(np.int64))
        xs.append(base[vec[row]] + col)
        ps.append(pol[vec[row]])
    words_i, bits_i = np.concatenate(word_of), np.concatenate(bit_of)
    ex, ep = np.concatenate(xs), np.concatenate(ps)
    order = np.lexsort((bits_i, words_i))
    words_i, ex, ep = words_i[order], ex[order], ep[order]
    keep = ex < width
    words_i, ex, ep = words_i[keep], ex[keep], ep[keep]
    events = (ex.astype(np.uint16), cy[words_i].astype(np.uint16), now[words_i], ep.astype(np.int8))
    trig_at = np.flatnonzero(typ == 0xA)
    triggers = np.column_stack([now[trig_at], (c[trig_at] >> 8) & 0xF, c[trig_at] & 1]).astype(np.int64)
    s[HIGH], s[LOW], s[LOOPS] = high[-1], low[-1], loops[-1]
    s[Y], s[CD], s[BASE], s[POL] = cy[-1], cd[-1], base[-1] + step[-1], pol[-1]
    return events, triggers.reshape(-1, 3)


@numba.njit(cache=True)
def _encode_kernel(t, x, y, p, width, out):  # pragma: no cover - compiled
    n = 0
    high = np.int64(-1)  # full TIME_HIGH count (loops included) last written
    low = np.int64(-1)
    cy = np.int64(-1)
    i = 0
    total = len(t)
    while i < total:
        ti = t[i]
        target = ti >> 12
        if high < 0:
            high = target
            out[n] = 0x8000 | (high & 0xFFF)
            n += 1
            low = -1
        while high < target:  # a TIME_HIGH at every 4096 us step, so loops are counted
            high += 1
            out[n] = 0x8000 | (high & 0xFFF)
            n += 1
            low = -1
        if (ti & 0xFFF) != low:
            low = ti & 0xFFF
            out[n] = 0x6000 | low
            n += 1
        j = i
        while j < total and t[j] == ti and y[j] == y[i] and p[j] == p[i]:
            j += 1
        if y[i] != cy:
            cy = y[i]
            out[n] = 0x0000 | cy
            n += 1
        pol = np.int64(p[i]) << 11
        k = i
        while k < j:
            base = np.int64(x[k])
            if base + 32 > width:
                base = width - 32
            mask = np.int64(0)
            kk = k
            if width >= 32:
                while kk < j and x[kk] < base + 32 and ((mask >> (x[kk] - base)) & 1) == 0:
                    mask |= np.int64(1) << (x[kk] - base)
                    kk += 1
            if kk - k >= 2:
                out[n] = 0x3000 | pol | base
                out[n + 1] = 0x4000 | (mask & 0xFFF)
                out[n + 2] = 0x4000 | ((mask >> 12) & 0xFFF)
                out[n + 3] = 0x5000 | ((mask >> 24) & 0xFF)
                n += 4
                k = kk
            else:
                out[n] = 0x2000 | pol | x[k]
                n += 1
                k += 1
        i = j
    return n


def encode(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray, width: int) -> np.ndarray:
    """EVT 3.0 words (uint16) for events with t >= 0, in any order (they are sorted by (t, y, p, x))."""
    t = np.asarray(t, np.int64)
    if len(t) == 0:
        return np.empty(0, np.uint16)
    order = np.lexsort((x, p, y, t))
    t, x, y, p = t[order], np.asarray(x)[order], np.asarray(y)[order], np.asarray(p)[order]
    steps = int((t[-1] >> 12) - (t[0] >> 12)) + 1
    out = np.empty(3 * len(t) + steps + 16, np.uint16)
    n = _encode_kernel(t, x.astype(np.int64), y.astype(np.int64), p.astype(np.int64), int(width), out)
    return out[:n]
