"""onnxruntime sessions: a user's ONNX file (`exported.OnnxDetector`) and the shipped networks,
exported in memory (`detectors`' default ``engine``).

Why onnxruntime for the shipped networks: on one core at 1280 x 720 px, eager torch spends most
of a window in the kernel, not in arithmetic. Each layer allocates a fresh 15 MB activation, glibc
hands it back to the system when freed, and the next window page-faults it in again. A
`heatmap` window took 236 ms in eager torch and 87 ms when glibc was told to keep its freed
memory. onnxruntime plans the activations in its own arena once per input shape, and its kernels
are faster here: 65-82 ms (`benchmarks/bench_learned.py`). Its outputs differ from torch's in the
last bits (about 2e-6 in the score and the offsets): a test in `tests/learned/test_learned.py`
holds the two engines to the same detections.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Sequence

__all__ = ["export_onnx", "session"]


def session(model, threads: int):
    """An onnxruntime CPU session of ``model`` (a path or the bytes of an ONNX file) on ``threads``
    intra-op threads and one inter-op thread, so results do not depend on the machine's core count."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    source = model if isinstance(model, bytes) else str(model)
    return ort.InferenceSession(source, options, providers=["CPUExecutionProvider"])


def export_onnx(net, examples: Sequence, inputs: Sequence[str], outputs: Sequence[str]) -> bytes:
    """The bytes of ``net`` (a torch module in eval mode) exported to ONNX, with every input and
    output's height and width (axes 2 and 3) free, so that one export serves any sensor size.

    ``examples`` are input tensors of the right channel counts; their sizes are only traced."""
    import torch

    buffer = io.BytesIO()
    dynamic = {name: {2: f"{name}_height", 3: f"{name}_width"} for name in (*inputs, *outputs)}
    with warnings.catch_warnings():
        # torch >= 2.9 calls the TorchScript-based exporter legacy (its successor needs the
        # onnxscript package); it still exports these plain convolutional networks, and the
        # trace of RecurrentNet's empty-state branch is not taken: the state is always given.
        warnings.simplefilter("ignore")
        with torch.no_grad():
            torch.onnx.export(
                net,
                tuple(examples),
                buffer,
                input_names=list(inputs),
                output_names=list(outputs),
                dynamic_axes=dynamic,
                dynamo=False,
            )
    return buffer.getvalue()
