/* sustain — whether a genome's gait lasts past the 15 s that selected
 * it, for the World's draws: measured by the pinned evaluation continued
 * to S seconds (oyk_eval_opts.sustain), remembered in memory and, for the
 * record's genomes, in its sustain table (migration 7), so that every
 * World and every restart share the work. */
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <sqlite3.h>

#include "record/recordint.h"

#define CACHE 4096 /* genomes remembered in memory (a ring) */
#define QUEUE 64   /* candidates waiting for the worker */

struct entry {
	char id[OYK_ID_LEN + 1];
	double density;
	double distance;
};

struct job {
	struct oyk_genome g;
	double density;
	int in_record;
};

struct oyk_sustain {
	struct oyk_sustain_opts o;
	char *path;
	pthread_mutex_t mu;
	pthread_cond_t cv;
	struct entry cache[CACHE];
	long n_cache;            /* entries ever put: the ring's head */
	struct job queue[QUEUE];
	int q_head, q_len;
	int quit;
	pthread_t worker;
	int has_worker;
	struct oyk_evaluator *ev; /* the caller's thread, batch mode */
	struct oyk_db *db;        /* the caller's thread, batch mode */
	int db_failed;
	long measured, known;
};


static void warn(struct oyk_sustain *s, const char *msg)
{
	if (s->o.warn)
		s->o.warn(s->o.ctx, msg);
}

/* Under mu: the remembered distance of (id, density), or -1. */
static double cached(const struct oyk_sustain *s, const char *id,
		     double density)
{
	long n = s->n_cache < CACHE ? s->n_cache : CACHE;
	for (long k = 0; k < n; k++)
		if (s->cache[k].density == density && !strcmp(s->cache[k].id, id))
			return s->cache[k].distance;
	return -1;
}

static void remember(struct oyk_sustain *s, const char *id, double density,
		     double distance)
{
	struct entry *e = &s->cache[s->n_cache++ % CACHE];
	snprintf(e->id, sizeof e->id, "%s", id);
	e->density = density;
	e->distance = distance;
}

/* The record, read-write beside the evolution; NULL when there is none
 * (yet) or it cannot be had (said once). */
static struct oyk_db *record(struct oyk_sustain *s, struct oyk_db **db)
{
	if (*db || !s->path || s->db_failed)
		return *db;
	if (access(s->path, F_OK))
		return NULL; /* oyk-evolve makes it; never us */
	char err[400];
	*db = oyk_db_open(s->path, OYK_DB_SHARED, err, sizeof err);
	if (!*db) {
		s->db_failed = 1;
		char msg[500];
		snprintf(msg, sizeof msg, "sustain: measures are not kept in the "
			 "record: %s", err);
		warn(s, msg);
	}
	return *db;
}

/* The stored measure of genome id, or -1. */
static double stored(struct oyk_sustain *s, struct oyk_db *db, const char *id,
		     double density)
{
	sqlite3_stmt *st;
	double d = -1;
	if (sqlite3_prepare_v2(oyk_db_handle(db),
			       "SELECT distance FROM sustain WHERE genome_id = ? "
			       "AND duration = ? AND seconds = ? AND density = ?",
			       -1, &st, NULL) != SQLITE_OK)
		return -1;
	sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
	sqlite3_bind_double(st, 2, OYK_EVAL_DURATION);
	sqlite3_bind_double(st, 3, s->o.seconds);
	sqlite3_bind_double(st, 4, density);
	if (sqlite3_step(st) == SQLITE_ROW)
		d = sqlite3_column_double(st, 0);
	sqlite3_finalize(st);
	return d;
}

static void store(struct oyk_sustain *s, struct oyk_db *db, const char *id,
		  double density, double distance)
{
	sqlite3_stmt *st;
	sqlite3 *h = oyk_db_handle(db);
	if (sqlite3_prepare_v2(h, "INSERT OR REPLACE INTO sustain (genome_id, "
			       "duration, seconds, density, distance, "
			       "computed_at) VALUES (?, ?, ?, ?, ?, ?)", -1, &st,
			       NULL) != SQLITE_OK) {
		char msg[400];
		snprintf(msg, sizeof msg, "sustain: cannot keep a measure: %s",
			 sqlite3_errmsg(h));
		warn(s, msg);
		return;
	}
	sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
	sqlite3_bind_double(st, 2, OYK_EVAL_DURATION);
	sqlite3_bind_double(st, 3, s->o.seconds);
	sqlite3_bind_double(st, 4, density);
	sqlite3_bind_double(st, 5, distance);
	sqlite3_bind_double(st, 6, oyk_clock_wall());
	int rc = sqlite3_step(st);
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE) {
		/* a busy writer, a full disk: the measure stays in memory */
		char msg[400];
		snprintf(msg, sizeof msg, "sustain: cannot keep a measure: %s",
			 sqlite3_errmsg(h));
		warn(s, msg);
	}
}

/* Measure g: the pinned evaluation continued to S seconds. A genome
 * MuJoCo cannot simulate goes nowhere. */
static double measure(struct oyk_sustain *s, struct oyk_evaluator *ev,
		      const struct oyk_genome *g, double density)
{
	struct oyk_eval_opts o = { OYK_EVAL_DURATION, 0, NULL, NULL, density,
				   s->o.seconds };
	struct oyk_eval_result r;
	char err[300];
	if (!ev || oyk_eval_run(ev, g, &o, &r, err, sizeof err) ||
	    !r.has_sustained)
		return 0.0;
	return r.sustained_distance;
}

/* Real time: the record's newest measures, remembered before the first
 * draw, so that a World restarted on a record filters its first draws
 * too (the worker would otherwise read each one back only once it had
 * been taken unfiltered). One bounded read (CACHE rows, a few ms) at
 * start, never in the World's loop; a record that cannot be read (none
 * yet, or one oyk-evolve has still to upgrade) is no error. */
static void preload(struct oyk_sustain *s)
{
	if (!s->path || access(s->path, F_OK))
		return;
	char err[400];
	struct oyk_db *db = oyk_db_open(s->path, OYK_DB_READONLY, err, sizeof err);
	sqlite3_stmt *st;
	if (!db || sqlite3_prepare_v2(oyk_db_handle(db),
				      "SELECT * FROM (SELECT genome_id, density, "
				      "distance, computed_at FROM sustain WHERE "
				      "duration = ? AND seconds = ? ORDER BY "
				      "computed_at DESC LIMIT ?) ORDER BY computed_at",
				      -1, &st, NULL) != SQLITE_OK) {
		oyk_db_close(db);
		return;
	}
	sqlite3_bind_double(st, 1, OYK_EVAL_DURATION);
	sqlite3_bind_double(st, 2, s->o.seconds);
	sqlite3_bind_int(st, 3, CACHE);
	/* oldest first: the ring keeps the newest */
	while (sqlite3_step(st) == SQLITE_ROW) {
		const char *id = (const char *)sqlite3_column_text(st, 0);
		if (!id || strlen(id) > OYK_ID_LEN)
			continue;
		remember(s, id, sqlite3_column_double(st, 1),
			 sqlite3_column_double(st, 2));
		s->known++;
	}
	sqlite3_finalize(st);
	oyk_db_close(db);
}

static void *work(void *arg)
{
	struct oyk_sustain *s = arg;
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_db *db = NULL;
	struct job j;
	pthread_mutex_lock(&s->mu);
	for (;;) {
		while (!s->quit && s->q_len == 0)
			pthread_cond_wait(&s->cv, &s->mu);
		if (s->quit)
			break;
		j = s->queue[s->q_head];
		s->q_head = (s->q_head + 1) % QUEUE;
		s->q_len--;
		int done = cached(s, j.g.id, j.density) >= 0;
		pthread_mutex_unlock(&s->mu);
		double d = -1;
		if (!done && j.in_record && record(s, &db))
			d = stored(s, db, j.g.id, j.density);
		int fresh = d < 0;
		if (!done && fresh)
			d = measure(s, ev, &j.g, j.density);
		if (!done && fresh && j.in_record && db)
			store(s, db, j.g.id, j.density, d);
		pthread_mutex_lock(&s->mu);
		if (!done) {
			remember(s, j.g.id, j.density, d);
			if (fresh)
				s->measured++;
			else
				s->known++;
		}
	}
	pthread_mutex_unlock(&s->mu);
	oyk_db_close(db);
	oyk_evaluator_free(ev);
	return NULL;
}

struct oyk_sustain *oyk_sustain_new(const struct oyk_sustain_opts *o,
				    char *err, size_t errsz)
{
	struct oyk_sustain *s = calloc(1, sizeof *s);
	if (!s || (o->db_path && !(s->path = strdup(o->db_path)))) {
		free(s);
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	s->o = *o;
	s->o.db_path = s->path;
	if (s->o.seconds <= 0)
		s->o.seconds = OYK_SUSTAIN_SECS;
	if (s->o.threshold <= 0)
		s->o.threshold = OYK_SUSTAIN_MIN;
	if (s->o.redraws == 0)
		s->o.redraws = OYK_SUSTAIN_REDRAWS;
	else if (s->o.redraws < 0)
		s->o.redraws = 0;
	if (s->o.seconds <= OYK_EVAL_DURATION) {
		oyk_errf(err, errsz, "sustain: %g s is not past the "
			 "evaluation's 15 s", s->o.seconds);
		free(s->path);
		free(s);
		return NULL;
	}
	pthread_mutex_init(&s->mu, NULL);
	pthread_cond_init(&s->cv, NULL);
	if (s->o.background) {
		preload(s);
		if (pthread_create(&s->worker, NULL, work, s)) {
			oyk_errf(err, errsz, "sustain: cannot start its thread");
			oyk_sustain_free(s);
			return NULL;
		}
		s->has_worker = 1;
	} else if (!(s->ev = oyk_evaluator_new())) {
		oyk_errf(err, errsz, "out of memory");
		oyk_sustain_free(s);
		return NULL;
	}
	return s;
}

void oyk_sustain_free(struct oyk_sustain *s)
{
	if (!s)
		return;
	if (s->has_worker) {
		pthread_mutex_lock(&s->mu);
		s->quit = 1;
		pthread_cond_broadcast(&s->cv);
		pthread_mutex_unlock(&s->mu);
		pthread_join(s->worker, NULL);
	}
	pthread_mutex_destroy(&s->mu);
	pthread_cond_destroy(&s->cv);
	oyk_evaluator_free(s->ev);
	oyk_db_close(s->db);
	free(s->path);
	free(s);
}

int oyk_sustain_redraws(const struct oyk_sustain *s)
{
	return s->o.redraws;
}

void oyk_sustain_counts(struct oyk_sustain *s, long *measured, long *known)
{
	pthread_mutex_lock(&s->mu);
	*measured = s->measured;
	*known = s->known;
	pthread_mutex_unlock(&s->mu);
}

int oyk_sustain_check(struct oyk_sustain *s, const struct oyk_draw *d,
		      double *distance)
{
	double rho = d->density > 0 ? d->density : OYK_DENSITY;
	int in_record = d->kind == OYK_DRAW_LINEAGE ||
			d->kind == OYK_DRAW_TOP_QUARTILE;
	pthread_mutex_lock(&s->mu);
	double v = cached(s, d->g.id, rho);
	if (v < 0 && s->has_worker && in_record) {
		/* queued (once), and taken meanwhile: the World never waits */
		int queued = 0;
		for (int k = 0; k < s->q_len; k++)
			if (!strcmp(s->queue[(s->q_head + k) % QUEUE].g.id, d->g.id))
				queued = 1;
		if (!queued && s->q_len < QUEUE) {
			struct job *j = &s->queue[(s->q_head + s->q_len++) % QUEUE];
			j->g = d->g;
			j->density = rho;
			j->in_record = in_record;
			pthread_cond_signal(&s->cv);
		}
	}
	pthread_mutex_unlock(&s->mu);
	if (v < 0 && !s->has_worker && in_record) {
		if (in_record && record(s, &s->db))
			v = stored(s, s->db, d->g.id, rho);
		int fresh = v < 0;
		if (fresh)
			v = measure(s, s->ev, &d->g, rho);
		if (fresh && in_record && s->db)
			store(s, s->db, d->g.id, rho, v);
		pthread_mutex_lock(&s->mu);
		remember(s, d->g.id, rho, v);
		if (fresh)
			s->measured++;
		else
			s->known++;
		pthread_mutex_unlock(&s->mu);
	}
	/* a fresh genome is taken as drawn: it is never drawn again, so a
	 * measure (a second of CPU) would help no later draw, and the
	 * pinned share of novelty stays what it is */
	*distance = v;
	return v < 0 || v >= s->o.threshold;
}
