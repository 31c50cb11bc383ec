// "How many sizes?": the coverage-sizes curve (held-out fit % of the best K sizes, K = 1..max, with
// its 95 % interval) queued as a job on the dataset, drawn as an SVG line with the interval band and
// listed as a table; and the selected chart's grading table (mean, SD and grade per size).
import { api, type CurveResult, type GradingTable, type SizeChart } from "../api";
import { bracket, MM_PER_UNIT } from "../sizing";
import { errorBox, fmt, h, progressBar } from "../ui";

const SVG = "http://www.w3.org/2000/svg";
const label = (d: string) => d.replace(/_girth$/, "").replace(/_/g, " ");

function svg<K extends keyof SVGElementTagNameMap>(tag: K, attrs: Record<string, string | number>, ...children: (SVGElement | string)[]): SVGElementTagNameMap[K] {
  const el = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, String(v));
  el.append(...children);
  return el;
}

/** The chart's effective width per dim: the median over sizes of max − (min − allowance). */
export function chartWidths(chart: SizeChart): number[] {
  return chart.dims.map((d) => {
    const w = chart.sizes.map((s) => bracket(s.ranges[d])).filter((b): b is [number, number] => !!b)
      .map((b) => b[1] - b[0] + (chart.allowance?.[d] ?? 0)).sort((a, b) => a - b);
    return w.length ? w[Math.floor(w.length / 2)] : 0;
  });
}

/** Held-out fit % against K, the 95 % interval as a band; one <circle data-k data-fit> per K. */
export function curvePlot(res: CurveResult): SVGSVGElement {
  const W = 520, H = 260, L = 46, R = 12, T = 14, B = 38;
  const rows = res.rows, kMax = Math.max(...rows.map((r) => r.n_sizes), 2);
  const x = (k: number) => L + ((k - 1) / Math.max(1, kMax - 1)) * (W - L - R);
  const y = (f: number) => T + (1 - f) * (H - T - B);
  const band = [...rows.map((r) => `${x(r.n_sizes)},${y(r.interval[1])}`), ...[...rows].reverse().map((r) => `${x(r.n_sizes)},${y(r.interval[0])}`)].join(" ");
  const grid = [0, 0.25, 0.5, 0.75, 1].flatMap((f) => [
    svg("line", { x1: L, x2: W - R, y1: y(f), y2: y(f), stroke: "#eaeef2" }),
    svg("text", { x: L - 6, y: y(f) + 4, "text-anchor": "end", "font-size": 10, fill: "#57606a" }, `${100 * f}%`)]);
  const ticks = rows.map((r) => svg("text", { x: x(r.n_sizes), y: H - B + 14, "text-anchor": "middle", "font-size": 10, fill: "#57606a" }, String(r.n_sizes)));
  const points = rows.map((r) => svg("circle", { cx: x(r.n_sizes), cy: y(r.fit), r: 3.5, fill: "#0072B2", "data-testid": "curve-point", "data-k": r.n_sizes, "data-fit": r.fit },
    svg("title", {}, `${r.n_sizes} sizes: ${fmt(100 * r.fit)} % (95 % ${fmt(100 * r.interval[0])}–${fmt(100 * r.interval[1])})`)));
  return svg("svg", { viewBox: `0 0 ${W} ${H}`, width: "100%", role: "img", "data-testid": "curve-plot", "aria-label": "held-out fit against the number of sizes", style: "max-width: 560px" },
    ...grid, ...ticks,
    svg("polygon", { points: band, fill: "#0072B2", "fill-opacity": 0.15, stroke: "none", "data-testid": "curve-band" }),
    svg("polyline", { points: rows.map((r) => `${x(r.n_sizes)},${y(r.fit)}`).join(" "), fill: "none", stroke: "#0072B2", "stroke-width": 2 }),
    ...points,
    svg("text", { x: (L + W - R) / 2, y: H - 6, "text-anchor": "middle", "font-size": 11, fill: "#1f2328" }, "number of sizes"),
    svg("text", { x: 12, y: T + (H - T - B) / 2, "text-anchor": "middle", "font-size": 11, fill: "#1f2328", transform: `rotate(-90 12 ${T + (H - T - B) / 2})` }, "held-out fit"));
}

export function curveTable(res: CurveResult): HTMLElement {
  return h("table", { class: "table compact", "data-testid": "curve-table" },
    h("thead", {}, h("tr", {}, ...["sizes", "fit % (held out)", "95 % interval", "gain (points)", "fit % (training)"].map((t, i) => h("th", { class: i ? "num" : "" }, t)))),
    h("tbody", {}, ...res.rows.map((r) => h("tr", {}, h("td", {}, String(r.n_sizes)), h("td", { class: "num" }, fmt(100 * r.fit)),
      h("td", { class: "num" }, `${fmt(100 * r.interval[0])}–${fmt(100 * r.interval[1])}`), h("td", { class: "num" }, fmt(100 * r.gain)),
      h("td", { class: "num" }, fmt(100 * r.train_fit))))));
}

/** Mean (SD) per size and the grade from the size below, in the chart's unit. */
export function gradingTable(g: GradingTable, unit: string): HTMLElement {
  const f = MM_PER_UNIT[unit] ?? 1, v = (x: number | null) => (x === null ? "–" : fmt(x / f, 1));
  const head = h("tr", {}, h("th", {}, `measurement (${unit})`), ...g.sizes.map((s) => h("th", { class: "num" }, `${s} (${g.n[s] ?? 0})`)));
  const rows = Object.entries(g.measurements).map(([m, t]) => h("tr", {}, h("td", {}, label(m)),
    ...g.sizes.map((_, k) => h("td", { class: "num" }, t.mean[k] === null ? "–" : `${v(t.mean[k])} ± ${v(t.sd[k])}`,
      t.grade[k] === null ? "" : h("div", { class: "muted" }, `${(t.grade[k] as number) >= 0 ? "+" : ""}${v(t.grade[k])}`)))));
  return h("table", { class: "table compact", "data-testid": "grading-table" },
    h("caption", {}, `Grading: mean ± SD per size (people in brackets); below, the grade from the size before — ${g.n_bodies} bodies`),
    h("thead", {}, head), h("tbody", {}, ...rows));
}

export class SizeCurvePanel {
  readonly el: HTMLElement;
  private dims = h("input", { type: "text", "aria-label": "curve dims", id: "curve-dims", size: 30 });
  private widths = h("input", { type: "text", "aria-label": "curve widths", id: "curve-widths", size: 12 });
  private unit = h("select", { "aria-label": "curve unit", id: "curve-unit" }, ...["in", "cm", "mm"].map((u) => h("option", { value: u }, u)));
  private maxSizes = h("input", { type: "number", min: 1, max: 20, value: 10, "aria-label": "curve max sizes", id: "curve-max" });
  private run = h("button", { id: "curve-run" }, "Run the curve");
  private bar = progressBar();
  private out = h("div", { class: "curve-out", "data-testid": "curve-out" });
  private grading = h("div", { class: "grading", "data-testid": "grading" });
  private datasetId: string | null = null;

  constructor() {
    this.bar.el.hidden = true;
    this.run.addEventListener("click", () => void this.start());
    this.el = h("section", { class: "panel", "data-testid": "size-curve" }, h("h2", {}, "How many sizes?"),
      h("p", { class: "muted" }, "For 1 to N sizes of these effective widths, the best chart is placed on 70 % of the dataset's people and its fit counted on the 30 % it never saw (with a 95 % bootstrap interval)."),
      h("div", { class: "row" }, h("label", { class: "field" }, "dims ", this.dims), h("label", { class: "field" }, "widths ", this.widths),
        h("label", { class: "field" }, "unit ", this.unit), h("label", { class: "field" }, "up to ", this.maxSizes, " sizes"), this.run),
      this.bar.el, this.out, this.grading);
  }

  /** Prefill the inputs from the selected chart and show its grading on the dataset. */
  async setChart(chart: SizeChart | null, datasetId: string | null, stored: boolean): Promise<void> {
    this.datasetId = datasetId;
    this.run.disabled = !datasetId;
    if (chart) {
      const dims = chart.dims.slice(0, 4);
      this.dims.value = dims.join(", ");
      this.widths.value = chartWidths(chart).slice(0, 4).map((w) => +w.toFixed(2)).join(", ");
      this.unit.value = chart.unit;
    }
    if (!chart || !datasetId || !stored || !chart.id) {
      this.grading.replaceChildren(h("p", { class: "muted" }, "Pick a stored chart and a dataset for the chart's grading table."));
      return;
    }
    this.grading.replaceChildren(h("p", { class: "muted" }, "grading…"));
    try { this.grading.replaceChildren(h("div", { class: "table-scroll" }, gradingTable(await api.grading(String(chart.id), datasetId), chart.unit))); }
    catch (e) { this.grading.replaceChildren(errorBox(e)); }
  }

  private async start(): Promise<void> {
    if (!this.datasetId) return;
    const dims = this.dims.value.split(",").map((s) => s.trim()).filter(Boolean);
    const width = this.widths.value.split(",").map((s) => Number(s.trim())).filter((x) => !Number.isNaN(x));
    this.run.disabled = true;
    this.bar.el.hidden = false;
    this.bar.set(0, "queued");
    try {
      const res = await api.sizeCurve({ dataset_id: this.datasetId, dims, width, unit: this.unit.value, max_sizes: Number(this.maxSizes.value) },
        (j) => this.bar.set(j.progress, j.message ?? undefined));
      this.bar.set(1, "done");
      this.out.replaceChildren(h("p", {}, `${res.n} people, ${res.dims.map(label).join(" × ")} at ${res.width.join(" × ")} ${res.unit}; held out ${fmt(100 * res.holdout, 0)} %.`),
        curvePlot(res), h("div", { class: "table-scroll" }, curveTable(res)));
    } catch (e) {
      this.out.replaceChildren(errorBox(e));
    } finally {
      this.run.disabled = false;
    }
  }
}
