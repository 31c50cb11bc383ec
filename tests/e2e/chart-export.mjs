// Size charts page: optimise a chest × waist chart from the dataset, then download its CSV from the page.
// Usage: node tests/e2e/chart-export.mjs BASE_URL ARTIFACT_DIR DATASET_ID   (prints one JSON line)
import { readFileSync } from "node:fs";
import { launch, watchConsole } from "./browser.mjs";

const [base, artifacts, datasetId] = process.argv.slice(2);
const browser = await launch();
const page = await browser.newPage({ viewport: { width: 1280, height: 900 }, acceptDownloads: true });
const errors = watchConsole(page);
await page.addInitScript((id) => localStorage.setItem("bodyatlas.dataset", id), datasetId);
await page.goto(`${base}/#/charts`);
await page.waitForFunction(() => window.bodyatlas?.page === "charts" && window.bodyatlas.ready, null, { timeout: 30000 });
await page.fill("input[aria-label='number of sizes']", "3");
await page.click("text=Optimise chest × waist chart");
await page.waitForFunction(() => /New chart|error|fail/i.test(document.querySelector("#status")?.textContent ?? "")
  || document.querySelector("#status [role=alert]"), null, { timeout: 150000 });
const status = await page.textContent("#status");
await page.waitForFunction(() => document.querySelectorAll("[data-slot=b] [data-testid=size-table] thead th").length === 3 + 3, null, { timeout: 30000 });
// the table as shown: {"dim Min|Max": {size: text}}
const shown = await page.evaluate(() => {
  const t = document.querySelector("[data-slot=b] [data-testid=size-table]");
  const heads = [...t.querySelectorAll("thead th")].map((th) => th.textContent);
  const out = {};
  let dim = null;
  for (const tr of t.querySelectorAll("tbody tr")) {
    dim = tr.querySelector("td.dim")?.textContent ?? dim;
    const cells = [...tr.querySelectorAll("td")].filter((td) => !td.classList.contains("dim") && td.rowSpan === 1);
    const which = cells[0].textContent;
    out[`${dim} ${which}`] = Object.fromEntries(cells.slice(1).map((td, i) => [heads[2 + i], td.textContent]));
  }
  return { heads, rows: out, caption: t.querySelector("caption").textContent };
});
const [download] = await Promise.all([page.waitForEvent("download", { timeout: 30000 }),
  page.click("[data-slot=b] .links a.button")]);
const csv = readFileSync(await download.path(), "utf-8");
await page.screenshot({ path: `${artifacts}/chart-export.png`, fullPage: true });
await browser.close();
console.log(JSON.stringify({ status, shown, csv, filename: download.suggestedFilename(), consoleErrors: errors }));
