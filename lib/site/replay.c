/* replay — one stored genome's evaluation streamed to one client in real
 * time, for /replay?genome=ID: from its recorded trajectory, posed by
 * forward kinematics at 60 Hz (no physics), when the record has one;
 * else a bounded `oyk-eval --frames --realtime` child (the server steps
 * no physics), fed the genome with its run's duration and density. The
 * lines are queued for the client; the first says which. Replays are
 * capped; a refusal says why and when to retry. */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "site/siteint.h"

extern char **environ;

#define QUEUE_MAX 240    /* lines held for a slow client (4 s of frames) */
#define GRACE_S 30       /* wall seconds past its duration a child gets */

struct line {
	struct line *next;
	size_t len;
	int frame; /* may be dropped for a slow client */
	char data[];
};

struct oyk_replay {
	struct oyk_replays *rs;
	pthread_t thread;
	pid_t pid;
	struct line *head, *tail;
	int queued;
	int done;     /* the child has ended and every line is queued */
	int refs;     /* the thread's and the client's */
	int gone;     /* the client left */
	int refused;  /* not in the record: its one line says so */
	double ends;  /* when it should be over (monotonic s) */
	char id[OYK_ID_LEN + 1];
	struct oyk_buf genome;
	char duration[32], density[32];
};

struct oyk_replays {
	struct oyk_replay_opts o;
	pthread_mutex_t mu;
	struct oyk_replay *running[OYK_REPLAY_MAX];
	int n;
};


struct oyk_replays *oyk_replays_new(const struct oyk_replay_opts *o)
{
	struct oyk_replays *rs = calloc(1, sizeof *rs);
	if (!rs)
		return NULL;
	rs->o = *o;
	if (rs->o.max < 1 || rs->o.max > OYK_REPLAY_MAX)
		rs->o.max = OYK_REPLAY_DEFAULT;
	pthread_mutex_init(&rs->mu, NULL);
	return rs;
}

static void unref(struct oyk_replay *r)
{
	/* called with rs->mu held */
	if (--r->refs)
		return;
	while (r->head) {
		struct line *l = r->head;
		r->head = l->next;
		free(l);
	}
	oyk_buf_free(&r->genome);
	free(r);
}

static void refuse(struct oyk_buf *out, const char *why, long retry)
{
	oyk_buf_reset(out);
	oyk_buf_puts(out, "{\"type\":\"replay_refused\",\"reason\":");
	oyk_json_print_string(out, why, strlen(why));
	if (retry >= 0)
		oyk_buf_printf(out, ",\"retry_after\":%ld", retry);
	oyk_buf_puts(out, "}");
}

static void push(struct oyk_replay *r, const char *s, size_t n)
{
	struct line *l = malloc(sizeof *l + n + 1);
	if (!l)
		return;
	memcpy(l->data, s, n);
	l->data[n] = '\0';
	l->len = n;
	l->frame = n > 5 && !memcmp(s, "{\"t\":", 5);
	l->next = NULL;
	struct oyk_replays *rs = r->rs;
	pthread_mutex_lock(&rs->mu);
	/* a slow client loses frames, never the eval_complete */
	if (r->queued >= QUEUE_MAX && r->head && r->head->frame) {
		struct line *old = r->head;
		r->head = old->next;
		if (!r->head)
			r->tail = NULL;
		free(old);
		r->queued--;
	}
	if (r->tail)
		r->tail->next = l;
	else
		r->head = l;
	r->tail = l;
	r->queued++;
	pthread_mutex_unlock(&rs->mu);
	if (rs->o.wake)
		rs->o.wake(rs->o.ctx);
}

static int gone(struct oyk_replay *r)
{
	pthread_mutex_lock(&r->rs->mu);
	int g = r->gone;
	pthread_mutex_unlock(&r->rs->mu);
	return g;
}

static void start_line(struct oyk_replay *r, const char *source, int hz)
{
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_json_printf(&b, "{\"type\":\"replay_start\",\"genome_id\":%j,"
		        "\"source\":%j,\"duration\":%s", r->id, source,
		        r->duration);
	if (hz > 0)
		oyk_buf_printf(&b, ",\"hz\":%d", hz);
	oyk_buf_puts(&b, "}");
	push(r, b.data, b.len);
	oyk_buf_free(&b);
}

/* The recorded episode t posed by forward kinematics, at OYK_FRAME_HZ
 * in real time: 1 when it was streamed (or the client left), 0 when it
 * cannot be (the genome does not compile: the child simulates). */
static int recorded(struct oyk_replay *r, const struct oyk_traj *t,
		    const struct oyk_traj_info *info)
{
	struct oyk_genome g;
	char err[400];
	if (oyk_genome_parse(&g, r->genome.data, r->genome.len, err, sizeof err))
		return 0;
	struct oyk_traj_poser *p = oyk_traj_poser_new(&g, err, sizeof err);
	if (!p)
		return 0;
	start_line(r, "trajectory", t->hz);
	double ts = t->timestep > 0 ? t->timestep : 0.002;
	double end = t->step[t->n - 1] * ts, t0 = oyk_clock_mono();
	struct oyk_buf b = OYK_BUF_INIT;
	int ok = 1;
	for (long k = 0; ok; k++) {
		/* on the simulation's own sample steps, ceil(k·500/60) */
		long per_sec = lround(1.0 / ts);
		double at = ((k * per_sec + OYK_FRAME_HZ - 1) / OYK_FRAME_HZ) * ts;
		int last = at >= end - 1e-9;
		if (last)
			at = end;
		struct timespec due;
		double when = t0 + at, now = oyk_clock_mono();
		if (when > now) {
			double left = when - now;
			due.tv_sec = (time_t)left;
			due.tv_nsec = (long)((left - (double)due.tv_sec) * 1e9);
			while (nanosleep(&due, &due) && errno == EINTR)
				;
		}
		if (gone(r) || oyk_clock_mono() > r->ends)
			break;
		oyk_buf_reset(&b);
		if (oyk_traj_frame(p, t, at, last, &b, err, sizeof err))
			break;
		push(r, b.data, b.len);
		if (last) {
			long steps = t->step[t->n - 1];
			double dur = strtod(r->duration, NULL);
			oyk_buf_reset(&b);
			oyk_json_printf(&b, "{\"type\":\"eval_complete\","
				        "\"creature_id\":%j,\"generation\":"
				        "%lld,\"fitness\":", g.id, g.generation);
			oyk_buf_real(&b, info->fitness);
			oyk_buf_printf(&b, ",\"steps\":%ld,\"fell\":%s}", steps,
				       steps < lround(dur / ts) ? "true" : "false");
			push(r, b.data, b.len);
			ok = 0;
		}
	}
	oyk_buf_free(&b);
	oyk_traj_poser_free(p);
	return 1;
}

/* The evaluation re-simulated by an oyk-eval --frames --realtime child. */
static void simulate(struct oyk_replay *r)
{
	struct oyk_replays *rs = r->rs;
	start_line(r, "simulation", 0);
	int in[2] = { -1, -1 }, out[2] = { -1, -1 };
	char *argv[] = { (char *)rs->o.eval_bin, "--frames", "--realtime",
			 "--duration", r->duration, "--density", r->density,
			 NULL };
	if (!pipe2(in, O_CLOEXEC) && !pipe2(out, O_CLOEXEC)) {
		posix_spawn_file_actions_t fa;
		posix_spawn_file_actions_init(&fa);
		posix_spawn_file_actions_adddup2(&fa, in[0], 0);
		posix_spawn_file_actions_adddup2(&fa, out[1], 1);
		posix_spawnattr_t at;
		posix_spawnattr_init(&at);
		sigset_t none;
		sigemptyset(&none);
		posix_spawnattr_setsigmask(&at, &none);
		posix_spawnattr_setflags(&at, POSIX_SPAWN_SETSIGMASK);
		if (posix_spawnp(&r->pid, rs->o.eval_bin, &fa, &at, argv, environ))
			r->pid = 0;
		posix_spawnattr_destroy(&at);
		posix_spawn_file_actions_destroy(&fa);
	}
	if (in[0] >= 0)
		close(in[0]);
	if (out[1] >= 0)
		close(out[1]);
	if (r->pid > 0) {
		/* one line: the pipe takes it whole */
		ssize_t w = write(in[1], r->genome.data, r->genome.len);
		(void)w;
	}
	if (in[1] >= 0)
		close(in[1]);
	struct oyk_buf b = OYK_BUF_INIT;
	char chunk[8192];
	int killed = 0;
	while (r->pid > 0) {
		struct pollfd p = { out[0], POLLIN, 0 };
		int left = (int)((r->ends - oyk_clock_mono()) * 1000);
		if (!killed && (gone(r) || left <= 0)) {
			kill(r->pid, SIGKILL); /* bounded: left or overdue */
			killed = 1;
		}
		int pr = poll(&p, 1, 200);
		if (pr < 0 && errno == EINTR)
			continue;
		if (pr <= 0)
			continue;
		ssize_t n = read(out[0], chunk, sizeof chunk);
		if (n < 0 && errno == EINTR)
			continue;
		if (n <= 0)
			break;
		oyk_buf_append(&b, chunk, (size_t)n);
		char *nl;
		size_t off = 0;
		while ((nl = memchr(b.data + off, '\n', b.len - off))) {
			if (!killed)
				push(r, b.data + off, (size_t)(nl - b.data) - off);
			off = (size_t)(nl - b.data) + 1;
		}
		memmove(b.data, b.data + off, b.len - off);
		b.len -= off;
		if (b.len > 1 << 20)
			b.len = 0; /* not our lines */
	}
	oyk_buf_free(&b);
	if (out[0] >= 0)
		close(out[0]);
	if (r->pid > 0)
		while (waitpid(r->pid, NULL, 0) < 0 && errno == EINTR)
			;
}

/* The genome, its run's duration and density from the record: 1, or 0
 * with the reason it is refused queued for the client. */
static int look_up(struct oyk_replay *r, struct oyk_db *db)
{
	struct oyk_replays *rs = r->rs;
	sqlite3_stmt *st = NULL;
	int found = 0;
	if (db && sqlite3_prepare_v2(oyk_db_handle(db),
		"SELECT g.genome_json, coalesce(s.eval_duration, 15), "
		"coalesce(s.density, " OYK_DENSITY_LEGACY_SQL ") FROM genomes g "
		"LEFT JOIN run_settings s ON s.run_id = g.run_id WHERE g.id = ?",
		-1, &st, NULL) == SQLITE_OK) {
		sqlite3_bind_text(st, 1, r->id, -1, SQLITE_STATIC);
		if (sqlite3_step(st) == SQLITE_ROW) {
			found = 1;
			oyk_buf_append(&r->genome,
				       (const char *)sqlite3_column_text(st, 0),
				       sqlite3_column_bytes(st, 0));
			oyk_buf_puts(&r->genome, "\n");
			double d = sqlite3_column_double(st, 1);
			if (!(d > 0))
				d = OYK_EVAL_DURATION;
			snprintf(r->duration, sizeof r->duration, "%.17g", d);
			snprintf(r->density, sizeof r->density, "%.17g",
				 sqlite3_column_double(st, 2));
			pthread_mutex_lock(&rs->mu);
			r->ends = oyk_clock_mono() + d + GRACE_S;
			pthread_mutex_unlock(&rs->mu);
		}
	}
	sqlite3_finalize(st);
	if (!found) {
		char why[120];
		snprintf(why, sizeof why, db ? "no genome %s in the record"
			 : "the record cannot be read now", r->id);
		struct oyk_buf b = OYK_BUF_INIT;
		refuse(&b, why, db ? -1 : 5);
		r->refused = 1;
		push(r, b.data, b.len);
		oyk_buf_free(&b);
	}
	return found;
}

static void *run(void *arg)
{
	struct oyk_replay *r = arg;
	struct oyk_replays *rs = r->rs;
	/* the genome, and its recorded trajectory when there is one (a
	 * damaged one is simulated instead), read here, off the service
	 * thread */
	char err[400];
	struct oyk_traj t = { 0 };
	struct oyk_traj_info info;
	int have = 0;
	struct oyk_db *db = oyk_db_open(rs->o.db_path, OYK_DB_READONLY, err,
					sizeof err);
	int found = look_up(r, db);
	if (db && found)
		have = oyk_db_trajectory_get(db, r->id, &t, &info, err,
					     sizeof err) == 1 && t.n > 0;
	oyk_db_close(db);
	if (found && (!have || !recorded(r, &t, &info)))
		simulate(r);
	oyk_traj_free(&t);
	pthread_mutex_lock(&rs->mu);
	r->done = 1;
	for (int i = 0; i < rs->n; i++)
		if (rs->running[i] == r) {
			rs->running[i] = rs->running[--rs->n];
			break;
		}
	unref(r);
	pthread_mutex_unlock(&rs->mu);
	if (rs->o.wake)
		rs->o.wake(rs->o.ctx);
	return NULL;
}

struct oyk_replay *oyk_replay_start(struct oyk_replays *rs, const char *id,
				    struct oyk_buf *refusal, int *busy)
{
	*busy = 0;
	if (!id || !oyk_id_valid(id)) {
		refuse(refusal, "genome: not a genome id (32 lower-case hex "
		       "digits)", -1);
		return NULL;
	}
	/* no SQL here, on the service thread: the replay's own thread
	 * looks the genome up, and refuses it there when it is not in the
	 * record */
	struct oyk_replay *r = calloc(1, sizeof *r);
	if (!r) {
		refuse(refusal, "out of memory", 5);
		*busy = 1;
		return NULL;
	}
	pthread_mutex_lock(&rs->mu);
	if (rs->n >= rs->o.max) {
		/* when the soonest running replay is due to end */
		double soonest = 1e9, now = oyk_clock_mono();
		for (int i = 0; i < rs->n; i++)
			if (rs->running[i]->ends - GRACE_S < soonest)
				soonest = rs->running[i]->ends - GRACE_S;
		pthread_mutex_unlock(&rs->mu);
		char why[160];
		snprintf(why, sizeof why, "busy: %d replays are running, the "
			 "most at once", rs->o.max);
		long retry = (long)ceil(soonest - now);
		refuse(refusal, why, retry > 1 ? retry : 1);
		*busy = 1;
		free(r);
		return NULL;
	}
	r->rs = rs;
	r->refs = 2;
	/* until the thread knows the run's duration */
	r->ends = oyk_clock_mono() + OYK_EVAL_DURATION + GRACE_S;
	snprintf(r->id, sizeof r->id, "%s", id);
	rs->running[rs->n++] = r;
	if (pthread_create(&r->thread, NULL, run, r)) {
		rs->n--;
		pthread_mutex_unlock(&rs->mu);
		free(r);
		refuse(refusal, "cannot start a replay now", 5);
		*busy = 1;
		return NULL;
	}
	pthread_detach(r->thread);
	pthread_mutex_unlock(&rs->mu);
	return r;
}

int oyk_replay_refused(const struct oyk_replay *r)
{
	return r->refused;
}

int oyk_replay_next(struct oyk_replay *r, struct oyk_buf *out)
{
	struct oyk_replays *rs = r->rs;
	pthread_mutex_lock(&rs->mu);
	struct line *l = r->head;
	int rc;
	if (l) {
		r->head = l->next;
		if (!r->head)
			r->tail = NULL;
		r->queued--;
		oyk_buf_reset(out);
		oyk_buf_append(out, l->data, l->len);
		free(l);
		rc = 1;
	} else {
		rc = r->done ? -1 : 0;
	}
	pthread_mutex_unlock(&rs->mu);
	return rc;
}

void oyk_replay_stop(struct oyk_replay *r)
{
	if (!r)
		return;
	struct oyk_replays *rs = r->rs;
	pthread_mutex_lock(&rs->mu);
	r->gone = 1;
	unref(r);
	pthread_mutex_unlock(&rs->mu);
}

int oyk_replays_running(struct oyk_replays *rs)
{
	pthread_mutex_lock(&rs->mu);
	int n = rs->n;
	pthread_mutex_unlock(&rs->mu);
	return n;
}

void oyk_replays_free(struct oyk_replays *rs)
{
	if (!rs)
		return;
	/* the children are killed; their threads end within a poll */
	for (int tries = 0; tries < 100; tries++) {
		pthread_mutex_lock(&rs->mu);
		int n = rs->n;
		for (int i = 0; i < n; i++) {
			rs->running[i]->gone = 1;
			if (rs->running[i]->pid > 0)
				kill(rs->running[i]->pid, SIGKILL);
		}
		pthread_mutex_unlock(&rs->mu);
		if (!n)
			break;
		usleep(50000);
	}
	pthread_mutex_destroy(&rs->mu);
	free(rs);
}
