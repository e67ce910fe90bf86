/* brain: the controller against an independent computation (Python's
 * math.tanh over the fixture's weights). */
#include "helpers.h"

static void matches_the_reference_computation(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	const double obs[6] = { 0.1, -0.2, 0.3, 0.5, -0.1, 0.05 };
	double ctrl[OYK_JOINT_MAX] = { 9, 9, 9, 9, 9 };
	oyk_brain_act(&g, obs, ctrl);
	assert_near(ctrl[0], 0.07877434618405978, 1e-15);
	assert_near(ctrl[1], -0.2050721135477737, 1e-15);
	assert_near(ctrl[2], 0.0816764168504133, 1e-15);
	/* it writes one value per joint and no more */
	assert_near(ctrl[3], 9, 0);
	assert_near(ctrl[4], 9, 0);
}

static void outputs_stay_in_range(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	for (int h = 0; h < OYK_HIDDEN; h++)
		g.w0[h][0] = 1e6;
	for (int o = 0; o < 3; o++)
		g.b1[o] = o == 1 ? -1e6 : 1e6;
	const double obs[6] = { 1e3, 0, 0, 0, 0, 0 };
	double ctrl[3];
	oyk_brain_act(&g, obs, ctrl);
	for (int o = 0; o < 3; o++)
		assert_true(ctrl[o] >= -1.0 && ctrl[o] <= 1.0);
	assert_near(ctrl[1], -1.0, 0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(matches_the_reference_computation),
		cmocka_unit_test(outputs_stay_in_range),
	};
	return cmocka_run_group_tests_name("brain", tests, NULL, NULL);
}
