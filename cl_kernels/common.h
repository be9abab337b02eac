// Shared definitions for every clrender kernel program.  The host assembles a
// program by concatenating the kernel files a scene needs, after a block of
// feature #defines (see host/clrender/runtime/opencl.py, assemble).

#define INV_TWO_PI_F (0.5f * M_1_PI_F)

// Scene geometry and materials on the device (see host/clrender/runtime/device_scene.py
// for the layouts).
#define SCENE_PARAMS \
    __global const float4* bvh_nodes, \
    __global const float4* tri_verts, \
    __global const float4* tri_normals, \
    __global const int* tri_shape, \
    __global const int* shape_material, \
    __global const int* shape_emitter, \
    __global const float4* materials, \
    __global const float4* emitter_tris, \
    __global const float* emitter_tri_cdf, \
    __global const float4* emitters, \
    int num_emitters

#define SCENE_ARGS \
    bvh_nodes, tri_verts, tri_normals, tri_shape, shape_material, shape_emitter, \
    materials, emitter_tris, emitter_tri_cdf, emitters, num_emitters

typedef struct {
    __global const float4* bvh_nodes;
    __global const float4* tri_verts;
    __global const float4* tri_normals;
    __global const int* tri_shape;
    __global const int* shape_material;
    __global const int* shape_emitter;
    __global const float4* materials;
    __global const float4* emitter_tris;
    __global const float* emitter_tri_cdf;
    __global const float4* emitters;
    int num_emitters;
} Scene;

Scene make_scene(SCENE_PARAMS)
{
    Scene s;
    s.bvh_nodes = bvh_nodes;
    s.tri_verts = tri_verts;
    s.tri_normals = tri_normals;
    s.tri_shape = tri_shape;
    s.shape_material = shape_material;
    s.shape_emitter = shape_emitter;
    s.materials = materials;
    s.emitter_tris = emitter_tris;
    s.emitter_tri_cdf = emitter_tri_cdf;
    s.emitters = emitters;
    s.num_emitters = num_emitters;
    return s;
}

// What a kernel writes for a pixel: the radiance in xyz, w = 0; a NaN or Inf
// sample never reaches the film but is reported, not hidden: it is written as
// 0 with w = 1, and the host counts and names such pixels.
float4 film_sample(float3 v)
{
    return (isfinite(v.x) && isfinite(v.y) && isfinite(v.z)) ? (float4)(v, 0.0f) : (float4)(0.0f, 0.0f, 0.0f, 1.0f);
}

// Orthonormal basis around a unit vector (Duff et al. 2017).
void make_frame(float3 n, float3* t, float3* b)
{
    float sign = n.z >= 0.0f ? 1.0f : -1.0f;
    float a = -1.0f / (sign + n.z);
    float c = n.x * n.y * a;
    *t = (float3)(1.0f + sign * n.x * n.x * a, sign * c, -sign * n.x);
    *b = (float3)(c, sign + n.y * n.y * a, -n.y);
}
