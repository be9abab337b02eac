"""Time of the analytic pass (the closed form G alone, method = "analytic")
against the triangle count of a planar light that crosses the horizon of
most shading points: a square of 4 triangles, a toothed ring with a hole of
48 (the shape of scenes/logo's light), the same ring cut into 500 (thin:
500 boundary edges) and a square cut into a grid of 512 (64 boundary
edges).  Each light stands upright through the floor, facing the camera, so
that the floor's points see it cut by their horizon; a block in front sees
it whole.
Diffuse (the form factor), with the analytic Phong lobe (bonus = true, a
Phong floor of exponent 20: the moment too) and with its LTC proxy
(glossyAnalytic = "ltc", one pixel per work-item: the proxy's closed form).

    python benchmarks/bench_boundary_forms.py [--runs 3] [--passes 2] [--size 160x120] [--json out.json]

The scenes are written to a temporary folder.  Reported: seconds per pass,
median of --runs renders of --passes passes each after a warm-up render (the
kernel build), the packet width and the CPU.
"""

import argparse
import json
from pathlib import Path
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "host"))

from polygon_reference import square_fan, square_grid, toothed_ring  # noqa: E402

CENTER = np.array([0.0, 0.5, 0.0])      # the light's centre: its lower part is below the floor
FACING = np.array([0.0, 0.0, 1.0])      # it emits towards +z, the camera's side


# Plane triangles (tests/polygon_reference.py) by name.
LIGHTS = {"square fan": square_fan, "toothed ring": toothed_ring,
          "toothed ring, 200 segments": lambda: toothed_ring(200, 50), "square grid": square_grid}


def light_triangles(flat):
    """The plane's triangles upright in z = 0 around CENTER, wound to face +z."""
    out = []
    for tri in flat:
        p = [CENTER + np.array([u, v, 0.0]) for u, v in tri]
        if np.cross(p[1] - p[0], p[2] - p[0]) @ FACING < 0.0:
            p = [p[0], p[2], p[1]]
        out.append(p)
    return out


def box(lo, hi):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    c = [np.array(v, float) for v in ((x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
                                      (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1))]
    faces = [(4, 5, 6, 7), (1, 0, 3, 2), (0, 4, 7, 3), (5, 1, 2, 6), (3, 7, 6, 2), (0, 1, 5, 4)]
    return [t for a, b, cc, d in faces for t in ((c[a], c[b], c[cc]), (c[a], c[cc], c[d]))]


SHADINGS = {"diffuse": "", "phong": "bonus = true\n", "ltc": 'bonus = true\nglossyAnalytic = "ltc"\n'}


def write_scene(folder, triangles, shading):
    """OBJ + MTL + TOML of the light over a floor with a block; returns the TOML."""
    floor = [np.array(v) for v in ((-4.0, 0.0, -4.0), (4.0, 0.0, -4.0), (4.0, 0.0, 4.0), (-4.0, 0.0, 4.0))]
    shapes = [("light", "light", light_triangles(triangles)),
              ("floor", "floor", [(floor[0], floor[3], floor[2]), (floor[0], floor[2], floor[1])]),
              ("block", "block", box((0.6, 0.0, 0.8), (1.2, 0.5, 1.4)))]
    lines, count = ["mtllib s.mtl"], 0
    for name, material, tris in shapes:
        lines += [f"o {name}", f"usemtl {material}"]
        for tri in tris:
            lines += ["v {:.6f} {:.6f} {:.6f}".format(*v) for v in tri]
            lines.append(f"f {count + 1} {count + 2} {count + 3}")
            count += 3
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "s.obj").write_text("\n".join(lines) + "\n")
    floor_mtl = "Kd 0.6 0.6 0.6\nillum 7" if shading == "diffuse" else "Kd 0.3 0.3 0.3\nKs 0.5 0.5 0.5\nNs 20\nillum 2"
    (folder / "s.mtl").write_text(f"newmtl light\nKe 4 4 4\nnewmtl floor\n{floor_mtl}\n"
                                  "newmtl block\nKd 0.8 0.4 0.1\nillum 7\n")
    toml = folder / "s.toml"
    toml.write_text('[input]\nobjfile = "s.obj"\n[camera]\neye = [0.0, 2.5, 5.0]\nat = [0.0, 0.2, 1.0]\n'
                    'up = [0.0, 1.0, 0.0]\nfov = 50.0\n[film]\nwidth = {w}\nheight = {h}\n[renderer]\n'
                    'type = "polygonal"\nmethod = "analytic"\npixelJitter = false\n'
                    + SHADINGS[shading])
    return toml


def cpu_name():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        return next(line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name"))
    except (OSError, StopIteration):
        return platform.processor()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--passes", type=int, default=2)
    parser.add_argument("--size", default="160x120")
    parser.add_argument("--only", choices=list(SHADINGS))
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    import clrender
    width, height = (int(v) for v in args.size.split("x"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for shading in [s for s in SHADINGS if args.only in (None, s)]:
            for index, (name, make) in enumerate(LIGHTS.items()):
                triangles = make()
                toml = write_scene(Path(tmp) / f"{shading}{index}", triangles, shading)
                toml.write_text(toml.read_text().format(w=width, h=height))
                scene = clrender.load_scene(toml)
                clrender.render(scene, seed=1, passes=1)        # the kernel build
                times = []
                for run in range(args.runs):
                    start = time.perf_counter()
                    clrender.render(scene, seed=2 + run, passes=args.passes)
                    times.append((time.perf_counter() - start) / args.passes)
                rows.append({"shading": shading, "light": name, "triangles": len(triangles),
                             "seconds_per_pass": statistics.median(times), "packet_width": scene.packet_width})
                print(f"{shading:8s} {name:27s} {len(triangles):4d} triangles: "
                      f"{rows[-1]['seconds_per_pass'] * 1e3:9.1f} ms / pass "
                      f"(width {scene.packet_width}, {width}x{height})", flush=True)
    print(f"CPU: {cpu_name()}")
    if args.json:
        Path(args.json).write_text(json.dumps({"cpu": cpu_name(), "size": args.size, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
