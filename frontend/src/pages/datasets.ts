// Datasets: create one; upload scans (one progress bar per file) or a measurement CSV, or
// synthesise bodies; follow every body's job live; list failures with their reasons.
import { api, FINAL_STATES, NotAvailableError, type Body, type Dataset, type Job } from "../api";
import { BodyViewer } from "../viewer";
import { loadLandmarks } from "../landmarks";
import { errorBox, h, notAvailable, progressBar } from "../ui";
import { currentDataset, ready, type Page } from "./page";

const PAGE_SIZE = 10;

/** Whatever shape the server lists per-file/per-row outcomes in, as a flat list. */
function outcomes(r: unknown): Record<string, unknown>[] {
  if (Array.isArray(r)) return r as Record<string, unknown>[];
  const o = (r ?? {}) as Record<string, unknown>;
  for (const k of ["results", "files", "items", "rows", "bodies", "report"]) if (Array.isArray(o[k])) return o[k] as Record<string, unknown>[];
  return [o];
}
const str = (x: unknown): string | null => (typeof x === "string" && x ? x : null);
const idOf = (o: Record<string, unknown>, k: "job" | "body"): string | null =>
  str(o[`${k}_id`]) ?? str((o[k] as Record<string, unknown> | undefined)?.id);
const reasonOf = (o: Record<string, unknown>): string | null => str(o.error) ?? str(o.reason) ?? str(o.detail);

export const datasetsPage: Page = {
  id: "datasets",
  title: "Datasets",
  async render(root) {
    const timers: number[] = [];
    const list = h("div", { class: "dataset-list" });
    const detail = h("section", { class: "panel wide", id: "dataset-detail" });
    const viewerEl = h("div", { class: "viewer", id: "viewer", "data-testid": "viewer" });
    let viewer: BodyViewer | null = null;
    let offset = 0;
    let selected: string | null = currentDataset.get();

    // ---------------------------------------------------------------- create
    const name = h("input", { type: "text", placeholder: "name, e.g. Spring scans", required: true, "aria-label": "dataset name", id: "ds-name" });
    const kind = h("select", { "aria-label": "dataset kind", id: "ds-kind" },
      h("option", { value: "scans" }, "3D scans"), h("option", { value: "measurements" }, "measurement table (CSV)"),
      h("option", { value: "synthetic" }, "synthetic bodies"));
    const createMsg = h("p", { class: "status" });
    const create = h("form", { class: "create", id: "ds-create" }, name, kind, h("button", { type: "submit" }, "Create"), createMsg);
    create.addEventListener("submit", async (e) => {
      e.preventDefault();
      try {
        const ds = await api.createDataset(name.value.trim() || "untitled", kind.value as Dataset["kind"] & "scans");
        name.value = "";
        createMsg.textContent = `Created ${ds.name}.`;
        window.bodyatlas.state.created = ds.id;
        selected = ds.id;
        currentDataset.set(ds.id);
        offset = 0;
        await refreshList();
        await showDataset(ds.id);
      } catch (err) {
        createMsg.textContent = err instanceof NotAvailableError ? "Creating datasets is not available yet." : String(err);
      }
    });

    root.append(h("section", { class: "panel" }, h("h2", {}, "Datasets"), create, list), detail,
      h("div", { class: "side-viewer" }, h("h3", {}, "Last finished body"), viewerEl));

    // ---------------------------------------------------------------- list
    async function refreshList(): Promise<boolean> {
      try {
        const page = await api.listDatasets(PAGE_SIZE, offset);
        const rows = page.items.map((d) => {
          const counts = d.bodies ? Object.entries(d.bodies).map(([s, n]) => `${n} ${s.toLowerCase()}`).join(", ") : "";
          const del = h("button", { class: "small danger", title: `delete ${d.name}`, "aria-label": `delete ${d.name}` }, "✕");
          del.addEventListener("click", async (ev) => {
            ev.stopPropagation();
            if (!confirm(`Delete dataset ${d.name} and its bodies?`)) return;
            await api.deleteDataset(d.id).catch((e) => alert(String(e)));
            if (selected === d.id) { selected = null; currentDataset.set(null); detail.replaceChildren(); }
            await refreshList();
          });
          const tr = h("tr", { class: d.id === selected ? "selected" : "", "data-id": d.id },
            h("td", {}, d.name), h("td", {}, d.kind), h("td", { class: "muted" }, counts), h("td", {}, del));
          tr.addEventListener("click", () => { selected = d.id; currentDataset.set(d.id); refreshList(); showDataset(d.id); });
          return tr;
        });
        const prev = h("button", { class: "small", disabled: offset === 0 }, "‹ prev");
        const next = h("button", { class: "small", disabled: offset + PAGE_SIZE >= page.total }, "next ›");
        prev.addEventListener("click", () => { offset = Math.max(0, offset - PAGE_SIZE); refreshList(); });
        next.addEventListener("click", () => { offset += PAGE_SIZE; refreshList(); });
        list.replaceChildren(
          page.items.length ? h("table", { class: "table clickable" }, h("thead", {}, h("tr", {}, h("th", {}, "name"), h("th", {}, "kind"), h("th", {}, "bodies"), h("th", {}))), h("tbody", {}, ...rows))
            : h("p", { class: "muted" }, "No dataset yet: create one above."),
          h("div", { class: "pager" }, prev, h("span", { class: "muted" }, ` ${page.total ? offset + 1 : 0}–${Math.min(offset + PAGE_SIZE, page.total)} of ${page.total} `), next));
        return true;
      } catch (e) {
        list.replaceChildren(e instanceof NotAvailableError ? notAvailable("Datasets", "The datasets API (issue 8) has not landed on this server.") : errorBox(e));
        create.querySelectorAll("input,select,button").forEach((x) => ((x as HTMLInputElement).disabled = e instanceof NotAvailableError));
        return false;
      }
    }

    // ---------------------------------------------------------------- one dataset
    const jobsById = new Map<string, Job>();
    const bodiesById = new Map<string, Body>();
    const rejected: { what: string; reason: string }[] = [];
    let jobsTable: HTMLElement, failures: HTMLElement, summary: HTMLElement, overall: ReturnType<typeof progressBar>;
    let shownBody: string | null = null;
    let wasRunning = false;

    async function showDataset(id: string): Promise<void> {
      jobsById.clear(); bodiesById.clear(); rejected.length = 0;
      shownBody = null;
      window.bodyatlas.bodyId = null;
      let ds: Dataset;
      try {
        ds = await api.getDataset(id);
        if (id !== selected) return; // another dataset was picked meanwhile
      } catch (e) {
        detail.replaceChildren(e instanceof NotAvailableError ? notAvailable("Dataset details") : errorBox(e));
        return;
      }
      jobsTable = h("div", { class: "jobs", id: "jobs" });
      failures = h("div", { class: "failures", id: "failures" });
      summary = h("p", { class: "status", id: "ds-summary" });
      overall = progressBar();
      const uploads = h("div", { class: "uploads", id: "uploads" });
      detail.dataset.dataset = ds.id;
      detail.replaceChildren(h("h2", {}, ds.name, h("span", { class: "muted" }, ` · ${ds.kind}`)), inputFor(ds, uploads), uploads,
        h("h3", {}, "Bodies"), summary, overall.el, jobsTable, h("h3", {}, "Failures"), failures);
      await poll(id);
    }

    function inputFor(ds: Dataset, uploads: HTMLElement): HTMLElement {
      if (ds.kind === "synthetic") {
        const n = h("input", { type: "number", min: 1, max: 1000, value: 20, "aria-label": "number of bodies" });
        const seed = h("input", { type: "number", min: 0, value: 0, "aria-label": "seed" });
        const go = h("button", {}, "Synthesise");
        go.addEventListener("click", async () => {
          go.disabled = true;
          try { await api.synthesize(ds.id, Number(n.value), Number(seed.value)); await poll(ds.id); }
          catch (e) { uploads.append(e instanceof NotAvailableError ? notAvailable("Synthesis") : errorBox(e)); }
          finally { go.disabled = false; }
        });
        return h("div", { class: "inputs" }, h("label", { class: "field" }, "bodies ", n), h("label", { class: "field" }, "seed ", seed), go);
      }
      const scans = ds.kind === "scans";
      const file = h("input", {
        type: "file", multiple: scans, id: "file-input", "data-testid": "file-input",
        accept: scans ? ".ply,.obj,.stl,.glb,.off,.zip" : ".csv,text/csv",
      });
      const unit = h("select", { "aria-label": "unit" }, ...(scans ? ["auto", "mm", "cm", "m", "in"] : ["auto", "mm", "cm", "in"]).map((u) => h("option", { value: u }, u)));
      const go = h("button", { id: "upload" }, scans ? "Upload scans" : "Upload CSV");
      go.addEventListener("click", async () => {
        const files = [...(file.files ?? [])];
        if (!files.length) return;
        go.disabled = true;
        // One request per file, two at a time: each file gets its own progress bar and result.
        const queue = [...files];
        const worker = async () => {
          for (let f = queue.shift(); f; f = queue.shift()) await uploadOne(ds, f, unit.value, uploads);
        };
        await Promise.all([worker(), worker()]);
        go.disabled = false;
        file.value = "";
        await poll(ds.id);
      });
      return h("div", { class: "inputs" }, file, h("label", { class: "field" }, "unit ", unit), go,
        h("p", { class: "muted" }, scans ? "PLY, OBJ, STL, GLB or a ZIP of them; any unit, any placement: the fitter normalises." :
          "ANSUR II layout, or the canonical names (stature, chest_girth, …) with a unit."));
    }

    async function uploadOne(ds: Dataset, f: File, unit: string, uploads: HTMLElement): Promise<void> {
      const bar = progressBar();
      const result = h("span", { class: "muted" }, "uploading…");
      const row = h("div", { class: "upload-row", "data-file": f.name }, h("span", { class: "filename" }, f.name), bar.el, result);
      uploads.append(row);
      const form = new FormData();
      form.append(ds.kind === "scans" ? "files" : "file", f, f.name);
      if (unit !== "auto") form.append("unit", unit);
      try {
        const r = ds.kind === "scans" ? await api.uploadScans(ds.id, form, (x) => bar.set(x, `${Math.round(x * 100)}% sent`))
          : await api.uploadMeasurements(ds.id, form, (x) => bar.set(x, `${Math.round(x * 100)}% sent`));
        const outs = outcomes(r);
        const bad = (o: Record<string, unknown>) => !!reasonOf(o) || o.ok === false || o.accepted === false;
        const ok = outs.filter((o) => !bad(o));
        for (const o of outs) if (bad(o))
          rejected.push({ what: `${str(o.filename) ?? f.name}${o.row !== undefined ? ` row ${o.row}` : ""}`, reason: reasonOf(o) ?? "rejected" });
        const skipped = (r as Record<string, unknown>).skipped;
        if (Array.isArray(skipped)) for (const s of skipped as Record<string, unknown>[]) rejected.push({ what: `${f.name} row ${s.row}`, reason: String(s.reason) });
        const uploaded = (window.bodyatlas.state.uploaded ??= []) as string[];
        for (const o of ok) {
          const b = idOf(o, "body");
          if (b) uploaded.push(b);
          const j = idOf(o, "job");
          if (j) jobsById.set(j, { id: j, kind: "", state: "PENDING", progress: 0, message: null, error: null, body_id: idOf(o, "body"), created_at: "" });
        }
        bar.set(1, "sent");
        result.textContent = ds.kind === "scans" ? (ok.length ? "queued for fitting" : "rejected") : `${ok.length} rows queued`;
        result.className = ok.length ? "ok" : "error";
      } catch (e) {
        bar.set(0, "failed");
        result.textContent = e instanceof NotAvailableError ? "uploading is not available yet" : String(e instanceof Error ? e.message : e);
        result.className = "error";
        rejected.push({ what: f.name, reason: result.textContent });
      }
      renderFailures();
    }

    async function poll(id: string): Promise<void> {
      if (id !== selected) return;
      let jobs: Job[] = [];
      let bodies: Body[] = [];
      try { jobs = await api.datasetJobs(id); } catch { jobs = [...jobsById.values()]; }
      try { bodies = (await api.datasetBodies(id, 1000)).items; } catch { /* bodies listing may be missing */ }
      if (id !== selected) return; // the user switched datasets meanwhile
      for (const j of jobs) jobsById.set(j.id, j);
      for (const b of bodies) bodiesById.set(b.id, b);
      // refresh jobs we know of but the listing did not return (e.g. listing missing)
      await Promise.all([...jobsById.values()].filter((j) => !FINAL_STATES.includes(j.state) && !jobs.some((x) => x.id === j.id))
        .map(async (j) => { try { jobsById.set(j.id, await api.getJob(j.id)); } catch { /* gone */ } }));
      renderJobs();
      renderFailures();
      const all = [...jobsById.values()];
      const running = all.some((j) => !FINAL_STATES.includes(j.state));
      if (running) timers.push(window.setTimeout(() => poll(id), 1000));
      else if (wasRunning) refreshList(); // the list's bodies-by-state column catches up
      wasRunning = running;
      await showLastFinished();
    }

    function renderJobs(): void {
      const jobs = [...jobsById.values()].sort((a, b) => (a.created_at ?? "").localeCompare(b.created_at ?? ""));
      const done = jobs.filter((j) => j.state === "SUCCESS").length;
      const failed = jobs.filter((j) => j.state === "FAILURE").length;
      const mean = jobs.length ? jobs.reduce((s, j) => s + (FINAL_STATES.includes(j.state) ? 1 : j.progress), 0) / jobs.length : 0;
      summary.textContent = jobs.length ? `${jobs.length} jobs: ${done} done, ${failed} failed, ${jobs.length - done - failed} running or queued.` : "No body yet: upload or synthesise some.";
      overall.set(mean);
      const rows = jobs.slice(-200).map((j) => {
        const bar = progressBar();
        bar.set(FINAL_STATES.includes(j.state) && j.state === "SUCCESS" ? 1 : j.progress, `${Math.round((j.state === "SUCCESS" ? 1 : j.progress) * 100)}%`);
        const tr = h("tr", { class: `state-${j.state.toLowerCase()}`, "data-job": j.id },
          h("td", { class: "mono" }, (j.body_id ?? j.id).slice(0, 8)), h("td", {}, j.kind.replace(/_/g, " ")),
          h("td", {}, j.state.toLowerCase()), h("td", { class: "bar-cell" }, bar.el), h("td", { class: "muted" }, j.error ?? j.message ?? ""));
        if (j.state === "SUCCESS" && j.body_id) {
          tr.classList.add("clickable");
          tr.addEventListener("click", () => showBody(j.body_id!));
        }
        return tr;
      });
      jobsTable.replaceChildren(jobs.length ? h("table", { class: "table" }, h("thead", {}, h("tr", {}, h("th", {}, "body"), h("th", {}, "task"), h("th", {}, "state"), h("th", {}, "progress"), h("th", {}, "message"))), h("tbody", {}, ...rows)) : "");
    }

    function renderFailures(): void {
      const items = [
        ...rejected.map((r) => h("li", {}, h("strong", {}, r.what), ": ", r.reason)),
        ...[...jobsById.values()].filter((j) => j.state === "FAILURE").map((j) => h("li", {}, h("strong", {}, `body ${(j.body_id ?? j.id).slice(0, 8)}`), ": ", j.error ?? "failed")),
        ...[...bodiesById.values()].filter((b) => b.state === "FAILURE" && ![...jobsById.values()].some((j) => j.body_id === b.id && j.state === "FAILURE"))
          .map((b) => h("li", {}, h("strong", {}, `body ${b.id.slice(0, 8)}`), ": ", b.error ?? "failed")),
      ];
      failures.replaceChildren(items.length ? h("ul", { class: "failure-list" }, ...items) : h("p", { class: "muted" }, "None."));
    }

    async function showLastFinished(): Promise<void> {
      const done = [...jobsById.values()].filter((j) => j.state === "SUCCESS" && j.body_id).sort((a, b) => (a.finished_at ?? "").localeCompare(b.finished_at ?? ""));
      const last = done[done.length - 1]?.body_id;
      if (last && last !== shownBody) await showBody(last);
    }

    async function showBody(id: string): Promise<void> {
      shownBody = id;
      if (!viewer) { viewerEl.replaceChildren(); viewer = new BodyViewer(viewerEl); viewer.landmarks = await loadLandmarks(); }
      window.bodyatlas.nonBackground = () => viewer!.nonBackground();
      try {
        const body = bodiesById.get(id) ?? (await api.getBody(id));
        const r = await viewer.load(api.viewerMeshUrl(id), { bodyId: id, measurements: body.measurements });
        Object.assign(window.bodyatlas, { bodyId: id, vertices: r.vertices, loadMs: r.ms });
      } catch (e) {
        window.bodyatlas.error = String(e);
      }
    }

    viewerEl.append(h("p", { class: "muted placeholder" }, "Bodies show here as their jobs finish; click a finished row to see it."));
    const available = await refreshList();
    if (available) {
      const first = list.querySelector("tr[data-id]") as HTMLElement | null;
      if (!selected || !list.querySelector(`tr[data-id="${selected}"]`)) selected = first?.dataset.id ?? null;
      if (selected) { await refreshList(); await showDataset(selected); }
      else detail.replaceChildren(h("p", { class: "muted" }, "Create a dataset on the left, then upload scans or a measurement CSV into it."));
    }
    ready({ available });
    return () => { timers.forEach(clearTimeout); selected = null; viewer?.dispose(); };
  },
};
