// One size chart: the table (the seed's Table 6 layout), its evaluation on a dataset (fit %,
// people per size as bars), the population's scatter with the size boxes (the seed's Figure 40),
// CSV / XLSX / JSON export, and the fit model of each size in 3D (components/fit-models.ts).
import { FitModelsPanel } from "./fit-models";
import { api, NotAvailableError, type Body, type ChartEvaluation, type SizeChart } from "../api";
import { makeChart, PALETTE, type EChart } from "../plot";
import { bracket, chartToJson, MM_PER_UNIT, sizeBoxes } from "../sizing";
import { downloadText, errorBox, fmt, h, notAvailable } from "../ui";

const label = (d: string) => d.replace(/_girth$/, "").replace(/_/g, " ");

export function chartTable(chart: SizeChart): HTMLElement {
  const head = h("tr", {}, h("th", {}, ""), h("th", {}, "Size"), ...chart.sizes.map((s) => h("th", { class: "num" }, s.label)), h("th", { class: "num" }, "allowance"));
  const rows = chart.dims.flatMap((d) => {
    const b = chart.sizes.map((s) => bracket(s.ranges[d]));
    // The dim and allowance cells span the Min and Max rows, so the Max row has no cells of its own for them.
    return (["Min", "Max"] as const).map((which, k) => {
      const cells = [h("td", { class: "muted" }, which), ...b.map((x) => h("td", { class: "num" }, x ? fmt(x[k], 2) : "–"))];
      return k ? h("tr", { class: "max" }, ...cells)
        : h("tr", { class: "min" }, h("td", { rowspan: 2, class: "dim" }, label(d)), ...cells,
          h("td", { rowspan: 2, class: "num" }, fmt(chart.allowance?.[d] ?? 0, 2)));
    });
  });
  return h("table", { class: "table size-table", "data-testid": "size-table" },
    h("caption", {}, `${chart.name} — ${chart.unit === "in" ? "inches" : chart.unit}`), h("thead", {}, head), h("tbody", {}, ...rows));
}

export class ChartPanel {
  readonly el: HTMLElement;
  private bars: EChart | null = null;
  private scatter: EChart | null = null;
  private body: HTMLElement;
  private fitModels: FitModelsPanel;

  constructor(private slot: string) {
    this.body = h("div", { class: "chart-body" });
    this.fitModels = new FitModelsPanel(slot);
    this.el = h("div", { class: "chart-panel", "data-slot": slot }, this.body);
  }

  dispose(): void {
    this.bars?.dispose();
    this.scatter?.dispose();
    this.fitModels.dispose();
  }

  /** Draw the chart; evaluate it on the dataset's bodies when a dataset is given. */
  async show(chart: SizeChart, datasetId: string | null, bodies: Body[]): Promise<ChartEvaluation | null> {
    this.dispose();
    this.bars = this.scatter = null;
    const id = (chart.id as string | undefined) ?? chart.name;
    // the XLSX spec sheet (GET /size-charts/{id}/chart.xlsx); once evaluated on a dataset, with its Grading sheet
    const xlsx = h("a", { class: "button small", href: api.chartXlsxUrl(String(chart.id ?? chart.name)), download: `${chart.name}.xlsx`,
      "data-testid": `xlsx-${this.slot}` }, "XLSX");
    const exportRow = h("p", { class: "links" }, "Export ",
      // the server writes the CSV (GET /size-charts/{id}/chart.csv: the layout it reads back, formulas escaped)
      h("a", { class: "button small", href: api.chartCsvUrl(String(chart.id ?? chart.name)), download: `${chart.name}.csv` }, "CSV"), " ",
      xlsx, " ",
      h("button", { class: "small", onclick: () => downloadText(`${chart.name}.json`, chartToJson(chart), "application/json") }, "JSON"));
    const evalEl = h("div", { class: "evaluation", "data-testid": `evaluation-${this.slot}` });
    const barsEl = h("div", { class: "plot bars" });
    const scatterEl = h("div", { class: "plot scatter", "data-testid": `boxes-${this.slot}` });
    this.fitModels.set(chart, datasetId);
    this.body.replaceChildren(h("div", { class: "table-scroll" }, chartTable(chart)), exportRow, evalEl, barsEl, scatterEl, this.fitModels.el);

    let evaluation: ChartEvaluation | null = null;
    if (datasetId) {
      evalEl.textContent = "evaluating…";
      try {
        const r = (await api.evaluateChart(id, datasetId)) as Record<string, unknown>;
        evaluation = ((r.evaluation ?? r) as ChartEvaluation);
        evalEl.replaceChildren(this.summary(evaluation));
        if (chart.id) xlsx.setAttribute("href", api.chartXlsxUrl(String(chart.id), datasetId));
        this.bars = makeChart(barsEl);
        const labels = chart.sizes.map((s) => s.label);
        this.bars.setOption({
          animation: false, grid: { left: 44, right: 10, top: 28, bottom: 28 },
          title: { text: "people per size", left: 4, top: 0, textStyle: { fontSize: 12, fontWeight: "normal" } },
          tooltip: { trigger: "axis" }, xAxis: { type: "category", data: [...labels, "outliers"], axisLabel: { interval: 0, fontSize: 10 } }, yAxis: { type: "value" },
          series: [{ type: "bar", data: [...labels.map((l, i) => ({ value: evaluation!.per_size?.[l] ?? 0, itemStyle: { color: PALETTE[i % PALETTE.length] } })),
            { value: Math.round((evaluation.outliers ?? 0) * evaluation.n), itemStyle: { color: "#afb8c1" } }],
          label: { show: true, position: "top", fontSize: 10 } }],
        });
      } catch (e) {
        evalEl.replaceChildren(e instanceof NotAvailableError ? notAvailable("Evaluating a chart", "POST /size-charts/{id}/evaluate (issue 8) has not landed.") : errorBox(e));
      }
    } else evalEl.replaceChildren(h("p", { class: "muted" }, "Pick a dataset to evaluate this chart on."));

    this.drawBoxes(scatterEl, chart, bodies);
    return evaluation;
  }

  private summary(e: ChartEvaluation): HTMLElement {
    const g = e.by_gender ? Object.entries(e.by_gender).map(([k, v]) => `${k} ${fmt(100 * v.fit)} % (${v.n})`).join(" · ") : "";
    return h("div", { class: "fit-summary" },
      h("span", { class: "big", "data-testid": "fit" }, `${fmt(100 * e.fit)} %`), h("span", {}, ` fit of ${e.n} people · ${fmt(100 * e.outliers)} % outliers (${e.rule} rule)`),
      g ? h("div", { class: "muted" }, g) : "");
  }

  /** The population's chest–waist scatter with each size's effective box over it (Figure 40). */
  private drawBoxes(el: HTMLElement, chart: SizeChart, bodies: Body[]): void {
    const dx = chart.dims.includes("chest_girth") ? "chest_girth" : chart.dims[0];
    const dy = chart.dims.includes("waist_girth") ? "waist_girth" : chart.dims[1] ?? chart.dims[0];
    const f = MM_PER_UNIT[chart.unit] ?? 1;
    const pts = bodies.map((b) => b.measurements).filter((m): m is Record<string, number> => !!m && m[dx] !== undefined && m[dy] !== undefined)
      .map((m) => [m[dx] / f, m[dy] / f]);
    const boxes = sizeBoxes(chart, dx, dy);
    // markArea does not widen the axes: span the points and the boxes ourselves
    const xs = [...pts.map((p) => p[0]), ...boxes.flatMap((b) => b.x)], ys = [...pts.map((p) => p[1]), ...boxes.flatMap((b) => b.y)];
    const pad = (v: number[]) => { const lo = Math.min(...v), hi = Math.max(...v), m = 0.04 * (hi - lo || 1); return { min: Math.floor(lo - m), max: Math.ceil(hi + m) }; };
    this.scatter = makeChart(el);
    this.scatter.setOption({
      animation: false, grid: { left: 48, right: 12, top: 30, bottom: 40 },
      title: { text: `${label(dx)} vs ${label(dy)} (${chart.unit}), size boxes = [min − allowance, max]`, left: 4, top: 0, textStyle: { fontSize: 12, fontWeight: "normal" } },
      tooltip: { trigger: "item" },
      xAxis: { type: "value", ...pad(xs), name: label(dx), nameLocation: "middle", nameGap: 24 },
      yAxis: { type: "value", ...pad(ys), name: label(dy), nameLocation: "middle", nameGap: 34 },
      series: [
        { type: "scatter", name: "population", data: pts, symbolSize: 4, itemStyle: { color: "#57606a", opacity: 0.5 }, large: pts.length > 2000 },
        {
          type: "scatter", name: "sizes", data: [], silent: true,
          markArea: {
            silent: false,
            data: boxes.map((b, i) => [
              { name: b.label, xAxis: b.x[0], yAxis: b.y[0], itemStyle: { color: `${PALETTE[i % PALETTE.length]}22`, borderColor: PALETTE[i % PALETTE.length], borderWidth: 1.5 },
                label: { color: PALETTE[i % PALETTE.length], position: "insideTopLeft", fontSize: 11 } },
              { xAxis: b.x[1], yAxis: b.y[1] },
            ]),
          },
        },
      ],
    });
    if (!pts.length) el.append(h("p", { class: "muted overlay" }, "No population measurements to plot: pick a dataset with measured bodies."));
  }
}
