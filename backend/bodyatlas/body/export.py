"""Mesh export of bodies in template topology: PLY, OBJ and GLB (skinned).

Inside, bodies are Z-up millimetres, facing -Y, centred near the hips. An export frame
(`ExportOptions`) is: up axis y | z (Y up maps (x, y, z) -> (x, z, -y), a rotation, so the
body faces +Z and its left is +X), unit m | cm | mm, `floor` (the origin moved to the skin's
lowest point on the up axis and its horizontal bounding-box centre: p' = s R (p - o), o =
(mid x, mid y, min z) of the skin), vertex `normals` (OBJ `vn`, PLY nx/ny/nz; the GLB always
has them) and `skin_only` (eyes, teeth and tongue, template components 1-3, dropped: the
skin is the template's first 13,348 vertices, so their order and indices are kept and only
the faces of the inner parts go). glTF is Y-up metres by its spec, so a GLB is always that.
Defaults: GLB feet on the floor, full topology; PLY and OBJ as stored (Z up, mm, body
origin, no normals), so they round-trip into `bodyatlas analyze` and match the template.
Presets (`EXPORT_PRESETS`) are the frames Blender, CLO/Browzwear and Unity import right.

A body in template topology exports to GLB with the template's skeleton and skin, so a
DCC or simulation tool can pose it: one node per bone (104, parented as Anny's
skeleton, each translated from its parent's head to its own head, no rest rotation),
a skin with those joints and inverse bind matrices (the inverse of each joint's rest
world transform), and per vertex JOINTS_0/WEIGHTS_0 and JOINTS_1/WEIGHTS_1: Anny's 9
influences per vertex, the 8 largest kept and renormalised (glTF's sets hold 4 each).
Positions, normals and weights are float32, joints uint8, indices uint16 (the template
has 13,718 vertices), so a body is about 1 MB.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, replace

import numpy as np
import trimesh

from bodyatlas.errors import InputError

MESH_FORMATS = ("ply", "obj", "glb")
MEDIA_TYPES = {"ply": "application/octet-stream", "obj": "text/plain", "glb": "model/gltf-binary"}
MAX_INFLUENCES = 8
UP_AXES = ("y", "z")
MM_PER_UNIT = {"m": 1000.0, "cm": 10.0, "mm": 1.0}


@dataclass(frozen=True)
class ExportOptions:
    """The frame and content of an exported mesh (see the module docstring)."""

    up: str = "z"
    unit: str = "mm"
    floor: bool = False
    normals: bool = False
    skin_only: bool = False


NATIVE = ExportOptions()
_AVATAR = ExportOptions(up="y", unit="m", floor=True, normals=True, skin_only=True)
# preset -> format -> options. Blender's OBJ importer reads Y up (its default Up = Y) and its
# PLY importer Z up (default Up = Z), both in metres; CLO and Browzwear read Y-up OBJ whose
# scale is picked in the import dialog (cm here); Unity reads Y up, metres.
EXPORT_PRESETS = {
    "native": {"ply": NATIVE, "obj": NATIVE, "glb": ExportOptions(up="y", unit="m", normals=True)},
    "blender": {"ply": replace(_AVATAR, up="z"), "obj": _AVATAR, "glb": _AVATAR},
    "clo": {"ply": replace(_AVATAR, unit="cm"), "obj": replace(_AVATAR, unit="cm"), "glb": _AVATAR},
    "unity": {"ply": _AVATAR, "obj": _AVATAR, "glb": _AVATAR},
}
DEFAULT_OPTIONS = {"ply": NATIVE, "obj": NATIVE, "glb": ExportOptions(up="y", unit="m", floor=True, normals=True)}


def export_options(fmt: str, preset: str | None = None, **overrides) -> ExportOptions:
    """The options for `fmt`: the preset's (or the format's default), then the non-None `overrides`."""
    fmt = str(fmt).lower()
    if fmt not in MESH_FORMATS:
        raise InputError(f"unknown mesh format {fmt!r}: use one of {', '.join(MESH_FORMATS)}")
    if preset is not None and preset not in EXPORT_PRESETS:
        raise InputError(f"unknown export preset {preset!r}: use one of {', '.join(EXPORT_PRESETS)}")
    opts = EXPORT_PRESETS[preset][fmt] if preset else DEFAULT_OPTIONS[fmt]
    opts = replace(opts, **{k: v for k, v in overrides.items() if v is not None})
    if opts.up not in UP_AXES:
        raise InputError(f"unknown up axis {opts.up!r}: use one of {', '.join(UP_AXES)}")
    if opts.unit not in MM_PER_UNIT:
        raise InputError(f"unknown unit {opts.unit!r}: use one of {', '.join(MM_PER_UNIT)}")
    if fmt == "glb" and (opts.up, opts.unit) != ("y", "m"):
        raise InputError(f"a GLB is Y up in metres by the glTF spec: up={opts.up}, unit={opts.unit} apply "
                         "to obj and ply only")
    return opts


def frame_origin(vertices: np.ndarray, opts: ExportOptions, skin: np.ndarray | None = None) -> np.ndarray:
    """o (Z-up mm): (mid x, mid y, min z) of the skin vertices with `floor`, else 0."""
    if not opts.floor:
        return np.zeros(3)
    v = np.asarray(vertices, dtype=np.float64)
    v = v if skin is None else v[skin]
    lo, hi = v.min(0), v.max(0)
    return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])


def to_frame(points: np.ndarray, opts: ExportOptions, origin: np.ndarray) -> np.ndarray:
    """p' = s R (p - o): Z-up mm points in the export frame."""
    p = np.asarray(points, dtype=np.float64) - origin
    if opts.up == "y":
        p = np.stack([p[..., 0], p[..., 2], -p[..., 1]], -1)
    return p / MM_PER_UNIT[opts.unit]


def zup_mm_to_gltf(vertices: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    return np.column_stack([v[..., 0], v[..., 2], -v[..., 1]]) / 1000.0 if v.ndim == 2 else \
        np.stack([v[..., 0], v[..., 2], -v[..., 1]], -1) / 1000.0


def export_mesh(vertices: np.ndarray, faces: np.ndarray, fmt: str, bone_heads: np.ndarray | None = None,
                extras: dict | None = None, options: ExportOptions | None = None) -> bytes:
    """Bytes of the mesh in `fmt` (ply | obj | glb) in the frame of `options` (the format's default if None).

    Vertex order is preserved (with `skin_only`, the skin's: the template's first 13,348).
    A GLB of a body in template topology carries the skeleton and skin weights, and in the
    scene's glTF `extras` (three.js: `gltf.scene.userData`) its export frame
    (`bodyatlas_export`), the humanoid bone map (`humanoid_bone_map`) and `extras`;
    `bone_heads` (104, 3) mm are the body's joints (estimated from the vertices if None).
    """
    fmt = str(fmt).lower()
    if fmt not in MESH_FORMATS:
        raise InputError(f"unknown mesh format {fmt!r}: use one of {', '.join(MESH_FORMATS)}")
    opts = export_options(fmt) if options is None else options
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"vertices must be (V, 3), got shape {v.shape}")
    from bodyatlas.body.template import N_FACES, N_VERTICES, load_template

    template_topology = len(v) == N_VERTICES and len(f) == N_FACES
    skin = np.flatnonzero(load_template().component_labels == 0) if template_topology else None
    if opts.skin_only and skin is None:
        raise InputError("skin_only needs a body in template topology (the template's components say what is skin)")
    origin = frame_origin(v, opts, skin)
    keep = skin if opts.skin_only else np.arange(len(v))
    f = _faces_within(f, keep, len(v))
    if fmt == "glb":
        if template_topology:
            return skinned_glb(v, f, bone_heads, extras=extras, keep=keep, origin=origin)
        if extras:
            raise InputError("GLB extras are written for bodies in template topology only")
        mesh = trimesh.Trimesh(to_frame(v, opts, origin), f, process=False)
        return trimesh.Scene(mesh).export(file_type="glb")
    mesh = trimesh.Trimesh(to_frame(v[keep], opts, origin), f, process=False)
    if fmt == "obj":
        return trimesh.exchange.obj.export_obj(mesh, include_normals=opts.normals).encode("utf-8")
    return trimesh.exchange.ply.export_ply(mesh, vertex_normal=opts.normals)


def _faces_within(faces: np.ndarray, keep: np.ndarray, n_vertices: int) -> np.ndarray:
    """The faces whose three vertices are all in `keep`, reindexed to positions in `keep`."""
    if len(keep) == n_vertices:
        return faces
    new_index = np.full(n_vertices, -1)
    new_index[keep] = np.arange(len(keep))
    g = new_index[faces]
    return g[(g >= 0).all(axis=1)]


def estimate_bone_heads(vertices: np.ndarray) -> np.ndarray:
    """(B, 3) mm joints of a body in template topology (when the exact ones are not known).

    The joints of `segments.joint_regressor` (hips, knees, ankles, shoulders, elbows,
    wrists, neck, head, root: fitted on Anny bodies, ~1 mm) come from it; every other
    template bone head moves by the skin-weighted mean displacement of its vertices,
    h_b = t_b + sum_i w_ib (v_i - t_i) / sum_i w_ib (bones without vertices: the mean of
    their children's, else their parent's). Spine joints are the roughest (up to ~4 cm).
    """
    from bodyatlas.body.template import load_template

    t = load_template()
    v = np.asarray(vertices, dtype=np.float64)
    w = t.skin_weight_matrix
    disp = w.T @ (v - t.vertices)
    mass = np.asarray(w.sum(axis=0)).ravel()
    n = len(t.bone_labels)
    d = np.zeros_like(t.bone_heads)
    known = mass > 1e-6
    d[known] = disp[known] / mass[known, None]
    for b in range(n - 1, -1, -1):  # children come after parents: fill unweighted bones bottom-up
        if not known[b]:
            kids = [c for c in range(n) if t.bone_parents[c] == b and known[c]]
            if kids:
                d[b] = d[kids].mean(axis=0)
                known[b] = True
    for b in range(n):
        if not known[b] and t.bone_parents[b] >= 0:
            d[b] = d[t.bone_parents[b]]
    heads = t.bone_heads + d
    try:
        from bodyatlas.inertia.segments import JOINT_BONES, joint_regressor

        regressed = joint_regressor() @ v
        for k, label in enumerate(JOINT_BONES):
            heads[t.bone_labels.index(label)] = regressed[k]
    except Exception:  # the regressor needs Anny once; the skin-weighted estimate stands alone
        pass
    return heads


def skinned_glb(vertices: np.ndarray, faces: np.ndarray, bone_heads: np.ndarray | None = None,
                extras: dict | None = None, keep: np.ndarray | None = None,
                origin: np.ndarray | None = None) -> bytes:
    """GLB bytes of a template-topology body with Anny's skeleton and skin weights (`extras` on the scene).

    `keep`: the template vertices written (all if None), `faces` already indexed into them;
    `origin` (Z-up mm) is subtracted before the glTF frame (Y up, m), the skeleton's too,
    and the inertial model's points in `extras["bodyatlas_inertia"]` move with it.
    """
    import pygltflib as g

    from bodyatlas.body.humanoid import humanoid_bone_map
    from bodyatlas.body.template import load_template

    t = load_template()
    keep = np.arange(len(t.vertices)) if keep is None else np.asarray(keep)
    origin = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64)
    heads = estimate_bone_heads(vertices) if bone_heads is None else np.asarray(bone_heads, dtype=np.float64)
    if heads.shape != t.bone_heads.shape:
        raise InputError(f"bone_heads must be {t.bone_heads.shape}, got {heads.shape}")
    gltf_frame = ExportOptions(up="y", unit="m")
    pos = to_frame(np.asarray(vertices)[keep], gltf_frame, origin).astype(np.float32)
    heads_m = to_frame(heads, gltf_frame, origin).astype(np.float32)
    normals = trimesh.Trimesh(pos, faces, process=False).vertex_normals.astype(np.float32)
    order = np.argsort(-t.skin_weights[keep], axis=1)[:, :MAX_INFLUENCES]
    joints = np.take_along_axis(t.skin_indices[keep], order, 1)
    weights = np.take_along_axis(t.skin_weights[keep], order, 1)
    weights = weights / np.clip(weights.sum(1, keepdims=True), 1e-12, None)
    joints = np.where(weights > 0, joints, 0).astype(np.uint8)
    weights = weights.astype(np.float32)
    indices = np.asarray(faces, dtype=np.uint16).ravel()
    n_bones = len(t.bone_labels)
    ibm = np.tile(np.eye(4, dtype=np.float32), (n_bones, 1, 1))
    ibm[:, :3, 3] = -heads_m  # inverse of a pure translation; glTF stores column-major
    ibm = np.ascontiguousarray(ibm.transpose(0, 2, 1))

    blobs, views, accessors = [], [], []

    def add(array, comp, typ, target=None, minmax=False):
        data = np.ascontiguousarray(array).tobytes()
        offset = sum(len(b) for b in blobs)
        pad = (-len(data)) % 4
        blobs.append(data + b"\0" * pad)
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(data), target=target))
        acc = g.Accessor(bufferView=len(views) - 1, componentType=comp, count=len(array), type=typ)
        if minmax:
            acc.min = array.min(0).tolist()
            acc.max = array.max(0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    a_pos = add(pos, g.FLOAT, g.VEC3, g.ARRAY_BUFFER, minmax=True)
    a_nrm = add(normals, g.FLOAT, g.VEC3, g.ARRAY_BUFFER)
    a_j0 = add(joints[:, :4], g.UNSIGNED_BYTE, g.VEC4, g.ARRAY_BUFFER)
    a_w0 = add(weights[:, :4], g.FLOAT, g.VEC4, g.ARRAY_BUFFER)
    a_j1 = add(joints[:, 4:8], g.UNSIGNED_BYTE, g.VEC4, g.ARRAY_BUFFER)
    a_w1 = add(weights[:, 4:8], g.FLOAT, g.VEC4, g.ARRAY_BUFFER)
    a_idx = add(indices, g.UNSIGNED_SHORT, g.SCALAR, g.ELEMENT_ARRAY_BUFFER)
    a_ibm = add(ibm.reshape(n_bones, 16), g.FLOAT, g.MAT4)

    nodes = []
    for b, label in enumerate(t.bone_labels):
        p = t.bone_parents[b]
        local = heads_m[b] - (heads_m[p] if p >= 0 else 0.0)
        nodes.append(g.Node(name=label, translation=[float(x) for x in local]))
    for b, p in enumerate(t.bone_parents):
        if p >= 0:
            nodes[p].children.append(b)
    roots = [b for b, p in enumerate(t.bone_parents) if p < 0]
    mesh_node = len(nodes)
    nodes.append(g.Node(name="body", mesh=0, skin=0))
    shift = to_frame(np.zeros(3), gltf_frame, origin)
    scene_extras = {"bodyatlas_export": {"up": "y", "unit": "m", "faces_forward": "+z", "left": "+x",
                                         "origin_mm_zup": [round(float(x), 3) for x in origin],
                                         "vertices": int(len(keep)), "skin_only": bool(len(keep) < len(t.vertices))},
                    "humanoid_bone_map": humanoid_bone_map(), **_shifted_inertia(extras or {}, shift)}
    attrs = g.Attributes(POSITION=a_pos, NORMAL=a_nrm, JOINTS_0=a_j0, WEIGHTS_0=a_w0, JOINTS_1=a_j1, WEIGHTS_1=a_w1)
    gltf = g.GLTF2(
        asset=g.Asset(generator="BodyAtlas", version="2.0"),
        scene=0,
        scenes=[g.Scene(nodes=roots + [mesh_node], extras=scene_extras)],
        nodes=nodes,
        meshes=[g.Mesh(name="body", primitives=[g.Primitive(attributes=attrs, indices=a_idx, mode=g.TRIANGLES)])],
        skins=[g.Skin(name="anny", joints=list(range(n_bones)), inverseBindMatrices=a_ibm, skeleton=roots[0])],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=sum(len(b) for b in blobs))],
    )
    gltf.set_binary_blob(b"".join(blobs))
    return b"".join(gltf.save_to_bytes())


def _shifted_inertia(extras: dict, shift: np.ndarray) -> dict:
    """`extras` with the points of `bodyatlas_inertia` (com_m, joint_m; Y up, m) moved by `shift`."""
    if "bodyatlas_inertia" not in extras or not shift.any():
        return dict(extras)

    def move(p):
        return [round(float(a + b), 6) for a, b in zip(p, shift)]

    doc = dict(extras["bodyatlas_inertia"], com_m=move(extras["bodyatlas_inertia"]["com_m"]))
    doc["segments"] = {name: dict(e, com_m=move(e["com_m"]), joint_m=move(e["joint_m"]))
                       for name, e in doc["segments"].items()}
    return dict(extras, bodyatlas_inertia=doc)


def load_body_vertices(data: bytes, n_vertices: int) -> np.ndarray:
    """Vertices of a PLY in template topology (order kept), checked against the template size."""
    mesh = trimesh.load(io.BytesIO(data), file_type="ply", process=False)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if v.shape != (n_vertices, 3):
        raise InputError(f"mesh has {len(v)} vertices, the template has {n_vertices}")
    return v
