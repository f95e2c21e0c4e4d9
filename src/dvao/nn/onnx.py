"""The learned models' networks as ONNX graphs, for runtimes other than PyTorch (onnxruntime on
the CPU, onnxruntime-web, TensorRT), and onnxruntime as an inference runtime of the denoiser.
(The paper's preclassified network: :func:`export_paper_network`.)

*The graph.* ``torch.onnx.export`` (the ``torch.export`` path, opset :data:`OPSET`) of
:class:`dvao.nn.denoiser.AODenoiser`: inputs ``opacity`` and ``hint``, outputs ``ao``, each
``[1, 1, Z, Y, X]`` float32 with **dynamic spatial axes that are multiples of the network's**
``multiple`` (8 for the shipped model; the graph's input shape says ``8*z``): the network pads
other shapes itself in PyTorch, and the graph leaves that padding to its caller
(:class:`OnnxNetwork` pads by edge replication and crops, as PyTorch does). The graph holds
``Conv``, ``ConvTranspose``, ``Erf`` (GELU) and elementwise operators; onnxruntime-web's WebGPU
backend refuses ``ConvTranspose`` in 3-D (its WASM backend runs it).

*Metadata* (``metadata_props``): ``dvao.kind`` (``denoiser``), ``dvao.multiple``,
``dvao.hint_rays``, ``dvao.hint_step``, ``dvao.hint_coarsen`` and ``dvao.weights_sha256``, the SHA-256 of the
``model.safetensors`` it was exported from, so that a graph that no longer matches its weights
is refused (:func:`check_onnx_matches`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dvao.atomic import file_sha256
from dvao.errors import DvaoError

OPSET = 18
"""ONNX opset of the exported graph."""
RUNTIMES = ("torch", "onnxruntime")
"""Where a learned model's network runs: PyTorch, or onnxruntime on its exported graph."""
RUNTIME_HELP = (
    "torch (default) or onnxruntime (float32 on the CPU; needs the model's model.onnx, made by "
    "`dvao model export MODEL --onnx MODEL/model.onnx`)"
)
ONNX_FILE = "model.onnx"
"""The exported graph's name inside a model folder."""
EXPORT_TOLERANCE = 1e-4
"""Largest |Δ| between the graph under onnxruntime and PyTorch that an export accepts."""


def parse_runtime(name: str) -> str:
    """``name`` if it is one of :data:`RUNTIMES` (the one check of that vocabulary)."""
    if name not in RUNTIMES:
        raise DvaoError(f"unknown runtime {name!r}; use {' or '.join(RUNTIMES)}")
    return name


def _onnx():
    try:
        import onnx
        import onnxruntime
    except ImportError:
        raise DvaoError("ONNX needs onnx and onnxruntime: pip install 'dvao[onnx]'") from None
    return onnx, onnxruntime


def _export(module, examples, names, dynamic, path, meta, boxes, reference) -> float:
    """Export ``module`` (``module(*inputs) -> ao``) through ``torch.export`` to ``path``,
    atomically; before the rename the graph is checked (``onnx.checker``) and run by onnxruntime
    on random inputs of each shape in ``boxes`` against ``reference(*inputs)``. Returns the
    largest |Δ|, which must be at most :data:`EXPORT_TOLERANCE`."""
    import logging
    import warnings

    from dvao.atomic import atomic_path

    onnx, ort = _onnx()
    error = [0.0]

    def verify(tmp: Path) -> None:
        onnx.checker.check_model(onnx.load(str(tmp)))
        session = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
        rng = np.random.default_rng(0)
        for shape in boxes:
            inputs = [rng.random((1, 1, *shape), np.float32) ** 3 for _ in names]
            got = session.run(["ao"], dict(zip(names, inputs)))[0]
            error[0] = max(error[0], float(np.abs(got - reference(*inputs)).max()))
        if not error[0] <= EXPORT_TOLERANCE:
            raise DvaoError(
                f"the exported graph differs from PyTorch by {error[0]:.2e} "
                f"(> {EXPORT_TOLERANCE:g}); not written"
            )

    with atomic_path(path, verify=verify) as tmp:
        logging.getLogger("torch.onnx").setLevel(logging.ERROR)  # "torchvision is not installed"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the exporter's notes on axis names
            program = _torch_onnx_export(module, examples, names, dynamic)
        graph = program.model_proto
        for key, value in meta.items():
            entry = graph.metadata_props.add()
            entry.key, entry.value = key, str(value)
        onnx.save(graph, str(tmp))
    return error[0]


def _torch_onnx_export(module, examples, names, dynamic):
    import torch

    return torch.onnx.export(
        module,
        examples,
        dynamo=True,
        dynamic_shapes=dynamic,
        input_names=list(names),
        output_names=["ao"],
        opset_version=OPSET,
        verbose=False,
    )


def _torch_reference(module):
    import torch

    def run(*inputs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return module(*(torch.from_numpy(a) for a in inputs)).numpy()

    return run


def export_denoiser(model, path: str | os.PathLike, weights_sha256: str) -> float:
    """Write ``model`` (an eval-mode :class:`~dvao.nn.denoiser.AODenoiser`) as an ONNX graph at
    ``path`` (module docstring), checked against PyTorch on a ``2m × 3m × 4m`` and an ``m³`` box;
    returns the largest |Δ|."""
    import torch

    m = int(model.multiple)
    examples = tuple(torch.rand(1, 1, 2 * m, 3 * m, 4 * m) for _ in range(2))
    dims = [torch.export.Dim(n, min=1, max=4096 // m) for n in ("z", "y", "x")]
    axes = {2: m * dims[0], 3: m * dims[1], 4: m * dims[2]}
    meta = {
        "dvao.kind": "denoiser",
        "dvao.multiple": m,
        "dvao.hint_rays": model.config.hint_rays,
        "dvao.hint_step": model.config.hint_step,
        "dvao.hint_coarsen": model.config.hint_coarsen,
        "dvao.weights_sha256": weights_sha256,
    }
    boxes = ((2 * m, 3 * m, 4 * m), (m, m, m))
    return _export(
        model,
        examples,
        ("opacity", "hint"),
        {"opacity": axes, "hint": axes},
        path,
        meta,
        boxes,
        _torch_reference(model),
    )


def export_paper_network(model, path: str | os.PathLike, weights_sha256: str) -> float:
    """Write the paper's network (an eval-mode :class:`~dvao.nn.unet.DVAONet` with the
    *preclassified* strategy) as an ONNX graph: input ``opacity`` ``[1, 1, N, N, N]`` on its
    fixed grid ``N`` (``config.size``), output ``ao``; checked against PyTorch. Returns the
    largest |Δ|. The other strategies take a TF input the graph does not hold yet: refused."""
    import torch

    if model.inputs != ("opacity",):
        raise DvaoError(
            f"the ONNX export covers the preclassified strategy; this network takes "
            f"{', '.join(model.inputs)}"
        )

    class Graph(torch.nn.Module):  # the network without its input checks (data-dependent)
        def __init__(self, net) -> None:
            super().__init__()
            self.net = net

        def forward(self, opacity):
            return self.net._decode(self.net._encode(opacity), {})

    graph = Graph(model).eval()
    n = int(model.config.size)
    meta = {
        "dvao.kind": "paper",
        "dvao.size": n,
        "dvao.injection": model.config.injection,
        "dvao.weights_sha256": weights_sha256,
    }
    return _export(
        graph,
        (torch.rand(1, 1, n, n, n),),
        ("opacity",),
        None,
        path,
        meta,
        ((n, n, n),),
        _torch_reference(graph),
    )


def onnx_metadata(path: str | os.PathLike) -> dict[str, str]:
    """The ``dvao.*`` metadata of an exported graph."""
    onnx, _ = _onnx()
    try:
        graph = onnx.load(str(path), load_external_data=False)
    except Exception as exc:  # onnx raises DecodeError and others for a broken file
        raise DvaoError(
            f"{path}: not a readable ONNX file ({str(exc).splitlines()[0][:200]})"
        ) from None
    return {p.key: p.value for p in graph.metadata_props if p.key.startswith("dvao.")}


def check_onnx_matches(onnx_path: Path, weights: Path) -> None:
    """Refuse a graph exported from other weights than ``weights`` (a stale ``model.onnx``)."""
    meta = onnx_metadata(onnx_path)
    if meta.get("dvao.kind") != "denoiser":
        raise DvaoError(f"{onnx_path}: not an exported dvao denoiser")
    if meta.get("dvao.weights_sha256") != file_sha256(weights):
        raise DvaoError(
            f"{onnx_path} was exported from other weights than {weights.name}; export it again "
            f"(dvao model export {onnx_path.parent} --onnx {onnx_path})"
        )


class OnnxNetwork:
    """An exported denoiser under onnxruntime (CPU, float32): ``net(opacity, hint) -> ao`` on
    ``[Z, Y, X]`` arrays of any shape (padded to the graph's multiple by edge replication, as
    the network pads in PyTorch, and cropped back)."""

    def __init__(self, path: str | os.PathLike, threads: int | None = None) -> None:
        _, ort = _onnx()
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads or len(os.sched_getaffinity(0))
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(
                str(path), options, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime's own exception types
            raise DvaoError(
                f"{path}: onnxruntime cannot load it ({str(exc).splitlines()[0][:200]})"
            ) from None
        meta = self.session.get_modelmeta().custom_metadata_map
        self.multiple = int(meta.get("dvao.multiple", "1"))

    def __call__(self, opacity: np.ndarray, hint: np.ndarray) -> np.ndarray:
        shape = opacity.shape
        pad = [(0, (-n) % self.multiple) for n in shape]

        def prepared(a: np.ndarray) -> np.ndarray:
            a = np.asarray(a, np.float32)
            if any(p for _, p in pad):
                a = np.pad(a, pad, mode="edge")
            return np.ascontiguousarray(a)[None, None]

        out = self.session.run(["ao"], {"opacity": prepared(opacity), "hint": prepared(hint)})[0]
        return out[0, 0, : shape[0], : shape[1], : shape[2]]


__all__ = [
    "EXPORT_TOLERANCE",
    "ONNX_FILE",
    "OPSET",
    "RUNTIMES",
    "RUNTIME_HELP",
    "OnnxNetwork",
    "check_onnx_matches",
    "export_denoiser",
    "export_paper_network",
    "onnx_metadata",
    "parse_runtime",
]
