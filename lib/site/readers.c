/* readers — the REST answers made off the service thread: a few threads,
 * each with its own read-only connection to the record (an oyk_api of
 * its own), take the requests in order; the service thread only hands a
 * request over and, woken when it is ready, writes the answer. A slow
 * query then delays its own client, never a frame of the streams.
 *
 * A job is held by its thread and by its connection (refs); a connection
 * that closes cancels it: dropped if not begun, interrupted
 * (sqlite3_interrupt, through oyk_api_interrupt) if running. */
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include "site/siteint.h"

#define TIMES 1024 /* query times kept for the percentiles */

struct oyk_readers_job {
	struct oyk_readers_job *next; /* in the queue */
	char *path, *query;
	struct oyk_live live;
	int refs, cancel, done, status;
	struct oyk_api *api; /* the one answering it, while it does */
	struct oyk_buf body;
	double queued_at;
	/* an export's or a trajectory file's opening: what it opened */
	int opens;
	struct oyk_api_export *x;
	const char *type;
	char name[64];
};

struct oyk_readers {
	pthread_mutex_t mu;
	pthread_cond_t cv;
	struct oyk_readers_job *head, *tail;
	int queued, running, max_queued, stopping, n_threads, n_apis;
	pthread_t *threads;
	struct oyk_api **apis;
	void (*wake)(void *ctx);
	void *ctx;
	double delay; /* seconds each query waits first (tests) */
	uint64_t answered, cancelled, refused;
	double times[TIMES]; /* seconds from queued to done, a ring */
	uint64_t n_times;
};

static double now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec / 1e9;
}

/* Let go of j (r->mu held): freed with its last holder. */
static void unref(struct oyk_readers_job *j)
{
	if (--j->refs > 0)
		return;
	free(j->path);
	free(j->query);
	oyk_buf_free(&j->body);
	oyk_api_export_free(j->x); /* opened, never taken */
	free(j);
}

static int cancelled(struct oyk_readers *r, struct oyk_readers_job *j)
{
	pthread_mutex_lock(&r->mu);
	int c = j->cancel;
	pthread_mutex_unlock(&r->mu);
	return c;
}

/* The opening of an export's snapshot (its BEGIN and statements), or of
 * a trajectory file (its blob read and checked): its rows are made later
 * by a producer thread of its own (server.c). */
static struct oyk_api_export *open_export(struct oyk_api *api,
					  struct oyk_readers_job *j,
					  int *status, struct oyk_buf *out)
{
	const char *q = j->query ? j->query : "";
	if (!strcmp(j->path, "/api/dataset/trajectories"))
		return oyk_api_trajectory_new(api, q, &j->type, j->name, status,
					      out);
	return oyk_api_export_new(api, q, &j->type, j->name, status, out);
}

void oyk_readers_background(void)
{
	/* Linux: a thread's own nice value, by its id (the process's other
	 * threads keep theirs); where that fails, nothing changes */
	pid_t tid = (pid_t)syscall(SYS_gettid);
	int now = getpriority(PRIO_PROCESS, (id_t)tid);
	setpriority(PRIO_PROCESS, (id_t)tid, now + OYK_READERS_NICE);
}

struct worker {
	struct oyk_readers *r;
	int i;
};

static void *work(void *arg)
{
	struct worker w = *(struct worker *)arg;
	free(arg);
	struct oyk_readers *r = w.r;
	struct oyk_api *api = r->apis[w.i];
	oyk_readers_background();
	/* the first count of a big record, before anyone waits on it */
	oyk_api_warm(api);
	pthread_mutex_lock(&r->mu);
	for (;;) {
		while (!r->head && !r->stopping)
			pthread_cond_wait(&r->cv, &r->mu);
		if (!r->head)
			break; /* stopping, and nothing left */
		struct oyk_readers_job *j = r->head;
		r->head = j->next;
		if (!r->head)
			r->tail = NULL;
		r->queued--;
		if (j->cancel || r->stopping) {
			r->cancelled += j->cancel;
			unref(j);
			continue;
		}
		r->running++;
		j->api = api;
		pthread_mutex_unlock(&r->mu);
		/* a test's slow query: given up as a query would be */
		for (double t = 0; t < r->delay && !cancelled(r, j); t += 0.01) {
			struct timespec ts = { 0, 10 * 1000 * 1000 };
			nanosleep(&ts, NULL);
		}
		struct oyk_buf out = OYK_BUF_INIT;
		int status;
		struct oyk_api_export *x = NULL;
		if (j->opens)
			x = open_export(api, j, &status, &out);
		else
			status = oyk_api_get(api, j->path, j->query, &j->live,
					     &out);
		pthread_mutex_lock(&r->mu);
		j->x = x;
		j->api = NULL;
		r->running--;
		j->status = status;
		j->body = out;
		j->done = 1;
		if (j->cancel) {
			r->cancelled++;
		} else {
			r->answered++;
			r->times[r->n_times++ % TIMES] = now() - j->queued_at;
		}
		unref(j);
		pthread_mutex_unlock(&r->mu);
		if (r->wake)
			r->wake(r->ctx);
		pthread_mutex_lock(&r->mu);
	}
	pthread_mutex_unlock(&r->mu);
	return NULL;
}

struct oyk_readers *oyk_readers_new(const struct oyk_readers_opts *o,
				    char *err, size_t errsz)
{
	struct oyk_readers *r = calloc(1, sizeof *r);
	int n = o->threads;
	if (!r || !(r->threads = calloc((size_t)n, sizeof *r->threads)) ||
	    !(r->apis = calloc((size_t)n, sizeof *r->apis))) {
		if (r)
			free(r->threads);
		free(r);
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	pthread_mutex_init(&r->mu, NULL);
	pthread_cond_init(&r->cv, NULL);
	r->n_apis = n;
	r->max_queued = o->max_queued > 0 ? o->max_queued : OYK_READERS_QUEUE;
	r->wake = o->wake;
	r->ctx = o->ctx;
	r->delay = o->delay;
	for (int i = 0; i < n; i++) {
		struct worker *w = malloc(sizeof *w);
		if (!(r->apis[i] = oyk_api_new(o->db_path)) || !w) {
			free(w);
			oyk_errf(err, errsz, "out of memory");
			oyk_readers_free(r);
			return NULL;
		}
		*w = (struct worker){ r, i };
		if (pthread_create(&r->threads[i], NULL, work, w)) {
			free(w);
			oyk_errf(err, errsz, "cannot start a reader thread");
			oyk_readers_free(r);
			return NULL;
		}
		r->n_threads++;
	}
	return r;
}

void oyk_readers_free(struct oyk_readers *r)
{
	if (!r)
		return;
	pthread_mutex_lock(&r->mu);
	r->stopping = 1;
	for (struct oyk_readers_job *j = r->head; j; j = j->next)
		j->cancel = 1;
	pthread_cond_broadcast(&r->cv);
	pthread_mutex_unlock(&r->mu);
	for (int i = 0; i < r->n_threads; i++)
		pthread_join(r->threads[i], NULL);
	/* (the queue was emptied by the threads; with none, by hand) */
	while (r->head) {
		struct oyk_readers_job *j = r->head;
		r->head = j->next;
		unref(j);
	}
	for (int i = 0; i < r->n_apis; i++)
		oyk_api_free(r->apis[i]);
	free(r->apis);
	free(r->threads);
	pthread_cond_destroy(&r->cv);
	pthread_mutex_destroy(&r->mu);
	free(r);
}

struct oyk_readers_job *oyk_readers_submit(struct oyk_readers *r,
					   const char *path,
					   const char *query,
					   const struct oyk_live *live)
{
	struct oyk_readers_job *j = calloc(1, sizeof *j);
	if (!j || !(j->path = strdup(path)) ||
	    (query && !(j->query = strdup(query)))) {
		if (j)
			free(j->path);
		free(j);
		return NULL;
	}
	j->live = *live;
	j->opens = !strcmp(path, "/api/dataset/exports") ||
		   !strcmp(path, "/api/dataset/trajectories");
	j->refs = 2; /* the queue's (then its thread's), the caller's */
	j->queued_at = now();
	pthread_mutex_lock(&r->mu);
	if (r->queued >= r->max_queued) {
		r->refused++;
		pthread_mutex_unlock(&r->mu);
		free(j->path);
		free(j->query);
		free(j);
		return NULL;
	}
	if (r->tail)
		r->tail->next = j;
	else
		r->head = j;
	r->tail = j;
	r->queued++;
	pthread_cond_signal(&r->cv);
	pthread_mutex_unlock(&r->mu);
	return j;
}

/* take, r->mu held */
static int take(struct oyk_readers_job *j, struct oyk_buf *out)
{
	if (!j->done)
		return 0;
	oyk_buf_reset(out);
	oyk_buf_append(out, j->body.data ? j->body.data : "", j->body.len);
	int status = j->status;
	unref(j);
	return status;
}

int oyk_readers_take(struct oyk_readers *r, struct oyk_readers_job *j,
		     struct oyk_buf *out)
{
	pthread_mutex_lock(&r->mu);
	int status = take(j, out);
	pthread_mutex_unlock(&r->mu);
	return status;
}

int oyk_readers_take_export(struct oyk_readers *r, struct oyk_readers_job *j,
			    struct oyk_api_export **x, const char **type,
			    char name[64], struct oyk_buf *out)
{
	pthread_mutex_lock(&r->mu);
	*x = NULL;
	if (j->done) {
		*x = j->x;
		j->x = NULL;
		*type = j->type;
		memcpy(name, j->name, 64);
	}
	int status = take(j, out);
	pthread_mutex_unlock(&r->mu);
	return status;
}

void oyk_readers_cancel(struct oyk_readers *r, struct oyk_readers_job *j)
{
	pthread_mutex_lock(&r->mu);
	j->cancel = 1;
	if (j->api)
		oyk_api_interrupt(j->api);
	unref(j);
	pthread_mutex_unlock(&r->mu);
}

static int cmp(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

void oyk_readers_stats(struct oyk_readers *r, struct oyk_readers_stats *st)
{
	memset(st, 0, sizeof *st);
	if (!r)
		return;
	double sorted[TIMES];
	pthread_mutex_lock(&r->mu);
	st->threads = r->n_threads;
	st->queued = r->queued;
	st->running = r->running;
	st->answered = r->answered;
	st->cancelled = r->cancelled;
	st->refused = r->refused;
	size_t n = r->n_times < TIMES ? (size_t)r->n_times : TIMES;
	memcpy(sorted, r->times, n * sizeof *sorted);
	pthread_mutex_unlock(&r->mu);
	if (n) {
		qsort(sorted, n, sizeof *sorted, cmp);
		st->p50_ms = sorted[n / 2] * 1e3;
		st->p99_ms = sorted[(n * 99) / 100 < n ? (n * 99) / 100 : n - 1] * 1e3;
	}
}
