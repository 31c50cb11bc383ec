"""EN 13402-3 size designations: each size's control dimensions' body measures in whole cm, primary first,
joined with "-"; in the chart JSON of the API (additive fields) and in the spec-sheet export (CSV, XLSX)."""

from __future__ import annotations

import pytest

from bodyatlas.errors import InputError
from bodyatlas.sizing.designation import designation_dims, designation_values_cm, size_designations
from bodyatlas.sizing.io import builtin_chart
from bodyatlas.sizing.model import chart_from_dict
from bodyatlas.sizing.spec import (DESIGNATION_CODE, chart_from_spec_csv, chart_from_xlsx, chart_to_rows,
                                   chart_to_spec_csv, chart_to_xlsx)

JACKET = {"name": "men's jackets", "unit": "cm", "dims": ["chest_girth", "waist_girth", "sleeve_length"],
          "sizes": [{"label": "48", "ranges": {"chest_girth": [94, 98], "waist_girth": [78, 82],
                                               "sleeve_length": [84, 88]}},
                    {"label": "50", "ranges": {"chest_girth": [98, 102], "waist_girth": [82, 86],
                                               "sleeve_length": [86, 90]}}]}
DRESS = {"name": "dresses", "unit": "cm", "dims": ["hip_girth", "chest_girth", "waist_girth"],
         "meta": {"designation_dims": ["chest_girth", "waist_girth", "hip_girth"]},  # bust primary (EN 13402-2)
         "sizes": [{"label": "38", "ranges": {"hip_girth": [94, 98], "chest_girth": [90, 94], "waist_girth": [66, 70]}},
                   {"label": "40", "ranges": {"hip_girth": [98, 102], "chest_girth": [94, 98],
                                              "waist_girth": [70, 74]}}]}


def test_the_designation_is_the_control_dims_range_centres_in_whole_cm_primary_first():
    jacket = chart_from_dict(JACKET)
    assert designation_dims(jacket) == ["chest_girth", "waist_girth"]  # sleeve length: no EN 13402-1 dimension
    assert size_designations(jacket) == ["96-80", "100-84"]
    dress = chart_from_dict(DRESS)
    assert designation_dims(dress) == ["chest_girth", "waist_girth", "hip_girth"]  # the designer's order
    assert size_designations(dress) == ["92-68-96", "96-72-100"]
    # in inches or mm the measures are still whole centimetres, halves rounded up (not to even)
    inch = chart_from_dict({"name": "i", "unit": "in", "dims": ["chest_girth"],
                            "sizes": [{"label": "M", "ranges": {"chest_girth": [37, 39]}}]})
    assert size_designations(inch) == ["97"]  # 38 in = 96.52 cm
    mm = chart_from_dict({"name": "m", "unit": "mm", "dims": ["waist_girth", "stature"], "sizes": [
        {"label": "a", "ranges": {"waist_girth": [960, 970], "stature": [1700, 1820]}},
        {"label": "b", "ranges": {"waist_girth": [970, 980], "stature": [1700, 1840]}}]})
    assert size_designations(mm) == ["97-176", "98-177"]  # 96.5 -> 97, 97.5 -> 98 (round-half-even: 96, 98)
    assert designation_values_cm(mm).tolist() == [[97, 176], [98, 177]]
    # the allowance (a fit tolerance below the range) is not part of the size the garment is made for
    loose = chart_from_dict({**JACKET, "allowance": {"chest_girth": 4}})
    assert size_designations(loose) == ["96-80", "100-84"]
    # a single value (min = max) is its own measure
    shirt = builtin_chart("brand-a")  # inches: neck, sleeve length, chest, waist
    assert designation_dims(shirt) == ["neck_girth", "chest_girth", "waist_girth"]
    assert size_designations(shirt)[0] == "34-84-74"  # 13.25 in = 33.7 cm, 33 in = 83.8, 29 in = 73.7


def test_a_chart_without_en_13402_dimensions_has_no_designations():
    chart = chart_from_dict({"name": "b", "unit": "cm", "dims": ["shoulder_breadth"],
                             "sizes": [{"label": "S", "ranges": {"shoulder_breadth": [38, 42]}}]})
    assert designation_dims(chart) == [] and size_designations(chart) == [None]
    assert not any(row and row[0] == DESIGNATION_CODE for row in chart_to_rows(chart))


@pytest.mark.parametrize("bad, words", [
    (["inseam"], "not one of the chart's dims"), (["sleeve_length"], "no EN 13402-1 body dimension"),
    (["chest_girth", "chest_girth"], "twice"), ("chest_girth", "non-empty list"), ([], "non-empty list")])
def test_a_bad_choice_of_control_dims_is_refused_with_a_sentence(bad, words):
    with pytest.raises(InputError, match=words):
        chart_from_dict({**JACKET, "meta": {"designation_dims": bad}})


def test_the_spec_sheet_export_has_a_designation_row_and_reimports_equal():
    for spec in (JACKET, DRESS):
        chart = chart_from_dict(spec)
        rows = chart_to_rows(chart, unit="in")  # the sheet in inches: the designations stay in cm
        row = next(r for r in rows if r and r[0] == DESIGNATION_CODE)
        assert row[3] == "cm" and row[7:] == size_designations(chart)
        assert "Chest girth-Waist girth" in row[1]
        for again in (chart_from_spec_csv(chart_to_spec_csv(chart, delimiter=";", decimal=",")),
                      chart_from_xlsx(chart_to_xlsx(chart))):
            assert again == chart
            assert designation_dims(again) == designation_dims(chart)  # the designer's order comes back
            assert size_designations(again) == size_designations(chart)
    text = chart_to_spec_csv(chart_from_dict(DRESS))
    assert "EN 13402-3,Size designation (Chest girth-Waist girth-Hip girth),,cm,,,,92-68-96,96-72-100" in text


def test_the_api_chart_json_carries_the_designations_and_takes_its_own_output_back(app_with):
    from .api_client import client

    c = client(app_with())
    brand_a = c.get("/api/v1/size-charts/brand-a").json()
    assert brand_a["designation_dims"] == ["neck_girth", "chest_girth", "waist_girth"]
    assert [s["designation"] for s in brand_a["sizes"]] == size_designations(builtin_chart("brand-a"))
    made = c.post("/api/v1/size-charts", json=DRESS)
    assert made.status_code == 201, made.text
    out = made.json()
    assert out["designation_dims"] == ["chest_girth", "waist_girth", "hip_girth"]
    assert [s["designation"] for s in out["sizes"]] == ["92-68-96", "96-72-100"]
    # the output (with its additive fields) is a valid input: a client that PUTs back what it got keeps working
    put = c.put(f"/api/v1/size-charts/{out['id']}", json={k: out[k] for k in ("name", "unit", "dims", "sizes",
                                                                             "allowance", "meta")})
    assert put.status_code == 200 and [s["designation"] for s in put.json()["sizes"]] == ["92-68-96", "96-72-100"]
    bad = c.post("/api/v1/size-charts", json={**JACKET, "meta": {"designation_dims": ["inseam"]}})
    assert bad.status_code == 422 and bad.json()["code"] == "invalid_input" and "designation_dims" in bad.json()["detail"]
    spec = c.get(f"/api/v1/size-charts/{out['id']}/spec.csv", params={"delimiter": ";"}).text
    assert "EN 13402-3;Size designation (Chest girth-Waist girth-Hip girth);;cm;;;;92-68-96;96-72-100" in spec


def test_the_json_file_export_carries_them_and_reads_back_equal(tmp_path):
    from bodyatlas.sizing.io import read_chart, write_chart

    import json

    chart = chart_from_dict(DRESS)
    p = write_chart(chart, tmp_path / "dress.json", unit="in")
    data = json.loads(p.read_text())
    assert data["designation_dims"] == ["chest_girth", "waist_girth", "hip_girth"]
    assert [s["designation"] for s in data["sizes"]] == ["92-68-96", "96-72-100"]  # cm, whatever the unit
    again = read_chart(p)
    assert size_designations(again) == size_designations(chart) and designation_dims(again) == designation_dims(chart)
