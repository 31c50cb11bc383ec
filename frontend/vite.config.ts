import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
import { defineConfig, type Plugin } from "vite";

const require = createRequire(import.meta.url);

// Swagger UI's and ReDoc's own files, shipped in dist/api-docs/ so /docs and /redoc work without
// internet (FastAPI's defaults load them from a CDN). The API's docs routes point at these paths.
const API_DOCS_ASSETS: Record<string, string> = {
  "api-docs/swagger-ui-bundle.js": "swagger-ui-dist/swagger-ui-bundle.js",
  "api-docs/swagger-ui.css": "swagger-ui-dist/swagger-ui.css",
  "api-docs/favicon-32x32.png": "swagger-ui-dist/favicon-32x32.png",
  "api-docs/redoc.standalone.js": "redoc/bundles/redoc.standalone.js",
};

// ReDoc's sidebar shows Redocly's logo from their CDN (hidden when it fails): an empty inline SVG
// instead, so an offline page asks the internet for nothing.
const REDOC_CDN_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg";
const EMPTY_SVG = "data:image/svg+xml,%3Csvg xmlns='http://www.w3.org/2000/svg'/%3E";

function offline(fileName: string, source: Buffer): Buffer | string {
  if (!fileName.endsWith("redoc.standalone.js")) return source;
  const text = source.toString("utf8");
  if (!text.includes(REDOC_CDN_LOGO)) throw new Error(`redoc bundle: ${REDOC_CDN_LOGO} not found (new version?)`);
  return text.replaceAll(REDOC_CDN_LOGO, EMPTY_SVG);
}

function apiDocsAssets(): Plugin {
  return {
    name: "bodyatlas-api-docs-assets",
    apply: "build",
    generateBundle() {
      for (const [fileName, module] of Object.entries(API_DOCS_ASSETS)) {
        this.emitFile({ type: "asset", fileName, source: offline(fileName, readFileSync(require.resolve(module))) });
      }
    },
  };
}

// The API serves the built files from frontend/dist; in dev, /api is proxied to it.
export default defineConfig({
  build: { outDir: "dist", chunkSizeWarningLimit: 1500 },
  server: { proxy: { "/api": "http://127.0.0.1:8000" } },
  plugins: [apiDocsAssets()],
});
