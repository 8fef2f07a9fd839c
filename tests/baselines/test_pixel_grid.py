"""The sparse pixel-grid kernels against the libraries they replace (scikit-learn's DBSCAN, OpenCV's
labelling, filter and Otsu threshold) and against cases worked out by hand."""

import cv2
import numpy as np
import pytest
from sklearn.cluster import DBSCAN
from stella_bench.baselines.pixel_grid import PixelGrid, disc_offsets, otsu_level

W, H = 64, 48


def random_pixels(seed, n=400, blobs=6):
    """Events in a few blobs plus scattered noise, integer pixels (x, y)."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform([5, 5], [W - 5, H - 5], (blobs, 2))
    xy = np.concatenate(
        [
            centres[rng.integers(blobs, size=n)] + rng.normal(0, 1.5, (n, 2)),
            rng.uniform([0, 0], [W, H], (n // 8, 2)),
        ]
    )
    xy = np.clip(np.round(xy), [0, 0], [W - 1, H - 1]).astype(np.int64)
    return xy[:, 0], xy[:, 1]


def test_disc_offsets_are_the_lattice_points_of_the_disc_nearest_first():
    dx, dy = disc_offsets(1.5)
    assert len(dx) == 9 and (dx[0], dy[0]) == (0, 0)  # 3 x 3 block: 1.5^2 >= 2
    assert len(disc_offsets(1.0)[0]) == 5  # the centre and its 4 neighbours
    d2 = dx**2 + dy**2
    assert np.all(np.diff(d2) >= 0)


@pytest.mark.parametrize("seed", range(5))
def test_dbscan_equals_scikit_learn_on_the_events(seed):
    x, y = random_pixels(seed)
    grid = PixelGrid(W, H)
    keys, pixel_of, counts = np.unique(grid.keys(x, y), return_inverse=True, return_counts=True)
    labels, n = grid.dbscan(keys, counts, 2.5, 6)
    ours = labels[pixel_of]
    model = DBSCAN(eps=2.5, min_samples=6).fit(np.column_stack([x, y]).astype(float))
    theirs = model.labels_
    core = np.zeros(len(x), bool)
    core[model.core_sample_indices_] = True
    assert n == theirs.max() + 1 and n > 0
    assert np.array_equal(ours < 0, theirs < 0)  # the same noise
    # The same partition of core events (labels may be numbered differently).
    pairs = set(zip(ours[core], theirs[core], strict=True))
    assert len(pairs) == len(set(ours[core])) == len(set(theirs[core]))
    # A border event joins a cluster with a core event within eps; scikit-learn's choice among
    # several is order-dependent, ours is the nearest.
    xy = np.column_stack([x, y])
    for i in np.flatnonzero(~core & (ours >= 0)):
        near = core & (np.hypot(*(xy - xy[i]).T) <= 2.5)
        assert ours[i] in set(ours[near])


def test_dbscan_counts_events_not_pixels():
    grid = PixelGrid(10, 10)
    keys = grid.keys(np.array([2, 3, 8]), np.array([2, 2, 8]))  # two pixels side by side, one far
    labels, n = grid.dbscan(keys, np.array([3, 3, 5]), 1.0, 6)
    assert n == 1 and list(labels) == [0, 0, -1]  # 3 + 3 events within 1 px make both core; 5 < 6
    labels, n = grid.dbscan(keys, np.array([3, 2, 5]), 1.0, 6)
    assert n == 0 and list(labels) == [-1, -1, -1]


@pytest.mark.parametrize("connectivity", [4, 8])
def test_components_equal_opencv(connectivity):
    rng = np.random.default_rng(connectivity)
    mask = (rng.random((H, W)) < 0.35).astype(np.uint8)
    n_cv, labels_cv = cv2.connectedComponents(mask, connectivity=connectivity)
    grid = PixelGrid(W, H)
    keys = np.flatnonzero(mask.ravel())
    labels, n = grid.components(keys, connectivity)
    assert n == n_cv - 1
    # The same partition (OpenCV's numbering of 8-connected components is its own).
    assert len(set(zip(labels, labels_cv.ravel()[keys], strict=True))) == n
    # Ours: in raster order of each component's first pixel.
    assert np.array_equal(
        np.unique(labels, return_index=True)[1], np.sort(np.unique(labels, return_index=True)[1])
    )


def test_components_respect_the_sensor_edge():
    grid = PixelGrid(4, 2)
    keys = np.array([3, 4])  # (3, 0) and (0, 1): adjacent as flat keys, not as pixels
    assert grid.components(keys, 8)[1] == 2


def test_otsu_level_equals_opencv_on_8_bit_images():
    rng = np.random.default_rng(3)
    for _ in range(5):
        image = np.concatenate([rng.normal(60, 12, 3000), rng.normal(170, 20, 1000)])
        image = np.clip(image, 0, 255).astype(np.uint8).reshape(40, 100)
        threshold, _ = cv2.threshold(image, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        hist = np.bincount(image.ravel(), minlength=256)
        assert otsu_level(hist, np.arange(256.0)) == int(threshold)


def dense_image_regions(x, y, radius, min_area):
    """The image detector's frame with OpenCV on the full frame, the frame padded with background."""
    frame = np.ones((H, W), np.uint8)
    frame[y, x] = 255
    kernel = np.zeros((2 * radius + 1, 2 * radius + 1), np.float32)
    dx, dy = disc_offsets(radius)
    kernel[dy + radius, dx + radius] = 1.0 / len(dx)
    padded = cv2.copyMakeBorder(frame, radius, radius, radius, radius, cv2.BORDER_CONSTANT, value=1)
    smooth = cv2.filter2D(padded.astype(np.float32), -1, kernel)[radius:-radius, radius:-radius]
    levels = np.round(smooth * len(dx)).astype(np.int64)  # sum of the frame over the disc
    covered = (levels - len(dx)) // 254  # how many event pixels cover each pixel
    values = 1.0 + 254.0 * np.arange(len(dx) + 1) / len(dx)
    t = otsu_level(np.bincount(covered.ravel(), minlength=len(dx) + 1), values)
    _, labels, stats, centroids = cv2.connectedComponentsWithStats(
        (covered > t).astype(np.uint8), connectivity=8
    )
    keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] > min_area) + 1
    return centroids[keep], labels, keep


@pytest.mark.parametrize("seed", range(4))
def test_disc_regions_equal_the_dense_opencv_pipeline(seed):
    x, y = random_pixels(seed, n=150)
    grid = PixelGrid(W, H)
    centres, under = grid.disc_regions(grid.keys(x, y), 2, 5)
    dense_centres, labels, keep = dense_image_regions(x, y, 2, 5)
    assert len(centres) == len(dense_centres) > 0
    order = np.lexsort((centres[:, 1], centres[:, 0]))
    dense_order = np.lexsort((dense_centres[:, 1], dense_centres[:, 0]))
    assert np.allclose(centres[order], dense_centres[dense_order], atol=1e-9)
    # Each event's region: the same partition as the dense labels.
    region_of_label = np.full(labels.max() + 1, -1)
    region_of_label[keep] = np.arange(len(keep))
    dense_under = region_of_label[labels[y, x]]
    assert np.array_equal(under < 0, dense_under < 0)
    assert len(set(zip(under[under >= 0], dense_under[dense_under >= 0], strict=True))) == len(
        set(under[under >= 0])
    )


def test_disc_regions_find_a_symmetric_spot_at_its_centre():
    dx, dy = disc_offsets(2)
    x, y = 20 + dx, 15 + dy  # a filled disc of events centred on (20, 15)
    grid = PixelGrid(W, H)
    centres, under = grid.disc_regions(grid.keys(x, y), 3, 5)
    assert centres.shape == (1, 2) and np.allclose(centres[0], [20, 15])
    assert np.all(under == 0)


def test_claim_takes_the_nearest_centre_within_the_radius_inclusive():
    grid = PixelGrid(W, H)
    keys = grid.keys(np.array([10, 13, 16, 30]), np.array([10, 10, 10, 10]))
    centres = np.array([[10.0, 10.0], [16.0, 10.0]])
    owner = grid.claim(keys, centres, 3.0)
    # (13, 10) is 3 px from both: inclusive, and the tie goes to the lower index.
    assert list(owner) == [0, 0, 1, -1]
