"""Size charts in and out: the JSON contract, CSV in the seed's Tables 4-6 layout, built-in charts.

JSON (design notes):

    {"name": "example", "unit": "in", "dims": ["chest_girth", "waist_girth"],
     "allowance": {"chest_girth": 2, "waist_girth": 2},
     "sizes": [{"label": "M", "ranges": {"chest_girth": [38, 40], "waist_girth": [32, 34]}}]}

A size may also carry "representative" (a body id or mesh path); a chart may carry
"description" and "meta" (provenance: method, training fit, cluster sizes...).

CSV (the seed's Tables 4 and 5): one column per size, a row per dim's min and max, and an
optional allowance column; metadata in leading `# key: value` lines:

    # name: brand-a
    # unit: in
    dim,XS,S,M,...,allowance
    neck_girth (min),13,14,15,...,0.5
    neck_girth (max),13.5,14.5,15.5,...,0.5
    sleeve_length,32,32.5,34,...,1.5          <- one row: a single value per size (min = max)
    representative,bodies/a.ply,...           <- optional: each size's representative body

Also read: Table 6's layout (the dim in the first cell, `Min`/`Max` in the second), the
seed's names (Neck, Sleeve, Chest, Waist, Hip...), a unit in the header's first cell
("Inches", "cm"), and "# of people ..." rows, which are ignored.

Populations for evaluation: a measurement CSV (`bodyatlas.body.tables`) or a
`bodyatlas synth` output folder (DIR/population.json, bodies[].achieved in mm).
"""

from __future__ import annotations

import csv
import io
import json
import re
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from bodyatlas.body.names import CANONICAL_MEASUREMENTS
from bodyatlas.body.tables import PopulationTable, SkippedRow, normalise_gender, read_population_table
from bodyatlas.sizing.labels import DIM_ALIASES, csv_text, split_min_max, unquote as _unquote  # noqa: F401
from bodyatlas.sizing.labels import canonical_dim as _canonical_dim
from bodyatlas.sizing.model import SizeChart, chart_from_dict, chart_to_dict  # noqa: F401 - the JSON contract, re-exported
from bodyatlas.errors import InputError

BUILTIN_CHARTS = ("brand-a", "brand-b")

UNIT_WORDS = {"in": "in", "inch": "in", "inches": "in", "cm": "cm", "centimetres": "cm", "centimeters": "cm",
              "mm": "mm", "millimetres": "mm", "millimeters": "mm"}


def builtin_chart(name: str) -> SizeChart:
    """One of the built-in charts: 'brand-a' (the seed's Table 4) or 'brand-b' (Table 5)."""
    key = str(name).strip().lower().replace("_", "-").replace(" ", "-")
    return _builtin(key)


@lru_cache(maxsize=None)
def _builtin(key: str) -> SizeChart:  # compiled once: recommend calls stay cheap
    if key not in BUILTIN_CHARTS:
        raise InputError(f"unknown built-in chart {key!r}: use one of {', '.join(BUILTIN_CHARTS)} or a chart file")
    text = resources.files("bodyatlas.sizing").joinpath("charts", f"{key}.json").read_text(encoding="utf-8")
    return chart_from_dict(json.loads(text))


def read_chart(source, unit: str | None = None) -> SizeChart:
    """A chart from a built-in name, a .json/.csv/.xlsx path, a dict, JSON/CSV text or XLSX bytes."""
    if isinstance(source, SizeChart):
        return source
    if isinstance(source, dict):
        return chart_from_dict(source)
    if isinstance(source, (bytes, bytearray)):
        if bytes(source[:4]) == b"PK\x03\x04":  # a zip: an XLSX workbook
            from bodyatlas.sizing.spec import chart_from_xlsx

            return chart_from_xlsx(bytes(source), unit=unit)
        source = bytes(source).decode("utf-8-sig")
    if isinstance(source, Path) or (isinstance(source, str) and "\n" not in source and len(source) < 4096):
        text_src = str(source).strip()
        if text_src.lower().replace("_", "-") in BUILTIN_CHARTS:
            return builtin_chart(text_src)
        p = Path(text_src)
        if p.is_file() and p.suffix.lower() == ".xlsx":
            from bodyatlas.sizing.spec import XLSX_MAX_BYTES, chart_from_xlsx

            if p.stat().st_size > XLSX_MAX_BYTES:
                raise InputError(f"{p} is over {XLSX_MAX_BYTES // 1_000_000} MB: a size chart's workbook is tens of kB")
            return chart_from_xlsx(p.read_bytes(), unit=unit, name=p.stem)
        if p.is_file():
            text = p.read_text(encoding="utf-8-sig")
            if p.suffix.lower() == ".csv":
                return chart_from_csv(text, unit=unit, name=p.stem)
            return _chart_from_json_text(text, str(p))
        if isinstance(source, Path) or text_src.lower().endswith((".json", ".csv", ".xlsx")) or "{" not in text_src:
            raise FileNotFoundError(f"no chart file {text_src!r} (and it is not a built-in chart: "
                                    f"{', '.join(BUILTIN_CHARTS)})")
    text = str(source)
    if text.lstrip().startswith("{"):
        return _chart_from_json_text(text, "the chart")
    return chart_from_csv(text, unit=unit)


def json_document(text: str, where) -> object:
    """`text` parsed as JSON, or InputError: "WHERE is not valid JSON (line N: the parser's reason)"."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where} is not valid JSON (line {exc.lineno}: {exc.msg})") from None


def _chart_from_json_text(text: str, where: str) -> SizeChart:
    return chart_from_dict(json_document(text, where))


def write_chart(chart: SizeChart, path, unit: str | None = None) -> Path:
    """Write a chart as JSON, as CSV (the seed's layout) when the path ends in .csv, as an XLSX spec sheet for .xlsx."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.suffix.lower() == ".xlsx":
        from bodyatlas.sizing.spec import chart_to_xlsx

        p.write_bytes(chart_to_xlsx(chart, unit))
    elif p.suffix.lower() == ".csv":
        p.write_text(chart_to_csv(chart, unit), encoding="utf-8")
    else:
        from bodyatlas.sizing.designation import with_designations  # the EN 13402-3 fields, additive

        p.write_text(json.dumps(with_designations(chart_to_dict(chart, unit), chart), indent=2) + "\n",
                     encoding="utf-8")
    return p


# ------------------------------------------------------------------------- CSV
def _one_line(value) -> str:
    return " ".join(str(value).split())  # a newline in a name must not start a row of its own


def chart_to_csv(chart: SizeChart, unit: str | None = None) -> str:
    """The chart in the seed's Table 4/5 layout (a single row for dims whose min = max in every size).

    Text cells (labels, representatives, the name) are escaped against formula injection (`csv_text`).
    """
    d = chart_to_dict(chart, unit)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    # metadata rows are single CSV cells starting with '#' (quoted when they hold a comma): never a formula
    w.writerow([f"# name: {_one_line(d['name'])}"])
    w.writerow([f"# unit: {d['unit']}"])
    if d.get("description"):
        w.writerow([f"# description: {_one_line(d['description'])}"])
    w.writerow(["dim"] + [csv_text(s["label"]) for s in d["sizes"]] + ["allowance"])
    for dim in d["dims"]:
        lo = [s["ranges"][dim][0] for s in d["sizes"]]
        hi = [s["ranges"][dim][1] for s in d["sizes"]]
        a = d["allowance"][dim]
        if lo == hi:
            w.writerow([dim] + lo + [a])
        else:
            w.writerow([f"{dim} (min)"] + lo + [a])
            w.writerow([f"{dim} (max)"] + hi + [a])
    if any(s.get("representative") for s in d["sizes"]):
        w.writerow(["representative"] + [csv_text(s.get("representative") or "") for s in d["sizes"]] + [""])
    return buf.getvalue()


def chart_from_csv(text: str, unit: str | None = None, name: str | None = None) -> SizeChart:
    """Read a chart in the seed's Tables 4-6 layout (see the module docstring), or a spec sheet.

    A CSV with a `POM` / `POM code` header is a PLM spec sheet (`sizing/spec.py`: `,` or `;`, decimal
    point or comma, inch fractions, point values with tolerance ±).
    """
    from bodyatlas.sizing.spec import chart_from_spec_csv, is_spec_sheet

    if is_spec_sheet(text):
        return chart_from_spec_csv(text, unit=unit, name=name)
    meta = {}
    body_lines = []
    for line in text.splitlines():
        s = line.strip()
        if s.startswith('"#'):  # a metadata row written as one quoted cell (it holds a comma or a quote)
            try:
                s = next(csv.reader([s]))[0].strip()
            except (csv.Error, StopIteration, IndexError):
                pass
        m = re.match(r"#\s*(name|unit|description)\s*:\s*(.*)$", s, re.I)
        if m:
            meta[m.group(1).lower()] = m.group(2).strip()
            continue
        if s.startswith("#") or not s.strip(", "):
            continue
        body_lines.append(line)
    try:
        rows = [[c.strip() for c in r] for r in csv.reader(io.StringIO("\n".join(body_lines)))]
    except csv.Error as exc:  # e.g. a cell over the csv module's field limit (131,072 characters)
        raise InputError(f"the chart CSV cannot be read: {exc}") from None
    rows = [r for r in rows if any(r) and not r[0].startswith("#") and not r[0].lower().startswith(("% ", "%outl"))]
    if not rows:
        raise InputError("the chart CSV is empty: it needs a header row of size labels and rows of min/max values")
    header = rows[0]
    first = header[0].lower()
    u = unit or meta.get("unit")
    for word, uu in UNIT_WORDS.items():
        if u is None and re.search(rf"\b{word}\b", first):
            u = uu
    if u is None:
        raise InputError("the chart CSV does not say its unit: add a '# unit: in' line (in, cm or mm)")
    u = UNIT_WORDS.get(str(u).strip().lower(), str(u).strip().lower())
    # Table 6: header "", "Cluster ID", labels...; rows "Chest", "Min", values...
    two_col = len(rows) > 1 and len(rows[1]) > 1 and rows[1][1].lower() in ("min", "max")
    start = 2 if two_col else 1
    cols = [_unquote(c) for c in header[start:]]
    allow_col = None
    for j, c in enumerate(cols):
        if "allowance" in c.lower() or c.lower().replace(" ", "") in ("tol-", "tolerance-", "tolerance_minus"):
            allow_col = j
    labels = [c for j, c in enumerate(cols) if j != allow_col]
    while labels and not labels[-1]:
        labels.pop()
    if not labels:
        raise InputError("the chart CSV has no sizes: its header row needs one column per size label")
    dims, lo, hi, allowance = [], {}, {}, {}
    reps = {}
    current = None
    for r in rows[1:]:
        if r[0].strip().lower() == "representative":  # optional row: a body id or mesh per size
            reps = {lab: _unquote(v) for lab, v in zip(labels, r[start:start + len(labels)]) if v}
            continue
        if two_col:
            if r[0]:
                current = _canonical_dim(r[0])
            if current is None:
                raise InputError("the chart CSV has a Min/Max row before any dim name")
            which = r[1].lower()
            dim = current
        else:
            name, which = split_min_max(r[0])
            dim = _canonical_dim(name)
        vals = r[start:]
        a = None
        if allow_col is not None:
            a = vals[allow_col] if allow_col < len(vals) else ""
            vals = [v for j, v in enumerate(vals) if j != allow_col]
        vals = vals[:len(labels)]
        if len(vals) < len(labels) or any(v == "" for v in vals):
            raise InputError(f"the chart CSV row {r[0] or dim!r} does not give a value for every size")
        nums = []
        for v, lab in zip(vals, labels):
            try:
                nums.append(float(v))
            except ValueError:
                raise InputError(f"the chart CSV: {dim} of size {lab!r} is not a number: {v!r}") from None
        if dim not in dims:
            dims.append(dim)
        if which in ("min", "both"):
            if dim in lo:
                raise InputError(f"the chart CSV gives the min of {dim} twice")
            lo[dim] = nums
        if which in ("max", "both"):
            if dim in hi:
                raise InputError(f"the chart CSV gives the max of {dim} twice")
            hi[dim] = nums
        if a not in (None, ""):
            try:
                allowance[dim] = float(a)
            except ValueError:
                raise InputError(f"the chart CSV: the allowance of {dim} is not a number: {a!r}") from None
    for d in dims:
        if d not in lo or d not in hi:
            raise InputError(f"the chart CSV gives only the {'max' if d in hi else 'min'} of {d}")
    sizes = [{"label": lab, "ranges": {d: [lo[d][i], hi[d][i]] for d in dims}, "representative": reps.get(lab)}
             for i, lab in enumerate(labels)]
    extra = {"description": meta["description"]} if "description" in meta else None
    return SizeChart.create(meta.get("name") or name or "chart", u, dims, sizes, allowance, meta=extra)


# ------------------------------------------------------------------------- populations
def read_population(source, unit: str | None = None, gender: str | None = None) -> PopulationTable:
    """A population in mm from a measurement CSV or a `bodyatlas synth` folder (DIR/population.json).

    Bodies of a synth folder use their `achieved` measurements; bodies missing one are
    reported in `.skipped`. `gender` keeps only that gender. Bytes are a CSV's content (stdin).
    """
    p = Path(source) if not isinstance(source, (bytes, bytearray)) else None
    if p is None:
        table = read_population_table(bytes(source), unit=unit)
    elif p.is_dir() or p.name == "population.json":
        pj = p / "population.json" if p.is_dir() else p
        if not pj.is_file():
            raise FileNotFoundError(f"{p} has no population.json: give a measurement CSV or a `bodyatlas synth` folder")
        data = json_document(pj.read_text(encoding="utf-8"), pj)
        bodies = data.get("bodies") if isinstance(data, dict) else None
        if not isinstance(bodies, list):
            raise InputError(f"{pj} has no 'bodies' list")
        names = [m for m in CANONICAL_MEASUREMENTS if any(m in (b.get("achieved") or {}) for b in bodies)]
        ids, genders, rows, skipped = [], [], [], []
        vals = {m: [] for m in names}
        for n, b in enumerate(bodies, start=1):
            ach = b.get("achieved") or {}
            try:
                row = {m: float(ach[m]) for m in names}
            except (KeyError, TypeError, ValueError):
                missing = next((m for m in names if not isinstance(ach.get(m), (int, float))), "a measurement")
                skipped.append(SkippedRow(n, f"body {b.get('id', n)} has no achieved {missing}"))
                continue
            for m in names:
                vals[m].append(row[m])
            ids.append(str(b.get("id", n)))
            genders.append(normalise_gender(b.get("gender")))
            rows.append(n)
        table = PopulationTable(ids=ids, genders=genders, values={m: np.asarray(v, float) for m, v in vals.items()},
                                skipped=skipped, rows=rows, layout="bodies")
        kept = set(rows)
        folder = pj.parent  # mesh paths in population.json are relative to its folder
        table.extra["mesh"] = np.asarray([str(folder / b["mesh"]) if b.get("mesh") else str(b.get("id", i))
                                          for i, b in enumerate(bodies, 1) if i in kept], dtype=object)
    elif p.is_file():
        table = read_population_table(p, unit=unit)
    else:
        raise FileNotFoundError(f"no population {str(source)!r}: give a measurement CSV or a `bodyatlas synth` folder")
    if gender:
        g = normalise_gender(gender)
        if g is None:
            raise InputError(f"unknown gender {gender!r}: use male or female")
        table = table.by_gender(g)
        if not len(table):
            raise InputError(f"the population has nobody of gender {g}")
    return table
