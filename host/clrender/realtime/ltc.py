"""The LTC proxy of the Phong lobe (ltc_fit.py) for one scene: the shipped
table interpolated, in float64, to each Phong exponent the scene uses, as
rows of (a, b, c, A) over the view axis u = x / (x + y), x = sqrt(1 - cos t),
y = sqrt(cos t) (ltc_fit.py) that both the
raster (glsl/ltc.glsl) and the ray-traced passes (cl_kernels/ltc.cl) read in
the same float32 values and interpolate along x by the same formula; and
numpy versions of that formula for the tests.

`glossy_analytic(desc, realtime)`: which closed form shades the lobe,
renderer.glossyAnalytic, its default "auto" being "arvo" offline and "ltc"
in real time.
"""

from functools import lru_cache
import importlib.resources

import numpy as np

TABLE_FILE = "ltc_phong.npz"


def glossy_analytic(desc, realtime):
    choice = desc.renderer["glossyAnalytic"]
    if choice == "auto":
        return "ltc" if realtime else "arvo"
    return choice


@lru_cache(maxsize=1)
def load_table():
    """(table (N, V, 4) float64 of (a r, b r, c r, A), errors (N, V), n_max)."""
    with importlib.resources.files("clrender.realtime").joinpath(TABLE_FILE).open("rb") as handle:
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
    """The Phong exponents (float32, as the kernels and shaders get them) of the
    scene's non-emitting Phong materials, sorted."""
    return sorted({float(np.float32(m.ns)) for m in desc.materials if m.is_phong and not m.is_emitter})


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


# --- the formula of ltc.glsl / ltc.cl, in numpy (float64) -----------------

def interpolate_row(row, cos_view):
    """(a, b, c, A) at view cosine `cos_view` from a (V, 4) row."""
    row = np.asarray(row, dtype=np.float64)
    c = min(max(cos_view, 0.0), 1.0)
    x, y = np.sqrt(1.0 - c), np.sqrt(c)
    t = x / (x + y) * (len(row) - 1)
    i = min(int(t), len(row) - 2)
    f = t - i
    return row[i] + f * (row[i + 1] - row[i])


def shading_frame(n, wo):
    """Rows X, Y, N of the shading frame: X toward wo in the tangent plane."""
    n = np.asarray(n, dtype=np.float64)
    wo = np.asarray(wo, dtype=np.float64)
    t = wo - n * np.dot(n, wo)
    length = np.linalg.norm(t)
    if length < 1e-7:
        helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.6 else np.array([0.0, 1.0, 0.0])
        t = np.cross(helper, n)
        length = np.linalg.norm(t)
    x = t / length
    return np.array([x, np.cross(n, x), n])


def proxy_transform(row, n, wo):
    """(T, A): T (3, 3) takes a world vector to the cosine's space, Minv times
    the shading frame; A the lobe's norm."""
    a, b, c, amplitude = interpolate_row(row, float(np.dot(n, wo)))
    frame = shading_frame(n, wo)
    minv = np.array([[a, 0.0, b], [0.0, c, 0.0], [0.0, 0.0, 1.0]])
    return minv @ frame, amplitude


def proxy_value(row, n, wo, wi):
    """The proxy A D(wi) of the lobe (n + 2) / (2 pi) max(0, wr . wi)^n cos_i."""
    transform, amplitude = proxy_transform(row, n, wo)
    wi = np.asarray(wi, dtype=np.float64)
    wi = wi / np.linalg.norm(wi, axis=-1, keepdims=True)
    w = wi @ transform.T
    det = np.linalg.det(transform)
    len2 = np.sum(w * w, axis=-1)
    return amplitude * det * np.maximum(w[..., 2], 0.0) / (np.pi * len2 * len2)
