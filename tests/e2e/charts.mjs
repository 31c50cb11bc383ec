// Size charts page: two charts side by side, each evaluated on the dataset (fit %, people per size,
// the chest-waist scatter with the size boxes).
// Usage: node tests/e2e/charts.mjs BASE_URL ARTIFACT_DIR DATASET_ID   (prints one JSON line)
import { launch, watchConsole } from "./browser.mjs";

const [base, artifacts, datasetId] = process.argv.slice(2);
const browser = await launch();
const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
const errors = watchConsole(page);
await page.addInitScript((id) => localStorage.setItem("bodyatlas.dataset", id), datasetId);
await page.goto(`${base}/#/charts`);
await page.waitForFunction(() => window.bodyatlas?.page === "charts" && window.bodyatlas.ready, null, { timeout: 30000 });
await page.waitForFunction(() => document.querySelectorAll("[data-testid=fit]").length === 2, null, { timeout: 30000 });
await page.waitForTimeout(500);
const r = await page.evaluate(() => ({
  fits: [...document.querySelectorAll("[data-testid=fit]")].map((e) => e.textContent),
  tables: [...document.querySelectorAll("[data-testid=size-table] caption")].map((e) => e.textContent),
  sizeColumns: [...document.querySelectorAll("[data-testid=size-table]")].map((t) => t.querySelectorAll("thead th").length - 3),
  boxCanvases: document.querySelectorAll("[data-testid^=boxes-] canvas").length,
  // what stands under each size's header, row by row, found by on-screen position (rowspans included)
  cells: [...document.querySelectorAll("[data-testid=size-table]")].map((t) => {
    const heads = [...t.querySelectorAll("thead th")].map((th) => ({ label: th.textContent, left: th.getBoundingClientRect().left }));
    const out = {};
    let dim = null;
    for (const tr of t.querySelectorAll("tbody tr")) {
      dim = tr.querySelector("td.dim")?.textContent ?? dim;
      const which = tr.querySelector("td.muted").textContent;
      for (const td of tr.querySelectorAll("td")) {
        const head = heads.find((x) => Math.abs(x.left - td.getBoundingClientRect().left) < 1);
        if (head && head.label) ((out[dim] ??= {})[which] ??= {})[head.label] = td.textContent;
      }
    }
    return out;
  }),
}));
await page.screenshot({ path: `${artifacts}/charts.png` });
await browser.close();
console.log(JSON.stringify({ ...r, consoleErrors: errors }));
