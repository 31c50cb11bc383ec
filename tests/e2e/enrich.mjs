// Enrich page: move one slider (DIM by DELTA mm); the page asks the server for the enriched body and
// shows it. Prints the enriched body's id and the page's comparison table.
// Usage: node tests/e2e/enrich.mjs BASE_URL ARTIFACT_DIR DATASET_ID BODY_ID DIM DELTA   (prints one JSON line)
import { launch, watchConsole } from "./browser.mjs";

const [base, artifacts, datasetId, bodyId, dim, delta] = process.argv.slice(2);
const browser = await launch();
const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
const errors = watchConsole(page);
await page.addInitScript((id) => localStorage.setItem("bodyatlas.dataset", id), datasetId);
await page.goto(`${base}/#/enrich?body=${bodyId}`);
await page.waitForFunction((id) => window.bodyatlas?.ready && window.bodyatlas.bodyId === id, bodyId, { timeout: 60000 });
// a user's drag ends with the slider at a value and an input event
await page.$eval(`input[data-dim=${dim}]`, (el, v) => { el.value = v; el.dispatchEvent(new Event("input", { bubbles: true })); }, delta);
// done when the enriched body is shown, or when the status shows something else than waiting (an error)
const waited = await page.waitForFunction(() => window.bodyatlas.state.enriched || !/^(Body |updating)/.test(
  document.querySelector("#status").textContent), null, { timeout: 400000 })
  .then(() => null, (e) => String(e).split("\n")[0]);
await page.waitForTimeout(300);
const r = await page.evaluate(() => ({
  enriched: window.bodyatlas.state.enriched ?? null,
  status: document.querySelector("#status").textContent,
  shownOutput: [...document.querySelectorAll(".slider output")].map((o) => o.textContent),
  rows: Object.fromEntries([...document.querySelectorAll("#enrich-table tbody tr")].map((tr) =>
    [tr.children[0].textContent, [...tr.children].slice(1).map((td) => td.textContent)])),
}));
await page.screenshot({ path: `${artifacts}/enrich.png` });
await browser.close();
console.log(JSON.stringify({ ...r, timeout: waited, consoleErrors: errors }));
