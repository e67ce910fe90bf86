/* evolve: a run's generations committed with their events and progress,
 * resumed to the same genomes as one unbroken run (ids aside), stopped
 * after the generation in flight, and the tournament's rule. */
#include <sqlite3.h>

#include "helpers.h"

struct seen {
	int events, generations;
	long last_generation;
	double best[8];
	volatile int *stop; /* set once generation stop_after is committed */
	long stop_after;
	json_int_t seed;    /* run_started's; -1 before it */
};

static int on_event(void *ctx, const char *json)
{
	struct seen *s = ctx;
	s->events++;
	json_error_t je;
	json_t *v = json_loads(json, 0, &je);
	if (!v)
		fail_msg("an event jansson cannot read (%s): %s", je.text, json);
	assert_true(json_is_string(json_object_get(v, "type")));
	if (!strcmp(json_string_value(json_object_get(v, "type")),
		    "run_started"))
		s->seed = json_integer_value(json_object_get(v, "seed"));
	json_decref(v);
	return 0;
}

static void on_progress(void *ctx, const struct oyk_progress *p)
{
	struct seen *s = ctx;
	if (p->generation >= 0 && p->generation < 8)
		s->best[p->generation] = p->best;
	s->generations++;
	s->last_generation = p->generation;
	if (s->stop && p->generation == s->stop_after)
		*s->stop = 1;
}

static struct oyk_evolve_opts opts_for(const char *db, struct seen *s,
				       long gens)
{
	struct oyk_evolve_opts o = {
		.db_path = db, .seeded = 1, .seed = 7, .generations = gens,
		.jobs = 2, .duration = 0.2, .event = on_event,
		.progress = on_progress, .ctx = s,
	};
	return o;
}

/* every genome's generation and fitness, in order (ids are the OS's) */
static char *fitnesses(const char *db)
{
	char err[300];
	struct oyk_db *d = oyk_db_open(db, OYK_DB_READONLY, err, sizeof err);
	assert_non_null(d);
	sqlite3 *h = oyk_db_handle(d);
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_prepare_v2(h, "SELECT generation, fitness FROM "
					    "genomes ORDER BY generation, "
					    "fitness", -1, &st, NULL),
			 SQLITE_OK);
	struct oyk_buf b = OYK_BUF_INIT;
	int n = 0;
	while (sqlite3_step(st) == SQLITE_ROW) {
		oyk_buf_printf(&b, "%d:", sqlite3_column_int(st, 0));
		oyk_buf_real(&b, sqlite3_column_double(st, 1));
		oyk_buf_puts(&b, "\n");
		n++;
	}
	sqlite3_finalize(st);
	oyk_db_close(d);
	assert_true(n >= 20);
	oyk_buf_append(&b, "", 1);
	return b.data;
}

static void a_run_and_its_resume(void **state)
{
	(void)state;
	char dir[64], one[128], two[128], err[400];
	temp_dir_make(dir, "evolve");
	snprintf(one, sizeof one, "%s/one.db", dir);
	snprintf(two, sizeof two, "%s/two.db", dir);
	struct seen a = { 0 }, b = { 0 };
	struct oyk_evolve_opts o = opts_for(one, &a, 3);
	assert_int_equal(oyk_evolve(&o, err, sizeof err), 0);
	assert_int_equal(a.generations, 3);
	assert_int_equal(a.last_generation, 2);
	assert_true(a.events >= 3);
	/* the best never gets worse: the elites are kept */
	assert_true(a.best[1] >= a.best[0] && a.best[2] >= a.best[1]);
	/* the same run in two goes: 2 generations, then resumed to 3 */
	o = opts_for(two, &b, 2);
	assert_int_equal(oyk_evolve(&o, err, sizeof err), 0);
	o = opts_for(two, &b, 3);
	o.resume = 1;
	assert_int_equal(oyk_evolve(&o, err, sizeof err), 0);
	assert_int_equal(b.generations, 3);
	char *fa = fitnesses(one), *fb = fitnesses(two);
	/* the same genomes, generation by generation, to the bit */
	assert_string_equal(fa, fb);
	free(fa);
	free(fb);
	/* resuming a finished run has nothing to do */
	struct seen c = { 0 };
	o = opts_for(two, &c, 3);
	o.resume = 1;
	assert_int_equal(oyk_evolve(&o, err, sizeof err), 0);
	assert_int_equal(c.generations, 0);
	temp_dir_remove(dir);
}

static void a_stop_ends_after_the_generation(void **state)
{
	(void)state;
	char dir[64], db[128], err[400];
	temp_dir_make(dir, "evolve-stop");
	snprintf(db, sizeof db, "%s/s.db", dir);
	volatile int stop = 0;
	struct seen s = { .stop = &stop, .stop_after = 1 };
	/* open-ended: only the stop ends it, after the generation in flight */
	struct oyk_evolve_opts o = opts_for(db, &s, 0);
	o.stop = &stop;
	assert_int_equal(oyk_evolve(&o, err, sizeof err), 0);
	assert_int_equal(s.last_generation, 1);
	assert_int_equal(s.generations, 2);
	/* and it resumes from there */
	struct seen r = { 0 };
	o = opts_for(db, &r, 4);
	o.resume = 1;
	assert_int_equal(oyk_evolve(&o, err, sizeof err), 0);
	assert_int_equal(r.last_generation, 3);
	temp_dir_remove(dir);
}

/* A seed from the OS has 53 bits: run_started and /api/runs give it as a
 * number that JavaScript, jq and jansson all read back exactly, to be
 * given to --seed again (a 64-bit one was past jansson's int64 one run in
 * two and came out rounded from JSON.parse). */
static void an_os_seed_reads_back_exactly(void **state)
{
	(void)state;
	char dir[64], db[128], err[400];
	temp_dir_make(dir, "evolve-seed");
	snprintf(db, sizeof db, "%s/s.db", dir);
	for (int k = 0; k < 4; k++) {
		volatile int stop = 0;
		struct seen s = { .stop = &stop, .stop_after = 0, .seed = -1 };
		struct oyk_evolve_opts o = opts_for(db, &s, 0);
		o.seeded = 0;
		o.stop = &stop;
		o.duration = 0.05;
		assert_int_equal(oyk_evolve(&o, err, sizeof err), 0);
		/* on_event has read it with jansson: no more than int64 */
		assert_true(s.seed >= 0 && s.seed < (json_int_t)1 << 53);
		/* the same seed in the record */
		struct oyk_db *d = oyk_db_open(db, OYK_DB_READONLY, err,
					       sizeof err);
		assert_non_null(d);
		sqlite3_stmt *st;
		assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(d), "SELECT "
				 "seed FROM runs ORDER BY id DESC LIMIT 1", -1,
				 &st, NULL), SQLITE_OK);
		assert_int_equal(sqlite3_step(st), SQLITE_ROW);
		assert_true(sqlite3_column_int64(st, 0) == s.seed);
		sqlite3_finalize(st);
		oyk_db_close(d);
	}
	temp_dir_remove(dir);
}

static void tournament_takes_the_lowest_of_three(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 1);
	int counts[20] = { 0 };
	for (int i = 0; i < 20000; i++) {
		int k = oyk_tournament(&r, 20);
		assert_true(k >= 0 && k < 20);
		counts[k]++;
	}
	/* P(k) = ((20-k)^3 - (19-k)^3) / 20^3: index 0 about 14%, 19 0.0125% */
	assert_true(counts[0] > 2400 && counts[0] < 3100);
	assert_true(counts[19] < 20);
	for (int k = 1; k < 20; k++)
		assert_true(counts[k] <= counts[k - 1] + 150);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(a_run_and_its_resume),
		cmocka_unit_test(a_stop_ends_after_the_generation),
		cmocka_unit_test(an_os_seed_reads_back_exactly),
		cmocka_unit_test(tournament_takes_the_lowest_of_three),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
