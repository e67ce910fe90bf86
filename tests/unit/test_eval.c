/* eval: the fitness rule, determinism, samples and frames. */
#include <pthread.h>

#include <mujoco/mujoco.h>

#include "helpers.h"

/* The fixture's fitness with Debian's MuJoCo 2.2.2, recorded when the
 * rule was implemented, at the pinned density (100 kg/m³) and at MuJoCo's
 * default (1000, every record made before runs stored a density). A
 * change here means evaluation changed: every stored fitness would stop
 * being reproducible. */
#define G4_FITNESS 0.01488930938644187
#define G4_FITNESS_1000 0.002926404631502656

static void fixture_fitness_is_stable(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_result r1, r2;
	char err[300];
	assert_int_equal(oyk_eval_run(ev, &g, NULL, &r1, err, sizeof err), 0);
	assert_true(r1.fitness == G4_FITNESS);
	assert_int_equal(r1.steps, 7500);
	assert_false(r1.fell);
	assert_int_equal(oyk_eval_run(ev, &g, NULL, &r2, err, sizeof err), 0);
	assert_true(r1.fitness == r2.fitness);
	/* 0 means the pinned density; 1000 is the records of before */
	struct oyk_eval_opts o100 = { 0, 0, NULL, NULL, OYK_DENSITY, 0 };
	struct oyk_eval_opts o1000 = { 0, 0, NULL, NULL, OYK_DENSITY_LEGACY, 0 };
	assert_int_equal(oyk_eval_run(ev, &g, &o100, &r2, err, sizeof err), 0);
	assert_true(r2.fitness == G4_FITNESS);
	assert_int_equal(oyk_eval_run(ev, &g, &o1000, &r2, err, sizeof err), 0);
	assert_true(r2.fitness == G4_FITNESS_1000);
	assert_int_equal(r2.steps, 7500);
	oyk_evaluator_free(ev);
	oyk_evaluator_free(NULL);
}

/* --sustain goes on with the same simulation: the fitness is the same to
 * the bit, and a creature that stands still goes nowhere after 15 s. */
static void sustain_leaves_the_fitness(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_result r;
	char err[300];
	struct oyk_eval_opts o = { 0, 0, NULL, NULL, 0, OYK_SUSTAIN_SECS };
	assert_int_equal(oyk_eval_run(ev, &g, &o, &r, err, sizeof err), 0);
	assert_true(r.fitness == G4_FITNESS);
	assert_int_equal(r.steps, 7500);
	assert_int_equal(r.has_sustained, 1);
	assert_true(r.sustained_distance >= 0 && r.sustained_distance < 0.05);
	/* without it, no distance */
	assert_int_equal(oyk_eval_run(ev, &g, NULL, &r, err, sizeof err), 0);
	assert_int_equal(r.has_sustained, 0);
	/* a brain that never moves a joint: a statue, under a centimetre */
	memset(g.w1, 0, sizeof g.w1);
	memset(g.b1, 0, sizeof g.b1);
	assert_int_equal(oyk_eval_run(ev, &g, &o, &r, err, sizeof err), 0);
	assert_true(r.sustained_distance < 0.01);
	/* a fall ends the fitness, not the sustained part */
	for (int k = 0; k < g.n_segments; k++)
		g.seg[k].size[2] = 0.10;
	assert_int_equal(oyk_eval_run(ev, &g, &o, &r, err, sizeof err), 0);
	assert_true(r.fell);
	assert_int_equal(r.has_sustained, 1);
	oyk_evaluator_free(ev);
}

struct samples {
	long n;
	long steps[1000];
	double fitness_so_far[1000];
	int finals;
	double qx, x0, z;
	long stop_at;
};

static int collect(void *ctx, const struct oyk_eval_sample *s)
{
	struct samples *c = ctx;
	if (c->n == 0)
		c->x0 = s->d->qpos[0];
	if (c->n < 1000) {
		c->steps[c->n] = s->step;
		c->fitness_so_far[c->n] = s->fitness_so_far;
	}
	c->n++;
	c->finals += s->final;
	c->qx = s->d->qpos[0];
	c->z = s->d->qpos[2];
	return c->stop_at && s->step >= c->stop_at;
}

static void samples_at_60_hz(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_evaluator *ev = oyk_evaluator_new();
	static struct samples c;
	memset(&c, 0, sizeof c);
	struct oyk_eval_opts o = { 0, 60, collect, &c, 0, 0 };
	struct oyk_eval_result r;
	char err[300];
	assert_int_equal(oyk_eval_run(ev, &g, &o, &r, err, sizeof err), 0);
	/* t = 0, then k/60 s for k = 1..900: step ceil(k·500/60) */
	assert_int_equal(c.n, 901);
	for (long k = 0; k < 901; k++)
		assert_int_equal(c.steps[k], (k * 500 + 59) / 60);
	assert_int_equal(c.finals, 1);
	assert_true(c.fitness_so_far[900] == r.fitness);
	assert_true(r.fitness == G4_FITNESS); /* observing changes nothing */
	oyk_evaluator_free(ev);
}

static void a_fall_ends_it_at_half_credit(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	/* the known trap: a root half-height of 0.10 rests below 0.10 */
	for (int k = 0; k < g.n_segments; k++)
		g.seg[k].size[2] = 0.10;
	struct oyk_evaluator *ev = oyk_evaluator_new();
	static struct samples c;
	memset(&c, 0, sizeof c);
	struct oyk_eval_opts o = { 0, 60, collect, &c, 0, 0 };
	struct oyk_eval_result r;
	char err[300];
	assert_int_equal(oyk_eval_run(ev, &g, &o, &r, err, sizeof err), 0);
	assert_true(r.fell);
	assert_true(r.steps < 7500);
	assert_true(c.z < OYK_EARLY_TERM_Z);
	double gain = 0.5 * (c.qx - c.x0);
	assert_true(r.fitness == (gain > 0 ? gain : 0.0));
	assert_int_equal(c.finals, 1);
	assert_true(c.fitness_so_far[c.n - 1 < 1000 ? c.n - 1 : 999] == r.fitness);
	oyk_evaluator_free(ev);
}

static void duration_and_observer_stop(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_opts o = { 1.0, 0, NULL, NULL, 0, 0 };
	struct oyk_eval_result r;
	char err[300];
	assert_int_equal(oyk_eval_run(ev, &g, &o, &r, err, sizeof err), 0);
	assert_int_equal(r.steps, 500);
	static struct samples c;
	memset(&c, 0, sizeof c);
	c.stop_at = 100;
	struct oyk_eval_opts stop = { 0, 60, collect, &c, 0, 0 };
	assert_int_equal(oyk_eval_run(ev, &g, &stop, &r, err, sizeof err), -1);
	assert_string_equal(err, "stopped by observer");
	oyk_evaluator_free(ev);
}

static void *eval_thread(void *arg)
{
	struct oyk_genome *g = arg;
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_result r;
	char err[300];
	for (int i = 0; i < 3; i++) {
		if (oyk_eval_run(ev, g, NULL, &r, err, sizeof err))
			r.fitness = -1;
		if (i == 0)
			g->fitness = r.fitness;
		else if (g->fitness != r.fitness)
			g->fitness = -2;
	}
	oyk_evaluator_free(ev);
	return NULL;
}

static void threads_agree(void **state)
{
	(void)state;
	struct oyk_genome g[2];
	struct oyk_rng rng;
	oyk_rng_seed(&rng, 12);
	char err[300];
	oyk_genome_random(&g[0], &rng, 5, &rng, err, sizeof err);
	g[1] = g[0];
	pthread_t t[2];
	for (int i = 0; i < 2; i++)
		pthread_create(&t[i], NULL, eval_thread, &g[i]);
	for (int i = 0; i < 2; i++)
		pthread_join(t[i], NULL);
	assert_true(g[0].fitness >= 0);
	assert_true(g[0].fitness == g[1].fitness);
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_result r;
	assert_int_equal(oyk_eval_run(ev, &g[0], NULL, &r, err, sizeof err), 0);
	assert_true(r.fitness == g[0].fitness);
	oyk_evaluator_free(ev);
}

struct frame_ctx {
	const struct oyk_genome *g;
	struct oyk_buf b;
	int checked;
};

static int check_frame(void *ctx, const struct oyk_eval_sample *s)
{
	struct frame_ctx *f = ctx;
	if (s->step != 25 && !s->final)
		return 0;
	oyk_buf_reset(&f->b);
	oyk_frame_print(&f->b, f->g, NULL, s);
	json_error_t je;
	json_t *v = json_loads(f->b.data, 0, &je);
	assert_non_null(v);
	assert_near(json_number_value(json_object_get(v, "t")), s->t, 0.5e-4);
	assert_int_equal(json_integer_value(json_object_get(v, "generation")), 0);
	assert_string_equal(json_string_value(json_object_get(v, "creature_id")),
			    f->g->id);
	assert_true(json_number_value(json_object_get(v, "fitness_so_far")) ==
		    s->fitness_so_far);
	json_t *bodies = json_object_get(v, "bodies");
	assert_int_equal(json_array_size(bodies), 4);
	for (int k = 0; k < 4; k++) {
		json_t *b = json_array_get(bodies, (size_t)k);
		char id[16];
		snprintf(id, sizeof id, "seg_%d", k);
		assert_string_equal(json_string_value(json_object_get(b, "id")), id);
		json_t *pos = json_object_get(b, "pos"), *q = json_object_get(b, "quat"),
		       *size = json_object_get(b, "size");
		assert_int_equal(json_array_size(pos), 3);
		assert_int_equal(json_array_size(q), 4);
		for (int a = 0; a < 3; a++) {
			/* the documented precision, and no more digits */
			assert_true(fabs(json_number_value(json_array_get(pos,
				    (size_t)a)) - s->d->xpos[3 * (k + 1) + a]) <=
				    0.5e-4 + 1e-12);
			assert_true(json_number_value(json_array_get(size, (size_t)a)) ==
				    2 * f->g->seg[k].size[a]);
		}
		double n2 = 0;
		for (int a = 0; a < 4; a++) {
			double c = json_number_value(json_array_get(q, (size_t)a));
			assert_true(fabs(c - s->d->xquat[4 * (k + 1) + a]) <=
				    0.5e-5 + 1e-12);
			n2 += c * c;
		}
		assert_true(fabs(n2 - 1.0) < 4e-5);
	}
	json_decref(v);
	/* no number in the poses carries more than its decimals */
	const char *p = strstr(f->b.data, "\"pos\":[");
	assert_non_null(p);
	const char *dot = strchr(p, '.'), *end = dot + 1;
	while (*end >= '0' && *end <= '9')
		end++;
	assert_true(end - dot - 1 <= OYK_FRAME_POS_DECIMALS);
	f->checked++;
	return 0;
}

static void frames_have_the_stream_shape(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct frame_ctx f = { &g, OYK_BUF_INIT, 0 };
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_opts o = { 0, 60, check_frame, &f, 0, 0 };
	struct oyk_eval_result r;
	char err[300];
	assert_int_equal(oyk_eval_run(ev, &g, &o, &r, err, sizeof err), 0);
	assert_int_equal(f.checked, 2);
	oyk_buf_free(&f.b);
	oyk_evaluator_free(ev);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(fixture_fitness_is_stable),
		cmocka_unit_test(sustain_leaves_the_fitness),
		cmocka_unit_test(samples_at_60_hz),
		cmocka_unit_test(a_fall_ends_it_at_half_credit),
		cmocka_unit_test(duration_and_observer_stop),
		cmocka_unit_test(threads_agree),
		cmocka_unit_test(frames_have_the_stream_shape),
	};
	return cmocka_run_group_tests_name("eval", tests, NULL, NULL);
}
