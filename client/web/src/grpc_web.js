// A gRPC-Web client over fetch (https://github.com/grpc/grpc/blob/master/doc/PROTOCOL-WEB.md),
// binary mode (application/grpc-web+proto), for the methods of a protobuf-es
// service descriptor generated from proto/ at build time.
//
// Why our own and not a library: the page needs three call shapes, and the
// npm clients each lack one. Unary and server streaming are what every
// gRPC-Web client does; the third is a *buffered* client stream (all request
// messages framed into one body), which relightd accepts for UploadScene
// because a browser cannot stream a request body (docs/web.md). The protocol
// is small: a 5-byte header per frame (flag, big-endian length), messages
// with flag 0x00, then one trailer frame (flag 0x80) of "name: value" lines
// holding grpc-status and grpc-message. A response without messages may be
// "trailers-only": the status is in the HTTP headers.
//
// Errors: every failure is a GrpcError with the gRPC status code (16 for a
// wrong token, 14 when relightd cannot be reached, 1 when the call was
// aborted) and the server's message, unchanged.
import { fromBinary, toBinary } from "@bufbuild/protobuf";

export const Code = Object.freeze({
  OK: 0,
  CANCELLED: 1,
  UNKNOWN: 2,
  INVALID_ARGUMENT: 3,
  DEADLINE_EXCEEDED: 4,
  NOT_FOUND: 5,
  FAILED_PRECONDITION: 9,
  RESOURCE_EXHAUSTED: 8,
  UNIMPLEMENTED: 12,
  INTERNAL: 13,
  UNAVAILABLE: 14,
  UNAUTHENTICATED: 16,
});

const CODE_NAMES = Object.fromEntries(Object.entries(Code).map(([k, v]) => [v, k]));

export class GrpcError extends Error {
  constructor(code, message) {
    super(message);
    this.name = "GrpcError";
    this.code = code;
  }
  get codeName() {
    return CODE_NAMES[this.code] ?? `code ${this.code}`;
  }
  toString() {
    return `${this.codeName}: ${this.message}`;
  }
}

const FRAME_HEADER = 5;
const TRAILER_FLAG = 0x80;

function frame(bytes) {
  const out = new Uint8Array(FRAME_HEADER + bytes.length);
  new DataView(out.buffer).setUint32(1, bytes.length, false);
  out.set(bytes, FRAME_HEADER);
  return out;
}

function parseTrailers(text) {
  const trailers = {};
  for (const line of text.split("\r\n")) {
    const colon = line.indexOf(":");
    if (colon > 0) trailers[line.slice(0, colon).trim().toLowerCase()] = line.slice(colon + 1).trim();
  }
  return trailers;
}

function statusError(status, message) {
  let text = message ?? "";
  try {
    text = decodeURIComponent(text);
  } catch {
    // Not percent-encoded after all: show it as sent.
  }
  return new GrpcError(Number(status), text);
}

// Splits a growing byte stream into frames. push() takes the next chunk and
// returns the frames it completed.
class FrameReader {
  constructor() {
    this.buffer = new Uint8Array(0);
  }
  push(chunk) {
    const joined = new Uint8Array(this.buffer.length + chunk.length);
    joined.set(this.buffer);
    joined.set(chunk, this.buffer.length);
    const frames = [];
    let at = 0;
    while (joined.length - at >= FRAME_HEADER) {
      const view = new DataView(joined.buffer, joined.byteOffset + at);
      const length = view.getUint32(1, false);
      if (joined.length - at - FRAME_HEADER < length) break;
      frames.push({ flag: joined[at], bytes: joined.subarray(at + FRAME_HEADER, at + FRAME_HEADER + length) });
      at += FRAME_HEADER + length;
    }
    this.buffer = joined.slice(at);
    return frames;
  }
  get pending() {
    return this.buffer.length;
  }
}

export class Client {
  // baseUrl: "" for the page's own origin; token: the bearer token ("" for none).
  constructor({ baseUrl = "", token = "" } = {}) {
    this.baseUrl = baseUrl;
    this.token = token;
  }

  // One request, one response.
  async unary(method, request, options = {}) {
    let response;
    for await (const message of this.#call(method, [request], options)) {
      if (response !== undefined) throw new GrpcError(Code.INTERNAL, `${method.name}: more than one response`);
      response = message;
    }
    if (response === undefined) throw new GrpcError(Code.INTERNAL, `${method.name}: no response message`);
    return response;
  }

  // One request, each response message as it arrives (an async iterator).
  // Breaking out of the loop or aborting options.signal cancels the call.
  serverStream(method, request, options = {}) {
    return this.#call(method, [request], options);
  }

  // All request messages in one body (UploadScene), one response.
  async bufferedClientStream(method, requests, options = {}) {
    if (requests.length === 0) throw new GrpcError(Code.INVALID_ARGUMENT, `${method.name}: no request messages`);
    let response;
    for await (const message of this.#call(method, requests, options)) response = message;
    if (response === undefined) throw new GrpcError(Code.INTERNAL, `${method.name}: no response message`);
    return response;
  }

  async *#call(method, requests, { signal, timeoutMs } = {}) {
    const parts = requests.map((r) => frame(toBinary(method.input, r)));
    const body = new Uint8Array(parts.reduce((n, p) => n + p.length, 0));
    let at = 0;
    for (const p of parts) {
      body.set(p, at);
      at += p.length;
    }
    const headers = {
      "content-type": "application/grpc-web+proto",
      "x-grpc-web": "1",
    };
    if (this.token) headers.authorization = `Bearer ${this.token}`;
    if (timeoutMs) headers["grpc-timeout"] = `${Math.ceil(timeoutMs)}m`;
    const controller = new AbortController();
    const abort = () => controller.abort();
    signal?.addEventListener("abort", abort);
    let finished = false;
    try {
      let res;
      try {
        res = await fetch(`${this.baseUrl}/${method.parent.typeName}/${method.name}`, {
          method: "POST",
          headers,
          body,
          signal: controller.signal,
        });
      } catch (e) {
        if (controller.signal.aborted) throw new GrpcError(Code.CANCELLED, `${method.name}: cancelled`);
        throw new GrpcError(Code.UNAVAILABLE, `cannot reach relightd: ${e.message}`);
      }
      if (!res.ok) {
        throw new GrpcError(Code.UNKNOWN, `${method.name}: HTTP ${res.status} ${res.statusText}`);
      }
      // Trailers-only: the status came as headers and the body is at most the trailer frame.
      const headerStatus = res.headers.get("grpc-status");
      if (headerStatus !== null && headerStatus !== "0") {
        throw statusError(headerStatus, res.headers.get("grpc-message"));
      }
      const reader = res.body.getReader();
      const frames = new FrameReader();
      let trailers = null;
      try {
        for (;;) {
          let chunk;
          try {
            chunk = await reader.read();
          } catch (e) {
            if (controller.signal.aborted) throw new GrpcError(Code.CANCELLED, `${method.name}: cancelled`);
            throw new GrpcError(Code.UNAVAILABLE, `${method.name}: connection lost: ${e.message}`);
          }
          if (chunk.done) break;
          for (const f of frames.push(chunk.value)) {
            if (trailers) throw new GrpcError(Code.INTERNAL, `${method.name}: data after the trailers`);
            if (f.flag & TRAILER_FLAG) {
              trailers = parseTrailers(new TextDecoder().decode(f.bytes));
            } else {
              yield fromBinary(method.output, f.bytes);
            }
          }
        }
      } finally {
        reader.releaseLock();
      }
      if (frames.pending) throw new GrpcError(Code.INTERNAL, `${method.name}: truncated frame`);
      const status = trailers?.["grpc-status"] ?? headerStatus;
      if (status === undefined || status === null) {
        throw new GrpcError(Code.INTERNAL, `${method.name}: the response has no grpc-status`);
      }
      if (status !== "0") throw statusError(status, trailers?.["grpc-message"] ?? res.headers.get("grpc-message"));
      finished = true;
    } finally {
      signal?.removeEventListener("abort", abort);
      // A consumer that stopped early (break, throw) cancels the call on the
      // server: relightd notices the closed connection (docs/web.md).
      if (!finished) controller.abort();
    }
  }
}
