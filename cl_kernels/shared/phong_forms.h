// Phong-lobe moment of a polygonal light (Arvo 1995, sections 4.1, 5.3, 6.2):
//     I(n) = integral over the triangle of max(0, wr.w)^n max(0, N.w) dw.
// The one copy, compiled as OpenCL C (cl_kernels/polygon_phong.cl) and as
// GLSL 3.30 (glsl/polygon_phong.glsl) in the dialect of polygon_forms.h,
// which it follows.
//
// The triangle is clipped to N.w >= 0 and wr.w >= 0; then, with f = wr.w and
// each clipped edge i a great arc of angle Theta_i and outward conormal
// nu_i = unit(v_i x v_i+1) (the convention of polygon_forms.h), Stokes gives
//     (n + 2) I(n) = (N.wr) T - sum_i (N.nu_i) E_i,   E_i = int_edge f^n dt,
//     T = n tau^(n-1) = -sum_i D_i,   D_i = (wr.nu_i) int_edge (1 - f^n) / (1 - f^2) dt.
// Arvo writes D_i as the sum of his edge integrals E^j of the lower powers
// j = n-2, n-4, ...; for odd n it ends in int dt / (1 + f), the solid-angle
// term.  The geometric series in f cannot be cut after a bounded number of
// terms: it converges like c^j, c = sqrt(1 - (wr.nu_i)^2), and needs
// ~ln(1/eps) / (wr.nu_i)^2 terms when the edge's great circle passes near the
// lobe axis, the case that matters.  So:
//   n <= PHONG_RECURRENCE_MAX: Arvo's recurrence, upward in j (stable);
//   larger n: the summed integrands, which are entire functions of the edge
//   angle, by Gauss-Legendre over the lobe's support on the edge, and the
//   closed form of D's integrand outside it, where f^n < exp(PHONG_LOBE_CUT).
// Past 64 the recurrence's error, ~n eps of the lobe's size, costs more
// accuracy than its speed is worth (benchmarks/bench_phong_polygon.py times
// both).  See docs/phong_polygon.md for the derivation and the error bounds.

#include "polygon_forms.h"

// s int_a^b dx / (1 - c^2 cos^2 x): the azimuth around wr swept by the edge
// between edge angles a and b (measured from the foot of wr on the edge's
// great circle), as one atan2 of the difference: no cancellation of two
// nearly equal angles when s is small.
float phong_azimuth(float s, float a, float b)
{
    return polygon_atan2(s * sin(b - a), s * s * cos(a) * cos(b) + sin(a) * sin(b));
}

// tan(theta / 2) of an edge's angle theta from |v0 x v1| = |v0| |v1| sin
// (cross_len), |v0| |v1| (lengths) and v0.v1 (dot): sin / (1 + cos) where
// cos >= 0, (1 - cos) / sin where it is negative, so that neither cancels.
PHONG_REAL phong_half_angle_tan(PHONG_REAL cross_len, PHONG_REAL lengths, PHONG_REAL dot_v)
{
    return dot_v >= 0.0f ? cross_len / (lengths + dot_v) : (lengths - dot_v) / cross_len;
}

// The series of (E, D) for 1 <= n <= PHONG_RECURRENCE_MAX, Arvo's recurrence
// in the arc length t from the edge's start u0: with f = a cos t + b sin t,
// g = -df/dt, Q_j = f^(j-1) g,
//     E^j = ([Q_j]_0^theta + (j - 1) c^2 E^(j-2)) / j,
// from the edge's scalars: s = wr.nh, f0 = wr.u0, f1 = wr.u1, g0 = nw.u0,
// df = wr.du, dg = nw.du, c2 = nw.nw (nw = nh x wr, du = u1 - u0), theta,
// one_minus_a = 1 - wr.u0 and tau = tan(theta / 2).  Returns D, *e_out = E.
// The boundary term is carried as a difference, [Q_(j+2)] = f1^2 [Q_j] +
// (f1^2 - f0^2) Q_j(0) with f1^2 - f0^2 = (wr.du)(f0 + f1): Q_j(theta) - Q_j(0)
// computed as such loses all digits on a short edge, and a small polygon
// (edges O(h/d), result O((h/d)^2)) would be left with error eps (d/h)^2.
// Upward, each step multiplies the errors carried in E^(j-2) and [Q_j] by
// (j - 1) c^2 / j < 1 and f1^2 <= 1: the absolute error of E^j stays below
// ~(j/2) eps theta c^j (relative to E^j it grows where the edge keeps away
// from wr's foot, the minimal-solution case, which the cap n <= 64 bounds).
// In PHONG_REAL, float or (OpenCL) the packet type floatP, one shading point
// a lane: the packets (polygon_phong.cl) and the scalar path (lane 0) run
// this one body, so every packet width rounds alike.
PHONG_REAL phong_edge_series(PHONG_REAL s, PHONG_REAL f0, PHONG_REAL f1, PHONG_REAL g0, PHONG_REAL df,
                             PHONG_REAL dg, PHONG_REAL c2, PHONG_REAL theta, PHONG_REAL one_minus_a,
                             PHONG_REAL tau, int n, OUT(PHONG_REAL) e_out)
{
    PHONG_REAL step = df * (f0 + f1);       // f1^2 - f0^2
    bool odd = (n & 1) != 0;
    PHONG_REAL e = odd ? dg : theta;        // E^1 or E^0
    PHONG_REAL q0 = odd ? f0 * f0 * g0 : f0 * g0;                  // Q_j(0), first j
    PHONG_REAL dq = odd ? f1 * f1 * dg + step * g0 : f1 * dg + df * g0;  // [Q_j]
    PHONG_REAL sum = TO_PHONG_REAL(0.0f);   // E^(n-2) + E^(n-4) + ... down to E^odd
    for (int j = odd ? 3 : 2; j <= n; j += 2) {
        sum += e;
        e = (dq + TO_FLOAT(j - 1) * c2 * e) / TO_FLOAT(j);
        dq = f1 * f1 * dq + step * q0;
        q0 *= f0 * f0;
    }
    PHONG_REAL d = s * sum;
    if (odd) {
        // s int_0^theta dt / (1 + f) in closed form (tangent half-angle
        // substitution), written as one atan2; b = -g0.
        d += 2.0f * phong_atan2(s * one_minus_a * tau, s * s - g0 * (one_minus_a * tau - g0));
    }
    DEREF(e_out) = e;
    return d;
}

// (E, D) of the edge from u0 to u1 (unit; du = u1 - u0, angle theta, the
// cross_len, lengths and dot_v of phong_half_angle_tan, conormal nh) for
// 1 <= n <= PHONG_RECURRENCE_MAX: phong_edge_series of the edge's scalars.
// 1 - a = |u0 - wr|^2 / 2 exactly.
float2 phong_edge_recurrence(float3 u0, float3 u1, float3 du, float theta, float cross_len, float lengths,
                             float dot_v, float3 nh, float3 wr, int n)
{
    float3 nw = cross(nh, wr);
    float3 dw = u0 - wr;
    PHONG_REAL e;
    PHONG_REAL d = phong_edge_series(TO_PHONG_REAL(dot(wr, nh)), TO_PHONG_REAL(dot(wr, u0)),
                                     TO_PHONG_REAL(dot(wr, u1)), TO_PHONG_REAL(dot(nw, u0)),
                                     TO_PHONG_REAL(dot(wr, du)), TO_PHONG_REAL(dot(nw, du)),
                                     TO_PHONG_REAL(dot(nw, nw)), TO_PHONG_REAL(theta),
                                     TO_PHONG_REAL(0.5f * dot(dw, dw)),
                                     phong_half_angle_tan(TO_PHONG_REAL(cross_len), TO_PHONG_REAL(lengths),
                                                          TO_PHONG_REAL(dot_v)), n, ADDR(e));
    return FLOAT2(PHONG_LANE0(e), PHONG_LANE0(d));
}

// (E, D) for n > PHONG_RECURRENCE_MAX.  With x the edge angle from the foot of
// wr on the edge's great circle, f = c cos x and q = 1 - f^2 = s^2 + c^2 sin^2 x
// is a sum of squares, exact to rounding however close f is to 1: so
// f^n = exp(n/2 log1p(-q)) and D's integrand (1 - f^n) / q carry no n * 6e-8
// error from a rounded f near 1 raised to the n-th power, and both are entire
// in x.  The stopping rule: where f^n < 1e-8 (|x| > X), E's integrand is
// dropped (error below 1e-8 theta) and D's is 1 / q (error below 1e-8 pi),
// whose integral is phong_azimuth.  On [-X, X] both go by 16-point
// Gauss-Legendre.  On the Bernstein ellipse of half-height beta X they grow by
// at most cosh(Im x)^n <= exp(18.4 beta^2), so (Trefethen, ATAP thm 19.3) the
// error is below 64/15 exp(18.4 beta^2) rho^-32 / (rho^2 - 1), rho = beta +
// sqrt(1 + beta^2), of max|integrand| times the width: 1.0e-5 at beta = 0.75
// (up to 18x that for D, whose maximum on the ellipse can exceed the real one
// by n s^2 / 2 < 18.4); 5e-7 measured in float64.
float2 phong_edge_gauss(float3 u0, float3 u1, float theta, float3 nh, float3 wr, int n)
{
    float s = dot(wr, nh);
    float c = length(cross(wr, nh));
    if (!(c > 0.0f) || TO_FLOAT(n) * polygon_log(c) <= PHONG_LOBE_CUT) {
        // The whole edge is outside the lobe: D is the azimuth swept, from
        // the vertices' components across wr, p_j = wr x u_j (the foot
        // direction is meaningless as c -> 0; u0.u1 - f0 f1 would cancel).
        float3 p0 = cross(wr, u0);
        float3 p1 = cross(wr, u1);
        return FLOAT2(0.0f, polygon_atan2(dot(wr, cross(p0, p1)), dot(p0, p1)));
    }
    // Here c > 1e-8^(1/n) > 0.75: the foot is well defined.
    float3 foot = (wr - s * nh) / c;
    float3 side = cross(nh, foot);
    float x0 = polygon_atan2(dot(u0, side), dot(u0, foot));
    float x1 = x0 + theta;
    float big_x = polygon_acos(fmin(1.0f, exp(PHONG_LOBE_CUT / TO_FLOAT(n)) / c));
    float d = 0.0f;
    if (x0 < -big_x) {
        d += phong_azimuth(s, x0, fmin(x1, -big_x));
    }
    if (x1 > big_x) {
        d += phong_azimuth(s, fmax(x0, big_x), x1);
    }
    float lo = fmax(x0, -big_x);
    float hi = fmin(x1, big_x);
    float e = 0.0f;
    if (hi > lo) {
        // Unclipped, the width is theta itself: x1 - x0 loses digits on a short edge.
        float half_width = (lo == x0 && hi == x1) ? 0.5f * theta : 0.5f * (hi - lo);
        float mid = lo + half_width;
        float fn = 0.5f * TO_FLOAT(n);
        float sum_e = 0.0f;
        float sum_d = 0.0f;
        float c_mid;
        float s_mid = polygon_sincos(mid, ADDR(c_mid));
        for (int m = 0; m < PHONG_GAUSS_HALF; ++m) {
            // The nodes come in pairs mid -/+ off: sin and cos of |off| <= X <
            // acos(1e-8^(1/65)) = 0.72 by Taylor series (error < 3e-12).
            float off = half_width * PHONG_GAUSS_X[m];
            float d2 = off * off;
            float s_off = off * (1.0f - d2 / 6.0f * (1.0f - d2 / 20.0f * (1.0f - d2 / 42.0f *
                                (1.0f - d2 / 72.0f * (1.0f - d2 / 110.0f)))));
            float c_off = 1.0f - d2 / 2.0f * (1.0f - d2 / 12.0f * (1.0f - d2 / 30.0f *
                                (1.0f - d2 / 56.0f * (1.0f - d2 / 90.0f * (1.0f - d2 / 132.0f)))));
            for (int side_sign = -1; side_sign <= 1; side_sign += 2) {
                float sx = s_mid * c_off + TO_FLOAT(side_sign) * c_mid * s_off;
                float q = fmin(1.0f, s * s + c * c * (sx * sx));
                float l = fn * polygon_log1p(-q);   // log f^n
                float power = exp(l);
                // 1 - f^n: Taylor (error < 5e-8 relative) where f^n ~ 1, else direct.
                float rest = l > -0.25f ? -l * (1.0f + l * (0.5f + l * (1.0f / 6.0f + l * (1.0f / 24.0f +
                                          l * (1.0f / 120.0f + l * (1.0f / 720.0f))))))
                                        : 1.0f - power;
                sum_e += PHONG_GAUSS_W[m] * power;
                sum_d += PHONG_GAUSS_W[m] * (q > 0.0f ? rest / q : fn);
            }
        }
        e = half_width * sum_e;
        d += s * half_width * sum_d;
    }
    return FLOAT2(e, d);
}

// I(n) for the triangle with vertex a0 (relative to the shading point), edges
// e0, e1 and emitting normal n_light (counter-clockwise around it), seen from
// a point with unit normal n and lobe axis wr; one-sided like
// triangle_form_factor, and I(0) = pi * triangle_form_factor.
float triangle_phong_moment(float3 a0, float3 e0, float3 e1, float3 n_light, float3 n, float3 wr,
                            int exponent)
{
    if (dot(a0, n_light) >= 0.0f) {
        return 0.0f;
    }
    int k = max(exponent, 0);
    wr = normalize(wr);  // |wr| = 1 + 1e-7 would scale the lobe by 1 + 1e-7 n
    // Scale invariance, as in triangle_form_factor.
    float3 a1 = a0 + e0;
    float3 a2 = a1 + e1;
    float d_min = fmin(length(a0), fmin(length(a1), length(a2)));
    float h_max = fmax(length(e0), fmax(length(e1), length(e0 + e1)));
    float inv_scale = polygon_inverse_scale(d_min);  // exact (see triangle_form_factor)
    a0 *= inv_scale;
    e0 *= inv_scale;
    e1 *= inv_scale;
    float ratio = h_max * inv_scale;
    // A small triangle goes by Radon's rule only while it is also small next
    // to the lobe, whose width is ~1/sqrt(n): then its error is
    // O(((h/d) max(1, sqrt(n)))^6), below 1e-6.
    if (ratio < POLYGON_SMALL_RATIO && ratio * sqrt(TO_FLOAT(k)) < PHONG_SMALL_LOBE) {
        return triangle_radon(a0, e0, e1, n_light, n, wr, k);
    }
    Polygon poly = polygon_clip(polygon_triangle(a0, e0, e1), n);
    if (k > 0 && poly.n >= 3) {
        poly = polygon_clip(poly, wr);
    }
    if (poly.n < 3) {
        return 0.0f;
    }
    float azimuth = 0.0f;   // sum_i D_i = -T
    float lateral = 0.0f;   // sum_i (N.nu_i) E_i
    for (int i = 0; i < poly.n; ++i) {
        int j = (i + 1 == poly.n) ? 0 : i + 1;
        float3 cr = poly.c[i];
        float crn = length(cr);
        if (!(crn > 0.0f)) {
            continue;
        }
        float3 nh = cr / crn;
        float dot_v = dot(poly.v[i], poly.v[j]);
        float theta = polygon_atan2(crn, dot_v);
        float2 ed = FLOAT2(theta, 0.0f);
        float l0 = length(poly.v[i]);
        float l1 = length(poly.v[j]);
        float3 u0 = poly.v[i] / l0;
        float3 u1 = poly.v[j] / l1;
        if (k > PHONG_RECURRENCE_MAX) {
            ed = phong_edge_gauss(u0, u1, theta, nh, wr, k);
        } else if (k > 0) {
            // u1 - u0 from the exact edge vector: e / l1 + v0 (1 / l1 - 1 / l0).
            float3 e = poly.e[i];
            float inv_diff = -(2.0f * dot(poly.v[i], e) + dot(e, e)) / (l0 * l1 * (l0 + l1));
            ed = phong_edge_recurrence(u0, u1, e / l1 + poly.v[i] * inv_diff, theta, crn, l0 * l1, dot_v,
                                       nh, wr, k);
        }
        lateral += dot(n, nh) * ed.x;
        azimuth += ed.y;
    }
    return fmax(0.0f, (-dot(n, wr) * azimuth - lateral) / TO_FLOAT(k + 2));
}
