/* pool: order kept, results equal to one thread's, bounded in flight. */
#include "helpers.h"

static void order_and_results(void **state)
{
	(void)state;
	enum { N = 9 };
	struct oyk_genome g[N];
	struct oyk_rng r;
	oyk_rng_seed(&r, 21);
	char err[300];
	double want[N];
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_opts o = { 2.0, 0, NULL, NULL, 0 };
	for (int i = 0; i < N; i++) {
		oyk_genome_random(&g[i], &r, 0, &r, err, sizeof err);
		struct oyk_eval_result res;
		assert_int_equal(oyk_eval_run(ev, &g[i], &o, &res, err, sizeof err), 0);
		want[i] = res.fitness;
	}
	oyk_evaluator_free(ev);

	struct oyk_pool *p = oyk_pool_new(3, &o, err, sizeof err);
	assert_non_null(p);
	static struct oyk_pool_item it;
	int next = 0, submitted = 0;
	while (submitted < N) {
		if (oyk_pool_full(p)) {
			assert_int_equal(oyk_pool_submit(p, &g[0], NULL), -1);
			assert_int_equal(oyk_pool_collect(p, &it, 1), 1);
			assert_ptr_equal(it.tag, &g[next]);
			assert_true(it.g.has_fitness && it.g.fitness == want[next]);
			next++;
			continue;
		}
		assert_int_equal(oyk_pool_submit(p, &g[submitted], &g[submitted]), 0);
		submitted++;
	}
	assert_int_equal(submitted - next, 8); /* 2·3 + 2 in flight at most */
	while (oyk_pool_collect(p, &it, 1)) {
		assert_ptr_equal(it.tag, &g[next]);
		assert_int_equal(it.rc, 0);
		assert_true(it.g.fitness == want[next]);
		next++;
	}
	assert_int_equal(next, N);
	assert_int_equal(oyk_pool_collect(p, &it, 0), 0);
	oyk_pool_free(p);
	oyk_pool_free(NULL);
}

static void freeing_with_work_left(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	char err[300];
	struct oyk_pool *p = oyk_pool_new(2, NULL, err, sizeof err);
	assert_non_null(p);
	for (int i = 0; i < 6; i++)
		assert_int_equal(oyk_pool_submit(p, &g, NULL), 0);
	oyk_pool_free(p); /* drops what has not started, joins the rest */
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(order_and_results),
		cmocka_unit_test(freeing_with_work_left),
	};
	return cmocka_run_group_tests_name("pool", tests, NULL, NULL);
}
