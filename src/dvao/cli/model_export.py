"""``dvao model export MODEL --onnx OUT.onnx``: a denoiser model as an ONNX graph
(:mod:`dvao.nn.onnx`), checked against PyTorch before it is written."""

from __future__ import annotations

import argparse


def register_export(actions: argparse._SubParsersAction) -> None:
    from dvao.nn.onnx import EXPORT_TOLERANCE, OPSET

    p = actions.add_parser(
        "export",
        help="export a learned model's network as an ONNX graph (onnxruntime, TensorRT, …)",
        description=f"Writes the denoiser's network (inputs opacity and hint, output ao, each "
        f"[1, 1, Z, Y, X] float32 with Z, Y, X multiples of the network's multiple), or the "
        f"paper's network with the preclassified strategy (input opacity on its fixed grid), "
        f"as ONNX opset {OPSET}, with the SHA-256 of its weights in its metadata. The graph is run by "
        f"onnxruntime against PyTorch before it is written (max |diff| <= {EXPORT_TOLERANCE:g}). "
        "Saved as MODEL/model.onnx it serves `dvao ao --runtime onnxruntime`.",
    )
    p.add_argument("model", metavar="MODEL", help="default, denoiser, a model folder or run")
    p.add_argument("--onnx", required=True, metavar="OUT", help="the .onnx file to write")
    p.set_defaults(func=run_export)


def run_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dvao.atomic import file_sha256
    from dvao.cli._common import check_outputs
    from dvao.errors import DvaoError
    from dvao.models import DENOISER, load, resolve_model
    from dvao.nn.onnx import export_denoiser, export_paper_network

    out = Path(args.onnx)
    if out.suffix.lower() != ".onnx":
        raise DvaoError(f"{out.name}: the ONNX graph is written as a .onnx file")
    path = Path(resolve_model(args.model))
    # the graph may go into the model's folder (MODEL/model.onnx); its weights and config not
    files = [path / "model.safetensors", path / "config.json"] if path.is_dir() else [path]
    check_outputs([out], [], models=files)
    loaded = load(path)
    if loaded.kind == DENOISER:
        error = export_denoiser(loaded.network, out, file_sha256(path / "model.safetensors"))
    else:
        weights = loaded.path if loaded.path.is_file() else path / "model.safetensors"
        error = export_paper_network(loaded.network.eval(), out, file_sha256(weights))
    print(f"wrote {out} (max |diff| against PyTorch {error:.1e})")
    return 0
