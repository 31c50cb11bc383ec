// Size charts page, "How many sizes?": run the coverage-sizes curve on a dataset through the browser and
// read back the plot's points, the progress the bar showed, the table and chart 1's grading table.
// Usage: node tests/e2e/curve.mjs BASE_URL ARTIFACT_DIR DATASET_ID MAX_SIZES DIMS WIDTHS   (prints one JSON line)
// DIMS, WIDTHS: what the user types over the prefilled ones ("chest_girth, waist_girth", "4, 4").
import { launch, watchConsole } from "./browser.mjs";

const [base, artifacts, datasetId, maxSizes, dims, widths] = process.argv.slice(2);
const browser = await launch();
const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
const errors = watchConsole(page);
await page.addInitScript((id) => localStorage.setItem("bodyatlas.dataset", id), datasetId);
await page.goto(`${base}/#/charts`);
await page.waitForFunction(() => window.bodyatlas?.page === "charts" && window.bodyatlas.ready, null, { timeout: 30000 });
await page.waitForFunction(() => document.querySelector("[data-testid=grading-table]") || document.querySelector("[data-testid=grading] [role=alert]"), null, { timeout: 30000 });
const prefilled = await page.evaluate(() => ({ dims: document.querySelector("#curve-dims").value,
  widths: document.querySelector("#curve-widths").value, unit: document.querySelector("#curve-unit").value }));
await page.fill("#curve-max", maxSizes);
await page.fill("#curve-dims", dims);
await page.fill("#curve-widths", widths);
await page.click("#curve-run");
const seen = new Set();
const deadline = Date.now() + 150000;
while (Date.now() < deadline) {
  const s = await page.evaluate(() => ({ done: !!document.querySelector("[data-testid=curve-plot], [data-testid=curve-out] [role=alert]"),
    pct: document.querySelector("[data-testid=size-curve] [role=progressbar]")?.getAttribute("aria-valuenow") }));
  if (s.pct !== null && s.pct !== undefined) seen.add(Number(s.pct));
  if (s.done) break;
  await page.waitForTimeout(100);
}
const r = await page.evaluate(() => ({
  error: document.querySelector("[data-testid=curve-out] [role=alert]")?.textContent ?? null,
  points: [...document.querySelectorAll("[data-testid=curve-point]")].map((c) => ({ k: Number(c.dataset.k), fit: Number(c.dataset.fit), cy: Number(c.getAttribute("cy")) })),
  band: !!document.querySelector("[data-testid=curve-band]"),
  table: [...document.querySelectorAll("[data-testid=curve-table] tbody tr")].map((tr) => [...tr.children].map((td) => td.textContent)),
  grading: [...document.querySelectorAll("[data-testid=grading-table] thead th")].map((th) => th.textContent),
}));
await page.screenshot({ path: `${artifacts}/curve.png`, fullPage: true });
await browser.close();
console.log(JSON.stringify({ ...r, prefilled, progressSeen: [...seen].sort((a, b) => a - b), consoleErrors: errors }));
