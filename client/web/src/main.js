// relight's browser page (docs/web.md): scene list, 3-D view, dimmers,
// calculation grids, upload. Every call is relight.v1 over relightd's
// gRPC-Web port, with messages generated from proto/ at build time.
//
// The relight loop: a control's input event is answered by one Solve (group
// emission: the server combines precomputed responses, milliseconds); at
// most one is in flight, and inputs that arrive meanwhile are folded into
// the next one, so a fast drag never queues stale work. The answer is drawn
// on the next animation frame, and the time from each input event to that
// frame is recorded (window.relightPage.latency, shown bottom left).
import { create } from "@bufbuild/protobuf";
import {
  GetCalculationsRequestSchema,
  GetLayoutRequestSchema,
  GetPatchesRequestSchema,
  GetSceneRequestSchema,
  ListScenesRequestSchema,
  RadiosityEncoding,
  Relight,
  RelightRequestSchema,
  SceneState,
  UpdateLayoutRequestSchema,
  UploadSceneRequestSchema,
  WatchSceneRequestSchema,
} from "@relight/proto";
import { Client, Code, GrpcError } from "./grpc_web.js";
import { Viewer, autoExposure, guessUp } from "./viewer.js";
import { gradientCss, niceCeil } from "./colour.js";
import { importNotes, importObj } from "./import/obj.js";
import { OBJ_UP, parseLayout } from "./import/layout.js";
import { defaultSceneName, uploadRequests } from "./import/upload.js";

const $ = (sel) => document.querySelector(sel);
const TOKEN_KEY = "relight-token";

// State the tests (tests/web/page_test.mjs) and a curious user can read.
const page = {
  latency: [], // ms from an input event to the frame that shows its answer
  answered: [], // ms from an input event to its answer's arrival (the part before the frame)
  frames: 0, // relit frames drawn
  lastResponse: null, // {serverMs, path, calculations: [{name, em, emin, u0, emax}]}
  sceneId: null,
  ready: false, // the open scene is drawn
  error: null,
  busy: false, // a relight is in flight or waiting
  // Where a point of the scene is drawn, in CSS pixels of the canvas.
  project: (x, y, z) => viewer.project(x, y, z),
  // n Solves of the current lighting one after another, nothing drawn: the
  // round trip as the page sees it ({roundTrip, server} in ms, one per Solve).
  measureSolves: (n) => measureSolves(n),
};
window.relightPage = page;

let client = new Client({ token: sessionStorage.getItem(TOKEN_KEY) ?? "" });
let viewer = null;
let current = null; // the open scene: {id, status, patches, controls, grids, ...}
const watches = new Map(); // scene id -> AbortController of its WatchScene

// ------------------------------------------------------------------ errors --

function showError(e, context) {
  let text;
  if (e instanceof GrpcError && e.code === Code.UNAUTHENTICATED) {
    text = `Authentication failed (${e.codeName}): ${e.message}. Enter relightd's token above and press Connect.`;
  } else if (e instanceof GrpcError) {
    text = `${context}: ${e.codeName}: ${e.message}`;
  } else {
    text = `${context}: ${e.message ?? e}`;
  }
  page.error = { code: e.code ?? null, text };
  const box = $("#error");
  box.textContent = text;
  box.dataset.code = e.code ?? "";
  box.hidden = false;
}

function clearError() {
  page.error = null;
  $("#error").hidden = true;
  $("#error").textContent = "";
}

// ------------------------------------------------------------------ scenes --

const STATE_NAMES = Object.fromEntries(Object.entries(SceneState).filter(([, v]) => typeof v === "number").map(([k, v]) => [v, k]));
const stateName = (s) => STATE_NAMES[s] ?? String(s);
const inProgress = (s) => s !== SceneState.READY && s !== SceneState.FAILED;

async function refreshScenes() {
  const list = await client.unary(Relight.method.listScenes, create(ListScenesRequestSchema, {}));
  const ul = $("#scenes");
  ul.replaceChildren();
  const scenes = [...list.scenes].sort((a, b) => Number(b.createdUnixMs - a.createdUnixMs));
  for (const s of scenes) {
    ul.append(sceneItem(s));
    if (inProgress(s.state)) watchScene(s.sceneId);
  }
  if (scenes.length === 0) ul.innerHTML = '<li class="meta">no scenes yet: upload one</li>';
  clearError();
  return scenes;
}

function sceneItem(s) {
  const li = document.createElement("li");
  li.dataset.sceneId = s.sceneId;
  fillSceneItem(li, s);
  li.addEventListener("click", () => openScene(s.sceneId).catch((e) => showError(e, "open scene")));
  return li;
}

function fillSceneItem(li, s) {
  li.className = `state-${stateName(s.state)}` + (current?.id === s.sceneId ? " open" : "");
  li.dataset.state = stateName(s.state);
  const name = document.createElement("div");
  name.className = "name";
  name.textContent = s.name || "(unnamed)";
  const meta = document.createElement("div");
  meta.className = "meta";
  const parts = [stateName(s.state), `${s.numPatches} patches`, s.sceneId.slice(0, 12)];
  if (s.state === SceneState.FAILED) parts.push(s.failure);
  if (inProgress(s.state) && s.etaS >= 0) parts.push(`~${Math.ceil(s.etaS)} s left`);
  meta.textContent = parts.join(" · ");
  li.replaceChildren(name, meta);
  if (inProgress(s.state)) {
    const bar = document.createElement("progress");
    bar.max = 1;
    bar.value = s.progress;
    li.append(bar);
  }
}

// Follows a scene being factored until READY or FAILED (server streaming).
async function watchScene(id) {
  if (watches.has(id)) return;
  const controller = new AbortController();
  watches.set(id, controller);
  try {
    const request = create(WatchSceneRequestSchema, { sceneId: id });
    for await (const s of client.serverStream(Relight.method.watchScene, request, { signal: controller.signal })) {
      const li = document.querySelector(`#scenes li[data-scene-id="${CSS.escape(id)}"]`);
      if (li) fillSceneItem(li, s);
      if (s.state === SceneState.READY && current?.id === id && !current.opened) openScene(id);
    }
  } catch (e) {
    if (e.code !== Code.CANCELLED) showError(e, `watch ${id.slice(0, 12)}`);
  } finally {
    watches.delete(id);
  }
}

// ------------------------------------------------------------- open scene --

async function openScene(id) {
  page.ready = false;
  page.sceneId = id;
  const url = new URL(location.href);
  url.searchParams.set("scene", id);
  history.replaceState(null, "", url);
  const status = await client.unary(Relight.method.getScene, create(GetSceneRequestSchema, { sceneId: id }));
  current = { id, status, opened: false, generation: (current?.generation ?? 0) + 1 };
  for (const li of document.querySelectorAll("#scenes li")) li.classList.toggle("open", li.dataset.sceneId === id);
  $("#scene-title").textContent = `${status.name || "(unnamed)"} · ${status.numPatches} patches · ${stateName(status.state)}`;
  if (status.state !== SceneState.READY) {
    if (status.state === SceneState.FAILED) throw new GrpcError(Code.FAILED_PRECONDITION, `scene FAILED: ${status.failure}`);
    watchScene(id); // opens it when READY
    return;
  }
  current.opened = true;
  const generation = current.generation;
  const [patches, layout, calcs] = await Promise.all([
    loadPatches(id),
    client.unary(Relight.method.getLayout, create(GetLayoutRequestSchema, { sceneId: id })),
    client.unary(Relight.method.getCalculations, create(GetCalculationsRequestSchema, { sceneId: id, includePoints: true })),
  ]);
  if (generation !== current.generation) return; // another scene was opened meanwhile
  Object.assign(current, { patches, layout, calcs, autoExposure: null, up: null });
  viewer.setPatches(patches);
  buildControls(status, layout);
  buildGrids(calcs);
  $("#view-options").hidden = false;
  clearError();
  relight([]);
}

async function loadPatches(id) {
  const request = create(GetPatchesRequestSchema, { sceneId: id });
  let out = null;
  for await (const chunk of client.serverStream(Relight.method.getPatches, request)) {
    if (!out) {
      out = {
        numPatches: chunk.totalPatches,
        vertexPositions: Float32Array.from(chunk.vertexPositions),
        patchVertices: Uint32Array.from(chunk.patchVertices),
        normals: new Float32Array(3 * chunk.totalPatches),
        centroids: new Float32Array(3 * chunk.totalPatches),
      };
    }
    out.normals.set(chunk.normals, 3 * chunk.firstPatch);
    out.centroids.set(chunk.centroids, 3 * chunk.firstPatch);
  }
  if (!out) throw new GrpcError(Code.INTERNAL, "GetPatches sent no chunk");
  return out;
}

// --------------------------------------------------------------- controls --

function hexToLinear(hex) {
  const c = (i) => {
    const v = parseInt(hex.slice(1 + 2 * i, 3 + 2 * i), 16) / 255;
    return v <= 0.04045 ? v / 12.92 : Math.pow((v + 0.055) / 1.055, 2.4);
  };
  return { r: c(0), g: c(1), b: c(2) };
}

// One control per emitter group and circuit (SceneStatus.emitter_groups) and
// per luminaire. A luminaire follows its circuit until its own slider is
// moved (then GroupEmission.luminaires overrides it; "circuit" undoes that).
function buildControls(status, layout) {
  const box = $("#controls");
  box.replaceChildren();
  current.controls = [];
  const circuits = new Set(layout.circuits);
  for (const g of status.emitterGroups) {
    current.controls.push(makeControl(box, circuits.has(g) ? "circuit" : "group", g));
  }
  for (const l of layout.luminaires) {
    const lum = l.luminaire;
    const c = makeControl(box, "luminaire", lum.name, `${l.format}, ${formatLux(l.fluxLm)} lm, circuit ${lum.circuit || lum.name}`);
    c.inherit = true;
    c.div.classList.add("inherit");
    current.controls.push(c);
  }
  $("#lighting").hidden = current.controls.length === 0;
}

function makeControl(box, kind, name, detail = "") {
  const div = document.createElement("div");
  div.className = "control";
  div.dataset.kind = kind;
  div.dataset.name = name;
  div.innerHTML = `
    <div class="label"><span class="name"></span><span class="kind"></span></div>
    <input class="on" type="checkbox" checked title="on/off">
    <input class="level" type="range" min="0" max="100" step="1" value="100" title="dimming level">
    <span class="value">100 %</span>
    <input class="colour" type="color" value="#ffffff" title="colour">`;
  div.querySelector(".name").textContent = name;
  div.querySelector(".kind").textContent = detail ? `${kind} · ${detail}` : kind;
  const c = { kind, name, div, inherit: false };
  const level = div.querySelector(".level");
  const on = div.querySelector(".on");
  const colour = div.querySelector(".colour");
  const value = div.querySelector(".value");
  c.scale = () => {
    if (!on.checked) return { r: 0, g: 0, b: 0 };
    const k = Number(level.value) / 100;
    const rgb = hexToLinear(colour.value);
    return { r: k * rgb.r, g: k * rgb.g, b: k * rgb.b };
  };
  const changed = (event) => {
    value.textContent = `${level.value} %`;
    if (kind === "luminaire" && c.inherit) {
      c.inherit = false;
      div.classList.remove("inherit");
      const reset = document.createElement("button");
      reset.className = "reset";
      reset.textContent = "circuit";
      reset.title = "follow the circuit again";
      reset.addEventListener("click", (e) => {
        c.inherit = true;
        div.classList.add("inherit");
        reset.remove();
        relight([e.timeStamp]);
      });
      div.querySelector(".label").append(reset);
    }
    relight([event.timeStamp]);
  };
  level.addEventListener("input", changed);
  on.addEventListener("change", changed);
  colour.addEventListener("input", changed);
  box.append(div);
  return c;
}

function emission() {
  const scales = {};
  const luminaires = {};
  for (const c of current.controls) {
    if (c.kind === "luminaire") {
      if (!c.inherit) luminaires[c.name] = c.scale();
    } else {
      scales[c.name] = c.scale();
    }
  }
  return { case: "groups", value: { scales, luminaires } };
}

// ------------------------------------------------------------------ grids --

function buildGrids(calcs) {
  const tbody = $("#grids tbody");
  tbody.replaceChildren();
  viewer.clearOverlays();
  current.grids = [];
  for (const status of calcs.objects) {
    const tr = document.createElement("tr");
    tr.dataset.grid = status.object.name;
    tr.innerHTML = `<td><input class="show" type="checkbox" checked title="show on the view"></td>
      <td class="name"></td><td class="em"></td><td class="emin"></td><td class="u0"></td><td class="emax"></td>`;
    tr.querySelector(".name").textContent = status.object.name;
    tr.title = `${status.numPoints} points, ${status.areaM2.toFixed(2)} m², spacing ${status.spacingM.toFixed(3)} m`;
    const overlay = viewer.addCalcOverlay(status);
    const grid = { name: status.object.name, tr, overlay, hi: null };
    tr.querySelector(".show").addEventListener("change", (e) => {
      overlay.setVisible(e.target.checked);
      updateLegend();
    });
    tbody.append(tr);
    current.grids.push(grid);
  }
  $("#calculations").hidden = current.grids.length === 0;
}

function showGridResults(results) {
  const byName = new Map(results.map((r) => [r.name, r]));
  for (const g of current.grids) {
    const r = byName.get(g.name);
    if (!r) continue;
    const s = r.stats;
    // The legend's top is fixed at the first answer (rounded up), so
    // dimming shows as a change of colour rather than a rescaled map.
    if (g.hi === null) g.hi = niceCeil(s.emax);
    g.overlay.update(r.lux, 0, g.hi);
    const cell = (cls, text) => (g.tr.querySelector(cls).textContent = text);
    cell(".em", formatLux(s.em));
    cell(".emin", formatLux(s.emin));
    cell(".u0", s.u0.toFixed(3));
    cell(".emax", formatLux(s.emax));
    g.tr.dataset.em = String(s.em);
  }
  updateLegend();
}

// Four significant digits (whole units from 1000 up): the table is read to
// compare with other tools, so it must not round away a percent.
function formatLux(v) {
  return v >= 1000 ? String(Math.round(v)) : String(Number(v.toPrecision(4)));
}

function updateLegend() {
  const shown = current?.grids?.find((g) => g.tr.querySelector(".show").checked && g.hi !== null);
  const legend = $("#legend");
  legend.hidden = !shown;
  if (!shown) return;
  $("#legend-bar").style.background = gradientCss();
  const labels = $("#legend-labels");
  labels.replaceChildren();
  for (let k = 4; k >= 0; --k) {
    const span = document.createElement("span");
    span.textContent = `${formatLux((shown.hi * k) / 4)} lx`;
    labels.append(span);
  }
}

// ---------------------------------------------------------------- relight --

let inFlight = false;
let pendingInputs = null; // input timestamps waiting for the next request; null: none waiting
let nextRequestId = 1;

function relight(inputTimes) {
  if (!current?.controls) return;
  pendingInputs = (pendingInputs ?? []).concat(inputTimes);
  page.busy = true;
  if (!inFlight) sendRelight();
}

async function sendRelight() {
  const inputs = pendingInputs ?? [];
  pendingInputs = null;
  inFlight = true;
  const scene = current;
  try {
    const response = await client.unary(Relight.method.solve, solveRequest(scene));
    if (scene !== current) return;
    const answeredAt = performance.now();
    for (const t of inputs) page.answered.push(answeredAt - t);
    // Per vertex (smooth) or per patch (flat): whichever was asked for.
    let rgb;
    let where;
    if (response.vertexRadiosity.length > 0) {
      rgb = Float32Array.from(response.vertexRadiosity);
      where = scene.patches.vertexPositions;
      viewer.setRadiosity(null, rgb);
    } else {
      // The bytes may sit at any offset of the message buffer: copy to align.
      const bytes = response.radiosityLe;
      rgb = new Float32Array(bytes.slice().buffer, 0, bytes.length / 4);
      where = scene.patches.centroids;
      viewer.setRadiosity(rgb, null);
    }
    if (scene.autoExposure === null) {
      scene.autoExposure = autoExposure(rgb);
      applyExposure();
    }
    if (scene.up === null) {
      const chosen = $("#up").value;
      scene.up = chosen === "auto" ? guessUp(rgb, where) : chosen;
      viewer.frame(scene.up);
    }
    showGridResults(response.calculations);
    page.lastResponse = {
      serverMs: response.serverMs,
      path: response.path,
      layoutVersion: Number(response.layoutVersion),
      calculations: response.calculations.map((r) => ({ name: r.name, ...statsOf(r.stats) })),
    };
    viewer.requestDraw((drawnAt) => {
      for (const t of inputs) page.latency.push(drawnAt - t);
      page.frames += 1;
      page.ready = true;
      showStats(response.serverMs);
    });
    clearError();
  } catch (e) {
    showError(e, "relight");
  } finally {
    inFlight = false;
    // Inputs that came meanwhile, or the first relight of a scene opened
    // while this one was in flight.
    if (pendingInputs !== null && current?.controls) sendRelight();
    else page.busy = false;
  }
}

// Smooth shading needs only the per-vertex radiosity: the patches' own are
// then cut to one (patch_subset), which halves the bytes of every answer.
function solveRequest(scene) {
  const smooth = $("#smooth").checked;
  return create(RelightRequestSchema, {
    sceneId: scene.id,
    requestId: BigInt(nextRequestId++),
    emission: emission(),
    encoding: RadiosityEncoding.FLOAT_LE_BYTES,
    perVertex: smooth,
    patchSubset: smooth ? [0] : [],
    calculations: scene.grids.map((g) => g.name),
  });
}

async function measureSolves(n) {
  const roundTrip = [];
  const server = [];
  for (let i = 0; i < n; ++i) {
    const t0 = performance.now();
    const response = await client.unary(Relight.method.solve, solveRequest(current));
    roundTrip.push(performance.now() - t0);
    server.push(response.serverMs);
  }
  return { roundTrip, server };
}

const statsOf = (s) => ({ em: s.em, emin: s.emin, emax: s.emax, u0: s.u0 });

function percentile(values, p) {
  const sorted = [...values].sort((a, b) => a - b);
  return sorted[Math.min(sorted.length - 1, Math.floor(p * sorted.length))];
}

function showStats(serverMs) {
  const l = page.latency;
  const parts = [`server ${serverMs.toFixed(2)} ms`];
  if (l.length > 0) {
    const a = page.answered;
    parts.push(`input → answer p50 ${percentile(a, 0.5).toFixed(1)} ms`);
    parts.push(`input → frame p50 ${percentile(l, 0.5).toFixed(1)} ms, p99 ${percentile(l, 0.99).toFixed(1)} ms (${l.length})`);
  }
  $("#stats").textContent = parts.join(" · ");
}

function applyExposure() {
  const ev = Number($("#exposure").value);
  $("#exposure-value").textContent = `${ev > 0 ? "+" : ""}${ev} EV`;
  if (current?.autoExposure) viewer.setExposure(current.autoExposure * Math.pow(2, ev));
}

// ----------------------------------------------------------------- upload --

async function readFiles(fileList) {
  const files = new Map();
  for (const f of fileList) files.set(f.name, await f.text());
  return files;
}

async function upload(event) {
  event.preventDefault();
  const status = $("#upload-status");
  try {
    const files = await readFiles($("#upload-files").files);
    const objs = [...files.keys()].filter((n) => /\.obj$/i.test(n));
    if (objs.length !== 1) throw new Error(`pick exactly one .obj file (got ${objs.length})`);
    const objName = objs[0];
    const readFile = (name) => files.get(name.split(/[\\/]/).pop());
    status.textContent = `importing ${objName} ...`;
    const imported = importObj(files.get(objName), {
      objName,
      readFile,
      unit: $("#upload-units").value,
      naming: "material",
    });
    const patches = Number($("#upload-patches").value);
    // The CLI's defaults (`relight upload FILE.obj --patches N`), so the
    // same files give the same scene id.
    const requests = uploadRequests(imported, {
      name: defaultSceneName(objName),
      targetPatches: patches > 0 ? patches : undefined,
    });
    const notes = importNotes(imported);
    status.textContent = [...notes, `uploading ${imported.surfaces.length} surfaces, ${imported.numFaces} faces ...`].join("\n");
    const messages = requests.map((r) => create(UploadSceneRequestSchema, r));
    const answer = await client.bufferedClientStream(Relight.method.uploadScene, messages);
    status.textContent = `${answer.cacheHit ? "cache hit" : "uploaded"}: ${answer.sceneId}`;
    status.dataset.sceneId = answer.sceneId;
    const layouts = [...files.keys()].filter((n) => /\.csv$/i.test(n));
    await refreshScenes();
    if (layouts.length > 0) {
      await waitReady(answer.sceneId);
      // An OBJ is y up, as `relight upload FILE.obj --luminaires` assumes.
      const luminaires = parseLayout(files.get(layouts[0]), { layoutName: layouts[0], readFile, up: OBJ_UP });
      const layout = await client.unary(
        Relight.method.updateLayout,
        create(UpdateLayoutRequestSchema, { sceneId: answer.sceneId, replace: true, luminaires }),
      );
      status.textContent += `\nlayout ${layouts[0]}: ${layout.luminaires.length} luminaires (version ${layout.version})`;
    }
    await openScene(answer.sceneId);
  } catch (e) {
    status.textContent = "";
    showError(e, "upload");
  }
}

async function waitReady(id) {
  const request = create(WatchSceneRequestSchema, { sceneId: id });
  for await (const s of client.serverStream(Relight.method.watchScene, request)) {
    if (s.state === SceneState.READY) return;
    if (s.state === SceneState.FAILED) throw new GrpcError(Code.FAILED_PRECONDITION, `scene FAILED: ${s.failure}`);
  }
}

// ------------------------------------------------------------------ start --

async function connect() {
  for (const w of watches.values()) w.abort();
  const token = $("#token").value;
  sessionStorage.setItem(TOKEN_KEY, token);
  client = new Client({ token });
  await refreshScenes();
  const id = new URL(location.href).searchParams.get("scene");
  if (id) await openScene(id);
}

function start() {
  viewer = new Viewer($("#view"));
  $("#token").value = sessionStorage.getItem(TOKEN_KEY) ?? "";
  $("#auth").addEventListener("submit", (e) => {
    e.preventDefault();
    connect().catch((err) => showError(err, "connect"));
  });
  $("#upload-form").addEventListener("submit", upload);
  $("#exposure").addEventListener("input", applyExposure);
  $("#smooth").addEventListener("change", (e) => relight([e.timeStamp]));
  $("#up").addEventListener("change", (e) => {
    if (!current?.up) return;
    current.up = e.target.value === "auto" ? guessUp(viewer.lastRgb(), viewer.lastRgbAt(current.patches)) : e.target.value;
    viewer.frame(current.up);
  });
  connect().catch((err) => showError(err, "connect"));
}

start();
