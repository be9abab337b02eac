"""A scene's Phong lobe as its closed forms see it: whether the scene has
one, which closed form shades it, and the rows of its LTC proxy's table.
A leaf (numpy only), so that the offline integrators, the report and the
real-time passes read them from one place below all of them.

The LTC proxy (realtime/ltc_fit.py fits it): the shipped table
(realtime/ltc_phong.npz) interpolated, in float64, to each Phong exponent
the scene uses, as rows of (a, b, c, A) over the view axis u = x / (x + y),
x = sqrt(1 - cos t), y = sqrt(cos t), that both the raster (glsl/ltc.glsl)
and the ray-traced passes (cl_kernels/ltc.cl) read in the same float32
values (realtime/ltc.py: their formula in numpy).
"""

from functools import lru_cache
import importlib.resources

import numpy as np

# Under the package, beside the fit that writes it (realtime/ltc_fit.py).
TABLE_PATH = ("realtime", "ltc_phong.npz")


def phong_materials(desc):
    """The scene's non-emitting Phong materials."""
    return [m for m in desc.materials if m.is_phong and not m.is_emitter]


def has_phong(desc):
    return bool(phong_materials(desc))


def glossy_analytic(desc, realtime):
    """Which closed form shades the lobe: renderer.glossyAnalytic, its
    default "auto" being "arvo" offline and "ltc" in real time."""
    choice = desc.renderer["glossyAnalytic"]
    if choice == "auto":
        return "ltc" if realtime else "arvo"
    return choice


@lru_cache(maxsize=1)
def load_table():
    """(table (N, V, 4) float64 of (a r, b r, c r, A), errors (N, V), n_max)."""
    # Resources of `clrender` itself: importing clrender.realtime would load the real-time side.
    with importlib.resources.files("clrender").joinpath(*TABLE_PATH).open("rb") as handle:
        data = np.load(handle)
        return data["table"].astype(np.float64), data["errors"].astype(np.float64), float(data["n_max"])


def exponent_nodes(size, n_max):
    n = np.exp(np.linspace(np.log(2.0), np.log(n_max + 2.0), size)) - 2.0
    n[0] = 0.0
    return n


def ltc_row(exponent):
    """(V, 4) float32 (a, b, c, A) over the view axis for Phong exponent
    `exponent`: the table interpolated linearly in log(n + 2) (clamped to
    its range), then divided by the width r = sqrt(2 / (n + 2))."""
    table, _, n_max = load_table()
    n = min(max(float(exponent), 0.0), n_max)
    s = np.log(exponent_nodes(len(table), n_max) + 2.0)
    t = np.interp(np.log(n + 2.0), s, np.arange(len(table), dtype=np.float64))
    i = min(int(t), len(table) - 2)
    f = t - i
    row = table[i] + f * (table[i + 1] - table[i])
    r = np.sqrt(2.0 / (n + 2.0))
    row[:, :3] /= r
    return row.astype(np.float32)


def scene_exponents(desc):
    """The Phong exponents (float32, as the kernels and shaders get them) of
    phong_materials(desc), sorted."""
    return sorted({float(np.float32(m.ns)) for m in phong_materials(desc)})


def scene_rows(desc):
    """(exponents (K,), rows (K, V, 4) float32) for scene_exponents(desc)."""
    exponents = scene_exponents(desc)
    return np.array(exponents, dtype=np.float32), np.array([ltc_row(n) for n in exponents], dtype=np.float32)


def cl_defines(desc):
    """The rows of the scene as OpenCL constant-array initialisers."""
    return table_defines(*scene_rows(desc))


def table_defines(exponents, rows):
    """ltc.cl's defines for rows (K, V, 4) of exponents (K,) (hex floats: exact)."""
    hexf = lambda v: float(v).hex() + "f"  # noqa: E731
    return {
        "GLOSSY_LTC": 1,
        "LTC_SIZE": rows.shape[1],
        "LTC_ROWS": len(exponents),
        "LTC_EXPONENTS": "{" + ", ".join(hexf(v) for v in exponents) + "}",
        "LTC_TABLE": "{" + ", ".join("(float4)(" + ", ".join(hexf(v) for v in texel) + ")"
                                     for row in rows for texel in row) + "}",
    }
