// A three.js body viewer: orbit controls, soft studio lighting, a ground grid, girth lines
// with their values, several bodies side by side. Bodies are glTF (Y up, metres).
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
import { CSS2DObject, CSS2DRenderer } from "three/examples/jsm/renderers/CSS2DRenderer.js";
import { Line2 } from "three/examples/jsm/lines/Line2.js";
import { LineGeometry } from "three/examples/jsm/lines/LineGeometry.js";
import { LineMaterial } from "three/examples/jsm/lines/LineMaterial.js";
import { api, type MeasurementLoops } from "./api";
import { GIRTH_COLOURS, girthAt, girthHeights, trunkHalfWidth, type GirthLine } from "./girths";

export const BACKGROUND = 0xf4f5f7;

export interface ShownBody {
  url: string;
  label?: string;
  /** measured values (mm) to print beside the girth lines; the client's own section otherwise */
  measurements?: Record<string, number> | null;
  /** a stored body's id: its girths are drawn as the server's tape loops (GET /bodies/{id}/measurement-loops) */
  bodyId?: string;
}

export interface LoadResult {
  vertices: number;
  ms: number;
  girths: GirthLine[];
}

const SKIN = new THREE.MeshStandardMaterial({ color: 0xd9a98b, roughness: 0.62, metalness: 0.0 });

/** A point drawn as a sphere on the first shown body, in its glTF frame (Y up, metres). */
export interface Marker {
  name: string;
  position: [number, number, number];
  radius: number;
  color: number;
}

export class BodyViewer {
  readonly renderer: THREE.WebGLRenderer;
  readonly labels: CSS2DRenderer;
  readonly scene = new THREE.Scene();
  readonly camera: THREE.PerspectiveCamera;
  readonly controls: OrbitControls;
  showGirths = true;
  landmarks: Record<string, number> | null = null;
  private group = new THREE.Group();
  private holders: THREE.Group[] = [];
  private markers: THREE.Group | null = null;
  private loader = new GLTFLoader();
  private frame = 0;
  private observer: ResizeObserver;
  private generation = 0;
  lastGirths: GirthLine[] = [];
  private userMoved = false;

  constructor(private container: HTMLElement, opts: { girths?: boolean } = {}) {
    this.showGirths = opts.girths ?? true;
    container.classList.add("viewer");
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
    this.renderer.setClearColor(BACKGROUND);
    this.renderer.outputColorSpace = THREE.SRGBColorSpace;
    container.appendChild(this.renderer.domElement);
    this.labels = new CSS2DRenderer();
    this.labels.domElement.className = "viewer-labels";
    container.appendChild(this.labels.domElement);
    this.camera = new THREE.PerspectiveCamera(35, 1, 0.01, 100);
    this.camera.position.set(0, 1.0, 4.2);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = true;
    this.controls.addEventListener("start", () => (this.userMoved = true));

    // Studio lighting: sky/ground fill, a warm key from the front-left, a cool rim from behind.
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8d8d8d, 1.5));
    const key = new THREE.DirectionalLight(0xfff4e8, 2.0);
    key.position.set(2, 4, 3);
    this.scene.add(key);
    const fill = new THREE.DirectionalLight(0xffffff, 0.6);
    fill.position.set(-3, 1, 2);
    this.scene.add(fill);
    const rim = new THREE.DirectionalLight(0xbcd4ff, 1.0);
    rim.position.set(-3, 2, -3);
    this.scene.add(rim);
    this.scene.add(this.group);
    const grid = new THREE.GridHelper(6, 30, 0xc9ccd1, 0xe1e3e6);
    grid.name = "grid";
    this.scene.add(grid);

    this.observer = new ResizeObserver(() => this.resize());
    this.observer.observe(container);
    this.resize();
    const loop = () => {
      this.controls.update();
      this.renderer.render(this.scene, this.camera);
      this.labels.render(this.scene, this.camera);
      this.frame = requestAnimationFrame(loop);
    };
    loop();
  }

  private resize(): void {
    const w = Math.max(this.container.clientWidth, 100);
    const h = Math.max(this.container.clientHeight, 100);
    this.renderer.setSize(w, h, false);
    this.labels.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    if (!this.userMoved) this.frameAll();
  }

  dispose(): void {
    cancelAnimationFrame(this.frame);
    this.observer.disconnect();
    this.controls.dispose();
    this.clear();
    this.renderer.dispose();
    this.renderer.forceContextLoss();
    this.renderer.domElement.remove();
    this.labels.domElement.remove();
  }

  private clear(): void {
    this.holders = [];
    this.markers = null;
    for (const o of [...this.group.children]) {
      o.traverse((c) => {
        if (c instanceof CSS2DObject) c.element.remove();
        const m = c as THREE.Mesh;
        if (m.geometry) m.geometry.dispose();
        if (m.material && m.material !== SKIN) (m.material as THREE.Material).dispose();
      });
      this.group.remove(o);
    }
  }

  /** Load one body and frame it; resolves with its vertex count and load time. */
  async load(url: string, opts: { measurements?: Record<string, number> | null; bodyId?: string; keepCamera?: boolean } = {}): Promise<LoadResult> {
    const [r] = await this.loadMany([{ url, measurements: opts.measurements, bodyId: opts.bodyId }], opts.keepCamera);
    return r;
  }

  /** Show several bodies side by side (left to right), each with its label above it. */
  async loadMany(bodies: ShownBody[], keepCamera = false): Promise<LoadResult[]> {
    const gen = ++this.generation;
    const t0 = performance.now();
    const geometries = await Promise.all(bodies.map((b) => this.fetchGeometry(b.url)));
    // the server's tape loops where it has them (a body without a mesh or an older server: the browser's own sections)
    const loops = await Promise.all(bodies.map((b) => (this.showGirths && b.bodyId
      ? api.measurementLoops(b.bodyId).catch(() => null) : Promise.resolve(null))));
    if (gen !== this.generation) throw new Error("superseded by a newer load");
    this.clear();
    const results: LoadResult[] = [];
    let x = 0;
    const spacing = 0.75;
    geometries.forEach((geometry, i) => {
      const b = bodies[i];
      geometry.computeBoundingBox();
      const box = geometry.boundingBox!;
      const holder = new THREE.Group();
      // Stand each body on the floor (y = 0), centred on its own x/z.
      holder.position.set(x - (box.min.x + box.max.x) / 2, -box.min.y, -(box.min.z + box.max.z) / 2);
      x += spacing;
      holder.add(new THREE.Mesh(geometry, SKIN));
      const girths = !this.showGirths ? [] : loops[i] ? this.addServerGirths(holder, loops[i]!, b.measurements ?? null)
        : this.addGirths(holder, geometry, b.measurements ?? null);
      if (b.label) {
        const tag = document.createElement("div");
        tag.className = "body-label";
        tag.textContent = b.label;
        const o = new CSS2DObject(tag);
        o.position.set((box.min.x + box.max.x) / 2, box.max.y + 0.08, (box.min.z + box.max.z) / 2);
        holder.add(o);
      }
      this.group.add(holder);
      this.holders.push(holder);
      results.push({ vertices: geometry.attributes.position.count, ms: 0, girths });
    });
    // centre the row of bodies on x = 0
    const width = (bodies.length - 1) * spacing;
    this.group.position.x = -width / 2;
    if (!keepCamera) this.frameAll();
    const ms = performance.now() - t0;
    results.forEach((r) => (r.ms = ms));
    this.lastGirths = results[0]?.girths ?? [];
    return results;
  }

  private async fetchGeometry(url: string): Promise<THREE.BufferGeometry> {
    const gltf = await this.loader.loadAsync(url);
    const geometries: THREE.BufferGeometry[] = [];
    gltf.scene.updateMatrixWorld(true);
    gltf.scene.traverse((o) => {
      const mesh = o as THREE.Mesh;
      if (mesh.isMesh) geometries.push(mesh.geometry.clone().applyMatrix4(mesh.matrixWorld));
    });
    if (!geometries.length) throw new Error(`${url} holds no mesh`);
    const g = geometries[0];
    g.computeVertexNormals();
    return g;
  }

  /** The server's tape loops (template frame: mm, Z up) drawn in the glTF frame (x, z, -y in metres). */
  private addServerGirths(holder: THREE.Object3D, loops: MeasurementLoops, measured: Record<string, number> | null): GirthLine[] {
    const out: GirthLine[] = [];
    for (const [name, tape] of Object.entries(loops.loops)) {
      if (tape.points.length < 3) continue;
      const pts = tape.points.map(([x, y, z]) => new THREE.Vector3(x / 1000, z / 1000, -y / 1000));
      const c = pts.reduce((s, p) => s.add(p.clone().divideScalar(pts.length)), new THREE.Vector3());
      // 0.3 % outwards: the line sits on the skin instead of in it, and its length stays the measured one
      const drawn = pts.map((p) => c.clone().add(p.clone().sub(c).multiplyScalar(1.003)));
      let length = 0;
      drawn.forEach((p, k) => (length += p.distanceTo(drawn[(k + 1) % drawn.length])));
      this.drawLoop(holder, name, drawn, measured?.[name] ?? tape.length, measured?.[name] !== undefined);
      out.push({ name, height: c.y, hull: drawn.map((p) => [p.x, p.z]), perimeter: length });
    }
    return out;
  }

  private drawLoop(holder: THREE.Object3D, name: string, pts: THREE.Vector3[], mm: number, fromServer: boolean): void {
    // fat lines (WebGL draws 1-px GL lines only): close the loop by repeating the first point
    const lineGeometry = new LineGeometry().setPositions([...pts, pts[0]].flatMap((p) => [p.x, p.y, p.z]));
    const loop = new Line2(lineGeometry, new LineMaterial({ color: GIRTH_COLOURS[name] ?? 0x000000, linewidth: 2.5 }));
    loop.computeLineDistances();
    loop.name = name;
    holder.add(loop);
    const tag = document.createElement("div");
    tag.className = "girth-label";
    tag.style.borderColor = `#${(GIRTH_COLOURS[name] ?? 0).toString(16).padStart(6, "0")}`;
    tag.textContent = `${name.replace("_girth", "")} ${(mm / 10).toFixed(1)} cm`;
    tag.title = fromServer ? "measured by the server" : "tape length of this section (convex hull)";
    const o = new CSS2DObject(tag);
    const right = pts.reduce((a, b) => (b.x > a.x ? b : a));
    o.position.set(right.x + 0.04, right.y, right.z);
    o.center.set(0, 0.5);
    holder.add(o);
  }

  /** The browser's own horizontal sections (a body the server does not hold, e.g. the template). */
  private addGirths(holder: THREE.Object3D, geometry: THREE.BufferGeometry, measured: Record<string, number> | null): GirthLine[] {
    const pos = geometry.attributes.position.array as ArrayLike<number>;
    const index = geometry.index?.array as ArrayLike<number> | undefined;
    if (!index) return [];
    const heights = girthHeights(pos, this.landmarks);
    const halfWidth = trunkHalfWidth(pos, measured);
    const out: GirthLine[] = [];
    for (const [name, y] of Object.entries(heights)) {
      const axis = bodyAxisAt(pos, y);
      const line = girthAt(pos, index, y, axis, name, name === "neck_girth" ? Infinity : halfWidth);
      if (!line) continue;
      out.push(line);
      // A slightly enlarged loop so the line sits on the skin instead of inside it.
      const [cx, cz] = line.hull.reduce((s, p) => [s[0] + p[0] / line.hull.length, s[1] + p[1] / line.hull.length], [0, 0]);
      const pts = line.hull.map(([px, pz]) => new THREE.Vector3(cx + (px - cx) * 1.012, y, cz + (pz - cz) * 1.012));
      this.drawLoop(holder, name, pts, measured?.[name] ?? line.perimeter * 1000, measured?.[name] !== undefined);
    }
    return out;
  }

  /**
   * Draw `markers` on the first shown body (replacing earlier ones; [] removes them). They are drawn
   * over the skin (no depth test): centres of mass lie inside the body. Returns how many are shown.
   */
  setMarkers(markers: Marker[]): number {
    if (this.markers) {
      this.markers.traverse((c) => {
        const m = c as THREE.Mesh;
        if (m.geometry) m.geometry.dispose();
        if (m.material) (m.material as THREE.Material).dispose();
      });
      this.markers.removeFromParent();
      this.markers = null;
    }
    const holder = this.holders[0];
    if (!holder || !markers.length) return 0;
    const group = new THREE.Group();
    group.name = "markers";
    for (const mk of markers) {
      const sphere = new THREE.Mesh(new THREE.SphereGeometry(mk.radius, 20, 14),
        new THREE.MeshBasicMaterial({ color: mk.color, depthTest: false, transparent: true, opacity: 0.9 }));
      sphere.position.set(...mk.position);
      sphere.name = mk.name;
      sphere.renderOrder = 10;
      group.add(sphere);
    }
    holder.add(group);
    this.markers = group;
    return markers.length;
  }

  /** Point the camera at all shown bodies, far enough to see them whole. */
  frameAll(): void {
    const box = new THREE.Box3().setFromObject(this.group);
    if (box.isEmpty()) return;
    const centre = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3());
    const fov = (this.camera.fov * Math.PI) / 180;
    const fitH = size.y / 2 / Math.tan(fov / 2);
    const fitW = size.x / 2 / Math.tan(fov / 2) / this.camera.aspect;
    const d = 1.12 * Math.max(fitH, fitW) + size.z / 2;
    this.controls.target.copy(centre);
    this.camera.position.set(centre.x, centre.y + 0.1 * size.y, centre.z + d);
    this.camera.lookAt(centre);
  }

  /** Fraction of pixels that differ from the background (the tests' "shows a body" check). */
  nonBackground(): number {
    const gl = this.renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    const px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    const bg = new THREE.Color(BACKGROUND);
    const [r, g, b] = [bg.r * 255, bg.g * 255, bg.b * 255];
    let n = 0;
    for (let i = 0; i < px.length; i += 4) if (Math.abs(px[i] - r) + Math.abs(px[i + 1] - g) + Math.abs(px[i + 2] - b) > 30) n++;
    return n / (w * h);
  }
}

/** The trunk's axis (x, z) at height y: the mean of vertices in a thin slab near the midline. */
function bodyAxisAt(pos: ArrayLike<number>, y: number): [number, number] {
  let sx = 0, sz = 0, n = 0;
  for (let i = 0; i < pos.length; i += 3) {
    if (Math.abs(pos[i + 1] - y) < 0.015 && Math.abs(pos[i]) < 0.08) {
      sx += pos[i];
      sz += pos[i + 2];
      n++;
    }
  }
  return n ? [sx / n, sz / n] : [0, 0];
}
