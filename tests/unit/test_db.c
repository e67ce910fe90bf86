/* db: schema and migrations, who may open what, rows in and out. */
#include <sqlite3.h>
#include <unistd.h>

#include "helpers.h"

static char dir[64];

static int setup(void **state)
{
	(void)state;
	temp_dir_make(dir, "db");
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	return temp_dir_remove(dir);
}

static const char *path(const char *name)
{
	static char p[128];
	snprintf(p, sizeof p, "%s/%s", dir, name);
	return p;
}

static int scalar(struct oyk_db *db, const char *sql)
{
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(db), sql, -1, &st, NULL), SQLITE_OK);
	assert_int_equal(sqlite3_step(st), SQLITE_ROW);
	int v = sqlite3_column_int(st, 0);
	sqlite3_finalize(st);
	return v;
}

static void create_then_reopen(void **state)
{
	(void)state;
	char err[600];
	struct oyk_db *db = oyk_db_open(path("a.db"), 0, err, sizeof err);
	assert_non_null(db);
	assert_int_equal(scalar(db, "PRAGMA user_version"), oyk_db_schema_version());
	/* §12's three, sqlite_sequence, populations, checkpoints,
	 * run_settings, lineage, lineage_best, trajectories, and the
	 * embedding API's workspaces, api_keys, embed_sessions, and the
	 * World's sustain measures */
	assert_int_equal(scalar(db, "SELECT count(*) FROM sqlite_master WHERE type = 'table'"), 14);
	oyk_db_close(db);
	db = oyk_db_open(path("a.db"), 0, err, sizeof err);
	assert_non_null(db); /* migrating twice is a no-op */
	assert_int_equal(scalar(db, "SELECT count(*) FROM sqlite_master WHERE type = 'table'"), 14);
	oyk_db_close(db);
	oyk_db_close(NULL);
}

static void who_may_open(void **state)
{
	(void)state;
	char err[600];
	assert_null(oyk_db_open(path("missing.db"), OYK_DB_READONLY, err, sizeof err));
	assert_non_null(strstr(err, "cannot open"));
	struct oyk_db *w = oyk_db_open(path("b.db"), 0, err, sizeof err);
	assert_non_null(w);
	/* a second writer is refused, readers are welcome */
	assert_null(oyk_db_open(path("b.db"), 0, err, sizeof err));
	assert_non_null(strstr(err, "is in use by another writer"));
	struct oyk_db *r = oyk_db_open(path("b.db"), OYK_DB_READONLY, err, sizeof err);
	assert_non_null(r);
	oyk_db_close(r);
	oyk_db_close(w);
	w = oyk_db_open(path("b.db"), 0, err, sizeof err);
	assert_non_null(w); /* the lock went with the first writer */
	oyk_db_close(w);

	FILE *f = fopen(path("text.db"), "w");
	fputs("plain text, long enough to be a header of some kind or other......"
	      "....................................................................", f);
	fclose(f);
	assert_null(oyk_db_open(path("text.db"), 0, err, sizeof err));
	assert_non_null(strstr(err, "is not an oyk database"));

	sqlite3 *h;
	sqlite3_open(path("other.db"), &h);
	sqlite3_exec(h, "CREATE TABLE t (x)", NULL, NULL, NULL);
	sqlite3_close(h);
	assert_null(oyk_db_open(path("other.db"), 0, err, sizeof err));
	assert_non_null(strstr(err, "is not an oyk database"));

	w = oyk_db_open(path("c.db"), 0, err, sizeof err);
	sqlite3_exec(oyk_db_handle(w), "PRAGMA user_version = 99", NULL, NULL, NULL);
	oyk_db_close(w);
	assert_null(oyk_db_open(path("c.db"), 0, err, sizeof err));
	assert_non_null(strstr(err, "has schema version 99; this oyk knows up to 8"));
	assert_null(oyk_db_open(path("c.db"), OYK_DB_READONLY, err, sizeof err));

	/* beside the writer: shared opens while it writes, makes a file the
	 * writer can then take, and leaves an old schema to the writer */
	struct oyk_db *s1 = oyk_db_open(path("s.db"), OYK_DB_SHARED, err, sizeof err);
	assert_non_null(s1); /* made, and migrated */
	assert_int_equal(scalar(s1, "PRAGMA user_version"), oyk_db_schema_version());
	w = oyk_db_open(path("s.db"), 0, err, sizeof err);
	assert_non_null(w); /* shared holds no writer's lock */
	struct oyk_db *s2 = oyk_db_open(path("s.db"), OYK_DB_SHARED, err, sizeof err);
	assert_non_null(s2);
	assert_int_equal(sqlite3_exec(oyk_db_handle(s2), "INSERT INTO workspaces "
				      "(name, tier, created_at) VALUES ('w', 'free', 0)",
				      NULL, NULL, NULL), SQLITE_OK);
	oyk_db_close(s2);
	sqlite3_exec(oyk_db_handle(w), "PRAGMA user_version = 4", NULL, NULL, NULL);
	assert_null(oyk_db_open(path("s.db"), OYK_DB_SHARED, err, sizeof err));
	assert_non_null(strstr(err, "in use by oyk-evolve, which upgrades it"));
	char restore[64];
	snprintf(restore, sizeof restore, "PRAGMA user_version = %d",
		 oyk_db_schema_version());
	sqlite3_exec(oyk_db_handle(w), restore, NULL, NULL, NULL);
	oyk_db_close(w);
	oyk_db_close(s1);
}

static void rows_round_trip(void **state)
{
	(void)state;
	char err[600];
	struct oyk_db *db = oyk_db_open(path("d.db"), 0, err, sizeof err);
	assert_non_null(db);
	int64_t run = oyk_db_run_create(db, UINT64_MAX - 1, 50, 2.5, 0, 1e9, err, sizeof err);
	assert_int_equal(run, 1);
	struct oyk_rng r;
	oyk_rng_seed(&r, 5);
	struct oyk_member m[3];
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	for (int i = 0; i < 3; i++) {
		oyk_genome_random(&m[i].g, &r, 0, &r, err, sizeof err);
		m[i].g.fitness = 1.0 / (i + 3);
		m[i].g.has_fitness = 1;
		memcpy(m[i].lineage.root_id, m[i].g.id, sizeof m[i].lineage.root_id);
		oyk_lineage_label(m[i].lineage.label, 0, m[i].g.id);
		m[i].lineage.born_generation = 0;
		m[i].origin = i ? OYK_ORIGIN_CHILD : OYK_ORIGIN_FOUNDER;
		assert_int_equal(oyk_db_genome_insert(db, run, &m[i].g, &m[i].lineage, 1e9, err, sizeof err), 0);
		assert_int_equal(oyk_db_population_insert(db, run, 0, i, m[i].g.id, m[i].g.fitness,
							  m[i].origin, err, sizeof err), 0);
	}
	assert_int_equal(oyk_db_generation_insert(db, run, 0, 1.0 / 3, 0.25, 1e9, err, sizeof err), 0);
	assert_int_equal(oyk_db_checkpoint_insert(db, run, 0, &r, err, sizeof err), 0);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	/* a duplicate generation is refused and leaves nothing behind */
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	assert_int_equal(oyk_db_generation_insert(db, run, 0, 1, 1, 1e9, err, sizeof err), -1);
	oyk_db_rollback(db);

	struct oyk_run_info ri;
	assert_int_equal(oyk_db_run_find(db, 0, &ri, err, sizeof err), 0);
	assert_int_equal(ri.run_id, 1);
	assert_true(ri.seed == UINT64_MAX - 1);
	assert_int_equal(ri.target, 50);
	assert_true(ri.duration == 2.5);
	assert_int_equal(ri.last_generation, 0);
	assert_true(ri.has_best && ri.best == 1.0 / 3);
	assert_int_equal(oyk_db_run_find(db, 2, &ri, err, sizeof err), -1);
	assert_non_null(strstr(err, "has no run 2"));

	struct oyk_member back[3];
	struct oyk_rng r2;
	assert_int_equal(oyk_db_population_load(db, run, 0, back, 3, &r2, err, sizeof err), 0);
	assert_memory_equal(&r, &r2, sizeof r);
	for (int i = 0; i < 3; i++) {
		assert_memory_equal(&back[i].g, &m[i].g, sizeof m[i].g);
		assert_string_equal(back[i].lineage.label, m[i].lineage.label);
		assert_int_equal(back[i].origin, m[i].origin);
	}
	/* asking for more members than the generation holds is an error */
	struct oyk_member more[4];
	assert_int_equal(oyk_db_population_load(db, run, 0, more, 4, &r2, err, sizeof err), -1);
	assert_non_null(strstr(err, "does not hold a whole population"));
	oyk_db_close(db);
}

static void tournament_favours_the_top(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 1);
	long top5 = 0, bottom = 0, n = 200000;
	for (long i = 0; i < n; i++) {
		int k = oyk_tournament(&r, OYK_POP_SIZE);
		assert_in_range(k, 0, OYK_POP_SIZE - 1);
		top5 += k < 5;
		bottom += k >= 15;
	}
	/* P(min of 3 uniform in 0..19 < 5) = 1 - (15/20)^3 = 0.578 (§7's
	 * "~58%"); P(min >= 15) = (5/20)^3 */
	assert_near((double)top5 / n, 1 - 0.75 * 0.75 * 0.75, 0.004);
	assert_near((double)bottom / n, 0.25 * 0.25 * 0.25, 0.002);
}

/* A trajectory the pool recorded, kept by the record and read back. */
static void pool_records_and_db_keeps_it(void **state)
{
	(void)state;
	char dir[64], path[128], err[400];
	temp_dir_make(dir, "traj");
	snprintf(path, sizeof path, "%s/t.db", dir);
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_eval_opts eo = { 1.0, 0, NULL, NULL, 0, 0 };
	struct oyk_pool *p = oyk_pool_new(2, &eo, err, sizeof err);
	assert_non_null(p);
	oyk_pool_record(p, 30);
	assert_int_equal(oyk_pool_submit(p, &g, NULL), 0);
	oyk_pool_record(p, 0);
	assert_int_equal(oyk_pool_submit(p, &g, NULL), 0);
	static struct oyk_pool_item a, b;
	assert_int_equal(oyk_pool_collect(p, &a, 1), 1);
	assert_int_equal(oyk_pool_collect(p, &b, 1), 1);
	assert_int_equal(a.rc, 0);
	assert_non_null(a.traj.blob.data);
	assert_int_equal(a.traj.n_samples, 31);
	assert_int_equal(a.traj.hz, 30);
	assert_null(b.traj.blob.data); /* recording was off for it */
	assert_true(a.g.fitness == b.g.fitness);
	/* an item recorded but never collected is freed with the pool */
	oyk_pool_record(p, 60);
	assert_int_equal(oyk_pool_submit(p, &g, NULL), 0);
	oyk_pool_free(p);

	struct oyk_db *db = oyk_db_open(path, 0, err, sizeof err);
	assert_non_null(db);
	int64_t run = oyk_db_run_create(db, 1, 1, 1.0, 0, 0, err, sizeof err);
	assert_true(run > 0);
	struct oyk_lineage l = { "", "0-x", 0 };
	memcpy(l.root_id, g.id, sizeof l.root_id);
	g.fitness = a.g.fitness;
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	assert_int_equal(oyk_db_genome_insert(db, run, &g, &l, 0, err, sizeof err), 0);
	assert_int_equal(oyk_db_trajectory_insert(db, run, 0, g.id, &a.traj, err,
						  sizeof err), 0);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	struct oyk_traj t = { 0 };
	struct oyk_traj_info info;
	assert_int_equal(oyk_db_trajectory_get(db, g.id, &t, &info, err,
					       sizeof err), 1);
	assert_int_equal(t.n, 31);
	assert_string_equal(info.sha256, a.traj.sha256);
	assert_string_equal(info.content_sha256, a.traj.sha256);
	assert_true(info.fitness == a.g.fitness);
	assert_true(info.traj_fitness == a.g.fitness);
	assert_int_equal(info.hz, 30);
	assert_int_equal(oyk_db_trajectory_get(db, "fedcba9876543210fedcba9876543210",
					       &t, &info, err, sizeof err), 0);
	oyk_traj_free(&t);
	oyk_buf_free(&a.traj.blob);
	oyk_db_close(db);
	temp_dir_remove(dir);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(create_then_reopen),
		cmocka_unit_test(pool_records_and_db_keeps_it),
		cmocka_unit_test(who_may_open),
		cmocka_unit_test(rows_round_trip),
		cmocka_unit_test(tournament_favours_the_top),
	};
	return cmocka_run_group_tests_name("db", tests, setup, teardown);
}
