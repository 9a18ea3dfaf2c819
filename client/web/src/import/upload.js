// The UploadScene request stream for an imported scene, message for message
// as the C++ client's client::Client::Upload writes it (client/client.cc)
// with the options `relight upload` fills in (client/cli/commands.cc): one
// SceneHeader, then SceneChunks of whole vertices, then of whole faces,
// numbered from 0. The scene id the server answers is a content hash of the
// scene and its meshing and quality options, so the same options here and
// on the command line give the same id (the name is not part of it).
//
// The results are protobuf-es v2 init objects: pass each to
// create(UploadSceneRequestSchema, init). No DOM and no protobuf import
// here: Node runs the tests (tests/web/import_test.mjs).

import { ImportError } from "./errors.js";
import { stemOf } from "./files.js";

export { ImportError };

/** Client::Upload's default payload per SceneChunk (UploadOptions::chunk_bytes). */
export const DEFAULT_CHUNK_BYTES = 1 << 20;

// `relight upload --quality Q`: form-factor quality presets (0 is the
// server's default for a field).
const QUALITY = {
  draft: { visibilityGrid: 2, nearPoints: 2 },
  normal: { visibilityGrid: 0, nearPoints: 0 },
  high: { visibilityGrid: 5, nearPoints: 6 },
};

/**
 * The scene name `relight upload FILE` uses by default: the file's stem
 * ("room.obj" -> "room").
 * @param {string} fileName
 * @returns {string}
 */
export function defaultSceneName(fileName) {
  return stemOf(fileName);
}

/**
 * MeshingOptions as `relight upload --max-edge M` / `--patches N` set them
 * (neither: the server's default, a 0.25 m maximum edge). The edge is a
 * float on the wire; it is rounded to one here as the CLI does, so the
 * object compares equal to what the server will see.
 */
function meshing(targetPatches, maxEdgeM) {
  if (maxEdgeM != null && targetPatches != null) {
    throw new ImportError("maxEdgeM and targetPatches cannot be combined");
  }
  if (maxEdgeM != null) {
    if (typeof maxEdgeM !== "number" || !Number.isFinite(maxEdgeM) || maxEdgeM < 1e-6 || maxEdgeM > 1e6) {
      throw new ImportError(`maxEdgeM ${maxEdgeM}: expected a number in [0.000001, 1000000.000000]`);
    }
    return { target: { case: "maxEdgeM", value: Math.fround(maxEdgeM) } };
  }
  if (targetPatches != null) {
    if (!Number.isInteger(targetPatches) || targetPatches < 1 || targetPatches > 1 << 30) {
      throw new ImportError(`targetPatches ${targetPatches}: expected an integer in [1, 1073741824]`);
    }
    return { target: { case: "targetPatches", value: targetPatches } };
  }
  return {};
}

function quality(preset, doublePrecision) {
  const q = Object.hasOwn(QUALITY, preset) ? QUALITY[preset] : undefined;
  if (q === undefined) throw new ImportError(`quality ${preset}: expected draft, normal or high`);
  return { ...q, doublePrecision: Boolean(doublePrecision) };
}

/** A plain array of the values in [start, end) of a typed or plain array. */
function slice(values, start, end) {
  return Array.from(ArrayBuffer.isView(values) ? values.subarray(start, end) : values.slice(start, end));
}

/**
 * The UploadScene stream for a scene: the header, then the chunks, as init
 * objects for create(UploadSceneRequestSchema, init):
 *
 *   { kind: { case: "header", value: { name, meshing, quality, surfaces,
 *     numVertices, numFaces, totalBytes } } }
 *   { kind: { case: "chunk", value: { sequence, vertices: number[] } } }  (whole vertices)
 *   { kind: { case: "chunk", value: { sequence, faces: number[] } } }     (whole faces)
 *
 * As Client::Upload: meshing and quality are always present (empty for the
 * defaults); numVertices, numFaces, totalBytes (4 bytes per vertex float and
 * per face value) and sequence are BigInt; a vertex chunk carries
 * floor(chunkBytes / 12) vertices (at least 1), a face chunk
 * floor(chunkBytes / 20) faces (at least 1); vertex chunks come first, and
 * sequence counts all chunks from 0.
 *
 * @param {{ surfaces: object[], vertices: Float32Array | number[], faces: Uint32Array | number[] }}
 *   imported importObj's result (or any scene in that shape)
 * @param {object} [options]
 * @param {string} [options.name] the display name (default ""; the CLI's default is
 *   defaultSceneName(FILE))
 * @param {number} [options.targetPatches] aim for about this many patches (--patches)
 * @param {number} [options.maxEdgeM] the longest patch edge in metres (--max-edge)
 * @param {"draft" | "normal" | "high"} [options.quality] form-factor quality (--quality;
 *   default "normal")
 * @param {boolean} [options.doublePrecision] factor in double precision (--double)
 * @param {number} [options.chunkBytes] payload per chunk (default 1 MiB, as the CLI)
 * @returns {object[]} the request init objects, header first
 * @throws {ImportError} for options the CLI would refuse
 */
export function uploadRequests(imported, options = {}) {
  const {
    name = "",
    targetPatches,
    maxEdgeM,
    quality: preset = "normal",
    doublePrecision = false,
    chunkBytes = DEFAULT_CHUNK_BYTES,
  } = options;
  if (!Number.isInteger(chunkBytes) || chunkBytes < 1) {
    throw new ImportError(`chunkBytes ${chunkBytes}: expected a positive integer`);
  }
  const { vertices, faces } = imported;
  const header = {
    name,
    meshing: meshing(targetPatches, maxEdgeM),
    quality: quality(preset, doublePrecision),
    surfaces: imported.surfaces.map((s) => ({
      name: s.name,
      reflectance: { r: s.reflectance.r, g: s.reflectance.g, b: s.reflectance.b },
      emission: { r: s.emission.r, g: s.emission.g, b: s.emission.b },
      emitterGroup: s.emitterGroup ?? "",
    })),
    numVertices: BigInt(Math.floor(vertices.length / 3)),
    numFaces: BigInt(Math.floor(faces.length / 5)),
    totalBytes: BigInt(4 * (vertices.length + faces.length)),
  };
  const requests = [{ kind: { case: "header", value: header } }];
  // Whole vertices and faces per chunk, about chunkBytes each.
  const vertexFloats = Math.max(3, Math.floor(chunkBytes / 12) * 3);
  const faceValues = Math.max(5, Math.floor(chunkBytes / 20) * 5);
  let sequence = 0n;
  for (let v = 0; v < vertices.length; v += vertexFloats) {
    const end = Math.min(vertices.length, v + vertexFloats);
    requests.push({ kind: { case: "chunk", value: { sequence: sequence++, vertices: slice(vertices, v, end) } } });
  }
  for (let f = 0; f < faces.length; f += faceValues) {
    const end = Math.min(faces.length, f + faceValues);
    requests.push({ kind: { case: "chunk", value: { sequence: sequence++, faces: slice(faces, f, end) } } });
  }
  return requests;
}
