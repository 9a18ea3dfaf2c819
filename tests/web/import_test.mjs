// Tests of the page's importers (client/web/src/import/): OBJ + MTL + groups
// (obj.js), the UploadScene stream (upload.js) and luminaire layouts
// (layout.js). The page must upload what `relight upload` uploads, bit for
// bit, because the server's scene id is a content hash of the scene: the
// expectations here are the C++ client's (client/scene_import.cc,
// client/layout_file.cc, client/client.cc), worked out by hand from its code
// or its own tests (tests/client/scene_import_test.cc, layout_file_test.cc),
// and, where marked, measured from relight_client itself.
//
//   node tests/web/import_test.mjs
//
// Plain Node 20 (node:test, node:assert), no packages. One test also
// serializes the requests with protobuf-es and compares them with the bytes
// the C++ client sends; it needs the page's npm packages and the generated
// relight_pb.js (RELIGHT_WEB_PB; CTest sets it) and is skipped, visibly,
// without them.
import assert from "node:assert/strict";
import { existsSync, mkdtempSync, readFileSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { test } from "node:test";
import { fileURLToPath, pathToFileURL } from "node:url";

import { ImportError, TRIANGLE, importNotes, importObj, splitLines } from "../../client/web/src/import/obj.js";
import { OBJ_UP, parseLayout, parseUpAxis } from "../../client/web/src/import/layout.js";
import { defaultSceneName, uploadRequests } from "../../client/web/src/import/upload.js";
import { formatG9, fromChars, tinyobjReal } from "../../client/web/src/import/numbers.js";

const here = dirname(fileURLToPath(import.meta.url));
const repo = join(here, "..", "..");
const dataDir = join(repo, "tests", "client", "data");
const T = TRIANGLE;
const f32 = Math.fround;

/** A readFile over a map of picked files (by base name, as a browser gives them). */
const picked = (files) => (name) => files[name];
/** The fixtures of tests/client/data as picked files. */
const fixture = (name) => readFileSync(join(dataDir, name), "utf8");
const fixtures = (...names) => Object.fromEntries(names.map((n) => [n, fixture(n)]));

/** The 5 values of face i. */
const face = (r, i) => Array.from(r.faces.subarray(5 * i, 5 * i + 5));

/** Asserts importObj throws an ImportError with exactly this message (and code). */
function throwsImport(fn, message, code = "INVALID_ARGUMENT") {
  assert.throws(fn, (e) => {
    assert.ok(e instanceof ImportError, `not an ImportError: ${e}`);
    assert.equal(e.message, message);
    assert.equal(e.code, code);
    return true;
  });
}

/** The C++ test's unit square (4 vertices) plus `faces`, with a one-material MTL. */
function square(faces, mtl = "newmtl grey\nKd 0.5 0.5 0.5\n", extra = {}) {
  const obj = "mtllib sq.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl grey\n" + faces;
  return () => importObj(obj, { objName: "sq.obj", readFile: picked({ "sq.mtl": mtl, ...extra }) });
}

// ---------------------------------------------------------------- room.obj

test("room.obj: surfaces, emitter groups, faces and vertices as the C++ import", () => {
  const r = importObj(fixture("room.obj"), {
    objName: "room.obj",
    readFile: picked(fixtures("room.mtl", "room.groups")),
  });
  // `relight upload room.obj` prints "uploading room: 4 surfaces, 9 faces,
  // 15 vertices" and "emitter groups from room.groups".
  assert.equal(r.surfaces.length, 4); // unused_white (Kd 1, out of range) is dropped unchecked
  assert.equal(r.numFaces, 9);
  assert.equal(r.vertices.length, 15 * 3);
  assert.ok(r.vertices instanceof Float32Array);
  assert.ok(r.faces instanceof Uint32Array);
  assert.deepEqual(importNotes(r), ["emitter groups from room.groups"]);
  assert.equal(r.groupsFile, "room.groups");
  assert.equal(r.quadsSplit, 0);
  assert.equal(r.polygonsTriangulated, 0);
  assert.deepEqual(r.warnings, []);

  assert.deepEqual(r.surfaces, [
    { name: "white", reflectance: { r: f32(0.7), g: f32(0.7), b: f32(0.7) }, emission: { r: 0, g: 0, b: 0 }, emitterGroup: "" },
    { name: "red", reflectance: { r: f32(0.6), g: f32(0.1), b: f32(0.1) }, emission: { r: 0, g: 0, b: 0 }, emitterGroup: "" },
    // NAME@GROUP in the MTL
    { name: "ceiling_light", reflectance: { r: f32(0.8), g: f32(0.8), b: f32(0.8) }, emission: { r: 20, g: 18, b: 15 }, emitterGroup: "ceiling" },
    // room.groups: "desk_lamp desk"
    { name: "desk_lamp", reflectance: { r: 0.5, g: 0.5, b: 0.5 }, emission: { r: 5, g: 5, b: 4 }, emitterGroup: "desk" },
  ]);
  assert.deepEqual(Array.from(r.faces), [
    0, 0, 1, 2, 3, // floor quad
    0, 4, 7, 6, 5, // ceiling quad
    1, 0, 4, 5, 1, // red wall, v//n tokens
    0, 3, 2, 6, 7,
    0, 0, 3, 7, 4,
    0, 1, 5, 6, T, // a triangle
    0, 1, 6, 2, T, // relative indices -14 -9 -13 after 15 vertices
    2, 8, 9, 10, 11, // the light quad
    3, 12, 13, 14, T,
  ]);
  // Positions as written (metres), as floats: "2.999" is 2 + 9*0.1 + 9*0.01 +
  // 9*0.001 in tinyobjloader's arithmetic, which rounds to the same float.
  assert.equal(r.vertices[3 * 8 + 1], f32(2.999));
  assert.deepEqual(Array.from(r.vertices.subarray(0, 9)), [0, 0, 0, 0, 0, 5, 4, 0, 5]);
});

test("room.obj by group: one surface per object", () => {
  const r = importObj(fixture("room.obj"), {
    objName: "room.obj",
    readFile: picked(fixtures("room.mtl", "room.groups")),
    naming: "group",
  });
  assert.deepEqual(r.surfaces.map((s) => s.name), ["room", "left_wall", "walls", "ceiling_light", "desk_lamp"]);
  assert.equal(r.surfaces[3].emitterGroup, "ceiling");
  assert.equal(r.surfaces[4].emitterGroup, "desk");
});

test("room.obj in cm: positions scaled by 0.01 in double, then rounded to float", () => {
  const r = importObj(fixture("room.obj"), { objName: "room.obj", readFile: picked(fixtures("room.mtl")), unit: "cm" });
  assert.equal(r.vertices[5], f32(5 * 0.01));
  assert.equal(r.vertices[3 * 8 + 1], f32(2.999 * 0.01));
  assert.equal(r.groupsFile, ""); // room.groups not picked: no side file
  assert.equal(r.surfaces[3].emitterGroup, "");
});

test("the fixtures' errors, as the C++ reports them", () => {
  const read = picked(fixtures("room.mtl", "kd_range.mtl"));
  const imp = (name) => () => importObj(fixture(name), { objName: name, readFile: read });
  throwsImport(imp("empty.obj"), "empty.obj:1: end of file: no faces (0 vertices)");
  throwsImport(imp("garbage.obj"),
    'garbage.obj:5: unknown or unsupported statement "this" (relight reads v, f, o, g, usemtl, mtllib)');
  throwsImport(imp("index_range.obj"), "index_range.obj:7: face 2: vertex index 99 is out of range [1, 3]");
  throwsImport(imp("kd_range.obj"), 'kd_range.mtl:6: material "hot_pink": Kd 1.2 0.5 0.5 is outside [0, 1)');
  throwsImport(imp("missing_mtl.obj"),
    'missing_mtl.obj:2: mtllib "nothere.mtl": cannot read nothere.mtl: not among the picked files', "NOT_FOUND");
  throwsImport(imp("undefined_material.obj"), 'undefined_material.obj:8: usemtl "blue": not defined in room.mtl');
});

// ------------------------------------------------------------------- faces

test("quads: planar and convex kept; non-planar split on the shorter diagonal; concave through the reflex corner", () => {
  const kept = square("f 1 2 3 4\n")();
  assert.deepEqual(face(kept, 0), [0, 0, 1, 2, 3]);
  assert.equal(kept.quadsSplit, 0);

  // C++ NonPlanarQuadIsSplitAlongTheShorterDiagonal: v5 = (1.2, 1, 0.01).
  const off = square("v 1.2 1 0.01\nf 1 2 5 4\n")();
  assert.equal(off.quadsSplit, 1);
  assert.deepEqual(Array.from(off.faces), [0, 0, 1, 3, T, 0, 1, 4, 3, T]);

  // C++ ConcaveQuadIsSplitThroughItsReflexVertex: v5 = (0.3, 0.3, 0).
  const concave = square("v 0.3 0.3 0\nf 1 2 5 4\n")();
  assert.equal(concave.quadsSplit, 1);
  assert.deepEqual(Array.from(concave.faces), [0, 0, 1, 4, T, 0, 0, 4, 3, T]);
  assert.deepEqual(importNotes(concave), ["1 non-planar or non-convex quads split"]);
});

test("quad planarity threshold: 1e-5 of the longer diagonal, in double", () => {
  // (0,0,0) (1,0,0) (1,1,h) (0,1,0): Newell normal (-h, -h, 2), centroid
  // (0.5, 0.5, h/4); every corner is h/2 / sqrt(4 + 2h^2) ~ h/4 off the mean
  // plane, and the longer diagonal is sqrt(2 + h^2): kept while
  // h/4 <= 1e-5 * sqrt(2), i.e. h <= 5.657e-5.
  const quad = (h) => square(`v 1 1 ${h}\nf 1 2 5 4\n`)();
  const below = quad("5.6e-5");
  assert.equal(below.quadsSplit, 0);
  assert.deepEqual(face(below, 0), [0, 0, 1, 4, 3]);
  const above = quad("5.7e-5");
  assert.equal(above.quadsSplit, 1);
  // Both diagonals leave the triangles facing +z; 1-3 (sqrt 2) is shorter
  // than 0-2 (sqrt(2 + h^2)).
  assert.deepEqual(Array.from(above.faces), [0, 0, 1, 3, T, 0, 1, 4, 3, T]);
});

test("polygons: fanned from the first vertex, collinear triangles dropped, non-convex an error", () => {
  const mtl = { "n.mtl": "newmtl grey\nKd 0.5 0.5 0.5\n" };
  const pentagon = importObj("mtllib n.mtl\nusemtl grey\nv 0 0 0\nv 2 0 0\nv 3 1 0\nv 1 2 0\nv -1 1 0\nf 1 2 3 4 5\n",
    { objName: "ngon.obj", readFile: picked(mtl) });
  assert.equal(pentagon.polygonsTriangulated, 1);
  assert.deepEqual(Array.from(pentagon.faces), [0, 0, 1, 2, T, 0, 0, 2, 3, T, 0, 0, 3, 4, T]);
  assert.deepEqual(importNotes(pentagon), ["1 polygons triangulated"]);

  // A square with an extra vertex (5) mid-edge: triangle (1 5 2) has no area.
  const tjunction = square("v 0.5 0 0\nf 1 5 2 3 4\n")();
  assert.deepEqual(Array.from(tjunction.faces), [0, 0, 1, 2, T, 0, 0, 2, 3, T]);

  throwsImport(
    () => importObj("mtllib s.mtl\nusemtl grey\nv 0 0 0\nv 1 1.5 0\nv 2 0 0\nv 2 2 0\nv 0 2 0\nf 1 3 2 4 5\n",
      { objName: "star.obj", readFile: picked({ "s.mtl": mtl["n.mtl"] }) }),
    "star.obj:8: face 1: polygon with 5 vertices is not convex (fan triangulation from its first vertex " +
      "would overlap); triangulate it in the exporter");
});

test("vertex references: negative, forward, v/t/n forms; and their errors", () => {
  // Relative indices count back from the vertices defined so far (4 here).
  const rel = square("f -4 -3 -2\nf 1/1/1 2//1 3/1\n")();
  assert.deepEqual(Array.from(rel.faces), [0, 0, 1, 2, T, 0, 0, 1, 2, T]);
  // A positive index may name a vertex defined later in the file.
  assert.deepEqual(face(square("f 1 2 5\nv 1 2 0\n")(), 0), [0, 0, 1, 4, T]);

  throwsImport(square("f 1 2\n"), "sq.obj:7: face 1: 2 vertices, at least 3 needed");
  throwsImport(square("f 1 0 3\n"),
    'sq.obj:7: face 1: "0" is not a vertex reference (v, v/t, v//n or v/t/n; indices are non-zero integers)');
  throwsImport(square("f 1 2 -5\n"),
    "sq.obj:7: face 1: relative vertex index -5 reaches before the first vertex (4 so far)");
  throwsImport(square("f 1 2/ 3\n"),
    'sq.obj:7: face 1: "2/" is not a vertex reference (v, v/t, v//n or v/t/n; indices are non-zero integers)');
  throwsImport(square("f 1 2 3\nf 1 3 9\n"), "sq.obj:8: face 2: vertex index 9 is out of range [1, 4]");
  throwsImport(square("l 1 0\nf 1 2 3\n"), 'sq.obj:7: line: "0" is not a vertex reference');
  throwsImport(square(`f ${Array.from({ length: 256 }, () => 1).join(" ")}\n`),
    "sq.obj:7: face 1: 256 vertices, at most 255 supported");
});

// --------------------------------------------------------------- statements

test("statement errors name file, line and element", () => {
  const v = (line) => () => importObj(`${line}\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n`, { objName: "v.obj" });
  throwsImport(v("v 1 nan 0"), 'v.obj:1: vertex 1: "nan" is not a finite number');
  throwsImport(v("v 1.5x 0 0"), 'v.obj:1: vertex 1: "1.5x" is not a finite number');
  throwsImport(v("v 1 2"), "v.obj:1: vertex 1: expected x y z [w] or x y z r g b, got 2 values");
  throwsImport(v("v 4e38 0 0"), "v.obj:1: vertex 1: coordinate 4e+38 does not fit a float");
  // from_chars reports an underflow to zero as out of range, too.
  throwsImport(v("v 1e-400 0 0"), 'v.obj:1: vertex 1: "1e-400" is not a finite number');
  throwsImport(v("usemtl"), "v.obj:1: usemtl without a material name");
  throwsImport(v("mtllib"), "v.obj:1: mtllib without a file name");
  throwsImport(v("vw 1 0 0.5"),
    'v.obj:1: unknown or unsupported statement "vw" (relight reads v, f, o, g, usemtl, mtllib)');
  // Ignored statements pass.
  assert.equal(v("vn 0 0 1\nvt 0 0\ns off\np 1\n# comment")().numFaces, 1);
  // mm: 4e38 mm fits a float as metres.
  assert.equal(importObj("v 4e38 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", { unit: "mm" }).vertices[0], f32(4e38 * 0.001));
});

test("line ends: \\r\\n and a lone \\r end lines; a byte order mark is skipped", () => {
  throwsImport(() => importObj("\uFEFFv 0 0 0\r\nv 1 0 0\r\nv 0 1 0\rf 1 2 3\r\nf 1 2 x\r\n", { objName: "dos.obj" }),
    'dos.obj:5: face 2: "x" is not a vertex reference (v, v/t, v//n or v/t/n; indices are non-zero integers)');
  assert.deepEqual(splitLines("a\r\nb\rc\n\nd"), ["a", "b", "c", "", "d"]);
  assert.deepEqual(splitLines("a\n"), ["a"]);
});

test("faces without a material: one surface per group, 0.5 grey, no emission", () => {
  const r = importObj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\ng plinth\nf 1 3 4\n");
  assert.deepEqual(r.surfaces, [
    { name: "default", reflectance: { r: 0.5, g: 0.5, b: 0.5 }, emission: { r: 0, g: 0, b: 0 }, emitterGroup: "" },
    { name: "plinth", reflectance: { r: 0.5, g: 0.5, b: 0.5 }, emission: { r: 0, g: 0, b: 0 }, emitterGroup: "" },
  ]);
  assert.deepEqual(Array.from(r.faces), [0, 0, 1, 2, T, 1, 0, 2, 3, T]);
});

test("group naming: GROUP/MATERIAL when a group uses several materials; o and g names", () => {
  const mtl = "newmtl grey\nKd 0.5 0.5 0.5\nnewmtl dark\nKd 0.1 0.1 0.1\n";
  const r = square("g tile\nf 1 2 3\nusemtl dark\nf 1 3 4\n", mtl)();
  assert.deepEqual(r.surfaces.map((s) => s.name), ["grey", "dark"]);
  const byGroup = importObj("mtllib sq.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl grey\ng tile\nf 1 2 3\nusemtl dark\nf 1 3 4\n" +
    "o  a  b \nf 1 2 4\ng c   d\nf 2 3 4\ng\nf 1 2 3\n", { objName: "sq.obj", readFile: picked({ "sq.mtl": mtl }), naming: "group" });
  // `o` keeps the rest of the line (trimmed), `g` joins its names with one
  // space; a bare `g` leaves the group (MATERIAL again).
  assert.deepEqual(byGroup.surfaces.map((s) => s.name), ["tile/grey", "tile/dark", "a  b", "c d", "dark"]);
});

// -------------------------------------------------------------------- MTL

test("MTL values and errors", () => {
  throwsImport(square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.5 0.5\nKe 1 -2 1\n"),
    'sq.mtl:3: material "grey": Ke 1 -2 1 is negative or not finite (lm/m^2)');
  // Checked as the float the wire carries: 0.999999999 rounds to 1.
  throwsImport(square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.999999999 0.5\n"),
    'sq.mtl:2: material "grey": Kd 0.5 0.999999999 0.5 is outside [0, 1)');
  throwsImport(square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.5\n"),
    'sq.mtl:2: material "grey": Kd needs 3 numbers (r g b), got 2 values');
  throwsImport(square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.5 O.5\n"),
    'sq.mtl:2: material "grey": Kd: "O.5" is not a finite number');
  throwsImport(square("f 1 2 3\n", "Kd 0.5 0.5 0.5\nnewmtl grey\n"), "sq.mtl:1: Kd before the first newmtl");
  throwsImport(square("f 1 2 3\n", "newmtl  \n"), "sq.mtl:1: newmtl without a material name");
  throwsImport(square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.5 0.5\n\nnewmtl grey\n"),
    'sq.mtl:4: material "grey" is already defined at sq.mtl:1');
  // Ke: a float infinity is not finite.
  throwsImport(square("f 1 2 3\n", "newmtl grey\nKe 1e39 0 0\n"),
    'sq.mtl:2: material "grey": Ke 1e+39 0 0 is negative or not finite (lm/m^2)');

  // A missing Kd or Ke is 0; Ke is the emission as a float.
  const r = square("f 1 2 3\n", "newmtl grey\nKe 12.5 0 3\n")();
  assert.deepEqual(r.surfaces[0].reflectance, { r: 0, g: 0, b: 0 });
  assert.deepEqual(r.surfaces[0].emission, { r: 12.5, g: 0, b: 3 });
});

test("MTL: tinyobjloader's map_Kd default and d/Tr warning", () => {
  // map_Kd without a Kd gives Kd 0.6, but only while no Kd appeared earlier
  // in the file (LoadMtl's has_kd is never reset per material).
  const first = square("f 1 2 3\n", "newmtl grey\nmap_Kd grey.png\n")();
  assert.deepEqual(first.surfaces[0].reflectance, { r: f32(0.6), g: f32(0.6), b: f32(0.6) });
  const later = square("f 1 2 3\n", "newmtl a\nKd 0.1 0.1 0.1\nnewmtl grey\nmap_Kd grey.png\n")();
  assert.deepEqual(later.surfaces[0].reflectance, { r: 0, g: 0, b: 0 });
  const overridden = square("f 1 2 3\n", "newmtl grey\nmap_Kd grey.png\nKd 0.25 0.25 0.25\n")();
  assert.equal(overridden.surfaces[0].reflectance.r, 0.25);

  const warned = square("f 1 2 3\n", "newmtl  grey\nKd 0.5 0.5 0.5\nd 1\nTr 0\n")();
  // LoadMtl's own name for the material keeps the extra blank after newmtl.
  assert.deepEqual(warned.warnings, [
    'sq.mtl: Both `d` and `Tr` parameters defined for " grey". Use the value of `d` for dissolve (line 4 in .mtl.)',
  ]);
  assert.deepEqual(importNotes(warned), [`warning: ${warned.warnings[0]}`]);
});

test("mtllib: every file, each once, found by base name; errors list the files", () => {
  const files = { "a.mtl": "newmtl a\nKd 0.1 0.2 0.3\n", "b.mtl": "# no materials\n", "c.mtl": "newmtl c\nKd 0.4 0.5 0.6\n" };
  // A name repeated later is read once; "mats/a.mtl" and a Windows path find
  // the picked files by their base names.
  const obj = "mtllib mats/a.mtl b.mtl\nmtllib C:\\scenes\\c.mtl mats/a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl c\nf 1 2 3\nusemtl a\nf 1 2 3\n";
  const r = importObj(obj, { objName: "m.obj", readFile: picked(files) });
  assert.deepEqual(r.surfaces.map((s) => [s.name, s.reflectance.g]), [["c", f32(0.5)], ["a", f32(0.2)]]);
  throwsImport(() => importObj(obj.replace("usemtl c", "usemtl d"), { objName: "m.obj", readFile: picked(files) }),
    'm.obj:6: usemtl "d": not defined in mats/a.mtl, b.mtl, C:\\scenes\\c.mtl');
  throwsImport(() => importObj("v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl grey\nf 1 2 3\n", { objName: "bare.obj" }),
    'bare.obj:4: usemtl "grey": no mtllib is given');
});

// ---------------------------------------------------- surfaces and groups

test("NAME@GROUP materials, surface name collisions", () => {
  const mtl = "newmtl grey@a\nKd 0.5 0.5 0.5\nnewmtl lamp@b\nnewmtl grey@b\n";
  const obj = "mtllib sq.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl grey@a\nf 1 2 3\nusemtl grey@b\nf 1 3 4\n";
  throwsImport(() => importObj(obj, { objName: "sq.obj", readFile: picked({ "sq.mtl": mtl }) }),
    'sq.obj:9: surface name "grey" of material "grey@b" (sq.mtl:4) is already the name of material "grey@a" (sq.mtl:1)');
  throwsImport(square("f 1 2 3\n", "newmtl grey@\n"), 'sq.mtl:1: material "grey@": NAME@GROUP needs a non-empty name and group');
  // The last '@' splits.
  const r = importObj(obj.replace("usemtl grey@b\nf 1 3 4\n", ""),
    { objName: "sq.obj", readFile: picked({ "sq.mtl": "newmtl a@b@c\nnewmtl grey@a\n" }) });
  assert.deepEqual([r.surfaces[0].name, r.surfaces[0].emitterGroup], ["grey", "a"]);
  // Group "wall" has faces without a material (surface "wall") and with
  // material "wall": by material that is a second surface "wall".
  const wallObj = "mtllib w.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\ng wall\nf 1 2 3\nusemtl wall\nf 1 2 3\n";
  const wallMtl = picked({ "w.mtl": "newmtl wall\n" });
  throwsImport(() => importObj(wallObj, { objName: "w.obj", readFile: wallMtl }),
    'w.obj:8: surface name "wall" of material "wall" (w.mtl:1) is already the name of the faces without a ' +
      'material in group "wall" (w.obj:6)');
  // By group, the group uses two "materials" (none and wall): GROUP/MATERIAL.
  const byGroup = importObj(wallObj, { objName: "w.obj", readFile: wallMtl, naming: "group" });
  assert.deepEqual(byGroup.surfaces.map((s) => s.name), ["wall", "wall/wall"]);
});

test("the groups side file: default <obj>.groups, explicit name, and its errors", () => {
  const mtl = "newmtl grey\nKd 0.5 0.5 0.5\nnewmtl lamp@ceiling\n";
  const withGroups = (groups, groupsName) => importObj(
    "mtllib sq.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl grey\nf 1 2 3\n",
    { objName: "sq.obj", readFile: picked({ "sq.mtl": mtl, "sq.groups": groups, "other.groups": "grey other\n" }), groupsName });
  const r = withGroups("grey walls  # trailing comment\n");
  assert.equal(r.surfaces[0].emitterGroup, "walls");
  assert.equal(r.groupsFile, "sq.groups");
  assert.equal(withGroups("grey walls\n", "other.groups").surfaces[0].emitterGroup, "other");
  throwsImport(() => withGroups("", "absent.groups"), "cannot read absent.groups: not among the picked files", "NOT_FOUND");
  throwsImport(() => withGroups("# comment\ngrey walls\nlamp@ceiling desk\n"),
    'sq.groups:3: material "lamp@ceiling": group "desk" contradicts the group "ceiling" in its name');
  throwsImport(() => withGroups("blue walls\n"), 'sq.groups:1: material "blue": not defined in sq.mtl');
  throwsImport(() => withGroups("grey\n"), 'sq.groups:1: expected "MATERIAL GROUP", got 1 fields');
  throwsImport(() => withGroups("grey a\ngrey a\n"), 'sq.groups:2: material "grey" is already assigned at line 1');
  assert.equal(withGroups("lamp@ceiling ceiling\n").groupsFile, "sq.groups"); // agreeing is fine
});

test("options the CLI refuses", () => {
  throwsImport(() => importObj("", { unit: "inch" }), 'unknown length unit "inch" (m, cm or mm)');
  throwsImport(() => importObj("", { naming: "object" }), "surfaces object: expected material or group");
});

// ---------------------------------------------------------------- numbers

test("positions by tinyobjloader's arithmetic, not a correctly rounded parse (measured from relight_client)", () => {
  // tinyobjloader sums digit * 10^-k in double; for these tokens (float
  // midpoints) that lands on the other side of the tie, and the C++ client
  // sends 3f9f11b3 41486abb 411fe1f3 (relight_client's ImportObjFile, the
  // CI's build) where a correctly rounded parse would give ...b2 ...bc ...f2.
  const r = importObj("v 1.2427275776863098 12.526057720184326 9.9926629066467285\nv 0 0 0\nv 0 1 0\nf 1 2 3\n");
  const bits = new Uint32Array(r.vertices.buffer, 0, 3);
  assert.deepEqual(Array.from(bits, (b) => b.toString(16)), ["3f9f11b3", "41486abb", "411fe1f3"]);
  const naive = new Uint32Array(new Float32Array([1.2427275776863098, 12.526057720184326, 9.9926629066467285]).buffer);
  assert.notDeepEqual(Array.from(naive), Array.from(bits));
});

test("tinyobjReal: tinyobjloader's tryParseDouble step for step", () => {
  assert.equal(tinyobjReal("0.1"), 0.1); // 0 + 1 * 0.1 (its table)
  assert.equal(tinyobjReal("2.999"), 2 + 9 * 0.1 + 9 * 0.01 + 9 * 0.001);
  assert.equal(tinyobjReal("0.123456789"),
    [0.1, 0.01, 0.001, 0.0001, 0.00001, 0.000001, 0.0000001, 1e-8, 1e-9].reduce((m, p, k) => m + (k + 1) * p, 0));
  // 1.5e-3: 1.5 * 5^-3 * 2^-3.
  assert.equal(tinyobjReal("1.5e-3"), 1.5 * 0.008 * 0.125);
  assert.equal(tinyobjReal("+.5"), 0.5);
  assert.equal(tinyobjReal("5."), 5);
  assert.ok(Object.is(tinyobjReal("-0"), -0));
  // 0e999: 0 * 5^999 = 0 * inf, NaN, as in C.
  assert.ok(Number.isNaN(tinyobjReal("0e999")));
  assert.equal(tinyobjReal("1e99999999999"), null); // exponent overflow: tinyobjloader fails (uses 0)
});

test("formatG9: printf %.9g", () => {
  assert.equal(formatG9(1.2000000000000002), "1.2");
  assert.equal(formatG9(1e-5), "1e-05");
  assert.equal(formatG9(0.0001), "0.0001");
  assert.equal(formatG9(123456789), "123456789");
  assert.equal(formatG9(1234567890), "1.23456789e+09");
  assert.equal(formatG9(4e38), "4e+38");
  assert.equal(formatG9(12345678.25), "12345678.2"); // exactly half: to even
  assert.equal(formatG9(12345678.75), "12345678.8");
  assert.equal(formatG9(0.999999999), "0.999999999");
  assert.equal(formatG9(-0), "-0");
  assert.equal(formatG9(-2.5), "-2.5");
  assert.equal(formatG9(Infinity), "inf");
  assert.equal(formatG9(NaN), "-nan");
});

test("fromChars: std::from_chars of a whole field", () => {
  assert.deepEqual(fromChars("2.5"), { kind: "number", value: 2.5 });
  assert.deepEqual(fromChars("-.5e1"), { kind: "number", value: -5 });
  assert.deepEqual(fromChars("5."), { kind: "number", value: 5 });
  for (const t of ["+5", " 5", "1e", "3m", "1,5", "0x10", "", "-", ".", "nan(", "infin"]) {
    assert.equal(fromChars(t).kind, "invalid", t);
  }
  for (const t of ["nan", "NaN", "-inf", "Infinity", "nan(a_1)"]) assert.equal(fromChars(t).kind, "special", t);
  for (const t of ["1e999", "1e-400", "-2e-324"]) assert.equal(fromChars(t).kind, "range", t);
  assert.equal(fromChars("0e-999").kind, "number");
  assert.equal(fromChars("5e-324").value, 5e-324);
});

// ------------------------------------------------------------------ upload

test("uploadRequests: header then whole-vertex and whole-face chunks, as Client::Upload", () => {
  const room = importObj(fixture("room.obj"), { objName: "room.obj", readFile: picked(fixtures("room.mtl", "room.groups")) });
  const reqs = uploadRequests(room, { name: defaultSceneName("room.obj"), targetPatches: 50, quality: "draft" });
  assert.equal(reqs.length, 3); // 45 floats and 45 face values fit one 1 MiB chunk each
  const h = reqs[0].kind;
  assert.equal(h.case, "header");
  assert.deepEqual(h.value, {
    name: "room",
    meshing: { target: { case: "targetPatches", value: 50 } },
    quality: { visibilityGrid: 2, nearPoints: 2, doublePrecision: false },
    surfaces: room.surfaces,
    numVertices: 15n,
    numFaces: 9n,
    totalBytes: 4n * (45n + 45n),
  });
  assert.deepEqual(reqs[1], { kind: { case: "chunk", value: { sequence: 0n, vertices: Array.from(room.vertices) } } });
  assert.deepEqual(reqs[2], { kind: { case: "chunk", value: { sequence: 1n, faces: Array.from(room.faces) } } });
  assert.ok(Array.isArray(reqs[1].kind.value.vertices)); // protobuf-es wants plain arrays

  // 24 bytes: 2 vertices (6 floats) a chunk, 1 face (5 values) a chunk.
  const small = uploadRequests(room, { chunkBytes: 24 });
  assert.equal(small.length, 1 + 8 + 9);
  assert.deepEqual(small.slice(1).map((r) => r.kind.value.sequence), Array.from({ length: 17 }, (_, k) => BigInt(k)));
  assert.deepEqual(small.slice(1, 9).map((r) => r.kind.value.vertices.length), [6, 6, 6, 6, 6, 6, 6, 3]);
  assert.deepEqual(small.slice(9).map((r) => r.kind.value.faces), [0, 1, 2, 3, 4, 5, 6, 7, 8].map((k) => face(room, k)));
  // Under 12 bytes still one vertex, under 20 one face.
  assert.equal(uploadRequests(room, { chunkBytes: 1 }).length, 1 + 15 + 9);

  const defaults = uploadRequests(room)[0].kind.value;
  assert.deepEqual([defaults.name, defaults.meshing, defaults.quality], ["", {}, { visibilityGrid: 0, nearPoints: 0, doublePrecision: false }]);
  const edge = uploadRequests(room, { maxEdgeM: 0.1, quality: "high", doublePrecision: true })[0].kind.value;
  assert.deepEqual(edge.meshing, { target: { case: "maxEdgeM", value: f32(0.1) } }); // a float on the wire
  assert.deepEqual(edge.quality, { visibilityGrid: 5, nearPoints: 6, doublePrecision: true });

  throwsImport(() => uploadRequests(room, { targetPatches: 10, maxEdgeM: 1 }), "maxEdgeM and targetPatches cannot be combined");
  throwsImport(() => uploadRequests(room, { quality: "ultra" }), "quality ultra: expected draft, normal or high");
  throwsImport(() => uploadRequests(room, { targetPatches: 0 }), "targetPatches 0: expected an integer in [1, 1073741824]");
  throwsImport(() => uploadRequests(room, { maxEdgeM: 0 }), "maxEdgeM 0: expected a number in [0.000001, 1000000.000000]");
  assert.equal(defaultSceneName("a.b.OBJ"), "a.b");
});

// The bytes relight_client's Client::Upload writes for room.obj with
// --patches 50 --quality draft (name "room"): measured by serializing its
// messages (client/client.cc's loop over ImportObjFile's scene).
const CPP_ROOM_UPLOAD = [
  "0abe010a04726f6f6d120210321a0408021002221a0a057768697465120f0d3333333f153333333f1d3333333f1a0022180a03726564120f0d9a99193f15cdcccc3d1dcdcccc3d1a00223a0a0d6365696c696e675f6c69676874120f0dcdcc4c3f15cdcc4c3f1dcdcc4c3f1a0f0d0000a04115000090411d0000704122076365696c696e6722330a096465736b5f6c616d70120f0d0000003f150000003f1d0000003f1a0f0d0000a040150000a0401d0000804022046465736b280f300938e802",
  "12b70112b40100000000000000000000000000000000000000000000a04000008040000000000000a04000008040000000000000000000000000000040400000000000000000000040400000a04000008040000040400000a0400000804000004040000000000000c03f9eef3f4000000040000020409eef3f4000000040000020409eef3f40000040400000c03f9eef3f40000040400000003f0000803f0000003fcdcc4c3f0000803f0000003fcdcc4c3f0000803fcdcc4c3f",
  "123d08011a390000010203000407060501000405010003020607000003070400010506ffffffff0f00010602ffffffff0f0208090a0b030c0d0effffffff0f",
];

/**
 * protobuf-es and the generated relight.v1 module when RELIGHT_WEB_PB names
 * a generated relight_pb.js (the page build's web-gen/relight/v1/; CTest
 * sets it) and the page's packages are installed (client/web/node_modules,
 * or RELIGHT_WEB_NODE_MODULES): null without RELIGHT_WEB_PB, an Error when
 * it is set but something is missing (then the test fails rather than
 * skips). The generated file imports "@bufbuild/protobuf/codegenv2" by
 * package name, which does not resolve from a build folder, so a copy that
 * imports it by path is loaded instead.
 */
async function loadProtobuf() {
  const modules = process.env.RELIGHT_WEB_NODE_MODULES ?? join(repo, "client", "web", "node_modules");
  const runtime = join(modules, "@bufbuild", "protobuf", "dist", "esm");
  const pb = process.env.RELIGHT_WEB_PB;
  if (!pb) return null;
  if (!existsSync(pb)) return new Error(`RELIGHT_WEB_PB=${pb} does not exist (build the page first)`);
  if (!existsSync(join(runtime, "index.js"))) return new Error(`no @bufbuild/protobuf in ${modules} (npm ci in client/web)`);
  const source = readFileSync(pb, "utf8").replaceAll('"@bufbuild/protobuf/codegenv2"',
    JSON.stringify(pathToFileURL(join(runtime, "codegenv2", "index.js")).href));
  const copy = join(mkdtempSync(join(tmpdir(), "relight-web-pb-")), "relight_pb.mjs");
  writeFileSync(copy, source);
  const [protobuf, gen] = await Promise.all([
    import(pathToFileURL(join(runtime, "index.js")).href), import(pathToFileURL(copy).href)]);
  return { ...protobuf, ...gen };
}

const protobuf = await loadProtobuf();

test("protobuf-es serializes the requests to the C++ client's bytes",
  { skip: protobuf ? false : "needs RELIGHT_WEB_PB (a generated relight_pb.js) and the page's node_modules" }, () => {
    if (protobuf instanceof Error) throw protobuf;
    const { create, toBinary, UploadSceneRequestSchema, LuminaireSchema } = protobuf;
    const room = importObj(fixture("room.obj"), { objName: "room.obj", readFile: picked(fixtures("room.mtl", "room.groups")) });
    const reqs = uploadRequests(room, { name: "room", targetPatches: 50, quality: "draft" });
    const hex = (u8) => Buffer.from(u8).toString("hex");
    assert.deepEqual(reqs.map((r) => hex(toBinary(UploadSceneRequestSchema, create(UploadSceneRequestSchema, r)))), CPP_ROOM_UPLOAD);
    // Unset optional fields stay unset on the wire; -0 is sent as the C++ does.
    const [l] = parseLayout("name,photometry,x,y,z,aim_x,aim_y,aim_z\nd,isotropic:10,-0,1,2,,,\n", { up: OBJ_UP });
    const m = create(LuminaireSchema, l);
    assert.equal(m.multiplier, undefined);
    assert.equal(m.color, undefined);
    // relight_client's ReadLayoutFile of the same line (up y), serialized:
    // name "d", photometry {isotropic_lm 10}, position (-0, 1, 2), aim (0, -1, 0).
    assert.equal(hex(toBinary(LuminaireSchema, m)),
      "0a0164" + "1a09190000000000002440" + "221b09000000000000008011000000000000f03f190000000000000040" +
        "2a0911000000000000f0bf");
  });

// ------------------------------------------------------------------ layout

const IES = "IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 3 1 1 2 0 0 0\n";
const LDT = "Test luminaire\n1\n0\n";

/** Picked photometric files that count their reads. */
function photometry(files) {
  const reads = {};
  return { reads, readFile: (name) => { reads[name] = (reads[name] ?? 0) + 1; return files[name]; } };
}

test("layout: columns by name in any order, defaults, quoting, BOM and CRLF", () => {
  const files = photometry({ "down.IES": IES, "wall.ldt": LDT });
  const text =
    "\uFEFF# a comment before the header\n" +
    "z, y, x, name, photometry, circuit, aim_x, aim_y, aim_z, spin_deg, multiplier, r, g, b\r\n" +
    "\n" +
    "2.8,1,0.5,d1,ies/down.IES,downlights,,,,,,,,\r\n" +
    "  # an indented comment\n" +
    "2.8,2,0.5,d2,ies/down.IES,downlights,0,0,0,90,0.5,1,0.8,0.6\n" +
    '1.5,0,3,"wall, left",wall.ldt,,1,0,0,,,,,\n' +
    "3,3,3,bulb,isotropic:1200,,0,0,1,-45,0,,,\n";
  const ls = parseLayout(text, { layoutName: "room.csv", readFile: files.readFile });
  assert.deepEqual(ls, [
    { name: "d1", circuit: "downlights", photometry: { source: { case: "ies", value: IES }, fileName: "ies/down.IES" },
      positionM: { x: 0.5, y: 1, z: 2.8 }, aim: { x: 0, y: 0, z: -1 } },
    { name: "d2", circuit: "downlights", photometry: { source: { case: "ies", value: IES }, fileName: "ies/down.IES" },
      positionM: { x: 0.5, y: 2, z: 2.8 }, aim: { x: 0, y: 0, z: -1 }, spinDeg: 90, multiplier: 0.5,
      color: { r: 1, g: f32(0.8), b: f32(0.6) } },
    { name: "wall, left", circuit: "", photometry: { source: { case: "eulumdat", value: LDT }, fileName: "wall.ldt" },
      positionM: { x: 3, y: 0, z: 1.5 }, aim: { x: 1, y: 0, z: 0 } },
    { name: "bulb", circuit: "", photometry: { source: { case: "isotropicLm", value: 1200 } },
      positionM: { x: 3, y: 3, z: 3 }, aim: { x: 0, y: 0, z: 1 }, spinDeg: -45, multiplier: 0 },
  ]);
  // "ies/down.IES" is found as the picked "down.IES"; each file read once
  // (by its name as written, then by base name).
  assert.deepEqual(files.reads, { "ies/down.IES": 1, "down.IES": 1, "wall.ldt": 1 });

  const quoted = parseLayout('name,circuit,photometry,x,y,z\n"a ""big"" one" , " c, 1 ",isotropic:1,0,0,3\n');
  assert.deepEqual([quoted[0].name, quoted[0].circuit], ['a "big" one', " c, 1 "]);
  assert.deepEqual(parseLayout("name,photometry,x,y,z\n# nothing yet\n"), []);
});

test("layout: straight down is -up, with +0 components", () => {
  const text = "name,photometry,x,y,z,aim_x,aim_y,aim_z\nempty,isotropic:1,0,0,3,,,\nzero,isotropic:1,0,0,3,0,0,-0\ngiven,isotropic:1,0,0,3,1,0,0\n";
  const yUp = parseLayout(text, { up: OBJ_UP });
  for (const l of yUp.slice(0, 2)) {
    assert.deepEqual(l.aim, { x: 0, y: -1, z: 0 });
    assert.ok(Object.is(l.aim.x, 0) && Object.is(l.aim.z, 0));
  }
  assert.deepEqual(yUp[2].aim, { x: 1, y: 0, z: 0 });
  assert.deepEqual(parseLayout(text)[1].aim, { x: 0, y: 0, z: -1 }); // z up by default
  assert.deepEqual(parseLayout(text, { up: parseUpAxis("-x") })[0].aim, { x: 1, y: 0, z: 0 });
  assert.deepEqual(parseUpAxis("Y"), [0, 1, 0]);
  throwsImport(() => parseUpAxis("w"), 'up "w": expected x, y, z, -x, -y or -z');
});

test("layout: every error names line and column, as the C++", () => {
  const h = "name,circuit,photometry,x,y,z,aim_x,aim_y,aim_z,spin_deg,multiplier\n";
  const cases = [
    ["", "room.csv: line 1: column name: no header line (expected a line of column names such as name,photometry,x,y,z)"],
    ["# only a comment\n", "room.csv: line 1: column name: no header line (expected a line of column names such as name,photometry,x,y,z)"],
    ["name,photometry,x,y\n", "room.csv: line 1: column z: missing from the header (required)"],
    ["photometry,x,y,z\n", "room.csv: line 1: column name: missing from the header (required)"],
    ["name,photometry,x,y,z,colour\n", "room.csv: line 1: column colour: unknown column (the columns are name, circuit, photometry, x, y, z, aim_x, aim_y, aim_z, spin_deg, multiplier, r, g, b)"],
    ["name,photometry,x,y,z,x\n", "room.csv: line 1: column x: given twice in the header"],
    ["name,photometry,x,y,z,aim_x,aim_y\n", "room.csv: line 1: column aim_z: missing from the header (aim_x, aim_y and aim_z go together)"],
    ["name,photometry,x,y,z,r\n", "room.csv: line 1: column g: missing from the header (r, g and b go together)"],
    ["name,photometry,,x,y,z\n", "room.csv: line 1: column 3: empty column name in the header"],
    [h + "d1,c,a.ies,0,0,3,,,,,\nd2,c,a.ies,0,0,abc,,,,,\n", 'room.csv: line 3: column z: "abc" is not a number'],
    [h + "d1,c,a.ies,0,0,3m,,,,,\n", 'room.csv: line 2: column z: "3m" is not a number'],
    [h + "d1,c,a.ies,nan,0,3,,,,,\n", "room.csv: line 2: column x: nan is not finite"],
    [h + "d1,c,a.ies,0,inf,3,,,,,\n", "room.csv: line 2: column y: inf is not finite"],
    [h + "d1,c,a.ies,0,0,1e999,,,,,\n", "room.csv: line 2: column z: 1e999 is out of range"],
    [h + "d1,c,a.ies,0,,3,,,,,\n", "room.csv: line 2: column y: empty (a number is required)"],
    [h + "d1,c,a.ies,0,0,3,,,,,-1\n", "room.csv: line 2: column multiplier: -1 is negative (expected >= 0)"],
    [h + "d1,c,a.ies,0,0,3,,,,x,\n", 'room.csv: line 2: column spin_deg: "x" is not a number'],
    [h + "d1,c,a.ies,0,0,3,1,,0,,\n", "room.csv: line 2: column aim_y: empty while the others of aim_x, aim_y, aim_z are set (give all three or none)"],
    [h + ",c,a.ies,0,0,3,,,,,\n", "room.csv: line 2: column name: empty name"],
    [h + "d1,c,a.ies,0,0,3,,,,,\n\n# gap\nd1,c,a.ies,1,0,3,,,,,\n", 'room.csv: line 5: column name: "d1" is already on line 2'],
    [h + "d1,c,,0,0,3,,,,,\n", "room.csv: line 2: column photometry: empty (expected FILE.ies, FILE.ldt or isotropic:LUMENS)"],
    [h + "d1,c,a.txt,0,0,3,,,,,\n", 'room.csv: line 2: column photometry: "a.txt": unknown format ".txt" (expected FILE.ies, FILE.ldt or isotropic:LUMENS)'],
    [h + "d1,c,.ies,0,0,3,,,,,\n", 'room.csv: line 2: column photometry: ".ies": unknown format "" (expected FILE.ies, FILE.ldt or isotropic:LUMENS)'],
    [h + "d1,c,isotropic:-5,0,0,3,,,,,\n", 'room.csv: line 2: column photometry: "isotropic:-5": expected isotropic:LUMENS with a finite, non-negative flux in lm'],
    [h + "d1,c,isotropic:lots,0,0,3,,,,,\n", 'room.csv: line 2: column photometry: "isotropic:lots": expected isotropic:LUMENS with a finite, non-negative flux in lm'],
    [h + "d1,c,lib/missing.ies,0,0,3,,,,,\n", "room.csv: line 2: column photometry: cannot read lib/missing.ies: not among the picked files"],
    [h + "d1,c,a.ies,0,0,3,,,,\n", "room.csv: line 2: column multiplier: missing (the line has 10 of the header's 11 fields)"],
    [h + "d1,c,a.ies,0,0,3,,,,,,\n", "room.csv: line 2: column 12: beyond the header's 11 columns"],
    [h + '"d1,c,a.ies,0,0,3,,,,,\n', "room.csv: line 2: column name: unterminated quote"],
    [h + '"d1"x,c,a.ies,0,0,3,,,,,\n', "room.csv: line 2: column name: text after the closing quote"],
    ["name,photometry,x,y,z,r,g,b\nd1,a.ies,0,0,3,1,-1,1\n", "room.csv: line 2: column g: -1 is negative"],
    ["name,photometry,x,y,z,r,g,b\nd1,a.ies,0,0,3,1,1,4e38\n", "room.csv: line 2: column b: 4e38 is out of range"],
    ["name,photometry,x,y,z,r,g,b\nd1,a.ies,0,0,3,1,,1\n", "room.csv: line 2: column g: empty while the others of r, g, b are set (give all three or none)"],
    // A quoted field is taken verbatim: its blanks make it no number.
    [h + 'd1,c,a.ies," 1",0,3,,,,,\n', 'room.csv: line 2: column x: " 1" is not a number'],
    [h + "d1,c,a.ies,++1,0,3,,,,,\n", 'room.csv: line 2: column x: "++1" is not a number'],
  ];
  for (const [text, message] of cases) {
    throwsImport(() => parseLayout(text, { layoutName: "room.csv", readFile: picked({ "a.ies": IES }) }), message);
  }
  // One leading '+' is accepted, as from_chars after the C++'s strip.
  assert.equal(parseLayout(h + "d1,c,a.ies,+1,0,3,,,,,\n", { readFile: picked({ "a.ies": IES }) })[0].positionM.x, 1);
});
