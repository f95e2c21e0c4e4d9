"""No command writes over one of its inputs.

Every command is run with each of its outputs pointed at each of its inputs — by the same name, by
a symbolic link and by a hard link (with an extension the output accepts), and at a file inside
an input DICOM or TIFF folder — and must refuse in one line with exit 2, leaving every file in the
folder byte-for-byte as it was.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from cli_cases import assert_one_line_error, snapshot

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _ao(w, out):
    return ["ao", w / "vol.nrrd", "--tf", w / "tf.json", "-o", out, "--rays", "4", "--no-progress"]


def _predict(w, out):
    return [
        "predict",
        w / "vol.nrrd",
        "--tf",
        w / "tf.json",
        "--model",
        w / "model",
        "-o",
        out,
        "--precision",
        "float32",
    ]


def _compare_figure(w, out):
    return [
        "compare",
        w / "vol.nrrd",
        "--tf",
        w / "tf.json",
        "--model",
        w / "model",
        "-o",
        out,
        "--size",
        "16",
        "16",
        "--json",
    ]


def _compare_table(w, out):
    return _compare_figure(w, w / "fig.png") + ["--table", out]


def _render(w, out):
    return [
        "render",
        w / "vol.nrrd",
        "--tf",
        w / "tf.json",
        "--ao",
        w / "ao.nrrd",
        "-o",
        out,
        "--size",
        "8",
        "8",
    ]


def _render_dvao(w, out):
    return ["render", w / "vol.nrrd", "--tf", w / "tf.json", "--ao-method", "dvao"] + [
        "--model",
        w / "model",
        "-o",
        out,
        "--size",
        "8",
        "8",
    ]


def _tf_random(w, out):
    return ["tf", "random", w / "vol.nrrd", "--seed", "1", "-o", out]


def _tf_convert(w, out):
    return ["tf", "convert", w / "tf.json", out]


def _tf_show(w, out):
    return ["tf", "show", w / "tf.json", "--volume", w / "vol.nrrd", "-o", out]


def _bake(w, out):
    return ["bake", w / "vol.nrrd", "--tf", w / "tf.json", "--ao", w / "ao.nrrd", "-o", out]


MODEL = ["model/model.safetensors", "model/config.json"]

# command → (argv builder, inputs it reads, an extension its output accepts)
COMMANDS = {
    "ao": (_ao, ["vol.nrrd", "tf.json"], ".nrrd"),
    "predict": (_predict, ["vol.nrrd", "tf.json", *MODEL], ".nii.gz"),
    "compare -o": (_compare_figure, ["vol.nrrd", "tf.json", *MODEL], ".png"),
    "compare --table": (_compare_table, ["vol.nrrd", "tf.json", *MODEL], ".json"),
    "render": (_render, ["vol.nrrd", "tf.json", "ao.nrrd"], ".png"),
    "render dvao": (_render_dvao, ["vol.nrrd", "tf.json", *MODEL], ".png"),
    "tf random": (_tf_random, ["vol.nrrd"], ".json"),
    "tf convert": (_tf_convert, ["tf.json"], ".json"),
    "tf show": (_tf_show, ["vol.nrrd", "tf.json"], ".png"),
    "bake": (_bake, ["vol.nrrd", "tf.json", "ao.nrrd"], ".nrrd"),
    "bake .vti": (_bake, ["vol.nrrd", "tf.json", "ao.nrrd"], ".vti"),
    "bake .nii.gz": (_bake, ["vol.nrrd", "tf.json", "ao.nrrd"], ".nii.gz"),
}

CASES = [
    (command, target, how)
    for command, (_, inputs, _) in COMMANDS.items()
    for target in inputs
    for how in ("same name", "symlink", "hard link")
]


@pytest.mark.parametrize(("command", "target", "how"), CASES)
def test_an_output_pointed_at_an_input_is_refused_and_the_input_is_unchanged(
    work, dvao, command, target, how
):
    build, _, ext = COMMANDS[command]
    if how == "same name":
        out = work / target
    else:
        out = work / f"link{ext}"
        (os.symlink if how == "symlink" else os.link)(work / target, out)
    before = snapshot(work)
    rc, _, err = dvao(*build(work, out))
    assert_one_line_error(rc, err)
    assert snapshot(work) == before


@pytest.mark.parametrize("folder", ["tiff", "dicom"])
@pytest.mark.parametrize("command", ["ao", "render", "tf show"])
def test_no_output_lands_inside_an_input_series_folder(work, dvao, folder, command):
    build, _, ext = COMMANDS[command]
    args = [str(a) for a in build(work, work / folder / f"new{ext}")]
    args = [str(work / folder) if a == str(work / "vol.nrrd") else a for a in args]
    if command == "render":
        args[args.index("--ao") : args.index("--ao") + 2] = []  # the AO file has another grid
    before = snapshot(work)
    rc, _, err = dvao(*args)
    assert_one_line_error(rc, err, "would overwrite the input", folder)
    assert snapshot(work) == before
    # a DICOM file given by name stands for its series: its folder's files are protected too
    if folder == "dicom":
        args = [str(work / "dicom" / "IM0000") if a == str(work / "dicom") else a for a in args]
        link = work / f"link{ext}"
        link.symlink_to(work / "dicom" / "IM0001")
        args[args.index(str(work / "dicom" / f"new{ext}"))] = str(link)
        before = snapshot(work)
        rc, _, err = dvao(*args)
        assert_one_line_error(rc, err, "would overwrite the input")
        assert snapshot(work) == before


def test_the_npz_key_form_protects_the_archive(work, dvao):
    import numpy as np

    np.savez(work / "v.npz", ct=np.load(work / "vol.npy"))
    link = work / "link.npz"
    link.symlink_to(work / "v.npz")
    before = snapshot(work)
    rc, _, err = dvao(*_ao(work, link)[:1], f"{work / 'v.npz'}:ct", *_ao(work, link)[2:])
    assert_one_line_error(rc, err, "would overwrite the input")
    assert snapshot(work) == before


def test_a_detached_headers_data_file_is_protected(work, dvao):
    from cli_cases import sphere

    from dvao.volume import Volume
    from dvao.volume.io import write_volume

    write_volume(Volume(sphere()), work / "h.nhdr")
    data_file = next(p for p in work.iterdir() if p.name.startswith("h.raw"))
    link = work / "link.nrrd"
    link.symlink_to(data_file)
    before = snapshot(work)
    args = [str(a) for a in _ao(work, link)]
    args[1] = str(work / "h.nhdr")
    rc, _, err = dvao(*args)
    assert_one_line_error(rc, err, "would overwrite the input")
    assert snapshot(work) == before


# -- the OUT.json record -------------------------------------------------------------------


@pytest.mark.parametrize("command", ["ao", "predict"])
def test_the_record_beside_the_output_never_replaces_an_input_tf(work, dvao, command):
    (work / "out.nrrd.json").write_bytes((work / "tf.json").read_bytes())
    build, _, _ = COMMANDS[command]
    args = [str(a) for a in build(work, work / "out.nrrd")]
    args[args.index("--tf") + 1] = str(work / "out.nrrd.json")
    before = snapshot(work)
    rc, _, err = dvao(*args)
    assert_one_line_error(rc, err, "out.nrrd.json", "would overwrite the input")
    assert snapshot(work) == before
    assert not (work / "out.nrrd").exists()


def test_two_outputs_on_one_file_are_refused(work, dvao):
    rc, _, err = dvao(*_compare_figure(work, work / "fig.png"), "--table", work / "fig.png")
    assert_one_line_error(rc, err, "same file")
    assert not (work / "fig.png").exists()


def test_other_existing_files_are_still_replaced(work, dvao):
    (work / "old.nrrd").write_bytes(b"not a volume, replace me")
    (work / "old.nrrd.json").write_text("{}")
    rc, _, err = dvao(*_ao(work, work / "old.nrrd"))
    assert rc == 0, err
    from dvao.volume.io import read_volume

    assert read_volume(work / "old.nrrd").shape == (16, 16, 16)
    assert '"method": "mc-4"' in (work / "old.nrrd.json").read_text()


# -- every output is checked before any work --------------------------------------

AO_LIKE = ["ao", "predict", "compare -o", "render"]


@pytest.mark.parametrize("command", AO_LIKE)
def test_the_output_format_is_checked_before_the_volume_is_read(work, dvao, command):
    build, _, _ = COMMANDS[command]
    args = [str(a) for a in build(work, work / "out.tif")]
    args[1] = str(work / "missing.nrrd")  # were the volume read first, this would be the error
    rc, _, err = dvao(*args)
    assert_one_line_error(rc, err, "out.tif")
    assert "missing.nrrd" not in err


@pytest.mark.parametrize("command", AO_LIKE)
def test_an_output_under_a_file_is_refused_before_any_work(work, dvao, command):
    build, _, ext = COMMANDS[command]
    args = [str(a) for a in build(work, work / "vol.npy" / f"out{ext}")]
    args[1] = str(work / "missing.nrrd")
    rc, _, err = dvao(*args)
    assert_one_line_error(rc, err, "is a file, not a folder")


@pytest.mark.parametrize("command", AO_LIKE)
def test_an_output_that_is_a_folder_is_refused(work, dvao, command):
    build, _, ext = COMMANDS[command]
    (work / f"out{ext}").mkdir()
    rc, _, err = dvao(*build(work, work / f"out{ext}"))
    assert_one_line_error(rc, err, "is a folder")


@pytest.mark.parametrize("command", ["ao", "predict"])
def test_a_record_path_that_is_a_folder_is_refused_before_the_volume_is_written(
    work, dvao, command
):
    (work / "out.nrrd.json").mkdir()
    build, _, _ = COMMANDS[command]
    rc, _, err = dvao(*build(work, work / "out.nrrd"))
    assert_one_line_error(rc, err, "out.nrrd.json", "is a folder")
    assert not (work / "out.nrrd").exists()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
@pytest.mark.parametrize("command", AO_LIKE)
def test_an_unwritable_folder_is_refused_before_any_work(work, dvao, command):
    # /proc refuses new files even to root, for whom a chmod'ed folder would still be writable
    build, _, ext = COMMANDS[command]
    args = [str(a) for a in build(work, Path("/proc") / f"dvao-out{ext}")]
    args[1] = str(work / "missing.nrrd")
    rc, _, err = dvao(*args)
    assert_one_line_error(rc, err, "cannot write in /proc")


@pytest.mark.parametrize("command", ["tf random", "tf show"])
def test_tf_outputs_are_checked_before_the_volume_is_read(work, dvao, command):
    build, _, _ = COMMANDS[command]
    args = [str(a) for a in build(work, work / "out.txt")]
    args = [str(work / "missing.nrrd") if a == str(work / "vol.nrrd") else a for a in args]
    rc, _, err = dvao(*args)
    assert_one_line_error(rc, err, "out.txt")
    assert "missing.nrrd" not in err


def test_demo_checks_its_output_folder_before_any_work(work, dvao):
    rc, _, err = dvao("demo", "--out", work / "vol.npy")
    assert_one_line_error(rc, err, "is a file")
