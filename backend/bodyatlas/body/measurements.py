"""Tape-measure measurements of bodies in template topology (mm).

Girths follow ISO 8559-1's tape: the body is cut by a plane at the landmark, the
section's body loop is kept (the trunk or neck, not the arms or the chin), and the girth
is the perimeter of that loop's convex hull (a tape bridges concavities such as the
spine's groove or the cleft between the breasts):

    girth = perimeter(conv{ p_e : e an edge of the loop crossing the plane }),
    p_e = a + (d_a / (d_a - d_b)) (b - a),   d = (x - o) . n  (signed distance to the plane).

Planes (o = origin, n = normal):

* chest_girth: horizontal, at the bust points' mean height (ISO 8559-1 5.3.4, ANSUR II
  chest circumference at the bust point level);
* waist_girth: horizontal, at the omphalion (ANSUR II waist circumference, omphalion);
* hip_girth: horizontal, at the buttock point, the greatest posterior protrusion;
* neck_girth: the tape just below the larynx, perpendicular to the neck's axis: planes
  parallel to the neck base plane (the plane through the cervicale and the suprasternale
  that contains the left-right axis) through the anterior neck points between 45 % and
  90 % of the way from the jugular notch to the chin; the girth is the smallest of
  these sections (the tape settles where the neck is narrowest below the larynx; lower
  planes cut the trapezius, higher ones reach the jaw);
* neck_base_girth: the tape over the cervicale, the side neck points and the
  suprasternale (ISO 8559-1): the closed surface path through these four points,
  projected onto the neck base plane, convex hull perimeter (a plane section there would
  also cut the trapezius; the projection drops the path's ups and downs over the
  trapezius' edge, which a tape bridges).

* thigh_girth (optional): horizontal, through the right gluteal furrow landmark (ANSUR II
  thigh circumference is taken at the gluteal furrow, just below the buttock; Anny has no
  crease there, so the landmark is the back of the thigh 20 mm below the crotch, see
  `landmarks.find_landmarks`). On the template: 510 mm; a plane perpendicular to the
  thigh's axis (7 deg off vertical) gives 508 mm, and the girth grows by ~0.5 mm per mm
  of height there, so the level's choice matters more than the plane's tilt;
* calf_girth (optional): the largest of the horizontal sections of the right lower leg
  through the calf levels, the most posterior vertex of each 10 mm band of height from 15 %
  to 60 % of the way from the knee joint down to the ankle joint (ANSUR II calf
  circumference, "maximum horizontal circumference"; 16 levels on the template, 4-17 mm
  apart); the range keeps the knee out;
* lower_thigh_girth (optional): horizontal, through the right suprapatella landmark (ANSUR II
  lower thigh circumference, "just above the knee": the front of the thigh 15 % of the way
  from the knee joint up to the hip joint on the template, see `landmarks.find_landmarks`);
* wrist_girth (optional): the right wrist, perpendicular to the forearm's long axis through the
  right stylion (ANSUR II wrist circumference, taken at the stylion perpendicular to the
  forearm's axis; relaxed and over bone, so a clean target). The axis runs from the elbow's to
  the wrist's joint centre, each estimated from the vertices as the template's bone head moved
  by the skin-weighted mean displacement of its bone's vertices (`arm_joint`), within 1-5 deg of
  Anny's own forearm axis on synthesised bodies (a 5 deg tilt lengthens a round section by
  0.2 %). On the template: 142 mm; 10 mm up the forearm the girth is 3-8 mm smaller (the wrist
  joint's bulge).
* forearm_girth (optional): the largest of the right forearm's sections perpendicular to the same
  axis through the points 10 %, 15 %, ..., 50 % of the way from the elbow's to the wrist's joint
  centre (ANSUR II forearm circumference, "maximum circumference of the forearm"; the range keeps
  the elbow's bulge out). ANSUR takes it with the fist clenched, ours is the relaxed arm, so it
  measures slightly less than ANSUR's on the same forearm (reports/inertia.md);
* foot_length (optional): the right foot's extent along its long axis, heel to the tip of the
  longest toe (ANSUR II foot length, standing); the axis is the template's horizontal direction
  from its heel point (the foot's most posterior vertex) to its toe point (the most anterior),
  6.5 deg inwards of straight ahead, and the extremes are taken among the foot's vertices within
  `FOOT_END_CANDIDATE_MM` of either end on the template;
* hand_length (optional): the straight distance from the right stylion to the right dactylion
  (ANSUR II hand length runs from the wrist crease at the stylion to the middle finger's tip).
* landmark heights (`names.HEIGHT_MEASUREMENTS`: cervicale_height, ..., lateral_malleolus_height):
  the landmark's height above the lowest skin vertex (the chest height: the bust points' mean),
  ANSUR II's "vertical distance from the standing surface to the landmark"; the acromial height
  (ANSUR: standing, arms hanging at the sides) on the body with the right arm lowered to hang
  vertically (`posture.arms_down`, Anny's skin weights), not in Anny's A-pose, which lifts the shoulder;
* trunk breadths and depths (`names.BREADTH_MEASUREMENTS`): the x (breadth) or y (depth) extent of the
  section points of the trunk's horizontal section (the trunk girths' edges) through the landmark:
  chest at the bust points, waist at the omphalion, buttock depth at the buttock point, hip breadth at
  the right trochanterion (ANSUR II: beam caliper, standing, horizontal). The chest breadth is ANSUR's
  with the arms hanging at the sides: the caliper touches the chest in front of the arms, so only the
  section points anterior to the anterior axillary folds count (y <= the folds' mean y, `FRONT_BREADTHS`);
  the whole section's breadth there includes the latissimus and the armpit's tissue behind the folds,
  which the A-pose leaves bare (+107 mm on men's held-back rows, +50 on women's).

Trunk girths use the vertices whose skin weight is mostly not on an arm bone; neck
girths also drop the head's vertices (the chin); leg girths keep only the right leg's
vertices (trunk vertices with x < 0 on the template: below the crotch the plane cuts
only the legs, and the hands, arm vertices, are already dropped); the wrist and forearm girths keep only
the right forearm's and wrist's vertices (skin weight mostly on `lowerarm*.R` / `wrist.R`), the
wrist's only those within 100 mm of the stylion on the template (one closed loop on every body
checked). Lengths:

* stature: top of the body's bounding box minus its bottom (vertex to sole), Z up;
* inseam: crotch height, the crotch landmark's height above the sole;
* shoulder_breadth: biacromial breadth, the straight distance between the acromia;
* sleeve_outseam: surface path acromion -> radiale -> stylion (ISO 8559-1 5.4.12);
* sleeve_length: surface path cervicale -> acromion -> olecranon -> ulnar stylion, the
  shirt sleeve from the centre back neck over the shoulder and the back of the elbow,
  plus `SLEEVE_POSTURE_ALLOWANCE_MM`: ANSUR II (and a tailor) measure it with the elbow
  flexed to 90 deg, where the tape wraps the olecranon, while the template's elbow is
  flexed 43 deg. The allowance (45 mm) is the mean difference between ANSUR II's
  spine-wrist sleeve length and this path on bodies fitted to the other ANSUR
  measurements (reports/synthesis.md).

A surface path is a fixed chain of template vertices (the shortest edge path on the
template between consecutive landmarks), measured as the polyline through the chain's
vertices taken every >= 20 mm of path, so the mesh's edge zig-zag does not lengthen it
(a tape lies straight across the small facets). The right arm is measured (ANSUR II
measures the right side).
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import ConvexHull

from bodyatlas.body.heights import HEIGHT_LANDMARKS
from bodyatlas.body.posture import arms_down
from bodyatlas.geometry import mesh_edges  # noqa: F401  (measurements.mesh_edges: the shared one)
from bodyatlas.body.names import BREADTH_MEASUREMENTS, CANONICAL_MEASUREMENTS, HEIGHT_MEASUREMENTS, MEASURABLE
from bodyatlas.errors import InputError

LEG_GIRTHS = ("thigh_girth", "calf_girth", "lower_thigh_girth")
ARM_GIRTHS = ("wrist_girth", "forearm_girth")
LIMB_GIRTHS = LEG_GIRTHS + ARM_GIRTHS
LEG_MEASUREMENTS = LEG_GIRTHS + ("foot_length",)  # those whose definitions use the leg's vertices
# breadth / depth -> (the girth whose plane it is taken in, axis: 0 = x (breadth), 1 = y (depth)); hip_breadth has
# its own plane (the trochanterion's)
BREADTH_PLANES = {"chest_breadth": ("chest_girth", 0), "chest_depth": ("chest_girth", 1),
                  "waist_breadth": ("waist_girth", 0), "waist_depth": ("waist_girth", 1),
                  "hip_breadth": ("hip_breadth", 0), "buttock_depth": ("hip_girth", 1)}
# breadths taken in front of the arms: only the section points anterior to (y <=) the mean y of these landmarks
FRONT_BREADTHS = {"chest_breadth": ("left_anterior_axillary_fold", "right_anterior_axillary_fold")}
GIRTHS = ("chest_girth", "waist_girth", "hip_girth", "neck_girth", "neck_base_girth") + LIMB_GIRTHS
PATH_SAMPLING_MM = 20.0
SLEEVE_POSTURE_ALLOWANCE_MM = 45.0
SLEEVE_SIDE = "right"
LEG_SIDE = "right"  # ANSUR II measures the right leg
ARM_SIDE = "right"  # and the right arm
# heights ANSUR II takes standing with the arms hanging at the sides, measured on the body with the measured
# arm lowered (`posture.arms_down`: Anny's A-pose lifts the shoulder's skin with the arm)
ARMS_DOWN_HEIGHTS = ("acromial_height",)
ARM_JOINTS = {"elbow": "lowerarm01", "wrist": "wrist"}  # the forearm's ends: Anny bones (+ ".L"/".R")
WRIST_CANDIDATE_RADIUS_MM = 100.0  # wrist section edges: within this of the stylion on the template
FOOT_END_CANDIDATE_MM = 30.0  # foot length: candidate heel and toe vertices, this far from each end on the template
FOREARM_LEVELS = tuple(np.round(np.arange(0.10, 0.501, 0.05), 2))  # fractions of the way elbow -> wrist
CALF_RANGE = (0.15, 0.6)  # calf levels: fractions of the way from the knee joint down to the ankle joint
CALF_LEVEL_SPACING_MM = 10.0


# ---------------------------------------------------------------- analytic primitives

def section_points(vertices: np.ndarray, edges: np.ndarray, origin, normal) -> np.ndarray:
    """(k, 3) points where the edges (E, 2) cross the plane through `origin` with `normal`.

    p = a + t (b - a), t = d_a / (d_a - d_b), for the edges whose end distances d change sign.
    """
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    d = (np.asarray(vertices) - np.asarray(origin, dtype=float)) @ n
    da, db = d[edges[:, 0]], d[edges[:, 1]]
    cross = (da * db < 0) | ((da == 0) & (db != 0))
    a, b = vertices[edges[cross, 0]], vertices[edges[cross, 1]]
    t = (da[cross] / (da[cross] - db[cross]))[:, None]
    return a + t * (b - a)


def plane_basis(normal) -> np.ndarray:
    """(2, 3) orthonormal in-plane axes of a plane with this normal."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = helper - n * (helper @ n)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(n, u)])


def convex_perimeter(points_2d: np.ndarray) -> float:
    """Perimeter of the convex hull of 2D points (the tape around them)."""
    p = np.asarray(points_2d, dtype=float)
    if len(p) < 3:
        return 0.0
    try:
        hull = ConvexHull(p)
    except Exception:  # collinear or degenerate: twice the extent along the line
        ext = p.max(0) - p.min(0)
        return float(2 * np.hypot(*ext))
    ring = p[hull.vertices]
    return float(np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1).sum())


def girth_at_plane(vertices: np.ndarray, edges: np.ndarray, origin, normal) -> float:
    """Tape girth: perimeter of the convex hull of the plane section of `edges` (mm)."""
    pts = section_points(vertices, edges, origin, normal)
    return convex_perimeter(pts @ plane_basis(normal).T)


def girth_at_height(vertices: np.ndarray, faces_or_edges: np.ndarray, height: float) -> float:
    """Tape girth of a mesh at a horizontal plane z = height (Z up)."""
    e = np.asarray(faces_or_edges)
    edges = mesh_edges(e) if e.shape[1] == 3 else e
    return girth_at_plane(np.asarray(vertices, dtype=float), edges, (0.0, 0.0, height), (0.0, 0.0, 1.0))


def polyline_length(points: np.ndarray) -> np.ndarray:
    """Length of polylines (..., k, 3)."""
    return np.linalg.norm(np.diff(points, axis=-2), axis=-1).sum(axis=-1)


# ---------------------------------------------------------------- template definitions

@functools.lru_cache(maxsize=1)
def definitions():
    """Everything `measure` needs, derived once from the template: edge sets and surface paths."""
    from bodyatlas.body.landmarks import (ARM_BONE_PREFIXES, HEAD_BONE_PREFIXES, LANDMARKS, bone_weight,
                                          neck_front_profile)
    from bodyatlas.body.template import load_template

    t = load_template()
    edges = mesh_edges(t.faces)
    body = t.component_labels == 0
    trunk = body & (bone_weight(t, ARM_BONE_PREFIXES) < 0.5)
    neck = trunk & (bone_weight(t, HEAD_BONE_PREFIXES) < 0.5)
    leg = trunk & (np.sign(t.vertices[:, 0]) == (1.0 if LEG_SIDE == "left" else -1.0))  # +X is the body's left
    trunk_edges = edges[trunk[edges].all(axis=1)]
    neck_edges = edges[neck[edges].all(axis=1)]
    leg_edges = edges[leg[edges].all(axis=1)]
    forearm = body & (bone_weight(t, ("lowerarm", "wrist"), ARM_SIDE[0].upper()) > 0.5)
    forearm_edges = edges[forearm[edges].all(axis=1)]

    s = SLEEVE_SIDE
    paths = {
        "sleeve_outseam": surface_path(t.vertices, edges, body, [LANDMARKS[f"{s}_acromion"], LANDMARKS[f"{s}_radiale"],
                                                                 LANDMARKS[f"{s}_stylion"]]),
        "sleeve_length": surface_path(t.vertices, edges, body, [LANDMARKS["cervicale"], LANDMARKS[f"{s}_acromion"],
                                                                LANDMARKS[f"{s}_olecranon"],
                                                                LANDMARKS[f"{s}_ulnar_stylion"]]),
    }
    paths["neck_base_girth"] = surface_path(t.vertices, edges, body, [
        LANDMARKS["cervicale"], LANDMARKS["left_neck_point"], LANDMARKS["suprasternale"],
        LANDMARKS["right_neck_point"], LANDMARKS["cervicale"]])
    chain = neck_front_profile(t, LANDMARKS["suprasternale"])
    rise = t.vertices[chain, 2] - t.vertices[chain[0], 2]
    neck_levels = chain[(rise >= 0.45 * rise[-1]) & (rise <= 0.9 * rise[-1])]
    # Candidate edges of each girth: those within 120 mm of its plane on the template. The plane is
    # attached to a landmark, so on any body in template topology its section stays among them;
    # it keeps `measure` at a few milliseconds.
    calf_levels = calf_back_profile(t, leg)
    planes = girth_planes(t.vertices, dict(LANDMARKS), calf_levels)
    levels = {"neck_girth": neck_levels, "calf_girth": calf_levels}
    section_edges = {}
    stylion = t.vertices[LANDMARKS[f"{ARM_SIDE}_stylion"]]
    near_wrist = np.linalg.norm(t.vertices - stylion, axis=1) < WRIST_CANDIDATE_RADIUS_MM
    section_edges["wrist_girth"] = forearm_edges[near_wrist[forearm_edges].all(axis=1)]
    section_edges["forearm_girth"] = forearm_edges
    foot_axis, foot_ends = foot_definition(t, LEG_SIDE)
    for g in ("chest_girth", "waist_girth", "hip_girth", "hip_breadth", "neck_girth") + LEG_GIRTHS:
        e = neck_edges if g == "neck_girth" else leg_edges if g in LEG_GIRTHS else trunk_edges
        o, nrm = planes[g]
        origins = t.vertices[levels[g]] if g in levels else o[None]
        dist = (t.vertices[None] - origins[:, None]) @ nrm
        section_edges[g] = e[(np.abs(dist[:, e]) < 120.0).any(axis=(0, 2))]
    return {"trunk_edges": trunk_edges, "neck_edges": neck_edges, "leg_edges": leg_edges, "paths": paths,
            "neck_levels": neck_levels, "calf_levels": calf_levels, "section_edges": section_edges,
            "forearm_edges": forearm_edges, "arm_joints": arm_joint_weights(),
            "foot_axis": foot_axis, "foot_ends": foot_ends,
            "body_vertices": np.flatnonzero(body), "landmarks": dict(LANDMARKS)}


@functools.lru_cache(maxsize=1)
def arm_joint_weights() -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """{joint: (vertex ids, weights summing to 1, template head (3,))} of the measured arm's elbow and wrist.

    A joint centre of a body in template topology is h = t_b + sum_i w_i (v_i - t_i): the template's
    bone head moved by the skin-weighted mean displacement of the bone's vertices (`arm_joint`).
    """
    from bodyatlas.body.template import load_template

    t = load_template()
    s = ARM_SIDE[0].upper()
    out = {}
    for joint, bone in ARM_JOINTS.items():
        b = t.bone_labels.index(f"{bone}.{s}")
        w = np.asarray(t.skin_weight_matrix[:, b].todense()).ravel()
        ids = np.flatnonzero(w > 0)
        out[joint] = (ids, w[ids] / w[ids].sum(), t.bone_heads[b].astype(float))
    return out


def arm_joint(vertices: np.ndarray, joint: str, template_vertices=None) -> np.ndarray:
    """(3,) centre of the measured arm's `joint` ('elbow' | 'wrist') on one body (see `arm_joint_weights`)."""
    from bodyatlas.body.template import load_template

    ids, w, head = arm_joint_weights()[joint]
    t0 = load_template().vertices if template_vertices is None else template_vertices
    return head + w @ (np.asarray(vertices, dtype=float)[ids] - t0[ids])


def forearm_axis(vertices: np.ndarray) -> np.ndarray:
    """Unit vector from the measured arm's elbow centre to its wrist centre."""
    return forearm_levels(vertices)[1]


def foot_definition(template, side: str) -> tuple[np.ndarray, np.ndarray]:
    """((3,) horizontal unit axis heel -> toe, vertex ids of the candidate heel and toe ends) of one foot."""
    from bodyatlas.body.landmarks import bone_weight

    v = template.vertices
    foot = np.flatnonzero((template.component_labels == 0) & (bone_weight(template, ("foot", "toe"), side[0].upper()) > 0.5))
    toe, heel = v[foot[np.argmin(v[foot, 1])]], v[foot[np.argmax(v[foot, 1])]]  # the face looks towards -Y
    axis = np.array([toe[0] - heel[0], toe[1] - heel[1], 0.0])
    axis /= np.linalg.norm(axis)
    along = v[foot] @ axis
    ends = (along > along.max() - FOOT_END_CANDIDATE_MM) | (along < along.min() + FOOT_END_CANDIDATE_MM)
    return axis, foot[ends]


def forearm_levels(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((k, 3) origins, (3,) unit normal) of the forearm girth's candidate planes: perpendicular to the
    forearm's axis through the points `FOREARM_LEVELS` of the way from the elbow's to the wrist's centre."""
    elbow, wrist = arm_joint(vertices, "elbow"), arm_joint(vertices, "wrist")
    axis = (wrist - elbow) / np.linalg.norm(wrist - elbow)
    return elbow + np.asarray(FOREARM_LEVELS)[:, None] * (wrist - elbow), axis


def calf_back_profile(template, leg: np.ndarray) -> np.ndarray:
    """Calf levels: the leg's most posterior vertex in each 10 mm band of height from 15 % to 60 % of
    the way from the knee joint down to the ankle joint, top to bottom (template vertex ids)."""
    s = "L" if LEG_SIDE == "left" else "R"
    v = template.vertices
    knee = template.bone_heads[template.bone_labels.index(f"lowerleg01.{s}")]
    ankle = template.bone_heads[template.bone_labels.index(f"foot.{s}")]
    top, bottom = (knee[2] - f * (knee[2] - ankle[2]) for f in CALF_RANGE)
    out = []
    for z0 in np.arange(top, bottom, -CALF_LEVEL_SPACING_MM):
        c = np.flatnonzero(leg & (v[:, 2] <= z0) & (v[:, 2] > z0 - CALF_LEVEL_SPACING_MM))
        if len(c):
            out.append(int(c[np.argmax(v[c, 1])]))
    return np.asarray(out, dtype=np.int64)


def surface_path(vertices, edges, allowed, stops) -> np.ndarray:
    """Template vertex chain of the shortest edge path through `stops`, sampled every >= 20 mm."""
    keep = allowed[edges].all(axis=1)
    e = edges[keep]
    w = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    n = len(vertices)
    g = coo_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    chain = [stops[0]]
    for a, b in zip(stops[:-1], stops[1:]):
        _, pred = dijkstra(g, indices=a, return_predecessors=True)
        seg = [b]
        while seg[-1] != a:
            seg.append(int(pred[seg[-1]]))
        seg = seg[::-1]
        # keep vertices every >= PATH_SAMPLING_MM of path length, always the stops
        arc = np.r_[0, np.cumsum(np.linalg.norm(np.diff(vertices[seg], axis=0), axis=1))]
        picked, last = [], 0.0
        for i in range(1, len(seg) - 1):
            if arc[i] - last >= PATH_SAMPLING_MM and arc[-1] - arc[i] >= PATH_SAMPLING_MM / 2:
                picked.append(seg[i])
                last = arc[i]
        chain += picked + [b]
    return np.asarray(chain, dtype=np.int64)


def girth_planes(vertices: np.ndarray, landmarks=None, calf_levels=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{girth: (origin, normal)} of the tape planes on one body (see the module docstring)."""
    lm = definitions()["landmarks"] if landmarks is None else landmarks
    calf = definitions()["calf_levels"] if calf_levels is None else calf_levels
    v = vertices
    up = np.array([0.0, 0.0, 1.0])
    bust = 0.5 * (v[lm["left_bust_point"]] + v[lm["right_bust_point"]])
    cerv, supra = v[lm["cervicale"]], v[lm["suprasternale"]]
    lateral = np.array([1.0, 0.0, 0.0])
    neck_normal = np.cross(lateral, cerv - supra)  # contains the left-right axis and cervicale-suprasternale
    neck_normal /= np.linalg.norm(neck_normal)
    if neck_normal[2] < 0:
        neck_normal = -neck_normal
    fore_levels, fore_axis = forearm_levels(v)
    return {
        "chest_girth": (bust, up),
        "waist_girth": (v[lm["omphalion"]], up),
        "hip_girth": (v[lm["buttock_point"]], up),
        "hip_breadth": (v[lm["right_trochanterion"]], up),
        "neck_base_girth": (0.5 * (cerv + supra), neck_normal),
        "neck_girth": (v[lm["laryngeal_prominence"]], neck_normal),  # one of the levels tried
        "thigh_girth": (v[lm[f"{LEG_SIDE}_gluteal_furrow"]], up),
        "calf_girth": (v[calf[len(calf) // 2]], up),  # one of the levels tried
        "lower_thigh_girth": (v[lm[f"{LEG_SIDE}_suprapatella"]], up),
        "wrist_girth": (v[lm[f"{ARM_SIDE}_stylion"]], fore_axis),
        "forearm_girth": (fore_levels[len(FOREARM_LEVELS) // 2], fore_axis),  # one of the levels tried
    }


def measure(vertices: np.ndarray, faces=None, names=None) -> dict[str, float]:
    """Canonical measurements (mm) of one body in template topology, rest pose, Z up.

    `faces` is accepted for symmetry with mesh APIs but the template's connectivity is
    used (the body must be in template topology). `names` restricts the output, or asks for
    optional measurements (`names.OPTIONAL_MEASUREMENTS`: thigh, calf, lower thigh, wrist and forearm girth,
    foot and hand length),
    which are only measured when named.
    """
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"vertices must be (V, 3), got shape {v.shape}")
    d = definitions()
    if len(v) != 13718:
        raise InputError(f"the body has {len(v)} vertices; measurements need the template topology (13718)")
    if faces is not None and len(faces) != 27420:
        raise InputError("the faces are not the template's (27420 triangles): measure needs template topology")
    if not np.isfinite(v).all():
        raise InputError("the body's vertices contain NaN or infinite values")
    names = CANONICAL_MEASUREMENTS if names is None else tuple(names)
    unknown = [n for n in names if n not in MEASURABLE]
    if unknown:
        raise InputError(f"unknown measurements {unknown}: known ones are {', '.join(MEASURABLE)}")
    lm = d["landmarks"]
    zb = v[d["body_vertices"], 2]
    out: dict[str, float] = {}
    planes = girth_planes(v) if any(n in GIRTHS or n in BREADTH_PLANES for n in names) else {}
    for n in names:
        if n in ARMS_DOWN_HEIGHTS:  # ANSUR stands with the arms hanging: the arm lowered first (body/posture.py)
            down = arms_down(v, ARM_SIDE)
            out[n] = float(np.mean([down[lm[k], 2] for k in HEIGHT_LANDMARKS[n]]) - zb.min())
        elif n in HEIGHT_MEASUREMENTS:
            out[n] = float(np.mean([v[lm[k], 2] for k in HEIGHT_LANDMARKS[n]]) - zb.min())
        elif n in BREADTH_MEASUREMENTS:
            plane, axis = BREADTH_PLANES[n]
            pts = section_points(v, d["section_edges"][plane], *planes[plane])
            if n in FRONT_BREADTHS:  # only the chest in front of the arms (the anterior axillary folds)
                pts = pts[pts[:, 1] <= np.mean([v[lm[k], 1] for k in FRONT_BREADTHS[n]])]
            out[n] = float(np.ptp(pts[:, axis])) if len(pts) else 0.0
        elif n == "stature":
            out[n] = float(zb.max() - zb.min())
        elif n == "inseam":
            out[n] = float(v[lm["crotch"], 2] - zb.min())
        elif n == "shoulder_breadth":
            out[n] = float(np.linalg.norm(v[lm["left_acromion"]] - v[lm["right_acromion"]]))
        elif n == "foot_length":
            along = v[d["foot_ends"]] @ d["foot_axis"]
            out[n] = float(along.max() - along.min())
        elif n == "hand_length":
            out[n] = float(np.linalg.norm(v[lm[f"{ARM_SIDE}_stylion"]] - v[lm[f"{ARM_SIDE}_dactylion"]]))
        elif n == "neck_base_girth":
            o, nb = planes[n]
            out[n] = convex_perimeter((v[d["paths"][n]] - o) @ plane_basis(nb).T)
        elif n in d["paths"]:
            out[n] = float(polyline_length(v[d["paths"][n]])) + (SLEEVE_POSTURE_ALLOWANCE_MM if n == "sleeve_length" else 0.0)
        elif n == "neck_girth":
            normal = planes[n][1]
            out[n] = min(girth_at_plane(v, d["section_edges"][n], v[i], normal) for i in d["neck_levels"])
        elif n == "calf_girth":
            out[n] = max(girth_at_plane(v, d["section_edges"][n], v[i], planes[n][1]) for i in d["calf_levels"])
        elif n == "forearm_girth":
            origins, axis = forearm_levels(v)
            out[n] = max(girth_at_plane(v, d["section_edges"][n], o, axis) for o in origins)
        else:
            out[n] = girth_at_plane(v, d["section_edges"][n], *planes[n])
    return out


def tape_loop(points: np.ndarray, origin, normal) -> np.ndarray:
    """(k, 3) the tape around `points` in the plane (origin, normal): their convex hull in the plane,
    in order, as points on the plane; its perimeter is `convex_perimeter` of the projected points."""
    basis = plane_basis(normal)
    o = np.asarray(origin, dtype=float)
    p2 = (np.asarray(points, dtype=float) - o) @ basis.T
    if len(p2) < 3:
        return o + p2 @ basis
    try:
        ring = p2[ConvexHull(p2).vertices]
    except Exception:  # collinear or degenerate: the tape is the extent, there and back
        ring = p2[[np.argmin(p2 @ (p2.max(0) - p2.min(0))), np.argmax(p2 @ (p2.max(0) - p2.min(0)))]]
    return o + ring @ basis


def measurement_loops(vertices: np.ndarray, names=("chest_girth", "waist_girth", "hip_girth", "neck_girth")) -> dict:
    """{girth: {"origin", "normal", "loop": (k, 3) tape points, "length": mm}} of one body (mm, Z up).

    The plane each girth of `measure` is taken in (for the neck, calf and forearm: the level it
    chose) and the tape's loop there; `length` equals `measure`'s value (the loop's perimeter).
    """
    v = np.asarray(vertices, dtype=float)
    if v.shape != (13718, 3) or not np.isfinite(v).all():
        raise InputError(f"measurement loops need a finite body in template topology (13718, 3), got {v.shape}")
    unknown = [n for n in names if n not in GIRTHS]
    if unknown:
        raise InputError(f"no tape loop for {unknown}: girths are {', '.join(GIRTHS)}")
    d = definitions()
    planes = girth_planes(v)
    out = {}
    for n in names:
        origin, normal = planes[n]
        if n == "neck_base_girth":
            points = v[d["paths"][n]]
        else:
            if n == "neck_girth":
                origin = v[min(d["neck_levels"], key=lambda i: girth_at_plane(v, d["section_edges"][n], v[i], normal))]
            elif n == "calf_girth":
                origin = v[max(d["calf_levels"], key=lambda i: girth_at_plane(v, d["section_edges"][n], v[i], normal))]
            elif n == "forearm_girth":
                origins, normal = forearm_levels(v)
                origin = max(origins, key=lambda o: girth_at_plane(v, d["section_edges"][n], o, normal))
            points = section_points(v, d["section_edges"][n], origin, normal)
        loop = tape_loop(points, origin, normal)
        length = float(np.linalg.norm(loop - np.roll(loop, 1, axis=0), axis=1).sum()) if len(loop) >= 3 else 0.0
        out[n] = {"origin": np.asarray(origin, dtype=float), "normal": np.asarray(normal, dtype=float) /
                  np.linalg.norm(normal), "loop": loop, "length": length}
    return out
