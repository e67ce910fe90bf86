/* parse: option values and their messages. */
#include "helpers.h"

static void longs(void **state)
{
	(void)state;
	long v;
	char err[128];
	assert_int_equal(oyk_parse_long("12", 0, 20, &v, "-n", err, sizeof err), 0);
	assert_int_equal(v, 12);
	assert_int_equal(oyk_parse_long("21", 0, 20, &v, "-n", err, sizeof err), -1);
	assert_string_equal(err, "-n: 21 is outside [0, 20]");
	assert_int_equal(oyk_parse_long("1x", 0, 20, &v, "-n", err, sizeof err), -1);
	assert_string_equal(err, "-n: '1x' is not an integer");
	assert_int_equal(oyk_parse_long("", 0, 20, &v, "-n", err, sizeof err), -1);
	assert_int_equal(oyk_parse_long("99999999999999999999", 0, 20, &v, "-n",
					err, sizeof err), -1);
}

static void seeds(void **state)
{
	(void)state;
	uint64_t s;
	char err[128];
	assert_int_equal(oyk_parse_seed("18446744073709551615", &s, "--seed", err,
					sizeof err), 0);
	assert_true(s == UINT64_MAX);
	assert_int_equal(oyk_parse_seed("0x10", &s, "--seed", err, sizeof err), 0);
	assert_true(s == 16);
	assert_int_equal(oyk_parse_seed("-1", &s, "--seed", err, sizeof err), -1);
	assert_string_equal(err, "--seed: '-1' is not an unsigned integer");
	assert_int_equal(oyk_parse_seed("18446744073709551616", &s, "--seed", err,
					sizeof err), -1);
	assert_int_equal(oyk_parse_seed("010", &s, "--seed", err, sizeof err), 0);
	assert_true(s == 10);
	const char *bad[] = { " 5", "+5", "0x-1", "0x", "0x 1", "", "5 " };
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++)
		assert_int_equal(oyk_parse_seed(bad[i], &s, "--seed", err, sizeof err), -1);
}

static void reals(void **state)
{
	(void)state;
	double v;
	char err[128];
	assert_int_equal(oyk_parse_real("2.5", 0.002, 3600, &v, "--duration", err,
					sizeof err), 0);
	assert_true(v == 2.5);
	assert_int_equal(oyk_parse_real("0", 0.002, 3600, &v, "--duration", err,
					sizeof err), -1);
	assert_string_equal(err, "--duration: 0.0 is outside [0.002, 3600.0]");
	assert_int_equal(oyk_parse_real("nan", 0, 1, &v, "--x", err, sizeof err), -1);
	assert_string_equal(err, "--x: 'nan' is not a finite number");
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(longs),
		cmocka_unit_test(seeds),
		cmocka_unit_test(reals),
	};
	return cmocka_run_group_tests_name("cli", tests, NULL, NULL);
}
