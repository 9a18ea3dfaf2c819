#!/usr/bin/env python3
"""End-to-end test of the `relight` command-line tool against a relightd
process on loopback (a free port, a fresh SQLite file): upload -> wait ->
status -> solve (CSV, JSON, PLY, dense emission file) -> render, the exit
codes and messages of the error paths, bearer tokens, and the physics of the
result: in the Cornell box, light bounced off the red wall reddens the floor
next to it, and off the green wall greens the floor on the other side, both
in the solved numbers and in the rendered image.

Only the Python standard library is used (the PNG is decoded with zlib).
"""
import argparse
import csv
import json
import os
import re
import struct
import subprocess
import sys
import tempfile
import zlib

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from relightd_process import Relightd  # noqa: E402

FAILURES = []


def check(cond, what):
    if not cond:
        FAILURES.append(what)
        print("FAIL:", what, file=sys.stderr)
    return cond


class Cli:
    def __init__(self, binary, address, cwd):
        self.binary, self.address, self.cwd = binary, address, cwd

    def __call__(self, *args, expect=0, env=None):
        full_env = dict(os.environ)
        full_env.pop("RELIGHT_SERVER", None)
        full_env.update(env or {})
        p = subprocess.run([self.binary, "--server", self.address, *args], cwd=self.cwd,
                           capture_output=True, text=True, env=full_env, timeout=300)
        check(p.returncode == expect,
              f"relight {' '.join(args)}: exit {p.returncode}, expected {expect}\n"
              f"stdout: {p.stdout[-2000:]}\nstderr: {p.stderr[-2000:]}")
        return p


def read_png(path):
    """8-bit RGB, non-interlaced PNG -> (width, height, rows of bytes)."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, width, height = 8, b"", 0, 0
    while pos < len(data):
        (length,), kind = struct.unpack(">I", data[pos:pos + 4]), data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and colour == 2 and interlace == 0, "expected 8-bit RGB"
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = 3 * width
    rows, prev = [], bytearray(stride)
    for y in range(height):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - 3] if i >= 3 else 0
            b = prev[i]
            c = prev[i - 3] if i >= 3 else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    return width, height, rows


def region_mean(img, x0, x1, y0, y1):
    """Mean sRGB value per channel over a box given in fractions of the size."""
    w, h, rows = img
    acc, n = [0, 0, 0], 0
    for y in range(int(y0 * h), int(y1 * h)):
        for x in range(int(x0 * w), int(x1 * w)):
            for c in range(3):
                acc[c] += rows[y][3 * x + c]
            n += 1
    return [a / n for a in acc]


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def b(row):
    return [float(row["b_r"]), float(row["b_g"]), float(row["b_b"])]


def max_rel_diff(rows_a, rows_b, scale_b=1.0):
    worst = max(max(abs(x) for x in b(r)) for r in rows_a)
    return max(abs(x - scale_b * y) for ra, rb in zip(rows_a, rows_b) for x, y in zip(b(ra), b(rb))) / worst


def red_green_ratio(rows, surface, predicate):
    sel = [r for r in rows if r["surface"] == surface and predicate(float(r["cx"]))]
    r_sum = sum(b(r)[0] for r in sel)
    g_sum = sum(b(r)[1] for r in sel)
    return r_sum / g_sum, len(sel)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--relight", required=True)
    ap.add_argument("--relightd", required=True)
    ap.add_argument("--data", required=True, help="tests/client/data")
    args = ap.parse_args()
    args.relight, args.relightd, args.data = (os.path.abspath(x) for x in (args.relight, args.relightd, args.data))

    with tempfile.TemporaryDirectory() as tmp:
        server = Relightd(args.relightd, f"{tmp}/relight.db")
        cli = Cli(args.relight, server.address, tmp)
        try:
            run(cli, args, tmp)
        finally:
            check(server.stop() == 0, "relightd exits 0 after SIGTERM")
            if FAILURES:
                print("relightd log:\n" + "".join(server.log[-40:]), file=sys.stderr)
        token_tests(args, tmp)
    if FAILURES:
        raise SystemExit(f"{len(FAILURES)} check(s) failed")
    print("cli end to end: all checks passed")


def run(cli, args, tmp):
    p = cli("list")
    check(p.stdout.splitlines()[0].startswith("SCENE"), "list prints a header")

    # Upload with --wait: progress on stderr, the id alone on stdout's last line.
    p = cli("upload", "builtin:cornell_box", "--name", "Cornell box", "--patches", "1500", "--wait")
    scene = p.stdout.strip().splitlines()[-1]
    check(re.fullmatch(r"[0-9a-f]{32}", scene) is not None, f"upload printed the scene id, got {scene!r}")
    check("READY" in p.stderr and "%" in p.stderr, "upload --wait showed progress to READY")
    p = cli("upload", "builtin:cornell_box", "--name", "Cornell box", "--patches", "1500")
    check(p.stdout.strip().splitlines()[-1] == scene and "cache hit" in p.stderr,
          "a second upload is a cache hit with the same id")

    p = cli("status", scene)
    check("READY" in p.stdout and "ceiling_light" in p.stdout, "status shows READY and the group")
    p = cli("list")
    check(scene in p.stdout and "Cornell box" in p.stdout, "list shows the scene")
    p = cli("watch", scene)
    check("READY" in p.stderr, "watch of a READY scene ends at once")

    # Solve with the scene's own emission, as CSV.
    cli("solve", scene, "-o", "full.csv")
    rows = read_csv(f"{tmp}/full.csv")
    check(1300 < len(rows) < 1700, f"about 1500 patches, got {len(rows)}")
    check(list(rows[0].keys()) == ["patch", "surface", "area_m2", "cx", "cy", "cz", "nx", "ny", "nz",
                                   "b_r", "b_g", "b_b", "h_r", "h_g", "h_b", "lux", "lux_direct"],
          "CSV columns (the original twelve, then incident illuminance appended)")
    light = [r for r in rows if r["surface"] == "light"]
    check(light and all(b(r)[0] > 17 and b(r)[1] > 12 for r in light),
          "light patches radiate at least their emission (17, 12, 4)")
    area = sum(float(r["area_m2"]) for r in rows if r["surface"] == "floor")
    check(abs(area - 0.5528 * 0.5592) < 0.01, f"floor area {area} m^2")

    # Colour bleeding: the red wall is at x ~ 0.55 m, the green wall at x = 0.
    near_red, n1 = red_green_ratio(rows, "floor", lambda x: x > 0.45)
    near_green, n2 = red_green_ratio(rows, "floor", lambda x: x < 0.10)
    print(f"floor red/green ratio: near the red wall {near_red:.3f} ({n1} patches), "
          f"near the green wall {near_green:.3f} ({n2} patches)")
    check(n1 > 5 and n2 > 5, "floor patches near both walls")
    check(near_red > 1.15 * near_green, "the floor is redder next to the red wall")
    ceil_red, _ = red_green_ratio(rows, "ceiling", lambda x: x > 0.45)
    ceil_green, _ = red_green_ratio(rows, "ceiling", lambda x: x < 0.10)
    check(ceil_red > 1.1 * ceil_green, "the ceiling is redder next to the red wall")

    # Group scales are linear: half the light, half the radiosity.
    cli("solve", scene, "--group", "ceiling_light=0.5", "-o", "half.csv")
    half = read_csv(f"{tmp}/half.csv")
    check(max_rel_diff(half, rows, 0.5) < 1e-5, "--group ceiling_light=0.5 halves every patch")

    # A dense emission file that reproduces the light's own emission.
    with open(f"{tmp}/light.csv", "w") as f:
        f.write("patch,r,g,b\n# the light's patches at the uploaded exitance\n")
        for r in light:
            f.write(f"{r['patch']},17,12,4\n")
    cli("solve", scene, "--emission", "light.csv", "-o", "dense.csv")
    check(max_rel_diff(read_csv(f"{tmp}/dense.csv"), rows) < 1e-4,
          "dense emission of the light equals the scene's own emission")

    # JSON and PLY carry the same numbers.
    cli("solve", scene, "-o", "full.json")
    doc = json.load(open(f"{tmp}/full.json"))
    check(doc["scene_id"] == scene and doc["num_patches"] == len(rows), "JSON header")
    check(all(abs(p["radiosity"][0] - float(r["b_r"])) <= 1e-6 * max(1, abs(p["radiosity"][0]))
              for p, r in zip(doc["patches"], rows)), "JSON radiosity equals CSV")
    cli("solve", scene, "-o", "full.ply")
    ply = open(f"{tmp}/full.ply", "rb").read()
    header = ply[:ply.index(b"end_header\n")].decode()
    check("format binary_little_endian 1.0" in header and f"element face {len(rows)}" in header
          and "property uchar red" in header, "PLY header with per-vertex colours and a face per patch")
    p = cli("solve", scene, "-o", "-")
    check(p.stdout.startswith("patch,surface,") and len(p.stdout.splitlines()) == len(rows) + 1,
          "-o - writes CSV to standard output")

    # Render: the red wall is on the left of the published view, the green on the right.
    cli("render", scene, "--width", "160", "-o", "full.png")
    img = read_png(f"{tmp}/full.png")
    check(img[0] == 160 and img[1] == 160, "render --width 160 gives 160x160")
    left = region_mean(img, 0.05, 0.15, 0.3, 0.6)
    right = region_mean(img, 0.85, 0.95, 0.3, 0.6)
    check(left[0] > 1.5 * left[1], f"left wall is red in the image: {left}")
    check(right[1] > 1.15 * right[0] and right[1] > 1.5 * right[2], f"right wall is green in the image: {right}")
    floor_left = region_mean(img, 0.08, 0.25, 0.90, 0.96)
    floor_right = region_mean(img, 0.75, 0.92, 0.90, 0.96)
    print(f"image floor (sRGB): near the red wall {floor_left}, near the green wall {floor_right}")
    check(floor_left[0] / floor_left[1] > floor_right[0] / floor_right[1],
          "the floor is redder next to the red wall in the image")
    p = cli("render", scene, "--width", "64", "--group", "ceiling_light=0.25", "-o", "dim.png")
    exposure = re.search(r"exposure ([0-9.e+-]+)", p.stderr).group(1)
    cli("render", scene, "--width", "64", "--exposure", exposure, "-o", "bright.png")
    dim, bright = region_mean(read_png(f"{tmp}/dim.png"), 0, 1, 0, 1), region_mean(
        read_png(f"{tmp}/bright.png"), 0, 1, 0, 1)
    check(sum(dim) < 0.8 * sum(bright), f"at one exposure, the dimmed image is darker: {dim} vs {bright}")
    cli("render", scene, "--width", "48", "--view", "top", "--flat", "-o", "top.png")
    check(read_png(f"{tmp}/top.png")[0] == 48, "top view, flat shading")

    # An OBJ through the CLI, with its groups side file found next to it.
    p = cli("upload", os.path.join(args.data, "room.obj"), "--max-edge", "0.75", "--wait")
    room = p.stdout.strip().splitlines()[-1]
    check("room.groups" in p.stderr, "the OBJ's groups file is reported")
    p = cli("status", room)
    check("desk" in p.stdout, "the OBJ's emitter group reached the server")
    cli("render", room, "--width", "48", "-o", "room.png")

    # Errors: exit codes and messages a user can act on.
    p = cli("solve", "0" * 32, "-o", "x.csv", expect=4)
    check("0" * 32 in p.stderr, "unknown scene is named")
    p = cli("solve", scene, "--group", "no_such_group=1", "-o", "x.csv", expect=4)
    check("no_such_group" in p.stderr, "unknown group is named")
    with open(f"{tmp}/bad.csv", "w") as f:
        f.write("patch,r,g,b\n999999,1,1,1\n")
    p = cli("solve", scene, "--emission", "bad.csv", "-o", "x.csv", expect=3)
    check("bad.csv:2" in p.stderr and "999999" in p.stderr, f"bad emission file names file:line: {p.stderr}")
    p = cli("upload", os.path.join(args.data, "kd_range.obj"), expect=3)
    check("kd_range.mtl:" in p.stderr, f"broken OBJ names the file and line: {p.stderr}")
    p = cli("upload", os.path.join(tmp, "missing.obj"), expect=3)
    check("missing.obj" in p.stderr, "missing file is named")
    cli("frobnicate", expect=2)
    cli("solve", scene, "--group", "ceiling_light=1", "--emission", "light.csv", "-o", "x.csv", expect=2)
    cli("solve", "0" * 32, "--exposure", "bright", "-o", "x.csv", expect=2)  # checked before the server
    p = cli("solve", scene, expect=2)
    check("-o" in p.stderr, "solve without -o says so")
    cli("solve", scene, "-o", "x.txt", expect=2)
    cli("render", scene, "--view", "sideways", "-o", "x.png", expect=2)
    cli("upload", "builtin:cornell_box", "--max-edge", "0.1", "--patches", "10", expect=2)
    p = cli("solve", scene, "-o", os.path.join(tmp, "no", "such", "dir", "x.csv"), expect=3)
    check("no/such/dir" in p.stderr, "unwritable output is named")
    check(not os.path.exists(f"{tmp}/x.csv"), "failed commands write no output")
    p = subprocess.run([args.relight, "--server", "127.0.0.1:1", "list"], capture_output=True, text=True)
    check(p.returncode == 5 and "is relightd running" in p.stderr, "unreachable server: exit 5 with a hint")
    p = subprocess.run([args.relight, "list"], capture_output=True, text=True, cwd=tmp,
                       env={**os.environ, "RELIGHT_SERVER": cli.address})
    check(p.returncode == 0 and scene in p.stdout, "RELIGHT_SERVER selects the server")
    p = subprocess.run([args.relight, "help", "render"], capture_output=True, text=True)
    check(p.returncode == 0 and "--camera" in p.stdout, "help for a subcommand")

    cli("delete", scene)
    cli("status", scene, expect=4)
    cli("delete", scene, expect=4)


def token_tests(args, tmp):
    with open(f"{tmp}/token", "w") as f:
        f.write("s3cret-token\n")
    with open(f"{tmp}/wrong", "w") as f:
        f.write("not-it\n")
    server = Relightd(args.relightd, f"{tmp}/auth.db", ["--token-file", f"{tmp}/token"])
    try:
        cli = Cli(args.relight, server.address, tmp)
        cli("list", "--token-file", f"{tmp}/token")
        cli("list", env={"RELIGHT_TOKEN_FILE": f"{tmp}/token"})
        p = cli("list", expect=6)
        check("token" in p.stderr, "a missing token says so")
        cli("list", "--token-file", f"{tmp}/wrong", expect=6)
        cli("list", "--token-file", f"{tmp}/absent", expect=3)
    finally:
        check(server.stop() == 0, "relightd exits 0 after SIGTERM")


if __name__ == "__main__":
    main()
