// Typed client of the BodyAtlas REST API (/api/v1). Lengths are millimetres unless a `unit` says otherwise.
import type { components } from "./api/types";

export const API = "/api/v1";

/** The server has no such route (yet): pages show a "not available yet" state instead of breaking. */
export class NotAvailableError extends Error {
  constructor(readonly path: string) {
    super(`${path} is not available on this server yet`);
    this.name = "NotAvailableError";
  }
}

export class ApiError extends Error {
  constructor(readonly status: number, message: string) {
    super(message);
    this.name = "ApiError";
  }
}

// ------------------------------------------------------------------ types
// The API's own models come from its OpenAPI document: api/types.ts is generated (`make api-types`,
// openapi-typescript) and a test checks it against the running app's /openapi.json.
type Schemas = components["schemas"];

export type JobState = "PENDING" | "STARTED" | "PROGRESS" | "SUCCESS" | "FAILURE" | "REVOKED" | string;
export const FINAL_STATES = ["SUCCESS", "FAILURE", "REVOKED", "CANCELLED"];

export type Job = Schemas["JobOut"];

export type DatasetKind = "scans" | "measurements" | "synthetic";

export type Dataset = Schemas["DatasetOut"];

export interface Page<T> {
  items: T[];
  total: number;
  limit: number;
  offset: number;
}

/** A girth's tape on the body, as the server measures it (template frame: mm, Z up, the face towards -Y). */
export type TapeLoop = Schemas["TapeLoop"];
export type MeasurementLoops = Schemas["MeasurementLoopsOut"];

export type Body = Schemas["BodyOut"];

/** One body segment's inertial data (GET /bodies/{id}/inertia, unit mm: lengths in mm, body frame Z up); the
 * length keys are named by the unit (`com_mm`), which the schema cannot spell. */
export type SegmentInertia = Schemas["SegmentInertiaOut"] & { com_mm: [number, number, number] };

/** A body's inertial model: 14 segments, whole-body mass, COM (mm, body frame: Z up, X left, face -Y). */
export type Inertia = Schemas["InertiaOut"] & {
  com_mm: [number, number, number];
  segments: Record<string, SegmentInertia>;
};

export type QueuedBody = Schemas["QueuedBody"];

/** One uploaded file's (or CSV row's) outcome. */
export interface UploadResult {
  filename?: string;
  row?: number;
  ok?: boolean;
  body_id?: string | null;
  job_id?: string | null;
  error?: string | null;
  reason?: string | null;
  [k: string]: unknown;
}

export interface MapPoint {
  body_id: string;
  x: number;
  y: number;
  cluster: number | string | null;
  gender: string | null;
  measurements?: Record<string, number> | null;
}

export interface ClusterSummary {
  label: number | string;
  size: number;
  gender?: string | null;
  representative_body_id?: string | null;
}

export interface Analysis {
  id: string;
  dataset_id: string;
  method: string;
  state: string;
  params?: Record<string, unknown>;
  job?: Job | null;
  job_id?: string | null;
  points: MapPoint[];
  clusters: ClusterSummary[];
  error?: string | null;
  [k: string]: unknown;
}

export interface SizeRange {
  label: string;
  ranges: Record<string, [number, number] | number>;
  representative?: string | null;
}

export interface SizeChart {
  id?: string;
  builtin?: boolean;
  name: string;
  unit: string;
  dims: string[];
  allowance: Record<string, number>;
  sizes: SizeRange[];
  description?: string;
  [k: string]: unknown;
}

export interface ChartEvaluation {
  chart: string;
  rule: string;
  n: number;
  fit: number;
  outliers: number;
  per_size: Record<string, number>;
  per_size_fraction?: Record<string, number>;
  by_gender?: Record<string, { n: number; fit: number }>;
  /** the population's points in the chart's unit, when the server sends them */
  population?: Record<string, number[]>;
  [k: string]: unknown;
}

/** One row of the coverage-sizes curve: K sizes placed on the training people, fit counted on the held-out ones. */
export interface CurveRow {
  n_sizes: number;
  train_fit: number;
  fit: number;
  interval: [number, number];
  gain: number;
  upper_bound: number | null;
  gap_points: number | null;
  lower_mm: number[][];
}

export interface CurveResult { dims: string[]; width: number[]; unit: string; n: number; holdout: number; rows: CurveRow[] }

/** A chart's grading table on a dataset (mm): people per size, and each measurement's mean, SD and grade per size. */
export interface GradingTable {
  sizes: string[];
  n: Record<string, number>;
  unit: "mm";
  n_bodies: number;
  measurements: Record<string, { mean: (number | null)[]; sd: (number | null)[]; grade: (number | null)[] }>;
}

/** One size's fit model: its people, the vertex-mean body (measured, mm) and the medoid. */
export interface FitModelSize {
  label: string;
  ranges: Record<string, [number, number]>;
  n: number;
  body_ids?: string[];
  representative_body_id?: string;
  medoid_body_id?: string;
  measurements?: Record<string, number>;
  medoid_measurements?: Record<string, number>;
  members_mean?: Record<string, number>;
  inside?: Record<string, boolean>;
  glb?: string;
}

export interface FitModels {
  id: string;
  state: string;
  error: string | null;
  chart_id: string;
  dataset_id: string;
  unit: string;
  dims: string[];
  n_bodies: number;
  n_fitted: number;
  sizes: FitModelSize[];
}

export interface Recommendation {
  chart: string;
  fits: boolean;
  size: string | null;
  nearest: string;
  unit: string;
  dims: Record<string, { value: number; lower: number; max: number; below: number; above: number; margin: number; out_by: number }>;
  also_fits: string[];
}

// ------------------------------------------------------------------ transport
async function failure(r: Response, path: string): Promise<Error> {
  const text = await r.text();
  let detail: unknown = text;
  try {
    detail = JSON.parse(text).detail ?? text;
  } catch {
    /* not JSON */
  }
  // FastAPI answers an unknown route with a bare {"detail": "Not Found"} (404) or "Method Not Allowed" (405).
  if ((r.status === 404 && detail === "Not Found") || r.status === 405) return new NotAvailableError(path);
  const message = typeof detail === "string" ? detail : JSON.stringify(detail);
  return new ApiError(r.status, `${r.status}: ${message.slice(0, 300)}`);
}

// An API key (when the server requires one for writes or reads), kept in this browser only.
const KEY = "bodyatlas.apiKey";
export const apiKey = {
  get: (): string | null => localStorage.getItem(KEY),
  set: (k: string | null) => (k ? localStorage.setItem(KEY, k) : localStorage.removeItem(KEY)),
};
function authHeaders(): Record<string, string> {
  const k = apiKey.get();
  return k ? { "X-API-Key": k } : {};
}

export async function request<T>(method: string, path: string, body?: unknown): Promise<T> {
  const init: RequestInit = { method, headers: authHeaders() };
  if (body instanceof FormData) init.body = body;
  else if (body !== undefined) {
    init.body = JSON.stringify(body);
    init.headers = { ...authHeaders(), "Content-Type": "application/json" };
  }
  const r = await fetch(API + path, init);
  if (!r.ok) throw await failure(r, path);
  if (r.status === 204) return undefined as T;
  const type = r.headers.get("content-type") ?? "";
  return (type.includes("json") ? await r.json() : await r.text()) as T;
}

export const getJSON = <T>(path: string) => request<T>("GET", path);
export const postJSON = <T>(path: string, body?: unknown) => request<T>("POST", path, body ?? {});

/** Query string from defined values. */
function qs(params: Record<string, string | number | boolean | undefined | null>): string {
  const p = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) if (v !== undefined && v !== null && v !== "") p.set(k, String(v));
  const s = p.toString();
  return s ? `?${s}` : "";
}

/** Accept a bare list or a {items,...} page. */
function items<T>(x: T[] | Page<T> | { items?: T[] }): T[] {
  return Array.isArray(x) ? x : (x.items ?? []);
}

/**
 * Multipart upload through XMLHttpRequest so the browser reports upload progress
 * (fetch has no upload progress). Resolves with the parsed JSON answer.
 */
export async function uploadWithProgress<T>(path: string, form: FormData, onProgress: (fraction: number) => void): Promise<T> {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", API + path);
    for (const [k, v] of Object.entries(authHeaders())) xhr.setRequestHeader(k, v);
    xhr.responseType = "text";
    xhr.upload.onprogress = (e) => { if (e.lengthComputable) onProgress(e.loaded / e.total); };
    xhr.onload = async () => {
      const r = new Response(xhr.responseText, { status: xhr.status, headers: { "content-type": xhr.getResponseHeader("content-type") ?? "" } });
      if (xhr.status >= 200 && xhr.status < 300) {
        onProgress(1);
        try { resolve(JSON.parse(xhr.responseText) as T); } catch { resolve(xhr.responseText as T); }
      } else reject(await failure(r, path));
    };
    xhr.onerror = () => reject(new Error(`network error while uploading to ${path}`));
    xhr.send(form);
  });
}

// ------------------------------------------------------------------ normalisers
/** An analysis as the pages use it: points/clusters at the top, the method named. */
export function normaliseAnalysis(raw: Record<string, unknown>): Analysis {
  const result = (raw.result ?? {}) as Record<string, unknown>;
  const params = (raw.params ?? {}) as Record<string, unknown>;
  return {
    ...(raw as unknown as Analysis),
    method: String(raw.method ?? params.method ?? "map"),
    points: (raw.points ?? result.points ?? []) as MapPoint[],
    clusters: (raw.clusters ?? result.clusters ?? []) as ClusterSummary[],
  };
}

/** A stored chart ({id, name, builtin, chart: {...}}) or a bare chart JSON, as one SizeChart. */
export function normaliseChart(raw: Record<string, unknown>): SizeChart {
  const inner = (raw.chart ?? raw) as SizeChart;
  return { ...inner, id: String(raw.id ?? inner.id ?? inner.name), builtin: raw.builtin as boolean | undefined, name: String(inner.name ?? raw.name) };
}

// ------------------------------------------------------------------ endpoints
export const api = {
  health: () => getJSON<{ status: string; version: string; embedded: boolean; write_requires_key?: boolean; read_requires_key?: boolean }>("/health"),
  // datasets
  listDatasets: (limit = 50, offset = 0) => getJSON<Page<Dataset>>(`/datasets${qs({ limit, offset })}`),
  createDataset: (name: string, kind: DatasetKind) => postJSON<Dataset>("/datasets", { name, kind }),
  getDataset: (id: string) => getJSON<Dataset>(`/datasets/${id}`),
  deleteDataset: (id: string) => request<void>("DELETE", `/datasets/${id}`),
  datasetBodies: (id: string, limit = 100, offset = 0, state?: string) =>
    getJSON<Page<Body>>(`/datasets/${id}/bodies${qs({ limit: Math.min(limit, 1000), offset, state })}`),
  /** Every body of a dataset (pages of 1,000). */
  allDatasetBodies: async (id: string, state?: string): Promise<Body[]> => {
    const out: Body[] = [];
    for (let offset = 0; ; offset += 1000) {
      const page = await api.datasetBodies(id, 1000, offset, state);
      out.push(...page.items);
      if (!page.items.length || out.length >= page.total) return out;
    }
  },
  /** The dataset's jobs, newest first (the latest 1,000). */
  datasetJobs: async (id: string): Promise<Job[]> => items(await getJSON<Page<Job>>(`/datasets/${id}/jobs${qs({ limit: 1000 })}`)),
  uploadScans: (id: string, form: FormData, onProgress: (f: number) => void) =>
    uploadWithProgress<{ results?: UploadResult[]; items?: UploadResult[]; files?: UploadResult[] } | UploadResult[]>(`/datasets/${id}/scans`, form, onProgress),
  uploadMeasurements: (id: string, form: FormData, onProgress: (f: number) => void) =>
    uploadWithProgress<Record<string, unknown>>(`/datasets/${id}/measurements`, form, onProgress),
  synthesize: (id: string, n: number, seed: number) => postJSON<Record<string, unknown>>(`/datasets/${id}/synthetic`, { n, seed }),

  // jobs
  getJob: (id: string) => getJSON<Job>(`/jobs/${id}`),
  cancelJob: (id: string) => postJSON<Job>(`/jobs/${id}/cancel`),

  // bodies
  getBody: (id: string) => getJSON<Body>(`/bodies/${id}`),
  meshUrl: (id: string, fmt: "glb" | "ply" | "obj" = "glb") => `${API}/bodies/${id}/mesh.${fmt}`,
  measurementLoops: (id: string) => getJSON<MeasurementLoops>(`/bodies/${id}/measurement-loops`),
  /** The GLB the viewer shows: the body frame (`preset=native`), where the inertia markers (body-frame
   * centres of mass) belong; the viewer stands each body on the floor itself. Downloads use meshUrl. */
  viewerMeshUrl: (id: string) => `${API}/bodies/${id}/mesh.glb?preset=native`,
  /** Segment masses, centres of mass and inertia tensors (computed on the first request: 1-2 s). */
  inertia: (id: string) => getJSON<Inertia>(`/bodies/${id}/inertia`),
  inertiaMjcfUrl: (id: string) => `${API}/bodies/${id}/inertia.xml`,
  demoBody: (seed: number) => postJSON<QueuedBody>("/bodies/demo", { seed }),
  enrich: (id: string, deltas: Record<string, number>, unit = "mm") =>
    postJSON<QueuedBody | Body | { body: Body; job?: Job }>(`/bodies/${id}/enrich`, { deltas, unit }),
  landmarks: () => getJSON<Record<string, number> | { landmarks: Record<string, number> }>("/template/landmarks"),

  // analyses
  createAnalysis: async (datasetId: string, req: { method: string; clusters?: number; by_gender?: boolean; params?: Record<string, unknown> }) =>
    normaliseAnalysis(await postJSON<Record<string, unknown>>(`/datasets/${datasetId}/analyses`, req)),
  listAnalyses: async (datasetId: string): Promise<Analysis[]> =>
    items(await getJSON<Page<Record<string, unknown>> | Record<string, unknown>[]>(`/datasets/${datasetId}/analyses`)).map(normaliseAnalysis),
  getAnalysis: async (id: string) => normaliseAnalysis(await getJSON<Record<string, unknown>>(`/analyses/${id}`)),

  // size charts
  listCharts: async (): Promise<SizeChart[]> =>
    items(await getJSON<Page<Record<string, unknown>> | Record<string, unknown>[]>(`/size-charts${qs({ limit: 200 })}`)).map(normaliseChart),
  getChart: async (id: string) => normaliseChart(await getJSON<Record<string, unknown>>(`/size-charts/${id}`)),
  createChart: async (chart: SizeChart) => {
    const { name, unit, dims, allowance, sizes } = chart;
    return normaliseChart(await postJSON<Record<string, unknown>>("/size-charts", { name, unit, dims, allowance, sizes }));
  },
  chartCsvUrl: (id: string, unit?: string) => `${API}/size-charts/${id}/chart.csv${qs({ unit })}`,
  evaluateChart: (id: string, datasetId: string) => postJSON<ChartEvaluation | { evaluation: ChartEvaluation; job?: Job }>(`/size-charts/${id}/evaluate`, { dataset_id: datasetId }),
  /** Queue the optimiser; resolves with the new chart once its job is done. */
  optimiseChart: async (req: Record<string, unknown>, onProgress: (j: Job) => void = () => {}): Promise<SizeChart> => {
    const r = await postJSON<Record<string, unknown>>("/size-charts/optimize", req);
    if (r.chart || r.sizes) return normaliseChart(r);
    const jobId = String((r.job as Job | undefined)?.id ?? r.id);
    const job = await waitForJob(jobId, onProgress);
    if (job.state !== "SUCCESS") throw new Error(job.error ?? `the optimiser ended ${job.state}`);
    const result = (job as unknown as { result?: Record<string, unknown>; chart_id?: string });
    const chartId = result.chart_id ?? (result.result?.chart_id as string | undefined);
    if (chartId) return api.getChart(chartId);
    if (result.result?.chart) return normaliseChart(result.result as Record<string, unknown>);
    throw new Error("the optimiser finished without naming its chart");
  },
  /** Queue the coverage-sizes curve; resolves with its rows once the job is done. */
  sizeCurve: async (req: { dataset_id: string; dims: string[]; width: number[]; unit: string; max_sizes: number; gender?: string },
    onProgress: (j: Job) => void = () => {}): Promise<CurveResult> => {
    const queued = await postJSON<Job>("/size-charts/curve", req);
    const job = await waitForJob(queued.id, onProgress);
    if (job.state !== "SUCCESS") throw new Error(job.error ?? `the curve ended ${job.state}`);
    return (job as unknown as { result: CurveResult }).result;
  },
  chartXlsxUrl: (id: string, datasetId?: string | null) => `${API}/size-charts/${id}/chart.xlsx${qs({ dataset_id: datasetId ?? undefined })}`,
  /** Queue the fit model of every size of a chart on a dataset; resolves with them once the job is done. */
  fitModels: async (chartId: string, datasetId: string, onProgress: (j: Job) => void = () => {}): Promise<FitModels> => {
    const queued = await postJSON<Job>("/fit-models", { chart_id: chartId, dataset_id: datasetId });
    const job = await waitForJob(queued.id, onProgress);
    if (job.state !== "SUCCESS") throw new Error(job.error ?? `the fit models ended ${job.state}`);
    return getJSON<FitModels>(`/fit-models/${queued.id}`);
  },
  /** A size's fit-model GLB in the body frame (`preset=native`), as the viewer shows bodies. */
  fitModelMeshUrl: (jobId: string, label: string) => `${API}/fit-models/${jobId}/sizes/${encodeURIComponent(label)}/mesh.glb?preset=native`,
  grading: (id: string, datasetId: string) => getJSON<GradingTable>(`/size-charts/${id}/grading${qs({ dataset_id: datasetId })}`),
  recommend: (id: string, measurements: Record<string, number>, unit: string) =>
    postJSON<Recommendation>(`/size-charts/${id}/recommend`, { measurements, unit }),
};

/** Poll a job until it ends, reporting progress; resolves with the final job. */
export async function waitForJob(id: string, onProgress: (j: Job) => void, intervalMs = 500): Promise<Job> {
  for (;;) {
    const job = await api.getJob(id);
    onProgress(job);
    if (FINAL_STATES.includes(job.state)) return job;
    await new Promise((res) => setTimeout(res, intervalMs));
  }
}
