"""Transfer-function files: dvao's native JSON (ParaView-compatible), ParaView and VolView presets,
Inviwo ``.itf`` and 3D Slicer ``.vp`` / ``.vp.json`` / ``presets.xml``.

Formats (chosen by file name, or ``format=``)

======================  ==========  =================  ===================================
format                  extension   read / write       x values in the file
======================  ==========  =================  ===================================
``dvao`` (native)       ``.json``   read, write        ``space`` says (below)
``paraview``            ``.json``   read, write        data values; own range ↦ [0, 1]
``itf`` (Inviwo)        ``.itf``    read, write        relative [0, 1] (or absolute data)
``slicer-vp``           ``.vp``     read               data values (e.g. HU)
``slicer-vp-json``      ``.vp.json``  read             data values (e.g. HU)
``slicer-xml``          ``.xml``    read               data values (Slicer's presets.xml)
======================  ==========  =================  ===================================

Preset lists (a ParaView ``ColorMaps.json``, VolView's ``MedicalColorPresets.json``, Slicer's
``presets.xml``): ``FILE:NAME`` picks the preset ``NAME``; where a name repeats the first wins,
with a warning; without a name the first preset is used, with a warning when there are more.
ParaView's trailing commas (``[1, 2,]``) are accepted, as ParaView's reader accepts them.

Colour-only presets (``RGBPoints`` or ``IndexedColors`` without opacity) are not TFs:
:func:`read_tf` refuses them saying so, and :func:`read_colors` reads them as a
:class:`ColorMap` to combine with an opacity (:func:`apply_colors`, ``dvao tf convert TF OUT
--colors FILE:NAME``). ``IndexedColors`` (``N`` categorical colours) become ``N`` equal steps over
the range. Colour spaces: ``RGB`` is exact; ``Step`` is exact (VTK: between two points the later
point's colour holds); ``Lab``, ``Diverging``, ``HSV`` and the rest are interpolated in RGB
between the preset's points, which a one-line warning says.

A ``.json`` file is recognised by content: a Slicer document has ``volumeProperties``; a preset
with the key ``space`` is native; any other preset is a plain ParaView preset.

Native JSON is a ParaView colour-map preset list with one entry (ParaView's *Import Presets*
reads it and ignores the extra keys)::

    [{"Name": "...", "ColorSpace": "RGB",
      "Points": [x, opacity, 0.5, 0.0, ...], "RGBPoints": [x, r, g, b, ...],
      "space": "normalized" | "data", "range": [low, high] | null, "dvao": {...meta...}}]

The exact rule. With ``"space": "normalized"`` the ``x`` are normalised intensities in
``[0, 1]`` and the TF applies to any normalised volume as it is (no ``data_range``); a
``range`` there is only informative and is kept as ``meta["range"]``. With ``"space": "data"``
the ``x`` are data values,
``range = [low, high]`` is required, and reading maps ``x ↦ (x − low) / (high − low)`` and sets
``data_range = (low, high)``, so that :meth:`TransferFunction.to_normalized` can re-express the
TF on another volume's normalisation. Points that map outside ``[0, 1]`` are cut at 0 and 1
with the TF's exact values there (end values hold beyond the last point, as everywhere).
Writing uses ``"data"`` when the TF has a ``data_range`` and ``"normalized"`` otherwise;
``dvao`` holds ``tf.meta`` (provenance, e.g. the random generator's seed).

Plain ParaView presets and Slicer files carry data values without a stated normalisation. For
ParaView, ``Points`` and ``RGBPoints`` each map their own ``x`` range onto the volume's
normalised range ``[0, 1]`` (what ParaView does when it applies a preset to data: it rescales
the opacity and the colour function separately), so the TF has no ``data_range``; a preset
marked ``"AbsoluteRange": true`` (vtk.js / VolView medical presets, whose opacity is
``OpacityPoints`` = (x, opacity) pairs; ``EffectiveRange`` is kept in ``meta``) holds absolute
data values and is treated like Slicer's. Slicer TFs
are absolute data values (HU for CT presets): their own range becomes ``data_range``, so
consumers re-express them on the volume's normalisation. Inviwo ``type`` 0 (relative) positions are normalised already;
``type`` 1 (absolute) positions are data values, treated like Slicer's. Inviwo's
``maskMin``/``maskMax`` zero the opacity outside the mask on import.

Non-linear segments. ParaView and Slicer points carry VTK's ``midpoint`` and ``sharpness``
(``vtkPiecewiseFunction``). ``(0.5, 0)`` is linear. A segment with sharpness < 0.01 is linear
with a kink at its midpoint: imported exactly as one extra point. Any other segment is sampled
with VTK's formula (midpoint shift, power squeeze ``1 + 10·sharpness``, Hermite with tangent
``(1 − sharpness)·slope``, clamped to the segment's end values) at
:data:`SEGMENT_SAMPLES` = 256 evenly spaced points per segment. The expanded size is computed
before expanding and refused beyond :data:`MAX_POINTS`. Export always writes ``(0.5, 0)``: dvao
TFs are piecewise linear. Three or more points at one position keep their first and last (VTK
never interpolates between the middle ones). Slicer's gradient opacity is not used; when it is
not constant, a warning line says so.

Exports to ParaView and Inviwo also write points at ``x = 0`` and ``x = 1`` (with the end
values) so that the preset's own range is the full range and re-import is exact. Inviwo stores
one RGBA list: the writer emits the union of the opacity and colour positions (twice at a step).
A TF with a ``data_range`` is written to ``.itf`` as Inviwo's absolute type (``type`` 1, positions
in data values) so that it stays anchored to its data values; otherwise relative (``type`` 0).

Bad input (malformed JSON or XML, missing keys, wrong types, NaN, unsorted points, values
outside ``[0, 1]``, positions whose span overflows float64 such as ±1e308, files over
:data:`MAX_BYTES`) raises :class:`DvaoError` with one line; warnings are one line each
(``dvao: warning: ...`` on stderr).
"""

from dvao.tf.formats.common import (
    MAX_BYTES,
    MAX_POINTS,
    READ_FORMATS,
    SEGMENT_SAMPLES,
    WRITE_FORMATS,
    ColorMap,
    apply_colors,
    warn,
)
from dvao.tf.formats.files import (
    PresetEntry,
    dumps_tf,
    format_for_path,
    loads_colors,
    loads_tf,
    preset_entries,
    read_colors,
    read_tf,
    read_tf_or_preset,
    split_tf_spec,
    tf_spec_exists,
    write_tf,
)
from dvao.tf.formats.paraview import (
    colors_from_document,
    tf_from_document,
    tf_to_document,
)

__all__ = [
    "ColorMap",
    "MAX_BYTES",
    "MAX_POINTS",
    "PresetEntry",
    "READ_FORMATS",
    "SEGMENT_SAMPLES",
    "WRITE_FORMATS",
    "apply_colors",
    "colors_from_document",
    "dumps_tf",
    "format_for_path",
    "loads_colors",
    "loads_tf",
    "preset_entries",
    "read_colors",
    "read_tf",
    "read_tf_or_preset",
    "split_tf_spec",
    "tf_from_document",
    "tf_spec_exists",
    "tf_to_document",
    "warn",
    "write_tf",
]
