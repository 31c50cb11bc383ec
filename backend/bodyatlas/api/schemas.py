"""Pydantic schemas of the API's requests and responses.

Lists are pages `{items, total, limit, offset}`; errors are RFC 9457 problems (ErrorOut);
lengths are millimetres unless a `unit` (mm | cm | in) says otherwise.
"""

from __future__ import annotations

import math
import re
from datetime import datetime, timezone
from typing import Annotated, Any, Generic, Literal, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from bodyatlas.body.names import CANONICAL_MEASUREMENTS

T = TypeVar("T")
Unit = Literal["mm", "cm", "in"]
# The dims a chart accepts (sizing/model.py checks them): an enum in OpenAPI, checked with its sentence by the core.
CHART_DIMS = list(CANONICAL_MEASUREMENTS)
_DIMS = {"items": {"type": "string", "enum": CHART_DIMS}}

# ---- OpenAPI examples: one per request and response body (tests/unit/test_api_openapi.py checks them).
_ID = "5c0f3e2a9b7d4e61a8f2c3d4e5f60718"
_DS = "9a1b2c3d4e5f40718293a4b5c6d7e8f9"
_JOB = "0e1d2c3b4a5948372615a4b3c2d1e0f9"
_BODY = "7f6e5d4c3b2a41908f7e6d5c4b3a2910"
_AT = "2026-12-17T09:30:00Z"
JOB_EXAMPLE = {"id": _JOB, "kind": "body_pipeline", "state": "STARTED", "progress": 0.5, "stage": "measure",
               "message": None, "error": None, "body_id": _BODY, "dataset_id": _DS, "analysis_id": None,
               "chart_id": None, "timings": {"synthesise": 3.2}, "result": None, "attempts": 1, "created_at": _AT,
               "started_at": _AT, "finished_at": None, "updated_at": _AT}
BODY_EXAMPLE = {"id": _BODY, "dataset_id": _DS, "source": "row", "name": "row-12", "gender": "female",
                "state": "SUCCESS", "stage": "done", "job_id": _JOB, "parent_id": None,
                "measurements": {"stature": 1642.0, "chest_girth": 912.5, "waist_girth": 781.0, "hip_girth": 1004.2},
                "target": {"stature": 1640.0, "chest_girth": 915.0}, "error": None, "has_mesh": True,
                "has_spectrum": True, "created_at": _AT, "updated_at": _AT}
DATASET_EXAMPLE = {"id": _DS, "name": "fit study 2026", "kind": "measurements", "description": None,
                   "spectrum_operator": "mds", "spectrum_k": 300, "is_demo": False, "created_at": _AT,
                   "bodies": {"SUCCESS": 118, "RUNNING": 2}, "n_bodies": 120, "progress": 0.983,
                   "latest_analysis_id": None}
CHART_IN_EXAMPLE = {"name": "tops 2026", "unit": "cm", "dims": ["chest_girth", "waist_girth"],
                    "allowance": {"chest_girth": 2, "waist_girth": 2},
                    "sizes": [{"label": "S", "ranges": {"chest_girth": [84, 92], "waist_girth": [70, 78]}},
                              {"label": "M", "ranges": {"chest_girth": [92, 100], "waist_girth": [78, 86]}}]}
CHART_OUT_EXAMPLE = {"id": _ID, "builtin": False, **CHART_IN_EXAMPLE,
                     "sizes": [{**s, "designation": d} for s, d in zip(CHART_IN_EXAMPLE["sizes"], ["88-74", "96-82"])],
                     "designation_dims": ["chest_girth", "waist_girth"],
                     "effective_width": {"chest_girth": 10.0, "waist_girth": 10.0}, "dataset_id": None,
                     "version": 1, "created_at": _AT, "updated_at": _AT}
ANALYSIS_EXAMPLE = {"id": _ID, "dataset_id": _DS, "state": "SUCCESS", "method": "sammon", "n_components": 2,
                    "params": {"method": "sammon", "clusters": 6}, "job_id": _JOB, "job": None,
                    "points": [{"body_id": _BODY, "x": 0.12, "y": -1.3, "cluster": 2, "gender": "female"}],
                    "clusters": [{"label": 2, "gender": "female", "size": 41, "representative_body_id": _ID,
                                  "medoid_body_id": _BODY, "measurements": {"chest_girth": 905.1}}],
                    "quality": {"trustworthiness": 0.93, "continuity": 0.95}, "error": None, "created_at": _AT,
                    "finished_at": _AT}


_RFC3339 = re.compile(r"\d{4}-\d{2}-\d{2}[Tt ]\d{2}:\d{2}:\d{2}(\.\d{1,9})?([Zz]|[+\- ]\d{2}:\d{2})")


def rfc3339(text: str) -> datetime:
    """An RFC 3339 date-time (section 5.6: `2026-12-17T09:30:00Z`, `...T10:30:00.5+01:00`), offset required,
    as an aware UTC datetime. A space where the offset's sign goes is read as `+` (a `+` left unencoded in a
    query string arrives as a space); a naive time, a date alone or a Unix number is refused."""
    t = text.strip()
    if len(t) > 40 or not _RFC3339.fullmatch(t):
        raise ValueError("not an RFC 3339 date-time with an offset, e.g. 2026-12-17T09:30:00Z")
    if t[-6] == " ":
        t = t[:-6] + "+" + t[-5:]
    try:
        return datetime.fromisoformat(t.upper().replace("Z", "+00:00")).astimezone(timezone.utc)
    except ValueError:
        raise ValueError(f"not a valid date-time: {text.strip()!r} (RFC 3339, e.g. 2026-12-17T09:30:00Z)") from None


Timestamp = Annotated[str, AfterValidator(rfc3339)]


def example(value: dict) -> ConfigDict:
    return ConfigDict(json_schema_extra={"examples": [value]})


def _page_example(schema: dict, cls) -> None:
    """A page's example holds one item: its model's example."""
    args = getattr(cls, "__pydantic_generic_metadata__", {}).get("args") or ()
    extra = (getattr(args[0], "model_config", {}) or {}).get("json_schema_extra") if args else None
    if isinstance(extra, dict) and extra.get("examples"):
        schema["examples"] = [{"items": [extra["examples"][0]], "total": 1, "limit": 50, "offset": 0}]


class Page(BaseModel, Generic[T]):
    model_config = ConfigDict(json_schema_extra=_page_example)
    items: list[T]
    total: int = Field(description="number of items matching, over all pages")
    limit: int
    offset: int


class ErrorOut(BaseModel):
    """An RFC 9457 problem (`application/problem+json`); `code` is the stable machine-readable kind."""

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "type": "/api/v1/problems/not_found", "title": "Not found", "status": 404,
        "detail": "no dataset 0123456789abcdef0123456789abcdef",
        "instance": "/api/v1/datasets/0123456789abcdef0123456789abcdef",
        "code": "not_found"}]})
    type: str = Field(description="URI reference of the problem kind: /api/v1/problems/{code} describes it")
    title: str = Field(description="short summary of the kind")
    status: int = Field(description="the HTTP status")
    detail: str = Field(description="what went wrong in this request, as a sentence")
    instance: str | None = Field(None, description="the request's path")
    code: str = Field(description="stable snake_case kind (GET /api/v1/problems lists them)")


class ProblemKind(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "code": "not_found", "type": "/api/v1/problems/not_found", "status": 404, "title": "Not found",
        "description": "no such resource for this key (another key's answers the same)"}]})
    code: str
    type: str
    status: int
    title: str
    description: str


class JobOut(BaseModel):
    model_config = ConfigDict(from_attributes=True, json_schema_extra={"examples": [JOB_EXAMPLE]})
    id: str
    kind: str = Field(description="body_pipeline | analysis | optimize_chart | size_curve | fit_models | enrich | "
                               "generate_demo_body")
    state: str = Field(description="PENDING | STARTED | SUCCESS | FAILURE | REVOKED")
    progress: float = Field(ge=0, le=1)
    stage: str | None = Field(default=None, description="current stage: fit | synthesise | measure | spectrum | ...")
    message: str | None = None
    error: str | None = None
    body_id: str | None = None
    dataset_id: str | None = None
    analysis_id: str | None = None
    chart_id: str | None = None
    timings: dict[str, float] | None = Field(default=None, description="seconds per stage")
    result: dict[str, Any] | None = None
    attempts: int = 0
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    updated_at: datetime | None = Field(default=None, description="last change (state, progress, result): what "
                                                                     "`updated_since` compares")


class BodyOut(BaseModel):
    model_config = ConfigDict(from_attributes=True, json_schema_extra={"examples": [BODY_EXAMPLE]})
    id: str
    dataset_id: str | None = None
    source: str = Field(description="scan | row | demo | enriched | representative")
    name: str | None = Field(default=None, description="file name of the scan, or id of the row")
    gender: str | None = None
    state: str = Field(description="PENDING | RUNNING | SUCCESS | FAILURE | CANCELLED")
    stage: str | None = None
    job_id: str | None = None
    parent_id: str | None = None
    measurements: dict[str, float] | None = None
    target: dict[str, float] | None = None
    error: str | None = None
    has_mesh: bool = False
    has_spectrum: bool = False
    created_at: datetime
    updated_at: datetime | None = Field(default=None, description="last change (state, stage, results): what "
                                                                     "`updated_since` compares")

    @classmethod
    def of(cls, body) -> "BodyOut":
        out = cls.model_validate(body)
        out.has_mesh = body.mesh_key is not None
        out.has_spectrum = body.spectrum_key is not None
        return out


class DemoBodyRequest(BaseModel):
    model_config = example({"seed": 7})
    seed: int = Field(default=0, ge=0, le=2**31 - 1, description="random seed of the body's phenotype")


class QueuedBody(BaseModel):
    model_config = example({"job": dict(JOB_EXAMPLE, kind="generate_demo_body", state="PENDING", progress=0.0,
                                        stage=None, dataset_id=None, timings=None, attempts=0, started_at=None),
                            "body": dict(BODY_EXAMPLE, source="demo", dataset_id=None, state="PENDING", stage=None,
                                         measurements=None, target=None, has_mesh=False, has_spectrum=False)})
    job: JobOut
    body: BodyOut


class Health(BaseModel):
    model_config = example({"status": "ok", "version": "0.9.0", "embedded": True, "write_requires_key": False,
                            "read_requires_key": False})
    status: str
    version: str
    embedded: bool
    write_requires_key: bool = False
    read_requires_key: bool = False


class ReadyCheck(BaseModel):
    ok: bool
    ms: float  # how long the check took
    error: str | None = None  # why it failed: a sentence, no URL


class ReadyOut(BaseModel):
    status: str  # "ready" or "not ready"
    checks: dict[str, ReadyCheck]  # "store", "broker"
    detail: str | None = None  # the failed checks' errors, joined (503 only)


# ---- datasets -------------------------------------------------------------------------

class DatasetCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"name": "fit study 2026", "kind": "measurements", "description": "ANSUR-style rows from the spring fitting"}]})
    name: str = Field(min_length=1, max_length=200)
    kind: Literal["scans", "measurements", "synthetic"]
    description: str | None = Field(default=None, max_length=5000)
    spectrum_operator: Literal["mds", "lbo", "power"] | None = Field(default=None, description="default: the server's")
    spectrum_k: int | None = Field(default=None, ge=2, le=500, description="eigenvalues per body")


class DatasetOut(BaseModel):
    model_config = ConfigDict(from_attributes=True, json_schema_extra={"examples": [DATASET_EXAMPLE]})
    id: str
    name: str
    kind: str
    description: str | None = None
    spectrum_operator: str
    spectrum_k: int
    is_demo: bool = False
    created_at: datetime
    bodies: dict[str, int] = Field(default_factory=dict, description="bodies by state")
    n_bodies: int = 0
    progress: float = Field(default=0.0, description="fraction of bodies finished (SUCCESS, FAILURE or CANCELLED)")
    latest_analysis_id: str | None = None


# ---- uploads --------------------------------------------------------------------------

class FileResult(BaseModel):
    filename: str
    accepted: bool
    bytes: int = 0
    body_id: str | None = None
    job_id: str | None = None
    error: str | None = None


class ScanUploadOut(BaseModel):
    model_config = example({"dataset_id": _DS, "accepted": 1, "rejected": 1, "files": [
        {"filename": "p01.ply", "accepted": True, "bytes": 2381022, "body_id": _BODY, "job_id": _JOB, "error": None},
        {"filename": "notes.txt", "accepted": False, "bytes": 0, "body_id": None, "job_id": None,
         "error": "not a scan format (OBJ, PLY, STL, GLB, glTF) or a zip of them"}]})
    dataset_id: str
    accepted: int
    rejected: int
    files: list[FileResult]


class RowResult(BaseModel):
    row: int = Field(description="1-based data row number (header excluded)")
    accepted: bool
    id: str | None = None
    body_id: str | None = None
    job_id: str | None = None
    reason: str | None = None


class MeasurementUploadOut(BaseModel):
    model_config = example({"dataset_id": _DS, "layout": "canonical", "accepted": 1, "rejected": 1, "rows": [
        {"row": 1, "accepted": True, "id": "p01", "body_id": _BODY, "job_id": _JOB, "reason": None},
        {"row": 2, "accepted": False, "id": "p02", "body_id": None, "job_id": None,
         "reason": "stature 17 mm is outside the plausible range"}]})
    dataset_id: str
    layout: str = Field(description="ansur | canonical")
    accepted: int
    rejected: int
    rows: list[RowResult]


class SyntheticRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"n": 200, "seed": 1, "analyse": True}]})
    # at most 1,000 a request, so one request's work stays a few seconds (1,763 took over 10 s at load 10)
    n: int = Field(ge=1, le=1000, description="number of bodies drawn from the demo distribution "
                                               "(at most 1,000 a request; post again for more)")
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    analyse: bool = Field(default=False, description="queue an analysis (default parameters) once all bodies are done")


class SyntheticOut(BaseModel):
    model_config = example({"dataset_id": _DS, "accepted": 1, "body_ids": [_BODY], "job_ids": [_JOB],
                            "analysis_id": None})
    dataset_id: str
    accepted: int
    body_ids: list[str]
    job_ids: list[str]
    analysis_id: str | None = None


# ---- bodies ---------------------------------------------------------------------------

class MeasurementsOut(BaseModel):
    model_config = example({"body_id": _BODY, "unit": "mm", "measurements": BODY_EXAMPLE["measurements"],
                            "target": BODY_EXAMPLE["target"]})
    body_id: str
    unit: Unit
    measurements: dict[str, float]
    target: dict[str, float] | None = None


class TapeLoop(BaseModel):
    origin: list[float] = Field(description="a point of the tape's plane (mm)")
    normal: list[float] = Field(description="the plane's unit normal")
    points: list[list[float]] = Field(description="the tape's loop: the section's convex hull in the plane, in order (mm)")
    length: float = Field(description="the loop's perimeter (mm): the body's measurement")


class MeasurementLoopsOut(BaseModel):
    model_config = example({"body_id": _BODY, "unit": "mm", "frame": "template: mm, Z up, the face towards -Y",
                            "loops": {"waist_girth": {"origin": [0.0, 0.0, 1032.0], "normal": [0.0, 0.0, 1.0],
                                                      "points": [[120.0, 0.0, 1032.0], [0.0, 95.0, 1032.0],
                                                                 [-120.0, 0.0, 1032.0], [0.0, -95.0, 1032.0]],
                                                      "length": 781.0}}})
    body_id: str
    unit: Literal["mm"] = "mm"
    frame: str = Field(default="template: mm, Z up, the face towards -Y (mesh.glb is x, z, -y in metres)")
    loops: dict[str, TapeLoop]


class SpectrumOut(BaseModel):
    model_config = example({"body_id": _BODY, "operator": "mds", "k": 4, "eigenvalues": [0.0, 1.83, 1.91, 4.02],
                            "extra": {}})
    body_id: str
    operator: str
    k: int
    eigenvalues: list[float]
    extra: dict[str, Any] = Field(default_factory=dict)


_LENGTHS = ("Lengths are in the response's `unit` (default mm) and every length key ends in it: "
            "`com_mm`, `com_cm` or `com_in`; masses kg, volumes l, inertia tensors kg m^2.")


class InertiaDensityOut(BaseModel):
    source: str = Field(description="Dempster (1955) per segment (cadaver, or living: the trunk less the "
                                    "lungs' air), or one whole-body density")
    model: str | None = Field(default=None, description="`living`, `dempster` or `uniform`")
    kg_m3: dict[str, float] = Field(description="density per segment, kg/m^3 (living: the trunk's is its "
                                                "tissue's times 1 - FRC / trunk volume)")
    lung_air_l: float | None = Field(default=None, description="living: the functional residual capacity "
                                     "subtracted from the trunk (ERS/ECCS 1993, Quanjer et al.), litres")
    stature_m: float | None = Field(default=None, description="living: the stature the FRC used (the mesh's height)")
    age_years: float | None = Field(default=None, description="living: the age the FRC used (a body has none "
                                    "stored: 30; the equations' range 25-70)")
    gender: str | None = Field(default=None, description="living: the gender the FRC used (none: the mean of "
                                                         "the men's and women's equations)")


class SegmentFrameOut(BaseModel):
    model_config = ConfigDict(extra="allow")  # origin_<unit>
    bone: str = Field(description="the template bone whose head is the segment's proximal joint")
    axes: list[list[float]] = Field(description="rows: the frame's X, Y, Z axes in body coordinates")


class SegmentInertiaOut(BaseModel):
    model_config = ConfigDict(extra="allow")  # com_<unit>, com_local_<unit>
    parent: str | None = Field(description="parent segment in the kinematic tree (none for the trunk)")
    volume_l: float
    mass_kg: float
    mass_fraction: float = Field(description="of the body's mass")
    density_kg_m3: float
    inertia_kg_m2: list[list[float]] = Field(description="about the segment's centre of mass, body axes")
    principal_moments_kg_m2: list[float]
    frame: SegmentFrameOut
    inertia_local_kg_m2: list[list[float]] = Field(description="about the centre of mass, segment (bone) axes")
    joint: dict[str, Any] | None = Field(default=None, description="the cut plane to the parent: centre_<unit>, normal")


_TENSOR = [[1.1, 0.0, 0.0], [0.0, 1.2, 0.0], [0.0, 0.0, 0.21]]
INERTIA_EXAMPLE = {"body_id": _BODY, "unit": "mm", "mass_kg": 61.8, "volume_l": 59.6, "closed_body_volume_l": 59.6,
                   "inertia_kg_m2": [[10.3, 0.0, 0.1], [0.0, 9.9, 0.0], [0.1, 0.0, 1.4]],
                   "density": {"source": "dempster", "kg_m3": {"trunk": 1030.0}},
                   "frame": "body: Z up, X to the body's left, face towards -Y", "com_mm": [0.0, 8.1, 940.2],
                   "segments": {"trunk": {"parent": None, "volume_l": 29.1, "mass_kg": 30.0, "mass_fraction": 0.485,
                                          "density_kg_m3": 1030.0, "inertia_kg_m2": _TENSOR,
                                          "principal_moments_kg_m2": [0.21, 1.1, 1.2],
                                          "frame": {"bone": "spine01", "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                                                    "origin_mm": [0.0, 0.0, 1010.0]},
                                          "inertia_local_kg_m2": _TENSOR, "joint": None,
                                          "com_mm": [0.0, 10.0, 1180.0]}}}


class InertiaOut(BaseModel):
    model_config = ConfigDict(extra="allow", json_schema_extra={  # com_<unit>
        "description": "A body's inertial model: the 14 segments' masses, centres of mass and inertia tensors. "
                       + _LENGTHS, "examples": [INERTIA_EXAMPLE]})
    body_id: str
    unit: Unit
    mass_kg: float = Field(description="sum of the segments' masses")
    volume_l: float
    closed_body_volume_l: float = Field(description="volume of the whole closed body surface (= the segments' sum)")
    inertia_kg_m2: list[list[float]] = Field(description="whole body, about its centre of mass, body axes")
    density: InertiaDensityOut
    frame: str = Field(description="the body frame (Z up, X to the body's left, face towards -Y) and the "
                                   "glTF frame: (x, y, z)_gltf = (x, z, -y) / 1000")
    segments: dict[str, SegmentInertiaOut]


MAX_ENRICH_DELTA_MM = 1000.0  # no garment question moves a measurement by more than a metre


class EnrichRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"deltas": {"waist_girth": 50, "hip_girth": 20}, "unit": "mm"}]})
    deltas: dict[str, float] = Field(description="measurement name -> change, e.g. {\"waist_girth\": 50}; finite, "
                                                 f"at most {MAX_ENRICH_DELTA_MM:.0f} mm either way",
                                     min_length=1, max_length=20)
    unit: Unit = "mm"

    @model_validator(mode="after")
    def _finite_and_bounded(self) -> "EnrichRequest":
        from bodyatlas.units import MM_PER_UNIT

        for name, value in self.deltas.items():
            if not math.isfinite(value):
                raise ValueError(f"the change of {name} must be a finite number, got {value}")
            if abs(value) * MM_PER_UNIT[self.unit] > MAX_ENRICH_DELTA_MM:
                raise ValueError(f"the change of {name} is {value:g} {self.unit}: at most "
                                 f"{MAX_ENRICH_DELTA_MM:.0f} mm either way")
        return self


# ---- analyses -------------------------------------------------------------------------

class AnalysisCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"method": "sammon", "n_components": 2, "clusters": 6, "cluster_method": "ward", "by_gender": True,
         "features": "spectrum"}]})
    method: str = Field(default="sammon", description="a map method of the embedding registry (sammon, pca, umap, ...)")
    n_components: int = Field(default=2, ge=2, le=3)
    params: dict[str, Any] = Field(default_factory=dict, description="the method's parameters (n_neighbors, ...)")
    clusters: int = Field(default=6, ge=1, le=50)
    cluster_method: str = Field(default="ward", description="ward | kmeans | gmm")
    by_gender: bool = True
    map_per_gender: bool = Field(default=False, description="with by_gender, map each gender on its own "
                                 "(as `bodyatlas analyze --by-gender`); quality is then given per gender")
    features: Literal["spectrum", "measurements"] = Field(default="spectrum",
                                                         description="what the map and clusters are computed on")


class AnalysisOut(BaseModel):
    model_config = example(ANALYSIS_EXAMPLE)
    id: str
    dataset_id: str
    state: str = Field(description="PENDING | RUNNING | SUCCESS | FAILURE | REVOKED")
    method: str
    n_components: int = 2
    params: dict[str, Any]
    job_id: str | None = None
    job: JobOut | None = None
    points: list[dict[str, Any]] = Field(default_factory=list, description=(
        "one per body: {body_id, x, y, (z), cluster, gender}"))
    clusters: list[dict[str, Any]] = Field(default_factory=list, description=(
        "{label, gender, size, representative_body_id (vertex average), medoid_body_id, measurements (of the "
        "representative, mm), members_mean (mm)}"))
    quality: dict[str, Any] = Field(default_factory=dict, description="trustworthiness, continuity (k=10), "
                                    "Sammon stress, distance rank correlation")
    error: str | None = None
    created_at: datetime
    finished_at: datetime | None = None

    @classmethod
    def of(cls, a, job=None) -> "AnalysisOut":
        r = a.result or {}
        return cls(id=a.id, dataset_id=a.dataset_id, state=a.state, method=a.params.get("method", "sammon"),
                   n_components=a.params.get("n_components", 2), params=a.params, job_id=a.job_id,
                   job=JobOut.model_validate(job) if job is not None else None,
                   points=r.get("points", []), clusters=r.get("clusters", []), quality=r.get("quality", {}),
                   error=a.error, created_at=a.created_at, finished_at=a.finished_at)


# ---- size charts ----------------------------------------------------------------------

class SizeSpec(BaseModel):
    label: str
    ranges: dict[str, list[float]]


class SizeChartIn(BaseModel):
    """The chart JSON of the design contract."""
    model_config = example(CHART_IN_EXAMPLE)
    name: str = Field(min_length=1, max_length=200)
    unit: Unit
    dims: list[str] = Field(min_length=1, json_schema_extra=_DIMS)
    allowance: dict[str, float] = Field(default_factory=dict)
    tolerance_minus: dict[str, float] | None = Field(
        default=None, description="the allowance under its spec-sheet name: the size's bracket is "
                                  "[min - tolerance_minus, max]; `allowance` is still read")
    sizes: list[SizeSpec] = Field(min_length=1)
    meta: dict[str, Any] | None = None


class SizeChartOut(BaseModel):
    """The chart JSON of the design contract (name, unit, dims, allowance, sizes, ...) plus where it comes from."""
    model_config = ConfigDict(extra="allow", json_schema_extra={"examples": [CHART_OUT_EXAMPLE]})
    id: str
    builtin: bool
    name: str
    unit: str
    dims: list[str]
    allowance: dict[str, float]
    sizes: list[dict[str, Any]] = Field(description="label, ranges, representative?, and `designation`: the size's "
                                                    "EN 13402-3 designation (`96-80`), its control dims' body "
                                                    "measures in whole cm (range centres), primary first")
    designation_dims: list[str] = Field(default_factory=list, description=(
        "the control dimensions of the designations, primary first: `meta.designation_dims` when the chart gives "
        "them, else its dims with an EN 13402-1 body dimension, in order; empty: no designations"))
    effective_width: dict[str, Any] | None = Field(default=None, description="max - (min - allowance) per dim")
    dataset_id: str | None = Field(default=None, description="the dataset it was optimised on")
    version: int = 1
    created_at: datetime | None = None
    updated_at: datetime | None = None


class EvaluateRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"dataset_id": _DS, "strict": False, "gender": "female"}]})
    dataset_id: str
    strict: bool = Field(default=False, description="strict rule: no allowance")
    gender: Literal["male", "female"] | None = None


class FitModelsRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"chart_id": "brand-b", "dataset_id": _DS, "gender": "male", "strict": False}]})
    chart_id: str = Field(min_length=1, max_length=64, description="a built-in chart (brand-a, brand-b) or a stored one")
    dataset_id: str
    strict: bool = Field(default=False, description="strict rule: no allowance")
    gender: Literal["male", "female"] | None = None


class OptimizeRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"dataset_id": _DS, "dims": ["chest_girth", "waist_girth"], "width": [4, 4], "unit": "in", "sizes": 6,
         "name": "tops 2027", "gender": "male"}]})
    dataset_id: str
    dims: list[str] = Field(min_length=1, json_schema_extra=_DIMS)
    width: list[float] = Field(min_length=1, description="effective interval width per dim, in `unit`")
    unit: Unit = "in"
    sizes: int = Field(default=6, ge=1, le=40)
    name: str | None = None
    gender: Literal["male", "female"] | None = None


class MarketMarginal(BaseModel):
    model_config = ConfigDict(extra="forbid")
    edges: list[float] = Field(min_length=2, max_length=41, description="band edges, increasing (stature in mm)")
    shares: list[float] = Field(min_length=1, max_length=40, description="the market's share of each band, sum 1")


class CurveRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"dataset_id": _DS, "dims": ["chest_girth"], "width": [4], "unit": "in", "max_sizes": 10}]})
    dataset_id: str
    dims: list[str] = Field(min_length=1, max_length=4, json_schema_extra=_DIMS)
    width: list[float] = Field(min_length=1, max_length=4, description="effective interval width per dim, in `unit`")
    unit: Unit = "in"
    max_sizes: int = Field(default=10, ge=1, le=20, description="the curve runs K = 1 .. max_sizes")
    gender: Literal["male", "female"] | None = None
    market: dict[str, MarketMarginal] | None = Field(default=None, description=(
        "a target market: {age | bmi | stature: {edges, shares}}; the dataset's people are raked to these "
        "marginals (sizing.market) and the curve is that of the reweighted population. Only variables the "
        "bodies carry can be used (stature is a measurement; bodies store no age or weight)"))


class RecommendRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"measurements": {"chest_girth": 96, "waist_girth": 82}, "unit": "cm", "strict": False}]})
    measurements: dict[str, float] | None = Field(default=None, description="dim -> value in `unit`")
    body_id: str | None = Field(default=None, description="or: a body with measurements")
    unit: Unit = "cm"
    strict: bool = False


# ---- webhooks -------------------------------------------------------------------------

WebhookEvent = Literal["job.completed", "dataset.completed"]
_WEBHOOK = {"id": _ID, "url": "https://plm.example.com/hooks/bodyatlas",
            "events": ["job.completed", "dataset.completed"], "created_at": _AT}


class WebhookCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"url": "https://plm.example.com/hooks/bodyatlas", "events": ["dataset.completed"]}]})
    url: str = Field(min_length=8, max_length=2000, description="http(s) URL the events are POSTed to")
    events: list[WebhookEvent] = Field(default_factory=lambda: ["job.completed", "dataset.completed"], min_length=1)


class WebhookOut(BaseModel):
    model_config = ConfigDict(from_attributes=True, json_schema_extra={"examples": [_WEBHOOK]})
    id: str
    url: str
    events: list[str]
    created_at: datetime


class WebhookCreated(WebhookOut):
    model_config = ConfigDict(from_attributes=True, json_schema_extra={"examples": [
        dict(_WEBHOOK, secret="whsec_3q2+7w1v0u9t8s7r6q5p4o3n2m1l0k9j")]})
    secret: str = Field(description="the HMAC-SHA256 key of X-BodyAtlas-Signature; shown once, keep it")


class WebhookDeliveryOut(BaseModel):
    model_config = ConfigDict(from_attributes=True, json_schema_extra={"examples": [{
        "id": _JOB, "event": "dataset.completed", "event_id": f"dataset.completed:{_DS}:120", "state": "DELIVERED",
        "attempts": 2, "last_status": 200, "last_error": None, "created_at": _AT, "delivered_at": _AT}]})
    id: str
    event: str
    event_id: str
    state: str = Field(description="PENDING | DELIVERED | FAILED")
    attempts: int
    last_status: int | None = None
    last_error: str | None = None
    created_at: datetime
    delivered_at: datetime | None = None
