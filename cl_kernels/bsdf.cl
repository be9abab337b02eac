// BSDFs, evaluated with the receiver cosine included (f * cos).
// Material layout (host/clrender/runtime/device_scene.py), three float4:
//   [0] = (scale * Kd, kind: 0 diffuse, 1 Phong)
//   [1] = (scale * Ks, Phong exponent n)
//   [2] = (Ke, specular sampling weight Ls / (Ld + Ls))
// where scale = 0.99 / max_channel(Kd + Ks) when that exceeds 1 (TinyRender).

#include "common.h"
#include_if NEED_BSDF_SAMPLING "sampling.cl"

typedef struct {
    float3 kd;
    float3 ks;
    float exponent;
    float spec_weight;
    int phong;
} Bsdf;

Bsdf bsdf_of(const Scene* s, int material)
{
    float4 m0 = s->materials[3 * material];
    float4 m1 = s->materials[3 * material + 1];
    float4 m2 = s->materials[3 * material + 2];
    Bsdf b;
    b.kd = m0.xyz;
    b.ks = m1.xyz;
    b.exponent = m1.w;
    b.spec_weight = m2.w;
    b.phong = m0.w > 0.5f;
    return b;
}

float3 bsdf_diffuse_eval_cos(const Bsdf* b, float3 n, float3 wi)
{
    return b->kd * (M_1_PI_F * fmax(0.0f, dot(n, wi)));
}

#ifdef HAS_PHONG
float3 reflect_about(float3 wo, float3 n)
{
    return 2.0f * dot(n, wo) * n - wo;
}

// 1 - dot(a, b) of unit vectors as |a - b|^2 / 2: accurate near 0, where
// 1 - dot(a, b) keeps only the digits above float32 epsilon (a lobe of
// exponent 10^4 is ~0.01 rad wide: 1 - cos ~ 1e-4).
float one_minus_dot_unit(float3 a, float3 b)
{
    float3 d = a - b;
    return 0.5f * dot(d, d);
}

// cos^n from h = 1 - cos: exp(n log1p(-h)), where pow(cos, n) would amplify
// the rounding of cos n times.  0 at and beyond 90 degrees.
float power_cosine_h(float h, float exponent)
{
    return h < 1.0f ? exp(exponent * log1p(-h)) : 0.0f;
}

// The glossy term alone: Ks (n + 2) / (2 pi) max(0, wr . wi)^n cos_i.
float3 bsdf_phong_lobe_eval_cos(const Bsdf* b, float3 n, float3 wo, float3 wi)
{
    float cos_i = dot(n, wi);
    if (cos_i <= 0.0f) {
        return (float3)(0.0f);
    }
    float h = one_minus_dot_unit(reflect_about(wo, n), wi);
    return b->ks * ((b->exponent + 2.0f) * INV_TWO_PI_F * power_cosine_h(h, b->exponent) * cos_i);
}
#endif

float3 bsdf_eval_cos(const Bsdf* b, float3 n, float3 wo, float3 wi)
{
    float3 value = bsdf_diffuse_eval_cos(b, n, wi);
#ifdef HAS_PHONG
    if (b->phong) {
        value += bsdf_phong_lobe_eval_cos(b, n, wo, wi);
    }
#endif
    return value;
}

#ifdef NEED_BSDF_SAMPLING
// Mixture pdf of bsdf_sample: lobe with probability spec_weight, else cosine.
float bsdf_pdf(const Bsdf* b, float3 n, float3 wo, float3 wi)
{
    float pdf = pdf_cosine_hemisphere(dot(n, wi));
#ifdef HAS_PHONG
    if (b->phong) {
        float h = one_minus_dot_unit(reflect_about(wo, n), wi);
        float lobe = (b->exponent + 1.0f) * INV_TWO_PI_F * power_cosine_h(h, b->exponent);
        pdf = b->spec_weight * lobe + (1.0f - b->spec_weight) * pdf;
    }
#endif
    return pdf;
}

// Direction drawn from the mixture; the caller evaluates f cos and pdf
// (directions below the surface have f cos = 0).
float3 bsdf_sample(const Bsdf* b, float3 n, float3 wo, float3 u)
{
    float3 axis = n;
    float3 lv;
#ifdef HAS_PHONG
    if (b->phong && u.z < b->spec_weight) {
        axis = reflect_about(wo, n);
        lv = sample_power_cosine(u.xy, b->exponent);
    } else
#endif
    {
        lv = sample_cosine_hemisphere(u.xy);
    }
    float3 t, bt;
    make_frame(axis, &t, &bt);
    return normalize(lv.x * t + lv.y * bt + lv.z * axis);
}
#endif  // NEED_BSDF_SAMPLING
