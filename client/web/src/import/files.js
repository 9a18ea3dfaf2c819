// Files by name, as a browser file picker gives them: a flat set of base
// names (no folders), read by the page before the importers run.

/**
 * Why a named file cannot be read: the C++ client says strerror's "No such
 * file or directory"; in the browser the file is simply not picked.
 */
export const NOT_PICKED = "not among the picked files";

/**
 * The last component of a path. Both separators count: OBJ files written on
 * Windows name their MTL files with backslashes, and a picked file has no
 * folder either way.
 * @param {string} path
 * @returns {string}
 */
export function baseName(path) {
  return path.slice(Math.max(path.lastIndexOf("/"), path.lastIndexOf("\\")) + 1);
}

/**
 * The text of a file a scene or layout names, looked up by the name as
 * written and then by its base name ("ies/a.ies" finds a picked "a.ies").
 * @param {(name: string) => (string | undefined)} readFile
 * @param {string} name
 * @returns {string | undefined} undefined when it is not picked
 */
export function readPicked(readFile, name) {
  let text = readFile(name);
  if (text == null) {
    const base = baseName(name);
    if (base !== name && base !== "") text = readFile(base);
  }
  return text == null ? undefined : text;
}

/**
 * std::filesystem::path::extension() of a path's last component (POSIX
 * rules, as the C++ client on Linux applies them): from its last '.', unless
 * that '.' starts the name (".profile") or the name is "." or "..".
 * @param {string} path
 * @returns {string} ".ies", or "" when there is none
 */
export function extensionOf(path) {
  const name = path.slice(path.lastIndexOf("/") + 1);
  if (name === "." || name === "..") return "";
  const dot = name.lastIndexOf(".");
  return dot > 0 ? name.slice(dot) : "";
}

/**
 * std::filesystem::path::stem() of a path's last component: the name
 * without its extension ("room.obj" -> "room", "a.b.obj" -> "a.b").
 * @param {string} path
 * @returns {string}
 */
export function stemOf(path) {
  const name = path.slice(path.lastIndexOf("/") + 1);
  const ext = extensionOf(name);
  return name.slice(0, name.length - ext.length);
}

/**
 * std::filesystem::path::replace_extension(ext): "room.obj" -> "room.groups".
 * @param {string} path
 * @param {string} ext with its dot
 * @returns {string}
 */
export function replaceExtension(path, ext) {
  return path.slice(0, path.length - extensionOf(path).length) + ext;
}

/**
 * ASCII lower case, as C's tolower in the "C" locale: other characters are
 * left alone (String.prototype.toLowerCase would also fold non-ASCII ones).
 * @param {string} s
 * @returns {string}
 */
export function asciiLower(s) {
  return s.replace(/[A-Z]+/g, (m) => m.toLowerCase());
}
