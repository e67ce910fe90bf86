/* sim: compiling from memory, errors contained, instability detected. */
#include <mujoco/mujoco.h>

#include "helpers.h"

static void bad_xml_is_an_error_not_a_crash(void **state)
{
	(void)state;
	char err[600];
	const char *xml = "<mujoco><worldbody><body><geom type=\"box\"/>"
			  "</body></worldbody></mujoco>";
	assert_null(oyk_sim_compile(xml, strlen(xml), err, sizeof err));
	assert_non_null(strstr(err, "mujoco cannot compile the model: "));
	assert_null(strchr(err, '\n'));
	assert_null(oyk_sim_compile("not xml", 7, err, sizeof err));
	assert_non_null(strstr(err, "mujoco cannot compile the model"));
}

static int raise_error(void *ctx)
{
	(void)ctx;
	mju_error("boom");
	return 0; /* not reached */
}

static int plain(void *ctx)
{
	return *(int *)ctx;
}

static void guard_turns_errors_into_returns(void **state)
{
	(void)state;
	char err[300];
	assert_int_equal(oyk_sim_guard(raise_error, NULL, err, sizeof err), -1);
	assert_string_equal(err, "mujoco error: boom");
	int v = 7;
	assert_int_equal(oyk_sim_guard(plain, &v, err, sizeof err), 7);
	/* and again: the guard unwinds cleanly */
	assert_int_equal(oyk_sim_guard(raise_error, NULL, err, sizeof err), -1);
}

static void non_finite_state_is_unstable(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_mjcf_creature(&b, &g, 0);
	char err[600];
	mjModel *m = oyk_sim_compile(b.data, b.len, err, sizeof err);
	assert_non_null(m);
	mjData *d = mj_makeData(m);
	mj_step(m, d);
	assert_null(oyk_sim_unstable(d));
	d->qvel[0] = NAN;
	mj_step(m, d);
	assert_string_equal(oyk_sim_unstable(d), "bad qvel");
	mj_resetData(m, d);
	assert_null(oyk_sim_unstable(d));
	d->qacc_warmstart[0] = NAN;
	d->qpos[3] = NAN;
	mj_step(m, d);
	assert_string_equal(oyk_sim_unstable(d), "bad qpos");
	mj_deleteData(d);
	mj_deleteModel(m);
	oyk_buf_free(&b);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(bad_xml_is_an_error_not_a_crash),
		cmocka_unit_test(guard_turns_errors_into_returns),
		cmocka_unit_test(non_finite_state_is_unstable),
	};
	return cmocka_run_group_tests_name("sim", tests, NULL, NULL);
}
