// BSDFs, evaluated with the receiver cosine included (f * cos).
// The material record's fields (material_kd, material_ks, ...) are declared
// in host/clrender/runtime/records.py, MATERIAL.

#include "common.h"
#include_if PACKET_TRAVERSAL "sampling.cl"

typedef struct {
    float3 kd;
    float3 ks;
    float exponent;
    float spec_weight;
    int phong;
} Bsdf;

Bsdf bsdf_of(const Scene* s, int material)
{
    Bsdf b;
    b.kd = material_kd(s, material);
    b.ks = material_ks(s, material);
    b.exponent = material_exponent(s, material);
    b.spec_weight = material_spec_weight(s, material);
    b.phong = material_phong(s, material);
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

#ifdef PACKET_TRAVERSAL
// The material of each lane of a packet, and the BSDF routines above on
// every lane (the direct integrator's; the polygonal estimators read kd and,
// for their per-lane lobes, the material index).  The Phong lobe's cos^n is
// power_cosine_h_packet (sampling.cl): plain arithmetic, the same at every
// packet width.
typedef struct {
    float3P kd;
    float3P ks;
    floatP exponent;
    floatP spec_weight;
    maskP phong;
    intP material;
} BsdfP;

// The Phong terms are loaded only when a material is Phong (HAS_PHONG): the
// polygonal estimators without PHONG_LOBE read kd alone.
BsdfP bsdf_of_packet(const Scene* s, intP shape)
{
    BsdfP b;
    if (lanes_uniform(shape)) {
        int m = s->shape_material[LANE_I(shape, 0)];
        b.material = (intP)(m);
        b.kd = f3p_splat(material_kd(s, m));
#ifdef HAS_PHONG
        Bsdf one = bsdf_of(s, m);
        b.ks = f3p_splat(one.ks);
        b.exponent = (floatP)(one.exponent);
        b.spec_weight = (floatP)(one.spec_weight);
        b.phong = mask_from_bool(one.phong);
#endif
        return b;
    }
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        int m = s->shape_material[LANE_I(shape, l)];
        LANE_I(b.material, l) = m;
        f3p_set_lane(&b.kd, l, material_kd(s, m));
#ifdef HAS_PHONG
        Bsdf one = bsdf_of(s, m);
        f3p_set_lane(&b.ks, l, one.ks);
        LANE_F(b.exponent, l) = one.exponent;
        LANE_F(b.spec_weight, l) = one.spec_weight;
        MASK_SET_LANE(b.phong, l, one.phong);
#endif
    }
    return b;
}

float3P reflect_about_packet(float3P wo, float3P n)
{
    return f3p_sub(f3p_scale(n, 2.0f * f3p_dot(n, wo)), wo);
}

floatP one_minus_dot_unit_packet(float3P a, float3P b)
{
    float3P d = f3p_sub(a, b);
    return 0.5f * f3p_dot(d, d);
}

// bsdf_eval_cos on every lane.
float3P bsdf_eval_cos_packet(const BsdfP* b, float3P n, float3P wo, float3P wi)
{
    floatP cos_i = f3p_dot(n, wi);
    floatP positive = cos_i > 0.0f ? cos_i : (floatP)(0.0f);
    float3P value = f3p_scale(b->kd, M_1_PI_F * positive);
#ifdef HAS_PHONG
    if (mask_any(b->phong)) {
        floatP h = one_minus_dot_unit_packet(reflect_about_packet(wo, n), wi);
        floatP lobe = (b->exponent + 2.0f) * INV_TWO_PI_F * power_cosine_h_packet(h, b->exponent) * positive;
        value = f3p_add(value, f3p_scale(b->ks, b->phong ? lobe : (floatP)(0.0f)));
    }
#endif
    return value;
}

#ifdef NEED_BSDF_SAMPLING
// Mixture pdf of bsdf_sample_packet: lobe with probability spec_weight, else cosine.
floatP bsdf_pdf_packet(const BsdfP* b, float3P n, float3P wo, float3P wi)
{
    floatP pdf = pdf_cosine_hemisphere_packet(f3p_dot(n, wi));
#ifdef HAS_PHONG
    if (mask_any(b->phong)) {
        floatP h = one_minus_dot_unit_packet(reflect_about_packet(wo, n), wi);
        floatP mixture = b->spec_weight * pdf_power_cosine_packet(h, b->exponent) + (1.0f - b->spec_weight) * pdf;
        pdf = b->phong ? mixture : pdf;
    }
#endif
    return pdf;
}

// Direction drawn from the mixture, u0 u1 the direction, u2 the lobe; the
// caller evaluates f cos and pdf (directions below the surface have f cos = 0).
float3P bsdf_sample_packet(const BsdfP* b, float3P n, float3P wo, floatP u0, floatP u1, floatP u2)
{
    float3P axis = n;
    float3P lv = sample_cosine_hemisphere_packet(u0, u1);
#ifdef HAS_PHONG
    maskP lobe = b->phong & (u2 < b->spec_weight);
    if (mask_any(lobe)) {
        axis = f3p_select(lobe, reflect_about_packet(wo, n), n);
        lv = f3p_select(lobe, sample_power_cosine_packet(u0, u1, b->exponent), lv);
    }
#endif
    return frame_to_world_packet(lv, axis);
}
#endif  // NEED_BSDF_SAMPLING
#endif  // PACKET_TRAVERSAL
