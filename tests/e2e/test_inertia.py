"""The Inertia panel of the bodies page in a real browser, against the real embedded server (tests/e2e/conftest.py)."""

import json
import re
import time
import urllib.request
import xml.etree.ElementTree as ET

import pytest

from .conftest import ARTIFACTS, api, run_node

pytestmark = pytest.mark.e2e


def test_inertia_panel_lists_the_segments_and_draws_their_centres_of_mass(server, seeded):
    body_id = seeded["body_ids"][0]
    r = json.loads(run_node("inertia.mjs", server, str(ARTIFACTS), seeded["dataset_id"], body_id))
    assert r["consoleErrors"] == []
    # a visible loading state first (the first request computes the inertia), then the table
    states = [s["state"] for s in r["states"]]
    assert "loading" in states and states[-1] == "ready", r["states"]
    assert states.index("loading") < len(states) - 1
    loading = next(s for s in r["states"] if s["state"] == "loading")
    assert "Computing" in loading["status"], loading
    assert len(r["rows"]) == 14
    masses = [float(row["mass"]) for row in r["rows"]]
    shown_total = float(r["bodyMass"])
    assert abs(sum(masses) - shown_total) <= 14 * 0.005 + 1e-9, (sum(masses), shown_total)  # 2 decimals each
    cached = time.perf_counter()
    served = api(server, "GET", f"/bodies/{body_id}/inertia")
    cached = time.perf_counter() - cached
    assert shown_total == pytest.approx(served["mass_kg"], abs=0.005)
    assert {row["segment"] for row in r["rows"]} == set(served["segments"])
    first_ms = int(re.search(r"(\d+) ms", r["status"]).group(1))
    print(f"inertia in the browser: first request {first_ms} ms (computed), then {1000 * cached:.0f} ms (cached)")
    # the MJCF download link answers a MuJoCo file
    assert r["mjcf"] == f"/api/v1/bodies/{body_id}/inertia.xml"
    with urllib.request.urlopen(server + r["mjcf"], timeout=60) as resp:
        assert resp.headers["content-type"].startswith("application/xml")
        assert ET.fromstring(resp.read()).tag == "mujoco"
    # the toggle adds the 15 spheres (drawn over the skin) and removes them again
    assert r["markersBefore"] == "0"
    assert r["markersOn"] == {"attr": "15", "state": 15}
    assert r["markersOff"] == "0"
    assert r["pixelsOff"]["amber"] == 0 and r["pixelsOff"]["cyan"] == 0, r["pixelsOff"]
    assert r["pixelsOn"]["amber"] > 50 and r["pixelsOn"]["cyan"] > 50, r["pixelsOn"]
    assert r["pixelsOffAgain"]["amber"] == 0 and r["pixelsOffAgain"]["cyan"] == 0, r["pixelsOffAgain"]
    assert not r["tabletOverflowX"], "the bodies page scrolls sideways at tablet width"
