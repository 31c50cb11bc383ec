"""EN 13402-3 size designations: a size named by the body measures it is made for, in centimetres.

EN 13402 labels a garment by body dimensions (part 1 defines them and the pictogram, part 2
names each garment type's primary dimension and its secondary ones, part 3 the measures and
intervals). Part 3's rule for the designation: the body size is given by the control
dimensions' values, each the nearest whole number of centimetres, primary dimension first
("the nearest whole number in the tables for that dimension is used for purposes of size
designation", BS EN 13402-3 abstract); joined with "-" they make the short designation, e.g.
a men's jacket for chest 96 cm and waist 80 cm is "96-80", and a women's dress for bust 92,
waist 68 and hip 96 "92-68-96". For size s and control dimension d:

    value_{s,d} = floor((min_{s,d} + max_{s,d}) / 2 / 10 mm + 1/2)        (cm, halves up)

the centre of the size's stated body range (a point row's v - ease; the allowance, a fit
tolerance below the range, is not part of the size the garment is made for).

Control dimensions: the chart's `meta["designation_dims"]` when given (the designer's choice for
the garment type, primary first: EN 13402-2's table is not available here, so it is not
guessed), else the chart's dims in their order, keeping only those with an EN 13402-1 body
dimension. The texts of the standards themselves were not available; the rule is the one the
public abstract and descriptions of EN 13402 state.
"""

from __future__ import annotations

import numpy as np

from bodyatlas.errors import InputError

# BodyAtlas measurement -> the EN 13402-1 body dimension it measures (the pictogram's words).
EN13402_DIMENSIONS = {
    "chest_girth": "chest girth (bust girth)",
    "waist_girth": "waist girth",
    "hip_girth": "hip girth",
    "stature": "height",
    "neck_girth": "neck girth",
    "inseam": "inside leg length",
    "sleeve_outseam": "arm length",
    "foot_length": "foot length",
}
SOURCE = "EN 13402-3: control dimensions' body measures in whole cm, primary first, joined with '-'"


def designation_dims(chart) -> list[str]:
    """The chart's control dimensions, primary first (see the module docstring)."""
    given = (chart.meta or {}).get("designation_dims")
    if given is None:
        return [d for d in chart.dims if d in EN13402_DIMENSIONS]
    if isinstance(given, str) or not isinstance(given, (list, tuple)) or not given:
        raise InputError("meta.designation_dims must be a non-empty list of the chart's dims, primary first")
    dims = [str(d) for d in given]
    for d in dims:
        if d not in chart.dims:
            raise InputError(f"meta.designation_dims names {d!r}, which is not one of the chart's dims "
                             f"({', '.join(chart.dims)})")
        if d not in EN13402_DIMENSIONS:
            raise InputError(f"meta.designation_dims names {d!r}, which is no EN 13402-1 body dimension: use "
                             f"{', '.join(x for x in chart.dims if x in EN13402_DIMENSIONS) or 'none of them'}")
    if len(set(dims)) != len(dims):
        raise InputError("meta.designation_dims names a dim twice")
    return dims


def designation_values_cm(chart) -> np.ndarray:
    """(n_sizes, n_control) whole centimetres: each size's body measure on each control dimension."""
    dims = designation_dims(chart)
    idx = [chart.dims.index(d) for d in dims]
    centre_cm = (chart.min_mm[:, idx] + chart.max_mm[:, idx]) / 20.0
    return np.floor(centre_cm + 0.5).astype(int)


def size_designations(chart) -> list[str | None]:
    """Each size's EN 13402-3 designation ("96-80"), or None for every size of a chart with no control dims."""
    values = designation_values_cm(chart)
    if values.shape[1] == 0:
        return [None] * len(chart.sizes)
    return ["-".join(str(int(v)) for v in row) for row in values]


def with_designations(spec: dict, chart) -> dict:
    """The chart JSON `spec` (chart_to_dict's) with the additive EN 13402-3 fields: `designation` on every size
    and `designation_dims` (empty, and every designation None, for a chart with no control dims)."""
    designations = size_designations(chart)
    out = {**spec, "sizes": [{**s, "designation": d} for s, d in zip(spec["sizes"], designations)],
           "designation_dims": designation_dims(chart) if designations[:1] != [None] else []}
    return out
