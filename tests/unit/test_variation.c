/* variation: founders and the §7 operators, their rates and constants. */
#include "helpers.h"

static void founders_are_valid_and_seeded(void **state)
{
	(void)state;
	struct oyk_rng r, r2;
	oyk_rng_seed(&r, 3);
	oyk_rng_seed(&r2, 3);
	char err[256];
	int counts[OYK_SEG_MAX + 1] = { 0 };
	for (int i = 0; i < 600; i++) {
		struct oyk_genome g, h;
		assert_int_equal(oyk_genome_random(&g, &r, 0, NULL, err, sizeof err), 0);
		assert_int_equal(oyk_genome_check(&g, err, sizeof err), 0);
		assert_int_equal(g.generation, 0);
		assert_string_equal(g.parent_id, "");
		assert_false(g.has_fitness);
		counts[g.n_segments]++;
		for (int k = 0; k < g.n_segments; k++)
			for (int a = 0; a < 3; a++)
				assert_true(g.seg[k].size[a] >= OYK_FOUNDER_SIZE_MIN &&
					    g.seg[k].size[a] <= OYK_FOUNDER_SIZE_MAX);
		/* same seed, same genome (the OS ids aside) */
		assert_int_equal(oyk_genome_random(&h, &r2, 0, NULL, err, sizeof err), 0);
		memcpy(h.id, g.id, sizeof h.id);
		assert_memory_equal(&g, &h, sizeof g);
	}
	for (int n = OYK_SEG_MIN; n <= OYK_SEG_MAX; n++)
		assert_in_range(counts[n], 110, 190);
}

static void segments_can_be_fixed(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 4);
	char err[256];
	struct oyk_genome g;
	for (int n = 3; n <= 6; n++) {
		assert_int_equal(oyk_genome_random(&g, &r, n, &r, err, sizeof err), 0);
		assert_int_equal(g.n_segments, n);
	}
	assert_int_equal(oyk_genome_random(&g, &r, 7, &r, err, sizeof err), -1);
	assert_string_equal(err, "segments: 7 is outside [3, 6]");
	assert_int_equal(oyk_genome_random(&g, &r, 2, &r, err, sizeof err), -1);
}

static void xavier_scale(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 5);
	struct oyk_genome g;
	char err[256];
	double s0 = 0, s1 = 0;
	long n0 = 0, n1 = 0;
	for (int i = 0; i < 400; i++) {
		oyk_genome_random(&g, &r, 6, &r, err, sizeof err);
		for (int h = 0; h < OYK_HIDDEN; h++)
			for (int j = 0; j < 8; j++, n0++)
				s0 += g.w0[h][j] * g.w0[h][j];
		for (int o = 0; o < 5; o++)
			for (int h = 0; h < OYK_HIDDEN; h++, n1++)
				s1 += g.w1[o][h] * g.w1[o][h];
	}
	assert_near(s0 / n0, 1.0 / 8, 0.01);  /* var = 1/fan_in, fan_in 8 */
	assert_near(s1 / n1, 1.0 / 16, 0.005); /* fan_in 16 */
}

static void child_identity(void **state)
{
	(void)state;
	struct oyk_genome p, c;
	fixture_genome(&p);
	p.generation = 41;
	p.has_fitness = 1;
	p.fitness = 3;
	struct oyk_rng r;
	oyk_rng_seed(&r, 6);
	char err[256];
	assert_int_equal(oyk_genome_mutate(&c, &p, &r, NULL, err, sizeof err), 0);
	assert_string_equal(c.parent_id, p.id);
	assert_string_not_equal(c.id, p.id);
	assert_int_equal(c.generation, 42);
	assert_false(c.has_fitness);
	p.generation = OYK_GENERATION_MAX;
	assert_int_equal(oyk_genome_mutate(&c, &p, &r, NULL, err, sizeof err), -1);
	assert_string_equal(err, "generation: 2147483646 has no successor");
}

static void ten_thousand_chained_mutations_stay_valid(void **state)
{
	(void)state;
	struct oyk_genome g, c;
	fixture_genome(&g);
	struct oyk_rng r;
	oyk_rng_seed(&r, 7);
	char err[256];
	struct oyk_buf b = OYK_BUF_INIT;
	int grew = 0, shrank = 0, sizes[OYK_SEG_MAX + 1] = { 0 };
	for (int i = 0; i < 10000; i++) {
		assert_int_equal(oyk_genome_mutate(&c, &g, &r, &r, err, sizeof err), 0);
		if (oyk_genome_check(&c, err, sizeof err))
			fail_msg("mutation %d: %s", i, err);
		grew += c.n_segments > g.n_segments;
		shrank += c.n_segments < g.n_segments;
		sizes[c.n_segments]++;
		/* and it survives the schema on the way through JSON */
		oyk_buf_reset(&b);
		oyk_genome_print(&b, &c, NULL);
		struct oyk_genome back;
		if (oyk_genome_parse(&back, b.data, b.len, err, sizeof err))
			fail_msg("mutation %d: %s", i, err);
		assert_memory_equal(&back, &c, sizeof c);
		g = c;
	}
	assert_int_equal(g.generation, 10000);
	/* add and remove each fire at ~2% when allowed */
	assert_in_range(grew, 80, 250);
	assert_in_range(shrank, 80, 250);
	for (int n = OYK_SEG_MIN; n <= OYK_SEG_MAX; n++)
		assert_true(sizes[n] > 0);
	oyk_buf_free(&b);
}

static void operator_rates_and_sigmas(void **state)
{
	(void)state;
	struct oyk_genome p, c;
	fixture_genome(&p);
	/* sizes far from the bounds, so clamping does not bias sigma */
	for (int k = 0; k < p.n_segments; k++)
		for (int a = 0; a < 3; a++)
			p.seg[k].size[a] = 0.3;
	struct oyk_rng r;
	oyk_rng_seed(&r, 8);
	char err[256];
	const int trials = 20000;
	long seg_changed = 0, axis_changed = 0, zeroed = 0, weights = 0;
	long topo = 0, jitter_n = 0;
	double size_ratio_var = 0, jitter_var = 0, bias_var = 0;
	long size_n = 0, bias_n = 0;
	for (int t = 0; t < trials; t++) {
		oyk_genome_mutate(&c, &p, &r, &r, err, sizeof err);
		if (c.n_segments != p.n_segments) {
			topo++;
			continue;
		}
		for (int k = 0; k < p.n_segments; k++) {
			if (memcmp(c.seg[k].size, p.seg[k].size, sizeof c.seg[k].size)) {
				seg_changed++;
				for (int a = 0; a < 3; a++) {
					double q = c.seg[k].size[a] / p.seg[k].size[a] - 1;
					/* skip clamped axes: only unclamped ones show sigma */
					if (c.seg[k].size[a] > OYK_SIZE_MIN &&
					    c.seg[k].size[a] < OYK_SIZE_MAX) {
						size_ratio_var += q * q;
						size_n++;
					}
				}
			}
			if (k && c.seg[k].axis != p.seg[k].axis)
				axis_changed++;
		}
		for (int h = 0; h < OYK_HIDDEN; h++)
			for (int i = 0; i < 6; i++) {
				weights++;
				double d = c.w0[h][i] - p.w0[h][i];
				if (c.w0[h][i] == 0.0 && p.w0[h][i] != 0.0)
					zeroed++;
				else if (fabs(d) < 0.5) { /* 4 sigma: leaves out most kicks */
					jitter_var += d * d;
					jitter_n++;
				}
			}
		for (int h = 0; h < OYK_HIDDEN; h++, bias_n++) {
			double d = c.b0[h] - p.b0[h];
			bias_var += d * d;
		}
	}
	long kept = trials - topo;
	/* topology changes: P(add or remove) = 1 - 0.98^2 */
	assert_near((double)topo / trials, 1 - 0.98 * 0.98, 0.006);
	/* size jitter: 5% of segments */
	assert_near((double)seg_changed / (kept * 4.0), 0.05, 0.004);
	assert_near(sqrt(size_ratio_var / size_n), OYK_SIZE_MUT_SIGMA, 0.01);
	/* axis resample: 3%, of which 2/3 land on a different axis */
	assert_near((double)axis_changed / (kept * 3.0), 0.03 * 2 / 3, 0.003);
	/* sparsity kick zeroes half of 1% of the weights (the fixture's
	 * zero weights excluded) */
	assert_near((double)zeroed / weights, 0.005, 0.001);
	assert_near(sqrt(jitter_var / jitter_n), OYK_BRAIN_WEIGHT_SIGMA, 0.003);
	assert_near(sqrt(bias_var / bias_n), OYK_BRAIN_WEIGHT_SIGMA, 0.002);
}

static void topology_change_rebuilds_the_brain(void **state)
{
	(void)state;
	struct oyk_genome p, c;
	fixture_genome(&p);
	struct oyk_rng r;
	oyk_rng_seed(&r, 9);
	char err[256];
	int seen = 0;
	for (int t = 0; t < 2000 && seen < 20; t++) {
		oyk_genome_mutate(&c, &p, &r, &r, err, sizeof err);
		if (c.n_segments == p.n_segments)
			continue;
		seen++;
		int in = oyk_genome_inputs(&c), nj = oyk_genome_joints(&c);
		/* a fresh Xavier brain: no weight is the parent's, plus a little
		 * noise; the unused tail of the arrays is zero */
		int same = 0;
		for (int h = 0; h < OYK_HIDDEN; h++)
			for (int i = 0; i < in && i < 6; i++)
				same += fabs(c.w0[h][i] - p.w0[h][i]) < 1e-9;
		assert_true(same < 3);
		for (int h = 0; h < OYK_HIDDEN; h++)
			for (int i = in; i < OYK_IN_MAX; i++)
				assert_true(c.w0[h][i] == 0.0);
		for (int o = nj; o < OYK_JOINT_MAX; o++)
			assert_true(c.b1[o] == 0.0);
		/* an added segment is a tail hinge of founder size */
		if (c.n_segments > p.n_segments) {
			const struct oyk_segment *s = &c.seg[c.n_segments - 1];
			assert_in_range(s->axis, 0, 2);
			for (int a = 0; a < 3; a++)
				assert_true(s->size[a] >= OYK_FOUNDER_SIZE_MIN &&
					    s->size[a] <= OYK_FOUNDER_SIZE_MAX);
		}
	}
	assert_int_equal(seen, 20);
}

static void sizes_stay_clamped(void **state)
{
	(void)state;
	struct oyk_genome g, c;
	fixture_genome(&g);
	for (int k = 0; k < g.n_segments; k++) {
		g.seg[k].size[0] = OYK_SIZE_MAX;
		g.seg[k].size[1] = OYK_SIZE_MIN;
	}
	struct oyk_rng r;
	oyk_rng_seed(&r, 10);
	char err[256];
	int at_max = 0, at_min = 0;
	for (int t = 0; t < 3000; t++) {
		oyk_genome_mutate(&c, &g, &r, &r, err, sizeof err);
		for (int k = 0; k < c.n_segments && k < g.n_segments; k++) {
			assert_true(c.seg[k].size[0] <= OYK_SIZE_MAX);
			assert_true(c.seg[k].size[1] >= OYK_SIZE_MIN);
			at_max += c.seg[k].size[0] == OYK_SIZE_MAX;
			at_min += c.seg[k].size[1] == OYK_SIZE_MIN;
		}
	}
	assert_true(at_max > 0 && at_min > 0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(founders_are_valid_and_seeded),
		cmocka_unit_test(segments_can_be_fixed),
		cmocka_unit_test(xavier_scale),
		cmocka_unit_test(child_identity),
		cmocka_unit_test(ten_thousand_chained_mutations_stay_valid),
		cmocka_unit_test(operator_rates_and_sigmas),
		cmocka_unit_test(topology_change_rebuilds_the_brain),
		cmocka_unit_test(sizes_stay_clamped),
	};
	return cmocka_run_group_tests_name("variation", tests, NULL, NULL);
}
