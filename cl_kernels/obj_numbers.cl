// The numbers of an OBJ file's `v`, `vn` and `f` lines, read on the OpenCL
// device for scene/obj_device.py, a work-item a line.  Only the plain forms
// are read here; a line of any other form sets *rejected, and the host then
// reads the file with numpy's reader (scene/obj.py), which reads them all.
//
// A decimal m x 10^e with m <= 2^53 and |e| <= 22 is read as m times, or
// over, an exact power of ten: both factors are exact doubles, so the one
// IEEE multiply or divide rounds the decimal correctly, to float()'s value
// (Clinger 1990's fast path).  Other decimals are rejected.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define EXACT_MANTISSA 9007199254740992UL      // 2^53
#define MANTISSA_DIGITS 19                     // significant digits a ulong holds
#define EXACT_POWERS 22                        // 10^22 is the last exact power of ten
#define EXPONENT_DIGITS 4
#define INDEX_DIGITS 9                         // an index of at most 9 digits fits an int

__constant double POWERS_OF_TEN[EXACT_POWERS + 1] = {
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11,
    1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

// The host admits no control byte but tab, and CR before LF.
inline bool is_blank(uchar c) { return c <= ' '; }

inline bool is_digit(uchar c) { return c >= '0' && c <= '9'; }

inline long skip_blanks(__global const uchar* text, long at, long end)
{
    while (at < end && is_blank(text[at])) {
        ++at;
    }
    return at;
}

// The integer at text[*at] ([+-] 1 to most_digits digits) in *value, *at
// moved past its digits; false for no digit or more than most_digits.
bool read_integer(__global const uchar* text, long* at, long end, int most_digits, int* value)
{
    long i = *at;
    bool negative = i < end && text[i] == '-';
    i += i < end && (text[i] == '-' || text[i] == '+');
    int magnitude = 0, digits = 0;
    for (; i < end && is_digit(text[i]); ++i) {
        if (++digits > most_digits) {
            return false;
        }
        magnitude = 10 * magnitude + (text[i] - '0');
    }
    *value = negative ? -magnitude : magnitude;
    *at = i;
    return digits > 0;
}

// The decimal token at text[*at] ([+-] digits [. digits] [eE [+-] digits],
// a digit at least before the exponent) in *value, *at moved past it; false
// where the token is of another form or not exactly convertible here.
bool read_decimal(__global const uchar* text, long* at, long end, double* value)
{
    long i = *at;
    bool negative = false;
    if (i < end && (text[i] == '-' || text[i] == '+')) {
        negative = text[i] == '-';
        ++i;
    }
    ulong mantissa = 0;
    int digits = 0, exponent = 0;
    bool any_digit = false, fraction = false;
    for (; i < end; ++i) {
        uchar c = text[i];
        if (c == '.' && !fraction) {
            fraction = true;
            continue;
        }
        if (!is_digit(c)) {
            break;
        }
        any_digit = true;
        exponent -= fraction;
        if (mantissa == 0 && c == '0') {
            continue;                          // a leading zero
        }
        if (++digits > MANTISSA_DIGITS) {
            return false;
        }
        mantissa = 10 * mantissa + (c - '0');
    }
    if (!any_digit) {
        return false;
    }
    if (i < end && (text[i] == 'e' || text[i] == 'E')) {
        ++i;
        int power;
        if (!read_integer(text, &i, end, EXPONENT_DIGITS, &power)) {
            return false;
        }
        exponent += power;
    }
    if ((i < end && !is_blank(text[i])) || mantissa > EXACT_MANTISSA) {
        return false;
    }
    double magnitude;
    if (mantissa == 0) {
        magnitude = 0.0;
    } else if (exponent >= 0 && exponent <= EXACT_POWERS) {
        magnitude = (double)mantissa * POWERS_OF_TEN[exponent];
    } else if (exponent < 0 && exponent >= -EXACT_POWERS) {
        magnitude = (double)mantissa / POWERS_OF_TEN[-exponent];
    } else {
        return false;
    }
    *value = negative ? -magnitude : magnitude;
    *at = i;
    return true;
}

// The OBJ index at text[*at] ([+-] 1 to INDEX_DIGITS digits, not 0) in
// *index, *at moved past it; false for anything else.
bool read_index(__global const uchar* text, long* at, long end, int* index)
{
    long i = *at;
    int value;
    if (!read_integer(text, &i, end, INDEX_DIGITS, &value) || value == 0) {
        return false;
    }
    *index = value;
    *at = i;
    return true;
}

// Line k's text runs from starts[k] (after its tag) to ends[k]: its three
// numbers go to xyz[3k..3k+2].  A line of other than three numbers is rejected.
__kernel void read_xyz(__global const uchar* text, __global const long* starts, __global const long* ends,
                       int count, __global double* xyz, __global int* rejected)
{
    int line = get_global_id(0);
    if (line >= count) {
        return;
    }
    long at = starts[line], end = ends[line];
    for (int k = 0; k < 3; ++k) {
        at = skip_blanks(text, at, end);
        double value;
        if (!read_decimal(text, &at, end, &value)) {
            atomic_or(rejected, 1);
            return;
        }
        xyz[3 * line + k] = value;
    }
    if (skip_blanks(text, at, end) < end) {
        atomic_or(rejected, 1);
    }
}

// The blank-separated tokens (corners) of each `f` line.
__kernel void count_corners(__global const uchar* text, __global const long* starts, __global const long* ends,
                            int count, __global int* corners)
{
    int line = get_global_id(0);
    if (line >= count) {
        return;
    }
    int tokens = 0;
    bool in_token = false;
    for (long at = starts[line]; at < ends[line]; ++at) {
        bool blank = is_blank(text[at]);
        tokens += !blank && !in_token;
        in_token = !blank;
    }
    corners[line] = tokens;
}

// OBJ index `raw` (1-based, or negative: back from the `before` defined
// before its line) as a 0-based index; false where out of range.
inline bool resolve(int raw, int before, int* index)
{
    *index = raw > 0 ? raw - 1 : raw + before;
    return *index >= 0 && *index < before;
}

// Each corner's 0-based position and normal index (-1: no normal), written
// from corner first[line] on, where positions_before[line] `v` and
// normals_before[line] `vn` lines come before the line.  A corner is `v`,
// `v/vt`, `v//vn`, `v/vt/vn` or `v/vt/` (the texture index is read and
// dropped); any other, or an index out of range, is rejected.
__kernel void read_corners(__global const uchar* text, __global const long* starts, __global const long* ends,
                           int count, __global const long* first, __global const int* positions_before,
                           __global const int* normals_before, __global int2* corners,
                           __global int* rejected)
{
    int line = get_global_id(0);
    if (line >= count) {
        return;
    }
    long at = starts[line], end = ends[line];
    for (long corner = first[line]; (at = skip_blanks(text, at, end)) < end; ++corner) {
        int position, texture, normal = -1, raw_normal = 0;
        bool read = read_index(text, &at, end, &position);
        if (read && at < end && text[at] == '/') {
            ++at;
            if (at < end && text[at] != '/') {
                read = read_index(text, &at, end, &texture);
            }
            if (read && at < end && text[at] == '/') {
                ++at;
                if (at < end && !is_blank(text[at])) {
                    read = read_index(text, &at, end, &raw_normal);
                }
            }
        }
        read = read && (at == end || is_blank(text[at])) && resolve(position, positions_before[line], &position)
               && (raw_normal == 0 || resolve(raw_normal, normals_before[line], &normal));
        if (!read) {
            atomic_or(rejected, 1);
            return;
        }
        corners[corner] = (int2)(position, normal);
    }
}
