"""Mass properties against closed-form solids, the parallel-axis theorem, density input."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bodyatlas.inertia.inertia import (
    DE_LEVA_MASS_PERCENT,
    MM_TO_M,
    mass_properties,
    parallel_axis,
    segment_densities,
    segment_inertias,
)
from bodyatlas.inertia.segments import SEGMENTS


def _rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_box_in_place_of_a_segment_gives_the_analytic_tensor():
    a, b, c = 120.0, 80.0, 300.0  # mm, a forearm-sized box
    rho = 1130.0
    rot = _rotation(1)
    tf = np.eye(4)
    tf[:3, :3], tf[:3, 3] = rot, [250.0, -40.0, 310.0]
    box = trimesh.creation.box(extents=(a, b, c), transform=tf)
    props = segment_inertias({"forearm_l": box}, {"forearm_l": rho})["forearm_l"]
    m = rho * a * b * c * MM_TO_M**3
    am, bm, cm = a * MM_TO_M, b * MM_TO_M, c * MM_TO_M
    local = np.diag([m * (bm**2 + cm**2), m * (am**2 + cm**2), m * (am**2 + bm**2)]) / 12.0
    assert props["mass_kg"] == pytest.approx(m, rel=1e-9)
    np.testing.assert_allclose(props["com_mm"], [250.0, -40.0, 310.0], atol=1e-6)
    np.testing.assert_allclose(props["inertia_kg_m2"], rot @ local @ rot.T, rtol=0, atol=1e-9 * m)


def test_cylinder_in_place_of_a_segment_gives_the_analytic_tensor():
    r, h, n = 60.0, 400.0, 256  # a thigh-sized cylinder, 256-gon
    rho = 1050.0
    cyl = trimesh.creation.cylinder(radius=r, height=h, sections=n)
    props = mass_properties(cyl, rho)
    # The exact solid is a prism over a regular n-gon: area A = n r^2 sin(2 pi / n) / 2, and
    # its polar second moment is A r^2 (2 + cos(2 pi / n)) / 6, which tends to the circle's.
    area = 0.5 * n * r**2 * np.sin(2 * np.pi / n) * MM_TO_M**2
    m = rho * area * h * MM_TO_M
    j_polar = m * (r * MM_TO_M) ** 2 * (2 + np.cos(2 * np.pi / n)) / 6.0
    i_axial = j_polar
    i_trans = j_polar / 2 + m * (h * MM_TO_M) ** 2 / 12.0
    assert props["mass_kg"] == pytest.approx(m, rel=1e-9)
    np.testing.assert_allclose(np.diag(props["inertia_kg_m2"]), [i_trans, i_trans, i_axial], rtol=1e-9)
    # and the circular cylinder's textbook values within the polygon's error
    mc = rho * np.pi * r**2 * h * MM_TO_M**3
    assert props["inertia_kg_m2"][2, 2] == pytest.approx(mc * (r * MM_TO_M) ** 2 / 2, rel=1e-3)
    assert props["inertia_kg_m2"][0, 0] == pytest.approx(mc * (3 * (r * MM_TO_M) ** 2 + (h * MM_TO_M) ** 2) / 12,
                                                         rel=1e-3)


def test_parallel_axis_matches_the_inertia_computed_about_another_point():
    mesh = trimesh.creation.capsule(height=250.0, radius=45.0, count=[24, 24])
    mesh.apply_transform(trimesh.transformations.rotation_matrix(0.7, [1, 2, 0.5]))
    mesh.apply_translation([140.0, -20.0, 380.0])
    rho = 1070.0
    props = mass_properties(mesh, rho)
    # direct: inertia of the same solid about the body origin, from trimesh in metres
    metres = trimesh.Trimesh(mesh.vertices * MM_TO_M, mesh.faces, process=False)
    metres.density = rho
    direct = metres.moment_inertia_frame(np.eye(4))
    shifted = parallel_axis(props["inertia_kg_m2"], props["mass_kg"], props["com_mm"] * MM_TO_M)
    np.testing.assert_allclose(shifted, direct, rtol=1e-9, atol=1e-12)
    assert not np.allclose(shifted, props["inertia_kg_m2"], rtol=1e-3)


def test_open_or_inside_out_meshes_are_refused():
    box = trimesh.creation.box(extents=(10, 10, 10))
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-1], process=False)
    with pytest.raises(ValueError, match="closed"):
        mass_properties(open_box, 1000.0)
    with pytest.raises(ValueError, match="no volume"):
        mass_properties(trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False), 1000.0)


def test_densities_per_segment_or_whole_body_and_bad_values():
    dempster = segment_densities("dempster")
    assert set(dempster) == set(SEGMENTS)
    assert dempster["hand_l"] > dempster["thigh_l"] > dempster["trunk"]  # Dempster's ordering
    assert set(segment_densities(1050).values()) == {1050.0}
    assert set(segment_densities("1040").values()) == {1040.0}
    with pytest.raises(ValueError, match="implausible"):
        segment_densities(1.05)  # g/cm^3 given where kg/m^3 is expected
    with pytest.raises(ValueError, match="dempster"):
        segment_densities("water")


def test_de_leva_table_sums_to_the_whole_body():
    for gender, table in DE_LEVA_MASS_PERCENT.items():
        total = table["head"] + table["trunk"] + 2 * sum(
            table[k] for k in ("upper_arm", "forearm", "hand", "thigh", "shank", "foot"))
        assert total == pytest.approx(100.0, abs=0.05), gender
