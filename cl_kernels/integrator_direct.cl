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
// A work-item renders a packet of PACKET_WIDTH pixels (a tile, common.h):
// the sampler, the camera rays and every ray a sample traces (shadow rays,
// BSDF rays) are packets; each lane draws its samples, evaluates the BSDF and
// weighs the strategies with the scalar routines below.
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

// A sample of either strategy before its ray is traced: the direction and
// its pdf, f cos, and what the ray must find.
typedef struct {
    float3 f;       // f cos along wi (0: nothing to trace)
    float3 wi;
    float pdf;      // solid-angle pdf of the strategy that drew it (light selection included)
    float3 point;   // TRACE_TO_POINT: the light point a shadow ray aims at
    float3 radiance; // TRACE_TO_POINT: the Ke it receives when the point is visible
    int emitter;    // the emitter the sample aims at (-1: any, for BSDF samples)
    int trace;      // TRACE_NONE, TRACE_TO_POINT (shadow ray) or TRACE_FIRST_HIT
} DirectProposal;

#define TRACE_NONE 0
#define TRACE_TO_POINT 1
#define TRACE_FIRST_HIT 2

DirectProposal direct_proposal_none(void)
{
    DirectProposal dp;
    dp.f = (float3)(0.0f);
    dp.wi = (float3)(0.0f, 0.0f, 1.0f);
    dp.pdf = 0.0f;
    dp.point = (float3)(0.0f);
    dp.radiance = (float3)(0.0f);
    dp.emitter = -1;
    dp.trace = TRACE_NONE;
    return dp;
}

bool any_positive(float3 v)
{
    return v.x > 0.0f || v.y > 0.0f || v.z > 0.0f;
}

#ifdef DIRECT_EMITTER_SAMPLES
// One light sample: an emitter uniformly, then a direction to it by its
// kind's routine (emitters/), from one 2D point (u.x picks the emitter and,
// rescaled, the point with u.y).
DirectProposal direct_emitter_proposal(const Scene* s, const SurfaceHit* sh, const Bsdf* b, float3 wo, float2 u)
{
    DirectProposal dp = direct_proposal_none();
    float u_e = u.x;
    dp.emitter = light_select(s, &u_e);
    u.x = u_e;
    DirectionSample ds = emitter_sample_direction(s, dp.emitter, sh->p, u);
    if (!(ds.pdf > 0.0f)) {
        return dp;
    }
    dp.wi = ds.wi;
    dp.pdf = ds.pdf * light_pmf(s);
    dp.f = bsdf_eval_cos(b, sh->n, wo, ds.wi);
    dp.radiance = ds.radiance;
    dp.point = ds.p;
    dp.trace = !any_positive(dp.f) ? TRACE_NONE : (isinf(ds.dist) ? TRACE_FIRST_HIT : TRACE_TO_POINT);
    return dp;
}
#endif

#ifdef STRATEGY_MIS
// The light-sampling pdf of direction wi that reaches `light`, a point of emitter e.
float direct_emitter_pdf(const Scene* s, const SurfaceHit* sh, float3 wi, const SurfaceHit* light, int e)
{
    DirectionSample ds = direction_sample_to(sh->p, light->p, light->ng, wi);
    return light_pmf(s) * emitter_pdf_direction(s, e, sh->p, &ds);
}

// MIS weight of a sample of technique a = n_a p_a against b = n_b p_b.
float mis_weight(float a, float b)
{
#ifdef MIS_POWER
    float r = b / a;
    return 1.0f / (1.0f + r * r);
#else
    return a / (a + b);
#endif
}
#endif

// A sample's share of the estimate: v over n_self times its pdf, weighted
// against the other strategy (n_other samples, pdf_other) when both draw.
float3 weighted_sample(float3 v, float n_self, float pdf, float n_other, float pdf_other)
{
    float a = n_self * pdf;
#ifdef STRATEGY_MIS
    return v * (mis_weight(a, n_other * pdf_other) / a);
#else
    return v / a;
#endif
}

#ifdef DIRECT_BSDF_SAMPLES
// One direction from the BSDF (or the cosine hemisphere), from u = (2D
// direction, lobe choice).
DirectProposal direct_bsdf_proposal(const SurfaceHit* sh, const Bsdf* b, float3 wo, float3 u)
{
    DirectProposal dp = direct_proposal_none();
#ifdef STRATEGY_COSINE
    float3 wi = frame_to_world(sample_cosine_hemisphere(u.xy), sh->n);
    float pdf = pdf_cosine_hemisphere(dot(sh->n, wi));
#else
    float3 wi = bsdf_sample(b, sh->n, wo, u);
    float pdf = bsdf_pdf(b, sh->n, wo, wi);
#endif
    dp.wi = wi;
    dp.pdf = pdf;
    dp.f = bsdf_eval_cos(b, sh->n, wo, wi);
    dp.trace = pdf > 0.0f && any_positive(dp.f) ? TRACE_FIRST_HIT : TRACE_NONE;
    return dp;
}
#endif

// The proposals of one sample index on every lane (from the shading points
// `point`, one per lane), traced as packets: what each lane's ray reaches.  *value: Ke f cos of the emitter reached (0 if
// none), *hit_emitter the emitter that a first-hit ray found (-1 if none),
// *light the point it hit there (for the MIS pdf).
void trace_proposals(const Scene* s, const SurfaceHit* point, const DirectProposal* dp, float3P* value,
                     intP* hit_emitter, SurfaceP* light)
{
    float3P wi, origin, to_point;
    floatP dist;
    intP shadow_lanes, first_hit_lanes;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        float3 o = offset_origin(&point[l], dp[l].wi);
        float3 d = dp[l].point - o;
        float length_d = length(d);
        f3p_set_lane(&origin, l, o);
        f3p_set_lane(&wi, l, dp[l].wi);
        f3p_set_lane(&to_point, l, dp[l].trace == TRACE_TO_POINT ? d / length_d : dp[l].wi);
        LANE_F(dist, l) = dp[l].trace == TRACE_TO_POINT ? length_d * (1.0f - 1e-4f) : INFINITY;
        LANE_I(shadow_lanes, l) = dp[l].trace == TRACE_TO_POINT ? -1 : 0;
        LANE_I(first_hit_lanes, l) = dp[l].trace == TRACE_FIRST_HIT ? -1 : 0;
    }
    shadow_lanes = shadow_lanes != 0;          // masks in this width's representation
    first_hit_lanes = first_hit_lanes != 0;
    *value = f3p_splat((float3)(0.0f));
    *hit_emitter = (intP)(-1);
#ifdef NEED_OCCLUSION
    if (any_lane(shadow_lanes)) {
        RayP shadow = make_ray_packet(origin, to_point, (floatP)(0.0f), dist);
        intP visible = shadow_lanes & ~packet_occluded(s, &shadow, shadow_lanes, (intP)(-1));
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            if (LANE_I(visible, l) != 0) {
                f3p_set_lane(value, l, dp[l].radiance * dp[l].f);
            }
        }
    }
#endif
    if (any_lane(first_hit_lanes)) {
        RayP ray = make_ray_packet(origin, wi, (floatP)(0.0f), (floatP)(INFINITY));
        HitP hit;
        packet_closest(s, &ray, first_hit_lanes, &hit);
        *light = surface_at_packet(s, &ray, &hit);
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            if (LANE_I(first_hit_lanes, l) == 0 || LANE_I(hit.tri, l) < 0) {
                continue;
            }
            int e = s->shape_emitter[LANE_I(light->shape, l)];
            // A light sample counts only when it reaches the emitter it aimed at.
            if (e < 0 || (dp[l].emitter >= 0 && e != dp[l].emitter)) {
                continue;
            }
            SurfaceHit at = surface_lane(light, l);
            LANE_I(*hit_emitter, l) = e;
            f3p_set_lane(value, l, emitter_eval(s, e, &at, dp[l].wi) * dp[l].f);
        }
    }
}

// The lanes' estimates of direct illumination at the shading points `sh`.
float3P direct_radiance_packet(const Scene* s, const SurfaceP* sh, float3P wo, intP shaded, const Sampler* camera,
                               int emitter_samples, int bsdf_samples)
{
    Bsdf b[PACKET_WIDTH];
    SurfaceHit point[PACKET_WIDTH];
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        point[l] = surface_lane(sh, l);
        b[l] = bsdf_of(s, s->shape_material[point[l].shape]);
    }
    float3 total[PACKET_WIDTH];
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        total[l] = (float3)(0.0f);
    }
    DirectProposal dp[PACKET_WIDTH];
    float3P value;
    intP hit_emitter;
    SurfaceP light;
#ifdef DIRECT_EMITTER_SAMPLES
    for (int i = 0; i < emitter_samples; ++i) {
        Sampler sampler = sampler_inner(camera, emitter_samples, i, DIM_EMITTER);
        floatP u0, u1;
        sampler_next_pair(&sampler, &u0, &u1);
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            dp[l] = LANE_I(shaded, l) != 0
                ? direct_emitter_proposal(s, &point[l], &b[l], f3p_lane(wo, l), (float2)(LANE_F(u0, l), LANE_F(u1, l)))
                : direct_proposal_none();
        }
        trace_proposals(s, point, dp, &value, &hit_emitter, &light);
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            float3 v = f3p_lane(value, l);
            if (!(dp[l].pdf > 0.0f) || !any_positive(v)) {
                continue;
            }
#ifdef STRATEGY_MIS
            float p_b = bsdf_samples > 0 ? bsdf_pdf(&b[l], point[l].n, f3p_lane(wo, l), dp[l].wi) : 0.0f;
#else
            float p_b = 0.0f;
#endif
            total[l] += weighted_sample(v, (float)emitter_samples, dp[l].pdf, (float)bsdf_samples, p_b);
        }
    }
#endif
#ifdef DIRECT_BSDF_SAMPLES
    // The light samples' loop with the other proposal and the other technique's pdf.
    for (int i = 0; i < bsdf_samples; ++i) {
        Sampler sampler = sampler_inner(camera, bsdf_samples, i, DIM_BSDF);
        floatP u0, u1, u2, unused;
        sampler_next_pair(&sampler, &u0, &u1);      // direction
        sampler_next_pair(&sampler, &u2, &unused);  // lobe
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            float3 u = (float3)(LANE_F(u0, l), LANE_F(u1, l), LANE_F(u2, l));
            dp[l] = LANE_I(shaded, l) != 0 ? direct_bsdf_proposal(&point[l], &b[l], f3p_lane(wo, l), u)
                                           : direct_proposal_none();
        }
        trace_proposals(s, point, dp, &value, &hit_emitter, &light);
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            float3 v = f3p_lane(value, l);
            if (!(dp[l].pdf > 0.0f) || !any_positive(v)) {
                continue;
            }
#ifdef STRATEGY_MIS
            SurfaceHit at = surface_lane(&light, l);
            float p_e = direct_emitter_pdf(s, &point[l], dp[l].wi, &at, LANE_I(hit_emitter, l));
#else
            float p_e = 0.0f;
#endif
            total[l] += weighted_sample(v, (float)bsdf_samples, dp[l].pdf, (float)emitter_samples, p_e);
        }
    }
#endif
    float3P radiance;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        f3p_set_lane(&radiance, l, total[l]);
    }
    return radiance;
}

// Passes first_pass .. first_pass + passes - 1, summed per pixel in float64
// (render_polygonal's loop).
__kernel void render_direct(SCENE_PARAMS, CAMERA_PARAMS, uint seed, uint first_pass, uint passes,
                            int emitter_samples, int bsdf_samples, __global double4* sums)
{
    Scene s = make_scene(SCENE_ARGS);
    Camera cam = make_camera(CAMERA_ARGS);
    FilmSums film;
    PixelPacket px;
    for (uint k = 0; k < passes; ++k) {
        Sampler sampler;
        px = pixel_packet_hits(&s, &cam, seed, first_pass + k, &sampler);
        float3P radiance = emitted_radiance(&s, &px);
        intP shaded = (px.hit.tri >= 0) & (px.emitter < 0);
        if (any_lane(shaded) && s.num_emitters > 0) {
            float3P direct = direct_radiance_packet(&s, &px.sh, f3p_scale(px.ray.dir, (floatP)(-1.0f)), shaded,
                                                    &sampler, emitter_samples, bsdf_samples);
            radiance = f3p_select(shaded, direct, radiance);
        }
        film_sums_add(&film, radiance, k);
    }
    write_film_sums(&px, &film, width, sums);
}
