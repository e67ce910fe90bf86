/* bucket: a token bucket per address — a burst, then refusals that say
 * how long until the next token, refilled at the rate and never past the
 * burst; addresses apart; a table that stays its size whatever the
 * addresses sprayed at it; rate 0 limits nothing. Time is given, not
 * read, so every figure is exact. */
#include "helpers.h"

static void a_burst_then_the_rate(void **state)
{
	(void)state;
	struct oyk_buckets *b = oyk_buckets_new(2.0, 3, 64);
	assert_non_null(b);
	for (int i = 0; i < 3; i++)
		assert_true(oyk_buckets_take(b, "192.0.2.1", 10.0) == 0);
	/* empty: the next token in half a second */
	assert_true(oyk_buckets_take(b, "192.0.2.1", 10.0) == 0.5);
	assert_true(oyk_buckets_take(b, "192.0.2.1", 10.25) == 0.25);
	assert_true(oyk_buckets_take(b, "192.0.2.1", 10.5) == 0);
	/* another address has its own */
	assert_true(oyk_buckets_take(b, "192.0.2.2", 10.5) == 0);
	/* a long pause refills to the burst, not past it */
	for (int i = 0; i < 3; i++)
		assert_true(oyk_buckets_take(b, "192.0.2.1", 100.0) == 0);
	assert_true(oyk_buckets_take(b, "192.0.2.1", 100.0) > 0);
	uint64_t taken, refused;
	oyk_buckets_counts(b, &taken, &refused);
	assert_int_equal(taken, 8);
	assert_int_equal(refused, 3);
	oyk_buckets_free(b);
}

static void bounded_whatever_is_sprayed(void **state)
{
	(void)state;
	struct oyk_buckets *b = oyk_buckets_new(1.0, 1, 16);
	assert_non_null(b);
	assert_true(oyk_buckets_take(b, "2001:db8::1", 0.0) == 0);
	assert_true(oyk_buckets_take(b, "2001:db8::1", 0.0) > 0);
	/* a hundred thousand addresses: each gets its burst, the table
	 * keeps its size (ASan would see a write past it) */
	char addr[OYK_PEER_ADDR_MAX];
	for (int i = 0; i < 100000; i++) {
		snprintf(addr, sizeof addr, "2001:db8::%x:%x", i >> 16,
			 i & 0xffff);
		assert_true(oyk_buckets_take(b, addr, 0.001 * i) == 0);
	}
	/* the first was forgotten to make room: it comes back full, which
	 * gives no client more than a new address would */
	assert_true(oyk_buckets_take(b, "2001:db8::1", 100.0) == 0);
	oyk_buckets_free(b);
	oyk_buckets_free(NULL);
}

static void rate_zero_limits_nothing(void **state)
{
	(void)state;
	struct oyk_buckets *b = oyk_buckets_new(0, 1, 16);
	assert_non_null(b);
	for (int i = 0; i < 1000; i++)
		assert_true(oyk_buckets_take(b, "192.0.2.9", 0.0) == 0);
	assert_true(oyk_buckets_take(NULL, "192.0.2.9", 0.0) == 0);
	oyk_buckets_free(b);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(a_burst_then_the_rate),
		cmocka_unit_test(bounded_whatever_is_sprayed),
		cmocka_unit_test(rate_zero_limits_nothing),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
