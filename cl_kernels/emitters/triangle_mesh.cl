// Emitters.  Layout (host/clrender/runtime/device_scene.py):
//   emitters[3e]     = (Ke, as_float(first emitter triangle))
//   emitters[3e + 1] = (TinyRender sphere center, radius)
//   emitters[3e + 2] = (as_float(triangle count), area, as_float(shape), as_float(is sphere))
//   emitter_tris[4t .. 4t+3] = (v0, as_float(emitter)), (v1 - v0), (v2 - v1), (unit normal, area)
// Triangle windings are counter-clockwise around the emitting normal.

float3 emitter_radiance(const Scene* s, int e)
{
    return s->emitters[3 * e].xyz;
}

int emitter_first_tri(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e].w);
}

int emitter_tri_count(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e + 2].x);
}

float emitter_area(const Scene* s, int e)
{
    return s->emitters[3 * e + 2].y;
}

int emitter_shape(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e + 2].z);
}

#ifdef PACKET_TRAVERSAL
// Ke of the emitter each lane sees, 0 elsewhere.
float3P emitted_radiance(const Scene* s, const PixelPacket* px)
{
    float3P emitted = f3p_splat((float3)(0.0f));
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        if (LANE_I(px->emitter, l) >= 0) {
            f3p_set_lane(&emitted, l, emitter_radiance(s, LANE_I(px->emitter, l)));
        }
    }
    return emitted;
}

#endif

#ifdef NEED_LIGHT_SAMPLES
typedef struct {
    float3 p;
    float3 n;
    float pdf_area;
} AreaSample;

// Triangle by area, then a uniform point on it: pdf 1 / emitter area.  u.x
// picks the triangle and, rescaled, the point with u.y, so that stratified
// u are stratified over the whole emitter.
AreaSample emitter_sample_area(const Scene* s, int e, float2 u)
{
    int first = emitter_first_tri(s, e);
    float u_tri = u.x;
    int t = first + sample_discrete_cdf(s->emitter_tri_cdf + first, emitter_tri_count(s, e), &u_tri);
    float2 b = sample_triangle_barycentrics((float2)(u_tri, u.y));
    float3 v0 = s->emitter_tris[4 * t].xyz;
    float3 e0 = s->emitter_tris[4 * t + 1].xyz;
    float3 e1 = s->emitter_tris[4 * t + 2].xyz;
    AreaSample as;
    as.p = v0 + (b.x + b.y) * e0 + b.y * e1;
    as.n = s->emitter_tris[4 * t + 3].xyz;
    as.pdf_area = 1.0f / emitter_area(s, e);
    return as;
}

#ifdef PACKET_TRAVERSAL
// emitter_sample_area on every lane of a packet, emitter e per lane: the
// same arithmetic as the scalar routines (sample_discrete_cdf,
// remap_to_unit, sample_triangle_barycentrics) in packet form; only the
// loads of each lane's emitter and triangle are per lane.  pdf 1 / area.
typedef struct {
    float3P p;
    float3P n;
    floatP pdf_area;
} AreaSampleP;

floatP remap_to_unit_packet(floatP u, floatP lo, floatP hi)
{
    floatP r = (u - lo) / (hi - lo);
    r = r < 0.0f ? (floatP)(0.0f) : (r > 0.99999994f ? (floatP)(0.99999994f) : r);
    return hi > lo ? r : (floatP)(0.0f);
}

AreaSampleP emitter_sample_area_packet(const Scene* s, intP e, floatP u0, floatP u1)
{
    intP first, count;
    floatP area;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        LANE_I(first, l) = emitter_first_tri(s, LANE_I(e, l));
        LANE_I(count, l) = emitter_tri_count(s, LANE_I(e, l));
        LANE_F(area, l) = emitter_area(s, LANE_I(e, l));
    }
    // The triangle by the cdf (sample_discrete_cdf), all lanes' bisections at once.
    intP lo = (intP)(0), hi = count - 1;
    while (any_lane(lo < hi)) {
        intP mid = (lo + hi) / 2;
        floatP at_mid;
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            LANE_F(at_mid, l) = s->emitter_tri_cdf[LANE_I(first, l) + LANE_I(mid, l)];
        }
        intP searching = lo < hi;
        intP below = u0 < at_mid;
        hi = searching & below ? mid : hi;
        lo = searching & ~below ? mid + 1 : lo;
    }
    floatP cdf_lo, cdf_hi;
    AreaSampleP as;
    float3P v0, e0, e1;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        int k = LANE_I(lo, l);
        __global const float* cdf = s->emitter_tri_cdf + LANE_I(first, l);
        LANE_F(cdf_lo, l) = k > 0 ? cdf[k - 1] : 0.0f;
        LANE_F(cdf_hi, l) = cdf[k];
        int t = LANE_I(first, l) + k;
        f3p_set_lane(&v0, l, s->emitter_tris[4 * t].xyz);
        f3p_set_lane(&e0, l, s->emitter_tris[4 * t + 1].xyz);
        f3p_set_lane(&e1, l, s->emitter_tris[4 * t + 2].xyz);
        f3p_set_lane(&as.n, l, s->emitter_tris[4 * t + 3].xyz);
    }
    floatP u_tri = remap_to_unit_packet(u0, cdf_lo, cdf_hi);
    // sample_triangle_barycentrics
    floatP su = sqrt(u_tri);
    floatP b1 = su * (1.0f - u1), b2 = su * u1;
    as.p = f3p_add(f3p_add(v0, f3p_scale(e0, b1 + b2)), f3p_scale(e1, b2));
    as.pdf_area = 1.0f / area;
    return as;
}
#endif
#endif
