"""The report's curves of what a user gets without a search: `auto`
(method = "auto": the pilot, then the chosen estimator's passes, the
pilot's time on its clock) and `adaptive` (renders to a sequence of target
errors).  The truths: auto_estimator.choose itself, called here for the
same scene and seed; the report's own reference for where each adaptive
render landed against its target."""

import json
import math
import time

import numpy as np
import pytest

import clrender
from clrender import auto_estimator
from clrender.report import automatic, estimators
from clrender.report.output import format_table, save_csv, save_json, save_plot
from clrender.report.progressive import FIRST_SEED
from clrender.report.runner import run_report
from clrender.scene.loader import load_description

from conftest import SCENES, course_twin


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """A cache folder of each test's own: the pilots of fake costs below
    stay out of the user's cache."""
    monkeypatch.setenv("CLRENDER_CACHE", str(tmp_path / "cache"))

STAR = SCENES / "star" / "star.toml"
GRID = "a4/grid/tinyrender/"
QUIET = {"log": lambda m: None}


def test_which_scenes_get_auto_and_adaptive():
    """auto where the image is shadowed polygonal; adaptive also where the
    scene's own estimator is Monte Carlo; each left out with a reason
    otherwise; --methods selects them like the others."""
    shadowed = estimators.plan_for(load_description(course_twin(GRID + "grid_area.toml"), warn=False),
                                   samplers=("sobol", "independent"))
    assert [(e.name, e.kind) for e in shadowed.automatic] == [
        ("auto", "auto"), ("auto_independent", "auto"), ("adaptive", "adaptive"),
        ("adaptive_independent", "adaptive")]
    auto, _, adaptive, _ = shadowed.automatic
    assert auto.overrides["renderer.method"] == "auto" and auto.overrides["renderer.traceShadows"] is True
    assert adaptive.overrides["renderer.adaptive"] is True and adaptive.overrides["renderer.method"] == "auto"
    # The pilot's budget is the scene's own spp, not the report's one pass per render.
    assert auto.overrides["renderer.spp"] == 4

    unshadowed = estimators.plan_for(load_description(course_twin(GRID + "grid_analytic.toml"), warn=False))
    left_out = dict(unshadowed.skipped)
    assert not unshadowed.automatic
    assert "closed form" in left_out["auto"] and "closed form" in left_out["adaptive"]
    area_unshadowed = estimators.plan_for(load_description(course_twin(GRID + "grid_area.toml"),
                                                           {"renderer.traceShadows": False}, warn=False))
    (own,) = area_unshadowed.automatic
    assert own.name == "adaptive" and own.overrides.get("renderer.method") is None
    assert "unshadowed" in dict(area_unshadowed.skipped)["auto"]

    direct = estimators.plan_for(load_description(course_twin("a3/sphere/tinyrender/sphere_area.toml"),
                                                  warn=False))
    assert [e.name for e in direct.automatic] == ["adaptive"]
    assert "renderer.type = direct" in dict(direct.skipped)["auto"]

    # A scene that asks for method = auto itself plans as a shadowed one;
    # its alpha = "auto" (controlVariates' alone) is not passed to the pilot.
    keys = {"renderer.method": "auto", "renderer.alpha": "auto", "renderer.traceShadows": True}
    star_auto = estimators.plan_for(load_description(STAR, keys, warn=False))
    assert [e.name for e in star_auto.automatic] == ["auto", "adaptive"]
    assert all(e.overrides["renderer.alpha"] == 1.0 for e in star_auto.automatic)

    kept = estimators.select(shadowed, ["area", "auto"])
    assert [e.name for e in kept.estimators] == ["area"] and [e.name for e in kept.automatic] == ["auto"]


def fixed_cost_measure(real_measure):
    """auto_estimator.measure with its real relMSE and a fixed cost per
    light sample instead of the clock: the pilot's choice then depends on
    the seed alone, so two pilots of one seed must agree."""
    def measure(scene, seed, active):
        relmse, _, cell_rms = real_measure(scene, seed, active)
        return relmse, 1e-3 * (1 + scene.integrator.samples()) * int(active.sum()), cell_rms
    return measure


def test_the_auto_curve_is_what_the_pilot_chooses(tmp_path, monkeypatch):
    monkeypatch.setattr(auto_estimator, "measure", fixed_cost_measure(auto_estimator.measure))
    timed_pilots = []
    choose = auto_estimator.choose

    def timed_choose(scene, seed, budget_passes):
        start = time.perf_counter()
        chosen = choose(scene, seed, budget_passes)
        if seed == FIRST_SEED:
            timed_pilots.append(time.perf_counter() - start)
        return chosen
    monkeypatch.setattr(auto_estimator, "choose", timed_choose)
    film = {"film.width": 48, "film.height": 32}
    # A budget far above what 6 passes take, so that max_passes ends every
    # curve however long the pilot takes on a loaded machine.
    report = run_report(STAR, film, budget=20.0, samples=1, max_passes=6, reference_passes=4,
                        methods=["area", "area_independent", "auto", "auto_independent"],
                        reference_samples=2, cache_dir=tmp_path, samplers=("sobol", "independent"), **QUIET)
    assert not report["failed"]
    entries = {e["name"]: e for e in report["estimators"]}
    assert set(entries) == {"area", "area_independent", "auto", "auto_independent"}
    assert len(timed_pilots) == 2
    for name, sampler, pilot_wall in (("auto", "sobol", timed_pilots[0]),
                                      ("auto_independent", "independent", timed_pilots[1])):
        entry = entries[name]
        # The truth: the pilot of this scene, sampler and seed, run here.
        keys = {"renderer.method": "auto", "renderer.sampler": sampler, "renderer.traceShadows": True}
        scene = clrender.load_scene(STAR, dict(film, **keys))
        best, _, _ = choose(scene, FIRST_SEED, 4)            # star.toml: spp = 4
        assert {k: entry["overrides"][k] for k in best.overrides} == best.overrides
        assert entry["overrides"]["renderer.sampler"] == sampler
        counts = ", ".join(f"{k.split('.')[1]} {v}" for k, v in best.overrides.items()
                           if k.endswith("Samples"))
        assert entry["label"] == f"{name} ({best.overrides['renderer.method']}, {counts})"
        # The first point's time includes the pilot; then it is pass time.
        first = entry["records"][0]
        assert first["passes"] == 1 and first["seconds"] > entry["pilot_seconds"] >= pilot_wall > 0
        assert entry["records"][-1]["passes"] == 6
        final = entry["final"]
        assert entry["efficiency"] == pytest.approx(1 / (final["relmse"] * final["seconds"]))
    table = format_table(report)
    assert f"{entries['auto']['label']}: its pilot of" in table


def test_adaptive_renders_land_near_their_targets(tmp_path):
    """Each adaptive render's relMSE against the report's reference is
    within 3x of its target, and falls as the target falls; the targets
    span the fixed estimator's errors (its 16-pass check down to its final
    error, at least 3x the reference's floor)."""
    report = run_report(STAR, {"film.width": 96, "film.height": 64}, budget=0.5,
                        methods=["area", "adaptive"], samples=4, reference_passes=256,
                        reference_samples=8, cache_dir=tmp_path, samplers=("sobol",), **QUIET)
    assert not report["failed"]
    area, adaptive = report["estimators"]
    assert adaptive["kind"] == "adaptive"
    assert adaptive["overrides"]["renderer.adaptive"] is True
    assert adaptive["overrides"]["renderer.method"] == "auto"
    floor = report["reference"]["noise_floor_relmse"]
    early = next(r for r in area["records"] if r["passes"] >= 16)["relmse"]
    lowest = max(area["records"][-1]["relmse"], 3 * floor)
    targets = adaptive["targets"]
    assert len(targets) == automatic.ADAPTIVE_TARGETS
    assert targets[0] == pytest.approx(max(early, 4 * lowest)) and targets[-1] == pytest.approx(lowest)
    ratios = np.array(targets[1:]) / np.array(targets[:-1])
    assert np.allclose(ratios, ratios[0])

    renders = sorted(adaptive["records"], key=lambda r: -r["target"])
    measured = [r["relmse"] for r in renders]
    assert all(b < a for a, b in zip(measured, measured[1:])), measured
    for r in renders:
        assert r["target"] / 3 < r["relmse"] < 3 * r["target"], r
        assert r["seconds"] > 0 and r["passes"] >= 2
        # A block stopped at the noise threshold is within the target.
        assert r["noise_threshold"] <= math.sqrt(r["target"])
    # The table's columns, as for the others.
    assert adaptive["slope"] is not None and math.isfinite(adaptive["efficiency"])
    assert adaptive["time_to_target"] is not None
    assert adaptive["label"].startswith("adaptive (auto")
    assert f"{adaptive['label']}: separate renders" in format_table(report)
    # The files the command writes take it.
    save_json(tmp_path / "report.json", report)
    saved = json.loads((tmp_path / "report.json").read_text())["estimators"][1]
    assert saved["kind"] == "adaptive" and [r["target"] for r in saved["records"]] == \
        [r["target"] for r in adaptive["records"]]
    save_csv(tmp_path / "report.csv", report)
    assert sum(line.startswith("adaptive,") for line in (tmp_path / "report.csv").open()) == len(targets)
    save_plot(tmp_path / "plot.png", report)


def test_adaptive_without_auto_uses_the_scenes_estimator(tmp_path):
    """A direct scene: no auto (left out, one line), adaptive with the
    scene's own samplingStrategy."""
    sphere = course_twin("a3/sphere/tinyrender/sphere_area.toml")
    report = run_report(sphere, {"film.width": 24, "film.height": 16}, budget=0.2,
                        methods=["area", "adaptive"], samples=1, max_passes=24, reference_passes=8,
                        reference_samples=2, cache_dir=tmp_path, samplers=("sobol",), **QUIET)
    assert [e["name"] for e in report["estimators"]] == ["area", "adaptive"]
    adaptive = report["estimators"][1]
    strategy = load_description(sphere, warn=False).renderer["samplingStrategy"]
    assert adaptive["label"] == f"adaptive ({strategy})"
    assert all(r["passes"] <= 24 for r in adaptive["records"])
    table = format_table(report)
    assert "left out: auto: method = auto picks among polygonal estimators" in table
