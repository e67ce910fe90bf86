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

#include "site/site.h"

struct oyk_api {
	char *path;
	struct oyk_db *db;
	char err[400]; /* why the record cannot be read, or "" */
	/* counts up to these rowids */
	int64_t genomes_seen, generations_seen;
	int64_t genomes, founders, generations;
};

struct oyk_api *oyk_api_new(const char *db_path)
{
	struct oyk_api *a = calloc(1, sizeof *a);
	if (!a || !(a->path = strdup(db_path))) {
		free(a);
		return NULL;
	}
	return a;
}

void oyk_api_free(struct oyk_api *a)
{
	if (!a)
		return;
	oyk_db_close(a->db);
	free(a->path);
	free(a);
}

/* The record in *h: NULL while there is none yet (no file, or one still
 * being made: no schema). -1 when there is a file that cannot be read as
 * an oyk record (a->err says why); the open is tried again next time. */
static int db(struct oyk_api *a, sqlite3 **h)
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
	}
	*h = oyk_db_handle(a->db);
	return 0;
}

static sqlite3_stmt *prep(sqlite3 *h, const char *sql)
{
	sqlite3_stmt *st = NULL;
	if (h && sqlite3_prepare_v2(h, sql, -1, &st, NULL) != SQLITE_OK) {
		sqlite3_finalize(st);
		return NULL;
	}
	return st;
}

static int64_t one_int(sqlite3 *h, const char *sql, int64_t arg, int *ok)
{
	sqlite3_stmt *st = prep(h, sql);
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

static int error(struct oyk_buf *out, int status, const char *msg)
{
	return oyk_json_error(out, status, msg);
}

static int unavailable(struct oyk_buf *out, sqlite3 *h)
{
	char msg[300];
	oyk_db_sql_error(h, "cannot read the record", msg, sizeof msg);
	return error(out, 503, msg);
}

static int unreadable(struct oyk_api *a, struct oyk_buf *out)
{
	char msg[500];
	snprintf(msg, sizeof msg, "cannot read the record: %s", a->err);
	return error(out, 503, msg);
}

/* Count everything up to the newest rows, in one snapshot: the smallest
 * index for the genomes, the founders' partial index for the founders;
 * tens of milliseconds on a million genomes. */
static int count_all(struct oyk_api *a, sqlite3 *h)
{
	int ok[5];
	if (sqlite3_exec(h, "BEGIN", NULL, NULL, NULL) != SQLITE_OK)
		return -1;
	int64_t top = one_int(h, "SELECT max(rowid) FROM genomes", 0, &ok[0]);
	int64_t n = one_int(h, "SELECT count(*) FROM genomes", 0, &ok[1]);
	int64_t f = one_int(h, "SELECT count(*) FROM genomes WHERE parent_id "
			    "IS NULL", 0, &ok[2]);
	int64_t gtop = one_int(h, "SELECT max(rowid) FROM generations", 0,
			       &ok[3]);
	int64_t gn = one_int(h, "SELECT count(*) FROM generations", 0, &ok[4]);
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
	sqlite3_stmt *st = prep(h, sql);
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
static int count(struct oyk_api *a, sqlite3 *h)
{
	int ok;
	int64_t top = one_int(h, "SELECT max(rowid) FROM genomes", 0, &ok);
	if (!ok)
		return -1;
	int64_t gtop = one_int(h, "SELECT max(rowid) FROM generations", 0, &ok);
	if (!ok)
		return -1;
	if (top < a->genomes_seen || gtop < a->generations_seen ||
	    (a->genomes_seen == 0 && top > 0))
		return count_all(a, h);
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
	return 0;
}

int oyk_api_warm(struct oyk_api *a)
{
	sqlite3 *h;
	if (db(a, &h))
		return -1;
	return h ? count(a, h) : 0;
}

/* A real of an answer. JSON has no NaN or infinities: a value the record
 * should never hold (a trajectory's time or fitness so far in a blob
 * another writer made, or a damaged one) is null, as float32 ones are. */
static void real(struct oyk_buf *b, double x)
{
	if (!isfinite(x))
		oyk_buf_puts(b, "null");
	else
		oyk_buf_real(b, x);
}

static int stats(struct oyk_api *a, const struct oyk_live *live,
		 struct oyk_buf *out)
{
	sqlite3 *h;
	if (db(a, &h))
		return unreadable(a, out);
	if (h && count(a, h))
		return unavailable(out, h);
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
	real(out, live->biosphere_uptime);
	oyk_buf_printf(out, ",\"biosphere_active\":%s}",
		       live->biosphere_active ? "true" : "false");
	return 200;
}

/* 1 with the latest run in *run, 0 when there is none, -1 when the
 * record cannot be read. */
static int latest_run(sqlite3 *h, int64_t *run)
{
	int ok;
	*run = one_int(h, "SELECT max(id) FROM runs", 0, &ok);
	if (!ok)
		return -1;
	return *run > 0;
}

static int lineage(struct oyk_api *a, struct oyk_buf *out)
{
	sqlite3 *h;
	int64_t run;
	if (db(a, &h))
		return unreadable(a, out);
	int have = h ? latest_run(h, &run) : 0;
	if (have < 0)
		return unavailable(out, h);
	if (!have) {
		oyk_buf_puts(out, "{\"run_id\":null,\"genomes\":[]}");
		return 200;
	}
	sqlite3_stmt *st = prep(h, "SELECT g.id, g.generation, g.fitness, "
				"g.n_segments, g.n_joints, l.label, g.parent_id "
				"FROM genomes g LEFT JOIN lineage l ON "
				"l.genome_id = g.id WHERE g.run_id = ? ORDER BY "
				"g.fitness DESC LIMIT 10");
	if (!st)
		return unavailable(out, h);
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
		oyk_buf_printf(out, "%s{\"id\":\"%s\",\"id_short\":\"%.8s\","
				    "\"generation\":%lld,\"fitness\":", n++ ? "," : "",
			       id, id, gen);
		real(out, sqlite3_column_double(st, 2));
		oyk_buf_printf(out, ",\"n_segments\":%d,\"n_joints\":%d,"
				    "\"lineage\":", sqlite3_column_int(st, 3),
			       sqlite3_column_int(st, 4));
		oyk_json_print_string(out, label, strlen(label));
		oyk_buf_puts(out, ",\"parent_id\":");
		if (parent)
			oyk_buf_printf(out, "\"%s\"", parent);
		else
			oyk_buf_puts(out, "null");
		oyk_buf_puts(out, "}");
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return unavailable(out, h);
	oyk_buf_puts(out, "]}");
	return 200;
}

static int genome(struct oyk_api *a, const char *id, struct oyk_buf *out)
{
	if (!*id)
		return error(out, 400, "no genome id after /api/genome/");
	sqlite3 *h;
	if (db(a, &h))
		return unreadable(a, out);
	sqlite3_stmt *st = prep(h, "SELECT genome_json FROM genomes WHERE id = ?");
	if (h && !st)
		return unavailable(out, h);
	if (!st)
		return error(out, 404, "no such genome");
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
		return unavailable(out, h);
	return error(out, 404, "no such genome");
}

/* The value of name in a query string (name=value&...), NUL-terminated
 * into v; 0 when absent. No decoding is needed: every value we take is a
 * number. */
static int query_arg(const char *q, const char *name, char *v, size_t vsz)
{
	size_t n = strlen(name);
	for (const char *p = q; p && *p;) {
		const char *amp = strchr(p, '&');
		size_t len = amp ? (size_t)(amp - p) : strlen(p);
		if (len > n && !strncmp(p, name, n) && p[n] == '=') {
			snprintf(v, vsz, "%.*s", (int)(len - n - 1), p + n + 1);
			return 1;
		}
		p = amp ? amp + 1 : NULL;
	}
	return 0;
}

static int int_arg(const char *q, const char *name, long min, long max,
		   long *out, struct oyk_buf *body, int *status)
{
	char v[64], err[200];
	if (!query_arg(q, name, v, sizeof v))
		return 0;
	if (oyk_parse_long(v, min, max, out, name, err, sizeof err)) {
		*status = error(body, 400, err);
		return -1;
	}
	return 1;
}

static int generations(struct oyk_api *a, const char *q, struct oyk_buf *out)
{
	long run = 0, from = 0, limit = 1000;
	int status = 0;
	if (int_arg(q, "run", 1, 1L << 62, &run, out, &status) < 0 ||
	    int_arg(q, "from", 0, 1L << 62, &from, out, &status) < 0 ||
	    int_arg(q, "limit", 1, 10000, &limit, out, &status) < 0)
		return status;
	sqlite3 *h;
	if (db(a, &h))
		return unreadable(a, out);
	int64_t r = run;
	int have = h ? (run ? 1 : latest_run(h, &r)) : 0;
	if (have < 0)
		return unavailable(out, h);
	if (!have) {
		if (run)
			return error(out, 404, "no such run");
		oyk_buf_puts(out, "{\"run_id\":null,\"last_generation\":null,"
				  "\"generations\":[]}");
		return 200;
	}
	int ok;
	if (!one_int(h, "SELECT count(*) FROM runs WHERE id = ?", r, &ok))
		return ok ? error(out, 404, "no such run") : unavailable(out, h);
	sqlite3_stmt *st = prep(h, "SELECT g.generation, g.best_fitness, "
				"g.mean_fitness, " OYK_LINEAGES_ALIVE_SQL " FROM "
				"generations g WHERE g.run_id = ? AND "
				"g.generation >= ? ORDER BY g.generation LIMIT ?");
	if (!st)
		return unavailable(out, h);
	int64_t last = one_int(h, "SELECT max(generation) FROM generations "
			       "WHERE run_id = ?", r, &ok);
	sqlite3_bind_int64(st, 1, r);
	sqlite3_bind_int64(st, 2, from);
	sqlite3_bind_int64(st, 3, limit);
	oyk_buf_printf(out, "{\"run_id\":%lld,\"last_generation\":",
		       (long long)r);
	if (ok && one_int(h, "SELECT count(*) FROM generations WHERE run_id = ?",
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
		real(out, sqlite3_column_double(st, 1));
		oyk_buf_puts(out, ",\"mean_fitness\":");
		real(out, sqlite3_column_double(st, 2));
		oyk_buf_printf(out, ",\"lineages_alive\":%lld}",
			       (long long)sqlite3_column_int64(st, 3));
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return unavailable(out, h);
	oyk_buf_puts(out, "]}");
	return 200;
}

/* GET /api/runs: every run, newest first, with its seed, settings and
 * how far it got (at most 1000: the newest). */
static int runs(struct oyk_api *a, struct oyk_buf *out)
{
	sqlite3 *h;
	if (db(a, &h))
		return unreadable(a, out);
	if (!h) {
		oyk_buf_puts(out, "{\"runs\":[]}");
		return 200;
	}
	sqlite3_stmt *st = prep(h, "SELECT r.id, r.seed, r.started_at, "
				"s.generations_target, s.eval_duration, "
				"coalesce(s.density, " OYK_DENSITY_LEGACY_SQL "), "
				"s.oyk_version, (SELECT count(*) FROM generations "
				"g WHERE g.run_id = r.id), (SELECT max(best_fitness) "
				"FROM generations g WHERE g.run_id = r.id) FROM runs "
				"r LEFT JOIN run_settings s ON s.run_id = r.id "
				"ORDER BY r.id DESC LIMIT 1000");
	if (!st)
		return unavailable(out, h);
	oyk_buf_puts(out, "{\"runs\":[");
	int n = 0, rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		oyk_buf_printf(out, "%s{\"run_id\":%lld,\"seed\":%lld,"
			       "\"started_at\":", n++ ? "," : "",
			       (long long)sqlite3_column_int64(st, 0),
			       (long long)sqlite3_column_int64(st, 1));
		real(out, sqlite3_column_double(st, 2));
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
			real(out, sqlite3_column_double(st, 4));
		oyk_buf_puts(out, ",\"density\":");
		real(out, sqlite3_column_double(st, 5));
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
			real(out, sqlite3_column_double(st, 8));
		oyk_buf_puts(out, "}");
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return unavailable(out, h);
	oyk_buf_puts(out, "]}");
	return 200;
}

/* ---- the dataset: browsing the genomes, and the exports' arguments ---- */

static int hexval(char c)
{
	if (c >= '0' && c <= '9')
		return c - '0';
	if (c >= 'a' && c <= 'f')
		return c - 'a' + 10;
	if (c >= 'A' && c <= 'F')
		return c - 'A' + 10;
	return -1;
}

/* 1 when the n bytes of s are UTF-8 without control characters (what
 * may go into a message and a query as it is). */
static int clean_text(const char *s, size_t n)
{
	for (size_t i = 0; i < n; i++)
		if ((unsigned char)s[i] < 0x20 || s[i] == 0x7f)
			return 0;
	return oyk_utf8_valid(s, n);
}

/* Decode the n bytes of one query component (%XX escapes, '+' for a
 * space) into out; -1 on a broken escape, a control character, text that
 * is not UTF-8, or more than outsz - 1 bytes. */
static int decode(const char *s, size_t n, char *out, size_t outsz)
{
	size_t k = 0;
	for (size_t i = 0; i < n; i++) {
		char c = s[i];
		if (c == '+') {
			c = ' ';
		} else if (c == '%') {
			if (i + 2 >= n)
				return -1;
			int hi = hexval(s[i + 1]), lo = hexval(s[i + 2]);
			if (hi < 0 || lo < 0)
				return -1;
			c = (char)(hi << 4 | lo);
			i += 2;
		}
		if (k + 1 >= outsz)
			return -1;
		out[k++] = c;
	}
	out[k] = '\0';
	return clean_text(out, k) ? 0 : -1;
}

/* The next name=value pair of a raw query string at *p, both decoded
 * (value "" when there is no '='); empty pairs are skipped. 1 with a
 * pair, 0 at the end, -1 (message in err) on one that cannot be
 * decoded. */
static int next_pair(const char **p, char *name, size_t namesz, char *value,
		     size_t valuesz, char *err, size_t errsz)
{
	const char *s = *p;
	while (s && *s == '&')
		s++;
	if (!s || !*s)
		return 0;
	const char *amp = strchr(s, '&');
	size_t len = amp ? (size_t)(amp - s) : strlen(s);
	const char *eq = memchr(s, '=', len);
	size_t nlen = eq ? (size_t)(eq - s) : len;
	*p = s + len;
	if (decode(s, nlen, name, namesz)) {
		oyk_errf(err, errsz, "a parameter name that cannot be read (a "
			 "broken %%-escape, control characters, not UTF-8, or "
			 "longer than %zu bytes)", namesz - 1);
		return -1;
	}
	if (decode(eq ? eq + 1 : "", eq ? len - nlen - 1 : 0, value, valuesz)) {
		oyk_errf(err, errsz, "%s: a value that cannot be read (a "
			 "broken %%-escape, control characters, not UTF-8, or "
			 "longer than %zu bytes)", name, valuesz - 1);
		return -1;
	}
	return 1;
}

/* The filters of a dataset request. */
struct dataset_args {
	struct oyk_export_filter filter;
	char lineage[128]; /* filter.lineage points here */
	unsigned seen;     /* bit per name taken, so none is given twice */
};

/* Take one pair that is a filter (run, generation, fitness, lineage):
 * 0, or -1 with a message; an unknown name is told the endpoint's own
 * parameters (own) as well. */
static int filter_pair(struct dataset_args *d, const char *name,
		       const char *value, const char *own, char *err,
		       size_t errsz)
{
	static const char *const names[] = { "run", "generation", "fitness",
					     "lineage" };
	for (unsigned i = 0; i < 4; i++) {
		if (strcmp(name, names[i]))
			continue;
		if (d->seen & 1u << i)
			return oyk_errf(err, errsz, "%s is given twice", name);
		d->seen |= 1u << i;
		if (i == 3) {
			if (strlen(value) >= sizeof d->lineage)
				return oyk_errf(err, errsz, "lineage: a label "
						"has at most %zu bytes",
						sizeof d->lineage - 1);
			snprintf(d->lineage, sizeof d->lineage, "%s", value);
			value = d->lineage; /* must outlive the filter */
		}
		return oyk_export_filter_set(&d->filter, name, value, err, errsz);
	}
	return oyk_errf(err, errsz, "'%.64s' is not a parameter here (%s, run, "
			"generation, fitness, lineage)", name, own);
}

/* A cursor is the decimal rowid of the last genome of a page (clients
 * treat it as opaque): digits only, no leading zero, at least 1. */
static int parse_cursor(const char *s, int64_t *out)
{
	if (*s < '1' || *s > '9' || strlen(s) > 19)
		return -1;
	uint64_t v = 0;
	for (const char *p = s; *p; p++) {
		if (*p < '0' || *p > '9')
			return -1;
		v = v * 10 + (uint64_t)(*p - '0');
	}
	if (v > INT64_MAX)
		return -1;
	*out = (int64_t)v;
	return 0;
}

/* A page looks at no more genomes than this past its cursor, so that it
 * costs the same on any record, whatever the filters: a filter that few
 * genomes pass gives short (even empty) pages, with a cursor to go on. */
#define DATASET_SCAN 4096
#define DATASET_LIMIT_MAX 500

/* The filters' columns in a dataset page's scan, the parameters from ?3
 * on (?1 the cursor, ?2 the limit). */
static const struct oyk_export_cols dataset_cols = {
	"g.run_id", "g.generation", "g.fitness", "l.label", NULL, NULL,
};

static int dataset_end(sqlite3 *h, struct oyk_buf *out, int status)
{
	if (status != 200) {
		/* the message first: the rollback would change it */
		int s = unavailable(out, h);
		sqlite3_exec(h, "ROLLBACK", NULL, NULL, NULL);
		return s;
	}
	sqlite3_exec(h, "COMMIT", NULL, NULL, NULL);
	return 200;
}

/* One page of genomes in rowid order after the cursor. The filters are
 * a flag computed on each row of one range scan of the table's b-tree
 * (rowid > cursor), never a search of another index: rows inserted
 * meanwhile have greater rowids (none is ever deleted), so a walk from
 * cursor to cursor meets every genome once, the new ones last. The
 * columns are then read for the page's rows alone (created_at lies past
 * genome_json, on overflow pages). */
static int dataset_genomes(struct oyk_api *a, const char *q,
			   struct oyk_buf *out)
{
	struct dataset_args d;
	memset(&d, 0, sizeof d);
	long limit = 100;
	int64_t cursor = 0;
	int seen_limit = 0, seen_cursor = 0;
	char name[64], value[256], err[400];
	const char *p = q;
	int r;
	while ((r = next_pair(&p, name, sizeof name, value, sizeof value, err,
			      sizeof err)) > 0) {
		if (!strcmp(name, "limit")) {
			if (seen_limit++)
				return error(out, 400, "limit is given twice");
			if (oyk_parse_long(value, 1, DATASET_LIMIT_MAX, &limit,
					   "limit", err, sizeof err))
				return error(out, 400, err);
		} else if (!strcmp(name, "cursor")) {
			if (seen_cursor++)
				return error(out, 400, "cursor is given twice");
			if (parse_cursor(value, &cursor)) {
				snprintf(err, sizeof err, "cursor: '%.40s' is not "
					 "a cursor this server gave (next_cursor "
					 "of a page)", value);
				return error(out, 400, err);
			}
		} else if (filter_pair(&d, name, value, "limit, cursor", err,
				       sizeof err)) {
			return error(out, 400, err);
		}
	}
	if (r < 0)
		return error(out, 400, err);
	sqlite3 *h;
	if (db(a, &h))
		return unreadable(a, out);
	if (!h) {
		oyk_buf_printf(out, "{\"genomes\":[],\"next_cursor\":null,"
			       "\"limit\":%ld}", limit);
		return 200;
	}
	struct oyk_buf sql = OYK_BUF_INIT;
	oyk_buf_printf(&sql, "SELECT g.rowid, ");
	if (!oyk_export_filter_sql(&sql, &d.filter, &dataset_cols, "", 3))
		oyk_buf_puts(&sql, "1");
	oyk_buf_printf(&sql, " FROM genomes g%s WHERE g.rowid > ?1 ORDER BY "
		       "g.rowid LIMIT ?2", d.filter.lineage
		       ? " LEFT JOIN lineage l ON l.genome_id = g.id" : "");
	if (sqlite3_exec(h, "BEGIN", NULL, NULL, NULL) != SQLITE_OK) {
		oyk_buf_free(&sql);
		return unavailable(out, h);
	}
	sqlite3_stmt *scan = prep(h, sql.data);
	oyk_buf_free(&sql);
	sqlite3_stmt *row = prep(h, "SELECT g.id, g.run_id, g.parent_id, "
				 "g.generation, g.fitness, g.n_segments, "
				 "g.n_joints, l.label, g.created_at FROM genomes "
				 "g LEFT JOIN lineage l ON l.genome_id = g.id "
				 "WHERE g.rowid = ?");
	if (!scan || !row) {
		sqlite3_finalize(scan);
		sqlite3_finalize(row);
		return dataset_end(h, out, 503);
	}
	sqlite3_bind_int64(scan, 1, cursor);
	sqlite3_bind_int64(scan, 2, DATASET_SCAN > limit ? DATASET_SCAN
							  : limit + 1);
	oyk_export_filter_bind(scan, &d.filter, &dataset_cols, 3);
	int64_t ids[DATASET_LIMIT_MAX], last = cursor, next = 0;
	long n = 0, looked = 0;
	while ((r = sqlite3_step(scan)) == SQLITE_ROW) {
		int64_t rowid = sqlite3_column_int64(scan, 0);
		looked++;
		if (sqlite3_column_int(scan, 1)) {
			if (n == limit) { /* one more: the page is full */
				next = ids[n - 1];
				break;
			}
			ids[n++] = rowid;
		}
		last = rowid;
	}
	sqlite3_finalize(scan);
	if (r != SQLITE_ROW && r != SQLITE_DONE) {
		sqlite3_finalize(row);
		return dataset_end(h, out, 503);
	}
	if (!next && r == SQLITE_DONE && looked == (DATASET_SCAN > limit
						    ? DATASET_SCAN : limit + 1))
		next = last; /* the scan's end, not the table's */
	oyk_buf_puts(out, "{\"genomes\":[");
	for (long i = 0; i < n; i++) {
		sqlite3_reset(row);
		sqlite3_bind_int64(row, 1, ids[i]);
		if (sqlite3_step(row) != SQLITE_ROW) {
			sqlite3_finalize(row);
			return dataset_end(h, out, 503);
		}
		const char *id = (const char *)sqlite3_column_text(row, 0);
		const char *parent = (const char *)sqlite3_column_text(row, 2);
		long long gen = sqlite3_column_int64(row, 3);
		const char *label = (const char *)sqlite3_column_text(row, 7);
		char own[32];
		if (!label)
			label = oyk_lineage_label(own, gen, id);
		oyk_buf_printf(out, "%s{\"id\":\"%s\",\"run_id\":%lld,"
			       "\"parent_id\":", i ? "," : "", id,
			       (long long)sqlite3_column_int64(row, 1));
		if (parent)
			oyk_buf_printf(out, "\"%s\"", parent);
		else
			oyk_buf_puts(out, "null");
		oyk_buf_printf(out, ",\"generation\":%lld,\"fitness\":", gen);
		real(out, sqlite3_column_double(row, 4));
		oyk_buf_printf(out, ",\"n_segments\":%d,\"n_joints\":%d,"
			       "\"lineage\":", sqlite3_column_int(row, 5),
			       sqlite3_column_int(row, 6));
		oyk_json_print_string(out, label, strlen(label));
		oyk_buf_puts(out, ",\"created_at\":");
		real(out, sqlite3_column_double(row, 8));
		oyk_buf_puts(out, "}");
	}
	sqlite3_finalize(row);
	oyk_buf_puts(out, "],\"next_cursor\":");
	if (next)
		oyk_buf_printf(out, "\"%lld\"", (long long)next);
	else
		oyk_buf_puts(out, "null");
	oyk_buf_printf(out, ",\"limit\":%ld}", limit);
	return dataset_end(h, out, 200);
}

struct oyk_api_export {
	struct oyk_db *db; /* its own, read-only */
	struct oyk_export *export;
	struct dataset_args args; /* the filter it reads through */
	char genome[OYK_ID_LEN + 1]; /* args.filter.genome, when set */
	int newick;                  /* format=newick: the text, made whole */
	struct oyk_buf text;
	size_t sent;
};

#define FORMAT_NEWICK 100 /* format=newick, of the lineage table only */

/* The lineage table as Newick (lib/record/tree.c): made in memory, a run's tree
 * at a time, then sent in pieces. */
static int newick_open(struct oyk_api *a, struct oyk_api_export *x,
		       int table, struct oyk_buf *out)
{
	const struct oyk_export_filter *f = &x->args.filter;
	if (table != OYK_TABLE_LINEAGE || f->has_generation || f->has_fitness ||
	    f->lineage || f->genome || f->joints)
		return error(out, 400, "format newick is the lineage table's, "
			     "and only run filters it");
	char err[600], msg[700];
	if (access(a->path, F_OK))
		return error(out, 503, "there is no record yet (oyk-evolve "
			     "makes it)");
	x->db = oyk_db_open(a->path, OYK_DB_READONLY, err, sizeof err);
	int rc = x->db && oyk_db_version(x->db) > 0
		? oyk_tree_newick(x->db, f->run, &x->text, err, sizeof err) : -1;
	if (rc) {
		if (rc == OYK_E_NOT_FOUND)
			return error(out, 404, err);
		snprintf(msg, sizeof msg, "cannot read the record: %s", x->db
			 ? err : "it is still being made");
		return error(out, 503, msg);
	}
	x->newick = 1;
	return 0;
}

static const char *const content_types[] = {
	[OYK_FORMAT_JSONL] = "application/jsonl",
	[OYK_FORMAT_CSV] = "text/csv; charset=utf-8",
	[OYK_FORMAT_PARQUET] = "application/vnd.apache.parquet",
};

/* Start x's export of table in format through x->args.filter on a
 * read-only connection of its own: 0, or an HTTP status with the JSON
 * error in out. */
static int export_open(struct oyk_api *a, struct oyk_api_export *x, int table,
		       int format, struct oyk_buf *out)
{
	char err[600];
	if (access(a->path, F_OK))
		return error(out, 503, "there is no record yet (oyk-evolve "
			     "makes it)");
	x->db = oyk_db_open(a->path, OYK_DB_READONLY, err, sizeof err);
	if (!x->db || oyk_db_version(x->db) == 0) {
		char msg[700];
		snprintf(msg, sizeof msg, "cannot read the record: %s", x->db
			 ? "it is still being made" : err);
		return error(out, 503, msg);
	}
	/* a filter the table does not have is the request's fault;
	 * anything else is the record's */
	if (oyk_export_filter_check((enum oyk_export_table)table,
				    &x->args.filter, err, sizeof err) ==
	    OYK_E_FILTER)
		return error(out, 400, err);
	x->export = oyk_export_new(x->db, (enum oyk_export_table)table,
				   (enum oyk_export_format)format,
				   &x->args.filter, err, sizeof err);
	if (!x->export) {
		char msg[700];
		snprintf(msg, sizeof msg, "%s%s", strstr(err, "cannot read the "
			 "record") ? "" : "cannot read the record: ", err);
		return error(out, 503, msg);
	}
	return 0;
}

struct oyk_api_export *oyk_api_export_new(struct oyk_api *a, const char *query,
					  const char **type,
					  char filename[48], int *status,
					  struct oyk_buf *out)
{
	oyk_buf_reset(out);
	struct oyk_api_export *x = calloc(1, sizeof *x);
	if (!x) {
		*status = error(out, 503, "out of memory");
		return NULL;
	}
	char name[64], value[256], err[600];
	int table = -1, format = -1, r;
	const char *p = query;
	while ((r = next_pair(&p, name, sizeof name, value, sizeof value, err,
			      sizeof err)) > 0) {
		int is_table = !strcmp(name, "table");
		if (is_table || !strcmp(name, "format")) {
			int *slot = is_table ? &table : &format;
			if (*slot >= 0) {
				snprintf(err, sizeof err, "%s is given twice", name);
				goto bad;
			}
			*slot = is_table ? oyk_export_table_of(value)
				: !strcmp(value, "newick") ? FORMAT_NEWICK
				: oyk_export_format_of(value);
			if (*slot < 0) {
				snprintf(err, sizeof err, "%s: '%.64s' is not one "
					 "of %s", name, value, is_table
					 ? "genomes, generations, populations, "
					   "lineage, runs, trajectories"
					 : "jsonl, csv, parquet, newick");
				goto bad;
			}
		} else if (filter_pair(&x->args, name, value, "table, format",
				       err, sizeof err)) {
			goto bad;
		}
	}
	if (r < 0)
		goto bad;
	if (table < 0 || format < 0) {
		snprintf(err, sizeof err, "%s is needed: %s", table < 0 ? "table"
			 : "format", table < 0 ? "genomes, generations, "
			 "populations, lineage, runs or trajectories"
			 : "jsonl, csv or parquet");
		goto bad;
	}
	if (format == FORMAT_NEWICK) {
		if ((*status = newick_open(a, x, table, out)))
			goto fail;
		*type = "text/plain; charset=utf-8";
		snprintf(filename, 48, "oyk-lineage.newick");
		*status = 200;
		return x;
	}
	if ((*status = export_open(a, x, table, format, out)))
		goto fail;
	*type = content_types[format];
	snprintf(filename, 48, "oyk-%s.%s",
		 oyk_export_table_name((enum oyk_export_table)table),
		 oyk_export_format_name((enum oyk_export_format)format));
	*status = 200;
	return x;
bad:
	*status = error(out, 400, err);
fail:
	oyk_api_export_free(x);
	return NULL;
}

int oyk_api_export_next(struct oyk_api_export *x, struct oyk_buf *out,
			char *err, size_t errsz)
{
	if (x->newick) {
		size_t n = x->text.len - x->sent;
		if (n > 65536)
			n = 65536;
		oyk_buf_append(out, x->text.data + x->sent, n);
		x->sent += n;
		return x->sent < x->text.len;
	}
	return oyk_export_next(x->export, out, err, errsz);
}

void oyk_api_export_interrupt(struct oyk_api_export *x)
{
	if (x && x->db)
		sqlite3_interrupt(oyk_db_handle(x->db));
}

void oyk_api_export_free(struct oyk_api_export *x)
{
	if (!x)
		return;
	oyk_export_free(x->export); /* before the connection it reads */
	oyk_db_close(x->db);
	oyk_buf_free(&x->text);
	free(x);
}

/* ---- one genome's trajectory ---- */

/* The arguments of /api/dataset/trajectories: genome (required) and
 * format (json or parquet). 0, or an HTTP status with the error in out. */
static int traj_args(const char *q, char id[OYK_ID_LEN + 1], int *parquet,
		     struct oyk_buf *out)
{
	char name[64], value[256], err[400];
	int seen_genome = 0, seen_format = 0, r;
	const char *p = q;
	*parquet = 0;
	while ((r = next_pair(&p, name, sizeof name, value, sizeof value, err,
			      sizeof err)) > 0) {
		if (!strcmp(name, "genome")) {
			if (seen_genome++)
				return error(out, 400, "genome is given twice");
			if (!oyk_id_valid(value)) {
				snprintf(err, sizeof err, "genome: '%.64s' is not "
					 "a genome id (32 lower-case hex digits)",
					 value);
				return error(out, 400, err);
			}
			memcpy(id, value, OYK_ID_LEN + 1);
		} else if (!strcmp(name, "format")) {
			if (seen_format++)
				return error(out, 400, "format is given twice");
			if (strcmp(value, "json") && strcmp(value, "parquet")) {
				snprintf(err, sizeof err, "format: '%.64s' is not "
					 "one of json, parquet", value);
				return error(out, 400, err);
			}
			*parquet = !strcmp(value, "parquet");
		} else {
			snprintf(err, sizeof err, "'%.64s' is not a parameter here "
				 "(genome, format)", name);
			return error(out, 400, err);
		}
	}
	if (r < 0)
		return error(out, 400, err);
	if (!seen_genome)
		return error(out, 400, "genome is needed: ?genome=ID, the "
			     "genome's 32 lower-case hex digits");
	return 0;
}

/* Genome id's trajectory from the record into t: 0, or an HTTP status
 * with the error in out. A genome without one is told apart from a
 * genome that is not there; a blob that does not hold what its row says
 * is the record's damage (500), not its unavailability (503). */
static int traj_load(struct oyk_api *a, const char *id, struct oyk_traj *t,
		     struct oyk_traj_info *info, struct oyk_buf *out)
{
	sqlite3 *h;
	char err[400], msg[600];
	if (db(a, &h))
		return unreadable(a, out);
	if (!h)
		return error(out, 404, "no such genome");
	int r = oyk_db_trajectory_get(a->db, id, t, info, err, sizeof err);
	if (r < 0) {
		if (r == OYK_E_DAMAGED)
			return error(out, 500, err);
		snprintf(msg, sizeof msg, "cannot read the record: %s", err);
		return error(out, 503, msg);
	}
	if (r == 0) {
		sqlite3_stmt *st = prep(h, "SELECT 1 FROM genomes WHERE id = ?");
		if (!st)
			return unavailable(out, h);
		sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
		int rc = sqlite3_step(st);
		sqlite3_finalize(st);
		if (rc == SQLITE_DONE)
			return error(out, 404, "no such genome");
		if (rc != SQLITE_ROW)
			return unavailable(out, h);
		snprintf(msg, sizeof msg, "genome %s has no trajectory: it was "
			 "not recorded (oyk-evolve --record-trajectories records "
			 "them)", id);
		return error(out, 404, msg);
	}
	if (strcmp(info->sha256, info->content_sha256) ||
	    info->n_joints != t->n_joints || info->hz != t->hz ||
	    info->n_samples != t->n) {
		snprintf(msg, sizeof msg, "trajectory of %s: its content does "
			 "not match its row (sha256, joints, rate or samples: a "
			 "damaged record; oyk-eval --verify tells more)", id);
		return error(out, 500, msg);
	}
	return 0;
}

/* n float32 values of column col of a row-major array of stride values
 * a row, as a JSON array. */
static void f32_column(struct oyk_buf *out, const float *v, long n, int stride,
		       int col)
{
	oyk_buf_puts(out, "[");
	for (long i = 0; i < n; i++) {
		if (i)
			oyk_buf_append(out, ",", 1);
		oyk_buf_f32(out, v[i * stride + col]);
	}
	oyk_buf_puts(out, "]");
}

/* k columns from first on, as an array of k arrays. */
static void f32_columns(struct oyk_buf *out, const float *v, long n, int stride,
			int first, int k)
{
	oyk_buf_puts(out, "[");
	for (int c = 0; c < k; c++) {
		if (c)
			oyk_buf_append(out, ",", 1);
		f32_column(out, v, n, stride, first + c);
	}
	oyk_buf_puts(out, "]");
}

/* The trajectory column by column (what a plot takes), values as the
 * export's long format has them: t rounded to the microsecond (whole
 * steps), the float32 values in their shortest form. */
static void traj_json(struct oyk_buf *out, const char *id,
		      const struct oyk_traj *t, const struct oyk_traj_info *info)
{
	long n = t->n;
	int nj = t->n_joints;
	oyk_buf_printf(out, "{\"genome_id\":\"%s\",\"run_id\":%lld,"
		       "\"generation\":%ld,\"hz\":%d,\"n_joints\":%d,"
		       "\"n_samples\":%ld,\"fitness\":", id,
		       (long long)info->run_id, info->generation, t->hz, nj, n);
	real(out, info->fitness);
	oyk_buf_printf(out, ",\"sha256\":\"%s\",\"columns\":{\"t\":[",
		       info->sha256);
	for (long i = 0; i < n; i++) {
		if (i)
			oyk_buf_append(out, ",", 1);
		real(out, round(t->step[i] * t->timestep * 1e6) / 1e6);
	}
	oyk_buf_puts(out, "],\"fitness_so_far\":[");
	for (long i = 0; i < n; i++) {
		if (i)
			oyk_buf_append(out, ",", 1);
		real(out, t->fso[i]);
	}
	oyk_buf_puts(out, "],\"joint_angles\":");
	f32_columns(out, t->obs, n, nj + 3, 0, nj);
	oyk_buf_puts(out, ",\"root_velocity\":");
	f32_columns(out, t->obs, n, nj + 3, nj, 3);
	oyk_buf_puts(out, ",\"actions\":");
	f32_columns(out, t->act, n, nj, 0, nj);
	oyk_buf_puts(out, ",\"root_pose\":");
	f32_columns(out, t->pose, n, OYK_TRAJ_POSE, 0, OYK_TRAJ_POSE);
	oyk_buf_puts(out, "}}");
}

/* Answer /api/dataset/trajectories up to the stream: the status with the
 * answer in out (the JSON trajectory, or an error), or 0 with id set
 * when a Parquet file of it is to be streamed. */
static int trajectory(struct oyk_api *a, const char *q, char id[OYK_ID_LEN + 1],
		      struct oyk_buf *out)
{
	int parquet, status;
	if ((status = traj_args(q, id, &parquet, out)))
		return status;
	struct oyk_traj t;
	struct oyk_traj_info info;
	memset(&t, 0, sizeof t);
	/* a Parquet file is checked whole first: once its bytes flow, a
	 * damaged blob could only cut it short */
	if (!(status = traj_load(a, id, &t, &info, out)) && !parquet) {
		traj_json(out, id, &t, &info);
		status = 200;
	}
	oyk_traj_free(&t);
	return status;
}

struct oyk_api_export *oyk_api_trajectory_new(struct oyk_api *a,
					      const char *query,
					      const char **type,
					      char filename[64], int *status,
					      struct oyk_buf *out)
{
	char id[OYK_ID_LEN + 1];
	oyk_buf_reset(out);
	if ((*status = trajectory(a, query, id, out)))
		return NULL;
	struct oyk_api_export *x = calloc(1, sizeof *x);
	if (!x) {
		*status = error(out, 503, "out of memory");
		return NULL;
	}
	memcpy(x->genome, id, sizeof x->genome);
	x->args.filter.genome = x->genome;
	if ((*status = export_open(a, x, OYK_TABLE_TRAJECTORIES,
				   OYK_FORMAT_PARQUET, out))) {
		oyk_api_export_free(x);
		return NULL;
	}
	*type = content_types[OYK_FORMAT_PARQUET];
	snprintf(filename, 64, "trajectory-%s.parquet", id);
	*status = 200;
	return x;
}

static int biosphere(const struct oyk_live *live, struct oyk_buf *out)
{
	oyk_buf_printf(out, "{\"active\":%s,\"uptime\":",
		       live->biosphere_active ? "true" : "false");
	real(out, live->biosphere_uptime);
	oyk_buf_printf(out, ",\"residents_count\":%d,\"residents\":[",
		       live->residents_count);
	for (int i = 0; i < live->residents_count; i++) {
		const struct oyk_live_resident *r = &live->residents[i];
		oyk_buf_printf(out, "%s{\"creature_id\":\"%s\",\"lineage\":",
			       i ? "," : "", r->id);
		oyk_json_print_string(out, r->lineage, strlen(r->lineage));
		oyk_buf_puts(out, ",\"fitness_origin\":");
		real(out, r->fitness_origin);
		double age = live->biosphere_uptime - r->born;
		oyk_buf_puts(out, ",\"age_seconds\":");
		real(out, age > 0 ? round(age * 1e3) / 1e3 : 0.0);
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
	if (db(a, &h))
		return unreadable(a, out);
	int64_t run = 0;
	struct oyk_run_info ri = { 0 };
	char err[300];
	int have = h ? latest_run(h, &run) : 0;
	if (have < 0)
		return unavailable(out, h);
	if (have && oyk_db_run_find(a->db, run, &ri, err, sizeof err))
		return error(out, 503, err);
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
		real(out, ri.best);
	else
		oyk_buf_puts(out, "null");
	/* when the run began, Unix seconds: the pages show its runtime */
	oyk_buf_puts(out, ",\"started_at\":");
	sqlite3_stmt *st = have ? prep(h, "SELECT started_at FROM runs "
				       "WHERE id = ?") : NULL;
	if (have && !st)
		return unavailable(out, h);
	if (st) {
		sqlite3_bind_int64(st, 1, run);
		if (sqlite3_step(st) == SQLITE_ROW)
			real(out, sqlite3_column_double(st, 0));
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
	if (db(a, &h))
		return unreadable(a, out);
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
			return error(out, 404, "no such genome");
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
		return dataset_genomes(a, query, out);
	if (!strcmp(path, "/api/dataset/exports"))
		return error(out, 404, "no such endpoint here: exports are "
			     "streamed (oyk_api_export_new)");
	if (!strcmp(path, "/api/dataset/trajectories")) {
		char id[OYK_ID_LEN + 1];
		int status = trajectory(a, query, id, out);
		return status ? status : error(out, 404, "no such endpoint "
					       "here: format=parquet is "
					       "streamed (oyk_api_trajectory_new)");
	}
	return error(out, 404, "no such endpoint");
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
