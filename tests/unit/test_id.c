/* id: format of new ids, seeded reproducibility, validation. */
#include "helpers.h"

static void os_ids_are_uuid4_hex_and_unique(void **state)
{
	(void)state;
	char a[33], b[33], err[64];
	assert_int_equal(oyk_id_new(a, NULL, err, sizeof err), 0);
	assert_int_equal(oyk_id_new(b, NULL, err, sizeof err), 0);
	assert_int_equal(strlen(a), 32);
	assert_true(oyk_id_valid(a));
	assert_int_equal(a[12], '4');
	assert_non_null(strchr("89ab", a[16]));
	assert_string_not_equal(a, b);
}

static void seeded_ids_repeat(void **state)
{
	(void)state;
	struct oyk_rng r1, r2;
	oyk_rng_seed(&r1, 9);
	oyk_rng_seed(&r2, 9);
	char a[33], b[33], err[64];
	oyk_id_new(a, &r1, err, sizeof err);
	oyk_id_new(b, &r2, err, sizeof err);
	assert_string_equal(a, b);
	assert_true(oyk_id_valid(a));
}

static void validation(void **state)
{
	(void)state;
	assert_true(oyk_id_valid("0123456789abcdef0123456789abcdef"));
	assert_false(oyk_id_valid("0123456789ABCDEF0123456789abcdef"));
	assert_false(oyk_id_valid("0123456789abcdef0123456789abcde"));
	assert_false(oyk_id_valid("0123456789abcdef0123456789abcdef0"));
	assert_false(oyk_id_valid("0123456789abcdeg0123456789abcdef"));
	assert_false(oyk_id_valid(""));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(os_ids_are_uuid4_hex_and_unique),
		cmocka_unit_test(seeded_ids_repeat),
		cmocka_unit_test(validation),
	};
	return cmocka_run_group_tests_name("id", tests, NULL, NULL);
}
