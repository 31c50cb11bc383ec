"""Population synthesis: Anny bodies whose tape measurements match rows of a measurement table.

For a batch of rows, Anny's phenotype (age, muscle, weight, height, proportions; gender
fixed by the row, free when unknown) and a set of local changes (`measure-*-circ-incr`,
`measure-*-length-incr`, ...) are fitted by batched Levenberg-Marquardt (torch autograd Jacobians) on

    L(theta) = sum_m w_m ((proxy_m(V(theta)) + c_m - target_m) / 1 mm)^2 + lambda |l|^2,

where V(theta) = T + B_phen w(phen) + sum_j (relu(l_j) B_j+ + relu(-l_j) B_j-) is Anny's
linear blendshape model evaluated only on the few thousand vertices the measurements
touch, and proxy_m are differentiable versions of `measurements.measure`: the same
plane sections of the same template edges (the plane follows the body's landmark), with
the convex hull's vertex ring found on the detached points and its perimeter
sum |p_{i+1} - p_i| differentiated through the section points (exact almost everywhere:
the ring only changes where the hull's combinatorics do); lengths are the same vertex
chains. Proxy and tape agree to 0.01 mm; with `rounds` > 1 the bodies are measured with the
real tape (`measure`) between rounds and the offsets c_m = measure - proxy are updated, a
safeguard for meshes where they could differ. A body succeeds when every target is within
its tolerance (`TOLERANCE_MM`, 15 mm for the others).

Optional targets (`names.OPTIONAL_MEASUREMENTS`: thigh_girth, calf_girth, lower_thigh_girth,
wrist_girth, forearm_girth, foot_length, hand_length) are fitted when given, with their own local
changes (`TARGET_LOCAL_CHANGES`): the thigh's girth change and both thighs' width, tied left =
right; for the lower thigh Anny's knee girth, since Anny's thigh girth change also widens the
thigh just above the knee; for the wrist Anny's wrist girth change, one control for both wrists;
for the forearm Anny's forearm fat and muscle changes, for the foot its depth scale (the foot's
length is along Y), for the hand its scale, each tied left = right. A body without one (NaN, or
the column absent) keeps that local change at 0 and is not judged on it. Bodies fitted to
the ten canonical measurements only use the same parameters, vertex subset and steps as before.

Landmark heights (`names.HEIGHT_TARGETS`: the malleolus, knee, buttock, waist (omphalion), chest (bust
points), axilla, suprasternale and cervicale heights) are targets too, fitted by the length controls
(proxies on their own few vertices, `point_measure`); after the fit the vertical re-map
(`heights.remap_heights`) places those that are knots exactly at the person's heights, and a second
round refits the other targets on the re-mapped body, each target still outside its tolerance weighing
up to `MISS_BOOST` times more (w_m <- w_m min((|err_m| / tol_m)^2, MISS_BOOST)).

A measurement of `names.MEASUREMENTS` the row lacks is a weak target at the population prior's
prediction (`prior.predict`: the conditional Gaussian mean given the row's measurements, weight
min((s / sigma)^2, PRIOR_MAX_WEIGHT), sigma its conditional std, s = `POPULATION_PRIOR_MM`), so what a
table does not give follows the population instead of wherever the free parameters drift.

The Jacobian is taken per measurement through only the vertices that measurement touches (d m / d vertices on the detached vertices, then the
blendshapes of those vertices), which gives the same fit for a fraction of the cost.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bodyatlas.body.heights import HEIGHT_KNOTS, HEIGHT_LANDMARKS, remap_heights
from bodyatlas.body.measurements import (ARM_GIRTHS, ARM_SIDE, BREADTH_PLANES, FOREARM_LEVELS, FRONT_BREADTHS, LEG_GIRTHS,
                                         LEG_MEASUREMENTS, LEG_SIDE, SLEEVE_POSTURE_ALLOWANCE_MM, definitions,
                                         measure)
from bodyatlas.body.model import quiet_warp
from bodyatlas.body.names import BREADTH_MEASUREMENTS, HEIGHT_MEASUREMENTS, MEASUREMENTS, OPTIONAL_MEASUREMENTS
from bodyatlas.body.template import M_TO_MM, anny_model, load_template
from bodyatlas.errors import InputError

# Local changes the fit may use, in [-1, 1] (Anny's names).
LOCAL_CHANGES = (
    "measure-bust-circ-incr", "measure-underbust-circ-incr", "measure-waist-circ-incr",
    "measure-hips-circ-incr", "measure-neck-circ-incr", "measure-upperarm-length-incr",
    "measure-lowerarm-length-incr", "measure-shoulder-dist-incr", "measure-upperleg-height-incr",
    "measure-lowerleg-height-incr", "measure-neck-height-incr", "measure-napetowaist-dist-incr",
    "measure-waisttohip-dist-incr", "buttocks-volume-incr", "stomach-pregnant-incr",
    "torso-scale-depth-incr", "neck-scale-depth-incr",
)
# Parameters that set an Anny local change on both sides to one value (both legs, arms, feet, hands stay alike).
TIED_LOCAL_CHANGES = {"upperlegs-scale-horiz-incr": ("l-upperleg-scale-horiz-incr", "r-upperleg-scale-horiz-incr"),
                      "lowerarms-fat-incr": ("l-lowerarm-fat-incr", "r-lowerarm-fat-incr"),
                      "lowerarms-muscle-incr": ("l-lowerarm-muscle-incr", "r-lowerarm-muscle-incr"),
                      "feet-scale-depth-incr": ("l-foot-scale-depth-incr", "r-foot-scale-depth-incr"),
                      "hands-scale-incr": ("l-hand-scale-incr", "r-hand-scale-incr")}
# Local changes only a body with the optional target may use (they stay 0 for the others). The thigh
# has two: Anny's measure-thigh-circ-incr adds at most 55 mm of girth, and it saturated for over 40 %
# of ANSUR II's people.
TARGET_LOCAL_CHANGES = {"thigh_girth": ("measure-thigh-circ-incr", "upperlegs-scale-horiz-incr"),
                        "calf_girth": ("measure-calf-circ-incr",),
                        "lower_thigh_girth": ("measure-knee-circ-incr",),
                        # one Anny change sets both wrists (the distal 15 % of the forearm)
                        "wrist_girth": ("measure-wrist-circ-incr",),
                        # fat thickens the whole forearm (its mass grows about as a uniform section's would),
                        # muscle the belly below the elbow; fat alone adds at most 58 mm of girth, short
                        # of the target for 33 of 40 ANSUR II men (reports/synthesis.md)
                        "forearm_girth": ("lowerarms-fat-incr", "lowerarms-muscle-incr"),
                        # the foot's length is its depth (Anny's Y); the hand is scaled as a whole
                        "foot_length": ("feet-scale-depth-incr",),
                        "hand_length": ("hands-scale-incr",)}
ALL_LOCAL_CHANGES = LOCAL_CHANGES + tuple(c for cs in TARGET_LOCAL_CHANGES.values() for c in cs)


def anny_labels(local_change: str) -> tuple[str, ...]:
    """The Anny local changes a fitted parameter sets (a tied one: both sides, to its value)."""
    return TIED_LOCAL_CHANGES.get(local_change, (local_change,))
FREE_PHENOTYPES = ("age", "muscle", "weight", "height", "proportions")
# Bounds of the free phenotypes: adults (Anny's age 2/3 is a young adult, 1 is old).
PHENOTYPE_BOUNDS = {"gender": (0.0, 1.0), "age": (0.6, 0.95), "muscle": (0.0, 1.0), "weight": (0.0, 1.0),
                    "height": (0.0, 1.0), "proportions": (0.0, 1.0)}
# Weak prior on the free phenotypes, residual k (p - middle of its bounds) in mm-equivalents per unit: a
# phenotype at a bound costs what a k / 2 mm miss does. Without it a fit missing some measurements (a
# table without girths, the cross-validation) drives phenotypes to their bounds (chests 100-280 mm small).
PHENOTYPE_PRIOR = 0.0
# The population prior (body/prior.py): a measurement a row lacks is fitted at its conditional mean with
# weight min((s / sigma)^2, PRIOR_MAX_WEIGHT), s = POPULATION_PRIOR_MM, sigma its conditional std.
POPULATION_PRIOR_MM = 3.0
PRIOR_MAX_WEIGHT = 0.1
# after a round, a target outside its tolerance weighs up to this many times more in the next
MISS_BOOST = 10.0
GENDER_VALUE = {"male": 0.0, "female": 1.0}  # Anny's gender anchors are ("male", "female")

# Success tolerances (mm): the acceptance figures; the other measurements (thigh and calf too) get 15 mm.
TOLERANCE_MM = {"stature": 10.0, "chest_girth": 10.0, "waist_girth": 10.0, "hip_girth": 10.0,
                "neck_girth": 15.0, "sleeve_length": 15.0}
DEFAULT_TOLERANCE_MM = 15.0


@dataclass
class SynthesisResult:
    """Fitted bodies: `vertices` (n, V, 3) mm, per-body parameters, achieved tape measurements (mm)."""

    vertices: np.ndarray | None
    params: list[dict]
    target: dict[str, np.ndarray]
    achieved: dict[str, np.ndarray]
    success: np.ndarray
    genders: list[str | None] = field(default_factory=list)
    bone_heads: np.ndarray | None = None  # (n, 104, 3) mm, the skeleton's joints (for GLB export)
    # {height knot: (n,) mm} the vertical re-map moved each landmark by (NaN: no knot)
    height_shift: dict[str, np.ndarray] = field(default_factory=dict)
    # {height knot: (n,) bool} the landmark reached the person's height (False: no knot, or one clamped at
    # heights.MAX_STRETCH short of it)
    height_reached: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def errors(self) -> dict[str, np.ndarray]:
        return {m: self.achieved[m] - self.target[m] for m in self.target}

    def __len__(self) -> int:
        return len(self.success)


class _SubsetModel:
    """Anny's rest vertices on a vertex subset, differentiable in phenotype and local changes (torch)."""

    def __init__(self, vertex_ids: np.ndarray, local_changes=LOCAL_CHANGES, dtype=None):
        import torch

        self.torch = torch
        m = anny_model("default")
        self.dtype = dtype or torch.float32
        self.model = m
        n_lc = len(m.local_change_labels)
        n_phen = m.blendshapes.shape[0] - 2 * n_lc - len(m.facial_action_labels)
        lc_idx = [[m.local_change_labels.index(a) for a in anny_labels(n)] for n in local_changes]
        idx = torch.as_tensor(vertex_ids, dtype=torch.long)
        bs = m.blendshapes[:, idx].to(self.dtype) * M_TO_MM
        self.template = (m.template_vertices[idx].to(self.dtype) * M_TO_MM)
        self.phen_shapes = bs[:n_phen].reshape(n_phen, -1)
        base = n_phen + len(m.facial_action_labels)
        self.pos_shapes = torch.stack([sum(bs[base + 2 * i] for i in ii) for ii in lc_idx]).reshape(len(lc_idx), -1)
        self.neg_shapes = torch.stack([sum(bs[base + 2 * i + 1] for i in ii) for ii in lc_idx]).reshape(len(lc_idx), -1)
        self.n_vertices = len(vertex_ids)
        self.local_changes = tuple(local_changes)
        # Phenotype blendshape k is a product of the interpolation weights of a few variations:
        # gather them once (a padded index into [phens, 1]) instead of Anny's masked torch.prod.
        mask = m.stacked_phenotype_blend_shapes_mask.to(torch.bool)
        width = int(mask.sum(1).max())
        n_var = mask.shape[1]
        gather = torch.full((mask.shape[0], width), n_var, dtype=torch.long)
        for k in range(mask.shape[0]):
            cols = torch.nonzero(mask[k]).ravel()
            gather[k, :len(cols)] = cols
        self.gather = gather
        self.projection = (m.phenotype_blendshape_projection.to(self.dtype)
                           if m.phenotype_blendshape_projection is not None else None)

    def phenotype_weights(self, phen):
        """(B, n_phen) phenotype blendshape coefficients, as Anny's `phenotype_blendshape_weights`."""
        import anny.utils.interpolation as interp
        from anny.models.model_data import PHENOTYPE_VARIATIONS

        torch = self.torch
        m = self.model
        labels = m.phenotype_labels
        B = phen.shape[0]
        cols = []
        for feature in PHENOTYPE_VARIATIONS:
            if feature == "race":
                cols += [phen.new_full((B,), 1 / 3)] * 3
                continue
            value = phen[:, labels.index(feature)] if feature in labels else phen.new_full((B,), 0.5)
            c = interp.linear_interpolation_coefficients(value, m.anchors[feature].to(phen.dtype),
                                                         extrapolate=m.extrapolate_phenotypes)
            cols += [c[:, i] for i in range(c.shape[1])]
        phens = torch.stack(cols, dim=1)
        phens = torch.cat([phens, phens.new_ones(B, 1)], dim=1)
        g = phens[:, self.gather]  # (B, K, width)
        w = g[..., 0]
        for j in range(1, g.shape[-1]):
            w = w * g[..., j]
        return w @ self.projection if self.projection is not None else w

    def __call__(self, phen, lc, columns=None):
        """(B, S, 3) mm rest vertices of the subset. phen (B, 6) in Anny's label order, lc (B, L) the
        local changes `self.local_changes[columns]` (all of them when `columns` is None)."""
        return self.from_weights(self.phenotype_weights(phen), lc, columns)

    def from_weights(self, w, lc, columns=None):
        """(B, S, 3) as `__call__`, from the phenotype blendshape weights w (B, n_phen)."""
        pos, neg = (self.pos_shapes, self.neg_shapes) if columns is None else self._columns(tuple(columns))
        off = w @ self.phen_shapes + lc.clamp(min=0) @ pos + (-lc).clamp(min=0) @ neg
        return self.template[None] + off.reshape(-1, self.n_vertices, 3)

    def vertices_at(self, index, w, lc, columns):
        """(B, k, 3) the subset's vertices `index` (k,) only, from the weights w and local changes lc."""
        pos, neg = self._columns(tuple(columns))
        cols = (3 * index[:, None] + self.torch.arange(3)).ravel()
        off = w @ self.phen_shapes[:, cols] + lc.clamp(min=0) @ pos[:, cols] + (-lc).clamp(min=0) @ neg[:, cols]
        return self.template[index][None] + off.reshape(len(w), -1, 3)

    @functools.lru_cache(maxsize=8)
    def _columns(self, columns):
        return self.pos_shapes[list(columns)].contiguous(), self.neg_shapes[list(columns)].contiguous()


def full_vertices(phen: np.ndarray, lc: np.ndarray, local_changes=LOCAL_CHANGES) -> np.ndarray:
    """(B, V, 3) float32 mm rest vertices from phenotype (B, 6) and the local changes (B, L) (Anny forward)."""
    return full_body(phen, lc, local_changes)[0]


def full_body(phen: np.ndarray, lc: np.ndarray, local_changes=LOCAL_CHANGES) -> tuple[np.ndarray, np.ndarray]:
    """((B, V, 3) vertices, (B, 104, 3) bone heads), float32 mm, rest pose, as Anny's forward pass."""
    import torch

    m = anny_model("default")
    full_lc = torch.zeros(len(phen), len(m.local_change_labels), dtype=m.blendshapes.dtype)
    for j, name in enumerate(local_changes):
        for label in anny_labels(name):
            full_lc[:, m.local_change_labels.index(label)] = torch.as_tensor(lc[:, j], dtype=full_lc.dtype)
    with torch.no_grad():
        coeffs = m._get_phenotype_blendshape_coefficients(
            torch.as_tensor(phen, dtype=m.blendshapes.dtype), full_lc,
            torch.zeros(len(phen), len(m.facial_action_labels), dtype=m.blendshapes.dtype))
        v = m.template_vertices[None] + torch.einsum("cpd,bc->bpd", m.blendshapes, coeffs)
        h = m.template_bone_heads[None] + torch.einsum("cpd,bc->bpd", m.bone_heads_blendshapes, coeffs)
    return (v.numpy() * M_TO_MM).astype(np.float32), (h.numpy() * M_TO_MM).astype(np.float32)


@functools.lru_cache(maxsize=4)
def _proxy_definition(legs: bool = False, arms: bool = False):
    """Template vertex subset and the proxies' index arrays (into the subset); `legs` adds the
    thigh, calf and lower thigh sections and the foot's ends, `arms` the wrist and forearm sections
    and the vertices of the elbow's and wrist's joint estimates (larger subsets, used only when a
    batch targets them)."""
    t = load_template()
    d = definitions()
    lm = d["landmarks"]
    v = t.vertices
    zb = v[d["body_vertices"], 2]
    top = d["body_vertices"][zb > zb.max() - 40]
    bottom = d["body_vertices"][zb < zb.min() + 25]
    # the edges near each plane on the template (measurements.definitions): the body's plane moves
    # with its landmark (the neck and calf levels with their vertices) and stays among them
    girths = ("chest_girth", "waist_girth", "hip_girth", "hip_breadth", "neck_girth") + (LEG_GIRTHS if legs else ()) + (
        ARM_GIRTHS if arms else ())
    girth_edges = {g: d["section_edges"][g] for g in girths}
    ids = set(top) | set(bottom) | set(lm.values()) | set(d["neck_levels"]) | (set(d["calf_levels"]) if legs else set())
    if legs:
        ids |= set(d["foot_ends"])
    joints = d["arm_joints"] if arms else {}
    for j_ids, _, _ in joints.values():
        ids |= set(j_ids)
    for e in girth_edges.values():
        ids |= set(e.ravel())
    for p in d["paths"].values():
        ids |= set(p)
    ids = np.array(sorted(ids))
    pos = np.full(len(v), -1)
    pos[ids] = np.arange(len(ids))
    return {
        "ids": ids, "top": pos[top], "bottom": pos[bottom],
        "landmarks": {k: int(pos[i]) for k, i in lm.items()},
        "girth_edges": {g: pos[e] for g, e in girth_edges.items()},
        "paths": {k: pos[p] for k, p in d["paths"].items()},
        "neck_levels": pos[d["neck_levels"]],
        "calf_levels": pos[d["calf_levels"]] if legs else None,
        # joint = head + w . (v[ids] - template[ids]): the subset indices, weights and w . template[ids]
        "arm_joints": {k: (pos[j], w, head - w @ v[j]) for k, (j, w, head) in joints.items()},
        "foot_ends": pos[d["foot_ends"]] if legs else None, "foot_axis": d["foot_axis"],
    }


def _hull_perimeter(torch, pts2, valid):
    """Perimeter (B,) of the convex hull of the valid points (B, E, 2), differentiable in the points.

    The hull's vertex ring is found on the detached points (qhull, per body); the perimeter
    sum |p_{i+1} - p_i| over the ring is then exact and differentiable (the ring is padded by
    repeating its first vertex, which adds zero-length sides).
    """
    from scipy.spatial import ConvexHull

    P = pts2.detach().cpu().numpy()
    V = valid.detach().cpu().numpy()
    rings = []
    for b in range(len(P)):
        idx = np.flatnonzero(V[b])
        try:
            ring = idx[ConvexHull(P[b, idx]).vertices]
        except Exception:  # fewer than 3 points or collinear: no girth
            ring = idx[:1] if len(idx) else np.zeros(1, dtype=int)
        rings.append(ring)
    width = max(len(r) for r in rings) + 1
    order = np.stack([np.r_[r, np.full(width - len(r), r[0])] for r in rings])
    ring_pts = torch.gather(pts2, 1, torch.as_tensor(order)[..., None].expand(-1, -1, 2))
    return (ring_pts[:, 1:] - ring_pts[:, :-1]).norm(dim=-1).sum(1)


def proxy_measure(torch, vs, names):
    """Differentiable measurements (B,) of subset vertices vs (B, S, 3), mirroring `measure`.

    `vs` is on the subset of `_proxy_definition(legs, arms)`, legs / arms = any leg / arm girth among `names`.
    """
    p = _proxy_definition(*_limbs(names))
    lm = p["landmarks"]
    out = {}
    z = vs[..., 2]
    floor = z[:, p["bottom"]].amin(1)
    lateral = torch.tensor([1.0, 0.0, 0.0], dtype=vs.dtype)
    up = torch.tensor([0.0, 0.0, 1.0], dtype=vs.dtype)
    cerv, supra = vs[:, lm["cervicale"]], vs[:, lm["suprasternale"]]
    neck_n = torch.cross(lateral.expand_as(cerv), cerv - supra, dim=-1)
    neck_n = neck_n / neck_n.norm(dim=-1, keepdim=True)
    neck_n = torch.where(neck_n[:, 2:3] < 0, -neck_n, neck_n)
    arm = None  # the forearm's (elbow, wrist, axis, in-plane x), computed once when an arm girth asks
    for name in names:
        if name in HEIGHT_MEASUREMENTS:
            out[name] = z[:, [lm[k] for k in HEIGHT_LANDMARKS[name]]].mean(1) - floor
        elif name in BREADTH_MEASUREMENTS:
            plane, axis = BREADTH_PLANES[name]
            e = torch.as_tensor(p["girth_edges"][plane])
            origin = {"chest_girth": 0.5 * (vs[:, lm["left_bust_point"]] + vs[:, lm["right_bust_point"]]),
                      "waist_girth": vs[:, lm["omphalion"]], "hip_girth": vs[:, lm["buttock_point"]],
                      "hip_breadth": vs[:, lm["right_trochanterion"]]}[plane]
            pts2, valid = _section_points(torch, vs, e, origin, up.expand(len(vs), 3))
            if name in FRONT_BREADTHS:  # as `measure`: the points in front of the anterior axillary folds
                ycut = torch.stack([vs[:, lm[k], 1] for k in FRONT_BREADTHS[name]], 1).mean(1) - origin[:, 1]
                valid = valid & (pts2[..., 1] <= ycut[:, None]).detach()
            c = pts2[..., axis]
            out[name] = (torch.where(valid, c, c.new_tensor(-1e9)).amax(1)
                         - torch.where(valid, c, c.new_tensor(1e9)).amin(1))
        elif name == "stature":
            out[name] = z[:, p["top"]].amax(1) - floor
        elif name == "inseam":
            out[name] = z[:, lm["crotch"]] - floor
        elif name == "shoulder_breadth":
            out[name] = (vs[:, lm["left_acromion"]] - vs[:, lm["right_acromion"]]).norm(dim=-1)
        elif name == "foot_length":
            along = vs[:, p["foot_ends"]] @ torch.as_tensor(p["foot_axis"], dtype=vs.dtype)
            out[name] = along.amax(1) - along.amin(1)
        elif name == "hand_length":
            out[name] = (vs[:, lm[f"{ARM_SIDE}_stylion"]] - vs[:, lm[f"{ARM_SIDE}_dactylion"]]).norm(dim=-1)
        elif name == "neck_base_girth":
            q = vs[:, p["paths"][name]] - 0.5 * (cerv + supra)[:, None]
            u2 = torch.cross(neck_n, lateral.expand_as(neck_n), dim=-1)
            pts2 = torch.stack([q[..., 0], (q * u2[:, None]).sum(-1)], -1)
            out[name] = _hull_perimeter(torch, pts2, torch.ones(pts2.shape[:2], dtype=torch.bool))
        elif name in p["paths"]:
            c = vs[:, p["paths"][name]]
            out[name] = (c[:, 1:] - c[:, :-1]).norm(dim=-1).sum(1) + (
                SLEEVE_POSTURE_ALLOWANCE_MM if name == "sleeve_length" else 0.0)
        else:
            e = torch.as_tensor(p["girth_edges"][name])
            if name == "chest_girth":
                levels = [(0.5 * (vs[:, lm["left_bust_point"]] + vs[:, lm["right_bust_point"]]), up.expand(len(vs), 3))]
            elif name == "waist_girth":
                levels = [(vs[:, lm["omphalion"]], up.expand(len(vs), 3))]
            elif name == "hip_girth":
                levels = [(vs[:, lm["buttock_point"]], up.expand(len(vs), 3))]
            elif name == "thigh_girth":
                levels = [(vs[:, lm[f"{LEG_SIDE}_gluteal_furrow"]], up.expand(len(vs), 3))]
            elif name == "lower_thigh_girth":
                levels = [(vs[:, lm[f"{LEG_SIDE}_suprapatella"]], up.expand(len(vs), 3))]
            elif name in ARM_GIRTHS:
                if arm is None:  # the wrist and forearm girths share the forearm's frame
                    arm = _forearm_frame(torch, vs, p["arm_joints"], lateral)
                elbow, wrist, axis, u1 = arm
                if name == "wrist_girth":  # through the stylion
                    origin = vs[:, lm[f"{ARM_SIDE}_stylion"]]
                else:  # forearm_girth: the widest section of the levels
                    origin = _widest_origin(torch, vs, e, [elbow + f * (wrist - elbow) for f in FOREARM_LEVELS],
                                            axis, u1)
                out[name] = _hull_perimeter(torch, *_section_points(torch, vs, e, origin, axis, u1))
                continue
            elif name == "calf_girth":  # the widest section of the calf levels
                levels = [(_widest_origin(torch, vs, e, [vs[:, i] for i in p["calf_levels"]], up.expand(len(vs), 3)),
                           up.expand(len(vs), 3))]
            else:  # neck_girth: the smallest of the sections at the neck levels
                levels = [(vs[:, i], neck_n) for i in p["neck_levels"]]
            g = torch.stack([_section_girth(torch, vs, e, o, n) for o, n in levels], 1)
            out[name] = g.amin(1)
    return out


def _section_girth(torch, vs, e, o, n):
    """Tape girth (B,) of the plane sections (origin o, normal n: (B, 3)) of the edges e."""
    return _hull_perimeter(torch, *_section_points(torch, vs, e, o, n))


def _forearm_frame(torch, vs, joints, lateral):
    """(elbow, wrist, axis, u1), each (B, 3): the forearm's joint estimates (`arm_joints`: centre =
    c + w . vs[ids]), its unit axis and the first in-plane axis of its sections (x made orthogonal to
    the axis: the plane is not perpendicular to x)."""
    ends = {k: torch.as_tensor(c, dtype=vs.dtype) + torch.as_tensor(w, dtype=vs.dtype) @ vs[:, i]
            for k, (i, w, c) in joints.items()}
    axis = ends["wrist"] - ends["elbow"]
    axis = axis / axis.norm(dim=-1, keepdim=True)
    u1 = lateral - (axis @ lateral)[:, None] * axis
    return ends["elbow"], ends["wrist"], axis, u1 / u1.norm(dim=-1, keepdim=True)


def _widest_origin(torch, vs, e, origins, normal, u1=None):
    """(B, 3): per body, the origin of the widest of the sections through `origins` (k tensors (B, 3)),
    picked without a graph (Cauchy's formula, not k x B hulls); the caller cuts it again there
    differentiably (the max's gradient is that section's)."""
    with torch.no_grad():
        g = torch.stack([_support_perimeter(torch, *_section_points(torch, vs, e, o, normal, u1)) for o in origins], 1)
    return torch.stack(origins, 1)[torch.arange(len(vs)), g.argmax(1)]


def _support_perimeter(torch, pts2, valid, directions: int = 256):
    """Hull perimeter (B,) by Cauchy's formula, P = int_0^2pi h(t) dt with the support function
    h(t) = max_i p_i . (cos t, sin t), midpoint rule over `directions` angles: no qhull, batched
    (relative error ~2e-5 on limb sections); used only to pick the calf's widest level."""
    t = (torch.arange(directions, dtype=pts2.dtype) + 0.5) * (2 * math.pi / directions)
    pts2 = torch.where(valid[..., None], pts2, pts2[:, :1])  # padding repeats the first (a crossing) point
    return (pts2 @ torch.stack([torch.cos(t), torch.sin(t)])).amax(1).sum(1) * (2 * math.pi / directions)


def _section_points(torch, vs, e, o, n, u1=None):
    """In-plane points (B, k, 2) where the edges e cross the planes (origin o, normal n: (B, 3)), and
    which of the k padded slots are real crossings (B, k). `u1` (B, 3): the first in-plane unit axis
    (default x, which is in every horizontal and neck plane)."""
    lateral = torch.tensor([1.0, 0.0, 0.0], dtype=vs.dtype)
    ends, local = torch.unique(e, return_inverse=True)  # the distances are needed at the edges' ends only
    dv = ((vs[:, ends] - o[:, None]) * n[:, None]).sum(-1)  # (B, ends) signed distances to the plane
    da_all, db_all = dv[:, local[:, 0]], dv[:, local[:, 1]]
    # as `measurements.section_points`: an end exactly on the plane (the landmark itself) counts
    crossing = ((da_all * db_all < 0) | ((da_all == 0) & (db_all != 0))).detach()
    # keep only the crossing edges (a few dozen of the candidates), padded per batch
    k = max(int(crossing.sum(1).max()), 3)
    sel = torch.argsort((~crossing).to(torch.int8), dim=1, stable=True)[:, :k]
    valid = torch.gather(crossing, 1, sel)
    da, db = torch.gather(da_all, 1, sel), torch.gather(db_all, 1, sel)
    ia, ib = e[:, 0][sel], e[:, 1][sel]  # (B, k) subset vertex ids
    rows = torch.arange(len(vs))[:, None]
    a, b = vs[rows, ia], vs[rows, ib]
    denom = torch.where(valid, da - db, torch.ones_like(da))
    pts = a + (da / denom)[..., None] * (b - a)
    # in-plane axes: x and n x x (n is perpendicular to x for every plane but the wrist's, which passes u1)
    u1 = lateral.expand_as(n) if u1 is None else u1
    u2 = torch.cross(n, u1, dim=-1)
    q = pts - o[:, None]
    pts2 = torch.stack([(q * u1[:, None]).sum(-1), (q * u2[:, None]).sum(-1)], dim=-1)
    return pts2, valid


def _phen_matrix(torch, raw_free, raw_gender, gender_fixed, labels):
    cols = {}
    for j, name in enumerate(FREE_PHENOTYPES):
        lo, hi = PHENOTYPE_BOUNDS[name]
        cols[name] = lo + (hi - lo) * torch.sigmoid(raw_free[:, j])
    cols["gender"] = torch.where(torch.isnan(gender_fixed), torch.sigmoid(raw_gender), gender_fixed)
    return torch.stack([cols[k] for k in labels], dim=1)


def synthesize(targets: dict[str, np.ndarray], genders: list[str | None], steps: int = 14,
               rounds: int | None = None, refine_steps: int = 6, damping: float = 1e-2,
               regularisation: float = 4.0, phenotype_prior: float = PHENOTYPE_PRIOR, return_vertices: bool = True,
               batch_size: int = 250, population_prior: float = POPULATION_PRIOR_MM,
               progress: Callable[[float, str], None] | None = None) -> SynthesisResult:
    """Fit one Anny body per row of `targets` ({name: (n,) mm}); `genders` 'male' | 'female' | None.

    Returns the bodies (template topology, mm), their parameters, the tape-measure values
    achieved and per-body success (every target within `TOLERANCE_MM`). `progress(fraction,
    message)` is told the share done (by optimiser steps and measuring rounds, batch by batch).

    Targets are canonical names plus, optionally, `thigh_girth`, `calf_girth`, `lower_thigh_girth`,
    `wrist_girth`, `forearm_girth`, `foot_length` and `hand_length`; an optional
    target may be NaN for a body that has no such value (that body is fitted without it and
    its achieved value is still measured).

    Landmark heights (`names.HEIGHT_MEASUREMENTS`) are fitted with the length controls and then,
    those among `heights.HEIGHT_KNOTS`, placed exactly by the vertical re-map (`heights.remap_heights`);
    the bodies returned and measured are the re-mapped ones. `rounds` defaults to 2 then (the
    second round refits the other targets on the re-mapped body: c_m = tape(re-mapped) - proxy), else 1.

    `population_prior` s (mm, 0: off): every measurement of `names.MEASUREMENTS` a row lacks is predicted
    from the ones it has by the population prior (`prior.predict`, the conditional Gaussian) and fitted as a
    weak target of weight min((s / sigma)^2, PRIOR_MAX_WEIGHT), sigma its conditional std (a given target
    weighs 1 or 0.3); predicted heights are re-map knots like given ones. The result's targets, achieved
    values and success are the given targets' only.
    """
    names = [m for m in MEASUREMENTS if m in targets]
    unknown = set(targets) - set(MEASUREMENTS)
    if unknown:
        raise InputError(f"unknown target measurements {sorted(unknown)}: use {', '.join(MEASUREMENTS)}")
    if not names:
        raise InputError("synthesis needs at least one target measurement")
    tg = {m: np.asarray(targets[m], dtype=float).ravel() for m in names}
    n = len(tg[names[0]])
    if any(len(a) != n for a in tg.values()) or len(genders) != n:
        raise InputError("every target column and the genders must have one value per body")
    for m, a in tg.items():
        if np.isinf(a).any() or (m not in OPTIONAL_MEASUREMENTS and np.isnan(a).any()):
            raise InputError(f"target {m} has missing or non-finite values: validate rows with body.tables first")
    names = [m for m in names if not np.isnan(tg[m]).all()]  # an optional column with no value at all
    if not names:
        raise InputError("synthesis needs at least one target measurement")
    tg = {m: tg[m] for m in names}
    fit_tg, weight, given = _with_prior(tg, genders, names, population_prior)
    fit_names = [m for m in MEASUREMENTS if m in fit_tg]
    if rounds is None:
        rounds = 2 if any(m in HEIGHT_KNOTS for m in fit_names if m in HEIGHT_MEASUREMENTS) else 1
    parts = []
    for s in range(0, n, batch_size):
        sl = slice(s, min(n, s + batch_size))
        told = None if progress is None else (
            lambda f, s=s, size=sl.stop - sl.start: progress((s + f * size) / n, f"{s + round(f * size)} of {n} bodies"))
        part = _synthesize_batch({m: a[sl] for m, a in fit_tg.items()}, list(genders[sl]), fit_names, steps,
                                 rounds, refine_steps, damping, regularisation, phenotype_prior,
                                 return_vertices, {m: w[sl] for m, w in weight.items()},
                                 {m: g[sl] for m, g in given.items()}, told)
        part.achieved = {m: part.achieved[m] for m in names}
        parts.append(part)
    return SynthesisResult(
        vertices=np.concatenate([p.vertices for p in parts]) if return_vertices else None,
        params=[q for p in parts for q in p.params],
        target=tg,
        achieved={m: np.concatenate([p.achieved[m] for p in parts]) for m in names},
        success=np.concatenate([p.success for p in parts]),
        genders=list(genders),
        bone_heads=np.concatenate([p.bone_heads for p in parts]) if return_vertices else None,
        height_shift={k: np.concatenate([p.height_shift[k] for p in parts]) for k in parts[0].height_shift},
        height_reached={k: np.concatenate([p.height_reached[k] for p in parts]) for k in parts[0].height_reached},
    )


def synthesize_one(target: dict[str, float], gender: str | None = None, **kwargs) -> dict:
    """One body (for a worker task per row): {'vertices', 'bone_heads', 'params', 'achieved', 'success'}."""
    res = synthesize({k: np.array([float(v)]) for k, v in target.items()}, [gender], **kwargs)
    return {"vertices": res.vertices[0], "bone_heads": res.bone_heads[0], "params": res.params[0],
            "achieved": {k: float(v[0]) for k, v in res.achieved.items()}, "success": bool(res.success[0])}


def _with_prior(tg, genders, names, scale_mm):
    """(targets, weights, given): the given targets with the population prior's predictions filled in where a
    row lacks a measurement (`prior.predict`), {name: (n,) fit weight} (a given target 1, or 0.3 if it has no
    `TOLERANCE_MM`; a predicted one min((scale / sigma)^2, PRIOR_MAX_WEIGHT)) and {name: (n,) bool given}."""
    n = len(genders)
    base = {m: np.full(n, 1.0 if m in TOLERANCE_MM else 0.3) for m in MEASUREMENTS}
    out = {m: np.array(tg[m], dtype=float) for m in names}
    weight = {m: np.where(np.isfinite(out[m]), base[m], 0.0) for m in names}
    given = {m: np.isfinite(out[m]) for m in names}
    if not scale_mm:
        return out, {m: base[m] for m in names}, given
    from bodyatlas.body.prior import predict

    pred, std = predict(out, genders)
    for m in pred:
        fill = np.isfinite(pred[m])
        w_pred = np.minimum((scale_mm / np.maximum(std[m], 1e-3)) ** 2, PRIOR_MAX_WEIGHT)
        out[m] = np.where(fill, pred[m], out[m]) if m in out else pred[m]
        weight[m] = np.where(fill, w_pred, weight.get(m, base[m]))
        given[m] = given.get(m, np.zeros(n, dtype=bool)) & ~fill
    return out, weight, given


def _synthesize_batch(tg, genders, names, steps, rounds, refine_steps, damping, reg, phen_prior, return_vertices,
                      weight, given, progress: Callable[[float], None] | None = None):
    """Levenberg-Marquardt on all bodies at once: each body's (M x P) Jacobian by M backward passes.

    `progress(fraction)` is told the batch's share done after each step and each round's measuring
    (one unit each).

    `weight` {name: (n,)}: the residuals' weights (a predicted target's is small), `given` {name: (n,) bool}
    False where the target is the prior's prediction (not judged, never boosted); after each round but the
    last, a target still outside its tolerance has its weight raised by (|error| / tolerance)^2 (at most
    `MISS_BOOST`x), so the next round trades slack of the targets within tolerance for the ones outside
    (where Anny's controls saturate, e.g. the sleeve outseam against the sleeve length and shoulder breadth).

    The optional targets' local changes are parameters only when a batch has such targets; a
    body with a NaN optional target gets a zero residual and Jacobian column for it (its local
    change then stays 0: the damped normal equations give it a zero step).
    """
    import torch

    sub = _subset_model(*_limbs(names))
    points = _point_model()
    point_names = [m for m in names if m in POINT_MEASUREMENTS]
    surface_names = [m for m in names if m not in POINT_MEASUREMENTS]
    local_changes = LOCAL_CHANGES + tuple(c for m in names for c in TARGET_LOCAL_CHANGES.get(m, ()))
    columns = [sub.local_changes.index(c) for c in local_changes]
    labels = list(sub.model.phenotype_labels)
    n, n_free, n_lc = len(genders), len(FREE_PHENOTYPES), len(local_changes)
    tgm = np.column_stack([tg[m] for m in names])
    has = torch.tensor(np.isfinite(tgm), dtype=sub.dtype)  # (n, M) 1 where the body has the target
    target = torch.tensor(np.nan_to_num(tgm), dtype=sub.dtype)
    free = torch.ones(n, n_free + 1 + n_lc, dtype=sub.dtype)  # (n, P) 0 for a gated local change
    for m, cs in TARGET_LOCAL_CHANGES.items():
        for c in cs if m in names else ():
            free[:, n_free + 1 + local_changes.index(c)] = has[:, names.index(m)]
    gated = bool((free == 0).any())
    base_w = np.column_stack([weight[m] for m in names])  # (n, M)
    given = np.column_stack([given[m] for m in names])  # (n, M) False where the target is the prior's prediction
    sqrt_w = torch.tensor(base_w, dtype=sub.dtype).sqrt()
    gfix = torch.tensor([GENDER_VALUE.get(g, math.nan) if g is not None else math.nan for g in genders],
                        dtype=sub.dtype)
    theta = torch.zeros(n, n_free + 1 + n_lc, dtype=sub.dtype)
    offset = torch.zeros(n, len(names), dtype=sub.dtype)
    tol = np.array([TOLERANCE_MM.get(m, DEFAULT_TOLERANCE_MM) for m in names])
    eye = torch.eye(theta.shape[1], dtype=sub.dtype)

    lo_free = torch.tensor([PHENOTYPE_BOUNDS[k][0] for k in FREE_PHENOTYPES], dtype=sub.dtype)
    span = torch.tensor([PHENOTYPE_BOUNDS[k][1] - PHENOTYPE_BOUNDS[k][0] for k in FREE_PHENOTYPES], dtype=sub.dtype)
    mid_free = lo_free + 0.5 * span

    def params(th):
        phen = _phen_matrix(torch, th[:, :n_free], th[:, n_free], gfix, labels)
        return phen, torch.tanh(th[:, n_free + 1:])

    def evaluate(th):
        """Residuals (B, M + L), their Jacobian (B, M + L, P) and the cost per body."""
        th = th.detach().requires_grad_(True)
        phen, lc = params(th)
        w = sub.phenotype_weights(phen)  # the same Anny weights drive both vertex subsets
        # The Jacobian by the chain rule, in two steps: d measurement / d vertices on the detached vertices
        # (each measurement's own small graph), then d vertices / d theta through the blendshapes of only the
        # vertices that measurement touches (its section's edges, its landmarks: a few hundred, not thousands).
        leaves = {"surface": sub.from_weights(w.detach(), lc.detach(), columns).requires_grad_(),
                  "point": points.from_weights(w.detach(), lc.detach(), columns).requires_grad_()}
        pm = proxy_measure(torch, leaves["surface"], surface_names) if surface_names else {}
        if point_names:  # heights of single vertices, on their own few vertices
            pm.update(point_measure(torch, leaves["point"], point_names))
        pred = torch.stack([pm[m] for m in names], 1).detach()
        rows = []
        for m in names:
            kind = "point" if m in POINT_MEASUREMENTS else "surface"
            g = torch.autograd.grad(pm[m].sum(), leaves[kind], retain_graph=True)[0]
            idx = torch.nonzero(g.abs().sum((0, 2))).ravel()
            vi = (points if kind == "point" else sub).vertices_at(idx, w, lc, columns)
            row = torch.autograd.grad(vi, th, g[:, idx], retain_graph=True, allow_unused=True)[0]
            rows.append(torch.zeros_like(th) if row is None else row)
        jm = torch.stack(rows, 1) * sqrt_w[..., None]
        rm = (pred + offset - target) * sqrt_w
        # prior on the local changes: sqrt(reg) * l_j, d l / d raw = 1 - l^2
        lcd = lc.detach()
        jr = torch.zeros(n, n_lc, th.shape[1], dtype=sub.dtype)
        jr[:, torch.arange(n_lc), n_free + 1 + torch.arange(n_lc)] = math.sqrt(reg) * (1 - lcd ** 2)
        if gated:  # a body without an optional target: no residual for it, its local change frozen
            jm, rm = jm * has[..., None] * free[:, None], rm * has
        r = torch.cat([rm, math.sqrt(reg) * lcd], 1)
        if phen_prior:  # a weak pull of the free phenotypes towards their middle: k (p - mid), per unit
            s_free = torch.sigmoid(th.detach()[:, :n_free])
            jp = torch.zeros(n, n_free, th.shape[1], dtype=sub.dtype)
            jp[:, torch.arange(n_free), torch.arange(n_free)] = phen_prior * span * s_free * (1 - s_free)
            r = torch.cat([r, phen_prior * (lo_free + span * s_free - mid_free)], 1)
            return r, torch.cat([jm, jr, jp], 1), (r ** 2).sum(1), pred
        return r, torch.cat([jm, jr], 1), (r ** 2).sum(1), pred

    knot_names = [k for k in HEIGHT_KNOTS if k in names]
    remapped = any(k in HEIGHT_MEASUREMENTS for k in knot_names)  # stature and inseam alone: no re-map
    shifts, reached, knots = {}, {}, None
    mu = torch.full((n,), damping, dtype=sub.dtype)
    r, J, cost, pred = evaluate(theta)
    phen = lc = achieved = None
    units, done = steps + (rounds - 1) * refine_steps + rounds, 0

    def unit_done():
        nonlocal done
        done += 1
        if progress is not None:
            progress(min(done / units, 1.0))

    for rnd in range(rounds):
        for _ in range(steps if rnd == 0 else refine_steps):
            jt = J.transpose(1, 2)
            A = jt @ J + mu[:, None, None] * (eye + torch.diag_embed(torch.diagonal(jt @ J, dim1=1, dim2=2)))
            delta = -torch.linalg.solve(A, (jt @ r[..., None]))[..., 0]
            delta = delta.clamp(-1.5, 1.5)  # raw (logit) steps: keep them moderate
            trial = theta + delta
            r2, J2, cost2, pred2 = evaluate(trial)
            better = cost2 < cost
            theta = torch.where(better[:, None], trial, theta)
            r = torch.where(better[:, None], r2, r)
            J = torch.where(better[:, None, None], J2, J)
            cost = torch.where(better, cost2, cost)
            pred = torch.where(better[:, None], pred2, pred)
            mu = torch.where(better, mu * 0.3, mu * 4.0).clamp(1e-6, 1e4)
            unit_done()
        with torch.no_grad():
            phen_t, lc_t = params(theta)
        phen, lc = phen_t.double().numpy(), lc_t.double().numpy()
        verts, heads = full_body(phen, lc, local_changes)
        if remapped:
            verts, heads, shifts, reached, knots = _remap(verts, heads, tg, knot_names)
        achieved = np.array([[mb[m] for m in names] for mb in (measure(vb, names=names) for vb in verts)])
        unit_done()
        if rnd < rounds - 1:
            # move the proxies onto the tape measure: from now on fit proxy + (tape - proxy); not for the
            # re-map's knots, which the length controls keep fitting on the body before the re-map
            offset = torch.as_tensor(achieved, dtype=sub.dtype) - pred
            offset[:, [names.index(k) for k in knot_names]] = 0.0
            miss = np.nan_to_num(np.abs(achieved - tgm) / tol)  # a given target outside its tolerance weighs more
            boost = np.where((miss > 1.0) & given, np.minimum(miss ** 2, MISS_BOOST), 1.0)
            sqrt_w = torch.tensor(base_w * boost, dtype=sub.dtype).sqrt()
            r, J, cost, pred = evaluate(theta)
            mu = torch.full((n,), damping, dtype=sub.dtype)
    err = np.abs(achieved - tgm)
    success = ((err <= tol) | np.isnan(tgm) | ~given).all(axis=1)  # a body is judged on the targets it has
    frozen = (free[:, n_free + 1:] == 0).numpy()
    params_out = [{"phenotype": {k: round(float(phen[i, j]), 5) for j, k in enumerate(labels)},
                   "local_changes": {a: round(float(lc[i, j]), 5) for j, k in enumerate(local_changes)
                                     if not frozen[i, j] for a in anny_labels(k)}}
                  for i in range(n)]
    if knots is not None:  # the re-map is part of the body: rest_vertices(params) + heights.apply_height_map(knots)
        for q, k in zip(params_out, knots):
            q["height_remap"] = k
    return SynthesisResult(vertices=verts if return_vertices else None, params=params_out, target=tg,
                           achieved={m: achieved[:, j] for j, m in enumerate(names)}, success=success,
                           genders=genders, bone_heads=heads if return_vertices else None,
                           height_shift=shifts if remapped else {}, height_reached=reached if remapped else {})


def _remap(verts, heads, tg, knot_names):
    """The bodies re-mapped vertically onto the rows' knot heights (`heights.remap_heights`), float32 as
    Anny's, {knot: (n,) the shift applied, body after - before (NaN where the knot was not used)},
    {knot: (n,) whether the landmark reached the person's height} and per body the knots (z_k, H_k)."""
    out_v, out_h = np.empty_like(verts), np.empty_like(heads)
    shifts = {k: np.full(len(verts), np.nan) for k in knot_names}
    reached = {k: np.zeros(len(verts), dtype=bool) for k in knot_names}
    knots = []
    for i in range(len(verts)):
        person = {k: float(tg[k][i]) for k in knot_names}
        v, h, (zk, hk, used) = remap_heights(verts[i], person, heads[i])
        out_v[i], out_h[i] = v, h
        knots.append({"body_mm": [round(float(x), 4) for x in zk], "person_mm": [round(float(x), 4) for x in hk]})
        for k, z0, h0 in zip(used, zk[1:], hk[1:]):
            shifts[k][i] = h0 - z0
            reached[k][i] = abs(h0 - person[k]) < 1e-6
    return out_v, out_h, shifts, reached, knots


# Measurements that are heights of single vertices above the sole: fitted on `_point_model`'s few vertices.
POINT_MEASUREMENTS = ("stature", "inseam") + HEIGHT_MEASUREMENTS


@functools.lru_cache(maxsize=1)
def _point_definition():
    """The vertices `point_measure` needs (the top and bottom of the body, the height landmarks) and their
    indices in that subset."""
    from bodyatlas.body.template import load_template

    d = definitions()
    lm = d["landmarks"]
    zb = load_template().vertices[d["body_vertices"], 2]
    top = d["body_vertices"][zb > zb.max() - 40]
    bottom = d["body_vertices"][zb < zb.min() + 25]
    marks = sorted({"crotch"} | {k for ks in HEIGHT_LANDMARKS.values() for k in ks})
    ids = np.array(sorted(set(top) | set(bottom) | {lm[k] for k in marks}))
    pos = {int(i): j for j, i in enumerate(ids)}
    return {"ids": ids, "top": np.array([pos[i] for i in top]), "bottom": np.array([pos[i] for i in bottom]),
            "landmarks": {k: pos[lm[k]] for k in marks}}


def point_measure(torch, vs, names):
    """Heights (B,) above the sole of `POINT_MEASUREMENTS` on `_point_model`'s vertices vs (B, S, 3), as `measure`."""
    p = _point_definition()
    z = vs[..., 2]
    floor = z[:, p["bottom"]].amin(1)
    out = {}
    for name in names:
        if name == "stature":
            out[name] = z[:, p["top"]].amax(1) - floor
        elif name == "inseam":
            out[name] = z[:, p["landmarks"]["crotch"]] - floor
        else:
            out[name] = z[:, [p["landmarks"][k] for k in HEIGHT_LANDMARKS[name]]].mean(1) - floor
    return out


@functools.lru_cache(maxsize=1)
def _point_model() -> _SubsetModel:
    quiet_warp()
    return _SubsetModel(_point_definition()["ids"], ALL_LOCAL_CHANGES)


def _limbs(names) -> tuple[bool, bool]:
    """(legs, arms): whether `names` has a leg measurement (girths, foot length), an arm girth (the proxy subset they need)."""
    return any(m in LEG_MEASUREMENTS for m in names), any(m in ARM_GIRTHS for m in names)


@functools.lru_cache(maxsize=4)
def _subset_model(legs: bool = False, arms: bool = False) -> _SubsetModel:
    """Anny on the measurement subset (with the leg / arm sections when `legs` / `arms`), all of `ALL_LOCAL_CHANGES`."""
    quiet_warp()
    return _SubsetModel(_proxy_definition(legs, arms)["ids"], ALL_LOCAL_CHANGES)
