// Luminaire layout CSVs for the page: the v1.Luminaire messages of an
// UpdateLayoutRequest, exactly as the C++ client's client/layout_file.cc
// builds them from the same file (docs/cli.md, "Luminaire layouts", is the
// user-facing description; docs/web.md, "Importing scenes in the page", what
// differs in a browser), with its "LAYOUT: line N: column COL: ..." errors.
//
// The format: a header line naming the columns (any order), then one
// luminaire a line. Blank lines and lines whose first non-blank character is
// '#' are skipped; a field may be quoted ("a, b"; "" is a quote inside
// quotes); blanks around a field are dropped; a byte order mark and CRLF
// line ends are accepted.
//
// No DOM here: Node runs the tests (tests/web/import_test.mjs).

import { ImportError } from "./errors.js";
import { NOT_PICKED, asciiLower, extensionOf, readPicked } from "./files.js";
import { FLT_MAX, fromChars } from "./numbers.js";

export { ImportError };

/** The scene's up axis when its format says none: +z, as the server assumes. */
export const Z_UP = Object.freeze([0, 0, 1]);
/**
 * The up axis `relight upload FILE.obj --luminaires LAYOUT.csv` uses for an
 * OBJ scene (OBJ is y up by convention; the importer converts no axes): pass
 * it as `up` for a layout of an imported OBJ, so an empty aim is -y there too.
 */
export const OBJ_UP = Object.freeze([0, 1, 0]);

const COLUMNS = [
  "name", "circuit", "photometry", "x", "y", "z", "aim_x", "aim_y", "aim_z", "spin_deg",
  "multiplier", "r", "g", "b",
];
const REQUIRED = ["name", "photometry", "x", "y", "z"];
const AIM = ["aim_x", "aim_y", "aim_z"];
const RGB = ["r", "g", "b"];

const isBlank = (c) => c === " " || c === "\t" || c === "\r";

function trim(s) {
  let a = 0;
  let b = s.length;
  while (a < b && isBlank(s[a])) a += 1;
  while (b > a && isBlank(s[b - 1])) b -= 1;
  return s.slice(a, b);
}

/**
 * One CSV line into fields: unquoted fields are trimmed; a quoted field is
 * taken verbatim ("" is one quote), with blanks allowed around the quotes.
 * @returns {{ fields: string[] } | { error: string, errorField: number }}
 */
function splitFields(line) {
  const fields = [];
  let i = 0;
  for (;;) {
    while (i < line.length && isBlank(line[i])) i += 1;
    let field = "";
    if (i < line.length && line[i] === '"') {
      i += 1;
      let closed = false;
      while (i < line.length) {
        if (line[i] === '"') {
          if (i + 1 < line.length && line[i + 1] === '"') {
            field += '"';
            i += 2;
            continue;
          }
          i += 1;
          closed = true;
          break;
        }
        field += line[i];
        i += 1;
      }
      if (!closed) return { error: "unterminated quote", errorField: fields.length };
      while (i < line.length && isBlank(line[i])) i += 1;
      if (i < line.length && line[i] !== ",") {
        return { error: "text after the closing quote", errorField: fields.length };
      }
    } else {
      const start = i;
      while (i < line.length && line[i] !== ",") i += 1;
      field = trim(line.slice(start, i));
    }
    fields.push(field);
    if (i >= line.length) return { fields };
    i += 1; // the comma
  }
}

/**
 * A number as the whole field (one leading '+' allowed) by std::from_chars,
 * as the C++ ParseNumber: { value } or { error: "nan" | "finite" | "range" }.
 */
function parseNumber(field) {
  const t = field.startsWith("+") ? field.slice(1) : field;
  const r = fromChars(t);
  if (r.kind === "number") return { value: r.value };
  if (r.kind === "special") return { error: "finite" };
  if (r.kind === "range") return { error: "range" };
  return { error: "nan" };
}

class LayoutParser {
  constructor(layoutName, readFile, up) {
    this.layoutName = layoutName;
    this.readFile = readFile;
    this.up = up;
    this.line = 0;
    this.index = new Map(); // column -> field index
    this.header = []; // column by field
    this.lineOfName = new Map();
    this.texts = new Map(); // photometric files read, by name
    this.luminaires = [];
  }

  error(column, what) {
    return new ImportError(`${this.layoutName}: line ${this.line}: column ${column}: ${what}`);
  }

  parse(text) {
    if (text.charCodeAt(0) === 0xfeff) text = text.slice(1);
    let haveHeader = false;
    // Lines end at '\n' only (a '\r' before it is a blank, trimmed).
    const lines = text.split("\n");
    for (let n = 0; n < lines.length; ++n) {
      this.line = n + 1;
      const trimmed = trim(lines[n]);
      if (trimmed === "" || trimmed[0] === "#") continue;
      const split = splitFields(lines[n]);
      if (split.error !== undefined) {
        const label = haveHeader && split.errorField < this.header.length
          ? this.header[split.errorField]
          : String(split.errorField + 1);
        throw this.error(label, split.error);
      }
      if (!haveHeader) {
        this.parseHeader(split.fields);
        haveHeader = true;
      } else {
        this.parseRow(split.fields);
      }
    }
    if (!haveHeader) {
      this.line = 1;
      throw this.error("name",
        "no header line (expected a line of column names such as name,photometry,x,y,z)");
    }
    return this.luminaires;
  }

  parseHeader(fields) {
    fields.forEach((f, k) => {
      if (f === "") throw this.error(String(k + 1), "empty column name in the header");
      if (!COLUMNS.includes(f)) throw this.error(f, `unknown column (the columns are ${COLUMNS.join(", ")})`);
      if (this.index.has(f)) throw this.error(f, "given twice in the header");
      this.index.set(f, k);
      this.header.push(f);
    });
    for (const c of REQUIRED) {
      if (!this.index.has(c)) throw this.error(c, "missing from the header (required)");
    }
    for (const set of [AIM, RGB]) {
      if (!set.some((c) => this.index.has(c))) continue;
      for (const c of set) {
        if (!this.index.has(c)) {
          throw this.error(c, `missing from the header (${set[0]}, ${set[1]} and ${set[2]} go together)`);
        }
      }
    }
  }

  /** The field of column c ("" when the header has no such column). */
  field(fields, c) {
    const i = this.index.get(c);
    return i === undefined ? "" : fields[i];
  }

  /** A number in column c; undefined for an empty field. */
  number(fields, c) {
    const f = this.field(fields, c);
    if (f === "") return undefined;
    const r = parseNumber(f);
    if (r.error === undefined) return r.value;
    if (r.error === "finite") throw this.error(c, `${f} is not finite`);
    if (r.error === "range") throw this.error(c, `${f} is out of range`);
    throw this.error(c, `"${f}" is not a number`);
  }

  requiredNumber(fields, c) {
    const v = this.number(fields, c);
    if (v === undefined) throw this.error(c, "empty (a number is required)");
    return v;
  }

  /** Three columns given together: all empty is undefined, some empty an error. */
  triple(fields, set) {
    const v = set.map((c) => this.number(fields, c));
    if (v.every((x) => x === undefined)) return undefined;
    v.forEach((x, k) => {
      if (x === undefined) {
        throw this.error(set[k],
          `empty while the others of ${set[0]}, ${set[1]}, ${set[2]} are set (give all three or none)`);
      }
    });
    return v;
  }

  photometry(f) {
    const expected = "(expected FILE.ies, FILE.ldt or isotropic:LUMENS)";
    if (f === "") throw this.error("photometry", `empty ${expected}`);
    if (asciiLower(f.slice(0, 10)) === "isotropic:") {
      const r = parseNumber(trim(f.slice(10)));
      if (r.error !== undefined || r.value < 0) {
        throw this.error("photometry",
          `"${f}": expected isotropic:LUMENS with a finite, non-negative flux in lm`);
      }
      return { source: { case: "isotropicLm", value: r.value } };
    }
    const ext = asciiLower(extensionOf(f));
    if (ext !== ".ies" && ext !== ".ldt") {
      throw this.error("photometry", `"${f}": unknown format "${ext}" ${expected}`);
    }
    // Each file once, however many luminaires share it.
    let text = this.texts.get(f);
    if (text === undefined) {
      text = readPicked(this.readFile, f);
      if (text === undefined) throw this.error("photometry", `cannot read ${f}: ${NOT_PICKED}`);
      this.texts.set(f, text);
    }
    return { source: { case: ext === ".ies" ? "ies" : "eulumdat", value: text }, fileName: f };
  }

  parseRow(fields) {
    const columns = this.header.length;
    if (fields.length > columns) {
      throw this.error(String(columns + 1), `beyond the header's ${columns} columns`);
    }
    if (fields.length < columns) {
      throw this.error(this.header[fields.length],
        `missing (the line has ${fields.length} of the header's ${columns} fields)`);
    }
    const name = this.field(fields, "name");
    if (name === "") throw this.error("name", "empty name");
    if (this.lineOfName.has(name)) {
      throw this.error("name", `"${name}" is already on line ${this.lineOfName.get(name)}`);
    }
    this.lineOfName.set(name, this.line);
    const l = { name, circuit: this.field(fields, "circuit") };
    l.photometry = this.photometry(this.field(fields, "photometry"));
    const x = this.requiredNumber(fields, "x");
    const y = this.requiredNumber(fields, "y");
    const z = this.requiredNumber(fields, "z");
    l.positionM = { x, y, z };
    const aim = this.triple(fields, AIM);
    // (0, 0, 0) is the proto's "unset" too, which the server reads as
    // (0, 0, -1): straight down only when z is up, so the reader says -up,
    // as 0 - v (not -v) so that zero components stay +0.
    if (aim !== undefined && (aim[0] !== 0 || aim[1] !== 0 || aim[2] !== 0)) {
      l.aim = { x: aim[0], y: aim[1], z: aim[2] };
    } else {
      l.aim = { x: 0 - this.up[0], y: 0 - this.up[1], z: 0 - this.up[2] };
    }
    const spin = this.number(fields, "spin_deg");
    if (spin !== undefined) l.spinDeg = spin;
    const multiplier = this.number(fields, "multiplier");
    if (multiplier !== undefined) {
      if (multiplier < 0) {
        throw this.error("multiplier", `${this.field(fields, "multiplier")} is negative (expected >= 0)`);
      }
      l.multiplier = multiplier;
    }
    const rgb = this.triple(fields, RGB);
    if (rgb !== undefined) {
      rgb.forEach((v, k) => {
        const c = RGB[k];
        if (v < 0) throw this.error(c, `${this.field(fields, c)} is negative`);
        if (v > FLT_MAX) throw this.error(c, `${this.field(fields, c)} is out of range`);
      });
      l.color = { r: Math.fround(rgb[0]), g: Math.fround(rgb[1]), b: Math.fround(rgb[2]) };
    }
    this.luminaires.push(l);
  }
}

/**
 * Parses a luminaire layout CSV into Luminaire init objects for
 * `create(LuminaireSchema, ...)` (or UpdateLayoutRequest.luminaires), in
 * file order, as client::ParseLayoutText builds v1::Luminaire messages:
 *
 *   { name, circuit, photometry: { source: { case: "ies" | "eulumdat", value: text },
 *     fileName } | { source: { case: "isotropicLm", value } }, positionM: {x, y, z},
 *     aim: {x, y, z}, spinDeg?, multiplier?, color?: {r, g, b} }
 *
 * Fields the C++ leaves unset are absent (spinDeg, multiplier, color; the
 * isotropic photometry's fileName). The aim is always set: an empty or
 * (0, 0, 0) aim is sent as -up (pass OBJ_UP for an OBJ scene, as
 * `relight upload FILE.obj --luminaires` does). A header alone gives [] (an
 * UpdateLayout with replace then clears the layout).
 *
 * Photometric files are looked up through readFile by the name in the
 * photometry column and then by its base name ("ies/a.ies" finds a picked
 * "a.ies"), each once however many luminaires use it.
 *
 * @param {string} csvText the layout file's text
 * @param {object} [options]
 * @param {string} [options.layoutName] the file's name, for messages ("layout.csv")
 * @param {(name: string) => (string | undefined)} [options.readFile] the text of a picked file
 * @param {ReadonlyArray<number>} [options.up] the scene's unit up axis (default Z_UP)
 * @returns {object[]} Luminaire init objects
 * @throws {ImportError} "LAYOUT: line N: column COL: what is wrong"
 */
export function parseLayout(csvText, options = {}) {
  const layoutName = options.layoutName ?? "layout.csv";
  const readFile = options.readFile ?? (() => undefined);
  const up = options.up ?? Z_UP;
  return new LayoutParser(layoutName, readFile, up).parse(csvText);
}

/**
 * An up axis as `relight upload --up AXIS` takes it: x, y, z, -x, -y or -z
 * (also +x, +y, +z; upper case too) into a unit vector for parseLayout.
 * @param {string} text
 * @returns {number[]}
 * @throws {ImportError} naming the value
 */
export function parseUpAxis(text) {
  let t = text;
  let sign = 1;
  if (t.startsWith("-") || t.startsWith("+")) {
    sign = t[0] === "-" ? -1 : 1;
    t = t.slice(1);
  }
  if (t === "x" || t === "X") return [sign, 0, 0];
  if (t === "y" || t === "Y") return [0, sign, 0];
  if (t === "z" || t === "Z") return [0, 0, sign];
  throw new ImportError(`up "${text}": expected x, y, z, -x, -y or -z`);
}
