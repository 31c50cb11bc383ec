// Size charts page: the coverage-sizes curve's plot, then chart 2's (brand-b) fit models: the job queued from
// the button, each size's body side by side in 3D (its GLB answered 200 with an ETag), the people counts shown,
// and the XLSX download (with the Grading worksheet once the chart is evaluated on the dataset).
// Usage: node tests/e2e/fit-models.mjs BASE_URL ARTIFACT_DIR DATASET_ID MAX_SIZES   (prints one JSON line)
import { launch, nonBackgroundFraction, watchConsole } from "./browser.mjs";

const [base, artifacts, datasetId, maxSizes] = process.argv.slice(2);
const browser = await launch();
const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
const errors = watchConsole(page);
const glbs = [];
page.on("response", (r) => {
  if (/\/fit-models\/[^/]+\/sizes\/[^/]+\/mesh\.glb/.test(r.url())) {
    glbs.push({ url: new URL(r.url()).pathname, status: r.status(), etag: r.headers()["etag"] ?? null, type: r.headers()["content-type"] ?? null });
  }
});
await page.addInitScript((id) => localStorage.setItem("bodyatlas.dataset", id), datasetId);
await page.goto(`${base}/#/charts`);
await page.waitForFunction(() => window.bodyatlas?.page === "charts" && window.bodyatlas.ready, null, { timeout: 30000 });
await page.waitForFunction(() => document.querySelectorAll("[data-testid=fit]").length === 2, null, { timeout: 60000 });

// the curve: chart 1's dims prefilled, K = 1 .. maxSizes
await page.fill("#curve-max", maxSizes);
await page.fill("#curve-dims", "chest_girth, waist_girth");
await page.fill("#curve-widths", "4, 4");
await page.click("#curve-run");
await page.waitForFunction(() => document.querySelector("[data-testid=curve-plot], [data-testid=curve-out] [role=alert]"), null, { timeout: 150000 });
const curve = await page.evaluate(() => ({
  error: document.querySelector("[data-testid=curve-out] [role=alert]")?.textContent ?? null,
  points: [...document.querySelectorAll("[data-testid=curve-point]")].map((c) => ({ k: Number(c.dataset.k), fit: Number(c.dataset.fit) })),
}));

// the fit models of chart 2
const chart = await page.evaluate(() => document.querySelector("#chart-1").selectedOptions[0]?.textContent);
await page.click("[data-testid=fit-models-run-b]");
await page.waitForFunction(() => window.bodyatlas.state.fitModels?.b || document.querySelector("[data-testid=fit-models-b] [role=alert]"), null, { timeout: 180000 });
await page.waitForTimeout(800);
const shown = await page.evaluate(() => ({
  error: document.querySelector("[data-testid=fit-models-b] [role=alert]")?.textContent ?? null,
  state: window.bodyatlas.state.fitModels?.b ?? null,
  labels: [...document.querySelectorAll("[data-testid=fit-models-viewer-b] .body-label")].map((e) => e.textContent),
  rows: [...document.querySelectorAll("[data-testid=fit-models-b] [data-testid=fit-models-table] tbody tr")].map((tr) => ({
    size: tr.dataset.size, n: Number(tr.querySelector("[data-testid=fit-model-n]").textContent),
    cells: [...tr.children].slice(2).map((td) => td.textContent) })),
  canvases: document.querySelectorAll("[data-testid=fit-models-viewer-b] canvas").length,
  xlsx: document.querySelector("[data-testid=xlsx-b]")?.getAttribute("href") ?? null,
}));
const nonBackground = shown.canvases ? await nonBackgroundFraction(page, "[data-testid=fit-models-viewer-b] canvas") : 0;
// the XLSX download the button links to, fetched as the browser would
const xlsx = shown.xlsx ? await page.evaluate(async (href) => {
  const r = await fetch(href);
  const bytes = new Uint8Array(await r.arrayBuffer());
  return { status: r.status, type: r.headers.get("content-type"), zip: bytes[0] === 0x50 && bytes[1] === 0x4b, size: bytes.length,
    sheets: (new TextDecoder("latin1").decode(bytes).match(/xl\/worksheets\/sheet\d+\.xml/g) ?? []).filter((v, i, a) => a.indexOf(v) === i).length };
}, shown.xlsx) : null;
await page.locator("[data-testid=fit-models-b]").scrollIntoViewIfNeeded();
await page.screenshot({ path: `${artifacts}/fit-models.png`, fullPage: true });
await browser.close();
console.log(JSON.stringify({ chart, curve, ...shown, nonBackground, glbs, xlsxDownload: xlsx, consoleErrors: errors }));
