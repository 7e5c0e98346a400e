/* robust.c - origin offset for secondary rays (Waechter and Binder, "A Fast
 * and Robust Method for Avoiding Self-Intersection", Ray Tracing Gems ch. 6).
 *
 * Far from the origin the point moves by a fixed number of float ulps along
 * the normal (scaled by 256: the paper's constant, enough for the error of
 * a barycentric or t-based hit point); within 1/32 of the origin, where ulps
 * become tiny, by a fixed absolute distance of 1/65536 along the normal. */
#include "rtp_accel.h"

#include <math.h>
#include <string.h>

static float ulp_step(float p, int32_t k)
{
    uint32_t i;
    memcpy(&i, &p, 4);
    /* Moving the integer image of a float moves it by k ulps away from zero
     * when k has the sign of p (the representation is sign-magnitude).
     * Unsigned, so a point next to FLT_MAX cannot overflow an int; a step
     * that leaves the finite range keeps the point. */
    i += (uint32_t)(p < 0 ? -k : k);
    float r;
    memcpy(&r, &i, 4);
    return isfinite(r) ? r : p;
}

void rtp_offset_ray_origin(const float p[3], const float n[3], float out[3])
{
    const float origin = 1.0f / 32.0f, float_scale = 1.0f / 65536.0f, int_scale = 256.0f;
    for (int k = 0; k < 3; k++) {
        /* A unit normal's components lie in [-1, 1]; one computed from
         * degenerate or huge triangles (cross products overflowing to inf,
         * then NaN) must not reach the float-to-int conversion, which is
         * undefined outside int32: clamped, NaN as 0 (no offset). */
        const float nk = n[k] >= -1.0f && n[k] <= 1.0f ? n[k] : n[k] > 1.0f ? 1.0f : n[k] < -1.0f ? -1.0f : 0.0f;
        const int32_t of = (int32_t)(int_scale * nk);
        out[k] = fabsf(p[k]) < origin ? p[k] + float_scale * nk : ulp_step(p[k], of);
    }
}
