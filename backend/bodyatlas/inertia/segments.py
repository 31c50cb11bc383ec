"""Body segments: the template cut into closed, watertight segment volumes at its joints.

The 104 Anny bones are grouped into the 14 segments of the classical biomechanical
model (de Leva 1996; Zatsiorsky & Seluyanov 1983): head (with neck), trunk, and left
and right upper arm, forearm, hand, thigh, shank and foot. Each vertex of the body
surface (component 0: the eyes and the mouth part are separate closed shells and are
left out) is labelled with the segment that carries most of its skin weight,

    label(v) = argmax_s  sum_{b in bones(s)} w_{v,b}.

Between a segment and its parent the label boundary is a ring of vertices around the
joint. Every joint plane but the hip's passes through the joint centre c; its normal n
(towards the child) is, per joint (`JOINT_PLANE`), the direction of least variance of
that ring (the shoulder's oblique plane; on the template it passes 45 mm lateral of the
armpit), or perpendicular to a bone (knee, elbow, wrist, ankle). Ring indices are
computed once on the template, so the planes follow every body's own shape and pose.

The neck and the hip follow Zatsiorsky & Seluyanov's gamma-scan segmentation, whose
segments de Leva's mass fractions describe. The head (with the neck) ends at the neck's
base, the plane through the cervicale (C7) and the suprasternale that holds the body's
left-right axis (de Leva's trunk runs from these points down). The thigh is separated from the trunk by the plane through the
anterior superior iliac spine (iliospinale) inclined at 37 degrees to the sagittal plane,
the line of a brief's leg opening. The plane holds the body's antero-posterior axis a
(so it cuts the front and the buttock at the same height), and its normal is

    n = cos(37 deg) l - sin(37 deg) u      (l: towards the thigh's side, u: up),

so it rises 1 / tan(37 deg) = 1.33 mm per mm outwards. Skin shows no iliac spine, so the
plane is laid through the crotch point, where it meets the midline: on the template the
plane then passes 7 mm from the iliospinale that Bell et al. (1990)'s pelvic proportions
place from the hip joint centres. The upper arm begins, as Zatsiorsky's does, at the plane
through the acromion and the axilla that holds the antero-posterior axis; that plane is
nearly vertical and below the armpit would run on into the chest and the hips, so only
the shoulder cap above the armpit is taken by it (`shoulder_cap_planes`): after the ring
plane has cut the arm off, the trunk's tissue lateral of the acromion-axilla plane and
above the axilla moves to the upper arm, with any arm tissue the cap alone joined to the
trunk.

Segments are peeled from the closed body mesh, proximal first: the current piece is
split by the child's joint plane {x : (x - c) . n = 0}; the parts on the child's side
whose surface is mostly labelled with the child or its descendants become the child's
piece (then split in turn), and any other part goes back to the parent. Splitting a closed manifold by a plane (manifold3d) closes both sides
with the same cap, so the segments partition the body's volume exactly.

Joint centres (the segments' frames) are Anny's bone heads, predicted from the
vertices by a linear regressor fitted once on Anny bodies (see `joint_regressor`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import trimesh

from bodyatlas.body.landmarks import LANDMARKS
from bodyatlas.body.template import Template, cache_dir, load_template
from bodyatlas.errors import InputError

# Bumped whenever a change to the cut planes or to inertia.py changes the results (keys cached inertia).
SEGMENTATION_VERSION = 5

# (segment, parent segment, bone whose head is the proximal joint, bone whose head is the distal end)
SEGMENT_TREE = (
    ("trunk", None, "root", "neck01"),
    ("head", "trunk", "neck01", "head"),
    ("upper_arm_l", "trunk", "upperarm01.L", "lowerarm01.L"),
    ("forearm_l", "upper_arm_l", "lowerarm01.L", "wrist.L"),
    ("hand_l", "forearm_l", "wrist.L", "finger3-1.L"),
    ("upper_arm_r", "trunk", "upperarm01.R", "lowerarm01.R"),
    ("forearm_r", "upper_arm_r", "lowerarm01.R", "wrist.R"),
    ("hand_r", "forearm_r", "wrist.R", "finger3-1.R"),
    ("thigh_l", "trunk", "upperleg01.L", "lowerleg01.L"),
    ("shank_l", "thigh_l", "lowerleg01.L", "foot.L"),
    ("foot_l", "shank_l", "foot.L", "toe2-1.L"),
    ("thigh_r", "trunk", "upperleg01.R", "lowerleg01.R"),
    ("shank_r", "thigh_r", "lowerleg01.R", "foot.R"),
    ("foot_r", "shank_r", "foot.R", "toe2-1.R"),
)
SEGMENTS = tuple(s for s, *_ in SEGMENT_TREE)
SEGMENT_PARENT = {s: p for s, p, *_ in SEGMENT_TREE}
SEGMENT_JOINT_BONE = {s: b for s, _, b, _ in SEGMENT_TREE}
SEGMENT_END_BONE = {s: e for s, _, _, e in SEGMENT_TREE}

# How each joint plane is oriented (it always passes through the joint centre):
# "ring": parallel to the least-squares plane of the skin-weight boundary ring (the
#   shoulder's oblique plane; the shoulder cap beyond it is then moved, see `shoulder_cap_planes`);
# "neck_base": through the cervicale and the suprasternale, holding the left-right axis;
# "iliospinale": Zatsiorsky's hip plane (see the module docstring), through the crotch;
# "child": perpendicular to the segment's own bone (an alternative at the hip: across the
#   femur at the hip joint centre);
# "parent": perpendicular to the parent bone (wrist, ankle: the hand and foot turn away
#   from the forearm and shank, and the cut must not take the heel or the wrist bones);
# "bisector": perpendicular to the mean of the two bone directions (elbow, knee).
JOINT_PLANE = {"head": "neck_base", "upper_arm": "ring", "thigh": "iliospinale", "forearm": "bisector",
               "shank": "bisector", "hand": "parent", "foot": "parent"}
HIP_PLANE_TILT_DEG = 37.0  # Zatsiorsky's thigh plane: its angle to the sagittal plane

# Bone name prefixes -> segment kind (sided bones get _l / _r).
_BONE_PREFIX_SEGMENT = (
    (("toe", "foot"), "foot"),
    (("lowerleg",), "shank"),
    (("upperleg",), "thigh"),
    (("finger", "metacarpal", "wrist"), "hand"),
    (("lowerarm",), "forearm"),
    (("upperarm", "shoulder"), "upper_arm"),
    (("neck", "head", "eye"), "head"),
)


def bone_segment(bone_label: str) -> str:
    """The segment a bone belongs to: 'upperarm02.L' -> 'upper_arm_l', 'spine03' -> 'trunk'.

    Pelvis, spine and clavicle bones are the trunk; the shoulder bone (deltoid) is the
    upper arm; neck, head and eye bones are the head segment.
    """
    stem, _, side = bone_label.partition(".")
    for prefixes, kind in _BONE_PREFIX_SEGMENT:
        if stem.startswith(prefixes):
            if kind == "head" or side not in ("L", "R"):
                return "head" if kind == "head" else kind
            return f"{kind}_{side.lower()}"
    return "trunk"


@dataclass(frozen=True)
class Segmentation:
    """The template's segmentation, shared by every body in template topology."""

    body_faces: np.ndarray  # (F0, 3) faces of component 0 (the closed body surface)
    vertex_segment: np.ndarray  # (V,) index into SEGMENTS, -1 off the body surface
    joint_rings: dict  # child segment -> (k,) vertex indices on its boundary with the parent
    bone_labels: tuple
    face_adjacency: np.ndarray  # (E, 2) pairs of body faces that share an edge

    def segment_vertices(self, segment: str) -> np.ndarray:
        return np.flatnonzero(self.vertex_segment == SEGMENTS.index(segment))


def _segmentation_of(template: Template) -> Segmentation:
    bone_seg = np.array([SEGMENTS.index(bone_segment(b)) for b in template.bone_labels])
    membership = sp.csr_matrix((np.ones(len(bone_seg)), (np.arange(len(bone_seg)), bone_seg)),
                               shape=(len(bone_seg), len(SEGMENTS)))
    seg_weight = (template.skin_weight_matrix @ membership).toarray()  # (V, S)
    on_body = template.component_labels == 0
    label = np.where(on_body, seg_weight.argmax(axis=1), -1)
    body_faces = template.faces[on_body[template.faces].all(axis=1)]
    edges = np.concatenate([body_faces[:, [0, 1]], body_faces[:, [1, 2]], body_faces[:, [2, 0]]])
    la, lb = label[edges[:, 0]], label[edges[:, 1]]
    rings = {}
    for child, parent, *_ in SEGMENT_TREE:
        if parent is None:
            continue
        c, p = SEGMENTS.index(child), SEGMENTS.index(parent)
        across = ((la == c) & (lb == p)) | ((la == p) & (lb == c))
        ring = np.unique(edges[across])
        if len(ring) < 6:
            raise InputError(f"the template has no joint ring between {child} and {parent}")
        rings[child] = ring
    adjacency = trimesh.Trimesh(template.vertices, body_faces, process=False).face_adjacency
    return Segmentation(body_faces=body_faces, vertex_segment=label, joint_rings=rings,
                        bone_labels=template.bone_labels, face_adjacency=np.asarray(adjacency))


@functools.lru_cache(maxsize=1)
def template_segmentation() -> Segmentation:
    """The segmentation of the template (computed once; all bodies share it)."""
    return _segmentation_of(load_template())


def joint_planes(vertices: np.ndarray, segmentation: Segmentation | None = None, joints: dict | None = None) -> dict:
    """Joint plane of every non-root segment: {child: (centre (3,), unit normal (3,) towards the child)}.

    The plane passes through the joint centre (the child's proximal bone head) and is
    parallel to the total-least-squares plane of the joint ring: normal = right singular
    vector of the centred ring coordinates with the smallest singular value.
    """
    seg = segmentation or template_segmentation()
    v = np.asarray(vertices, dtype=np.float64)
    joints = joints or joint_centres(v)
    planes = {}
    for child, ring in seg.joint_rings.items():
        parent = SEGMENT_PARENT[child]
        centre = joints[SEGMENT_JOINT_BONE[child]]
        along_parent = _unit(centre - joints[SEGMENT_JOINT_BONE[parent]])
        along_child = _unit(joints[SEGMENT_END_BONE[child]] - centre)
        kind = JOINT_PLANE[child.rsplit("_", 1)[0] if child.endswith(("_l", "_r")) else child]
        if kind == "iliospinale":
            planes[child] = iliospinale_plane(v, joints, "l" if child.endswith("_l") else "r")
            continue
        if kind == "neck_base":
            planes[child] = neck_base_plane(v, joints)
            continue
        if kind == "parent":
            normal = along_parent
        elif kind == "child":
            normal = along_child
        elif kind == "bisector":
            normal = _unit(along_parent + along_child)
        else:
            pts = v[ring]
            normal = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)[2][2]
        child_centroid = v[seg.segment_vertices(child)].mean(axis=0)
        if np.dot(child_centroid - centre, normal) < 0:
            normal = -normal
        planes[child] = (centre, normal)
    return planes


JOINT_BONES = tuple(sorted(set(SEGMENT_JOINT_BONE.values()) | set(SEGMENT_END_BONE.values())))
_REGRESSOR_SAMPLES = 80
_REGRESSOR_RADIUS_MM = 150.0
_REGRESSOR_RIDGE = 0.1


def _fit_joint_regressor(template: Template) -> sp.csr_matrix:
    """Fit J (len(JOINT_BONES), V) so that bone heads = J @ vertices, on Anny bodies.

    For bone b, the weights w over the body vertices within 150 mm of its template head
    solve the ridge problem  min ||X w - h||^2 + lambda ||w||^2  subject (by a heavy
    penalty row) to sum w = 1, so the prediction moves with a translated body; X stacks the
    x, y, z coordinates of those vertices over 80 random Anny bodies (phenotypes and
    `measure-*` local changes drawn uniformly), h the bodies' rest bone heads. Solved in
    the dual, w = X^T (X X^T + lambda I)^-1 h, since there are fewer equations than vertices.
    """
    import torch  # noqa: PLC0415

    from bodyatlas.body.template import M_TO_MM, anny_model  # noqa: PLC0415

    model = anny_model("default")
    rng = np.random.default_rng(20260101)
    n = _REGRESSOR_SAMPLES
    pheno = {"gender": rng.integers(0, 2, n).astype(float), "age": rng.uniform(0.4, 0.9, n),
             "muscle": rng.uniform(0.1, 0.9, n), "weight": rng.uniform(0.05, 0.95, n),
             "height": rng.uniform(0.0, 1.0, n), "proportions": rng.uniform(0.1, 0.9, n)}
    local = {k: rng.uniform(-0.7, 0.7, n) for k in model.local_change_labels if k.startswith("measure-")}
    vs, hs = [], []
    for s in range(0, n, 20):
        with torch.no_grad():
            out = model(phenotype_kwargs={k: torch.tensor(v[s:s + 20]) for k, v in pheno.items()},
                        local_changes_kwargs={k: torch.tensor(v[s:s + 20]) for k, v in local.items()})
        vs.append(out["rest_vertices"].double().numpy() * M_TO_MM)
        hs.append(out["rest_bone_heads"].double().numpy() * M_TO_MM)
    verts, heads = np.concatenate(vs), np.concatenate(hs)
    body = np.flatnonzero(template.component_labels == 0)
    rows, cols, vals = [], [], []
    for r, bone in enumerate(JOINT_BONES):
        b = template.bone_labels.index(bone)
        near = body[np.linalg.norm(template.vertices[body] - template.bone_heads[b], axis=1) < _REGRESSOR_RADIUS_MM]
        x = verts[:, near].transpose(0, 2, 1).reshape(-1, len(near))
        y = heads[:, b].reshape(-1)
        x = np.vstack([x, 1e4 * np.ones((1, len(near)))])
        y = np.append(y, 1e4)
        w = x.T @ np.linalg.solve(x @ x.T + _REGRESSOR_RIDGE * np.eye(len(x)), y)
        rows.append(np.full(len(near), r))
        cols.append(near)
        vals.append(w)
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(len(JOINT_BONES), template.n_vertices))


@functools.lru_cache(maxsize=1)
def joint_regressor() -> sp.csr_matrix:
    """(len(JOINT_BONES), V) sparse J: joint centres (Anny bone heads) = J @ vertices.

    Fitted once with Anny (a few seconds) and cached beside the template; off-sample
    error on Anny bodies is under 1 mm on average (3 mm at worst).
    """
    try:
        from importlib.metadata import version  # noqa: PLC0415

        tag = version("anny")
    except Exception:  # anny not installed: use any cached regressor
        tag = "any"
    path = cache_dir() / f"joint-regressor-anny-{tag}.npz"
    if not path.exists() and tag == "any":
        found = sorted(cache_dir().glob("joint-regressor-anny-*.npz"))
        if not found:
            raise InputError("joint centres need the Anny body model once (pip install anny) to fit their regressor")
        path = found[-1]
    if path.exists():
        return sp.load_npz(path).tocsr()
    j = _fit_joint_regressor(load_template())
    tmp = path.with_name(path.stem + ".tmp.npz")
    sp.save_npz(tmp, j)
    tmp.replace(path)
    return j


def joint_centres(vertices: np.ndarray) -> dict[str, np.ndarray]:
    """{bone label: (3,) head position} for the bones that bound the segments (JOINT_BONES)."""
    heads = joint_regressor() @ np.asarray(vertices, dtype=np.float64)
    return dict(zip(JOINT_BONES, heads))


def _body_axes(joints: dict) -> tuple[np.ndarray, np.ndarray]:
    """(l, u): unit left-right axis (right to left hip joint centre) and up (mid-hip to neck, made orthogonal to l)."""
    lateral = _unit(joints["upperleg01.L"] - joints["upperleg01.R"])
    up = joints["neck01"] - 0.5 * (joints["upperleg01.L"] + joints["upperleg01.R"])
    return lateral, _unit(up - np.dot(up, lateral) * lateral)


def axilla_vertex(side: str = "l", segmentation: Segmentation | None = None) -> int:
    """Template vertex of the axilla: the lowest vertex of the upper arm's skin-weight ring."""
    seg = segmentation or template_segmentation()
    ring = seg.joint_rings[f"upper_arm_{side}"]
    return int(ring[np.argmin(load_template().vertices[ring, 2])])


def shoulder_cap_planes(vertices: np.ndarray, joints: dict | None = None, side: str = "l",
                        segmentation: Segmentation | None = None) -> tuple[tuple, tuple]:
    """The two half-spaces whose intersection is the shoulder cap: ((point, normal), (point, normal)).

    Zatsiorsky's upper arm begins at the plane through the acromion and the axilla that
    holds the antero-posterior axis a = u x l: normal n = unit(a x (acromion - axilla)),
    signed towards the arm's side. Below the armpit that plane runs on into the chest and
    the hips, so it is bounded by the plane through the axilla across the body's up axis u:
    the cap is {x : (x - m) . n > 0 and (x - axilla) . u > 0}, m the landmarks' midpoint.
    """
    v = np.asarray(vertices, dtype=np.float64)
    j = joints or joint_centres(v)
    lateral, up = _body_axes(j)
    acromion = v[LANDMARKS["left_acromion" if side == "l" else "right_acromion"]]
    axilla = v[axilla_vertex(side, segmentation)]
    normal = _unit(np.cross(np.cross(up, lateral), acromion - axilla))
    if np.dot(normal, lateral) * (1.0 if side == "l" else -1.0) < 0:
        normal = -normal
    return (0.5 * (acromion + axilla), normal), (axilla, up)


def iliospinale_plane(vertices: np.ndarray, joints: dict | None = None, side: str = "l",
                      tilt_deg: float = HIP_PLANE_TILT_DEG) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit normal towards the thigh) of Zatsiorsky's trunk-thigh plane on one side.

    n = cos(tilt) l - sin(tilt) u, with l the unit vector from the other hip joint centre
    to this side's, u the body's up (mid-hip to neck joint, made orthogonal to l); the
    plane passes through the crotch point, so it holds the antero-posterior axis l x u.
    """
    v = np.asarray(vertices, dtype=np.float64)
    j = joints or joint_centres(v)
    lateral, up = _body_axes(j)
    sign = 1.0 if side == "l" else -1.0
    tilt = np.deg2rad(tilt_deg)
    return v[LANDMARKS["crotch"]], sign * np.cos(tilt) * lateral - np.sin(tilt) * up


def neck_base_plane(vertices: np.ndarray, joints: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit normal towards the head) of the plane through the cervicale and the suprasternale.

    n = unit(l x (cervicale - suprasternale)), l the left-right axis between the hip joint
    centres, signed to point up; the point is the two landmarks' midpoint.
    """
    v = np.asarray(vertices, dtype=np.float64)
    j = joints or joint_centres(v)
    back, front = v[LANDMARKS["cervicale"]], v[LANDMARKS["suprasternale"]]
    normal = _unit(np.cross(_body_axes(j)[0], back - front))
    if np.dot(normal, j["head"] - j["neck01"]) < 0:
        normal = -normal
    return 0.5 * (back + front), normal


def midsagittal_plane(vertices: np.ndarray, joints: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(centre, unit normal towards the body's left): the plane halfway between the hip joints."""
    j = joints or joint_centres(vertices)
    left, right = j["upperleg01.L"], j["upperleg01.R"]
    normal = left - right
    return (left + right) / 2.0, normal / np.linalg.norm(normal)


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x)


PLANE_RETRY_SHIFTS_MM = (0.0, 10.0, 20.0, 30.0)
SEGMENT_CHILDREN = {s: tuple(c for c in SEGMENTS if SEGMENT_PARENT[c] == s) for s in SEGMENTS}


def _subtree(segment: str) -> tuple[str, ...]:
    return (segment,) + tuple(x for c in SEGMENT_CHILDREN[segment] for x in _subtree(c))


SEGMENT_SUBTREE = {s: _subtree(s) for s in SEGMENTS}


MAX_FOLDED_EDGE_FRACTION = 0.2
MIN_ISOPERIMETRIC_RATIO = 0.002  # a body is ~0.03; a sphere 0.094


def folded_edge_fraction(vertices: np.ndarray, segmentation: Segmentation | None = None) -> float:
    """Share of the body surface's edges whose two faces' normals meet at over 120 degrees (n_a . n_b < -1/2).

    The template and bodies fitted or synthesised from it: under 0.1 %; Gaussian noise of
    2 mm per coordinate: 14 %; 40 mm or shuffled vertices: about 50 %.
    """
    seg = segmentation or template_segmentation()
    tri = np.asarray(vertices, dtype=np.float64)[seg.body_faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    a, b = seg.face_adjacency[:, 0], seg.face_adjacency[:, 1]
    return float(np.mean(np.einsum("ij,ij->i", n[a], n[b]) < -0.5))


def _to_manifold(vertices: np.ndarray, faces: np.ndarray, vertex_ids: np.ndarray):
    import manifold3d  # noqa: PLC0415  (only the segmentation needs it)

    props = np.column_stack([vertices, vertex_ids.astype(np.float64)])
    mesh = manifold3d.Mesh64(vert_properties=props, tri_verts=faces.astype(np.uint64))
    m = manifold3d.Manifold(mesh)
    if m.status() != manifold3d.Error.NoError:
        raise InputError(f"the body surface is not a closed oriented 2-manifold ({m.status().name})")
    return m


def _to_trimesh(m) -> trimesh.Trimesh:
    mesh = m.to_mesh64()
    props = np.asarray(mesh.vert_properties, dtype=np.float64)
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    # Join vertices split only by a property seam (manifold3d lists them), never merely
    # coincident ones: a segment may pinch to a knife edge where two cut planes meet.
    target = np.arange(len(props))
    target[np.asarray(mesh.merge_from_vert, dtype=np.int64)] = np.asarray(mesh.merge_to_vert, dtype=np.int64)
    tri = trimesh.Trimesh(props[:, :3], target[faces], process=False)
    tri.remove_unreferenced_vertices()
    return tri


def segment_manifolds(vertices: np.ndarray, segmentation: Segmentation | None = None) -> dict:
    """{segment: manifold3d.Manifold}: the closed volumes that partition the body."""
    seg = segmentation or template_segmentation()
    v = np.asarray(vertices, dtype=np.float64)
    if v.shape != (len(seg.vertex_segment), 3):
        raise InputError(f"expected ({len(seg.vertex_segment)}, 3) vertices in template topology, got {v.shape}")
    if not np.isfinite(v).all():
        raise InputError("the vertices contain NaN or infinite coordinates")
    folded = folded_edge_fraction(v, seg)
    if folded > MAX_FOLDED_EDGE_FRACTION:
        # a crumpled surface (noise, shuffled vertices) can keep the plane cuts busy for minutes
        raise InputError(f"this is not a body surface: {100 * folded:.0f} % of its edges fold back on themselves "
                         f"(over {100 * MAX_FOLDED_EDGE_FRACTION:.0f} %; a body in template topology has under 0.1 %)")
    joints = joint_centres(v)  # once: the joint planes, the midsagittal plane and the shoulder caps share them
    planes = joint_planes(v, seg, joints)
    # Each vertex carries (index + 1) as a property; cut vertices carry interpolations,
    # never an exact integer of the right label, so they do not count below.
    ids = np.arange(len(v)) + 1.0
    body = _to_manifold(v, seg.body_faces, ids)
    # Isoperimetric ratio V / A^1.5: 0.094 for a sphere, ~0.03 for a body, 0 for a flattened one.
    # manifold3d 4 accepts a zero-volume surface, and cutting it exhausts memory: refuse it first.
    if body.volume() < MIN_ISOPERIMETRIC_RATIO * body.surface_area() ** 1.5:
        raise InputError("this is not a body surface: it encloses almost no volume for its area "
                         "(flattened or collapsed)")
    min_volume = 1e-9 * body.volume()  # slivers of zero volume where a plane grazes the surface
    mid_centre, mid_normal = midsagittal_plane(v, joints)
    caps = {f"upper_arm_{side}": shoulder_cap_planes(v, joints, side, seg) + ((mid_centre, sign * mid_normal),)
            for side, sign in (("l", 1.0), ("r", -1.0))}
    out = {}

    def labels_of(piece):
        props = np.asarray(piece.to_mesh64().vert_properties)[:, 3]
        idx = np.rint(props).astype(np.int64) - 1
        exact = (np.abs(props - np.rint(props)) < 1e-6) & (idx >= 0) & (idx < len(v))
        return seg.vertex_segment[idx[exact]]

    def split_off(piece, segment, child, centre, normal, subtree):
        distal, proximal = piece.split_by_plane(normal.tolist(), float(np.dot(normal, centre)))
        other = [proximal]
        if segment == "trunk" and child.endswith(("_l", "_r")):
            # a limb stays on its side: the thighs' planes would otherwise meet at the crotch
            sided = mid_normal if child.endswith("_l") else -mid_normal
            distal, across = distal.split_by_plane(sided.tolist(), float(np.dot(sided, mid_centre)))
            other.append(across)
        own = []
        for part in distal.decompose():
            if abs(part.volume()) < min_volume:
                continue
            labels = labels_of(part)
            share = np.isin(labels, subtree).mean() if len(labels) else 0.0
            (own if share > 0.5 else other).append(part)
        return own, other

    def peel(piece, segment):
        # Proximal first: cut a whole limb off the trunk, then the limb into its segments,
        # so each split works on the smallest mesh that holds the joint.
        for child in SEGMENT_CHILDREN[segment]:
            centre, normal = planes[child]
            subtree = np.array([SEGMENTS.index(x) for x in SEGMENT_SUBTREE[child]])
            # If a plane through the joint centre also cuts into the parent (a broad chest
            # under the armpit), the cut moves distally along the bone until it separates.
            for shift in PLANE_RETRY_SHIFTS_MM:
                own, other = split_off(piece, segment, child, centre + shift * normal, normal, subtree)
                if own:
                    break
            else:
                raise InputError(f"the {child} joint plane does not separate the {child} from the body")
            if child in caps:
                # the shoulder cap (deltoid over the joint) sits on the trunk's side of the ring plane
                trunk = _solid(other, min_volume)
                other = [trunk]
                cap, rest = trunk.split(half_space_solid(caps[child], trunk))  # one boolean, no re-union
                rest = sorted((p for p in rest.decompose() if abs(p.volume()) >= min_volume),
                              key=lambda m: -abs(m.volume()))
                if abs(cap.volume()) >= min_volume and rest:
                    # arm tissue below the armpit that only the cap joined to the trunk goes with it
                    own, other = own + [cap] + rest[1:], rest[:1]
            peel(_solid(own, min_volume), child)
            piece = _solid(other, min_volume)
        out[segment] = piece

    peel(body, "trunk")
    return {s: out[s] for s in SEGMENTS}


def half_space_solid(half_spaces, around):
    """The convex solid {x : (x - p) . n > 0 for every (p, n)}, clipped to a box holding `around` (a Manifold)."""
    import manifold3d  # noqa: PLC0415

    lo, hi = np.asarray(around.bounding_box()).reshape(2, 3)
    box = manifold3d.Manifold.cube(tuple(float(x) for x in hi - lo + 100.0), center=True)
    box = box.translate(tuple(float(x) for x in 0.5 * (lo + hi)))
    for point, normal in half_spaces:
        box = box.trim_by_plane(normal.tolist(), float(np.dot(normal, point)))
    return box


def _solid(pieces, min_volume: float):
    """Union of closed pieces, without the zero-volume slivers a grazing plane leaves."""
    import manifold3d  # noqa: PLC0415

    parts = [p for m in pieces for p in m.decompose() if abs(p.volume()) >= min_volume]
    union = parts[0] if len(parts) == 1 else manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    kept = [p for p in union.decompose() if abs(p.volume()) >= min_volume]
    if len(kept) == 1:
        return kept[0]
    # The kept pieces are disjoint, so their union is their composition; manifold3d 4 dropped
    # `compose` and names batch_boolean(Add) its replacement.
    if hasattr(manifold3d.Manifold, "compose"):
        return manifold3d.Manifold.compose(kept)
    return manifold3d.Manifold.batch_boolean(kept, manifold3d.OpType.Add)


def segment_meshes(vertices: np.ndarray, segmentation: Segmentation | None = None) -> dict[str, trimesh.Trimesh]:
    """{segment: closed trimesh.Trimesh} in the body's units and frame."""
    return {s: _to_trimesh(m) for s, m in segment_manifolds(vertices, segmentation).items()}


def body_mesh(vertices: np.ndarray, segmentation: Segmentation | None = None) -> trimesh.Trimesh:
    """The closed body surface (component 0) of a body in template topology."""
    seg = segmentation or template_segmentation()
    return trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), seg.body_faces, process=False)
