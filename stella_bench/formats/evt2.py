"""Prophesee EVT 2.0 (32-bit words) and EVT 2.1 (64-bit, 32-pixel vectors of one polarity).

EVT 2.0, type in bits 31-28: 0x0 CD_OFF / 0x1 CD_ON (27-22 timestamp LSBs, 21-11 x, 10-0 y), 0x8
TIME_HIGH (27-0: timestamp bits 33..6), 0xA EXT_TRIGGER (27-22 LSBs, 12-8 channel, bit 0 edge);
other types are skipped. t = TIME_HIGH << 6 | LSBs, 34 bits (4.8 hours: no loop to count).

EVT 2.1, type in bits 63-60: 0x0 NEG / 0x1 POS (59-54 LSBs, 53-43 x of the group, 42-32 y,
31-0 valid mask: bit i is pixel x + i), 0x8 TIME_HIGH (59-32), 0xA trigger as in 2.0 in the upper
half. Byte order 'little' is a plain little-endian 64-bit word; 'legacy' (what the IMX636 sends)
stores the upper half first, then the mask, each half little-endian.

Events (and triggers) before the first TIME_HIGH are dropped, as OpenEB does. These formats carry
no state but the last TIME_HIGH, so whole-array numpy decodes them fast enough without numba.
"""

from __future__ import annotations

import numpy as np

__all__ = ["decode_evt2", "decode_evt21", "encode_evt2", "evt21_words", "new_state"]


# The decoder state (int64): [have, time_high, then what a real stream does not hold, counted from
# the first TIME_HIGH on (see `stella_bench.formats.plausibility`): reserved words, coordinates
# beyond the sensor, TIME_HIGH jumps].
HAVE, HIGH, RESERVED, OUTSIDE, JUMPS = range(5)
#: The types an EVT 2.0 / 2.1 stream uses; any other is reserved.
KNOWN_TYPES = (0x0, 0x1, 0x8, 0xA, 0xE, 0xF)
#: A TIME_HIGH (units of 64 us) that moves more than this forward (1 s) or backward (1 ms) is a
#: jump: a camera sends one every 64 us even when nothing moves. These formats have no loop.
JUMP_FORWARD = 15_625
JUMP_BACK = 16


def new_state() -> np.ndarray:
    """A fresh decoder state for `decode_evt2` and `decode_evt21`."""
    return np.zeros(5, np.int64)


def _time_high(types: np.ndarray, payload: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The TIME_HIGH in effect at each word (-1 before any) and whether one is; updates ``state``
    (the time and the reserved-word and jump counts)."""
    is_th = types == 8
    index = np.arange(len(types))
    last = np.maximum.accumulate(np.where(is_th, index, -1))
    initial = state[HIGH] if state[HAVE] else -1
    high = np.where(last >= 0, payload[np.maximum(last, 0)], initial)
    timed = high >= 0
    if is_th.any():
        th = payload[is_th]
        previous = np.concatenate([[state[HIGH] if state[HAVE] else th[0]], th[:-1]])
        step = th - previous
        state[JUMPS] += int(((step > JUMP_FORWARD) | (step < -JUMP_BACK)).sum())
        state[HAVE], state[HIGH] = 1, th[-1]
    state[RESERVED] += int((~np.isin(types, KNOWN_TYPES) & timed).sum())
    return high, timed


def decode_evt2(words: np.ndarray, state: np.ndarray, width: int, height: int):
    """Decode uint32 EVT 2.0 words; ``state`` from `new_state` (updated)."""
    w = np.asarray(words, np.uint32).astype(np.int64)
    types = w >> 28
    high, timed = _time_high(types, w & 0x0FFFFFFF, state)
    lsb = (w >> 22) & 0x3F
    cd = ((types == 0) | (types == 1)) & timed
    x, y = (w >> 11) & 0x7FF, w & 0x7FF
    inside = (x < width) & (y < height)
    state[OUTSIDE] += int((cd & ~inside).sum())
    cd &= inside
    events = (
        x[cd].astype(np.uint16),
        y[cd].astype(np.uint16),
        (high[cd] << 6) | lsb[cd],
        types[cd].astype(np.int8),
    )
    trig = (types == 0xA) & timed
    triggers = np.column_stack([(high[trig] << 6) | lsb[trig], (w[trig] >> 8) & 0x1F, w[trig] & 1])
    return events, triggers.astype(np.int64).reshape(-1, 3)


def evt21_words(raw: np.ndarray, endianness: str) -> np.ndarray:
    """64-bit EVT 2.1 words from the file's bytes as uint32 pairs, for either byte order."""
    pairs = np.asarray(raw, np.uint32).reshape(-1, 2).astype(np.uint64)
    if endianness == "legacy":  # upper half first
        return (pairs[:, 0] << np.uint64(32)) | pairs[:, 1]
    return (pairs[:, 1] << np.uint64(32)) | pairs[:, 0]


def decode_evt21(words: np.ndarray, state: np.ndarray, width: int, height: int):
    """Decode uint64 EVT 2.1 words (from `evt21_words`); ``state`` from `new_state` (updated)."""
    w = np.asarray(words, np.uint64)
    upper = (w >> np.uint64(32)).astype(np.int64)
    mask = (w & np.uint64(0xFFFFFFFF)).astype(np.int64)
    types = upper >> 28
    high, timed = _time_high(types, upper & 0x0FFFFFFF, state)
    t = (high << 6) | ((upper >> 22) & 0x3F)
    vec = np.flatnonzero(((types == 0) | (types == 1)) & timed)
    group_x, group_y = (upper[vec] >> 11) & 0x7FF, upper[vec] & 0x7FF
    state[OUTSIDE] += int(((group_x >= width) | (group_y >= height)).sum())
    hit = (mask[vec, None] >> np.arange(32)) & 1
    row, bit = np.nonzero(hit)
    word = vec[row]
    x = ((upper[word] >> 11) & 0x7FF) + bit
    y = upper[word] & 0x7FF
    keep = (x < width) & (y < height)
    word, x, y = word[keep], x[keep], y[keep]
    events = (x.astype(np.uint16), y.astype(np.uint16), t[word], types[word].astype(np.int8))
    trig = np.flatnonzero((types == 0xA) & timed)
    triggers = np.column_stack([t[trig], (upper[trig] >> 8) & 0x1F, upper[trig] & 1])
    return events, triggers.astype(np.int64).reshape(-1, 3)


def encode_evt2(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """EVT 2.0 words (uint32) for events sorted by t: a TIME_HIGH whenever t >> 6 changes."""
    t = np.asarray(t, np.int64)
    if len(t) == 0:
        return np.empty(0, np.uint32)
    high = t >> 6
    new = np.ones(len(t), bool)
    new[1:] = high[1:] != high[:-1]
    cd = (
        (np.asarray(p, np.int64) << 28)
        | ((t & 0x3F) << 22)
        | (np.asarray(x, np.int64) << 11)
        | np.asarray(y, np.int64)
    )
    out = np.empty(len(t) + int(new.sum()), np.int64)
    slot = np.arange(len(t)) + np.cumsum(new)  # each event after the TIME_HIGHs so far
    out[slot] = cd
    out[slot[new] - 1] = (8 << 28) | high[new]
    return out.astype(np.uint32)
