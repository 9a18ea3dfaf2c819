// ImportError: what the page's importers (obj.js, layout.js, upload.js)
// throw for input they cannot use. The message is the user-facing text, in
// the C++ client's words ("room.mtl:12: material \"red\": Kd 1.2 0.5 0.5 is
// outside [0, 1)", "layout.csv: line 3: column z: ..."), so the page and
// `relight upload` report a bad file the same way.

/**
 * A file (or option) the importers cannot use.
 *
 * `message` is the text to show; `code` is the gRPC-style status the C++
 * client returns for the same problem: "INVALID_ARGUMENT" (the default: a
 * bad statement, value or option), "NOT_FOUND" (a file the input names is
 * not among the picked files) or "INTERNAL" (an importer bug).
 */
export class ImportError extends Error {
  /**
   * @param {string} message the user-facing text
   * @param {"INVALID_ARGUMENT" | "NOT_FOUND" | "INTERNAL"} [code]
   */
  constructor(message, code = "INVALID_ARGUMENT") {
    super(message);
    this.name = "ImportError";
    this.code = code;
  }
}
