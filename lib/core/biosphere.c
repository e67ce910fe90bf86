/* biosphere — the World (oyk(7) THE WORLD): residents in one MuJoCo model, each brain
 * on its own sensor and actuator slice, despawned by the rules and
 * replaced, the model rebuilt so that nobody else jumps. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "core/coreint.h"

/* Clock values are sums of 2 ms steps: 1.5 s may come out a hair short,
 * and must still count as 1.5 s. */
#define CLOCK_SLACK 1e-9

/* One spawn or despawn, kept for the hour-window stats. */
struct happening {
	double at;
	int what; /* -1 spawn, else an enum oyk_despawn */
	double age; /* at despawn */
};

struct oyk_biosphere {
	struct oyk_biosphere_opts o;
	struct oyk_resident r[OYK_RESIDENTS_MAX];
	int n;
	int target;
	double age_out;
	mjModel *m;
	mjData *d;
	long steps;          /* physics steps since the World began */
	double retry_at;     /* no refill before this clock value */
	struct oyk_buf xml;
	struct oyk_buf ev;   /* the event being written */
	struct happening *log; /* the last hour's, oldest first */
	size_t log_n, log_cap;
	/* the state at the last good checkpoint, to restore when MuJoCo
	 * finds the simulation unstable */
	double *snap;
	long snap_steps;
	/* each resident's life number, beside r[] (the roster's order) */
	long life[OYK_RESIDENTS_MAX];
	long lives;
	oyk_biosphere_watcher watch;
	void *watch_ctx;
	double bounds;       /* ±14 m, ±15 m in a sandbox */
	double stall_distance, stall_window; /* window 0: no stalled rule */
};

static const char *const despawn_names[] = { "wandered", "fell",
					     "aged_out", "rebuild_failed",
					     "released", "stalled" };
/* the World's own reasons, in biosphere_stats (released agents are
 * not the World's doing) */
static const int world_reasons[] = { OYK_DESPAWN_WANDERED, OYK_DESPAWN_FELL,
				     OYK_DESPAWN_AGED_OUT,
				     OYK_DESPAWN_REBUILD_FAILED,
				     OYK_DESPAWN_STALLED };
#define N_WORLD_REASONS 5

const char *oyk_despawn_name(enum oyk_despawn why)
{
	return despawn_names[why];
}

static void warn(struct oyk_biosphere *b, const char *msg)
{
	if (b->o.warn)
		b->o.warn(b->o.ctx, msg);
}

static void tell(struct oyk_biosphere *b, enum oyk_watch what, int i,
		 enum oyk_despawn why)
{
	if (b->watch)
		b->watch(b->watch_ctx, b, what, i, why);
}

static int emit(struct oyk_biosphere *b)
{
	return b->o.event ? b->o.event(b->o.ctx, b->ev.data) : 0;
}

static void remember(struct oyk_biosphere *b, double at, int what, double age)
{
	if (b->log_n == b->log_cap) {
		/* drop what is older than an hour before growing */
		size_t old = 0;
		while (old < b->log_n && b->log[old].at < at - 3600.0)
			old++;
		if (old) {
			memmove(b->log, b->log + old,
				(b->log_n - old) * sizeof *b->log);
			b->log_n -= old;
		}
		if (b->log_n == b->log_cap) {
			size_t cap = b->log_cap ? 2 * b->log_cap : 64;
			struct happening *l = realloc(b->log, cap * sizeof *l);
			if (!l)
				return; /* stats lose one entry; the World goes on */
			b->log = l;
			b->log_cap = cap;
		}
	}
	b->log[b->log_n++] = (struct happening){ at, what, age };
}

long oyk_biosphere_steps(const struct oyk_biosphere *b)
{
	return b->steps;
}

long oyk_biosphere_life(const struct oyk_biosphere *b, int i)
{
	return i >= 0 && i < b->n ? b->life[i] : 0;
}

void oyk_biosphere_watch(struct oyk_biosphere *b, oyk_biosphere_watcher fn,
			 void *ctx)
{
	b->watch = fn;
	b->watch_ctx = ctx;
}

double oyk_biosphere_time(const struct oyk_biosphere *b)
{
	return round(b->steps * 0.002 * 1e6) / 1e6;
}

/* Clocks to the microsecond: the wall clock's nanoseconds are noise. */
static void clock_real(struct oyk_buf *b, double x)
{
	oyk_buf_real(b, round(x * 1e6) / 1e6);
}

/* A resident's creature id: its genome's id, or for an embodied one
 * (which may share its genome with a drawn resident) its own. */
static const char *creature_id(const struct oyk_resident *r)
{
	return r->cid[0] ? r->cid : r->who.g.id;
}

static void event_head(struct oyk_biosphere *b, const char *type,
		       const struct oyk_resident *r, int slot, double now)
{
	oyk_buf_reset(&b->ev);
	oyk_json_printf(&b->ev, "{\"type\":%j,\"creature_id\":%j,"
			        "\"lineage\":", type, creature_id(r));
	oyk_json_print_string(&b->ev, r->who.lineage, strlen(r->who.lineage));
	oyk_buf_printf(&b->ev, ",\"slot\":%d,\"t\":", slot);
	oyk_buf_real(&b->ev, oyk_biosphere_time(b));
	oyk_buf_puts(&b->ev, ",\"uptime\":");
	clock_real(&b->ev, now);
}

static int observe(struct oyk_biosphere *b, int i);

static int spawned(struct oyk_biosphere *b, int i, double now)
{
	const struct oyk_resident *r = &b->r[i];
	event_head(b, "resident_spawned", r, i, now);
	oyk_buf_puts(&b->ev, ",\"fitness_origin\":");
	oyk_buf_real(&b->ev, r->who.fitness_origin);
	oyk_json_printf(&b->ev, ",\"source\":%j,\"pose\":{\"x\":",
		        oyk_draw_kind_name(r->who.kind));
	oyk_buf_real(&b->ev, r->pose.x);
	oyk_buf_puts(&b->ev, ",\"y\":");
	oyk_buf_real(&b->ev, r->pose.y);
	oyk_buf_puts(&b->ev, ",\"yaw\":");
	oyk_buf_real(&b->ev, r->pose.yaw);
	oyk_buf_puts(&b->ev, "}");
	if (r->embodied) {
		oyk_buf_puts(&b->ev, ",\"name\":");
		oyk_json_print_string(&b->ev, r->name, strlen(r->name));
		oyk_buf_puts(&b->ev, ",\"embodied\":true");
	}
	oyk_buf_puts(&b->ev, "}");
	remember(b, now, -1, 0.0);
	if (emit(b))
		return -1;
	if (!r->embodied)
		return 0;
	/* for the agent only (oyk-serve keeps it off the public stream) */
	oyk_buf_reset(&b->ev);
	oyk_json_printf(&b->ev, "{\"type\":\"embed_granted\",\"slot\":%j,"
		        "\"creature_id\":%j,\"name\":", r->slot, creature_id(r));
	oyk_json_print_string(&b->ev, r->name, strlen(r->name));
	oyk_buf_puts(&b->ev, ",\"lineage\":");
	oyk_json_print_string(&b->ev, r->who.lineage, strlen(r->who.lineage));
	oyk_buf_printf(&b->ev, ",\"resident\":%d}", i);
	if (emit(b))
		return -1;
	return observe(b, i); /* observation 0: the state it starts in */
}

static int despawned(struct oyk_biosphere *b, int i, enum oyk_despawn why,
		     double now)
{
	const struct oyk_resident *r = &b->r[i];
	double age = r->in_model ? now - r->born : 0.0;
	tell(b, OYK_WATCH_LEAVING, i, why);
	event_head(b, "resident_despawned", r, i, now);
	oyk_json_printf(&b->ev, ",\"reason\":%j,\"age_seconds\":",
		        despawn_names[why]);
	clock_real(&b->ev, age);
	oyk_buf_puts(&b->ev, "}");
	remember(b, now, why, age);
	if (emit(b))
		return -1;
	if (!r->embodied)
		return 0;
	double dist = 0.0, life = (b->steps - r->born_step) * 0.002;
	if (r->in_model && b->d) {
		const double *q = b->d->qpos + r->qpos;
		dist = hypot(q[0] - r->spawn_xy[0], q[1] - r->spawn_xy[1]);
	}
	oyk_buf_reset(&b->ev);
	oyk_json_printf(&b->ev, "{\"type\":\"embed_terminated\",\"slot\":%j,"
		        "\"creature_id\":%j,\"reason\":%j,\"lifespan_s\":",
		        r->slot, creature_id(r), despawn_names[why]);
	clock_real(&b->ev, r->in_model ? life : 0.0);
	oyk_buf_puts(&b->ev, ",\"distance\":");
	clock_real(&b->ev, dist);
	oyk_buf_printf(&b->ev, ",\"steps\":%ld}", r->obs_k);
	return emit(b);
}

struct oyk_biosphere *oyk_biosphere_new(const struct oyk_biosphere_opts *o,
					char *err, size_t errsz)
{
	if (o->residents < 0 || o->residents > OYK_RESIDENTS_MAX) {
		oyk_errf(err, errsz, "residents must be in [0, %d]",
			 OYK_RESIDENTS_MAX);
		return NULL;
	}
	if (!o->rng) {
		oyk_errf(err, errsz, "a biosphere needs a generator");
		return NULL;
	}
	struct oyk_biosphere *b = calloc(1, sizeof *b);
	if (!b) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	b->o = *o;
	b->target = o->sandbox ? 0 : o->residents ? o->residents
						  : OYK_RESIDENTS_DEFAULT;
	b->bounds = o->sandbox ? 15.0 : OYK_DESPAWN_OUT_OF_BOUNDS;
	b->age_out = o->age_out > 0 ? o->age_out : OYK_AGE_OUT_SECS;
	b->stall_distance = o->stall_distance > 0 ? o->stall_distance
						   : OYK_STALL_DISTANCE;
	b->stall_window = o->stall_window < 0 ? 0
			  : o->stall_window > 0 ? o->stall_window
						: OYK_STALL_SECS;
	return b;
}

void oyk_biosphere_free(struct oyk_biosphere *b)
{
	if (!b)
		return;
	mj_deleteData(b->d);
	mj_deleteModel(b->m);
	oyk_buf_free(&b->xml);
	oyk_buf_free(&b->ev);
	free(b->log);
	free(b->snap);
	free(b);
}

int oyk_biosphere_count(const struct oyk_biosphere *b)
{
	return b->n;
}

const struct oyk_resident *oyk_biosphere_resident(const struct oyk_biosphere *b,
						  int i)
{
	return i >= 0 && i < b->n ? &b->r[i] : NULL;
}

const struct mjModel_ *oyk_biosphere_model(const struct oyk_biosphere *b)
{
	return b->m;
}

const struct mjData_ *oyk_biosphere_data(const struct oyk_biosphere *b)
{
	return b->d;
}

/* ---- building the model ---- */

static int name_id(const mjModel *m, int type, int i, const char *what)
{
	char name[32];
	snprintf(name, sizeof name, "c%d_%s", i, what);
	return mj_name2id(m, type, name);
}

/* Where resident i lives in model m; -1 when m is not the model of this
 * roster (a compile hook, or MuJoCo, that gave something else). */
static int locate(struct oyk_resident *r, const mjModel *m, int i)
{
	int nj = oyk_genome_joints(&r->who.g);
	int body = name_id(m, mjOBJ_BODY, i, "seg_0");
	int root = name_id(m, mjOBJ_JOINT, i, "root");
	int motor = name_id(m, mjOBJ_ACTUATOR, i, "motor_1");
	int sensor = name_id(m, mjOBJ_SENSOR, i, "jointpos_1");
	if (body < 0 || root < 0 || motor < 0 || sensor < 0 ||
	    m->body_jntnum[body] != 1 || m->jnt_type[root] != mjJNT_FREE ||
	    body + r->who.g.n_segments > m->nbody ||
	    motor + nj > m->nu || m->sensor_adr[sensor] + nj + 3 >
	    m->nsensordata)
		return -1;
	r->body = body;
	r->qpos = m->jnt_qposadr[root];
	r->dof = m->jnt_dofadr[root];
	r->act = motor;
	r->sensor = m->sensor_adr[sensor];
	return 0;
}

/* Carry resident r's state from (m0, d0) into (m, d) at its new place
 * new: positions, orientation, velocities, joint angles, controls and
 * the solver's warm start, bit for bit. */
static void carry(const struct oyk_resident *old, const struct oyk_resident *new,
		  const mjData *d0, mjData *d)
{
	int nj = oyk_genome_joints(&old->who.g);
	memcpy(d->qpos + new->qpos, d0->qpos + old->qpos,
	       (7 + nj) * sizeof(mjtNum));
	memcpy(d->qvel + new->dof, d0->qvel + old->dof, (6 + nj) * sizeof(mjtNum));
	memcpy(d->qacc_warmstart + new->dof, d0->qacc_warmstart + old->dof,
	       (6 + nj) * sizeof(mjtNum));
	memcpy(d->ctrl + new->act, d0->ctrl + old->act, nj * sizeof(mjtNum));
}

struct build {
	struct oyk_biosphere *b;
	struct oyk_resident *next; /* the roster with its new addresses */
	mjModel *m;
	mjData *d;
};

static int settle(void *ctx)
{
	struct build *k = ctx;
	struct oyk_biosphere *b = k->b;
	mj_resetData(k->m, k->d);
	for (int i = 0; i < b->n; i++)
		if (b->r[i].in_model)
			carry(&b->r[i], &k->next[i], b->d, k->d);
	k->d->time = b->steps * k->m->opt.timestep;
	mj_forward(k->m, k->d);
	/* mj_forward normalises free joints' quaternions in qpos, in place,
	 * and normalising twice is not always the identity: put back the
	 * positions exactly as they were, so that a survivor's next step is
	 * the one it would have taken without the rebuild */
	for (int i = 0; i < b->n; i++)
		if (b->r[i].in_model)
			memcpy(k->d->qpos + k->next[i].qpos, b->d->qpos + b->r[i].qpos,
			       (7 + oyk_genome_joints(&b->r[i].who.g)) *
				       sizeof(mjtNum));
	return 0;
}

static mjModel *compile(struct oyk_biosphere *b, char *err, size_t errsz)
{
	if (b->o.compile)
		return b->o.compile(b->o.compile_ctx, b->xml.data, b->xml.len,
				    err, errsz);
	return oyk_sim_compile(b->xml.data, b->xml.len, err, errsz);
}

/* Make the model of the current roster; 0, or -1 with the old model (and
 * every resident) left as they were. */
static int try_build(struct oyk_biosphere *b, char *err, size_t errsz)
{
	struct oyk_genome g[OYK_RESIDENTS_MAX];
	struct oyk_pose p[OYK_RESIDENTS_MAX];
	double rho[OYK_RESIDENTS_MAX];
	for (int i = 0; i < b->n; i++) {
		g[i] = b->r[i].who.g;
		p[i] = b->r[i].pose;
		rho[i] = b->r[i].who.density; /* each its own run's physics */
	}
	oyk_buf_reset(&b->xml);
	oyk_mjcf_world(&b->xml, g, p, rho, b->n);
	struct build k = { b, NULL, NULL, NULL };
	struct oyk_resident next[OYK_RESIDENTS_MAX];
	k.next = next;
	if (!(k.m = compile(b, err, errsz)))
		return -1;
	memcpy(next, b->r, b->n * sizeof *next);
	for (int i = 0; i < b->n; i++)
		if (locate(&next[i], k.m, i)) {
			oyk_errf(err, errsz, "the model does not hold resident "
				 "%d as built", i);
			mj_deleteModel(k.m);
			return -1;
		}
	if (!(k.d = mj_makeData(k.m))) {
		oyk_errf(err, errsz, "mujoco cannot allocate the world's data");
		mj_deleteModel(k.m);
		return -1;
	}
	double *snap = malloc((k.m->nq + k.m->nv) * sizeof *snap);
	if (!snap || oyk_sim_guard(settle, &k, err, errsz)) {
		if (!snap)
			oyk_errf(err, errsz, "out of memory");
		free(snap);
		mj_deleteData(k.d);
		mj_deleteModel(k.m);
		return -1;
	}
	free(b->snap);
	b->snap = snap;
	mj_deleteData(b->d);
	mj_deleteModel(b->m);
	b->m = k.m;
	b->d = k.d;
	for (int i = 0; i < b->n; i++) {
		next[i].in_model = 1;
		b->r[i] = next[i];
	}
	memcpy(b->snap, b->d->qpos, b->m->nq * sizeof *snap);
	memcpy(b->snap + b->m->nq, b->d->qvel, b->m->nv * sizeof *snap);
	b->snap_steps = b->steps;
	tell(b, OYK_WATCH_REBUILT, -1, 0);
	return 0;
}

static void drop(struct oyk_biosphere *b, int i)
{
	memmove(&b->r[i], &b->r[i + 1], (b->n - i - 1) * sizeof *b->r);
	memmove(&b->life[i], &b->life[i + 1], (b->n - i - 1) * sizeof *b->life);
	b->n--;
}

/* Rebuild for the current roster. When MuJoCo will not have it, the
 * newest newcomer is dropped (then, should survivors alone fail, the
 * last survivor) with reason rebuild_failed, and it is tried again. */
static int rebuild(struct oyk_biosphere *b, double now, char *err,
		   size_t errsz)
{
	char why[400];
	int had_new = 0;
	for (int i = 0; i < b->n; i++)
		had_new |= !b->r[i].in_model;
	for (;;) {
		if (try_build(b, why, sizeof why) == 0)
			break;
		if (b->n == 0)
			return oyk_errf(err, errsz, "cannot build the world: %s",
					why);
		int victim = b->n - 1;
		for (int i = b->n - 1; i >= 0; i--)
			if (!b->r[i].in_model) {
				victim = i;
				break;
			}
		char msg[600];
		snprintf(msg, sizeof msg, "rebuild without %s: %s",
			 b->r[victim].who.g.id, why);
		warn(b, msg);
		if (despawned(b, victim, OYK_DESPAWN_REBUILD_FAILED, now))
			return oyk_errf(err, errsz, "event not written");
		drop(b, victim);
		b->retry_at = now + 1.0; /* a vacancy waits a second */
	}
	if (!had_new)
		return 0;
	for (int i = 0; i < b->n; i++)
		if (b->r[i].is_new) {
			b->r[i].is_new = 0;
			if (spawned(b, i, now))
				return oyk_errf(err, errsz, "event not written");
		}
	return 0;
}

/* ---- the roster ---- */

/* The residents drawn from the source (the World keeps target of them);
 * embodied ones come on top. */
static int drawn(const struct oyk_biosphere *b)
{
	int n = 0;
	for (int i = 0; i < b->n; i++)
		n += !b->r[i].embodied;
	return n;
}

/* What r's frames print the same every time, printed once. */
static void frame_cache(struct oyk_resident *r)
{
	oyk_frame_sizes(&r->sizes, &r->who.g);
	struct oyk_buf h = OYK_BUF_INIT;
	oyk_buf_puts(&h, "\"creature_id\":");
	oyk_json_print_string(&h, creature_id(r), strlen(creature_id(r)));
	oyk_buf_puts(&h, ",\"lineage\":");
	oyk_json_print_string(&h, r->who.lineage, strnlen(r->who.lineage,
			      sizeof r->who.lineage));
	oyk_buf_puts(&h, ",\"fitness_origin\":");
	oyk_buf_real(&h, r->who.fitness_origin);
	/* always fits: a 32-digit id or cid, 39 escaped bytes, a real */
	snprintf(r->head, sizeof r->head, "%s", h.data);
	oyk_buf_free(&h);
}

static void join(struct oyk_biosphere *b, int i, const struct oyk_draw *who,
		 const struct oyk_pose *pose, double now)
{
	struct oyk_resident *r = &b->r[i];
	memset(r, 0, sizeof *r);
	r->who = *who;
	if (pose)
		r->pose = *pose;
	else
		oyk_pose_random(&r->pose, b->o.rng);
	r->born = now;
	r->born_step = b->steps;
	r->spawn_xy[0] = r->pose.x;
	r->spawn_xy[1] = r->pose.y;
	r->low_since = -1.0;
	r->still_since = -1.0; /* from its first step */
	r->is_new = 1;
	b->life[i] = ++b->lives;
	frame_cache(r);
}

int oyk_biosphere_place(struct oyk_biosphere *b, const struct oyk_draw *who,
			const struct oyk_pose *pose, double now, char *err,
			size_t errsz)
{
	if (drawn(b) >= b->target || b->n >= OYK_RESIDENTS_MAX)
		return oyk_errf(err, errsz, "the world is full (%d residents)",
				b->target);
	join(b, b->n++, who, pose, now);
	return rebuild(b, now, err, errsz);
}

static int draw(struct oyk_biosphere *b, struct oyk_draw *out, char *err,
		size_t errsz)
{
	const char *labels[OYK_RESIDENTS_MAX];
	for (int i = 0; i < b->n; i++)
		labels[i] = b->r[i].who.lineage;
	char note[400];
	enum oyk_draw_kind kind = oyk_draw_pick(b->o.rng);
	int redraws = b->o.keep ? b->o.redraws : 0;
	for (int k = 0;; k++) {
		note[0] = '\0';
		if (b->o.draw ? b->o.draw(b->o.draw_ctx, kind, b->o.rng,
					  b->o.id_rng, labels, b->n, out, note,
					  sizeof note)
			      : oyk_draw_fresh(out, b->o.rng, b->o.id_rng, note,
					       sizeof note))
			return oyk_errf(err, errsz, "%s", note);
		if (note[0])
			warn(b, note);
		/* a statue is drawn again by the same rule, a few times */
		if (k == redraws || b->o.keep(b->o.draw_ctx, out))
			return 0;
	}
}

int oyk_biosphere_fill(struct oyk_biosphere *b, double now, char *err,
		       size_t errsz)
{
	if (drawn(b) >= b->target && b->m)
		return 0;
	while (drawn(b) < b->target && b->n < OYK_RESIDENTS_MAX) {
		struct oyk_draw who;
		if (draw(b, &who, err, errsz)) {
			/* no newcomer may stay outside the model */
			while (b->n > 0 && !b->r[b->n - 1].in_model)
				b->n--;
			return -1;
		}
		join(b, b->n++, &who, NULL, now);
	}
	return rebuild(b, now, err, errsz);
}

int oyk_biosphere_despawn(struct oyk_biosphere *b, int i,
			  enum oyk_despawn why, double now, char *err,
			  size_t errsz)
{
	if (i < 0 || i >= b->n)
		return oyk_errf(err, errsz, "no resident %d", i);
	if (despawned(b, i, why, now))
		return oyk_errf(err, errsz, "event not written");
	if (b->r[i].embodied) {
		/* an agent's body is not replaced: the others move up */
		drop(b, i);
		return rebuild(b, now, err, errsz);
	}
	/* the newcomer takes the slot: nobody else changes place */
	struct oyk_draw who;
	if (draw(b, &who, err, errsz))
		return -1;
	join(b, i, &who, NULL, now);
	return rebuild(b, now, err, errsz);
}

/* ---- embodied agents ---- */

int oyk_biosphere_embody(struct oyk_biosphere *b, const struct oyk_embodiment *e,
			 double now, char *err, size_t errsz)
{
	if (b->n >= OYK_RESIDENTS_MAX)
		return oyk_errk(err, errsz, OYK_E_INPUT, "the World is full (%d "
				"residents)", OYK_RESIDENTS_MAX);
	/* a slot is a name of letters, digits, '-' and '_': it reaches JSON
	 * (the agent's lines, the creature id) as it is */
	size_t n = strlen(e->slot);
	if (n == 0 || n >= sizeof b->r[0].slot ||
	    strspn(e->slot, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
		   "0123456789-_") != n)
		return oyk_errk(err, errsz, OYK_E_INPUT, "slot: 1 to %zu letters, "
				"digits, '-' or '_'", sizeof b->r[0].slot - 1);
	if (oyk_biosphere_slot(b, e->slot) >= 0)
		return oyk_errk(err, errsz, OYK_E_INPUT, "slot '%s' is taken",
				e->slot);
	struct oyk_draw who;
	memset(&who, 0, sizeof who);
	who.g = *e->g;
	snprintf(who.lineage, sizeof who.lineage, "%s", e->lineage ? e->lineage : "");
	who.fitness_origin = e->g->has_fitness ? e->g->fitness : 0.0;
	who.kind = OYK_DRAW_AGENT;
	who.density = e->density;
	int i = b->n++;
	join(b, i, &who, e->pose, now);
	struct oyk_resident *r = &b->r[i];
	r->embodied = 1;
	snprintf(r->slot, sizeof r->slot, "%s", e->slot);
	snprintf(r->cid, sizeof r->cid, "agent-%s-%.8s", e->slot, e->g->id);
	snprintf(r->name, sizeof r->name, "%s", e->name ? e->name : "");
	frame_cache(r);
	r->obs_hz = e->hz > 0 ? e->hz : OYK_AGENT_HZ;
	if (rebuild(b, now, err, errsz))
		return -1;
	int at = oyk_biosphere_slot(b, e->slot);
	if (at < 0) {
		/* MuJoCo would not have it: rebuild dropped it, and its
		 * embed_terminated (rebuild_failed) went out */
		return oyk_errk(err, errsz, OYK_E_MUJOCO, "mujoco would not build "
				"the World with it");
	}
	return at;
}

int oyk_biosphere_slot(const struct oyk_biosphere *b, const char *slot)
{
	for (int i = 0; i < b->n; i++)
		if (b->r[i].embodied && !strcmp(b->r[i].slot, slot))
			return i;
	return -1;
}

void oyk_biosphere_act(struct oyk_biosphere *b, int i, const double *ctrl)
{
	if (i < 0 || i >= b->n || !b->r[i].embodied)
		return;
	int nj = oyk_genome_joints(&b->r[i].who.g);
	for (int k = 0; k < nj; k++) {
		double x = ctrl[k];
		b->r[i].ctrl[k] = !(x >= -1.0) ? (x > 1.0 ? 1.0 : -1.0)
			: x > 1.0 ? 1.0 : x; /* NaN: -1, but the server
						refuses NaN before */
	}
}

static void f32s(struct oyk_buf *out, const double *v, int n)
{
	oyk_buf_puts(out, "[");
	for (int k = 0; k < n; k++) {
		if (k)
			oyk_buf_puts(out, ",");
		oyk_buf_f32(out, v[k]);
	}
	oyk_buf_puts(out, "]");
}

struct near {
	int j;
	double d, rel[3];
};

static int by_distance(const void *a, const void *b)
{
	double x = ((const struct near *)a)->d, y = ((const struct near *)b)->d;
	return (x > y) - (x < y);
}

/* Embodied resident i's observation, when one falls on this step: the
 * k-th after ceil(k·500/hz) steps of its life. */
static int observe(struct oyk_biosphere *b, int i)
{
	struct oyk_resident *r = &b->r[i];
	long since = b->steps - r->born_step;
	long at = (r->obs_k * 500 + r->obs_hz - 1) / r->obs_hz;
	if (since < at)
		return 0;
	int nj = oyk_genome_joints(&r->who.g);
	const double *sd = b->d->sensordata + r->sensor;
	const double *q = b->d->qpos + r->qpos;
	oyk_buf_reset(&b->ev);
	oyk_json_printf(&b->ev, "{\"type\":\"step_observation\",\"slot\":%j,"
		        "\"step\":%ld,\"t\":", r->slot, r->obs_k);
	oyk_buf_real(&b->ev, round(since * 0.002 * 1e6) / 1e6);
	oyk_buf_puts(&b->ev, ",\"joint_angles\":");
	f32s(&b->ev, sd, nj);
	oyk_buf_puts(&b->ev, ",\"root_velocity\":");
	f32s(&b->ev, sd + nj, 3);
	oyk_buf_puts(&b->ev, ",\"root_pose\":");
	f32s(&b->ev, q, 7);
	oyk_buf_puts(&b->ev, ",\"neighbors\":[");
	struct near nb[OYK_RESIDENTS_MAX];
	int n = 0;
	for (int j = 0; j < b->n && !b->o.sandbox; j++) {
		if (j == i || !b->r[j].in_model)
			continue;
		const double *p = b->d->qpos + b->r[j].qpos;
		double rel[3] = { p[0] - q[0], p[1] - q[1], p[2] - q[2] };
		double d = sqrt(rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2]);
		if (d <= OYK_AGENT_NEIGHBOR_RADIUS) {
			nb[n].j = j;
			nb[n].d = d;
			memcpy(nb[n].rel, rel, sizeof rel);
			n++;
		}
	}
	qsort(nb, (size_t)n, sizeof *nb, by_distance);
	for (int k = 0; k < n; k++) {
		const struct oyk_resident *o = &b->r[nb[k].j];
		oyk_json_printf(&b->ev, "%s{\"creature_id\":%j,\"lineage\":",
			        k ? "," : "", creature_id(o));
		oyk_json_print_string(&b->ev, o->who.lineage, strlen(o->who.lineage));
		oyk_buf_puts(&b->ev, ",\"relative_position\":");
		f32s(&b->ev, nb[k].rel, 3);
		oyk_buf_puts(&b->ev, "}");
	}
	oyk_buf_puts(&b->ev, "]}");
	r->obs_k++;
	return emit(b);
}

/* ---- stepping ---- */

static int step_fn(void *ctx)
{
	struct oyk_biosphere *b = ctx;
	for (int i = 0; i < b->n; i++) {
		const struct oyk_resident *r = &b->r[i];
		if (r->embodied)
			memcpy(b->d->ctrl + r->act, r->ctrl,
			       oyk_genome_joints(&r->who.g) * sizeof *r->ctrl);
		else
			oyk_brain_act(&r->who.g, b->d->sensordata + r->sensor,
				      b->d->ctrl + r->act);
	}
	mj_step(b->m, b->d);
	return 0;
}

/* Whose is entry k of qpos (by_dof 0) or of qvel/qacc (1); -1 if none. */
static int owner(const struct oyk_biosphere *b, int k, int by_dof)
{
	for (int i = 0; i < b->n; i++) {
		const struct oyk_resident *r = &b->r[i];
		int nj = oyk_genome_joints(&r->who.g);
		int first = by_dof ? r->dof : r->qpos;
		if (k >= first && k < first + (by_dof ? 6 : 7) + nj)
			return i;
	}
	return -1;
}

/* MuJoCo found the state bad and reset it: go back to the last good
 * state, and take out the resident whose number went bad (MuJoCo says
 * which entry), or else the one moving fastest there, as a rebuild
 * without it. */
static int recover(struct oyk_biosphere *b, const char *what, double now,
		   char *err, size_t errsz)
{
	const mjModel *m = b->m;
	const mjData *d = b->d;
	int worst = -1;
	if (d->warning[mjWARN_BADQPOS].number)
		worst = owner(b, d->warning[mjWARN_BADQPOS].lastinfo, 0);
	if (worst < 0 && d->warning[mjWARN_BADQVEL].number)
		worst = owner(b, d->warning[mjWARN_BADQVEL].lastinfo, 1);
	if (worst < 0 && d->warning[mjWARN_BADQACC].number)
		worst = owner(b, d->warning[mjWARN_BADQACC].lastinfo, 1);
	double back = (b->steps - b->snap_steps) * m->opt.timestep;
	memcpy(b->d->qpos, b->snap, m->nq * sizeof *b->snap);
	memcpy(b->d->qvel, b->snap + m->nq, m->nv * sizeof *b->snap);
	b->steps = b->snap_steps;
	double fastest = -1.0;
	for (int i = 0; worst < 0 && i < b->n; i++) {
		int nv = 6 + oyk_genome_joints(&b->r[i].who.g);
		for (int k = 0; k < nv; k++) {
			double v = fabs(b->d->qvel[b->r[i].dof + k]);
			if (!(v <= fastest)) { /* NaN counts as fastest */
				fastest = isnan(v) ? INFINITY : v;
				worst = i;
			}
		}
	}
	if (worst < 0)
		worst = 0;
	char msg[300];
	snprintf(msg, sizeof msg, "simulation unstable (%s): the world goes "
		 "back %.3f s and on without %s", what, back,
		 b->r[worst].who.g.id);
	warn(b, msg);
	if (despawned(b, worst, OYK_DESPAWN_REBUILD_FAILED, now))
		return oyk_errf(err, errsz, "event not written");
	drop(b, worst);
	b->retry_at = now + 1.0;
	return rebuild(b, now, err, errsz);
}

int oyk_biosphere_step(struct oyk_biosphere *b, double now, char *err,
		       size_t errsz)
{
	if (drawn(b) < b->target && now >= b->retry_at &&
	    oyk_biosphere_fill(b, now, err, errsz))
		return -1;
	if (b->n == 0 && b->target == 0) {
		/* an empty sandbox: time goes on, nothing to simulate */
		b->steps++;
		return 0;
	}
	if (!b->m && oyk_biosphere_fill(b, now, err, errsz))
		return -1;
	char gerr[300];
	if (oyk_sim_guard(step_fn, b, gerr, sizeof gerr))
		return oyk_errf(err, errsz, "mujoco failed: %s", gerr);
	b->steps++;
	const char *bad = oyk_sim_unstable(b->d);
	if (bad)
		return recover(b, bad, now, err, errsz);
	/* a checkpoint every tenth of a second of sim time */
	if (b->steps - b->snap_steps >= 50) {
		memcpy(b->snap, b->d->qpos, b->m->nq * sizeof *b->snap);
		memcpy(b->snap + b->m->nq, b->d->qvel, b->m->nv * sizeof *b->snap);
		b->snap_steps = b->steps;
	}
	for (int i = 0; i < b->n;) {
		struct oyk_resident *r = &b->r[i];
		const double *q = b->d->qpos + r->qpos;
		int why = -1;
		if (fabs(q[0]) > b->bounds || fabs(q[1]) > b->bounds)
			why = OYK_DESPAWN_WANDERED;
		else if (q[2] < OYK_FALLEN_Z) {
			if (r->low_since < 0)
				r->low_since = now;
			else if (now - r->low_since >=
				 OYK_FALLEN_LIMIT_SECS - CLOCK_SLACK)
				why = OYK_DESPAWN_FELL;
		} else {
			r->low_since = -1.0;
		}
		if (why < 0 && now - r->born >= b->age_out - CLOCK_SLACK)
			why = OYK_DESPAWN_AGED_OUT;
		if (why < 0 && !r->embodied && b->stall_window > 0) {
			if (r->still_since < 0 ||
			    hypot(q[0] - r->still_xy[0], q[1] - r->still_xy[1]) >
				    b->stall_distance) {
				r->still_xy[0] = q[0];
				r->still_xy[1] = q[1];
				r->still_since = now;
			} else if (now - r->still_since >=
				   b->stall_window - CLOCK_SLACK) {
				why = OYK_DESPAWN_STALLED;
			}
		}
		int n = b->n;
		if (why >= 0 &&
		    oyk_biosphere_despawn(b, i, why, now, err, errsz))
			return -1;
		/* a rebuild that dropped someone moved the later residents
		 * up a place: the one now in place i is still to be tested */
		if (b->n == n)
			i++;
	}
	for (int i = 0; i < b->n; i++)
		if (b->r[i].embodied && observe(b, i))
			return oyk_errf(err, errsz, "event not written");
	tell(b, OYK_WATCH_STEPPED, -1, 0);
	return 0;
}

/* ---- what it shows ---- */

void oyk_biosphere_frame(const struct oyk_biosphere *b, struct oyk_buf *out,
			 double now)
{
	oyk_buf_puts(out, "{\"t\":");
	oyk_buf_fixed(out, oyk_biosphere_time(b), OYK_FRAME_TIME_DECIMALS);
	oyk_buf_puts(out, ",\"uptime\":");
	oyk_buf_fixed(out, now, OYK_FRAME_TIME_DECIMALS);
	oyk_buf_puts(out, ",\"residents\":[");
	for (int i = 0; i < b->n; i++) {
		const struct oyk_resident *r = &b->r[i];
		oyk_buf_puts(out, i ? ",{" : "{");
		oyk_buf_puts(out, r->head);
		oyk_buf_puts(out, ",\"age_seconds\":");
		oyk_buf_fixed(out, now - r->born, OYK_FRAME_TIME_DECIMALS);
		if (r->embodied) {
			oyk_buf_puts(out, ",\"name\":");
			oyk_json_print_string(out, r->name, strlen(r->name));
		}
		oyk_buf_puts(out, ",\"bodies\":");
		char pfx[16];
		snprintf(pfx, sizeof pfx, "c%d_", i);
		oyk_frame_bodies(out, &r->who.g, &r->sizes, b->d, r->body, pfx);
		oyk_buf_puts(out, "}");
	}
	oyk_buf_puts(out, "]}");
}

void oyk_biosphere_stats(const struct oyk_biosphere *b, struct oyk_buf *out,
			 double now)
{
	long spawns = 0, despawns = 0, by[OYK_DESPAWN_STALLED + 1] = { 0 };
	double lifespans = 0.0;
	for (size_t k = 0; k < b->log_n; k++) {
		const struct happening *h = &b->log[k];
		if (h->at < now - 3600.0)
			continue;
		if (h->what < 0) {
			spawns++;
		} else {
			despawns++;
			if (h->what <= OYK_DESPAWN_STALLED)
				by[h->what]++;
			lifespans += h->age;
		}
	}
	double ages = 0.0;
	for (int i = 0; i < b->n; i++)
		ages += now - b->r[i].born;
	oyk_buf_puts(out, "{\"type\":\"biosphere_stats\",\"t\":");
	oyk_buf_real(out, oyk_biosphere_time(b));
	oyk_buf_puts(out, ",\"uptime\":");
	clock_real(out, now);
	oyk_buf_printf(out, ",\"residents_count\":%d,\"spawns_last_hour\":%ld,"
			    "\"despawns_last_hour\":%ld,\"despawns_by_reason\":{",
		       b->n, spawns, despawns);
	for (int k = 0; k < N_WORLD_REASONS; k++)
		oyk_json_printf(out, "%s%j:%ld", k ? "," : "",
			        despawn_names[world_reasons[k]],
			        by[world_reasons[k]]);
	oyk_buf_puts(out, "},\"mean_resident_age\":");
	clock_real(out, b->n ? ages / b->n : 0.0);
	oyk_buf_puts(out, ",\"mean_lifespan\":");
	if (despawns)
		clock_real(out, lifespans / despawns);
	else
		oyk_buf_puts(out, "null");
	oyk_buf_puts(out, "}");
}
