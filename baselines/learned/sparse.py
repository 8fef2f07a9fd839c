"""The shipped heatmap network evaluated only near a window's events: the ``sparse`` engine of
`detectors.HeatmapDetector`.

**Why an engine of our own.** A 2 ms window of the abc preset fills about 1,250 of the 230 k cells
of a 1280 x 720 px sensor (0.5 %), and a dense pass spends nearly all of its 1.9 G multiply-adds
on cells that see no event at all (onnxruntime: 26-28 ms a window on one core). The libraries for
sparse convolutions (spconv, MinkowskiEngine, torchsparse) target GPUs and compute another
function: their submanifold convolutions keep the support fixed, where the dense network's
output spreads around every event. This computes the dense network's own function.

**How.** A layer's output at a cell depends only on its input within the kernel's reach
(``dilation * (kernel // 2)`` cells). Where no event lies within a cell's receptive field so far,
the cell's activation is an empty window's: `_empty_response` computes those once per sensor size
(one row for the interior, and a map for the band near the edges where the zero padding shows).
So each layer is evaluated only on its *support*, the cells within some radius of a cell with an
event (`support_radii`). A tap of a support cell reads its neighbour's computed activation where
the neighbour is in the previous layer's support, and the empty window's where it is not. The
output cells then hold what the dense pass computes, to within the rounding of another summation
order (about 2e-6, as between onnxruntime and torch), and every other cell an empty window's.

``reach_cells`` chooses the output cells: those within that many cells of an event. With the
whole receptive field (5 cells for the shipped network, the default of `SparseHeatmap`) every cell
is the dense pass's; with fewer, the cells beyond keep an empty window's score (for the shipped
network 0.018 in the interior and at most 0.040 near the edges, far below the threshold of
0.5). The detector computes 1 cell around the events (`detectors.HeatmapParams`): on 300 windows
of `seq_000` (78 k detections) it gave the dense pass's detections, every one, and it computes
82 M multiply-adds a window instead of 251 M for the whole reach
(`benchmarks/results/2026-12-24-history.md`, "The learned detectors near the events").

The products run on onnxruntime (`Products`), the gathering of the taps in numba (`_taps`).

The recurrent network has no such shortcut for its state, which changes at nearly every cell in
every window (after 50-300 windows of `seq_000` it differs from an empty sequence's state by more
than 1e-2 at 94-99.6 % of the cells): `sparse_recurrent` computes near the events only the part
of it that reads the window alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .model_file import HEATMAP_DILATIONS

__all__ = [
    "ConvLayer",
    "Products",
    "SparseHeatmap",
    "SparseMaps",
    "SparseStack",
    "heatmap_layers",
    "support_radii",
]

#: Cells per block of `_empty_response` (the taps of all 230 k cells at once would be 130 MB).
_EMPTY_BLOCK = 1 << 14


@dataclass(frozen=True)
class ConvLayer:
    """One convolution of a network, channels last: ``weight`` [kernel**2, c_in, c_out] float32
    (taps in raster order), ``bias`` [c_out], zero padding of ``dilation * (kernel // 2)`` cells
    (the output keeps the input's grid), then a ReLU where ``relu``."""

    weight: np.ndarray
    bias: np.ndarray
    kernel: int
    dilation: int
    relu: bool

    @classmethod
    def from_torch(cls, weight: np.ndarray, bias: np.ndarray, dilation: int, relu: bool) -> ConvLayer:
        """From torch's ``Conv2d`` weight [c_out, c_in, k, k] (a cross-correlation, as here)."""
        c_out, c_in, k, _ = weight.shape
        taps = np.ascontiguousarray(np.transpose(weight, (2, 3, 1, 0)).reshape(k * k, c_in, c_out))
        return cls(taps.astype(np.float32), np.asarray(bias, np.float32), k, dilation, relu)

    @property
    def reach(self) -> int:
        """How far, in cells, an input reaches into this layer's output."""
        return self.dilation * (self.kernel // 2)


def heatmap_layers(model) -> list[ConvLayer]:
    """The layers of a model file's heatmap network (`networks.HeatmapNet`'s ``body``: the stem,
    the 3 x 3 layers of `model_file.HEATMAP_DILATIONS`, each with its ReLU, and the 1 x 1 head)."""
    arch = model.architecture
    if arch.get("kind") != "heatmap":
        raise ValueError(
            f"the sparse engine runs heatmap networks; {model.path} holds a {arch.get('kind')!r} one"
        )
    dilations = (1, *HEATMAP_DILATIONS[int(arch.get("depth", 3))], 1)
    w = model.weights
    return [
        ConvLayer.from_torch(
            w[f"body.{2 * n + 1}.weight"], w[f"body.{2 * n + 1}.bias"], d, n < len(dilations) - 1
        )
        for n, d in enumerate(dilations)
    ]


def support_radii(reaches: list[int], reach_cells: int | None) -> list[int]:
    """How far from a window's event cells each layer's output is computed, in cells.

    A layer's output differs from an empty window's only within the reach of the layers up to it
    (``sum(reaches[: k + 1])``), and the output within ``reach_cells`` of an event needs the layer
    only within ``reach_cells`` plus the reach of the layers after it: the smaller of the two.
    ``reach_cells`` None means the whole receptive field (``sum(reaches)``).
    """
    total = sum(reaches)
    reach_cells = total if reach_cells is None else reach_cells
    if reach_cells < 0:
        raise ValueError(f"reach_cells must be >= 0; got {reach_cells!r}")
    return [min(sum(reaches[: k + 1]), reach_cells + sum(reaches[k + 1 :])) for k in range(len(reaches))]


class Products:
    """``taps @ weight + bias``, then the layer's ReLU if it has one, by onnxruntime on ``threads``
    threads (a model of four nodes, built here).

    Why not numpy: for these tall, narrow products (54 k x 144 by 144 x 16) numpy's OpenBLAS ran
    18 G multiply-adds/s on this project's machine and onnxruntime's MLAS 39 G, at 10 us a call."""

    def __init__(self, threads: int = 1) -> None:
        from onnx import TensorProto, helper

        from ._onnx import session

        def value(name: str, *shape: str):
            return helper.make_tensor_value_info(name, TensorProto.FLOAT, list(shape))

        def model(relu: bool) -> bytes:
            nodes = [
                helper.make_node("MatMul", ["x", "w"], ["xw"]),
                helper.make_node("Add", ["xw", "b"], ["y"]),
                helper.make_node("Relu" if relu else "Identity", ["y"], ["out"]),
            ]
            inputs = [value("x", "n", "k"), value("w", "k", "c"), value("b", "c")]
            graph = helper.make_graph(nodes, "product", inputs, [value("out", "n", "c")])
            return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]).SerializeToString()

        self._sessions = {relu: session(model(relu), threads) for relu in (False, True)}

    def __call__(self, taps: np.ndarray, layer: ConvLayer) -> np.ndarray:
        n_taps, c_in, c_out = layer.weight.shape
        feed = {"x": taps, "w": layer.weight.reshape(n_taps * c_in, c_out), "b": layer.bias}
        return self._sessions[layer.relu].run(None, feed)[0]


class SparseStack:
    """A stack of convolutions computed, one window at a time, near the window's events (module
    docstring): each layer on the cells within its radius (`support_radii`) of a cell with an
    event, every other cell holding an empty window's output.

    Parameters
    ----------
    layers : list of ConvLayer
        From the folded input to the last output.
    rows, cols : int
        The cell grid (the folded input's).
    reach_cells : int or None
        Compute the last output within this many cells (Chebyshev) of a cell with an event;
        farther cells keep an empty window's output. None: the whole receptive field, so that
        every cell is the dense pass's.
    threads : int
        onnxruntime's threads for the products.
    finish : callable or None
        Applied to the last layer's output rows [n, c_out] before they reach the maps (the
        heatmap's sigmoid), to an empty window's as to each window's.
    """

    def __init__(
        self,
        layers: list[ConvLayer],
        rows: int,
        cols: int,
        reach_cells: int | None = None,
        threads: int = 1,
        finish=None,
    ) -> None:
        self.layers, self.rows, self.cols = layers, rows, cols
        self.radii = support_radii([layer.reach for layer in layers], reach_cells)
        self._finish = finish or (lambda rows_: rows_)
        n = rows * cols
        self._product = Products(threads)
        empty = _empty_response(layers, rows, cols, self._product)
        # No layer reads the last one's empty response: only the maps keep it (compactly).
        self._empty = empty[:-1]
        last, band = empty.pop()
        self._maps = SparseMaps(self._finish(last), band, rows, cols)
        del last, empty
        self._slot = (np.full(n, -1, np.int32), np.full(n, -1, np.int32))
        self._mark = np.zeros(n, np.uint8)
        self._scratch = TapsScratch()

    def maps(self, flat: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The window's output maps [c_out, rows, cols], channels first, from its input's non-zero
        entries: ``flat`` indices into the folded input [c_in, rows, cols] (ascending,
        `inputs.FoldedPlanes.entries`) and their ``values``. The array is shared: valid until the
        next call."""
        cells, out = self.near(flat, values)
        return self._maps.write(cells, self._finish(out))

    @property
    def background(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """An empty window's last output, after ``finish`` as `maps` holds it, compactly
        (`SparseMaps.background`)."""
        return self._maps.background

    def near(self, flat: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The last output where it is computed, before ``finish``: (cells ascending, [len(cells),
        c_out]); every other cell holds `background`'s. Arguments as `maps`'."""
        n = self.rows * self.cols
        events, first = np.unique(flat % n, return_inverse=True)
        src = np.zeros((len(events), self.layers[0].weight.shape[1]), np.float32)
        src[first, flat // n] = values
        grown: dict[int, np.ndarray] = {}
        cells, empty = events, (np.zeros((0, src.shape[1]), np.float32), 0)  # an empty input is zeros
        slot_in, slot_out = self._slot
        slot_in[cells] = np.arange(len(cells), dtype=np.int32)
        for layer, radius, empty_out in zip(self.layers, self.radii, [*self._empty, None], strict=True):
            if radius not in grown:
                grown[radius] = _grow(events, self.rows, self.cols, radius, self._mark)
            out_cells = grown[radius]
            src = self._layer(out_cells, src, slot_in, empty, layer)
            slot_in[cells] = -1
            slot_out[out_cells] = np.arange(len(out_cells), dtype=np.int32)
            slot_in, slot_out = slot_out, slot_in
            cells, empty = out_cells, empty_out
        slot_in[cells] = -1
        return cells, src

    def _layer(self, cells, src, slot, empty, layer: ConvLayer) -> np.ndarray:
        """`_conv` with this instance's scratch for the taps."""
        x = self._scratch.for_layer(len(cells), layer)
        return _conv(cells, self.cols, self.rows, src, slot, empty, layer, self._product, x)


class TapsScratch:
    """The gathered taps' buffer, kept from window to window: a fresh array of up to 30 MB for
    each layer would be page-faulted in every window."""

    def __init__(self) -> None:
        self._buffer = np.empty(0, np.float32)

    def for_layer(self, n_cells: int, layer: ConvLayer) -> np.ndarray:
        """A [n_cells, taps * c_in] float32 view for ``layer``'s taps (valid until the next call)."""
        width = layer.weight.shape[0] * layer.weight.shape[1]
        if len(self._buffer) < n_cells * width:
            self._buffer = np.empty(2 * n_cells * width, np.float32)
        return self._buffer[: n_cells * width].reshape(n_cells, width)


class SparseMaps:
    """Maps [channels, rows, cols] that hold an empty window's output except at the cells a window
    writes, which the next `write` puts back first: one array for every window, and only the
    written cells touched.

    The background is kept compactly: its row for the interior (the cells farther than ``band``
    from every edge, which `_empty_response` made equal) and the rows of the band, not a second
    full map (59 MB for the recurrent network's 64 planes at 1280 x 720 px).
    """

    def __init__(self, background: np.ndarray, band: int, rows: int, cols: int) -> None:
        j, i = np.divmod(np.arange(rows * cols), cols)
        edge = (j < band) | (j >= rows - band) | (i < band) | (i >= cols - band)
        # A copy: a row of the contiguous background is a view, and it would keep the whole map
        # alive (59 MB for the recurrent network's 64 planes, held for the detector's lifetime).
        self._centre = background[(rows // 2) * cols + cols // 2].copy()
        self._edge_slot = np.where(edge, np.cumsum(edge) - 1, -1).astype(np.int32)
        self._edge_rows = np.ascontiguousarray(background[edge])
        self.array = np.ascontiguousarray(background.T, np.float32).reshape(-1, rows, cols)
        self._written = np.empty(0, np.int64)

    @property
    def background(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(the interior's row [channels], each cell's row among the band's or -1 [rows * cols],
        the band's rows [n_band, channels])."""
        return self._centre, self._edge_slot, self._edge_rows

    def write(self, cells: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The background with ``values`` [len(cells), channels] at flat ``cells``."""
        planes = self.array.reshape(len(self.array), -1)
        _write_planes(planes, self._centre, self._edge_slot, self._edge_rows, self._written, cells, values)
        self._written = cells
        return self.array


class SparseHeatmap(SparseStack):
    """A heatmap network's output maps [3, rows, cols] (score in 0..1, offsets in px), one window
    at a time, computed near its events (module docstring). Parameters as `SparseStack`'s."""

    def __init__(
        self, layers: list[ConvLayer], rows: int, cols: int, reach_cells: int | None = None, threads: int = 1
    ) -> None:
        super().__init__(layers, rows, cols, reach_cells, threads, finish=_contract)


def _contract(head: np.ndarray) -> np.ndarray:
    """The exported-model contract from the head's raw [n, 3]: the score through a sigmoid."""
    out = head.copy()
    out[:, 0] = 1.0 / (1.0 + np.exp(-head[:, 0]))
    return out


def _conv(cells, cols, rows, src, slot, empty, layer: ConvLayer, product, x=None) -> np.ndarray:
    """One convolution (and its ReLU) at ``cells``: [len(cells), c_out], row a for cell
    ``cells[a]``. The taps are gathered by `_taps` (into ``x`` where given: [len(cells),
    taps * c_in] float32) and multiplied by the weights by ``product`` (a `Products`)."""
    taps, c_in, _ = layer.weight.shape
    if x is None:
        x = np.empty((len(cells), taps * c_in), np.float32)
    empty_map, band = empty
    _taps(cells, cols, rows, src, slot, empty_map, band, layer.kernel, layer.dilation, x)
    return product(x, layer)


def _empty_response(layers: list[ConvLayer], rows: int, cols: int, product) -> list[tuple[np.ndarray, int]]:
    """Each layer's output for an input of zeros (a window with no event): (map [rows * cols,
    c_out], band), computed a block of cells at a time.

    Farther than ``band`` cells (the reach of the layers so far) from every edge, the zero padding
    is out of sight and every cell's output is the same: those cells are given the centre's row
    (they differ from it by the rounding of the product's blocks at most), and `_taps` reads that
    one row for them rather than the 15 MB map, which is most of the cache."""
    n = rows * cols
    none = np.full(n, -1, np.int32)
    empty = (np.zeros((0, layers[0].weight.shape[1]), np.float32), 0)
    out = []
    for layer in layers:
        band = empty[1] + layer.reach
        response = np.empty((n, layer.bias.shape[0]), np.float32)
        for start in range(0, n, _EMPTY_BLOCK):
            cells = np.arange(start, min(n, start + _EMPTY_BLOCK), dtype=np.int64)
            response[start : start + len(cells)] = _conv(
                cells, cols, rows, empty[0], none, empty, layer, product
            )
        grid = response.reshape(rows, cols, -1)
        grid[band : rows - band, band : cols - band] = grid[rows // 2, cols // 2]
        empty = (response, band)
        out.append(empty)
    return out


@numba.njit(cache=True)
def _grow(cells, rows, cols, reach, mark):  # pragma: no cover - numba
    """The cells within ``reach`` (Chebyshev) of ``cells`` on the grid, ascending; ``mark`` (all
    zero, one per cell) is left all zero."""
    if reach == 0:
        return cells.copy()
    n = 0
    lo, hi = rows, -1
    for c in cells:
        j, i = c // cols, c % cols
        lo, hi = min(lo, j - reach), max(hi, j + reach)
        for y in range(max(0, j - reach), min(rows, j + reach + 1)):
            for x in range(max(0, i - reach), min(cols, i + reach + 1)):
                k = y * cols + x
                if not mark[k]:
                    mark[k] = 1
                    n += 1
    out = np.empty(n, np.int64)
    n = 0
    for k in range(max(0, lo) * cols, min(rows, hi + 1) * cols):
        if mark[k]:
            mark[k] = 0
            out[n] = k
            n += 1
    return out


@numba.njit(cache=True)
def _taps(cells, cols, rows, src, slot, empty, band, kernel, dilation, x):  # pragma: no cover - numba
    """Row a of ``x``: what a convolution reads for cell ``cells[a]``, tap after tap, ``c_in``
    values each. A tap reads its neighbour's row of ``src`` where ``slot`` gives one (>= 0), else
    the neighbour's row of ``empty`` (an empty window's; the centre's row for a neighbour farther
    than ``band`` from every edge; zeros where ``empty`` has no rows), and zeros off the grid (the
    padding)."""
    half = kernel // 2
    c_in = x.shape[1] // (kernel * kernel)
    no_empty = empty.shape[0] == 0
    centre = (rows // 2) * cols + cols // 2
    for a in range(len(cells)):
        j, i = cells[a] // cols, cells[a] % cols
        for kj in range(kernel):
            y = j + (kj - half) * dilation
            for ki in range(kernel):
                xx = i + (ki - half) * dilation
                at = (kj * kernel + ki) * c_in
                k = y * cols + xx
                if y < 0 or y >= rows or xx < 0 or xx >= cols or (slot[k] < 0 and no_empty):
                    for ci in range(c_in):
                        x[a, at + ci] = 0.0
                elif slot[k] >= 0:
                    s = slot[k]
                    for ci in range(c_in):
                        x[a, at + ci] = src[s, ci]
                else:
                    if band <= y < rows - band and band <= xx < cols - band:
                        k = centre
                    for ci in range(c_in):
                        x[a, at + ci] = empty[k, ci]


@numba.njit(cache=True)
def _write_planes(planes, centre, edge_slot, edge_rows, written, cells, values):  # pragma: no cover - numba
    """Put the background back at ``written`` (``centre`` where ``edge_slot`` is -1, else that
    row of ``edge_rows``), then ``planes[:, cells] = values.T``; a plane at a time (numpy's fancy
    indexing across the planes took 45 ms for a recurrent window's 64 planes of 26 k cells)."""
    for ch in range(planes.shape[0]):
        for k in written:
            e = edge_slot[k]
            planes[ch, k] = centre[ch] if e < 0 else edge_rows[e, ch]
        for a in range(len(cells)):
            planes[ch, cells[a]] = values[a, ch]
