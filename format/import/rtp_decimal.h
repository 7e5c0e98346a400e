/* rtp_decimal.h - exact decimal-to-float conversion for the common case,
 * for the text readers (OBJ).
 *
 * rtp_decimal_to_float parses [+-]digits[.digits][(e|E)[+-]digits] at p and
 * returns the end of the number with *out set to exactly what strtof gives
 * for it (correctly rounded, ties to even) and strtof's end, or NULL when it
 * declines: the text is not of that form (hex floats, inf, nan, no digit at
 * all; "1e" is 1 ending before the e, as for strtof),
 * has more than 19 significant digits, a significand beyond 2^53, a scale
 * beyond 10^+-22, or lands on a float tie after the double step. The caller
 * then falls back to strtof, so together they are strtof, only faster.
 * Never reads past the first character that cannot continue a number; no
 * locale (the decimal point is '.', as strtof's in the C locale).
 *
 * Why it is exact: the decimal value t = w * 10^k (w the significand, at
 * most 19 digits, |k| <= 44) is computed as one product of doubles, with
 * at most three roundings (w to double, exact below 2^53; 10^k, exact up
 * to 10^22; the product): a relative error under 3.1 * 2^-53, at most 3.1
 * of the result's ulps. Every midpoint between two floats is a double, so
 * a double more than 16 of its ulps from every float midpoint lies on the
 * same side of each as t, and rounds to the float nearest t. A double in
 * the normal float range is a midpoint exactly when the 29 bits of its
 * significand below float precision are 1 followed by zeros; those within
 * 16 of that, the ties themselves (such as 16777217), and results outside
 * the normal floats are declined: strtof decides them. The multiplication
 * (not a division by 10^-k) keeps the dependency chain short.
 * tests/test_decimal.c checks it against strtof on edge cases and millions
 * of random strings, a quarter of them printed just off float ties.
 *
 * Reads up to 8 bytes past any digit (eight digits at a time): the buffer
 * must have at least 8 readable bytes after its last (rtp_map_file leaves
 * 16).
 */
#ifndef RTP_DECIMAL_H
#define RTP_DECIMAL_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* Eight ASCII digits at once (SWAR, as in fast_float): a test that all
 * eight bytes are '0'..'9', and their value. */
static inline int rtp_decimal_eight_digits(const char *p, uint64_t *v)
{
#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
    (void)p, (void)v;
    return 0; /* the byte loop does it all */
#endif
    uint64_t x;
    memcpy(&x, p, 8);
    if ((((x + 0x4646464646464646ull) | (x - 0x3030303030303030ull)) & 0x8080808080808080ull) != 0) return 0;
    x -= 0x3030303030303030ull;      /* little-endian: the first digit is the low byte */
    x = (x * 10) + (x >> 8);         /* pairs */
    x = (((x & 0x000000ff000000ffull) * 0x000f424000000064ull) +
         (((x >> 16) & 0x000000ff000000ffull) * 0x0000271000000001ull)) >> 32;
    *v = (uint32_t)x;
    return 1;
}

/* A run of digits appended to the significand w (sig counts them): eight
 * at a time, then one by one. Returns the first non-digit. */
static inline const char *rtp_decimal_digit_run(const char *p, uint64_t *w, size_t *sig)
{
    uint64_t v;
    unsigned d;
    while (rtp_decimal_eight_digits(p, &v)) {
        *w = *w * 100000000u + v;
        *sig += 8;
        p += 8;
    }
    while ((d = (unsigned)(unsigned char)*p - '0') < 10) {
        *w = *w * 10 + d;
        ++*sig;
        p++;
    }
    return p;
}

static inline const char *rtp_decimal_to_float(const char *p, float *out)
{
    /* 10^k for k in [-44, 44]: exact up to 10^22, correctly rounded beyond */
    static const double pow10[89] = {
        1e-44, 1e-43, 1e-42, 1e-41, 1e-40, 1e-39, 1e-38, 1e-37, 1e-36, 1e-35, 1e-34, 1e-33, 1e-32, 1e-31, 1e-30,
        1e-29, 1e-28, 1e-27, 1e-26, 1e-25, 1e-24, 1e-23, 1e-22, 1e-21, 1e-20, 1e-19, 1e-18, 1e-17, 1e-16, 1e-15,
        1e-14, 1e-13, 1e-12, 1e-11, 1e-10, 1e-9,  1e-8,  1e-7,  1e-6,  1e-5,  1e-4,  1e-3,  1e-2,  1e-1,  1e0,
        1e1,   1e2,   1e3,   1e4,   1e5,   1e6,   1e7,   1e8,   1e9,   1e10,  1e11,  1e12,  1e13,  1e14,  1e15,
        1e16,  1e17,  1e18,  1e19,  1e20,  1e21,  1e22,  1e23,  1e24,  1e25,  1e26,  1e27,  1e28,  1e29,  1e30,
        1e31,  1e32,  1e33,  1e34,  1e35,  1e36,  1e37,  1e38,  1e39,  1e40,  1e41,  1e42,  1e43,  1e44};
    const int neg = *p == '-';
    if (*p == '-' || *p == '+') p++;
    uint64_t w = 0;
    size_t sig = 0;      /* digits in w after its leading zeros; beyond 19, w has wrapped */
    ptrdiff_t scale = 0; /* decimal exponent: minus the digits after the point, plus the exponent */
    unsigned d;
    const char *digits = p;
    while (*p == '0') p++; /* leading zeros */
    p = rtp_decimal_digit_run(p, &w, &sig);
    int any = p > digits; /* digits seen in the significand */
    /* "0x...": strtof would read a hex float */
    if ((*p == 'x' || *p == 'X') && p == digits + 1 && *digits == '0') return NULL;
    if (*p == '.') {
        p++;
        const char *f = p;
        if (sig == 0) /* "0.000123": zeros before the first significant digit */
            while (*p == '0') p++;
        p = rtp_decimal_digit_run(p, &w, &sig);
        scale -= p - f;
        any |= p > f;
    }
    if (!any) return NULL;
    if (*p == 'e' || *p == 'E') {
        const char *q = p + 1;
        const int eneg = *q == '-';
        if (*q == '-' || *q == '+') q++;
        if ((unsigned)(unsigned char)*q - '0' < 10) {
            int e = 0;
            while ((d = (unsigned)(unsigned char)*q - '0') < 10) {
                if (e < 100000) e = e * 10 + (int)d;
                q++;
            }
            scale += eneg ? -e : e;
            p = q;
        }
        /* else ("1e", "1e+"): the number ends before the e, as strtof's does */
    }
    if (sig > 19) return NULL;
    if (w == 0) {
        *out = neg ? -0.0f : 0.0f;
        return p;
    }
    if (scale < -44 || scale > 44) return NULL;
    /* At most three roundings: w to double (exact below 2^53), the power of
     * ten (exact up to 10^22) and the product. */
    const double x = (double)w * pow10[scale + 44];
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    /* The 29 bits below float precision: 0x10000000 is a float tie. Within
     * 16 double ulps of a tie (the error is under 3.1 ulps), or outside the
     * normal floats, strtof decides. */
    const uint32_t low = (uint32_t)(bits & 0x1fffffffu);
    if (low - (0x10000000u - 16) <= 32 || !(x >= 0x1p-126 && x <= 0x1.fffffep127)) return NULL;
    *out = neg ? -(float)x : (float)x;
    return p;
}

#endif
