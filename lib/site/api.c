/* api — the REST answers of the live site (oyk-serve(1) REST, and what the pages need),
 * from the record opened read-only and the server's live state. Every
 * answer is a few indexed lookups, whatever the size of the record: the
 * counts of /api/stats are kept up to date from the rows added since the
 * last request. */
#include <math.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "site/siteint.h"

struct oyk_api *oyk_api_new(const char *db_path)
{
	struct oyk_api *a = calloc(1, sizeof *a);
	if (!a || !(a->path = strdup(db_path))) {
		free(a);
		return NULL;
	}
	pthread_mutex_init(&a->mu, NULL);
	return a;
}

void oyk_api_free(struct oyk_api *a)
{
	if (!a)
		return;
	oyk_db_close(a->db);
	oyk_buf_free(&a->lineage);
	pthread_mutex_destroy(&a->mu);
	free(a->path);
	free(a);
}

/* The record in *h: NULL while there is none yet (no file, or one still
 * being made: no schema). -1 when there is a file that cannot be read as
 * an oyk record (a->err says why); the open is tried again next time. */
/* (the opening and closing under a->mu: oyk_api_interrupt) */
static int open_db(struct oyk_api *a, sqlite3 **h)
{
	*h = NULL;
	a->err[0] = '\0';
	if (!a->db) {
		if (access(a->path, F_OK))
			return 0;
		a->db = oyk_db_open(a->path, OYK_DB_READONLY, a->err,
				    sizeof a->err);
		if (!a->db)
			return -1;
		if (oyk_db_version(a->db) == 0) {
			oyk_db_close(a->db); /* not made yet */
			a->db = NULL;
			return 0;
		}
		a->counted_version = a->lineage_version = -1;
	}
	*h = oyk_db_handle(a->db);
	return 0;
}

int oyk_api_db(struct oyk_api *a, sqlite3 **h)
{
	pthread_mutex_lock(&a->mu);
	int rc = open_db(a, h);
	pthread_mutex_unlock(&a->mu);
	return rc;
}

void oyk_api_interrupt(struct oyk_api *a)
{
	pthread_mutex_lock(&a->mu);
	if (a->db)
		sqlite3_interrupt(oyk_db_handle(a->db));
	pthread_mutex_unlock(&a->mu);
}

const char *oyk_api_path(const struct oyk_api *a)
{
	return a->path;
}

sqlite3_stmt *oyk_api_prep(sqlite3 *h, const char *sql)
{
	sqlite3_stmt *st = NULL;
	if (h && sqlite3_prepare_v2(h, sql, -1, &st, NULL) != SQLITE_OK) {
		sqlite3_finalize(st);
		return NULL;
	}
	return st;
}

int64_t oyk_api_one_int(sqlite3 *h, const char *sql, int64_t arg, int *ok)
{
	sqlite3_stmt *st = oyk_api_prep(h, sql);
	*ok = 0;
	if (!st)
		return 0;
	if (strchr(sql, '?'))
		sqlite3_bind_int64(st, 1, arg);
	int64_t v = 0;
	if (sqlite3_step(st) == SQLITE_ROW) {
		v = sqlite3_column_int64(st, 0);
		*ok = 1;
	}
	sqlite3_finalize(st);
	return v;
}

int oyk_api_unavailable(struct oyk_buf *out, sqlite3 *h)
{
	char msg[300];
	oyk_db_sql_error(h, "cannot read the record", msg, sizeof msg);
	return oyk_json_error(out, 503, msg);
}

int oyk_api_unreadable(struct oyk_api *a, struct oyk_buf *out)
{
	char msg[500];
	snprintf(msg, sizeof msg, "cannot read the record: %s", a->err);
	return oyk_json_error(out, 503, msg);
}

/* Count everything up to the newest rows, in one snapshot: the smallest
 * index for the genomes, the founders' partial index for the founders;
 * tens of milliseconds on a million genomes. */
static int count_all(struct oyk_api *a, sqlite3 *h)
{
	int ok[5];
	if (sqlite3_exec(h, "BEGIN", NULL, NULL, NULL) != SQLITE_OK)
		return -1;
	int64_t top = oyk_api_one_int(h, "SELECT max(rowid) FROM genomes", 0, &ok[0]);
	int64_t n = oyk_api_one_int(h, "SELECT count(*) FROM genomes", 0, &ok[1]);
	int64_t f = oyk_api_one_int(h, "SELECT count(*) FROM genomes WHERE parent_id "
			    "IS NULL", 0, &ok[2]);
	int64_t gtop = oyk_api_one_int(h, "SELECT max(rowid) FROM generations", 0,
			       &ok[3]);
	int64_t gn = oyk_api_one_int(h, "SELECT count(*) FROM generations", 0, &ok[4]);
	sqlite3_exec(h, "COMMIT", NULL, NULL, NULL);
	for (int i = 0; i < 5; i++)
		if (!ok[i])
			return -1;
	a->genomes = n;
	a->founders = f;
	a->genomes_seen = top;
	a->generations = gn;
	a->generations_seen = gtop;
	return 0;
}

/* Add the n counts of sql over the rowids (from, to] to *add[0..n). */
static int add_counts(sqlite3 *h, const char *sql, int64_t from, int64_t to,
		      int64_t *const *add, int n)
{
	sqlite3_stmt *st = oyk_api_prep(h, sql);
	if (!st)
		return -1;
	sqlite3_bind_int64(st, 1, from);
	sqlite3_bind_int64(st, 2, to);
	int rc = sqlite3_step(st) == SQLITE_ROW ? 0 : -1;
	for (int i = 0; rc == 0 && i < n; i++)
		*add[i] += sqlite3_column_int64(st, i);
	sqlite3_finalize(st);
	return rc;
}

/* Bring the counts up to date with the rows added since the last call
 * (rows are never deleted; a record that shrank is counted afresh). */
/* The record's data version on h (-2 when it cannot be read). */
static int64_t data_version(sqlite3 *h)
{
	int ok;
	int64_t v = oyk_api_one_int(h, "PRAGMA data_version", 0, &ok);
	return ok ? v : -2;
}

static int count(struct oyk_api *a, sqlite3 *h)
{
	/* nothing committed since the last count: it stands */
	int64_t version = data_version(h);
	if (version >= 0 && version == a->counted_version)
		return 0;
	int ok;
	int64_t top = oyk_api_one_int(h, "SELECT max(rowid) FROM genomes", 0, &ok);
	if (!ok)
		return -1;
	int64_t gtop = oyk_api_one_int(h, "SELECT max(rowid) FROM generations", 0, &ok);
	if (!ok)
		return -1;
	if (top < a->genomes_seen || gtop < a->generations_seen ||
	    (a->genomes_seen == 0 && top > 0)) {
		if (count_all(a, h))
			return -1;
		a->counted_version = version;
		return 0;
	}
	if (top > a->genomes_seen) {
		int64_t *add[] = { &a->genomes, &a->founders };
		if (add_counts(h, "SELECT count(*), count(*) FILTER (WHERE "
			       "parent_id IS NULL) FROM genomes WHERE rowid > ? "
			       "AND rowid <= ?", a->genomes_seen, top, add, 2))
			return -1;
		a->genomes_seen = top;
	}
	if (gtop > a->generations_seen) {
		int64_t *add[] = { &a->generations };
		if (add_counts(h, "SELECT count(*) FROM generations WHERE rowid "
			       "> ? AND rowid <= ?", a->generations_seen, gtop,
			       add, 1))
			return -1;
		a->generations_seen = gtop;
	}
	a->counted_version = version;
	return 0;
}

int oyk_api_warm(struct oyk_api *a)
{
	sqlite3 *h;
	if (oyk_api_db(a, &h))
		return -1;
	return h ? count(a, h) : 0;
}

/* A real of an answer. JSON has no NaN or infinities: a value the record
 * should never hold (a trajectory's time or fitness so far in a blob
 * another writer made, or a damaged one) is null, as float32 ones are. */
static int stats(struct oyk_api *a, const struct oyk_live *live,
		 struct oyk_buf *out)
{
	sqlite3 *h;
	if (oyk_api_db(a, &h))
		return oyk_api_unreadable(a, out);
	if (h && count(a, h))
		return oyk_api_unavailable(out, h);
	if (!h) /* none yet, or made anew */
		a->genomes = a->founders = a->generations = 0;
	oyk_buf_printf(out, "{\"morphologies_catalogued\":%lld,"
			    "\"generations_observed\":%lld,"
			    "\"trajectories_recorded\":%lld,"
			    "\"lineages_diverged\":%lld,\"residents_count\":%d,"
			    "\"biosphere_uptime\":",
		       (long long)a->genomes, (long long)a->generations,
		       (long long)a->generations * OYK_POP_SIZE * 750,
		       (long long)a->founders, live->residents_count);
	oyk_buf_real_or_null(out, live->biosphere_uptime);
	oyk_buf_printf(out, ",\"biosphere_active\":%s}",
		       live->biosphere_active ? "true" : "false");
	return 200;
}

/* 1 with the latest run in *run, 0 when there is none, -1 when the
 * record cannot be read. */
static int latest_run(sqlite3 *h, int64_t *run)
{
	int ok;
	*run = oyk_api_one_int(h, "SELECT max(id) FROM runs", 0, &ok);
	if (!ok)
		return -1;
	return *run > 0;
}

static int lineage_query(sqlite3 *h,
			 struct oyk_buf *out);

/* /api/lineage, the Lab's every few seconds for every visitor: made once
 * per change of the record, and kept. */
static int lineage(struct oyk_api *a, struct oyk_buf *out)
{
	sqlite3 *h;
	if (oyk_api_db(a, &h))
		return oyk_api_unreadable(a, out);
	int64_t version = h ? data_version(h) : -2;
	if (version >= 0 && version == a->lineage_version) {
		a->kept_answers++;
		oyk_buf_append(out, a->lineage.data, a->lineage.len);
		return 200;
	}
	int status = lineage_query(h, out);
	if (status == 200 && version >= 0) {
		oyk_buf_reset(&a->lineage);
		oyk_buf_append(&a->lineage, out->data, out->len);
		a->lineage_version = version;
	}
	return status;
}

static int lineage_query(sqlite3 *h, struct oyk_buf *out)
{
	int64_t run;
	int have = h ? latest_run(h, &run) : 0;
	if (have < 0)
		return oyk_api_unavailable(out, h);
	if (!have) {
		oyk_buf_puts(out, "{\"run_id\":null,\"genomes\":[]}");
		return 200;
	}
	sqlite3_stmt *st = oyk_api_prep(h, "SELECT g.id, g.generation, g.fitness, "
				"g.n_segments, g.n_joints, l.label, g.parent_id "
				"FROM genomes g LEFT JOIN lineage l ON "
				"l.genome_id = g.id WHERE g.run_id = ? ORDER BY "
				"g.fitness DESC LIMIT 10");
	if (!st)
		return oyk_api_unavailable(out, h);
	sqlite3_bind_int64(st, 1, run);
	oyk_buf_printf(out, "{\"run_id\":%lld,\"genomes\":[", (long long)run);
	int n = 0, rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		const char *id = (const char *)sqlite3_column_text(st, 0);
		long long gen = sqlite3_column_int64(st, 1);
		const char *label = (const char *)sqlite3_column_text(st, 5);
		const char *parent = (const char *)sqlite3_column_text(st, 6);
		char own[32];
		if (!label)
			label = oyk_lineage_label(own, gen, id);
		oyk_json_printf(out, "%s{\"id\":%j,\"id_short\":\"%.8s\","
				     "\"generation\":%lld,\"fitness\":", n++ ? "," : "",
			        id, id, gen);
		oyk_buf_real_or_null(out, sqlite3_column_double(st, 2));
		oyk_buf_printf(out, ",\"n_segments\":%d,\"n_joints\":%d,"
				    "\"lineage\":", sqlite3_column_int(st, 3),
			       sqlite3_column_int(st, 4));
		oyk_json_print_string(out, label, strlen(label));
		oyk_buf_puts(out, ",\"parent_id\":");
		if (parent)
			oyk_json_printf(out, "%j", parent);
		else
			oyk_buf_puts(out, "null");
		oyk_buf_puts(out, "}");
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return oyk_api_unavailable(out, h);
	oyk_buf_puts(out, "]}");
	return 200;
}

static int genome(struct oyk_api *a, const char *id, struct oyk_buf *out)
{
	if (!*id)
		return oyk_json_error(out, 400, "no genome id after /api/genome/");
	sqlite3 *h;
	if (oyk_api_db(a, &h))
		return oyk_api_unreadable(a, out);
	sqlite3_stmt *st = oyk_api_prep(h, "SELECT genome_json FROM genomes WHERE id = ?");
	if (h && !st)
		return oyk_api_unavailable(out, h);
	if (!st)
		return oyk_json_error(out, 404, "no such genome");
	sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
	int rc = sqlite3_step(st);
	if (rc == SQLITE_ROW) {
		oyk_buf_append(out, (const char *)sqlite3_column_text(st, 0),
			       sqlite3_column_bytes(st, 0));
		sqlite3_finalize(st);
		return 200;
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return oyk_api_unavailable(out, h);
	return oyk_json_error(out, 404, "no such genome");
}

static int generations(struct oyk_api *a, const char *q, struct oyk_buf *out)
{
	long run = 0, from = 0, limit = 1000;
	int status = 0;
	if (oyk_api_int_arg(q, "run", 1, 1L << 62, &run, out, &status) < 0 ||
	    oyk_api_int_arg(q, "from", 0, 1L << 62, &from, out, &status) < 0 ||
	    oyk_api_int_arg(q, "limit", 1, 10000, &limit, out, &status) < 0)
		return status;
	sqlite3 *h;
	if (oyk_api_db(a, &h))
		return oyk_api_unreadable(a, out);
	int64_t r = run;
	int have = h ? (run ? 1 : latest_run(h, &r)) : 0;
	if (have < 0)
		return oyk_api_unavailable(out, h);
	if (!have) {
		if (run)
			return oyk_json_error(out, 404, "no such run");
		oyk_buf_puts(out, "{\"run_id\":null,\"last_generation\":null,"
				  "\"generations\":[]}");
		return 200;
	}
	int ok;
	if (!oyk_api_one_int(h, "SELECT count(*) FROM runs WHERE id = ?", r, &ok))
		return ok ? oyk_json_error(out, 404, "no such run") : oyk_api_unavailable(out, h);
	sqlite3_stmt *st = oyk_api_prep(h, "SELECT g.generation, g.best_fitness, "
				"g.mean_fitness, " OYK_LINEAGES_ALIVE_SQL " FROM "
				"generations g WHERE g.run_id = ? AND "
				"g.generation >= ? ORDER BY g.generation LIMIT ?");
	if (!st)
		return oyk_api_unavailable(out, h);
	int64_t last = oyk_api_one_int(h, "SELECT max(generation) FROM generations "
			       "WHERE run_id = ?", r, &ok);
	sqlite3_bind_int64(st, 1, r);
	sqlite3_bind_int64(st, 2, from);
	sqlite3_bind_int64(st, 3, limit);
	oyk_buf_printf(out, "{\"run_id\":%lld,\"last_generation\":",
		       (long long)r);
	if (ok && oyk_api_one_int(h, "SELECT count(*) FROM generations WHERE run_id = ?",
			  r, &ok))
		oyk_buf_printf(out, "%lld", (long long)last);
	else
		oyk_buf_puts(out, "null");
	oyk_buf_puts(out, ",\"generations\":[");
	int n = 0, rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		oyk_buf_printf(out, "%s{\"generation\":%lld,\"best_fitness\":",
			       n++ ? "," : "",
			       (long long)sqlite3_column_int64(st, 0));
		oyk_buf_real_or_null(out, sqlite3_column_double(st, 1));
		oyk_buf_puts(out, ",\"mean_fitness\":");
		oyk_buf_real_or_null(out, sqlite3_column_double(st, 2));
		oyk_buf_printf(out, ",\"lineages_alive\":%lld}",
			       (long long)sqlite3_column_int64(st, 3));
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return oyk_api_unavailable(out, h);
	oyk_buf_puts(out, "]}");
	return 200;
}

/* GET /api/runs: every run, newest first, with its seed, settings and
 * how far it got (at most 1000: the newest). */
static int runs(struct oyk_api *a, struct oyk_buf *out)
{
	sqlite3 *h;
	if (oyk_api_db(a, &h))
		return oyk_api_unreadable(a, out);
	if (!h) {
		oyk_buf_puts(out, "{\"runs\":[]}");
		return 200;
	}
	sqlite3_stmt *st = oyk_api_prep(h, "SELECT r.id, r.seed, r.started_at, "
				"s.generations_target, s.eval_duration, "
				"coalesce(s.density, " OYK_DENSITY_LEGACY_SQL "), "
				"s.oyk_version, (SELECT count(*) FROM generations "
				"g WHERE g.run_id = r.id), (SELECT max(best_fitness) "
				"FROM generations g WHERE g.run_id = r.id) FROM runs "
				"r LEFT JOIN run_settings s ON s.run_id = r.id "
				"ORDER BY r.id DESC LIMIT 1000");
	if (!st)
		return oyk_api_unavailable(out, h);
	oyk_buf_puts(out, "{\"runs\":[");
	int n = 0, rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		/* the seed's 64 bits are stored signed: given back as given */
		oyk_buf_printf(out, "%s{\"run_id\":%lld,\"seed\":%llu,"
			       "\"started_at\":", n++ ? "," : "",
			       (long long)sqlite3_column_int64(st, 0),
			       (unsigned long long)sqlite3_column_int64(st, 1));
		oyk_buf_real_or_null(out, sqlite3_column_double(st, 2));
		oyk_buf_puts(out, ",\"generations_target\":");
		if (sqlite3_column_type(st, 3) == SQLITE_NULL)
			oyk_buf_puts(out, "null");
		else
			oyk_buf_printf(out, "%lld",
				       (long long)sqlite3_column_int64(st, 3));
		oyk_buf_puts(out, ",\"eval_duration\":");
		if (sqlite3_column_type(st, 4) == SQLITE_NULL)
			oyk_buf_puts(out, "null");
		else
			oyk_buf_real_or_null(out, sqlite3_column_double(st, 4));
		oyk_buf_puts(out, ",\"density\":");
		oyk_buf_real_or_null(out, sqlite3_column_double(st, 5));
		oyk_buf_puts(out, ",\"oyk_version\":");
		const char *v = (const char *)sqlite3_column_text(st, 6);
		if (v)
			oyk_json_print_string(out, v, strlen(v));
		else
			oyk_buf_puts(out, "null");
		oyk_buf_printf(out, ",\"generations\":%lld,\"best_fitness\":",
			       (long long)sqlite3_column_int64(st, 7));
		if (sqlite3_column_type(st, 8) == SQLITE_NULL)
			oyk_buf_puts(out, "null");
		else
			oyk_buf_real_or_null(out, sqlite3_column_double(st, 8));
		oyk_buf_puts(out, "}");
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return oyk_api_unavailable(out, h);
	oyk_buf_puts(out, "]}");
	return 200;
}

static int biosphere(const struct oyk_live *live, struct oyk_buf *out)
{
	oyk_buf_printf(out, "{\"active\":%s,\"uptime\":",
		       live->biosphere_active ? "true" : "false");
	oyk_buf_real_or_null(out, live->biosphere_uptime);
	oyk_buf_printf(out, ",\"residents_count\":%d,\"residents\":[",
		       live->residents_count);
	for (int i = 0; i < live->residents_count; i++) {
		const struct oyk_live_resident *r = &live->residents[i];
		oyk_json_printf(out, "%s{\"creature_id\":%j,\"lineage\":",
			        i ? "," : "", r->id);
		oyk_json_print_string(out, r->lineage, strlen(r->lineage));
		oyk_buf_puts(out, ",\"fitness_origin\":");
		oyk_buf_real_or_null(out, r->fitness_origin);
		double age = live->biosphere_uptime - r->born;
		oyk_buf_puts(out, ",\"age_seconds\":");
		oyk_buf_real_or_null(out, age > 0 ? round(age * 1e3) / 1e3 : 0.0);
		oyk_buf_printf(out, ",\"slot\":%d}", r->slot);
	}
	oyk_buf_puts(out, "],\"stats\":");
	oyk_buf_puts(out, live->biosphere_stats[0] ? live->biosphere_stats
						   : "null");
	oyk_buf_puts(out, "}");
	return 200;
}

static int run_state(struct oyk_api *a, const struct oyk_live *live,
		     struct oyk_buf *out)
{
	sqlite3 *h;
	if (oyk_api_db(a, &h))
		return oyk_api_unreadable(a, out);
	int64_t run = 0;
	struct oyk_run_info ri = { 0 };
	char err[300];
	int have = h ? latest_run(h, &run) : 0;
	if (have < 0)
		return oyk_api_unavailable(out, h);
	if (have && oyk_db_run_find(a->db, run, &ri, err, sizeof err))
		return oyk_json_error(out, 503, err);
	oyk_buf_puts(out, "{\"run_id\":");
	if (have)
		oyk_buf_printf(out, "%lld", (long long)run);
	else
		oyk_buf_puts(out, "null");
	oyk_buf_printf(out, ",\"paused\":%s,\"evolve_running\":%s,"
			    "\"last_generation\":",
		       live->paused ? "true" : "false",
		       live->evolve_running ? "true" : "false");
	if (have && ri.last_generation >= 0)
		oyk_buf_printf(out, "%ld", ri.last_generation);
	else
		oyk_buf_puts(out, "null");
	oyk_buf_puts(out, ",\"best_fitness\":");
	if (have && ri.has_best)
		oyk_buf_real_or_null(out, ri.best);
	else
		oyk_buf_puts(out, "null");
	/* when the run began, Unix seconds: the pages show its runtime */
	oyk_buf_puts(out, ",\"started_at\":");
	sqlite3_stmt *st = have ? oyk_api_prep(h, "SELECT started_at FROM runs "
				       "WHERE id = ?") : NULL;
	if (have && !st)
		return oyk_api_unavailable(out, h);
	if (st) {
		sqlite3_bind_int64(st, 1, run);
		if (sqlite3_step(st) == SQLITE_ROW)
			oyk_buf_real_or_null(out, sqlite3_column_double(st, 0));
		else
			oyk_buf_puts(out, "null");
		sqlite3_finalize(st);
	} else {
		oyk_buf_puts(out, "null");
	}
	oyk_buf_puts(out, "}");
	return 200;
}

/* the family tree (lib/record/tree.c): a run's nodes, or one genome's
 * ancestry when id is given */
static int family_tree(struct oyk_api *a, const char *query, const char *id,
		       struct oyk_buf *out)
{
	sqlite3 *h;
	if (oyk_api_db(a, &h))
		return oyk_api_unreadable(a, out);
	return id ? oyk_tree_ancestry(h, id, out)
		  : oyk_tree_nodes(h, query ? query : "", out);
}

int oyk_api_get(struct oyk_api *a, const char *path, const char *query,
		const struct oyk_live *live, struct oyk_buf *out)
{
	oyk_buf_reset(out);
	if (!strcmp(path, "/api/stats"))
		return stats(a, live, out);
	if (!strcmp(path, "/api/lineage"))
		return lineage(a, out);
	if (!strcmp(path, "/api/genome") || !strcmp(path, "/api/genome/"))
		return genome(a, "", out);
	if (!strcmp(path, "/api/lineage/tree"))
		return family_tree(a, query, NULL, out);
	if (!strncmp(path, "/api/genome/", 12) &&
	    strlen(path) == 12 + OYK_ID_LEN + 9 &&
	    !strcmp(path + 12 + OYK_ID_LEN, "/ancestry")) {
		char id[OYK_ID_LEN + 1];
		snprintf(id, sizeof id, "%.32s", path + 12);
		return family_tree(a, NULL, id, out);
	}
	if (!strncmp(path, "/api/genome/", 12)) {
		if (strchr(path + 12, '/'))
			return oyk_json_error(out, 404, "no such genome");
		return genome(a, path + 12, out);
	}
	if (!strcmp(path, "/api/generations"))
		return generations(a, query, out);
	if (!strcmp(path, "/api/runs"))
		return runs(a, out);
	if (!strcmp(path, "/api/biosphere"))
		return biosphere(live, out);
	if (!strcmp(path, "/api/run"))
		return run_state(a, live, out);
	if (!strcmp(path, "/api/dataset/genomes"))
		return oyk_api_dataset_genomes(a, query, out);
	if (!strcmp(path, "/api/dataset/exports"))
		return oyk_json_error(out, 404, "no such endpoint here: exports are "
			     "streamed (oyk_api_export_new)");
	if (!strcmp(path, "/api/dataset/trajectories")) {
		char id[OYK_ID_LEN + 1];
		int status = oyk_api_trajectory(a, query, id, out);
		return status ? status : oyk_json_error(out, 404, "no such endpoint "
					       "here: format=parquet is "
					       "streamed (oyk_api_trajectory_new)");
	}
	return oyk_json_error(out, 404, "no such endpoint");
}

int oyk_api_known(const char *path)
{
	static const char *const get[] = { "/api/stats", "/api/lineage",
		"/api/lineage/tree",
		"/api/generations", "/api/runs", "/api/biosphere", "/api/run",
		"/api/dataset/genomes", "/api/dataset/exports",
		"/api/dataset/trajectories", NULL };
	for (int i = 0; get[i]; i++)
		if (!strcmp(path, get[i]))
			return 1;
	return !strncmp(path, "/api/genome", 11) &&
	       (path[11] == '\0' || path[11] == '/');
}
