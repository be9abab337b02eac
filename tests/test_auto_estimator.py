"""method = "auto" (auto_estimator.py): it picks the estimator whose
efficiency, measured independently here on whole-film renders of fixed
passes, is the best (within the pilot's noise), on two scenes whose best
estimators differ; and its image is that estimator's own.  The pilot
cache: a second render of a scene runs no pilot and renders the same
image; a changed scene, a larger budget, a damaged file or a seed whose
sequences the cached pilot drew pilot again; CLRENDER_SCENE_CACHE=0
neither reads nor writes.  Every test has its own user cache folder."""

import time

import numpy as np
import pytest

import clrender
from clrender import adaptive, api, auto_estimator
from clrender.io import cache_file
from clrender.report.metrics import RELMSE_EPSILON
from clrender.user_cache import SCENE_CACHE_ENV

from conftest import SCENES, TWINS
from test_conventions import scene_toml

SMALL = {"film.width": 96, "film.height": 64, "renderer.traceShadows": True, "renderer.spp": 16,
         "renderer.realtime": False}
# Within this factor of the best measured efficiency counts as the best: the
# pilot measures milliseconds on a few blocks.
TIE = 0.7
STAR = SCENES / "star" / "star.toml"


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """The user cache in this test's folder, the pilot cache on."""
    monkeypatch.setenv("CLRENDER_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv(SCENE_CACHE_ENV, "1")
    return tmp_path / "cache" / auto_estimator.CACHE_KIND


def dome_scene(tmp_path):
    """A floor with a box on it under a dome light of 896 curved triangles
    (32 of them, at its apex, of no area; not planar: every triangle's
    closed form is summed): the closed forms
    cost far more than a light sample, so area sampling wins, by about 4x.
    The light is out of the frame: the aliasing of its silhouette, the same
    for every estimator, would be most of the film's error, and whether
    the pilot's cells hold those few pixels would decide the ranking."""
    rings, sectors = 14, 32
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
    (tmp_path / "s.toml").write_text(scene_toml("s.obj", (3, 3, 3), (0, 0, 0), 40, 96, 64,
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


def test_a_budget_of_passes_prices_by_tinyrenders_estimator_and_a_target_does_not(monkeypatch):
    """A render of spp passes pilots TinyRender's estimator (area, the
    scene's emitterSamples: 1 here) to price its budget, even below
    SMALL_BUDGET_PASSES where the 1-sample candidates are left out; a
    render to a target error or a time (priced=False) pilots only the
    candidates, and api.render_recorded asks for that.  Below
    SMALL_BUDGET_PASSES the pilot samples SMALL_BUDGET_CELLS cells, from
    it MIN_PILOT_CELLS."""
    measured, cells = [], []
    real = auto_estimator.measure

    def measure(scene, seed, active):
        measured.append((scene.desc.renderer["method"], scene.integrator.samples()))
        cells.append(int(active.sum()))
        return real(scene, seed, active)
    monkeypatch.setattr(auto_estimator, "measure", measure)
    monkeypatch.setenv(SCENE_CACHE_ENV, "0")
    scene = clrender.load_scene(STAR, {**SMALL, "renderer.method": "auto", "renderer.emitterSamples": 1,
                                       "renderer.spp": 4})
    _, _, passes = auto_estimator.choose(scene, 1, 4)
    assert ("area", 1) in measured and {n for _, n in measured} == {1, 4}
    assert set(cells) == {auto_estimator.SMALL_BUDGET_CELLS}
    cells.clear()
    auto_estimator.choose(scene, 1, auto_estimator.SMALL_BUDGET_PASSES)
    assert set(cells) == {auto_estimator.MIN_PILOT_CELLS}
    measured.clear()
    _, trials, passes = auto_estimator.choose(scene, 1, 4, priced=False)
    assert passes == 4 and {n for _, n in measured} == {4} and len(trials) == len(measured)
    measured.clear()
    api.render_recorded(scene, seed=1, target_error=1.0)
    assert {n for _, n in measured} == {4}


def counting_measure(monkeypatch):
    """auto_estimator.measure, its calls counted in the returned list's length."""
    calls, real = [], auto_estimator.measure

    def measure(scene, seed, active):
        calls.append(scene.desc.renderer["method"])
        return real(scene, seed, active)
    monkeypatch.setattr(auto_estimator, "measure", measure)
    return calls


def test_a_second_auto_render_runs_no_pilot_and_renders_the_same_image(own_cache, monkeypatch):
    calls = counting_measure(monkeypatch)
    image, _, record = api.render_recorded(clrender.load_scene(STAR, {**SMALL, "renderer.method": "auto"}), seed=2)
    piloted = len(calls)
    assert piloted >= 6 and len(list(own_cache.glob("*.pilot"))) == 1
    # Another Scene of the same file, as a second `clrender render` loads it.
    again, _, second = api.render_recorded(clrender.load_scene(STAR, {**SMALL, "renderer.method": "auto"}), seed=2)
    assert len(calls) == piloted
    np.testing.assert_array_equal(again, image)
    assert second.passes == record.passes and second.estimator == record.estimator
    assert [(t.overrides, t.relmse, t.seconds) for t in second.trials] == \
        [(t.overrides, t.relmse, t.seconds) for t in record.trials]
    assert all(t.cached for t in second.trials) and not any(t.cached for t in record.trials)
    assert "pilot cache" in auto_estimator.describe(second.trials)[0]
    # Another seed reuses the pilot too: its choice came from samples that are not that render's.
    api.render_recorded(clrender.load_scene(STAR, {**SMALL, "renderer.method": "auto"}), seed=3)
    assert len(calls) == piloted


def test_a_changed_scene_or_a_larger_budget_pilots_again(own_cache, monkeypatch):
    calls = counting_measure(monkeypatch)
    scene = clrender.load_scene(STAR, {**SMALL, "renderer.method": "auto"})
    auto_estimator.choose(scene, 1, 16)
    piloted = len(calls)
    for changed in ({"camera.fov": 35.0}, {"renderer.lightSampling": "solidAngle"}):
        auto_estimator.choose(clrender.load_scene(STAR, {**SMALL, **changed, "renderer.method": "auto"}), 1, 16)
        assert len(calls) > piloted, changed
        piloted = len(calls)
    # Other kernel sources: other candidate programs.
    sources = auto_estimator.kernel_sources_digest
    monkeypatch.setattr(auto_estimator, "kernel_sources_digest", lambda: "edited kernels")
    auto_estimator.choose(scene, 1, 16)
    assert len(calls) > piloted
    monkeypatch.setattr(auto_estimator, "kernel_sources_digest", sources)
    piloted = len(calls)
    # A budget that measures the same cells (the minimum) reuses the pilot;
    # one that would measure more cells pilots again, and so does one below
    # SMALL_BUDGET_PASSES (fewer candidates).
    auto_estimator.choose(scene, 1, 32)
    assert len(calls) == piloted
    auto_estimator.choose(scene, 1, 100_000)
    assert len(calls) > piloted
    piloted = len(calls)
    auto_estimator.choose(scene, 1, auto_estimator.SMALL_BUDGET_PASSES - 1)
    assert len(calls) > piloted


def test_a_seed_of_the_cached_pilots_sequences_pilots_again(monkeypatch):
    calls = counting_measure(monkeypatch)
    scene = clrender.load_scene(STAR, {**SMALL, "renderer.method": "auto"})
    auto_estimator.choose(scene, 1, 16)
    piloted = len(calls)
    auto_estimator.choose(scene, 1, 16)
    assert len(calls) == piloted
    # A render of this seed draws the sequences that chose its estimator.
    auto_estimator.choose(scene, adaptive.half_seeds(1 ^ 0x5EED)[1], 16)
    assert len(calls) > piloted


def pilot_file(scene, budget_passes):
    """(the path, the key) of the pilot cache file of `scene` at `budget_passes`."""
    base = auto_estimator.tinyrender_estimator(scene)
    options = auto_estimator.pilot_options(auto_estimator.candidates(scene), base, budget_passes)
    key = auto_estimator.pilot_key([scene.with_overrides(o) for o in options], options, base,
                                   auto_estimator.first_stage_cells(budget_passes))
    return auto_estimator.cache_path(key), key


def test_a_damaged_cache_file_is_ignored_and_rewritten(own_cache, monkeypatch):
    calls = counting_measure(monkeypatch)
    scene = clrender.load_scene(STAR, {**SMALL, "renderer.method": "auto"})
    auto_estimator.choose(scene, 1, 16)
    path, key = pilot_file(scene, 16)
    assert list(own_cache.glob("*.pilot")) == [path]
    good = path.read_bytes()
    middle = len(good) // 2
    for damaged in (good[:-1], good[:middle] + bytes([good[middle] ^ 1]) + good[middle + 1:], b"",
                    b"not a cache file"):
        path.write_bytes(damaged)
        piloted = len(calls)
        _, trials, _ = auto_estimator.choose(scene, 1, 16)
        assert len(calls) > piloted and not any(t.cached for t in trials)
        assert cache_file.read(path, key) is not None          # written again, whole
    # The rewritten file serves the next render.
    piloted = len(calls)
    _, trials, _ = auto_estimator.choose(scene, 1, 16)
    assert len(calls) == piloted and all(t.cached for t in trials)


def test_the_off_switch_neither_reads_nor_writes(own_cache, monkeypatch):
    calls = counting_measure(monkeypatch)
    scene = clrender.load_scene(STAR, {**SMALL, "renderer.method": "auto"})
    monkeypatch.setenv(SCENE_CACHE_ENV, "0")
    auto_estimator.choose(scene, 1, 16)
    assert calls and not own_cache.exists()
    monkeypatch.setenv(SCENE_CACHE_ENV, "1")
    auto_estimator.choose(scene, 1, 16)
    (path,) = own_cache.glob("*.pilot")
    written = path.read_bytes()
    monkeypatch.setenv(SCENE_CACHE_ENV, "0")
    piloted = len(calls)
    best, trials, _ = auto_estimator.choose(scene, 1, 16)
    assert len(calls) > piloted and not any(t.cached for t in trials)
    assert path.read_bytes() == written


def allocated_over_uniform(path, overrides, passes=8, seeds=(11, 12, 13, 14, 15, 16)):
    """Of whole-film renders of `passes` (the spread of six seeds): the
    relMSE of passes shared among the pilot's CELL x CELL cells in
    proportion to their standard deviations, (the pixels' mean of each
    cell's RMS relative error)^2, over the relMSE of uniform passes."""
    scene = clrender.load_scene(path, {**SMALL, **overrides})
    images = np.array([api.render_counting_nonfinite(scene, seed=s, passes=passes)[0].reshape(-1, 3)
                       .astype(np.float64) for s in seeds])
    mean = images.mean(axis=0)
    terms = (images.var(axis=0, ddof=1) / (mean * mean + RELMSE_EPSILON)).mean(axis=1)
    y, x = np.divmod(np.arange(scene.width * scene.height), scene.width)
    cell = (y // auto_estimator.CELL) * -(-scene.width // auto_estimator.CELL) + x // auto_estimator.CELL
    pixels = np.bincount(cell)
    cell_rms = (pixels * np.sqrt(np.bincount(cell, terms) / pixels)).sum() / len(terms)
    return cell_rms ** 2 / terms.mean()


def test_an_adaptive_render_to_a_target_ranks_by_the_cells_rms_error(monkeypatch):
    """For an adaptive render to a target error or a time the candidates
    rank by 1 / (cell_rms^2 x seconds), the error of passes that go where
    the error falls fastest; otherwise (a threshold alone, or no adaptive
    sampling) by 1 / (relMSE x seconds).  The pilot's cell_rms^2 / relMSE
    of every candidate is within 1.25x of whole-film renders' (six seeds):
    0.22-0.34 on the shadowed grid twin, where uniform passes would read 1."""
    path = TWINS / "grid" / "grid_area.toml"
    asked = []
    real = auto_estimator.choose

    def recording(scene, seed, budget_passes, allocated=False, priced=True):
        asked.append(allocated)
        return real(scene, seed, budget_passes, allocated, priced)
    monkeypatch.setattr(auto_estimator, "choose", recording)
    for adaptive_render, budget, allocated in ((True, {"target_error": 1.0}, True), (True, {"seconds": 1.0}, True),
                                               (True, {}, False), (False, {"target_error": 1.0}, False)):
        scene = clrender.load_scene(path, {**SMALL, "renderer.method": "auto", "renderer.adaptive": adaptive_render})
        _, _, record = api.render_recorded(scene, seed=1, **budget)
        trials = record.trials
        assert asked[-1] == allocated and all(t.allocated == allocated for t in trials)
        error = [t.cell_rms ** 2 if allocated else t.relmse for t in trials]
        efficiency = [1 / (e * t.seconds) for e, t in zip(error, trials)]
        assert efficiency == sorted(efficiency, reverse=True)
    for t in trials:
        whole = allocated_over_uniform(path, t.overrides)
        assert whole < 0.5 and 1 / 1.25 < (t.cell_rms ** 2 / t.relmse) / whole < 1.25, (t.name, whole)
