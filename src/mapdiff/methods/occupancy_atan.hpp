#pragma once
// atan2 in float for the distance stage's whitening (occupancy_distance.hpp), inline and bit for
// bit the fdlibm algorithm glibc's libm uses for atan2f and atanf (sysdeps/ieee754/flt-32,
// e_atan2f.c and s_atanf.c, through glibc 2.36 at least): the same argument reduction, the same
// polynomial and the same float operations in the same order, so the same roundings. The
// library's call goes through an errno wrapper and two out-of-line calls (about 120 instructions
// a call on the goal case, 1.5 M calls per detect); inlined, the whitened coordinates and so
// every score stay the same. Checked against the library: every float for atan, and 2 x 10^8
// random argument pairs for atan2 (docs/benchmarks.md, Round 4); tests/test_occupancy_fast.cpp
// keeps a sample of both and an error bound against the double-precision atan2.
//
// The algorithm and its constants are from fdlibm:
//   Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
//   Developed at SunPro, a Sun Microsystems, Inc. business.
//   Permission to use, copy, modify, and distribute this software is freely granted, provided
//   that this notice is preserved.

#include <bit>
#include <cmath>
#include <cstdint>

namespace mapdiff::occupancy {

// atan(x), fdlibm's atanf: reduced to |x| < 7/16 by atan(x) = atan(c) + atan((x - c) / (1 + c x))
// for c in {0.5, 1, 1.5, inf}, then an odd polynomial of degree 23.
inline float atan_float(float x) {
    constexpr float kAtanHi[] = {4.6364760399e-01f, 7.8539812565e-01f, 9.8279368877e-01f,
                                 1.5707962513e+00f};
    constexpr float kAtanLo[] = {5.0121582440e-09f, 3.7748947079e-08f, 3.4473217170e-08f,
                                 7.5497894159e-08f};
    constexpr float kAt[] = {3.3333334327e-01f,  -2.0000000298e-01f, 1.4285714924e-01f,
                             -1.1111110449e-01f, 9.0908870101e-02f,  -7.6918758452e-02f,
                             6.6610731184e-02f,  -5.8335702866e-02f, 4.9768779427e-02f,
                             -3.6531571299e-02f, 1.6285819933e-02f};
    const auto hx = std::bit_cast<std::int32_t>(x);
    const std::int32_t ix = hx & 0x7fffffff;
    int id = -1;
    if (ix >= 0x4c000000) {  // |x| >= 2^25, or NaN
        if (ix > 0x7f800000) return x + x;
        return hx > 0 ? kAtanHi[3] + kAtanLo[3] : -kAtanHi[3] - kAtanLo[3];
    }
    if (ix < 0x3ee00000) {              // |x| < 0.4375
        if (ix < 0x31000000) return x;  // |x| < 2^-29
    } else {
        x = std::fabs(x);
        if (ix < 0x3f300000) {  // 7/16 <= |x| < 11/16
            id = 0;
            x = (2.0f * x - 1.0f) / (2.0f + x);
        } else if (ix < 0x3f980000) {  // 11/16 <= |x| < 19/16
            id = 1;
            x = (x - 1.0f) / (x + 1.0f);
        } else if (ix < 0x401c0000) {  // 19/16 <= |x| < 39/16
            id = 2;
            x = (x - 1.5f) / (1.0f + 1.5f * x);
        } else {
            id = 3;
            x = -1.0f / x;
        }
    }
    const float z = x * x;
    const float w = z * z;
    // The polynomial's odd and even halves in z^2 (fdlibm's s1 and s2).
    const float s1 =
        z * (kAt[0] + w * (kAt[2] + w * (kAt[4] + w * (kAt[6] + w * (kAt[8] + w * kAt[10])))));
    const float s2 = w * (kAt[1] + w * (kAt[3] + w * (kAt[5] + w * (kAt[7] + w * kAt[9]))));
    if (id < 0) return x - x * (s1 + s2);
    const float r = kAtanHi[id] - ((x * (s1 + s2) - kAtanLo[id]) - x);
    return hx < 0 ? -r : r;
}

// atan2(y, x), fdlibm's atan2f: atan(|y / x|) moved to the quadrant of (x, y).
inline float atan2_float(float y, float x) {
    constexpr float kTiny = 1.0e-30f, kPiOver4 = 7.8539818525e-01f, kPiOver2 = 1.5707963705e+00f,
                    kPi = 3.1415927410e+00f, kPiLo = -8.7422776573e-08f;
    const auto hx = std::bit_cast<std::int32_t>(x), hy = std::bit_cast<std::int32_t>(y);
    const std::int32_t ix = hx & 0x7fffffff, iy = hy & 0x7fffffff;
    if (ix > 0x7f800000 || iy > 0x7f800000) return x + y;  // NaN
    if (hx == 0x3f800000) return atan_float(y);            // x = 1
    const int m = ((hy >> 31) & 1) | ((hx >> 30) & 2);     // 2 sign(x) + sign(y)
    if (iy == 0) {
        if (m <= 1) return y;
        return m == 2 ? kPi + kTiny : -kPi - kTiny;
    }
    if (ix == 0) return hy < 0 ? -kPiOver2 - kTiny : kPiOver2 + kTiny;
    if (ix == 0x7f800000) {
        if (iy == 0x7f800000) {
            const float a = m >= 2 ? 3.0f * kPiOver4 + kTiny : kPiOver4 + kTiny;
            return (m & 1) ? -a : a;
        }
        if (m <= 1) return m == 0 ? 0.0f : -0.0f;
        return m == 2 ? kPi + kTiny : -kPi - kTiny;
    }
    if (iy == 0x7f800000) return hy < 0 ? -kPiOver2 - kTiny : kPiOver2 + kTiny;
    const std::int32_t k = (iy - ix) >> 23;
    float z;
    if (k > 60)
        z = kPiOver2 + 0.5f * kPiLo;  // |y / x| > 2^60
    else if (hx < 0 && k < -60)
        z = 0.0f;  // |y| / x < -2^60
    else
        z = atan_float(std::fabs(y / x));
    switch (m) {
        case 0:
            return z;
        case 1:
            return -z;
        case 2:
            return kPi - (z - kPiLo);
        default:
            return (z - kPiLo) - kPi;
    }
}

// Four floats at once (GCC's vector extensions: SSE on x86-64 without -march).
using Float4 = float __attribute__((vector_size(16)));
using Int4 = std::int32_t __attribute__((vector_size(16)));

// atan2_float of four pairs at once, bit for bit: each lane does the same float operations in the
// same order. atanf's five reduction branches become one quotient (a t - b) / (a + b t) whose
// coefficients give each branch's operations exactly (1 t = t, 0 t = 0, 0 - 1 = -1, 0 + t = t,
// t / 1 = t); the unreduced branch's x - x (s1 + s2) is 0 - ((x (s1 + s2) - 0) - x), the same
// float (IEEE rounding is symmetric). Lanes that take atan2f's or atanf's other exits (zeros,
// x = 1, infinities, NaN, |y / x| below 2^-29 or from 2^25 up) are computed one by one with
// atan2_float. tests/test_occupancy_fast.cpp checks it against atan2_float.
inline Float4 atan2_float4(Float4 y, Float4 x) {
    constexpr float kPi = 3.1415927410e+00f, kPiLo = -8.7422776573e-08f;
    const Int4 hx = std::bit_cast<Int4>(x), hy = std::bit_cast<Int4>(y);
    const Int4 ix = hx & 0x7fffffff, iy = hy & 0x7fffffff;
    const Float4 t = std::bit_cast<Float4>(std::bit_cast<Int4>(y / x) & 0x7fffffff);
    const Int4 it = std::bit_cast<Int4>(t);
    const Int4 special = (ix >= 0x7f800000) | (iy >= 0x7f800000) | (ix == 0) | (iy == 0) |
                         (hx == 0x3f800000) | (it < 0x31000000) | (it >= 0x4c000000);
    // atanf's reduction: id -1 below 7/16, then 0 to 3 from 7/16, 11/16, 19/16 and 39/16 up
    // (masks: all ones where true). The quotient's a and b by id: 1, 0 (t / 1); 2, 1
    // ((2 t - 1) / (2 + t)); 1, 1 ((t - 1) / (1 + t)); 1, 1.5 ((t - 1.5) / (1 + 1.5 t)); 0, 1
    // (-1 / t).
    const Int4 ge0 = it >= 0x3ee00000, ge1 = it >= 0x3f300000, ge2 = it >= 0x3f980000,
               ge3 = it >= 0x401c0000;
    const Float4 zero = {0, 0, 0, 0}, one = zero + 1.0f;
    const Float4 a = ge3 ? zero : ((ge0 & ~ge1) ? one + 1.0f : one);
    const Float4 b = ge0 ? ((ge2 & ~ge3) ? one + 0.5f : one) : zero;
    const Float4 hi = ge3   ? zero + 1.5707962513e+00f
                      : ge2 ? zero + 9.8279368877e-01f
                      : ge1 ? zero + 7.8539812565e-01f
                      : ge0 ? zero + 4.6364760399e-01f
                            : zero;
    const Float4 lo = ge3   ? zero + 7.5497894159e-08f
                      : ge2 ? zero + 3.4473217170e-08f
                      : ge1 ? zero + 3.7748947079e-08f
                      : ge0 ? zero + 5.0121582440e-09f
                            : zero;
    const Float4 xr = (a * t - b) / (a + b * t);
    constexpr float kAt[] = {3.3333334327e-01f,  -2.0000000298e-01f, 1.4285714924e-01f,
                             -1.1111110449e-01f, 9.0908870101e-02f,  -7.6918758452e-02f,
                             6.6610731184e-02f,  -5.8335702866e-02f, 4.9768779427e-02f,
                             -3.6531571299e-02f, 1.6285819933e-02f};
    const Float4 z = xr * xr;
    const Float4 w = z * z;
    const Float4 s1 =
        z * (kAt[0] + w * (kAt[2] + w * (kAt[4] + w * (kAt[6] + w * (kAt[8] + w * kAt[10])))));
    const Float4 s2 = w * (kAt[1] + w * (kAt[3] + w * (kAt[5] + w * (kAt[7] + w * kAt[9]))));
    const Float4 at = hi - ((xr * (s1 + s2) - lo) - xr);  // atan(t), t > 0
    // The quadrant, m = 2 sign(x) + sign(y): z, -z, pi - (z - pi_lo), (z - pi_lo) - pi.
    const Float4 shifted = at - kPiLo;
    const Int4 x_neg = hx < 0, y_neg = hy < 0;
    const Float4 left = y_neg ? shifted - kPi : kPi - shifted;
    const Float4 right = y_neg ? -at : at;
    Float4 out = x_neg ? left : right;
    if ((special[0] | special[1] | special[2] | special[3]) == 0) return out;
    for (int lane = 0; lane < 4; ++lane)
        if (special[lane]) out[lane] = atan2_float(y[lane], x[lane]);
    return out;
}

}  // namespace mapdiff::occupancy
