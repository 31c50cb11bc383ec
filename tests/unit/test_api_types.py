"""frontend/src/api/types.ts is the app's OpenAPI document through openapi-typescript (`make api-types`):
generated afresh from the app's /openapi.json it is the same file, so the browser's API types cannot drift."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from fastapi.testclient import TestClient

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"
GENERATOR = FRONTEND / "node_modules" / ".bin" / "openapi-typescript"
TYPES = FRONTEND / "src" / "api" / "types.ts"


def generate(doc: dict, folder: Path) -> str:
    source = folder / "openapi.json"
    source.write_text(json.dumps(doc))
    return subprocess.run([str(GENERATOR), str(source)], cwd=FRONTEND, capture_output=True, text=True, timeout=120,
                          check=True).stdout


def test_the_committed_api_types_are_a_fresh_generation(app_with, tmp_path):
    assert GENERATOR.exists(), "openapi-typescript is not installed: `make frontend` (npm ci in frontend/)"
    doc = TestClient(app_with(), base_url="http://127.0.0.1", client=("127.0.0.1", 5000)).get("/openapi.json").json()
    fresh = generate(doc, tmp_path)
    assert "JobOut: {" in fresh and "stage?: string | null;" in fresh  # the generation is of this API
    assert fresh == TYPES.read_text(), "frontend/src/api/types.ts is stale: run `make api-types` and commit it"


def test_a_changed_schema_changes_the_generation(app_with, tmp_path):
    """The comparison above can fail: a field added to a model shows in the generated types."""
    doc = TestClient(app_with(), base_url="http://127.0.0.1", client=("127.0.0.1", 5000)).get("/openapi.json").json()
    doc["components"]["schemas"]["JobOut"]["properties"]["new_field"] = {"type": "integer", "title": "New Field"}
    fresh = generate(doc, tmp_path)
    assert fresh != TYPES.read_text() and "new_field?: number;" in fresh
