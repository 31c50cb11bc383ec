// Manifold explorer: a dataset's map (pan, zoom, thousands of points) coloured by cluster,
// gender or a measurement; hover for id and key measurements; click to see the body in 3D.
import { api, FINAL_STATES, NotAvailableError, waitForJob, type Analysis, type Body, type MapPoint } from "../api";
import { datasetPicker } from "../components/dataset-picker";
import { ScatterMap, type MapDatum } from "../components/scatter-map";
import { loadLandmarks } from "../landmarks";
import { BodyViewer } from "../viewer";
import { errorBox, fmt, h, notAvailable, progressBar } from "../ui";
import { ready, type Page } from "./page";

// The embedding registry's unsupervised methods (backend/bodyatlas/manifold/registry.py).
export const MAP_METHODS = ["sammon", "pca", "ppca", "factor_analysis", "cmds", "metric_mds", "isomap", "landmark_isomap", "lle",
  "laplacian_eigenmaps", "hessian_lle", "ltsa", "kernel_pca", "diffusion_maps", "spe", "tsne", "umap"];
const KEY_MEASUREMENTS = ["stature", "chest_girth", "waist_girth", "hip_girth", "neck_girth"];

export function tooltipFor(p: MapPoint, m: Record<string, number> | null | undefined): string {
  const rows = KEY_MEASUREMENTS.filter((k) => m?.[k] !== undefined).map((k) => `${k.replace("_", " ")}: <b>${fmt(m![k] / 10)}</b> cm`);
  return `<b>${p.body_id.slice(0, 8)}</b>${p.gender ? ` · ${p.gender}` : ""}${p.cluster !== null && p.cluster !== undefined ? ` · cluster ${p.cluster}` : ""}<br>${rows.join("<br>")}`;
}

export const explorerPage: Page = {
  id: "explorer",
  title: "Explorer",
  async render(root) {
    const mapEl = h("div", { class: "map", id: "map", "data-testid": "map" });
    const viewerEl = h("div", { class: "viewer", id: "viewer", "data-testid": "viewer" });
    const info = h("div", { class: "body-info", id: "body-info" });
    viewerEl.append(h("p", { class: "muted placeholder" }, "Click a point on the map to see that body here in 3D."));
    const status = h("p", { class: "status", id: "status" });
    const method = h("select", { "aria-label": "map method", id: "method" }, ...MAP_METHODS.map((m) => h("option", { value: m }, m)));
    const clusters = h("input", { type: "number", min: 1, max: 30, value: 6, "aria-label": "clusters", id: "clusters" });
    const byGender = h("input", { type: "checkbox", checked: true, id: "by-gender" });
    const run = h("button", { id: "run-analysis" }, "Compute map");
    const colour = h("select", { "aria-label": "colour by", id: "colour-by" }, h("option", { value: "cluster" }, "cluster"), h("option", { value: "gender" }, "gender"));
    const reset = h("button", { class: "small" }, "reset zoom");
    const bar = progressBar();
    const controls = h("section", { class: "panel" }, h("h2", {}, "Manifold explorer"));
    root.append(controls, h("div", { class: "map-wrap" }, mapEl), h("div", { class: "side-viewer" }, viewerEl, info));

    const map = new ScatterMap(mapEl, { onClick: (d) => showBody(d.id) });
    // tests click points by body id: the point's position in page pixels
    window.bodyatlas.pointPixel = (id: string) => {
      const p = map.pixelOf(id);
      const r = mapEl.getBoundingClientRect();
      return p ? [r.left + p[0], r.top + p[1]] : null;
    };
    let viewer: BodyViewer | null = null;
    let points: MapPoint[] = [];
    let bodies = new Map<string, Body>();
    let analyses: Analysis[] = [];
    let datasetId: string | null = null;
    let alive = true;

    const picker = datasetPicker(async (id) => { datasetId = id; await loadDataset(); });
    controls.append(picker.el,
      h("fieldset", {}, h("legend", {}, "Map"), h("label", { class: "field" }, "method ", method),
        h("label", { class: "field" }, "clusters ", clusters), h("label", { class: "field check" }, byGender, " cluster each gender"), run, bar.el),
      h("fieldset", {}, h("legend", {}, "Colour"), h("label", { class: "field" }, "by ", colour), reset),
      status, h("p", { class: "muted" }, "Drag to pan, scroll to zoom, hover for measurements."));
    reset.addEventListener("click", () => map.resetZoom());
    colour.addEventListener("change", () => draw());
    method.addEventListener("change", () => {
      const a = analyses.find((x) => x.method === method.value && x.state === "SUCCESS");
      if (a) showAnalysis(a);
      else status.textContent = `No ${method.value} map of this dataset yet: compute it.`;
    });
    run.addEventListener("click", () => compute());

    async function loadDataset(): Promise<void> {
      points = [];
      draw();
      if (!datasetId) { status.textContent = "Pick or create a dataset first."; return; }
      try {
        const list = await api.allDatasetBodies(datasetId);
        bodies = new Map(list.map((b) => [b.id, b]));
        const names = new Set(list.flatMap((b) => Object.keys(b.measurements ?? {})));
        colour.replaceChildren(h("option", { value: "cluster" }, "cluster"), h("option", { value: "gender" }, "gender"),
          ...[...names].sort().map((n) => h("option", { value: n }, n.replace(/_/g, " "))));
      } catch { bodies = new Map(); }
      try {
        analyses = await api.listAnalyses(datasetId);
      } catch (e) {
        if (e instanceof NotAvailableError) {
          mapEl.replaceChildren(notAvailable("The manifold map", "The analyses API (issue 8) has not landed on this server."));
          run.disabled = true;
          ready({ available: false });
          return;
        }
        analyses = [];
      }
      const done = analyses.filter((a) => a.state === "SUCCESS");
      const pending = analyses.find((a) => !FINAL_STATES.includes(a.state));
      if (done.length) await showAnalysis(done[done.length - 1]);
      else if (pending) await follow(pending.id, (pending.job_id as string) ?? pending.job?.id ?? null);
      else status.textContent = "No map of this dataset yet: compute one.";
    }

    async function compute(): Promise<void> {
      if (!datasetId) return;
      run.disabled = true;
      try {
        const a = await api.createAnalysis(datasetId, { method: method.value, clusters: Number(clusters.value), by_gender: byGender.checked });
        await follow(a.id, (a.job_id as string | null) ?? a.job?.id ?? null);
      } catch (e) {
        status.replaceChildren(e instanceof NotAvailableError ? notAvailable("Computing maps") : errorBox(e));
      } finally { run.disabled = false; }
    }

    async function follow(analysisId: string, jobId: string | null): Promise<void> {
      if (jobId) {
        const job = await waitForJob(jobId, (j) => { bar.set(j.progress); status.textContent = `${j.state.toLowerCase()} ${j.message ?? ""}`; });
        if (job.state !== "SUCCESS") { status.replaceChildren(errorBox(job.error ?? job.state)); return; }
      }
      let a = await api.getAnalysis(analysisId);
      while (alive && !FINAL_STATES.includes(a.state)) { await new Promise((r) => setTimeout(r, 700)); a = await api.getAnalysis(analysisId); }
      if (a.state !== "SUCCESS") { status.replaceChildren(errorBox(a.error ?? a.state)); return; }
      analyses = [...analyses.filter((x) => x.id !== a.id), a];
      await showAnalysis(a);
    }

    async function showAnalysis(a: Analysis): Promise<void> {
      if (!a.points?.length) a = await api.getAnalysis(a.id);
      method.value = a.method;
      points = a.points ?? [];
      const sizes = (a.clusters ?? []).map((c) => `${c.label}: ${c.size}`).join(", ");
      status.textContent = `${a.method} map of ${points.length} bodies${sizes ? `; clusters ${sizes}` : ""}.`;
      draw();
      ready({ available: true, points: points.length, analysisId: a.id, bodyIds: points.map((p) => p.body_id).slice(0, 50) });
    }

    function draw(): void {
      const by = colour.value;
      const data: MapDatum[] = points.map((p) => {
        const m = p.measurements ?? bodies.get(p.body_id)?.measurements ?? null;
        const c = by === "cluster" ? (p.cluster === null || p.cluster === undefined ? null : `cluster ${p.cluster}`)
          : by === "gender" ? (p.gender ?? bodies.get(p.body_id)?.gender ?? null) : (m?.[by] ?? null);
        return { id: p.body_id, x: p.x, y: p.y, colour: c, tooltip: tooltipFor(p, m) };
      });
      map.setData(data, by === "cluster" ? "cluster" : by === "gender" ? "gender" : by.replace(/_/g, " "));
    }

    async function showBody(id: string): Promise<void> {
      map.select(id);
      if (!viewer) {
        viewerEl.replaceChildren();
        viewer = new BodyViewer(viewerEl);
        viewer.landmarks = await loadLandmarks();
        window.bodyatlas.nonBackground = () => viewer!.nonBackground();
      }
      try {
        const body = bodies.get(id) ?? (await api.getBody(id));
        const r = await viewer.load(api.viewerMeshUrl(id), { bodyId: id, measurements: body.measurements });
        Object.assign(window.bodyatlas, { bodyId: id, vertices: r.vertices, loadMs: r.ms });
        info.replaceChildren(bodyInfo(body));
      } catch (e) {
        info.replaceChildren(errorBox(e));
      }
    }

    await picker.loaded;
    if (!window.bodyatlas.ready) ready({ available: !!datasetId, points: points.length });
    return () => { alive = false; map.dispose(); viewer?.dispose(); };
  },
};

/** A body's identity and measurements as a small table, with the mesh downloads. */
export function bodyInfo(b: Body): HTMLElement {
  const m = b.measurements ?? {};
  return h("div", {},
    h("p", {}, h("b", { class: "mono" }, b.id.slice(0, 8)), ` · ${b.gender ?? "gender unknown"} · ${b.source}`),
    h("table", { class: "table compact" }, h("tbody", {}, ...Object.entries(m).map(([k, v]) => h("tr", {}, h("td", {}, k.replace(/_/g, " ")), h("td", { class: "num" }, `${fmt(v / 10)} cm`))))),
    h("p", { class: "links" }, "Download ", h("a", { href: api.meshUrl(b.id, "glb"), download: `${b.id}.glb` }, "GLB"), " · ",
      h("a", { href: api.meshUrl(b.id, "ply"), download: `${b.id}.ply` }, "PLY"), " · ",
      h("a", { href: api.meshUrl(b.id, "obj"), download: `${b.id}.obj` }, "OBJ"), " · ",
      h("a", { href: `#/enrich?body=${b.id}` }, "enrich →")));
}
