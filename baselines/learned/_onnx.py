"""onnxruntime sessions: a user's ONNX file (`exported.OnnxDetector`) and the shipped networks
(`detectors`' default ``engine``), exported from their model file (`export_model`): read from
the export stored beside it (`stored_session`; `stella-bench train` writes one, and the shipped
weights have theirs), or exported in memory where there is none.

Why a stored export: exporting needs torch, and importing torch alone adds about 190 MB to a
worker's resident memory (300 MB with the exporter), which onnxruntime does not need.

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
from pathlib import Path

__all__ = [
    "MODEL_SHA256_KEY",
    "NAMES",
    "export_model",
    "export_onnx",
    "session",
    "stored_session",
    "write_export",
]

#: Each shipped network's inputs and outputs in its export (the state last, if any).
NAMES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "heatmap": (("planes",), ("heatmap",)),
    "recurrent": (("planes", "state"), ("heatmap", "next_state")),
}
#: The export's metadata entry naming the sha256 of the model file it was exported from.
MODEL_SHA256_KEY = "stella_bench.model_sha256"


def session(model, threads: int):
    """An onnxruntime CPU session of ``model`` (a path or the bytes of an ONNX file) on ``threads``
    intra-op threads and one inter-op thread, so results do not depend on the machine's core count."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    # No memory pattern: it plans one block for all of a pass's activations, 60 MB more than the
    # arena alone for `recurrent` at 1280 x 720 px, at the same speed.
    options.enable_mem_pattern = False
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


def export_model(model) -> bytes:
    """The ONNX export of a model file's network (`model_file.ModelFile`) on folded input
    (`networks.FoldedNet`), its metadata naming the model file's sha256. Needs torch and onnx."""
    import onnx
    import torch

    from .networks import FoldedNet, load_network

    kind = model.architecture["kind"]
    examples = [torch.zeros(1, model.folded_channels, 4, 4)]
    if kind == "recurrent":
        examples.append(torch.zeros(1, model.hidden, *model.state_cells(4, 4)))
    inputs, outputs = NAMES[kind]
    proto = onnx.load_from_string(
        export_onnx(FoldedNet(load_network(model)).eval(), examples, inputs, outputs)
    )
    entry = proto.metadata_props.add()
    entry.key, entry.value = MODEL_SHA256_KEY, model.sha256
    return proto.SerializeToString()


def write_export(model) -> Path:
    """Store `export_model`'s bytes beside the model file (`model_file.export_path`), atomically."""
    from stella_bench.data._atomic import atomic_path

    from .model_file import export_path

    path = export_path(model.path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(export_model(model))
    return path


def stored_session(model, threads: int):
    """A session of the export stored beside ``model`` when it names this model file's sha256;
    None when there is none, or it is another model's (then the caller exports in memory)."""
    from .model_file import export_path

    path = export_path(model.path)
    if not path.is_file():
        return None
    try:
        found = session(path.read_bytes(), threads)
    except Exception:  # onnxruntime's errors are its own classes: anything unreadable is no export
        return None
    stored = found.get_modelmeta().custom_metadata_map.get(MODEL_SHA256_KEY)
    return found if stored == model.sha256 else None
