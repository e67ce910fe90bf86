/* rng: the generator against values from an independent implementation
 * (Python, from the published xoshiro256** and splitmix64 definitions). */
#include "helpers.h"

static void seed_zero_matches_splitmix64(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 0);
	assert_true(r.s[0] == 0xe220a8397b1dcdafULL);
	assert_true(r.s[1] == 0x6e789e6aa1b965f4ULL);
	assert_true(r.s[2] == 0x06c45d188009454fULL);
	assert_true(r.s[3] == 0xf88bb8a8724c81ecULL);
	assert_true(oyk_rng_u64(&r) == 0x99ec5f36cb75f2b4ULL);
	assert_true(oyk_rng_u64(&r) == 0xbf6e1f784956452aULL);
	assert_true(oyk_rng_u64(&r) == 0x1a5f849d4933e6e0ULL);
}

static void seed_42_sequence(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 42);
	assert_true(oyk_rng_u64(&r) == 0x15780b2e0c2ec716ULL);
	assert_true(oyk_rng_u64(&r) == 0x6104d9866d113a7eULL);
	oyk_rng_seed(&r, 42);
	assert_true(oyk_rng_uniform(&r) == 0.08386297105988216);
}

static void normal_is_box_muller(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 7);
	assert_near(oyk_rng_normal(&r), -0.2790239910251981, 1e-15);
}

static void copying_the_state_checkpoints_it(void **state)
{
	(void)state;
	struct oyk_rng a, b;
	oyk_rng_seed(&a, 123);
	for (int i = 0; i < 10; i++)
		oyk_rng_u64(&a);
	b = a;
	for (int i = 0; i < 100; i++)
		assert_true(oyk_rng_u64(&a) == oyk_rng_u64(&b));
}

static void below_stays_in_range_and_covers_it(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 1);
	int seen[3] = { 0, 0, 0 };
	for (int i = 0; i < 3000; i++) {
		uint64_t v = oyk_rng_below(&r, 3);
		assert_true(v < 3);
		seen[v]++;
	}
	for (int i = 0; i < 3; i++)
		assert_in_range(seen[i], 900, 1100);
	assert_true(oyk_rng_below(&r, 1) == 0);
}

static void uniform_and_normal_moments(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 99);
	double su = 0, sn = 0, sn2 = 0;
	const int n = 200000;
	for (int i = 0; i < n; i++) {
		double u = oyk_rng_uniform(&r);
		assert_true(u >= 0.0 && u < 1.0);
		su += u;
		double x = oyk_rng_normal(&r);
		sn += x;
		sn2 += x * x;
	}
	assert_near(su / n, 0.5, 0.005);
	assert_near(sn / n, 0.0, 0.01);
	assert_near(sn2 / n, 1.0, 0.02);
}

static void different_seeds_differ(void **state)
{
	(void)state;
	struct oyk_rng a, b;
	oyk_rng_seed(&a, 1);
	oyk_rng_seed(&b, 2);
	assert_true(oyk_rng_u64(&a) != oyk_rng_u64(&b));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(seed_zero_matches_splitmix64),
		cmocka_unit_test(seed_42_sequence),
		cmocka_unit_test(normal_is_box_muller),
		cmocka_unit_test(copying_the_state_checkpoints_it),
		cmocka_unit_test(below_stays_in_range_and_covers_it),
		cmocka_unit_test(uniform_and_normal_moments),
		cmocka_unit_test(different_seeds_differ),
	};
	return cmocka_run_group_tests_name("rng", tests, NULL, NULL);
}
