/* api: the REST answers over a record prepared with the library, and the
 * server's live state. */
#include <sqlite3.h>
#include <unistd.h>

#include "helpers.h"

static char dir[64];

static int setup(void **state)
{
	(void)state;
	snprintf(dir, sizeof dir, "/tmp/oyk-test-api-XXXXXX");
	assert_non_null(mkdtemp(dir));
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	char cmd[128];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	return system(cmd);
}

static const char *path(const char *name)
{
	static char p[128];
	snprintf(p, sizeof p, "%s/%s", dir, name);
	return p;
}

/* ---- the record ---- */

#define R1_GENOMES 5  /* run 1: 3 founders, 2 children; generations 0, 1 */
#define R1_FOUNDERS 3
#define R2_GENOMES 12 /* run 2: 4 founders, 8 children; generations 0..2 */
#define R2_FOUNDERS 4

/* What prepare() wrote of run 2. */
struct stored {
	struct oyk_genome g;
	char label[32];
};

struct record {
	int64_t run1, run2;
	struct stored r2[R2_GENOMES];
	struct oyk_rng rng;
};

/* Add one genome: a founder (parent NULL), or a child of root. */
static void add_genome(struct oyk_db *db, int64_t run, struct oyk_rng *r,
		       const struct oyk_genome *root, long long generation,
		       double fitness, struct stored *out)
{
	char err[600];
	struct oyk_genome g;
	struct oyk_lineage l;
	assert_int_equal(oyk_genome_random(&g, r, 0, r, err, sizeof err), 0);
	if (root) {
		snprintf(g.parent_id, sizeof g.parent_id, "%s", root->id);
		g.generation = generation;
		snprintf(l.root_id, sizeof l.root_id, "%s", root->id);
	} else {
		snprintf(l.root_id, sizeof l.root_id, "%s", g.id);
	}
	oyk_lineage_label(l.label, 0, l.root_id);
	l.born_generation = generation;
	g.has_fitness = 1;
	g.fitness = fitness;
	assert_int_equal(oyk_db_genome_insert(db, run, &g, &l, 1.0, err,
					      sizeof err), 0);
	if (out) {
		out->g = g;
		snprintf(out->label, sizeof out->label, "%s", l.label);
	}
}

static void add_generation(struct oyk_db *db, int64_t run, long gen,
			   double best, double mean, struct oyk_rng *r)
{
	char err[600];
	assert_int_equal(oyk_db_generation_insert(db, run, gen, best, mean, 2.0,
						  err, sizeof err), 0);
	assert_int_equal(oyk_db_checkpoint_insert(db, run, gen, r, err,
						  sizeof err), 0);
}

/* Run 1, then run 2 (the latest). Run 1's fitness is higher than any of
 * run 2's, so /api/lineage must keep to run 2. Run 2's fitnesses are
 * (7i mod 12) + 0.25: all distinct. The writer is left open. */
static struct oyk_db *prepare(const char *file, struct record *rec)
{
	char err[600];
	memset(rec, 0, sizeof *rec);
	struct oyk_db *db = oyk_db_open(file, 0, err, sizeof err);
	assert_non_null(db);
	oyk_rng_seed(&rec->rng, 11);
	struct oyk_rng *r = &rec->rng;
	rec->run1 = oyk_db_run_create(db, 1, 0, 15.0, 0, 0.0, err, sizeof err);
	assert_int_equal(rec->run1, 1);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	struct stored f1[R1_FOUNDERS];
	for (int i = 0; i < R1_FOUNDERS; i++)
		add_genome(db, rec->run1, r, NULL, 0, 50.0 + i, &f1[i]);
	add_generation(db, rec->run1, 0, 52.0, 51.0, r);
	for (int i = 0; i < R1_GENOMES - R1_FOUNDERS; i++)
		add_genome(db, rec->run1, r, &f1[i].g, 1, 60.0 + i, NULL);
	add_generation(db, rec->run1, 1, 61.0, 55.5, r);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);

	rec->run2 = oyk_db_run_create(db, 2, 0, 15.0, 0, 0.0, err, sizeof err);
	assert_int_equal(rec->run2, 2);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	for (int i = 0; i < R2_GENOMES; i++) {
		double fit = (7 * i) % 12 + 0.25;
		if (i < R2_FOUNDERS)
			add_genome(db, rec->run2, r, NULL, 0, fit, &rec->r2[i]);
		else
			add_genome(db, rec->run2, r, &rec->r2[i % R2_FOUNDERS].g,
				   i < 8 ? 1 : 2, fit, &rec->r2[i]);
		if (i == R2_FOUNDERS - 1)
			add_generation(db, rec->run2, 0, 9.25, 4.5, r);
		if (i == 7)
			add_generation(db, rec->run2, 1, 10.25, 5.125, r);
	}
	add_generation(db, rec->run2, 2, 11.25, 6.0625, r);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	return db;
}

/* ---- answers ---- */

static struct oyk_live live0;

/* GET path?query; the status must be want; the answer parsed. */
static json_t *get(struct oyk_api *a, const char *p, const char *query,
		   const struct oyk_live *live, int want)
{
	struct oyk_buf out = OYK_BUF_INIT;
	oyk_buf_puts(&out, "left over from before");
	int status = oyk_api_get(a, p, query, live ? live : &live0, &out);
	if (status != want)
		fail_msg("GET %s?%s: %d %s, expected %d", p, query ? query : "",
			 status, out.data, want);
	assert_int_equal(strlen(out.data), out.len);
	assert_null(strchr(out.data, '\n'));
	json_error_t je;
	json_t *v = json_loadb(out.data, out.len, 0, &je);
	if (!v)
		fail_msg("GET %s: not JSON (%s): %s", p, je.text, out.data);
	oyk_buf_free(&out);
	return v;
}

/* The raw answer, for byte-for-byte comparisons. */
static char *get_raw(struct oyk_api *a, const char *p, const char *query,
		     int want, size_t *len)
{
	struct oyk_buf out = OYK_BUF_INIT;
	int status = oyk_api_get(a, p, query, &live0, &out);
	if (status != want)
		fail_msg("GET %s: %d %s, expected %d", p, status, out.data, want);
	if (len)
		*len = out.len;
	return out.data;
}

static void is_error(json_t *v)
{
	assert_true(json_is_object(v));
	assert_int_equal(json_object_size(v), 1);
	assert_true(json_is_string(json_object_get(v, "error")));
	assert_true(strlen(json_string_value(json_object_get(v, "error"))) > 0);
	json_decref(v);
}

static long long int_of(json_t *obj, const char *key)
{
	json_t *v = json_object_get(obj, key);
	if (!json_is_integer(v))
		fail_msg("\"%s\" is not an integer", key);
	return json_integer_value(v);
}

static double real_of(json_t *obj, const char *key)
{
	json_t *v = json_object_get(obj, key);
	if (!json_is_number(v))
		fail_msg("\"%s\" is not a number", key);
	return json_number_value(v);
}

static const char *str_of(json_t *obj, const char *key)
{
	json_t *v = json_object_get(obj, key);
	if (!json_is_string(v))
		fail_msg("\"%s\" is not a string", key);
	return json_string_value(v);
}

static void check_stats(struct oyk_api *a, const struct oyk_live *live,
			long long genomes, long long generations,
			long long founders)
{
	json_t *v = get(a, "/api/stats", NULL, live, 200);
	assert_int_equal(json_object_size(v), 7);
	assert_int_equal(int_of(v, "morphologies_catalogued"), genomes);
	assert_int_equal(int_of(v, "generations_observed"), generations);
	assert_int_equal(int_of(v, "trajectories_recorded"),
			 generations * 20 * 750);
	assert_int_equal(int_of(v, "lineages_diverged"), founders);
	assert_int_equal(int_of(v, "residents_count"), live->residents_count);
	assert_true(json_is_real(json_object_get(v, "biosphere_uptime")));
	assert_true(real_of(v, "biosphere_uptime") == live->biosphere_uptime);
	assert_true(json_is_boolean(json_object_get(v, "biosphere_active")));
	assert_int_equal(json_is_true(json_object_get(v, "biosphere_active")),
			 live->biosphere_active);
	json_decref(v);
}

static void stats_counts_and_live(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("stats.db"), &rec);
	struct oyk_api *a = oyk_api_new(path("stats.db"));
	assert_non_null(a);
	struct oyk_live live = { 0 };
	live.residents_count = 3;
	live.biosphere_uptime = 12.5;
	live.biosphere_active = 1;
	check_stats(a, &live, R1_GENOMES + R2_GENOMES, 2 + 3,
		    R1_FOUNDERS + R2_FOUNDERS);
	/* exactly 75000 trajectories: 5 generations of 20, 750 frames */
	json_t *v = get(a, "/api/stats", NULL, &live, 200);
	assert_int_equal(int_of(v, "trajectories_recorded"), 75000);
	json_decref(v);
	live.biosphere_active = 0;
	live.biosphere_uptime = 0;
	live.residents_count = 0;
	check_stats(a, &live, 17, 5, 7);

	/* rows added between calls, while the writer holds the record */
	char err[600];
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	struct stored f;
	add_genome(db, rec.run2, &rec.rng, NULL, 3, 1.5, &f);
	add_genome(db, rec.run2, &rec.rng, &f.g, 3, 2.5, NULL);
	add_generation(db, rec.run2, 3, 11.25, 7.0, &rec.rng);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	check_stats(a, &live, 19, 6, 8);
	check_stats(a, &live, 19, 6, 8); /* nothing new: nothing changes */
	/* a new run, its first generation */
	int64_t run3 = oyk_db_run_create(db, 3, 0, 15.0, 0, 0.0, err, sizeof err);
	assert_int_equal(run3, 3);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	for (int i = 0; i < 4; i++)
		add_genome(db, run3, &rec.rng, NULL, 0, i, NULL);
	add_generation(db, run3, 0, 3.0, 1.5, &rec.rng);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	check_stats(a, &live, 23, 7, 12);
	/* a generation without genomes, then genomes without a generation */
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	add_generation(db, run3, 1, 3.0, 1.5, &rec.rng);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	check_stats(a, &live, 23, 8, 12);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	add_genome(db, run3, &rec.rng, &f.g, 2, 0.5, NULL);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	check_stats(a, &live, 24, 8, 12);
	oyk_db_close(db);

	/* a record that shrank is counted afresh */
	sqlite3 *h;
	assert_int_equal(sqlite3_open(path("stats.db"), &h), SQLITE_OK);
	assert_int_equal(sqlite3_exec(h, "DELETE FROM genomes WHERE rowid = "
				      "(SELECT max(rowid) FROM genomes)", NULL,
				      NULL, NULL), SQLITE_OK);
	sqlite3_close(h);
	check_stats(a, &live, 23, 8, 12);
	oyk_api_free(a);
	oyk_api_free(NULL);
}

static int by_fitness_desc(const void *x, const void *y)
{
	const struct stored *a = x, *b = y;
	return (a->g.fitness < b->g.fitness) - (a->g.fitness > b->g.fitness);
}

static void lineage_top_ten_of_the_latest_run(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("lineage.db"), &rec);
	oyk_db_close(db);
	struct oyk_api *a = oyk_api_new(path("lineage.db"));
	json_t *v = get(a, "/api/lineage", NULL, NULL, 200);
	assert_int_equal(json_object_size(v), 2);
	assert_int_equal(int_of(v, "run_id"), rec.run2);
	json_t *list = json_object_get(v, "genomes");
	assert_true(json_is_array(list));
	assert_int_equal(json_array_size(list), 10);
	struct stored want[R2_GENOMES];
	memcpy(want, rec.r2, sizeof want);
	qsort(want, R2_GENOMES, sizeof *want, by_fitness_desc);
	assert_true(want[0].g.fitness == 11.25 && want[9].g.fitness == 2.25);
	for (size_t i = 0; i < 10; i++) {
		json_t *e = json_array_get(list, i);
		const struct oyk_genome *g = &want[i].g;
		assert_int_equal(json_object_size(e), 8);
		assert_string_equal(str_of(e, "id"), g->id);
		char shrt[9];
		snprintf(shrt, sizeof shrt, "%.8s", g->id);
		assert_string_equal(str_of(e, "id_short"), shrt);
		assert_int_equal(int_of(e, "generation"), g->generation);
		assert_true(json_is_real(json_object_get(e, "fitness")));
		assert_true(real_of(e, "fitness") == g->fitness);
		assert_int_equal(int_of(e, "n_segments"), g->n_segments);
		assert_int_equal(int_of(e, "n_joints"), g->n_segments - 1);
		assert_string_equal(str_of(e, "lineage"), want[i].label);
		json_t *parent = json_object_get(e, "parent_id");
		assert_non_null(parent);
		if (g->parent_id[0])
			assert_string_equal(json_string_value(parent), g->parent_id);
		else
			assert_true(json_is_null(parent));
	}
	/* founders among them: the lineage label is their own */
	int founders = 0;
	for (int i = 0; i < 10; i++)
		if (!want[i].g.parent_id[0]) {
			char own[32];
			oyk_lineage_label(own, 0, want[i].g.id);
			assert_string_equal(want[i].label, own);
			founders++;
		}
	assert_true(founders > 0);
	json_decref(v);
	oyk_api_free(a);
}

/* /api/lineage and the counts are kept while the record is unchanged and
 * made again once another connection commits: what a query would give */
static void kept_until_the_record_changes(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("kept.db"), &rec);
	struct oyk_api *a = oyk_api_new(path("kept.db"));
	json_t *v = get(a, "/api/lineage", NULL, NULL, 200);
	json_t *w = get(a, "/api/lineage", NULL, NULL, 200);
	assert_true(json_equal(v, w));
	json_decref(w);
	json_t *s = get(a, "/api/stats", NULL, NULL, 200);
	long long n = int_of(s, "morphologies_catalogued");
	json_decref(s);
	/* a new best of run 2, committed by the writer */
	char err[600];
	struct stored best;
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	add_genome(db, rec.run2, &rec.rng, NULL, 0, 99.5, &best);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	w = get(a, "/api/lineage", NULL, NULL, 200);
	assert_false(json_equal(v, w));
	json_t *first = json_array_get(json_object_get(w, "genomes"), 0);
	assert_string_equal(str_of(first, "id"), best.g.id);
	assert_true(real_of(first, "fitness") == 99.5);
	s = get(a, "/api/stats", NULL, NULL, 200);
	assert_int_equal(int_of(s, "morphologies_catalogued"), n + 1);
	json_decref(s);
	json_decref(v);
	json_decref(w);
	oyk_api_free(a);
	oyk_db_close(db);
}

static void genome_byte_for_byte(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("genome.db"), &rec);
	struct oyk_api *a = oyk_api_new(path("genome.db"));
	for (int i = 0; i < R2_GENOMES; i += 5) {
		const struct oyk_genome *g = &rec.r2[i].g;
		sqlite3_stmt *st;
		assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(db),
			"SELECT genome_json FROM genomes WHERE id = ?", -1, &st,
			NULL), SQLITE_OK);
		sqlite3_bind_text(st, 1, g->id, -1, SQLITE_STATIC);
		assert_int_equal(sqlite3_step(st), SQLITE_ROW);
		const char *stored = (const char *)sqlite3_column_text(st, 0);
		size_t n = (size_t)sqlite3_column_bytes(st, 0);
		char p[64], *body;
		size_t len;
		snprintf(p, sizeof p, "/api/genome/%s", g->id);
		body = get_raw(a, p, NULL, 200, &len);
		assert_int_equal(len, n);
		assert_memory_equal(body, stored, n);
		/* which is the genome as the library prints it, sans fitness */
		struct oyk_genome pure = *g;
		pure.has_fitness = 0;
		struct oyk_buf want = OYK_BUF_INIT;
		oyk_genome_print(&want, &pure, NULL);
		assert_string_equal(body, want.data);
		oyk_buf_free(&want);
		free(body);
		sqlite3_finalize(st);
	}
	/* a stored text the library would not print itself: still verbatim */
	const char odd[] = "{ \"id\" : \"x\",\n \"v\": 1.50 }";
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(db),
		"UPDATE genomes SET genome_json = ? WHERE id = ?", -1, &st, NULL),
		SQLITE_OK);
	sqlite3_bind_text(st, 1, odd, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, 2, rec.r2[1].g.id, -1, SQLITE_STATIC);
	assert_int_equal(sqlite3_step(st), SQLITE_DONE);
	sqlite3_finalize(st);
	char p[64];
	snprintf(p, sizeof p, "/api/genome/%s", rec.r2[1].g.id);
	size_t len;
	char *body = get_raw(a, p, NULL, 200, &len);
	assert_int_equal(len, strlen(odd));
	assert_string_equal(body, odd);
	free(body);

	is_error(get(a, "/api/genome/", NULL, NULL, 400));
	is_error(get(a, "/api/genome", NULL, NULL, 400));
	is_error(get(a, "/api/genome/0123456789abcdef0123456789abcdef", NULL,
		     NULL, 404));
	is_error(get(a, "/api/genome/nope", NULL, NULL, 404));
	is_error(get(a, "/api/genome/' OR 1=1 --", NULL, NULL, 404));
	snprintf(p, sizeof p, "/api/genome/%s/x", rec.r2[0].g.id);
	is_error(get(a, p, NULL, NULL, 404));
	snprintf(p, sizeof p, "/api/genome/%.8s", rec.r2[0].g.id);
	is_error(get(a, p, NULL, NULL, 404)); /* the whole id, not a prefix */
	oyk_db_close(db);
	oyk_api_free(a);
}

/* Check a /api/generations answer: run, last generation (-1: null), and
 * the generation numbers listed. */
static void check_generations(json_t *v, long long run, long long last,
			      const int *gens, int n)
{
	assert_int_equal(json_object_size(v), 3);
	assert_int_equal(int_of(v, "run_id"), run);
	if (last < 0)
		assert_true(json_is_null(json_object_get(v, "last_generation")));
	else
		assert_int_equal(int_of(v, "last_generation"), last);
	json_t *list = json_object_get(v, "generations");
	assert_true(json_is_array(list));
	assert_int_equal(json_array_size(list), n);
	for (int i = 0; i < n; i++) {
		json_t *e = json_array_get(list, i);
		assert_int_equal(json_object_size(e), 4);
		assert_int_equal(int_of(e, "generation"), gens[i]);
		assert_true(json_is_real(json_object_get(e, "best_fitness")));
		assert_true(json_is_real(json_object_get(e, "mean_fitness")));
		/* the distinct founders of its population */
		assert_true(int_of(e, "lineages_alive") >= 0);
	}
	json_decref(v);
}

static void generations_with_arguments(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("gens.db"), &rec);
	struct oyk_api *a = oyk_api_new(path("gens.db"));
	static const int all[] = { 0, 1, 2 };
	/* the latest run by default, every value exact */
	json_t *v = get(a, "/api/generations", NULL, NULL, 200);
	json_t *list = json_object_get(v, "generations");
	const double best[] = { 9.25, 10.25, 11.25 }, mean[] = { 4.5, 5.125,
								 6.0625 };
	for (int i = 0; i < 3; i++) {
		json_t *e = json_array_get(list, i);
		assert_true(real_of(e, "best_fitness") == best[i]);
		assert_true(real_of(e, "mean_fitness") == mean[i]);
	}
	check_generations(v, 2, 2, all, 3);
	check_generations(get(a, "/api/generations", "", NULL, 200), 2, 2, all, 3);
	check_generations(get(a, "/api/generations", "run=2", NULL, 200), 2, 2,
			  all, 3);
	v = get(a, "/api/generations", "run=1", NULL, 200);
	list = json_object_get(v, "generations");
	assert_true(real_of(json_array_get(list, 1), "best_fitness") == 61.0);
	assert_true(real_of(json_array_get(list, 1), "mean_fitness") == 55.5);
	check_generations(v, 1, 1, all, 2);
	/* /api/runs: both runs, newest first, how far each got */
	v = get(a, "/api/runs", NULL, NULL, 200);
	list = json_object_get(v, "runs");
	assert_int_equal(json_array_size(list), 2);
	assert_int_equal(int_of(json_array_get(list, 0), "run_id"), 2);
	assert_int_equal(int_of(json_array_get(list, 0), "generations"), 3);
	assert_true(real_of(json_array_get(list, 0), "best_fitness") == 11.25);
	assert_int_equal(int_of(json_array_get(list, 1), "run_id"), 1);
	assert_int_equal(int_of(json_array_get(list, 1), "generations"), 2);
	assert_true(json_is_real(json_object_get(json_array_get(list, 1),
						 "density")));
	json_decref(v);
	check_generations(get(a, "/api/generations", "from=1", NULL, 200), 2, 2,
			  all + 1, 2);
	check_generations(get(a, "/api/generations", "limit=1", NULL, 200), 2,
			  2, all, 1);
	check_generations(get(a, "/api/generations", "from=1&limit=1", NULL,
			      200), 2, 2, all + 1, 1);
	check_generations(get(a, "/api/generations", "limit=1&from=2&run=2",
			      NULL, 200), 2, 2, all + 2, 1);
	check_generations(get(a, "/api/generations", "from=3", NULL, 200), 2,
			  2, NULL, 0);
	check_generations(get(a, "/api/generations", "run=1&from=1", NULL, 200),
			  1, 1, all + 1, 1);
	check_generations(get(a, "/api/generations", "limit=10000", NULL, 200),
			  2, 2, all, 3);
	check_generations(get(a, "/api/generations", "x=1&run=1&y", NULL, 200),
			  1, 1, all, 2); /* others ignored */
	static const char *const bad[] = {
		"run=0", "run=-1", "run=abc", "run=", "run=1x", "run=1.5",
		"from=-1", "from=x", "from=", "limit=0", "limit=10001",
		"limit=-5", "limit=ten", "run=1&limit=0", "from=1&run=zz",
	};
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++)
		is_error(get(a, "/api/generations", bad[i], NULL, 400));
	is_error(get(a, "/api/generations", "run=3", NULL, 404));
	is_error(get(a, "/api/generations", "run=99&from=0", NULL, 404));

	/* a run without generations yet */
	char err[600];
	assert_int_equal(oyk_db_run_create(db, 3, 0, 15.0, 0, 0.0, err, sizeof err),
			 3);
	check_generations(get(a, "/api/generations", NULL, NULL, 200), 3, -1,
			  NULL, 0);
	check_generations(get(a, "/api/generations", "run=3", NULL, 200), 3, -1,
			  NULL, 0);
	check_generations(get(a, "/api/generations", "run=2&limit=2", NULL,
			      200), 2, 2, all, 2);
	/* a seed past int64 (stored as SQLite's signed integer) is given back
	 * as it was given, not negative: read as text, since jansson's
	 * integers stop at 2^63 - 1 */
	assert_int_equal(oyk_db_run_create(db, UINT64_MAX, 0, 15.0, 0, 0.0,
					   err, sizeof err), 4);
	char *raw = get_raw(a, "/api/runs", NULL, 200, NULL);
	if (!strstr(raw, "{\"run_id\":4,\"seed\":18446744073709551615,") ||
	    !strstr(raw, "{\"run_id\":3,\"seed\":3,"))
		fail_msg("/api/runs: the seeds are not as given: %s", raw);
	free(raw);
	oyk_db_close(db);
	oyk_api_free(a);
}

static void biosphere_and_run_shapes(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("shapes.db"), &rec);
	oyk_db_close(db);
	struct oyk_api *a = oyk_api_new(path("shapes.db"));
	struct oyk_live live;
	memset(&live, 0, sizeof live);
	live.biosphere_active = 1;
	live.biosphere_uptime = 12.5;
	live.residents_count = 3;
	const double born[3] = { 9.0, 12.5 - 1.23456, 20.0 };
	const double age[3] = { 3.5, 1.235, 0.0 }; /* ms; never negative */
	for (int i = 0; i < 3; i++) {
		struct oyk_live_resident *r = &live.residents[i];
		snprintf(r->id, sizeof r->id, "%s", rec.r2[i].g.id);
		snprintf(r->lineage, sizeof r->lineage, "%s",
			 i == 2 ? "fresh-\"q\"" : rec.r2[i].label);
		r->fitness_origin = i * 1.5;
		r->born = born[i];
		r->slot = 2 * i;
	}
	snprintf(live.biosphere_stats, sizeof live.biosphere_stats,
		 "{\"residents\":3,\"spawns\":7}");
	live.evolve_running = 1;
	live.paused = 0;

	json_t *v = get(a, "/api/biosphere", NULL, &live, 200);
	assert_int_equal(json_object_size(v), 5);
	assert_true(json_is_true(json_object_get(v, "active")));
	assert_true(real_of(v, "uptime") == 12.5);
	assert_int_equal(int_of(v, "residents_count"), 3);
	json_t *list = json_object_get(v, "residents");
	assert_int_equal(json_array_size(list), 3);
	for (size_t i = 0; i < 3; i++) {
		json_t *e = json_array_get(list, i);
		assert_int_equal(json_object_size(e), 5);
		assert_string_equal(str_of(e, "creature_id"), live.residents[i].id);
		assert_string_equal(str_of(e, "lineage"), live.residents[i].lineage);
		assert_true(real_of(e, "fitness_origin") == i * 1.5);
		assert_true(json_is_real(json_object_get(e, "age_seconds")));
		assert_true(real_of(e, "age_seconds") == age[i]);
		assert_int_equal(int_of(e, "slot"), 2 * (int)i);
	}
	json_t *stats = json_object_get(v, "stats");
	assert_true(json_is_object(stats));
	assert_int_equal(int_of(stats, "spawns"), 7);
	json_decref(v);

	/* nothing live */
	memset(&live, 0, sizeof live);
	v = get(a, "/api/biosphere", NULL, &live, 200);
	assert_true(json_is_false(json_object_get(v, "active")));
	assert_true(real_of(v, "uptime") == 0.0);
	assert_int_equal(int_of(v, "residents_count"), 0);
	assert_int_equal(json_array_size(json_object_get(v, "residents")), 0);
	assert_true(json_is_null(json_object_get(v, "stats")));
	json_decref(v);

	/* /api/run: the latest run, its last committed generation, best */
	live.evolve_running = 1;
	v = get(a, "/api/run", NULL, &live, 200);
	assert_int_equal(json_object_size(v), 6);
	assert_int_equal(int_of(v, "run_id"), 2);
	assert_true(json_is_real(json_object_get(v, "started_at")));
	assert_true(real_of(v, "started_at") == 0.0);
	assert_true(json_is_false(json_object_get(v, "paused")));
	assert_true(json_is_true(json_object_get(v, "evolve_running")));
	assert_int_equal(int_of(v, "last_generation"), 2);
	assert_true(real_of(v, "best_fitness") == 11.25);
	json_decref(v);
	live.evolve_running = 0;
	live.paused = 1;
	v = get(a, "/api/run", NULL, &live, 200);
	assert_true(json_is_true(json_object_get(v, "paused")));
	assert_true(json_is_false(json_object_get(v, "evolve_running")));
	json_decref(v);
	/* a new run with nothing committed yet */
	char err[600];
	db = oyk_db_open(path("shapes.db"), 0, err, sizeof err);
	assert_non_null(db);
	assert_int_equal(oyk_db_run_create(db, 9, 0, 15.0, 0, 1765800000.5, err,
					   sizeof err), 3);
	v = get(a, "/api/run", NULL, &live, 200);
	assert_int_equal(int_of(v, "run_id"), 3);
	assert_true(real_of(v, "started_at") == 1765800000.5);
	assert_true(json_is_null(json_object_get(v, "last_generation")));
	assert_true(json_is_null(json_object_get(v, "best_fitness")));
	json_decref(v);
	/* and /api/lineage follows it: the latest run, no genomes yet */
	v = get(a, "/api/lineage", NULL, &live, 200);
	assert_int_equal(int_of(v, "run_id"), 3);
	assert_int_equal(json_array_size(json_object_get(v, "genomes")), 0);
	json_decref(v);
	oyk_db_close(db);
	oyk_api_free(a);
}

static void missing_db_until_it_exists(void **state)
{
	(void)state;
	struct oyk_api *a = oyk_api_new(path("later.db"));
	assert_non_null(a);
	struct oyk_live live = { 0 };
	live.residents_count = 2;
	live.biosphere_uptime = 1.25;
	check_stats(a, &live, 0, 0, 0);
	size_t len;
	char *raw = get_raw(a, "/api/lineage", NULL, 200, &len);
	assert_string_equal(raw, "{\"run_id\":null,\"genomes\":[]}");
	free(raw);
	raw = get_raw(a, "/api/generations", NULL, 200, &len);
	assert_string_equal(raw, "{\"run_id\":null,\"last_generation\":null,"
				 "\"generations\":[]}");
	free(raw);
	is_error(get(a, "/api/generations", "run=1", NULL, 404));
	is_error(get(a, "/api/generations", "run=0", NULL, 400));
	is_error(get(a, "/api/genome/0123456789abcdef0123456789abcdef", NULL,
		     NULL, 404));
	is_error(get(a, "/api/genome/", NULL, NULL, 400));
	json_t *v = get(a, "/api/run", NULL, &live, 200);
	assert_true(json_is_null(json_object_get(v, "run_id")));
	assert_true(json_is_null(json_object_get(v, "last_generation")));
	assert_true(json_is_null(json_object_get(v, "best_fitness")));
	assert_true(json_is_null(json_object_get(v, "started_at")));
	json_decref(v);
	v = get(a, "/api/biosphere", NULL, &live, 200);
	assert_true(real_of(v, "uptime") == 1.25);
	json_decref(v);
	assert_int_equal(access(path("later.db"), F_OK), -1); /* not made */

	/* then oyk-evolve makes it */
	struct record rec;
	struct oyk_db *db = prepare(path("later.db"), &rec);
	check_stats(a, &live, 17, 5, 7);
	v = get(a, "/api/lineage", NULL, &live, 200);
	assert_int_equal(int_of(v, "run_id"), 2);
	assert_int_equal(json_array_size(json_object_get(v, "genomes")), 10);
	json_decref(v);
	oyk_db_close(db);
	oyk_api_free(a);
}

static void record_being_made_or_not_ours(void **state)
{
	(void)state;
	/* there, but without tables yet (oyk-evolve just made the file):
	 * nothing recorded yet */
	FILE *f = fopen(path("bare.db"), "w");
	assert_non_null(f);
	fclose(f);
	struct oyk_api *a = oyk_api_new(path("bare.db"));
	struct oyk_live live = { 0 };
	assert_int_equal(oyk_api_warm(a), 0);
	check_stats(a, &live, 0, 0, 0);
	size_t len;
	char *raw = get_raw(a, "/api/lineage", NULL, 200, &len);
	assert_string_equal(raw, "{\"run_id\":null,\"genomes\":[]}");
	free(raw);
	is_error(get(a, "/api/genome/0123456789abcdef0123456789abcdef", NULL,
		     NULL, 404));
	/* the writer migrates it and fills it: counted from then on */
	struct record rec;
	struct oyk_db *db = prepare(path("bare.db"), &rec);
	check_stats(a, &live, 17, 5, 7);
	oyk_db_close(db);
	oyk_api_free(a);

	/* a file that is not an oyk record: every answer from it says so,
	 * none pretends it is empty */
	static const char *const bad[] = { "text.db", "other.db" };
	f = fopen(path("text.db"), "w");
	assert_non_null(f);
	fputs("this is not a database, just text long enough to look at\n", f);
	fclose(f);
	sqlite3 *h;
	assert_int_equal(sqlite3_open(path("other.db"), &h), SQLITE_OK);
	assert_int_equal(sqlite3_exec(h, "CREATE TABLE notes(t)", NULL, NULL,
				      NULL), SQLITE_OK);
	sqlite3_close(h);
	for (int i = 0; i < 2; i++) {
		a = oyk_api_new(path(bad[i]));
		assert_int_equal(oyk_api_warm(a), -1);
		static const char *const ends[] = { "/api/stats", "/api/lineage",
			"/api/generations", "/api/run", "/api/dataset/genomes",
			"/api/genome/0123456789abcdef0123456789abcdef" };
		for (size_t k = 0; k < sizeof ends / sizeof *ends; k++) {
			json_t *v = get(a, ends[k], NULL, &live, 503);
			const char *e = str_of(v, "error");
			if (!strstr(e, "cannot read the record") ||
			    !strstr(e, "is not an oyk database"))
				fail_msg("%s on %s: %s", ends[k], bad[i], e);
			is_error(v);
		}
		/* the live state needs no record */
		json_decref(get(a, "/api/biosphere", NULL, &live, 200));
		oyk_api_free(a);
	}
}

/* Counts after the first (whole) count stay right as rows come: the
 * first one reads indexes in one snapshot, the later ones only the new
 * rows. */
static void counts_whole_then_incremental(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("grow.db"), &rec);
	struct oyk_api *a = oyk_api_new(path("grow.db"));
	struct oyk_live live = { 0 };
	assert_int_equal(oyk_api_warm(a), 0);
	check_stats(a, &live, 17, 5, 7);
	/* a third run: 2 founders and a child, two generations */
	char err[600];
	int64_t run = oyk_db_run_create(db, 9, 0, 15.0, 0, 0.0, err, sizeof err);
	assert_int_equal(run, 3);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	struct stored f1;
	add_genome(db, run, &rec.rng, NULL, 0, 1.0, &f1);
	add_genome(db, run, &rec.rng, NULL, 0, 2.0, NULL);
	add_generation(db, run, 0, 2.0, 1.5, &rec.rng);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	check_stats(a, &live, 19, 6, 9);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	add_genome(db, run, &rec.rng, &f1.g, 1, 3.0, NULL);
	add_generation(db, run, 1, 3.0, 2.0, &rec.rng);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	check_stats(a, &live, 20, 7, 9);
	check_stats(a, &live, 20, 7, 9);
	oyk_db_close(db);
	oyk_api_free(a);
}

/* ---- /api/dataset/genomes ---- */

/* What a dataset page should hold for one genome: the row as stored. */
struct want_row {
	int64_t rowid;
	char id[33], parent[33], label[32];
	long long run, generation;
	double fitness, created;
	int segments, joints;
};

/* The genomes of the record in rowid order that pass a WHERE clause over
 * g (genomes) and l (lineage). */
static int rows_where(const char *file, const char *where, struct want_row *w,
		      int max)
{
	sqlite3 *h;
	assert_int_equal(sqlite3_open_v2(file, &h, SQLITE_OPEN_READONLY, NULL),
			 SQLITE_OK);
	char sql[1024];
	snprintf(sql, sizeof sql, "SELECT g.rowid, g.id, g.parent_id, l.label, "
		 "g.run_id, g.generation, g.fitness, g.created_at, g.n_segments, "
		 "g.n_joints FROM genomes g JOIN lineage l ON l.genome_id = g.id "
		 "WHERE %s ORDER BY g.rowid", where);
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, sql, -1, &st, NULL) != SQLITE_OK)
		fail_msg("%s: %s", sql, sqlite3_errmsg(h));
	int n = 0;
	while (sqlite3_step(st) == SQLITE_ROW) {
		assert_true(n < max);
		struct want_row *r = &w[n++];
		memset(r, 0, sizeof *r);
		r->rowid = sqlite3_column_int64(st, 0);
		snprintf(r->id, sizeof r->id, "%s", sqlite3_column_text(st, 1));
		if (sqlite3_column_type(st, 2) != SQLITE_NULL)
			snprintf(r->parent, sizeof r->parent, "%s",
				 sqlite3_column_text(st, 2));
		snprintf(r->label, sizeof r->label, "%s", sqlite3_column_text(st, 3));
		r->run = sqlite3_column_int64(st, 4);
		r->generation = sqlite3_column_int64(st, 5);
		r->fitness = sqlite3_column_double(st, 6);
		r->created = sqlite3_column_double(st, 7);
		r->segments = sqlite3_column_int(st, 8);
		r->joints = sqlite3_column_int(st, 9);
	}
	sqlite3_finalize(st);
	sqlite3_close(h);
	return n;
}

/* Check one page: its shape, its rows against want (every member exact),
 * its limit; returns the next cursor (malloc'd) or NULL. */
static char *check_page(json_t *v, const struct want_row *want, int n,
			long limit)
{
	assert_int_equal(json_object_size(v), 3);
	assert_int_equal(int_of(v, "limit"), limit);
	json_t *list = json_object_get(v, "genomes");
	assert_true(json_is_array(list));
	if ((int)json_array_size(list) != n)
		fail_msg("%zu genomes, expected %d", json_array_size(list), n);
	static const char *const keys[] = { "id", "run_id", "parent_id",
		"generation", "fitness", "n_segments", "n_joints", "lineage",
		"created_at" };
	for (int i = 0; i < n; i++) {
		json_t *e = json_array_get(list, i);
		const struct want_row *w = &want[i];
		assert_int_equal(json_object_size(e), 9);
		void *it = json_object_iter(e);
		for (int k = 0; k < 9; k++, it = json_object_iter_next(e, it))
			assert_string_equal(json_object_iter_key(it), keys[k]);
		assert_string_equal(str_of(e, "id"), w->id);
		assert_int_equal(int_of(e, "run_id"), w->run);
		json_t *parent = json_object_get(e, "parent_id");
		if (w->parent[0])
			assert_string_equal(json_string_value(parent), w->parent);
		else
			assert_true(json_is_null(parent));
		assert_int_equal(int_of(e, "generation"), w->generation);
		assert_true(json_is_real(json_object_get(e, "fitness")));
		assert_true(real_of(e, "fitness") == w->fitness);
		assert_int_equal(int_of(e, "n_segments"), w->segments);
		assert_int_equal(int_of(e, "n_joints"), w->joints);
		assert_string_equal(str_of(e, "lineage"), w->label);
		assert_true(real_of(e, "created_at") == w->created);
	}
	json_t *next = json_object_get(v, "next_cursor");
	assert_true(json_is_null(next) || json_is_string(next));
	char *c = json_is_string(next) ? strdup(json_string_value(next)) : NULL;
	json_decref(v);
	return c;
}

/* Walk every page of a query (filters, possibly "") with page size
 * limit: the rows met, in order, into got (their ids); the pages. */
static int walk(struct oyk_api *a, const char *filters, long limit,
		char (*got)[33], int max, int *pages)
{
	char *cursor = NULL;
	int n = 0;
	*pages = 0;
	do {
		char q[512];
		snprintf(q, sizeof q, "limit=%ld%s%s%s%s", limit,
			 cursor ? "&cursor=" : "", cursor ? cursor : "",
			 *filters ? "&" : "", filters);
		free(cursor);
		json_t *v = get(a, "/api/dataset/genomes", q, NULL, 200);
		json_t *list = json_object_get(v, "genomes");
		assert_true(json_array_size(list) <= (size_t)limit);
		for (size_t i = 0; i < json_array_size(list); i++) {
			assert_true(n < max);
			snprintf(got[n++], 33, "%s",
				 str_of(json_array_get(list, i), "id"));
		}
		json_t *next = json_object_get(v, "next_cursor");
		cursor = json_is_string(next) ? strdup(json_string_value(next))
					      : NULL;
		json_decref(v);
		(*pages)++;
		assert_true(*pages < 10000);
	} while (cursor);
	return n;
}

static void dataset_pages_in_rowid_order(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("ds.db"), &rec);
	oyk_db_close(db);
	struct oyk_api *a = oyk_api_new(path("ds.db"));
	struct want_row all[64];
	int total = rows_where(path("ds.db"), "1", all, 64);
	assert_int_equal(total, R1_GENOMES + R2_GENOMES);

	/* the default: one page of up to 100, the end */
	char *c = check_page(get(a, "/api/dataset/genomes", NULL, NULL, 200),
			     all, total, 100);
	assert_null(c);
	c = check_page(get(a, "/api/dataset/genomes", "", NULL, 200), all,
		       total, 100);
	assert_null(c);
	/* pages of 5: 5, 5, 5, 2, each cursor leading on */
	char q[128];
	int at = 0;
	char *cursor = NULL;
	for (int page = 0; page < 4; page++) {
		snprintf(q, sizeof q, "limit=5%s%s", cursor ? "&cursor=" : "",
			 cursor ? cursor : "");
		free(cursor);
		int n = total - at < 5 ? total - at : 5;
		cursor = check_page(get(a, "/api/dataset/genomes", q, NULL, 200),
				    all + at, n, 5);
		at += n;
		if (page < 3) {
			assert_non_null(cursor);
		} else {
			assert_null(cursor);
		}
	}
	assert_int_equal(at, total);
	/* a page that fills exactly at the end says so: no cursor */
	snprintf(q, sizeof q, "limit=%d", total);
	assert_null(check_page(get(a, "/api/dataset/genomes", q, NULL, 200), all,
			       total, total));
	snprintf(q, sizeof q, "limit=%d", total - 1);
	c = check_page(get(a, "/api/dataset/genomes", q, NULL, 200), all,
		       total - 1, total - 1);
	assert_non_null(c);
	snprintf(q, sizeof q, "cursor=%s", c);
	free(c);
	assert_null(check_page(get(a, "/api/dataset/genomes", q, NULL, 200),
			       all + total - 1, 1, 100));
	/* the largest page; a cursor past the end */
	assert_null(check_page(get(a, "/api/dataset/genomes", "limit=500", NULL,
				   200), all, total, 500));
	assert_null(check_page(get(a, "/api/dataset/genomes",
				   "cursor=9223372036854775807", NULL, 200),
			       NULL, 0, 100));
	/* other endpoints' parameters mean nothing here, but order does not
	 * matter and an empty pair is nothing */
	assert_null(check_page(get(a, "/api/dataset/genomes",
				   "&run=2&&limit=20&", NULL, 200), all + R1_GENOMES,
			       R2_GENOMES, 20));
	oyk_api_free(a);
}

static void dataset_filters(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("dsf.db"), &rec);
	oyk_db_close(db);
	struct oyk_api *a = oyk_api_new(path("dsf.db"));
	struct want_row w[64];
	char label[64];
	snprintf(label, sizeof label, "%s", rec.r2[1].label);
	static const struct { const char *query, *where; } cases[] = {
		{ "run=1", "g.run_id = 1" },
		{ "run=2", "g.run_id = 2" },
		{ "run=3", "g.run_id = 3" }, /* no such run: nothing */
		{ "generation=1:1", "g.generation = 1" },
		{ "generation=1:2", "g.generation BETWEEN 1 AND 2" },
		{ "generation=:0", "g.generation <= 0" },
		{ "generation=2:", "g.generation >= 2" },
		{ "generation=-5:0", "g.generation <= 0" },
		{ "fitness=5:8", "g.fitness BETWEEN 5 AND 8" },
		{ "fitness=5.25:5.25", "g.fitness = 5.25" },
		{ "fitness=:3", "g.fitness <= 3" },
		{ "fitness=50:", "g.fitness >= 50" },
		{ "fitness=1e1:6.1e1", "g.fitness BETWEEN 10 AND 61" },
		/* escaped as a browser or a client library would */
		{ "fitness=5%3A8", "g.fitness BETWEEN 5 AND 8" },
		{ "fitness=5%3a8", "g.fitness BETWEEN 5 AND 8" },
		{ "fitness=%2B5:8", "g.fitness BETWEEN 5 AND 8" },
		{ "%72un=2", "g.run_id = 2" },
		{ "run=2&generation=1:2&fitness=3:", "g.run_id = 2 AND "
		  "g.generation BETWEEN 1 AND 2 AND g.fitness >= 3" },
		{ "fitness=3:&generation=1:2&run=2", "g.run_id = 2 AND "
		  "g.generation BETWEEN 1 AND 2 AND g.fitness >= 3" },
		{ "lineage=0-00000000", "0" },
		{ "lineage=a+b", "0" },
		{ "lineage=%C3%A9t%C3%A9", "0" }, /* UTF-8 is fine */
		{ "lineage=%00", NULL }, /* a control character: refused */
	};
	for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
		if (!cases[i].where) {
			is_error(get(a, "/api/dataset/genomes", cases[i].query,
				     NULL, 400));
			continue;
		}
		int n = rows_where(path("dsf.db"), cases[i].where, w, 64);
		char *c = check_page(get(a, "/api/dataset/genomes",
					 cases[i].query, NULL, 200), w, n, 100);
		if (c)
			fail_msg("%s: a cursor '%s' at the end", cases[i].query, c);
	}
	/* every filter is needed for some answer to be right */
	assert_int_equal(rows_where(path("dsf.db"), "g.run_id = 1", w, 64),
			 R1_GENOMES);
	assert_int_equal(rows_where(path("dsf.db"), "g.fitness BETWEEN 5 AND 8",
				    w, 64), 3);
	/* a lineage: its label, and with the other filters */
	char q[160], where[160];
	snprintf(q, sizeof q, "lineage=%s", label);
	snprintf(where, sizeof where, "l.label = '%s'", label);
	int n = rows_where(path("dsf.db"), where, w, 64);
	assert_int_equal(n, 3); /* founder 1, its children 5 and 9 */
	assert_null(check_page(get(a, "/api/dataset/genomes", q, NULL, 200), w,
			       n, 100));
	snprintf(q, sizeof q, "lineage=%s&generation=1:&limit=1", label);
	snprintf(where, sizeof where, "l.label = '%s' AND g.generation >= 1",
		 label);
	n = rows_where(path("dsf.db"), where, w, 64);
	assert_int_equal(n, 2);
	char *c = check_page(get(a, "/api/dataset/genomes", q, NULL, 200), w, 1,
			     1);
	assert_non_null(c);
	char q2[200];
	snprintf(q2, sizeof q2, "%s&cursor=%s", q, c);
	free(c);
	assert_null(check_page(get(a, "/api/dataset/genomes", q2, NULL, 200),
			       w + 1, 1, 1));
	oyk_api_free(a);
}

static void dataset_bad_requests(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("dsb.db"), &rec);
	oyk_db_close(db);
	static const struct { const char *query, *says; } bad[] = {
		{ "limit=0", "limit" }, { "limit=501", "limit" },
		{ "limit=-1", "limit" }, { "limit=x", "limit" },
		{ "limit=", "limit" }, { "limit=5.5", "limit" },
		{ "limit=5&limit=6", "twice" },
		{ "cursor=abc", "cursor" }, { "cursor=0", "cursor" },
		{ "cursor=-1", "cursor" }, { "cursor=01", "cursor" },
		{ "cursor=", "cursor" }, { "cursor=1x", "cursor" },
		{ "cursor=+5", "cursor" }, { "cursor=%205", "cursor" },
		{ "cursor=9223372036854775808", "cursor" },
		{ "cursor=99999999999999999999", "cursor" },
		{ "cursor=1&cursor=2", "twice" },
		{ "run=0", "run" }, { "run=-1", "run" }, { "run=x", "run" },
		{ "run=", "run" }, { "run", "run" }, { "run=1&run=2", "twice" },
		{ "generation=5:3", "generation" }, { "generation=a:b", "generation" },
		{ "generation=:", "generation" }, { "generation=3", "generation" },
		{ "generation=1.5:2", "generation" }, { "generation=1:2:3", "generation" },
		{ "fitness=x:1", "fitness" }, { "fitness=1", "fitness" },
		{ "fitness=2:1", "fitness" }, { "fitness=nan:1", "fitness" },
		{ "fitness=1:inf", "fitness" }, { "fitness=:", "fitness" },
		{ "lineage=", "lineage" }, { "lineage=a&lineage=b", "twice" },
		{ "bogus=1", "bogus" }, { "table=genomes", "table" },
		{ "from=1", "from" },
		{ "fitness=5:+8", "'5: 8'" }, /* '+' is a space */
		{ "fitness=1%3", "escape" }, { "fitness=%zz", "escape" },
		{ "lineage=%", "escape" }, { "lineage=%0a", "escape" },
		{ "lineage=%ff", "escape" }, { "x%=1", "escape" },
		{ "lineage=%c0%af", "escape" }, /* an overlong '/' */
		{ "lineage=%ed%a0%80", "escape" }, /* a surrogate */
	};
	struct oyk_api *a = oyk_api_new(path("dsb.db"));
	struct oyk_api *none = oyk_api_new(path("dsb-none.db"));
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
		for (int k = 0; k < 2; k++) { /* a record or none: both 400 */
			json_t *v = get(k ? none : a, "/api/dataset/genomes",
					bad[i].query, NULL, 400);
			const char *e = str_of(v, "error");
			if (!strstr(e, bad[i].says))
				fail_msg("%s: '%s' does not say '%s'", bad[i].query,
					 e, bad[i].says);
			is_error(v);
		}
	}
	/* the messages name the value */
	json_t *v = get(a, "/api/dataset/genomes", "generation=5:3", NULL, 400);
	assert_string_equal(str_of(v, "error"), "generation: '5:3': MIN is "
			    "above MAX");
	json_decref(v);
	v = get(a, "/api/dataset/genomes", "limit=501", NULL, 400);
	assert_string_equal(str_of(v, "error"), "limit: 501 is outside [1, 500]");
	json_decref(v);
	v = get(a, "/api/dataset/genomes", "colour=red", NULL, 400);
	assert_string_equal(str_of(v, "error"), "'colour' is not a parameter "
			    "here (limit, cursor, run, generation, fitness, "
			    "lineage)");
	json_decref(v);
	/* no record yet: an empty one */
	size_t len;
	char *raw = get_raw(none, "/api/dataset/genomes", "limit=7&run=2", 200,
			    &len);
	assert_string_equal(raw, "{\"genomes\":[],\"next_cursor\":null,"
				 "\"limit\":7}");
	free(raw);
	assert_int_equal(access(path("dsb-none.db"), F_OK), -1);
	oyk_api_free(none);
	oyk_api_free(a);
}

/* The writer adds genomes between the pages: a walk still meets every
 * genome once, in rowid order, the new ones too when they come before
 * its end. */
static void dataset_exactly_once_while_rows_come(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("dsw.db"), &rec);
	struct oyk_api *a = oyk_api_new(path("dsw.db"));
	char err[600];
	for (int filtered = 0; filtered < 2; filtered++) {
		char *cursor = NULL, got[400][33];
		int n = 0, pages = 0, added = 0;
		do {
			char q[256];
			snprintf(q, sizeof q, "limit=3%s%s%s", filtered ? "&run=2" : "",
				 cursor ? "&cursor=" : "", cursor ? cursor : "");
			free(cursor);
			json_t *v = get(a, "/api/dataset/genomes", q, NULL, 200);
			json_t *list = json_object_get(v, "genomes");
			for (size_t i = 0; i < json_array_size(list); i++)
				snprintf(got[n++], 33, "%s",
					 str_of(json_array_get(list, i), "id"));
			json_t *next = json_object_get(v, "next_cursor");
			cursor = json_is_string(next)
				 ? strdup(json_string_value(next)) : NULL;
			json_decref(v);
			/* a generation's worth lands meanwhile, for a while:
			 * two of run 2 and one of run 1, in one transaction */
			if (cursor && pages < 12) {
				assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
				add_genome(db, rec.run2, &rec.rng, NULL, 5, 1.0, NULL);
				add_genome(db, rec.run1, &rec.rng, NULL, 5, 1.0, NULL);
				add_genome(db, rec.run2, &rec.rng, &rec.r2[0].g, 6, 2.0,
					   NULL);
				assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
				added += 3;
			}
			pages++;
		} while (cursor);
		assert_true(added > 0);
		struct want_row w[400];
		int want = rows_where(path("dsw.db"), filtered ? "g.run_id = 2" : "1",
				      w, 400);
		if (n != want)
			fail_msg("met %d genomes of %d", n, want);
		for (int i = 0; i < n; i++)
			assert_string_equal(got[i], w[i].id); /* once each, in order */
	}
	oyk_db_close(db);
	oyk_api_free(a);
}

/* A page reads at most 4096 rows: a filter that the first rows do not
 * pass gives empty pages with a cursor, until the rows that pass. */
static void dataset_bounded_scan(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("dss.db"), &rec);
	char err[600];
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	for (int i = 0; i < 9000; i++)
		add_genome(db, rec.run1, &rec.rng, NULL, 7, 0.5, NULL);
	struct stored last;
	add_genome(db, rec.run2, &rec.rng, &rec.r2[0].g, 8, 3.5, &last);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	struct oyk_api *a = oyk_api_new(path("dss.db"));
	/* the one genome of generation 8 lies past two scans of 4096 */
	char got[64][33];
	int pages, n = walk(a, "generation=8:8", 10, got, 64, &pages);
	assert_int_equal(n, 1);
	assert_string_equal(got[0], last.g.id);
	assert_int_equal(pages, 3);
	json_t *v = get(a, "/api/dataset/genomes", "generation=8:8", NULL, 200);
	assert_int_equal(json_array_size(json_object_get(v, "genomes")), 0);
	assert_string_equal(str_of(v, "next_cursor"), "4096");
	json_decref(v);
	/* unfiltered pages of 500 stop at 500, not at the scan's length */
	static char (*all)[33];
	all = calloc(20000, 33);
	n = walk(a, "", 500, all, 20000, &pages);
	assert_int_equal(n, R1_GENOMES + R2_GENOMES + 9001);
	assert_int_equal(pages, (n + 499) / 500);
	free(all);
	oyk_db_close(db);
	oyk_api_free(a);
}

/* ---- the exports' arguments (the export itself is export.c's) ---- */

static char *export_all(struct oyk_api *a, const char *query, const char *type,
			const char *filename, size_t *len)
{
	const char *t = NULL;
	char name[48] = "";
	int status = 0;
	struct oyk_buf out = OYK_BUF_INIT, file = OYK_BUF_INIT;
	struct oyk_api_export *x = oyk_api_export_new(a, query, &t, name,
						      &status, &out);
	if (!x)
		fail_msg("%s: %d %s", query, status, out.data);
	assert_int_equal(status, 200);
	assert_string_equal(t, type);
	assert_string_equal(name, filename);
	char err[400];
	int r, steps = 0;
	while ((r = oyk_api_export_next(x, &file, err, sizeof err)) == 1)
		steps++;
	assert_int_equal(r, 0);
	oyk_api_export_free(x);
	oyk_buf_free(&out);
	*len = file.len;
	return file.data ? file.data : strdup("");
}

static int lines_of(const char *s)
{
	int n = 0;
	for (; *s; s++)
		n += *s == '\n';
	return n;
}

static void export_arguments(void **state)
{
	(void)state;
	struct record rec;
	struct oyk_db *db = prepare(path("dse.db"), &rec);
	oyk_db_close(db);
	struct oyk_api *a = oyk_api_new(path("dse.db"));
	size_t len;
	char *f = export_all(a, "table=genomes&format=jsonl", "application/jsonl",
			     "oyk-genomes.jsonl", &len);
	assert_int_equal(lines_of(f), R1_GENOMES + R2_GENOMES);
	free(f);
	f = export_all(a, "format=jsonl&table=genomes&run=1", "application/jsonl",
		       "oyk-genomes.jsonl", &len);
	assert_int_equal(lines_of(f), R1_GENOMES);
	assert_null(strstr(f, rec.r2[0].g.id));
	free(f);
	f = export_all(a, "table=genomes&format=jsonl&fitness=5%3A8",
		       "application/jsonl", "oyk-genomes.jsonl", &len);
	assert_int_equal(lines_of(f), 3);
	free(f);
	char q[128];
	snprintf(q, sizeof q, "table=lineage&format=csv&lineage=%s",
		 rec.r2[1].label);
	f = export_all(a, q, "text/csv; charset=utf-8", "oyk-lineage.csv", &len);
	assert_int_equal(lines_of(f), 1 + 3); /* the header, 3 rows */
	free(f);
	f = export_all(a, "table=runs&format=parquet&run=2",
		       "application/vnd.apache.parquet", "oyk-runs.parquet", &len);
	assert_true(len > 8);
	assert_memory_equal(f, "PAR1", 4);
	assert_memory_equal(f + len - 4, "PAR1", 4);
	free(f);
	f = export_all(a, "table=generations&format=csv&run=2&generation=1:",
		       "text/csv; charset=utf-8", "oyk-generations.csv", &len);
	assert_int_equal(lines_of(f), 1 + 2);
	free(f);
	f = export_all(a, "table=populations&format=jsonl&run=2&generation=0:0"
		       "&fitness=0:100", "application/jsonl",
		       "oyk-populations.jsonl", &len);
	free(f);

	static const struct { const char *query, *says; } bad[] = {
		{ "", "table is needed" }, { "format=csv", "table is needed" },
		{ "table=genomes", "format is needed" },
		{ "table=nope&format=csv", "table: 'nope' is not one of" },
		{ "table=genomes&format=xml", "format: 'xml' is not one of" },
		{ "table=Genomes&format=csv", "table" },
		{ "table=genomes&format=csv&table=runs", "twice" },
		{ "table=genomes&format=csv&format=csv", "twice" },
		{ "table=runs&format=csv&fitness=1:2", "the runs table has no "
		  "fitness filter" },
		{ "table=runs&format=csv&generation=1:2", "no generation filter" },
		{ "table=runs&format=csv&lineage=0-abc", "no lineage filter" },
		{ "table=generations&format=csv&fitness=1:", "no fitness filter" },
		{ "table=generations&format=csv&lineage=x", "no lineage filter" },
		{ "table=populations&format=csv&lineage=x", "no lineage filter" },
		{ "table=lineage&format=csv&fitness=1:", "no fitness filter" },
		{ "table=genomes&format=csv&run=0", "run" },
		{ "table=genomes&format=csv&generation=3:1", "generation" },
		{ "table=genomes&format=csv&limit=5", "'limit' is not a "
		  "parameter here (table, format, run, generation, fitness, "
		  "lineage)" },
		{ "table=genomes&format=csv&cursor=5", "cursor" },
		{ "table=genomes&format=%zz", "escape" },
	};
	struct oyk_api *none = oyk_api_new(path("dse-none.db"));
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
		const char *t = "untouched";
		char name[48] = "untouched";
		int status = 0;
		struct oyk_buf out = OYK_BUF_INIT;
		assert_null(oyk_api_export_new(a, bad[i].query, &t, name, &status,
					       &out));
		if (status != 400 || !strstr(out.data, bad[i].says))
			fail_msg("%s: %d %s, expected 400 saying '%s'",
				 bad[i].query, status, out.data, bad[i].says);
		assert_string_equal(t, "untouched");
		is_error(json_loads(out.data, 0, NULL));
		oyk_buf_free(&out);
	}
	/* no record yet: 503, and nothing is made */
	const char *t;
	char name[48];
	int status;
	struct oyk_buf out = OYK_BUF_INIT;
	assert_null(oyk_api_export_new(none, "table=genomes&format=csv", &t, name,
				       &status, &out));
	assert_int_equal(status, 503);
	assert_non_null(strstr(out.data, "no record yet"));
	assert_int_equal(access(path("dse-none.db"), F_OK), -1);
	/* but a bad request is still a bad request */
	assert_null(oyk_api_export_new(none, "table=x&format=csv", &t, name,
				       &status, &out));
	assert_int_equal(status, 400);
	/* a file that is not a record */
	FILE *fp = fopen(path("dse-none.db"), "w");
	fputs("not a database, only some text long enough to look at\n", fp);
	fclose(fp);
	assert_null(oyk_api_export_new(none, "table=genomes&format=csv", &t, name,
				       &status, &out));
	assert_int_equal(status, 503);
	assert_non_null(strstr(out.data, "cannot read the record"));
	oyk_buf_free(&out);
	oyk_api_export_free(NULL);
	/* oyk_api_get does not stream them */
	is_error(get(a, "/api/dataset/exports", "table=genomes&format=csv", NULL,
		     404));
	oyk_api_free(none);
	oyk_api_free(a);
}

/* A trajectory whose reals JSON cannot hold (a NaN fitness so far, an
 * infinite timestep: a blob another writer made, or a damaged one that
 * still matches its row) is answered and exported as JSON, those values
 * null (the answer was invalid JSON: found by tests/fuzz/fuzz_api.c). */
static void trajectory_reals_json_lacks(void **state)
{
	(void)state;
	struct record rec;
	char err[400];
	struct oyk_db *db = prepare(path("nan.db"), &rec);
	const struct oyk_genome *g = &rec.r2[0].g;
	int nj = oyk_genome_joints(g);
	struct oyk_traj t = { 0 };
	oyk_traj_init(&t, nj, 60, INFINITY);
	double obs[OYK_IN_MAX] = { 0 }, act[OYK_JOINT_MAX] = { 0 };
	double pose[OYK_TRAJ_POSE] = { 0, 0, 0.5, 1, 0, 0, 0 };
	assert_int_equal(oyk_traj_add(&t, 0, 0.0, obs, act, pose), 0);
	assert_int_equal(oyk_traj_add(&t, 8, NAN, obs, act, pose), 0);
	assert_int_equal(oyk_traj_add(&t, 16, 0.5, obs, act, pose), 0);
	struct oyk_traj_record tr = { 0 };
	assert_int_equal(oyk_traj_encode(&t, &tr, err, sizeof err), 0);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	assert_int_equal(oyk_db_trajectory_insert(db, rec.run2, 0, g->id, &tr, err,
						  sizeof err), 0);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	oyk_buf_free(&tr.blob);
	oyk_traj_free(&t);
	oyk_db_close(db);
	struct oyk_api *a = oyk_api_new(path("nan.db"));
	char q[64];
	snprintf(q, sizeof q, "genome=%s", g->id);
	json_t *v = get(a, "/api/dataset/trajectories", q, NULL, 200);
	json_t *c = json_object_get(v, "columns");
	json_t *fso = json_object_get(c, "fitness_so_far");
	assert_int_equal(json_array_size(fso), 3);
	assert_true(json_real_value(json_array_get(fso, 0)) == 0.0);
	assert_true(json_is_null(json_array_get(fso, 1)));
	assert_true(json_real_value(json_array_get(fso, 2)) == 0.5);
	for (size_t i = 0; i < 3; i++) /* 0 × inf, then inf */
		assert_true(json_is_null(json_array_get(json_object_get(c, "t"), i)));
	json_decref(v);
	size_t len;
	char *f = export_all(a, "table=trajectories&format=jsonl&run=2",
			     "application/jsonl", "oyk-trajectories.jsonl", &len);
	assert_int_equal(lines_of(f), 3);
	char *second = strchr(f, '\n') + 1;
	json_t *row = json_loadb(second, (size_t)(strchr(second, '\n') - second),
				 0, NULL);
	assert_non_null(row);
	assert_true(json_is_null(json_object_get(row, "fitness_so_far")));
	assert_true(json_is_null(json_object_get(row, "t")));
	json_decref(row);
	free(f);
	oyk_api_free(a);
}

static void unknown_endpoints(void **state)
{
	(void)state;
	struct oyk_api *a = oyk_api_new(path("none.db"));
	static const char *const nope[] = {
		"/api/nope", "/api", "/api/", "/api/stats/", "/api/statsx",
		"/api/genomes", "/api/run/pause", "/api/run/resume", "/",
		"/api/lineage/x", "/API/stats", "",
	};
	for (size_t i = 0; i < sizeof nope / sizeof *nope; i++) {
		json_t *v = get(a, nope[i], NULL, NULL, 404);
		assert_string_equal(str_of(v, "error"), "no such endpoint");
		is_error(v);
	}
	oyk_api_free(a);

	static const char *const known[] = {
		"/api/stats", "/api/lineage", "/api/genome", "/api/genome/",
		"/api/genome/abc", "/api/generations", "/api/biosphere",
		"/api/run", "/api/runs", "/api/dataset/genomes",
		"/api/dataset/exports", "/api/dataset/trajectories",
	};
	for (size_t i = 0; i < sizeof known / sizeof *known; i++)
		if (!oyk_api_known(known[i]))
			fail_msg("oyk_api_known(\"%s\") is 0", known[i]);
	static const char *const unknown[] = {
		"/api/genomes", "/api/nope", "/api", "/api/", "/api/stats/",
		"/api/run/pause", "/api/run/resume", "/api/runs/", "", "/",
		"/api/biospherex", "/stream", "/api/dataset", "/api/dataset/",
		"/api/dataset/genomes/", "/api/dataset/genome",
		"/api/dataset/exports/x", "/api/dataset/trajectories/",
		"/api/dataset/trajectory",
	};
	for (size_t i = 0; i < sizeof unknown / sizeof *unknown; i++)
		if (oyk_api_known(unknown[i]))
			fail_msg("oyk_api_known(\"%s\") is 1", unknown[i]);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(stats_counts_and_live),
		cmocka_unit_test(lineage_top_ten_of_the_latest_run),
		cmocka_unit_test(kept_until_the_record_changes),
		cmocka_unit_test(genome_byte_for_byte),
		cmocka_unit_test(generations_with_arguments),
		cmocka_unit_test(biosphere_and_run_shapes),
		cmocka_unit_test(missing_db_until_it_exists),
		cmocka_unit_test(record_being_made_or_not_ours),
		cmocka_unit_test(counts_whole_then_incremental),
		cmocka_unit_test(dataset_pages_in_rowid_order),
		cmocka_unit_test(dataset_filters),
		cmocka_unit_test(dataset_bad_requests),
		cmocka_unit_test(dataset_exactly_once_while_rows_come),
		cmocka_unit_test(dataset_bounded_scan),
		cmocka_unit_test(export_arguments),
		cmocka_unit_test(trajectory_reals_json_lacks),
		cmocka_unit_test(unknown_endpoints),
	};
	return cmocka_run_group_tests_name("api", tests, setup, teardown);
}
