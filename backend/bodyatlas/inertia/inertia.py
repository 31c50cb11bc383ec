"""Segment masses, centres of mass and inertia tensors of a body in template topology.

For a closed, consistently oriented triangle mesh of uniform density rho, the mass
properties follow exactly from the divergence theorem (Mirtich 1996; Eberly's
polyhedral mass properties, as trimesh computes them):

    V = integral dV,   m = rho V,   c = (1/V) integral x dV,
    I_c = rho integral (|x - c|^2 E - (x - c)(x - c)^T) dV     (about the centre of mass).

Moving the reference point from c to a point o (parallel-axis theorem):

    I_o = I_c + m (|d|^2 E - d d^T),   d = c - o,

and rotating to axes R (columns = the frame's axes in body coordinates): I' = R^T I R.

Densities per segment are Dempster's (1955) cadaver values as tabulated by Winter,
*Biomechanics and Motor Control of Human Movement* (4th ed., 2009), Table 4.1; one
whole-body density may be given instead.

The living body (`density="living"`): a cadaver's trunk was immersed with its lungs
collapsed, a living one holds its functional residual capacity (FRC) of air at rest — the
volume left in the lungs at the end of a quiet breath out. The mesh of a measured or scanned
person encloses that air, so the trunk's tissue occupies V_trunk - FRC:

    m_trunk = rho_D,trunk (V_trunk - FRC),  i.e.  rho_trunk = rho_D,trunk (1 - FRC / V_trunk),

every other segment keeping Dempster's density (air, 1.2 kg/m^3, is left out). FRC (litres)
is predicted by the ERS/ECCS reference equations (Quanjer et al. 1993, "Lung volumes and
forced ventilatory flows", Eur Respir J 6 Suppl 16:5-40, adults 18-70 years):

    men    FRC = 2.34 H + 0.009 A - 1.09   (residual SD 0.60 l)
    women  FRC = 2.24 H + 0.001 A - 1.00   (residual SD 0.50 l)

H the stature in metres (the mesh's vertical extent), A the age in years, clamped to
[25, 70] (18-25: the plateau, for which the report says to use 25; above 70, outside its
reference data, held at 70). A body of no known age (a scan; the store keeps no age) takes
DEFAULT_AGE_YEARS = 30, near the ANSUR II soldiers' median (26 men, 29 women on the
held-back rows; the age term is 9 ml a year for men, 1 ml for women); one of no known
gender the mean of the two equations. The air is spread over the whole trunk (its centre
of mass unchanged, its inertia scaled with its mass): the lungs sit in the upper trunk,
so the trunk's real centre of mass is a few mm lower than this puts it.
DEFAULT_DENSITY is 'living' (since 2026-12-18; 'dempster' before): against ANSUR II's `weightkg` on
held-back rows (60 + 60, benchmarks/mass_density.py) it gives a mass MAPE of 2.92 / 2.45 % (men / women)
against Dempster's 2.56 / 4.40 %, the only one within issue 18's 4 % for both; on the inertia report's
random sample (100 + 100) 2.82 / 2.87 % against 3.15 / 2.86 % (reports/synthesis.md, reports/inertia.md).

Reference mass fractions are de Leva's (1996) adjustment of Zatsiorsky & Seluyanov's
gamma-scan data (J. Biomech. 29(9):1223-1230, Table 4), for the comparison in
reports/inertia.md.

Units: lengths in mm (the project's unit), masses in kg, inertia tensors in kg m^2
(the unit simulation engines take). Body frame: the template's, Z up, X towards the
body's left, the face towards -Y.
"""

from __future__ import annotations

import numpy as np
import trimesh

from bodyatlas.inertia.segments import (
    SEGMENT_END_BONE,
    SEGMENT_JOINT_BONE,
    SEGMENT_PARENT,
    SEGMENTS,
    Segmentation,
    body_mesh,
    joint_centres,
    joint_planes,
    segment_meshes,
    shoulder_cap_planes,
    template_segmentation,
)
from bodyatlas.errors import InputError

MM_TO_M = 1e-3

# Dempster (1955) via Winter (2009) Table 4.1, converted from g/cm^3 (kg/l) to kg/m^3.
DEMPSTER_DENSITY_KG_M3 = {
    "head": 1110.0,  # head and neck
    "trunk": 1030.0,
    "upper_arm": 1070.0,
    "forearm": 1130.0,
    "hand": 1160.0,
    "thigh": 1050.0,
    "shank": 1090.0,  # "leg"
    "foot": 1100.0,
}
DENSITY_SOURCE = "Dempster (1955), segment densities as tabulated by Winter (2009), Table 4.1"
LIVING_SOURCE = ("Dempster (1955) tissue densities (Winter 2009, Table 4.1), the trunk less its functional "
                 "residual capacity of air (ERS/ECCS reference equations, Quanjer et al. 1993)")
# ERS/ECCS 1993 (Quanjer et al., Eur Respir J 6 Suppl 16): FRC (l) = a H (m) + b A (years) + c
ERS_FRC_COEFFICIENTS = {"male": (2.34, 0.009, -1.09), "female": (2.24, 0.001, -1.00)}
ERS_AGE_RANGE = (25.0, 70.0)
DEFAULT_AGE_YEARS = 30.0
DENSITY_MODELS = ("living", "dempster")
DEFAULT_DENSITY = "living"

# de Leva (1996), Table 4: segment mass as a percentage of body mass (one side for limbs).
DE_LEVA_MASS_PERCENT = {
    "female": {"head": 6.68, "trunk": 42.57, "upper_arm": 2.55, "forearm": 1.38, "hand": 0.56,
               "thigh": 14.78, "shank": 4.81, "foot": 1.29},
    "male": {"head": 6.94, "trunk": 43.46, "upper_arm": 2.71, "forearm": 1.62, "hand": 0.61,
             "thigh": 14.16, "shank": 4.33, "foot": 1.37},
}
# de Leva (1996), Table 4: the subjects' mean stature (m) and mass (kg) (Zatsiorsky's young adults).
DE_LEVA_SUBJECTS = {"female": (1.735, 61.99), "male": (1.741, 73.00)}
DE_LEVA_SOURCE = ("de Leva P. (1996) Adjustments to Zatsiorsky-Seluyanov's segment inertia "
                  "parameters. J. Biomech. 29(9):1223-1230, Table 4")

FRAME_NOTE = ("body frame: Z up, X towards the body's left, the face towards -Y, mm; glTF (Y up, m) "
              "has (x, y, z)_gltf = (x, z, -y) / 1000. Segment (bone) frame: origin at the "
              "segment's proximal joint centre, Y from it towards the distal joint, X the body's X "
              "made orthogonal to Y, Z = X x Y.")


def segment_kind(segment: str) -> str:
    """'thigh_l' -> 'thigh'."""
    return segment[:-2] if segment.endswith(("_l", "_r")) else segment


def density_model(density: str | float) -> str:
    """'living', 'dempster' or the uniform density as a number string ('1050'); ValueError if neither."""
    if isinstance(density, str) and density.strip().lower() in DENSITY_MODELS:
        return density.strip().lower()
    return f"{next(iter(segment_densities(density).values())):g}"


def functional_residual_capacity_l(stature_m: float, gender: str | None = None,
                                   age_years: float | None = None) -> float:
    """FRC in litres by the ERS/ECCS 1993 equations (module docstring); age clamped to [25, 70] years,
    DEFAULT_AGE_YEARS when unknown; gender None (or unknown): the mean of the men's and women's."""
    age = DEFAULT_AGE_YEARS if age_years is None else float(age_years)
    if not np.isfinite(age) or not 0.0 <= age <= 130.0:
        raise InputError(f"an age of {age_years!r} years is implausible")
    age = min(max(age, ERS_AGE_RANGE[0]), ERS_AGE_RANGE[1])
    h = float(stature_m)
    if not np.isfinite(h) or not 0.5 <= h <= 2.8:
        raise InputError(f"a stature of {stature_m!r} m is implausible")
    keys = [gender] if gender in ERS_FRC_COEFFICIENTS else list(ERS_FRC_COEFFICIENTS)
    return float(np.mean([a * h + b * age + c for a, b, c in (ERS_FRC_COEFFICIENTS[k] for k in keys)]))


def segment_densities(density: str | float = "dempster") -> dict[str, float]:
    """{segment: kg/m^3}: Dempster's per-segment values ('dempster', and the tissue densities of 'living',
    whose trunk `body_inertia` then lowers by the lungs' air), or one whole-body density."""
    if isinstance(density, str):
        if density.strip().lower() not in DENSITY_MODELS:
            try:
                density = float(density)
            except ValueError:
                raise InputError(f"density must be 'living', 'dempster' or a number in kg/m^3, got {density!r}") from None
        else:
            return {s: DEMPSTER_DENSITY_KG_M3[segment_kind(s)] for s in SEGMENTS}
    rho = float(density)
    if not 500.0 <= rho <= 2000.0:
        raise InputError(f"a body density of {rho:g} kg/m^3 is implausible (human tissue is ~900-1200 kg/m^3)")
    return {s: rho for s in SEGMENTS}


def mass_properties(mesh: trimesh.Trimesh, density_kg_m3: float) -> dict:
    """Exact polyhedral mass properties of a closed mesh in mm with a uniform density.

    Returns volume_m3, mass_kg, com_mm (3,) and inertia_kg_m2 (3, 3) about the centre
    of mass in the mesh's axes (trimesh's `mass_properties`, computed in metres).
    """
    if not mesh.is_watertight:
        raise InputError("mass properties need a closed (watertight) mesh")
    metres = trimesh.Trimesh(np.asarray(mesh.vertices) * MM_TO_M, mesh.faces, process=False)
    props = trimesh.triangles.mass_properties(metres.triangles, density=density_kg_m3)
    if props.volume <= 0:
        raise InputError("the mesh encloses no volume (its faces may be inside out)")
    return {"volume_m3": float(props.volume), "mass_kg": float(props.mass),
            "com_mm": np.asarray(props.center_mass) / MM_TO_M, "inertia_kg_m2": np.asarray(props.inertia)}


def parallel_axis(inertia_com: np.ndarray, mass: float, offset_m: np.ndarray) -> np.ndarray:
    """I_o = I_c + m (|d|^2 E - d d^T), d = c - o (metres)."""
    d = np.asarray(offset_m, dtype=np.float64)
    return np.asarray(inertia_com) + mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))


def segment_frames(vertices: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{segment: (origin_mm (3,), R (3, 3))}: columns of R are the frame's X, Y, Z in body axes."""
    joints = joint_centres(vertices)
    frames = {}
    for s in SEGMENTS:
        origin = joints[SEGMENT_JOINT_BONE[s]]
        y = joints[SEGMENT_END_BONE[s]] - origin
        y /= np.linalg.norm(y)
        x = np.array([1.0, 0.0, 0.0]) - y[0] * y
        x /= np.linalg.norm(x)
        frames[s] = (origin, np.column_stack([x, y, np.cross(x, y)]))
    return frames


def segment_inertias(meshes: dict[str, trimesh.Trimesh], densities: dict[str, float],
                     frames: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> dict[str, dict]:
    """Mass properties of each segment mesh, plus its COM and inertia in its own frame if given."""
    out = {}
    for s, mesh in meshes.items():
        p = mass_properties(mesh, densities[s])
        if frames is not None and s in frames:
            origin, rot = frames[s]
            p["com_local_mm"] = rot.T @ (p["com_mm"] - origin)
            p["inertia_local_kg_m2"] = rot.T @ p["inertia_kg_m2"] @ rot
        out[s] = p
    return out


def _combine(parts: list[dict]) -> dict:
    """Mass, COM and inertia about the common COM of several rigid parts (parallel-axis)."""
    mass = sum(p["mass_kg"] for p in parts)
    com = sum(p["mass_kg"] * p["com_mm"] for p in parts) / mass
    inertia = sum(parallel_axis(p["inertia_kg_m2"], p["mass_kg"], (p["com_mm"] - com) * MM_TO_M) for p in parts)
    return {"mass_kg": mass, "com_mm": com, "inertia_kg_m2": inertia}


def _r(x, nd=6):
    return np.round(np.asarray(x, dtype=np.float64), nd).tolist()


def living_trunk_density(tissue_kg_m3: float, trunk_volume_m3: float, lung_air_l: float) -> float:
    """rho_trunk = rho_tissue (1 - FRC / V_trunk): the trunk's mass is its tissue's, V_trunk - FRC."""
    air = lung_air_l * 1e-3
    if not 0.0 <= air < 0.5 * trunk_volume_m3:
        raise InputError(f"{lung_air_l:.2f} l of lung air does not fit a trunk of {trunk_volume_m3 * 1e3:.1f} l")
    return tissue_kg_m3 * (1.0 - air / trunk_volume_m3)


def body_inertia(vertices: np.ndarray, density: str | float = None,
                 segmentation: Segmentation | None = None, gender: str | None = None,
                 age_years: float | None = None) -> dict:
    """JSON-able inertial model of one body in template topology (vertices in mm).

    `density`: 'living' (Dempster's tissue, the trunk less the lungs' FRC of air, which needs the
    body's stature, taken from the mesh, its `gender` and `age_years`: see the module docstring),
    'dempster' (the cadaver densities), or one whole-body density in kg/m^3; None: DEFAULT_DENSITY.

    {"mass_kg", "volume_l", "com_mm", "inertia_kg_m2" (whole body about its COM),
     "density": {"source", "model", "kg_m3": {segment: rho}, and for 'living' "lung_air_l",
                 "stature_m", "age_years" (as used), "gender"}, "frame": note,
     "segments": {name: {"parent", "volume_l", "mass_kg", "mass_fraction", "density_kg_m3",
                         "com_mm", "inertia_kg_m2" (about the COM, body axes),
                         "principal_moments_kg_m2", "frame": {"bone", "origin_mm", "axes"},
                         "com_local_mm", "inertia_local_kg_m2" (bone frame),
                         "joint": {"centre_mm", "normal"} (the cut plane to the parent),
                         "shoulder_cap" (upper arms): {"acromion_axilla_plane", "axilla_level_plane":
                             {"point_mm", "normal"}} (the tissue beyond both planes is the arm's)}},
     "closed_body_volume_l": volume of the whole closed body surface, the segments' sum}.
    """
    seg = segmentation or template_segmentation()
    v = np.asarray(vertices, dtype=np.float64)
    density = DEFAULT_DENSITY if density is None else density
    model = density_model(density)
    densities = segment_densities(density)
    meshes = segment_meshes(v, seg)
    density_doc = {"source": {"dempster": DENSITY_SOURCE, "living": LIVING_SOURCE}.get(model, "one whole-body density"),
                   "model": model if model in DENSITY_MODELS else "uniform"}
    if model == "living":
        stature_m = float(v[:, 2].max() - v[:, 2].min()) * MM_TO_M
        air_l = functional_residual_capacity_l(stature_m, gender, age_years)
        if not meshes["trunk"].is_watertight:
            raise InputError("mass properties need a closed (watertight) mesh")
        densities["trunk"] = round(living_trunk_density(densities["trunk"], meshes["trunk"].volume * MM_TO_M ** 3,
                                                        air_l), 3)
        age = DEFAULT_AGE_YEARS if age_years is None else float(age_years)
        density_doc.update(lung_air_l=round(air_l, 4), stature_m=round(stature_m, 4),
                           age_years=round(min(max(age, ERS_AGE_RANGE[0]), ERS_AGE_RANGE[1]), 2),
                           gender=gender if gender in ERS_FRC_COEFFICIENTS else None)
    frames = segment_frames(v)
    joints = joint_centres(v)
    planes = joint_planes(v, seg, joints)
    props = segment_inertias(meshes, densities, frames)
    whole = _combine(list(props.values()))
    total = whole["mass_kg"]
    segments = {}
    for s in SEGMENTS:
        p, (origin, rot) = props[s], frames[s]
        entry = {
            "parent": SEGMENT_PARENT[s],
            "volume_l": round(p["volume_m3"] * 1e3, 6),
            "mass_kg": round(p["mass_kg"], 6),
            "mass_fraction": round(p["mass_kg"] / total, 6),
            "density_kg_m3": densities[s],
            "com_mm": _r(p["com_mm"], 3),
            "inertia_kg_m2": _r(p["inertia_kg_m2"], 9),
            "principal_moments_kg_m2": _r(np.linalg.eigvalsh(p["inertia_kg_m2"]), 9),
            "frame": {"bone": SEGMENT_JOINT_BONE[s], "origin_mm": _r(origin, 3), "axes": _r(rot.T, 9)},
            "com_local_mm": _r(p["com_local_mm"], 3),
            "inertia_local_kg_m2": _r(p["inertia_local_kg_m2"], 9),
        }
        if s in planes:
            entry["joint"] = {"centre_mm": _r(planes[s][0], 3), "normal": _r(planes[s][1], 6)}
        if s.startswith("upper_arm_"):
            (mid, normal), (axilla, up) = shoulder_cap_planes(v, joints, s[-1], seg)
            entry["shoulder_cap"] = {"acromion_axilla_plane": {"point_mm": _r(mid, 3), "normal": _r(normal, 6)},
                                     "axilla_level_plane": {"point_mm": _r(axilla, 3), "normal": _r(up, 6)}}
        segments[s] = entry
    return {
        "mass_kg": round(total, 6),
        "volume_l": round(sum(p["volume_m3"] for p in props.values()) * 1e3, 6),
        "closed_body_volume_l": round(body_mesh(v, seg).volume * 1e-6, 6),
        "com_mm": _r(whole["com_mm"], 3),
        "inertia_kg_m2": _r(whole["inertia_kg_m2"], 9),
        "density": {**density_doc, "kg_m3": densities},
        "frame": FRAME_NOTE,
        "segments": segments,
    }


# Body frame (Z up, mm) -> glTF (Y up, m): (x, y, z) -> (x, z, -y), as body/export.py writes GLB.
ZUP_TO_GLTF = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def inertia_extras(vertices: np.ndarray, density: str | float = None, inertia: dict | None = None,
                   gender: str | None = None, age_years: float | None = None) -> dict:
    """glTF `extras` for a body's GLB, in the GLB's own frame (Y up, metres).

    {"bodyatlas_inertia": {"units", "frame", "mass_kg", "com_m", "inertia_kg_m2",
     "density_source", "segments": {name: {"parent", "mass_kg", "volume_m3", "density_kg_m3",
     "com_m", "inertia_kg_m2" (about the COM), "joint_m" (proximal joint centre)}}}}.
    Points map as p' = R p / 1000 and tensors as I' = R I R^T, R = ZUP_TO_GLTF.
    """
    r = inertia or body_inertia(vertices, density, gender=gender, age_years=age_years)
    rot = ZUP_TO_GLTF

    def point(p):
        return _r(rot @ np.asarray(p) * MM_TO_M, 6)

    def tensor(t):
        return _r(rot @ np.asarray(t) @ rot.T, 9)

    segs = {s: {"parent": e["parent"], "mass_kg": e["mass_kg"], "volume_m3": round(e["volume_l"] * 1e-3, 9),
                "density_kg_m3": e["density_kg_m3"], "com_m": point(e["com_mm"]),
                "inertia_kg_m2": tensor(e["inertia_kg_m2"]), "joint_m": point(e["frame"]["origin_mm"])}
            for s, e in r["segments"].items()}
    return {"bodyatlas_inertia": {
        "units": {"length": "m", "mass": "kg", "inertia": "kg m^2"},
        "frame": "the GLB's frame: Y up, metres; tensors about each centre of mass in these axes",
        "mass_kg": r["mass_kg"], "com_m": point(r["com_mm"]), "inertia_kg_m2": tensor(r["inertia_kg_m2"]),
        "density_source": r["density"]["source"], "segments": segs}}


def to_mjcf(vertices: np.ndarray, inertia: dict | None = None, name: str = "body") -> str:
    """MuJoCo MJCF of the body as a kinematic tree with the segments' inertias.

    The trunk is the free-floating root; every other segment is a body whose origin is
    its proximal joint centre, attached to its parent there by one limited hinge per
    anatomical motion (flexion, abduction, rotation...: `inertia/joint_limits.py`, AAOS ranges
    of motion, each hinge's `ref` the angle the body's pose already has). Body axes
    are the world's (Z up, metres); each <inertial> gives the segment's mass, COM and
    full inertia tensor about the COM. A capsule per segment is for display only
    (contype/conaffinity 0, no mass: the explicit <inertial> is what MuJoCo uses).
    """
    from xml.sax.saxutils import quoteattr  # noqa: PLC0415

    from bodyatlas.inertia.joint_limits import SOURCE as LIMITS_SOURCE  # noqa: PLC0415
    from bodyatlas.inertia.joint_limits import joint_hinges, palm_normal  # noqa: PLC0415
    from bodyatlas.inertia.segments import template_segmentation  # noqa: PLC0415

    inertia = inertia or body_inertia(vertices)
    segs = inertia["segments"]
    joints = joint_centres(vertices)
    seg = template_segmentation()
    palms = {h: palm_normal(np.asarray(vertices)[seg.segment_vertices(h)]) for h in ("hand_l", "hand_r")}
    hinges = joint_hinges(joints, {s: (SEGMENT_JOINT_BONE[s], SEGMENT_END_BONE[s], SEGMENT_PARENT[s])
                                   for s in SEGMENTS}, palms)

    def origin(s):
        return np.asarray(joints[SEGMENT_JOINT_BONE[s]]) * MM_TO_M

    def fmt(x):
        return " ".join(f"{float(a):.6g}" for a in np.ravel(x))

    children = {s: [c for c in SEGMENTS if SEGMENT_PARENT[c] == s] for s in SEGMENTS}
    lines = [f"<mujoco model={quoteattr(name)}>",
             f"  <!-- joint ranges (radians, from the anatomical zero; each hinge's ref is this body's pose): "
             f"{LIMITS_SOURCE} -->",
             '  <compiler angle="radian" inertiafromgeom="false"/>',
             '  <option gravity="0 0 -9.81"/>',
             "  <worldbody>"]

    def emit(s, parent_origin, depth):
        pad = "  " * depth
        o = origin(s)
        e = segs[s]
        com = np.asarray(e["com_mm"]) * MM_TO_M - o
        inert = np.asarray(e["inertia_kg_m2"])
        full = [inert[0, 0], inert[1, 1], inert[2, 2], inert[0, 1], inert[0, 2], inert[1, 2]]
        lines.append(f'{pad}<body name="{s}" pos="{fmt(o - parent_origin)}">')
        if SEGMENT_PARENT[s] is None:
            lines.append(f'{pad}  <freejoint name="root"/>')
        else:
            for h in hinges[s]:
                lines.append(f'{pad}  <joint name="{h["name"]}" type="hinge" pos="0 0 0" axis="{fmt(h["axis"])}" '
                             f'limited="true" range="{fmt(h["range"])}" ref="{h["ref"]:.6g}"/>')
        lines.append(f'{pad}  <inertial pos="{fmt(com)}" mass="{e["mass_kg"]:.9g}" fullinertia="{fmt(full)}"/>')
        end = np.asarray(joints[SEGMENT_END_BONE[s]]) * MM_TO_M - o
        length = max(float(np.linalg.norm(end)), 1e-3)
        radius = float(np.sqrt(e["volume_l"] * 1e-3 / (np.pi * length)))
        lines.append(f'{pad}  <geom type="capsule" fromto="0 0 0 {fmt(end)}" size="{radius:.4g}" '
                     f'contype="0" conaffinity="0" mass="0" rgba="0.8 0.6 0.5 0.5"/>')
        for c in children[s]:
            emit(c, o, depth + 1)
        lines.append(f"{pad}</body>")

    emit("trunk", np.zeros(3), 2)
    lines += ["  </worldbody>", "</mujoco>", ""]
    return "\n".join(lines)
