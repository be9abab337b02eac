// atan2(y, x) for y >= 0, in [0, pi], to 2 float32 ulps (1 ulp for small
// angles, where the edge sums of small lights cancel most), in plain
// arithmetic: compiled as GLSL (glsl/polygon.glsl: Mesa's (llvmpipe's) atan
// has a relative error of 2e-5, which the edge sum turns into errors of that
// order in the irradiance) and as OpenCL C on packets (polygon.cl: PoCL's
// vector atan2 is a library call whose lanes differ from its scalar atan2,
// so packet widths would not agree).  The includer defines ATAN_REAL (float,
// or floatP).  One division to t = min / max in [0, 1], then t + t z Q(z),
// z = t^2, Q of degree 7 fitted to atan's relative error (1.7e-8 in exact
// arithmetic).
ATAN_REAL polygon_atan2_upper(ATAN_REAL y, ATAN_REAL x)
{
    ATAN_REAL ax = x < 0.0f ? -x : x;
    ATAN_REAL hi = y > ax ? y : ax;
    ATAN_REAL t = hi > 0.0f ? (y < ax ? y : ax) / hi : 0.0f;
    ATAN_REAL z = t * t;
    ATAN_REAL q = 0.0029162755480745817f;
    q = q * z - 0.016351714555224307f;
    q = q * z + 0.04318806871935009f;
    q = q * z - 0.07550437567948282f;
    q = q * z + 0.10665294945701599f;
    q = q * z - 0.14210910286238282f;
    q = q * z + 0.19993759949728662f;
    q = q * z - 0.3333315243086469f;
    ATAN_REAL r = t + (t * z) * q;
    r = y > ax ? 1.5707963267948966f - r : r;
    return x < 0.0f ? 3.1415926535897932f - r : r;
}
