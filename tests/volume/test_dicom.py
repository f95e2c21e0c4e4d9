"""DICOM series written with pydicom: oblique slices in shuffled files, one file without a
file-meta header, per-slice rescale slope/intercept; checked against the analytic geometry."""

from __future__ import annotations

import numpy as np
import pydicom
import pytest
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid

from dvao.errors import DvaoError
from dvao.volume.io import read_volume

ROWS, COLS, NZ = 6, 7, 5
DY, DX, DZ = 0.8, 0.6, 2.5
ORIGIN = np.array([-100.0, 50.0, 20.0])
A = np.deg2rad(25.0)
ROW_DIR = np.array([np.cos(A), np.sin(A), 0.0])  # direction of increasing column index (x)
COL_DIR = np.array([0.0, 0.0, -1.0])  # direction of increasing row index (y)
NORMAL = np.cross(ROW_DIR, COL_DIR)


def _pixels(k: int) -> np.ndarray:
    j, i = np.meshgrid(np.arange(ROWS), np.arange(COLS), indexing="ij")
    return (i + 10 * j + 100 * k - 300).astype(np.int16)


def _slope_intercept(k: int) -> tuple[float, float]:
    return (2.0, -1024.0) if k == 3 else (1.0, -1000.0)


def _write_slice(
    path, k, series_uid, position, with_meta=True, rows=ROWS, cols=COLS, geometry=True
):
    ds = Dataset()
    ds.SOPClassUID = CTImageStorage
    ds.SOPInstanceUID = generate_uid()
    ds.StudyInstanceUID = "1.2.3.4"
    ds.SeriesInstanceUID = series_uid
    ds.Modality = "CT"
    ds.InstanceNumber = NZ - k  # deliberately not the spatial order
    if geometry:
        ds.ImagePositionPatient = [f"{v:.6f}" for v in position]
        ds.ImageOrientationPatient = [f"{v:.8f}" for v in (*ROW_DIR, *COL_DIR)]
    else:
        ds.SpacingBetweenSlices = 4.0
    ds.PixelSpacing = [DY, DX]
    ds.SliceThickness = DZ
    ds.Rows, ds.Columns = rows, cols
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
    slope, intercept = _slope_intercept(k)
    ds.RescaleSlope, ds.RescaleIntercept = slope, intercept
    pixels = _pixels(k) if (rows, cols) == (ROWS, COLS) else np.zeros((rows, cols), np.int16)
    ds.PixelData = pixels.tobytes()
    if with_meta:
        ds.file_meta = FileMetaDataset()
        ds.file_meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds.file_meta.MediaStorageSOPClassUID = ds.SOPClassUID
        ds.file_meta.MediaStorageSOPInstanceUID = ds.SOPInstanceUID
        ds.save_as(path, enforce_file_format=True)
    else:  # bare data set: no preamble, no file meta (as in the bonelab scans)
        ds.save_as(path, implicit_vr=True, little_endian=True)


def _series(folder, positions=None, rng=None, sizes=None):
    rng = rng or np.random.default_rng(7)
    uid = generate_uid()
    names = [f"IMG{n:03d}" for n in rng.permutation(NZ)]  # file order ≠ slice order
    for k in range(NZ):
        pos = ORIGIN + k * DZ * NORMAL if positions is None else positions[k]
        rows, cols = sizes[k] if sizes else (ROWS, COLS)
        _write_slice(folder / names[k], k, uid, pos, with_meta=(k != 2), rows=rows, cols=cols)
    return uid


def test_generated_series_round_trip(tmp_path):
    uid = _series(tmp_path)
    (tmp_path / "README.txt").write_text("not dicom")
    assert pydicom.dcmread(next(tmp_path.glob("IMG*")), force=True) is not None
    v = read_volume(tmp_path)
    expected = np.stack(
        [_pixels(k) * _slope_intercept(k)[0] + _slope_intercept(k)[1] for k in range(NZ)]
    ).astype(np.float32)
    np.testing.assert_array_equal(v.data, expected)
    np.testing.assert_allclose(v.spacing, (DZ, DY, DX), rtol=1e-6)
    np.testing.assert_allclose(v.origin, ORIGIN, atol=1e-5)
    np.testing.assert_allclose(
        np.reshape(v.direction, (3, 3)), np.stack([ROW_DIR, COL_DIR, NORMAL], axis=1), atol=1e-7
    )
    assert v.meta["modality"] == "CT"
    assert v.meta["dtype"] == "int16"
    assert v.meta["series_uid"] == uid
    assert v.meta["value_range"] == (float(expected.min()), float(expected.max()))
    assert v.meta["rescale"] == "per slice"


def test_voxel_centre_formula_matches_image_position(tmp_path):
    _series(tmp_path)
    v = read_volume(tmp_path)
    d = np.reshape(v.direction, (3, 3))
    dz, dy, dx = v.spacing
    for k in range(NZ):  # voxel [k, 0, 0] sits at slice k's ImagePositionPatient
        np.testing.assert_allclose(
            v.origin + d @ (np.array([0, 0, k]) * (dx, dy, dz)), ORIGIN + k * DZ * NORMAL, atol=1e-5
        )
    # voxel [0, j, i] moves along the row direction with i (columns) and the column one with j
    np.testing.assert_allclose(
        d @ (np.array([2, 3, 0]) * (dx, dy, dz)), 2 * DX * ROW_DIR + 3 * DY * COL_DIR, atol=1e-7
    )


def test_series_without_position_tags_sorts_by_instance_number(tmp_path):
    uid = generate_uid()
    for k in range(NZ):
        _write_slice(tmp_path / f"s{k}.dcm", k, uid, None, geometry=False)
    v = read_volume(tmp_path)
    # InstanceNumber = NZ - k, so the volume runs from the last written slice to the first
    expected = np.stack(
        [_pixels(k) * _slope_intercept(k)[0] + _slope_intercept(k)[1] for k in reversed(range(NZ))]
    )
    np.testing.assert_array_equal(v.data, expected)
    np.testing.assert_allclose(v.spacing, (4.0, DY, DX))
    assert v.origin == (0.0, 0.0, 0.0)


def test_missing_positions_are_said_in_one_warning_line(tmp_path, capsys):
    uid = generate_uid()
    for k in range(NZ):
        _write_slice(tmp_path / f"s{k}.dcm", k, uid, None, geometry=False)
    read_volume(tmp_path)
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("dvao: warning: ") and "no ImagePositionPatient" in line
    assert "InstanceNumber" in line and "identity direction" in line and "4 mm" in line


def test_partly_missing_positions_are_refused(tmp_path):
    uid = generate_uid()
    for k in range(NZ):
        pos = ORIGIN + k * DZ * NORMAL
        _write_slice(tmp_path / f"s{k}.dcm", k, uid, pos, geometry=(k != 1))
    with pytest.raises(DvaoError, match="1 of 5 slices lack ImagePositionPatient"):
        read_volume(tmp_path)


def test_two_series_in_one_folder_reads_the_larger(tmp_path):
    uid = _series(tmp_path)
    other = generate_uid()
    for k in range(2):
        _write_slice(tmp_path / f"scout{k}", k, other, ORIGIN + k * NORMAL)
    v = read_volume(tmp_path)
    assert v.meta["series_uid"] == uid and v.shape == (NZ, ROWS, COLS)
    assert v.meta["series_in_folder"] == 2
    assert read_volume(tmp_path / "scout0").meta["series_uid"] == other


def test_duplicate_positions_are_refused(tmp_path):
    positions = [ORIGIN + min(k, 3) * DZ * NORMAL for k in range(NZ)]
    _series(tmp_path, positions=positions)
    with pytest.raises(DvaoError, match="share one position"):
        read_volume(tmp_path)


def test_missing_slice_is_refused(tmp_path):
    positions = [ORIGIN + (k + (k >= 3)) * DZ * NORMAL for k in range(NZ)]
    _series(tmp_path, positions=positions)
    with pytest.raises(DvaoError, match="unevenly spaced"):
        read_volume(tmp_path)


def test_slices_of_different_size_are_refused(tmp_path):
    sizes = [(ROWS, COLS)] * (NZ - 1) + [(ROWS + 1, COLS)]
    _series(tmp_path, sizes=sizes)
    with pytest.raises(DvaoError, match="differs"):
        read_volume(tmp_path)


def test_folder_without_dicom(tmp_path):
    (tmp_path / "a.txt").write_text("hello")
    with pytest.raises(DvaoError, match="neither DICOM"):
        read_volume(tmp_path)


def test_truncated_pixel_data(tmp_path):
    _series(tmp_path)
    victim = sorted(tmp_path.glob("IMG*"))[1]
    victim.write_bytes(victim.read_bytes()[:-20])
    with pytest.raises(DvaoError):
        read_volume(tmp_path)
