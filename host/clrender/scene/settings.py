"""TinyRender TOML keys: defaults, types and the values each may take.

The same table (with clrender's extra keys) is the project's own scene
format; `--set section.key=value` overrides go through the same checks.
"""

import difflib
import math
import os
import tomllib

from ..errors import ClrenderError
from ..integrators import registry

RENDERER_TYPES = ("direct", "polygonal")
# The estimators' registry entries (integrators/registry.py).
SAMPLING_STRATEGIES = registry.choices("direct")
# "auto": the one of best measured efficiency on the scene (auto_estimator.py).
POLYGONAL_METHODS = registry.choices("polygonal") + ("auto",)
MIS_HEURISTICS = ("balance", "power")
LIGHT_SAMPLING = ("area", "solidAngle")
SAMPLERS = ("sobol", "independent")
# The closed form of the glossy lobe (bonus = true): Arvo's exact moment, or
# the LTC proxy (docs/realtime.md); "auto": "arvo" offline, "ltc" in real time.
GLOSSY_ANALYTIC = ("auto", "arvo", "ltc")

# key -> (kind, default, choices); kinds: vec3, float, positive, int, count, bool, str, alpha
SCHEMA = {
    "camera": {
        "eye": ("vec3", None, None),
        "at": ("vec3", None, None),
        "up": ("vec3", None, None),
        "fov": ("float", 30.0, None),
    },
    "film": {
        "width": ("int", 768, None),
        "height": ("int", 576, None),
    },
    "renderer": {
        "type": ("str", None, RENDERER_TYPES),
        "realtime": ("bool", False, None),
        "test": ("bool", False, None),
        "bonus": ("bool", False, None),
        "spp": ("int", 1, None),
        "samplingStrategy": ("str", "bsdf", SAMPLING_STRATEGIES),
        "emitterSamples": ("count", 1, None),
        "bsdfSamples": ("count", 1, None),
        "misHeuristic": ("str", "balance", MIS_HEURISTICS),
        "method": ("str", "area", POLYGONAL_METHODS),
        "traceShadows": ("bool", False, None),
        "alpha": ("alpha", 1.0, None),
        "visSamples": ("int", 1, None),
        "lightSampling": ("str", "area", LIGHT_SAMPLING),
        "pixelJitter": ("bool", True, None),
        # clrender's own: planar emitters' silhouettes' pixel coverage in closed form (emitter_coverage.py).
        "emitterCoverage": ("bool", True, None),
        "sampler": ("str", "sobol", SAMPLERS),
        "glossyAnalytic": ("str", "auto", GLOSSY_ANALYTIC),
        # clrender's own: blocks of pixels stop at a noise threshold (adaptive.py).
        "adaptive": ("bool", False, None),
        "noiseThreshold": ("positive", 0.01, None),
        "minPasses": ("int", 8, None),
    },
}
REQUIRED = {("camera", "eye"), ("camera", "at"), ("camera", "up"), ("renderer", "type")}


def parse_override(text):
    """'section.key=value' with the value parsed as TOML (bare words as strings)."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ClrenderError(f"override {text!r} is not section.key=value", key="--set")
    name, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return name.strip(), value


def parse_overrides(values):
    """The `--set` values of a command line as an overrides dict."""
    return dict(parse_override(v) for v in values or [])


def apply_overrides(data, overrides):
    for name, value in (overrides or {}).items():
        section, key = name.split(".", 1)
        if section not in SCHEMA or key not in SCHEMA[section]:
            known = [f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s]]
            close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
            hint = f"did you mean {close[0]}?" if close else "known: " + ", ".join(known)
            raise ClrenderError(f"unknown key ({hint})", key=f"--set {name}")
        data.setdefault(section, {})[key] = value
    return data


def _check(kind, value, choices, path, key):
    def fail(expected):
        raise ClrenderError(f"expected {expected}, got {value!r}", path, key)

    if kind == "vec3":
        if (not isinstance(value, list) or len(value) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
                or not all(math.isfinite(v) for v in value)):
            fail("an array of 3 finite numbers")
        return tuple(float(v) for v in value)
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            fail("a finite number")
        return float(value)
    if kind in ("int", "count"):
        if isinstance(value, bool) or not isinstance(value, int):
            fail("an integer")
        low = 0 if kind == "count" else 1
        if value < low:
            fail(f"an integer >= {low}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            fail("true or false")
        return value
    if kind == "positive":
        number = _check("float", value, None, path, key)
        if number <= 0.0:
            fail("a number > 0")
        return number
    if kind == "alpha":
        if value == "auto":
            return value
        return _check("float", value, None, path, key)
    if kind == "str":
        if not isinstance(value, str) or value not in choices:
            fail("one of " + ", ".join(repr(c) for c in choices))
        return value
    raise AssertionError(kind)


def validate(data, path):
    """Checked settings: {section: {key: value}} with defaults filled in."""
    settings = {}
    for section, keys in SCHEMA.items():
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise ClrenderError("expected a table", path, f"[{section}]")
        settings[section] = {}
        for key, (kind, default, choices) in keys.items():
            name = f"{section}.{key}"
            if key in table:
                settings[section][key] = _check(kind, table[key], choices, path, name)
            elif (section, key) in REQUIRED:
                raise ClrenderError("missing required key", path, name)
            else:
                settings[section][key] = default
    # A real-time scene shows alpha G plus residual passes: offline, that is
    # the control-variate estimator, unless the file names another method.
    if settings["renderer"]["realtime"] and "method" not in data.get("renderer", {}):
        settings["renderer"]["method"] = "controlVariates"
    check_film_memory(settings["film"]["width"], settings["film"]["height"], path)
    fov = settings["camera"]["fov"]
    if not 0.0 < fov < 180.0:
        raise ClrenderError(f"field of view must be in (0, 180) degrees, got {fov}", path, "camera.fov")
    cam = settings["camera"]
    forward = [a - e for a, e in zip(cam["at"], cam["eye"])]
    if math.hypot(*forward) == 0.0:
        raise ClrenderError("eye and at coincide", path, "camera.at")
    cross = [forward[1] * cam["up"][2] - forward[2] * cam["up"][1],
             forward[2] * cam["up"][0] - forward[0] * cam["up"][2],
             forward[0] * cam["up"][1] - forward[1] * cam["up"][0]]
    if math.hypot(*cross) == 0.0:
        raise ClrenderError("up is zero or parallel to the view direction", path, "camera.up")
    return settings


# Host and device bytes per pixel of an offline render: the kernel's float4
# output on the device and its host copy, the float64 RGB running sum, and
# the float64 and float32 images made from it.
FILM_BYTES_PER_PIXEL = 16 + 16 + 24 + 24 + 12


def available_memory():
    """Bytes the kernel reports as available (MemAvailable), else free RAM."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):
        return None


def check_film_memory(width, height, path):
    """Refuse, before any work, a film whose buffers do not fit in memory."""
    if width * height >= 2 ** 31:
        raise ClrenderError(f"a {width}x{height} film has more pixels than 32-bit pixel indices "
                            "address (2^31)", path, "film.width")
    need = width * height * FILM_BYTES_PER_PIXEL
    have = available_memory()
    if have is not None and need > have:
        raise ClrenderError(f"a {width}x{height} film needs {need / 2**30:.1f} GiB of buffers, "
                            f"{have / 2**30:.1f} GiB of memory is available", path, "film.width")
    return need


def unknown_keys(data):
    """Keys clrender ignores (other course assignments use more)."""
    found = []
    for section, table in data.items():
        if section == "input" or not isinstance(table, dict):
            continue
        known = SCHEMA.get(section, {})
        found += [f"{section}.{k}" for k in table if k not in known]
    return found
