"""Mutation testing of the correctness tests (a tool, not part of CI).

A mutant is one small bug of the kind the tests exist to catch: a pdf, a
weight or a normalization off by 0.1 to 2 % (one Phong normalization
more), a dropped scramble, a shadow ray cut short.  Each is an exact string of one file and its replacement; the
string must occur exactly once in HEAD, else the mutant is reported as stale
(it no longer applies) instead of being skipped.

For each mutant the tool extracts HEAD (`git archive`, so uncommitted
changes are not part of it) into a temporary folder, applies the mutant
there and runs, in that copy,

    python -m pytest -q -x -p no:cacheprovider <the mutant's tests>

with PYTHONPATH=<copy>/host.  The checkout is never modified.  The checkout's
editable install maps clrender.cl_kernels (and glsl, scenes) to the
checkout's folders, but that mapping only answers imports searched on
sys.path; clrender.resources.source_dir imports them from the package's own
path, finds nothing there and takes the top-level folders of the tree the
package lies in: the copy's.  Before any mutant runs the tool checks this
(the package, kernels, shaders and scenes must all resolve inside the copy)
and stops with an error otherwise.  CLRENDER_SHARED is set to the checkout's
course scenes (../shared/tinyrender) unless it is set already, so that the
tests that need them do not skip in the copy.

A mutant is caught when a test fails or errors (the first one is named, with
its message: a mutant that does not compile shows as such), SURVIVED when
every test passes, TIMEOUT when its tests run past --timeout.  The exit
status is 0 whatever the mutants do, non-zero only when the tool itself
cannot run.

Usage, from the repository root in its virtual environment:

    python benchmarks/mutants.py                    # every mutant
    python benchmarks/mutants.py --list             # names, files and tests
    python benchmarks/mutants.py --only mis-power --only ratio-scale
    python benchmarks/mutants.py --baseline --json /tmp/mutants.json

--baseline first runs the union of the selected mutants' tests on the
unmutated copy: they must pass, or no verdict means anything.  --json saves
the results.  docs/testing.md has the last full run.
"""

import argparse
import dataclasses
import datetime
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
PYTEST = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider"]
DATA_PACKAGES = ("cl_kernels", "glsl", "scenes")


@dataclasses.dataclass(frozen=True)
class Mutant:
    name: str
    what: str
    path: str       # relative to the repository
    old: str        # occurs exactly once in `path`
    new: str
    tests: tuple    # pytest files or node ids, fastest first (-x stops at the first failure)


MUTANTS = [
    # ------------------------------------------------------------ closed forms, traversal, sampler, conventions
    Mutant("packet-form-factor", "packet triangle form factor x 1.002", "cl_kernels/polygon.cl",
           "form_factor = (above | crossing) ? (value > 0.0f ? value : 0.0f) : form_factor;",
           "form_factor = (above | crossing) ? (value > 0.0f ? 1.002f * value : 0.0f) : form_factor;",
           ("tests/test_polygon_packet.py", "tests/test_polygonal.py")),
    Mutant("cv-alpha-0.98", "control variates h - 0.98 alpha g", "cl_kernels/estimators/polygonal_control_variates.cl",
           "float3P residual = f3p_scale(f3p_sub(sums.h, f3p_scale(sums.g, (floatP)(alpha))),",
           "float3P residual = f3p_scale(f3p_sub(sums.h, f3p_scale(sums.g, (floatP)(0.98f * alpha))),",
           ("tests/test_polygonal.py", "tests/test_sampler_estimators.py")),
    Mutant("shadow-tmax", "packet shadow rays' tmax x 0.99", "cl_kernels/bvh_packet.cl",
           "maskP packet_occluded(const Scene* s, const RayP* r, maskP active, intP ignore_shape)\n{\n",
           "maskP packet_occluded(const Scene* s, const RayP* r_full, maskP active, intP ignore_shape)\n{\n"
           "    RayP shortened = *r_full;\n    shortened.tmax = 0.99f * shortened.tmax;\n"
           "    const RayP* r = &shortened;\n",
           ("tests/test_bvh.py", "tests/test_polygonal.py", "tests/test_direct.py")),
    Mutant("obj-decimal-reciprocal", "OBJ decimals times 10^-k instead of over 10^k (1 ulp off)",
           "cl_kernels/obj_numbers.cl",
           "magnitude = (double)mantissa / POWERS_OF_TEN[-exponent];",
           "magnitude = (double)mantissa * (1.0 / POWERS_OF_TEN[-exponent]);",
           ("tests/test_obj_device.py",)),
    Mutant("obj-negative-index", "OBJ negative indices one further back", "cl_kernels/obj_numbers.cl",
           "*index = raw > 0 ? raw - 1 : raw + before;",
           "*index = raw > 0 ? raw - 1 : raw + before - 1;",
           ("tests/test_obj_device.py",)),
    Mutant("coverage-mean-scale", "silhouette coverage variate: G x 1.01", "cl_kernels/emitter_coverage.cl",
           "f3p_set_lane(&variate, l, G.xyz - convert_float3(g));",
           "f3p_set_lane(&variate, l, 1.01f * G.xyz - convert_float3(g));",
           ("tests/test_emitter_coverage.py",)),
    Mutant("coverage-film-y", "silhouette coverage: film point half a pixel low", "cl_kernels/emitter_coverage.cl",
           "double y = (double)LANE_I(px->y, l) + (double)LANE_F(px->jitter_y, l);",
           "double y = (double)LANE_I(px->y, l) + (double)LANE_F(px->jitter_y, l) + 0.5;",
           ("tests/test_emitter_coverage.py",)),
    Mutant("owen-scramble", "Sobol pairs without their Owen scramble", "cl_kernels/sampler.cl",
           "    *x = reverse_bits32(laine_karras_permutation(i, hash_combine(key, (uintP)(1u))));\n"
           "    *y = reverse_bits32(laine_karras_permutation(sobol_dimension1_reversed(i), "
           "hash_combine(key, (uintP)(2u))));\n",
           "    *x = reverse_bits32(i);\n    *y = reverse_bits32(sobol_dimension1_reversed(i));\n",
           ("tests/test_sampler.py", "tests/test_sampler_estimators.py")),
    Mutant("spherical-triangle-pdf", "spherical-triangle pdf x 1.01 (packets)", "cl_kernels/sampling.cl",
           "*pdf_sa = ok ? 1.0f / omega : *pdf_sa;",
           "*pdf_sa = ok ? 1.01f / omega : *pdf_sa;",
           ("tests/test_polygonal.py", "tests/test_sampler_estimators.py", "tests/test_sampling.py")),
    Mutant("phong-moment-edge-term", "Phong moment: odd-n solid-angle edge term x 1.001",
           "cl_kernels/shared/phong_forms.h",
           "d += 2.0f * phong_atan2(s * one_minus_a * tau, s * s - g0 * (one_minus_a * tau - g0));",
           "d += 2.002f * phong_atan2(s * one_minus_a * tau, s * s - g0 * (one_minus_a * tau - g0));",
           ("tests/test_polygon_phong_packet.py", "tests/test_polygon_phong.py", "tests/test_conventions.py",
            "tests/test_polygonal_bonus.py")),
    Mutant("phong-normalization", "packet Phong BSDF eval (n + 1) / 2 pi for (n + 2) / 2 pi", "cl_kernels/bsdf.cl",
           "floatP lobe = (b->exponent + 2.0f) * INV_TWO_PI_F * power_cosine_h_packet(h, b->exponent) * positive;",
           "floatP lobe = (b->exponent + 1.0f) * INV_TWO_PI_F * power_cosine_h_packet(h, b->exponent) * positive;",
           ("tests/test_conventions.py", "tests/test_sampling.py", "tests/test_direct.py",
            "tests/test_direct_reference.py")),
    Mutant("mis-count", "MIS weight of emitter samples with n_b + 1", "cl_kernels/integrator_direct.cl",
           "float3P v = weighted_sample(value, (float)emitter_samples, dp.pdf, (float)bsdf_samples, p_b);",
           "float3P v = weighted_sample(value, (float)emitter_samples, dp.pdf, (float)bsdf_samples + 1.0f, p_b);",
           ("tests/test_conventions.py", "tests/test_direct.py", "tests/test_direct_reference.py")),
    Mutant("cosine-pdf", "cosine-hemisphere pdf x 1.02, sample unchanged", "cl_kernels/sampling.cl",
           "return cos_theta > 0.0f ? cos_theta * M_1_PI_F : (floatP)(0.0f);",
           "return cos_theta > 0.0f ? 1.02f * cos_theta * M_1_PI_F : (floatP)(0.0f);",
           ("tests/test_conventions.py", "tests/test_sampling.py", "tests/test_direct.py")),
    Mutant("emitter-ke", "loader: emitter radiance Ke x 1.01", "host/clrender/scene/loader.py",
           "np.asarray(material.ke, dtype=np.float64)",
           "1.01 * np.asarray(material.ke, dtype=np.float64)",
           ("tests/test_conventions.py", "tests/test_loader.py")),
    Mutant("camera-fov", "camera field of view x 1.01", "host/clrender/camera.py",
           'math.radians(camera["fov"])',
           'math.radians(1.01 * camera["fov"])',
           ("tests/test_conventions.py",)),
    # ------------------------------------------------------------ one per polygonal estimator
    Mutant("analytic-scale", "polygonal analytic: diffuse closed form kd Ke F x 1.01",
           "cl_kernels/integrator_polygonal.cl",
           "G = f3p_add(G, f3p_mul(f3p_splat(emitter_radiance(s, e)), f3p_scale(b->kd, form_factor)));",
           "G = f3p_add(G, f3p_mul(f3p_splat(emitter_radiance(s, e)), f3p_scale(b->kd, 1.01f * form_factor)));",
           ("tests/test_polygon_packet.py", "tests/test_polygonal.py", "tests/test_conventions.py")),
    Mutant("area-weight", "polygonal area: light sample's weight cos_l / (pdf d^2) x 1.01",
           "cl_kernels/integrator_polygonal.cl",
           "floatP weight = cos_l * inv_pdf / dist2;",
           "floatP weight = 1.01f * cos_l * inv_pdf / dist2;",
           ("tests/test_polygonal.py", "tests/test_sampler_estimators.py")),
    Mutant("cv-closed-form-weight", "controlVariates: alpha G as 1.01 alpha G",
           "cl_kernels/estimators/polygonal_control_variates.cl",
           "return f3p_add(f3p_scale(G, (floatP)(alpha)), residual);",
           "return f3p_add(f3p_scale(G, (floatP)(1.01f * alpha)), residual);",
           ("tests/test_polygonal.py", "tests/test_sampler_estimators.py")),
    Mutant("ratio-scale", "ratio: G sum(h/p) / sum(g/p) x 1.01", "cl_kernels/estimators/polygonal_ratio.cl",
           "return f3p_mul(G, ratio);",
           "return f3p_mul(G, f3p_scale(ratio, (floatP)(1.01f)));",
           ("tests/test_polygonal.py", "tests/test_sampler_estimators.py")),
    # ------------------------------------------------------------ one per direct strategy
    Mutant("direct-area", "area: sphere light's surface pdf 1 / (4 pi r^2) x 1.01", "cl_kernels/emitters/sphere.cl",
           "return 1.0f / (4.0f * M_PI_F * radius * radius);",
           "return 1.01f / (4.0f * M_PI_F * radius * radius);",
           ("tests/test_direct.py", "tests/test_sampling.py", "tests/test_direct_reference.py")),
    Mutant("direct-solid-angle", "solidAngle: the cone sample's pdf x 1.01 (its density routine unchanged)",
           "cl_kernels/emitters/sphere.cl",
           "*pdf = valid ? pdf_uniform_cone_h_packet(h) : (floatP)(0.0f);",
           "*pdf = valid ? 1.01f * pdf_uniform_cone_h_packet(h) : (floatP)(0.0f);",
           ("tests/test_direct.py", "tests/test_sampling.py", "tests/test_direct_reference.py")),
    Mutant("direct-cosine", "cosineHemisphere: the strategy's pdf x 1.01", "cl_kernels/integrator_direct.cl",
           "floatP pdf = pdf_cosine_hemisphere_packet(f3p_dot(sh->n, dp.wi));",
           "floatP pdf = 1.01f * pdf_cosine_hemisphere_packet(f3p_dot(sh->n, dp.wi));",
           ("tests/test_conventions.py", "tests/test_direct.py", "tests/test_direct_reference.py")),
    Mutant("direct-bsdf", "bsdf: Phong lobe's share of the mixture pdf x 1.01", "cl_kernels/bsdf.cl",
           "floatP mixture = b->spec_weight * pdf_power_cosine_packet(h, b->exponent)",
           "floatP mixture = 1.01f * b->spec_weight * pdf_power_cosine_packet(h, b->exponent)",
           ("tests/test_sampling.py", "tests/test_conventions.py", "tests/test_direct.py",
            "tests/test_direct_reference.py")),
    Mutant("mis-balance", "mis (balance): weight a / (a + 1.02 b)", "cl_kernels/integrator_direct.cl",
           "return a / (a + b);",
           "return a / (a + 1.02f * b);",
           ("tests/test_mis_weights.py", "tests/test_conventions.py", "tests/test_direct.py",
            "tests/test_direct_reference.py")),
    Mutant("mis-power", "mis (power): weight 1 / (1 + 1.02 r^2)", "cl_kernels/integrator_direct.cl",
           "return 1.0f / (1.0f + r * r);",
           "return 1.0f / (1.0f + 1.02f * r * r);",
           ("tests/test_mis_weights.py", "tests/test_conventions.py", "tests/test_direct.py",
            "tests/test_direct_reference.py")),
    # ------------------------------------------------------------ one per emitter kind
    Mutant("mesh-area-pdf", "triangle mesh: area pdf 1 / area x 1.01", "cl_kernels/emitters/triangle_mesh.cl",
           "return 1.0f / emitter_area(s, e);",
           "return 1.01f / emitter_area(s, e);",
           ("tests/test_sampling.py", "tests/test_conventions.py", "tests/test_direct.py")),
    Mutant("sphere-cone-pdf", "sphere: cone pdf 1 / (2 pi h) x 1.01, sample and density alike",
           "cl_kernels/sampling.cl",
           "return h > 0.0f ? 1.0f / (2.0f * M_PI_F * h) : (floatP)(0.0f);",
           "return h > 0.0f ? 1.01f / (2.0f * M_PI_F * h) : (floatP)(0.0f);",
           ("tests/test_sampling.py", "tests/test_direct.py", "tests/test_direct_reference.py")),
]


class StaleMutant(Exception):
    pass


def git(*args):
    return subprocess.run(["git", "-C", str(REPO), *args], check=True, capture_output=True).stdout


def extract_head(archive, dest):
    dest.mkdir()
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)


def copy_env(copy):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(copy / "host"), env.get("PYTHONPATH")]))
    env.setdefault("CLRENDER_SHARED", str(REPO.parent / "shared" / "tinyrender"))
    env["COLUMNS"] = "400"   # pytest's summary lines then keep their failure messages
    return env


def check_sources(copy, env):
    """Exit unless the copy's package, kernels, shaders and scenes are the ones its tests import."""
    script = ("import clrender\nfrom clrender.resources import source_dir\nprint(clrender.__file__)\n"
              f"for name in {DATA_PACKAGES!r}:\n    print(source_dir(name))\n")
    out = subprocess.run([sys.executable, "-c", script], cwd=copy, env=env, check=True, capture_output=True,
                         text=True).stdout.splitlines()
    outside = [path for path in out if not Path(path).resolve().is_relative_to(copy.resolve())]
    if len(out) != 1 + len(DATA_PACKAGES) or outside:
        sys.exit(f"mutants: the copy's tests would not use its own sources: {', '.join(outside) or out}")


def apply_mutant(copy, mutant):
    path = copy / mutant.path
    text = path.read_text()
    count = text.count(mutant.old)
    if count != 1:
        raise StaleMutant(f"{mutant.path}: the string to replace occurs {count} times, not once")
    path.write_text(text.replace(mutant.old, mutant.new))


def run_pytest(copy, env, tests, timeout):
    """(pytest's exit status or None on timeout, its output); in a process
    group of its own, so that a timeout also ends the compiler children."""
    proc = subprocess.Popen([*PYTEST, *tests], cwd=copy, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        return None, out
    return proc.returncode, out


def first_failure(output):
    """(node id, message) of the first FAILED or ERROR line of pytest's
    summary (a compile error of a mutant shows as its message)."""
    for line in output.splitlines():
        if line.startswith(("FAILED ", "ERROR ")):
            kind, _, rest = line.partition(" ")
            node, _, message = rest.partition(" - ")
            return node + (" (error)" if kind == "ERROR" else ""), message
    return "(no failing test named)", output.strip().splitlines()[-1] if output.strip() else "(no output)"


def run_mutant(archive, tmp, mutant, timeout):
    result = {"name": mutant.name, "what": mutant.what, "file": mutant.path, "tests": list(mutant.tests),
              "message": ""}
    start = time.monotonic()
    copy = tmp / mutant.name
    extract_head(archive, copy)
    try:
        apply_mutant(copy, mutant)
    except StaleMutant as exc:
        return result | {"status": "stale", "detail": str(exc), "seconds": 0.0}
    status, output = run_pytest(copy, copy_env(copy), mutant.tests, timeout)
    seconds = round(time.monotonic() - start, 1)
    if status is None:
        return result | {"status": "timeout", "detail": f"no verdict after {timeout} s", "seconds": seconds}
    if status == 0:
        return result | {"status": "survived", "detail": "", "seconds": seconds}
    node, message = first_failure(output)
    if status == 1:
        return result | {"status": "caught", "detail": node, "message": message, "seconds": seconds}
    return result | {"status": "error", "detail": f"pytest exit status {status}", "message": message,
                     "seconds": seconds}


def describe(result):
    verdicts = {"caught": f"caught by {result['detail']}", "survived": "SURVIVED",
                "stale": f"STALE ({result['detail']})", "timeout": f"TIMEOUT ({result['detail']})",
                "error": f"ERROR ({result['detail']})"}
    message = f"\n{'':<24} {result['message'][:150]}" if result["message"] else ""
    return f"{result['name']:<24} {verdicts[result['status']]}  [{result['seconds']:.0f} s]{message}"


def baseline_tests(mutants):
    """The union of the mutants' tests, without node ids of files it runs whole."""
    tests = sorted({t for m in mutants for t in m.tests})
    return [t for t in tests if "::" not in t or t.split("::")[0] not in tests]


def machine():
    cpuinfo = Path("/proc/cpuinfo")
    models = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
              if line.startswith("model name")] if cpuinfo.exists() else []
    return f"{models[0] if models else 'unknown CPU'}, {os.cpu_count()} cores"


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="See the module docstring (benchmarks/mutants.py) for how it works.")
    parser.add_argument("--only", action="append", metavar="NAME", choices=[m.name for m in MUTANTS],
                        help="run this mutant (repeatable); default: all")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--baseline", action="store_true",
                        help="first check that the unmutated copy passes the union of the mutants' tests")
    parser.add_argument("--json", type=Path, metavar="FILE", help="save the results to FILE")
    parser.add_argument("--timeout", type=float, default=1200.0, metavar="S",
                        help="seconds a mutant's tests may take (default 1200)")
    return parser.parse_args()


def main():
    args = parse_args()
    mutants = [m for m in MUTANTS if args.only is None or m.name in args.only]
    if args.list:
        for m in mutants:
            print(f"{m.name:<24} {m.what}\n{'':<24} {m.path}; {' '.join(m.tests)}")
        return 0
    started = time.monotonic()
    report = {"commit": git("rev-parse", "--short", "HEAD").decode().strip(),
              "date": datetime.date.today().isoformat(), "machine": machine(), "baseline": None}
    archive = git("archive", "--format=tar", "HEAD")
    with tempfile.TemporaryDirectory(prefix="clrender-mutants-") as tmp:
        tmp = Path(tmp)
        unmutated = tmp / "unmutated"
        extract_head(archive, unmutated)
        env = copy_env(unmutated)
        check_sources(unmutated, env)
        print(f"mutants: HEAD {report['commit']} in {tmp}; the copies use their own kernels", flush=True)
        if args.baseline:
            tests = baseline_tests(mutants)
            t0 = time.monotonic()
            status, output = run_pytest(unmutated, env, tests, None)
            report["baseline"] = {"tests": tests, "passed": status == 0,
                                  "seconds": round(time.monotonic() - t0, 1)}
            if status != 0:
                print(output[-3000:])
                sys.exit(f"mutants: the unmutated copy fails {' - '.join(first_failure(output))}")
            print(f"baseline: the unmutated copy passes {' '.join(tests)} "
                  f"[{report['baseline']['seconds']:.0f} s]", flush=True)
        results = []
        for mutant in tqdm(mutants, desc="mutants", unit="mutant"):
            results.append(run_mutant(archive, tmp, mutant, args.timeout))
            tqdm.write(describe(results[-1]))
            sys.stdout.flush()
    report["seconds"] = round(time.monotonic() - started, 1)
    report["mutants"] = results
    counts = {s: [r["name"] for r in results if r["status"] == s]
              for s in ("caught", "survived", "stale", "timeout", "error")}
    print(f"\n{len(results)} mutants: " + ", ".join(f"{len(names)} {s}" for s, names in counts.items() if names)
          + f"; {report['seconds'] / 60:.1f} min")
    for status in ("survived", "stale", "timeout", "error"):
        if counts[status]:
            print(f"{status}: {', '.join(counts[status])}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
