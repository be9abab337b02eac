"""method = "auto" (auto_estimator.py): it picks the estimator whose
efficiency, measured independently here on whole-film renders of fixed
passes, is the best (within the pilot's noise), on two scenes whose best
estimators differ; and its image is that estimator's own."""

import time

import numpy as np

import clrender
from clrender import api, auto_estimator
from clrender.report.metrics import RELMSE_EPSILON

from conftest import SCENES, TWINS
from test_conventions import scene_toml

SMALL = {"film.width": 96, "film.height": 64, "renderer.traceShadows": True, "renderer.spp": 16,
         "renderer.realtime": False}
# Within this factor of the best measured efficiency counts as the best: the
# pilot measures milliseconds on a few blocks.
TIE = 0.7


def dome_scene(tmp_path):
    """A floor with a box on it under a light of DOME_TRIANGLES curved (so
    not planar: every triangle's closed form is summed) triangles: the
    closed forms cost far more than a light sample, so area sampling wins."""
    rings, sectors = 10, 24
    verts, faces = [], []
    for i in range(rings + 1):
        polar = 0.5 * np.pi * i / rings
        for j in range(sectors):
            azimuth = 2 * np.pi * j / sectors
            verts.append((0.8 * np.sin(polar) * np.cos(azimuth), 2.5 - 0.3 * np.cos(polar),
                          0.8 * np.sin(polar) * np.sin(azimuth)))
    for i in range(rings):
        for j in range(sectors):
            a, b = i * sectors + j, i * sectors + (j + 1) % sectors
            c, d = a + sectors, b + sectors
            faces += [(a, c, b), (b, c, d)]
    lines = ["mtllib s.mtl", "o floor", "usemtl floor", "v -5 0 -5", "v 5 0 -5", "v 5 0 5", "v -5 0 5",
             "f 1 3 2", "f 1 4 3", "o box", "usemtl floor"]
    box = [(x, y, z) for x in (-0.4, 0.4) for y in (0.0, 0.8) for z in (-0.4, 0.4)]
    lines += [f"v {x} {y} {z}" for x, y, z in box]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    for q in quads:
        a, b, c, d = (5 + k for k in q)
        lines += [f"f {a} {b} {c}", f"f {a} {c} {d}"]
    lines += ["o light", "usemtl light"] + [f"v {x} {y} {z}" for x, y, z in verts]
    base = 13
    lines += [f"f {base + a} {base + b} {base + c}" for a, b, c in faces]
    (tmp_path / "s.obj").write_text("\n".join(lines) + "\n")
    (tmp_path / "s.mtl").write_text("newmtl floor\nKd 0.6 0.6 0.6\nnewmtl light\nKe 3 3 3\n")
    (tmp_path / "s.toml").write_text(scene_toml("s.obj", (3, 3, 3), (0, 0.3, 0), 45, 96, 64,
                                                'type = "polygonal"\nmethod = "auto"\n'))
    return tmp_path / "s.toml"


def measured_efficiency(path, overrides, passes=8):
    """1 / (relMSE x seconds) of whole-film renders of `passes`: the relMSE
    of one render from the spread of three of independent seeds, the
    seconds the process's CPU time (PoCL's threads are the process's; other
    jobs on the machine do not inflate it), median of the three."""
    scene = clrender.load_scene(path, {**SMALL, **overrides})
    api.render_counting_nonfinite(scene, seed=0, passes=1)          # built and warm
    seconds, images = [], []
    for seed in (11, 12, 13):
        start = time.process_time()
        image, _ = api.render_counting_nonfinite(scene, seed=seed, passes=passes)
        seconds.append(time.process_time() - start)
        images.append(image.reshape(-1, 3).astype(np.float64))
    images = np.array(images)
    mean = images.mean(axis=0)
    relmse = (images.var(axis=0, ddof=1) / (mean * mean + RELMSE_EPSILON)).mean()
    return np.inf if relmse == 0 else 1.0 / (relmse * np.median(seconds))


def check_auto_picks_the_best(path, overrides=None):
    overrides = overrides or {}
    scene = clrender.load_scene(path, {**SMALL, **overrides, "renderer.method": "auto"})
    best, trials, passes = auto_estimator.choose(scene, seed=1, budget_passes=16)
    assert len(trials) >= 6 and passes >= 2
    measured = {t.name: measured_efficiency(path, {**overrides, **t.overrides}) for t in trials}
    top = max(measured.values())
    assert measured[best.name] >= TIE * top, (best.name, measured)      # inf where the best is exact
    return best


def test_auto_picks_the_most_efficient_estimator_and_the_best_differs_by_scene(tmp_path):
    """A polygon light over an open floor, rays through pixel centres
    (nothing occludes the light: the ratio and control-variate estimators
    are exact there, area sampling is not) and the dome: their best
    estimators differ, and auto finds each."""
    polygon = check_auto_picks_the_best(TWINS / "polygon" / "polygon_analytic_realtime.toml",
                                        {"renderer.pixelJitter": False})
    dome = check_auto_picks_the_best(dome_scene(tmp_path))
    assert polygon.overrides["renderer.method"] != "area"
    assert dome.overrides["renderer.method"] == "area"


def test_auto_renders_the_image_of_the_estimator_it_chose():
    path = SCENES / "star" / "star.toml"
    scene = clrender.load_scene(path, {**SMALL, "renderer.method": "auto"})
    image, _, record = api.render_recorded(scene, seed=2)
    chosen = record.trials[0]
    again = clrender.load_scene(path, {**SMALL, **chosen.overrides})
    np.testing.assert_array_equal(image, clrender.render(again, seed=2, passes=record.passes))
    assert f"method {chosen.overrides['renderer.method']}" in record.estimator


def test_without_shadows_auto_is_the_closed_form():
    scene = clrender.load_scene(SCENES / "star" / "star.toml", {**SMALL, "renderer.traceShadows": False,
                                                                  "renderer.method": "auto"})
    best, trials, _ = auto_estimator.choose(scene, seed=1, budget_passes=4)
    assert best.overrides == {"renderer.method": "analytic"} and trials == []
