/* test_decimal.c - rtp_decimal_to_float (format/import/rtp_decimal.h), the
 * OBJ reader's number parser: wherever it gives a value it must be strtof's
 * value, bit for bit, and end where strtof ends; it may only decline. Edge
 * cases (float ties, the double-rounding trap, signed zeros, limits of the
 * fast path, malformed text) and a million random decimal strings, a
 * quarter of them printed just off float ties. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "rtp_decimal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static uint32_t f2u(float f)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    return u;
}

/* 1 when the fast path took s (value and end checked against strtof), 0
 * when it declined. A difference fails the test naming the string. */
/* The parser may read 8 bytes past the number: a padded copy. */
static const char *padded(const char *text)
{
    static char buf[256];
    memset(buf, 0, sizeof buf);
    snprintf(buf, sizeof buf - 16, "%s", text);
    return buf;
}

static int check(const char *text)
{
    float got = 0;
    const char *s = padded(text);
    const char *end = rtp_decimal_to_float(s, &got);
    if (!end) return 0;
    char *se;
    float want = strtof(s, &se);
    if (f2u(got) != f2u(want) || end != se)
        print_error("'%s': fast %.9g (0x%08x) ending at %td, strtof %.9g (0x%08x) ending at %td\n", s, (double)got,
                    f2u(got), end - s, (double)want, f2u(want), se - s);
    assert_int_equal(f2u(got), f2u(want));
    assert_ptr_equal(end, se);
    return 1;
}

static void test_decimal_edge_cases(void **state)
{
    (void)state;
    static const char *const taken[] = {
        "0", "-0", "+0", "0.0", "-0.0", "0e0", "-0e-999", "00000", ".5", "-.5", "5.", "+5.", "1e5", "1E5",
        "1e+5", "1e-5", "1.e3", "123456789", "-0.997175157", "0.00697630085", "1.5e-21", "9007199254740992",
        "9007199254740991", "1e22", "1e-22", "4503599627370497e-22", "34028234e22", "117549435e-22",
        "0.1", "0.2", "0.3", "3.14159265358979", "2.71828182845904",
        "16777216", "16777218", "33554436", /* floats */
        "1e23", "1e-23", "1.5e-22", "3.4028234e38", "1e38", "1e-37", "5.70352543e-21", "-2.27740352e-20",
        "9007199254740993", "1234567890123456789", "1.234567890123456789e-25", /* past the exact fast path */
        "1 2", "1\n", "1#c", "1\\\n", "1\r\n", "7x", "1.5.3", "1e5e5", "00x1", "1e", "1e+", "1e-", "1E", "2.5e+x", /* ends early: strtof's end too */
    };
    for (size_t i = 0; i < sizeof taken / sizeof taken[0]; i++) {
        if (!check(taken[i])) print_error("declined '%s'\n", taken[i]);
        assert_true(check(taken[i]));
    }
    /* Declined: not of the form, or not decidable in double arithmetic. */
    static const char *const declined[] = {
        "", "-", "+", "--1", ".", "-.", "e5", ".e5", "inf", "nan", "-inf", "infinity", "NaN",
        "0x10", "-0x1p3", "0X1A", "0xg", /* hex: strtof reads on past the 0 */
        "x", " 1", /* no leading blanks: the caller skips them */
        "16777217",                  /* 2^24 + 1: exactly between two floats */
        "16777219", "33554434",       /* more ties */
        "12345678901234567890",      /* 20 significant digits */
        "1.0000000000000000000001",  /* 23 */
        "1e39", "3.5e38", "1e-39", "1.17549435e-38", "1e-45", /* not a normal float */
        "1e45", "1e-45", "1e400", "1e-400", "123e99999999999999999999", /* scale beyond 10^+-44 */
    };
    for (size_t i = 0; i < sizeof declined / sizeof declined[0]; i++) {
        float f;
        if (rtp_decimal_to_float(padded(declined[i]), &f)) print_error("took '%s'\n", declined[i]);
        assert_null(rtp_decimal_to_float(padded(declined[i]), &f));
    }
    /* Eight digits at a time, in every position. */
    assert_true(check("12345678"));
    assert_true(check("1234567890123456789"));
    assert_true(check("0.1234567812345678"));
    assert_true(check("-98765432.1234567"));
    assert_true(check("12345678.e3"));
    assert_true(check("1234567a"));
    assert_true(check("123456789 1"));
    /* Leading zeros are not significant digits. */
    assert_true(check("0000000000000000000000000001.5"));
    assert_true(check("0.000000000000000012345"));
    /* The double-rounding trap: decimals just off a float tie whose nearest
     * double is the tie itself. Each must be declined or exact. */
    char buf[64];
    for (uint32_t u = 0x4b800000u; u < 0x4b800000u + 4096; u++) { /* [2^24, 2^24 + 8192) */
        float lo;
        memcpy(&lo, &u, 4);
        const double mid = (double)lo + 1.0;
        for (int digits = 8; digits <= 17; digits++) {
            snprintf(buf, sizeof buf, "%.*g", digits, mid);
            check(buf);
            snprintf(buf, sizeof buf, "%.*f", digits - 8, mid + 1e-9);
            check(buf);
        }
    }
}

/* splitmix64 */
static uint64_t next(uint64_t *s)
{
    uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

static void test_decimal_random(void **state)
{
    (void)state;
    uint64_t seed = 42;
    char buf[96];
    size_t taken_9g = 0, total_9g = 0, taken = 0, total = 0;
    for (int i = 0; i < 1000000; i++) {
        const uint64_t r = next(&seed);
        switch (i % 4) {
        case 0: { /* a float as exporters print it */
            uint32_t u = (uint32_t)r;
            float f;
            memcpy(&f, &u, 4);
            if (!isfinite(f) || fabsf(f) > 1e15f || (f != 0 && fabsf(f) < 1e-12f)) f = (float)((double)(r >> 11) * 0x1p-53 * 200 - 100);
            static const char *const fmts[] = {"%.9g", "%.6f", "%.8e", "%.7g", "%g", "%.3f"};
            const char *fmt = fmts[(r >> 40) % 6];
            snprintf(buf, sizeof buf, fmt, (double)f);
            int t = check(buf);
            if (fmt[2] == '9') taken_9g += t, total_9g++;
            taken += t;
            total++;
            break;
        }
        case 1: { /* random digits, point and exponent */
            char *p = buf;
            if (r & 1) *p++ = r & 2 ? '-' : '+';
            const int nd = 1 + (int)((r >> 2) % 22), dot = (int)((r >> 8) % (unsigned)(nd + 2)) - 1;
            uint64_t d = next(&seed);
            for (int k = 0; k < nd; k++) {
                if (k == dot) *p++ = '.';
                *p++ = (char)('0' + (d % 10));
                d = d / 10 ? d / 10 : next(&seed);
            }
            if ((r >> 20) & 1) p += snprintf(p, 16, "e%d", (int)((r >> 24) % 81) - 40);
            *p = 0;
            taken += check(buf);
            total++;
            break;
        }
        case 2: { /* near float ties: a double tie printed short, nudged */
            uint32_t u = (uint32_t)(r % 0x7f000000u);
            float lo;
            memcpy(&lo, &u, 4);
            const double mid = ((double)lo + (double)nextafterf(lo, INFINITY)) / 2;
            snprintf(buf, sizeof buf, "%.*g", 6 + (int)((r >> 32) % 12), mid);
            taken += check(buf);
            total++;
            break;
        }
        default: { /* a double's shortest text */
            const double x = (double)(r >> 11) * 0x1p-53 * pow(10, (double)((int)((r >> 3) % 40) - 20));
            snprintf(buf, sizeof buf, "%.17g", x);
            taken += check(buf);
            snprintf(buf, sizeof buf, "%.15g", x);
            taken += check(buf);
            total += 2;
        }
        }
    }
    /* What OBJ writers print (%.9g of floats) takes the fast path. */
    print_message("fast path took %zu of %zu random strings, %zu of %zu %%.9g floats\n", taken, total, taken_9g,
                  total_9g);
    assert_true(taken_9g * 100 >= total_9g * 99);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_decimal_edge_cases),
        cmocka_unit_test(test_decimal_random),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
