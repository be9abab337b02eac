// Sphere emitters of the direct integrator.  TinyRender treats an emitter
// shape as the sphere (center = mean of its face corners, radius =
// aabb.max.x - center.x) of its record (emitter_sphere_center, _radius); the
// shape's mesh is what rays hit.  A direction by the cone the sphere
// subtends, or by a point uniform on its surface, each with its pdf, on
// every lane of a packet (the direct integrator's packets; width 1 is the
// scalar code): plain arithmetic and sampling.cl's packet warps, so that
// every width draws the same directions; only the loads of each lane's
// sphere are per lane (one when the lanes share it).

#include "emitter.cl"
#include "../sampling.cl"

void emitter_sphere_packet(const Scene* s, intP e, float3P* center, floatP* radius)
{
    if (lanes_uniform(e)) {
        *center = f3p_splat(emitter_sphere_center(s, LANE_I(e, 0)));
        *radius = (floatP)(emitter_sphere_radius(s, LANE_I(e, 0)));
        return;
    }
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        f3p_set_lane(center, l, emitter_sphere_center(s, LANE_I(e, l)));
        LANE_F(*radius, l) = emitter_sphere_radius(s, LANE_I(e, l));
    }
}

// The cone that the sphere subtends from p: its unit axis and
// h = 1 - cos_theta_max = 1 - sqrt(1 - r^2 / d^2), computed as
// x / (1 + sqrt(1 - x)) with x = r^2 / d^2 so that a small far sphere keeps
// its digits.  The mask of the lanes outside their sphere (a cone).
maskP sphere_cone_packet(float3P center, floatP radius, float3P p, float3P* axis, floatP* h)
{
    float3P d = f3p_sub(center, p);
    floatP dist2 = f3p_dot(d, d);
    floatP x = radius * radius / dist2;
    floatP rest = 1.0f - x;
    *axis = f3p_scale(d, rsqrt(dist2));
    *h = x / (1.0f + sqrt(rest > 0.0f ? rest : (floatP)(0.0f)));
    return (x < 1.0f) & (dist2 > 0.0f) & (*h > 0.0f);
}

// A direction uniform in that cone; pdf 1 / (2 pi h).  The mask of the
// lanes with a sample.
maskP sample_sphere_cone_packet(float3P center, floatP radius, float3P p, floatP u0, floatP u1, float3P* dir,
                               floatP* pdf)
{
    float3P axis;
    floatP h;
    maskP valid = sphere_cone_packet(center, radius, p, &axis, &h);
    *dir = frame_to_world_packet(sample_uniform_cone_h_packet(u0, u1, h), axis);
    *pdf = valid ? pdf_uniform_cone_h_packet(h) : (floatP)(0.0f);
    return valid;
}

// Density of sample_sphere_cone_packet at dir (unit): 1 / (2 pi h) inside
// the cone, 0 outside.
floatP pdf_sphere_cone_packet(float3P center, floatP radius, float3P p, float3P dir)
{
    float3P axis;
    floatP h;
    maskP valid = sphere_cone_packet(center, radius, p, &axis, &h);
    float3P d = f3p_sub(dir, axis);
    return (valid & (0.5f * f3p_dot(d, d) <= h)) ? pdf_uniform_cone_h_packet(h) : (floatP)(0.0f);
}

// A point uniform on the sphere's surface with its outward normal; pdf
// 1 / (4 pi r^2) in the area measure.
float3P sample_sphere_surface_packet(float3P center, floatP radius, floatP u0, floatP u1, float3P* normal)
{
    *normal = sample_uniform_sphere_packet(u0, u1);
    return f3p_add(center, f3p_scale(*normal, radius));
}

floatP pdf_sphere_surface_packet(floatP radius)
{
    return 1.0f / (4.0f * M_PI_F * radius * radius);
}

#ifdef EMITTER_SAMPLING
// Both directions count when the closest hit along them is the emitter's
// mesh (it lies inside TinyRender's sphere; rays past its silhouette miss):
// dist = INFINITY.
DirectionSampleP sphere_sample_cone_direction_packet(const Scene* s, intP e, float3P p, floatP u0, floatP u1)
{
    float3P center;
    floatP radius;
    emitter_sphere_packet(s, e, &center, &radius);
    DirectionSampleP ds;
    ds.p = ds.n = f3p_splat((float3)(0.0f));
    sample_sphere_cone_packet(center, radius, p, u0, u1, &ds.wi, &ds.pdf);
    ds.dist = (floatP)(INFINITY);
    return ds;
}

floatP sphere_pdf_cone_direction_packet(const Scene* s, intP e, float3P p, const DirectionSampleP* ds)
{
    float3P center;
    floatP radius;
    emitter_sphere_packet(s, e, &center, &radius);
    return pdf_sphere_cone_packet(center, radius, p, ds->wi);
}

// A point uniform on the surface; no sample where it faces away from p.
DirectionSampleP sphere_sample_surface_direction_packet(const Scene* s, intP e, float3P p, floatP u0, floatP u1)
{
    float3P center;
    floatP radius;
    emitter_sphere_packet(s, e, &center, &radius);
    DirectionSampleP ds;
    ds.p = sample_sphere_surface_packet(center, radius, u0, u1, &ds.n);
    float3P d = f3p_sub(ds.p, p);
    floatP dist2 = f3p_dot(d, d);
    ds.wi = f3p_scale(d, rsqrt(dist2));
    ds.dist = (floatP)(INFINITY);
    floatP pdf = pdf_area_to_solid_angle_packet(pdf_sphere_surface_packet(radius), dist2, -f3p_dot(ds.wi, ds.n));
    ds.pdf = dist2 > 0.0f ? pdf : (floatP)(0.0f);
    return ds;
}

// Its density along ds->wi: the near intersection with the sphere, at
// t = (|c|^2 - r^2) / (b + root) with c the center from p, b = wi . c and
// root = sqrt(r^2 - |c - b wi|^2) (no cancellation of the large b^2 and
// |c|^2), faces p with cosine root / r; the far one faces away.  0 for
// directions that miss and from inside.
floatP sphere_pdf_surface_direction_packet(const Scene* s, intP e, float3P p, const DirectionSampleP* ds)
{
    float3P center;
    floatP radius;
    emitter_sphere_packet(s, e, &center, &radius);
    float3P c = f3p_sub(center, p);
    floatP b = f3p_dot(ds->wi, c);
    floatP outside = f3p_dot(c, c) - radius * radius;
    float3P off = f3p_sub(c, f3p_scale(ds->wi, b));
    floatP miss = sqrt(f3p_dot(off, off));
    floatP root = sqrt((radius - miss) * (radius + miss));
    floatP t = outside / (b + root);
    floatP pdf = pdf_area_to_solid_angle_packet(pdf_sphere_surface_packet(radius), t * t, root / radius);
    return ((outside > 0.0f) & (b > 0.0f) & (miss < radius)) ? pdf : (floatP)(0.0f);
}

// The sphere's sampling routine: by surface area under SPHERE_LIGHTS_BY_AREA, else by its cone.
DirectionSampleP sphere_sample_direction_packet(const Scene* s, intP e, float3P p, floatP u0, floatP u1)
{
#ifdef SPHERE_LIGHTS_BY_AREA
    return sphere_sample_surface_direction_packet(s, e, p, u0, u1);
#else
    return sphere_sample_cone_direction_packet(s, e, p, u0, u1);
#endif
}

floatP sphere_pdf_direction_packet(const Scene* s, intP e, float3P p, const DirectionSampleP* ds)
{
#ifdef SPHERE_LIGHTS_BY_AREA
    return sphere_pdf_surface_direction_packet(s, e, p, ds);
#else
    return sphere_pdf_cone_direction_packet(s, e, p, ds);
#endif
}
#endif
