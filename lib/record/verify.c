/* verify — re-simulating stored genomes against their recorded fitness
 * and trajectories (oyk-eval --verify).
 *
 * The selection is fixed first (rowids, sampled with our own generator so
 * a seed gives the same sample), then genomes go through a pool in rowid
 * order; what the record says of each travels with it as the pool tag. */
#include <math.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>

#include "record/record.h"

struct pending {
	struct oyk_verify_result r;
	int replayable; /* in the pool; otherwise r says why not */
};

struct oyk_verify {
	sqlite3 *h;
	sqlite3_stmt *row;
	int64_t *rowids;
	long n, next;          /* selection size; the next to submit */
	long submitted, collected;
	struct oyk_pool *pool;
	struct pending *ring;  /* one per item the pool can hold */
	long ring_size;
	struct oyk_traj traj;  /* scratch for decoding stored blobs */
	int failed;
};

static int sql_fail(sqlite3 *h, char *err, size_t errsz)
{
	return oyk_db_sql_error(h, "cannot read the record", err, errsz);
}

static int cmp_i64(const void *a, const void *b)
{
	int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
	return (x > y) - (x < y);
}

static int select_rowids(struct oyk_verify *v, const struct oyk_verify_opts *o,
			 char *err, size_t errsz)
{
	sqlite3_stmt *st;
	const char *sql = o->genome ? "SELECT rowid FROM genomes WHERE id = ?1"
			: o->run ? "SELECT rowid FROM genomes WHERE run_id = ?2 "
				   "ORDER BY rowid"
				 : "SELECT rowid FROM genomes ORDER BY rowid";
	if (sqlite3_prepare_v2(v->h, sql, -1, &st, NULL) != SQLITE_OK)
		return sql_fail(v->h, err, errsz);
	if (o->genome)
		sqlite3_bind_text(st, 1, o->genome, -1, SQLITE_STATIC);
	else if (o->run)
		sqlite3_bind_int64(st, 2, o->run);
	long cap = 0;
	int rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		if (v->n == cap) {
			cap = cap ? 2 * cap : 1024;
			int64_t *p = realloc(v->rowids, (size_t)cap * sizeof *p);
			if (!p) {
				sqlite3_finalize(st);
				return oyk_errf(err, errsz, "out of memory");
			}
			v->rowids = p;
		}
		v->rowids[v->n++] = sqlite3_column_int64(st, 0);
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return sql_fail(v->h, err, errsz);
	if (o->sample > 0 && o->sample < v->n) {
		/* a partial Fisher-Yates shuffle, then back to rowid order */
		struct oyk_rng r;
		oyk_rng_seed_stream(&r, o->seed, "verify");
		for (long i = 0; i < o->sample; i++) {
			long j = i + (long)oyk_rng_below(&r, (uint64_t)(v->n - i));
			int64_t t = v->rowids[i];
			v->rowids[i] = v->rowids[j];
			v->rowids[j] = t;
		}
		v->n = o->sample;
		qsort(v->rowids, (size_t)v->n, sizeof *v->rowids, cmp_i64);
	}
	return 0;
}

struct oyk_verify *oyk_verify_new(struct oyk_db *db,
				  const struct oyk_verify_opts *o, char *err,
				  size_t errsz)
{
	struct oyk_verify *v = calloc(1, sizeof *v);
	if (!v) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	v->h = oyk_db_handle(db);
	if (select_rowids(v, o, err, errsz))
		goto fail;
	if (sqlite3_prepare_v2(v->h,
			       "SELECT g.id, g.run_id, g.genome_json, g.fitness, "
			       "s.eval_duration, l.born_generation, t.hz, "
			       "t.n_samples, t.sha256, t.data, "
			       "coalesce(s.density, " OYK_DENSITY_LEGACY_SQL ") "
			       "FROM genomes g "
			       "LEFT JOIN run_settings s ON s.run_id = g.run_id "
			       "LEFT JOIN lineage l ON l.genome_id = g.id "
			       "LEFT JOIN trajectories t ON t.genome_id = g.id "
			       "WHERE g.rowid = ?", -1, &v->row, NULL) !=
	    SQLITE_OK) {
		sql_fail(v->h, err, errsz);
		goto fail;
	}
	int jobs = o->jobs > 0 ? o->jobs : 1;
	v->ring_size = 2 * jobs + 2; /* what the pool holds at most */
	v->ring = calloc((size_t)v->ring_size, sizeof *v->ring);
	if (!v->ring) {
		oyk_errf(err, errsz, "out of memory");
		goto fail;
	}
	v->pool = oyk_pool_new(jobs, NULL, err, errsz);
	if (!v->pool)
		goto fail;
	return v;
fail:
	oyk_verify_free(v);
	return NULL;
}

long oyk_verify_total(const struct oyk_verify *v)
{
	return v->n;
}

/* Read what the record says of genome rowid into p and submit it; -1
 * when the record cannot be read. A genome that does not parse is a
 * verdict, not a failure. */
static int submit(struct oyk_verify *v, int64_t rowid, struct pending *p,
		  char *err, size_t errsz)
{
	struct oyk_verify_result *r = &p->r;
	memset(r, 0, sizeof *r);
	sqlite3_reset(v->row);
	sqlite3_bind_int64(v->row, 1, rowid);
	int rc = sqlite3_step(v->row);
	if (rc != SQLITE_ROW)
		return sql_fail(v->h, err, errsz);
	const char *id = (const char *)sqlite3_column_text(v->row, 0);
	snprintf(r->id, sizeof r->id, "%s", id ? id : "");
	r->run_id = sqlite3_column_int64(v->row, 1);
	r->fitness = sqlite3_column_double(v->row, 3);
	double duration = sqlite3_column_double(v->row, 4);
	double density = sqlite3_column_double(v->row, 10);
	r->generation = (long)sqlite3_column_int64(v->row, 5);
	struct oyk_genome g;
	char gerr[256];
	if (oyk_genome_parse(&g, (const char *)sqlite3_column_text(v->row, 2),
			     (size_t)sqlite3_column_bytes(v->row, 2), gerr,
			     sizeof gerr)) {
		snprintf(r->error, sizeof r->error, "stored genome_json: %s", gerr);
		return 1; /* nothing to replay */
	}
	int hz = 0;
	if (sqlite3_column_type(v->row, 9) != SQLITE_NULL) {
		r->has_traj = 1;
		r->hz = hz = sqlite3_column_int(v->row, 6);
		r->samples = (long)sqlite3_column_int64(v->row, 7);
		const char *sha = (const char *)sqlite3_column_text(v->row, 8);
		snprintf(r->sha256, sizeof r->sha256, "%s", sha ? sha : "");
		char content[65], terr[256];
		if (oyk_traj_decode(&v->traj, sqlite3_column_blob(v->row, 9),
				    (size_t)sqlite3_column_bytes(v->row, 9),
				    content, terr, sizeof terr))
			snprintf(r->error, sizeof r->error, "stored trajectory: "
				 "%s", terr);
		else
			r->stored_ok = !strcmp(content, r->sha256) &&
				       v->traj.n == r->samples;
		if (hz < 1 || hz > OYK_TRAJ_MAX_HZ) {
			snprintf(r->error, sizeof r->error, "stored trajectory: "
				 "rate %d Hz", hz);
			hz = 0;
		}
	}
	oyk_pool_duration(v->pool, duration);
	oyk_pool_density(v->pool, density);
	oyk_pool_record(v->pool, hz);
	oyk_pool_submit(v->pool, &g, p);
	return 0;
}

static void judge(struct oyk_verify_result *r, struct oyk_pool_item *it)
{
	if (it->rc) {
		snprintf(r->error, sizeof r->error, "replay: %s", it->err);
	} else {
		r->replayed_fitness = it->res.fitness;
		/* to the bit: the same build replays the same numbers */
		r->fitness_ok = memcmp(&r->replayed_fitness, &r->fitness,
				       sizeof r->fitness) == 0;
		if (r->has_traj && it->traj.blob.data) {
			memcpy(r->replayed_sha256, it->traj.sha256, 65);
			r->replayed_ok = !strcmp(r->replayed_sha256, r->sha256);
		}
	}
	oyk_buf_free(&it->traj.blob);
	r->ok = !r->error[0] && r->fitness_ok &&
		(!r->has_traj || (r->stored_ok && r->replayed_ok));
}

int oyk_verify_next(struct oyk_verify *v, struct oyk_verify_result *out,
		    char *err, size_t errsz)
{
	static _Thread_local struct oyk_pool_item it; /* large */
	if (v->failed)
		return -1;
	/* keep the pool full */
	while (v->next < v->n && !oyk_pool_full(v->pool) &&
	       v->submitted - v->collected < v->ring_size) {
		struct pending *p = &v->ring[v->submitted % v->ring_size];
		int rc = submit(v, v->rowids[v->next], p, err, errsz);
		if (rc < 0) {
			v->failed = 1;
			return -1;
		}
		p->replayable = rc == 0;
		v->next++;
		v->submitted++;
	}
	if (v->collected == v->submitted)
		return 0;
	/* the pool hands back in submission order, so the oldest outstanding
	 * genome is either one that could not be replayed or the pool's */
	struct pending *p = &v->ring[v->collected % v->ring_size];
	if (p->replayable) {
		oyk_pool_collect(v->pool, &it, 1);
		judge(&p->r, &it);
	}
	v->collected++;
	*out = p->r;
	return 1;
}

void oyk_verify_free(struct oyk_verify *v)
{
	if (!v)
		return;
	oyk_pool_free(v->pool);
	sqlite3_finalize(v->row);
	oyk_traj_free(&v->traj);
	free(v->ring);
	free(v->rowids);
	free(v);
}

void oyk_verify_print(struct oyk_buf *b, const struct oyk_verify_result *r)
{
	oyk_json_printf(b, "{\"id\":%j,\"run_id\":%lld,\"generation\":%ld,"
		        "\"ok\":%s,\"fitness\":", r->id, (long long)r->run_id,
		        r->generation, r->ok ? "true" : "false");
	oyk_buf_real(b, r->fitness);
	oyk_buf_puts(b, ",\"replayed_fitness\":");
	if (isfinite(r->replayed_fitness) && !r->error[0])
		oyk_buf_real(b, r->replayed_fitness);
	else
		oyk_buf_puts(b, "null");
	oyk_buf_printf(b, ",\"fitness_ok\":%s,\"trajectory\":",
		       r->fitness_ok ? "true" : "false");
	if (r->has_traj)
		oyk_json_printf(b, "{\"hz\":%d,\"samples\":%ld,\"sha256\":%j,"
			        "\"stored_ok\":%s,\"replayed_sha256\":%s%s%s,"
			        "\"replayed_ok\":%s}", r->hz, r->samples,
			        r->sha256, r->stored_ok ? "true" : "false",
			        r->replayed_sha256[0] ? "\"" : "",
			        r->replayed_sha256[0] ? r->replayed_sha256 : "null",
			        r->replayed_sha256[0] ? "\"" : "",
			        r->replayed_ok ? "true" : "false");
	else
		oyk_buf_puts(b, "null");
	if (r->error[0]) {
		oyk_buf_puts(b, ",\"error\":");
		oyk_json_print_string(b, r->error, strlen(r->error));
	}
	oyk_buf_puts(b, "}");
}
