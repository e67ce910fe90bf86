/* errors: the kinds callers decide by (base.h, enum oyk_error): a refused
 * embodiment, a filter a table cannot apply, a run that is not there, and
 * that every kind still reads as a failure. */
#include <sqlite3.h>

#include "helpers.h"

static void kinds_are_failures(void **state)
{
	(void)state;
	char err[64];
	int kinds[] = { OYK_E_FAIL, OYK_E_INPUT, OYK_E_MUJOCO, OYK_E_UNSTABLE,
			OYK_E_NOT_RECORD, OYK_E_FILTER, OYK_E_NOT_FOUND,
			OYK_E_DAMAGED, OYK_E_RECORD };
	for (size_t i = 0; i < sizeof kinds / sizeof *kinds; i++) {
		assert_true(kinds[i] < 0); /* `if (rc)` and `rc < 0` hold */
		for (size_t j = 0; j < i; j++)
			assert_int_not_equal(kinds[i], kinds[j]);
		assert_int_equal(oyk_errk(err, sizeof err, kinds[i], "k%zu", i),
				 kinds[i]);
	}
	assert_string_equal(err, "k8");
	assert_int_equal(oyk_errf(err, sizeof err, "plain"), OYK_E_FAIL);
}

static void a_refused_embodiment_is_input(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 5);
	struct oyk_biosphere_opts o = { .residents = 1, .rng = &r, .id_rng = &r };
	char err[400];
	struct oyk_biosphere *b = oyk_biosphere_new(&o, err, sizeof err);
	assert_non_null(b);
	assert_int_equal(oyk_biosphere_fill(b, 0, err, sizeof err), 0);
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_embodiment e = { "not a slot!", "", "", &g, 0, NULL, 0 };
	assert_int_equal(oyk_biosphere_embody(b, &e, 0, err, sizeof err),
			 OYK_E_INPUT);
	e.slot = "a1";
	assert_true(oyk_biosphere_embody(b, &e, 0, err, sizeof err) >= 0);
	assert_int_equal(oyk_biosphere_embody(b, &e, 0, err, sizeof err),
			 OYK_E_INPUT); /* taken */
	assert_string_equal(err, "slot 'a1' is taken");
	oyk_biosphere_free(b);
}

static void record_kinds(void **state)
{
	(void)state;
	struct oyk_export_filter f = { 0 };
	char err[200];
	f.genome = "0123456789abcdef0123456789abcdef";
	assert_int_equal(oyk_export_filter_check(OYK_TABLE_RUNS, &f, err,
						 sizeof err), OYK_E_FILTER);
	assert_string_equal(err, "the runs table has no genome filter");
	assert_int_equal(oyk_export_filter_check(OYK_TABLE_GENOMES, &f, err,
						 sizeof err), 0);
	char dir[64], path[128];
	temp_dir_make(dir, "kinds");
	snprintf(path, sizeof path, "%s/k.db", dir);
	struct oyk_db *db = oyk_db_open(path, 0, err, sizeof err);
	assert_non_null(db);
	struct oyk_buf out = OYK_BUF_INIT;
	assert_int_equal(oyk_tree_newick(db, 7, &out, err, sizeof err),
			 OYK_E_NOT_FOUND);
	assert_string_equal(err, "no run 7");
	oyk_buf_free(&out);
	oyk_db_close(db);
	temp_dir_remove(dir);
}

/* what a file is decides the kind an open fails with, and a record that
 * has no tables yet is told apart from a broken one */
static void open_kinds(void **state)
{
	(void)state;
	char dir[64], path[128], err[300];
	int kind = 1;
	temp_dir_make(dir, "open");
	snprintf(path, sizeof path, "%s/missing.db", dir);
	assert_null(oyk_db_open_kind(path, OYK_DB_READONLY, &kind, err,
				     sizeof err));
	assert_int_equal(kind, OYK_E_FAIL);

	snprintf(path, sizeof path, "%s/text.db", dir);
	FILE *fp = fopen(path, "w");
	assert_non_null(fp);
	for (int i = 0; i < 64; i++)
		fputs("this is no database at all, only text\n", fp);
	fclose(fp);
	assert_null(oyk_db_open_kind(path, OYK_DB_READONLY, &kind, err,
				     sizeof err));
	assert_int_equal(kind, OYK_E_NOT_RECORD);
	assert_non_null(strstr(err, "is not an oyk database (not SQLite)"));

	snprintf(path, sizeof path, "%s/other.db", dir);
	sqlite3 *h;
	assert_int_equal(sqlite3_open(path, &h), SQLITE_OK);
	assert_int_equal(sqlite3_exec(h, "CREATE TABLE t(x)", NULL, NULL,
				      NULL), SQLITE_OK);
	sqlite3_close(h);
	assert_null(oyk_db_open_kind(path, 0, &kind, err, sizeof err));
	assert_int_equal(kind, OYK_E_NOT_RECORD);

	/* an empty file opened read-only: ours to be made, no tables yet */
	snprintf(path, sizeof path, "%s/empty.db", dir);
	fp = fopen(path, "w");
	fclose(fp);
	struct oyk_db *db = oyk_db_open_kind(path, OYK_DB_READONLY, &kind, err,
					     sizeof err);
	assert_non_null(db);
	assert_int_equal(kind, 0);
	h = oyk_db_handle(db);
	sqlite3_stmt *st;
	assert_int_not_equal(sqlite3_prepare_v2(h, "SELECT * FROM genomes",
						-1, &st, NULL), SQLITE_OK);
	assert_int_equal(oyk_db_no_tables(h), 1);
	assert_int_not_equal(sqlite3_prepare_v2(h, "SELEC 1", -1, &st, NULL),
			     SQLITE_OK);
	assert_int_equal(oyk_db_no_tables(h), 0);
	oyk_db_close(db);
	temp_dir_remove(dir);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(kinds_are_failures),
		cmocka_unit_test(a_refused_embodiment_is_input),
		cmocka_unit_test(record_kinds),
		cmocka_unit_test(open_kinds),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
