#version 330 core
// Emitter triangles show their radiance Ke (a camera ray that hits an
// emitter returns Ke, with no shading); alpha 2 marks them (raster.py,
// EMITTER_ALPHA: the residual's error estimate covers the other surfaces).

in vec3 v_position;
in vec3 v_normal;
flat in vec3 v_kd;     // Ke
flat in vec4 v_ks;
flat in float v_shape;

layout(location = 0) out vec4 frag_color;

void main()
{
#ifdef DEBUG_POSITION
    frag_color = vec4(v_position, v_shape);
#else
    frag_color = vec4(v_kd, 2.0);
#endif
}
