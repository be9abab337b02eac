"""Passes per second on a Dask cluster against the single-process render,
and the overhead of one task (so that a user knows the smallest useful
work unit).

    python benchmarks/bench_cluster.py [--scene star] [--passes 64] [--repeats 3] [--json out.json]

Rows: the single-process render; LocalCluster with 1 and with 2 worker
processes (each worker's scene is built by a warm-up render first, as a
long-running cluster has it).  Task overhead: a render of 1-pass chunks of a
1x1 film, per task.  Medians over the repeats, interleaved.  On a machine
whose cores the single process already uses, workers share those cores:
the cluster pays off across machines, not on one.
"""

import argparse
import json
from pathlib import Path
import statistics
import sys
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))


def timed(function):
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def main():
    import clrender
    from clrender import api
    from clrender.catalog import resolve_scene
    from clrender.cluster import Cluster, render_on_cluster

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default="star")
    parser.add_argument("--passes", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json")
    args = parser.parse_args()

    scene = clrender.load_scene(resolve_scene(args.scene), {"renderer.spp": args.passes})
    tiny = clrender.load_scene(resolve_scene(args.scene), {"film.width": 1, "film.height": 1})
    clrender.render(scene, passes=1)
    clusters = {n: Cluster(f"local:{n}") for n in (1, 2)}
    try:
        for cluster in clusters.values():
            clrender.render(scene, passes=api.CHUNK_PASSES * 2, cluster=cluster)
        times = {"single process": [], "1 worker": [], "2 workers": []}
        overhead = []
        for _ in range(args.repeats):
            times["single process"].append(timed(lambda: clrender.render(scene)))
            for n, cluster in clusters.items():
                times[f"{n} worker{'s' if n > 1 else ''}"].append(
                    timed(lambda: clrender.render(scene, cluster=cluster)))
            chunks = [(first, 1) for first in range(64)]
            clusters[2].client.run(lambda: None)
            seconds = timed(lambda: list(render_on_cluster(clusters[2], tiny, 0, chunks)))
            overhead.append(seconds / len(chunks) * 2)      # two workers run tasks side by side
    finally:
        for cluster in clusters.values():
            cluster.close()

    rows = []
    base = statistics.median(times["single process"])
    print(f"{args.scene} at {scene.width}x{scene.height}, {args.passes} passes, medians of {args.repeats}")
    print("| run | seconds | passes/s | vs single process |")
    print("|---|---|---|---|")
    for name, values in times.items():
        t = statistics.median(values)
        rows.append({"run": name, "seconds": t, "passes_per_second": args.passes / t, "ratio": base / t})
        print(f"| {name} | {t:.2f} | {args.passes / t:.1f} | {base / t:.2f}x |")
    task = statistics.median(overhead)
    print(f"overhead per task (1-pass 1x1 chunks on 2 workers): {task * 1e3:.1f} ms")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "task_overhead_s": task}, indent=1))


if __name__ == "__main__":
    main()
