/* meter: the embodiments' rows written by a thread of their own — a row
 * made and closed in order, with what it was given; a start never waits
 * for the record's lock (another writer holding it for a second), and its
 * row lands once the lock is let go; a row that cannot be made is said
 * to the failed callback with its session and grant; the rows a dead
 * server left open are closed when the meter starts. */
#include <pthread.h>
#include <sqlite3.h>
#include <time.h>

#include "helpers.h"
#include "site/siteint.h"

static double mono(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec / 1e9;
}

struct failures {
	pthread_mutex_t mu;
	int n;
	int64_t session;
	unsigned grant;
	char err[400];
};

static void failed(void *ctx, int64_t session, unsigned grant,
		   const char *err)
{
	struct failures *f = ctx;
	pthread_mutex_lock(&f->mu);
	f->n++;
	f->session = session;
	f->grant = grant;
	snprintf(f->err, sizeof f->err, "%s", err);
	pthread_mutex_unlock(&f->mu);
}

static int count(struct oyk_db *db, const char *sql)
{
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(db), sql, -1, &st,
					    NULL), SQLITE_OK);
	assert_int_equal(sqlite3_step(st), SQLITE_ROW);
	int n = sqlite3_column_int(st, 0);
	sqlite3_finalize(st);
	return n;
}

static void rows_in_order_and_never_waiting(void **state)
{
	(void)state;
	char dir[64], path[128], err[300];
	temp_dir_make(dir, "meter");
	snprintf(path, sizeof path, "%s/m.db", dir);
	struct oyk_db *db = oyk_db_open(path, OYK_DB_SHARED, err, sizeof err);
	assert_non_null(db);
	struct oyk_key_new k;
	assert_int_equal(oyk_key_add(db, "lab", -1, &k, err, sizeof err), 0);
	/* a row a dead server left open */
	struct oyk_embed_record r = { k.workspace_id, k.key_id, "dead", 0,
				      OYK_EMBED_TOP, "c0", "g0", "l0", 100.0 };
	assert_true(oyk_embed_record_start(db, &r, err, sizeof err) > 0);

	struct failures f = { PTHREAD_MUTEX_INITIALIZER, 0, 0, 0, "" };
	struct oyk_meter_opts o = { path, failed, NULL, &f };
	struct oyk_meter *m = oyk_meter_new(&o, err, sizeof err);
	assert_non_null(m);
	oyk_meter_flush(m);
	assert_int_equal(count(db, "SELECT count(*) FROM embed_sessions WHERE "
			       "agent_name = 'dead' AND end_reason = "
			       "'server-restart'"), 1);

	/* a row, its strings copied (the caller's go at once) */
	char name[16] = "agent-7", cid[16] = "e3-c", gid[40] = "g7";
	r = (struct oyk_embed_record){ k.workspace_id, k.key_id, name, 1,
				       OYK_EMBED_RANDOM, cid, gid, "l7", 200.0 };
	struct oyk_meter_row *row = oyk_meter_start(m, 7, 1, &r);
	assert_non_null(row);
	memset(name, 'x', sizeof name - 1);
	memset(cid, 'x', sizeof cid - 1);
	char why[16] = "fell";
	struct oyk_embed_end e = { 230.0, why, 1500, 3, 2.5, 30.0 };
	oyk_meter_end(m, row, &e);
	strcpy(why, "zzzz");
	oyk_meter_flush(m);
	assert_int_equal(count(db, "SELECT count(*) FROM embed_sessions WHERE "
			       "agent_name = 'agent-7' AND surface = 'sandbox' "
			       "AND body_source = 'random' AND creature_id = "
			       "'e3-c' AND genome_id = 'g7' AND started_at = 200 "
			       "AND ended_at = 230 AND end_reason = 'fell' AND "
			       "steps = 1500 AND skipped_steps = 3 AND distance "
			       "= 2.5 AND lifespan_s = 30"), 1);

	/* another writer holds the lock for a second: a start and an end
	 * are queued at once, and written once it lets go */
	sqlite3 *other;
	assert_int_equal(sqlite3_open(path, &other), SQLITE_OK);
	assert_int_equal(sqlite3_exec(other, "BEGIN IMMEDIATE", NULL, NULL,
				      NULL), SQLITE_OK);
	r.name = "held";
	double t0 = mono();
	row = oyk_meter_start(m, 8, 1, &r);
	e.reason = "released";
	oyk_meter_end(m, row, &e);
	double took = mono() - t0;
	print_message("  a start and an end behind a held lock: queued in "
		      "%.3f ms\n", took * 1e3);
	assert_true(took < 0.1);
	struct timespec second = { 1, 0 };
	nanosleep(&second, NULL);
	assert_int_equal(count(db, "SELECT count(*) FROM embed_sessions WHERE "
			       "agent_name = 'held'"), 0);
	assert_int_equal(sqlite3_exec(other, "COMMIT", NULL, NULL, NULL),
			 SQLITE_OK);
	sqlite3_close(other);
	oyk_meter_flush(m);
	assert_int_equal(count(db, "SELECT count(*) FROM embed_sessions WHERE "
			       "agent_name = 'held' AND end_reason = "
			       "'released'"), 1);
	uint64_t written, bad;
	oyk_meter_counts(m, &written, &bad);
	assert_int_equal(written, 4);
	assert_int_equal(bad, 0);
	assert_int_equal(f.n, 0);
	oyk_meter_free(m);
	oyk_db_close(db);
	temp_dir_remove(dir);
}

static void a_row_not_made_is_said(void **state)
{
	(void)state;
	/* a record that cannot be made (its folder is not there) */
	struct failures f = { PTHREAD_MUTEX_INITIALIZER, 0, 0, 0, "" };
	struct oyk_meter_opts o = { "/nonexistent/oyk/m.db", failed, NULL, &f };
	char err[300];
	struct oyk_meter *m = oyk_meter_new(&o, err, sizeof err);
	assert_non_null(m);
	struct oyk_embed_record r = { 1, 1, "a", 0, OYK_EMBED_TOP, "c", "g",
				      "l", 1.0 };
	struct oyk_meter_row *row = oyk_meter_start(m, 42, 3, &r);
	assert_non_null(row);
	oyk_meter_flush(m);
	assert_int_equal(f.n, 1);
	assert_int_equal(f.session, 42);
	assert_int_equal(f.grant, 3);
	assert_true(f.err[0] != '\0');
	/* its end is nothing to write */
	struct oyk_embed_end e = { 2.0, "released", 0, 0, 0, 1 };
	oyk_meter_end(m, row, &e);
	oyk_meter_flush(m);
	uint64_t written, bad;
	oyk_meter_counts(m, &written, &bad);
	assert_int_equal(written, 0);
	assert_int_equal(bad, 1);
	oyk_meter_free(m);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(rows_in_order_and_never_waiting),
		cmocka_unit_test(a_row_not_made_is_said),
	};
	return cmocka_run_group_tests_name("meter", tests, NULL, NULL);
}
