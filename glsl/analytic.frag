#version 330 core
// Unshadowed analytic shading alpha * G of one fragment: the Lambert/Arvo
// irradiance of every emitter triangle, read from a float texture (no cap
// on the triangle count), as polygonal_analytic in cl_kernels/polygonal_lights.cl.
// GLOSSY (defined by the host only when some material is Phong and the scene
// asks for bonus = true) adds the analytic Phong lobe.

#include "polygon.glsl"
#include_if GLOSSY "polygon_phong.glsl"

// Five texels per emitter triangle: (v0), (v1 - v0), (v2 - v1), (unit
// emitting normal), (radiance Ke); texel i at (i % tri_tex_width, i / tri_tex_width).
uniform sampler2D emitter_tris;
uniform int tri_count;
uniform int tri_tex_width;
uniform float alpha;
#ifdef GLOSSY
uniform vec3 eye;
#endif

in vec3 v_position;
in vec3 v_normal;
flat in vec3 v_kd;
flat in vec4 v_ks;
flat in float v_shape;

layout(location = 0) out vec4 frag_color;

vec3 tri_texel(int i)
{
    return texelFetch(emitter_tris, ivec2(i % tri_tex_width, i / tri_tex_width), 0).xyz;
}

void main()
{
#ifdef DEBUG_POSITION
    frag_color = vec4(v_position, v_shape);
#else
    vec3 p = v_position;
    vec3 n = normalize(v_normal);
#ifdef GLOSSY
    vec3 wo = normalize(eye - p);
    vec3 wr = 2.0 * dot(n, wo) * n - wo;
    int exponent = int(v_ks.w);
    bool phong = dot(v_ks.xyz, vec3(1.0)) > 0.0;
#endif
    vec3 total = vec3(0.0);
    for (int t = 0; t < tri_count; ++t) {
        vec3 a0 = tri_texel(5 * t) - p;
        vec3 e0 = tri_texel(5 * t + 1);
        vec3 e1 = tri_texel(5 * t + 2);
        vec3 n_light = tri_texel(5 * t + 3);
        vec3 radiance = tri_texel(5 * t + 4);
        // Uniform emission: E = pi Ke, so L = Kd / pi * E * F = Kd Ke F.
        vec3 value = v_kd * triangle_form_factor(a0, e0, e1, n_light, n);
#ifdef GLOSSY
        if (phong) {
            float moment = triangle_phong_moment(a0, e0, e1, n_light, n, wr, exponent);
            value += v_ks.xyz * ((v_ks.w + 2.0) * (0.5 * POLYGON_INV_PI) * moment);
        }
#endif
        total += radiance * value;
    }
    frag_color = vec4(alpha * total, 1.0);
#endif
}
