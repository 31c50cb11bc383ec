// Shape enrichment: sliders for measurement deltas on a chosen body; the body updates as
// you move them (debounced calls to POST /bodies/{id}/enrich, each giving a new body).
import { api, NotAvailableError, waitForJob, type Body } from "../api";
import { datasetPicker } from "../components/dataset-picker";
import { loadLandmarks } from "../landmarks";
import { BodyViewer } from "../viewer";
import { debounce, errorBox, fmt, h, notAvailable } from "../ui";
import { ready, type Page } from "./page";

/** The sliders: measurement, range (± mm) and step (mm). */
export const ENRICH_DIMS: [string, number, number][] = [
  ["chest_girth", 150, 5], ["waist_girth", 150, 5], ["hip_girth", 150, 5], ["neck_girth", 50, 2],
  ["stature", 150, 5], ["inseam", 80, 5], ["shoulder_breadth", 50, 2],
];

export const enrichPage: Page = {
  id: "enrich",
  title: "Enrich",
  async render(root, params) {
    const viewerEl = h("div", { class: "viewer tall", id: "viewer", "data-testid": "viewer" });
    const status = h("p", { class: "status", id: "status" });
    const table = h("div", { id: "enrich-table" });
    const bodySelect = h("select", { "aria-label": "body", id: "body-select" });
    const sliders = h("div", { class: "sliders" });
    const panel = h("section", { class: "panel" }, h("h2", {}, "Shape enrichment"),
      h("p", { class: "muted" }, "Move a body along measurement directions: the other measurements change as little as the body model allows."));
    root.append(panel, h("div", { class: "viewer-box" }, viewerEl));
    const viewer = new BodyViewer(viewerEl);
    viewer.landmarks = await loadLandmarks();
    window.bodyatlas.nonBackground = () => viewer.nonBackground();
    let base: Body | null = null;
    let request = 0;
    const deltas: Record<string, number> = {};

    const inputs = ENRICH_DIMS.map(([name, range, step]) => {
      const input = h("input", { type: "range", min: -range, max: range, step, value: 0, "aria-label": `${name} delta`, "data-dim": name });
      const out = h("output", {}, "0.0 cm");
      input.addEventListener("input", () => {
        deltas[name] = Number(input.value);
        out.textContent = `${Number(input.value) > 0 ? "+" : ""}${fmt(Number(input.value) / 10)} cm`;
        enrich();
      });
      sliders.append(h("label", { class: "slider" }, h("span", {}, name.replace(/_/g, " ")), input, out));
      return input;
    });
    const resetBtn = h("button", { class: "small" }, "reset");
    resetBtn.addEventListener("click", () => { inputs.forEach((i) => (i.value = "0")); for (const k in deltas) deltas[k] = 0; if (base) showBase(base); });

    const enrich = debounce(async () => {
      if (!base) return;
      const mine = ++request;
      const nonzero = Object.fromEntries(Object.entries(deltas).filter(([, v]) => v !== 0));
      if (!Object.keys(nonzero).length) { await showBase(base); return; }
      status.textContent = "updating…";
      try {
        const r = (await api.enrich(base.id, nonzero, "mm")) as Record<string, unknown>;
        let body = (r.body ?? r) as Body;
        const job = r.job as { id: string } | undefined;
        if (job?.id) {
          const j = await waitForJob(job.id, () => {}, 250);
          if (j.state !== "SUCCESS") throw new Error(j.error ?? j.state);
          body = await api.getBody(body.id);
        }
        if (mine !== request) return; // a newer slider position is on its way
        await viewer.load(api.viewerMeshUrl(body.id), { bodyId: body.id, measurements: body.measurements, keepCamera: true });
        window.bodyatlas.bodyId = body.id;
        window.bodyatlas.state.enriched = body.id;
        status.textContent = `Enriched body ${body.id.slice(0, 8)}.`;
        compare(base, body);
      } catch (e) {
        if (mine !== request) return;
        status.replaceChildren(e instanceof NotAvailableError ? notAvailable("Shape enrichment", "POST /bodies/{id}/enrich (issue 8) has not landed on this server.") : errorBox(e));
      }
    }, 350);

    function compare(a: Body, b: Body | null): void {
      const names = Object.keys(a.measurements ?? {});
      table.replaceChildren(h("table", { class: "table compact" },
        h("thead", {}, h("tr", {}, h("th", {}, "cm"), h("th", { class: "num" }, "body"), h("th", { class: "num" }, "enriched"), h("th", { class: "num" }, "Δ"))),
        h("tbody", {}, ...names.map((n) => {
          const x = a.measurements![n], y = b?.measurements?.[n];
          return h("tr", {}, h("td", {}, n.replace(/_/g, " ")), h("td", { class: "num" }, fmt(x / 10)), h("td", { class: "num" }, fmt(y !== undefined ? y / 10 : null)),
            h("td", { class: "num" }, y !== undefined ? `${y - x >= 0 ? "+" : ""}${fmt((y - x) / 10)}` : "–"));
        }))));
    }

    async function showBase(b: Body): Promise<void> {
      base = b;
      const r = await viewer.load(api.viewerMeshUrl(b.id), { bodyId: b.id, measurements: b.measurements, keepCamera: window.bodyatlas.vertices > 0 });
      Object.assign(window.bodyatlas, { bodyId: b.id, vertices: r.vertices, loadMs: r.ms });
      compare(b, null);
      status.textContent = `Body ${b.id.slice(0, 8)}: move a slider.`;
    }

    const picker = datasetPicker(async (id) => {
      bodySelect.replaceChildren();
      if (!id) return;
      try {
        const page = await api.datasetBodies(id, 200, 0, "SUCCESS");
        for (const b of page.items) bodySelect.append(h("option", { value: b.id }, `${b.id.slice(0, 8)} ${b.gender ?? ""}`));
        if (!params.get("body") && bodySelect.value) await showBase(await api.getBody(bodySelect.value));
      } catch { /* listing not there: a ?body= link still works */ }
    });
    bodySelect.addEventListener("change", async () => showBase(await api.getBody(bodySelect.value)));
    panel.append(picker.el, h("label", { class: "field" }, "body ", bodySelect), sliders, resetBtn, status, table);
    await picker.loaded;
    const wanted = params.get("body");
    if (wanted) await showBase(await api.getBody(wanted)).catch((e) => status.replaceChildren(errorBox(e)));
    if (!base) {
      status.textContent = "No body to enrich yet: add bodies to a dataset first. Showing the template.";
      const r = await viewer.load("/api/v1/template/mesh.glb").catch(() => null);
      if (r) window.bodyatlas.vertices = r.vertices;
    }
    ready();
    return () => viewer.dispose();
  },
};
