#version 330 core
// Hybrid image: the raster pass alpha * G plus the running mean of the
// ray-traced residual <h - alpha g> (a signed float texture, row 0 = top of
// the picture, as the OpenCL kernel writes it); linear output (offscreen,
// for EXR), or with SRGB defined sRGB-encoded for the display.

uniform sampler2D raster;      // linear radiance, GL orientation (row 0 = bottom)
uniform sampler2D residual;    // signed mean residual, image orientation (row 0 = top)
uniform float residual_weight; // 1 once a pass has arrived, 0 before
uniform vec2 pixel_scale;      // film pixels per target pixel (1 unless the window is scaled)
uniform ivec2 raster_size;     // pixels the raster pass drew (the film size, less while moving)
// A still glossy view's exact closed form (Arvo), rastered band by band from
// the top, and the residual is that of its g: image rows [0, exact_rows) show
// exact_raster + residual, the others the raster alone; -1: not in use.
uniform sampler2D exact_raster;
uniform int exact_rows;

layout(location = 0) out vec4 frag_color;

#ifdef SRGB
vec3 linear_to_srgb(vec3 c)
{
    c = clamp(c, 0.0, 1.0);
    vec3 low = 12.92 * c;
    vec3 high = 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055;
    return mix(high, low, vec3(lessThanEqual(c, vec3(0.0031308))));
}
#endif

void main()
{
    ivec2 pixel = ivec2(gl_FragCoord.xy * pixel_scale);
    ivec2 film = textureSize(raster, 0);
    int height = film.y;
    vec3 color;
    bool exact = exact_rows >= 0;
    bool exact_here = exact && pixel.y >= height - exact_rows;
    if (exact_here) {
        color = texelFetch(exact_raster, pixel, 0).rgb;
    } else if (raster_size == film) {
        color = texelFetch(raster, pixel, 0).rgb;
    } else {
        // Bilinear upsampling of the reduced raster in the texture's lower-left corner.
        vec2 at = (vec2(pixel) + 0.5) * vec2(raster_size) / vec2(film);
        at = clamp(at, vec2(0.5), vec2(raster_size) - 0.5);
        color = texture(raster, at / vec2(film)).rgb;
    }
    if (residual_weight > 0.0 && exact_here == exact) {
        color += residual_weight * texelFetch(residual, ivec2(pixel.x, height - 1 - pixel.y), 0).rgb;
    }
#ifdef SRGB
    color = linear_to_srgb(color);
#endif
    frag_color = vec4(color, 1.0);
}
