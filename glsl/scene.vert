#version 330 core
// Every scene triangle, projected with the raster matrix that
// host/clrender/realtime/raster.py builds from camera_vectors (the same four
// vectors the ray-traced kernels receive), so that fragment (x, y) is the
// point that the camera ray through pixel center (x, y) hits.

uniform mat4 view_projection;

in vec3 in_position;
in vec3 in_normal;
in vec3 in_kd;        // scaled diffuse albedo (emitters: radiance Ke)
in vec4 in_ks;        // scaled specular albedo, Phong exponent
in float in_shape;

out vec3 v_position;
out vec3 v_normal;
flat out vec3 v_kd;
flat out vec4 v_ks;
flat out float v_shape;

void main()
{
    v_position = in_position;
    v_normal = in_normal;
    v_kd = in_kd;
    v_ks = in_ks;
    v_shape = in_shape;
    gl_Position = view_projection * vec4(in_position, 1.0);
}
