// Builds the page into one folder relightd serves (--http-root): generates
// the relight.v1 messages from proto/ with protoc-gen-es, bundles
// src/main.js with its npm packages into app.js (esbuild), and copies
// index.html and style.css. CMake runs this (client/web/CMakeLists.txt):
//
//   node build.mjs --protoc PROTOC --proto-dir DIR --out DIR
//
// Nothing generated is checked in; the output is self-contained (no network
// at run time).
import { execFileSync } from "node:child_process";
import { copyFileSync, mkdirSync, rmSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { parseArgs } from "node:util";
import * as esbuild from "esbuild";

const here = dirname(fileURLToPath(import.meta.url));
const { values: args } = parseArgs({
  options: {
    protoc: { type: "string", default: "protoc" },
    "proto-dir": { type: "string", default: resolve(here, "../../proto") },
    out: { type: "string" },
  },
});
if (!args.out) {
  console.error("usage: node build.mjs --out DIR [--protoc PROTOC] [--proto-dir DIR]");
  process.exit(2);
}
const out = resolve(args.out);
const gen = join(out, "..", "web-gen");
rmSync(gen, { recursive: true, force: true });
mkdirSync(gen, { recursive: true });
mkdirSync(out, { recursive: true });

execFileSync(
  args.protoc,
  [
    `-I${args["proto-dir"]}`,
    `--plugin=protoc-gen-es=${join(here, "node_modules/.bin/protoc-gen-es")}`,
    `--es_out=${gen}`,
    "--es_opt=target=js",
    join(args["proto-dir"], "relight/v1/relight.proto"),
  ],
  { stdio: "inherit" },
);

// `import ... from "@relight/proto"` is the generated module.
const protoModule = {
  name: "relight-proto",
  setup(build) {
    build.onResolve({ filter: /^@relight\/proto$/ }, () => ({ path: join(gen, "relight/v1/relight_pb.js") }));
  },
};

await esbuild.build({
  entryPoints: [join(here, "src/main.js")],
  bundle: true,
  format: "esm",
  target: ["chrome111", "firefox115", "safari16"],
  minify: true,
  sourcemap: true,
  outfile: join(out, "app.js"),
  plugins: [protoModule],
  // The generated code imports the runtime from node_modules next to this file.
  nodePaths: [join(here, "node_modules")],
  logLevel: "warning",
});
for (const f of ["index.html", "style.css"]) copyFileSync(join(here, f), join(out, f));
console.log(`web page built in ${out}`);
