// type = "direct": direct illumination from every emitter (TinyRender
// assignments 3 and 4).  The host defines one strategy:
//   STRATEGY_AREA          emitterSamples light samples, sphere lights by surface area
//   STRATEGY_SOLID_ANGLE   emitterSamples light samples, sphere lights by their cone
//   STRATEGY_COSINE        bsdfSamples cosine-hemisphere directions
//   STRATEGY_BSDF          bsdfSamples BSDF directions
//   STRATEGY_MIS           both (cone / mesh area, BSDF), balance heuristic or MIS_POWER
// and, for light samples, HAS_SPHERE_EMITTERS / HAS_MESH_EMITTERS for the
// emitter kinds the scene has, whose routines emitters/dispatch.cl calls
// (sphere lights by their cone, or by surface area under SPHERE_LIGHTS_BY_AREA;
// mesh lights by triangle area).
//
// A work-item renders a packet of PACKET_WIDTH pixels (a tile, common.h)
// and every step of a sample is packet arithmetic with masks: the sampler,
// the light and BSDF samples with their pdfs (emitters/, bsdf.cl,
// sampling.cl), the rays they trace, the MIS weights and the sums.  Only
// the loads of records that differ between lanes (materials, emitters) are
// per lane.  PoCL's vector exp and log differ from its scalar ones in some
// lanes, so the Phong lobe uses exp_log.cl's: every width renders the same
// image (tests/test_packets.py).
//
// Sampler dimensions: 0 for the pixel jitter (camera.cl), DIM_EMITTER for the
// light samples, DIM_BSDF on for the BSDF samples, each kind of inner sample
// on consecutive sample indices (sampler_inner), so that mis with one count
// at 0 draws exactly the samples of the matching single-strategy estimator.

#include "camera.cl"
#include "sampling.cl"
#include "bsdf.cl"
#include "emitters/emitter.cl"
#include_if EMITTER_SAMPLING "emitters/dispatch.cl"

#define DIM_EMITTER 1u
#define DIM_BSDF 2u

#if defined(STRATEGY_AREA) || defined(STRATEGY_SOLID_ANGLE) || defined(STRATEGY_MIS)
#define DIRECT_EMITTER_SAMPLES
#endif
#if defined(STRATEGY_COSINE) || defined(STRATEGY_BSDF) || defined(STRATEGY_MIS)
#define DIRECT_BSDF_SAMPLES
#endif

// A sample of either strategy on every lane, before its ray is traced: the
// direction and its pdf, f cos, and what the ray must find.
typedef struct {
    float3P f;        // f cos along wi
    float3P wi;
    floatP pdf;       // solid-angle pdf of the strategy that drew it (light selection included); 0: no sample
    float3P point;    // shadow lanes: the light point the ray aims at
    float3P radiance; // shadow lanes: the Ke it receives when the point is visible
    intP emitter;     // the emitter the sample aims at (-1: any, for BSDF samples)
    maskP to_point;   // a shadow ray to point
    maskP first_hit;  // the closest hit along wi decides
} DirectProposalP;

maskP any_positive_packet(float3P v)
{
    return (v.x > 0.0f) | (v.y > 0.0f) | (v.z > 0.0f);
}

#ifdef DIRECT_EMITTER_SAMPLES
// One light sample on every lane: an emitter uniformly, then a direction to
// it by its kind's routine (emitters/), from one 2D point (u0 picks the
// emitter and, rescaled, the point with u1).
DirectProposalP direct_emitter_proposal(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo, maskP shaded,
                                        floatP u0, floatP u1)
{
    DirectProposalP dp;
    dp.emitter = light_select_packet(s, &u0);
    DirectionSampleP ds = emitter_sample_direction_packet(s, dp.emitter, sh->p, u0, u1);
    maskP valid = shaded & (ds.pdf > 0.0f);
    float3P zero = f3p_splat((float3)(0.0f));
    dp.wi = f3p_select(valid, ds.wi, f3p_splat((float3)(0.0f, 0.0f, 1.0f)));
    dp.pdf = valid ? ds.pdf * light_pmf(s) : (floatP)(0.0f);
    dp.f = f3p_select(valid, bsdf_eval_cos_packet(b, sh->n, wo, dp.wi), zero);
    dp.point = f3p_select(valid, ds.p, zero);
    dp.radiance = emitter_radiance_packet(s, dp.emitter);
    maskP traced = valid & any_positive_packet(dp.f);
    maskP at_infinity = ds.dist > FLT_MAX;
    dp.first_hit = traced & at_infinity;
    dp.to_point = traced & ~at_infinity;
    return dp;
}
#endif

#ifdef STRATEGY_MIS
// The light-sampling pdf of direction wi that reaches `light`, a point of
// emitter e (>= 0 on the lanes that count).
floatP direct_emitter_pdf(const Scene* s, const SurfaceP* sh, float3P wi, const SurfaceP* light, intP e)
{
    DirectionSampleP ds;
    ds.p = light->p;
    ds.n = light->ng;
    ds.wi = wi;
    float3P d = f3p_sub(light->p, sh->p);
    ds.dist = sqrt(f3p_dot(d, d));
    ds.pdf = (floatP)(0.0f);
    return light_pmf(s) * emitter_pdf_direction_packet(s, e >= 0 ? e : (intP)(0), sh->p, &ds);
}

// MIS weight of a sample of technique a = n_a p_a against b = n_b p_b.
floatP mis_weight(floatP a, floatP b)
{
#ifdef MIS_POWER
    floatP r = b / a;
    return 1.0f / (1.0f + r * r);
#else
    return a / (a + b);
#endif
}
#endif

// A sample's share of the estimate: v over n_self times its pdf, weighted
// against the other strategy (n_other samples, pdf_other) when both draw.
float3P weighted_sample(float3P v, float n_self, floatP pdf, float n_other, floatP pdf_other)
{
    floatP a = n_self * pdf;
#ifdef STRATEGY_MIS
    return f3p_scale(v, mis_weight(a, n_other * pdf_other) / a);
#else
    return f3p_scale(v, 1.0f / a);
#endif
}

#ifdef DIRECT_BSDF_SAMPLES
// One direction from the BSDF (or the cosine hemisphere) on every lane,
// from (u0, u1) the direction and u2 the lobe.
DirectProposalP direct_bsdf_proposal(const SurfaceP* sh, const BsdfP* b, float3P wo, maskP shaded,
                                     floatP u0, floatP u1, floatP u2)
{
    DirectProposalP dp;
#ifdef STRATEGY_COSINE
    dp.wi = frame_to_world_packet(sample_cosine_hemisphere_packet(u0, u1), sh->n);
    floatP pdf = pdf_cosine_hemisphere_packet(f3p_dot(sh->n, dp.wi));
#else
    dp.wi = bsdf_sample_packet(b, sh->n, wo, u0, u1, u2);
    floatP pdf = bsdf_pdf_packet(b, sh->n, wo, dp.wi);
#endif
    dp.pdf = shaded ? pdf : (floatP)(0.0f);
    dp.f = bsdf_eval_cos_packet(b, sh->n, wo, dp.wi);
    dp.point = dp.radiance = f3p_splat((float3)(0.0f));
    dp.emitter = (intP)(-1);
    dp.first_hit = (dp.pdf > 0.0f) & any_positive_packet(dp.f);
    dp.to_point = MASK_NONE;
    return dp;
}
#endif

// The proposals of one sample index on every lane, from the shading points
// sh, traced as packets: *value the Ke f cos of the emitter each lane's ray
// reaches (0 if none), *hit_emitter the emitter a first-hit ray found (-1 if
// none), *light the point it hit there (for the MIS pdf).
void trace_proposals(const Scene* s, const SurfaceP* sh, const DirectProposalP* dp, float3P* value,
                     intP* hit_emitter, SurfaceP* light)
{
    float3P origin = offset_origin_packet(sh, dp->wi);
    *value = f3p_splat((float3)(0.0f));
    *hit_emitter = (intP)(-1);
#ifdef NEED_OCCLUSION
    if (mask_any(dp->to_point)) {
        float3P d = f3p_sub(dp->point, origin);
        floatP length_d = sqrt(f3p_dot(d, d));
        float3P dir = f3p_select(dp->to_point, f3p_scale(d, 1.0f / length_d), dp->wi);
        floatP dist = dp->to_point ? length_d * (1.0f - 1e-4f) : (floatP)(INFINITY);
        RayP shadow = make_ray_packet(origin, dir, (floatP)(0.0f), dist);
        maskP visible = dp->to_point & ~packet_occluded(s, &shadow, dp->to_point, (intP)(-1));
        *value = f3p_select(visible, f3p_mul(dp->radiance, dp->f), *value);
    }
#endif
    if (mask_any(dp->first_hit)) {
        RayP ray = make_ray_packet(origin, dp->wi, (floatP)(0.0f), (floatP)(INFINITY));
        HitP hit;
        packet_closest(s, &ray, dp->first_hit, &hit);
        *light = surface_at_packet(s, &ray, &hit);
        intP e = shape_emitter_packet(s, light->shape);
        // A light sample counts only when it reaches the emitter it aimed at.
        maskP counts = dp->first_hit & (hit.tri >= 0) & (e >= 0) & ((dp->emitter < 0) | (e == dp->emitter));
        *hit_emitter = counts ? e : (intP)(-1);
        // Emitters are one-sided, about the interpolated normal.  Rays find
        // every kind as its shape's mesh (a sphere light's mesh lies inside
        // TinyRender's sphere), so one evaluation serves all kinds.
        maskP facing = f3p_dot(dp->wi, light->n) < 0.0f;
        float3P ke = emitter_radiance_packet(s, counts ? e : (intP)(0));
        *value = f3p_select(counts & facing, f3p_mul(ke, dp->f), *value);
    }
}

// The lanes' estimates of direct illumination at the shading points `sh`.
float3P direct_radiance_packet(const Scene* s, const SurfaceP* sh, float3P wo, maskP shaded, const Sampler* camera,
                               int emitter_samples, int bsdf_samples)
{
    BsdfP b = bsdf_of_packet(s, sh->shape);
    float3P total = f3p_splat((float3)(0.0f));
    float3P value;
    intP hit_emitter;
    SurfaceP light;
#ifdef DIRECT_EMITTER_SAMPLES
    for (int i = 0; i < emitter_samples; ++i) {
        Sampler sampler = sampler_inner(camera, emitter_samples, i, DIM_EMITTER);
        floatP u0, u1;
        sampler_next_pair(&sampler, &u0, &u1);
        DirectProposalP dp = direct_emitter_proposal(s, sh, &b, wo, shaded, u0, u1);
        trace_proposals(s, sh, &dp, &value, &hit_emitter, &light);
        maskP counted = (dp.pdf > 0.0f) & any_positive_packet(value);
        if (mask_none(counted)) {
            continue;
        }
        floatP p_b = (floatP)(0.0f);
#ifdef STRATEGY_MIS
        if (bsdf_samples > 0) {
            p_b = bsdf_pdf_packet(&b, sh->n, wo, dp.wi);
        }
#endif
        float3P v = weighted_sample(value, (float)emitter_samples, dp.pdf, (float)bsdf_samples, p_b);
        total = f3p_add(total, f3p_select(counted, v, f3p_splat((float3)(0.0f))));
    }
#endif
#ifdef DIRECT_BSDF_SAMPLES
    // The light samples' loop with the other proposal and the other technique's pdf.
    for (int i = 0; i < bsdf_samples; ++i) {
        Sampler sampler = sampler_inner(camera, bsdf_samples, i, DIM_BSDF);
        floatP u0, u1, u2, unused;
        sampler_next_pair(&sampler, &u0, &u1);      // direction
        sampler_next_pair(&sampler, &u2, &unused);  // lobe
        DirectProposalP dp = direct_bsdf_proposal(sh, &b, wo, shaded, u0, u1, u2);
        trace_proposals(s, sh, &dp, &value, &hit_emitter, &light);
        maskP counted = (dp.pdf > 0.0f) & any_positive_packet(value);
        if (mask_none(counted)) {
            continue;
        }
        floatP p_e = (floatP)(0.0f);
#ifdef STRATEGY_MIS
        p_e = direct_emitter_pdf(s, sh, dp.wi, &light, hit_emitter);
#endif
        float3P v = weighted_sample(value, (float)bsdf_samples, dp.pdf, (float)emitter_samples, p_e);
        total = f3p_add(total, f3p_select(counted, v, f3p_splat((float3)(0.0f))));
    }
#endif
    return total;
}

// Passes first_pass .. first_pass + passes - 1, summed per pixel in float64
// (render_polygonal's loop).
__kernel void render_direct(SCENE_PARAMS, CAMERA_PARAMS, uint seed, uint first_pass, uint passes,
                            __global const uint2* tiles, int emitter_samples, int bsdf_samples, __global double4* sums)
{
    Scene s = make_scene(SCENE_ARGS);
    Camera cam = make_camera(CAMERA_ARGS);
    FilmSums film;
    PixelPacket px;
    TileRun run = listed_tile(&cam, tiles, first_pass);
    for (uint k = 0; k < passes; ++k) {
        Sampler sampler;
        px = pixel_packet_hits(&s, &cam, run.tile, seed, run.first_pass + k, &sampler);
        float3P radiance = emitted_radiance(&s, &px);
        maskP shaded = (px.hit.tri >= 0) & (px.emitter < 0);
        if (mask_any(shaded) && s.num_emitters > 0) {
            float3P direct = direct_radiance_packet(&s, &px.sh, f3p_scale(px.ray.dir, (floatP)(-1.0f)), shaded,
                                                    &sampler, emitter_samples, bsdf_samples);
            radiance = f3p_select(shaded, direct, radiance);
        }
        film_sums_add(&film, radiance, k);
    }
    write_film_sums(&px, &film, sums);
}
