// The 3-D view: the scene's patches in WebGL (three.js), coloured by relit
// radiosity, with orbit (left drag), pan (right drag) and zoom (wheel).
//
// Geometry is uploaded once per scene: every patch is two triangles (a
// triangular patch, whose fourth corner repeats the third, one), six
// vertices each, so a vertex can carry either its patch's radiosity (flat)
// or the server's per-vertex radiosity (smooth: RelightRequest.per_vertex).
// A relight then only rewrites one float attribute. Tone mapping is the
// CLI's (client/render.cc): 1 - exp(-exposure B) per channel, then sRGB,
// with the automatic exposure putting the 95th percentile luminance at 0.7,
// so the page and `relight render` show the same picture.
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { colourMap } from "./colour.js";

const VERTEX_SHADER = `
attribute vec3 radiosity;
varying vec3 vRadiosity;
void main() {
  vRadiosity = radiosity;
  gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
}`;

const FRAGMENT_SHADER = `
uniform float exposure;
varying vec3 vRadiosity;
float srgb(float c) {
  return c <= 0.0031308 ? 12.92 * c : 1.055 * pow(c, 1.0 / 2.4) - 0.055;
}
void main() {
  vec3 c = 1.0 - exp(-exposure * max(vRadiosity, vec3(0.0)));
  gl_FragColor = vec4(srgb(c.r), srgb(c.g), srgb(c.b), 1.0);
}`;

export function luminance(r, g, b) {
  return 0.2126 * r + 0.7152 * g + 0.0722 * b;
}

// The exposure that maps the 95th percentile luminance of rgb (3 per item) to 0.7.
export function autoExposure(rgb) {
  const n = Math.floor(rgb.length / 3);
  if (n === 0) return 1;
  const lum = new Float32Array(n);
  for (let i = 0; i < n; ++i) lum[i] = luminance(rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]);
  lum.sort();
  const p95 = lum[Math.floor(0.95 * (n - 1))];
  return p95 > 0 && Number.isFinite(p95) ? -Math.log(1 - 0.7) / p95 : 1;
}

// Which axis is up, guessed from where the light comes from: the brightest
// 2 % of the items (patches or vertices: rgb 3 each, at `centroids`) are the
// lamps and what they light first, high in a room, so the axis along which
// their centroid lies farthest above the scene's centre, relative to the
// scene's size along it, is up; y (the OBJ convention, and the CLI's
// default) when nothing stands out.
export function guessUp(rgb, centroids) {
  const n = Math.floor(rgb.length / 3);
  if (n === 0 || centroids.length < 3 * n) return "y";
  const lum = new Float32Array(n);
  for (let i = 0; i < n; ++i) lum[i] = luminance(rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]);
  const cut = Float32Array.from(lum).sort()[Math.floor(0.98 * (n - 1))];
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  const bright = [0, 0, 0];
  let count = 0;
  for (let i = 0; i < n; ++i) {
    for (let k = 0; k < 3; ++k) {
      lo[k] = Math.min(lo[k], centroids[3 * i + k]);
      hi[k] = Math.max(hi[k], centroids[3 * i + k]);
    }
    if (lum[i] >= cut && lum[i] > 0) {
      for (let k = 0; k < 3; ++k) bright[k] += centroids[3 * i + k];
      ++count;
    }
  }
  if (count === 0) return "y";
  let best = "y";
  let bestScore = 0.2; // must sit in the upper 70 % of the extent to count
  ["x", "y", "z"].forEach((axis, k) => {
    const extent = hi[k] - lo[k];
    if (!(extent > 0)) return;
    const score = (bright[k] / count - 0.5 * (lo[k] + hi[k])) / extent;
    if (score > bestScore) {
      best = axis;
      bestScore = score;
    }
  });
  return best;
}

export class Viewer {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(0x202226);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 1000);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.addEventListener("change", () => this.requestDraw());
    this.material = new THREE.ShaderMaterial({
      uniforms: { exposure: { value: 1 } },
      vertexShader: VERTEX_SHADER,
      fragmentShader: FRAGMENT_SHADER,
      side: THREE.FrontSide,
    });
    this.mesh = null;
    this.overlays = new THREE.Group();
    this.scene.add(this.overlays);
    this.pendingDraw = false;
    this.afterDraw = []; // callbacks run right after the next frame is drawn
    this.resizeObserver = new ResizeObserver(() => this.resize());
    this.resizeObserver.observe(canvas);
    this.resize();
  }

  resize() {
    const w = this.canvas.clientWidth || 1;
    const h = this.canvas.clientHeight || 1;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestDraw();
  }

  // patches: {numPatches, vertexPositions, patchVertices, corners} as assembled from GetPatches.
  setPatches(patches) {
    if (this.mesh) {
      this.scene.remove(this.mesh);
      this.mesh.geometry.dispose();
    }
    this.clearOverlays();
    const n = patches.numPatches;
    // Triangles per patch: 2, or 1 when the fourth corner repeats the third.
    const tri = new Uint8Array(n);
    let count = 0;
    for (let p = 0; p < n; ++p) {
      tri[p] = patches.patchVertices[4 * p + 3] === patches.patchVertices[4 * p + 2] ? 1 : 2;
      count += 3 * tri[p];
    }
    const position = new Float32Array(3 * count);
    this.drawnVertex = new Uint32Array(count); // index into the vertex map
    this.drawnPatch = new Uint32Array(count);
    let at = 0;
    const put = (p, corner) => {
      const v = patches.patchVertices[4 * p + corner];
      position.set(patches.vertexPositions.subarray(3 * v, 3 * v + 3), 3 * at);
      this.drawnVertex[at] = v;
      this.drawnPatch[at] = p;
      ++at;
    };
    // Faces are culled from behind (a room's walls face into it, so from
    // outside the near walls vanish: a doll's-house view). The corners'
    // order need not agree with the patch normal, so each patch is wound to
    // face along its normal.
    const vp = patches.vertexPositions;
    const pv = patches.patchVertices;
    const nrm = patches.normals;
    for (let p = 0; p < n; ++p) {
      const [a, b, c] = [pv[4 * p], pv[4 * p + 1], pv[4 * p + 2]];
      const e1 = [0, 1, 2].map((k) => vp[3 * b + k] - vp[3 * a + k]);
      const e2 = [0, 1, 2].map((k) => vp[3 * c + k] - vp[3 * a + k]);
      const cross = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
      const along = cross[0] * nrm[3 * p] + cross[1] * nrm[3 * p + 1] + cross[2] * nrm[3 * p + 2];
      if (along >= 0) {
        put(p, 0), put(p, 1), put(p, 2);
        if (tri[p] === 2) put(p, 0), put(p, 2), put(p, 3);
      } else {
        put(p, 0), put(p, 2), put(p, 1);
        if (tri[p] === 2) put(p, 0), put(p, 3), put(p, 2);
      }
    }
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(position, 3));
    this.radiosity = new THREE.BufferAttribute(new Float32Array(3 * count), 3);
    this.radiosity.setUsage(THREE.DynamicDrawUsage);
    geometry.setAttribute("radiosity", this.radiosity);
    geometry.computeBoundingSphere();
    this.mesh = new THREE.Mesh(geometry, this.material);
    this.mesh.visible = false; // until its first radiosity
    this.scene.add(this.mesh);
  }

  // Looks at the whole scene from outside its bounding sphere, `up` ("x",
  // "y" or "z") up the screen: for y up from -z, as `relight render`'s
  // front view (client/render.cc, FramingCamera); for z
  // up from -y, for x up from -z.
  frame(up) {
    const sphere = this.mesh.geometry.boundingSphere;
    const c = sphere.center;
    const d = sphere.radius / Math.sin((this.camera.fov * Math.PI) / 360);
    const axes = { x: [1, 0, 0], y: [0, 1, 0], z: [0, 0, 1] };
    const u = new THREE.Vector3(...axes[up]);
    const back = new THREE.Vector3(...(up === "z" ? [0, -1, 0] : [0, 0, -1]));
    // A little above the centre, so a room's ceiling (facing down) is still
    // seen from below while its near wall, seen from behind, is culled.
    const from = back.add(u.clone().multiplyScalar(0.1)).normalize();
    this.camera.up.copy(u);
    this.camera.position.copy(c).addScaledVector(from, d);
    this.camera.near = d / 100;
    this.camera.far = d * 10;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(c);
    this.controls.update();
    this.requestDraw();
  }

  // Exactly one of patchRgb (3 per patch: flat shading) and vertexRgb (3
  // per vertex of the vertex map: smooth) is given.
  setRadiosity(patchRgb, vertexRgb) {
    if (!this.mesh) return;
    this.mesh.visible = true;
    this.vertexRgb = vertexRgb;
    this.patchRgb = patchRgb;
    const out = this.radiosity.array;
    const src = vertexRgb ?? patchRgb;
    const index = vertexRgb ? this.drawnVertex : this.drawnPatch;
    for (let i = 0; i < index.length; ++i) {
      const k = 3 * index[i];
      out[3 * i] = src[k];
      out[3 * i + 1] = src[k + 1];
      out[3 * i + 2] = src[k + 2];
    }
    this.radiosity.needsUpdate = true;
    this.requestDraw();
  }

  // The radiosity last drawn, and where each of its items is (vertices or patch centroids).
  lastRgb() {
    return this.vertexRgb ?? this.patchRgb;
  }
  lastRgbAt(patches) {
    return this.vertexRgb ? patches.vertexPositions : patches.centroids;
  }

  setExposure(exposure) {
    this.material.uniforms.exposure.value = exposure;
    this.requestDraw();
  }

  clearOverlays() {
    for (const o of [...this.overlays.children]) {
      this.overlays.remove(o);
      o.geometry.dispose();
      o.material.dispose();
    }
  }

  // A calculation object's overlay: a quad per grid cell (or a dot per
  // point for `points` objects), coloured by lux on the scale [lo, hi].
  // Returns a handle whose update(lux, lo, hi) recolours it.
  addCalcOverlay(status) {
    const n = status.numPoints;
    const pos = status.positionsM;
    const nrm = status.normals;
    const lift = 0.004; // metres along the normal, above the surface it sits on
    const gridded = status.nu > 0 && status.cells.length === n;
    let geometry;
    let material;
    let object;
    if (gridded) {
      const u = status.uDir;
      const v = status.vDir;
      const hu = 0.5 * status.cellUM;
      const hv = 0.5 * status.cellVM;
      const position = new Float32Array(18 * n);
      const corners = [
        [-1, -1], [1, -1], [1, 1],
        [-1, -1], [1, 1], [-1, 1],
      ];
      for (let i = 0; i < n; ++i) {
        for (let c = 0; c < 6; ++c) {
          const [a, b] = corners[c];
          for (let k = 0; k < 3; ++k) {
            const uk = [u.x, u.y, u.z][k];
            const vk = [v.x, v.y, v.z][k];
            position[18 * i + 3 * c + k] = pos[3 * i + k] + lift * nrm[3 * i + k] + a * hu * uk + b * hv * vk;
          }
        }
      }
      geometry = new THREE.BufferGeometry();
      geometry.setAttribute("position", new THREE.BufferAttribute(position, 3));
      geometry.setAttribute("color", new THREE.BufferAttribute(new Float32Array(18 * n), 3));
      material = new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide, transparent: true, opacity: 0.75 });
      object = new THREE.Mesh(geometry, material);
    } else {
      const position = new Float32Array(3 * n);
      for (let i = 0; i < 3 * n; ++i) position[i] = pos[i] + lift * nrm[i];
      geometry = new THREE.BufferGeometry();
      geometry.setAttribute("position", new THREE.BufferAttribute(position, 3));
      geometry.setAttribute("color", new THREE.BufferAttribute(new Float32Array(3 * n), 3));
      material = new THREE.PointsMaterial({ vertexColors: true, size: 8, sizeAttenuation: false });
      object = new THREE.Points(geometry, material);
    }
    object.renderOrder = 1;
    this.overlays.add(object);
    const perPoint = gridded ? 6 : 1;
    const colour = geometry.getAttribute("color");
    return {
      object,
      update: (lux, lo, hi) => {
        const out = colour.array;
        for (let i = 0; i < n; ++i) {
          const t = hi > lo ? (lux[i] - lo) / (hi - lo) : 0;
          const [r, g, b] = colourMap(t);
          // The attribute is linear; three.js writes sRGB: decode the map's sRGB bytes.
          const lr = srgbToLinear(r / 255), lg = srgbToLinear(g / 255), lb = srgbToLinear(b / 255);
          for (let c = 0; c < perPoint; ++c) {
            const k = 3 * (perPoint * i + c);
            out[k] = lr;
            out[k + 1] = lg;
            out[k + 2] = lb;
          }
        }
        colour.needsUpdate = true;
        this.requestDraw();
      },
      setVisible: (visible) => {
        object.visible = visible;
        this.requestDraw();
      },
    };
  }

  project(x, y, z) {
    const v = new THREE.Vector3(x, y, z).project(this.camera);
    return { x: ((v.x + 1) / 2) * this.canvas.clientWidth, y: ((1 - v.y) / 2) * this.canvas.clientHeight };
  }

  // Draws on the next animation frame (once, however many changes came).
  // `then` runs right after that frame is drawn, with its timestamp.
  requestDraw(then) {
    if (then) this.afterDraw.push(then);
    if (this.pendingDraw) return;
    this.pendingDraw = true;
    requestAnimationFrame(() => {
      this.pendingDraw = false;
      this.renderer.render(this.scene, this.camera);
      const done = this.afterDraw;
      this.afterDraw = [];
      const now = performance.now();
      for (const f of done) f(now);
    });
  }
}

export function srgbToLinear(c) {
  return c <= 0.04045 ? c / 12.92 : Math.pow((c + 0.055) / 1.055, 2.4);
}
