/* site — what oyk-serve composes: oyk-evolve (headless), oyk-biosphere
 * and the Lab renderer (oyk-eval --frames --realtime) as supervised
 * children, their lines relayed into the hub, the live state the REST
 * answers need, the choice of what the Lab shows, and the pause. */
#include <errno.h>
#include <pthread.h>
#include <signal.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "site/site.h"

struct oyk_site {
	struct oyk_site_opts o;
	char bin[3][512];      /* the tools' paths (or names, for PATH) */
	char paused_file[600];
	char jobs[16], residents[16], duration[32], lab_duration[32];
	char density[32], lab_density[32];
	char record_hz[16], age_out[32], eval_timeout[32], stall_window[32];
	char *evolve_argv[28], *world_argv[12], *lab_argv[10];

	pthread_mutex_t mu;
	pthread_cond_t cv;
	struct oyk_live live;
	int world_framed;      /* the World's child has sent a frame */
	/* the Lab: what to show next, and whether the renderer is busy */
	char best[OYK_ID_LEN + 1];   /* a new best not yet shown */
	char latest[OYK_ID_LEN + 1]; /* the latest generation's best new one */
	char shown[OYK_ID_LEN + 1];  /* on screen, or last on screen */
	int showing_best;
	int lab_busy;
	int lab_running;
	double lab_run_duration;      /* the duration the renderer runs with */
	double lab_run_density;       /* and the density */
	int stopping;
	pthread_t lab_thread;
	int lab_thread_started;

	struct oyk_child *evolve, *world, *lab;
	/* the compact encoding of the Lab's and the World's frames, each
	 * touched only by its child's reader thread */
	struct {
		struct oyk_compact *enc;
		struct oyk_buf roster, frame;
	} compact[2];
};

static void say(struct oyk_site *s, const char *msg)
{
	if (s->o.log)
		s->o.log(s->o.ctx, msg);
}

/* Into the JSON stream and, encoded once here for all its viewers, the
 * compact one (a frame that does not encode goes to the JSON viewers only). */
static void publish(struct oyk_site *s, int stream, int event,
		    const char *line, size_t len)
{
	int cs = stream == OYK_STREAM_LAB ? OYK_STREAM_LAB_COMPACT
					  : OYK_STREAM_WORLD_COMPACT;
	int any = oyk_hub_publish(s->o.hub, stream, event, line, len) == 0;
	if (event) {
		any |= oyk_hub_publish(s->o.hub, cs, 1, line, len) == 0;
	} else if (s->compact[stream].enc &&
		   oyk_hub_subscribers(s->o.hub, cs) > 0) {
		/* nobody on the compact stream: nothing to encode (a viewer
		 * who joins gets the roster as it was, and a new one with
		 * the first frame if it has changed since) */
		struct oyk_buf *r = &s->compact[stream].roster,
			       *f = &s->compact[stream].frame;
		if (oyk_compact_frame(s->compact[stream].enc, line, len, r,
				      f) == 0) {
			if (r->len) {
				oyk_hub_set_state(s->o.hub, cs, r->data, r->len);
				oyk_hub_publish(s->o.hub, cs, 1, r->data, r->len);
			}
			any |= oyk_hub_publish(s->o.hub, cs, 0, f->data,
					       f->len) == 0;
		}
	}
	if (any && s->o.wake)
		s->o.wake(s->o.ctx);
}

static int is_event(const char *line, size_t len)
{
	return len > 9 && !strncmp(line, "{\"type\":\"", 9);
}

/* ---- evolution ---- */

/* The record's latest run: resume it, unless it has reached its target
 * (made by hand with --generations), then start an open-ended one. */
static char *const *evolve_args(void *ctx)
{
	struct oyk_site *s = ctx;
	int resume = 0;
	if (access(s->o.db_path, F_OK) == 0) {
		char err[400];
		struct oyk_db *db = oyk_db_open(s->o.db_path, OYK_DB_READONLY,
						err, sizeof err);
		struct oyk_run_info ri;
		if (db && oyk_db_run_find(db, 0, &ri, err, sizeof err) == 0)
			resume = ri.target == 0 || ri.last_generation + 1 < ri.target;
		oyk_db_close(db);
	}
	int n = 0;
	char **a = s->evolve_argv;
	a[n++] = s->bin[0];
	a[n++] = "--db";
	a[n++] = (char *)s->o.db_path;
	a[n++] = "--quiet";
	a[n++] = "-j";
	a[n++] = s->jobs;
	if (resume) {
		a[n++] = "--resume";
	} else {
		a[n++] = "--duration";
		a[n++] = s->duration;
		a[n++] = "--density";
		a[n++] = s->density;
	}
	if (s->o.record_hz > 0) {
		a[n++] = "--record-trajectories";
		a[n++] = "--trajectory-hz";
		a[n++] = s->record_hz;
	}
	if (s->o.eval_cmd) {
		a[n++] = "--eval-cmd";
		a[n++] = (char *)s->o.eval_cmd;
		if (s->o.eval_timeout != 0) {
			a[n++] = "--eval-timeout";
			a[n++] = s->eval_timeout;
		}
	}
	a[n] = NULL;
	return a;
}

static int evolve_may_start(void *ctx)
{
	struct oyk_site *s = ctx;
	pthread_mutex_lock(&s->mu);
	int may = !s->live.paused && !s->stopping;
	pthread_mutex_unlock(&s->mu);
	return may;
}

static void evolve_state(void *ctx, int running, int status)
{
	struct oyk_site *s = ctx;
	(void)status;
	pthread_mutex_lock(&s->mu);
	s->live.evolve_running = running;
	pthread_mutex_unlock(&s->mu);
}

static void copy_id(char *to, const json_t *v)
{
	const char *id = json_string_value(v);
	if (id && oyk_id_valid(id))
		snprintf(to, OYK_ID_LEN + 1, "%s", id);
}

static void evolve_line(void *ctx, const char *line, size_t len)
{
	struct oyk_site *s = ctx;
	if (!is_event(line, len))
		return;
	publish(s, OYK_STREAM_LAB, 1, line, len);
	json_t *ev = json_loadb(line, len, 0, NULL);
	const char *type = json_string_value(json_object_get(ev, "type"));
	if (type) {
		pthread_mutex_lock(&s->mu);
		if (!strcmp(type, "new_best")) {
			copy_id(s->best, json_object_get(ev, "creature_id"));
			/* a new best is shown at once, cutting short what is
			 * on screen unless that is a best too */
			if (s->lab_busy && !s->showing_best && s->lab)
				oyk_child_restart(s->lab, SIGTERM);
		} else if (!strcmp(type, "generation_complete")) {
			copy_id(s->latest, json_object_get(ev, "best_new_id"));
		}
		pthread_cond_broadcast(&s->cv);
		pthread_mutex_unlock(&s->mu);
	}
	json_decref(ev);
}

/* ---- the World ---- */

static char *const *world_args(void *ctx)
{
	struct oyk_site *s = ctx;
	char **a = s->world_argv;
	int n = 0;
	a[n++] = s->bin[1];
	a[n++] = "--db";
	a[n++] = (char *)s->o.db_path;
	a[n++] = "--residents";
	a[n++] = s->residents;
	if (s->o.age_out > 0) {
		a[n++] = "--age-out";
		a[n++] = s->age_out;
	}
	if (s->o.stall_window != 0) {
		a[n++] = "--stall-window";
		a[n++] = s->stall_window;
	}
	a[n] = NULL;
	return a;
}

static void world_state(void *ctx, int running, int status)
{
	struct oyk_site *s = ctx;
	(void)status;
	(void)running;
	pthread_mutex_lock(&s->mu);
	/* active again with its first frame */
	s->live.biosphere_active = 0;
	s->world_framed = 0;
	s->live.residents_count = 0;
	s->live.biosphere_uptime = 0;
	s->live.biosphere_stats[0] = '\0';
	pthread_mutex_unlock(&s->mu);
	if (!running && s->o.world_gone)
		s->o.world_gone(s->o.ctx);
}

static void resident_spawned(struct oyk_site *s, const json_t *ev)
{
	struct oyk_live *l = &s->live;
	if (l->residents_count >= OYK_RESIDENTS_MAX)
		return;
	struct oyk_live_resident *r = &l->residents[l->residents_count];
	memset(r, 0, sizeof *r);
	copy_id(r->id, json_object_get(ev, "creature_id"));
	const char *lineage = json_string_value(json_object_get(ev, "lineage"));
	snprintf(r->lineage, sizeof r->lineage, "%s", lineage ? lineage : "");
	r->fitness_origin = json_number_value(json_object_get(ev, "fitness_origin"));
	r->born = json_number_value(json_object_get(ev, "uptime"));
	r->slot = (int)json_integer_value(json_object_get(ev, "slot"));
	if (r->id[0])
		l->residents_count++;
}

static void resident_despawned(struct oyk_site *s, const json_t *ev)
{
	const char *id = json_string_value(json_object_get(ev, "creature_id"));
	struct oyk_live *l = &s->live;
	for (int i = 0; id && i < l->residents_count; i++)
		if (!strcmp(l->residents[i].id, id)) {
			memmove(&l->residents[i], &l->residents[i + 1],
				(l->residents_count - i - 1) * sizeof *l->residents);
			l->residents_count--;
			break;
		}
}

/* What the World says to one embodied agent, never to the public stream
 * (oyk-biosphere prints the type first). */
static int is_private(const char *line, size_t len)
{
	static const char obs[] = "{\"type\":\"step_observation\"";
	static const char embed[] = "{\"type\":\"embed_";
	return (len > sizeof obs - 1 && !memcmp(line, obs, sizeof obs - 1)) ||
	       (len > sizeof embed - 1 && !memcmp(line, embed, sizeof embed - 1));
}

static void world_line(void *ctx, const char *line, size_t len)
{
	struct oyk_site *s = ctx;
	if (is_private(line, len)) {
		if (s->o.agent_line)
			s->o.agent_line(s->o.ctx, line, len);
		return;
	}
	if (!is_event(line, len)) {
		/* a frame: {"t":...,"uptime":U,...} */
		const char *u = len > 8 ? strstr(line, ",\"uptime\":") : NULL;
		pthread_mutex_lock(&s->mu);
		if (u && u - line < 64)
			s->live.biosphere_uptime = strtod(u + 10, NULL);
		s->world_framed = 1;
		s->live.biosphere_active = 1;
		pthread_mutex_unlock(&s->mu);
		publish(s, OYK_STREAM_WORLD, 0, line, len);
		return;
	}
	publish(s, OYK_STREAM_WORLD, 1, line, len);
	json_t *ev = json_loadb(line, len, 0, NULL);
	const char *type = json_string_value(json_object_get(ev, "type"));
	pthread_mutex_lock(&s->mu);
	if (!type) {
	} else if (!strcmp(type, "resident_spawned")) {
		resident_spawned(s, ev);
	} else if (!strcmp(type, "resident_despawned")) {
		resident_despawned(s, ev);
	} else if (!strcmp(type, "biosphere_stats") &&
		   len < sizeof s->live.biosphere_stats) {
		memcpy(s->live.biosphere_stats, line, len);
		s->live.biosphere_stats[len] = '\0';
	}
	pthread_mutex_unlock(&s->mu);
	json_decref(ev);
}

/* ---- the Lab ---- */

static char *const *lab_args(void *ctx)
{
	struct oyk_site *s = ctx;
	pthread_mutex_lock(&s->mu);
	snprintf(s->lab_duration, sizeof s->lab_duration, "%.17g",
		 s->lab_run_duration);
	snprintf(s->lab_density, sizeof s->lab_density, "%.17g",
		 s->lab_run_density);
	pthread_mutex_unlock(&s->mu);
	char **a = s->lab_argv;
	int n = 0;
	a[n++] = s->bin[2];
	a[n++] = "--frames";
	a[n++] = "--realtime";
	a[n++] = "--duration";
	a[n++] = s->lab_duration;
	a[n++] = "--density";
	a[n++] = s->lab_density;
	a[n] = NULL;
	return a;
}

static void lab_state(void *ctx, int running, int status)
{
	struct oyk_site *s = ctx;
	(void)status;
	pthread_mutex_lock(&s->mu);
	s->lab_running = running;
	s->lab_busy = 0;
	s->showing_best = 0;
	pthread_cond_broadcast(&s->cv);
	pthread_mutex_unlock(&s->mu);
}

static void lab_line(void *ctx, const char *line, size_t len)
{
	struct oyk_site *s = ctx;
	if (is_event(line, len)) {
		if (!strncmp(line, "{\"type\":\"eval_complete\"", 23)) {
			pthread_mutex_lock(&s->mu);
			s->lab_busy = 0;
			s->showing_best = 0;
			pthread_cond_broadcast(&s->cv);
			pthread_mutex_unlock(&s->mu);
		}
		return;
	}
	publish(s, OYK_STREAM_LAB, 0, line, len);
}

/* The record, opened read-only the first time it is there; NULL while
 * it is not (or cannot be opened: tried again next time). */
static struct oyk_db *record(struct oyk_db **db, const char *path)
{
	char err[400];
	if (!*db && access(path, F_OK) == 0)
		*db = oyk_db_open(path, OYK_DB_READONLY, err, sizeof err);
	return *db;
}

/* The stored genome and its run's evaluation duration and density; 0 when
 * found. */
static int fetch(struct oyk_db **db, const char *path, const char *id,
		 struct oyk_buf *json, double *duration, double *density)
{
	sqlite3_stmt *st = NULL;
	if (!record(db, path) || sqlite3_prepare_v2(oyk_db_handle(*db),
			       "SELECT g.genome_json, s.eval_duration, "
			       "coalesce(s.density, " OYK_DENSITY_LEGACY_SQL ") "
			       "FROM genomes "
			       "g JOIN run_settings s ON s.run_id = g.run_id "
			       "WHERE g.id = ?", -1, &st, NULL) != SQLITE_OK) {
		sqlite3_finalize(st);
		return -1;
	}
	sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
	int rc = -1;
	if (sqlite3_step(st) == SQLITE_ROW) {
		oyk_buf_reset(json);
		oyk_buf_append(json, (const char *)sqlite3_column_text(st, 0),
			       sqlite3_column_bytes(st, 0));
		oyk_buf_puts(json, "\n");
		*duration = sqlite3_column_double(st, 1);
		*density = sqlite3_column_double(st, 2);
		rc = 0;
	}
	sqlite3_finalize(st);
	return rc;
}

/* The best genome of the record's latest run into id; -1 if none. */
static int record_best(struct oyk_db **db, const char *path, char *id)
{
	sqlite3_stmt *st = NULL;
	if (!record(db, path) || sqlite3_prepare_v2(oyk_db_handle(*db),
			       "SELECT id FROM genomes WHERE run_id = (SELECT "
			       "max(id) FROM runs) ORDER BY fitness DESC LIMIT 1",
			       -1, &st, NULL) != SQLITE_OK) {
		sqlite3_finalize(st);
		return -1;
	}
	int rc = -1;
	if (sqlite3_step(st) == SQLITE_ROW) {
		snprintf(id, OYK_ID_LEN + 1, "%s", sqlite3_column_text(st, 0));
		rc = 0;
	}
	sqlite3_finalize(st);
	return rc;
}

/* Choose what the Lab shows whenever the renderer is free: a new best
 * first, then the best newly evaluated genome of the latest generation;
 * with nothing new (evolution paused), the last one again, and before
 * anything new (a server started on a paused run), the record's best. */
static void *lab_loop(void *arg)
{
	struct oyk_site *s = arg;
	struct oyk_db *db = NULL;
	struct oyk_buf json = OYK_BUF_INIT;
	pthread_mutex_lock(&s->mu);
	while (!s->stopping) {
		const char *pick = s->best[0] ? s->best
				   : s->latest[0] ? s->latest
				   : s->shown[0] ? s->shown : NULL;
		if (s->lab_running && !s->lab_busy && !pick) {
			char id[OYK_ID_LEN + 1];
			pthread_mutex_unlock(&s->mu);
			int found = record_best(&db, s->o.db_path, id) == 0;
			pthread_mutex_lock(&s->mu);
			if (found && !s->best[0] && !s->latest[0] && !s->shown[0])
				snprintf(s->shown, sizeof s->shown, "%s", id);
			if (s->best[0] || s->latest[0] || s->shown[0])
				continue; /* (or news came meanwhile) */
		}
		if (!s->lab_running || s->lab_busy || !pick) {
			pthread_cond_wait(&s->cv, &s->mu);
			continue;
		}
		char id[OYK_ID_LEN + 1];
		int is_best = pick == s->best;
		snprintf(id, sizeof id, "%s", pick);
		if (is_best)
			s->best[0] = '\0';
		else if (pick == s->latest)
			s->latest[0] = '\0';
		s->lab_busy = 1;
		s->showing_best = is_best;
		pthread_mutex_unlock(&s->mu);

		double duration = 0, density = 0;
		int found = fetch(&db, s->o.db_path, id, &json, &duration,
				  &density) == 0;
		pthread_mutex_lock(&s->mu);
		if (!found) {
			s->lab_busy = 0; /* not in the record (yet): skip it */
			if (!strcmp(s->shown, id))
				s->shown[0] = '\0';
			continue;
		}
		if (duration != s->lab_run_duration ||
		    density != s->lab_run_density) {
			/* a run of another duration or physics: the renderer
			 * must match it, or its last fitness_so_far would not
			 * be the recorded fitness */
			s->lab_run_duration = duration;
			s->lab_run_density = density;
			snprintf(is_best ? s->best : s->latest, OYK_ID_LEN + 1,
				 "%s", id);
			oyk_child_restart(s->lab, SIGTERM);
			s->lab_running = 0;
			continue;
		}
		snprintf(s->shown, sizeof s->shown, "%s", id);
		pthread_mutex_unlock(&s->mu);
		if (oyk_child_write(s->lab, json.data, json.len)) {
			pthread_mutex_lock(&s->mu);
			s->lab_busy = 0;
			continue;
		}
		pthread_mutex_lock(&s->mu);
	}
	pthread_mutex_unlock(&s->mu);
	oyk_buf_free(&json);
	oyk_db_close(db);
	return NULL;
}

/* ---- the whole ---- */

static void log_child(void *ctx, const char *msg)
{
	say(ctx, msg);
}

static void find_tool(char *out, size_t outsz, const char *bin_dir,
		      const char *name)
{
	if (bin_dir) {
		snprintf(out, outsz, "%s/%s", bin_dir, name);
		if (access(out, X_OK) == 0)
			return;
	}
	snprintf(out, outsz, "%s", name); /* found through PATH */
}

struct oyk_site *oyk_site_start(const struct oyk_site_opts *o, char *err,
				size_t errsz)
{
	struct oyk_site *s = calloc(1, sizeof *s);
	if (!s) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	s->o = *o;
	s->compact[OYK_STREAM_LAB].enc = oyk_compact_new(0);
	s->compact[OYK_STREAM_WORLD].enc = oyk_compact_new(1);
	if (!s->compact[0].enc || !s->compact[1].enc) {
		oyk_compact_free(s->compact[0].enc);
		oyk_compact_free(s->compact[1].enc);
		free(s);
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	find_tool(s->bin[0], sizeof s->bin[0], o->bin_dir, "oyk-evolve");
	find_tool(s->bin[1], sizeof s->bin[1], o->bin_dir, "oyk-biosphere");
	find_tool(s->bin[2], sizeof s->bin[2], o->bin_dir, "oyk-eval");
	snprintf(s->jobs, sizeof s->jobs, "%d", o->jobs > 0 ? o->jobs : 1);
	snprintf(s->record_hz, sizeof s->record_hz, "%d", o->record_hz);
	snprintf(s->age_out, sizeof s->age_out, "%.17g", o->age_out);
	snprintf(s->stall_window, sizeof s->stall_window, "%.17g",
		 o->stall_window > 0 ? o->stall_window : 0);
	snprintf(s->eval_timeout, sizeof s->eval_timeout, "%.17g",
		 o->eval_timeout > 0 ? o->eval_timeout : 0);
	snprintf(s->residents, sizeof s->residents, "%d",
		 o->residents > 0 ? o->residents : OYK_RESIDENTS_DEFAULT);
	double d = o->duration > 0 ? o->duration : OYK_EVAL_DURATION;
	snprintf(s->duration, sizeof s->duration, "%.17g", d);
	s->lab_run_duration = d;
	double rho = o->density > 0 ? o->density : OYK_DENSITY;
	snprintf(s->density, sizeof s->density, "%.17g", rho);
	s->lab_run_density = rho;
	snprintf(s->paused_file, sizeof s->paused_file, "%s.paused", o->db_path);
	s->live.paused = access(s->paused_file, F_OK) == 0;
	pthread_mutex_init(&s->mu, NULL);
	pthread_cond_init(&s->cv, NULL);

	struct oyk_child_opts evolve = {
		.name = "evolve", .args = evolve_args, .line = evolve_line,
		.state = evolve_state, .log = log_child,
		.may_start = evolve_may_start, .ctx = s,
	};
	struct oyk_child_opts world = {
		.name = "biosphere", .args = world_args, .want_stdin = 1,
		.line = world_line, .state = world_state, .log = log_child,
		.ctx = s,
	};
	struct oyk_child_opts lab = {
		.name = "lab", .args = lab_args, .want_stdin = 1,
		.line = lab_line, .state = lab_state, .log = log_child,
		.ctx = s,
	};
	if (!(s->lab = oyk_child_start(&lab, err, errsz)) ||
	    pthread_create(&s->lab_thread, NULL, lab_loop, s) ||
	    !(s->lab_thread_started = 1) ||
	    !(s->evolve = oyk_child_start(&evolve, err, errsz)) ||
	    !(s->world = oyk_child_start(&world, err, errsz))) {
		if (!err[0])
			oyk_errf(err, errsz, "cannot start a thread");
		s->stopping = 1;
		oyk_site_stop(s);
		return NULL;
	}
	return s;
}

int oyk_site_world_write(struct oyk_site *s, const char *line, size_t len)
{
	return oyk_child_write(s->world, line, len);
}

void oyk_site_live(struct oyk_site *s, struct oyk_live *out)
{
	pthread_mutex_lock(&s->mu);
	*out = s->live;
	pthread_mutex_unlock(&s->mu);
	out->world_queued = s->world ? oyk_child_queued(s->world,
							&out->world_refused) : 0;
}

int oyk_site_pause(struct oyk_site *s, int paused)
{
	if (paused) {
		/* recorded first, so that a server restarted meanwhile stays
		 * paused */
		FILE *f = fopen(s->paused_file, "w");
		if (!f || fputs("paused\n", f) == EOF || fclose(f)) {
			char msg[700];
			snprintf(msg, sizeof msg, "cannot write '%s': %s",
				 s->paused_file, strerror(errno));
			say(s, msg);
			return -1;
		}
	} else if (unlink(s->paused_file) && errno != ENOENT) {
		char msg[700];
		snprintf(msg, sizeof msg, "cannot remove '%s': %s",
			 s->paused_file, strerror(errno));
		say(s, msg);
		return -1;
	}
	pthread_mutex_lock(&s->mu);
	s->live.paused = paused;
	pthread_mutex_unlock(&s->mu);
	if (paused)
		oyk_child_signal(s->evolve, SIGINT); /* stops once the
							generation in flight
							is committed */
	else
		oyk_child_wake(s->evolve);
	return 0;
}

void oyk_site_stop(struct oyk_site *s)
{
	if (!s)
		return;
	pthread_mutex_lock(&s->mu);
	s->stopping = 1;
	pthread_cond_broadcast(&s->cv);
	pthread_mutex_unlock(&s->mu);
	/* the World and the Lab end at once; evolution gets one SIGINT,
	 * which lets it commit the generation in flight (after the grace
	 * it is killed, and loses only that generation) */
	oyk_child_stop(s->world, SIGTERM, 3.0);
	if (s->lab_thread_started)
		pthread_join(s->lab_thread, NULL);
	oyk_child_stop(s->lab, SIGTERM, 3.0);
	oyk_child_stop(s->evolve, SIGINT, 30.0);
	pthread_cond_destroy(&s->cv);
	pthread_mutex_destroy(&s->mu);
	for (int i = 0; i < 2; i++) {
		oyk_compact_free(s->compact[i].enc);
		oyk_buf_free(&s->compact[i].roster);
		oyk_buf_free(&s->compact[i].frame);
	}
	free(s);
}
