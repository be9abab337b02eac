"""Render passes on a Dask cluster (`--cluster`, CLRENDER_CLUSTER).

The unit of work is a run of passes of the whole image (rendering.pass_chunks);
each task returns its float64 sum and the client adds the sums in pass
order, so the image equals the single-process render of the same seed bit
for bit, whichever worker finished first and whether or not a task was
rerun after its worker died.  The checked scene description is sent to
every worker once (scatter), so workers need no shared filesystem; each
worker builds the scene (BVH, buffers, kernel) once per scene digest
(rendering.Scene.content_digest, computed on the client without a device)
and device, and keeps it for later tasks.  Dask is imported only when a
cluster is asked for.
"""

import logging
import os
import uuid

from .adaptive import Blocks
from .errors import ClrenderError
from .rendering import Scene, block_sums, render_pass_sum

CLUSTER_ENV = "CLRENDER_CLUSTER"
KEY = "--cluster"

# Built scenes of this worker process, by (content digest, device spec): the
# digest leaves out the packet width, which is the worker's own (every width
# renders the same image), but a render asking for another device gets a
# scene built on that one.
_worker_scenes = {}


def cluster_spec(value=None):
    """The --cluster value, else CLRENDER_CLUSTER, else None (no cluster)."""
    return value or os.environ.get(CLUSTER_ENV) or None


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ClrenderError("rendering on a cluster needs Dask: pip install \".[cluster]\"", key=KEY) from None
    return distributed


class Cluster:
    """A connection to a Dask scheduler, or a LocalCluster of N worker
    processes started for it (`local` or `local:N`); a context manager."""

    def __init__(self, spec):
        distributed = _distributed()
        self.spec = spec
        self.local = None
        try:
            if spec == "local" or spec.startswith("local:"):
                workers = spec.partition(":")[2] or str(os.cpu_count() or 1)
                if not workers.isdigit() or int(workers) < 1:
                    raise ClrenderError(f"expected local or local:N with N >= 1, got {spec!r}", key=KEY)
                self.local = distributed.LocalCluster(n_workers=int(workers), threads_per_worker=1,
                                                      processes=True, dashboard_address=":0",
                                                      silence_logs=logging.ERROR)
                self.client = distributed.Client(self.local)
            else:
                self.client = distributed.Client(spec, timeout="10s")
        except ClrenderError:
            raise
        except (OSError, TimeoutError, ValueError) as exc:
            self.close()
            raise ClrenderError(f"cannot reach the Dask scheduler {spec!r} ({exc})", key=KEY) from None

    def close(self):
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        if self.local is not None:
            self.local.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _render_chunk(digest, desc, device, seed, first, count, blocks=None, held=None):
    """On a worker: the sum of passes [first, first + count) of the film; or,
    given `blocks` (adaptive.Blocks' mask), rendering.block_sums of those
    blocks from the passes each holds.  Blocks, not tiles: a worker's packet
    width may differ from the client's."""
    scene = _worker_scenes.get((digest, device))
    if scene is None:
        scene = _worker_scenes[digest, device] = Scene(desc, device=device)
    if blocks is None:
        return render_pass_sum(scene, seed, first, count)
    scene.kernel()      # first: a compiler crash may narrow the packet width, and so the tiles
    return block_sums(scene, Blocks(scene), seed, first, count, blocks, held)


def _task(seed, first, count, blocks=None, chunk_seed=None, held=None):
    """_render_chunk's (seed, first, count, blocks, held) of a chunk."""
    return (seed if chunk_seed is None else chunk_seed), first, count, blocks, held


def render_on_cluster(cluster, scene, seed, chunks, bar=None, on_result=None):
    """Yields the sums of `chunks` in order: (first, count) of passes of
    the whole film, or (first, count, blocks, seed, held) of the pixel
    blocks where `blocks` is true, each from the passes it holds, rendered
    with `seed` (adaptive.py).  `cluster` is a Cluster or a
    spec for one made (and closed) here.  A clrender error in any task
    stops the render with that error; Ctrl-C cancels every task."""
    if not isinstance(cluster, Cluster):
        with Cluster(cluster) as made:
            yield from render_on_cluster(made, scene, seed, chunks, bar, on_result)
        return
    distributed = _distributed()
    client = cluster.client
    digest = scene.content_digest()
    # Keys unique to this render: a finished render releases its keys while
    # the next one (same scene, same passes) may already use them.
    token = uuid.uuid4().hex[:12]
    [desc] = client.scatter([scene.desc], broadcast=True, hash=False)
    futures = [client.submit(_render_chunk, digest, desc, scene.device, *_task(seed, *chunk),
                             key=f"clrender-{token}-{i}-passes-{chunk[0]}-{chunk[0] + chunk[1]}")
               for i, chunk in enumerate(chunks)]
    index = {future.key: i for i, future in enumerate(futures)}
    results, done, ready = {}, 0, 0
    try:
        for future in distributed.as_completed(futures):
            results[index[future.key]] = future.result()
            done += 1
            if bar is not None:
                bar.update(chunks[index[future.key]][1])
            if on_result is not None:
                on_result(done)
            while ready in results:          # in pass order, as soon as the next one is in
                yield results.pop(ready)
                ready += 1
    except BaseException:
        client.cancel(futures)
        raise
