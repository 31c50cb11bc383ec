"""`bodyatlas fit SCAN --out REGISTERED.ply`: register a body scan to the template.

Writes the registered body (the template's vertices in the template's order, mm, the
template's frame; --preset blender|clo|unity or --up/--out-unit/--floor/--normals/--skin-only
for another frame, see body.export) and, with --report, the fit report as JSON. A fit whose residuals are
too high to trust (quality "failed", e.g. a scan that is not a body) writes the report
but no mesh, and exits with code 3.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tqdm import tqdm

from bodyatlas.commands.common import CommandError, emit
from bodyatlas.settings import get_settings

EXIT_FAILED_FIT = 3
FORMATS = {".ply": "ply", ".obj": "obj", ".glb": "glb"}


def register(sub) -> None:
    p = sub.add_parser("fit", help="register a body scan (OBJ/PLY/STL/GLB/glTF) to the template topology")
    p.add_argument("scan", type=Path, help="the scan: a mesh or a point cloud")
    p.add_argument("--out", type=Path, required=True, help="registered body (.ply, .obj or .glb)")
    p.add_argument("--landmarks", type=Path, default=None,
                   help="JSON {name: [x, y, z]} in the scan's coordinates, with the template's landmark names")
    p.add_argument("--gender", choices=["male", "female"], default=None)
    p.add_argument("--unit", choices=["auto", "mm", "cm", "m", "in"], default="auto",
                   help="the scan's unit (default: detected from the body's height)")
    p.add_argument("--preset", choices=("native", "blender", "clo", "unity"), default=None,
                   help="the registered body's frame for that tool (default: GLB feet on the floor, PLY/OBJ "
                        "Z up mm as the service stores them)")
    p.add_argument("--up", choices=("y", "z"), default=None, help="the registered body's up axis (PLY/OBJ)")
    p.add_argument("--out-unit", choices=("m", "cm", "mm"), default=None, help="the registered body's unit (PLY/OBJ)")
    p.add_argument("--floor", action=argparse.BooleanOptionalAction, default=None,
                   help="feet on the floor, centred horizontally")
    p.add_argument("--normals", action=argparse.BooleanOptionalAction, default=None, help="write vertex normals")
    p.add_argument("--skin-only", action=argparse.BooleanOptionalAction, default=None,
                   help="drop eyes, teeth and tongue (13,348 vertices in template order)")
    p.add_argument("--report", type=Path, default=None, help="write the fit report here (JSON)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def _summary(report: dict, out: Path | None) -> str:
    s2b, b2s = report["scan_to_body"], report["body_to_scan_observed"]
    lines = [
        f"quality: {report['quality']}" + (f" ({'; '.join(report['quality_reasons'])})" if report["quality_reasons"] else ""),
        f"scan -> body: mean {s2b['mean_mm']:.1f} mm, median {s2b['median_mm']:.1f} mm, p95 {s2b['p95_mm']:.1f} mm",
        f"body -> scan (observed skin): mean {b2s['mean_mm']:.1f} mm, p95 {b2s['p95_mm']:.1f} mm",
        f"coverage: {100 * report['coverage']['scan_explained']:.1f} % of the scan explained, "
        f"{100 * report['coverage']['body_observed']:.1f} % of the body observed",
        f"unit: {report['unit']}; runtime {report['runtime_s']['total_s']:.1f} s",
    ]
    if "landmarks" in report:
        lines.append(f"landmarks: median error {report['landmarks']['median_mm']:.1f} mm")
    if out is not None:
        lines.append(f"registered body written to {out}")
    return "\n".join(lines)


def run(args) -> int:
    from bodyatlas.body.export import export_mesh, export_options
    from bodyatlas.body.template import load_template
    from bodyatlas.fitting import fit_scan

    fmt = FORMATS.get(args.out.suffix.lower())
    if fmt is None:
        raise CommandError(f"--out must end in one of {', '.join(FORMATS)}, got {args.out.name}", code=2)
    try:  # before the fit: a bad combination costs no minute of fitting
        options = export_options(fmt, args.preset, up=args.up, unit=args.out_unit, floor=args.floor,
                                 normals=args.normals, skin_only=args.skin_only)
    except ValueError as exc:
        raise CommandError(str(exc), code=2) from exc
    if not args.scan.exists():
        raise CommandError(f"scan file {args.scan} does not exist")
    landmarks = None
    if args.landmarks is not None:
        from bodyatlas.fitting.landmarks import read_landmarks

        landmarks = read_landmarks(args.landmarks)
    settings = get_settings()
    bar = tqdm(total=100, desc="fitting", unit="%", file=sys.stderr, leave=False, disable=not sys.stderr.isatty())

    def progress(fraction: float, message: str) -> None:
        bar.set_description(message, refresh=False)
        bar.update(round(100 * fraction) - bar.n)

    try:
        result = fit_scan(args.scan, landmarks=landmarks, gender=args.gender, unit=args.unit, progress=progress,
                          max_vertices=settings.max_vertices, max_file_mb=settings.max_upload_mb)
    finally:
        bar.close()
    report = result.report
    if args.report is not None:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(json.dumps(report, indent=2, default=float))
    written = None
    if result.ok:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        data = export_mesh(result.vertices, load_template().faces, fmt, options=options)
        args.out.write_bytes(data.encode() if isinstance(data, str) else data)
        written = args.out
    emit({**report, "out": str(written) if written else None}, args.json, _summary(report, written))
    if not result.ok:
        print(f"bodyatlas fit: the fit failed ({'; '.join(report['quality_reasons'])}); no mesh written",
              file=sys.stderr)
        return EXIT_FAILED_FIT
    return 0
