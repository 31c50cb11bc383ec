"""Size charts as PLM spec sheets: CSV (`,` or `;`, decimal point or comma, inch fractions) and XLSX.

The layout (the same cells in CSV and in the first worksheet of an XLSX workbook):

    Chart;brand-x                       <- key/value rows before the header (or `# key: value` lines):
    Unit;in                                Chart (or Name), Unit, Base size, Description
    Base size;M
    POM code;POM;Type;Unit;Tol -;Tol +;Ease;S;M;L
    5.3.4;Chest girth;value;in;1;1;0;36;38;40          <- a point: one value per size, tolerance ±
    5.3.10;Waist girth;grade;in;1;1;0;-2;32;2          <- a grade row: the base size's value, and per
                                                          other size its signed step from the
                                                          neighbour toward the base (S = 32 - 2)
    5.3.2;Neck girth;min;in;0,5;0;;14;15;16           <- a range: a min row and a max row
    5.3.2;Neck girth;max;in;0,5;0;;14 1/2;15½;16 1/2

Columns are found by their header words, in any order: `POM code` (an ISO 8559-1 clause,
`sizing/pom.py`, or BA-NAME), `POM` (a measurement name or a description such as "Chest" or
"Chest girth"), `Type` (value | min | max | grade; default value), `Unit` (cm | mm | in, per
row; rows in another unit than the chart's are converted), `Tol -` and `Tol +` (or one `Tol`
/ `Tolerance` / `±` column for both sides), `Ease`; every other header cell is a size label.
"Allowance", the seed's word for the minus tolerance, is read as `Tol -`. An export ends with a row
`EN 13402-3;Size designation (Chest girth-Waist girth);;cm;;;;88-74;96-80;...`: each size's EN 13402-3
designation (`sizing/designation.py`), derived from the rows above, so an import skips it.

The fit rule (`sizing/model.py`), for a row of value v, tolerances t-, t+ and ease e (the
garment's value over the body's): the body bracket is

    [v - e - t-,  v - e + t+]                (a point row, ASTM D5585 / D6240 style)
    [min - e - t-,  max - e]                 (min and max rows: the seed's rule, t- its allowance)

A point row with t+ = 0 is the seed's single-value dim: [v - e, v - e] with allowance t-.
A point table therefore evaluates on a population as intervals (`evaluate_chart` unchanged);
the point form (values, tolerances, ease, base size) is kept in `chart.meta["points"]` so an
export writes it back as it came.

Numbers: `34.5`, `34,5` (decimal comma), `34 1/2`, `34-1/2`, `34½`, `-1/4`; parsed by string
scans, linear in the cell's length (cells over 40 characters are refused before any parsing).
"""

from __future__ import annotations

import csv
import io
import unicodedata
import zipfile

from bodyatlas.errors import InputError
from bodyatlas.sizing.designation import EN13402_DIMENSIONS, designation_dims, size_designations
from bodyatlas.sizing.labels import canonical_dim, csv_text, split_min_max, unquote
from bodyatlas.sizing.model import _DECIMALS, SizeChart
from bodyatlas.sizing.pom import name_for_code, pom_code, pom_label
from bodyatlas.units import LENGTH_UNITS, MM_PER_UNIT, check_unit

MAX_SIZES = 100
MAX_ROWS = 1000
MAX_CELL_CHARS = 200
MAX_NUMBER_CHARS = 40
XLSX_MAX_BYTES = 2_000_000  # the workbook as uploaded
XLSX_MAX_UNCOMPRESSED = 20_000_000  # its members unpacked: a size chart's workbook is tens of kB
XLSX_MAX_MEMBERS = 500

HEADER = ["POM code", "POM", "Type", "Unit", "Tol -", "Tol +", "Ease"]
DESIGNATION_CODE = "EN 13402-3"  # the row of each size's designation (sizing/designation.py); not read back
_ROLES = {
    "pomcode": "code", "code": "code", "pomid": "code", "pom#": "code", "iso8559-1": "code", "iso": "code",
    "pom": "name", "pomname": "name", "pointofmeasure": "name", "description": "name", "measurement": "name",
    "pomdescription": "name", "dim": "name",
    "type": "type", "bound": "type", "valuetype": "type",
    "unit": "unit", "uom": "unit", "units": "unit",
    "tol-": "tol_minus", "tolerance-": "tol_minus", "tolminus": "tol_minus", "minustolerance": "tol_minus",
    "allowance": "tol_minus",
    "tol+": "tol_plus", "tolerance+": "tol_plus", "tolplus": "tol_plus", "plustolerance": "tol_plus",
    "tol": "tol", "tolerance": "tol", "tol±": "tol", "tolerance±": "tol", "tol+/-": "tol", "tolerance+/-": "tol",
    "±": "tol", "+/-": "tol", "tol+-": "tol",
    "ease": "ease",
}
_TYPES = {"value": "value", "point": "value", "": "value", "val": "value", "min": "min", "max": "max",
          "grade": "grade", "grading": "grade", "increment": "grade"}
_META = {"chart": "name", "name": "name", "chart name": "name", "style": "name", "unit": "unit", "units": "unit",
         "base size": "base", "base": "base", "sample size": "base", "description": "description"}
_UNIT_WORDS = {"in": "in", "inch": "in", "inches": "in", '"': "in", "cm": "cm", "mm": "mm",
               "centimetres": "cm", "centimeters": "cm", "millimetres": "mm", "millimeters": "mm"}


# ------------------------------------------------------------------------- numbers
def parse_length(cell, decimal: str = ".", what: str = "a value") -> float | None:
    """A number from a spec-sheet cell: 34.5, 34,5 (decimal=","), 34 1/2, 34-1/2, 34½, -1/4; None if empty.

    Only string scans (no backtracking regex): linear in the cell's length, and a cell longer than
    40 characters is refused before it is read.
    """
    if cell is None:
        return None
    if isinstance(cell, bool):
        raise InputError(f"{what} is not a number: {cell!r}")
    if isinstance(cell, (int, float)):
        x = float(cell)
        if x != x or x in (float("inf"), float("-inf")):
            raise InputError(f"{what} is not a finite number")
        return x
    if not isinstance(cell, str):
        raise InputError(f"{what} is not a number but a {type(cell).__name__} ({str(cell)[:30]!r}): "
                         "format the spreadsheet column as numbers or text")
    s = cell.strip().replace("\u2212", "-").replace("\u00a0", " ")
    if not s:
        return None
    if len(s) > MAX_NUMBER_CHARS:
        raise InputError(f"{what} is not a number: a {len(s)}-character cell")
    sign = 1.0
    if s[0] in "+-":
        sign = -1.0 if s[0] == "-" else 1.0
        s = s[1:].lstrip()
    frac = 0.0
    last = s[-1:] or "0"
    v = unicodedata.numeric(last, None) if not last.isascii() else None
    if v is not None and 0 < v < 1:  # a vulgar fraction: 34½
        frac, s = v, s[:-1].rstrip(" -")
    elif "/" in s:
        head, _, den = s.rpartition("/")
        cut = max(head.rfind(" "), head.rfind("-"))
        whole, num = (head[:cut].rstrip(" -"), head[cut + 1:]) if cut >= 0 else ("", head)
        if not (_digits(num) and _digits(den)) or int(den) == 0:
            raise InputError(f"{what} is not a number or a fraction: {cell!r}")
        frac, s = int(num) / int(den), whole
    if not s:
        if frac:
            return sign * frac
        raise InputError(f"{what} is not a number: {cell!r}")
    if "," in s:
        if decimal != ",":
            raise InputError(f"{what} {cell!r} has a decimal comma: say the decimal mark is ',' (--decimal , "
                             "or decimal=,)")
        if "." in s:
            raise InputError(f"{what} {cell!r} has both a comma and a point: give numbers without thousands "
                             "separators")
        s = s.replace(",", ".")
    whole_part, dot, dec_part = s.partition(".")
    if not (_digits(whole_part) or (not whole_part and dot)) or (dot and not _digits(dec_part)):
        raise InputError(f"{what} is not a number: {cell!r}")
    if dot and frac:
        raise InputError(f"{what} {cell!r} mixes a decimal and a fraction")
    return sign * (float(s) + frac)


def _digits(s: str) -> bool:
    return bool(s) and s.isascii() and s.isdigit()


def format_number(x: float, decimal: str = ".") -> str:
    """The shortest text that reads back as the same float (`repr`), with the decimal mark asked for."""
    x = float(x)
    text = str(int(x)) if x == int(x) and abs(x) < 1e15 else repr(x)
    return text.replace(".", ",") if decimal == "," else text


# ------------------------------------------------------------------------- detection
def sniff(text: str) -> tuple[str, str]:
    """(delimiter, decimal mark) of a spec-sheet CSV: the header line's most frequent of `;` `,` tab,
    and a decimal comma when the delimiter is not a comma and numbers are written 34,5."""
    header = ""
    lines = text.splitlines()[:200]
    for line in lines:
        low = line.lower()
        if "pom" in low or "point of measure" in low:
            header = line
            break
    header = header or next((ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")), "")
    counts = {d: header.count(d) for d in (";", "\t", ",")}
    delim = max(counts, key=lambda d: (counts[d], d == ","))
    if counts[delim] == 0:
        delim = ","
    decimal = "."
    if delim != ",":
        commas = points = 0
        for line in lines:
            for c in line.split(delim):
                c = c.strip().strip('"').lstrip("+-")
                if c and len(c) < MAX_NUMBER_CHARS and c[0].isdigit():
                    if c.count(",") == 1 and all(ch.isdigit() or ch in ", /" for ch in c):
                        commas += 1
                    elif c.count(".") == 1 and all(ch.isdigit() or ch in ". /" for ch in c):
                        points += 1  # one point: a number (a POM code such as 5.3.4 has two)
        decimal = "," if commas > points else "."
    return delim, decimal


def is_spec_sheet(text: str) -> bool:
    """True when a CSV has a spec-sheet header row (a `POM` or `POM code` cell) in its first 50 lines."""
    for line in text.splitlines()[:50]:
        cells = [c.strip().strip('"').lower() for c in line.replace(";", ",").replace("\t", ",").split(",")]
        if any(_ROLES.get(_norm(c)) in ("code", "name") and c.startswith(("pom", "point")) for c in cells):
            return True
    return False


def _norm(header: str) -> str:
    return "".join(ch for ch in str(header).lower() if not ch.isspace() and ch not in "()[]")


def _text(value) -> str:
    s = "" if value is None else str(value).strip()
    if len(s) > MAX_CELL_CHARS:
        raise InputError(f"a spec-sheet cell has {len(s)} characters (at most {MAX_CELL_CHARS}): {s[:40]!r}...")
    return unquote(s)


# ------------------------------------------------------------------------- rows -> chart
def chart_from_rows(rows, unit: str | None = None, name: str | None = None, decimal: str = ".") -> SizeChart:
    """A chart from spec-sheet rows (lists of cells: text or numbers), the layout of the module docstring."""
    meta, header_at = {}, None
    rows = [list(r) for r in rows]
    if len(rows) > MAX_ROWS:
        raise InputError(f"the spec sheet has {len(rows)} rows: at most {MAX_ROWS}")
    for i, r in enumerate(rows):
        cells = [_text(c) for c in r]
        if any(_ROLES.get(_norm(c)) in ("code", "name") for c in cells if c) and \
                any(_norm(c).startswith(("pom", "point")) for c in cells if c):
            header_at = i
            break
        first = cells[0] if cells else ""
        if first.startswith("#") and ":" in first:
            k, _, v = first.lstrip("#").partition(":")
            key, val = k.strip().lower(), v.strip()
        else:
            key, val = first.strip().rstrip(":").lower(), next((c for c in cells[1:] if c), "")
        if key in _META and val:
            meta[_META[key]] = val
    if header_at is None:
        raise InputError("the spec sheet has no header row: it needs a row with 'POM code' or 'POM' and one "
                         "column per size")
    header = [_text(c) for c in rows[header_at]]
    roles, sizes = {}, []
    for j, c in enumerate(header):
        role = _ROLES.get(_norm(c))
        if role is not None:
            if role in roles:
                raise InputError(f"the spec sheet's header has two {c!r} columns")
            roles[role] = j
        elif c:
            sizes.append((j, c))
    if "code" not in roles and "name" not in roles:
        raise InputError("the spec sheet's header names no POM column ('POM code' or 'POM')")
    if not sizes:
        raise InputError("the spec sheet has no size columns: after the POM columns, give one column per size label")
    if len(sizes) > MAX_SIZES:
        raise InputError(f"the spec sheet has {len(sizes)} size columns: at most {MAX_SIZES}")
    labels = [lab for _, lab in sizes]
    seen = {}
    for lab in labels:
        if lab.casefold() in seen:
            raise InputError(f"the spec sheet's size {lab!r} has two columns")
        seen[lab.casefold()] = True
    base = meta.get("base")
    if base is not None and base.casefold() not in seen:
        raise InputError(f"the spec sheet's base size {base!r} is not one of its sizes ({', '.join(labels)})")

    def cell(r, role):
        j = roles.get(role)
        return r[j] if j is not None and j < len(r) else None

    parsed = []  # (dim, type, unit, tol-, tol+, ease, values)
    reps = {}
    control = None  # the EN 13402-3 control dims the designation row names
    for i, r in enumerate(rows[header_at + 1:], start=header_at + 2):
        if not any(c not in (None, "") and str(c).strip() for c in r):
            continue
        code = _text(cell(r, "code"))
        nm = _text(cell(r, "name"))
        if (code or nm).startswith("#"):
            continue
        if not code and nm.lower() == "representative":  # optional: each size's representative body
            reps = {lab: _text(r[j]) for j, lab in sizes if j < len(r) and _text(r[j])}
            continue
        if code.casefold() == DESIGNATION_CODE.casefold():  # derived from the rows: only its control dims are read
            control = _designation_control(nm)
            continue
        where = f"row {i} ({code or nm})"
        kind = _text(cell(r, "type")).lower()
        dim = name_for_code(code) if code else None
        if dim is None:
            if not nm:
                raise InputError(f"the spec sheet's {where}: unknown POM code {code!r} and no POM name")
            base_name, which = split_min_max(nm)
            if which != "both" and not kind:
                kind = which
            dim = canonical_dim(base_name)
        if kind not in _TYPES:
            raise InputError(f"the spec sheet's {where}: type {kind!r} is not value, min, max or grade")
        kind = _TYPES[kind]
        ru = _text(cell(r, "unit")).lower() or meta.get("unit") or unit
        if ru is not None:
            ru = _UNIT_WORDS.get(str(ru).strip().lower(), str(ru).strip().lower())
            if ru not in LENGTH_UNITS:
                raise InputError(f"the spec sheet's {where}: unknown unit {ru!r}: use cm, mm or in")
        tol = parse_length(cell(r, "tol"), decimal, f"the tolerance of {where}")
        tm = parse_length(cell(r, "tol_minus"), decimal, f"the minus tolerance of {where}")
        tp = parse_length(cell(r, "tol_plus"), decimal, f"the plus tolerance of {where}")
        tm = tm if tm is not None else (tol or 0.0)
        tp = tp if tp is not None else (tol or 0.0)
        if tm < 0 or tp < 0:
            raise InputError(f"the spec sheet's {where}: a tolerance is negative (give its size, the sign is the column's)")
        ease = parse_length(cell(r, "ease"), decimal, f"the ease of {where}") or 0.0
        vals = []
        for j, lab in sizes:
            v = parse_length(r[j] if j < len(r) else None, decimal, f"the spec sheet's {where}, size {lab!r}")
            if v is None:
                raise InputError(f"the spec sheet's {where} gives no value for size {lab!r}")
            vals.append(v)
        if kind == "grade":
            if base is None:
                raise InputError(f"the spec sheet's {where} is a grade row but the sheet names no base size "
                                 "(a 'Base size' row before the header)")
            vals = ungrade(vals, [lab.casefold() for lab in labels].index(base.casefold()))
        parsed.append((dim, kind, ru, tm, tp, ease, vals, where))

    if not parsed:
        raise InputError("the spec sheet has a header but no POM rows")
    cu = unit or meta.get("unit") or next((p[2] for p in parsed if p[2]), None)
    if cu is None:
        raise InputError("the spec sheet does not say its unit: add a Unit column or a 'Unit' row (cm, mm or in)")
    cu = check_unit(_UNIT_WORDS.get(str(cu).strip().lower(), cu))
    dims, ranges, allowance, points, lo, hi = [], {}, {}, {}, {}, {}

    def R(x):  # 1e-10 of the unit: a spreadsheet keeps 15-16 digits, so the chart re-imports equal
        return round(x, 10)
    for dim, kind, ru, tm, tp, ease, vals, where in parsed:
        f = MM_PER_UNIT[ru or cu] / MM_PER_UNIT[cu]
        if f != 1.0:
            vals, tm, tp, ease = [R(v * f) for v in vals], R(tm * f), R(tp * f), R(ease * f)
        if dim not in dims:
            dims.append(dim)
        if kind in ("value", "grade"):
            if dim in ranges or dim in lo or dim in hi:
                raise InputError(f"the spec sheet gives {dim} twice ({where})")
            body = [R(v - ease) for v in vals]
            if tp == 0:
                ranges[dim] = [[b, b] for b in body]
                allowance[dim] = tm
            else:
                ranges[dim] = [[R(b - tm), R(b + tp)] for b in body]
            points[dim] = {"values": vals, "tol_minus": tm, "tol_plus": tp, "ease": ease, "grade": kind == "grade"}
        else:
            if dim in ranges:
                raise InputError(f"the spec sheet gives {dim} as a value and as a {kind} ({where})")
            if tp:
                raise InputError(f"the spec sheet's {where}: a plus tolerance on a min/max range is not supported "
                                 "(widen the max instead, or give the dim as a value row with Tol ±)")
            store = lo if kind == "min" else hi
            if dim in store:
                raise InputError(f"the spec sheet gives the {kind} of {dim} twice ({where})")
            store[dim] = [R(v - ease) for v in vals]
            if kind == "min" or dim not in allowance:
                allowance[dim] = tm
    for d in dims:
        if d in ranges:
            continue
        if d not in lo or d not in hi:
            raise InputError(f"the spec sheet gives only the {'max' if d in hi else 'min'} of {d}")
        ranges[d] = [[a, b] for a, b in zip(lo[d], hi[d])]
    sizes_out = [{"label": lab, "ranges": {d: ranges[d][k] for d in dims}, "representative": reps.get(lab)}
                 for k, lab in enumerate(labels)]
    extra = {}
    if points:
        extra["points"] = points
    if base is not None:
        extra["base_size"] = labels[[lab.casefold() for lab in labels].index(base.casefold())]
    if meta.get("description"):
        extra["description"] = meta["description"]
    if control and all(d in dims for d in control) and control != [d for d in dims if d in EN13402_DIMENSIONS]:
        extra["designation_dims"] = control  # a choice of the designer's, not the default: kept
    return SizeChart.create(meta.get("name") or name or "chart", cu, dims, sizes_out, allowance, meta=extra)


_BY_LABEL = {pom_label(d).casefold(): d for d in EN13402_DIMENSIONS}


def _designation_control(name: str) -> list[str] | None:
    """The control dims `Size designation (Chest girth-Waist girth)` names (as `chart_to_rows` writes them),
    or None when it names something else (the row is derived: an edited one is not an error)."""
    inside = name[name.find("(") + 1: name.rfind(")")] if "(" in name and name.endswith(")") else ""
    dims = [_BY_LABEL.get(part.strip().casefold()) for part in inside.split("-")]
    return dims if dims and None not in dims and len(set(dims)) == len(dims) else None


def ungrade(increments: list[float], base: int) -> list[float]:
    """Values from a grade row of signed steps: v_base given; v_j = v_{j-1} + g_j above the base and
    v_j = v_{j+1} + g_j below it (a smaller size's step is negative: S = M + (-2))."""
    v = list(increments)
    for j in range(base + 1, len(v)):
        v[j] = v[j - 1] + increments[j]
    for j in range(base - 1, -1, -1):
        v[j] = v[j + 1] + increments[j]
    return v


def grade(values: list[float], base: int) -> list[float]:
    """The grade row of values (the inverse of `ungrade`)."""
    g = list(values)
    for j in range(len(values)):
        if j > base:
            g[j] = values[j] - values[j - 1]
        elif j < base:
            g[j] = values[j] - values[j + 1]
    return g


# ------------------------------------------------------------------------- chart -> rows
def chart_to_rows(chart: SizeChart, unit: str | None = None, layout: str = "values") -> list[list]:
    """The chart as spec-sheet rows (numbers as floats, text escaped against formula injection).

    `layout`: "values" (a value per size) or "grades" (point dims as grade rows from the base size:
    `meta["base_size"]`, else the middle size). In the chart's own unit the numbers are written
    exactly (the re-import is equal); in another unit they are rounded as the JSON export rounds them.
    """

    if layout not in ("values", "grades"):
        raise InputError(f"unknown spec-sheet layout {layout!r}: use values or grades")
    u = check_unit(unit or chart.unit)
    f = MM_PER_UNIT[chart.unit] / MM_PER_UNIT[u]

    def r(x):
        return float(x) if f == 1.0 else round(float(x) * f, _DECIMALS[u])

    labels = chart.labels
    base = chart.meta.get("base_size")
    base_i = labels.index(base) if base in labels else len(labels) // 2
    out = [["Chart", csv_text(" ".join(chart.name.split()))], ["Unit", u],
           ["Base size", csv_text(labels[base_i])]]
    if chart.meta.get("description"):
        out.append(["Description", csv_text(" ".join(str(chart.meta["description"]).split()))])
    out.append([])
    out.append(HEADER + [csv_text(lab) for lab in labels])
    points = chart.meta.get("points") or {}
    for d in chart.dims:
        code, label = csv_text(pom_code(d)), pom_label(d)
        lo = [s.ranges[d][0] for s in chart.sizes]
        hi = [s.ranges[d][1] for s in chart.sizes]
        a = chart.allowance[d]
        p = points.get(d) if isinstance(points, dict) else None
        if p is not None and not _point_matches(p, lo, hi, a, _DECIMALS[chart.unit]):
            p = None  # the chart was edited since: write what it is now
        if p is None and lo == hi:
            p = {"values": lo, "tol_minus": a, "tol_plus": 0.0, "ease": 0.0}
        if p is not None:
            vals = [r(v) for v in p["values"]]
            kind = "value"
            if layout == "grades":
                vals, kind = grade(vals, base_i), "grade"
            out.append([code, label, kind, u, r(p["tol_minus"]), r(p["tol_plus"]), r(p["ease"])] + vals)
        else:
            out.append([code, label, "min", u, r(a), 0.0, 0.0] + [r(v) for v in lo])
            out.append([code, label, "max", u, r(a), 0.0, 0.0] + [r(v) for v in hi])
    if any(s.representative for s in chart.sizes):
        out.append(["", "Representative", "", "", "", "", ""] + [csv_text(s.representative or "") for s in chart.sizes])
    designations = size_designations(chart)
    if designations[0] is not None:  # EN 13402-3: the control dims' body measures, whole cm (whatever `unit`)
        named = "Size designation (" + "-".join(pom_label(d) for d in designation_dims(chart)) + ")"
        out.append([DESIGNATION_CODE, named, "", "cm", "", "", ""] + designations)
    return out


GRADING_HEADER = ["Measurement", "Statistic", "Unit"]  # no "POM" word: an import reads the Spec sheet


def grading_rows(g: dict, unit: str, chart_name: str = "") -> list[list]:
    """A grading table (`sizing.grading.grading_table`, mm) as spec-sheet rows in `unit`: the people per size,
    then per measurement its mean, SD and grade (the step from the size before) per size; empty cells for None."""
    u = check_unit(unit)
    f, nd = MM_PER_UNIT[u], _DECIMALS[u]

    def r(x):
        return "" if x is None else round(float(x) / f, nd)

    sizes = list(g["sizes"])
    out = [["Chart", csv_text(" ".join(str(chart_name or g.get("chart_id", "")).split()))], ["Unit", u]]
    if g.get("dataset_id"):
        out.append(["Dataset", csv_text(str(g["dataset_id"]))])
    if g.get("n_bodies") is not None:
        out.append(["Bodies", int(g["n_bodies"])])
    out.append([])
    out.append(GRADING_HEADER + [csv_text(lab) for lab in sizes])
    out.append(["People", "n", ""] + [int(g["n"].get(lab, 0)) for lab in sizes])
    for m, t in g["measurements"].items():
        label = pom_label(m)
        for stat in ("mean", "sd", "grade"):
            out.append([label, stat, u] + [r(x) for x in t[stat]])
    return out


def grading_to_csv(g: dict, unit: str, chart_name: str = "", delimiter: str = ",", decimal: str = ".") -> str:
    """The grading table as CSV (`grading_rows`), with the delimiter and decimal mark asked for."""
    return _rows_to_csv(grading_rows(g, unit, chart_name), delimiter, decimal)


def _rows_to_csv(rows, delimiter: str, decimal: str) -> str:
    """Rows as CSV text: numbers written with the decimal mark, cells split by the delimiter."""
    delim, dec = _delimiter(delimiter), _decimal(decimal)
    buf = io.StringIO()
    w = csv.writer(buf, delimiter=delim, lineterminator="\n")
    for row in rows:
        w.writerow([format_number(c, dec) if isinstance(c, float) else c for c in row])
    return buf.getvalue()


def _point_matches(p, lo, hi, a, nd) -> bool:
    """Whether the chart's brackets are still those of its recorded points (up to the JSON contract's
    rounding to `nd` decimals, which a stored chart went through)."""
    tol = 0.5 * 10.0 ** -nd + 1e-9
    try:
        vals, tm, tp, e = p["values"], float(p["tol_minus"]), float(p["tol_plus"]), float(p["ease"])
        if len(vals) != len(lo):
            return False
        if tp == 0:
            return abs(a - tm) <= tol and all(abs(x - (v - e)) <= tol and abs(y - (v - e)) <= tol
                                              for x, y, v in zip(lo, hi, vals))
        return a == 0 and all(abs(x - (v - e - tm)) <= tol and abs(y - (v - e + tp)) <= tol
                              for x, y, v in zip(lo, hi, vals))
    except (KeyError, TypeError, ValueError):
        return False


# ------------------------------------------------------------------------- CSV
def chart_from_spec_csv(text: str, delimiter: str | None = None, decimal: str | None = None,
                        unit: str | None = None, name: str | None = None) -> SizeChart:
    """A chart from a spec-sheet CSV; the delimiter (`,` `;` tab) and decimal mark are detected unless given."""
    d0, m0 = sniff(text)
    delim = _delimiter(delimiter) if delimiter else d0
    dec = _decimal(decimal) if decimal else (m0 if delim != "," else ".")
    try:
        rows = list(csv.reader(io.StringIO(text), delimiter=delim))
    except csv.Error as exc:
        raise InputError(f"the spec-sheet CSV cannot be read: {exc}") from None
    return chart_from_rows(rows, unit=unit, name=name, decimal=dec)


def chart_to_spec_csv(chart: SizeChart, delimiter: str = ",", decimal: str = ".", unit: str | None = None,
                      layout: str = "values") -> str:
    """The chart as a spec-sheet CSV with the delimiter and decimal mark asked for."""
    return _rows_to_csv(chart_to_rows(chart, unit, layout), delimiter, decimal)


def _delimiter(d: str) -> str:
    d = {"tab": "\t", "\\t": "\t", "comma": ",", "semicolon": ";"}.get(str(d).lower(), str(d))
    if d not in (",", ";", "\t"):
        raise InputError(f"unknown CSV delimiter {d!r}: use ',' ';' or tab")
    return d


def _decimal(m: str) -> str:
    m = {"comma": ",", "point": ".", "dot": "."}.get(str(m).lower(), str(m))
    if m not in (".", ","):
        raise InputError(f"unknown decimal mark {m!r}: use '.' or ','")
    return m


# ------------------------------------------------------------------------- XLSX
def chart_to_xlsx(chart: SizeChart, unit: str | None = None, layout: str = "values",
                  grading: dict | None = None) -> bytes:
    """The chart as an XLSX workbook: a worksheet "Spec" in the spec-sheet layout (numbers as numbers) and,
    with `grading` (`sizing.grading.grading_table` on a population), a worksheet "Grading" (`grading_rows`)."""
    from openpyxl import Workbook
    from openpyxl.styles import Font

    wb = Workbook()
    ws = wb.active
    ws.title = "Spec"
    rows = chart_to_rows(chart, unit, layout)
    for row in rows:
        ws.append(row)
    header_row = next(i for i, r in enumerate(rows, 1) if r[:1] == ["POM code"])
    for c in ws[header_row]:
        c.font = Font(bold=True)
    ws.column_dimensions["B"].width = 22
    ws.freeze_panes = ws.cell(row=header_row + 1, column=len(HEADER) + 1)
    if grading is not None:
        gs = wb.create_sheet("Grading")
        rows = grading_rows(grading, unit or chart.unit, chart.name)
        for row in rows:
            gs.append(row)
        head = next(i for i, r in enumerate(rows, 1) if r[:1] == [GRADING_HEADER[0]])
        for c in gs[head]:
            c.font = Font(bold=True)
        gs.column_dimensions["A"].width = 22
        gs.freeze_panes = gs.cell(row=head + 1, column=len(GRADING_HEADER) + 1)
    buf = io.BytesIO()
    wb.save(buf)
    return buf.getvalue()


def check_xlsx_archive(data: bytes, max_uncompressed: int = XLSX_MAX_UNCOMPRESSED) -> None:
    """Refuse what is not an XLSX zip, or unpacks to more than `max_uncompressed` bytes, before openpyxl reads it.

    The members' declared sizes are summed from the central directory; zipfile stops a member at its
    declared size (and fails its CRC), so a member cannot unpack to more than it declares.
    """
    if len(data) > XLSX_MAX_BYTES:
        raise InputError(f"the XLSX file is {len(data) / 1e6:.1f} MB: a size chart's workbook may take at most "
                         f"{XLSX_MAX_BYTES // 1_000_000} MB")
    bio = io.BytesIO(data)
    if not zipfile.is_zipfile(bio):
        raise InputError("the file is not an XLSX workbook (an XLSX is a zip archive; this is not one)")
    try:
        with zipfile.ZipFile(bio) as zf:
            infos = zf.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError) as exc:
        raise InputError(f"the XLSX workbook is a damaged zip archive ({exc})") from None
    if len(infos) > XLSX_MAX_MEMBERS:
        raise InputError(f"the XLSX archive has {len(infos)} members: a workbook has a few dozen")
    total = sum(i.file_size for i in infos)
    if total > max_uncompressed:
        raise InputError(f"the XLSX archive unpacks to {total / 1e6:.0f} MB, over the "
                         f"{max_uncompressed / 1e6:.0f} MB a size chart's workbook may take: refused unread")
    if not any(i.filename == "xl/workbook.xml" for i in infos):
        raise InputError("the zip archive is not an XLSX workbook: it has no xl/workbook.xml")


def xlsx_rows(data: bytes, max_uncompressed: int = XLSX_MAX_UNCOMPRESSED) -> list[list]:
    """The cells of the first worksheet with a POM header (else the first worksheet), bounded in size."""
    check_xlsx_archive(data, max_uncompressed)
    try:
        from openpyxl import load_workbook

        wb = load_workbook(io.BytesIO(data), read_only=True, data_only=True)
    except Exception as exc:  # openpyxl raises many kinds (KeyError, InvalidFileException, XML errors...)
        raise InputError(f"the XLSX workbook cannot be read ({type(exc).__name__}: {str(exc)[:200]})") from None
    try:
        sheets = []
        for ws in wb.worksheets[:20]:
            rows = [list(r) for r in ws.iter_rows(max_row=MAX_ROWS + 1, max_col=MAX_SIZES + 20, values_only=True)]
            if any(any(isinstance(c, str) and _norm(c).startswith(("pom", "point")) for c in r) for r in rows):
                return rows
            sheets.append(rows)
    except Exception as exc:
        raise InputError(f"the XLSX workbook cannot be read ({type(exc).__name__}: {str(exc)[:200]})") from None
    finally:
        wb.close()
    if not sheets:
        raise InputError("the XLSX workbook has no worksheet")
    return sheets[0]


def chart_from_xlsx(data: bytes, unit: str | None = None, name: str | None = None) -> SizeChart:
    """A chart from an XLSX workbook in the spec-sheet layout (numbers, or text such as '34 1/2' or '34,5')."""
    rows = xlsx_rows(data)
    # text cells with a decimal comma: a workbook written where ',' is the decimal mark
    dec = "," if any(isinstance(c, str) and "," in c and c.strip()[:1].isdigit()
                     and all(ch.isdigit() or ch in ", /" for ch in c.strip()) for r in rows for c in r) else "."
    return chart_from_rows(rows, unit=unit, name=name, decimal=dec)
