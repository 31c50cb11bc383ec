"""Bodies' inertial models (segment masses, centres of mass, inertia tensors): JSON, MJCF, GLB extras.

Computed from the stored mesh on first request (about a second of CPU) and kept as a
derived blob keyed by the mesh's content key, the density model and its densities, the
body's gender (the living model's lung air depends on it) and `segments.SEGMENTATION_VERSION`,
so later requests (and the MJCF and GLB, which reuse
the JSON) only read it back. A new segmentation version gives new keys: stale results
are never served.
"""

from __future__ import annotations

import json

import numpy as np

from bodyatlas.api.services import Conflict
from bodyatlas.store.blobs import FolderBlobStore
from bodyatlas.store.derived import DerivedBlobs, derived_key
from bodyatlas.store.models import Body
from bodyatlas.units import MM_PER_UNIT

CACHE_KIND = "body-inertia"
LENGTH_SUFFIX = "_mm"


def _body_vertices(body: Body, blobs: FolderBlobStore) -> np.ndarray:
    from bodyatlas.body.export import load_body_vertices
    from bodyatlas.body.template import load_template

    if body.mesh_key is None:
        raise Conflict(f"body {body.id} has no mesh yet (state {body.state}, stage {body.stage})")
    return load_body_vertices(blobs.get(body.mesh_key), load_template().n_vertices)


def _cache_key(body: Body, density: str) -> str:
    from bodyatlas.inertia import segments
    from bodyatlas.inertia.inertia import density_model, segment_densities

    densities = segment_densities(density)  # ValueError (422) for a bad density, before any work
    model = density_model(density)
    parts = [json.dumps(densities, sort_keys=True), f"segmentation-v{segments.SEGMENTATION_VERSION}"]
    if model == "living":  # the trunk's density depends on the body (stature from the mesh, gender, age)
        parts += ["living-frc-ers1993", f"gender-{body.gender}"]
    return derived_key(CACHE_KIND, body.mesh_key, *parts)


def inertia_with_vertices(body: Body, density: str, blobs: FolderBlobStore) -> tuple[dict, np.ndarray | None]:
    """(body_inertia JSON in mm, the vertices when they had to be loaded), from the cache when there."""
    from bodyatlas.inertia.inertia import body_inertia

    if body.mesh_key is None:
        raise Conflict(f"body {body.id} has no mesh yet (state {body.state}, stage {body.stage})")
    key = _cache_key(body, density)
    cache = DerivedBlobs(blobs)
    cached = cache.get(body.mesh_key, key)
    if cached is not None:
        return json.loads(cached), None
    vertices = _body_vertices(body, blobs)
    # a mesh that cannot be segmented raises ValueError: 422. A body has no age: the model's default
    result = body_inertia(vertices, density, gender=body.gender)
    cache.put(body.mesh_key, key, json.dumps(result).encode())
    return result, vertices


def in_unit(doc, unit: str):
    """The JSON with every length key `*_mm` scaled to `unit` and renamed `*_<unit>` (com_mm -> com_cm)."""
    if unit == "mm":
        return doc
    factor = MM_PER_UNIT[unit]

    def scale(x):
        return [scale(v) for v in x] if isinstance(x, list) else round(float(x) / factor, 4)

    if isinstance(doc, dict):
        return {(k[: -len(LENGTH_SUFFIX)] + f"_{unit}" if k.endswith(LENGTH_SUFFIX) else k):
                (scale(v) if k.endswith(LENGTH_SUFFIX) else in_unit(v, unit)) for k, v in doc.items()}
    return doc


def inertia(body: Body, density: str, unit: str, blobs: FolderBlobStore) -> dict:
    doc, _ = inertia_with_vertices(body, density, blobs)
    return {"body_id": body.id, "unit": unit, **in_unit(doc, unit)}


def mjcf(body: Body, density: str, blobs: FolderBlobStore) -> str:
    """MuJoCo MJCF of the body (kinematic tree of the 14 segments with their inertias, metres)."""
    from bodyatlas.inertia.inertia import to_mjcf

    doc, vertices = inertia_with_vertices(body, density, blobs)
    if vertices is None:
        vertices = _body_vertices(body, blobs)
    return to_mjcf(vertices, doc, name=f"bodyatlas-{body.id}")


def glb_extras(body: Body, vertices: np.ndarray, density: str, blobs: FolderBlobStore) -> dict:
    """The GLB's `extras` (`{"bodyatlas_inertia": ...}`, Y up, metres) from the cached JSON."""
    from bodyatlas.inertia.inertia import inertia_extras

    doc, _ = inertia_with_vertices(body, density, blobs)
    return inertia_extras(vertices, density, inertia=doc, gender=body.gender)
