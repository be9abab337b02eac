"""Packet widths chosen by what compiles, and compiler crashes that are
errors, not aborts (runtime/packet_widths.py, runtime/compile_child.py).

The crashes are injected: tests/fake_compile_child.py aborts, as PoCL's
compiler does on AVX-512 Zen 4 at width 16, for the widths a test names, so
these tests take the same path on every machine."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import clrender
from clrender import cli
from clrender.errors import ClrenderError
from clrender.runtime import compile_child, opencl, packet_widths

from conftest import SCENES

SMALL = {"film.width": 24, "film.height": 16}
FAKE_CHILD = [sys.executable, str(Path(__file__).with_name("fake_compile_child.py"))]
OK = {"ok": True, "why": "probe passed"}
FAILED = {"ok": False, "why": "the compiler crashed (SIGABRT)"}


@pytest.fixture
def device():
    return opencl.get_context()[0].devices[0]


def crash_at(monkeypatch, *widths):
    monkeypatch.setattr(compile_child, "child_command", lambda: FAKE_CHILD)
    monkeypatch.setenv("FAKE_CRASH_WIDTHS", ",".join(map(str, widths)))


def inject_probe(monkeypatch, device, results):
    monkeypatch.setattr(packet_widths, "_results", {device.int_ptr: results})


def test_the_widest_width_that_passed_is_chosen():
    assert packet_widths.choose({1: OK, 4: OK, 8: OK, 16: FAILED}) == 8
    assert packet_widths.choose({1: OK, 4: FAILED, 8: {"ok": False, "why": "not probed"}}) == 1
    assert packet_widths.choose({1: OK, 4: OK}) == 4


def test_a_scene_uses_the_probe_not_the_device_width(monkeypatch, device, fresh_builds):
    inject_probe(monkeypatch, device, {1: OK, 4: OK, 8: FAILED, 16: FAILED})
    scene = clrender.load_scene(SCENES / "star" / "star.toml", SMALL)
    assert scene.packet_width == 4
    assert "#define PACKET_WIDTH 4\n" in scene.program_source()


def test_a_width_that_failed_the_probe_is_never_built(monkeypatch, device, fresh_builds):
    """Asked for a failed width, the scene builds the next narrower one
    that passed, without starting a child for the failed one."""
    inject_probe(monkeypatch, device, {1: OK, 4: FAILED})
    started = []
    real_child = compile_child.ChildBuild

    def recording_child(job, program, *limits):
        started.append(program)
        return real_child(job, program, *limits)
    monkeypatch.setattr(compile_child, "ChildBuild", recording_child)
    scene = clrender.load_scene(SCENES / "star" / "star.toml", SMALL, packet_width=4)
    image = clrender.render(scene, seed=3, passes=1)
    assert scene.packet_width == 1
    assert started and not any("PACKET_WIDTH 4" in program for program in started), started
    reference = clrender.render(clrender.load_scene(SCENES / "star" / "star.toml", SMALL, packet_width=1),
                                seed=3, passes=1)
    np.testing.assert_array_equal(image, reference)
    with pytest.raises(compile_child.CompilerCrash, match="packet width 4 failed this machine's probe"):
        opencl.build_program(opencl.get_context()[0],
                             opencl.assemble("exp_log.cl", {"PACKET_WIDTH": 4, "PACKET_TILE_X": 4}), "test")


def test_the_environment_overrides_the_probe(monkeypatch, device):
    inject_probe(monkeypatch, device, {1: OK, 4: OK, 8: OK})
    monkeypatch.setenv(packet_widths.WIDTH_ENV, "4")
    assert opencl.packet_width(device) == 4
    assert clrender.load_scene(SCENES / "star" / "star.toml", SMALL).packet_width == 4
    monkeypatch.setenv(packet_widths.WIDTH_ENV, "6")
    with pytest.raises(ClrenderError, match=f"{packet_widths.WIDTH_ENV}: packet width must be one of"):
        opencl.packet_width(device)


def test_a_crashing_build_goes_on_at_the_next_narrower_width(monkeypatch, capsys, device, fresh_builds):
    inject_probe(monkeypatch, device, {1: OK, 4: OK})
    crash_at(monkeypatch, 4)
    scene = clrender.load_scene(SCENES / "star" / "star.toml", SMALL, packet_width=4)
    image = clrender.render(scene, seed=3, passes=1)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "compiler crashed (SIGABRT) building estimators/polygonal_" in err[0]
    assert "PACKET_WIDTH 4" in err[0] and err[0].endswith("going on at packet width 1")
    assert scene.packet_width == 1 and np.abs(image).max() > 0


def test_a_crash_at_every_width_is_one_line_exit_1_and_no_file(monkeypatch, capsys, device, fresh_builds,
                                                               tmp_path):
    inject_probe(monkeypatch, device, {1: OK, 4: OK})
    crash_at(monkeypatch, 1, 4)
    out = tmp_path / "out.exr"
    monkeypatch.setenv(packet_widths.WIDTH_ENV, "4")
    code = cli.main(["render", str(SCENES / "star" / "star.toml"), "-o", str(out), "--quiet",
                     "--set", "film.width=24", "--set", "film.height=16"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert not out.exists()
    assert err[-1].startswith("clrender: error: the OpenCL compiler crashed (SIGABRT) building estimators/")
    assert "PACKET_WIDTH 1" in err[-1]
    assert len(err) == 2 and err[0].endswith("going on at packet width 1"), err


def test_debug_shows_the_compiler_output(monkeypatch, capsys, device, fresh_builds, tmp_path):
    inject_probe(monkeypatch, device, {1: OK})
    crash_at(monkeypatch, 1)
    code = cli.main(["--debug", "render", str(SCENES / "star" / "star.toml"), "-o", str(tmp_path / "o.exr"),
                     "--quiet"])
    assert code == 1
    assert "LLVM ERROR: Cannot select: (a test's stand-in)" in capsys.readouterr().err


def test_the_probe_marks_a_crashing_width_and_the_wider_ones(monkeypatch, device):
    if packet_widths.native_width(device) < 4:
        pytest.skip("the device asks for no packet width above 1")
    crash_at(monkeypatch, 4)
    results = packet_widths.run_probe(device)
    assert results[1]["ok"] and not results[4]["ok"]
    assert results[4]["why"] == "the compiler crashed (SIGABRT)"
    assert all(not r["ok"] and r["why"] == "width 4 failed" for w, r in results.items() if w > 4)
    assert packet_widths.choose(results) == 1


def test_the_probe_passes_where_the_child_is_real(monkeypatch, device):
    """The real probe at width 4 (every x86 CPU that PoCL runs on has SSE):
    built, launched and its lanes equal to numpy's."""
    if packet_widths.native_width(device) < 4:
        pytest.skip("the device asks for no packet width above 1")
    assert packet_widths.probe_width(device, 4) == OK


def test_the_probe_runs_once_and_a_corrupt_cache_is_probed_again(monkeypatch, device, tmp_path):
    monkeypatch.setenv("CLRENDER_CACHE", str(tmp_path))
    calls = []
    monkeypatch.setattr(packet_widths, "run_probe", lambda d: calls.append(1) or {1: OK, 4: OK})
    monkeypatch.setattr(packet_widths, "_results", {})
    assert packet_widths.probe_results(device) == {1: OK, 4: OK}
    monkeypatch.setattr(packet_widths, "_results", {})
    assert packet_widths.probe_results(device) == {1: OK, 4: OK} and len(calls) == 1
    for corrupt in ("{not json", '{"widths": {"4": {"why": "no ok"}}}', '{"widths": {"5": {"ok": true}}}', ""):
        packet_widths.cache_file(device).write_text(corrupt)
        monkeypatch.setattr(packet_widths, "_results", {})
        assert packet_widths.probe_results(device) == {1: OK, 4: OK}
    assert len(calls) == 5


def test_a_device_whose_compiler_builds_nothing_is_passed_over(monkeypatch, device):
    """pip's PoCL 3.0 (LLVM 14) on AMD Zen 5 builds nothing ("unknown
    target CPU 'generic'"): the probe at width 1 fails there, and the next
    device that builds is the default; where none does, one error names each."""
    crash_at(monkeypatch, 1, 4, 8, 16)
    results = packet_widths.run_probe(device)
    assert not results[1]["ok"] and all(r["why"] == "width 1 failed" for w, r in results.items() if w > 1)

    class Fake:
        def __init__(self, name, ok):
            self.name, self.ok = name, ok
            self.platform = type("P", (), {"version": f"OpenCL 3.0 PoCL {name}  Linux"})()
    fakes = [Fake("pip", False), Fake("debian", True)]
    monkeypatch.setattr(packet_widths, "builds_at_all", lambda d: (d.ok, "error: unknown target CPU 'generic'"))
    assert opencl.first_that_builds(fakes) is fakes[1]
    with pytest.raises(ClrenderError) as error:
        opencl.first_that_builds(fakes[:1])
    message = str(error.value)
    assert "unknown target CPU 'generic'" in message and "pocl-opencl-icd" in message and "\n" not in message


def test_info_prints_the_width_why_and_the_cache_file(monkeypatch, capsys, device):
    inject_probe(monkeypatch, device, {1: OK, 4: OK, 8: FAILED})
    assert cli.main(["info"]) == 0
    out = capsys.readouterr().out
    assert "packet width: 4, the widest that passed the probe" in out
    assert "width 8: fails, the compiler crashed (SIGABRT)" in out
    assert f"probe cache: {packet_widths.cache_file(device)}" in out


@pytest.mark.parametrize("scene,width", [(s, w) for s in ("twins/grid/grid_area.toml", "mis/mis.toml")
                                         for w in (1, 4, 8, 16)])
def test_programs_build_without_a_compiler_warning(scene, width, tmp_path):
    """A fresh compile (empty PoCL and pyopencl caches) of an offline render
    program with the film's float64 sums, at every width this machine builds:
    pyopencl's CompilerWarning would be an error."""
    device = opencl.get_context()[0].devices[0]
    if not packet_widths.probe_results(device).get(width, {"ok": False})["ok"]:
        pytest.skip(f"packet width {width} does not build here")
    code = (f"import warnings; warnings.simplefilter('error'); import clrender; "
            f"s = clrender.load_scene({str(SCENES / scene)!r}, {SMALL!r}, packet_width={width}); "
            f"clrender.render(s, passes=1); assert s.packet_width == {width}")
    env = dict(os.environ, POCL_CACHE_DIR=str(tmp_path / "pocl"), PYOPENCL_NO_CACHE="1")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
