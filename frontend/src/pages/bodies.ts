// Bodies: one body in 3D with its girth lines and values, GLB download, its segments' inertia
// (table, MJCF download, centres of mass in 3D); the representative bodies of all clusters side by side.
import { api, NotAvailableError, type Analysis, type Body } from "../api";
import { datasetPicker } from "../components/dataset-picker";
import { comMarkers, inertiaPanel } from "../components/inertia-panel";
import { loadLandmarks } from "../landmarks";
import { BodyViewer } from "../viewer";
import { errorBox, h, notAvailable } from "../ui";
import { bodyInfo } from "./explorer";
import { ready, type Page } from "./page";

const PAGE_SIZE = 15;

export const bodiesPage: Page = {
  id: "bodies",
  title: "Bodies",
  async render(root, params) {
    const listEl = h("div", { id: "body-list" });
    const info = h("div", { class: "body-info", id: "body-info" });
    const viewerEl = h("div", { class: "viewer tall", id: "viewer", "data-testid": "viewer" });
    const repsEl = h("div", { class: "viewer reps", id: "reps-viewer", "data-testid": "reps-viewer" });
    const repsStatus = h("p", { class: "status", id: "reps-status" });
    const girthToggle = h("input", { type: "checkbox", checked: true, id: "girths" });
    const comToggle = h("input", { type: "checkbox", id: "com-markers", "data-testid": "com-toggle" });
    const inertia = inertiaPanel();
    const panel = h("section", { class: "panel" }, h("h2", {}, "Bodies"));
    root.append(panel,
      h("div", { class: "stack" },
        h("div", { class: "viewer-box" }, viewerEl),
        inertia.el,
        h("div", { class: "reps-box" }, h("h3", {}, "Representative bodies of the clusters"), repsStatus, repsEl)));
    const landmarks = await loadLandmarks();
    const viewer = new BodyViewer(viewerEl);
    viewer.landmarks = landmarks;
    window.bodyatlas.nonBackground = () => viewer.nonBackground();
    let reps: BodyViewer | null = null;
    let datasetId: string | null = null;
    let offset = 0;
    let current: Body | null = null;
    let meshShown: string | null = null; // the body whose mesh the viewer shows
    const wanted = params.get("body"); // a linked body wins over the list's first

    girthToggle.addEventListener("change", () => { viewer.showGirths = girthToggle.checked; if (current) show(current.id); });
    comToggle.addEventListener("change", showMarkers);

    /** The centres of mass in 3D when asked for and both the mesh and its inertia are there. */
    function showMarkers(): void {
      const i = inertia.current();
      const n = viewer.setMarkers(comToggle.checked && i && i.body_id === meshShown ? comMarkers(i) : []);
      viewerEl.dataset.comMarkers = String(n);
      window.bodyatlas.state.comMarkers = n;
    }

    async function show(id: string): Promise<void> {
      try {
        const b = await api.getBody(id);
        current = b;
        meshShown = null;
        inertia.load(id).then((i) => {
          if (!i) return;
          window.bodyatlas.state.inertia = { bodyId: i.body_id, segments: Object.keys(i.segments).length, massKg: i.mass_kg };
          showMarkers();
        });
        const r = await viewer.load(api.viewerMeshUrl(id), { bodyId: id, measurements: b.measurements });
        meshShown = id;
        showMarkers();
        Object.assign(window.bodyatlas, { bodyId: id, vertices: r.vertices, loadMs: r.ms });
        window.bodyatlas.state.girths = Object.fromEntries(r.girths.map((g) => [g.name, g.perimeter * 1000]));
        info.replaceChildren(bodyInfo(b));
      } catch (e) {
        info.replaceChildren(errorBox(e));
      }
    }

    async function list(): Promise<void> {
      if (!datasetId) { listEl.replaceChildren(); return; }
      try {
        const page = await api.datasetBodies(datasetId, PAGE_SIZE, offset);
        const rows = page.items.map((b) => {
          const tr = h("tr", { class: `clickable state-${b.state.toLowerCase()}`, "data-id": b.id },
            h("td", { class: "mono" }, b.id.slice(0, 8)), h("td", {}, b.gender ?? "–"), h("td", {}, b.source), h("td", {}, b.state.toLowerCase()));
          if (b.state === "SUCCESS") tr.addEventListener("click", () => show(b.id));
          return tr;
        });
        const prev = h("button", { class: "small", disabled: offset === 0 }, "‹ prev");
        const next = h("button", { class: "small", disabled: offset + PAGE_SIZE >= page.total }, "next ›");
        prev.addEventListener("click", () => { offset = Math.max(0, offset - PAGE_SIZE); list(); });
        next.addEventListener("click", () => { offset += PAGE_SIZE; list(); });
        listEl.replaceChildren(h("table", { class: "table compact" }, h("tbody", {}, ...rows)),
          h("div", { class: "pager" }, prev, h("span", { class: "muted" }, ` ${page.total ? offset + 1 : 0}–${Math.min(offset + PAGE_SIZE, page.total)} of ${page.total} `), next));
        if (!current && !wanted) {
          const first = page.items.find((b) => b.state === "SUCCESS");
          if (first) await show(first.id);
        }
      } catch (e) {
        listEl.replaceChildren(e instanceof NotAvailableError ? notAvailable("Listing bodies") : errorBox(e));
      }
    }

    async function representatives(): Promise<void> {
      if (!datasetId) return;
      let analyses: Analysis[];
      try { analyses = (await api.listAnalyses(datasetId)).filter((a) => a.state === "SUCCESS"); }
      catch (e) { repsStatus.replaceChildren(e instanceof NotAvailableError ? notAvailable("Clusters and representative bodies") : errorBox(e)); return; }
      if (!analyses.length) { repsStatus.textContent = "No analysis of this dataset yet: compute one in the explorer."; return; }
      let a = analyses[analyses.length - 1];
      if (!a.clusters?.length) a = await api.getAnalysis(a.id);
      const withRep = (a.clusters ?? []).filter((c) => c.representative_body_id);
      if (!withRep.length) { repsStatus.textContent = "This analysis has no representative bodies."; return; }
      repsStatus.textContent = `${a.method} analysis: ${withRep.length} clusters, each shown by its representative body.`;
      reps ??= new BodyViewer(repsEl, { girths: false });
      await reps.loadMany(withRep.map((c) => ({
        url: api.viewerMeshUrl(c.representative_body_id!),
        label: `${c.gender ? `${c.gender} ` : ""}cluster ${c.label} · ${c.size}`,
      })));
      window.bodyatlas.state.representatives = withRep.length;
    }

    const picker = datasetPicker(async (id) => { datasetId = id; offset = 0; current = null; await Promise.all([list(), representatives()]); });
    panel.append(picker.el, h("label", { class: "field check" }, girthToggle, " girth lines"),
      h("label", { class: "field check", title: "segments' centres of mass (small), the body's (large)" }, comToggle, " centres of mass"),
      listEl, info);
    await picker.loaded;
    if (wanted) await show(wanted);
    else if (!current) {
      // nothing to show yet: the template, so the viewer is never empty
      const r = await viewer.load("/api/v1/template/mesh.glb").catch(() => null);
      if (r) { window.bodyatlas.vertices = r.vertices; info.replaceChildren(h("p", { class: "muted" }, "The template body. Pick a body from the list.")); }
    }
    ready();
    return () => { viewer.dispose(); reps?.dispose(); };
  },
};
