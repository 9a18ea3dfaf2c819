#!/usr/bin/python3
"""A client that is not C++: Debian's python3-grpcio against a relightd process.

Generates Python stubs from proto/relight/v1/relight.proto at test time, starts
relightd on a free loopback port with a fresh database, uploads a closed box
(the furnace: uniform reflectance 0.5, uniform emission 1 W/m^2, so radiosity
must be 1 / (1 - 0.5) = 2 W/m^2 on every patch), watches it to READY, relights
it over the bidirectional stream by dense emission and by emitter group, and
stops the server with SIGTERM, which must exit 0 (graceful shutdown).
"""
import argparse
import os
import struct
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from relightd_process import Relightd  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--relightd", required=True)
    ap.add_argument("--proto-dir", required=True)
    ap.add_argument("--grpc-python-plugin", required=True)
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="relight-py-") as tmp:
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

        server = Relightd(args.relightd, f"{tmp}/relight.db")
        try:
            run_client(grpc, pb, pb_grpc, server.address)
        finally:
            code = server.stop(timeout=30)
        if code != 0:
            raise SystemExit(f"relightd exited {code} after SIGTERM")
    print("1 passed, 0 failed")


def box_upload(pb):
    """The unit box, faces inward, one grey emitting surface in group 'all'."""
    surface = pb.Surface(name="walls", reflectance=pb.Rgb(r=0.5, g=0.5, b=0.5),
                         emission=pb.Rgb(r=1, g=1, b=1), emitter_group="all")
    verts = []
    for z in (0, 1):
        for y in (0, 1):
            for x in (0, 1):
                verts += [float(x), float(y), float(z)]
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
    header = pb.SceneHeader(
        name="python-box", surfaces=[surface], num_vertices=8, num_faces=6,
        total_bytes=4 * (len(verts) + len(faces)),
        meshing=pb.MeshingOptions(max_edge_m=0.25))
    yield pb.UploadSceneRequest(header=header)
    yield pb.UploadSceneRequest(chunk=pb.SceneChunk(sequence=0, vertices=verts))
    yield pb.UploadSceneRequest(chunk=pb.SceneChunk(sequence=1, faces=faces))


def run_client(grpc, pb, pb_grpc, address):
    channel = grpc.insecure_channel(address)
    grpc.channel_ready_future(channel).result(timeout=10)
    stub = pb_grpc.RelightStub(channel)
    up = stub.UploadScene(box_upload(pb))
    assert up.scene_id and up.num_patches == 96, up
    final = None
    for status in stub.WatchScene(pb.WatchSceneRequest(scene_id=up.scene_id)):
        final = status
    assert final.state == pb.READY, final

    n = up.num_patches
    requests = [
        pb.RelightRequest(scene_id=up.scene_id, request_id=1,
                          dense=pb.DenseEmission(rgb=[1.0] * (3 * n))),
        pb.RelightRequest(scene_id=up.scene_id, request_id=2,
                          encoding=pb.FLOAT_LE_BYTES,
                          groups=pb.GroupEmission(scales={"all": pb.Rgb(r=1, g=1, b=1)})),
        pb.RelightRequest(scene_id=up.scene_id, request_id=3,
                          groups=pb.GroupEmission(scales={"missing": pb.Rgb(r=1)})),
    ]
    responses = list(stub.Relight(iter(requests)))
    assert [r.request_id for r in responses] == [1, 2, 3], responses
    dense, grouped, bad = responses
    assert dense.error.code == 0 and dense.path == pb.TRIANGULAR_SOLVE, dense.error
    b_dense = list(dense.radiosity)
    b_group = list(struct.unpack(f"<{3 * n}f", grouped.radiosity_le))
    assert grouped.path == pb.GROUP_RESPONSES
    for b in (b_dense, b_group):
        assert len(b) == 3 * n
        worst = max(abs(x - 2.0) / 2.0 for x in b)
        assert worst < 0.02, f"furnace: worst relative error {worst}"
    assert max(abs(a - c) for a, c in zip(b_dense, b_group)) < 1e-4
    assert bad.error.code == grpc.StatusCode.NOT_FOUND.value[0], bad.error
    assert "missing" in bad.error.message


if __name__ == "__main__":
    main()
