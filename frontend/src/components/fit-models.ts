// A chart's fit models on a dataset: per size, the vertex-mean body of the people it fits (a job:
// POST /fit-models), shown side by side in 3D with the viewer of the clusters' representatives
// (BodyViewer.loadMany), and a table of each size's people and the body's chart dims against the size's range.
import { api, type FitModels, type SizeChart } from "../api";
import { MM_PER_UNIT } from "../sizing";
import { BodyViewer } from "../viewer";
import { errorBox, fmt, h, progressBar } from "../ui";

const label = (d: string) => d.replace(/_girth$/, "").replace(/_/g, " ");

export function fitModelsTable(fm: FitModels, chart: SizeChart): HTMLElement {
  const f = MM_PER_UNIT[fm.unit] ?? 1;
  const head = h("tr", {}, h("th", {}, "size"), h("th", { class: "num" }, "people"),
    ...fm.dims.map((d) => h("th", { class: "num" }, `${label(d)} (${fm.unit})`)));
  const rows = fm.sizes.map((s) => h("tr", { "data-size": s.label, "data-n": s.n }, h("td", {}, s.label), h("td", { class: "num", "data-testid": "fit-model-n" }, String(s.n)),
    ...fm.dims.map((d) => {
      const v = s.measurements?.[d];
      if (v === undefined) return h("td", { class: "num muted" }, "–");
      const [lo, hi] = s.ranges[d];
      const ok = s.inside?.[d];
      return h("td", { class: "num", title: `size range ${fmt(lo - (chart.allowance?.[d] ?? 0), 2)}–${fmt(hi, 2)} (min − allowance, max)` },
        `${fmt(v / f, 2)} ${ok ? "✓" : "✗"}`);
    })));
  return h("table", { class: "table compact", "data-testid": "fit-models-table" },
    h("caption", {}, `Fit models: each size's body is the vertex mean of its ${fm.n_fitted} of ${fm.n_bodies} people; ✓ when it measures inside the size`),
    h("thead", {}, head), h("tbody", {}, ...rows));
}

export class FitModelsPanel {
  readonly el: HTMLElement;
  private run: HTMLButtonElement;
  private bar = progressBar();
  private out: HTMLElement;
  private viewerEl: HTMLElement;
  private viewer: BodyViewer | null = null;
  private chart: SizeChart | null = null;
  private datasetId: string | null = null;

  constructor(private slot: string) {
    this.run = h("button", { class: "small", "data-testid": `fit-models-run-${slot}` }, "Fit models in 3D");
    this.run.addEventListener("click", () => void this.start());
    this.out = h("div", { class: "fit-models-out" });
    this.viewerEl = h("div", { class: "viewer reps", "data-testid": `fit-models-viewer-${slot}` });
    this.viewerEl.hidden = true;
    this.bar.el.hidden = true;
    this.el = h("div", { class: "fit-models", "data-testid": `fit-models-${slot}` }, this.run, this.bar.el, this.viewerEl, this.out);
  }

  /** A new chart or dataset: the previous fit models go. */
  set(chart: SizeChart, datasetId: string | null): void {
    this.dispose();
    this.out.replaceChildren();
    this.viewerEl.hidden = this.bar.el.hidden = true;
    this.chart = chart;
    this.datasetId = datasetId;
    this.run.disabled = !datasetId || !chart.id;
    this.run.title = chart.id ? "" : "store the chart first";
  }

  dispose(): void { this.viewer?.dispose(); this.viewer = null; }

  private async start(): Promise<void> {
    const chart = this.chart, datasetId = this.datasetId;
    if (!chart?.id || !datasetId) return;
    this.run.disabled = true;
    this.bar.el.hidden = false;
    this.bar.set(0, "queued");
    try {
      const fm = await api.fitModels(String(chart.id), datasetId, (j) => this.bar.set(j.progress, j.message ?? undefined));
      this.bar.set(1, "done");
      const shown = fm.sizes.filter((s) => s.representative_body_id);
      this.out.replaceChildren(h("div", { class: "table-scroll" }, fitModelsTable(fm, chart)));
      this.viewerEl.hidden = false;
      this.viewer ??= new BodyViewer(this.viewerEl, { girths: false });
      await this.viewer.loadMany(shown.map((s) => ({ url: api.fitModelMeshUrl(fm.id, s.label), label: `${s.label} · ${s.n}` })));
      const state = window.bodyatlas.state;
      state.fitModels = { ...((state.fitModels as object | undefined) ?? {}), [this.slot]: { jobId: fm.id, bodies: shown.length, sizes: Object.fromEntries(fm.sizes.map((s) => [s.label, s.n])) } };
    } catch (e) {
      this.out.replaceChildren(errorBox(e));
    } finally {
      this.run.disabled = false;
    }
  }
}
