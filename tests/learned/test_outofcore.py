"""AO into OME-Zarr slab by slab and brick by brick (:mod:`dvao.outofcore`): the values of the
whole-volume computation, a kill anywhere resumed to the same result, and a changed run started
afresh."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from dvao import atomic as atomic_module
from dvao.cli.main import main
from dvao.errors import DvaoError
from dvao.infer import ambient_occlusion, parse_method
from dvao.outofcore import ambient_occlusion_to_zarr, resume_folder
from dvao.tf import TransferFunction
from dvao.volume import Volume, normalize, read_volume, write_volume
from dvao.volume.zarr_store import open_chunked
from fault_injection import KillAtCommit, Killed

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TF = TransferFunction([(0.0, 0.0), (0.55, 0.0), (0.75, 0.6), (1.0, 0.9)], [])


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    """A 160 × 64 × 64 int16 scan as a zarr store, its chunked and its in-memory view."""
    path = tmp_path_factory.mktemp("scan") / "scan.zarr"
    return _store(path, (160, 64, 64), spacing=(1.2, 1.0, 1.0), origin=(4, 5, 6))


def _store(path, shape, **geometry):
    """An int16 test scan of ``shape`` (smooth waves and a slow ramp along z) written at ``path``."""
    z, y, x = np.mgrid[tuple(slice(n) for n in shape)].astype(np.float32)
    data = (np.sin(z / 7.0) * np.cos(y / 5.0) * np.sin(x / 6.0) + 0.002 * z) * 1000
    write_volume(Volume(data.astype(np.int16), **geometry), path)
    return path


def _chunked(path):
    source = open_chunked(path)
    low, high = source.value_range()
    source.meta["normalization"] = {"rule": "minmax", "low": low, "high": high}
    return source


@pytest.fixture(scope="module")
def in_memory(scan, one_torch_thread_for_module):
    """The in-memory results, with one torch thread as the tests (float32 sums depend on it)."""
    volume = normalize(read_volume(scan))
    return {
        "whole": ambient_occlusion(volume, TF, "dvao", brick=256).ao,
        "bricks": ambient_occlusion(volume, TF, "dvao", brick=80).ao,
        "mc-8": ambient_occlusion(volume, TF, "mc-8").ao,
    }


def test_the_learned_ao_in_slabs_and_bricks_is_the_whole_volumes(scan, in_memory, tmp_path):
    out = tmp_path / "ao.zarr"
    record = ambient_occlusion_to_zarr(
        _chunked(scan), TF, parse_method("dvao"), out, brick=80, slab=24
    )
    ao = read_volume(out)
    assert in_memory["whole"].min() < 0.9  # the TF occludes: the network's correction works
    # the same bricks: the same sums, up to the last bit of float32 convolutions, which oneDNN
    # may order differently between calls in one process
    np.testing.assert_allclose(ao.data, in_memory["bricks"], rtol=0, atol=1e-6)
    assert np.abs(ao.data - in_memory["whole"]).max() <= 1e-3  # no seams against one piece
    assert ao.spacing == (1.2, 1.0, 1.0) and ao.origin == (4.0, 5.0, 6.0)
    assert record["slab"] == 24 and record["resumed_parts"] == 0
    assert json.loads((tmp_path / "ao.zarr.json").read_text())["method"] == "dvao"
    assert not resume_folder(out).exists()
    chunks = open_chunked(out).array.chunks
    assert chunks[0] < 160  # written brick by brick: chunks are the bricks' cores


def test_monte_carlo_in_slabs_is_the_whole_volumes(scan, in_memory, tmp_path):
    ambient_occlusion_to_zarr(_chunked(scan), TF, parse_method("mc-8"), tmp_path / "a.zarr",
                              slab=16)  # fmt: skip
    np.testing.assert_array_equal(read_volume(tmp_path / "a.zarr").data, in_memory["mc-8"])


@pytest.mark.parametrize("n", [2, 5, 9])
def test_a_kill_resumes_to_the_same_volume(scan, in_memory, tmp_path, monkeypatch, n):
    """Killed before the n-th file commit (journal entries, then the output), the same call
    again does only the rest and gives the uninterrupted result."""
    out = tmp_path / "ao.zarr"
    monkeypatch.setattr(atomic_module, "os", KillAtCommit(n))
    with pytest.raises(Killed):
        ambient_occlusion_to_zarr(_chunked(scan), TF, parse_method("dvao"), out, brick=80,
                                  slab=24)  # fmt: skip
    monkeypatch.setattr(atomic_module, "os", os)
    assert not out.exists() and resume_folder(out).is_dir()
    record = ambient_occlusion_to_zarr(_chunked(scan), TF, parse_method("dvao"), out, brick=80,
                                       slab=24)  # fmt: skip
    assert record["resumed_parts"] == n - 2  # the journal's first write is its empty start
    np.testing.assert_allclose(read_volume(out).data, in_memory["bricks"], rtol=0, atol=1e-6)


def test_a_changed_run_starts_afresh(scan, tmp_path, monkeypatch):
    out = tmp_path / "ao.zarr"
    monkeypatch.setattr(atomic_module, "os", KillAtCommit(4))
    with pytest.raises(Killed):
        ambient_occlusion_to_zarr(_chunked(scan), TF, parse_method("mc-8"), out, slab=16)
    monkeypatch.setattr(atomic_module, "os", os)
    other = TransferFunction([(0.0, 0.0), (0.5, 0.0), (0.8, 0.9), (1.0, 0.9)], [])
    record = ambient_occlusion_to_zarr(_chunked(scan), other, parse_method("mc-8"), out, slab=16)
    assert record["resumed_parts"] == 0


def test_the_command_writes_zarr_in_slabs_and_other_methods_whole(scan, in_memory, tmp_path,
                                                                  capsys):  # fmt: skip
    base = ["ao", str(scan), "--tf", "ramp", "--no-progress"]
    assert main([*base, "--method", "mc-8", "-o", str(tmp_path / "mc.zarr")]) == 0
    assert main([*base, "--method", "mc-8", "-o", str(tmp_path / "mc.nrrd")]) == 0
    np.testing.assert_array_equal(read_volume(tmp_path / "mc.zarr").data,
                                  read_volume(tmp_path / "mc.nrrd").data)  # fmt: skip
    assert json.loads((tmp_path / "mc.zarr.json").read_text())["slab"] == 160
    assert main([*base, "--method", "lao-16", "-o", str(tmp_path / "lao.zarr")]) == 0
    assert read_volume(tmp_path / "lao.zarr").shape == (160, 64, 64)
    capsys.readouterr()
    rc = main([*base, "--method", "mc-8+filter", "-o", str(scan)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "input" in err[0], err


def test_a_zarr_output_replaces_a_zarr_store_but_no_other_folder(scan, tmp_path, capsys):
    base = ["ao", str(scan), "--tf", "ramp", "--no-progress", "--method", "mc-4", "-o"]
    assert main([*base, str(tmp_path / "a.zarr")]) == 0
    assert main([*base, str(tmp_path / "a.zarr")]) == 0  # a rerun replaces its own output
    (tmp_path / "mine.zarr").mkdir()
    (tmp_path / "mine.zarr" / "notes.txt").write_text("keep me")
    (tmp_path / "f.zarr").write_text("a file")
    capsys.readouterr()
    for name, words in (("mine.zarr", "not a zarr store"), ("f.zarr", "a file is in its place")):
        assert main([*base, str(tmp_path / name)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
    assert (tmp_path / "mine.zarr" / "notes.txt").read_text() == "keep me"


def test_the_command_killed_resumes_when_run_again(scan, in_memory, tmp_path, monkeypatch, capsys):
    """``dvao ao … -o AO.zarr`` killed mid-run, then the same command: it continues from the
    journal (its work folder is not refused as an output in the way)."""
    out = tmp_path / "ao.zarr"
    argv = ["ao", str(scan), "--tf", "ramp", "--method", "dvao", "--brick", "80", "-o", str(out)]
    argv += ["--json"]  # one hint slab, then three bricks: killed before the second brick
    monkeypatch.setattr(atomic_module, "os", KillAtCommit(4))
    with pytest.raises(Killed):
        main(argv)
    monkeypatch.setattr(atomic_module, "os", os)
    assert resume_folder(out).is_dir() and not out.exists()
    capsys.readouterr()
    assert main(argv) == 0, capsys.readouterr().err
    record = json.loads(capsys.readouterr().out)
    assert record["resumed_parts"] == 2  # the hint's slab and the first brick
    ref = [a if a != str(out) else str(tmp_path / "ref.nrrd") for a in argv]
    assert main(ref) == 0
    np.testing.assert_allclose(
        read_volume(out).data, read_volume(tmp_path / "ref.nrrd").data, rtol=0, atol=1e-6
    )


def test_a_half_made_image_is_made_afresh_on_resume(scan, in_memory, tmp_path, monkeypatch):
    """An output image without its attributes (written last: its creation was killed) is made
    afresh on the resume, and the parts the journal had in it are done again."""
    out = tmp_path / "ao.zarr"
    monkeypatch.setattr(atomic_module, "os", KillAtCommit(5))  # three slabs done
    with pytest.raises(Killed):
        ambient_occlusion_to_zarr(_chunked(scan), TF, parse_method("mc-8"), out, slab=16)
    monkeypatch.setattr(atomic_module, "os", os)
    (resume_folder(out) / "image" / ".zattrs").unlink()
    record = ambient_occlusion_to_zarr(_chunked(scan), TF, parse_method("mc-8"), out, slab=16)
    assert record["resumed_parts"] == 0  # the slabs were in the image made afresh
    np.testing.assert_array_equal(read_volume(out).data, in_memory["mc-8"])


@pytest.fixture(scope="module")
def tall(tmp_path_factory):
    """A 320 × 40 × 32 int16 scan as a zarr store: on the grid twice as coarse, deep enough for
    bricks of 32³ to split it along z (the network's halo is 31 voxels)."""
    return _store(
        tmp_path_factory.mktemp("tall") / "tall.zarr", (320, 40, 32), spacing=(1.2, 1.0, 1.0)
    )


@pytest.fixture(scope="module")
def coarse_in_memory(tall, one_torch_thread_for_module):
    """The in-memory AO on the grid twice as coarse (``coarsen=2``), one torch thread."""
    volume = normalize(read_volume(tall))
    return {
        m: ambient_occlusion(volume, TF, m, brick=32, coarsen=2).ao
        for m in ("dvao", "dvao:denoiser-large", "mc-8")
    }


@pytest.mark.parametrize("method", ["dvao", "dvao:denoiser-large", "mc-8"])
def test_the_ao_on_a_coarser_grid_into_zarr_is_the_in_memory_one(tall, coarse_in_memory,
                                                                 tmp_path, method):  # fmt: skip
    """``coarsen=2`` into ``.zarr``: the coarse grid's bricks (or slabs) in the work folder, then
    read back slice by slice; the in-memory values (Monte Carlo bit for bit)."""
    out = tmp_path / "ao.zarr"
    record = ambient_occlusion_to_zarr(
        _chunked(tall), TF, parse_method(method), out, brick=32, coarsen=2
    )
    ao = read_volume(out).data
    ref = coarse_in_memory[method]
    assert ref.min() < 0.9 and record["coarsen"] == 2
    if method == "mc-8":
        np.testing.assert_array_equal(ao, ref)
    else:
        np.testing.assert_allclose(ao, ref, rtol=0, atol=1e-6)
    assert open_chunked(out).array.chunks[0] == 16  # the read-back's parts are whole chunks
    assert not resume_folder(out).exists()


@pytest.mark.parametrize(("method", "n", "done"), [("dvao", 3, 1), ("dvao", 9, 7), ("mc-8", 6, 4)])
def test_a_kill_on_a_coarser_grid_resumes_to_the_same_volume(tall, coarse_in_memory, tmp_path,
                                                             monkeypatch, method, n, done):  # fmt: skip
    """Killed during the coarse grid's bricks (n = 3) or its read-back (n = 9, mc: 6), the same
    call again does only the rest and gives the uninterrupted result."""
    out = tmp_path / "ao.zarr"
    call = (_chunked(tall), TF, parse_method(method), out)
    monkeypatch.setattr(atomic_module, "os", KillAtCommit(n))
    with pytest.raises(Killed):
        ambient_occlusion_to_zarr(*call, brick=32, coarsen=2)
    monkeypatch.setattr(atomic_module, "os", os)
    record = ambient_occlusion_to_zarr(*call, brick=32, coarsen=2)
    assert record["resumed_parts"] == done == n - 2
    np.testing.assert_allclose(read_volume(out).data, coarse_in_memory[method], rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    ("value", "words"), [(np.nan, "1 non-finite"), (1.5, "0…1.5"), (0.5, None)]
)
def test_the_output_is_read_back_before_it_counts_as_written(tmp_path, monkeypatch, value, words):
    """The check reads every slice back (here in parts of 16 slices): one bad voxel anywhere
    refuses the output."""
    import zarr

    from dvao import outofcore

    monkeypatch.setattr(outofcore, "CHECK_BYTES", 16 * 8 * 8 * 4)
    out = zarr.create_array(str(tmp_path / "a"), shape=(40, 8, 8), chunks=(8, 8, 8),
                            dtype="float32", zarr_format=2)  # fmt: skip
    out[:] = np.linspace(0, 1, 40 * 64, dtype=np.float32).reshape(40, 8, 8)
    out[37, 3, 5] = value
    if words is None:
        outofcore._check_output(out, tmp_path / "ao.zarr")
        return
    with pytest.raises(DvaoError, match=words):
        outofcore._check_output(out, tmp_path / "ao.zarr")
