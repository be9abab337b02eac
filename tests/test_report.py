"""`clrender report`: metrics, estimator selection, references (closed form
and cached long render), the progressive run and its outputs.  Tiny films
and a few passes keep this fast."""

import argparse
import csv
import json
import math
import os

import numpy as np
import pytest

from clrender.errors import ClrenderError
from clrender.cli import main as cli_main
from clrender.report import command, estimators, metrics
from clrender.report.runner import run_report
from clrender.scene.loader import load_description

from conftest import SCENES, course_twin

TINY = {"film.width": 24, "film.height": 16}
GRID = "a4/grid/tinyrender/"


# ---------------------------------------------------------------- metrics

def test_errors_known_values():
    ref = np.ones((2, 2, 3))
    img = ref.copy()
    img[0, 0, :] = 2.0           # one pixel off by 1 in every channel
    e = metrics.errors(img, ref)
    assert e["rmse"] == pytest.approx(math.sqrt(3 / 12))
    assert e["relmse"] == pytest.approx((3 / 1.01) / 12)
    # per-pixel relative errors: one of sqrt(1/1.01), three of 0
    assert e["p99"] == pytest.approx(0.97 * math.sqrt(1 / 1.01), rel=1e-9)
    assert metrics.errors(ref, ref) == {"rmse": 0.0, "relmse": 0.0, "p99": 0.0}
    with pytest.raises(ValueError):
        metrics.errors(ref, ref[:1])


def test_reference_floor_estimates_variance_of_the_mean():
    rng = np.random.default_rng(1)
    truth = np.full((200, 200, 3), 2.0)
    sigma = 0.1
    a = truth + rng.normal(0, sigma, truth.shape)
    b = truth + rng.normal(0, sigma, truth.shape)
    expected = (sigma ** 2 / 2) / (4.0 + 1e-2)
    assert metrics.reference_floor(a, b) == pytest.approx(expected, rel=0.03)
    assert metrics.errors(0.5 * (a + b), truth)["relmse"] == pytest.approx(expected, rel=0.03)


def test_time_to_reach_interpolates_and_extrapolates():
    t = [1.0, 2.0, 4.0, 8.0]
    v = [8.0, 4.0, 2.0, 1.0]
    assert metrics.time_to_reach(t, v, 2.0) == (pytest.approx(4.0), "measured")
    assert metrics.time_to_reach(t, v, 2.0 ** 1.5)[0] == pytest.approx(2.0 ** 1.5)
    assert metrics.time_to_reach(t, v, 100.0) == (1.0, "measured")
    assert metrics.time_to_reach(t, v, 0.25) == (pytest.approx(32.0), "extrapolated")
    assert metrics.loglog_slope(t, v) == pytest.approx(-1.0)
    assert metrics.efficiency(0.5, 4.0) == pytest.approx(0.5)


# ---------------------------------------------------------------- plans

def test_plan_unshadowed_polygonal_uses_closed_form():
    desc = load_description(course_twin(GRID + "grid_analytic.toml"), warn=False)
    plan = estimators.plan_for(desc, samples=4)
    assert plan.closed_form and plan.reference == {"renderer.method": "analytic"}
    assert plan.common["renderer.pixelJitter"] is False
    assert [e.name for e in plan.estimators] == ["area", "area_solidAngle"]
    assert all(e.overrides["renderer.traceShadows"] is False for e in plan.estimators)
    left_out = dict(plan.skipped)
    assert "controlVariates" in left_out and "ratio" in left_out and "analytic" in left_out


def test_plan_shadowed_polygonal_runs_every_variant():
    desc = load_description(course_twin(GRID + "grid_area.toml"), warn=False)
    plan = estimators.plan_for(desc, samples=4)
    assert not plan.closed_form
    names = [e.name for e in plan.estimators]
    assert names == ["area", "area_solidAngle", "controlVariates", "controlVariates_solidAngle",
                     "controlVariates_auto", "controlVariates_auto_solidAngle", "ratio",
                     "ratio_solidAngle"]
    assert all(e.overrides.get("renderer.traceShadows", True) for e in plan.estimators)
    auto = plan.estimators[names.index("controlVariates_auto")]
    assert auto.overrides["renderer.alpha"] == "auto"
    # alpha = auto needs two samples per pass
    one = estimators.plan_for(desc, samples=1)
    assert "controlVariates_auto" in dict(one.skipped)


def test_plan_direct_skips_bsdf_sampling_without_gloss():
    diffuse = load_description(course_twin("a3/sphere/tinyrender/sphere_area.toml"), warn=False)
    names = [e.name for e in estimators.plan_for(diffuse).estimators]
    assert names == ["area", "solidAngle", "cosineHemisphere", "mis"]
    glossy = load_description(SCENES / "mis" / "mis.toml", warn=False)
    names = [e.name for e in estimators.plan_for(glossy).estimators]
    assert "bsdf" in names and "mis_power" in names


def test_select_methods():
    desc = load_description(course_twin(GRID + "grid_area.toml"), warn=False)
    plan = estimators.select(estimators.plan_for(desc), ["ratio*", "area"])
    assert [e.name for e in plan.estimators] == ["area", "ratio", "ratio_solidAngle"]
    with pytest.raises(ClrenderError, match="available: area"):
        estimators.select(estimators.plan_for(desc), ["bogus"])
    unshadowed = load_description(course_twin(GRID + "grid_analytic.toml"), warn=False)
    with pytest.raises(ClrenderError, match="left out"):
        estimators.select(estimators.plan_for(unshadowed), ["ratio"])


# ---------------------------------------------------------------- runs

@pytest.mark.parametrize("sampler", ["independent", "sobol"])
def test_closed_form_report_converges(tmp_path, sampler):
    """Unshadowed area sampling against the analytic image: with independent
    samples the error of the running mean falls like 1 / passes; the report's
    passes continue one Sobol sequence, whose stratification across passes
    makes it fall faster."""
    report = run_report(course_twin(GRID + "grid_analytic.toml"), TINY, budget=60.0, methods=["area"],
                        samples=2, max_passes=32, log=lambda m: None, samplers=(sampler,))
    assert report["reference"]["kind"] == "closed form"
    (entry,) = report["estimators"]
    assert entry["overrides"]["renderer.pixelJitter"] is False
    rec = entry["records"]
    # Checks after passes 1 .. 10, then about 10 % apart, the last at max_passes.
    passes = [r["passes"] for r in rec]
    assert passes[:10] == list(range(1, 11)) and passes[-1] == 32
    assert all(a < b <= max(a + 1, math.ceil(1.1 * a)) for a, b in zip(passes, passes[1:]))
    assert all(b["seconds"] > a["seconds"] for a, b in zip(rec, rec[1:]))
    ratio = rec[0]["relmse"] / rec[-1]["relmse"]
    if sampler == "independent":
        assert 16 < ratio < 64          # 32 expected
    else:
        assert ratio > 128              # better than 1 / passes by 4x at least
    assert entry["nonfinite_samples"] == 0
    assert entry["speedup_vs_baseline"] == pytest.approx(1.0)
    assert report["target_relmse"] == rec[-1]["relmse"]


def test_long_render_reference_is_cached(tmp_path):
    scene = course_twin(GRID + "grid_cv.toml")
    kwargs = dict(budget=60.0, methods=["controlVariates", "area"], samples=2, max_passes=3,
                  reference_passes=4, reference_samples=2, cache_dir=tmp_path / "cache",
                  log=lambda m: None)
    first = run_report(scene, TINY, **kwargs)
    ref = first["reference"]
    assert ref["kind"] == "long render" and not ref["cached"] and ref["passes"] == 4
    assert ref["noise_floor_relmse"] > 0
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 1
    second = run_report(scene, TINY, **kwargs)
    assert second["reference"]["cached"]
    for a, b in zip(first["estimators"], second["estimators"]):
        # same seeds, same reference: the same errors
        assert a["records"][-1]["relmse"] == pytest.approx(b["records"][-1]["relmse"], rel=1e-6)
    # a different film is a different reference
    other = run_report(scene, {"film.width": 20, "film.height": 16}, **kwargs)
    assert not other["reference"]["cached"]


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _parse(argv):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command", required=True)
    command.add_parser(sub)
    return parser.parse_args(argv)


def test_command_writes_json_csv_plot_and_table(tmp_path, capsys):
    out = tmp_path / "rep"
    args = _parse(["report", str(course_twin(GRID + "grid_analytic.toml")), "--budget", "0.05",
                   "--max-passes", "3", "--samples", "1", "-o", str(out), "--quiet",
                   "--set", "film.width=24", "--set", "film.height=16"])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "area_solidAngle" in text and "left out: controlVariates" in text
    report = json.loads((out / "report.json").read_text())
    # Every estimator with both samplers (the --samplers default).
    assert report["film"] == [24, 16] and len(report["estimators"]) == 4
    assert all("image" not in e for e in report["estimators"])
    rows = list(csv.DictReader((out / "report.csv").open()))
    assert {r["estimator"] for r in rows} == {"area", "area_solidAngle", "area_independent",
                                              "area_solidAngle_independent"}
    assert all(e["overrides"]["renderer.sampler"] == ("independent" if e["name"].endswith("_independent")
                                                      else "sobol") for e in report["estimators"])
    assert all(float(r["relmse"]) > 0 for r in rows)
    assert (out / "error_vs_time.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    mode = 0o666 & ~_umask()
    for name in ("report.json", "report.csv", "error_vs_time.png"):
        assert (out / name).stat().st_mode & 0o777 == mode


def test_command_errors(tmp_path, capsys):
    scene = str(course_twin(GRID + "grid_analytic.toml"))
    assert cli_main(["report", scene, "--methods", "ratio", "-o", str(tmp_path)]) == 1
    assert "left out" in capsys.readouterr().err
    assert cli_main(["report", scene, "--budget", "0"]) == 1
    assert not (tmp_path / "report.json").exists()


def test_direct_scene_report(tmp_path):
    """type = "direct": strategies against a cached MIS long render."""
    report = run_report(course_twin("a3/sphere/tinyrender/sphere_area.toml"), TINY, budget=60.0,
                        methods=["area", "solidAngle", "mis"], samples=1, max_passes=3, reference_passes=4,
                        reference_samples=2, cache_dir=tmp_path, log=lambda m: None)
    assert report["renderer_type"] == "direct"
    assert report["reference"]["kind"] == "long render"
    assert report["reference"]["overrides"]["renderer.samplingStrategy"] == "mis"
    assert [e["name"] for e in report["estimators"]] == ["area", "solidAngle", "mis"]
    assert not report["failed"]
    assert dict((s["name"], s["reason"]) for s in report["skipped"])["bsdf"].startswith("no glossy")
    for e in report["estimators"]:
        assert len(e["records"]) == 3 and all(math.isfinite(r["relmse"]) for r in e["records"])


def test_report_reads_the_scene_once(tmp_path, monkeypatch):
    """Every estimator and the reference derive their scenes from one loaded
    scene (Scene.with_overrides): the OBJ is parsed once, the BVH built once."""
    from clrender.runtime import device_scene
    from clrender.scene import loader
    calls = {"obj": 0, "bvh": 0}
    read_obj, build = loader.read_obj, device_scene.build_bvh

    def counting_read(*args, **kwargs):
        calls["obj"] += 1
        return read_obj(*args, **kwargs)

    def counting_build(*args, **kwargs):
        calls["bvh"] += 1
        return build(*args, **kwargs)
    monkeypatch.setattr(loader, "read_obj", counting_read)
    monkeypatch.setattr(device_scene, "build_bvh", counting_build)
    report = run_report(SCENES / "star" / "star.toml", TINY, budget=60.0, methods=["area", "ratio"],
                        samples=1, max_passes=2, reference_passes=2, reference_samples=1,
                        cache_dir=tmp_path, log=lambda m: None)
    assert [e["name"] for e in report["estimators"]] == ["area", "ratio"]
    assert calls == {"obj": 1, "bvh": 1}


def test_peer_needs_a_shadowed_polygonal_scene(capsys):
    """Checked before anything renders or Mitsuba is imported."""
    assert cli_main(["report", str(course_twin(GRID + "grid_analytic.toml")), "--peer", "mitsuba",
                     "--set", "renderer.traceShadows=false", "--methods", "area", "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--peer" in err[0]
