/* buf: growth, and the shortest exact real form. */
#include <float.h>
#include <math.h>

#include "helpers.h"

static void reals_are_shortest_and_exact(void **state)
{
	(void)state;
	char t[32];
	assert_string_equal(oyk_fmt_real(t, 0.1), "0.1");
	assert_string_equal(oyk_fmt_real(t, 1.0), "1.0");
	assert_string_equal(oyk_fmt_real(t, 0.0), "0.0");
	assert_string_equal(oyk_fmt_real(t, -0.0), "-0.0");
	assert_string_equal(oyk_fmt_real(t, -0.2), "-0.2");
	assert_string_equal(oyk_fmt_real(t, 1e22), "1e+22");
	assert_string_equal(oyk_fmt_real(t, 0.1 + 0.2), "0.30000000000000004");
	assert_string_equal(oyk_fmt_real(t, DBL_MAX), "1.7976931348623157e+308");
	assert_string_equal(oyk_fmt_real(t, 5e-324), "5e-324");
	assert_string_equal(oyk_fmt_real(t, NAN), "nan");
	assert_string_equal(oyk_fmt_real(t, 3600), "3600.0");
	assert_string_equal(oyk_fmt_real(t, 1e15), "1000000000000000.0");
	assert_string_equal(oyk_fmt_real(t, 1e16), "1e+16");
	assert_string_equal(oyk_fmt_real(t, 0.0001), "0.0001");
	assert_string_equal(oyk_fmt_real(t, 0.00001), "1e-05");
	assert_string_equal(oyk_fmt_real(t, -123.456), "-123.456");
	assert_string_equal(oyk_fmt_real(t, 2.5e-7), "2.5e-07");
}

static void reals_round_trip(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 5);
	char t[32];
	for (int i = 0; i < 100000; i++) {
		uint64_t bits = oyk_rng_u64(&r);
		double x;
		memcpy(&x, &bits, sizeof x);
		if (!isfinite(x))
			continue;
		assert_true(strtod(oyk_fmt_real(t, x), NULL) == x);
	}
}

static const char *fixed(double x, int d)
{
	static struct oyk_buf b = OYK_BUF_INIT;
	oyk_buf_reset(&b);
	oyk_buf_fixed(&b, x, d);
	return b.data;
}

/* the frames' fixed precision: rounded, trailing zeros dropped, one kept */
static void fixed_precision(void **state)
{
	(void)state;
	assert_string_equal(fixed(0.14526675543609086, 4), "0.1453");
	assert_string_equal(fixed(-0.14526675543609086, 5), "-0.14527");
	assert_string_equal(fixed(0.5, 4), "0.5");
	assert_string_equal(fixed(1.0, 5), "1.0");
	assert_string_equal(fixed(0.0, 4), "0.0");
	assert_string_equal(fixed(-0.00001, 4), "0.0"); /* never -0.0 */
	assert_string_equal(fixed(-0.00005001, 4), "-0.0001");
	assert_string_equal(fixed(12.34996, 4), "12.35");
	assert_string_equal(fixed(-14.99999, 4), "-15.0");
	assert_string_equal(fixed(3.0, 0), "3.0");
	assert_string_equal(fixed(299.99999999, 4), "300.0");
	assert_string_equal(fixed(1e300, 4), "1e+300"); /* as oyk_buf_real */
	/* every value of a sweep reads back within half a unit */
	for (int i = -20000; i <= 20000; i++) {
		double x = i * 0.000123457;
		assert_true(fabs(strtod(fixed(x, 4), NULL) - x) <= 0.5e-4 + 1e-12);
		assert_true(fabs(strtod(fixed(x, 5), NULL) - x) <= 0.5e-5 + 1e-12);
	}
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_buf_fixed(&b, 0.0, 4);
	oyk_buf_free(&b);
}

static void buffer_grows_and_resets(void **state)
{
	(void)state;
	struct oyk_buf b = OYK_BUF_INIT;
	for (int i = 0; i < 10000; i++)
		oyk_buf_printf(&b, "%d,", i % 10);
	assert_int_equal(b.len, 20000);
	assert_int_equal(b.data[b.len], '\0');
	assert_memory_equal(b.data, "0,1,2,", 6);
	oyk_buf_reset(&b);
	assert_int_equal(b.len, 0);
	assert_string_equal(b.data, "");
	oyk_buf_puts(&b, "ab");
	oyk_buf_append(&b, "cdef", 2);
	oyk_buf_real(&b, 0.5);
	assert_string_equal(b.data, "abcd0.5");
	oyk_buf_free(&b);
	assert_null(b.data);
	oyk_buf_free(&b); /* twice is fine */
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(reals_are_shortest_and_exact),
		cmocka_unit_test(reals_round_trip),
		cmocka_unit_test(buffer_grows_and_resets),
		cmocka_unit_test(fixed_precision),
	};
	return cmocka_run_group_tests_name("buf", tests, NULL, NULL);
}
