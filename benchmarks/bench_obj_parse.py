"""Time read_obj's bulk parse, its numbers read on the OpenCL device
(scene/obj_device.py) and by numpy's text reader, against the per-line
reader on a big generated OBJ.

The mesh is a UV sphere (a grid of quads, each split into two triangles) of
about --triangles triangles, written as `v`, `vn` and `f a//a b//b c//c` lines
in a temporary folder.  Prints the file's size, each parser's median time of
--repeat runs (the device's after one run that loads its program),
triangles per second, the ratios and the CPU.

    python benchmarks/bench_obj_parse.py [--triangles 1300000] [--repeat 3]
"""

import argparse
from pathlib import Path
import statistics
import tempfile
import time

import numpy as np

from clrender.scene import obj_device
from clrender.scene.obj import parse_bulk, parse_lines, read_mapped, read_text


def cpu_name():
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def sphere_obj(triangles):
    """OBJ text of a unit UV sphere with about `triangles` triangles."""
    rows = max(2, int(round((triangles / 2) ** 0.5 / 1.25)))
    cols = max(3, int(round(triangles / (2 * rows))))
    theta = np.linspace(0.0, np.pi, rows + 1)[:, None]
    phi = np.linspace(0.0, 2.0 * np.pi, cols + 1)[None, :]
    xyz = np.stack(np.broadcast_arrays(np.sin(theta) * np.cos(phi), np.cos(theta),
                                       np.sin(theta) * np.sin(phi)), axis=-1).reshape(-1, 3)
    grid = np.arange((rows + 1) * (cols + 1)).reshape(rows + 1, cols + 1) + 1
    a, b = grid[:-1, :-1].ravel(), grid[:-1, 1:].ravel()
    c, d = grid[1:, 1:].ravel(), grid[1:, :-1].ravel()
    faces = np.stack([np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)], axis=1).reshape(-1, 3)
    flat = xyz.ravel().tolist()
    return "".join([
        "o sphere\nusemtl white\n",
        "v %.6f %.6f %.6f\n" * len(xyz) % tuple(flat),
        "vn %.6f %.6f %.6f\n" * len(xyz) % tuple(flat),
        "f %d//%d %d//%d %d//%d\n" * len(faces) % tuple(np.repeat(faces.ravel(), 2).tolist()),
    ]), len(faces)


def median_time(parse, path, text, repeat):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        obj = parse(path, text)
        times.append(time.perf_counter() - start)
    return statistics.median(times), obj


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--triangles", type=int, default=1_300_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "sphere.obj"
        text, count = sphere_obj(args.triangles)
        path.write_text(text)
        size = path.stat().st_size
        start = time.perf_counter()
        text = read_text(path, "OBJ file", "input.objfile")
        read = time.perf_counter() - start
        data = read_mapped(path, "OBJ file", "input.objfile")
        parse_bulk(path, data)
        on_device, device = median_time(parse_bulk, path, data, args.repeat)
        minimum, obj_device.MIN_BYTES = obj_device.MIN_BYTES, len(data) + 1
        bulk, new = median_time(parse_bulk, path, data, args.repeat)
        obj_device.MIN_BYTES = minimum
        lines, old = median_time(parse_lines, path, text, args.repeat)
    same = all(len(x.shapes) == len(old.shapes) and all(
        np.array_equal(a.positions, b.positions) and np.array_equal(a.normals, b.normals)
        for a, b in zip(x.shapes, old.shapes)) for x in (new, device))
    print(f"CPU: {cpu_name()}")
    print(f"file: {size / 1e6:.1f} MB, {count} triangles, {len(text.splitlines())} lines "
          f"(read as text in {read:.2f} s, not counted below)")
    print(f"per-line parse: {lines:7.2f} s  {count / lines / 1e6:6.2f} M triangles/s  (median of {args.repeat})")
    print(f"bulk parse:     {bulk:7.2f} s  {count / bulk / 1e6:6.2f} M triangles/s  (median of {args.repeat})")
    print(f"bulk on device: {on_device:7.2f} s  {count / on_device / 1e6:6.2f} M triangles/s  "
          f"(median of {args.repeat})")
    print(f"ratios: bulk {lines / bulk:.1f}x, on device {lines / on_device:.1f}x faster than per line; "
          f"identical results: {same}")


if __name__ == "__main__":
    main()
