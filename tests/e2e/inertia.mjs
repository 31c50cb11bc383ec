// Bodies page, Inertia panel: the loading state, then 14 segment rows with their masses; the MJCF link;
// the "centres of mass" toggle draws 15 spheres (14 segments + the body) in the 3D view and removes them.
// Usage: node tests/e2e/inertia.mjs BASE_URL ARTIFACT_DIR DATASET_ID BODY_ID   (prints one JSON line)
import { launch, watchConsole } from "./browser.mjs";

const [base, artifacts, datasetId, bodyId] = process.argv.slice(2);
const browser = await launch();
const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
const errors = watchConsole(page);
await page.addInitScript((id) => {
  localStorage.setItem("bodyatlas.dataset", id);
  // every state the panel goes through (loading -> ready), with its status line
  window.__inertiaStates = [];
  new MutationObserver((records) => {
    for (const r of records) {
      if (r.target.id === "inertia") {
        window.__inertiaStates.push({ state: r.target.dataset.state, status: r.target.querySelector(".status")?.textContent ?? "" });
      }
    }
  }).observe(document, { subtree: true, attributes: true, attributeFilter: ["data-state"] });
}, datasetId);
await page.goto(`${base}/#/bodies?body=${bodyId}`);
await page.waitForFunction((id) => window.bodyatlas?.ready && window.bodyatlas.bodyId === id, bodyId, { timeout: 60000 });
await page.waitForSelector("#inertia[data-state='ready']", { timeout: 90000 });
await page.waitForTimeout(300);

const table = await page.evaluate(() => ({
  states: window.__inertiaStates,
  status: document.querySelector("#inertia .status")?.textContent ?? "",
  rows: [...document.querySelectorAll("#inertia tr[data-segment]")].map((tr) => ({
    segment: tr.dataset.segment, mass: tr.querySelector("[data-mass]")?.textContent ?? "" })),
  bodyMass: document.querySelector("#inertia [data-body-mass]")?.textContent ?? "",
  mjcf: document.querySelector("[data-testid='mjcf-link']")?.getAttribute("href") ?? null,
  markersBefore: document.querySelector("#viewer")?.dataset.comMarkers ?? null,
}));

/** Pixels of the 3D canvas in the segment markers' amber and the body marker's cyan (no skin or girth line is). */
const markerPixels = () => page.evaluate(() => {
  const src = document.querySelector("#viewer canvas");
  const c = document.createElement("canvas");
  c.width = src.width; c.height = src.height;
  const ctx = c.getContext("2d");
  ctx.drawImage(src, 0, 0);
  const d = ctx.getImageData(0, 0, c.width, c.height).data;
  let amber = 0, cyan = 0;
  for (let i = 0; i < d.length; i += 4) {
    const [r, g, b] = [d[i], d[i + 1], d[i + 2]];
    if (r > 200 && g > 120 && g < 200 && b < 70) amber++;
    if (r < 80 && g > 150 && b > 170) cyan++;
  }
  return { amber, cyan };
});

const pixelsOff = await markerPixels();
await page.click("[data-testid='com-toggle']");
await page.waitForFunction(() => window.bodyatlas.state.comMarkers > 0, null, { timeout: 10000 });
await page.waitForTimeout(400);
const markersOn = await page.evaluate(() => ({ attr: document.querySelector("#viewer").dataset.comMarkers,
  state: window.bodyatlas.state.comMarkers }));
const pixelsOn = await markerPixels();
await page.screenshot({ path: `${artifacts}/bodies-inertia.png` });
await page.click("[data-testid='com-toggle']");
await page.waitForFunction(() => window.bodyatlas.state.comMarkers === 0, null, { timeout: 10000 });
await page.waitForTimeout(400);
const pixelsOffAgain = await markerPixels();
const markersOff = await page.evaluate(() => document.querySelector("#viewer").dataset.comMarkers);
// at tablet width the table scrolls in its own box, never the page
await page.setViewportSize({ width: 768, height: 1024 });
await page.waitForTimeout(400);
const tabletOverflowX = await page.evaluate(() => document.documentElement.scrollWidth > window.innerWidth + 1);
await page.screenshot({ path: `${artifacts}/bodies-inertia-tablet.png`, fullPage: true });
await browser.close();
console.log(JSON.stringify({ ...table, markersOn, markersOff, pixelsOff, pixelsOn, pixelsOffAgain, tabletOverflowX,
  consoleErrors: errors }));
