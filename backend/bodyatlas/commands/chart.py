"""`bodyatlas chart ...`: evaluate, optimise, derive, recommend, plot and convert size charts."""

from __future__ import annotations

import sys
from pathlib import Path

from bodyatlas.commands.common import STDIN, CommandError, emit, stdin_bytes

CHART_HELP = "a chart file (.json, .csv or an .xlsx spec sheet), '-' for stdin, or a built-in chart: brand-a, brand-b"
POPULATION_HELP = "a measurement CSV ('-' reads it from stdin) or a `bodyatlas synth` folder"
STDIN_MAX_BYTES = 200_000_000  # a population CSV of 100,000 rows is ~50 MB


# the options several actions share, by name: (flags, add_argument keywords)
SHARED = {
    "chart": (("--chart",), {"required": True, "help": CHART_HELP}),
    "population": (("--population",), {"required": True, "help": POPULATION_HELP}),
    "dims": (("--dims",), {"required": True, "help": "comma-separated canonical dims, e.g. chest_girth,waist_girth"}),
    "gender": (("--gender",), {"help": "keep only male or female"}),
    "seed": (("--seed",), {"type": int, "default": 0}),
    "json": (("--json",), {"action": "store_true"}),
}


def _options(p, *names) -> None:
    """Add the options several actions share (`SHARED`), by name, in the order given."""
    for name in names:
        flags, kw = SHARED[name]
        p.add_argument(*flags, **kw)


def _action(cs, name: str, help: str, func, *shared):
    """One `chart ACTION` parser running `func`, with the `SHARED` options named first."""
    p = cs.add_parser(name, help=help)
    p.set_defaults(func=func)
    _options(p, *shared)
    return p


def register(sub) -> None:
    p = sub.add_parser("chart", help="size charts: evaluate, optimize, derive, recommend, plot, show")
    cs = p.add_subparsers(dest="chart_command", metavar="ACTION")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    e = _action(cs, "evaluate", "fit of a chart on a population: people per size, fit %%, outliers and why",
                run_evaluate, "chart", "population", "gender")
    e.add_argument("--strict", action="store_true", help="the strict rule: no size allowance")
    e.add_argument("--unit", help="unit of a canonical-name CSV without a unit column")
    _options(e, "json")

    o = _action(cs, "optimize", "place K sizes of given effective widths to fit the most people", run_optimize,
                "population", "dims")
    o.add_argument("--width", required=True, help="effective width per dim (max - (min - allowance)), comma-separated")
    o.add_argument("--unit", default="in", help="unit of --width, --allowance and the chart (mm, cm, in)")
    o.add_argument("--sizes", type=int, default=6, help="number of sizes K")
    o.add_argument("--tolerance-minus", "--allowance", dest="allowance",
                   help="minus tolerance (the seed's allowance) per dim (default 0: the bracket is the effective interval)")
    _options(o, "gender")
    o.add_argument("--holdout", type=float, default=0.0,
                   help="hold back this fraction of the people (seeded) and report the fit on them")
    _options(o, "seed")
    o.add_argument("--starts", type=int, default=8, help="local-search starts")
    o.add_argument("--smoothing", type=float, default=0.0,
                   help="optimise for the population blurred by a Gaussian of this sigma, in units of each "
                        "dim's width (0.15 helps two-dim charts generalise; 0 = the people as measured)")
    o.add_argument("--name", default="optimised")
    o.add_argument("--out", required=True, help="chart file to write (.json, or .csv for the seed's table layout)")
    _options(o, "json")

    d = _action(cs, "derive", "one size per cluster, each dim as wide as a brand chart's (the seed's Table 6)",
                run_derive)
    src = d.add_mutually_exclusive_group(required=True)
    src.add_argument("--analysis", help="a `bodyatlas analyze` output folder (ADIR/analysis.json)")
    src.add_argument("--population", help="a measurement CSV ('-': stdin): cluster it with Ward linkage on z-scored measurements")
    d.add_argument("--clusters", type=int, default=6, help="clusters for --population")
    d.add_argument("--like", help="copy dims, allowance and effective widths from this chart (" + CHART_HELP + ")")
    d.add_argument("--dims", help="comma-separated dims (default: those of --like)")
    d.add_argument("--tolerance-minus", "--allowance", dest="allowance",
                   help="minus tolerance (the seed's allowance) per dim, comma-separated (in --unit)")
    d.add_argument("--width", help="effective width per dim (default 2 x allowance)")
    d.add_argument("--unit", default="in")
    d.add_argument("--gender", help="only this gender's clusters / people")
    d.add_argument("--name", default="clusters")
    d.add_argument("--out", required=True, help="chart file to write (.json or .csv)")
    _options(d, "json")

    r = _action(cs, "recommend", "the size for one person's measurements, with margins", run_recommend, "chart")
    who = r.add_mutually_exclusive_group(required=True)
    who.add_argument("--measurements", help="name=value,... e.g. chest_girth=100,waist_girth=88")
    who.add_argument("--body", help="a body mesh in template topology (mm), measured first")
    r.add_argument("--unit", default="cm")
    r.add_argument("--strict", action="store_true")
    _options(r, "json")

    pl = _action(cs, "plot", "population scatter with size boxes, and people per size (PNG and SVG)", run_plot)
    pl.add_argument("--chart", action="append", required=True, help=CHART_HELP + " (give once or twice)")
    _options(pl, "population")
    pl.add_argument("--dims", default="chest_girth,waist_girth", help="the two dims to plot")
    pl.add_argument("--unit", default="in")
    pl.add_argument("--gender")
    pl.add_argument("--out", required=True, help="file prefix: writes PREFIX-boxes.png/.svg and PREFIX-sizes.png/.svg")
    _options(pl, "json")

    s = _action(cs, "show", "print or convert a chart (JSON or the seed's CSV table layout)", run_show, "chart")
    s.add_argument("--unit", help="express the values in mm, cm or in")
    s.add_argument("--format", choices=("json", "csv"), default="json")
    s.add_argument("--out", help="write to this file instead of printing")

    x = _action(cs, "export", "write a chart as a PLM spec sheet (XLSX or CSV with ; and decimal comma) or JSON",
                run_export, "chart")
    x.add_argument("--format", choices=("xlsx", "csv", "json", "seed-csv"), default="xlsx",
                   help="xlsx / csv: the spec-sheet layout (POM code, POM, type, unit, Tol -, Tol +, ease, a column "
                        "per size); seed-csv: the seed's Tables 4-6 layout; json: the contract")
    x.add_argument("--delimiter", default=",", help="CSV delimiter: ',' ';' or tab")
    x.add_argument("--decimal", default=".", help="decimal mark of the CSV: '.' or ','")
    x.add_argument("--layout", choices=("values", "grades"), default="values",
                   help="point dims as a value per size, or as grade rows from the base size")
    x.add_argument("--unit", help="express the values in mm, cm or in")
    x.add_argument("--out", help="file to write (required for xlsx; else printed)")

    im = _action(cs, "import", "read a chart file (spec-sheet CSV or XLSX, seed CSV, JSON), check it, write it as JSON",
                 run_import)
    im.add_argument("--file", required=True, help="the chart file; '-' reads stdin")
    im.add_argument("--format", choices=("auto", "xlsx", "csv", "json"), default="auto")
    im.add_argument("--delimiter", help="CSV delimiter (detected when not given)")
    im.add_argument("--decimal", help="decimal mark of the CSV (detected when not given)")
    im.add_argument("--unit", help="the chart's unit when the file does not say it")
    im.add_argument("--name", help="the chart's name when the file does not say it")
    im.add_argument("--out", help="write the chart JSON here (else printed)")
    _options(im, "json")

    cv = _action(cs, "curve", "how many sizes a market needs: held-out fit for 1..K sizes, with the certified gap",
                 run_curve, "population", "dims")
    cv.add_argument("--width", required=True, help="effective width per dim, comma-separated (in --unit)")
    cv.add_argument("--unit", default="in")
    cv.add_argument("--max-sizes", type=int, default=10, help="curve from 1 to this many sizes (at most 20)")
    _options(cv, "gender")
    cv.add_argument("--holdout", type=float, default=0.3, help="share of people the optimiser never sees")
    cv.add_argument("--bound-up-to", type=int, default=0, help="certify the gap to the best chart up to this K")
    _options(cv, "seed", "json")


def _split(text: str, what: str) -> list[str]:
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise CommandError(f"{what} is empty", 2)
    return items


def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(v) for v in _split(text, what)]
    except ValueError:
        raise CommandError(f"{what} must be comma-separated numbers, got {text!r}", 2) from None


def _chart(spec):
    from bodyatlas.sizing.io import read_chart
    from bodyatlas.sizing.spec import XLSX_MAX_BYTES

    return read_chart(stdin_bytes("--chart", XLSX_MAX_BYTES) if spec == STDIN else spec)


def _population(source, **kw):
    """`read_population` of a path, or of the CSV on stdin for `-`."""
    from bodyatlas.sizing.io import read_population

    return read_population(stdin_bytes("--population", STDIN_MAX_BYTES) if source == STDIN else source, **kw)


def run_evaluate(args) -> int:
    from bodyatlas.sizing.evaluate import evaluate_chart

    chart = _chart(args.chart)
    pop = _population(args.population, unit=args.unit, gender=args.gender)
    if not len(pop):
        raise CommandError("the population has nobody with usable measurements")
    ev = evaluate_chart(chart, pop, strict=args.strict)
    result = ev.to_dict()
    result["skipped"] = len(pop.skipped)
    lines = [f"{chart.name} on {ev.n} people ({ev.rule} rule): {100 * ev.fit:.2f} % fit, "
             f"{100 * ev.outliers:.2f} % outliers (strict rule: {100 * ev.fit_strict:.2f} % fit)"]
    lines.append("  per size: " + ", ".join(f"{k} {v}" for k, v in ev.per_size.items()))
    if ev.by_gender:
        lines.append("  by gender: " + ", ".join(f"{g} {100 * r['fit']:.2f} % of {r['n']}" for g, r in ev.by_gender.items()))
    if ev.outliers > 0:
        lines.append("  what keeps the outliers out (dim: out in the nearest size / the only dim out / fit if ignored):")
        for d, r in ev.outlier_dims.items():
            lines.append(f"    {d}: {r['out_in_nearest']} / {r['only_dim_out']} / {100 * r['fit_without']:.1f} %")
    if ev.shadowed_sizes:
        lines.append("  sizes nobody can be counted in (inside an earlier size): " + ", ".join(ev.shadowed_sizes))
    emit(result, args.json, "\n".join(lines))
    return 0


def run_optimize(args) -> int:
    import numpy as np
    from tqdm import tqdm

    from bodyatlas.sizing.io import write_chart
    from bodyatlas.sizing.optimize import optimize_chart
    from bodyatlas.units import check_unit

    unit = check_unit(args.unit)
    dims = _split(args.dims, "--dims")
    widths = _floats(args.width, "--width")
    if len(widths) == 1:
        widths = widths * len(dims)
    if len(widths) != len(dims):
        raise CommandError(f"give one width per dim: {len(dims)} dims, {len(widths)} widths", 2)
    allowance = _floats(args.allowance, "--allowance") if args.allowance else None
    if args.sizes < 1:
        raise CommandError("--sizes must be at least 1", 2)
    if not 0.0 <= args.smoothing <= 1.0:
        raise CommandError("--smoothing must be between 0 and 1 (a fraction of each dim's width)", 2)
    if not 0.0 <= args.holdout < 1.0:
        raise CommandError("--holdout must be a fraction in [0, 1)", 2)
    pop = _population(args.population, gender=args.gender)
    missing = [d for d in dims if d not in pop.values]
    if missing:
        raise CommandError(f"the population has no {missing[0]} measurement")
    X = pop.matrix(dims)
    ids = np.asarray(pop.ids, dtype=object)
    rng = np.random.default_rng(args.seed)
    perm = rng.permutation(len(X))
    n_test = int(round(args.holdout * len(X)))
    test, train = perm[:n_test], perm[n_test:]
    if len(train) < args.sizes:
        raise CommandError(f"{len(train)} people are too few to place {args.sizes} sizes")
    meta = {"dims": dims, "population": str(args.population), "gender": args.gender,
            "n_train": int(len(train)), "seed": args.seed}
    # representative body of each size: its medoid person (the mesh path for a synth folder)
    handles = np.asarray(pop.extra["mesh"], dtype=object) if "mesh" in pop.extra else ids
    with tqdm(total=args.starts, desc="optimising", unit="start", file=sys.stderr, leave=False) as bar:
        chart = optimize_chart(X[train], dims, widths, unit, n_sizes=args.sizes, allowance=allowance,
                               ids=handles[train], name=args.name, random_state=args.seed, n_starts=args.starts,
                               smoothing=args.smoothing, meta={"training": meta},
                               progress=lambda _fraction, _message: bar.update(1))
    training_fit = chart.meta["training_fit"]
    write_chart(chart, args.out)
    result = {"out": str(args.out), "n_train": int(len(train)), "training_fit": training_fit,
              "chart": chart.to_dict()}
    msg = f"wrote {args.out}: {args.sizes} sizes fit {100 * training_fit:.2f} % of {len(train)} people"
    if n_test:
        result["n_holdout"] = int(n_test)
        result["holdout_fit"] = chart.coverage(X[test])
        msg += f"; {100 * result['holdout_fit']:.2f} % of {n_test} held-back people"
    emit(result, args.json, msg)
    return 0


def run_derive(args) -> int:
    from bodyatlas.sizing.derive import derive_chart, ward_labels
    from bodyatlas.sizing.io import write_chart

    like = _chart(args.like) if args.like else None
    dims = _split(args.dims, "--dims") if args.dims else (list(like.dims) if like else None)
    if not dims:
        raise CommandError("give --dims or --like CHART", 2)
    allowance = _floats(args.allowance, "--allowance") if args.allowance else None
    widths = _floats(args.width, "--width") if args.width else None
    if allowance is None and like is None:
        raise CommandError("give --allowance (and optionally --width) or --like CHART", 2)
    if args.analysis:
        source = args.analysis
    else:
        pop = _population(args.population, gender=args.gender)
        missing = [d for d in dims if d not in pop.values]
        if missing:
            raise CommandError(f"the population has no {missing[0]} measurement")
        from bodyatlas.body.names import CANONICAL_MEASUREMENTS

        cluster_dims = [m for m in CANONICAL_MEASUREMENTS if m in pop.values]
        source = (ward_labels(pop.matrix(cluster_dims), args.clusters), pop.matrix(dims))
    chart = derive_chart(source, dims=dims, allowance=allowance, widths=widths, like=like, unit=args.unit,
                         gender=args.gender if args.analysis else None, name=args.name)
    write_chart(chart, args.out)
    emit({"out": str(args.out), "chart": chart.to_dict()}, args.json,
         f"wrote {args.out}: {len(chart.sizes)} sizes ({', '.join(chart.labels)}) on {', '.join(chart.dims)}")
    return 0


def parse_measurements(text: str) -> dict:
    out = {}
    for item in _split(text, "--measurements"):
        if "=" not in item:
            raise CommandError(f"--measurements: {item!r} is not name=value", 2)
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise CommandError(f"--measurements: {k.strip()} = {v!r} is not a number", 2) from None
    return out


def run_recommend(args) -> int:
    from bodyatlas.sizing.recommend import recommend

    chart = _chart(args.chart)
    if args.body:
        import trimesh

        from bodyatlas.sizing.recommend import recommend_for_body

        mesh = trimesh.load(args.body, process=False, force="mesh")
        measured = recommend_for_body(chart, mesh.vertices, strict=args.strict)["measured_mm"]
        from bodyatlas.units import from_mm

        rec = recommend(chart, {d: from_mm(v, args.unit) for d, v in measured.items()}, unit=args.unit,
                        strict=args.strict)
        rec["measured_mm"] = measured
    else:
        rec = recommend(chart, parse_measurements(args.measurements), unit=args.unit, strict=args.strict)
    u = rec["unit"]
    if rec["fits"]:
        lines = [f"size {rec['size']} of {chart.name}" + (f" (also fits {', '.join(rec['also_fits'])})"
                                                          if rec["also_fits"] else "")]
        for d, r in rec["dims"].items():
            lines.append(f"  {d}: {r['value']:g} {u} in [{r['lower']:g}, {r['max']:g}], "
                         f"{r['below']:g} {u} above the lower edge, {r['above']:g} {u} below the upper")
    else:
        lines = [f"no size of {chart.name} fits; nearest is {rec['nearest']}"]
        for d, r in rec["dims"].items():
            state = "fits" if r["out_by"] == 0 else (f"{abs(r['out_by']):g} {u} too "
                                                     f"{'big' if r['out_by'] > 0 else 'small'}")
            lines.append(f"  {d}: {r['value']:g} {u} vs [{r['lower']:g}, {r['max']:g}]: {state}")
    emit(rec, args.json, "\n".join(lines))
    return 0


def run_plot(args) -> int:
    from bodyatlas.sizing.evaluate import evaluate_chart
    from bodyatlas.sizing.plots import plot_people_per_size, plot_size_boxes, save_figure

    if len(args.chart) > 2:
        raise CommandError("give --chart once or twice", 2)
    charts = [_chart(c) for c in args.chart]
    dims = _split(args.dims, "--dims")
    if len(dims) != 2:
        raise CommandError("--dims takes exactly two dims", 2)
    pop = _population(args.population, gender=args.gender)
    prefix = Path(args.out)
    if prefix.suffix.lower() in (".png", ".svg"):
        prefix = prefix.with_suffix("")
    files = save_figure(plot_size_boxes(pop, charts, dims, unit=args.unit), f"{prefix}-boxes")
    evs = [evaluate_chart(c, pop) for c in charts]
    files += save_figure(plot_people_per_size(evs), f"{prefix}-sizes")
    emit({"files": [str(f) for f in files]}, args.json, "wrote " + ", ".join(str(f) for f in files))
    return 0


def run_show(args) -> int:
    import json

    from bodyatlas.sizing.io import chart_to_csv, chart_to_dict

    chart = _chart(args.chart)
    text = chart_to_csv(chart, args.unit) if args.format == "csv" else \
        json.dumps(chart_to_dict(chart, args.unit), indent=2) + "\n"
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def run_export(args) -> int:
    import json

    from bodyatlas.sizing.io import chart_to_csv, chart_to_dict
    from bodyatlas.sizing.spec import chart_to_spec_csv, chart_to_xlsx

    chart = _chart(args.chart)
    if args.format == "xlsx":
        if not args.out:
            raise CommandError("--format xlsx needs --out FILE.xlsx (a workbook is not printed)", 2)
        data = chart_to_xlsx(chart, unit=args.unit, layout=args.layout)
    elif args.format == "csv":
        data = chart_to_spec_csv(chart, delimiter=args.delimiter, decimal=args.decimal, unit=args.unit,
                                 layout=args.layout).encode("utf-8")
    elif args.format == "seed-csv":
        data = chart_to_csv(chart, args.unit).encode("utf-8")
    else:
        data = (json.dumps(chart_to_dict(chart, args.unit), indent=2) + "\n").encode("utf-8")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_bytes(data)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(data.decode("utf-8"))
    return 0


def run_import(args) -> int:
    import json

    from bodyatlas.sizing.io import chart_from_csv, chart_from_dict, chart_to_dict
    from bodyatlas.sizing.spec import XLSX_MAX_BYTES, chart_from_spec_csv, chart_from_xlsx

    if args.file == "-":
        data = sys.stdin.buffer.read(XLSX_MAX_BYTES + 1)
        name = None
    else:
        p = Path(args.file)
        if not p.is_file():
            raise CommandError(f"no chart file {args.file!r}", 2)
        if p.stat().st_size > XLSX_MAX_BYTES:
            raise CommandError(f"{p} is over {XLSX_MAX_BYTES // 1_000_000} MB: a size chart is a few kB")
        data, name = p.read_bytes(), p.stem
    if len(data) > XLSX_MAX_BYTES:
        raise CommandError(f"the chart is over {XLSX_MAX_BYTES // 1_000_000} MB: a size chart is a few kB")
    fmt = args.format
    if fmt == "auto":
        suffix = Path(args.file).suffix.lower().lstrip(".")
        fmt = suffix if suffix in ("xlsx", "csv", "json") else \
            ("xlsx" if data[:4] == b"PK\x03\x04" else "json" if data.lstrip()[:1] == b"{" else "csv")
    if fmt == "xlsx":
        chart = chart_from_xlsx(data, unit=args.unit, name=args.name or name)
    else:
        text = data.decode("utf-8-sig", errors="replace")
        if fmt == "json":
            try:
                chart = chart_from_dict(json.loads(text))
            except json.JSONDecodeError as exc:
                raise CommandError(f"{args.file} is not valid JSON (line {exc.lineno}: {exc.msg})") from None
        elif args.delimiter or args.decimal:
            chart = chart_from_spec_csv(text, delimiter=args.delimiter, decimal=args.decimal, unit=args.unit,
                                        name=args.name or name)
        else:
            chart = chart_from_csv(text, unit=args.unit, name=args.name or name)
    d = chart_to_dict(chart)
    text = json.dumps(d, indent=2) + "\n"
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text, encoding="utf-8")
    msg = f"{chart.name}: {len(chart.sizes)} sizes ({', '.join(chart.labels)}) on {', '.join(chart.dims)}, {chart.unit}"
    if args.out:
        emit({"out": str(args.out), "chart": d}, args.json, f"wrote {args.out}: {msg}")
    elif args.json:
        emit(d, True, "")
    else:
        sys.stdout.write(text)
    return 0


def run_curve(args) -> int:
    from tqdm import tqdm

    from bodyatlas.sizing.curve import MAX_SIZES, coverage_curve
    from bodyatlas.units import MM_PER_UNIT, check_unit

    dims = _split(args.dims, "--dims")
    widths = _floats(args.width, "--width")
    if len(widths) != len(dims):
        raise CommandError(f"give one --width per dim: {len(dims)} dims, {len(widths)} widths", 2)
    if not 1 <= args.max_sizes <= MAX_SIZES:
        raise CommandError(f"--max-sizes must be between 1 and {MAX_SIZES}", 2)
    f = MM_PER_UNIT[check_unit(args.unit)]
    pop = _population(args.population, gender=args.gender)
    X = pop.matrix(dims)
    bar = tqdm(total=args.max_sizes, unit="size", leave=False, disable=args.json)
    rows = coverage_curve(X, [w * f for w in widths], sizes=range(1, args.max_sizes + 1), holdout=args.holdout,
                          seed=args.seed, bound_up_to=args.bound_up_to,
                          progress=lambda frac, msg: (bar.update(1), bar.set_description(msg)))
    bar.close()
    lines = [f"{len(X)} people, dims {', '.join(dims)}; fit on the {100 * args.holdout:.0f} % held out:"]
    for r in rows:
        gap = "" if r["gap_points"] is None else f", within {r['gap_points']:.2f} points of the best chart"
        lines.append(f"  {r['n_sizes']:2d} sizes: {100 * r['fit']:5.1f} % ({100 * r['interval'][0]:.1f}-"
                     f"{100 * r['interval'][1]:.1f}), +{100 * r['gain']:.1f}{gap}")
    for row in rows:
        row.pop("lower_mm", None)
    emit({"n": len(X), "dims": dims, "curve": rows}, args.json, "\n".join(lines))
    return 0
