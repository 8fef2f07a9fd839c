"""Learned detectors (the paper's AI rows, STELLA Table 1), on PyTorch's CPU build: the optional
extra ``ai`` (``pip install 'stella-bench[ai]'``).

- `heatmap`: the MvHeatDET role, a small fully convolutional network on stacked pseudo-frames;
- `recurrent`: the RVT role, a convolutional GRU on event tensors, its state carried from window
  to window;
- ``torchscript:PATH`` and ``onnx:PATH``: a user's exported model under the same input/output
  contract (its docstring, and docs/guide/learned.md).

Only the modules that run a network import torch, and only inside functions: every class here
loads without it, so ``stella-bench list`` can show these detectors as unavailable, with the
command that installs the extra, rather than failing.
"""

__all__: list[str] = []
