#version 330 core
// Unshadowed analytic shading alpha * G of one fragment: the Lambert/Arvo
// irradiance of every emitter, as polygonal_analytic in
// cl_kernels/polygonal_lights.cl (emitter by emitter, triangle by triangle).
// Emitter data come from a uniform block, or from a float texture when they
// do not fit one (DATA_IN_TEXTURE): no cap on the triangle count.
//
// Planar emitters, as emitter_form_factor in cl_kernels/polygon.cl: the
// edges two triangles of one emitter share cancel in Lambert's edge sum, so
// when the whole emitter is above the horizon of the shading point (no
// clipping) and not so small that its sum cancels in float32, the sum runs
// over its boundary edges only (10 for the 8-triangle star instead of 24;
// and no sliver between two rounded copies of a shared edge, a large error
// under a light much larger than its height).  Otherwise, or with
// NO_BOUNDARY_EDGES, the triangles are clipped and summed one by one.
//
// PHONG_LOBE (defined by the host only when a material is Phong and the
// scene asks for bonus = true; the offline kernels' PHONG_LOBE) adds the
// analytic Phong lobe, triangle by triangle; with GLOSSY_LTC
// (glossyAnalytic = "ltc") instead its linearly transformed cosine proxy
// (ltc.glsl), at the cost of one more Lambert evaluation, with the
// boundary-edge shortcut in the transformed space.  GLOSSY_LTC implies
// PHONG_LOBE (runtime/features.py), as in cl_kernels/polygonal_lights.cl.

#include "polygon.glsl"
#include_if PHONG_LOBE && !GLOSSY_LTC "polygon_phong.glsl"
#include_if GLOSSY_LTC "ltc.glsl"

// Scene data, vec4 records (host/clrender/realtime/raster.py, pack_emitters):
//   emitter e at 4 e:  (Ke, planar), (plane normal, bounding radius),
//                      (bounding center, 0), (first triangle record,
//                      triangle count, first edge record, edge count)
//   triangle record:   (v0), (v1 - v0), (v2 - v1), (unit emitting normal)
//   boundary edge:     (start), (exact edge vector)
//   GLOSSY_LTC, from LTC_BASE: LTC_SIZE texels (a, b, c, A) per exponent of
//                      LTC_EXPONENTS (cl_kernels/ltc.cl)
#ifdef DATA_IN_TEXTURE
uniform sampler2D scene_data;
uniform int data_width;
vec4 fetch(int i)
{
    return texelFetch(scene_data, ivec2(i % data_width, i / data_width), 0);
}
#else
layout(std140) uniform SceneData {
    vec4 scene_data[DATA_SIZE];
};
vec4 fetch(int i)
{
    return scene_data[i];
}
#endif

uniform float alpha;
#ifdef PHONG_LOBE
uniform vec3 eye;
#endif

in vec3 v_position;
in vec3 v_normal;
flat in vec3 v_kd;
flat in vec4 v_ks;
flat in float v_shape;

layout(location = 0) out vec4 frag_color;

float triangles_form_factor(int first, int count, vec3 p, vec3 n)
{
    float sum = 0.0;
    for (int k = 0; k < count; ++k) {
        int r = first + 4 * k;
        sum += triangle_form_factor(fetch(r).xyz - p, fetch(r + 1).xyz, fetch(r + 2).xyz, fetch(r + 3).xyz, n);
    }
    return sum;
}

float emitter_form_factor(int e, vec3 p, vec3 n)
{
    vec4 r0 = fetch(4 * e);
    vec4 r1 = fetch(4 * e + 1);
    vec4 r2 = fetch(4 * e + 2);
    ivec4 index = ivec4(fetch(4 * e + 3));
#ifndef NO_BOUNDARY_EDGES
    if (r0.w > 0.5) {
        vec3 to_center = r2.xyz - p;
        float radius = r1.w;
        float dist = length(to_center);
        // Not small: its edge sum keeps its digits (triangle_form_factor,
        // cl_kernels/shared/polygon_forms.h, switches to Radon's 7-point
        // rule below edge / distance = POLYGON_SMALL_RATIO).
        if (2.0 * radius >= POLYGON_SMALL_RATIO * (dist + radius)) {
            vec3 start = fetch(index.z).xyz - p;
            if (dot(start, r1.xyz) >= 0.0) {
                return 0.0;                      // behind the emitting face
            }
            float inv_scale = polygon_inverse_scale(length(start));
            float sum = 0.0;
            float lowest = 1.0;
            for (int k = 0; k < index.w; ++k) {
                vec3 a = (fetch(index.z + 2 * k).xyz - p) * inv_scale;
                vec3 edge = fetch(index.z + 2 * k + 1).xyz * inv_scale;
                lowest = min(lowest, dot(a, n));
                sum += polygon_edge_term(a, edge, a + edge, n);
            }
            if (lowest >= 0.0) {
                return max(0.0, -sum * (0.5 * POLYGON_INV_PI));
            }
        }
    }
#endif
    return triangles_form_factor(index.x, index.y, p, n);
}

#ifdef GLOSSY_LTC
const float ltc_exponents[LTC_ROWS] = LTC_EXPONENTS;

// The LTC row of this fragment's exponent, interpolated at its view angle.
Ltc fragment_ltc(vec3 n, vec3 wo, float exponent)
{
    int row = 0;
    for (int k = 1; k < LTC_ROWS; ++k) {
        row = ltc_exponents[k] == exponent ? k : row;
    }
    int i;
    float f = ltc_view_position(n, wo, i);
    int texel = LTC_BASE + row * LTC_SIZE + i;
    return ltc_make(fetch(texel), fetch(texel + 1), f, n, wo);
}

// The proxy's closed form A F(T P) over emitter e: emitter_form_factor in
// the transformed space, where the horizon is still z' = N . v and the face
// test dot(start, normal) keeps its sign (det T > 0).  The small-light test
// takes the emitter's radius times the transform's least stretch.
float ltc_emitter_integral(int e, vec3 p, Ltc m, float stretch)
{
    vec4 r0 = fetch(4 * e);
    vec4 r1 = fetch(4 * e + 1);
    vec4 r2 = fetch(4 * e + 2);
    ivec4 index = ivec4(fetch(4 * e + 3));
#ifndef NO_BOUNDARY_EDGES
    if (r0.w > 0.5) {
        float radius = stretch * r1.w;
        float dist = length(ltc_transform(m, r2.xyz - p));
        if (2.0 * radius >= POLYGON_SMALL_RATIO * (dist + radius)) {
            vec3 start = fetch(index.z).xyz - p;
            if (dot(start, r1.xyz) >= 0.0) {
                return 0.0;                      // behind the emitting face
            }
            float inv_scale = polygon_inverse_scale(length(ltc_transform(m, start)));
            float sum = 0.0;
            float lowest = 1.0;
            for (int k = 0; k < index.w; ++k) {
                vec3 a = ltc_transform(m, fetch(index.z + 2 * k).xyz - p) * inv_scale;
                vec3 edge = ltc_transform(m, fetch(index.z + 2 * k + 1).xyz) * inv_scale;
                lowest = min(lowest, a.z);
                sum += polygon_edge_term(a, edge, a + edge, vec3(0.0, 0.0, 1.0));
            }
            if (lowest >= 0.0) {
                return m.amplitude * max(0.0, -sum * (0.5 * POLYGON_INV_PI));
            }
        }
    }
#endif
    float sum = 0.0;
    for (int k = 0; k < index.y; ++k) {
        int r = index.x + 4 * k;
        sum += ltc_triangle_integral(m, fetch(r).xyz - p, fetch(r + 1).xyz, fetch(r + 2).xyz, fetch(r + 3).xyz);
    }
    return sum;
}
#endif

void main()
{
#ifdef DEBUG_POSITION
    frag_color = vec4(v_position, v_shape);
#else
    vec3 p = v_position;
    vec3 n = normalize(v_normal);
#if defined(PHONG_LOBE) && !defined(GLOSSY_LTC)
    vec3 wo = normalize(eye - p);
    vec3 wr = 2.0 * dot(n, wo) * n - wo;
    int exponent = int(v_ks.w);
    bool phong = dot(v_ks.xyz, vec3(1.0)) > 0.0;
#elif defined(GLOSSY_LTC)
    bool phong = dot(v_ks.xyz, vec3(1.0)) > 0.0;
    Ltc m = fragment_ltc(n, normalize(eye - p), v_ks.w);
    float stretch = ltc_min_stretch(m);
#endif
    vec3 total = vec3(0.0);
    for (int e = 0; e < NUM_EMITTERS; ++e) {
        // Uniform emission: E = pi Ke, so L = Kd / pi * E * F = Kd Ke F.
        vec3 value = v_kd * emitter_form_factor(e, p, n);
#if defined(PHONG_LOBE) && !defined(GLOSSY_LTC)
        if (phong) {
            ivec4 index = ivec4(fetch(4 * e + 3));
            float moment = 0.0;
            for (int k = 0; k < index.y; ++k) {
                int r = index.x + 4 * k;
                moment += triangle_phong_moment(fetch(r).xyz - p, fetch(r + 1).xyz, fetch(r + 2).xyz,
                                                fetch(r + 3).xyz, n, wr, exponent);
            }
            value += v_ks.xyz * ((v_ks.w + 2.0) * (0.5 * POLYGON_INV_PI) * moment);
        }
#elif defined(GLOSSY_LTC)
        if (phong) {
            value += v_ks.xyz * ltc_emitter_integral(e, p, m, stretch);
        }
#endif
        total += fetch(4 * e).xyz * value;
    }
    frag_color = vec4(alpha * total, 1.0);   // alpha 1: a surface (raster.py, SURFACE_ALPHA)
#endif
}
