"""Passes on a Dask cluster (LocalCluster worker processes on this machine):
the image equals the single-process render bit for bit, survives a worker
killed mid-render, and a clrender error in a task is the one-line error."""

import copy
import dataclasses
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

import clrender
from clrender import api

from conftest import SCENES
from test_loader import write_scene

distributed = pytest.importorskip("distributed")
from clrender import cluster as cluster_module  # noqa: E402
from clrender.cluster import Cluster, render_on_cluster  # noqa: E402
from clrender.rendering import Scene, render_pass_sum  # noqa: E402

pytestmark = pytest.mark.slow
SMALL = {"film.width": 48, "film.height": 32}


@pytest.fixture(scope="module")
def cluster():
    with Cluster("local:2") as made:
        yield made


@pytest.mark.parametrize("path,overrides", [
    (SCENES / "star" / "star.toml", {"renderer.spp": 20}),                       # polygonal, shadowed
    (SCENES / "mis" / "mis.toml", {"renderer.spp": 19, "renderer.emitterSamples": 2}),   # direct, MIS
    (SCENES / "star" / "star.toml", {"renderer.spp": 24, "renderer.adaptive": True,      # adaptive rounds
                                     "renderer.noiseThreshold": 0.05, "renderer.minPasses": 4}),
])
def test_cluster_image_equals_single_process_bit_for_bit(cluster, path, overrides):
    scene = clrender.load_scene(path, dict(SMALL, **overrides))
    assert len(api.pass_chunks(scene.integrator.passes())) >= 3     # several tasks, a partial last one
    here = clrender.render(scene, seed=11)
    there = clrender.render(scene, seed=11, cluster=cluster)
    np.testing.assert_array_equal(there, here)
    assert here.max() > 0


def test_a_render_to_a_target_on_a_cluster_equals_single_process_bit_for_bit(cluster):
    """One sequence checked by its sentinels, half B's catch-up, then halves
    (adaptive.py), on a film of enough sentinel cells."""
    scene = clrender.load_scene(SCENES / "star" / "star.toml", {
        "film.width": 128, "film.height": 128, "renderer.adaptive": True, "renderer.minPasses": 4})
    here = clrender.render(scene, seed=12, passes=12, target_error=1e-9)
    there = clrender.render(scene, seed=12, passes=12, target_error=1e-9, cluster=cluster)
    np.testing.assert_array_equal(there, here)
    assert here.max() > 0


def test_worker_killed_mid_render_changes_nothing(tmp_path):
    scene = clrender.load_scene(SCENES / "star" / "star.toml", dict(SMALL, **{"renderer.spp": 96}))
    expected = clrender.render(scene, seed=4)
    chunks = api.pass_chunks(96)
    with Cluster("local:2") as cluster:
        pids = list(cluster.client.run(os.getpid).values())
        killed = []

        def kill_one(done):
            if not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
        total = np.zeros((expected.shape[0] * expected.shape[1], 4), dtype=np.float64)
        for chunk_sum in render_on_cluster(cluster, scene, 4, chunks, on_result=kill_one):
            total += chunk_sum
    assert killed and not total[:, 3].any()
    image = (total[:, :3] / 96).reshape(expected.shape).astype(np.float32)
    np.testing.assert_array_equal(image, expected)


def test_error_in_a_task_is_the_one_line_error(tmp_path):
    """The workers cannot open the device: the task's ClrenderError stops
    the render, exit 1, no output file."""
    out = tmp_path / "out.exr"
    result = subprocess.run([sys.executable, "-m", "clrender", "render", str(write_scene(tmp_path)),
                             "-o", str(out), "--cluster", "local:1", "--device", "no-such-device"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 1, result.stderr
    lines = [line for line in result.stderr.strip().splitlines() if line.startswith("clrender:")]
    assert lines == [line for line in result.stderr.strip().splitlines() if line.strip()][-1:]
    assert "no OpenCL device matches 'no-such-device'" in lines[-1]
    assert not out.exists()


def test_a_worker_builds_the_scene_again_when_a_material_changes(monkeypatch):
    """A worker keeps its scenes by content digest: the same scene with one
    material changed (here a Phong material made Lambertian, illum 7) is
    built anew, not the one built before reused."""
    monkeypatch.setattr(cluster_module, "_worker_scenes", {})
    phong = clrender.load_scene(SCENES / "glossy" / "glossy.toml", dict(SMALL, **{"renderer.spp": 1}))
    desc = copy.copy(phong.desc)
    desc.materials = list(desc.materials)
    index = next(i for i, m in enumerate(desc.materials) if m.is_phong)
    desc.materials[index] = dataclasses.replace(desc.materials[index], illum=7)
    lambert = Scene(desc)
    here = [render_pass_sum(scene, 3, 0, 1) for scene in (phong, lambert)]
    assert not np.array_equal(*here)
    for scene, expected in zip((phong, lambert), here):
        there = cluster_module._render_chunk(scene.content_digest(), scene.desc, scene.device, 3, 0, 1)
        np.testing.assert_array_equal(there, expected)
    assert len(cluster_module._worker_scenes) == 2


def test_bad_cluster_spec_is_one_line():
    with pytest.raises(clrender.ClrenderError, match="--cluster"):
        Cluster("local:zero")


def test_report_reference_on_the_cluster_is_the_same(cluster, tmp_path):
    from clrender.report import estimators
    from clrender.report.reference import make_reference
    from clrender.scene.loader import load_description
    path = SCENES / "star" / "star.toml"
    plan = estimators.plan_for(load_description(path, SMALL, warn=False), 1)
    kwargs = dict(passes=18, samples=2, log=lambda message: None)
    here, _ = make_reference(path, SMALL, plan, cache_dir=tmp_path / "here", **kwargs)
    there, info = make_reference(path, SMALL, plan, cache_dir=tmp_path / "there", cluster=cluster, **kwargs)
    assert not info["cached"]
    np.testing.assert_array_equal(there, here)
