"""The shipped recurrent network with its state updated only near recent events: an
approximation of the network: `detectors.RecurrentDetector`'s ``engine='near-events'``.

`sparse_recurrent.SplitRecurrent` computes exactly: its state's half runs densely, because the
state changes at nearly every cell in every window. Most of those changes are the slow decay of
the trails particles left; a window's own input reaches the state only within ``reach`` cells of
its events (the encoder's two 3 x 3 layers and the gates': 3 cells). Here a cell's state is
updated in a window only where an event of that window or of the ``memory_windows`` before it
came within ``reach`` cells (the active cells); elsewhere it keeps its value, and its score is 0
(no detection). Within the active cells the update is the network's, reading whatever state the
neighbours hold.

What it costs in accuracy is measured, not derived (detections at each window's centre paired
one to one with the visible particles within 2 px, as `benchmarks/detection_accuracy.py`): on
the full abc preset's val sequences seq_100-103, whole (4,000 windows), the exact network gave
recall 0.9255 and a median error of 0.1755 px, this one 0.9269 and 0.1817 px. On their first
0.3 s, without memory (``memory_windows`` 0: only the cells near this window's events) recall
fell by 0.006, since a particle that sent no event in a window is still found from the state
beside its last events; one window of memory (the default) keeps it, with 15 % of the cells
active. On one core it runs 1.65-1.93 x the exact engine's windows/s
(`benchmarks/results/2026-12-24-history.md`, "The recurrent state near the events").

The computation per window, channels last (the state is [cells, hidden], not the dense
engine's [1, hidden, rows, cols]): the f parts near the events (`sparse.SparseStack`, as
`SplitRecurrent`), the gates on the active cells and their neighbours (the candidate reads r h
there), the candidate and the new state on the active cells, the head on them; the taps gathered
in numba (`sparse._taps`), the products on onnxruntime (`sparse.Products`).
"""

from __future__ import annotations

import numba
import numpy as np

from .sparse import ConvLayer, Products, SparseMaps, SparseStack, TapsScratch, _contract, _conv, _grow
from .sparse_recurrent import split_layers

__all__ = ["MEMORY_WINDOWS", "NearEventsRecurrent"]

#: The detector's ``memory_windows``: a cell stays active one window after the last event within
#: reach (module docstring: with none, recall fell by 0.006; with one it kept the exact network's).
MEMORY_WINDOWS = 1


class NearEventsRecurrent:
    """The recurrent network of the shipped architecture, its state updated near recent events
    only (module docstring), one window at a time.

    Parameters
    ----------
    model : model_file.ModelFile
        A recurrent network that `sparse_recurrent.splits`.
    rows, cols : int
        The cell grid (the folded input's).
    memory_windows : int
        A cell stays active for this many windows after the last event within ``reach`` cells.
    threads : int
        onnxruntime's threads.
    """

    def __init__(self, model, rows: int, cols: int, memory_windows: int = 1, threads: int = 1) -> None:
        if memory_windows < 0:
            raise ValueError(f"memory_windows must be >= 0; got {memory_windows!r}")
        layers, h = split_layers(model)
        self.rows, self.cols, self.memory_windows = rows, cols, memory_windows
        self.hidden = k = h["candidate"].shape[0]
        #: How far a window's events reach into its f parts, so into the state, in cells.
        self.reach = sum(layer.reach for layer in layers)
        self._f_parts = SparseStack(layers, rows, cols, None, threads)
        self._f_background = self._f_parts.background  # an empty window's f parts
        zero = np.zeros
        self._gates = ConvLayer.from_torch(h["gates"], zero(2 * k, np.float32), 1, False)
        self._candidate = ConvLayer.from_torch(h["candidate"], zero(k, np.float32), 1, False)
        self._head = ConvLayer.from_torch(h["head"], zero(h["head"].shape[0], np.float32), 1, False)
        self._out = ConvLayer.from_torch(h["out"], h["out_bias"], 1, False)
        self._product = Products(threads)
        n = rows * cols
        self._every = np.arange(n, dtype=np.int32)  # the state's slot of each cell: itself
        self._slot = np.full(n, -1, np.int32)
        self._mark = np.zeros(n, np.uint8)
        self._no_rows = np.zeros((0, k), np.float32)
        self._maps = SparseMaps(np.zeros((n, 3), np.float32), 0, rows, cols)  # score 0: no detection
        self._age = np.empty(n, np.int32)
        self._scratch = TapsScratch()

    def start(self) -> np.ndarray:
        """The state a sequence starts from: zeros [rows * cols, hidden], every cell inactive."""
        self._age.fill(np.iinfo(np.int32).max // 2)
        return np.zeros((self.rows * self.cols, self.hidden), np.float32)

    def step(self, flat: np.ndarray, values: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One window: (its output maps [1, 3, rows, cols], score 0 off the active cells; the
        state, updated in place), from its input's non-zero entries (as
        `sparse.SparseStack.maps`') and the state."""
        near, f_near = self._f_parts.near(flat, values)  # the cells within `reach` of an event
        self._age += 1
        self._age[near] = 0
        active = np.flatnonzero(self._age <= self.memory_windows)
        if len(active) == 0:
            return self._maps.write(active, np.zeros((0, 3), np.float32))[None], state
        ring = _grow(active, self.rows, self.cols, 1, self._mark)  # the active cells and their neighbours
        slot = self._slot
        slot[near] = np.arange(len(near), dtype=np.int32)
        f_ring = _rows_at(ring, slot, f_near, *self._f_background)
        slot[near] = -1
        k = self.hidden
        # The exponentials in numpy (SIMD: 1.5 ns a value against libm's 8-23 ns in a compiled
        # loop), the rest compiled (in numpy the gathers and temporaries took 25 ms of a window).
        gates = self._conv(ring, state, self._every, self._gates)
        gates += f_ring[:, : 2 * k]
        np.exp(np.negative(gates, out=gates), out=gates)
        r_h = _gates_and_reset(gates, state, ring)  # gates <- sigmoid, in place: z, then r
        slot[ring] = np.arange(len(ring), dtype=np.int32)
        at = slot[active]  # the active cells' rows among the ring's
        candidate = self._conv(active, r_h, slot, self._candidate)
        slot[ring] = -1
        _add_rows(candidate, f_ring, at, 2 * k, False)
        np.tanh(candidate, out=candidate)
        _update(state, active, at, gates, candidate)
        head = self._conv(active, state, self._every, self._head)
        _add_rows(head, f_ring, at, 3 * k, True)
        return self._maps.write(active, _contract(self._product(head, self._out)))[None], state

    def _conv(self, cells, src, slot, layer: ConvLayer) -> np.ndarray:
        """``layer`` (3 x 3, no bias) at ``cells``, reading ``src``'s row ``slot[cell]`` for each
        tap, zeros off the grid: [len(cells), c_out]."""
        x = self._scratch.for_layer(len(cells), layer)
        return _conv(cells, self.cols, self.rows, src, slot, (self._no_rows, 0), layer, self._product, x)


@numba.njit(cache=True)
def _gates_and_reset(gates, state, ring):  # pragma: no cover - numba
    """``gates`` [len(ring), 2 k], holding exp(-(gates + f)), <- the sigmoid 1 / (1 + that), in
    place; returns r h at the ring's cells [len(ring), k] (z then r, as `networks.ConvGRUCell`)."""
    k = state.shape[1]
    r_h = np.empty((len(ring), k), np.float32)
    for a in range(len(ring)):
        for ch in range(2 * k):
            gates[a, ch] = 1.0 / (1.0 + gates[a, ch])
        for ch in range(k):
            r_h[a, ch] = gates[a, k + ch] * state[ring[a], ch]
    return r_h


@numba.njit(cache=True)
def _add_rows(values, f_ring, at, first, relu):  # pragma: no cover - numba
    """``values`` [n, c] += the f parts' channels ``first`` to ``first + c`` at rows ``at``,
    then max(., 0) where ``relu``, in place."""
    for a in range(values.shape[0]):
        row = at[a]
        for ch in range(values.shape[1]):
            v = values[a, ch] + f_ring[row, first + ch]
            values[a, ch] = v if v > 0.0 or not relu else 0.0


@numba.njit(cache=True)
def _update(state, active, at, gates, candidate):  # pragma: no cover - numba
    """The new state at the active cells, (1 - z) h + z n, with n the candidate (tanh'd) and z
    the gates' first half at rows ``at`` (the active cells' among the ring's)."""
    k = state.shape[1]
    for a in range(len(active)):
        c, row = active[a], at[a]
        for ch in range(k):
            z = gates[row, ch]
            state[c, ch] = (1.0 - z) * state[c, ch] + z * candidate[a, ch]


@numba.njit(cache=True)
def _rows_at(cells, slot, computed, centre, edge_slot, edge_rows):  # pragma: no cover - numba
    """The f parts at ``cells``: ``computed``'s row ``slot[cell]`` where it has one (>= 0),
    else the empty window's (``centre``, or the edge band's row ``edge_slot[cell]``)."""
    out = np.empty((len(cells), centre.shape[0]), np.float32)
    for a in range(len(cells)):
        c = cells[a]
        if slot[c] >= 0:
            out[a] = computed[slot[c]]
        elif edge_slot[c] >= 0:
            out[a] = edge_rows[edge_slot[c]]
        else:
            out[a] = centre
    return out
