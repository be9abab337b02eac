// The Phong-lobe moment of a polygonal light in OpenCL C: the formulas are in
// shared/phong_forms.h (once for OpenCL and GLSL), in polygon.cl's dialect.

#include "polygon.cl"
#include "shared/phong_forms.h"
