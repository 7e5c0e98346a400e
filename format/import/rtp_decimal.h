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
 * Why it is exact: w (< 2^53) and 10^k (k <= 22) are exact doubles, so w *
 * 10^k or w / 10^k is the correctly rounded double of the decimal value x
 * (Clinger's fast path). Rounding that double to float again gives the
 * float nearest x unless the double is exactly halfway between two floats:
 * every such midpoint is itself a double, so x and its double lie on the
 * same side of every midpoint but that one. Midpoints are declined. The
 * results are within [1e-22, 2^53 * 1e22], normal floats, so the midpoint
 * test is the low 29 bits of the double's significand being 1 followed by
 * zeros. tests/test_decimal.c checks it against strtof on edge cases and
 * millions of random strings.
 */
#ifndef RTP_DECIMAL_H
#define RTP_DECIMAL_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

static inline const char *rtp_decimal_to_float(const char *p, float *out)
{
    static const double pow10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                     1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
    const int neg = *p == '-';
    if (*p == '-' || *p == '+') p++;
    uint64_t w = 0;
    size_t sig = 0;   /* significant digits in w (leading zeros not counted) */
    int any = 0;      /* digits seen in the significand */
    ptrdiff_t scale = 0; /* decimal exponent: minus the digits after the point, plus the exponent */
    unsigned d;
    const char *digits = p;
    while ((d = (unsigned)(unsigned char)*p - '0') < 10) {
        w = w * 10 + d;
        sig += w != 0;
        any = 1;
        p++;
    }
    /* "0x...": strtof would read a hex float */
    if ((*p == 'x' || *p == 'X') && p == digits + 1 && *digits == '0') return NULL;
    if (*p == '.') {
        p++;
        while ((d = (unsigned)(unsigned char)*p - '0') < 10) {
            w = w * 10 + d;
            sig += w != 0;
            any = 1;
            scale--;
            p++;
        }
    }
    /* sig > 19 may have wrapped w: declined below, before w is used. */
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
    if (sig > 19 || w > ((uint64_t)1 << 53)) return NULL;
    if (w == 0) {
        *out = neg ? -0.0f : 0.0f;
        return p;
    }
    double x;
    if (scale >= 0 && scale <= 22) x = (double)w * pow10[scale];
    else if (scale < 0 && scale >= -22) x = (double)w / pow10[-scale];
    else return NULL;
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    if ((bits & 0x1fffffffu) == 0x10000000u) return NULL; /* a float tie: strtof decides */
    *out = neg ? -(float)x : (float)x;
    return p;
}

#endif
