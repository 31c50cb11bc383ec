"""Spec-sheet charts through the API: GET /size-charts/{id}/chart.xlsx and /spec.csv, POST /size-charts/import."""

import io
import zipfile

import pytest
from fastapi.testclient import TestClient

XLSX = "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet"
CHART = {"name": "shirts", "unit": "cm", "dims": ["chest_girth", "waist_girth"],
         "tolerance_minus": {"chest_girth": 2, "waist_girth": 1.5},
         "sizes": [{"label": "S", "ranges": {"chest_girth": [88, 94], "waist_girth": [74, 80]}},
                   {"label": "M", "ranges": {"chest_girth": [94, 100.5], "waist_girth": [80, 86.25]}}]}
CONTRACT = ("name", "unit", "dims", "allowance", "sizes")


@pytest.fixture()
def client(app_with):
    return TestClient(app_with(), base_url="http://127.0.0.1", client=("127.0.0.1", 5000))


def _contract(chart: dict) -> dict:
    return {k: chart[k] for k in CONTRACT}


def test_export_xlsx_and_csv_and_import_them_back_equal(client):
    r = client.post("/api/v1/size-charts", json=CHART)
    assert r.status_code == 201, r.text
    made = r.json()
    assert made["allowance"] == {"chest_girth": 2, "waist_girth": 1.5}  # tolerance_minus is the allowance
    x = client.get(f"/api/v1/size-charts/{made['id']}/chart.xlsx")
    assert x.status_code == 200 and x.headers["content-type"] == XLSX and x.content[:2] == b"PK"
    back = client.post("/api/v1/size-charts/import", content=x.content, headers={"Content-Type": XLSX})
    assert back.status_code == 201, back.text
    assert _contract(back.json()) == _contract(made) and back.json()["id"] != made["id"]
    csv_text = client.get(f"/api/v1/size-charts/{made['id']}/spec.csv", params={"delimiter": ";", "decimal": ","})
    assert csv_text.status_code == 200 and "100,5" in csv_text.text and "POM code;POM" in csv_text.text
    assert "5.3.4;Chest girth;min;cm;2;0;0;88;94" in csv_text.text
    back = client.post("/api/v1/size-charts/import", files={"file": ("shirts.csv", csv_text.content, "text/csv")})
    assert back.status_code == 201, back.text
    assert _contract(back.json()) == _contract(made)
    # the built-ins export too, and a grades layout
    g = client.get("/api/v1/size-charts/brand-a/spec.csv", params={"layout": "grades"})
    assert g.status_code == 200 and "BA-SLEEVE-LENGTH,Sleeve length,grade" in g.text
    assert client.get("/api/v1/size-charts/brand-b/chart.xlsx").status_code == 200


def test_import_an_astm_point_table_with_options(client):
    sheet = ("Chart;pts\nBase size;M\nPOM code;POM;Type;Unit;Tol ±;S;M;L\n"
             "5.3.4;Chest girth;grade;in;1;-2;40;2\n5.3.2;Neck;value;in;0,25;14 1/2;15;15½\n")
    r = client.post("/api/v1/size-charts/import", content=sheet.encode(), params={"format": "csv"})
    assert r.status_code == 201, r.text
    c = r.json()
    assert c["unit"] == "in" and [s["label"] for s in c["sizes"]] == ["S", "M", "L"]
    assert c["sizes"][0]["ranges"]["chest_girth"] == [37, 39] and c["sizes"][2]["ranges"]["neck_girth"] == [15.25, 15.75]
    # the explicit options are used: a comma delimiter finds no header here
    r = client.post("/api/v1/size-charts/import", content=sheet.encode(), params={"format": "csv", "delimiter": ","})
    assert r.status_code == 422 and "no header row" in r.json()["detail"]
    # the point form survives storage: the spec sheet writes it back as grades and values
    out = client.get(f"/api/v1/size-charts/{c['id']}/spec.csv", params={"layout": "grades"}).text
    assert "5.3.4,Chest girth,grade,in,1,1,0,-2,40,2" in out


def _zip(members: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def test_bad_files_are_4xx_with_a_sentence(client):
    bomb = _zip({"xl/workbook.xml": "<x/>", "xl/worksheets/sheet1.xml": b"\0" * 30_000_000})
    cases = [
        (b"PK\x03\x04 not really a zip", {"format": "xlsx"}, "not an XLSX workbook"),
        (_zip({"xl/workbook.xml": "<<", "[Content_Types].xml": "<<"}), {}, "cannot be read"),
        (bomb, {}, "unpacks to 30 MB"),
        (b"{not json", {"format": "json"}, "not valid JSON"),
        (b"   ", {}, "empty"),
        (b"POM;S\nChest;1/0\n", {"unit": "cm"}, "not a number"),
        (b"x" * 2_200_000, {"format": "csv"}, "over 2 MB"),
    ]
    for body, params, words in cases:
        r = client.post("/api/v1/size-charts/import", content=body, params=params)
        assert 400 <= r.status_code < 500, (words, r.status_code, r.text)
        assert words in r.json()["detail"], (words, r.text)
    r = client.post("/api/v1/size-charts/import", files={"other": ("a.csv", b"x")})
    assert r.status_code == 422 and "'file' field" in r.json()["detail"]
    r = client.post("/api/v1/size-charts/import", content=b"x", params={"format": "pdf"})
    assert r.status_code == 422
    r = client.get("/api/v1/size-charts/brand-a/spec.csv", params={"delimiter": "|"})
    assert r.status_code == 422
    assert client.get("/api/v1/size-charts/nope/chart.xlsx").status_code == 404


def test_json_import_follows_the_contract_and_answers_a_sentence(client):
    for spec, words in (({"unit": "in", "dims": ["chest_girth"], "sizes": 5}, "sizes"), ([1, 2], "contract"),
                        ({**CHART, "tolerance_minus": {"chest_girth": 2}, "allowance": {"chest_girth": 3}},
                         "both allowance and tolerance_minus")):
        import json

        r = client.post("/api/v1/size-charts/import", content=json.dumps(spec).encode(), params={"format": "json"})
        assert r.status_code == 422 and words in r.json()["detail"], r.text
    r = client.post("/api/v1/size-charts/import", content=b"POM;S\n", params={"name": "n" * 201})
    assert r.status_code == 422


def test_an_xlsx_import_is_parsed_off_the_event_loop(app_with, monkeypatch):
    import asyncio
    import time

    import httpx

    from bodyatlas.sizing import spec
    from bodyatlas.sizing.io import builtin_chart

    app = app_with()
    real = spec.chart_from_xlsx

    def slow(*a, **kw):  # the real parse, made to take a second
        time.sleep(1.0)
        return real(*a, **kw)

    monkeypatch.setattr(spec, "chart_from_xlsx", slow)
    data = spec.chart_to_xlsx(builtin_chart("brand-b"))

    async def go():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as c:
            async def health_while_parsing():
                await asyncio.sleep(0.2)
                t0 = time.perf_counter()
                r = await c.get("/api/v1/health")
                return r.status_code, time.perf_counter() - t0

            imported, (status, waited) = await asyncio.gather(
                c.post("/api/v1/size-charts/import", content=data, headers={"content-type": XLSX}),
                health_while_parsing())
            assert imported.status_code == 201, imported.text
            sizes = [{k: v for k, v in x.items() if k != "designation"} for x in imported.json()["sizes"]]  # additive
            assert sizes == builtin_chart("brand-b").to_dict()["sizes"]
            assert status == 200 and waited < 0.5, waited

    asyncio.run(go())
