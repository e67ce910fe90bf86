/* verify: a record re-simulated genome by genome — every stored fitness
 * and trajectory reproduces; a fitness changed in the record is caught;
 * a sample is the size asked; one genome alone. */
#include <sqlite3.h>

#include "helpers.h"

static void make_record(const char *db)
{
	char err[400];
	struct oyk_evolve_opts o = {
		.db_path = db, .seeded = 1, .seed = 3, .generations = 2,
		.jobs = 2, .duration = 0.3, .record_hz = 30,
	};
	assert_int_equal(oyk_evolve(&o, err, sizeof err), 0);
}

/* verdicts over o: how many, how many ok; the first bad id in bad */
static long verify(const char *db, const struct oyk_verify_opts *o,
		   long *ok, char bad[OYK_ID_LEN + 1])
{
	char err[400];
	struct oyk_db *d = oyk_db_open(db, OYK_DB_READONLY, err, sizeof err);
	assert_non_null(d);
	struct oyk_verify *v = oyk_verify_new(d, o, err, sizeof err);
	assert_non_null(v);
	struct oyk_verify_result r;
	long n = 0;
	*ok = 0;
	bad[0] = '\0';
	int rc;
	while ((rc = oyk_verify_next(v, &r, err, sizeof err)) == 1) {
		n++;
		if (r.ok) {
			(*ok)++;
			assert_true(r.fitness_ok);
			assert_true(r.has_traj && r.stored_ok && r.replayed_ok);
			assert_int_equal(r.hz, 30);
			assert_string_equal(r.sha256, r.replayed_sha256);
		} else if (!bad[0]) {
			snprintf(bad, OYK_ID_LEN + 1, "%s", r.id);
		}
		struct oyk_buf b = OYK_BUF_INIT;
		oyk_verify_print(&b, &r);
		json_t *j = json_loadb(b.data, b.len, 0, NULL);
		assert_non_null(j); /* every verdict is a JSON object */
		json_decref(j);
		oyk_buf_free(&b);
	}
	assert_int_equal(rc, 0);
	assert_int_equal(n, oyk_verify_total(v));
	oyk_verify_free(v);
	oyk_db_close(d);
	return n;
}

static void a_record_reproduces_and_a_forgery_is_caught(void **state)
{
	(void)state;
	char dir[64], db[128], bad[OYK_ID_LEN + 1];
	temp_dir_make(dir, "verify");
	snprintf(db, sizeof db, "%s/v.db", dir);
	make_record(db);
	struct oyk_verify_opts all = { .jobs = 2 };
	long ok, n = verify(db, &all, &ok, bad);
	assert_true(n >= 20);
	assert_int_equal(ok, n);
	/* a sample of 5, drawn with a seed */
	struct oyk_verify_opts some = { .sample = 5, .seed = 9, .jobs = 1 };
	assert_int_equal(verify(db, &some, &ok, bad), 5);
	assert_int_equal(ok, 5);
	/* a fitness the simulation never gave */
	sqlite3 *h;
	assert_int_equal(sqlite3_open(db, &h), SQLITE_OK);
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_prepare_v2(h, "SELECT id FROM genomes ORDER BY "
					    "rowid LIMIT 1", -1, &st, NULL),
			 SQLITE_OK);
	assert_int_equal(sqlite3_step(st), SQLITE_ROW);
	char id[OYK_ID_LEN + 1];
	snprintf(id, sizeof id, "%s", (const char *)sqlite3_column_text(st, 0));
	sqlite3_finalize(st);
	char sql[200];
	snprintf(sql, sizeof sql, "UPDATE genomes SET fitness = fitness + 0.5 "
		 "WHERE id = '%s'", id);
	assert_int_equal(sqlite3_exec(h, sql, NULL, NULL, NULL), SQLITE_OK);
	sqlite3_close(h);
	assert_int_equal(verify(db, &all, &ok, bad), n);
	assert_int_equal(ok, n - 1);
	assert_string_equal(bad, id);
	/* the one genome alone */
	struct oyk_verify_opts one = { .genome = id, .jobs = 1 };
	assert_int_equal(verify(db, &one, &ok, bad), 1);
	assert_int_equal(ok, 0);
	temp_dir_remove(dir);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(a_record_reproduces_and_a_forgery_is_caught),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
