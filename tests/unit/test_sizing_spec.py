"""Size charts as PLM spec sheets: CSV (`,`/`;`, decimal point/comma, inch fractions), XLSX, POM codes,
ASTM-style point charts evaluated on ANSUR II with their tolerance."""

from __future__ import annotations

import csv
import io
import time
import zipfile

import pytest

from bodyatlas.body.names import MEASUREMENTS, REPORTED_MEASUREMENTS
from bodyatlas.sizing.evaluate import evaluate_chart
from bodyatlas.sizing.io import builtin_chart, chart_from_csv, chart_from_dict, read_chart, read_population
from bodyatlas.sizing.pom import ISO_8559_1, POM_TABLE, name_for_code, pom_code
from bodyatlas.sizing.spec import (XLSX_MAX_UNCOMPRESSED, chart_from_spec_csv, chart_from_xlsx, chart_to_rows,
                                   chart_to_spec_csv, chart_to_xlsx, parse_length, sniff)

# An ASTM D6240-style men's shirt point table: one body value per size per POM, tolerance ±, the chest as a
# garment measurement with 4 in of ease, graded from the base size M; `;`, decimal commas, fractions, a cm row.
ASTM_SHEET = """\
Chart;astm-men-shirt
Unit;in
Base size;M
POM code;POM;Type;Unit;Tol ±;Ease;S;M;L;XL;XXL
5.3.2;Neck girth;value;in;0,5;0;14 1/2;15½;16 1/2;17-1/2;18 1/2
5.3.4;Chest girth;grade;in;2;4;-4;46;4;4;4
5.3.10;Waist girth;value;cm;5;0;81;91;101;111;121
"""
# The same brackets in mm, written out by hand (body = garment - ease; [v - tol, v + tol]).
NECK_MM = [((v - 0.5) * 25.4, (v + 0.5) * 25.4) for v in (14.5, 15.5, 16.5, 17.5, 18.5)]
CHEST_MM = [((v - 2) * 25.4, (v + 2) * 25.4) for v in (38, 42, 46, 50, 54)]
WAIST_MM = [((v - 5) * 10, (v + 5) * 10) for v in (81, 91, 101, 111, 121)]


def _point_chart():
    return chart_from_spec_csv(ASTM_SHEET)


def test_numbers_fractions_and_decimal_marks():
    cases = {"34 1/2": 34.5, "34½": 34.5, "34-1/2": 34.5, "34 - 1/2": 34.5, "-1/4": -0.25, "1/8": 0.125,
             "⅜": 0.375, "12.25": 12.25, ".5": 0.5, 36: 36.0, 2.5: 2.5, "+2": 2.0, "−3": -3.0}
    for text, want in cases.items():
        assert parse_length(text) == pytest.approx(want), text
    assert parse_length("34,5", ",") == 34.5 and parse_length(" ", ",") is None
    with pytest.raises(ValueError, match="decimal comma"):
        parse_length("34,5")
    for bad in ("abc", "1/0", "3e5", "inf", "nan", "1.2.3", "1,234.5", "34 1/2/3", "12.5 1/2", "½½", "x/2"):
        with pytest.raises(ValueError):
            parse_length(bad, ",")


def test_parsing_stays_linear_on_hostile_cells():
    # long cells are refused before any scan; a 1 MB file of them answers in well under a second
    for cell in ("1 " * 50_000 + "/", "9" * 100_000, " /" * 50_000, "1-" * 50_000 + "1/2"):
        t = time.perf_counter()
        with pytest.raises(ValueError, match="not a number|character"):
            parse_length(cell)
        assert time.perf_counter() - t < 0.05
    sheet = ASTM_SHEET.replace("14 1/2", "1 " * 60_000 + "/2")  # under the csv module's 131,072-character field
    t = time.perf_counter()
    with pytest.raises(ValueError, match="size 'S'"):
        chart_from_spec_csv(sheet)
    assert time.perf_counter() - t < 1.0


def test_delimiter_and_decimal_are_detected_or_given():
    assert sniff(ASTM_SHEET) == (";", ",")
    comma = chart_to_spec_csv(builtin_chart("brand-a"))
    assert sniff(comma) == (",", ".")
    tab = chart_to_spec_csv(builtin_chart("brand-a"), delimiter="tab", decimal=",")
    assert sniff(tab) == ("\t", ",") and chart_from_spec_csv(tab) == builtin_chart("brand-a")
    # a comma-delimited sheet with quoted decimal commas needs the option, and says so
    quoted = comma.replace("13.5", '"13,5"')
    with pytest.raises(ValueError, match="decimal comma"):
        chart_from_spec_csv(quoted)
    assert chart_from_spec_csv(quoted, decimal=",") == builtin_chart("brand-a")
    # an explicit wrong delimiter finds no header
    with pytest.raises(ValueError, match="header"):
        chart_from_spec_csv(ASTM_SHEET, delimiter=",")


def test_point_table_brackets_tolerance_ease_grades_and_units():
    c = _point_chart()
    assert c.name == "astm-men-shirt" and c.unit == "in" and c.labels == ["S", "M", "L", "XL", "XXL"]
    assert c.dims == ("neck_girth", "chest_girth", "waist_girth")
    for k, s in enumerate(c.sizes):
        for d, want in zip(c.dims, (NECK_MM, CHEST_MM, WAIST_MM)):
            lo, hi = s.ranges[d]
            assert (lo * 25.4, hi * 25.4) == pytest.approx(want[k]), (s.label, d)
    assert c.allowance == {d: 0.0 for d in c.dims}
    assert c.meta["base_size"] == "M" and c.meta["points"]["chest_girth"]["ease"] == 4
    # written back as it came: the chest as grades from M with its ease, the others as values
    rows = chart_to_rows(c, layout="grades")
    chest = next(r for r in rows if r[:1] == ["5.3.4"])
    assert chest[2:7] == ["grade", "in", 2.0, 2.0, 4.0] and chest[7:] == pytest.approx([-4, 46, 4, 4, 4])


def test_exported_xlsx_and_csv_reimport_equal(tmp_path):
    point = _point_chart()
    opt = chart_from_dict({"name": "opt, =cmd", "unit": "cm", "dims": ["chest_girth", "stature"],
                           "allowance": {"chest_girth": 1.25, "stature": 0},
                           "sizes": [{"label": "-1", "ranges": {"chest_girth": [90.1, 95.7], "stature": [160, 171.3]},
                                      "representative": "=bodies/a.ply"},
                                     {"label": "2", "ranges": {"chest_girth": [95.7, 101.9], "stature": [165, 180]},
                                      "representative": "bodies/b.ply"}]})
    for chart in (builtin_chart("brand-a"), builtin_chart("brand-b"), point, opt):
        x = chart_to_xlsx(chart)
        assert chart_from_xlsx(x) == chart, chart.name
        p = tmp_path / "c.xlsx"
        p.write_bytes(x)
        assert read_chart(p) == chart and read_chart(x) == chart
        for delim, dec in ((",", "."), (";", ","), (";", "."), ("\t", ",")):
            text = chart_to_spec_csv(chart, delimiter=delim, decimal=dec)
            assert chart_from_spec_csv(text) == chart, (chart.name, delim, dec)
            assert chart_from_csv(text) == chart  # the seed-CSV entry point recognises a spec sheet
        graded = chart_from_spec_csv(chart_to_spec_csv(chart, layout="grades"))
        for a, b in zip(graded.sizes, chart.sizes):
            for d in chart.dims:
                assert a.ranges[d] == pytest.approx(b.ranges[d])
    # text cells are kept as text: no formula in the workbook
    from openpyxl import load_workbook

    ws = load_workbook(io.BytesIO(chart_to_xlsx(opt))).active
    assert not any(c.data_type == "f" for row in ws.iter_rows() for c in row)
    assert ws["B1"].value == "opt, =cmd"


def test_pom_codes_on_every_measurement_and_in_the_export():
    names = MEASUREMENTS + REPORTED_MEASUREMENTS
    codes = [pom_code(n) for n in names]
    assert set(POM_TABLE) == set(names) and len(set(codes)) == len(codes)
    for n in names:
        assert name_for_code(pom_code(n)) == n
    for n, clause in ISO_8559_1.items():
        assert pom_code(n) == clause and name_for_code(f"ISO 8559-1 {clause}") == n
    rows = chart_to_rows(builtin_chart("brand-b"))
    header = next(i for i, r in enumerate(rows) if r[:1] == ["POM code"])
    assert rows[-1][0] == "EN 13402-3"  # the sizes' designations (test_sizing_designation.py), after the POMs
    assert {r[0] for r in rows[header + 1:-1]} == {pom_code(d) for d in builtin_chart("brand-b").dims}
    assert "5.3.4" in {r[0] for r in rows[header + 1:]}
    # a sheet may name a POM by code only, by name only, or by a common word
    by_name = ASTM_SHEET.replace("5.3.2;Neck girth", ";Collar").replace("5.3.4;", ";")
    assert chart_from_spec_csv(by_name) == _point_chart()


def test_point_table_on_ansur_matches_an_independent_count(ansur_dir):
    path = ansur_dir / "ANSUR_II_MALE_train.csv"
    c = _point_chart()
    ev = evaluate_chart(c, read_population(path))
    with open(path, newline="", encoding="utf-8-sig") as f:
        people = [(float(r["neckcircumference"]), float(r["chestcircumference"]), float(r["waistcircumference"]))
                  for r in csv.DictReader(f)]
    counts = [0] * 5
    for neck, chest, waist in people:
        for k in range(5):
            if (NECK_MM[k][0] <= neck <= NECK_MM[k][1] and CHEST_MM[k][0] <= chest <= CHEST_MM[k][1]
                    and WAIST_MM[k][0] <= waist <= WAIST_MM[k][1]):
                counts[k] += 1
                break
    assert ev.n == len(people) > 2000
    assert list(ev.per_size.values()) == counts
    assert ev.fit == pytest.approx(sum(counts) / len(people), abs=0)
    assert 0.1 < ev.fit < 0.9  # a real test: neither everyone nor nobody
    # the tolerance matters: halved, fewer fit
    tight = chart_from_spec_csv(ASTM_SHEET.replace(";0,5;0;", ";0,25;0;").replace(";2;4;", ";1;4;"))
    assert evaluate_chart(tight, read_population(path)).fit < ev.fit


def test_tolerance_minus_is_the_allowance_under_its_new_name():
    d = builtin_chart("brand-a").to_dict()
    renamed = {**d, "tolerance_minus": d.pop("allowance")}
    assert chart_from_dict(renamed) == builtin_chart("brand-a")
    with pytest.raises(ValueError, match="both allowance and tolerance_minus"):
        chart_from_dict({**renamed, "allowance": {"neck_girth": 9}})
    # the spec sheet's Tol - and the old "Allowance" column are the same thing
    text = chart_to_spec_csv(builtin_chart("brand-a")).replace("Tol -", "Allowance")
    assert chart_from_spec_csv(text) == builtin_chart("brand-a")


def test_bad_sheets_are_refused_with_a_sentence():
    cases = [
        (ASTM_SHEET.replace("Base size;M\n", ""), "base size"),
        (ASTM_SHEET.replace("Base size;M", "Base size;Q"), "not one of its sizes"),
        (ASTM_SHEET.replace("5.3.2;Neck girth", "9.9.9;Elbow"), "unknown dim"),
        (ASTM_SHEET.replace(";value;in;0,5", ";median;in;0,5"), "not value, min, max or grade"),
        (ASTM_SHEET.replace(";value;cm;", ";value;ft;"), "unknown unit"),
        (ASTM_SHEET.replace("18 1/2", ""), "no value for size 'XXL'"),
        (ASTM_SHEET.replace(";XXL", ";M"), "two columns"),
        (ASTM_SHEET.replace("0,5;0;14", "-0,5;0;14"), "negative"),
        ("POM;Type\nChest;value\n", "no size columns"),
        ("Chart;x\n", "no header row"),
        (ASTM_SHEET.replace("Unit;in\n", "").replace(";in;", ";;").replace(";cm;", ";;"), "does not say its unit"),
    ]
    for text, words in cases:
        with pytest.raises(ValueError, match=words):
            chart_from_spec_csv(text)


def _zip(members: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def test_bad_xlsx_files_are_refused_before_or_while_reading():
    good = chart_to_xlsx(builtin_chart("brand-a"))
    bomb = _zip({"xl/workbook.xml": "<x/>", "xl/worksheets/sheet1.xml": b"\0" * (XLSX_MAX_UNCOMPRESSED + 1)})
    assert len(bomb) < 100_000  # 20 MB of zeros compress to ~20 kB
    cases = [
        (b"not a workbook at all", "not an XLSX workbook"),
        (good[: len(good) // 2], "not an XLSX|damaged"),
        (_zip({"hello.txt": "hi"}), "no xl/workbook.xml"),
        (_zip({"xl/workbook.xml": "<<not xml", "[Content_Types].xml": "<<"}), "cannot be read"),
        (bomb, "unpacks to"),
    ]
    for data, words in cases:
        t = time.perf_counter()
        with pytest.raises(ValueError, match=words):
            chart_from_xlsx(data)
        assert time.perf_counter() - t < 2.0
    # a workbook whose sheet is not a spec sheet
    from openpyxl import Workbook

    wb = Workbook()
    wb.active.append(["hello", "world"])
    buf = io.BytesIO()
    wb.save(buf)
    with pytest.raises(ValueError, match="no header row"):
        chart_from_xlsx(buf.getvalue())
    # a date where a number should be (a spreadsheet turned 1/2 into a date)
    import datetime

    wb = Workbook()
    for r in [["Unit", "in"], ["POM code", "POM", "Tol ±", "S"], ["5.3.4", "Chest", 1, datetime.date(2026, 1, 2)]]:
        wb.active.append(r)
    buf = io.BytesIO()
    wb.save(buf)
    with pytest.raises(ValueError, match="not a number but a datetime"):
        chart_from_xlsx(buf.getvalue())


def test_a_stored_point_chart_exports_its_points_and_reimports_equal():
    # what the API stores is the chart's JSON (the contract's decimals); its spec sheet keeps the point form
    c = _point_chart()
    stored = chart_from_dict(c.to_dict())  # rounded to 4 decimals of an inch (the waist was given in cm)
    assert stored != c and all(a.ranges[d] == pytest.approx(b.ranges[d], abs=1e-4)
                               for a, b in zip(stored.sizes, c.sizes) for d in c.dims)
    rows = chart_to_rows(stored)
    assert [r[2] for r in rows if r[:1] in (["5.3.2"], ["5.3.4"], ["5.3.10"])] == ["value"] * 3
    assert chart_from_xlsx(chart_to_xlsx(stored)) == c == chart_from_spec_csv(chart_to_spec_csv(stored, ";", ","))


def test_cli_export_import_and_evaluate_a_spec_sheet(tmp_path, capsys, ansur_dir):
    import json

    from bodyatlas.cli import main

    x = tmp_path / "a.xlsx"
    assert main(["chart", "export", "--chart", "brand-a", "--format", "xlsx", "--out", str(x)]) == 0
    assert read_chart(x) == builtin_chart("brand-a")
    capsys.readouterr()
    assert main(["chart", "export", "--chart", "brand-a", "--format", "csv", "--delimiter", ";", "--decimal", ","]) == 0
    out = capsys.readouterr().out
    assert "5.3.2;Neck girth;min;in;0,5;0;0;13;14" in out
    sheet = tmp_path / "astm.csv"
    sheet.write_text(ASTM_SHEET, encoding="utf-8")
    js = tmp_path / "astm.json"
    assert main(["chart", "import", "--file", str(sheet), "--out", str(js), "--json"]) == 0
    assert chart_from_dict(json.loads(js.read_text())) == chart_from_dict(_point_chart().to_dict())
    capsys.readouterr()
    pop = str(ansur_dir / "ANSUR_II_MALE_train.csv")
    assert main(["chart", "evaluate", "--chart", str(sheet), "--population", pop, "--json"]) == 0
    fit = json.loads(capsys.readouterr().out)["fit"]
    assert fit == evaluate_chart(_point_chart(), read_population(pop)).fit
    # bad input: a sentence and a non-zero exit, no traceback
    bad = tmp_path / "bad.xlsx"
    bad.write_bytes(b"PK\x03\x04junk")
    assert main(["chart", "import", "--file", str(bad)]) != 0
    assert "not an XLSX workbook" in capsys.readouterr().err
    assert main(["chart", "export", "--chart", "brand-a", "--format", "xlsx"]) == 2


def test_cli_reads_the_minus_tolerance_under_both_names(tmp_path, capsys, ansur_dir):
    import json

    from bodyatlas.cli import main

    women = str(ansur_dir / "ANSUR_II_FEMALE_train.csv")
    charts = []
    for flag in ("--tolerance-minus", "--allowance"):
        out = tmp_path / f"{flag.strip('-')}.json"
        assert main(["chart", "derive", "--population", women, "--clusters", "3", "--dims", "chest_girth,waist_girth",
                     flag, "1.5,2", "--unit", "in", "--out", str(out)]) == 0
        charts.append(json.loads(out.read_text()))
    assert charts[0] == charts[1] and charts[0]["allowance"] == {"chest_girth": 1.5, "waist_girth": 2}
