"""The sparse engines: the heatmap network computed near a window's events gives torch's dense
pass, every cell with the whole receptive field and the cells near the events with less, and an
empty window's output elsewhere; the recurrent network split into its encoder's part (computed
so) and its state's (dense) gives torch's network window after window."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")

from stella_bench.baselines.learned.networks import HeatmapNet, RecurrentNet  # noqa: E402
from stella_bench.baselines.learned.sparse import (  # noqa: E402
    SparseHeatmap,
    SparseMaps,
    _grow,
    heatmap_layers,
    support_radii,
)
from stella_bench.baselines.learned.sparse_recurrent import SplitRecurrent, split_layers, splits  # noqa: E402

ROWS, COLS, BINS, STRIDE = 30, 44, 2, 2


def test_support_radii_by_hand():
    reaches = [1, 1, 2, 1, 0]  # the shipped network: stem, dilations 1, 2, 1, the 1 x 1 head
    assert support_radii(reaches, None) == [1, 2, 4, 5, 5]  # every cell an event changes
    assert support_radii(reaches, 1) == [1, 2, 2, 1, 1]  # the head within 1 cell needs no more
    assert support_radii(reaches, 0) == [1, 2, 1, 0, 0]
    with pytest.raises(ValueError, match="reach_cells must be >= 0; got -1"):
        support_radii(reaches, -1)


def test_grow_is_a_square_dilation():
    rng = np.random.default_rng(3)
    seeds = np.zeros((ROWS, COLS), bool)
    seeds[rng.integers(0, ROWS, 12), rng.integers(0, COLS, 12)] = True
    seeds[0, 0] = seeds[ROWS - 1, COLS - 1] = True  # corners: the square is cut at the edges
    mark = np.zeros(ROWS * COLS, np.uint8)
    for reach in (0, 1, 3):
        got = _grow(np.flatnonzero(seeds), ROWS, COLS, reach, mark)
        expected = binary_dilation(seeds, np.ones((2 * reach + 1,) * 2, bool)) if reach else seeds
        assert got.tolist() == np.flatnonzero(expected).tolist()
        assert not mark.any()


def _network(depth: int, stem: int, seed: int):
    """A heatmap network with random weights, as a model file would hold them."""
    torch.manual_seed(seed)
    net = HeatmapNet(BINS, stride=STRIDE, depth=depth, stem=stem).eval()
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.randn_like(p) * 0.4)
    weights = {k: v.numpy() for k, v in net.state_dict().items()}
    arch = {"kind": "heatmap", "n_bins": BINS, "stride": STRIDE, "depth": depth, "stem": stem}
    return net, SimpleNamespace(architecture=arch, weights=weights, path="test.npz")


def _window(seed: int, n: int = 25):
    """A folded input [c, rows, cols] with ``n`` filled entries, two of them in corner cells."""
    rng = np.random.default_rng(seed)
    folded = np.zeros((BINS * STRIDE**2, ROWS, COLS), np.float32)
    cells = np.concatenate([[0, ROWS * COLS - 1], rng.integers(0, ROWS * COLS, n - 2)])
    folded.reshape(len(folded), -1)[rng.integers(0, len(folded), n), cells] = 1.0
    flat = np.flatnonzero(folded)
    return folded, flat, folded.reshape(-1)[flat]


def _dense(net, folded):
    with torch.no_grad():
        out = net.folded_logits(torch.from_numpy(folded[None]))[0].numpy()
    out[0] = 1.0 / (1.0 + np.exp(-out[0]))
    return out


@pytest.mark.parametrize(("depth", "stem"), [(3, 3), (2, 1), (1, 3)])
def test_the_whole_reach_gives_the_dense_pass_everywhere(depth, stem):
    net, model = _network(depth, stem, seed=depth)
    engine = SparseHeatmap(heatmap_layers(model), ROWS, COLS)
    for seed in range(3):  # one engine for successive windows: nothing of one is left in the next
        folded, flat, values = _window(seed)
        np.testing.assert_allclose(engine.maps(flat, values), _dense(net, folded), rtol=0, atol=2e-5)
    empty = _dense(net, np.zeros_like(folded))
    np.testing.assert_allclose(engine.maps(flat[:0], values[:0]), empty, rtol=0, atol=2e-5)


def test_less_reach_gives_the_dense_pass_near_the_events_and_an_empty_window_elsewhere():
    net, model = _network(3, 3, seed=7)
    engine = SparseHeatmap(heatmap_layers(model), ROWS, COLS, reach_cells=1)
    folded, flat, values = _window(11)
    got = engine.maps(flat, values)
    near = binary_dilation(folded.any(axis=0), np.ones((3, 3), bool))
    dense, empty = _dense(net, folded), _dense(net, np.zeros_like(folded))
    np.testing.assert_allclose(got[:, near], dense[:, near], rtol=0, atol=2e-5)
    np.testing.assert_allclose(got[:, ~near], empty[:, ~near], rtol=0, atol=2e-5)
    assert np.abs(dense[:, ~near] - empty[:, ~near]).max() > 1e-3  # so the reach did cut something


def test_the_maps_keep_no_reference_to_the_background_they_were_made_from():
    # The background is a full map (59 MB for the recurrent network at 1280 x 720 px); the maps
    # keep it compactly (its interior row and its band) and must not keep it alive as well.
    import gc
    import weakref

    rows, cols, channels = 9, 11, 4
    background = np.arange(rows * cols * channels, dtype=np.float32).reshape(rows * cols, channels).copy()
    centre = background[(rows // 2) * cols + cols // 2].copy()
    maps = SparseMaps(background, 2, rows, cols)
    alive = weakref.ref(background)
    del background
    gc.collect()
    assert alive() is None
    np.testing.assert_array_equal(maps.background[0], centre)
    assert maps.array.shape == (channels, rows, cols)


def test_a_model_of_another_kind_is_refused():
    model = SimpleNamespace(architecture={"kind": "recurrent"}, weights={}, path="r.npz")
    with pytest.raises(ValueError, match=r"runs heatmap networks; r\.npz holds a 'recurrent' one"):
        heatmap_layers(model)


# --- The recurrent network split (sparse_recurrent) ---


def _recurrent(seed: int, **arch):
    torch.manual_seed(seed)
    net = RecurrentNet(5, stride=STRIDE, **arch).eval()
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.randn_like(p) * 0.3)
    weights = {k: v.numpy() for k, v in net.state_dict().items()}
    arch = {"kind": "recurrent", "n_bins": 5, "stride": STRIDE, **arch}
    return net, SimpleNamespace(architecture=arch, weights=weights, path="r.npz")


def test_the_split_recurrent_network_is_the_network_window_after_window():
    net, model = _recurrent(4)
    engine = SplitRecurrent(model, ROWS, COLS)
    state, h = engine.start(), torch.zeros(0)
    rng = np.random.default_rng(2)
    for window in range(6):  # the state carries each window's events into the next
        folded = np.zeros((5 * STRIDE**2, ROWS, COLS), np.float32)
        n = 0 if window == 3 else 30  # an empty window too
        cells = rng.integers(0, ROWS * COLS, n)
        folded.reshape(len(folded), -1)[rng.integers(0, len(folded), n), cells] = np.log1p(
            rng.integers(1, 4, n)
        )
        flat = np.flatnonzero(folded)
        maps, state = engine.step(flat, folded.reshape(-1)[flat], state)
        with torch.no_grad():
            out, h = net.folded_logits(torch.from_numpy(folded[None]), h)
        expected = out.numpy()
        expected[:, 0] = 1.0 / (1.0 + np.exp(-expected[:, 0]))
        np.testing.assert_allclose(maps, expected, rtol=0, atol=2e-5)
        np.testing.assert_allclose(state, h.numpy(), rtol=0, atol=2e-5)


def test_only_the_shipped_recurrent_architecture_splits():
    assert splits(_recurrent(0)[1])
    assert not splits(_recurrent(0, state_pool=2)[1]) and not splits(_recurrent(0, head=1)[1])
    with pytest.raises(
        ValueError, match=r"r\.npz: only a recurrent network with the state on the output grid"
    ):
        split_layers(_recurrent(0, state_pool=2)[1])


def test_a_recurrent_model_that_does_not_split_runs_on_onnxruntime(tmp_path, one_spot_events):
    from stella_bench.baselines.learned.model_file import read_model, shipped_model, write_model

    from stella_bench.grid.registry import DETECTORS

    _, model = _recurrent(1, state_pool=2)
    recipe = {**read_model(shipped_model("recurrent")).recipe, "architecture": model.architecture}
    path = write_model(tmp_path / "pooled.npz", recipe, model.weights)
    detector = DETECTORS.get("recurrent")(model=str(path))  # the default engine, sparse
    assert not detector._uses_sparse and detector._session is not None
    dense = DETECTORS.get("recurrent")(model=str(path), engine="onnxruntime")
    assert detector.run(one_spot_events).equals(dense.run(one_spot_events))


# --- The state updated near recent events only (near_state) ---


def _masked_reference(net, folded, h, age, memory_windows, reach):
    """The network with the freezing written out in torch: the window's event cells grown by
    ``reach`` reset their age; cells of age <= ``memory_windows`` take the GRU's new state, the
    others keep theirs; the head reads that state; the maps are the head's on the active cells
    and 0 elsewhere. Returns (maps, state, active, what the state would have been unfrozen)."""
    events = folded.any(axis=0)
    near = binary_dilation(events, np.ones((2 * reach + 1,) * 2, bool)) if events.any() else events
    age += 1
    age[near] = 0
    active = age <= memory_windows
    with torch.no_grad():
        f = net.encoder(torch.from_numpy(folded[None]))
        unfrozen = net.cell(f, h)
        state = torch.where(torch.from_numpy(active)[None, None], unfrozen, h)
        out = net.head(torch.cat([state, f], dim=1))[0].numpy()
    out[0] = 1.0 / (1.0 + np.exp(-out[0]))
    out[:, ~active] = 0.0
    return out, state, active, unfrozen


@pytest.mark.parametrize("memory_windows", [0, 1, 3])
def test_the_near_events_state_is_the_network_frozen_off_the_active_cells(memory_windows):
    from stella_bench.baselines.learned.near_state import NearEventsRecurrent

    net, model = _recurrent(5)
    engine = NearEventsRecurrent(model, ROWS, COLS, memory_windows)
    assert engine.reach == 3  # the encoder's two 3 x 3 layers and the f parts' one
    state = engine.start()
    h = torch.zeros(1, engine.hidden, ROWS, COLS)
    age = np.full((ROWS, COLS), 10**6)
    rng = np.random.default_rng(memory_windows)
    froze = 0
    for window in range(7):
        folded = np.zeros((5 * STRIDE**2, ROWS, COLS), np.float32)
        n = 0 if window == 4 else 6  # an empty window too: only the memory keeps cells active
        cells = rng.integers(0, ROWS * COLS, n)
        if window == 1:
            cells[:2] = [0, ROWS * COLS - 1]  # events in two corners
        folded.reshape(len(folded), -1)[rng.integers(0, len(folded), n), cells] = np.log1p(
            rng.integers(1, 4, n)
        )
        flat = np.flatnonzero(folded)
        maps, state = engine.step(flat, folded.reshape(-1)[flat], state)
        expected, h, active, unfrozen = _masked_reference(net, folded, h, age, memory_windows, engine.reach)
        np.testing.assert_allclose(maps[0], expected, rtol=0, atol=2e-5)
        got = state.reshape(ROWS, COLS, -1).transpose(2, 0, 1)
        np.testing.assert_allclose(got, h[0].numpy(), rtol=0, atol=2e-5)
        froze += int(((unfrozen - h).abs()[0].amax(dim=0).numpy()[~active] > 1e-3).sum())
        assert 0 < active.sum() < active.size or window == 4
    assert froze > 100  # the frozen cells would have changed: the freezing is what was tested


def test_near_events_is_refused_for_a_network_without_a_state():
    from stella_bench.grid.registry import DETECTORS

    refused = "engine 'near-events' updates a recurrent state; this network has none"
    with pytest.raises(ValueError, match=refused):
        DETECTORS.get("heatmap")(engine="near-events")
