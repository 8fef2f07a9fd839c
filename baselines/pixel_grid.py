"""Clustering, filtering and labelling on the integer pixel grid, sparse in the active pixels.

Events sit on integer pixels, so every neighbourhood is a fixed table of pixel offsets, and a
neighbour is found through a dense index image that is written and cleared only at the pixels in
use. A window then costs time in proportion to its own pixels, never to the sensor's size.

Why not the libraries: per 2 ms window of a full-scale ``abc`` sequence (1280 x 720 px, about
3,700 ON events), scikit-learn's DBSCAN took 11 ms (its radius queries and joblib dispatch), and
OpenCV's full-frame filter2D, threshold and connectedComponentsWithStats about 3 ms each, which held
the detectors at 0.25-0.4 M events/s against the 1 M events/s target. The kernels below compute
the same quantities on the few thousand active pixels only. ``tests/baselines/test_pixel_grid.py``
checks them against scikit-learn and OpenCV. Its kernels (`_components`, `_distinct`,
`_values_at`, `_dbscan`, `_claim`) are also called from the pixelwise, DBSCAN and KD-tree
detectors' compiled window loops.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["PixelGrid", "disc_offsets", "otsu_level"]

# Connectivity offsets (dx, dy).
FOUR = (np.array([1, -1, 0, 0]), np.array([0, 0, 1, -1]))
EIGHT = (np.array([1, -1, 0, 0, 1, 1, -1, -1]), np.array([0, 0, 1, -1, 1, -1, 1, -1]))


def disc_offsets(radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The integer offsets (dx, dy) with dx^2 + dy^2 <= radius^2, nearest first (ties in raster
    order), the centre (0, 0) included."""
    r = int(np.floor(radius))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    dx, dy = dx.ravel(), dy.ravel()
    d2 = dx * dx + dy * dy
    inside = d2 <= radius * radius
    dx, dy, d2 = dx[inside], dy[inside], d2[inside]
    order = np.lexsort((dx, dy, d2))
    return dx[order].astype(np.int64), dy[order].astype(np.int64)


def otsu_level(hist: np.ndarray, values: np.ndarray) -> int:
    """Otsu's threshold over a histogram of discrete levels: the level t that maximises the
    between-class variance of {levels <= t} and {levels > t} (the first such t on ties).

    Parameters
    ----------
    hist : (L,) ndarray
        Number of pixels at each level.
    values : (L,) ndarray
        Grey value of each level, increasing.
    """
    return int(_otsu(np.asarray(hist, float), np.asarray(values, float)))


@numba.njit(cache=True)
def _find(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        parent[i], i = root, parent[i]
    return root


@numba.njit(cache=True)
def _union(parent, a, b):
    # The smaller index becomes the root, so a set's root is its first pixel in raster order.
    ra, rb = _find(parent, a), _find(parent, b)
    if ra < rb:
        parent[rb] = ra
    elif rb < ra:
        parent[ra] = rb


@numba.njit(cache=True)
def _mark(index, keys):
    for i in range(len(keys)):
        index[keys[i]] = i


@numba.njit(cache=True)
def _clear(index, keys):
    for i in range(len(keys)):
        index[keys[i]] = -1


@numba.njit(cache=True)
def _reach(dxs, dys):
    """How far the offsets reach in x or y, px (0 for none)."""
    return max(np.max(np.abs(dxs)), np.max(np.abs(dys))) if len(dxs) else 0


@numba.njit(cache=True)
def _inside(key, reach, width, height):
    """Whether pixel ``key`` lies at least ``reach`` px from every edge: its neighbours at offsets
    within that reach are then at fixed key offsets dy * width + dx, no bounds check needed (the
    kernels' fast path; the checked one gives the same neighbours in the same order)."""
    x, y = key % width, key // width
    return reach <= x < width - reach and reach <= y < height - reach


@numba.njit(cache=True)
def _neighbour(index, key, dx, dy, width, height):
    x, y = key % width + dx, key // width + dy
    if x < 0 or y < 0 or x >= width or y >= height:
        return -1
    return index[y * width + x]


@numba.njit(cache=True)
def _number_sets(parent, member):
    """Labels 0 .. n-1 of the members' sets in order of their first pixel; -1 for non-members."""
    labels = np.full(len(parent), -1, np.int64)
    label_of_root = np.full(len(parent), -1, np.int64)
    n = 0
    for i in range(len(parent)):
        if member[i]:
            r = _find(parent, i)
            if label_of_root[r] < 0:
                label_of_root[r] = n
                n += 1
            labels[i] = label_of_root[r]
    return labels, n


@numba.njit(cache=True)
def _components(keys, member, dxs, dys, width, height, index):
    _mark(index, keys)
    parent = np.arange(len(keys))
    reach, step = _reach(dxs, dys), dys * width + dxs
    for i in range(len(keys)):
        if member[i]:
            inside = _inside(keys[i], reach, width, height)
            for o in range(len(dxs)):
                if inside:
                    j = index[keys[i] + step[o]]
                else:
                    j = _neighbour(index, keys[i], dxs[o], dys[o], width, height)
                if j >= 0 and member[j]:
                    _union(parent, i, j)
    _clear(index, keys)
    return _number_sets(parent, member)


@numba.njit(cache=True)
def _dbscan(keys, weight, min_weight, dxs, dys, width, height, index):
    n, m = len(keys), len(dxs)
    # Each pixel's neighbours within eps (nearest first), found once: (start, neighbours) as CSR.
    # A pixel away from the edges takes them at fixed offsets in the index image (`_inside`),
    # without a bounds check or a division per offset: this kernel on a full abc sequence's
    # windows 0.36-0.42 s instead of 0.8.
    _mark(index, keys)
    reach, step = _reach(dxs, dys), dys * width + dxs
    start = np.empty(n + 1, np.int64)
    neighbours = np.empty(n * m, np.int64)
    core = np.zeros(n, np.bool_)
    e = 0
    for i in range(n):
        start[i] = e
        total = 0.0
        if _inside(keys[i], reach, width, height):
            for o in range(m):
                j = index[keys[i] + step[o]]
                if j >= 0:
                    neighbours[e] = j
                    e += 1
                    total += weight[j]
        else:
            for o in range(m):
                j = _neighbour(index, keys[i], dxs[o], dys[o], width, height)
                if j >= 0:
                    neighbours[e] = j
                    e += 1
                    total += weight[j]
        core[i] = total >= min_weight
    start[n] = e
    _clear(index, keys)
    parent = np.arange(n)
    for i in range(n):
        if core[i]:
            for e in range(start[i], start[i + 1]):
                j = neighbours[e]
                if j > i and core[j]:
                    _union(parent, i, j)
    labels, n_labels = _number_sets(parent, core)
    for i in range(n):  # a border pixel joins the cluster of its nearest core neighbour
        if not core[i]:
            for e in range(start[i], start[i + 1]):
                if core[neighbours[e]]:
                    labels[i] = labels[neighbours[e]]
                    break
    return labels, n_labels


@numba.njit(cache=True)
def _coverage(keys, dxs, dys, width, height, count):
    """For each pixel within the offsets of an active pixel: how many active pixels cover it."""
    touched = np.empty(len(keys) * len(dxs), np.int64)
    m = 0
    reach, step = _reach(dxs, dys), dys * width + dxs
    for i in range(len(keys)):
        inside = _inside(keys[i], reach, width, height)
        x0, y0 = keys[i] % width, keys[i] // width
        for o in range(len(dxs)):
            if inside:
                k = keys[i] + step[o]
            else:
                x, y = x0 + dxs[o], y0 + dys[o]
                if not (0 <= x < width and 0 <= y < height):
                    continue
                k = y * width + x
            if count[k] == 0:
                touched[m] = k
                m += 1
            count[k] += 1
    touched = touched[:m]
    covered = np.empty(m, np.int64)
    for i in range(m):
        covered[i] = count[touched[i]]
        count[touched[i]] = 0
    return touched, covered


@numba.njit(cache=True)
def _claim(keys, cx, cy, radius, width, height, index):
    """Per active pixel, the nearest centre within ``radius`` (inclusive), or -1; ties to the
    lower centre index."""
    _mark(index, keys)
    owner = np.full(len(keys), -1, np.int64)
    best = np.full(len(keys), np.inf)
    r2 = radius * radius
    for c in range(len(cx)):
        for y in range(
            max(0, int(np.ceil(cy[c] - radius))), min(height - 1, int(np.floor(cy[c] + radius))) + 1
        ):
            for x in range(
                max(0, int(np.ceil(cx[c] - radius))), min(width - 1, int(np.floor(cx[c] + radius))) + 1
            ):
                j = index[y * width + x]
                if j >= 0:
                    d2 = (x - cx[c]) ** 2 + (y - cy[c]) ** 2
                    if d2 <= r2 and d2 < best[j]:
                        best[j] = d2
                        owner[j] = c
    _clear(index, keys)
    return owner


@numba.njit(cache=True)
def _otsu(hist, values):
    total, weighted = 0.0, 0.0
    for i in range(len(hist)):
        total += hist[i]
        weighted += hist[i] * values[i]
    best, level = -1.0, 0
    w0, s0 = 0.0, 0.0
    for t in range(len(hist) - 1):
        w0 += hist[t]
        s0 += hist[t] * values[t]
        w1 = total - w0
        if w0 > 0 and w1 > 0:
            d = s0 / w0 - (weighted - s0) / w1
            between = w0 * w1 * d * d
            if between > best:
                best, level = between, t
    return level


@numba.njit(cache=True)
def _distinct(keys, index):
    """The distinct values of ``keys`` in order of first appearance (``index`` left clear)."""
    out = np.empty(len(keys), np.int64)
    m = 0
    for i in range(len(keys)):
        if index[keys[i]] == -1:
            index[keys[i]] = -2
            out[m] = keys[i]
            m += 1
    out = out[:m]
    _clear(index, out)
    return out


@numba.njit(cache=True)
def _disc_regions(event_keys, dxs, dys, levels, n_pixels, min_area, width, height, index, count):
    """The image detector's frame in one pass: disc coverage of the active pixels, Otsu's
    threshold over the cover counts, 8-connected regions of the foreground, their areas and
    centroids; returns the centroids of the regions larger than ``min_area`` (R, 2) and, per event,
    its region (0 .. R-1) or -1. Regions are numbered in order of their first covered pixel."""
    touched, covered = _coverage(_distinct(event_keys, index), dxs, dys, width, height, count)
    hist = np.zeros(len(levels))
    for i in range(len(covered)):
        hist[covered[i]] += 1
    hist[0] += n_pixels - len(touched)
    level = _otsu(hist, levels)
    foreground = covered > level
    labels, n = _components(touched, foreground, EIGHT[0], EIGHT[1], width, height, index)
    area = np.zeros(n, np.int64)
    sx, sy = np.zeros(n), np.zeros(n)
    for i in range(len(touched)):
        if labels[i] >= 0:
            area[labels[i]] += 1
            sx[labels[i]] += touched[i] % width
            sy[labels[i]] += touched[i] // width
    region = np.full(n, -1, np.int64)
    r = 0
    for c in range(n):
        if area[c] > min_area:
            region[c] = r
            r += 1
    centres = np.empty((r, 2))
    for c in range(n):
        if region[c] >= 0:
            centres[region[c], 0] = sx[c] / area[c]
            centres[region[c], 1] = sy[c] / area[c]
    _mark(index, touched)
    under = np.full(len(event_keys), -1, np.int64)
    for e in range(len(event_keys)):
        label = labels[index[event_keys[e]]]  # every event pixel covers itself
        if label >= 0:
            under[e] = region[label]
    _clear(index, touched)
    return centres, under


@numba.njit(cache=True)
def _values_at(keys, values, query, missing, index):
    _mark(index, keys)
    out = np.full(len(query), missing, np.int64)
    for q in range(len(query)):
        j = index[query[q]]
        if j >= 0:
            out[q] = values[j]
    _clear(index, keys)
    return out


class PixelGrid:
    """Sparse pixel-grid operations for one sensor of ``width`` x ``height`` px.

    Holds two dense scratch images (an index and a counter, 12 bytes per pixel), allocated once
    and left clear after every call, so one instance serves window after window. Pixels are
    given as flat keys ``y * width + x``.
    """

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = int(width), int(height)
        self._index = np.full(self.width * self.height, -1, np.int32)
        self._count = np.zeros(self.width * self.height, np.int32)

    def keys(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Flat pixel keys of integer coordinates."""
        return np.asarray(y, np.int64) * self.width + np.asarray(x, np.int64)

    def xy(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integer (x, y) of flat keys."""
        return keys % self.width, keys // self.width

    def distinct(self, keys: np.ndarray) -> np.ndarray:
        """The distinct pixels of ``keys``, in order of first appearance (no sort)."""
        return _distinct(np.asarray(keys, np.int64), self._index)

    def values_at(
        self, keys: np.ndarray, values: np.ndarray, query: np.ndarray, missing: int = -1
    ) -> np.ndarray:
        """``values`` (int) of the pixels ``keys`` (unique, any order) at the pixels ``query``;
        ``missing`` where a queried pixel is not among ``keys``."""
        return _values_at(
            np.asarray(keys, np.int64),
            np.asarray(values, np.int64),
            np.asarray(query, np.int64),
            missing,
            self._index,
        )

    def components(self, keys: np.ndarray, connectivity: int, member: np.ndarray | None = None):
        """Connected components of the pixels ``keys`` (unique), 4- or 8-connected.

        Returns labels (0 .. n-1 in the order of each component's first pixel in ``keys``: raster
        order for sorted keys; -1 where ``member`` is false) and n."""
        dxs, dys = {4: FOUR, 8: EIGHT}[connectivity]
        member = np.ones(len(keys), np.bool_) if member is None else np.asarray(member, np.bool_)
        return _components(keys, member, dxs, dys, self.width, self.height, self._index)

    def dbscan(self, keys: np.ndarray, weight: np.ndarray, eps_px: float, min_samples: float):
        """DBSCAN of pixels ``keys`` (sorted, unique) holding ``weight`` events each.

        A pixel is core when the events within ``eps_px`` (inclusive, itself included) number at
        least ``min_samples``; core pixels within ``eps_px`` of each other share a cluster; a
        non-core pixel within ``eps_px`` of a core one joins the cluster of its nearest core
        neighbour (scikit-learn takes the first reached instead, which depends on input order);
        the rest are noise (-1). Equal to scikit-learn's DBSCAN on the events, one point per
        event. Returns labels per pixel (clusters numbered in raster order) and their number."""
        dxs, dys = disc_offsets(eps_px)
        return _dbscan(
            keys,
            np.asarray(weight, float),
            float(min_samples),
            dxs,
            dys,
            self.width,
            self.height,
            self._index,
        )

    def disc_regions(self, event_keys: np.ndarray, radius_px: int, min_area_px: int):
        """The image detector's regions of one window's events at pixels ``event_keys``: the
        pseudo-frame filtered by a normalised disc of ``radius_px``, Otsu's threshold, 8-connected
        regions of more than ``min_area_px`` pixels.

        Returns the regions' centroids (R, 2) in px and each event's region (0 .. R-1) or -1."""
        dxs, dys = disc_offsets(radius_px)
        levels = 1.0 + 254.0 * np.arange(len(dxs) + 1) / len(dxs)  # filtered grey value per cover count
        return _disc_regions(
            np.asarray(event_keys, np.int64),
            dxs,
            dys,
            levels,
            self.width * self.height,
            int(min_area_px),
            self.width,
            self.height,
            self._index,
            self._count,
        )

    def claim(self, keys: np.ndarray, centres: np.ndarray, radius_px: float) -> np.ndarray:
        """Per pixel of ``keys`` (unique), the index of the nearest of ``centres`` (L, 2) within
        ``radius_px`` (inclusive), or -1."""
        centres = np.asarray(centres, float).reshape(-1, 2)
        return _claim(
            keys,
            centres[:, 0].copy(),
            centres[:, 1].copy(),
            float(radius_px),
            self.width,
            self.height,
            self._index,
        )
