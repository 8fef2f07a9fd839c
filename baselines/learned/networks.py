"""The shipped networks (torch): small, fully convolutional, any sensor size.

Both read ``n_bins`` input planes at full resolution (`inputs.planes`), fold each ``stride`` x
``stride`` block of pixels into channels (no resolution is thrown away, unlike a strided
convolution or pooling) and predict three maps on that grid: a particle-centre score and the
(dx, dy) offset of the particle from each cell's centre, in px (CenterNet's head). The first
convolution on the folded grid is ``stem`` x ``stem`` (3 in the shipped networks; 1 costs a
ninth, at some cost in accuracy: `benchmarks/results/2026-12-24-history.md`, "Learned detectors:
the folded input").
`HeatmapNet` sees one window;
`RecurrentNet` carries a convolutional GRU state from window to window (RVT's idea: the state
remembers where particles were and how they moved).

``forward`` follows the exported-model contract (`exported`): score in 0..1, offsets in px.
Training uses ``logits`` (the raw score) for a numerically stable loss. Inference of the shipped
networks skips the fold (and the recurrent network's log(1 + n)): `FoldedNet` runs the rest on
input the detector builds already folded (`inputs.FoldedPlanes`), because at 1280 x 720 px
onnxruntime spent 19 ms of a recurrent window transposing the mostly empty full-resolution planes
into cells and 14 ms taking their logarithms.

Every import of torch in the project is in this package, inside functions or in modules only the
learned detectors load.
"""

from __future__ import annotations

from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from .model_file import HEATMAP_DILATIONS, pooled_cells

__all__ = ["ConvGRUCell", "FoldedNet", "HeatmapNet", "RecurrentNet", "build_network", "load_network"]


def _pad_to(x: torch.Tensor, stride: int) -> torch.Tensor:
    """Zero-pad height and width on the bottom and right to a multiple of ``stride``."""
    ph = (stride - x.shape[-2] % stride) % stride
    pw = (stride - x.shape[-1] % stride) % stride
    return F.pad(x, (0, pw, 0, ph))


def _contract(out: torch.Tensor) -> torch.Tensor:
    return torch.cat([torch.sigmoid(out[:, :1]), out[:, 1:]], dim=1)


class HeatmapNet(nn.Module):
    """Stacked pseudo-frames [B, n_bins, H, W] -> [B, 3, ceil(H / s), ceil(W / s)], s = ``stride``.

    The stem and ``depth`` 3 x 3 convolutions on the folded grid (`DILATIONS`). The shipped
    network's three, the second dilated, give a receptive field of +-5 cells with a 3 x 3 stem
    (+-10 px at stride 2), wider than a particle image smeared over one window at the abc flow's
    speeds."""

    #: The dilation of each 3 x 3 layer after the stem, by ``depth`` (`model_file`'s, which the
    #: torch-free ``sparse`` engine reads too).
    DILATIONS: ClassVar[dict[int, tuple[int, ...]]] = HEATMAP_DILATIONS

    def __init__(
        self,
        n_bins: int,
        channels: int = 16,
        stride: int = 2,
        log_input: bool = False,
        stem: int = 3,
        depth: int = 3,
    ) -> None:
        super().__init__()
        if depth not in self.DILATIONS:
            raise ValueError(f"depth must be one of {sorted(self.DILATIONS)}; got {depth!r}")
        self.stride = stride
        self.log_input = log_input
        c = channels
        self.fold = nn.PixelUnshuffle(stride)
        layers: list[nn.Module] = [
            nn.Identity(),  # where the fold was: keeps the model files' weight names (body.1, ...)
            _stem(n_bins * stride * stride, c, stem),
            nn.ReLU(),
        ]
        for d in self.DILATIONS[depth]:
            layers += [nn.Conv2d(c, c, 3, padding=d, dilation=d), nn.ReLU()]
        self.body = nn.Sequential(*layers, nn.Conv2d(c, 3, 1))
        _sparse_prior(self.body[-1])

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        x = torch.log1p(x) if self.log_input else x
        return self.body(self.fold(_pad_to(x, self.stride)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _contract(self.logits(x))

    def folded_logits(self, f: torch.Tensor) -> torch.Tensor:
        """`logits` from input already folded (and, with ``log_input``, already log(1 + n))."""
        return self.body(f)


class ConvGRUCell(nn.Module):
    """A convolutional GRU: update and reset gates and the candidate state from 3 x 3 convolutions
    of the input and the state (Ballas et al. 2016)."""

    def __init__(self, channels: int, hidden: int) -> None:
        super().__init__()
        self.hidden = hidden
        self.gates = nn.Conv2d(channels + hidden, 2 * hidden, 3, padding=1)
        self.candidate = nn.Conv2d(channels + hidden, hidden, 3, padding=1)

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        z, r = torch.sigmoid(self.gates(torch.cat([x, h], dim=1))).chunk(2, dim=1)
        n = torch.tanh(self.candidate(torch.cat([x, r * h], dim=1)))
        return (1 - z) * h + z * n


class RecurrentNet(nn.Module):
    """Event tensors [B, n_bins, H, W] and a state -> ([B, 3, ceil(H / s), ceil(W / s)], state).

    The counts enter as log(1 + n). An empty state (``torch.zeros(0)``) starts a sequence. With
    ``state_pool`` p > 1 the ConvGRU runs on a grid p times coarser (the features brought there
    by a strided convolution, the state repeated back onto the cells for the head): the state
    remembers where the particles were and how they moved, which a coarser grid may hold as
    well, and the gates are most of the shipped network's cost. (onnxruntime runs a strided
    convolution and a nearest-neighbour resize far faster than an average pool or
    ``repeat_interleave``, exported as Tile.) ``head`` is the kernel side of the head's first
    convolution (3 in the first shipped network)."""

    log_input = True

    def __init__(
        self,
        n_bins: int,
        channels: int = 16,
        hidden: int = 16,
        stride: int = 2,
        stem: int = 3,
        state_pool: int = 1,
        head: int = 3,
    ) -> None:
        super().__init__()
        if state_pool < 1:
            raise ValueError(f"state_pool must be >= 1; got {state_pool!r}")
        if head not in (1, 3):
            raise ValueError(f"head must be 1 or 3; got {head!r}")
        self.stride = stride
        self.state_pool = state_pool
        c = channels
        self.fold = nn.PixelUnshuffle(stride)
        self.encoder = nn.Sequential(
            nn.Identity(),  # where the fold was: keeps the model files' weight names (encoder.1, ...)
            _stem(n_bins * stride * stride, c, stem),
            nn.ReLU(),
            nn.Conv2d(c, c, 3, padding=1),
            nn.ReLU(),
        )
        # ceil(n / p) cells from n for any n, without padding first: kernel 2p - 1, padding p - 1.
        # Built only when used: an unused layer would draw from torch's generator and change the
        # initial weights of the layers after it.
        self.pool = (
            nn.Conv2d(c, c, 2 * state_pool - 1, stride=state_pool, padding=state_pool - 1)
            if state_pool > 1
            else nn.Identity()
        )
        self.cell = ConvGRUCell(c, hidden)
        self.head = nn.Sequential(
            nn.Conv2d(hidden + c, c, head, padding=head // 2), nn.ReLU(), nn.Conv2d(c, 3, 1)
        )
        _sparse_prior(self.head[-1])

    def state_cells(self, rows: int, cols: int) -> tuple[int, int]:
        """The state's grid for an output grid of ``rows`` x ``cols`` cells."""
        return pooled_cells(rows, cols, self.state_pool)

    def logits(self, x: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.folded_logits(self.fold(_pad_to(torch.log1p(x), self.stride)), h)

    def folded_logits(self, f: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """`logits` from input already folded and log(1 + n)."""
        f = self.encoder(f)
        g = self.pool(f)
        if h.numel() == 0:
            h = torch.zeros(g.shape[0], self.cell.hidden, g.shape[2], g.shape[3], dtype=g.dtype)
        h = self.cell(g, h)
        on_cells = h
        if self.state_pool > 1:
            on_cells = F.interpolate(h, scale_factor=float(self.state_pool), mode="nearest")
            on_cells = on_cells[:, :, : f.shape[2], : f.shape[3]]
        return self.head(torch.cat([on_cells, f], dim=1)), h

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out, h = self.logits(x, h)
        return _contract(out), h


class FoldedNet(nn.Module):
    """A shipped network's ``forward`` on folded input (the fold and any log(1 + n) done by the
    caller, `inputs.FoldedPlanes`): what the detectors export and run."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, f: torch.Tensor, *state: torch.Tensor):
        out = self.net.folded_logits(f, *state)
        if isinstance(out, tuple):
            return _contract(out[0]), out[1]
        return _contract(out)


def _stem(n_in: int, n_out: int, kernel: int) -> nn.Conv2d:
    if kernel not in (1, 3):
        raise ValueError(f"stem must be 1 or 3; got {kernel!r}")
    return nn.Conv2d(n_in, n_out, kernel, padding=kernel // 2)


def _sparse_prior(head: nn.Conv2d) -> None:
    """Start the score at 1 % everywhere (particles fill a few cells in a thousand), so that the
    focal loss does not spend its first steps unlearning a 50 % prior (CenterNet's init)."""
    with torch.no_grad():
        head.bias[0] = -4.6


def build_network(architecture: dict) -> nn.Module:
    """The network an architecture record names (``kind`` 'heatmap' or 'recurrent' and its sizes)."""
    arch = dict(architecture)
    kind = arch.pop("kind")
    if kind == "heatmap":
        return HeatmapNet(**arch)
    if kind == "recurrent":
        return RecurrentNet(**arch)
    raise ValueError(f"unknown network kind {kind!r}; expected 'heatmap' or 'recurrent'")


def load_network(model) -> nn.Module:
    """A model file's network (`model_file.ModelFile`) with its weights, in eval mode."""
    net = build_network(model.architecture)
    net.load_state_dict({k: torch.from_numpy(v) for k, v in model.weights.items()})
    return net.eval()
