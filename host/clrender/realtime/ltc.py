"""The LTC proxy of the Phong lobe in numpy (float64): the formula by which
glsl/ltc.glsl and cl_kernels/ltc.cl interpolate a row of the table along
the view axis and evaluate the proxy, for the tests.  The table's rows
are phong_lobe's, shared with the offline integrators.
"""

import numpy as np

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
