"""The denoiser as an ONNX graph (``dvao.nn.onnx``): the export, the shipped ``model.onnx``
against its weights, and ``--runtime onnxruntime`` through the front door, each against
PyTorch on a real item."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import dvao
from dvao.errors import DvaoError
from dvao.infer import Denoiser, ambient_occlusion, resolve_model
from dvao.nn.onnx import ONNX_FILE, OnnxNetwork, onnx_metadata
from dvao.tf import preset


@pytest.fixture
def dvao_cli(capsys):
    """``dvao ARGS`` in-process → ``(exit status, stdout, stderr)``."""
    from dvao.cli.main import main

    def run(*args):
        rc = main([str(a) for a in args])
        captured = capsys.readouterr()
        return rc, captured.out, captured.err

    return run


@pytest.fixture(scope="module")
def item():
    """The built-in CT sample (bone) with the ct-bone preset: a real item."""
    volume = dvao.load_volume(dvao.samples.SAMPLE_VOLUME)
    return volume, dvao.read_tf("ct-bone", volume)


def test_the_shipped_graph_matches_its_weights_on_a_real_item(item):
    volume, tf = item
    graph = Path(resolve_model("default")) / ONNX_FILE
    meta = onnx_metadata(graph)
    assert meta["dvao.kind"] == "denoiser" and meta["dvao.multiple"] == "8"
    torch_net = Denoiser("default")
    from dvao.tf import lookup

    opacity = lookup(tf.lookup_table(), volume.data[:40, :48, :56])
    hint = np.clip(1 - 2 * opacity, 0, 1).astype(np.float32)
    onnx_out = OnnxNetwork(graph)(opacity, hint)
    torch_out = torch_net.network(opacity, hint)
    assert onnx_out.shape == (40, 48, 56)
    assert np.abs(onnx_out - torch_out).max() <= 1e-4
    # a box that is not a multiple of 8: padded by the caller as PyTorch pads
    odd = OnnxNetwork(graph)(opacity[:37, :45, :51], hint[:37, :45, :51])
    np.testing.assert_allclose(
        odd, torch_net.network(opacity[:37, :45, :51], hint[:37, :45, :51]), atol=1e-4
    )


def test_onnxruntime_through_the_front_door_equals_pytorch(item):
    volume, tf = item
    a = ambient_occlusion(volume, tf, "dvao", runtime="onnxruntime")
    b = ambient_occlusion(volume, tf, "dvao")
    assert a.record["runtime"] == "onnxruntime" and b.record["runtime"] == "torch"
    assert np.abs(a.ao - b.ao).max() <= 1e-4
    with pytest.raises(DvaoError, match="runs learned methods"):
        ambient_occlusion(volume, tf, "mc-4", runtime="onnxruntime")
    with pytest.raises(DvaoError, match="float32"):
        Denoiser("default", precision="bf16", runtime="onnxruntime")


def test_export_writes_a_checked_graph_and_a_stale_one_is_refused(tmp_path, dvao_cli):
    folder = tmp_path / "model"
    shutil.copytree(resolve_model("default"), folder)
    (folder / ONNX_FILE).unlink()
    with pytest.raises(DvaoError, match=f"no {ONNX_FILE}"):
        Denoiser(str(folder), runtime="onnxruntime")
    rc, out, err = dvao_cli("model", "export", folder, "--onnx", folder / ONNX_FILE)
    assert rc == 0, err
    assert "max |diff| against PyTorch" in out
    volume = dvao.load_volume(dvao.samples.SAMPLE_VOLUME)
    from dvao.volume import Volume
    from dvao.volume.resample import resize_trilinear
    from dvao.volume.volume import normalize

    small = normalize(Volume(resize_trilinear(volume.data, (40, 40, 40))))
    tf = preset("ramp")
    a = ambient_occlusion(small, tf, f"dvao:{folder}", runtime="onnxruntime").ao
    b = ambient_occlusion(small, tf, f"dvao:{folder}").ao
    assert np.abs(a - b).max() <= 1e-4
    # other weights: the graph no longer matches and is refused
    weights = folder / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 1
    weights.write_bytes(bytes(data))
    with pytest.raises(DvaoError, match="other weights"):
        Denoiser(str(folder), runtime="onnxruntime")
    rc, _, err = dvao_cli("model", "export", folder, "--onnx", tmp_path / "graph.txt")
    assert rc != 0 and ".onnx" in err and len(err.strip().splitlines()) == 1


def test_the_papers_network_exports_and_matches_pytorch_on_a_real_item(tmp_path, item, dvao_cli):
    """The paper's deeper network (instance normalisation at every level) drifts further in
    float32 than the denoiser: max 2.3e-4, mean 2.2e-5 on this item (4.9e-6 on the export's
    random check)."""
    import onnxruntime as ort
    import torch

    from dvao.models.folder import load_model
    from dvao.tf import classify
    from dvao.volume.resample import resize_trilinear

    rc, out, err = dvao_cli("model", "export", "paper", "--onnx", tmp_path / "paper.onnx")
    assert rc == 0, err
    meta = onnx_metadata(tmp_path / "paper.onnx")
    assert meta["dvao.kind"] == "paper" and meta["dvao.injection"] == "preclassified"
    n = int(meta["dvao.size"])
    volume, tf = item
    opacity = classify(resize_trilinear(volume.data, (n, n, n)), tf)[None, None]
    session = ort.InferenceSession(str(tmp_path / "paper.onnx"), providers=["CPUExecutionProvider"])
    got = session.run(["ao"], {"opacity": opacity.astype(np.float32)})[0]
    model = load_model(resolve_model("paper"))[0]
    with torch.inference_mode():
        ref = model(opacity=torch.from_numpy(opacity.astype(np.float32))).numpy()
    assert got.shape == (1, 1, n, n, n) and np.abs(got - ref).max() <= 1e-3
    assert np.abs(got - ref).mean() <= 1e-4  # 2.2e-5 measured
