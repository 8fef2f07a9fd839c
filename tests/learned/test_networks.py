"""The networks' shapes: receptive fields derived from their layers, the recurrent state on a
coarser grid, and the folded inference path and its ONNX export against the full network."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from stella_bench.baselines.learned._onnx import export_onnx, session  # noqa: E402
from stella_bench.baselines.learned.networks import FoldedNet, build_network  # noqa: E402


def _reach(net, stride: int = 2) -> int:
    """The largest max(|x - 10|, |y - 10|) of the output cells that change when one input pixel in
    cell (10, 10) does (all weights positive, so that no change cancels)."""
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.rand_like(p) * 0.1 + 0.01)
    x = torch.zeros(1, 2, 21 * stride, 21 * stride)
    y = x.clone()
    y[0, 0, 10 * stride, 10 * stride] = 1.0
    with torch.no_grad():
        diff = (net.logits(y) - net.logits(x)).abs()[0, 0]
    j, i = np.nonzero(diff.numpy() > 0)
    return int(np.maximum(np.abs(j - 10), np.abs(i - 10)).max())


@pytest.mark.parametrize(
    "depth, stem, reach",
    [(3, 3, 1 + 1 + 2 + 1), (2, 3, 1 + 1 + 2), (1, 3, 1 + 2), (1, 1, 2)],
)
def test_the_heatmap_networks_reach_is_the_sum_of_its_layers_reaches(depth, stem, reach):
    # A 3 x 3 layer of dilation d reaches d cells; a 1 x 1 stem none.
    net = build_network({"kind": "heatmap", "n_bins": 2, "channels": 4, "stem": stem, "depth": depth})
    assert _reach(net) == reach


def test_a_bad_architecture_is_named():
    with pytest.raises(ValueError, match="depth must be one of"):
        build_network({"kind": "heatmap", "n_bins": 2, "depth": 4})
    with pytest.raises(ValueError, match="state_pool must be >= 1"):
        build_network({"kind": "recurrent", "n_bins": 5, "state_pool": 0})
    with pytest.raises(ValueError, match="head must be 1 or 3"):
        build_network({"kind": "recurrent", "n_bins": 5, "head": 2})


@pytest.mark.parametrize("state_pool", [1, 2, 3])
def test_the_recurrent_state_lies_on_a_grid_state_pool_times_coarser(state_pool):
    arch = {"kind": "recurrent", "n_bins": 5, "channels": 4, "hidden": 3, "state_pool": state_pool}
    net = build_network(arch)
    x = torch.rand(2, 5, 37, 51)  # 19 x 26 cells at stride 2
    out, h = net.logits(x, torch.zeros(0))
    assert out.shape == (2, 3, 19, 26)
    assert h.shape == (2, 3, -(-19 // state_pool), -(-26 // state_pool)) == (2, 3, *net.state_cells(19, 26))
    out2, h2 = net.logits(x, h)  # the state it returned is the state it takes
    assert out2.shape == out.shape and h2.shape == h.shape


@pytest.mark.parametrize(
    "arch",
    [
        {"kind": "heatmap", "n_bins": 2, "channels": 8, "stride": 4, "stem": 1, "depth": 2},
        {"kind": "recurrent", "n_bins": 4, "channels": 8, "hidden": 4, "state_pool": 2, "head": 1, "stem": 1},
    ],
)
def test_the_folded_network_and_its_onnx_export_give_the_full_networks_output(arch):
    torch.manual_seed(0)
    net = build_network(arch).eval()
    s, n_bins = net.stride, arch["n_bins"]
    x = (torch.rand(1, n_bins, 37, 51) < 0.05).float() * 3  # sizes that are no multiple of the stride
    rows, cols = -(-37 // s), -(-51 // s)
    pad = torch.nn.functional.pad(x, (0, cols * s - 51, 0, rows * s - 37))
    folded = torch.nn.functional.pixel_unshuffle(torch.log1p(pad) if arch["kind"] == "recurrent" else pad, s)
    state = [torch.rand(1, arch["hidden"], *net.state_cells(rows, cols))] if "hidden" in arch else []
    with torch.no_grad():
        full = net(x, *state)
        mine = FoldedNet(net)(folded, *state)
    full, mine = (full, mine) if state else ((full,), (mine,))
    for a, b in zip(full, mine, strict=True):
        assert torch.equal(a, b)
    names = ("planes", "state")[: 1 + len(state)]
    examples = [torch.zeros(1, n_bins * s * s, 4, 4)]
    if state:
        examples.append(torch.zeros(1, arch["hidden"], *net.state_cells(4, 4)))
    onnx = session(export_onnx(FoldedNet(net).eval(), examples, names, ("out", "next")[: len(names)]), 1)
    got = onnx.run(None, dict(zip(names, [folded.numpy(), *(t.numpy() for t in state)], strict=True)))
    for a, b in zip(full, got, strict=True):
        assert a.shape == b.shape and np.allclose(a.numpy(), b, atol=1e-5)
