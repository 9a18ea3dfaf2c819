// Wavefront OBJ + MTL import for the page, in the browser: the same scene,
// bit for bit, as the C++ client's client/scene_import.cc makes of the same
// files (docs/scene.md, "Importing OBJ", describes the rules; docs/web.md,
// "Importing scenes in the page", what differs in a browser). That matters
// beyond courtesy: the server's scene id is a content hash of the vertices,
// faces and surfaces, so the page uploading room.obj gets the cache hit of
// `relight upload room.obj` only if every float and index agrees.
//
// The C++ runs a strict line scan (every error names file:line and the
// element) and then lets tinyobjloader parse the same text for the values.
// Here both happen in one pass: the scan's checks in the C++'s order, and
// the values by tinyobjloader's own arithmetic (numbers.js: tinyobjReal),
// positions scaled in double and rounded to float as the C++ does. The quad
// planarity/convexity tests and the fan triangulation repeat the C++'s
// double-precision expressions operation for operation (server/common/vec3.h:
// Cross, Dot, Length, NewellNormal), so the same quads are kept or split.
//
// No DOM here: Node runs the tests (tests/web/import_test.mjs).

import { ImportError } from "./errors.js";
import { NOT_PICKED, readPicked, replaceExtension } from "./files.js";
import { FLT_MAX, formatG9, tinyobjReal } from "./numbers.js";

export { ImportError };

/** SceneChunk.faces' v3 for a triangle (0xFFFFFFFF). */
export const TRIANGLE = 0xffffffff;

/** Reflectance of faces with no material (ObjImportOptions::default_reflectance). */
const DEFAULT_REFLECTANCE = Math.fround(0.5);

/**
 * Metres per OBJ unit, as ParseLengthUnit + MetresPerUnit.
 * @param {string} unit "m", "cm" or "mm"
 * @returns {number} 1, 0.01 or 0.001
 */
export function metresPerUnit(unit) {
  switch (unit) {
    case "m":
      return 1.0;
    case "cm":
      return 0.01;
    case "mm":
      return 0.001;
    default:
      throw new ImportError(`unknown length unit "${unit}" (m, cm or mm)`);
  }
}

// ---------------------------------------------------------------------------
// Text, as the C++ scan splits it.

/**
 * Lines as tinyobjloader's safeGetline ends them ("\n", "\r\n" and a lone
 * "\r"), so line numbers are the C++'s. No empty last line after a final
 * line end.
 * @param {string} text
 * @returns {string[]}
 */
export function splitLines(text) {
  const lines = text.split(/\r\n|\r|\n/);
  if (lines.length > 0 && lines[lines.length - 1] === "") lines.pop();
  return lines;
}

/** A byte order mark (U+FEFF once decoded) is not text. */
function stripBom(text) {
  return text.charCodeAt(0) === 0xfeff ? text.slice(1) : text;
}

/** Fields separated by blanks (' ' and '\t' only, as the C++). */
function tokens(line) {
  return line.split(/[ \t]+/).filter((t) => t !== "");
}

function trimBlanks(s) {
  return s.replace(/^[ \t]+|[ \t]+$/g, "");
}

/** The rest of a statement after its keyword, trimmed (the C++ Rest). */
function rest(line, keyword) {
  return trimBlanks(trimBlanks(line).slice(keyword.length));
}

const quote = (s) => `"${s}"`;
const where = (file, line) => `${file}:${line}`;

function lineError(file, line, message, code) {
  return new ImportError(`${where(file, line)}: ${message}`, code);
}

// ---------------------------------------------------------------------------
// Tokens.

/**
 * A decimal number as a whole token: [+-] (digits [. digits] | . digits)
 * [e [+-] digits], its value by std::from_chars (null when from_chars
 * reports it out of range: an overflow, or an underflow to zero). The C++
 * requires the whole token so that "1.5x" and "nan" are errors, not 1.5 and
 * 0 as tinyobjloader would read them.
 * @param {string} t
 * @returns {number | null}
 */
function parseNumber(t) {
  const m = /^[+-]?(\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?$/.exec(t);
  if (m === null) return null;
  const v = Number(t);
  if (!Number.isFinite(v) || (v === 0 && /[1-9]/.test(m[1]))) return null;
  return v;
}

/** A face index as the C++ ParseIndex: [+-] digits, |v| <= 2^31 - 1. */
function parseIndex(t) {
  if (!/^[+-]?\d+$/.test(t)) return null;
  const v = Number(t);
  return Math.abs(v) > 2147483647 ? null : v === 0 ? 0 : v; // "-0" is 0 (an error later)
}

/**
 * One `f`/`l`/`p` vertex token (v, v/t, v//n, v/t/n, each index non-zero):
 * its vertex index as written, or null.
 */
function faceVertex(token) {
  const parts = token.split("/");
  if (parts.length > 3) return null;
  for (let p = 0; p < parts.length; ++p) {
    if (p === 1 && parts.length === 3 && parts[1] === "") continue; // v//n
    const v = parseIndex(parts[p]);
    if (v === null || v === 0) return null;
  }
  return parseIndex(parts[0]);
}

// OBJ statements that carry nothing relight uses.
const IGNORED_OBJ = new Set([
  "vt", "vn", "vp", "s", "mg", "lod", "usemap", "maplib", "bevel", "c_interp", "d_interp",
  "shadow_obj", "trace_obj",
]);

// ---------------------------------------------------------------------------
// The OBJ scan (the C++ ScanObj), with the geometry tinyobjloader would give.

/** A growable Uint32Array: faces can reach millions of values. */
class U32List {
  constructor(capacity = 1024) {
    this.data = new Uint32Array(capacity);
    this.length = 0;
  }
  push(v) {
    if (this.length === this.data.length) {
      const bigger = new Uint32Array(this.data.length * 2);
      bigger.set(this.data);
      this.data = bigger;
    }
    this.data[this.length++] = v;
  }
  view() {
    return this.data.subarray(0, this.length);
  }
}

/**
 * Scans the OBJ text: checks every statement, records faces (line, usemtl,
 * group, 0-based vertex indices as tinyobjloader resolves them), usemtl and
 * mtllib statements, group names, and the positions (tinyobjloader's
 * doubles, scaled, as floats).
 */
function scanObj(file, lines, scale) {
  const faceLine = [];
  const faceUsemtl = [];
  const faceGroup = [];
  const faceStart = [0];
  const faceIndices = new U32List();
  const usemtls = []; // { name, line }
  const mtllibs = []; // { name, line }
  const groups = [];
  const groupIndex = new Map();
  const coords = []; // tinyobjloader's doubles, x y z per vertex
  const forwardRefs = []; // positive indices beyond the vertices so far
  let currentUsemtl = -1;
  let currentGroup = -1;
  let numVertices = 0;

  for (let n = 0; n < lines.length; ++n) {
    const line = n + 1;
    const tok = tokens(lines[n]);
    if (tok.length === 0 || tok[0][0] === "#") continue;
    const k = tok[0];
    if (k === "v") {
      const what = `vertex ${numVertices + 1}`;
      if (tok.length !== 4 && tok.length !== 5 && tok.length !== 7) {
        throw lineError(
          file, line, `${what}: expected x y z [w] or x y z r g b, got ${tok.length - 1} values`);
      }
      for (let i = 1; i < tok.length; ++i) {
        const v = parseNumber(tok[i]);
        if (v === null) throw lineError(file, line, `${what}: ${quote(tok[i])} is not a finite number`);
        if (i <= 3 && Math.abs(v * scale) > FLT_MAX) {
          throw lineError(file, line, `${what}: coordinate ${formatG9(v)} does not fit a float`);
        }
      }
      // tinyobjloader's parse; on its (rare) failure, its default 0.
      for (let i = 1; i <= 3; ++i) coords.push(tinyobjReal(tok[i]) ?? 0.0);
      numVertices += 1;
    } else if (k === "f") {
      const count = tok.length - 1;
      const face = `face ${faceLine.length + 1}`;
      if (count < 3) throw lineError(file, line, `${face}: ${count} vertices, at least 3 needed`);
      // tinyobjloader keeps vertex counts in an unsigned char.
      if (count > 255) throw lineError(file, line, `${face}: ${count} vertices, at most 255 supported`);
      for (let i = 1; i < tok.length; ++i) {
        const v = faceVertex(tok[i]);
        if (v === null) {
          throw lineError(file, line,
            `${face}: ${quote(tok[i])} is not a vertex reference (v, v/t, v//n or v/t/n; indices ` +
              "are non-zero integers)");
        }
        if (v < 0 && -v > numVertices) {
          throw lineError(file, line,
            `${face}: relative vertex index ${v} reaches before the first vertex (${numVertices} so far)`);
        }
        if (v > numVertices) forwardRefs.push({ line, face: faceLine.length + 1, vertex: v });
        // tinyobjloader's fixIndex: 1-based, or relative to the vertices so far.
        faceIndices.push(v > 0 ? v - 1 : numVertices + v);
      }
      faceLine.push(line);
      faceUsemtl.push(currentUsemtl);
      faceGroup.push(currentGroup);
      faceStart.push(faceIndices.length);
    } else if (k === "l" || k === "p") {
      // Ignored, but tinyobjloader parses their indices and fails on a 0.
      for (let i = 1; i < tok.length; ++i) {
        if (faceVertex(tok[i]) === null) {
          throw lineError(file, line,
            `${k === "l" ? "line" : "point"}: ${quote(tok[i])} is not a vertex reference`);
        }
      }
    } else if (k === "usemtl") {
      const name = rest(lines[n], k);
      if (name === "") throw lineError(file, line, "usemtl without a material name");
      usemtls.push({ name, line });
      currentUsemtl = usemtls.length - 1;
    } else if (k === "mtllib") {
      if (tok.length < 2) throw lineError(file, line, "mtllib without a file name");
      for (let i = 1; i < tok.length; ++i) mtllibs.push({ name: tok[i], line });
    } else if (k === "o" || k === "g") {
      // As tinyobjloader names shapes: `o` takes the rest of the line, `g`
      // its names joined by one space; an empty name leaves the group.
      const name = k === "o" ? rest(lines[n], k) : tok.slice(1).join(" ");
      if (name === "") {
        currentGroup = -1;
      } else {
        let g = groupIndex.get(name);
        if (g === undefined) {
          g = groups.length;
          groupIndex.set(name, g);
          groups.push(name);
        }
        currentGroup = g;
      }
    } else if (!IGNORED_OBJ.has(k)) {
      throw lineError(file, line,
        `unknown or unsupported statement ${quote(k)} (relight reads v, f, o, g, usemtl, mtllib)`);
    }
  }
  for (const r of forwardRefs) {
    if (r.vertex > numVertices) {
      throw lineError(file, r.line,
        `face ${r.face}: vertex index ${r.vertex} is out of range [1, ${numVertices}]`);
    }
  }
  if (faceLine.length === 0) {
    throw lineError(file, Math.max(1, lines.length), `end of file: no faces (${numVertices} vertices)`);
  }
  // The C++ multiplies tinyobjloader's doubles by the unit in double and
  // sends floats: a Float32Array store rounds exactly as static_cast<float>.
  const vertices = new Float32Array(coords.length);
  for (let i = 0; i < coords.length; ++i) vertices[i] = coords[i] * scale;
  return {
    faceLine, faceUsemtl, faceGroup, faceStart, faceIndices: faceIndices.view(),
    usemtls, mtllibs, groups, vertices,
  };
}

// ---------------------------------------------------------------------------
// MTL: the C++ ScanMtl (names, lines, syntax) and the values tinyobjloader's
// LoadMtl gives the same text.

/**
 * Scans one MTL text and returns its materials in file order with their
 * values and tinyobjloader's warnings. Only newmtl, Kd and Ke are checked;
 * LoadMtl's other behaviour that reaches relight is repeated: map_Kd without
 * a Kd anywhere before it in the file sets Kd 0.6 (its has_kd flag is never
 * reset per material), and `d` with `Tr` in one material warns.
 */
function scanMtl(file, text) {
  const materials = [];
  const warnings = [];
  let current = null;
  // LoadMtl's state: its material name (the text after "newmtl" and one
  // blank, spacing kept), has_d/has_tr (reset per newmtl), has_kd (per file).
  let loaderName = "";
  let hasD = false;
  let hasTr = false;
  let fileHasKd = false;
  const lines = splitLines(text);
  for (let n = 0; n < lines.length; ++n) {
    const line = n + 1;
    const tok = tokens(lines[n]);
    if (tok.length === 0 || tok[0][0] === "#") continue;
    const k = tok[0];
    if (k === "newmtl") {
      const name = rest(lines[n], k);
      if (name === "") throw lineError(file, line, "newmtl without a material name");
      current = {
        name, file, newmtlLine: line, kdLine: 0, keLine: 0,
        diffuse: [0, 0, 0], emission: [0, 0, 0],
      };
      materials.push(current);
      loaderName = trimBlanks(lines[n]).slice(7);
      hasD = false;
      hasTr = false;
    } else if (k === "Kd" || k === "Ke") {
      if (current === null) throw lineError(file, line, `${k} before the first newmtl`);
      const what = `material ${quote(current.name)}: ${k}`;
      if (tok.length !== 4) {
        throw lineError(file, line, `${what} needs 3 numbers (r g b), got ${tok.length - 1} values`);
      }
      for (let i = 1; i < 4; ++i) {
        if (parseNumber(tok[i]) === null) {
          throw lineError(file, line, `${what}: ${quote(tok[i])} is not a finite number`);
        }
      }
      const values = [1, 2, 3].map((i) => tinyobjReal(tok[i]) ?? 0.0);
      if (k === "Kd") {
        current.kdLine = line;
        current.diffuse = values;
        fileHasKd = true;
      } else {
        current.keLine = line;
        current.emission = values;
      }
    } else if (k === "map_Kd" && tok.length >= 2) {
      if (!fileHasKd && current !== null) current.diffuse = [0.6, 0.6, 0.6];
    } else if ((k === "d" || k === "Tr") && tok.length >= 2) {
      if (k === "d" ? hasTr : hasD) {
        warnings.push(
          `${file}: Both \`d\` and \`Tr\` parameters defined for "${loaderName}". Use the value of ` +
            `\`d\` for dissolve (line ${line} in .mtl.)`);
      }
      if (k === "d") hasD = true;
      else hasTr = true;
    }
  }
  return { materials, warnings };
}

/**
 * Loads every MTL the OBJ names (each name once, in order), then checks
 * material names across them: the C++ LoadMaterials.
 */
function loadMaterials(objName, mtllibs, readFile) {
  const scanned = [];
  const warnings = [];
  const mtlFiles = [];
  const loaded = new Set();
  for (const { name, line } of mtllibs) {
    if (loaded.has(name)) continue;
    loaded.add(name);
    const text = readPicked(readFile, name);
    if (text === undefined) {
      throw lineError(objName, line, `mtllib ${quote(name)}: cannot read ${name}: ${NOT_PICKED}`,
        "NOT_FOUND");
    }
    mtlFiles.push(name);
    const mtl = scanMtl(name, stripBom(text));
    // A file without newmtl: LoadMtl would invent an unnamed material, which
    // the C++ skips, warnings and all.
    if (mtl.materials.length === 0) continue;
    scanned.push(...mtl.materials);
    warnings.push(...mtl.warnings);
  }
  const materials = [];
  const index = new Map();
  for (const s of scanned) {
    const first = index.get(s.name);
    if (first !== undefined) {
      const f = materials[first];
      throw lineError(s.file, s.newmtlLine,
        `material ${quote(s.name)} is already defined at ${where(f.file, f.newmtlLine)}`);
    }
    index.set(s.name, materials.length);
    // NAME@GROUP: surface NAME in emitter group GROUP (the last '@' splits).
    let surfaceName = s.name;
    let emitterGroup = "";
    const at = s.name.lastIndexOf("@");
    if (at >= 0) {
      surfaceName = s.name.slice(0, at);
      emitterGroup = s.name.slice(at + 1);
      if (surfaceName === "" || emitterGroup === "") {
        throw lineError(s.file, s.newmtlLine,
          `material ${quote(s.name)}: NAME@GROUP needs a non-empty name and group`);
      }
    }
    materials.push({ ...s, surfaceName, emitterGroup });
  }
  const fileList = mtlFiles.length === 0 ? "no mtllib is given" : `not defined in ${mtlFiles.join(", ")}`;
  return { materials, index, warnings, fileList };
}

/** The groups side file: lines "MATERIAL GROUP", '#' starts a comment. */
function applyGroupsFile(file, text, mats) {
  const seen = new Map();
  const lines = splitLines(text);
  for (let n = 0; n < lines.length; ++n) {
    const line = n + 1;
    const hash = lines[n].indexOf("#");
    const tok = tokens(hash >= 0 ? lines[n].slice(0, hash) : lines[n]);
    if (tok.length === 0) continue;
    if (tok.length !== 2) {
      throw lineError(file, line, `expected "MATERIAL GROUP", got ${tok.length} fields`);
    }
    const [name, group] = tok;
    const i = mats.index.get(name);
    if (i === undefined) throw lineError(file, line, `material ${quote(name)}: ${mats.fileList}`);
    if (seen.has(name)) {
      throw lineError(file, line, `material ${quote(name)} is already assigned at line ${seen.get(name)}`);
    }
    seen.set(name, line);
    const m = mats.materials[i];
    if (m.emitterGroup !== "" && m.emitterGroup !== group) {
      throw lineError(file, line,
        `material ${quote(name)}: group ${quote(group)} contradicts the group ` +
          `${quote(m.emitterGroup)} in its name`);
    }
    m.emitterGroup = group;
  }
}

/** A used material's values, checked as the floats the wire carries. */
function checkMaterial(m) {
  const what = `material ${quote(m.name)}: `;
  const three = (v) => v.map(formatG9).join(" ");
  for (let c = 0; c < 3; ++c) {
    const rho = Math.fround(m.diffuse[c]); // 0.99999999 rounds to 1
    if (!(rho >= 0 && rho < 1)) {
      throw lineError(m.file, m.kdLine, `${what}Kd ${three(m.diffuse)} is outside [0, 1)`);
    }
    const e = Math.fround(m.emission[c]);
    if (!(e >= 0 && Number.isFinite(e))) {
      throw lineError(m.file, m.keLine,
        `${what}Ke ${three(m.emission)} is negative or not finite (lm/m^2)`);
    }
  }
}

// ---------------------------------------------------------------------------
// Geometry: the C++'s double-precision vector maths, expression for
// expression (no FMA: the CI's build contracts none).

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const length = (a) => Math.sqrt(dot(a, a));

function normalize(a) {
  const l = length(a);
  if (!(l > 0)) return [0, 0, 0];
  const s = 1.0 / l; // (1 / l) * a, as vec3.h: not a / l
  return [s * a[0], s * a[1], s * a[2]];
}

function newellNormal(p) {
  const n = [0, 0, 0];
  for (let k = 0; k < p.length; ++k) {
    const c = cross(p[k], p[(k + 1) % p.length]);
    n[0] += c[0];
    n[1] += c[1];
    n[2] += c[2];
  }
  return n;
}

// 10x tighter than the server's default non-planarity (1e-4): a quad kept
// here is never rejected there.
const QUAD_PLANARITY_REL = 1e-5;

function quadIsPlanarAndConvex(p) {
  const n = newellNormal(p);
  if (length(n) === 0) return false;
  const u = normalize(n);
  const sum = [p[0][0] + p[1][0], p[0][1] + p[1][1], p[0][2] + p[1][2]];
  for (const q of [p[2], p[3]]) {
    sum[0] += q[0];
    sum[1] += q[1];
    sum[2] += q[2];
  }
  const c = [0.25 * sum[0], 0.25 * sum[1], 0.25 * sum[2]];
  const diagonal = Math.max(length(sub(p[2], p[0])), length(sub(p[3], p[1])));
  for (const v of p) {
    if (Math.abs(dot(sub(v, c), u)) > QUAD_PLANARITY_REL * diagonal) return false;
  }
  for (let i = 0; i < 4; ++i) {
    const e0 = sub(p[(i + 1) % 4], p[i]);
    const e1 = sub(p[(i + 2) % 4], p[(i + 1) % 4]);
    if (dot(cross(e0, e1), u) <= 0) return false;
  }
  return true;
}

/**
 * The diagonal that leaves both triangles facing the quad's way (through a
 * concave quad's reflex vertex), the shorter when both do; 0-2 otherwise.
 */
function splitQuad(p) {
  const n = newellNormal(p);
  const facing = (a, b, c) => dot(cross(sub(p[b], p[a]), sub(p[c], p[a])), n) > 0;
  const d02 = facing(0, 1, 2) && facing(0, 2, 3);
  const d13 = facing(0, 1, 3) && facing(1, 2, 3);
  const use13 = d13 && (!d02 || length(sub(p[3], p[1])) < length(sub(p[2], p[0])));
  return use13 ? [[0, 1, 3], [1, 2, 3]] : [[0, 1, 2], [0, 2, 3]];
}

// ---------------------------------------------------------------------------
// Surfaces and faces (the C++ BuildSurfacesAndFaces / AddSurface / EmitFace).

function buildSurfacesAndFaces(objName, naming, scan, mats) {
  const numFaces = scan.faceLine.length;
  const faceMaterial = new Int32Array(numFaces).fill(-1);
  const used = new Array(mats.materials.length).fill(false);
  const groupMaterials = scan.groups.map(() => new Set());
  for (let f = 0; f < numFaces; ++f) {
    const u = scan.faceUsemtl[f];
    if (u >= 0) {
      const { name, line } = scan.usemtls[u];
      const i = mats.index.get(name);
      if (i === undefined) throw lineError(objName, line, `usemtl ${quote(name)}: ${mats.fileList}`);
      faceMaterial[f] = i;
      if (!used[i]) {
        used[i] = true;
        checkMaterial(mats.materials[i]);
      }
    }
    const g = scan.faceGroup[f];
    if (g >= 0) groupMaterials[g].add(faceMaterial[f]);
  }

  const surfaces = [];
  const surfaceIndex = new Map(); // "group,material" -> surface
  const nameOrigin = new Map(); // surface name -> who took it
  const out = new U32List(Math.max(1024, 5 * numFaces));
  const counts = { quadsSplit: 0, polygonsTriangulated: 0 };
  const vertices = scan.vertices;
  const position = (v) => [vertices[3 * v], vertices[3 * v + 1], vertices[3 * v + 2]];
  const push = (s, a, b, c, d) => {
    out.push(s);
    out.push(a);
    out.push(b);
    out.push(c);
    out.push(d);
  };

  for (let f = 0; f < numFaces; ++f) {
    const mat = faceMaterial[f];
    const line = scan.faceLine[f];
    // The group is part of the key only when naming by group or when there
    // is no material.
    const group = mat < 0 || naming === "group" ? scan.faceGroup[f] : -1;
    const key = `${group},${mat}`;
    let surface = surfaceIndex.get(key);
    if (surface === undefined) {
      surface = surfaces.length;
      surfaceIndex.set(key, surface);
      surfaces.push(makeSurface(objName, scan, mats, group, mat, line, groupMaterials, nameOrigin));
    }
    const v = Array.from(scan.faceIndices.subarray(scan.faceStart[f], scan.faceStart[f + 1]));
    emitFace(objName, surface, v, line, f + 1, position, push, counts);
  }
  return { surfaces, faces: out.view(), ...counts };
}

function makeSurface(objName, scan, mats, group, mat, line, groupMaterials, nameOrigin) {
  const groupName = group >= 0 ? scan.groups[group] : "";
  const inGroup = group >= 0 ? ` in group ${quote(groupName)}` : "";
  let surface;
  let origin;
  if (mat < 0) {
    surface = {
      name: group >= 0 ? groupName : "default",
      reflectance: { r: DEFAULT_REFLECTANCE, g: DEFAULT_REFLECTANCE, b: DEFAULT_REFLECTANCE },
      emission: { r: 0, g: 0, b: 0 },
      emitterGroup: "",
    };
    origin = `the faces without a material${inGroup} (${where(objName, line)})`;
  } else {
    const m = mats.materials[mat];
    let name = m.surfaceName;
    if (group >= 0) name = groupMaterials[group].size === 1 ? groupName : `${groupName}/${m.surfaceName}`;
    const rgb = (v) => ({ r: Math.fround(v[0]), g: Math.fround(v[1]), b: Math.fround(v[2]) });
    surface = { name, reflectance: rgb(m.diffuse), emission: rgb(m.emission), emitterGroup: m.emitterGroup };
    origin = `material ${quote(m.name)}${inGroup} (${where(m.file, m.newmtlLine)})`;
  }
  const taken = nameOrigin.get(surface.name);
  if (taken !== undefined) {
    throw lineError(objName, line,
      `surface name ${quote(surface.name)} of ${origin} is already the name of ${taken}`);
  }
  nameOrigin.set(surface.name, origin);
  return surface;
}

function emitFace(objName, surface, v, line, ordinal, position, push, counts) {
  if (v.length === 3) {
    push(surface, v[0], v[1], v[2], TRIANGLE);
    return;
  }
  const p = v.map(position);
  if (v.length === 4) {
    if (quadIsPlanarAndConvex(p)) {
      push(surface, v[0], v[1], v[2], v[3]);
    } else {
      for (const t of splitQuad(p)) push(surface, v[t[0]], v[t[1]], v[t[2]], TRIANGLE);
      counts.quadsSplit += 1;
    }
    return;
  }
  // Fan from vertex 0. Triangles of (near) zero area (collinear vertices, as
  // exporters keep at T-junctions) are dropped; one facing against the
  // polygon means the fan would overlap.
  counts.polygonsTriangulated += 1;
  const n = newellNormal(p);
  const twiceArea = length(n);
  for (let i = 1; i + 1 < v.length; ++i) {
    const twiceSigned =
      twiceArea > 0 ? dot(cross(sub(p[i], p[0]), sub(p[i + 1], p[0])), n) / twiceArea : 0;
    if (twiceArea > 0 && twiceSigned < -1e-9 * twiceArea) {
      throw lineError(objName, line,
        `face ${ordinal}: polygon with ${v.length} vertices is not convex (fan triangulation ` +
          "from its first vertex would overlap); triangulate it in the exporter");
    }
    if (twiceArea > 0 && twiceSigned <= 1e-9 * twiceArea) continue;
    push(surface, v[0], v[i], v[i + 1], TRIANGLE);
  }
}

// ---------------------------------------------------------------------------

/**
 * Imports an OBJ and the MTL (and emitter-groups) files it uses, as
 * `relight upload FILE.obj --units UNIT --surfaces NAMING [--groups FILE]`
 * does (client::ImportObjFile), into the arrays a SceneHeader and its
 * SceneChunks carry.
 *
 * Files the OBJ names (mtllib) are looked up by the name as written, then by
 * its base name: a browser file picker has no folders. The groups side file
 * is `options.groupsName` if given (an error if it is not picked), else
 * <OBJ name without extension>.groups when readFile has it.
 *
 * @param {string} objText the OBJ file's text
 * @param {object} options
 * @param {string} [options.objName] the OBJ's file name, for messages ("room.obj")
 * @param {(name: string) => (string | undefined)} [options.readFile] the text of another
 *   picked file by name, undefined if not picked
 * @param {"m" | "cm" | "mm"} [options.unit] the OBJ's length unit (default "m")
 * @param {"material" | "group"} [options.naming] one surface per material (default), or per
 *   (group, material) pair
 * @param {string} [options.groupsName] the emitter-groups side file
 * @returns {{
 *   surfaces: { name: string, reflectance: {r: number, g: number, b: number},
 *               emission: {r: number, g: number, b: number}, emitterGroup: string }[],
 *   vertices: Float32Array, faces: Uint32Array, numFaces: number, quadsSplit: number,
 *   polygonsTriangulated: number, warnings: string[], groupsFile: string }}
 *   vertices: x y z per vertex in metres (the floats sent); faces: 5 values a face, exactly
 *   SceneChunk.faces (surface, v0..v3, v3 = TRIANGLE for a triangle); groupsFile: the side
 *   file applied, "" if none; warnings: tinyobjloader's MTL warnings, "FILE: ..." each
 * @throws {ImportError} naming file, line and element, as the C++ client
 */
export function importObj(objText, options = {}) {
  const objName = options.objName ?? "scene.obj";
  const readFile = options.readFile ?? (() => undefined);
  const scale = metresPerUnit(options.unit ?? "m");
  const naming = options.naming ?? "material";
  if (naming !== "material" && naming !== "group") {
    throw new ImportError(`surfaces ${naming}: expected material or group`);
  }
  const scan = scanObj(objName, splitLines(stripBom(objText)), scale);
  const mats = loadMaterials(objName, scan.mtllibs, readFile);

  let groupsFile = "";
  let groupsText;
  if (options.groupsName) {
    groupsText = readPicked(readFile, options.groupsName);
    if (groupsText === undefined) {
      throw new ImportError(`cannot read ${options.groupsName}: ${NOT_PICKED}`, "NOT_FOUND");
    }
    groupsFile = options.groupsName;
  } else {
    const found = replaceExtension(objName, ".groups");
    groupsText = readPicked(readFile, found);
    if (groupsText !== undefined) groupsFile = found;
  }
  if (groupsText !== undefined) applyGroupsFile(groupsFile, stripBom(groupsText), mats);

  const built = buildSurfacesAndFaces(objName, naming, scan, mats);
  return {
    surfaces: built.surfaces,
    vertices: scan.vertices,
    faces: built.faces,
    numFaces: built.faces.length / 5,
    quadsSplit: built.quadsSplit,
    polygonsTriangulated: built.polygonsTriangulated,
    warnings: mats.warnings,
    groupsFile,
  };
}

/**
 * What the import did, one line each, as `relight upload` prints them to
 * standard error: "emitter groups from room.groups", "3 non-planar or
 * non-convex quads split", "2 polygons triangulated", "warning: ...".
 * @param {ReturnType<typeof importObj>} imported
 * @returns {string[]}
 */
export function importNotes(imported) {
  const notes = [];
  if (imported.groupsFile !== "") notes.push(`emitter groups from ${imported.groupsFile}`);
  if (imported.quadsSplit > 0) notes.push(`${imported.quadsSplit} non-planar or non-convex quads split`);
  if (imported.polygonsTriangulated > 0) notes.push(`${imported.polygonsTriangulated} polygons triangulated`);
  for (const w of imported.warnings) notes.push(`warning: ${w}`);
  return notes;
}
