// /docs (Swagger UI) and /redoc render the API's operations with every non-localhost request aborted.
// Usage: node tests/e2e/docs.mjs BASE_URL ARTIFACT_DIR   (prints one JSON line)
import { launch, watchConsole } from "./browser.mjs";
import { mkdirSync } from "node:fs";

const [base, artifacts] = process.argv.slice(2);
mkdirSync(artifacts, { recursive: true });
const browser = await launch();
const result = {};
for (const [name, path, selector] of [
  ["swagger", "/docs", "#swagger-ui .opblock"],
  ["redoc", "/redoc", '[data-section-id^="operation/"]'],
]) {
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  const blocked = [];
  const local = [];
  await page.route("**/*", (route) => {
    const host = new URL(route.request().url()).hostname;
    if (host === "127.0.0.1" || host === "localhost") {
      local.push(new URL(route.request().url()).pathname);
      return route.continue();
    }
    blocked.push(route.request().url());
    return route.abort();
  });
  const errors = watchConsole(page);
  await page.goto(base + path, { waitUntil: "load" });
  let operations = 0;
  try {
    await page.waitForSelector(selector, { timeout: 60000 });
    await page.waitForTimeout(500);
    operations = await page.locator(selector).count();
  } catch (e) {
    errors.push(`no ${selector}: ${e}`);
  }
  const title = await page.title();
  await page.screenshot({ path: `${artifacts}/docs-${name}.png` });
  result[name] = { operations, blocked, local: [...new Set(local)], title, consoleErrors: errors };
  await page.close();
}
await browser.close();
console.log(JSON.stringify(result));
