/* agents — the live site's embodied agents: one session per /embed/v1
 * socket, its body in the shared World (through oyk-biosphere's control
 * channel) or in a sandbox of its own (a private oyk-biosphere), its
 * steps, skips, quotas and record (examples/embed-protocol.md).
 *
 * Threads: the service thread owns the sessions and calls everything
 * here but oyk_agents_world_line / oyk_agents_world_gone, which the
 * World's reader thread calls (and a sandbox's reader thread, inside):
 * they only queue the line for its session, under mu, and wake the
 * service thread, which takes the queue in oyk_agent_pump.
 *
 * Bounds: what waits for a client is capped (OYK_EMBED_QUEUE_LINES and
 * _BYTES; past them the session is closed, 1008); a session writes to the
 * World only what its steps allow (one action per observation); a
 * sandbox lives as long as its embodiment and is stopped on a thread of
 * its own, counted against its workspace's quota until it is gone. */
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <signal.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "site/siteint.h"

enum state { IDLE, REQUESTED, EMBODIED, RELEASING, CLOSING };

#define RTT_KEEP 4096

struct line {
	struct line *next;
	size_t len;
	char text[];
};

/* A sandbox: a private oyk-biosphere for one embodiment. Its callbacks,
 * on its supervisor's thread, see only this (never the session, which may
 * be gone while the sandbox is stopped), under all->mu for the flags. */
struct sandbox {
	struct oyk_agents *all;
	struct oyk_child *child;
	struct sandbox *next;    /* in all->stopping while being stopped */
	int64_t session, workspace;
	char slot[16];
	char *argv[8];
	char seed[24];
	struct oyk_buf embody;   /* written once it runs */
	int ready, started;      /* child is set: it may start; it did */
};

struct oyk_agent {
	struct oyk_agents *all;
	struct oyk_agent *next;  /* in all->list */
	void *user;
	struct oyk_key_owner owner;
	int64_t session;         /* a number for this socket */
	enum state state;
	struct oyk_embed_request req;
	char slot[16];           /* "e<N>" while REQUESTED .. RELEASING */
	struct oyk_genome body;
	double density; /* the body's run's, kg/m³ (0: fresh, the pinned one) */
	char lineage[32];
	char creature_id[48];
	int n_joints;
	struct oyk_meter_row *row; /* the embodiment's record (meter.c) */
	unsigned grants;         /* embodiments granted so far */
	struct oyk_embed_steps steps;
	/* round trips (observation out, its action in) of the answered
	 * steps, the last RTT_KEEP of them, in ms */
	float rtt[RTT_KEEP];
	long rtt_n;
	double granted_at;       /* wall */
	double last_t;           /* sim seconds of the last observation */
	double first_xy[2], last_xy[2];
	int have_xy;
	const char *end_reason;  /* overrides the World's (quota, latency) */
	double quota_checked;
	struct sandbox *sandbox; /* this embodiment's, or NULL */
	double tokens, tokens_at; /* its share of messages (a bucket, on
				     the monotonic clock) */
	double idle_since;       /* wall: without a body since */
	/* from the World's thread, under all->mu */
	struct line *in_head, **in_tail;
	/* to the client, out_n lines of out_bytes */
	struct line *out_head, **out_tail;
	long out_n;
	size_t out_bytes;
	int close_code;
	char close_reason[64];
};

struct oyk_agents {
	struct oyk_agents_opts o;
	struct oyk_db *db;       /* shared, read only: keys, quotas, bodies */
	struct oyk_meter *meter; /* writes the embodiments' rows */
	pthread_mutex_t mu;
	struct oyk_agent *list;
	long next_slot;
	int64_t next_session;
	struct oyk_rng rng;      /* random bodies, sandbox seeds */
	int down;                /* shut down: the site may be gone */
	/* sandboxes being stopped (under mu; cv when one is gone) */
	struct sandbox *stopping;
	pthread_cond_t cv;
	long overflows, idle_closed; /* sessions closed for these */
	long paced;                  /* pauses of a client's reading */
};


static void say(struct oyk_agents *a, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));

static void say(struct oyk_agents *a, const char *fmt, ...)
{
	if (!a->o.log)
		return;
	char msg[400];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	a->o.log(a->o.ctx, msg);
}

static struct line *line_new(const char *text, size_t len)
{
	struct line *l = malloc(sizeof *l + len + 1);
	if (!l)
		abort(); /* as oyk_buf does: a server out of memory is done */
	l->next = NULL;
	l->len = len;
	memcpy(l->text, text, len);
	l->text[len] = '\0';
	return l;
}

static void overflow(struct oyk_agent *s);

static void queue_out(struct oyk_agent *s, const char *text, size_t len)
{
	struct line *l = line_new(text, len);
	*s->out_tail = l;
	s->out_tail = &l->next;
	s->out_n++;
	s->out_bytes += len;
}

/* Queue a message for the client; one that would pass the bound closes
 * the session instead (a client that does not read what it asks for). */
static void send_text(struct oyk_agent *s, const char *text, size_t len)
{
	if (s->state == CLOSING && s->close_code == OYK_EMBED_CLOSE_OVERFLOW)
		return; /* closed for it: only its reason goes */
	if (s->out_n + 1 > OYK_EMBED_QUEUE_LINES ||
	    s->out_bytes + len > OYK_EMBED_QUEUE_BYTES) {
		overflow(s);
		return;
	}
	queue_out(s, text, len);
}

static void send_buf(struct oyk_agent *s, const struct oyk_buf *b)
{
	send_text(s, b->data, b->len);
}

static void send_error(struct oyk_agent *s, const char *code, const char *msg)
{
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_embed_error(&b, code, msg);
	send_buf(s, &b);
	oyk_buf_free(&b);
}

static void free_lines(struct line *l)
{
	while (l) {
		struct line *n = l->next;
		free(l);
		l = n;
	}
}

/* The meter could not make an embodiment's row (on its thread): a line
 * for the session, taken by its pump (from_world), which ends it. */
static void unrecorded(void *ctx, int64_t session, unsigned grant,
		       const char *err)
{
	struct oyk_agents *a = ctx;
	pthread_mutex_lock(&a->mu);
	struct oyk_agent *s = a->list;
	while (s && s->session != session)
		s = s->next;
	if (s && s->slot[0]) {
		struct oyk_buf text = OYK_BUF_INIT;
		oyk_json_printf(&text, "{\"type\":\"unrecorded\",\"slot\":%j,"
				"\"grant\":%u,\"error\":%j}", s->slot, grant,
				err);
		struct line *l = line_new(text.data, text.len);
		oyk_buf_free(&text);
		*s->in_tail = l;
		s->in_tail = &l->next;
	}
	pthread_mutex_unlock(&a->mu);
	if (s && a->o.wake)
		a->o.wake(a->o.ctx);
}

struct oyk_agents *oyk_agents_new(const struct oyk_agents_opts *o, char *err,
				  size_t errsz)
{
	struct oyk_agents *a = calloc(1, sizeof *a);
	if (!a) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	a->o = *o;
	if (oyk_rng_seed_os(&a->rng, err, errsz)) {
		free(a);
		return NULL;
	}
	/* the db is opened at the first handshake (and tried again at the
	 * next when it cannot be yet: oyk-evolve may be making it) */
	struct oyk_meter_opts mo = { o->db_path, unrecorded, o->log, a };
	if (!(a->meter = oyk_meter_new(&mo, err, errsz))) {
		free(a);
		return NULL;
	}
	pthread_mutex_init(&a->mu, NULL);
	pthread_cond_init(&a->cv, NULL);
	a->next_slot = 1;
	a->next_session = 1;
	return a;
}

static void end_embodiment(struct oyk_agent *s, const char *reason,
			   double lifespan, double distance, int tell_world);
static void world_say(struct oyk_agent *s, const char *type, const double *act);
static void drop_sandbox(struct oyk_agent *s);
static void idle(struct oyk_agent *s);
static double distance(const struct oyk_agent *s);

void oyk_agents_free(struct oyk_agents *a)
{
	if (!a)
		return;
	while (a->list)
		oyk_agent_close(a->list, 0);
	/* the sandboxes' stoppers use a: wait for the last */
	pthread_mutex_lock(&a->mu);
	while (a->stopping)
		pthread_cond_wait(&a->cv, &a->mu);
	pthread_mutex_unlock(&a->mu);
	oyk_meter_free(a->meter); /* the rows' ends written first */
	oyk_db_close(a->db);
	pthread_cond_destroy(&a->cv);
	pthread_mutex_destroy(&a->mu);
	free(a);
}

int oyk_agents_auth(struct oyk_agents *a, const char *key,
		    struct oyk_key_owner *owner, char *err, size_t errsz)
{
	if (a->down) {
		memset(owner, 0, sizeof *owner);
		owner->why = "the server is stopping";
		return 0;
	}
	/* (reads only, which WAL never makes wait for a writer; the
	 * rows are the meter's) */
	if (!a->db && !(a->db = oyk_db_open(a->o.db_path, OYK_DB_SHARED, err,
					    errsz)))
		return -1;
	return oyk_key_check(a->db, key, owner, err, errsz);
}

void oyk_agents_shutdown(struct oyk_agents *a)
{
	for (struct oyk_agent *s = a->list; s; s = s->next) {
		if (s->state == EMBODIED || s->state == RELEASING ||
		    s->state == REQUESTED) {
			s->req.auto_respawn = 0;
			end_embodiment(s, "stopped", s->last_t, distance(s), 1);
		}
		s->state = CLOSING;
		s->close_code = 1001; /* going away */
		snprintf(s->close_reason, sizeof s->close_reason,
			 "the server is stopping");
	}
	a->down = 1; /* nothing more goes to the World */
}

/* How many of the workspace's sessions hold or are getting a body, and
 * its sandboxes not gone yet. */
static int live_agents(struct oyk_agents *a, int64_t workspace)
{
	int n = 0;
	for (struct oyk_agent *s = a->list; s; s = s->next)
		n += s->owner.workspace_id == workspace && s->state != IDLE &&
		     s->state != CLOSING;
	pthread_mutex_lock(&a->mu);
	for (struct sandbox *b = a->stopping; b; b = b->next)
		n += b->workspace == workspace;
	pthread_mutex_unlock(&a->mu);
	return n;
}

void oyk_agents_counts(struct oyk_agents *a, struct oyk_agents_counts *out)
{
	memset(out, 0, sizeof *out);
	for (struct oyk_agent *s = a->list; s; s = s->next) {
		out->sessions++;
		out->embodied += s->state == EMBODIED;
		out->sandboxes += s->sandbox != NULL;
		out->queued_lines += s->out_n;
	}
	pthread_mutex_lock(&a->mu);
	for (struct sandbox *b = a->stopping; b; b = b->next)
		out->sandboxes_stopping++;
	pthread_mutex_unlock(&a->mu);
	out->overflows = a->overflows;
	out->paced = a->paced;
	out->idle_closed = a->idle_closed;
}

static double rate_of(const struct oyk_agent *s)
{
	int hz = s->req.step_hz > 0 ? s->req.step_hz : OYK_EMBED_HZ;
	return OYK_EMBED_RATE_PER_HZ * hz + OYK_EMBED_RATE_EXTRA;
}

static void refill(struct oyk_agent *s, double now)
{
	double rate = rate_of(s), cap = rate * OYK_EMBED_RATE_BURST_SECS;
	if (s->tokens_at == 0)
		s->tokens = cap;
	else if (now > s->tokens_at)
		s->tokens += (now - s->tokens_at) * rate;
	if (s->tokens > cap)
		s->tokens = cap;
	s->tokens_at = now;
}

int oyk_agent_may_receive(struct oyk_agent *s, double now)
{
	refill(s, now);
	s->tokens -= 1; /* taken in any case: it is read already */
	if (s->tokens < 0) {
		if (s->tokens >= -1)
			s->all->paced++; /* a pause begins */
		return 0;
	}
	return 1;
}

double oyk_agent_rx_resume_at(const struct oyk_agent *s)
{
	return s->tokens >= 1 ? s->tokens_at
			      : s->tokens_at + (1 - s->tokens) / rate_of(s);
}

int oyk_agents_sockets(struct oyk_agents *a, int64_t key_id)
{
	int n = 0;
	for (struct oyk_agent *s = a->list; s; s = s->next)
		n += s->owner.key_id == key_id;
	return n;
}

static double idle_secs(const struct oyk_agents *a)
{
	return a->o.idle_secs > 0 ? a->o.idle_secs : OYK_EMBED_IDLE_SECS;
}

/* The client does not read what it asks for: what waits for it is
 * dropped, the body released (recorded "overflow", charged in full), and
 * the session closed with 1008 after one error saying why. */
static void overflow(struct oyk_agent *s)
{
	long n = s->out_n;
	free_lines(s->out_head);
	s->out_head = NULL;
	s->out_tail = &s->out_head;
	s->out_n = 0;
	s->out_bytes = 0;
	int was = s->state;
	s->all->overflows++;
	s->req.auto_respawn = 0;
	s->state = CLOSING; /* from here nothing more is queued */
	s->close_code = OYK_EMBED_CLOSE_OVERFLOW;
	snprintf(s->close_reason, sizeof s->close_reason, "send queue overflow");
	if (was == EMBODIED || was == RELEASING)
		end_embodiment(s, "overflow", s->last_t, distance(s), 1);
	else if (was == REQUESTED)
		world_say(s, "release", NULL);
	drop_sandbox(s);
	s->state = CLOSING;
	struct oyk_buf b = OYK_BUF_INIT;
	char msg[200];
	snprintf(msg, sizeof msg, "%ld messages (the limit is %d, or %d bytes) "
		 "wait unread: the session is closed", n, OYK_EMBED_QUEUE_LINES,
		 OYK_EMBED_QUEUE_BYTES);
	oyk_embed_error(&b, "queue-overflow", msg);
	queue_out(s, b.data, b.len);
	oyk_buf_free(&b);
}

static void session_open(struct oyk_agent *s)
{
	struct oyk_embed_quota q;
	oyk_embed_quota(s->owner.tier, &q);
	int ok;
	double used = oyk_embed_minutes_today(s->all->db, s->owner.workspace_id,
					      oyk_clock_wall(), &ok);
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_buf_printf(&b, "{\"type\":\"session_open\",\"session\":%lld,"
		       "\"workspace\":", (long long)s->session);
	oyk_json_print_string(&b, s->owner.workspace, strlen(s->owner.workspace));
	oyk_json_printf(&b, ",\"tier\":%j,\"quota\":{\"concurrent_agents\":%d,"
		        "\"agents_live\":%d,\"minutes_per_day\":",
		        oyk_tier_name(s->owner.tier), q.concurrent,
		        live_agents(s->all, s->owner.workspace_id));
	if (q.minutes_per_day)
		oyk_buf_printf(&b, "%d", q.minutes_per_day);
	else
		oyk_buf_puts(&b, "null");
	oyk_buf_puts(&b, ",\"minutes_used_today\":");
	oyk_buf_real(&b, round(used * 100) / 100);
	oyk_buf_printf(&b, ",\"surfaces\":[\"biosphere\"%s]},\"rate\":{"
		       "\"step_hz\":%d,\"step_hz_max\":%d,\"latency_budget_ms\":%d,"
		       "\"latency_budget_ms_max\":%d,\"skips_before_close\":%d},"
		       "\"limits\":{\"name_max\":%d,\"neighbor_radius\":5.0,"
		       "\"gear\":8.0}}", q.sandbox ? ",\"sandbox\"" : "",
		       OYK_EMBED_HZ, OYK_EMBED_HZ_MAX, OYK_EMBED_BUDGET_MS,
		       OYK_EMBED_BUDGET_MAX_MS, OYK_EMBED_SKIPS,
		       OYK_EMBED_NAME_MAX);
	send_buf(s, &b);
	oyk_buf_free(&b);
}

struct oyk_agent *oyk_agent_open(struct oyk_agents *a,
				 const struct oyk_key_owner *owner, void *user)
{
	struct oyk_agent *s = calloc(1, sizeof *s);
	if (!s)
		return NULL;
	s->all = a;
	s->user = user;
	s->owner = *owner;
	s->in_tail = &s->in_head;
	s->out_tail = &s->out_head;
	s->idle_since = oyk_clock_wall();
	pthread_mutex_lock(&a->mu);
	s->session = a->next_session++;
	s->next = a->list;
	a->list = s;
	pthread_mutex_unlock(&a->mu);
	session_open(s);
	return s;
}

void *oyk_agent_user(const struct oyk_agent *s)
{
	return s->user;
}

/* ---- the body ---- */

/* The genome of a body source, into s->body and s->lineage; 0, or -1 with
 * an error sent. */
static int find_body(struct oyk_agent *s)
{
	struct oyk_agents *a = s->all;
	const struct oyk_embed_request *r = &s->req;
	char err[300];
	if (r->source == OYK_EMBED_RANDOM) {
		if (oyk_genome_random(&s->body, &a->rng, 0, NULL, err, sizeof err)) {
			send_error(s, "unavailable", err);
			return -1;
		}
		oyk_lineage_label(s->lineage, 0, s->body.id);
		s->density = 0;
		return 0;
	}
	/* a body keeps its own run's physics */
#define BODY_DENSITY OYK_GENOME_DENSITY_SQL
	static const char *const sql[] = {
		/* the lineage's best (lineage_best is kept by the writer) */
		"SELECT g.genome_json, l.label, " BODY_DENSITY " FROM lineage_best b JOIN genomes g "
		"ON g.id = b.genome_id JOIN lineage l ON l.genome_id = g.id WHERE "
		"b.label = ?1 ORDER BY b.fitness DESC LIMIT 1",
		"SELECT g.genome_json, l.label, " BODY_DENSITY " FROM genomes g JOIN lineage l ON "
		"l.genome_id = g.id WHERE g.id = ?1",
		"SELECT g.genome_json, l.label, " BODY_DENSITY " FROM genomes g JOIN lineage l ON "
		"l.genome_id = g.id ORDER BY g.fitness DESC LIMIT 1",
	};
	sqlite3 *h = oyk_db_handle(a->db);
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, sql[r->source], -1, &st, NULL) != SQLITE_OK) {
		snprintf(err, sizeof err, "the record cannot be read: %s",
			 sqlite3_errmsg(h));
		send_error(s, oyk_db_no_tables(h) ? "no-genomes"
			   : "unavailable", err);
		return -1;
	}
	if (r->source != OYK_EMBED_TOP)
		sqlite3_bind_text(st, 1, r->ref, -1, SQLITE_STATIC);
	int rc = sqlite3_step(st);
	if (rc != SQLITE_ROW) {
		sqlite3_finalize(st);
		if (rc != SQLITE_DONE) {
			send_error(s, "unavailable", "the record cannot be read");
		} else if (r->source == OYK_EMBED_LINEAGE) {
			snprintf(err, sizeof err, "no lineage '%s' in the record "
				 "(labels as /api/lineage gives them)", r->ref);
			send_error(s, "unknown-lineage", err);
		} else if (r->source == OYK_EMBED_GENOME) {
			snprintf(err, sizeof err, "no genome '%s' in the record",
				 r->ref);
			send_error(s, "unknown-genome", err);
		} else {
			send_error(s, "no-genomes", "the record holds no genome "
				   "yet: only body source random works");
		}
		return -1;
	}
	const char *json = (const char *)sqlite3_column_text(st, 0);
	const char *label = (const char *)sqlite3_column_text(st, 1);
	int bad = oyk_genome_parse(&s->body, json, (size_t)sqlite3_column_bytes(st, 0),
				   err, sizeof err);
	snprintf(s->lineage, sizeof s->lineage, "%s", label ? label : "");
	s->density = sqlite3_column_double(st, 2);
	sqlite3_finalize(st);
	if (bad) {
		send_error(s, "unavailable", "the stored genome does not parse");
		return -1;
	}
	return 0;
}

/* A line to the session's World (its sandbox, or the shared one): 0, or
 * -1 (none runs) or -2 (its queue is full); never waits. */
static int world_write(struct oyk_agent *s, const struct oyk_buf *b)
{
	if (s->all->down)
		return -1;
	if (s->sandbox) {
		pthread_mutex_lock(&s->all->mu);
		int started = s->sandbox->started;
		pthread_mutex_unlock(&s->all->mu);
		if (!started)
			return 0; /* the first line waits in its embody */
		return oyk_child_write(s->sandbox->child, b->data, b->len);
	}
	return s->all->o.world_write(s->all->o.ctx, b->data, b->len);
}

static void world_say(struct oyk_agent *s, const char *type, const double *act)
{
	if (!s->slot[0])
		return; /* no body: nothing to say about it */
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_json_printf(&b, "{\"type\":%j,\"slot\":%j", type, s->slot);
	if (act) {
		oyk_buf_puts(&b, ",\"action\":[");
		for (int i = 0; i < s->n_joints; i++) {
			if (i)
				oyk_buf_puts(&b, ",");
			oyk_buf_real(&b, act[i]);
		}
		oyk_buf_puts(&b, "]");
	}
	oyk_buf_puts(&b, "}\n");
	world_write(s, &b);
	oyk_buf_free(&b);
}

/* A sandbox's oyk-biosphere: started once, never again. */
static char *const *sandbox_args(void *ctx)
{
	struct sandbox *b = ctx;
	char **v = b->argv;
	int n = 0;
	v[n++] = (char *)b->all->o.biosphere_bin;
	v[n++] = "--sandbox";
	v[n++] = "--seed";
	v[n++] = b->seed;
	v[n] = NULL;
	return v;
}

/* Not before b->child is stored (the supervisor's first start writes
 * through it), and only once. */
static int sandbox_may_start(void *ctx)
{
	struct sandbox *b = ctx;
	pthread_mutex_lock(&b->all->mu);
	int ok = b->ready && !b->started;
	pthread_mutex_unlock(&b->all->mu);
	return ok;
}

static void sandbox_line(void *ctx, const char *line, size_t len)
{
	struct sandbox *b = ctx;
	oyk_agents_world_line(b->all, line, len);
}

static void sandbox_state(void *ctx, int running, int status)
{
	struct sandbox *b = ctx;
	(void)status;
	struct oyk_agents *a = b->all;
	if (running) {
		pthread_mutex_lock(&a->mu);
		b->started = 1;
		pthread_mutex_unlock(&a->mu);
		oyk_child_write(b->child, b->embody.data, b->embody.len);
		return;
	}
	/* it ended: whatever it held is gone */
	struct oyk_buf line = OYK_BUF_INIT;
	oyk_json_printf(&line, "{\"type\":\"embed_terminated\",\"slot\":%j,"
			"\"reason\":\"stopped\"}", b->slot);
	oyk_agents_world_line(a, line.data, line.len);
	oyk_buf_free(&line);
}

static void sandbox_log(void *ctx, const char *msg)
{
	struct sandbox *b = ctx;
	say(b->all, "session %lld: %s", (long long)b->session, msg);
}

/* A sandbox for s's embodiment (its embody line in line, taken). */
static struct sandbox *sandbox_start(struct oyk_agent *s, struct oyk_buf *line,
				     char *err, size_t errsz)
{
	struct oyk_agents *a = s->all;
	struct sandbox *b = calloc(1, sizeof *b);
	if (!b) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	b->all = a;
	b->session = s->session;
	b->workspace = s->owner.workspace_id;
	snprintf(b->slot, sizeof b->slot, "%s", s->slot);
	snprintf(b->seed, sizeof b->seed, "%llu",
		 (unsigned long long)oyk_rng_u64(&a->rng));
	b->embody = *line;
	*line = (struct oyk_buf)OYK_BUF_INIT;
	struct oyk_child_opts co = {
		.name = "sandbox", .args = sandbox_args, .want_stdin = 1,
		.line = sandbox_line, .state = sandbox_state,
		.log = sandbox_log, .may_start = sandbox_may_start, .ctx = b,
	};
	struct oyk_child *c = oyk_child_start(&co, err, errsz);
	if (!c) {
		oyk_buf_free(&b->embody);
		free(b);
		return NULL;
	}
	pthread_mutex_lock(&a->mu);
	b->child = c;
	b->ready = 1;
	pthread_mutex_unlock(&a->mu);
	oyk_child_wake(c);
	return b;
}

static void *sandbox_stopper(void *arg)
{
	struct sandbox *b = arg;
	struct oyk_agents *a = b->all;
	oyk_child_stop(b->child, SIGTERM, 1.0);
	pthread_mutex_lock(&a->mu);
	for (struct sandbox **p = &a->stopping; *p; p = &(*p)->next)
		if (*p == b) {
			*p = b->next;
			break;
		}
	pthread_cond_broadcast(&a->cv);
	pthread_mutex_unlock(&a->mu);
	oyk_buf_free(&b->embody);
	free(b);
	return NULL;
}

/* The embodiment is over: its sandbox stops, on a thread of its own (the
 * service thread does not wait up to a second for each), and counts
 * against the quota until it is gone. */
static void drop_sandbox(struct oyk_agent *s)
{
	struct sandbox *b = s->sandbox;
	if (!b)
		return;
	struct oyk_agents *a = b->all;
	pthread_mutex_lock(&a->mu);
	s->sandbox = NULL; /* (the World's reader looks at it, under mu) */
	b->next = a->stopping;
	a->stopping = b;
	pthread_mutex_unlock(&a->mu);
	pthread_t t;
	pthread_attr_t at;
	pthread_attr_init(&at);
	pthread_attr_setdetachstate(&at, PTHREAD_CREATE_DETACHED);
	if (pthread_create(&t, &at, sandbox_stopper, b))
		sandbox_stopper(b); /* no thread: here, then */
	pthread_attr_destroy(&at);
}

/* Without a body from now on. */
/* The embodiment's row is ended (queued for the meter). */
static void close_row(struct oyk_agent *s, const char *reason,
		      double lifespan, double dist)
{
	struct oyk_embed_end e = { oyk_clock_wall(), reason, s->steps.sent,
				   s->steps.skipped, dist, lifespan };
	if (s->row)
		oyk_meter_end(s->all->meter, s->row, &e);
	s->row = NULL;
}

static void idle(struct oyk_agent *s)
{
	/* (a body that ended without its end: the row is closed all the
	 * same, never left open) */
	if (s->row)
		close_row(s, s->end_reason ? s->end_reason : "stopped",
			  s->last_t, distance(s));
	s->state = IDLE;
	pthread_mutex_lock(&s->all->mu);
	s->slot[0] = '\0'; /* (the World's reader matches slots, under mu) */
	pthread_mutex_unlock(&s->all->mu);
	s->idle_since = oyk_clock_wall();
	drop_sandbox(s);
}

static void embody(struct oyk_agent *s, int respawn)
{
	struct oyk_agents *a = s->all;
	if (!respawn || !s->req.lock_body) {
		if (find_body(s)) {
			idle(s);
			return;
		}
	}
	s->n_joints = oyk_genome_joints(&s->body);
	pthread_mutex_lock(&a->mu);
	snprintf(s->slot, sizeof s->slot, "e%ld", a->next_slot++);
	pthread_mutex_unlock(&a->mu);
	char name[4 * OYK_EMBED_NAME_MAX + 1];
	if (s->req.name[0])
		snprintf(name, sizeof name, "%s", s->req.name);
	else
		snprintf(name, sizeof name, "agent-%.8s", s->body.id);
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_json_printf(&b, "{\"type\":\"embody\",\"slot\":%j,\"name\":",
		        s->slot);
	oyk_json_print_string(&b, name, strlen(name));
	oyk_buf_printf(&b, ",\"step_hz\":%d,\"lineage\":", s->req.step_hz);
	oyk_json_print_string(&b, s->lineage, strlen(s->lineage));
	oyk_buf_puts(&b, ",");
	if (s->density > 0) {
		oyk_buf_puts(&b, "\"density\":");
		oyk_buf_real(&b, s->density);
		oyk_buf_puts(&b, ",");
	}
	oyk_buf_puts(&b, "\"genome\":");
	oyk_genome_print(&b, &s->body, NULL);
	oyk_buf_puts(&b, "}\n");
	s->state = REQUESTED;
	drop_sandbox(s); /* (none: an embodiment's ends with it) */
	if (s->req.sandbox) {
		/* a sandbox of its own, for this embodiment */
		char err[300];
		struct sandbox *box = sandbox_start(s, &b, err, sizeof err);
		pthread_mutex_lock(&a->mu);
		s->sandbox = box;
		pthread_mutex_unlock(&a->mu);
		if (!box) {
			oyk_buf_free(&b);
			idle(s);
			send_error(s, "unavailable", err);
		}
		return;
	}
	int rc = world_write(s, &b);
	oyk_buf_free(&b);
	if (rc) {
		idle(s);
		send_error(s, "unavailable", rc == -2 ? "the World is busy: try "
			   "again in a few seconds" : "the World is restarting: "
			   "try again in a few seconds");
	}
}

static void request(struct oyk_agent *s, const struct oyk_embed_request *r)
{
	struct oyk_agents *a = s->all;
	if (s->state != IDLE) {
		send_error(s, "already-embodied", "this session already has a "
			   "body: release it first");
		return;
	}
	struct oyk_embed_quota q;
	oyk_embed_quota(s->owner.tier, &q);
	char msg[200];
	if (r->sandbox && !q.sandbox) {
		send_error(s, "surface-not-allowed", "the sandbox surface is for "
			   "the paid tier; the free tier embodies in the "
			   "biosphere");
		return;
	}
	if (live_agents(a, s->owner.workspace_id) >= q.concurrent) {
		snprintf(msg, sizeof msg, "workspace '%s' already has %d live "
			 "agent%s, the %s tier's limit", s->owner.workspace,
			 q.concurrent, q.concurrent == 1 ? "" : "s",
			 oyk_tier_name(s->owner.tier));
		send_error(s, "concurrent-agents", msg);
		return;
	}
	if (q.minutes_per_day) {
		int ok;
		double used = oyk_embed_minutes_today(a->db, s->owner.workspace_id,
						      oyk_clock_wall(), &ok);
		if (used >= q.minutes_per_day) {
			snprintf(msg, sizeof msg, "workspace '%s' has used its %d "
				 "minutes of today (UTC)", s->owner.workspace,
				 q.minutes_per_day);
			send_error(s, "daily-quota", msg);
			return;
		}
	}
	s->req = *r;
	oyk_embed_steps_init(&s->steps, r->budget_ms);
	embody(s, 0);
}

/* ---- from the client ---- */

int oyk_agent_message(struct oyk_agent *s, const char *text, size_t len)
{
	struct oyk_embed_msg m;
	if (s->state == CLOSING)
		return 0;
	if (oyk_embed_parse(text, len, s->n_joints, &m)) {
		if (m.type == OYK_EMBED_ACTION && s->state == EMBODIED &&
		    !strcmp(m.code, "bad-action") && m.step >= 0 &&
		    !isnan(oyk_embed_sent_at(&s->steps, m.step))) {
			/* a waiting step answered badly: zeros, as a skip; the
			 * World hears of a step once at most, so a flood of
			 * bad actions costs it nothing */
			oyk_embed_miss(&s->steps, m.step);
			world_say(s, "act", (const double[OYK_JOINT_MAX]){ 0 });
		}
		send_error(s, m.code, m.message);
		return 0;
	}
	switch (m.type) {
	case OYK_EMBED_EMBODY:
		request(s, &m.embody);
		break;
	case OYK_EMBED_ACTION:
		if (s->state != EMBODIED)
			break; /* for a body just gone: nothing to answer */
		if (m.step > s->steps.last_sent) {
			char msg[120];
			snprintf(msg, sizeof msg, "step %ld has not been observed "
				 "yet (the last is %ld)", m.step,
				 s->steps.last_sent);
			send_error(s, "bad-request", msg);
			break;
		}
		/* a late answer is dropped: its step was skipped already */
		double sent = oyk_embed_sent_at(&s->steps, m.step);
		if (oyk_embed_answered(&s->steps, m.step)) {
			world_say(s, "act", m.action);
			s->rtt[s->rtt_n++ % RTT_KEEP] = (float)((oyk_clock_wall() - sent) * 1e3);
		}
		break;
	case OYK_EMBED_RELEASE:
		if (s->state != EMBODIED && s->state != REQUESTED) {
			send_error(s, "not-embodied", "release without a body");
			break;
		}
		s->end_reason = "released";
		world_say(s, "release", NULL);
		s->state = RELEASING;
		break;
	}
	return 0;
}

/* ---- from the World ---- */

static struct oyk_agent *by_slot(struct oyk_agents *a, const char *slot,
				 size_t n)
{
	for (struct oyk_agent *s = a->list; s; s = s->next)
		if (strlen(s->slot) == n && !memcmp(s->slot, slot, n))
			return s;
	return NULL;
}

void oyk_agents_world_line(struct oyk_agents *a, const char *line, size_t len)
{
	/* every private line names its slot early: "slot":"eN" */
	const char *p = len < 200 ? memmem(line, len, "\"slot\":\"", 8)
				  : memmem(line, 200, "\"slot\":\"", 8);
	if (!p)
		return;
	p += 8;
	const char *q = memchr(p, '"', (size_t)(line + len - p));
	if (!q)
		return;
	pthread_mutex_lock(&a->mu);
	struct oyk_agent *s = by_slot(a, p, (size_t)(q - p));
	if (s) {
		struct line *l = line_new(line, len);
		*s->in_tail = l;
		s->in_tail = &l->next;
	}
	pthread_mutex_unlock(&a->mu);
	if (s && a->o.wake)
		a->o.wake(a->o.ctx);
}

void oyk_agents_world_gone(struct oyk_agents *a)
{
	/* the shared World ended: its embodied residents with it */
	pthread_mutex_lock(&a->mu);
	for (struct oyk_agent *s = a->list; s; s = s->next) {
		if (s->sandbox || !s->slot[0])
			continue;
		struct oyk_buf text = OYK_BUF_INIT;
		oyk_json_printf(&text, "{\"type\":\"embed_terminated\","
				"\"slot\":%j,\"reason\":\"stopped\"}", s->slot);
		struct line *l = line_new(text.data, text.len);
		oyk_buf_free(&text);
		*s->in_tail = l;
		s->in_tail = &l->next;
	}
	pthread_mutex_unlock(&a->mu);
	if (a->o.wake)
		a->o.wake(a->o.ctx);
}

/* Metering fails closed: an embodiment whose row cannot be made ends
 * (the client is told why), its body released. */
static void cannot_record(struct oyk_agent *s, const char *err)
{
	say(s->all, "embed: session %lld: %s", (long long)s->session, err);
	world_say(s, "release", NULL);
	idle(s);
	send_error(s, "unavailable", "the embodiment cannot be recorded "
		   "now: try again in a few seconds");
}

static void grant(struct oyk_agent *s, json_t *ev)
{
	const char *cid = json_string_value(json_object_get(ev, "creature_id"));
	const char *name = json_string_value(json_object_get(ev, "name"));
	snprintf(s->creature_id, sizeof s->creature_id, "%s", cid ? cid : "");
	s->state = EMBODIED;
	s->granted_at = oyk_clock_wall();
	s->have_xy = 0;
	s->last_t = 0;
	s->end_reason = NULL;
	s->quota_checked = s->granted_at;
	oyk_embed_steps_init(&s->steps, s->req.budget_ms);
	struct oyk_embed_record r = {
		s->owner.workspace_id, s->owner.key_id, name ? name : "",
		s->req.sandbox, s->req.source, s->creature_id, s->body.id,
		s->lineage, s->granted_at,
	};
	/* written by the meter's thread; should it fail, the embodiment
	 * ends then (unrecorded) */
	s->grants++;
	if (!(s->row = oyk_meter_start(s->all->meter, s->session, s->grants,
				       &r))) {
		cannot_record(s, "out of memory");
		return;
	}
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_json_printf(&b, "{\"type\":\"embody_grant\",\"slot\":%j,"
		        "\"creature_id\":", s->slot);
	oyk_json_print_string(&b, s->creature_id, strlen(s->creature_id));
	oyk_json_printf(&b, ",\"genome_id\":%j,\"lineage\":", s->body.id);
	oyk_json_print_string(&b, s->lineage, strlen(s->lineage));
	oyk_buf_puts(&b, ",\"name\":");
	oyk_json_print_string(&b, name ? name : "", name ? strlen(name) : 0);
	oyk_json_printf(&b, ",\"surface\":%j,\"n_joints\":%d,\"step_hz\":%d,"
		        "\"latency_budget_ms\":%d,\"auto_respawn\":%s,"
		        "\"body_source\":%j,\"body\":",
		        s->req.sandbox ? "sandbox" : "biosphere", s->n_joints,
		        s->req.step_hz, s->req.budget_ms,
		        s->req.auto_respawn ? "true" : "false",
		        oyk_embed_source_name(s->req.source));
	oyk_genome_print(&b, &s->body, NULL);
	oyk_buf_puts(&b, "}");
	send_buf(s, &b);
	oyk_buf_free(&b);
}

static void observed(struct oyk_agent *s, const struct line *l, json_t *ev,
		     double now)
{
	json_t *step = json_object_get(ev, "step");
	json_t *pose = json_object_get(ev, "root_pose");
	s->last_t = json_number_value(json_object_get(ev, "t"));
	if (json_array_size(pose) >= 2) {
		double xy[2] = { json_number_value(json_array_get(pose, 0)),
				 json_number_value(json_array_get(pose, 1)) };
		if (!s->have_xy)
			memcpy(s->first_xy, xy, sizeof xy);
		memcpy(s->last_xy, xy, sizeof xy);
		s->have_xy = 1;
	}
	oyk_embed_sent(&s->steps, (long)json_integer_value(step), now);
	send_text(s, l->text, l->len);
}

static double distance(const struct oyk_agent *s)
{
	return s->have_xy ? hypot(s->last_xy[0] - s->first_xy[0],
				  s->last_xy[1] - s->first_xy[1])
			  : 0.0;
}

static int by_value(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return (x > y) - (x < y);
}

/* {"median","p99","max"} of the answered steps' round trips, or null. */
static void round_trips(struct oyk_agent *s, struct oyk_buf *b)
{
	long n = s->rtt_n < RTT_KEEP ? s->rtt_n : RTT_KEEP;
	if (n == 0) {
		oyk_buf_puts(b, "null");
		return;
	}
	float *v = malloc((size_t)n * sizeof *v);
	if (!v) {
		oyk_buf_puts(b, "null");
		return;
	}
	memcpy(v, s->rtt, (size_t)n * sizeof *v);
	qsort(v, (size_t)n, sizeof *v, by_value);
	oyk_buf_printf(b, "{\"median\":%.3f,\"p99\":%.3f,\"max\":%.3f,"
		       "\"answered\":%ld}", v[n / 2], v[(n * 99) / 100], v[n - 1],
		       s->rtt_n);
	free(v);
	s->rtt_n = 0;
}

/* The body is gone: tell the client, close the record, respawn when
 * asked (and the World's rules ended it). */
static void end_embodiment(struct oyk_agent *s, const char *reason,
			   double lifespan, double dist, int tell_world)
{
	int closing = s->state == CLOSING;
	if (tell_world)
		world_say(s, "release", NULL);
	int respawn = s->req.auto_respawn && s->state == EMBODIED &&
		      (!strcmp(reason, "wandered") || !strcmp(reason, "fell") ||
		       !strcmp(reason, "aged_out"));
	close_row(s, reason, lifespan, dist);
	if (s->state != CLOSING) {
		struct oyk_buf b = OYK_BUF_INIT;
		oyk_json_printf(&b, "{\"type\":\"terminated\",\"slot\":%j,"
			        "\"reason\":%j,\"lifespan_s\":", s->slot, reason);
		oyk_buf_real(&b, round(lifespan * 1000) / 1000);
		oyk_buf_puts(&b, ",\"distance_traveled\":");
		oyk_buf_real(&b, round(dist * 1e6) / 1e6);
		oyk_buf_printf(&b, ",\"steps\":%ld,\"skipped_steps\":%ld,"
			       "\"respawn\":%s,\"round_trip_ms\":", s->steps.sent,
			       s->steps.skipped, respawn ? "true" : "false");
		round_trips(s, &b);
		oyk_buf_puts(&b, "}");
		send_buf(s, &b);
		oyk_buf_free(&b);
		if (s->state == CLOSING && !closing)
			return; /* that overflowed: closed, ended, no respawn */
	}
	idle(s);
	if (respawn) {
		/* a new body counts against the quota like any: the old
		 * sandbox counts until it is gone */
		struct oyk_embed_quota q;
		oyk_embed_quota(s->owner.tier, &q);
		if (live_agents(s->all, s->owner.workspace_id) >= q.concurrent) {
			char msg[200];
			snprintf(msg, sizeof msg, "no respawn: workspace '%s' "
				 "already has %d live agents, the %s tier's limit",
				 s->owner.workspace, q.concurrent,
				 oyk_tier_name(s->owner.tier));
			send_error(s, "concurrent-agents", msg);
			return;
		}
		embody(s, 1);
	}
}

static void from_world(struct oyk_agent *s, struct line *l, double now)
{
	json_t *ev = json_loadb(l->text, l->len, 0, NULL);
	const char *type = json_string_value(json_object_get(ev, "type"));
	const char *slot = json_string_value(json_object_get(ev, "slot"));
	if (!type || !slot || strcmp(slot, s->slot)) {
		json_decref(ev);
		return; /* an old slot's last words */
	}
	if (!strcmp(type, "step_observation")) {
		if (s->state == EMBODIED)
			observed(s, l, ev, now);
	} else if (!strcmp(type, "embed_granted")) {
		if (s->state == REQUESTED)
			grant(s, ev);
		else if (s->state == RELEASING)
			world_say(s, "release", NULL);
	} else if (!strcmp(type, "unrecorded")) {
		json_t *g = json_object_get(ev, "grant");
		const char *why = json_string_value(json_object_get(ev, "error"));
		if (s->state == EMBODIED && json_integer_value(g) == s->grants) {
			if (s->row)
				oyk_meter_end(s->all->meter, s->row, NULL);
			s->row = NULL;
			cannot_record(s, why ? why : "the record");
		}
	} else if (!strcmp(type, "embed_refused")) {
		const char *why = json_string_value(json_object_get(ev, "reason"));
		idle(s);
		send_error(s, "world-full", why ? why : "the World refused the "
			   "body");
	} else if (!strcmp(type, "embed_terminated")) {
		const char *why = json_string_value(json_object_get(ev, "reason"));
		json_t *ls = json_object_get(ev, "lifespan_s");
		json_t *d = json_object_get(ev, "distance");
		const char *reason = s->end_reason ? s->end_reason
				   : why ? why : "stopped";
		if (s->state == REQUESTED) {
			char msg[160];
			snprintf(msg, sizeof msg, "the World could not take the "
				 "body (%s): try again", why ? why : "stopped");
			idle(s);
			send_error(s, "unavailable", msg);
		} else if (s->state != IDLE) {
			end_embodiment(s, reason, ls ? json_number_value(ls)
				       : s->last_t, d ? json_number_value(d)
				       : distance(s), 0);
		}
	}
	json_decref(ev);
}

static void skip(struct oyk_agent *s, long step)
{
	static const double zero[OYK_JOINT_MAX];
	world_say(s, "act", zero);
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_buf_printf(&b, "{\"type\":\"step_skipped\",\"step\":%ld,"
		       "\"consecutive\":%d}", step, s->steps.consecutive);
	send_buf(s, &b);
	oyk_buf_free(&b);
}

void oyk_agent_pump(struct oyk_agent *s, double now)
{
	struct oyk_agents *a = s->all;
	pthread_mutex_lock(&a->mu);
	struct line *in = s->in_head;
	s->in_head = NULL;
	s->in_tail = &s->in_head;
	pthread_mutex_unlock(&a->mu);
	for (struct line *l = in; l; l = l->next)
		if (s->state != CLOSING)
			from_world(s, l, now);
	free_lines(in);
	if (s->state == IDLE && now - s->idle_since > idle_secs(a)) {
		char msg[160];
		snprintf(msg, sizeof msg, "no body for %g s: the session is "
			 "closed (embody within that time of connecting or of "
			 "the last body's end)", idle_secs(a));
		send_error(s, "idle", msg);
		a->idle_closed++;
		s->state = CLOSING;
		s->close_code = OYK_EMBED_CLOSE_IDLE;
		snprintf(s->close_reason, sizeof s->close_reason, "idle");
		return;
	}
	if (s->state != EMBODIED)
		return;
	long step;
	while (s->state == EMBODIED &&
	       (step = oyk_embed_overdue(&s->steps, now)) >= 0) {
		skip(s, step);
		if (s->state != EMBODIED)
			break; /* that overflowed: closed already */
		if (s->steps.consecutive >= OYK_EMBED_SKIPS) {
			char msg[160];
			snprintf(msg, sizeof msg, "%d steps in a row had no action "
				 "within %d ms", OYK_EMBED_SKIPS, s->req.budget_ms);
			send_error(s, "latency-budget-exceeded", msg);
			s->req.auto_respawn = 0;
			end_embodiment(s, "latency", s->last_t, distance(s), 1);
			s->state = CLOSING;
			s->close_code = OYK_EMBED_CLOSE_LATENCY;
			snprintf(s->close_reason, sizeof s->close_reason,
				 "latency-budget-exceeded");
		}
	}
	/* the free tier's minutes: looked at every 10 s */
	struct oyk_embed_quota q;
	oyk_embed_quota(s->owner.tier, &q);
	if (s->state == EMBODIED && q.minutes_per_day &&
	    now - s->quota_checked > 10) {
		s->quota_checked = now;
		int ok;
		if (oyk_embed_minutes_today(a->db, s->owner.workspace_id, now,
					    &ok) >= q.minutes_per_day && ok) {
			s->end_reason = "quota";
			s->req.auto_respawn = 0;
			world_say(s, "release", NULL);
			s->state = RELEASING;
		}
	}
}

double oyk_agent_deadline(const struct oyk_agent *s)
{
	if (s->state == IDLE)
		return s->idle_since + idle_secs(s->all);
	double d = s->state == EMBODIED ? oyk_embed_next_deadline(&s->steps)
					: INFINITY;
	if (s->state == EMBODIED && s->owner.tier == OYK_TIER_FREE &&
	    s->quota_checked + 10.5 < d)
		d = s->quota_checked + 10.5;
	return d;
}

int oyk_agent_take(struct oyk_agent *s, struct oyk_buf *out)
{
	struct line *l = s->out_head;
	if (!l)
		return 0;
	s->out_head = l->next;
	if (!s->out_head)
		s->out_tail = &s->out_head;
	s->out_n--;
	s->out_bytes -= l->len;
	oyk_buf_reset(out);
	oyk_buf_append(out, l->text, l->len);
	free(l);
	return 1;
}

int oyk_agent_close_code(const struct oyk_agent *s, const char **reason)
{
	*reason = s->close_reason;
	return s->out_head ? 0 : s->close_code;
}

void oyk_agent_close(struct oyk_agent *s, int dropped)
{
	struct oyk_agents *a = s->all;
	if (s->state == EMBODIED || s->state == RELEASING ||
	    s->state == REQUESTED) {
		s->req.auto_respawn = 0;
		int was = s->state;
		s->state = CLOSING;
		if (was == REQUESTED)
			world_say(s, "release", NULL);
		else
			end_embodiment(s, dropped ? "dropped" : "stopped",
				       s->last_t, distance(s), 1);
	}
	pthread_mutex_lock(&a->mu);
	for (struct oyk_agent **p = &a->list; *p; p = &(*p)->next)
		if (*p == s) {
			*p = s->next;
			break;
		}
	pthread_mutex_unlock(&a->mu);
	if (s->row)
		close_row(s, dropped ? "dropped" : "stopped", s->last_t,
			  distance(s));
	drop_sandbox(s);
	free_lines(s->in_head);
	free_lines(s->out_head);
	free(s);
}
