// The OpenCL C dialect of the headers in shared/, which are written in the
// subset OpenCL C and GLSL share (glsl/polygon.glsl has the GLSL one).

#define FLOAT2(x, y) ((float2)((x), (y)))
#define FLOAT3(x, y, z) ((float3)((x), (y), (z)))
#define TO_FLOAT(x) ((float)(x))
#define TO_INT(x) ((int)(x))
#define OUT(type) type*
#define DEREF(p) (*(p))
#define ADDR(x) (&(x))
#define DECLARE_STRUCT(name) typedef struct name name;
#define PRECISE
