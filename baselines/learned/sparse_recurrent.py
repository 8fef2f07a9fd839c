"""The shipped recurrent network with the part that reads only the window computed near its
events: the ``sparse`` engine of `detectors.RecurrentDetector`.

`networks.RecurrentNet` reads a window through its encoder (two 3 x 3 convolutions of the folded
input, f), and every later convolution takes f and the state h side by side: the gates and the
candidate read [f, h] and [f, r h], the head [h', f]. A convolution of channels side by side is
the sum of the convolutions of each, so each splits into an f part and an h part:

- the f parts, and the encoder before them, see only the window: they are computed near its
  events like the heatmap network (`sparse.SparseStack`, over the whole receptive field, so
  exactly), every other cell holding an empty window's value;
- the h parts see the state, which changes at nearly every cell in every window (`sparse`'s
  docstring): they run densely on onnxruntime, with the f parts added as inputs.

The network computed is the same; the dense part costs 9.3 k of the network's 23.7 k
multiply-adds a cell. The outputs differ from the dense pass's by the rounding of the split sums
(tests hold the detections to the dense pass's). Only the shipped architecture (the state on the
output grid, a 3 x 3 head) splits this way; other recurrent models run on ``onnxruntime``.
"""

from __future__ import annotations

import numpy as np

from .sparse import ConvLayer, SparseStack

__all__ = ["SplitRecurrent", "split_layers", "splits"]


def splits(model) -> bool:
    """Whether a model file's network is a recurrent one of the architecture that splits: the
    state on the output grid (``state_pool`` 1) and a 3 x 3 head."""
    arch = model.architecture
    return (
        arch.get("kind") == "recurrent"
        and int(arch.get("state_pool", 1)) == 1
        and int(arch.get("head", 3)) == 3
    )


def split_layers(model) -> tuple[list[ConvLayer], dict[str, np.ndarray]]:
    """A model file's recurrent network split (module docstring): the layers from the folded input
    to the f parts (the encoder's two, then one whose 64 output channels are the gates', the
    candidate's and the head's f parts, biases included), and the h parts' torch weights
    (``gates``, ``candidate``, ``head``) with the 1 x 1 head (``out``, ``out_bias``)."""
    if not splits(model):
        raise ValueError(
            f"{model.path}: only a recurrent network with the state on the output grid and a 3 x 3 "
            f"head splits; its architecture is {model.architecture!r}"
        )
    w = model.weights
    c = w["encoder.3.weight"].shape[0]  # the encoder's channels: f, first in the gates and candidate
    f_part = np.concatenate(
        [w["cell.gates.weight"][:, :c], w["cell.candidate.weight"][:, :c], w["head.0.weight"][:, -c:]]
    )
    f_bias = np.concatenate([w["cell.gates.bias"], w["cell.candidate.bias"], w["head.0.bias"]])
    layers = [
        ConvLayer.from_torch(w["encoder.1.weight"], w["encoder.1.bias"], 1, True),
        ConvLayer.from_torch(w["encoder.3.weight"], w["encoder.3.bias"], 1, True),
        ConvLayer.from_torch(f_part, f_bias, 1, False),
    ]
    h_parts = {
        "gates": w["cell.gates.weight"][:, c:],
        "candidate": w["cell.candidate.weight"][:, c:],
        "head": w["head.0.weight"][:, :-c],
        "out": w["head.2.weight"],
        "out_bias": w["head.2.bias"],
    }
    return layers, h_parts


def _recurrence(h_parts: dict[str, np.ndarray], threads: int):
    """An onnxruntime session of the h parts (module docstring): inputs the state ``h`` [1, hidden,
    rows, cols] and the f parts ``gx``, ``cx``, ``hf``; outputs the maps and the next state."""
    from onnx import TensorProto, helper, numpy_helper

    from ._onnx import session

    hidden = h_parts["candidate"].shape[0]
    conv = {"kernel_shape": [3, 3], "pads": [1, 1, 1, 1]}
    n = helper.make_node
    nodes = [
        n("Conv", ["h", "w_gates"], ["gh"], **conv),
        n("Add", ["gh", "gx"], ["ga"]),
        n("Sigmoid", ["ga"], ["gs"]),
        n("Split", ["gs", "halves"], ["z", "r"], axis=1),
        n("Mul", ["r", "h"], ["rh"]),
        n("Conv", ["rh", "w_candidate"], ["ch"], **conv),
        n("Add", ["ch", "cx"], ["ca"]),
        n("Tanh", ["ca"], ["cand"]),
        # (1 - z) h + z n, as networks.ConvGRUCell writes it
        n("Sub", ["one", "z"], ["keep"]),
        n("Mul", ["keep", "h"], ["kept"]),
        n("Mul", ["z", "cand"], ["new"]),
        n("Add", ["kept", "new"], ["next_state"]),
        n("Conv", ["next_state", "w_head"], ["hh"], **conv),
        n("Add", ["hh", "hf"], ["ha"]),
        n("Relu", ["ha"], ["hr"]),
        n("Conv", ["hr", "w_out", "b_out"], ["raw"], kernel_shape=[1, 1]),
        n("Split", ["raw", "score_offsets"], ["logit", "offsets"], axis=1),
        n("Sigmoid", ["logit"], ["score"]),
        n("Concat", ["score", "offsets"], ["heatmap"], axis=1),
    ]
    constants = {
        "w_gates": h_parts["gates"],
        "w_candidate": h_parts["candidate"],
        "w_head": h_parts["head"],
        "w_out": h_parts["out"],
        "b_out": h_parts["out_bias"],
        "one": np.ones(1, np.float32),
        "halves": np.array([hidden, hidden], np.int64),
        "score_offsets": np.array([1, 2], np.int64),
    }
    initializers = [
        numpy_helper.from_array(np.ascontiguousarray(v, v.dtype if v.dtype == np.int64 else np.float32), k)
        for k, v in constants.items()
    ]

    def value(name: str, channels: int):
        return helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, channels, "rows", "cols"])

    inputs = [value("h", hidden), value("gx", 2 * hidden), value("cx", hidden), value("hf", hidden)]
    outputs = [value("heatmap", 3), value("next_state", hidden)]
    graph = helper.make_graph(nodes, "recurrence", inputs, outputs, initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    return session(model.SerializeToString(), threads)


class SplitRecurrent:
    """The recurrent network split (module docstring), one window at a time.

    Parameters
    ----------
    model : model_file.ModelFile
        A recurrent network of the shipped architecture.
    rows, cols : int
        The cell grid (the folded input's).
    threads : int
        onnxruntime's threads.
    """

    def __init__(self, model, rows: int, cols: int, threads: int = 1) -> None:
        layers, h_parts = split_layers(model)
        self.rows, self.cols = rows, cols
        self.hidden = h_parts["candidate"].shape[0]
        self._f_parts = SparseStack(layers, rows, cols, None, threads)
        self._session = _recurrence(h_parts, threads)

    def start(self) -> np.ndarray:
        """The state a sequence starts from (zeros), [1, hidden, rows, cols]."""
        return np.zeros((1, self.hidden, self.rows, self.cols), np.float32)

    def step(self, flat: np.ndarray, values: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One window: (its output maps [1, 3, rows, cols], the next state), from its input's
        non-zero entries (as `sparse.SparseStack.maps`') and the state."""
        parts = self._f_parts.maps(flat, values)[None]
        k = self.hidden
        feed = {"h": state, "gx": parts[:, : 2 * k], "cx": parts[:, 2 * k : 3 * k], "hf": parts[:, 3 * k :]}
        heatmap, state = self._session.run(None, feed)
        return heatmap, state
