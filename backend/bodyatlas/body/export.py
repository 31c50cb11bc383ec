"""Mesh export of bodies in template topology: PLY, OBJ and GLB (skinned).

Inside, bodies are Z-up millimetres. glTF is Y-up metres by its spec, so GLB export
rotates (x, y, z) -> (x, z, -y) and scales to metres; PLY and OBJ stay in mm, Z up.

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

import numpy as np
import trimesh

MESH_FORMATS = ("ply", "obj", "glb")
MEDIA_TYPES = {"ply": "application/octet-stream", "obj": "text/plain", "glb": "model/gltf-binary"}
MAX_INFLUENCES = 8


def zup_mm_to_gltf(vertices: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    return np.column_stack([v[..., 0], v[..., 2], -v[..., 1]]) / 1000.0 if v.ndim == 2 else \
        np.stack([v[..., 0], v[..., 2], -v[..., 1]], -1) / 1000.0


def export_mesh(vertices: np.ndarray, faces: np.ndarray, fmt: str, bone_heads: np.ndarray | None = None,
                extras: dict | None = None) -> bytes:
    """Bytes of the mesh in `fmt` (ply | obj | glb), vertex order preserved.

    A GLB of a body in template topology carries the skeleton and skin weights;
    `bone_heads` (104, 3) mm are the body's joints (estimated from the vertices if None).
    `extras` (JSON-able, GLB of a template-topology body only) become the scene's glTF
    `extras`, which three.js's GLTFLoader exposes as `gltf.scene.userData`.
    """
    fmt = str(fmt).lower()
    if fmt not in MESH_FORMATS:
        raise ValueError(f"unknown mesh format {fmt!r}: use one of {', '.join(MESH_FORMATS)}")
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must be (V, 3), got shape {v.shape}")
    if fmt == "glb":
        from bodyatlas.body.template import N_FACES, N_VERTICES

        if len(v) == N_VERTICES and len(f) == N_FACES:
            return skinned_glb(v, f, bone_heads, extras=extras)
        if extras:
            raise ValueError("GLB extras are written for bodies in template topology only")
        mesh = trimesh.Trimesh(zup_mm_to_gltf(v), f, process=False)
        return trimesh.Scene(mesh).export(file_type="glb")
    mesh = trimesh.Trimesh(v, f, process=False)
    data = mesh.export(file_type=fmt)
    return data.encode("utf-8") if isinstance(data, str) else data  # trimesh gives OBJ as text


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
        from bodyatlas.body.segments import JOINT_BONES, joint_regressor

        regressed = joint_regressor() @ v
        for k, label in enumerate(JOINT_BONES):
            heads[t.bone_labels.index(label)] = regressed[k]
    except Exception:  # the regressor needs Anny once; the skin-weighted estimate stands alone
        pass
    return heads


def skinned_glb(vertices: np.ndarray, faces: np.ndarray, bone_heads: np.ndarray | None = None,
                extras: dict | None = None) -> bytes:
    """GLB bytes of a template-topology body with Anny's skeleton and skin weights (`extras` on the scene)."""
    import pygltflib as g

    from bodyatlas.body.template import load_template

    t = load_template()
    heads = estimate_bone_heads(vertices) if bone_heads is None else np.asarray(bone_heads, dtype=np.float64)
    if heads.shape != t.bone_heads.shape:
        raise ValueError(f"bone_heads must be {t.bone_heads.shape}, got {heads.shape}")
    pos = zup_mm_to_gltf(vertices).astype(np.float32)
    heads_m = zup_mm_to_gltf(heads).astype(np.float32)
    normals = trimesh.Trimesh(pos, faces, process=False).vertex_normals.astype(np.float32)
    order = np.argsort(-t.skin_weights, axis=1)[:, :MAX_INFLUENCES]
    joints = np.take_along_axis(t.skin_indices, order, 1)
    weights = np.take_along_axis(t.skin_weights, order, 1)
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
    attrs = g.Attributes(POSITION=a_pos, NORMAL=a_nrm, JOINTS_0=a_j0, WEIGHTS_0=a_w0, JOINTS_1=a_j1, WEIGHTS_1=a_w1)
    gltf = g.GLTF2(
        asset=g.Asset(generator="BodyAtlas", version="2.0"),
        scene=0,
        scenes=[g.Scene(nodes=roots + [mesh_node], extras=dict(extras or {}))],
        nodes=nodes,
        meshes=[g.Mesh(name="body", primitives=[g.Primitive(attributes=attrs, indices=a_idx, mode=g.TRIANGLES)])],
        skins=[g.Skin(name="anny", joints=list(range(n_bones)), inverseBindMatrices=a_ibm, skeleton=roots[0])],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=sum(len(b) for b in blobs))],
    )
    gltf.set_binary_blob(b"".join(blobs))
    return b"".join(gltf.save_to_bytes())


def load_body_vertices(data: bytes, n_vertices: int) -> np.ndarray:
    """Vertices of a PLY in template topology (order kept), checked against the template size."""
    mesh = trimesh.load(io.BytesIO(data), file_type="ply", process=False)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if v.shape != (n_vertices, 3):
        raise ValueError(f"mesh has {len(v)} vertices, the template has {n_vertices}")
    return v
