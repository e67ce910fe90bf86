/* biosphere: the roster, the brains' slices, the despawn rules, state
 * carried over rebuilds, failed rebuilds, frames and stats. */
#include <mujoco/mujoco.h>

#include "helpers.h"

/* Events as the World writes them, kept for the assertions. */
struct seen {
	json_t *events[400];
	int n;
	int fail_compiles; /* the next this many compiles fail */
	int compiles;
};

static int on_event(void *ctx, const char *json)
{
	struct seen *s = ctx;
	json_error_t e;
	json_t *v = json_loads(json, 0, &e);
	if (!v)
		fail_msg("event is not JSON: %s", json);
	if (s->n < 400)
		s->events[s->n++] = v;
	else
		json_decref(v);
	return 0;
}

static void on_warn(void *ctx, const char *msg)
{
	(void)ctx;
	(void)msg;
}

static struct mjModel_ *flaky_compile(void *ctx, const char *xml, size_t len,
				      char *err, size_t errsz)
{
	struct seen *s = ctx;
	s->compiles++;
	if (s->fail_compiles > 0) {
		s->fail_compiles--;
		snprintf(err, errsz, "refused by the test");
		return NULL;
	}
	return oyk_sim_compile(xml, len, err, errsz);
}

static void clear(struct seen *s)
{
	for (int i = 0; i < s->n; i++)
		json_decref(s->events[i]);
	s->n = 0;
}

static const char *ev_str(const struct seen *s, int i, const char *key)
{
	return json_string_value(json_object_get(s->events[i], key));
}

static int count_type(const struct seen *s, const char *type)
{
	int n = 0;
	for (int i = 0; i < s->n; i++)
		n += !strcmp(ev_str(s, i, "type"), type);
	return n;
}

static struct oyk_rng rng;

static struct oyk_biosphere *world(struct seen *s, int residents,
				   double age_out)
{
	memset(s, 0, sizeof *s);
	oyk_rng_seed(&rng, 11);
	struct oyk_biosphere_opts o = {
		.residents = residents, .age_out = age_out, .rng = &rng,
		.id_rng = &rng, .event = on_event, .warn = on_warn, .ctx = s,
		.compile = flaky_compile, .compile_ctx = s,
	};
	char err[400];
	struct oyk_biosphere *b = oyk_biosphere_new(&o, err, sizeof err);
	assert_non_null(b);
	return b;
}

static void run_for(struct oyk_biosphere *b, double *now, double secs)
{
	char err[400];
	long steps = lround(secs / 0.002);
	for (long k = 0; k < steps; k++) {
		*now += 0.002; /* the clock after the step */
		if (oyk_biosphere_step(b, *now, err, sizeof err))
			fail_msg("step: %s", err);
	}
}

static void initial_roster(void **state)
{
	(void)state;
	struct seen s;
	struct oyk_biosphere *b = world(&s, 0, 0);
	char err[400];
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	assert_int_equal(oyk_biosphere_count(b), 10);
	assert_int_equal(count_type(&s, "resident_spawned"), 10);
	const mjModel *m = oyk_biosphere_model(b);
	int nu = 0, ns = 0;
	for (int i = 0; i < 10; i++) {
		const struct oyk_resident *r = oyk_biosphere_resident(b, i);
		int nj = oyk_genome_joints(&r->who.g);
		/* the event names it, in its slot, as fresh */
		assert_string_equal(ev_str(&s, i, "creature_id"), r->who.g.id);
		assert_int_equal(json_integer_value(json_object_get(s.events[i], "slot")), i);
		assert_string_equal(ev_str(&s, i, "source"), "fresh");
		assert_string_equal(ev_str(&s, i, "lineage"), r->who.lineage);
		/* its slices: actuators and sensors in roster order */
		assert_int_equal(r->act, nu);
		assert_int_equal(r->sensor, ns);
		nu += nj;
		ns += nj + 3;
		char name[32];
		snprintf(name, sizeof name, "c%d_seg_0", i);
		assert_int_equal(r->body, mj_name2id(m, mjOBJ_BODY, name));
		/* spawned where the pose says, at its height */
		const mjData *d = oyk_biosphere_data(b);
		assert_true(d->qpos[r->qpos] == r->pose.x);
		assert_true(d->qpos[r->qpos + 1] == r->pose.y);
		assert_near(d->qpos[r->qpos + 2], oyk_spawn_z(&r->who.g), 1e-12);
		assert_true(fabs(r->pose.x) <= OYK_SPAWN_RANGE &&
			    fabs(r->pose.y) <= OYK_SPAWN_RANGE);
	}
	assert_int_equal(m->nu, nu);
	assert_int_equal(m->nsensordata, ns);
	assert_null(oyk_biosphere_resident(b, 10));
	clear(&s);
	oyk_biosphere_free(b);
	oyk_biosphere_free(NULL);
}

static void each_brain_drives_its_own_slice(void **state)
{
	(void)state;
	struct seen s;
	struct oyk_biosphere *b = world(&s, 4, 0);
	char err[400];
	double now = 0;
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	run_for(b, &now, 0.2);
	const mjData *d = oyk_biosphere_data(b);
	const mjModel *m = oyk_biosphere_model(b);
	double sensors[64];
	memcpy(sensors, d->sensordata, m->nsensordata * sizeof *sensors);
	run_for(b, &now, 0.002);
	for (int i = 0; i < 4; i++) {
		const struct oyk_resident *r = oyk_biosphere_resident(b, i);
		double ctrl[OYK_JOINT_MAX];
		oyk_brain_act(&r->who.g, sensors + r->sensor, ctrl);
		for (int k = 0; k < oyk_genome_joints(&r->who.g); k++)
			assert_true(d->ctrl[r->act + k] == ctrl[k]);
	}
	clear(&s);
	oyk_biosphere_free(b);
}

struct snapshot {
	char id[OYK_ID_LEN + 1];
	double qpos[12], qvel[12], xpos[18], xquat[24], sensor[8];
	int nj, nseg;
};

/* Resident i's state; the derived quantities (poses of every segment,
 * sensors) as mj_forward computes them from it. */
static void take(const struct oyk_biosphere *b, int i, struct snapshot *s)
{
	const struct oyk_resident *r = oyk_biosphere_resident(b, i);
	const mjModel *m = oyk_biosphere_model(b);
	mjData *d = mj_copyData(NULL, m, oyk_biosphere_data(b));
	mj_forward(m, d);
	memset(s, 0, sizeof *s);
	snprintf(s->id, sizeof s->id, "%s", r->who.g.id);
	s->nj = oyk_genome_joints(&r->who.g);
	s->nseg = r->who.g.n_segments;
	memcpy(s->qpos, d->qpos + r->qpos, (7 + s->nj) * sizeof(double));
	memcpy(s->qvel, d->qvel + r->dof, (6 + s->nj) * sizeof(double));
	memcpy(s->xpos, d->xpos + 3 * r->body, 3 * s->nseg * sizeof(double));
	memcpy(s->xquat, d->xquat + 4 * r->body, 4 * s->nseg * sizeof(double));
	memcpy(s->sensor, d->sensordata + r->sensor, (s->nj + 3) * sizeof(double));
	mj_deleteData(d);
}

/* Every survivor has, bit for bit, the state it had before. */
static void survivors_unmoved(const struct oyk_biosphere *b,
			      const struct snapshot *before, int n, int gone)
{
	int found = 0;
	for (int k = 0; k < n; k++) {
		if (k == gone)
			continue;
		for (int i = 0; i < oyk_biosphere_count(b); i++) {
			if (strcmp(oyk_biosphere_resident(b, i)->who.g.id,
				   before[k].id))
				continue;
			struct snapshot now;
			take(b, i, &now);
			assert_memory_equal(&now, &before[k], sizeof now);
			found++;
		}
	}
	assert_int_equal(found, n - 1);
}

static void rebuild_keeps_every_survivors_state(void **state)
{
	(void)state;
	struct seen s;
	struct oyk_biosphere *b = world(&s, 6, 0);
	char err[400];
	double now = 0;
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	run_for(b, &now, 1.5); /* falling, landing, moving */
	assert_int_equal(oyk_biosphere_count(b), 6);
	struct snapshot before[6];
	for (int i = 0; i < 6; i++)
		take(b, i, &before[i]);
	double t = oyk_biosphere_time(b);
	clear(&s);
	assert_int_equal(oyk_biosphere_despawn(b, 2, OYK_DESPAWN_FELL, now, err,
					       sizeof err), 0);
	survivors_unmoved(b, before, 6, 2);
	assert_true(oyk_biosphere_time(b) == t);
	assert_true(oyk_biosphere_data(b)->time == oyk_biosphere_data(b)->time);
	/* nobody else changed place; the newcomer took slot 2 */
	for (int i = 0; i < 6; i++)
		if (i != 2)
			assert_string_equal(oyk_biosphere_resident(b, i)->who.g.id,
					    before[i].id);
	const struct oyk_resident *nu = oyk_biosphere_resident(b, 2);
	assert_string_not_equal(nu->who.g.id, before[2].id);
	assert_true(oyk_biosphere_data(b)->qpos[nu->qpos] == nu->pose.x);
	/* events: the despawn, then the spawn, both in slot 2 */
	assert_int_equal(s.n, 2);
	assert_string_equal(ev_str(&s, 0, "type"), "resident_despawned");
	assert_string_equal(ev_str(&s, 0, "creature_id"), before[2].id);
	assert_string_equal(ev_str(&s, 0, "reason"), "fell");
	assert_near(json_real_value(json_object_get(s.events[0], "age_seconds")),
		    now, 1e-6);
	assert_string_equal(ev_str(&s, 1, "type"), "resident_spawned");
	assert_int_equal(json_integer_value(json_object_get(s.events[1], "slot")), 2);
	clear(&s);
	oyk_biosphere_free(b);
}

static void a_failed_rebuild_drops_the_newcomer(void **state)
{
	(void)state;
	struct seen s;
	struct oyk_biosphere *b = world(&s, 5, 0);
	char err[400];
	double now = 0;
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	run_for(b, &now, 0.5);
	struct snapshot before[5];
	for (int i = 0; i < 5; i++)
		take(b, i, &before[i]);
	clear(&s);
	s.fail_compiles = 1;
	assert_int_equal(oyk_biosphere_despawn(b, 1, OYK_DESPAWN_WANDERED, now,
					       err, sizeof err), 0);
	/* the despawn, then the newcomer out again: rebuild_failed */
	assert_int_equal(s.n, 2);
	assert_string_equal(ev_str(&s, 0, "reason"), "wandered");
	assert_string_equal(ev_str(&s, 1, "type"), "resident_despawned");
	assert_string_equal(ev_str(&s, 1, "reason"), "rebuild_failed");
	assert_string_not_equal(ev_str(&s, 1, "creature_id"), before[1].id);
	assert_int_equal(oyk_biosphere_count(b), 4);
	survivors_unmoved(b, before, 5, 1);
	/* the vacancy is filled a second later */
	clear(&s);
	run_for(b, &now, 0.9);
	assert_int_equal(oyk_biosphere_count(b), 4);
	run_for(b, &now, 0.2);
	assert_int_equal(oyk_biosphere_count(b), 5);
	assert_int_equal(count_type(&s, "resident_spawned"), 1);
	clear(&s);
	/* MuJoCo refusing every world: residents go one by one, then the
	 * World gives up with a message */
	s.fail_compiles = 1000;
	assert_int_equal(oyk_biosphere_despawn(b, 0, OYK_DESPAWN_AGED_OUT, now,
					       err, sizeof err), -1);
	assert_non_null(strstr(err, "cannot build the world: refused by the test"));
	assert_int_equal(count_type(&s, "resident_despawned"), 6);
	assert_int_equal(oyk_biosphere_count(b), 0);
	clear(&s);
	oyk_biosphere_free(b);
}

/* A genome whose every segment is 0.20 m tall and wide, with a brain
 * that never moves a joint, rests with its root at about 0.0999 m: it
 * cannot stand. */
static void flat(struct oyk_draw *who, int seed)
{
	struct oyk_rng r;
	char err[300];
	oyk_rng_seed(&r, seed);
	memset(who, 0, sizeof *who);
	assert_int_equal(oyk_genome_random(&who->g, &r, 3, &r, err, sizeof err), 0);
	for (int k = 0; k < 3; k++)
		who->g.seg[k].size[1] = who->g.seg[k].size[2] = 0.10;
	memset(who->g.w1, 0, sizeof who->g.w1);
	memset(who->g.b1, 0, sizeof who->g.b1);
	snprintf(who->lineage, sizeof who->lineage, "test-flat");
	who->kind = OYK_DRAW_ROSTER;
}

/* Residents of runs with different physics share the World, each body
 * with its own run's density, through every rebuild. */
static void each_resident_keeps_its_density(void **state)
{
	(void)state;
	struct seen s;
	char err[400];
	struct oyk_biosphere *b = world(&s, 3, 0);
	struct oyk_draw who[2];
	flat(&who[0], 1);
	flat(&who[1], 2);
	who[0].density = OYK_DENSITY_LEGACY;
	who[1].density = 0; /* a fresh one: the pinned density */
	struct oyk_pose p0 = { 2, 0, 0 }, p1 = { -2, 0, 0 };
	assert_int_equal(oyk_biosphere_place(b, &who[0], &p0, 0, err, sizeof err), 0);
	assert_int_equal(oyk_biosphere_place(b, &who[1], &p1, 0, err, sizeof err), 0);
	for (int round = 0; round < 2; round++) {
		const mjModel *m = oyk_biosphere_model(b);
		for (int i = 0; i < 2; i++) {
			const struct oyk_resident *r = oyk_biosphere_resident(b, i);
			double rho = i == 0 ? OYK_DENSITY_LEGACY : OYK_DENSITY;
			for (int k = 0; k < r->who.g.n_segments; k++) {
				const double *h = r->who.g.seg[k].size;
				assert_near(m->body_mass[r->body + k],
					    rho * 8 * h[0] * h[1] * h[2], 1e-9);
			}
		}
		/* a third resident makes the World rebuild */
		assert_int_equal(oyk_biosphere_fill(b, 0, err, sizeof err), 0);
		assert_int_equal(oyk_biosphere_count(b), 3);
	}
	clear(&s);
	oyk_biosphere_free(b);
}

/* Our stalled rule: a resident whose root stays within 5 cm of one point
 * for the window is despawned as "stalled"; with the rule off it stays. */
static void a_statue_is_stalled(void **state)
{
	(void)state;
	for (int on = 0; on < 2; on++) {
		struct seen s;
		char err[400];
		memset(&s, 0, sizeof s);
		oyk_rng_seed(&rng, 11);
		struct oyk_biosphere_opts o = {
			.residents = 1, .rng = &rng, .id_rng = &rng,
			.event = on_event, .warn = on_warn, .ctx = &s,
			.stall_window = on ? 3.0 : -1,
		};
		struct oyk_biosphere *b = oyk_biosphere_new(&o, err, sizeof err);
		assert_non_null(b);
		struct oyk_draw who;
		memset(&who, 0, sizeof who);
		fixture_genome(&who.g); /* stands: its root rests at 0.15 m */
		memset(who.g.w1, 0, sizeof who.g.w1);
		memset(who.g.b1, 0, sizeof who.g.b1);
		snprintf(who.lineage, sizeof who.lineage, "test-still");
		who.kind = OYK_DRAW_ROSTER;
		struct oyk_pose mid = { 0, 0, 0 };
		assert_int_equal(oyk_biosphere_place(b, &who, &mid, 0, err,
						     sizeof err), 0);
		clear(&s);
		double now = 0;
		run_for(b, &now, 5.0); /* it lands within a second or two */
		int stalled = 0;
		for (int k = 0; k < s.n; k++)
			if (!strcmp(ev_str(&s, k, "type"), "resident_despawned"))
				stalled += !strcmp(ev_str(&s, k, "reason"), "stalled");
		assert_int_equal(stalled, on);
		clear(&s);
		oyk_biosphere_free(b);
	}
}

static void the_three_despawn_rules(void **state)
{
	(void)state;
	struct seen s;
	char err[400];
	/* wandered: placed beyond 14 m, out at the first step */
	struct oyk_biosphere *b = world(&s, 2, 0);
	struct oyk_draw who;
	flat(&who, 1);
	struct oyk_pose out = { 14.5, 0.0, 0.0 };
	assert_int_equal(oyk_biosphere_place(b, &who, &out, 0.0, err, sizeof err), 0);
	assert_int_equal(oyk_biosphere_place(b, &who, &out, 0.0, err, sizeof err), 0);
	assert_int_equal(oyk_biosphere_place(b, &who, &out, 0.0, err, sizeof err), -1);
	assert_non_null(strstr(err, "the world is full"));
	clear(&s);
	double now = 0;
	run_for(b, &now, 0.002);
	assert_int_equal(count_type(&s, "resident_despawned"), 2);
	assert_string_equal(ev_str(&s, 0, "reason"), "wandered");
	assert_string_equal(ev_str(&s, 0, "lineage"), "test-flat");
	clear(&s);
	oyk_biosphere_free(b);

	/* fell: below 0.10 m for 5 s of the clock */
	b = world(&s, 1, 0);
	flat(&who, 2);
	struct oyk_pose mid = { 0.0, 0.0, 0.0 };
	assert_int_equal(oyk_biosphere_place(b, &who, &mid, 0.0, err, sizeof err), 0);
	clear(&s);
	now = 0;
	run_for(b, &now, 5.0);
	const struct oyk_resident *r = oyk_biosphere_resident(b, 0);
	assert_int_equal(count_type(&s, "resident_despawned"), 0);
	assert_true(r->low_since > 0 && r->low_since < 1.0);
	double landed = r->low_since;
	run_for(b, &now, 1.0);
	assert_int_equal(count_type(&s, "resident_despawned"), 1);
	assert_string_equal(ev_str(&s, 0, "reason"), "fell");
	assert_near(json_real_value(json_object_get(s.events[0], "uptime")),
		    landed + 5.0, 0.0021);
	clear(&s);
	oyk_biosphere_free(b);

	/* aged_out, with a short age for the test */
	b = world(&s, 3, 0.5);
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	clear(&s);
	now = 0;
	run_for(b, &now, 0.498);
	assert_int_equal(count_type(&s, "resident_despawned"), 0);
	run_for(b, &now, 0.004);
	assert_int_equal(count_type(&s, "resident_despawned"), 3);
	for (int i = 0; i < s.n; i++)
		if (!strcmp(ev_str(&s, i, "type"), "resident_despawned"))
			assert_string_equal(ev_str(&s, i, "reason"), "aged_out");
	assert_int_equal(count_type(&s, "resident_spawned"), 3);
	assert_int_equal(oyk_biosphere_count(b), 3);
	clear(&s);
	oyk_biosphere_free(b);
}

static void unstable_state_goes_back_without_the_culprit(void **state)
{
	(void)state;
	struct seen s;
	struct oyk_biosphere *b = world(&s, 4, 0);
	char err[400];
	double now = 0;
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	run_for(b, &now, 0.3);
	clear(&s);
	const struct oyk_resident *r = oyk_biosphere_resident(b, 2);
	char culprit[OYK_ID_LEN + 1];
	snprintf(culprit, sizeof culprit, "%s", r->who.g.id);
	/* a test may do what no caller should: break the state */
	mjData *d = (mjData *)oyk_biosphere_data(b);
	d->qvel[r->dof + 3] = NAN;
	double t = oyk_biosphere_time(b);
	run_for(b, &now, 0.002);
	assert_int_equal(count_type(&s, "resident_despawned"), 1);
	assert_string_equal(ev_str(&s, 0, "creature_id"), culprit);
	assert_string_equal(ev_str(&s, 0, "reason"), "rebuild_failed");
	assert_int_equal(oyk_biosphere_count(b), 3);
	assert_true(oyk_biosphere_time(b) <= t && oyk_biosphere_time(b) >= t - 0.1);
	d = (mjData *)oyk_biosphere_data(b);
	for (int i = 0; i < oyk_biosphere_model(b)->nq; i++)
		assert_true(isfinite(d->qpos[i]));
	run_for(b, &now, 1.1);
	assert_int_equal(oyk_biosphere_count(b), 4);
	clear(&s);
	oyk_biosphere_free(b);
}

static void frame_and_stats(void **state)
{
	(void)state;
	struct seen s;
	struct oyk_biosphere *b = world(&s, 3, 0);
	char err[400];
	double now = 0;
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	run_for(b, &now, 0.1);
	struct oyk_buf f = OYK_BUF_INIT;
	oyk_biosphere_frame(b, &f, 12.5);
	json_error_t e;
	json_t *v = json_loads(f.data, 0, &e);
	assert_non_null(v);
	/* §9: t, uptime, residents[] with its members, c{i}_ bodies */
	const char *keys[] = { "t", "uptime", "residents" };
	const char *k;
	json_t *x;
	int i = 0;
	json_object_foreach(v, k, x)
		assert_string_equal(k, keys[i++]);
	assert_near(json_real_value(json_object_get(v, "t")), 0.1, 1e-12);
	assert_near(json_real_value(json_object_get(v, "uptime")), 12.5, 0);
	json_t *rs = json_object_get(v, "residents");
	assert_int_equal(json_array_size(rs), 3);
	for (size_t n = 0; n < 3; n++) {
		const char *rkeys[] = { "creature_id", "lineage", "fitness_origin",
					"age_seconds", "bodies" };
		json_t *r = json_array_get(rs, n);
		i = 0;
		json_object_foreach(r, k, x)
			assert_string_equal(k, rkeys[i++]);
		const struct oyk_resident *res = oyk_biosphere_resident(b, (int)n);
		assert_string_equal(json_string_value(json_object_get(r, "creature_id")),
				    res->who.g.id);
		assert_near(json_real_value(json_object_get(r, "age_seconds")), 12.5, 0);
		json_t *bodies = json_object_get(r, "bodies");
		assert_int_equal(json_array_size(bodies), res->who.g.n_segments);
		for (size_t j = 0; j < json_array_size(bodies); j++) {
			char id[32];
			snprintf(id, sizeof id, "c%zu_seg_%zu", n, j);
			json_t *body = json_array_get(bodies, j);
			assert_string_equal(json_string_value(json_object_get(body, "id")), id);
			assert_int_equal(json_array_size(json_object_get(body, "pos")), 3);
			assert_int_equal(json_array_size(json_object_get(body, "quat")), 4);
			assert_near(json_real_value(json_array_get(json_object_get(body, "size"), 2)),
				    2 * res->who.g.seg[j].size[2], 0);
			const mjData *d = oyk_biosphere_data(b);
			/* to 0.1 mm and 1e-5 (oyk(7)) */
			for (size_t a = 0; a < 3; a++)
				assert_true(fabs(json_number_value(json_array_get(
					json_object_get(body, "pos"), a)) -
					d->xpos[3 * (res->body + j) + a]) <= 0.5e-4 + 1e-12);
			for (size_t a = 0; a < 4; a++)
				assert_true(fabs(json_number_value(json_array_get(
					json_object_get(body, "quat"), a)) -
					d->xquat[4 * (res->body + j) + a]) <= 0.5e-5 + 1e-12);
		}
	}
	json_decref(v);
	/* stats: after two despawns */
	assert_int_equal(oyk_biosphere_despawn(b, 0, OYK_DESPAWN_FELL, 10.0, err, sizeof err), 0);
	assert_int_equal(oyk_biosphere_despawn(b, 1, OYK_DESPAWN_WANDERED, 20.0, err, sizeof err), 0);
	oyk_buf_reset(&f);
	oyk_biosphere_stats(b, &f, 30.0);
	v = json_loads(f.data, 0, &e);
	assert_non_null(v);
	assert_string_equal(json_string_value(json_object_get(v, "type")), "biosphere_stats");
	assert_int_equal(json_integer_value(json_object_get(v, "residents_count")), 3);
	assert_int_equal(json_integer_value(json_object_get(v, "spawns_last_hour")), 5);
	assert_int_equal(json_integer_value(json_object_get(v, "despawns_last_hour")), 2);
	json_t *by = json_object_get(v, "despawns_by_reason");
	assert_int_equal(json_integer_value(json_object_get(by, "fell")), 1);
	assert_int_equal(json_integer_value(json_object_get(by, "wandered")), 1);
	assert_int_equal(json_integer_value(json_object_get(by, "aged_out")), 0);
	/* ages at 30 s: 10, 20 (the newcomers) and 30; lifespans 10 and 20 */
	assert_near(json_real_value(json_object_get(v, "mean_resident_age")), 20.0, 1e-9);
	assert_near(json_real_value(json_object_get(v, "mean_lifespan")), 15.0, 1e-9);
	json_decref(v);
	/* an hour later, the window has forgotten them */
	oyk_buf_reset(&f);
	oyk_biosphere_stats(b, &f, 3630.5);
	v = json_loads(f.data, 0, &e);
	assert_int_equal(json_integer_value(json_object_get(v, "spawns_last_hour")), 0);
	assert_true(json_is_null(json_object_get(v, "mean_lifespan")));
	json_decref(v);
	oyk_buf_free(&f);
	clear(&s);
	oyk_biosphere_free(b);
}

/* What a watcher was told, in order, as compact text. */
struct told {
	char log[8192];
	size_t len;
	int stepped;
};

static void note(void *ctx, const struct oyk_biosphere *b, enum oyk_watch what,
		 int i, enum oyk_despawn why)
{
	struct told *t = ctx;
	char line[128];
	if (what == OYK_WATCH_STEPPED) {
		t->stepped++;
		return;
	}
	if (what == OYK_WATCH_REBUILT) {
		int n = snprintf(line, sizeof line, "rebuilt@%ld:",
				 oyk_biosphere_steps(b));
		for (int k = 0; k < oyk_biosphere_count(b); k++)
			n += snprintf(line + n, sizeof line - n, " %ld",
				      oyk_biosphere_life(b, k));
	} else {
		/* still there, in the model, as it was after the step */
		const struct oyk_resident *r = oyk_biosphere_resident(b, i);
		assert_non_null(r);
		snprintf(line, sizeof line, "leaving@%ld: %d life %ld %s%s",
			 oyk_biosphere_steps(b), i, oyk_biosphere_life(b, i),
			 oyk_despawn_name(why), r->in_model ? "" : " (never in)");
	}
	t->len += snprintf(t->log + t->len, sizeof t->log - t->len, "%s\n", line);
}

static void the_watcher_is_told(void **state)
{
	(void)state;
	struct seen s;
	struct told t = { "", 0, 0 };
	struct oyk_biosphere *b = world(&s, 3, 0.5);
	oyk_biosphere_watch(b, note, &t);
	assert_int_equal(oyk_biosphere_life(b, 0), 0);
	char err[400];
	double now = 0;
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	run_for(b, &now, 0.5);
	assert_int_equal(t.stepped, 250);
	assert_int_equal(oyk_biosphere_steps(b), 250);
	assert_string_equal(t.log,
			    "rebuilt@0: 1 2 3\n"
			    "leaving@250: 0 life 1 aged_out\n"
			    "rebuilt@250: 4 2 3\n"
			    "leaving@250: 1 life 2 aged_out\n"
			    "rebuilt@250: 4 5 3\n"
			    "leaving@250: 2 life 3 aged_out\n"
			    "rebuilt@250: 4 5 6\n");
	/* a refused rebuild: the newcomer goes without having been in, the
	 * later residents move up a place with their lives */
	t.len = 0;
	t.log[0] = '\0';
	s.fail_compiles = 1;
	assert_int_equal(oyk_biosphere_despawn(b, 0, OYK_DESPAWN_FELL, now, err,
					       sizeof err), 0);
	assert_string_equal(t.log,
			    "leaving@250: 0 life 4 fell\n"
			    "leaving@250: 0 life 7 rebuild_failed (never in)\n"
			    "rebuilt@250: 5 6\n");
	assert_int_equal(oyk_biosphere_life(b, 2), 0);
	/* no watcher: nothing told */
	oyk_biosphere_watch(b, NULL, NULL);
	run_for(b, &now, 0.01);
	assert_int_equal(t.stepped, 250);
	clear(&s);
	oyk_biosphere_free(b);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(initial_roster),
		cmocka_unit_test(each_brain_drives_its_own_slice),
		cmocka_unit_test(rebuild_keeps_every_survivors_state),
		cmocka_unit_test(a_failed_rebuild_drops_the_newcomer),
		cmocka_unit_test(each_resident_keeps_its_density),
		cmocka_unit_test(the_three_despawn_rules),
		cmocka_unit_test(a_statue_is_stalled),
		cmocka_unit_test(unstable_state_goes_back_without_the_culprit),
		cmocka_unit_test(frame_and_stats),
		cmocka_unit_test(the_watcher_is_told),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
