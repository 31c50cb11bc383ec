"""`bodyatlas inertia MESH`: segment masses, centres of mass and inertia tensors of a body."""

from __future__ import annotations

from pathlib import Path

from bodyatlas.commands.common import CommandError, emit


def register(sub) -> None:
    p = sub.add_parser("inertia", help="segment masses, centres of mass and inertia tensors of a body mesh")
    p.add_argument("mesh", help="body in template topology (PLY or OBJ, millimetres), e.g. from `bodyatlas synth`")
    p.add_argument("--density", default=None,
                   help="'living' (Dempster's tissue densities, the trunk less the lungs' functional residual "
                        "capacity of air, ERS 1993: needs --gender and --age, else their means), 'dempster' "
                        "(per-segment cadaver densities, Dempster 1955 via Winter 2009) or one whole-body "
                        "density in kg/m^3, e.g. 1050; default: bodyatlas.inertia.inertia.DEFAULT_DENSITY")
    p.add_argument("--gender", choices=("male", "female"), help="for the living model's lung air")
    p.add_argument("--age", type=float, metavar="YEARS",
                   help="for the living model's lung air (default 30; the equations hold for 25-70)")
    p.add_argument("--mjcf", metavar="OUT.xml", help="also write a MuJoCo MJCF kinematic tree with these inertias")
    p.add_argument("--json", action="store_true", help="print the full result as JSON")
    p.set_defaults(func=run)


def _load_vertices(path: Path):
    import numpy as np  # noqa: PLC0415
    import trimesh  # noqa: PLC0415

    from bodyatlas.body.template import load_template  # noqa: PLC0415

    if not path.exists():
        raise CommandError(f"mesh file {path} does not exist")
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in ("ply", "obj"):
        raise CommandError(f"mesh {path.name} must be a .ply or .obj body in template topology")
    try:
        mesh = trimesh.load(path, file_type=suffix, process=False, maintain_order=True, force="mesh")
    except Exception as exc:  # trimesh raises many kinds on a corrupt file
        raise CommandError(f"could not read {path.name} as a {suffix.upper()} mesh ({exc})") from None
    n = load_template().n_vertices
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if v.shape != (n, 3):
        raise CommandError(f"{path.name} has {len(v)} vertices; a body in template topology has {n} "
                           "(register a scan first with `bodyatlas fit`)")
    return v


def _summary(result: dict) -> str:
    lines = [f"whole body: {result['mass_kg']:.2f} kg, {result['volume_l']:.2f} l, "
             f"COM (mm) {', '.join(f'{c:.1f}' for c in result['com_mm'])}",
             f"{'segment':<12} {'mass kg':>8} {'%':>6} {'COM x,y,z (mm, body)':>28} {'principal I (kg m^2)':>36}"]
    for name, s in result["segments"].items():
        com = ", ".join(f"{c:7.1f}" for c in s["com_mm"])
        pm = " ".join(f"{m:.5f}" for m in s["principal_moments_kg_m2"])
        lines.append(f"{name:<12} {s['mass_kg']:8.3f} {100 * s['mass_fraction']:6.2f} {com:>28} {pm:>36}")
    lines.append(f"densities: {result['density']['source']}")
    if "lung_air_l" in result["density"]:
        d = result["density"]
        lines.append(f"lung air (FRC) {d['lung_air_l']:.2f} l: stature {d['stature_m']:.3f} m, age {d['age_years']:g}, "
                     f"gender {d['gender'] or 'unknown (the mean of both equations)'}")
    return "\n".join(lines)


def run(args) -> int:
    from bodyatlas.inertia.inertia import (DEFAULT_DENSITY, body_inertia, functional_residual_capacity_l,  # noqa: PLC0415
                                        segment_densities, to_mjcf)

    density = DEFAULT_DENSITY if args.density is None else args.density
    try:
        segment_densities(density)
        if args.age is not None:
            functional_residual_capacity_l(1.7, args.gender, args.age)  # the age's own check
    except ValueError as exc:
        raise CommandError(str(exc), code=2) from None
    vertices = _load_vertices(Path(args.mesh))
    try:
        result = body_inertia(vertices, density=density, gender=args.gender, age_years=args.age)
    except ValueError as exc:  # a mesh that cannot be segmented
        raise CommandError(str(exc)) from None
    if args.mjcf:
        out = Path(args.mjcf)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(to_mjcf(vertices, result, name=Path(args.mesh).stem))
        result["mjcf"] = str(out)
    emit(result, args.json, _summary(result))
    return 0
