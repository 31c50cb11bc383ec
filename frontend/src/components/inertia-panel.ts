// A body's inertial model: the 14 segments' masses, shares of the body mass and centres of mass,
// the MJCF download, and the centres of mass as markers for the 3D view.
import { api, NotAvailableError, type Inertia } from "../api";
import { errorBox, fmt, h, notAvailable } from "../ui";
import type { Marker } from "../viewer";

// amber and cyan: no skin shade or girth line has these colours
export const SEGMENT_COM_COLOUR = 0xffb000;
export const BODY_COM_COLOUR = 0x00c8e0;

/** Body frame (mm, Z up) -> glTF (m, Y up): (x, y, z) -> (x, z, -y) / 1000, as the server writes GLB. */
export function toGltf([x, y, z]: [number, number, number]): [number, number, number] {
  return [x / 1000, z / 1000, -y / 1000];
}

/** The segments' centres of mass (small spheres) and the body's (a larger one), in the GLB's frame. */
export function comMarkers(inertia: Inertia): Marker[] {
  return [
    ...Object.entries(inertia.segments).map(([name, s]) => ({ name: `com:${name}`, position: toGltf(s.com_mm), radius: 0.012, color: SEGMENT_COM_COLOUR })),
    { name: "com:body", position: toGltf(inertia.com_mm), radius: 0.026, color: BODY_COM_COLOUR },
  ];
}

const label = (segment: string) => segment.replace(/_l$/, " (left)").replace(/_r$/, " (right)").replace(/_/g, " ");
const cm = (p: [number, number, number]) => p.map((v) => fmt(Math.abs(v) < 0.5 ? 0 : v / 10)).join(", "); // no "-0.0"

export interface InertiaPanel {
  el: HTMLElement;
  /** Fetch and show the body's inertia; resolves with it (null on failure or when superseded). */
  load: (bodyId: string) => Promise<Inertia | null>;
  current: () => Inertia | null;
}

export function inertiaPanel(): InertiaPanel {
  const status = h("p", { class: "status", "data-testid": "inertia-status" });
  const content = h("div", {});
  const el = h("section", { class: "inertia-box", id: "inertia", "data-testid": "inertia-panel" },
    h("h3", {}, "Inertia"), status, content);
  let shown: Inertia | null = null;
  let wanted: string | null = null;
  let pending: Promise<Inertia | null> | null = null;
  status.textContent = "Pick a body to see its segments' masses and centres of mass.";

  function load(bodyId: string): Promise<Inertia | null> {
    if (wanted === bodyId && pending) return pending; // shown or on its way already
    wanted = bodyId;
    pending = fetchAndShow(bodyId);
    return pending;
  }

  async function fetchAndShow(bodyId: string): Promise<Inertia | null> {
    shown = null;
    el.dataset.state = "loading";
    content.replaceChildren();
    status.textContent = "Computing segment masses and inertia tensors… (1–2 s the first time for a body)";
    const t0 = performance.now();
    try {
      const inertia = await api.inertia(bodyId);
      if (wanted !== bodyId) return null; // another body was picked meanwhile
      shown = inertia;
      render(inertia, performance.now() - t0);
      el.dataset.state = "ready";
      return inertia;
    } catch (e) {
      if (wanted !== bodyId) return null;
      pending = null; // asking again may work (the body's mesh may be on its way)
      el.dataset.state = "error";
      status.textContent = "";
      content.replaceChildren(e instanceof NotAvailableError ? notAvailable("Segment inertia") : errorBox(e));
      return null;
    }
  }

  function render(inertia: Inertia, ms: number): void {
    status.textContent = `${Object.keys(inertia.segments).length} segments · ${inertia.density.source} · ${Math.round(ms)} ms`;
    const rows = Object.entries(inertia.segments).map(([name, s]) =>
      h("tr", { "data-segment": name },
        h("td", {}, label(name)),
        h("td", { class: "num", "data-mass": "" }, s.mass_kg.toFixed(2)),
        h("td", { class: "num" }, (100 * s.mass_fraction).toFixed(1)),
        h("td", { class: "num mono" }, cm(s.com_mm))));
    const total = h("tr", { class: "total", "data-body": "" },
      h("th", {}, "Body"),
      h("th", { class: "num", "data-body-mass": "" }, inertia.mass_kg.toFixed(2)),
      h("th", { class: "num" }, "100.0"),
      h("th", { class: "num mono" }, cm(inertia.com_mm)));
    content.replaceChildren(
      h("div", { class: "table-scroll" },
        h("table", { class: "table compact", "data-testid": "inertia-table" },
          h("thead", {}, h("tr", {}, h("th", {}, "Segment"), h("th", { class: "num" }, "Mass (kg)"),
            h("th", { class: "num" }, "% of body"), h("th", { class: "num", title: "body frame: x to the body's left, y to the back, z up" }, "COM x, y, z (cm)"))),
          h("tbody", {}, ...rows),
          h("tfoot", {}, total))),
      h("p", { class: "links" }, "Download ",
        h("a", { href: api.inertiaMjcfUrl(inertia.body_id), download: `${inertia.body_id}.mjcf.xml`, "data-testid": "mjcf-link" }, "MuJoCo model (MJCF)"),
        " · ", h("a", { href: `${api.meshUrl(inertia.body_id)}?inertia=true`, download: `${inertia.body_id}.inertia.glb` }, "GLB with inertia"),
        h("span", { class: "muted" }, ` · volume ${fmt(inertia.volume_l, 1)} l`)));
  }

  return { el, load, current: () => shown };
}
