"""`bodyatlas synth`: bodies in template topology from a measurement table or the demo distribution."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from bodyatlas.commands.common import STDIN, CommandError, emit, progress_bar, stdin_bytes


def register(sub) -> None:
    p = sub.add_parser("synth", help="synthesize bodies matching a measurement table (or the demo population)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--from", dest="source", metavar="CSV",
                     help="ANSUR II-layout or canonical-name CSV, '-' for stdin (thigh, lower thigh, calf and wrist girths are targets too when present)")
    src.add_argument("--demo", type=int, metavar="N", help="sample N demo adults (no data needed)")
    p.add_argument("--seed", type=int, default=0, help="seed of the demo population (default 0)")
    p.add_argument("--gender", choices=("male", "female"), help="only the rows of this gender")
    p.add_argument("--limit", type=int, metavar="N", help="only the first N (valid) rows")
    p.add_argument("--unit", choices=("mm", "cm", "in"), help="unit of a canonical CSV without a unit column")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (bodies/<id>.ply, population.json)")
    p.add_argument("--glb", action="store_true",
                   help="also write bodies/<id>.glb with the skeleton and skin weights (poseable in a DCC)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def _file_id(text: str, used: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("._") or "body"
    name, k = base, 1
    while name in used:
        k += 1
        name = f"{base}-{k}"
    used.add(name)
    return name


def load_targets(args):
    """(targets {name: (n,) mm}, genders, ids, skipped rows) from --from or --demo."""
    if args.demo is not None:
        from bodyatlas.body.demo import sample_demo_population

        if args.demo < 1:
            raise CommandError("--demo needs a positive number of bodies", 2)
        targets, genders = sample_demo_population(args.demo, args.seed)
        if args.gender:
            keep = np.array([g == args.gender for g in genders])
            targets = {k: v[keep] for k, v in targets.items()}
            genders = [g for g in genders if g == args.gender]
        ids = [f"demo-{i + 1:05d}" for i in range(len(genders))]
        skipped = []
    else:
        from bodyatlas.body.tables import read_population_table

        if args.source == STDIN:
            table = read_population_table(stdin_bytes("--from", 200_000_000), unit=args.unit)
        else:
            path = Path(args.source)
            if not path.is_file():
                raise CommandError(f"no such CSV file: {path}")
            table = read_population_table(path, unit=args.unit)
        if args.gender:
            table = table.by_gender(args.gender)
        targets, genders, ids = table.values, table.genders, table.ids
        skipped = [{"row": s.row, "reason": s.reason} for s in table.skipped]
    if args.limit is not None:
        if args.limit < 1:
            raise CommandError("--limit needs a positive number of rows", 2)
        targets = {k: v[: args.limit] for k, v in targets.items()}
        genders, ids = genders[: args.limit], ids[: args.limit]
    return targets, list(genders), list(ids), skipped


def run(args) -> int:
    from bodyatlas.body.export import export_mesh
    from bodyatlas.body.synthesis import synthesize
    from bodyatlas.body.template import load_template

    targets, genders, ids, skipped = load_targets(args)
    out = Path(args.out)
    (out / "bodies").mkdir(parents=True, exist_ok=True)
    faces = load_template().faces
    bodies, used = [], set()
    chunk = 250
    n = len(genders)
    with progress_bar("synth", n, "body") as progress:
        for s in range(0, n, chunk):
            sl = slice(s, min(n, s + chunk))
            res = synthesize({k: v[sl] for k, v in targets.items()}, genders[sl],
                             progress=lambda f, m, sl=sl: progress((sl.start + f * (sl.stop - sl.start)) / n, m))
            for i in range(len(res)):
                fid = _file_id(ids[sl.start + i], used)
                mesh = f"bodies/{fid}.ply"
                (out / mesh).write_bytes(export_mesh(res.vertices[i], faces, "ply"))
                if args.glb:
                    (out / f"bodies/{fid}.glb").write_bytes(
                        export_mesh(res.vertices[i], faces, "glb", bone_heads=res.bone_heads[i]))
                given = [k for k, v in res.target.items() if np.isfinite(v[i])]  # an optional target may be NaN
                bodies.append({
                    "id": str(ids[sl.start + i]), "gender": genders[sl.start + i], "mesh": mesh,
                    "target": {k: round(float(res.target[k][i]), 1) for k in given},
                    "achieved": {k: round(float(res.achieved[k][i]), 1) for k in given},
                    "success": bool(res.success[i]),
                    "params": res.params[i],
                })
    population = {"bodies": bodies, "skipped": skipped, "unit": "mm",
                  "source": f"demo(n={args.demo}, seed={args.seed})" if args.demo is not None else str(args.source)}
    (out / "population.json").write_text(json.dumps(population, indent=1))
    ok = sum(b["success"] for b in bodies)
    summary = {"out": str(out), "bodies": len(bodies), "within_tolerance": ok, "skipped": len(skipped),
               "population": str(out / "population.json")}
    emit(summary, args.json, human=f"{len(bodies)} bodies written to {out / 'bodies'} ({ok} within tolerance), "
                                  f"{len(skipped)} rows skipped; see {out / 'population.json'}")
    return 0
