"""A second, deliberately simple tape measure, sharing no code with `bodyatlas.body.measurements`
or the synthesis proxies (it imports nothing from bodyatlas): the check that a synthesised body
is the person where ANSUR II measured them, not only where the optimiser looked.

Only the mesh (vertices in mm, Z up, faces) and a height are used:

* ``trunk_girth(v, f, h)``: cut the mesh by the horizontal plane z = h (trimesh's plane section),
  join the section's segments into connected pieces, keep the piece that straddles the body's
  midline x = 0 (the trunk; the A-pose arms and hands are pieces off the midline; below the crotch,
  where some men's buttock height lies, the two legs' pieces nearest the midline), and return the
  perimeter of its convex hull (a tape bridges hollows). ANSUR II's chest, waist and buttock
  circumferences are horizontal tapes at the bust point, the omphalion and the buttock point, whose
  heights the row gives (chestheight, waistheightomphalion, buttockheight).
* ``trunk_extent(v, f, h)``: the same piece's breadth (x extent) and depth (y extent), a caliper.
* ``chest_breadth(v, f, h)``: ANSUR II's chest breadth is taken with the arms hanging, so the caliper
  touches the chest in front of them: the trunk piece's x extent anterior to where the arms' front meets
  the chest (found on the planes just below the armpits, see the function).
* heights, each by a rule of its own, read off plane sections every `STEP_MM`:
  - stature: top vertex minus bottom vertex;
  - crotch height: the lowest plane at which one piece straddles the midline (the legs join);
  - buttock height: the plane, between the crotch and 300 mm above it, whose trunk piece reaches
    farthest back (the buttock's greatest posterior protrusion; +Y is the back);
  - chest height: the plane, between 66 % and 80 % of stature, whose trunk piece reaches farthest
    forward 30-160 mm either side of the midline (the bust points);
  - acromial height (`acromion_height`, on a body whose right arm hangs at its side, as ANSUR II stands:
    the caller lowers it): the corner of the right shoulder's outline, i.e. the vertex reaching farthest
    in the direction lateral-and-up at 45 deg (maximum of z - x, +X is the body's left), among the
    vertices more than 6 % of stature right of the midline (beyond the neck and head) and above 70 % of
    stature (above the hanging hand): where the shoulder's top turns down into the arm's side;
  - omphalion height: the navel is a dimple in the front midline; on the sagittal section x = 0
    the front profile y(z) between 52 % and 66 % of stature, the height where it lies deepest
    (largest y) behind the straight line between the profile 12 mm above and 12 mm below.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull

STEP_MM = 2.0


def _mesh(vertices, faces) -> trimesh.Trimesh:
    return trimesh.Trimesh(np.asarray(vertices, dtype=float), np.asarray(faces), process=False)


def section_pieces(mesh: trimesh.Trimesh, height: float) -> list[np.ndarray]:
    """The horizontal section z = height as a list of (k, 2) point sets, one per connected piece."""
    seg = trimesh.intersections.mesh_plane(mesh, plane_normal=[0, 0, 1], plane_origin=[0, 0, height])
    if len(seg) == 0:
        return []
    pts = seg.reshape(-1, 3)[:, :2]
    # ends of neighbouring segments coincide (the same mesh edge): join them by rounded position
    _, key = np.unique(np.round(pts, 4), axis=0, return_inverse=True)
    key = key.ravel()
    a, b = key[0::2], key[1::2]
    n = key.max() + 1
    _, label = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)
    lab = label[key[0::2]]
    return [pts[np.repeat(lab == k, 2)] for k in np.unique(lab)]


def trunk_piece(mesh: trimesh.Trimesh, height: float, legs: bool = False) -> np.ndarray | None:
    """(k, 2) points of the section's piece straddling x = 0 (the largest such), or None.

    With `legs`, a plane below the crotch gives the two legs instead: on each side the piece nearest the
    midline (the hands hang farther out), as a tape around both buttocks takes them."""
    cut = section_pieces(mesh, height)
    pieces = [p for p in cut if p[:, 0].min() < 0 < p[:, 0].max()]
    if pieces:
        return max(pieces, key=lambda p: np.ptp(p[:, 0]) * np.ptp(p[:, 1]))
    if not legs:
        return None
    sides = [[p for p in cut if p[:, 0].max() < 0], [p for p in cut if p[:, 0].min() > 0]]
    if not all(sides):
        return None
    return np.vstack([min(side, key=lambda p: np.abs(p[:, 0]).min()) for side in sides])


def hull_perimeter(points: np.ndarray) -> float:
    ring = points[ConvexHull(points).vertices]
    return float(np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1).sum())


def trunk_girth(vertices, faces, height: float, mesh=None) -> float:
    """Horizontal tape around the trunk at `height` (mm above the lowest vertex)."""
    m = mesh or _mesh(vertices, faces)
    piece = trunk_piece(m, m.vertices[:, 2].min() + height, legs=True)
    if piece is None:
        raise ValueError(f"the plane {height:.0f} mm above the sole cuts no trunk")
    return hull_perimeter(piece)


def trunk_extent(vertices, faces, height: float, mesh=None) -> tuple[float, float]:
    """(breadth, depth) of the trunk's section at `height` (mm above the lowest vertex)."""
    m = mesh or _mesh(vertices, faces)
    piece = trunk_piece(m, m.vertices[:, 2].min() + height, legs=True)
    if piece is None:
        raise ValueError(f"the plane {height:.0f} mm above the sole cuts no trunk")
    return float(np.ptp(piece[:, 0])), float(np.ptp(piece[:, 1]))


def chest_breadth(vertices, faces, height: float, mesh=None) -> float:
    """Chest breadth at `height` as ANSUR II takes it, arms hanging: the caliper on the chest in front of the arms.

    The arms' front where they meet the chest: planes every `STEP_MM` upwards from `height` until the trunk
    piece absorbs an arm (its breadth jumps by more than 60 mm: the armpit); on the last plane below, on each
    side the piece nearest the midline is the arm, and its most anterior point (smallest y) is where the
    arm's front meets the chest. The breadth is the x extent of the trunk piece at `height` anterior to the
    mean of the two sides' y."""
    m = mesh or _mesh(vertices, faces)
    floor = m.vertices[:, 2].min()
    piece = trunk_piece(m, floor + height)
    if piece is None:
        raise ValueError(f"the plane {height:.0f} mm above the sole cuts no trunk")
    width, below = np.ptp(piece[:, 0]), None
    for h in np.arange(height, height + 400.0, STEP_MM):
        cut = section_pieces(m, floor + h)
        trunk = [p for p in cut if p[:, 0].min() < 0 < p[:, 0].max()]
        if not trunk:
            break
        t = max(trunk, key=lambda p: np.ptp(p[:, 0]) * np.ptp(p[:, 1]))
        if np.ptp(t[:, 0]) > width + 60.0:
            break
        sides = [[p for p in cut if p[:, 0].max() < t[:, 0].min()], [p for p in cut if p[:, 0].min() > t[:, 0].max()]]
        if all(sides):
            below = [min(side, key=lambda p: np.abs(p[:, 0]).min()) for side in sides]
        width = max(width, np.ptp(t[:, 0]))
    if below is None:
        raise ValueError("no arm piece beside the chest: the arms' front cannot be found")
    y_front = np.mean([p[:, 1].min() for p in below])  # the arms' front, each side
    front = piece[piece[:, 1] <= y_front]
    if len(front) < 2:
        raise ValueError("no chest in front of the arms")
    return float(np.ptp(front[:, 0]))


def heights(vertices, faces) -> dict[str, float]:
    """{stature, crotchheight, buttockheight, chestheight, waistheightomphalion} in mm, by the rules above."""
    m = _mesh(vertices, faces)
    z = m.vertices[:, 2]
    floor, top = z.min(), z.max()
    stature = top - floor
    out = {"stature": float(stature)}
    crotch = None
    for h in np.arange(0.35 * stature, 0.6 * stature, STEP_MM):
        if trunk_piece(m, floor + h) is not None:
            crotch = h
            break
    if crotch is None:
        raise ValueError("no plane between 35 % and 60 % of stature joins the legs: not a standing body")
    out["crotchheight"] = float(crotch)
    hs = np.arange(crotch + STEP_MM, crotch + 300.0, STEP_MM)
    pieces = [trunk_piece(m, floor + h) for h in hs]
    back = [-np.inf if p is None else p[:, 1].max() for p in pieces]
    out["buttockheight"] = float(hs[int(np.argmax(back))])
    hs = np.arange(0.66 * stature, 0.80 * stature, STEP_MM)
    front = []
    for h in hs:  # the breasts: the piece's points 30-160 mm either side of the midline
        p = trunk_piece(m, floor + h)
        if p is None:
            front.append(np.inf)
            continue
        side = p[(np.abs(p[:, 0]) > 30) & (np.abs(p[:, 0]) < 160)]
        front.append(side[:, 1].min() if len(side) else np.inf)
    out["chestheight"] = float(hs[int(np.argmin(front))])
    out["waistheightomphalion"] = navel_height(m, floor, stature)
    return out


def navel_height(mesh: trimesh.Trimesh, floor: float, stature: float) -> float:
    """Height of the deepest dimple of the front midline profile between 52 % and 66 % of stature."""
    seg = trimesh.intersections.mesh_plane(mesh, plane_normal=[1, 0, 0], plane_origin=[0, 0, 0]).reshape(-1, 3)
    lo, hi = floor + 0.45 * stature, floor + 0.73 * stature
    p = seg[(seg[:, 2] > lo) & (seg[:, 2] < hi) & (seg[:, 1] < 0)]  # the front (-Y) half
    grid = np.arange(lo, hi, 1.0)
    # the front profile: the most anterior midline point in each 1 mm band
    band = np.digitize(p[:, 2], grid)
    prof = np.full(len(grid), np.nan)
    for k in np.unique(band):
        if 0 < k < len(grid):
            prof[k] = p[band == k, 1].min()
    ok = np.isfinite(prof)
    prof = np.interp(grid, grid[ok], prof[ok])
    w = 12  # the navel is a small dimple: a wider chord finds the belly's lower fold instead
    chord = 0.5 * (prof[: -2 * w] + prof[2 * w:])
    depth = prof[w:-w] - chord  # > 0: behind the chord, a dimple
    zc = grid[w:-w]
    sel = (zc > floor + 0.52 * stature) & (zc < floor + 0.66 * stature)
    return float(zc[sel][int(np.argmax(depth[sel]))] - floor)


def acromion_height(vertices, faces=None) -> float:
    """Height (above the lowest vertex) of the right shoulder's 45 deg corner on an arms-down body (see above)."""
    v = np.asarray(vertices, dtype=float)
    floor, top = v[:, 2].min(), v[:, 2].max()
    stature = top - floor
    c = v[(v[:, 0] < -0.06 * stature) & (v[:, 2] > floor + 0.7 * stature)]
    if len(c) == 0:
        raise ValueError("no right shoulder: nothing 6 % of stature right of the midline above 70 % of stature")
    return float(c[np.argmax(c[:, 2] - c[:, 0]), 2] - floor)
