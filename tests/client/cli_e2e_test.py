#!/usr/bin/env python3
"""End-to-end test of the `relight` command-line tool against a relightd
process on loopback (a free port, a fresh SQLite file): upload -> wait ->
status -> solve (CSV, JSON, PLY, dense emission file) -> render, the exit
codes and messages of the error paths, bearer tokens, and the physics of the
result: in the Cornell box, light bounced off the red wall reddens the floor
next to it, and off the green wall greens the floor on the other side, both
in the solved numbers and in the rendered image. Then luminaire layouts: upload
--luminaires, relight luminaires (update and table), the incident illuminance
columns, --circuit linearity, a bad photometric file, and a render with a
circuit off. Then calculation objects (issue #14): illuminance at points and
on work-plane grids of an isotropic source in an all-black room against the
inverse-square and cosine laws, the statistics line against the CSV, grid
add/list/remove, the false-colour PNG, render --grid, the content-addressed
reuse of point sets, and the errors; and a y-up grid in the lit Cornell box,
whose floor gets inter-reflected light.

Only the Python standard library is used (the PNG is decoded with zlib).
"""
import argparse
import csv
import json
import math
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
            luminaire_tests(cli, tmp)
            calculation_tests(cli, tmp)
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


# A downlight: Lambertian below the luminaire, nothing above (gamma 90..180).
DOWNLIGHT_IES = """IESNA:LM-63-2002
[TEST] relight e2e test
[LUMINAIRE] Lambertian downlight
TILT=NONE
1 1000 1 19 1 1 2 0 0 0
1 1 20
0 5 10 15 20 25 30 35 40 45 50 55 60 65 70 75 80 85 90
0
254.648 253.679 250.779 245.971 239.291 230.789 220.532 208.595 195.072 180.063 163.685 146.060 127.324 107.619 87.095 65.908 44.219 22.194 0.000
"""

# The header promises 19 vertical angles; the candela line stops at 3.
BAD_IES = """IESNA:LM-63-2002
[TEST] relight e2e test
TILT=NONE
1 1000 1 19 1 1 2 0 0 0
1 1 20
0 5 10 15 20 25 30 35 40 45 50 55 60 65 70 75 80 85 90
0
254.648 253.679 250.779
"""

LAYOUT_HEADER = "name,circuit,photometry,x,y,z,aim_x,aim_y,aim_z\n"


def incident(row):
    return [float(row["h_r"]), float(row["h_g"]), float(row["h_b"])]


def column_max_rel_diff(rows_a, rows_b, key):
    """max |a - b| / max |a| over the rows, for the numbers `key(row)` gives."""
    worst = max(max(abs(x) for x in key(r)) for r in rows_a)
    return max(abs(x - y) for ra, rb in zip(rows_a, rows_b) for x, y in zip(key(ra), key(rb))) / worst


def everything(row):
    return b(row) + incident(row) + [float(row["lux"]), float(row["lux_direct"])]


def luminaire_tests(cli, tmp):
    """Luminaire layouts on the built-in Cornell box, a coarse mesh of its own
    (its id differs from the box above, so that scene keeps no layout). The
    box is y up: the CLI's default --up for it is y, so an empty aim is -y."""
    with open(f"{tmp}/down.ies", "w") as f:
        f.write(DOWNLIGHT_IES)
    with open(f"{tmp}/L.csv", "w") as f:
        f.write(LAYOUT_HEADER +
                "iso_a,left,isotropic:1000,0.15,0.45,0.15,,,\n"
                "iso_b,right,isotropic:1000,0.40,0.45,0.40,,,\n"
                "spot,,down.ies,0.278,0.5,0.28,,,\n")
    p = cli("upload", "builtin:cornell_box", "--name", "Cornell lit", "--patches", "500",
            "--luminaires", "L.csv")
    lines = p.stdout.strip().splitlines()
    scene = lines[-1] if lines else ""
    check(re.fullmatch(r"[0-9a-f]{32}", scene) is not None and p.stdout == scene + "\n",
          f"upload --luminaires prints the scene id alone, got {p.stdout!r}")
    check(re.search(r"layout v1: 3 luminaires \(3 recomputed, 0 reused\)", p.stderr) is not None,
          f"upload --luminaires reports layout v1: {p.stderr}")
    p = cli("status", scene)
    check("luminaires:     3 (layout v1)" in p.stdout, f"status shows the layout: {p.stdout}")

    # (b) One luminaire moved: only it is recomputed.
    with open(f"{tmp}/L2.csv", "w") as f:
        f.write(LAYOUT_HEADER +
                "iso_a,left,isotropic:1000,0.15,0.45,0.15,,,\n"
                "iso_b,right,isotropic:1000,0.40,0.45,0.30,,,\n"
                "spot,,down.ies,0.278,0.5,0.28,0,-1,0\n")  # the default aim, written out
    p = cli("luminaires", scene, "L2.csv", "--up", "y")
    check(re.search(r"layout v2: 3 luminaires \(1 recomputed, 2 reused\)", p.stderr) is not None,
          f"moving one luminaire recomputes only it: {p.stderr}")

    # (c) The table: fluxes, their total, the aim the up axis gave.
    p = cli("luminaires", scene)
    table = p.stdout.strip().splitlines()
    check(table[0].split()[:3] == ["NAME", "CIRCUIT", "PHOTOMETRY"], f"table header: {table[0]}")
    rows = {line.split()[0]: line.split() for line in table[1:-1]}
    check(sorted(rows) == ["iso_a", "iso_b", "spot"], f"one line per luminaire: {table}")
    fluxes = {name: float(r[-2]) for name, r in rows.items()}
    last = re.fullmatch(r"layout v2: 3 luminaires, total flux ([0-9.]+) lm", table[-1])
    check(last is not None, f"last line: {table[-1]}")
    if last:
        check(abs(float(last.group(1)) - sum(fluxes.values())) <= 0.05 * len(fluxes) + 0.05,
              f"total flux {last.group(1)} is the sum of {fluxes}")
    for name in ("iso_a", "iso_b"):
        check(abs(fluxes.get(name, 0) - 1000) <= 5, f"isotropic:1000 has 1000 lm: {fluxes}")
    # FORMAT may hold a blank ("IES LM-63-2002"): find the aim as the second X,Y,Z.
    aims = {name: re.findall(r"\S+,\S+,\S+", " ".join(r))[1:2] for name, r in rows.items()}
    check(aims.get("spot") == ["0,-1,0"] and aims.get("iso_a") == ["0,-1,0"],
          f"an empty aim in a y-up scene is -y: {table}")
    check(rows.get("spot", [""] * 3)[1] == "spot", "an empty circuit is the luminaire's name")

    # (d) The incident illuminance columns.
    cli("solve", scene, "-o", "lit.csv")
    lit = read_csv(f"{tmp}/lit.csv")
    check(list(lit[0].keys())[-5:] == ["h_r", "h_g", "h_b", "lux", "lux_direct"],
          f"CSV ends in the incident columns: {list(lit[0].keys())}")
    bad_y = [r["patch"] for r in lit
             if abs(float(r["lux"]) - (0.2126 * float(r["h_r"]) + 0.7152 * float(r["h_g"]) +
                                       0.0722 * float(r["h_b"]))) > 1e-5 * max(1.0, float(r["lux"]))]
    check(not bad_y, f"lux is the Rec. 709 Y of h_r h_g h_b (patches {bad_y[:10]})")
    over = [r["patch"] for r in lit if float(r["lux_direct"]) > float(r["lux"]) * (1 + 1e-5) + 1e-5]
    check(not over, f"lux_direct <= lux (patches {over[:10]})")
    check(any(float(r["lux_direct"]) > 0 for r in lit), "some patches are lit directly")

    # The downlight aimed down (the default aim, -y): it lights the floor, not the ceiling.
    cli("solve", scene, "--circuit", "spot=1", "-o", "spot.csv")
    spot = read_csv(f"{tmp}/spot.csv")

    def mean_direct(rows_, surface):
        sel = [float(r["lux_direct"]) for r in rows_ if r["surface"] == surface]
        return sum(sel) / max(1, len(sel))

    floor, ceiling = mean_direct(spot, "floor"), mean_direct(spot, "ceiling")
    print(f"downlight: mean direct lux on the floor {floor:.1f}, on the ceiling {ceiling:.3f}")
    check(floor > 100 and ceiling < 1e-3 * floor,
          f"the downlight lights the floor ({floor}) and not the ceiling ({ceiling})")

    # (e) Linearity: all on = the sum of each circuit and emitter group alone.
    parts = [spot]
    for flag, name in (("--circuit", "left"), ("--circuit", "right"), ("--group", "ceiling_light")):
        cli("solve", scene, flag, f"{name}=1", "-o", f"only_{name}.csv")
        parts.append(read_csv(f"{tmp}/only_{name}.csv"))
    summed = [dict(r) for r in lit]
    for s_row, *p_rows in zip(summed, *parts):
        for key in ("b_r", "b_g", "b_b", "h_r", "h_g", "h_b", "lux", "lux_direct"):
            s_row[key] = sum(float(r[key]) for r in p_rows)
    diff = column_max_rel_diff(lit, summed, everything)
    check(diff < 1e-4, f"no flags = the sum over circuits and groups (max rel diff {diff:.2e})")
    cli("solve", scene, "--circuit", "left=0.5", "-o", "half_left.csv")
    half = read_csv(f"{tmp}/half_left.csv")
    left = parts[1]
    worst = max(float(r["lux_direct"]) for r in left)
    hd = max(abs(float(h["lux_direct"]) - 0.5 * float(r["lux_direct"])) for h, r in zip(half, left)) / worst
    check(worst > 0 and hd < 1e-5, f"--circuit left=0.5 halves its lux_direct (max rel diff {hd:.2e})")
    p = cli("solve", scene, "--circuit", "no_such_circuit=1", "-o", "x.csv", expect=4)
    check("no_such_circuit" in p.stderr, f"unknown circuit is named: {p.stderr}")

    # (f) A bad photometric file: the server's message names the luminaire and the line.
    with open(f"{tmp}/bad.ies", "w") as f:
        f.write(BAD_IES)
    with open(f"{tmp}/L3.csv", "w") as f:
        f.write(LAYOUT_HEADER + "iso_a,left,isotropic:1000,0.15,0.45,0.15,,,\n"
                "broken,,bad.ies,0.3,0.5,0.3,,,\n")
    p = cli("luminaires", scene, "L3.csv", "--up", "y", expect=1)
    check("broken" in p.stderr and re.search(r"line [0-9]+", p.stderr) is not None,
          f"a bad .ies names the luminaire and the file's line: {p.stderr}")
    p = cli("luminaires", scene)
    check(p.stdout.strip().splitlines()[-1].startswith("layout v2:"),
          "a refused layout leaves the old one in place")
    cli("luminaires", scene, "L2.csv", "--up", "sideways", expect=2)
    # Regression: with --server before it, "help" took "--server" for the topic.
    p = cli("help", "luminaires")
    check("--up AXIS" in p.stdout and "default z" in p.stdout, f"help luminaires: {p.stdout}")

    # (g) Render with a circuit off, the rest on, at one exposure.
    p = cli("render", scene, "--width", "64", "-o", "lit.png")
    exposure = re.search(r"exposure ([0-9.e+-]+)", p.stderr).group(1)
    cli("render", scene, "--width", "64", "--exposure", exposure, "--circuit", "left=0",
        "--circuit", "right=1", "--circuit", "spot=1", "--group", "ceiling_light=1", "-o", "left_off.png")
    on_bytes, off_bytes = open(f"{tmp}/lit.png", "rb").read(), open(f"{tmp}/left_off.png", "rb").read()
    check(on_bytes != off_bytes, "a circuit off changes the picture")
    on = region_mean(read_png(f"{tmp}/lit.png"), 0, 1, 0, 1)
    off = region_mean(read_png(f"{tmp}/left_off.png"), 0, 1, 0, 1)
    check(sum(off) < sum(on), f"with a circuit off the picture is darker: {off} vs {on}")
    cornell_grid_tests(cli, tmp, scene)
    cli("delete", scene)


# ------------------------------------------------------ calculation objects --

# A closed 4 x 3 x 2.8 m room, every surface black (nothing is reflected),
# faces facing inward; z up (the .scene default).
BLACK_ROOM = """relight-scene 1
surface floor   0 0 0  0 0 0
surface ceiling 0 0 0  0 0 0
surface walls   0 0 0  0 0 0
v 0 0 0
v 4 0 0
v 4 3 0
v 0 3 0
v 0 0 2.8
v 4 0 2.8
v 4 3 2.8
v 0 3 2.8
f floor 0 1 2 3
f ceiling 4 7 6 5
f walls 0 4 5 1
f walls 3 2 6 7
f walls 0 3 7 4
f walls 1 5 6 2
"""

LUMINAIRE = (2.0, 1.5, 2.5)  # an isotropic source of 1000 lm
INTENSITY_CD = 1000 / (4 * math.pi)


def planar_lux(point, normal):
    """Direct illuminance of the isotropic source on a plane of unit normal
    `normal` at `point`: I cos(theta) / d^2 (0 when it faces away)."""
    d = [LUMINAIRE[k] - point[k] for k in range(3)]
    r = math.sqrt(sum(x * x for x in d))
    cos = sum(d[k] * normal[k] for k in range(3)) / r
    return INTENSITY_CD * max(0.0, cos) / (r * r)


STATS_LINE = re.compile(r"Em=(\S+) Emin=(\S+) Emax=(\S+) U0=(\S+)")


def stats_of(p):
    """The four numbers of the last line of stdout, or None."""
    lines = p.stdout.strip().splitlines()
    m = STATS_LINE.fullmatch(lines[-1]) if lines else None
    check(m is not None, f"last line of stdout is Em=... Emin=... Emax=... U0=...: {p.stdout!r}")
    return [float(x) for x in m.groups()] if m else None


def close(a, b, rel, abs_=0.0):
    return abs(a - b) <= rel * max(abs(a), abs(b)) + abs_


def result_csv(path):
    """The CSV a command wrote, or [] (a failure) when it wrote none."""
    if not check(os.path.exists(path), f"{os.path.basename(path)} was written"):
        return []
    return read_csv(path)


def result_png(path):
    """The PNG a command wrote, or an empty 0x0 image (a failure)."""
    if not check(os.path.exists(path), f"{os.path.basename(path)} was written"):
        return 0, 0, []
    return read_png(path)


ILLUMINANCE_COLUMNS = ["x", "y", "z", "e_direct", "e_indirect", "e", "e_r", "e_g", "e_b"]


def check_illuminance_csv(rows, what):
    check(rows and list(rows[0].keys()) == ILLUMINANCE_COLUMNS, f"{what}: CSV columns {rows[:1]}")
    bad = [r for r in rows
           if not close(float(r["e"]), float(r["e_direct"]) + float(r["e_indirect"]), 1e-5, 1e-6)
           or float(r["e_indirect"]) < 0
           or not close(float(r["e"]), 0.2126 * float(r["e_r"]) + 0.7152 * float(r["e_g"]) +
                        0.0722 * float(r["e_b"]), 1e-5, 1e-6)]
    check(not bad, f"{what}: e = e_direct + e_indirect = Y of e_r e_g e_b: {bad[:3]}")


def check_stats(stats, values, weights, what):
    """Em/Emin/Emax/U0 of the last line against the CSV's e (area weights)."""
    if not stats or not values:
        return
    em = sum(v * w for v, w in zip(values, weights)) / sum(weights)
    want = [em, min(values), max(values), min(values) / em if em > 0 else 0]
    for name, got, exp in zip(("Em", "Emin", "Emax", "U0"), stats, want):
        check(close(got, exp, 2e-5, 1e-6), f"{what}: {name}={got} but the CSV gives {exp}")


def calculation_tests(cli, tmp):
    with open(f"{tmp}/black.scene", "w") as f:
        f.write(BLACK_ROOM)
    with open(f"{tmp}/iso.csv", "w") as f:
        f.write("name,circuit,photometry,x,y,z\n"
                f"iso,iso,isotropic:1000,{LUMINAIRE[0]},{LUMINAIRE[1]},{LUMINAIRE[2]}\n")
    p = cli("upload", "black.scene", "--name", "black room", "--patches", "200", "--luminaires", "iso.csv")
    scene = p.stdout.strip().splitlines()[-1] if p.stdout.strip() else ""

    # (a) Points: inverse square straight below, cosine off-axis and on tilted
    # planes, in input order; nothing reflected in a black room.
    s = math.sqrt(0.5)
    points = [((2, 1.5, 0.8), (0, 0, 1)),        # straight below, h = 1.7 m
              ((3, 1.5, 0.8), (0, 0, 1)),        # 1 m aside
              ((3, 1.5, 0.8), (-1, 0, 0)),       # a vertical plane facing the source's side
              ((0.5, 0.25, 0.01), (0, 0, 1)),    # near a corner of the floor
              ((2, 2.5, 1.2), (0, -s, s)),       # tilted 45 degrees towards the source
              ((3.9, 2.9, 2.7), (-0.6, 0, -0.8))]  # near the ceiling, facing down and in
    with open(f"{tmp}/points.csv", "w") as f:
        f.write("x,y,z,nx,ny,nz\n# calculation points\n")
        for (x, y, z), (nx, ny, nz) in points:
            f.write(f"{x},{y},{z},{nx},{ny},{nz}\n")
    p = cli("illuminance", scene, "--points", "points.csv", "-o", "points_out.csv")
    rows = result_csv(f"{tmp}/points_out.csv")
    check(len(rows) == len(points), f"one row per point: {len(rows)} for {len(points)}")
    check_illuminance_csv(rows, "--points")
    for (pos, normal), r in zip(points, rows):
        want = planar_lux(pos, normal)
        check(all(close(float(r[k]), v, 1e-12) for k, v in zip("xyz", pos)),
              f"the row's x,y,z are the input point's: {r} vs {pos}")
        check(close(float(r["e_direct"]), want, 0.01),
              f"e_direct at {pos} facing {normal}: {r['e_direct']} lx, I cos/d^2 = {want:.4f} lx")
        check(abs(float(r["e_indirect"])) <= 1e-6 * max(1.0, want),
              f"a black room reflects nothing: e_indirect {r['e_indirect']} at {pos}")
        check(close(float(r["e_r"]), float(r["e_g"]), 1e-6) and close(float(r["e_g"]), float(r["e_b"]), 1e-6),
              f"a white source lights every channel alike: {r}")
    print(f"points: straight below {rows[0]['e_direct'] if rows else '?'} lx "
          f"(I/h^2 = {INTENSITY_CD / 1.7 ** 2:.4f} lx)")
    stats = stats_of(p)
    check_stats(stats, [float(r["e"]) for r in rows], [1] * len(rows), "--points")
    name = re.search(r"(points-[0-9a-f]{16})", p.stderr)
    check(name is not None and "precomputed in" in p.stderr,
          f"the point set is named by its content and precomputed: {p.stderr}")
    # The same file again reuses the server's object; its numbers are the same.
    p2 = cli("illuminance", scene, "--points", "points.csv", "-o", "points_again.csv")
    check("precomputed before" in p2.stderr and (name is None or name.group(1) in p2.stderr),
          f"a rerun with the same points reuses them: {p2.stderr}")
    check(result_csv(f"{tmp}/points_again.csv") == rows, "a rerun gives the same CSV")
    # Half the circuit, half the light.
    p3 = cli("illuminance", scene, "--points", "points.csv", "--circuit", "iso=0.5", "-o", "half_points.csv")
    half = result_csv(f"{tmp}/half_points.csv")
    check(all(close(float(h["e"]), 0.5 * float(r["e"]), 1e-5, 1e-7) for h, r in zip(half, rows)),
          "--circuit iso=0.5 halves every point")
    s3 = stats_of(p3)
    if stats and s3:
        check(close(s3[0], 0.5 * stats[0], 1e-5) and close(s3[3], stats[3], 1e-5),
              f"half the light: half Em, the same U0: {s3} vs {stats}")
    # A plane facing away from the source gets nothing; other points differ,
    # so the set gets its own name.
    with open(f"{tmp}/away.csv", "w") as f:
        f.write("x,y,z,nx,ny,nz\n2,1.5,0.8,0,0,-1\n2,1.5,0.8,1,0,0\n")
    p = cli("illuminance", scene, "--points", "away.csv", "-o", "away_out.csv")
    away = result_csv(f"{tmp}/away_out.csv")
    check(len(away) == 2 and all(abs(float(r["e"])) < 1e-6 for r in away),
          f"facing away from the source (or edge-on): 0 lx: {away}")
    other = re.search(r"(points-[0-9a-f]{16})", p.stderr)
    check(other is not None and name is not None and other.group(1) != name.group(1),
          "different points, a different name")

    # (b) A work-plane grid: add, list, CSV against the inverse-square law.
    p = cli("grid", scene, "add", "--workplane", "0.8", "--area", "0,0,4,3", "--spacing", "0.25",
            "--name", "desk")
    check(re.fullmatch(r"grid desk: 192 points, 16 x 12 cells of 0.25 x 0.25 m \(spacing 0.25 m, "
                       r"12 m\^2\) in [0-9.]+ ms \(server: gather [0-9.]+ s, direct [0-9.]+ s, "
                       r"[0-9]+ pairs, [0-9]+ patches seen\)\n", p.stdout) is not None,
          f"grid add reports the grid: {p.stdout!r}")
    p = cli("grid", scene, "add", "--workplane", "0.8", "--name", "whole")  # the EN 12464-1 spacing
    m = re.search(r"spacing ([0-9.e+-]+) m", p.stdout)
    en = 0.2 * 5 ** math.log10(4)
    check(m is not None and close(float(m.group(1)), en, 1e-3),
          f"the default spacing is 0.2 x 5^log10(4) = {en:.4f} m: {p.stdout!r}")
    p = cli("grid", scene, "list")
    table = p.stdout.strip().splitlines()
    check(table and table[0].split() == ["NAME", "KIND", "POINTS", "SPACING_M", "AREA_M2", "CELLS", "PLACE"],
          f"grid list header: {table[:1]}")
    listed = {line.split()[0]: line.split() for line in table[1:]}
    check(listed.get("desk") == ["desk", "workplane", "192", "0.25", "12", "16x12", "z=0.8:0,0,4,3"],
          f"grid list line for desk: {listed.get('desk')}")
    check("whole" in listed and listed["whole"][6] == "z=0.8:scene", f"a whole-scene work plane: {listed.get('whole')}")
    check(name is not None and listed.get(name.group(1), [None, None])[1] == "points",
          f"the point set is listed too: {table}")

    p = cli("illuminance", scene, "--grid", "desk", "-o", "desk.csv")
    grid_rows = result_csv(f"{tmp}/desk.csv")
    check(len(grid_rows) == 192, f"192 grid rows, got {len(grid_rows)}")
    check_illuminance_csv(grid_rows, "--grid")
    xs = sorted({float(r["x"]) for r in grid_rows})
    ys = sorted({float(r["y"]) for r in grid_rows})
    check(len(xs) == 16 and len(ys) == 12 and close(xs[0], 0.125, 1e-9) and close(xs[-1], 3.875, 1e-9)
          and close(ys[0], 0.125, 1e-9) and close(ys[-1], 2.875, 1e-9)
          and all(close(float(r["z"]), 0.8, 1e-9) for r in grid_rows),
          f"points at the cell centres, half a cell in from the border: x {xs[:2]}..{xs[-1:]}, y {ys[:2]}..")
    worst = max((abs(float(r["e_direct"]) / planar_lux((float(r["x"]), float(r["y"]), float(r["z"])),
                                                        (0, 0, 1)) - 1) for r in grid_rows), default=1)
    check(worst < 0.01, f"every grid point within 1% of I h / d^3 (worst {worst:.2e})")
    check(all(abs(float(r["e_indirect"])) <= 1e-6 * max(1.0, float(r["e"])) for r in grid_rows),
          "no indirect light on the black room's grid")
    grid_stats = stats_of(p)
    check_stats(grid_stats, [float(r["e"]) for r in grid_rows], [1] * len(grid_rows), "--grid")

    # (c) The false-colour PNG: its size as docs/cli.md gives it, the legend,
    # and brighter cells under the source than in the corners.
    p = cli("illuminance", scene, "--grid", "desk", "-o", "desk.png")
    png_stats = stats_of(p)
    check(png_stats and grid_stats and all(close(a, b, 1e-5) for a, b in zip(png_stats, grid_stats)),
          f"the PNG run prints the same statistics: {png_stats} vs {grid_stats}")
    img = result_png(f"{tmp}/desk.png")
    cell = min(48, max(2, 600 // 16))
    m = re.search(r"wrote \S*desk\.png \((\d+)x(\d+), 16 x 12 cells of (\d+) px\)", p.stderr)
    check(m is not None and (int(m.group(1)), int(m.group(2))) == (img[0], img[1]) and int(m.group(3)) == cell,
          f"the PNG is {img[0]}x{img[1]}: {p.stderr}")
    check(img[1] == 10 + 14 + 8 + max(12 * cell, 200) + 8 + 14 + 10, f"plot height {img[1]}")
    check(img[0] >= 10 + 16 * cell + 12 + 18 + 120 + 10, f"plot width {img[0]}")
    w, h, pixels = img

    def block(iu, iv):
        """Mean colour of cell (iu, iv) (v up: row 0 at the bottom)."""
        x0, y0 = 10 + iu * cell, 32 + (11 - iv) * cell
        return region_mean(img, x0 / w, (x0 + cell) / w, y0 / h, (y0 + cell) / h)

    def luma(c):
        return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]

    if w > 10 + 16 * cell + 12 + 18 and h > 32 + 12 * cell:
        centre, corner = block(7, 5), block(0, 0)
        check(luma(centre) > luma(corner) + 40, f"the cell under the source is brighter: {centre} vs {corner}")
        bar_x = 10 + 16 * cell + 12 + 9
        top = pixels[32][3 * bar_x:3 * bar_x + 3]
        bottom = pixels[32 + max(12 * cell, 200) - 1][3 * bar_x:3 * bar_x + 3]
        check(top[0] > 200 and top[1] > 200 and top[2] < 100, f"the legend's top is yellow: {list(top)}")
        check(bottom[2] > bottom[1] and max(bottom) < 120, f"the legend's bottom is dark violet: {list(bottom)}")

    # (d) render --grid: the grid's colours over the view, legend and statistics kept.
    p = cli("render", scene, "--grid", "desk", "--camera", "2,1.5,12,2,1.5,0", "--up", "0,1,0",
            "--width", "96", "--height", "96", "-o", "over.png")
    over = result_png(f"{tmp}/over.png")
    check(over[1] == 10 + 14 + 8 + 200 + 8 + 14 + 10 and over[0] >= 10 + 96 + 12 + 18 + 120 + 10,
          f"render --grid adds the legend and statistics around the view: {over[0]}x{over[1]}")
    over_stats = stats_of(p)
    check(over_stats and grid_stats and all(close(a, b, 1e-5) for a, b in zip(over_stats, grid_stats)),
          f"render --grid prints the grid's statistics: {p.stdout!r}")
    ow, oh = over[0], over[1]
    # The view is at (10, 32); its centre sees the grid (the black floor elsewhere).
    if ow > 0:
        mid = region_mean(over, (10 + 40) / ow, (10 + 56) / ow, (32 + 40) / oh, (32 + 56) / oh)
        check(luma(mid) > 60, f"the grid is drawn over the black room: {mid}")
    p = cli("render", scene, "--camera", "2,1.5,12,2,1.5,0", "--up", "0,1,0", "--width", "96",
            "--height", "96", "-o", "plain.png")
    plain = result_png(f"{tmp}/plain.png")
    check(plain[0] == 96 and plain[1] == 96, "render without --grid keeps its size")

    # (e) Errors.
    with open(f"{tmp}/bad_points.csv", "w") as f:
        f.write("x,y,z,nx,ny,nz\n1,1,1,0,0,1\n1,1,oops,0,0,1\n")
    p = cli("illuminance", scene, "--points", "bad_points.csv", "-o", "bad_out.csv", expect=3)
    check("bad_points.csv: line 3: column z:" in p.stderr and "oops" in p.stderr,
          f"a bad row names file, line and column: {p.stderr}")
    check(not os.path.exists(f"{tmp}/bad_out.csv"), "a refused point file writes nothing")
    p = cli("illuminance", "0" * 32, "--points", "bad_points.csv", "-o", "bad_out.csv", expect=3)
    check("line 3" in p.stderr, "the point file is checked before the server is asked")
    with open(f"{tmp}/zero_normal.csv", "w") as f:
        f.write("x,y,z,nx,ny,nz\n1,1,1,0,0,0\n")
    p = cli("illuminance", scene, "--points", "zero_normal.csv", "-o", "bad_out.csv", expect=3)
    check("zero_normal.csv: line 2: column nx:" in p.stderr, f"a zero normal is named: {p.stderr}")
    p = cli("illuminance", scene, "--grid", "no_such_grid", "-o", "x.csv", expect=4)
    check("no_such_grid" in p.stderr, f"an unknown grid is named: {p.stderr}")
    p = cli("render", scene, "--grid", "no_such_grid", "-o", "x.png", expect=4)
    check("no_such_grid" in p.stderr, f"render --grid names an unknown grid: {p.stderr}")
    p = cli("illuminance", scene, "--grid", "desk", "--circuit", "no_such_circuit=1", "-o", "x.csv", expect=4)
    check("no_such_circuit" in p.stderr, f"an unknown circuit is named: {p.stderr}")
    cli("illuminance", scene, "--grid", "desk", "--points", "points.csv", "-o", "x.csv", expect=2)
    cli("illuminance", scene, "--grid", "desk", expect=2)
    cli("illuminance", scene, "--points", "points.csv", "-o", "x.png", expect=2)
    cli("illuminance", scene, "--grid", "desk", "-o", "x.txt", expect=2)
    cli("illuminance", scene, "--grid", "desk", "--circuit", "iso", "-o", "x.csv", expect=2)
    cli("grid", scene, "add", "--workplane", "0.8", expect=2)  # no --name
    cli("grid", scene, "add", "--name", "n", expect=2)  # no --workplane
    cli("grid", scene, "add", "--workplane", "0.8", "--up", "-z", "--name", "n", expect=2)
    cli("grid", scene, "add", "--workplane", "0.8", "--area", "4,0,0,3", "--name", "n", expect=2)
    cli("grid", scene, "frobnicate", expect=2)
    cli("grid", scene, "list", "--name", "desk", expect=2)
    if name:
        p = cli("illuminance", scene, "--grid", name.group(1), "-o", "x.png", expect=2)
        check("not a grid" in p.stderr, f"a point set has no plot: {p.stderr}")
    check(not any(os.path.exists(f"{tmp}/x.{e}") for e in ("csv", "png", "txt")),
          "failed commands write no output")
    # Remove: gone from the list, and then unknown.
    cli("grid", scene, "remove", "--name", "whole")
    p = cli("grid", scene, "list")
    check("whole" not in p.stdout and "desk" in p.stdout, f"grid remove: {p.stdout}")
    cli("grid", scene, "remove", "--name", "whole", expect=4)
    cli("delete", scene)


def cornell_grid_tests(cli, tmp, scene):
    """A y-up work plane in the lit Cornell box (luminaire_tests' scene): the
    plan axes are x and z, and the white room reflects light onto it."""
    # x from 0.0625 to 0.5 (7 cells of 1/16 m), z from 0.125 to 0.375 (4 cells):
    # binary fractions, so the cell counts are exact.
    p = cli("grid", scene, "add", "--workplane", "0.1", "--up", "y", "--area", "0.0625,0.125,0.5,0.375",
            "--spacing", "0.0625", "--name", "box_floor")
    check(re.search(r"28 points, (4 x 7|7 x 4) cells of 0.0625 x 0.0625 m \(spacing 0.0625 m, 0.109375 m\^2\)",
                    p.stdout) is not None, f"a 0.4375 x 0.25 m rectangle at 1/16 m: {p.stdout!r}")
    p = cli("grid", scene, "list")
    check(re.search(r"box_floor\s+workplane\s+28\s+0\.0625\s+0\.109375\s+(4x7|7x4)\s+"
                    r"y=0\.1:0\.0625,0\.125,0\.5,0\.375\n", p.stdout) is not None,
          f"listed in the order --area takes: {p.stdout}")
    p = cli("illuminance", scene, "--grid", "box_floor", "-o", "box_floor.csv")
    rows = result_csv(f"{tmp}/box_floor.csv")
    check(len(rows) == 28, f"28 rows, got {len(rows)}")
    check_illuminance_csv(rows, "Cornell box grid")
    check(all(close(float(r["y"]), 0.1, 1e-9) and 0.0625 < float(r["x"]) < 0.5 and 0.125 < float(r["z"]) < 0.375
              for r in rows), f"up y: the plane is at y = 0.1 over x (0.0625..0.5) and z (0.125..0.375): {rows[:2]}")
    check(len({float(r["x"]) for r in rows}) == 7 and len({float(r["z"]) for r in rows}) == 4,
          "7 columns along x, 4 along z")
    # Points inside the blocks (the plane cuts through both) see nothing; every
    # other point gets light reflected by the white box.
    seen = [r for r in rows if float(r["e"]) > 0]
    check(len(seen) >= len(rows) // 2 and all(float(r["e_indirect"]) > 0 for r in seen),
          f"the white box reflects light onto every point outside the blocks ({len(seen)} of {len(rows)})")
    check(all(float(r["e_direct"]) == 0 and float(r["e_indirect"]) == 0 for r in rows if r not in seen),
          "a point inside a block gets no light at all")
    check(any(float(r["e_direct"]) > 0 for r in rows), "the luminaires light the plane directly")
    stats = stats_of(p)
    check_stats(stats, [float(r["e"]) for r in rows], [1] * len(rows), "Cornell box grid")
    # Only the emitting ceiling light: no luminaire light, indirect light remains.
    p = cli("illuminance", scene, "--grid", "box_floor", "--group", "ceiling_light=1", "-o", "box_light.csv")
    lit = result_csv(f"{tmp}/box_light.csv")
    check(len(lit) == len(rows) and all((float(a["e"]) > 0) == (float(b["e"]) > 0) and
                                        float(a["e"]) < float(b["e"]) or float(b["e"]) == 0
                                        for a, b in zip(lit, rows)),
          "the ceiling light alone lights the same points, less than everything on")
    p = cli("illuminance", scene, "--grid", "box_floor", "-o", "box_floor.png")
    img = result_png(f"{tmp}/box_floor.png")
    m = re.search(r"\((\d+)x(\d+), (\d+) x (\d+) cells of 48 px\)", p.stderr)
    check(m is not None and (int(m.group(1)), int(m.group(2))) == img[:2]
          and img[1] == 10 + 14 + 8 + max(48 * int(m.group(4)), 200) + 8 + 14 + 10,
          f"a plot of 48 px cells: {img[:2]}, {p.stderr}")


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
