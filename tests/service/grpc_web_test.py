#!/usr/bin/python3
"""relightd's gRPC-Web port (issue #17, docs/web.md), spoken with http.client.

Starts relightd with --http-listen=127.0.0.1:0, a token, a 1 MiB message
limit, a 2 MiB upload cap, a static root and one CORS origin; uploads a
closed box with Debian's python3-grpcio on the gRPC port, then checks over
HTTP/1.1: unary round trips in application/grpc-web+proto and -text (the
frames byte by byte), errors as grpc-status in trailers (NOT_FOUND,
UNAUTHENTICATED, RESOURCE_EXHAUSTED, malformed frames, unknown methods and
the bidirectional Relight), server streaming (GetPatches in several chunks,
WatchScene), buffered client streaming (UploadScene as one body of several
frames, binary and -text: the same scene id as over the gRPC port, READY;
bodies over --http-max-upload-mb, bad scenes, no frames), a client that goes
away mid-stream (its call is cancelled, the server serves on), CORS
preflight, static files and path traversal. Then a relightd without
--http-listen must have only its gRPC port open. Both must exit 0 on SIGTERM.
"""
import argparse
import base64
import http.client
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse

TOKEN = "web-test-token"
ORIGIN = "http://allowed.example"
SERVICE = "/relight.v1.Relight/"
failures = []
checks = [0]


def check(cond, what):
    checks[0] += 1
    if not cond:
        failures.append(what)
        print(f"FAIL: {what}", file=sys.stderr)


class Server:
    """relightd on free ports; both ports read from its log lines."""

    def __init__(self, binary, args):
        self.proc = subprocess.Popen([binary, "--listen=127.0.0.1:0", *args],
                                     stderr=subprocess.PIPE, text=True)
        self.log, self.port, self.http_port = [], None, None
        want_http = any(a.startswith("--http-listen") for a in args)
        for line in self.proc.stderr:
            self.log.append(line)
            m = re.search(r"listening on .* \(port (\d+),", line)
            if m:
                self.port = int(m.group(1))
            m = re.search(r"gRPC-Web listening on .* \(http port (\d+),", line)
            if m:
                self.http_port = int(m.group(1))
            if self.port and (self.http_port or not want_http):
                break
        if not self.port or (want_http and not self.http_port):
            print("".join(self.log), file=sys.stderr)
            raise SystemExit("relightd did not start")
        threading.Thread(target=lambda: [self.log.append(l) for l in self.proc.stderr],
                         daemon=True).start()

    def wait_log(self, pattern, timeout=10):
        deadline = time.time() + timeout
        while time.time() < deadline:
            if any(re.search(pattern, l) for l in list(self.log)):
                return True
            time.sleep(0.05)
        return False

    def stop(self):
        self.proc.send_signal(signal.SIGTERM)
        code = self.proc.wait(timeout=30)
        if code != 0:
            print("".join(self.log), file=sys.stderr)
        return code


def frame(payload, flag=0):
    return struct.pack(">BI", flag, len(payload)) + payload


def parse_frames(body):
    """[(flag, payload)], checking every length prefix against the body."""
    frames, at = [], 0
    while at < len(body):
        assert len(body) - at >= 5, f"truncated frame header at {at}: {body!r}"
        flag, n = struct.unpack(">BI", body[at:at + 5])
        assert len(body) - at - 5 >= n, f"frame at {at} declares {n} bytes"
        frames.append((flag, body[at + 5:at + 5 + n]))
        at += 5 + n
    return frames


def b64decode_segments(text):
    """grpc-web-text bodies are padded base64 per frame, concatenated."""
    out = b""
    for i in range(0, len(text), 4):
        out += base64.b64decode(text[i:i + 4])
    return out


class Reply:
    def __init__(self, status, headers, body, text):
        self.status, self.headers = status, headers
        raw = b64decode_segments(body) if text and status == 200 else body
        self.frames = parse_frames(raw) if status == 200 else []
        self.messages = [p for f, p in self.frames if f == 0]
        trailer_frames = [p for f, p in self.frames if f & 0x80]
        self.trailers = {}
        if trailer_frames:
            for line in trailer_frames[-1].decode().split("\r\n"):
                if line:
                    k, v = line.split(":", 1)
                    self.trailers[k.strip().lower()] = v.strip()
        self.code = int(self.trailers.get("grpc-status", -1))
        self.message = urllib.parse.unquote(self.trailers.get("grpc-message", ""))
        # The trailer frame is the last one.
        self.trailer_last = bool(self.frames) and self.frames[-1][0] & 0x80 == 0x80


def call(port, method, payload=b"", token=TOKEN, text=False, body=None, headers=None,
         conn=None, chunked=False):
    own = conn is None
    conn = conn or http.client.HTTPConnection("127.0.0.1", port, timeout=20)
    h = {"content-type": "application/grpc-web-text" if text else "application/grpc-web+proto",
         "x-grpc-web": "1"}
    if token is not None:
        h["authorization"] = f"Bearer {token}"
    h.update(headers or {})
    if body is None:
        body = frame(payload)
        if text:
            body = base64.b64encode(body)
    if chunked:  # Transfer-Encoding: chunked, 64 KiB a chunk
        body = iter([body[i:i + (64 << 10)] for i in range(0, len(body), 64 << 10)])
    conn.request("POST", SERVICE + method if "/" not in method else method, body=body,
                 headers=h, encode_chunked=chunked)
    r = conn.getresponse()
    reply = Reply(r.status, {k.lower(): v for k, v in r.getheaders()}, r.read(), text)
    if own:
        conn.close()
    return reply


def box_upload(pb, edge, extra_vertices=0, chunk_floats=None, bad_index=False):
    """The unit box, faces inward, one grey emitting surface in group 'all':
    the UploadSceneRequest messages, a header then chunks. extra_vertices
    unused vertices inside the box make the upload larger (and another
    scene); the vertices go in chunks of chunk_floats floats (one chunk
    when None), the faces in a chunk of their own. bad_index: face 0 names
    vertex 8, which does not exist."""
    surface = pb.Surface(name="walls", reflectance=pb.Rgb(r=0.5, g=0.5, b=0.5),
                         emission=pb.Rgb(r=1, g=1, b=1), emitter_group="all")
    verts = []
    for z in (0, 1):
        for y in (0, 1):
            for x in (0, 1):
                verts += [float(x), float(y), float(z)]
    verts += [0.5, 0.5, 0.5] * extra_vertices
    v = lambda x, y, z: x + 2 * y + 4 * z
    quads = [(v(0, 0, 0), v(0, 0, 1), v(1, 0, 1), v(1, 0, 0)),
             (v(0, 1, 0), v(1, 1, 0), v(1, 1, 1), v(0, 1, 1)),
             (v(0, 0, 1), v(0, 1, 1), v(1, 1, 1), v(1, 0, 1)),
             (v(0, 0, 0), v(1, 0, 0), v(1, 1, 0), v(0, 1, 0)),
             (v(0, 0, 0), v(0, 1, 0), v(0, 1, 1), v(0, 0, 1)),
             (v(1, 0, 0), v(1, 0, 1), v(1, 1, 1), v(1, 1, 0))]
    faces = []
    for q in quads:
        faces += [0, *q]
    if bad_index:
        faces[1] = 8
    header = pb.SceneHeader(
        name="web-box", surfaces=[surface], num_vertices=len(verts) // 3, num_faces=6,
        total_bytes=4 * (len(verts) + len(faces)), meshing=pb.MeshingOptions(max_edge_m=edge))
    step = chunk_floats or len(verts)
    chunks = [pb.SceneChunk(vertices=verts[i:i + step]) for i in range(0, len(verts), step)]
    chunks.append(pb.SceneChunk(faces=faces))
    for i, c in enumerate(chunks):
        c.sequence = i
    return [pb.UploadSceneRequest(header=header)] + [pb.UploadSceneRequest(chunk=c) for c in chunks]


def upload_body(messages, text=False):
    """A buffered UploadScene: one frame per message in one body; in -text
    mode each frame base64-encoded on its own, as grpc-web-text clients do."""
    frames = [frame(m.SerializeToString()) for m in messages]
    return b"".join(base64.b64encode(f) for f in frames) if text else b"".join(frames)


def check_uploads(pb, stub, md, port):
    """UploadScene over the HTTP port: its messages buffered in one body."""
    def scene_ids():
        r = call(port, "ListScenes", pb.ListScenesRequest().SerializeToString())
        return sorted(x.scene_id for x in pb.ListScenesResponse.FromString(r.messages[0]).scenes)

    def upload(messages, **kw):
        r = call(port, "UploadScene", body=upload_body(messages, kw.get("text", False)), **kw)
        return r, (pb.UploadSceneResponse.FromString(r.messages[0]) if r.messages else None)

    # Binary: a header and four chunks, 1.7 MB in all: over the cap of a
    # unary body (one 1 MiB message in base64 + 4 KiB), under the upload cap.
    big = box_upload(pb, 0.25, extra_vertices=140000, chunk_floats=150000)
    body = upload_body(big)
    check(len(big) == 5 and (1 << 20) * 4 // 3 + 4096 < len(body) < 2 << 20,
          f"big upload: {len(big)} messages, {len(body)} bytes")
    r, up = upload(big)
    check(r.code == 0 and up and up.scene_id and len(r.messages) == 1 and r.trailer_last,
          f"UploadScene binary, {len(big)} frames: {r.trailers}")
    if up:
        same = stub.UploadScene(iter(big), metadata=md, timeout=30)
        check(same.scene_id == up.scene_id,
              f"the same scene over the gRPC port: {same.scene_id} != {up.scene_id}")
        w = call(port, "WatchScene", pb.WatchSceneRequest(scene_id=up.scene_id).SerializeToString())
        check(w.code == 0 and w.messages and
              pb.SceneStatus.FromString(w.messages[-1]).state == pb.READY,
              f"uploaded over HTTP, WatchScene: {w.trailers}")
    # -text: header and two chunks, each frame base64 on its own; the
    # connection serves on after it (keep-alive).
    small = box_upload(pb, 0.5)
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=20)
    r, up = upload(small, text=True, conn=conn)
    check(r.code == 0 and up and up.scene_id and
          r.headers.get("content-type", "").startswith("application/grpc-web-text"),
          f"UploadScene text: {r.trailers}")
    r = call(port, "ListScenes", b"", conn=conn)
    check(r.code == 0, f"ListScenes after an upload on one connection: {r.trailers}")
    conn.close()
    if up:
        same = stub.UploadScene(iter(small), metadata=md, timeout=30)
        check(same.scene_id == up.scene_id,
              f"the same scene over the gRPC port (text): {same.scene_id} != {up.scene_id}")
        w = call(port, "WatchScene", pb.WatchSceneRequest(scene_id=up.scene_id).SerializeToString(),
                 text=True)
        check(w.code == 0 and w.messages and
              pb.SceneStatus.FromString(w.messages[-1]).state == pb.READY,
              f"uploaded over HTTP (text), WatchScene: {w.trailers}")

    # Refused: nothing new is stored.
    before = scene_ids()
    check(len(before) == 3, f"three scenes: {before}")
    huge = box_upload(pb, 0.5, extra_vertices=190000, chunk_floats=150000)  # 2.3 MB, valid
    for chunked in (False, True):  # a declared length, then a body that runs over
        r = call(port, "UploadScene", body=upload_body(huge), chunked=chunked)
        check(r.code == 8 and "larger than 2097152 bytes (http-max-upload-mb)" in r.message and
              r.headers.get("connection", "").lower() == "close",
              f"upload over --http-max-upload-mb (chunked={chunked}): {r.headers} {r.trailers}")
    r, _ = upload(box_upload(pb, 0.5, bad_index=True))
    check(r.code == 3 and "face 0" in r.message and "vertex index 8 out of range" in r.message,
          f"face index out of range: {r.trailers}")
    # The service refuses at the second message; the rest are never taken.
    msgs = box_upload(pb, 0.5, chunk_floats=6)
    msgs[1].chunk.sequence = 7
    r, _ = upload(msgs)
    check(r.code == 3 and "chunk 7 is out of order" in r.message, f"early refusal: {r.trailers}")
    r = call(port, "UploadScene", body=b"")
    check(r.code == 3 and "upload ended without a SceneHeader" in r.message,
          f"no frames (an empty request stream): {r.trailers}")
    r = call(port, "UploadScene")  # one empty message
    check(r.code == 3 and "neither header nor chunk" in r.message, f"empty message: {r.trailers}")
    header = frame(small[0].SerializeToString())
    r = call(port, "UploadScene", body=header + frame(b"x", flag=1))
    check(r.code == 13 and "compressed" in r.message, f"compressed upload frame: {r.trailers}")
    r = call(port, "UploadScene", body=header + frame(b"grpc-status: 0\r\n", flag=0x80))
    check(r.code == 13 and "only message frames" in r.message, f"trailer frame: {r.trailers}")
    r = call(port, "UploadScene", body=header + frame(b"z" * ((1 << 20) + 1)))
    check(r.code == 8 and "exceeds the limit of 1048576" in r.message,
          f"an upload frame over --max-message-mb: {r.trailers}")
    check(scene_ids() == before, f"refused uploads store nothing: {scene_ids()} != {before}")


def run(grpc, pb, pb_grpc, server, tmp):
    port = server.http_port
    channel = grpc.insecure_channel(f"127.0.0.1:{server.port}")
    stub = pb_grpc.RelightStub(channel)
    md = [("authorization", f"Bearer {TOKEN}")]
    up = stub.UploadScene(iter(box_upload(pb, 0.0625)), metadata=md, timeout=30)
    scene = up.scene_id

    # A client that goes away mid-stream: WatchScene while the box is still
    # being factored, one status read, then the socket closed. The server must
    # cancel the forwarded call (it logs it) and serve on.
    req = frame(pb.WatchSceneRequest(scene_id=scene).SerializeToString())
    s = socket.create_connection(("127.0.0.1", port), timeout=20)
    s.sendall((f"POST {SERVICE}WatchScene HTTP/1.1\r\nHost: x\r\n"
               f"content-type: application/grpc-web+proto\r\n"
               f"authorization: Bearer {TOKEN}\r\ncontent-length: {len(req)}\r\n\r\n").encode()
              + req)
    first = s.recv(4096)
    s.close()
    check(first.startswith(b"HTTP/1.1 200"), f"WatchScene answer: {first[:80]!r}")
    check(b"transfer-encoding: chunked" in first.lower(), "a stream is sent chunked")
    if b"grpc-status" not in first:  # still streaming when the client left
        check(server.wait_log(r"client went away; cancelling /relight\.v1\.Relight/WatchScene"),
              "a client that went away mid-stream cancels its call")
    else:
        print("note: the box was READY before the first status; cancel not exercised",
              file=sys.stderr)

    final = None
    for status in stub.WatchScene(pb.WatchSceneRequest(scene_id=scene), metadata=md, timeout=60):
        final = status
    assert final.state == pb.READY, final

    # Unary, binary: ListScenes with the frame checked byte by byte.
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=20)
    r = call(port, "ListScenes", pb.ListScenesRequest().SerializeToString(), conn=conn)
    check(r.status == 200 and r.headers.get("content-type") == "application/grpc-web+proto",
          f"ListScenes HTTP {r.status} {r.headers}")
    check(len(r.frames) == 2 and r.frames[0][0] == 0 and r.frames[1][0] == 0x80,
          f"ListScenes frames: one message then the trailer frame: {r.frames}")
    check(r.code == 0 and r.trailer_last, f"ListScenes trailers {r.trailers}")
    listed = pb.ListScenesResponse.FromString(r.messages[0]) if r.messages else None
    check(listed and [x.scene_id for x in listed.scenes] == [scene], f"ListScenes: {listed}")
    check("access-control-allow-origin" not in r.headers, "no CORS headers without Origin")
    # Same connection (keep-alive), text mode: GetServerStats.
    r = call(port, "GetServerStats", b"", text=True, conn=conn)
    check(r.headers.get("content-type", "").startswith("application/grpc-web-text"),
          f"text content type {r.headers}")
    check(r.code == 0 and len(r.messages) == 1, f"GetServerStats text: {r.trailers}")
    stats = pb.ServerStats.FromString(r.messages[0]) if r.messages else None
    check(stats is not None and stats.uploads >= 1, f"stats {stats}")
    conn.close()

    # Errors are trailers (HTTP 200); trailers-only also carry them as headers.
    r = call(port, "GetScene", pb.GetSceneRequest(scene_id="no-such-scene").SerializeToString())
    check(r.status == 200 and r.code == 5 and r.message, f"unknown scene: {r.trailers}")
    check(r.headers.get("grpc-status") == "5" and not r.messages,
          f"trailers-only: grpc-status header {r.headers}")
    for token in (None, "wrong"):
        r = call(port, "ListScenes", b"", token=token)
        check(r.code == 16, f"token {token!r}: {r.trailers}")

    big = pb.GetSceneRequest(scene_id="x" * ((1 << 20) + 16)).SerializeToString()
    r = call(port, "GetScene", big)
    check(r.code == 8, f"message over --max-message-mb: {r.trailers}")
    r = call(port, "GetScene", body=frame(b"y" * (3 << 20)))
    check(r.code == 8, f"body over the body cap: {r.status} {r.trailers}")

    r = call(port, "ListScenes", body=b"\x00\x00\x00\x00\x10abc")
    check(r.code == 13 and "frame" in r.message, f"truncated frame: {r.trailers}")
    r = call(port, "ListScenes", body=b"\x00\x00")
    check(r.code == 13, f"truncated header: {r.trailers}")
    r = call(port, "ListScenes", body=frame(b"") + frame(b""))
    check(r.code == 13, f"two request messages: {r.trailers}")
    r = call(port, "ListScenes", text=True, body=b"!!!!")
    check(r.code == 3, f"bad base64: {r.trailers}")
    r = call(port, "NoSuchMethod")
    check(r.code == 12, f"unknown method: {r.trailers}")
    r = call(port, "/other.Service/Foo")
    check(r.code == 12, f"other service: {r.trailers}")
    r = call(port, "Relight")
    check(r.code == 12 and "Solve" in r.message, f"bidi Relight: {r.trailers}")
    r = call(port, "Relight", body=frame(b"") + frame(b""))
    check(r.code == 12 and "Solve" in r.message, f"bidi Relight, two frames: {r.trailers}")
    r = call(port, "ListScenes")
    check(r.code == 0, f"serving after malformed requests: {r.trailers}")

    # Server streaming: GetPatches in chunks of 64, then trailers.
    r = call(port, "GetPatches",
              pb.GetPatchesRequest(scene_id=scene, patches_per_chunk=64).SerializeToString())
    chunks = [pb.PatchChunk.FromString(m) for m in r.messages]
    want_chunks = (up.num_patches + 63) // 64
    check(len(chunks) == want_chunks and want_chunks > 2,
          f"GetPatches: {len(chunks)} chunks, want {want_chunks}")
    check(sum(c.count for c in chunks) == up.num_patches and r.code == 0 and r.trailer_last,
          f"GetPatches patches and trailers {r.trailers}")
    r = call(port, "WatchScene", pb.WatchSceneRequest(scene_id=scene).SerializeToString(),
             text=True)
    check(r.code == 0 and r.messages and
          pb.SceneStatus.FromString(r.messages[-1]).state == pb.READY,
          f"WatchScene text: {r.trailers}")
    # Unary Solve: the page's relight.
    req = pb.RelightRequest(scene_id=scene, groups=pb.GroupEmission(
        scales={"all": pb.Rgb(r=1, g=1, b=1)}))
    r = call(port, "Solve", req.SerializeToString())
    check(r.code == 0 and len(pb.RelightResponse.FromString(r.messages[0]).radiosity) ==
          3 * up.num_patches if r.messages else False, f"Solve: {r.trailers}")

    check_uploads(pb, stub, md, port)

    # CORS: preflight for the configured origin, nothing for another.
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=20)
    pre = {"Origin": ORIGIN, "Access-Control-Request-Method": "POST",
           "Access-Control-Request-Headers": "content-type,x-grpc-web,authorization"}
    conn.request("OPTIONS", SERVICE + "ListScenes", headers=pre)
    res = conn.getresponse()
    res.read()
    h = {k.lower(): v for k, v in res.getheaders()}
    check(res.status == 204 and h.get("access-control-allow-origin") == ORIGIN,
          f"preflight {res.status} {h}")
    check("authorization" in h.get("access-control-allow-headers", "") and
          "x-grpc-web" in h.get("access-control-allow-headers", ""), f"allowed headers {h}")
    conn.request("OPTIONS", SERVICE + "ListScenes", headers={**pre, "Origin": "http://evil.example"})
    res = conn.getresponse()
    res.read()
    h = {k.lower(): v for k, v in res.getheaders()}
    check(res.status == 403 and not any(k.startswith("access-control") for k in h),
          f"preflight for another origin {res.status} {h}")
    conn.close()
    r = call(port, "ListScenes", headers={"Origin": ORIGIN})
    check(r.headers.get("access-control-allow-origin") == ORIGIN and
          "grpc-status" in r.headers.get("access-control-expose-headers", ""),
          f"CORS on a call {r.headers}")
    r = call(port, "ListScenes", headers={"Origin": "http://evil.example"})
    check(r.code == 0 and not any(k.startswith("access-control") for k in r.headers),
          f"no CORS for another origin {r.headers}")

    # Static files: types, index.html, 404, no listing, no traversal.
    def get(path):
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=20)
        c.putrequest("GET", path, skip_accept_encoding=True)
        c.endheaders()
        res = c.getresponse()
        body = res.read()
        c.close()
        return res.status, res.getheader("content-type"), body

    st, ct, body = get("/")
    check(st == 200 and ct.startswith("text/html") and body == b"<p>page</p>", f"/ {st} {ct}")
    st, ct, body = get("/js/app.js?v=1")
    check(st == 200 and ct.startswith("text/javascript") and body == b"let x = 1;",
          f"app.js {st} {ct}")
    check(get("/missing.html")[0] == 404, "missing file 404")
    check(get("/js/")[0] == 404, "a directory without index.html is not listed")
    for path in ("/../secret.txt", "/js/../../secret.txt", "/%2e%2e/secret.txt",
                 "/js/%2E%2E/%2E%2E/secret.txt", "/..%2fsecret.txt", "/link/secret.txt",
                 "/outside-link"):
        st, _, body = get(path)
        check(st == 404 and b"TOP SECRET" not in body, f"traversal {path}: {st}")

    return scene


def listening_ports(pid):
    """TCP ports pid listens on, from /proc (no ss/netstat needed)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        m = re.match(r"socket:\[(\d+)\]", target)
        if m:
            inodes.add(m.group(1))
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            next(f)
            for line in f:
                cols = line.split()
                if cols[3] == "0A" and cols[9] in inodes:  # LISTEN
                    ports.add(int(cols[1].split(":")[1], 16))
    return ports


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--relightd", required=True)
    ap.add_argument("--proto-dir", required=True)
    ap.add_argument("--grpc-python-plugin", required=True)
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="relight-web-") as tmp:
        subprocess.run(
            ["protoc", f"--proto_path={args.proto_dir}", f"--python_out={tmp}",
             f"--grpc_python_out={tmp}",
             f"--plugin=protoc-gen-grpc_python={args.grpc_python_plugin}",
             os.path.join(args.proto_dir, "relight/v1/relight.proto")],
            check=True)
        sys.path.insert(0, tmp)
        import grpc
        from relight.v1 import relight_pb2 as pb
        from relight.v1 import relight_pb2_grpc as pb_grpc

        www = os.path.join(tmp, "www")
        os.makedirs(os.path.join(www, "js"))
        with open(os.path.join(www, "index.html"), "w") as f:
            f.write("<p>page</p>")
        with open(os.path.join(www, "js", "app.js"), "w") as f:
            f.write("let x = 1;")
        with open(os.path.join(tmp, "secret.txt"), "w") as f:
            f.write("TOP SECRET")
        os.symlink(tmp, os.path.join(www, "link"))
        os.symlink(os.path.join(tmp, "secret.txt"), os.path.join(www, "outside-link"))
        with open(os.path.join(tmp, "token"), "w") as f:
            f.write(TOKEN + "\n")

        server = Server(args.relightd, [
            f"--db={tmp}/web.db", "--http-listen=127.0.0.1:0", f"--http-root={www}",
            f"--http-cors-origin={ORIGIN}", f"--token-file={tmp}/token", "--max-message-mb=1",
            "--http-max-upload-mb=2", "--threads=1"])
        try:
            scene = run(grpc, pb, pb_grpc, server, tmp)
            # A taken HTTP port is an error, as a taken gRPC port is.
            taken = subprocess.run([args.relightd, "--listen=127.0.0.1:0",
                                    f"--db={tmp}/taken.db",
                                    f"--http-listen=127.0.0.1:{server.http_port}"],
                                   capture_output=True, text=True, timeout=20)
            check(taken.returncode == 1 and "address already in use" in taken.stderr,
                  f"taken HTTP port: {taken.returncode} {taken.stderr}")
            # A stream the client does not read at shutdown: relightd still
            # exits 0, its calls cancelled or finished.
            s = socket.socket()
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.connect(("127.0.0.1", server.http_port))
            req = frame(pb.GetPatchesRequest(scene_id=scene,
                                             patches_per_chunk=1).SerializeToString())
            s.sendall((f"POST {SERVICE}GetPatches HTTP/1.1\r\nHost: x\r\n"
                       f"content-type: application/grpc-web+proto\r\n"
                       f"authorization: Bearer {TOKEN}\r\n"
                       f"content-length: {len(req)}\r\n\r\n").encode() + req)
            s.recv(1)
        finally:
            code = server.stop()
        s.close()
        check(code == 0, f"relightd exited {code} after SIGTERM")
        check(not any("did not finish" in l for l in server.log), "every call finished")

        plain = Server(args.relightd, [f"--db={tmp}/plain.db"])
        try:
            ports = listening_ports(plain.proc.pid)
            check(ports == {plain.port}, f"without --http-listen only the gRPC port: {ports}")
        finally:
            code = plain.stop()
        check(code == 0, f"plain relightd exited {code}")

        bad = subprocess.run([args.relightd, "--listen=127.0.0.1:0", f"--db={tmp}/tls.db",
                              "--http-listen=0",
                              f"--tls-cert={tmp}/token", f"--tls-key={tmp}/token"],
                             capture_output=True, text=True, timeout=20)
        check(bad.returncode != 0 and "--http-listen serves plaintext only" in bad.stderr,
              f"--http-listen with TLS: {bad.returncode} {bad.stderr}")

    if failures:
        raise SystemExit(f"{len(failures)} check(s) failed")
    print(f"{checks[0]} checks; 1 passed, 0 failed")


if __name__ == "__main__":
    main()
