// The page (client/web/, docs/web.md) in a real browser: Debian's Chromium,
// headless, driven by Playwright (playwright-core with the system browser:
// no browser download), against a real relightd on free ports.
//
// Set-up through the real CLI: the built-in Cornell box (--patches N), a
// work-plane grid, and a layout with one isotropic luminaire on its own
// circuit. Then, in the browser:
//   1. a wrong token shows an authentication error (and no scenes);
//   2. the right token lists the Cornell box with its state;
//   3. /?scene=ID draws it without a click: canvas pixels not blank, and the
//      light (projected to the screen) brighter than the room;
//   4. a slider move changes the drawn pixels, and the displayed Em equals
//      the server's own answer (`relight illuminance --grid`) within 1 %;
//   5. a drag of the slider: every input event's time to its drawn frame,
//      p50 and p99 (printed; --moves sets how many);
//   6. the page's upload (file picker, OBJ + MTL) gives the same scene id as
//      `relight upload` of the same files (ids are content hashes);
//   7. a screenshot is kept in --artifacts (page.png).
//
//   node page_test.mjs --relightd BIN --relight BIN --root DIR --modules DIR
//                      [--artifacts DIR] [--patches N] [--moves N] [--chromium BIN]
import assert from "node:assert/strict";
import { execFileSync, spawn } from "node:child_process";
import { mkdirSync, mkdtempSync, rmSync, writeFileSync, copyFileSync } from "node:fs";
import { createRequire } from "node:module";
import { tmpdir } from "node:os";
import { join, resolve, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import { parseArgs } from "node:util";

const here = dirname(fileURLToPath(import.meta.url));
const { values: args } = parseArgs({
  options: {
    relightd: { type: "string" },
    relight: { type: "string" },
    root: { type: "string" },
    modules: { type: "string" },
    artifacts: { type: "string", default: "test-artifacts" },
    patches: { type: "string", default: "1500" },
    moves: { type: "string", default: "60" },
    chromium: { type: "string", default: "/usr/bin/chromium" },
  },
});
for (const k of ["relightd", "relight", "root", "modules"]) {
  if (!args[k]) {
    console.error(`page_test: --${k} is required`);
    process.exit(2);
  }
}
const { chromium } = createRequire(join(resolve(args.modules), "package.json"))("playwright-core");

const TOKEN = "page-test-token";
const tmp = mkdtempSync(join(tmpdir(), "relight-page-"));
const artifacts = resolve(args.artifacts);
mkdirSync(artifacts, { recursive: true });
const tokenFile = join(tmp, "token");
writeFileSync(tokenFile, TOKEN + "\n");

let checks = 0;
function check(cond, what) {
  ++checks;
  assert.ok(cond, what);
}

// relightd on free ports; both read from its log (docs/web.md).
function startServer() {
  return new Promise((resolvePorts, reject) => {
    const proc = spawn(
      args.relightd,
      [
        "--listen=127.0.0.1:0",
        "--http-listen=127.0.0.1:0",
        `--http-root=${resolve(args.root)}`,
        `--db=${join(tmp, "relight.db")}`,
        `--token-file=${tokenFile}`,
      ],
      { stdio: ["ignore", "inherit", "pipe"] },
    );
    let log = "";
    let grpc = null;
    let http = null;
    proc.stderr.setEncoding("utf8");
    proc.stderr.on("data", (text) => {
      process.stderr.write(text);
      log += text;
      grpc ??= log.match(/listening on .* \(port (\d+),/)?.[1];
      http ??= log.match(/gRPC-Web listening on .* \(http port (\d+),/)?.[1];
      if (grpc && http) resolvePorts({ proc, grpc: Number(grpc), http: Number(http) });
    });
    proc.on("exit", (code) => reject(new Error(`relightd exited ${code} before listening`)));
  });
}

function cli(server, ...rest) {
  return execFileSync(args.relight, ["--server", `127.0.0.1:${server.grpc}`, "--token-file", tokenFile, ...rest], {
    encoding: "utf8",
    stdio: ["ignore", "pipe", "inherit"],
  });
}
const lastLine = (text) => text.trim().split("\n").pop();

function percentile(values, p) {
  const sorted = [...values].sort((a, b) => a - b);
  return sorted[Math.min(sorted.length - 1, Math.floor(p * sorted.length))];
}

// Mean sRGB luminance of the canvas, and of a small square around (x, y) in CSS pixels.
async function canvasBrightness(page, at) {
  return page.evaluate((at) => {
    const canvas = document.querySelector("#view");
    const copy = document.createElement("canvas");
    copy.width = canvas.width;
    copy.height = canvas.height;
    const ctx = copy.getContext("2d");
    ctx.drawImage(canvas, 0, 0);
    const data = ctx.getImageData(0, 0, copy.width, copy.height).data;
    const lum = (i) => 0.2126 * data[i] + 0.7152 * data[i + 1] + 0.0722 * data[i + 2];
    let sum = 0;
    let distinct = new Set();
    for (let i = 0; i < data.length; i += 4) {
      sum += lum(i);
      if (distinct.size < 64) distinct.add((data[i] << 16) | (data[i + 1] << 8) | data[i + 2]);
    }
    const out = { mean: sum / (data.length / 4), colours: distinct.size, spot: null, pixels: null };
    if (at) {
      const scale = canvas.width / canvas.clientWidth;
      const cx = Math.round(at.x * scale);
      const cy = Math.round(at.y * scale);
      let s = 0;
      let n = 0;
      for (let y = cy - 2; y <= cy + 2; ++y) {
        for (let x = cx - 2; x <= cx + 2; ++x) {
          if (x < 0 || y < 0 || x >= copy.width || y >= copy.height) continue;
          s += lum(4 * (y * copy.width + x));
          ++n;
        }
      }
      out.spot = n ? s / n : null;
    }
    // A coarse fingerprint of the picture, to tell whether it changed.
    const step = Math.max(1, Math.floor(data.length / 4 / 4096));
    out.pixels = [];
    for (let i = 0; i < data.length / 4; i += step) out.pixels.push(Math.round(lum(4 * i)));
    return out;
  }, at);
}

async function waitFrames(page, after) {
  await page.waitForFunction((n) => window.relightPage.frames > n && window.relightPage.ready, after, { timeout: 30000 });
}

async function main() {
  const server = await startServer();
  let browser;
  try {
    // ---- set-up through the CLI
    const id = lastLine(cli(server, "upload", "builtin:cornell_box", "--patches", args.patches, "--wait"));
    check(/^[0-9a-f]{16,}$/.test(id), `upload printed a scene id: ${id}`);
    cli(server, "grid", id, "add", "--workplane", "0.4", "--up", "y", "--spacing", "0.05", "--name", "desk");
    const layout = join(tmp, "layout.csv");
    writeFileSync(layout, "name,circuit,photometry,x,y,z\nlamp,accent,isotropic:0.1,0.45,0.5,0.12\n");
    cli(server, "luminaires", id, layout, "--up", "y");

    browser = await chromium.launch({
      executablePath: args.chromium,
      args: [
        "--no-sandbox",
        "--disable-gpu",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
      ],
    });
    const context = await browser.newContext({ viewport: { width: 1200, height: 760 } });
    const page = await context.newPage();
    const consoleErrors = [];
    page.on("pageerror", (e) => consoleErrors.push(String(e)));
    page.on("console", (m) => m.type() === "error" && consoleErrors.push(m.text()));
    const base = `http://127.0.0.1:${server.http}/`;

    // ---- 1. a wrong token: an authentication error, no scenes
    await page.goto(base);
    await page.fill("#token", "wrong-token");
    await page.click("#connect");
    await page.waitForFunction(() => window.relightPage.error?.code === 16, null, { timeout: 10000 });
    const errorText = await page.textContent("#error");
    check(/Authentication failed/.test(errorText) && (await page.isVisible("#error")), `auth error shown: ${errorText}`);
    check((await page.locator("#scenes li[data-scene-id]").count()) === 0, "no scenes listed with a wrong token");

    // ---- 2. the right token: the Cornell box is listed, READY
    await page.fill("#token", TOKEN);
    await page.click("#connect");
    const item = page.locator(`#scenes li[data-scene-id="${id}"]`);
    await item.waitFor({ timeout: 10000 });
    check((await item.getAttribute("data-state")) === "READY", "the scene is listed READY");
    check((await item.textContent()).includes("cornell_box"), "the scene's name is listed");
    check(!(await page.isVisible("#error")), "the error is cleared once authenticated");

    // ---- 3. /?scene=ID draws it without a click (the token is kept for the tab)
    await page.goto(`${base}?scene=${id}`);
    await waitFrames(page, 0);
    const lightAt = await page.evaluate(() => window.relightPage.project(0.278, 0.548, 0.2795));
    const first = await canvasBrightness(page, lightAt);
    check(first.mean > 10 && first.colours > 16, `the canvas is drawn (mean ${first.mean.toFixed(1)}, ${first.colours} colours)`);
    check(first.spot > 1.5 * first.mean, `the light is brighter than the room (${first.spot?.toFixed(1)} vs mean ${first.mean.toFixed(1)})`);
    const controls = await page.locator("#controls .control").evaluateAll((els) => els.map((e) => `${e.dataset.kind}:${e.dataset.name}`));
    check(
      ["group:ceiling_light", "circuit:accent", "luminaire:lamp"].every((c) => controls.includes(c)),
      `a control per group, circuit and luminaire: ${controls}`,
    );

    // ---- 4. a slider move: pixels change, Em matches the server's answer
    const emBefore = Number(await page.getAttribute('#grids tr[data-grid="desk"]', "data-em"));
    const frames = await page.evaluate(() => window.relightPage.frames);
    await page.locator('#controls .control[data-name="ceiling_light"] .level').fill("30");
    await waitFrames(page, frames);
    const dimmed = await canvasBrightness(page, null);
    const changed = dimmed.pixels.filter((v, i) => Math.abs(v - first.pixels[i]) > 2).length;
    check(changed > 0.2 * dimmed.pixels.length && dimmed.mean < first.mean, `dimming changed the picture (${changed} of ${dimmed.pixels.length} samples; mean ${first.mean.toFixed(1)} -> ${dimmed.mean.toFixed(1)})`);
    const shownEm = Number(await page.textContent('#grids tr[data-grid="desk"] .em'));
    const answer = lastLine(
      cli(server, "illuminance", id, "--grid", "desk", "--group", "ceiling_light=0.3", "--circuit", "accent=1", "-o", join(tmp, "desk.csv")),
    );
    const serverEm = Number(answer.match(/Em=([0-9.eE+-]+)/)[1]);
    check(Math.abs(shownEm - serverEm) <= 0.01 * serverEm, `displayed Em ${shownEm} lx within 1 % of the server's ${serverEm} lx`);
    check(shownEm < emBefore, `Em fell when dimmed (${emBefore} -> ${shownEm})`);

    // ---- 5. a drag: input event -> drawn frame
    await page.evaluate(() => {
      window.relightPage.latency.length = 0;
      window.relightPage.answered.length = 0;
    });
    const slider = page.locator('#controls .control[data-name="accent"] .level');
    const box = await slider.boundingBox();
    const y = box.y + box.height / 2;
    await page.mouse.move(box.x + box.width - 4, y);
    await page.mouse.down();
    const moves = Number(args.moves);
    for (let i = 0; i < moves; ++i) {
      const t = (i % 40) / 40;
      const x = box.x + 4 + (box.width - 8) * (i % 80 < 40 ? 1 - t : t);
      await page.mouse.move(x, y);
      await page.waitForTimeout(16);
    }
    await page.mouse.up();
    await page.waitForFunction(() => !window.relightPage.busy, null, { timeout: 10000 });
    await page.waitForTimeout(100);
    const { latency, answered, frameMs } = await page.evaluate(async () => {
      // The display's frame interval, from 30 animation frames.
      const t0 = await new Promise(requestAnimationFrame);
      let t = t0;
      for (let i = 0; i < 30; ++i) t = await new Promise(requestAnimationFrame);
      return { latency: window.relightPage.latency, answered: window.relightPage.answered, frameMs: (t - t0) / 30 };
    });
    check(latency.length >= moves / 2, `the drag's inputs were answered (${latency.length} of ${moves})`);
    const ms = (v) => `${v.toFixed(1)} ms`;
    console.log(
      `page_test: ${latency.length} slider inputs on the ${args.patches}-patch Cornell box (frame interval ${ms(frameMs)}): ` +
        `input -> answer p50 ${ms(percentile(answered, 0.5))} p99 ${ms(percentile(answered, 0.99))}; ` +
        `input -> drawn frame p50 ${ms(percentile(latency, 0.5))} p99 ${ms(percentile(latency, 0.99))} max ${ms(Math.max(...latency))}`,
    );

    await page.screenshot({ path: join(artifacts, "page-dragged.png") });

    const solves = await page.evaluate(() => window.relightPage.measureSolves(50));
    console.log(
      `page_test: 50 Solves one after another from the page: round trip p50 ${ms(percentile(solves.roundTrip, 0.5))} ` +
        `p99 ${ms(percentile(solves.roundTrip, 0.99))}, server p50 ${ms(percentile(solves.server, 0.5))}`,
    );

    // ---- 6. upload from the page: the same id as the CLI's
    const objDir = join(here, "data");
    const pageUpload = page.locator("#upload-files");
    await page.click("#upload summary");
    await pageUpload.setInputFiles([join(objDir, "room.obj"), join(objDir, "room.mtl")]);
    await page.fill("#upload-patches", "300");
    await page.click("#upload-button");
    await page.waitForFunction(() => document.querySelector("#upload-status").dataset.sceneId, null, { timeout: 20000 });
    const pageId = await page.getAttribute("#upload-status", "data-scene-id");
    const cliId = lastLine(cli(server, "upload", join(objDir, "room.obj"), "--patches", "300"));
    check(pageId === cliId, `the page's upload has the CLI's scene id (${pageId} vs ${cliId})`);
    // Listed, and followed (WatchScene) until READY; then the page opens it.
    await page.locator(`#scenes li[data-scene-id="${pageId}"][data-state="READY"]`).waitFor({ timeout: 20000 });
    await page.waitForFunction((id) => window.relightPage.sceneId === id && window.relightPage.ready, pageId, { timeout: 20000 });

    // ---- 7. the screenshot, of the Cornell box with its grid, orbited to look down on the grid
    await page.goto(`${base}?scene=${id}`);
    await waitFrames(page, 0);
    await page.locator('#controls .control[data-name="ceiling_light"] .level').fill("60");
    await waitFrames(page, 1);
    const view = await page.locator("#view").boundingBox();
    await page.mouse.move(view.x + view.width / 2, view.y + view.height / 2);
    await page.mouse.down();
    for (let i = 1; i <= 10; ++i) await page.mouse.move(view.x + view.width / 2, view.y + view.height / 2 + 6 * i);
    await page.mouse.up();
    await page.waitForTimeout(200);
    await page.screenshot({ path: join(artifacts, "page.png") });
    check(consoleErrors.length === 0, `no errors in the browser console: ${consoleErrors.join("; ")}`);
    console.log(`page_test: ${checks} checks passed; screenshot ${join(artifacts, "page.png")}`);
  } finally {
    await browser?.close();
    server.proc.removeAllListeners("exit");
    server.proc.kill("SIGTERM");
    await new Promise((r) => server.proc.once("exit", r));
    rmSync(tmp, { recursive: true, force: true });
  }
}

main().catch((e) => {
  console.error(`page_test: FAIL: ${e.message}`);
  process.exit(1);
});
