/* meter — the embodiments' record (embed_sessions) written off the
 * service thread: a thread of its own, with its own connection, makes
 * each embodiment's row when it starts and closes it when it ends, in the
 * order asked. A write waits for the record's lock (evolution commits its
 * generations on the same file): here, never on the thread that writes
 * the frames.
 *
 * A row is held by the session (until it asks for the end) and by the
 * queue (until the thread has done with it): refs. The row's id is the
 * thread's alone. A start that cannot be written is said to the failed
 * callback (on this thread): its session ends the embodiment, so that
 * none lasts unrecorded for longer than the write took to fail.
 *
 * When it opens the record (at once when it is there, else at the first
 * write), the thread closes the rows a server that died left open
 * (oyk_embed_record_recover). */
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "site/siteint.h"

enum job_kind { JOB_START, JOB_END };

struct oyk_meter_row {
	int64_t id;       /* the row, once made; 0 before, -1 not made */
	int refs;
	int64_t session;  /* for the failed callback */
	unsigned grant;
};

struct job {
	struct job *next;
	enum job_kind kind;
	struct oyk_meter_row *row;
	/* a start's row (the strings copied) */
	struct oyk_embed_record rec;
	char name[4 * OYK_EMBED_NAME_MAX + 1], creature[64], genome[64],
		lineage[64];
	/* an end's */
	struct oyk_embed_end end;
	char reason[32];
};

struct oyk_meter {
	struct oyk_meter_opts o;
	pthread_t thread;
	pthread_mutex_t mu;
	pthread_cond_t cv;
	struct job *head, **tail;
	int stopping, busy;
	uint64_t written, failed;
	struct oyk_db *db; /* the thread's */
};

static void say(struct oyk_meter *m, const char *msg)
{
	if (m->o.log)
		m->o.log(m->o.ctx, msg);
}

/* The thread's connection, opened (and the dead server's rows closed)
 * at the first write; tried again at the next when it cannot be. */
static int db_ready(struct oyk_meter *m, char *err, size_t errsz)
{
	if (m->db)
		return 0;
	if (!(m->db = oyk_db_open(m->o.db_path, OYK_DB_SHARED, err, errsz)))
		return -1;
	char why[300], msg[400];
	int n = oyk_embed_record_recover(m->db, why, sizeof why);
	if (n > 0)
		snprintf(msg, sizeof msg, "closed %d embodiment%s left open by "
			 "a server that died (server-restart)", n,
			 n == 1 ? "" : "s");
	else if (n < 0)
		snprintf(msg, sizeof msg, "cannot close the embodiments a dead "
			 "server left open: %s", why);
	if (n)
		say(m, msg);
	return 0;
}

/* Let go of row (m->mu held). */
static void row_unref(struct oyk_meter_row *row)
{
	if (--row->refs == 0)
		free(row);
}

static void run_job(struct oyk_meter *m, struct job *j)
{
	char err[400], msg[600];
	pthread_mutex_lock(&m->mu);
	int64_t id = j->row->id;
	pthread_mutex_unlock(&m->mu);
	if (j->kind == JOB_START) {
		id = db_ready(m, err, sizeof err) ? -1
			: oyk_embed_record_start(m->db, &j->rec, err, sizeof err);
		pthread_mutex_lock(&m->mu);
		j->row->id = id;
		id > 0 ? m->written++ : m->failed++;
		pthread_mutex_unlock(&m->mu);
		if (id <= 0 && m->o.failed)
			m->o.failed(m->o.ctx, j->row->session, j->row->grant, err);
		return;
	}
	if (id <= 0)
		return; /* its start failed: nothing to close */
	int bad = db_ready(m, err, sizeof err) ||
		  oyk_embed_record_end(m->db, id, &j->end, err, sizeof err);
	pthread_mutex_lock(&m->mu);
	bad ? m->failed++ : m->written++;
	pthread_mutex_unlock(&m->mu);
	if (bad) {
		snprintf(msg, sizeof msg, "embed: session %lld: %s",
			 (long long)j->row->session, err);
		say(m, msg);
	}
}

static void *work(void *arg)
{
	struct oyk_meter *m = arg;
	/* a record that is there has its dead server's rows closed now,
	 * before any client comes (one that is not is made by oyk-evolve,
	 * and opened at the first write) */
	char err[400];
	if (!access(m->o.db_path, F_OK) && db_ready(m, err, sizeof err)) {
		char msg[500];
		snprintf(msg, sizeof msg, "embed: the record: %s (tried again "
			 "at the first embodiment)", err);
		say(m, msg);
	}
	pthread_mutex_lock(&m->mu);
	m->busy = 0; /* (the opening: oyk_meter_flush waits for it too) */
	pthread_cond_broadcast(&m->cv);
	for (;;) {
		while (!m->head && !m->stopping)
			pthread_cond_wait(&m->cv, &m->mu);
		struct job *j = m->head;
		if (!j)
			break; /* stopping, and all written */
		if (!(m->head = j->next))
			m->tail = &m->head;
		m->busy = 1;
		pthread_mutex_unlock(&m->mu);
		run_job(m, j);
		pthread_mutex_lock(&m->mu);
		m->busy = 0;
		row_unref(j->row);
		free(j);
		pthread_cond_broadcast(&m->cv);
	}
	pthread_mutex_unlock(&m->mu);
	return NULL;
}

struct oyk_meter *oyk_meter_new(const struct oyk_meter_opts *o, char *err,
				size_t errsz)
{
	struct oyk_meter *m = calloc(1, sizeof *m);
	if (!m) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	m->o = *o;
	m->tail = &m->head;
	m->busy = 1; /* opening */
	pthread_mutex_init(&m->mu, NULL);
	pthread_cond_init(&m->cv, NULL);
	if (pthread_create(&m->thread, NULL, work, m)) {
		pthread_cond_destroy(&m->cv);
		pthread_mutex_destroy(&m->mu);
		free(m);
		oyk_errf(err, errsz, "cannot start the record's thread");
		return NULL;
	}
	return m;
}

void oyk_meter_free(struct oyk_meter *m)
{
	if (!m)
		return;
	pthread_mutex_lock(&m->mu);
	m->stopping = 1;
	pthread_cond_broadcast(&m->cv);
	pthread_mutex_unlock(&m->mu);
	pthread_join(m->thread, NULL);
	oyk_db_close(m->db);
	pthread_cond_destroy(&m->cv);
	pthread_mutex_destroy(&m->mu);
	free(m);
}

static void enqueue(struct oyk_meter *m, struct job *j)
{
	pthread_mutex_lock(&m->mu);
	j->row->refs++;
	*m->tail = j;
	m->tail = &j->next;
	pthread_cond_signal(&m->cv);
	pthread_mutex_unlock(&m->mu);
}

static void copy(char *dst, size_t size, const char *src)
{
	snprintf(dst, size, "%s", src ? src : "");
}

struct oyk_meter_row *oyk_meter_start(struct oyk_meter *m, int64_t session,
				      unsigned grant,
				      const struct oyk_embed_record *r)
{
	struct oyk_meter_row *row = calloc(1, sizeof *row);
	struct job *j = calloc(1, sizeof *j);
	if (!row || !j) {
		free(row);
		free(j);
		return NULL;
	}
	row->refs = 1; /* the session's */
	row->session = session;
	row->grant = grant;
	j->kind = JOB_START;
	j->row = row;
	j->rec = *r;
	copy(j->name, sizeof j->name, r->name);
	copy(j->creature, sizeof j->creature, r->creature_id);
	copy(j->genome, sizeof j->genome, r->genome_id);
	copy(j->lineage, sizeof j->lineage, r->lineage);
	j->rec.name = j->name;
	j->rec.creature_id = j->creature;
	j->rec.genome_id = j->genome;
	j->rec.lineage = j->lineage;
	enqueue(m, j);
	return row;
}

void oyk_meter_end(struct oyk_meter *m, struct oyk_meter_row *row,
		   const struct oyk_embed_end *e)
{
	struct job *j = e ? calloc(1, sizeof *j) : NULL;
	if (j) {
		j->kind = JOB_END;
		j->row = row;
		j->end = *e;
		copy(j->reason, sizeof j->reason, e->reason);
		j->end.reason = j->reason;
		enqueue(m, j);
	}
	pthread_mutex_lock(&m->mu);
	row_unref(row);
	pthread_mutex_unlock(&m->mu);
}

void oyk_meter_flush(struct oyk_meter *m)
{
	pthread_mutex_lock(&m->mu);
	while (m->head || m->busy)
		pthread_cond_wait(&m->cv, &m->mu);
	pthread_mutex_unlock(&m->mu);
}

void oyk_meter_counts(struct oyk_meter *m, uint64_t *written,
		      uint64_t *failed)
{
	pthread_mutex_lock(&m->mu);
	*written = m->written;
	*failed = m->failed;
	pthread_mutex_unlock(&m->mu);
}
