"""The size chart and its fit rule.

A chart lists sizes; each size gives, for every dim d of the chart, a bracket
[min_d, max_d] in the chart's unit, and the chart gives each dim a size allowance a_d.
A person with measurements x fits size s when, for every dim d,

    min_{s,d} - a_d  <=  x_d  <=  max_{s,d}                (the seed's Tables 4-7)

and is counted in the FIRST size (in chart order) they fit. The effective interval of a
dim is [min - a, max]; its width max - (min - a) is the span of bodies a size takes on
that dim. The strict rule drops the allowance: min_{s,d} <= x_d <= max_{s,d}.

A size may give one value for a dim (min = max): the garment states a single length,
as Brand A does for the sleeve, and the allowance alone makes the bracket [v - a, v].

The allowance is the size's minus tolerance (a spec sheet's "Tol -"; JSON also reads it as
`tolerance_minus`, since to a pattern maker "allowance" is seam allowance). A point chart (one
value v per size, tolerance ±t, ease e: `sizing/spec.py`) compiles to brackets
[v - e - t, v - e + t] with no allowance.

Measurements are millimetres inside; the chart keeps its own unit for display and
compiles its brackets into mm arrays once, so evaluating 10^5 people is one broadcast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bodyatlas.body.names import CANONICAL_MEASUREMENTS, PLAUSIBLE_RANGE_MM
from bodyatlas.units import LENGTH_UNITS, MM_PER_UNIT, check_unit
from bodyatlas.errors import InputError

# Float slack when bounds and measurements went through different unit conversions.
_EPS_MM = 1e-6


@dataclass(frozen=True)
class Size:
    """One size: label and {dim: (min, max)} in the chart's unit; optional representative body."""

    label: str
    ranges: dict
    representative: str | None = None


@dataclass(frozen=True)
class SizeChart:
    """A validated size chart. Construct with `SizeChart.create(...)` or `bodyatlas.sizing.io`.

    Attributes (compiled, millimetres, shape (n_sizes, n_dims), dims in `dims` order):
    `min_mm`, `max_mm`, `allowance_mm` (n_dims,), `lower_mm` = min - allowance.
    """

    name: str
    unit: str
    dims: tuple
    allowance: dict
    sizes: tuple
    meta: dict = field(default_factory=dict, compare=False)
    min_mm: np.ndarray = field(default=None, repr=False, compare=False)
    max_mm: np.ndarray = field(default=None, repr=False, compare=False)
    allowance_mm: np.ndarray = field(default=None, repr=False, compare=False)
    lower_mm: np.ndarray = field(default=None, repr=False, compare=False)

    # ---------------------------------------------------------------- construction
    @classmethod
    def create(cls, name, unit, dims, sizes, allowance=None, meta=None) -> "SizeChart":
        """Validate and compile a chart; raise ValueError naming the first problem found.

        `sizes`: iterable of Size or {"label", "ranges": {dim: [min, max] | value}, "representative"?}.
        `allowance`: {dim: value} in `unit` (missing dims get 0).
        """
        name = str(name or "chart").strip() or "chart"
        u = str(unit).strip().lower() if unit is not None else ""
        if u not in LENGTH_UNITS:
            raise InputError(f"chart {name!r}: unknown unit {unit!r}: use one of {', '.join(LENGTH_UNITS)}")
        if isinstance(dims, str) or not dims:
            raise InputError(f"chart {name!r} has no dims: list the measurements it sizes, e.g. chest_girth")
        dims = tuple(str(d).strip() for d in dims)
        for d in dims:
            if d not in CANONICAL_MEASUREMENTS:
                raise InputError(f"chart {name!r}: unknown dim {d!r}: use canonical names "
                                 f"({', '.join(CANONICAL_MEASUREMENTS)})")
        if len(set(dims)) != len(dims):
            dup = sorted({d for d in dims if dims.count(d) > 1})
            raise InputError(f"chart {name!r}: dim {dup[0]!r} is listed twice")

        allowance = dict(allowance or {})
        for d in allowance:
            if d not in dims:
                raise InputError(f"chart {name!r}: allowance given for {d!r}, which is not one of the chart's dims")
        allow = {}
        for d in dims:
            a = _number(allowance.get(d, 0.0), f"chart {name!r}: allowance of {d}")
            if a < 0:
                raise InputError(f"chart {name!r}: allowance of {d} is negative ({a:g})")
            allow[d] = a

        sizes = list(sizes or [])
        if not sizes:
            raise InputError(f"chart {name!r} has no sizes")
        parsed, seen = [], {}
        for i, s in enumerate(sizes):
            if isinstance(s, Size):
                label, ranges, rep = s.label, s.ranges, s.representative
            elif isinstance(s, dict):
                label, ranges, rep = s.get("label"), s.get("ranges"), s.get("representative")
            else:
                raise InputError(f"chart {name!r}: size #{i + 1} is not an object with label and ranges")
            label = str(label).strip() if label is not None else ""
            if not label:
                raise InputError(f"chart {name!r}: size #{i + 1} has no label")
            key = label.casefold()
            if key in seen:
                raise InputError(f"chart {name!r}: size label {label!r} is used twice "
                                 f"(sizes #{seen[key] + 1} and #{i + 1})")
            seen[key] = i
            if not isinstance(ranges, dict):
                raise InputError(f"chart {name!r}: size {label!r} has no ranges")
            extra = [d for d in ranges if d not in dims]
            if extra:
                raise InputError(f"chart {name!r}: size {label!r} gives a range for {extra[0]!r}, "
                                 f"which is not one of the chart's dims ({', '.join(dims)})")
            rr = {}
            for d in dims:
                if d not in ranges:
                    raise InputError(f"chart {name!r}: size {label!r} has no range for {d}")
                r = ranges[d]
                if isinstance(r, (list, tuple)):
                    if len(r) == 1:
                        r = (r[0], r[0])
                    if len(r) != 2:
                        raise InputError(f"chart {name!r}: size {label!r}, {d}: give [min, max] or one value")
                    lo = _number(r[0], f"chart {name!r}: size {label!r}, {d} min")
                    hi = _number(r[1], f"chart {name!r}: size {label!r}, {d} max")
                else:
                    lo = hi = _number(r, f"chart {name!r}: size {label!r}, {d}")
                if lo > hi:
                    raise InputError(f"chart {name!r}: size {label!r}, {d}: min {lo:g} is above max {hi:g}")
                if lo <= 0:
                    raise InputError(f"chart {name!r}: size {label!r}, {d}: {lo:g} {u} is not a body length")
                if lo == hi and allow[d] == 0:
                    raise InputError(f"chart {name!r}: size {label!r}, {d} is a single value with no allowance, "
                                     "so nobody could fit it: give [min, max] or an allowance")
                rr[d] = (lo, hi)
            parsed.append(Size(label, rr, str(rep) if rep is not None else None))

        f = MM_PER_UNIT[u]
        mn = np.array([[s.ranges[d][0] for d in dims] for s in parsed], dtype=float) * f
        mx = np.array([[s.ranges[d][1] for d in dims] for s in parsed], dtype=float) * f
        am = np.array([allow[d] for d in dims], dtype=float) * f
        for arr in (mn, mx, am):
            arr.setflags(write=False)
        lower = mn - am
        lower.setflags(write=False)
        # Plausibility: a chart in the wrong unit (cm values labelled in) sizes nobody real.
        for j, d in enumerate(dims):
            plo, phi = PLAUSIBLE_RANGE_MM[d]
            if mx[:, j].max() < plo or lower[:, j].min() > phi:  # every size outside adult bodies
                raise InputError(f"chart {name!r}: {d} brackets ({mn[:, j].min() / f:g}-{mx[:, j].max() / f:g} {u}) "
                                 f"are not plausible body lengths in {u}: is the unit wrong?")
        chart = cls(name=name, unit=u, dims=dims, allowance=allow, sizes=tuple(parsed), meta=dict(meta or {}),
                    min_mm=mn, max_mm=mx, allowance_mm=am, lower_mm=lower)
        if "designation_dims" in chart.meta:  # the EN 13402-3 control dimensions the designer chose
            from bodyatlas.sizing.designation import designation_dims

            designation_dims(chart)
        return chart

    # ---------------------------------------------------------------- properties
    @property
    def labels(self) -> list[str]:
        return [s.label for s in self.sizes]

    @property
    def effective_width_mm(self) -> np.ndarray:
        """(n_sizes, n_dims) width of the effective interval max - (min - allowance), mm."""
        return self.max_mm - self.lower_mm

    @property
    def effective_width(self) -> dict:
        """{dim: widest effective interval max - (min - allowance)} in the chart's unit."""
        w = self.effective_width_mm.max(axis=0) / MM_PER_UNIT[self.unit]
        return {d: float(round(v, 6)) for d, v in zip(self.dims, w)}

    def bounds_mm(self, strict: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) (n_sizes, n_dims) in mm under the seed's rule or the strict rule."""
        return (self.min_mm if strict else self.lower_mm), self.max_mm

    def shadowed_sizes(self) -> list[str]:
        """Labels of sizes nobody can be counted in: their box lies inside an earlier size's box."""
        lo, hi = self.lower_mm, self.max_mm
        out = []
        for s in range(1, len(self.sizes)):
            inside = np.all((lo[:s] <= lo[s] + _EPS_MM) & (hi[:s] >= hi[s] - _EPS_MM), axis=1)
            if inside.any():
                out.append(self.sizes[s].label)
        return out

    # ---------------------------------------------------------------- the fit rule
    def measurement_matrix(self, population) -> np.ndarray:
        """(n, n_dims) mm matrix in chart-dim order from an array, a {name: array} mapping or a PopulationTable."""
        if isinstance(population, np.ndarray):
            X = np.asarray(population, dtype=float)
            if X.ndim == 1:
                X = X[None, :]
            if X.ndim != 2 or X.shape[1] != len(self.dims):
                raise InputError(f"expected measurements with {len(self.dims)} columns ({', '.join(self.dims)}), "
                                 f"got shape {X.shape}")
            return X
        values = population if isinstance(population, dict) else getattr(population, "values", population)
        missing = [d for d in self.dims if d not in values]
        if missing:
            raise InputError(f"the population has no {missing[0]} measurement, which chart {self.name!r} needs")
        return np.column_stack([np.asarray(values[d], dtype=float).reshape(-1) for d in self.dims])

    def fits(self, population, strict: bool = False) -> np.ndarray:
        """(n, n_sizes) bool: person i fits size s (every dim inside [min - allowance, max], or [min, max] if strict)."""
        X = self.measurement_matrix(population)
        lo, hi = self.bounds_mm(strict)
        return np.all((X[:, None, :] >= lo[None] - _EPS_MM) & (X[:, None, :] <= hi[None] + _EPS_MM), axis=2)

    def assign(self, population, strict: bool = False) -> np.ndarray:
        """(n,) index of the first size each person fits, -1 for outliers."""
        F = self.fits(population, strict)
        first = np.argmax(F, axis=1)
        return np.where(F.any(axis=1), first, -1)

    def coverage(self, population, strict: bool = False) -> float:
        """Fraction of the population that fits some size."""
        F = self.fits(population, strict)
        return float(F.any(axis=1).mean()) if len(F) else 0.0

    # ---------------------------------------------------------------- conversion
    def to_dict(self, unit: str | None = None) -> dict:
        """The design notes' JSON contract (values in `unit`, default the chart's unit)."""
        return chart_to_dict(self, unit)

    def in_unit(self, unit: str) -> "SizeChart":
        """The same chart with its values expressed in another unit."""
        return chart_from_dict(self.to_dict(unit))


def _number(v, what: str) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{what} is not a number: {v!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{what} is not a finite number: {v!r}")
    return x


_DECIMALS = {"in": 4, "cm": 3, "mm": 2}


# ------------------------------------------------------------------------- JSON
def chart_from_dict(data: dict) -> SizeChart:
    """Validate a chart given as the JSON contract's dict."""
    if not isinstance(data, dict):
        raise InputError("a size chart must be a JSON object with name, unit, dims, allowance and sizes")
    for key in ("unit", "dims", "sizes"):
        if key not in data:
            raise InputError(f"the size chart has no {key!r}")
    meta = dict(data.get("meta") or {}) if isinstance(data.get("meta"), dict) else {}
    if "description" in data:
        meta["description"] = data["description"]
    allowance = data.get("allowance") or {}
    if data.get("tolerance_minus") is not None:  # the allowance's spec-sheet name ("allowance" is seam allowance
        tm = data["tolerance_minus"]               # to a pattern maker); the old key is still read
        if not isinstance(tm, dict):
            raise InputError("the size chart's tolerance_minus must be an object {dim: value}")
        if allowance and allowance != tm:
            raise InputError("the size chart gives both allowance and tolerance_minus, and they differ: "
                             "give one (tolerance_minus is the new name of allowance)")
        allowance = tm
    return SizeChart.create(data.get("name"), data["unit"], data["dims"], data["sizes"], allowance, meta=meta)


def chart_to_dict(chart: SizeChart, unit: str | None = None) -> dict:
    """The chart as the JSON contract's dict, values in `unit` (default: the chart's unit)."""
    u = check_unit(unit or chart.unit)
    f = MM_PER_UNIT[chart.unit] / MM_PER_UNIT[u]
    nd = _DECIMALS[u]

    def r(v):
        x = round(float(v) * f, nd)
        return int(x) if x == int(x) else x

    out = {"name": chart.name}
    if chart.meta.get("description"):
        out["description"] = chart.meta["description"]
    out.update({
        "unit": u,
        "dims": list(chart.dims),
        "allowance": {d: r(chart.allowance[d]) for d in chart.dims},
        "sizes": [],
    })
    for s in chart.sizes:
        entry = {"label": s.label, "ranges": {d: [r(s.ranges[d][0]), r(s.ranges[d][1])] for d in chart.dims}}
        if s.representative is not None:
            entry["representative"] = s.representative
        out["sizes"].append(entry)
    extra = {k: v for k, v in chart.meta.items() if k != "description"}
    if extra:  # provenance (method, training fit, cluster sizes...) kept apart from the contract's keys
        out["meta"] = extra
    return out
