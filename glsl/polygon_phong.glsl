// Phong-lobe moment of a polygonal light for the raster pass (bonus = true):
//     I(n) = integral over the triangle of max(0, wr.w)^n max(0, N.w) dw,
// a port of triangle_phong_moment in cl_kernels/polygon_phong.cl, which stays
// the one source of truth (formulas, thresholds, branches; see its comments
// and docs/phong_polygon.md for the derivation and the error bounds).
// tests/test_glsl_phong.py checks this file against it and against the
// float64 reference of tests/phong_reference.py.  Included (after
// polygon.glsl) by glsl/analytic.frag only when GLOSSY is defined.
//
// Deliberate differences, all for llvmpipe (Mesa's software rasterizer):
// - atan2 is polygon_atan2 of polygon.glsl (GLSL's atan has a relative error
//   of 2e-5 there), extended to y < 0 by symmetry;
// - log1p, which GLSL lacks, and log are phong_log1p_neg / phong_log below:
//   GLSL's log is only specified to an absolute 2^-21 near 1, and f^n =
//   exp(n/2 log(1 - q)) at n = 1e4 would turn that into 5e-3 relative;
// - acos (the window of the Gauss rule) is an atan2: llvmpipe's acos is off
//   by 1.5e-4 rad;
// - the polygon clip keeps its vertices in fixed arrays of 5 (a triangle
//   clipped by two planes), not 8.

#define PHONG_RECURRENCE_MAX 64
#define PHONG_LOBE_CUT (-18.420681)
#define PHONG_SMALL_LOBE 0.1
#define PHONG_GAUSS_HALF 8
#define PHONG_MAX_VERTS 5

const float phong_gauss_x[PHONG_GAUSS_HALF] = float[PHONG_GAUSS_HALF](
    9.501250984e-02, 2.816035508e-01, 4.580167777e-01, 6.178762444e-01,
    7.554044084e-01, 8.656312024e-01, 9.445750231e-01, 9.894009350e-01);
const float phong_gauss_w[PHONG_GAUSS_HALF] = float[PHONG_GAUSS_HALF](
    1.894506105e-01, 1.826034150e-01, 1.691565194e-01, 1.495959888e-01,
    1.246289713e-01, 9.515851168e-02, 6.225352394e-02, 2.715245941e-02);

// atan2(y, x) for any y, from polygon_atan2 (y >= 0); +pi for y = -0, x < 0.
float phong_atan2(float y, float x)
{
    float r = polygon_atan2(abs(y), x);
    return y < 0.0 ? -r : r;
}

// 2 atanh(s) = log((1 + s) / (1 - s)) for |s| < 0.172: series to s^11
// (truncation below 5e-11 relative).
float phong_atanh2(float s)
{
    float z = s * s;
    float p = 1.0 / 11.0;
    p = p * z + 1.0 / 9.0;
    p = p * z + 1.0 / 7.0;
    p = p * z + 1.0 / 5.0;
    p = p * z + 1.0 / 3.0;
    return 2.0 * s + (2.0 * s) * (z * p);
}

// log u for a normal u > 0, to a few float32 ulps of the result (or of
// ln 2 * exponent): exponent and mantissa from the bits (no frexp in 3.30),
// the mantissa brought to [sqrt(1/2), sqrt(2)).
float phong_log(float u)
{
    int bits = floatBitsToInt(u);
    int e = ((bits >> 23) & 0xff) - 127;
    float m = intBitsToFloat((bits & 0x007fffff) | 0x3f800000);   // [1, 2)
    if (m > 1.4142135) {
        m *= 0.5;
        e += 1;
    }
    return float(e) * 0.69314718 + phong_atanh2((m - 1.0) / (m + 1.0));
}

// log(1 - q) = log1p(-q) for q in [0, 1] (a huge negative number at q = 1,
// where OpenCL gives -inf: exp of either times n / 2 is 0).  Small q: the
// series in s = -q / (2 - q), no rounded 1 - q (Kahan's log(u) q / (1 - u)
// does not survive Mesa's float reassociation, which folds (1 - q) - 1 to
// -q); q >= 0.25: log of 1 - q, rounded by at most 3e-8 of |log| >= 0.29.
float phong_log1p_neg(float q)
{
    if (q < 0.25) {
        return phong_atanh2(-q / (2.0 - q));
    }
    return q < 1.0 ? phong_log(1.0 - q) : -1e20;
}

// max(0, wr.u)^n for a unit u, as (1 - |wr x u|^2)^(n/2).
float phong_lobe(vec3 wr, vec3 u, int n)
{
    if (n == 0) {
        return 1.0;
    }
    if (dot(wr, u) <= 0.0) {
        return 0.0;
    }
    vec3 c = cross(wr, u);
    return exp(0.5 * float(n) * phong_log1p_neg(min(dot(c, c), 1.0)));
}

float phong_small_point(vec3 a0, vec3 e0, vec3 e1, vec3 n_light, vec3 n, vec3 wr, int exponent,
                        float l1, float l2)
{
    vec3 x = a0 + (l1 + l2) * e0 + l2 * e1;
    float inv_len = inversesqrt(dot(x, x));
    vec3 u = x * inv_len;
    return phong_lobe(wr, u, exponent) * max(0.0, dot(n, u)) * max(0.0, -dot(n_light, u)) *
           (inv_len * inv_len);
}

// Radon's 7-point degree-5 rule in area measure (Jacobian cos_l / d^2).
float phong_small_triangle(vec3 a0, vec3 e0, vec3 e1, vec3 n_light, vec3 n, vec3 wr, int exponent)
{
    const float p1 = 0.101286507, q1 = 0.797426985;
    const float p2 = 0.470142064, q2 = 0.059715872;
    // Term by term in the order of the OpenCL loop (centroid, then the
    // cyclic permutations (p, p), (q, p), (p, q) of each orbit).
    float sum = 0.225 * phong_small_point(a0, e0, e1, n_light, n, wr, exponent, 1.0 / 3.0, 1.0 / 3.0);
    sum += 0.125939181 * phong_small_point(a0, e0, e1, n_light, n, wr, exponent, p1, p1);
    sum += 0.125939181 * phong_small_point(a0, e0, e1, n_light, n, wr, exponent, q1, p1);
    sum += 0.125939181 * phong_small_point(a0, e0, e1, n_light, n, wr, exponent, p1, q1);
    sum += 0.132394153 * phong_small_point(a0, e0, e1, n_light, n, wr, exponent, p2, p2);
    sum += 0.132394153 * phong_small_point(a0, e0, e1, n_light, n, wr, exponent, q2, p2);
    sum += 0.132394153 * phong_small_point(a0, e0, e1, n_light, n, wr, exponent, p2, q2);
    return 0.5 * length(cross(e0, e1)) * sum;
}

float phong_azimuth(float s, float a, float b)
{
    return phong_atan2(s * sin(b - a), s * s * cos(a) * cos(b) + sin(a) * sin(b));
}

// (E, D) of one edge for 1 <= n <= PHONG_RECURRENCE_MAX (Arvo's recurrence).
vec2 phong_edge_recurrence(vec3 u0, vec3 u1, vec3 du, float theta, vec3 nh, vec3 wr, int n)
{
    float s = dot(wr, nh);
    vec3 nw = cross(nh, wr);
    float f0 = dot(wr, u0);
    float f1 = dot(wr, u1);
    float g0 = dot(nw, u0);
    float df = dot(wr, du);
    float dg = dot(nw, du);
    float c2 = dot(nw, nw);
    float step = df * (f0 + f1);
    bool odd = (n & 1) != 0;
    float e = odd ? dg : theta;
    float q0 = odd ? f0 * f0 * g0 : f0 * g0;
    float dq = odd ? f1 * f1 * dg + step * g0 : f1 * dg + df * g0;
    float sum = 0.0;
    for (int j = odd ? 3 : 2; j <= n; j += 2) {
        sum += e;
        e = (dq + float(j - 1) * c2 * e) / float(j);
        dq = f1 * f1 * dq + step * q0;
        q0 *= f0 * f0;
    }
    float d = s * sum;
    if (odd) {
        vec3 dw = u0 - wr;
        float one_minus_a = 0.5 * dot(dw, dw);
        float b = -g0;
        float half_theta = 0.5 * theta;
        float tau = sin(half_theta) / cos(half_theta);
        d += 2.0 * phong_atan2(s * one_minus_a * tau, s * s + b * (one_minus_a * tau + b));
    }
    return vec2(e, d);
}

// (E, D) of one edge for n > PHONG_RECURRENCE_MAX (windowed Gauss-Legendre).
vec2 phong_edge_gauss(vec3 u0, vec3 u1, float theta, vec3 nh, vec3 wr, int n)
{
    float s = dot(wr, nh);
    float c = length(cross(wr, nh));
    if (!(c > 0.0) || float(n) * phong_log(c) <= PHONG_LOBE_CUT) {
        vec3 p0 = cross(wr, u0);
        vec3 p1 = cross(wr, u1);
        return vec2(0.0, phong_atan2(dot(wr, cross(p0, p1)), dot(p0, p1)));
    }
    vec3 foot = (wr - s * nh) / c;
    vec3 side = cross(nh, foot);
    float x0 = phong_atan2(dot(u0, side), dot(u0, foot));
    float x1 = x0 + theta;
    // acos as an atan2: llvmpipe's acos is off by 1.5e-4 rad.
    float cos_x = min(1.0, exp(PHONG_LOBE_CUT / float(n)) / c);
    float big_x = polygon_atan2(sqrt((1.0 - cos_x) * (1.0 + cos_x)), cos_x);
    float d = 0.0;
    if (x0 < -big_x) {
        d += phong_azimuth(s, x0, min(x1, -big_x));
    }
    if (x1 > big_x) {
        d += phong_azimuth(s, max(x0, big_x), x1);
    }
    float lo = max(x0, -big_x);
    float hi = min(x1, big_x);
    float e = 0.0;
    if (hi > lo) {
        float half_width = (lo == x0 && hi == x1) ? 0.5 * theta : 0.5 * (hi - lo);
        float mid = lo + half_width;
        float fn = 0.5 * float(n);
        float sum_e = 0.0;
        float sum_d = 0.0;
        float s_mid = sin(mid);
        float c_mid = cos(mid);
        for (int m = 0; m < PHONG_GAUSS_HALF; ++m) {
            float off = half_width * phong_gauss_x[m];
            float d2 = off * off;
            float s_off = off * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 *
                                (1.0 - d2 / 72.0 * (1.0 - d2 / 110.0)))));
            float c_off = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 *
                                (1.0 - d2 / 56.0 * (1.0 - d2 / 90.0 * (1.0 - d2 / 132.0)))));
            for (int side_sign = -1; side_sign <= 1; side_sign += 2) {
                float sx = s_mid * c_off + float(side_sign) * c_mid * s_off;
                float q = min(1.0, s * s + c * c * (sx * sx));
                float l = fn * phong_log1p_neg(q);
                float power = exp(l);
                float rest = l > -0.25 ? -l * (1.0 + l * (0.5 + l * (1.0 / 6.0 + l * (1.0 / 24.0 +
                                         l * (1.0 / 120.0 + l * (1.0 / 720.0))))))
                                       : 1.0 - power;
                sum_e += phong_gauss_w[m] * power;
                sum_d += phong_gauss_w[m] * (q > 0.0 ? rest / q : fn);
            }
        }
        e = half_width * sum_e;
        d += s * half_width * sum_d;
    }
    return vec2(e, d);
}

// Sutherland-Hodgman clip of (v, e, c, count) to dot(x, plane) >= 0, as
// polygon_clip of cl_kernels/polygon.cl: pieces of original edges keep scaled
// exact edge vectors and their edge's plane normal c, the crossings come from
// polygon_crossing, the new edge along the plane is a difference (its plane
// from its two points).
void phong_clip(inout vec3 v[PHONG_MAX_VERTS], inout vec3 e[PHONG_MAX_VERTS], inout vec3 c[PHONG_MAX_VERTS],
                inout int count, vec3 plane)
{
    vec3 ov[PHONG_MAX_VERTS];
    vec3 oe[PHONG_MAX_VERTS];
    vec3 oc[PHONG_MAX_VERTS];
    bool pending[PHONG_MAX_VERTS];
    int n = 0;
    for (int i = 0; i < count; ++i) {
        int j = (i + 1 == count) ? 0 : i + 1;
        vec3 a = v[i];
        vec3 ed = e[i];
        float da = dot(a, plane);
        float db = dot(v[j], plane);
        bool a_in = da >= 0.0;
        bool b_in = db >= 0.0;
        if (a_in && b_in) {
            ov[n] = a; oe[n] = ed; oc[n] = c[i]; pending[n] = false; n++;
        } else if (a_in) {
            float t = da / (da - db);
            ov[n] = a; oe[n] = t * ed; oc[n] = t * c[i]; pending[n] = false; n++;
            ov[n] = polygon_crossing(a, ed, c[i], plane, t); pending[n] = true; n++;
        } else if (b_in) {
            float t = da / (da - db);
            ov[n] = polygon_crossing(a, ed, c[i], plane, t); oe[n] = (1.0 - t) * ed; oc[n] = (1.0 - t) * c[i];
            pending[n] = false; n++;
        }
    }
    for (int k = 0; k < n; ++k) {
        if (pending[k]) {
            int next = (k + 1 == n) ? 0 : k + 1;
            oe[k] = ov[next] - ov[k];
            oc[k] = polygon_cross(ov[k], ov[next]);
        }
    }
    v = ov;
    e = oe;
    c = oc;
    count = n;
}

// I(n) for the triangle (a0 relative to the shading point, edges e0, e1,
// emitting normal n_light, counter-clockwise around it) seen from a point
// with unit normal n and lobe axis wr; one-sided, I(0) = pi * F.
float triangle_phong_moment(vec3 a0, vec3 e0, vec3 e1, vec3 n_light, vec3 n, vec3 wr, int exponent)
{
    if (dot(a0, n_light) >= 0.0) {
        return 0.0;
    }
    int k = max(exponent, 0);
    wr = normalize(wr);
    vec3 a1 = a0 + e0;
    vec3 a2 = a1 + e1;
    float d_min = min(length(a0), min(length(a1), length(a2)));
    float h_max = max(length(e0), max(length(e1), length(e0 + e1)));
    float inv_scale = polygon_inverse_scale(d_min);   // exact (polygon.glsl)
    a0 *= inv_scale;
    e0 *= inv_scale;
    e1 *= inv_scale;
    float ratio = h_max * inv_scale;
    if (ratio < POLYGON_SMALL_RATIO && ratio * sqrt(float(k)) < PHONG_SMALL_LOBE) {
        return phong_small_triangle(a0, e0, e1, n_light, n, wr, k);
    }
    // The planes of the exact triangle's edges (polygon.cl, polygon_triangle).
    vec3 v[PHONG_MAX_VERTS];
    vec3 e[PHONG_MAX_VERTS];
    vec3 c[PHONG_MAX_VERTS];
    vec3 a1_low, e01_low;
    v[0] = a0;
    v[1] = two_sum(a0, e0, a1_low);
    vec3 e01 = two_sum(e0, e1, e01_low);
    v[2] = v[1] + e1;
    e[0] = e0;
    e[1] = e1;
    e[2] = -e01;
    c[0] = polygon_cross(a0, e0);
    c[1] = polygon_cross(v[1], e1) + cross(a1_low, e1);
    c[2] = -(polygon_cross(a0, e01) + cross(a0, e01_low));
    int count = 3;
    phong_clip(v, e, c, count, n);
    if (k > 0 && count >= 3) {
        phong_clip(v, e, c, count, wr);
    }
    if (count < 3) {
        return 0.0;
    }
    float azimuth = 0.0;
    float lateral = 0.0;
    for (int i = 0; i < count; ++i) {
        int j = (i + 1 == count) ? 0 : i + 1;
        vec3 cr = c[i];
        float crn = length(cr);
        if (!(crn > 0.0)) {
            continue;
        }
        vec3 nh = cr / crn;
        float theta = polygon_atan2(crn, dot(v[i], v[j]));
        vec2 ed = vec2(theta, 0.0);
        float l0 = length(v[i]);
        float l1 = length(v[j]);
        vec3 u0 = v[i] / l0;
        vec3 u1 = v[j] / l1;
        if (k > PHONG_RECURRENCE_MAX) {
            ed = phong_edge_gauss(u0, u1, theta, nh, wr, k);
        } else if (k > 0) {
            vec3 ev = e[i];
            float inv_diff = -(2.0 * dot(v[i], ev) + dot(ev, ev)) / (l0 * l1 * (l0 + l1));
            ed = phong_edge_recurrence(u0, u1, ev / l1 + v[i] * inv_diff, theta, nh, wr, k);
        }
        lateral += dot(n, nh) * ed.x;
        azimuth += ed.y;
    }
    return max(0.0, (-dot(n, wr) * azimuth - lateral) / float(k + 2));
}
