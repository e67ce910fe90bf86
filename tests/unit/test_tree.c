/* tree: the family tree's REST answers and Newick over a record made by
 * the real evolution (two runs, short evaluations). */
#include <sqlite3.h>
#include <unistd.h>

#include "helpers.h"

static char dir[64], dbp[128];
static struct oyk_db *db;

static int setup(void **state)
{
	(void)state;
	snprintf(dir, sizeof dir, "/tmp/oyk-test-tree-XXXXXX");
	assert_non_null(mkdtemp(dir));
	snprintf(dbp, sizeof dbp, "%s/t.db", dir);
	char err[600];
	for (int run = 1; run <= 2; run++) {
		struct oyk_evolve_opts o = { .db_path = dbp, .seeded = 1,
					     .seed = (uint64_t)run,
					     .generations = run == 1 ? 14 : 3,
					     .jobs = 2, .duration = 0.2 };
		assert_int_equal(oyk_evolve(&o, err, sizeof err), 0);
	}
	db = oyk_db_open(dbp, OYK_DB_READONLY, err, sizeof err);
	assert_non_null(db);
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	oyk_db_close(db);
	char cmd[128];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	return system(cmd);
}

static json_t *get(const char *query, int want)
{
	struct oyk_buf b = OYK_BUF_INIT;
	int status = oyk_tree_nodes(oyk_db_handle(db), query, &b);
	if (status != want)
		fail_msg("%s: status %d (%s)", query, status, b.data);
	json_error_t je;
	json_t *v = json_loads(b.data, 0, &je);
	assert_non_null(v);
	oyk_buf_free(&b);
	return v;
}

static long long sql_int(const char *sql)
{
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(db), sql, -1, &st,
					    NULL), SQLITE_OK);
	assert_int_equal(sqlite3_step(st), SQLITE_ROW);
	long long v = sqlite3_column_int64(st, 0);
	sqlite3_finalize(st);
	return v;
}

/* the nodes are the run's genomes, parents before children, each
 * parent link to a node of the run */
static void nodes_are_the_runs_genomes(void **state)
{
	(void)state;
	json_t *v = get("run=1", 200);
	json_t *nodes = json_object_get(v, "nodes");
	long long n = sql_int("SELECT count(*) FROM genomes WHERE run_id = 1");
	assert_true(n > 60);
	assert_int_equal(json_array_size(nodes), n);
	assert_int_equal(json_integer_value(json_object_get(v, "count")), n);
	assert_true(json_is_null(json_object_get(v, "next")));
	json_t *seen = json_object();
	size_t i;
	json_t *x;
	int founders = 0, fresh = 0, elites = 0;
	long long born_before = 0;
	json_array_foreach(nodes, i, x) {
		const char *id = json_string_value(json_object_get(x, "id"));
		json_t *p = json_object_get(x, "parent");
		const char *origin = json_string_value(json_object_get(x, "origin"));
		long long born = json_integer_value(json_object_get(x, "born"));
		assert_true(born >= born_before);
		born_before = born;
		if (json_is_null(p)) {
			assert_string_equal(origin, born ? "fresh" : "founder");
			founders += born == 0;
			fresh += born > 0;
		} else {
			assert_string_equal(origin, "child");
			json_t *parent = json_object_get(seen, json_string_value(p));
			assert_non_null(parent); /* before its child */
			assert_int_equal(json_integer_value(json_object_get(x,
					 "generation")),
					 json_integer_value(json_object_get(parent,
					 "generation")) + 1);
			assert_true(json_integer_value(json_object_get(parent,
				    "born")) < born);
			assert_string_equal(json_string_value(json_object_get(x,
					    "lineage")),
					    json_string_value(json_object_get(parent,
					    "lineage")));
		}
		elites += json_integer_value(json_object_get(x, "elite")) > 0;
		json_object_set(seen, id, x);
	}
	assert_int_equal(founders, OYK_POP_SIZE);
	assert_int_equal(fresh, OYK_FRESH_COUNT); /* generation 10 */
	assert_true(elites >= OYK_TOP_K); /* one generation's elites at least */
	/* the sum of elite counts is the record's elite rows */
	long long er = sql_int("SELECT count(*) FROM populations WHERE run_id = 1 "
			       "AND origin = 'elite'");
	long long sum = 0;
	json_array_foreach(nodes, i, x)
		sum += json_integer_value(json_object_get(x, "elite"));
	assert_int_equal(sum, er);
	json_decref(seen);
	json_decref(v);
	/* the latest run by default */
	v = get("", 200);
	assert_int_equal(json_integer_value(json_object_get(v, "run_id")), 2);
	json_decref(v);
}

/* pages by cursor give the whole tree once; depth bounds births */
static void pages_and_depth(void **state)
{
	(void)state;
	long long n = sql_int("SELECT count(*) FROM genomes WHERE run_id = 1");
	char q[200] = "run=1&limit=7";
	long long got = 0;
	for (int page = 0; page < 100; page++) {
		json_t *v = get(q, 200);
		got += json_array_size(json_object_get(v, "nodes"));
		json_t *next = json_object_get(v, "next");
		if (json_is_null(next)) {
			json_decref(v);
			break;
		}
		assert_int_equal(json_array_size(json_object_get(v, "nodes")), 7);
		/* every other page as a browser sends it: ':' as %3A */
		const char *c = json_string_value(next), *colon = strchr(c, ':');
		assert_non_null(colon);
		snprintf(q, sizeof q, "run=1&limit=7&after=%.*s%s%s",
			 (int)(colon - c), c, page % 2 ? ":" : "%3A", colon + 1);
		json_decref(v);
	}
	assert_int_equal(got, n);
	json_t *v = get("run=1&depth=0", 200);
	assert_int_equal(json_array_size(json_object_get(v, "nodes")),
			 OYK_POP_SIZE);
	json_decref(v);
}

/* a subtree: the root and its descendants only; the ancestry of each of
 * them passes through the root and ends at a founder */
static void subtree_and_ancestry(void **state)
{
	(void)state;
	/* the founder with the most descendants */
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(db),
		"SELECT root_id, count(*) c FROM lineage WHERE run_id = 1 "
		"GROUP BY root_id ORDER BY c DESC LIMIT 1", -1, &st, NULL),
		SQLITE_OK);
	assert_int_equal(sqlite3_step(st), SQLITE_ROW);
	char root[40];
	snprintf(root, sizeof root, "%s", sqlite3_column_text(st, 0));
	long long size = sqlite3_column_int64(st, 1);
	sqlite3_finalize(st);
	assert_true(size > 1);
	char q[100];
	snprintf(q, sizeof q, "root=%s", root);
	json_t *v = get(q, 200);
	json_t *nodes = json_object_get(v, "nodes");
	assert_int_equal(json_array_size(nodes), size);
	assert_int_equal(json_integer_value(json_object_get(v, "run_id")), 1);
	size_t i;
	json_t *x;
	json_array_foreach(nodes, i, x) {
		const char *id = json_string_value(json_object_get(x, "id"));
		struct oyk_buf b = OYK_BUF_INIT;
		assert_int_equal(oyk_tree_ancestry(oyk_db_handle(db), id, &b), 200);
		json_t *a = json_loads(b.data, 0, NULL);
		assert_non_null(a);
		json_t *path = json_object_get(a, "ancestry");
		size_t n = json_array_size(path);
		assert_true(n >= 1);
		assert_string_equal(json_string_value(json_object_get(
				    json_array_get(path, 0), "id")), id);
		json_t *last = json_array_get(path, n - 1);
		assert_string_equal(json_string_value(json_object_get(last, "id")),
				    root);
		assert_true(json_is_null(json_object_get(last, "parent")));
		assert_true(json_is_true(json_object_get(a, "complete")));
		/* each step is the parent of the one before */
		for (size_t k = 1; k < n; k++)
			assert_string_equal(json_string_value(json_object_get(
					    json_array_get(path, k - 1), "parent")),
					    json_string_value(json_object_get(
					    json_array_get(path, k), "id")));
		assert_int_equal(n, json_integer_value(json_object_get(
				 json_array_get(path, 0), "generation")) + 1);
		json_decref(a);
		oyk_buf_free(&b);
	}
	json_decref(v);
	/* depth 1 under the root: it and its children */
	snprintf(q, sizeof q, "root=%s&depth=0", root);
	v = get(q, 200);
	assert_int_equal(json_array_size(json_object_get(v, "nodes")), 1);
	json_decref(v);
}

static void bad_requests(void **state)
{
	(void)state;
	const char *bad[] = { "run=0", "run=x", "limit=0", "limit=50001",
			      "depth=-1", "root=xyz", "after=3",
			      "after=1:zz", "after=1%3", "run=%00",
			      "run=1%zz", NULL };
	for (int i = 0; bad[i]; i++)
		json_decref(get(bad[i], 400));
	json_decref(get("root=0123456789abcdef0123456789abcdef", 404));
	struct oyk_buf b = OYK_BUF_INIT;
	assert_int_equal(oyk_tree_ancestry(oyk_db_handle(db),
		"0123456789abcdef0123456789abcdef", &b), 404);
	oyk_buf_reset(&b);
	assert_int_equal(oyk_tree_ancestry(oyk_db_handle(db), "abc", &b), 400);
	oyk_buf_reset(&b);
	/* no record yet: an empty tree */
	assert_int_equal(oyk_tree_nodes(NULL, "", &b), 200);
	assert_string_equal(b.data, "{\"run_id\":null,\"nodes\":[],\"next\":null}");
	oyk_buf_free(&b);
}

/* Newick: one line per run, as many labelled nodes as genomes */
static void newick_lines(void **state)
{
	(void)state;
	struct oyk_buf b = OYK_BUF_INIT;
	char err[300];
	assert_int_equal(oyk_tree_newick(db, 0, &b, err, sizeof err), 0);
	int lines = 0, colons = 0;
	for (size_t i = 0; i < b.len; i++) {
		lines += b.data[i] == '\n';
		colons += b.data[i] == ':';
	}
	assert_int_equal(lines, 2);
	assert_int_equal(colons, sql_int("SELECT count(*) FROM genomes"));
	assert_non_null(strstr(b.data, ")run_1;\n"));
	assert_non_null(strstr(b.data, ")run_2;\n"));
	oyk_buf_reset(&b);
	/* a failure of its kind: not found (the REST answer is a 404) */
	assert_int_equal(oyk_tree_newick(db, 9, &b, err, sizeof err),
			 OYK_E_NOT_FOUND);
	assert_string_equal(err, "no run 9");
	oyk_buf_free(&b);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(nodes_are_the_runs_genomes),
		cmocka_unit_test(pages_and_depth),
		cmocka_unit_test(subtree_and_ancestry),
		cmocka_unit_test(bad_requests),
		cmocka_unit_test(newick_lines),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
