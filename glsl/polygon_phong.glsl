// The Phong-lobe moment of a polygonal light in GLSL 3.30 (bonus = true):
// the formulas are in ../cl_kernels/shared/phong_forms.h (once for OpenCL
// and GLSL), in polygon.glsl's dialect.  Included (after polygon.glsl) by
// glsl/analytic.frag only under PHONG_LOBE && !GLOSSY_LTC (Arvo's moment, not
// the LTC proxy); tests/test_glsl_phong.py checks the result against the
// OpenCL build and tests/phong_reference.py.

#include "polygon.glsl"

#define PHONG_REAL float
#define TO_PHONG_REAL(x) (x)
#define PHONG_LANE0(v) (v)
#define phong_atan2 polygon_atan2
#include "../cl_kernels/shared/phong_forms.h"
