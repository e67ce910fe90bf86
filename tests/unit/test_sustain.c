/* sustain: the World's persistence filter — a measure kept in the record
 * decides a candidate's first draw, in real time (the worker, which
 * remembers the record's measures before the first draw) as in batch; a
 * genome not measured yet is taken at once in real time and measured
 * by the worker, then judged by its measure; a fresh genome is taken as
 * drawn. */
#include <sqlite3.h>
#include <time.h>

#include "helpers.h"
#include "record/recordint.h"

#define STATUE "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa"
#define WALKER "bbbbbbbbbbbbbbbbbbbbbbbbbbbbbbbb"

/* A record with two measures: a statue and a walker. (The rows need no
 * genomes: this connection does not check the foreign keys.) */
static void record_with_measures(char dir[64], char path[128])
{
	char err[300];
	temp_dir_make(dir, "sustain");
	snprintf(path, 128, "%s/r.db", dir);
	struct oyk_db *db = oyk_db_open(path, OYK_DB_SHARED, err, sizeof err);
	assert_non_null(db);
	oyk_db_close(db);
	sqlite3 *h;
	assert_int_equal(sqlite3_open(path, &h), SQLITE_OK);
	assert_int_equal(sqlite3_exec(h,
		"INSERT INTO sustain VALUES ('" STATUE "', 15, 60, 100, 0.004, 1);"
		"INSERT INTO sustain VALUES ('" WALKER "', 15, 60, 100, 7.5, 2);"
		/* another S: not this filter's measure */
		"INSERT INTO sustain VALUES ('cccccccccccccccccccccccccccccccc', "
		"15, 90, 100, 9.0, 3);", NULL, NULL, NULL), SQLITE_OK);
	sqlite3_close(h);
}

static struct oyk_draw candidate(const char *id, enum oyk_draw_kind kind)
{
	struct oyk_draw d;
	memset(&d, 0, sizeof d);
	fixture_genome(&d.g);
	snprintf(d.g.id, sizeof d.g.id, "%s", id);
	d.kind = kind;
	d.density = 100.0;
	return d;
}

static void kept_measures_decide(int background)
{
	char dir[64], path[128], err[300];
	record_with_measures(dir, path);
	struct oyk_sustain_opts o = { .db_path = path, .background = background };
	struct oyk_sustain *s = oyk_sustain_new(&o, err, sizeof err);
	assert_non_null(s);
	double d = -1;
	struct oyk_draw c = candidate(STATUE, OYK_DRAW_LINEAGE);
	assert_false(oyk_sustain_check(s, &c, &d));
	assert_near(d, 0.004, 1e-12);
	c = candidate(WALKER, OYK_DRAW_TOP_QUARTILE);
	assert_true(oyk_sustain_check(s, &c, &d));
	assert_near(d, 7.5, 1e-12);
	long measured, known;
	oyk_sustain_counts(s, &measured, &known);
	assert_int_equal(measured, 0);
	assert_int_equal(known, 2); /* not the measure to 90 s */
	oyk_sustain_free(s);
	assert_int_equal(temp_dir_remove(dir), 0);
}

static void a_kept_measure_decides_in_batch(void **state)
{
	(void)state;
	kept_measures_decide(0);
}

static void a_kept_measure_decides_the_first_real_time_draw(void **state)
{
	(void)state;
	kept_measures_decide(1);
}

static void an_unknown_genome_is_taken_then_measured(void **state)
{
	(void)state;
	char dir[64], path[128], err[300];
	record_with_measures(dir, path);
	struct oyk_sustain_opts o = { .db_path = path, .background = 1 };
	struct oyk_sustain *s = oyk_sustain_new(&o, err, sizeof err);
	assert_non_null(s);
	struct oyk_draw c = candidate("dddddddddddddddddddddddddddddddd",
				      OYK_DRAW_LINEAGE);
	double d = 0;
	assert_true(oyk_sustain_check(s, &c, &d)); /* never waits */
	assert_true(d < 0);
	/* the worker measures it (about a second of CPU) */
	long measured = 0, known;
	for (int i = 0; i < 600 && measured == 0; i++) {
		struct timespec t = { 0, 50 * 1000 * 1000 };
		nanosleep(&t, NULL);
		oyk_sustain_counts(s, &measured, &known);
	}
	assert_int_equal(measured, 1);
	int keep = oyk_sustain_check(s, &c, &d);
	assert_true(d >= 0);
	assert_int_equal(keep, d >= OYK_SUSTAIN_MIN);
	/* a fresh genome is taken as drawn, never measured */
	c = candidate("eeeeeeeeeeeeeeeeeeeeeeeeeeeeeeee", OYK_DRAW_FRESH);
	assert_true(oyk_sustain_check(s, &c, &d));
	assert_true(d < 0);
	oyk_sustain_free(s);
	assert_int_equal(temp_dir_remove(dir), 0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(a_kept_measure_decides_in_batch),
		cmocka_unit_test(a_kept_measure_decides_the_first_real_time_draw),
		cmocka_unit_test(an_unknown_genome_is_taken_then_measured),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
