/* export: filters from text, the tables' refusals, bounded steps, one
 * snapshot, CSV quoting, the card. (Values against the record, every
 * table x format, are in tests/cli/export.py.) */
#include <limits.h>
#include <sqlite3.h>
#include <unistd.h>

#include "helpers.h"

static char dir[64];

static int setup(void **state)
{
	(void)state;
	temp_dir_make(dir, "export");
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	return temp_dir_remove(dir);
}

/* A record of one run with n founders (fitness i / n) in one generation. */
static struct oyk_db *record(const char *name, int n)
{
	char path[128], err[600];
	snprintf(path, sizeof path, "%s/%s", dir, name);
	struct oyk_db *db = oyk_db_open(path, 0, err, sizeof err);
	assert_non_null(db);
	int64_t run = oyk_db_run_create(db, 42, 0, 15.0, 0, 100.0, err, sizeof err);
	assert_int_equal(run, 1);
	struct oyk_rng r;
	oyk_rng_seed(&r, 3);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	for (int i = 0; i < n; i++) {
		struct oyk_genome g;
		struct oyk_lineage l;
		assert_int_equal(oyk_genome_random(&g, &r, 0, &r, err, sizeof err), 0);
		g.has_fitness = 1;
		g.fitness = (double)i / n;
		snprintf(l.root_id, sizeof l.root_id, "%s", g.id);
		oyk_lineage_label(l.label, 0, g.id);
		l.born_generation = 0;
		assert_int_equal(oyk_db_genome_insert(db, run, &g, &l, 1.0, err,
						      sizeof err), 0);
	}
	assert_int_equal(oyk_db_generation_insert(db, run, 0, 1.0, 0.5, 2.0, err,
						  sizeof err), 0);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	return db;
}

static void filters_from_text(void **state)
{
	(void)state;
	struct oyk_export_filter f = { 0 };
	char err[300];
	assert_int_equal(oyk_export_filter_set(&f, "run", "7", err, sizeof err), 0);
	assert_int_equal(f.run, 7);
	assert_int_equal(oyk_export_filter_set(&f, "generation", "2:5", err, sizeof err), 0);
	assert_true(f.has_generation && f.generation_min == 2 && f.generation_max == 5);
	assert_int_equal(oyk_export_filter_set(&f, "generation", "3:", err, sizeof err), 0);
	assert_true(f.generation_min == 3 && f.generation_max == LONG_MAX);
	assert_int_equal(oyk_export_filter_set(&f, "generation", ":4", err, sizeof err), 0);
	assert_true(f.generation_min == LONG_MIN && f.generation_max == 4);
	assert_int_equal(oyk_export_filter_set(&f, "fitness", "0.5:1e1", err, sizeof err), 0);
	assert_true(f.has_fitness && f.fitness_min == 0.5 && f.fitness_max == 10.0);
	assert_int_equal(oyk_export_filter_set(&f, "fitness", "-1:", err, sizeof err), 0);
	assert_true(f.fitness_min == -1.0 && isinf(f.fitness_max));
	assert_int_equal(oyk_export_filter_set(&f, "lineage", "0-abcdef01", err, sizeof err), 0);
	assert_string_equal(f.lineage, "0-abcdef01");

	static const struct { const char *key, *value, *msg; } bad[] = {
		{ "run", "0", "run: '0' is not a run id" },
		{ "run", "-3", "is not a run id" },
		{ "run", "1x", "is not a run id" },
		{ "run", "", "is not a run id" },
		{ "generation", "5", "generation: '5' is not a range MIN:MAX" },
		{ "generation", ":", "an empty range" },
		{ "generation", "1:2:3", "not a range MIN:MAX" },
		{ "generation", "a:2", "not a range of whole numbers" },
		{ "generation", "1.5:2", "not a range of whole numbers" },
		{ "generation", "9:1", "MIN is above MAX" },
		{ "fitness", "2:1", "MIN is above MAX" },
		{ "fitness", "inf:", "not a range of numbers" },
		{ "fitness", "nan:1", "not a range of numbers" },
		{ "fitness", "1:x", "not a range of numbers" },
		/* strtod skips any leading white space: none is a number
		 * (found by tests/fuzz/fuzz_filter.c) */
		{ "fitness", " 1:2", "not a range of numbers" },
		{ "fitness", "\f1:2", "not a range of numbers" },
		{ "fitness", "1:\v2", "not a range of numbers" },
		{ "fitness", "\n1:", "not a range of numbers" },
		{ "fitness", ":\r2", "not a range of numbers" },
		{ "lineage", "", "empty label" },
		{ "colour", "red", "'colour' is not a filter" },
	};
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
		struct oyk_export_filter g = { 0 };
		err[0] = '\0';
		if (oyk_export_filter_set(&g, bad[i].key, bad[i].value, err,
					  sizeof err) != -1 ||
		    !strstr(err, bad[i].msg))
			fail_msg("%s=%s: '%s'", bad[i].key, bad[i].value, err);
	}
}

static void names(void **state)
{
	(void)state;
	static const char *const t[] = { "genomes", "generations",
		"populations", "lineage", "runs" };
	for (int i = 0; i < 5; i++) {
		assert_int_equal(oyk_export_table_of(t[i]), i);
		assert_string_equal(oyk_export_table_name(i), t[i]);
	}
	assert_int_equal(oyk_export_table_of("Genomes"), -1);
	assert_int_equal(oyk_export_format_of("parquet"), OYK_FORMAT_PARQUET);
	assert_int_equal(oyk_export_format_of("json"), -1);
	assert_string_equal(oyk_export_format_name(OYK_FORMAT_CSV), "csv");
}

static void tables_refuse_filters_they_lack(void **state)
{
	(void)state;
	struct oyk_db *db = record("refuse.db", 3);
	char err[300];
	struct oyk_export_filter f = { 0 };
	f.has_fitness = 1;
	f.fitness_max = 1;
	assert_null(oyk_export_new(db, OYK_TABLE_RUNS, OYK_FORMAT_JSONL, &f, err,
				   sizeof err));
	assert_string_equal(err, "the runs table has no fitness filter");
	assert_null(oyk_export_new(db, OYK_TABLE_GENERATIONS, OYK_FORMAT_CSV, &f,
				   err, sizeof err));
	struct oyk_export_filter l = { 0 };
	l.lineage = "x";
	assert_null(oyk_export_new(db, OYK_TABLE_POPULATIONS, OYK_FORMAT_CSV, &l,
				   err, sizeof err));
	assert_string_equal(err, "the populations table has no lineage filter");
	struct oyk_export *e = oyk_export_new(db, OYK_TABLE_LINEAGE,
					      OYK_FORMAT_CSV, &l, err, sizeof err);
	assert_non_null(e);
	oyk_export_free(e);
	oyk_db_close(db);
}

/* Run an export to its end; the number of steps that gave 1. */
static int drain(struct oyk_export *e, struct oyk_buf *out, size_t *largest)
{
	char err[300];
	int steps = 0, rc;
	*largest = 0;
	do {
		size_t before = out->len;
		rc = oyk_export_next(e, out, err, sizeof err);
		assert_true(rc >= 0);
		if (out->len - before > *largest)
			*largest = out->len - before;
		steps += rc;
	} while (rc);
	char again[300];
	assert_int_equal(oyk_export_next(e, out, again, sizeof again), 0);
	return steps;
}

static void bounded_steps_in_one_snapshot(void **state)
{
	(void)state;
	struct oyk_db *db = record("steps.db", 120); /* ~5 kB a genome */
	char err[300];
	struct oyk_export *e = oyk_export_new(db, OYK_TABLE_GENOMES,
					      OYK_FORMAT_JSONL, NULL, err,
					      sizeof err);
	assert_non_null(e);
	/* a writer adds a genome after the export was opened, before its
	 * first step (a server's producer thread may come to it late), and
	 * a checkpoint takes it into the database file: not in it, the
	 * snapshot is the opening's */
	char path[128];
	snprintf(path, sizeof path, "%s/steps.db", dir);
	sqlite3 *w;
	assert_int_equal(sqlite3_open(path, &w), SQLITE_OK);
	struct oyk_buf out = OYK_BUF_INIT;
	sqlite3_busy_timeout(w, 5000);
	assert_int_equal(sqlite3_exec(w, "INSERT INTO genomes SELECT "
				      "'ffffffffffffffffffffffffffffffff', run_id, "
				      "NULL, generation, 9, n_segments, n_joints, "
				      "genome_json, created_at FROM genomes LIMIT 1; "
				      "INSERT INTO lineage SELECT "
				      "'ffffffffffffffffffffffffffffffff', run_id, "
				      "root_id, label, 0 FROM lineage LIMIT 1",
				      NULL, NULL, NULL), SQLITE_OK);
	assert_int_equal(sqlite3_exec(w, "PRAGMA wal_checkpoint(PASSIVE)", NULL,
				      NULL, NULL), SQLITE_OK);
	sqlite3_close(w);
	size_t largest;
	int steps = drain(e, &out, &largest);
	assert_int_equal(oyk_export_rows(e), 120);
	assert_true(steps >= 5); /* 600 kB in steps of about 64 kB */
	assert_true(largest < 80000);
	size_t lines = 0;
	for (size_t i = 0; i < out.len; i++)
		lines += out.data[i] == '\n';
	assert_int_equal(lines, 120);
	assert_null(strstr(out.data, "ffffffffffffffffffffffffffffffff"));
	oyk_export_free(e);
	/* and the next export sees it */
	e = oyk_export_new(db, OYK_TABLE_GENOMES, OYK_FORMAT_CSV, NULL, err,
			   sizeof err);
	oyk_buf_reset(&out);
	drain(e, &out, &largest);
	assert_int_equal(oyk_export_rows(e), 121);
	assert_non_null(strstr(out.data, "\r\nffffffffffffffffffffffffffffffff,1,,"));
	oyk_export_free(e);
	oyk_buf_free(&out);
	oyk_db_close(db);
}

static void csv_quotes_what_needs_it(void **state)
{
	(void)state;
	struct oyk_db *db = record("csv.db", 2);
	char err[300];
	struct oyk_export *e = oyk_export_new(db, OYK_TABLE_GENOMES,
					      OYK_FORMAT_CSV, NULL, err,
					      sizeof err);
	struct oyk_buf out = OYK_BUF_INIT;
	size_t largest;
	drain(e, &out, &largest);
	assert_memory_equal(out.data, "id,run_id,parent_id,generation,fitness,"
			    "n_segments,n_joints,created_at,lineage,genome_json\r\n",
			    strlen("id,run_id,parent_id,generation,fitness,"
				   "n_segments,n_joints,created_at,lineage,"
				   "genome_json\r\n"));
	/* genome_json has commas and quotes: quoted, its quotes doubled */
	assert_non_null(strstr(out.data, ",\"{\"\"id\"\":\"\""));
	assert_non_null(strstr(out.data, "}\"\r\n"));
	oyk_export_free(e);
	oyk_buf_free(&out);
	oyk_db_close(db);
}

static void the_card(void **state)
{
	(void)state;
	struct oyk_db *db = record("card.db", 4);
	char err[300];
	struct oyk_buf out = OYK_BUF_INIT;
	assert_int_equal(oyk_export_card(db, &out, err, sizeof err), 0);
	assert_non_null(strstr(out.data, "| genomes | 4 | genome evaluated (4 "
			       "founders or fresh) |"));
	assert_non_null(strstr(out.data, "| generations | 1 |"));
	assert_non_null(strstr(out.data, "| parent_id | STRING, nullable |"));
	assert_non_null(strstr(out.data, "| 1 | 42 | 1970-01-01 00:01:40 | 1 | 4 | 15"));
	oyk_buf_free(&out);
	oyk_db_close(db);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(filters_from_text),
		cmocka_unit_test(names),
		cmocka_unit_test(tables_refuse_filters_they_lack),
		cmocka_unit_test(bounded_steps_in_one_snapshot),
		cmocka_unit_test(csv_quotes_what_needs_it),
		cmocka_unit_test(the_card),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
