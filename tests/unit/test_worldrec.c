/* worldrec: the record file (made, refused), an episode written and read
 * back, contact onsets (the rule, and in a World), a write failure, the
 * World unchanged by its recorder, steps undone by an unstable state. */
#include <sys/stat.h>
#include <unistd.h>

#include <mujoco/mujoco.h>
#include <sqlite3.h>

#include "helpers.h"

static char dir[64];

static int setup(void **state)
{
	(void)state;
	temp_dir_make(dir, "worldrec");
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	return temp_dir_remove(dir);
}

/* dir/name, in one of a few static buffers (a test holds several). */
static const char *path_of(const char *name)
{
	static char p[6][128];
	static int k;
	k = (k + 1) % 6;
	snprintf(p[k], sizeof p[k], "%s/%s", dir, name);
	return p[k];
}

static const struct oyk_worldrec_session ses60 = {
	.seeded = 1, .seed = 7, .hz = 60, .residents = 2, .age_out = 300,
	.fast = 1, .db_path = "lab.db",
};

/* One value of a query on the file, as text ("" for NULL). */
static const char *q1(const char *file, const char *sql)
{
	static char out[65536];
	sqlite3 *h;
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_open_v2(file, &h, SQLITE_OPEN_READONLY, NULL),
			 SQLITE_OK);
	if (sqlite3_prepare_v2(h, sql, -1, &st, NULL) != SQLITE_OK)
		fail_msg("%s: %s", sql, sqlite3_errmsg(h));
	out[0] = '\0';
	if (sqlite3_step(st) == SQLITE_ROW && sqlite3_column_text(st, 0))
		snprintf(out, sizeof out, "%s", sqlite3_column_text(st, 0));
	sqlite3_finalize(st);
	sqlite3_close(h);
	return out;
}

static long q1l(const char *file, const char *sql)
{
	return atol(q1(file, sql));
}

static void the_file_is_made_and_a_foreign_one_refused(void **state)
{
	(void)state;
	char err[600];
	const char *p = path_of("w.rec");
	struct oyk_worldrec *w = oyk_worldrec_open(p, &ses60, err, sizeof err);
	assert_non_null(w);
	assert_int_equal(oyk_worldrec_session_id(w), 1);
	assert_int_equal(oyk_worldrec_stop(w, err, sizeof err), 0);
	oyk_worldrec_close(w);
	assert_int_equal(q1l(p, "PRAGMA application_id"), 0x6f796b57);
	assert_int_equal(q1l(p, "PRAGMA user_version"), 2);
	assert_string_equal(q1(p, "PRAGMA journal_mode"), "wal");
	assert_string_equal(q1(p, "SELECT group_concat(name, ' ') FROM (SELECT "
			       "name FROM sqlite_master WHERE name NOT LIKE "
			       "'sqlite_%' ORDER BY name)"),
			    "contacts episodes idx_contacts_t "
			    "idx_episodes_creature idx_episodes_genome sessions");
	assert_string_equal(q1(p, "SELECT json_array(seed, hz, residents, age_out, "
			       "fast, oyk_version, db_path, ended_at >= started_at) "
			       "FROM sessions"),
			    "[7,60,2,300.0,1,\"" OYK_VERSION "\",\"lab.db\",1]");
	/* opened again: a second session in the same file */
	w = oyk_worldrec_open(p, &ses60, err, sizeof err);
	assert_non_null(w);
	assert_int_equal(oyk_worldrec_session_id(w), 2);
	oyk_worldrec_close(w);
	assert_string_equal(q1(p, "SELECT count(*) || ' ' || count(ended_at) "
			       "FROM sessions"), "2 1");
	/* a version-1 file (no "stalled" yet) is made again in place, its
	 * rows and indexes kept */
	sqlite3 *h1;
	assert_int_equal(sqlite3_open(p, &h1), SQLITE_OK);
	assert_int_equal(sqlite3_exec(h1, "PRAGMA user_version = 1", NULL, NULL,
				      NULL), SQLITE_OK);
	sqlite3_close(h1);
	w = oyk_worldrec_open(p, &ses60, err, sizeof err);
	assert_non_null(w);
	oyk_worldrec_close(w);
	assert_int_equal(q1l(p, "PRAGMA user_version"), 2);
	assert_string_equal(q1(p, "SELECT count(*) FROM sqlite_master WHERE "
			       "name IN ('idx_episodes_creature', "
			       "'idx_episodes_genome', 'episodes')"), "3");
	assert_string_equal(q1(p, "SELECT count(*) FROM sqlite_master WHERE "
			       "sql LIKE '%''stalled''%'"), "1");
	assert_string_equal(q1(p, "SELECT count(*) FROM sessions"), "3");
	/* no seed: NULL */
	struct oyk_worldrec_session os = ses60;
	os.seeded = 0;
	w = oyk_worldrec_open(p, &os, err, sizeof err);
	assert_non_null(w);
	oyk_worldrec_close(w);
	assert_string_equal(q1(p, "SELECT typeof(seed) FROM sessions WHERE id = 4"),
			    "null");

	/* the Lab's db */
	const char *lab = path_of("lab.db");
	struct oyk_db *db = oyk_db_open(lab, 0, err, sizeof err);
	assert_non_null(db);
	oyk_db_close(db);
	assert_null(oyk_worldrec_open(lab, &ses60, err, sizeof err));
	char want[300];
	snprintf(want, sizeof want, "'%s' is an oyk database (the Lab's record), "
		 "not a World record", lab);
	assert_string_equal(err, want);
	/* it was left as it was */
	assert_int_equal(q1l(lab, "SELECT count(*) FROM sqlite_master WHERE name "
			     "= 'episodes'"), 0);
	/* not SQLite */
	const char *junk = path_of("junk");
	FILE *f = fopen(junk, "w");
	assert_non_null(f);
	fputs("hello, this is not a database at all, not even close\n", f);
	fclose(f);
	assert_null(oyk_worldrec_open(junk, &ses60, err, sizeof err));
	snprintf(want, sizeof want, "'%s' is not a World record (not SQLite)",
		 junk);
	assert_string_equal(err, want);
	/* SQLite of someone else */
	const char *other = path_of("other.db");
	sqlite3 *h;
	assert_int_equal(sqlite3_open(other, &h), SQLITE_OK);
	assert_int_equal(sqlite3_exec(h, "CREATE TABLE t (x)", NULL, NULL, NULL),
			 SQLITE_OK);
	sqlite3_close(h);
	assert_null(oyk_worldrec_open(other, &ses60, err, sizeof err));
	snprintf(want, sizeof want, "'%s' is not a World record", other);
	assert_string_equal(err, want);
	/* a record of a later version */
	assert_int_equal(sqlite3_open(p, &h), SQLITE_OK);
	assert_int_equal(sqlite3_exec(h, "PRAGMA user_version = 3", NULL, NULL,
				      NULL), SQLITE_OK);
	sqlite3_close(h);
	assert_null(oyk_worldrec_open(p, &ses60, err, sizeof err));
	snprintf(want, sizeof want, "'%s' is a World record of version 3; this "
		 "oyk knows up to 2: use a newer oyk", p);
	assert_string_equal(err, want);
	/* nowhere to make it */
	assert_null(oyk_worldrec_open(path_of("no/such/dir.rec"), &ses60, err,
				      sizeof err));
	assert_non_null(strstr(err, "cannot open '"));
	os = ses60;
	os.hz = 501;
	assert_null(oyk_worldrec_open(path_of("x.rec"), &os, err, sizeof err));
	assert_string_equal(err, "the record's rate must be in [1, 500]");
}

/* ---- Worlds to record ---- */

static struct oyk_rng rng;

static struct oyk_biosphere *world(int residents, double age_out, int seed)
{
	oyk_rng_seed(&rng, (uint64_t)seed);
	struct oyk_biosphere_opts o = {
		.residents = residents, .age_out = age_out, .rng = &rng,
		.id_rng = &rng,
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
		*now += 0.002;
		if (oyk_biosphere_step(b, *now, err, sizeof err))
			fail_msg("step: %s", err);
	}
}

/* Episode row `life` of session 1 decoded into t; its sha256 checked
 * against what the blob holds. */
static void episode_get(const char *file, long life, struct oyk_traj *t)
{
	sqlite3 *h;
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_open_v2(file, &h, SQLITE_OPEN_READONLY, NULL),
			 SQLITE_OK);
	assert_int_equal(sqlite3_prepare_v2(h, "SELECT data, sha256, n_samples, "
					    "hz, n_joints, fitness FROM episodes "
					    "WHERE session_id = 1 AND life = ?",
					    -1, &st, NULL), SQLITE_OK);
	sqlite3_bind_int64(st, 1, life);
	assert_int_equal(sqlite3_step(st), SQLITE_ROW);
	char hex[65], err[300];
	if (oyk_traj_decode(t, sqlite3_column_blob(st, 0),
			    (size_t)sqlite3_column_bytes(st, 0), hex, err,
			    sizeof err))
		fail_msg("decode: %s", err);
	assert_string_equal(hex, (const char *)sqlite3_column_text(st, 1));
	assert_int_equal(sqlite3_column_int64(st, 2), t->n);
	assert_int_equal(sqlite3_column_int(st, 3), t->hz);
	assert_int_equal(sqlite3_column_int(st, 4), t->n_joints);
	assert_true(sqlite3_column_double(st, 5) == t->fso[t->n - 1]);
	sqlite3_finalize(st);
	sqlite3_close(h);
}

static void an_episode_is_written_and_read_back(void **state)
{
	(void)state;
	char err[600], sql[300];
	const char *p = path_of("ep.rec");
	struct oyk_worldrec *w = oyk_worldrec_open(p, &ses60, err, sizeof err);
	assert_non_null(w);
	struct oyk_biosphere *b = world(2, 0.6, 5);
	oyk_worldrec_attach(w, b);
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	struct oyk_draw first[2];
	struct oyk_pose at[2];
	for (int i = 0; i < 2; i++) {
		first[i] = oyk_biosphere_resident(b, i)->who;
		at[i] = oyk_biosphere_resident(b, i)->pose;
	}
	double now = 0;
	run_for(b, &now, 1.0);
	/* nothing is written before a resident leaves */
	assert_int_equal(oyk_worldrec_check(w, err, sizeof err), 0);
	struct oyk_draw second = oyk_biosphere_resident(b, 0)->who;
	assert_int_equal(oyk_worldrec_stop(w, err, sizeof err), 0);
	oyk_worldrec_close(w);
	/* lives 1 and 2 aged out at 0.6 s, 3 and 4 were stopped at 1 s */
	assert_string_equal(q1(p, "SELECT group_concat(json_array(life, "
			       "end_reason, spawned_t, ended_t, n_samples, hz, "
			       "source), ' ') FROM (SELECT * FROM episodes ORDER "
			       "BY life)"),
			    "[1,\"aged_out\",0.0,0.6,37,60,\"fresh\"] "
			    "[2,\"aged_out\",0.0,0.6,37,60,\"fresh\"] "
			    "[3,\"stopped\",0.6,1.0,25,60,\"fresh\"] "
			    "[4,\"stopped\",0.6,1.0,25,60,\"fresh\"]");
	for (int i = 0; i < 2; i++) {
		snprintf(sql, sizeof sql, "SELECT creature_id || genome_id || "
			 "lineage FROM episodes WHERE life = %d", i + 1);
		char want[200];
		snprintf(want, sizeof want, "%.32s%.32s%.39s", first[i].g.id,
			 first[i].g.id, first[i].lineage);
		assert_string_equal(q1(p, sql), want);
	}
	snprintf(sql, sizeof sql, "SELECT genome_json FROM episodes WHERE life = 3");
	struct oyk_genome g;
	const char *js = q1(p, sql);
	if (oyk_genome_parse(&g, js, strlen(js), err, sizeof err))
		fail_msg("genome_json: %s: %s", err, js);
	struct oyk_buf g1s = OYK_BUF_INIT, g2s = OYK_BUF_INIT;
	oyk_genome_print(&g1s, &g, NULL);
	oyk_genome_print(&g2s, &second.g, NULL);
	assert_string_equal(g1s.data, g2s.data);
	assert_string_equal(g.id, second.g.id);
	oyk_buf_free(&g1s);
	oyk_buf_free(&g2s);

	struct oyk_traj t = { 0 };
	episode_get(p, 1, &t);
	const struct oyk_genome *g1 = &first[0].g;
	int nj = oyk_genome_joints(g1);
	assert_int_equal(t.n_joints, nj);
	assert_true(t.timestep == 0.002);
	/* the Lab's schedule: sample k on step ceil(k·500/60), the last
	 * one where it left (step 300 is on the schedule: k = 36) */
	for (long k = 0; k < t.n; k++)
		assert_int_equal(t.step[k], (k * 500 + 59) / 60);
	assert_int_equal(t.step[t.n - 1], 300);
	/* spawned where it was placed */
	assert_true(t.pose[0] == (float)at[0].x && t.pose[1] == (float)at[0].y);
	double x0 = t.pose[0];
	for (long k = 0; k < t.n; k++) {
		const float *o = t.obs + k * (nj + 3);
		const float *pz = t.pose + k * OYK_TRAJ_POSE;
		/* fitness so far: forward travel since spawn, no penalty */
		assert_near(t.fso[k], fmax(0.0, pz[0] - x0), 1e-6);
		/* act: the brain's answer to obs (float obs: nearly) */
		double od[OYK_IN_MAX], act[OYK_JOINT_MAX];
		for (int j = 0; j < nj + 3; j++)
			od[j] = o[j];
		oyk_brain_act(g1, od, act);
		for (int j = 0; j < nj; j++)
			assert_near(t.act[k * nj + j], act[j], 1e-5);
		/* a unit quaternion */
		double qq = 0;
		for (int j = 3; j < 7; j++)
			qq += (double)pz[j] * pz[j];
		assert_near(qq, 1.0, 1e-5);
	}
	/* it fell from its spawn height: z went down */
	assert_true(t.pose[(t.n - 1) * OYK_TRAJ_POSE + 2] < t.pose[2]);
	/* distance: the root's xy displacement over the life */
	const float *e = t.pose + (t.n - 1) * OYK_TRAJ_POSE;
	assert_near(atof(q1(p, "SELECT distance FROM episodes WHERE life = 1")),
		    hypot(e[0] - t.pose[0], e[1] - t.pose[1]), 1e-5);
	episode_get(p, 4, &t);
	assert_int_equal(t.step[0], 0);
	assert_int_equal(t.step[t.n - 1], 200);
	oyk_traj_free(&t);
	oyk_biosphere_free(b);
}

/* ---- contacts ---- */

static void set(struct oyk_touching *t, int n, const long pairs[][2])
{
	t->n = n;
	for (int k = 0; k < n; k++) {
		t->a[k] = pairs[k][0];
		t->b[k] = pairs[k][1];
	}
}

static void onsets_are_new_pairs_only(void **state)
{
	(void)state;
	static struct oyk_touching prev, cur;
	int on[OYK_TOUCH_MAX];
	set(&prev, 0, NULL);
	set(&cur, 1, (const long[][2]){ { 1, 2 } });
	assert_int_equal(oyk_touching_onsets(&prev, &cur, on), 1);
	assert_int_equal(on[0], 0);
	/* still touching: no new onset; a third one joins */
	prev = cur;
	set(&cur, 2, (const long[][2]){ { 1, 2 }, { 1, 3 } });
	assert_int_equal(oyk_touching_onsets(&prev, &cur, on), 1);
	assert_int_equal(on[0], 1);
	prev = cur;
	set(&cur, 3, (const long[][2]){ { 1, 2 }, { 1, 3 }, { 2, 3 } });
	assert_int_equal(oyk_touching_onsets(&prev, &cur, on), 1);
	assert_int_equal(on[0], 2);
	/* apart for one step, then touching again: a new onset */
	prev = cur;
	set(&cur, 1, (const long[][2]){ { 2, 3 } });
	assert_int_equal(oyk_touching_onsets(&prev, &cur, on), 0);
	prev = cur;
	set(&cur, 3, (const long[][2]){ { 1, 2 }, { 2, 3 }, { 4, 9 } });
	assert_int_equal(oyk_touching_onsets(&prev, &cur, on), 2);
	assert_int_equal(on[0], 0);
	assert_int_equal(on[1], 2);
	set(&cur, 0, NULL);
	assert_int_equal(oyk_touching_onsets(&prev, &cur, on), 0);
}

/* Two copies of the fixture, the second's root 1 cm into the first's
 * last segment: touching from the first step. */
static struct oyk_biosphere *touching_pair(struct oyk_draw who[2],
					   double *length)
{
	struct oyk_biosphere *b = world(3, 0, 9);
	char err[400];
	memset(who, 0, 2 * sizeof *who);
	fixture_genome(&who[0].g);
	who[1].g = who[0].g;
	snprintf(who[1].g.id, sizeof who[1].g.id, "%s",
		 "00000000000000000000000000000b0b");
	double len = 0;
	for (int k = 0; k < who[0].g.n_segments; k++)
		len += 2 * who[0].g.seg[k].size[0];
	*length = len;
	struct oyk_pose pa = { 0.0, 0.0, 0.0 }, pb = { len - 0.01, 0.0, 0.0 };
	for (int i = 0; i < 2; i++) {
		snprintf(who[i].lineage, sizeof who[i].lineage, "test-%c", 'a' + i);
		who[i].kind = OYK_DRAW_ROSTER;
		assert_int_equal(oyk_biosphere_place(b, &who[i], i ? &pb : &pa, 0.0,
						     err, sizeof err), 0);
	}
	return b;
}

static void contacts_between_residents(void **state)
{
	(void)state;
	char err[600];
	struct oyk_draw who[2];
	double len;
	struct oyk_biosphere *b = touching_pair(who, &len);
	/* geoms to lives: the pair, never the floor */
	double now = 0;
	run_for(b, &now, 0.002);
	const mjModel *m = oyk_biosphere_model(b);
	const mjData *d = oyk_biosphere_data(b);
	long body_life[64] = { 0 };
	assert_true(m->nbody <= 64);
	int floor_contacts = 0;
	for (int i = 0; i < 2; i++) {
		const struct oyk_resident *r = oyk_biosphere_resident(b, i);
		for (int k = 0; k < r->who.g.n_segments; k++)
			body_life[r->body + k] = oyk_biosphere_life(b, i);
	}
	for (int c = 0; c < d->ncon; c++)
		floor_contacts += m->geom_bodyid[d->contact[c].geom1] == 0 ||
				  m->geom_bodyid[d->contact[c].geom2] == 0;
	static struct oyk_touching t;
	oyk_touching_find(&t, m, d, body_life);
	assert_int_equal(t.n, 1);
	assert_int_equal(t.a[0], 1);
	assert_int_equal(t.b[0], 2);
	assert_true(d->ncon > floor_contacts);
	oyk_biosphere_free(b);

	/* recorded: one row per onset, as counted here step by step */
	const char *p = path_of("c.rec");
	struct oyk_worldrec *w = oyk_worldrec_open(p, &ses60, err, sizeof err);
	assert_non_null(w);
	b = touching_pair(who, &len);
	oyk_worldrec_attach(w, b);
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	static struct oyk_touching prev, cur;
	int on[OYK_TOUCH_MAX], onsets = 0, first_step = -1;
	prev.n = 0;
	now = 0;
	for (int s = 1; s <= 1500; s++) {
		run_for(b, &now, 0.002);
		m = oyk_biosphere_model(b);
		d = oyk_biosphere_data(b);
		memset(body_life, 0, sizeof body_life);
		for (int i = 0; i < oyk_biosphere_count(b); i++) {
			const struct oyk_resident *r = oyk_biosphere_resident(b, i);
			for (int k = 0; k < r->who.g.n_segments; k++)
				body_life[r->body + k] = oyk_biosphere_life(b, i);
		}
		oyk_touching_find(&cur, m, d, body_life);
		int n = oyk_touching_onsets(&prev, &cur, on);
		if (n && first_step < 0)
			first_step = s;
		onsets += n;
		prev = cur;
	}
	assert_int_equal(first_step, 1);
	assert_int_equal(oyk_worldrec_stop(w, err, sizeof err), 0);
	oyk_worldrec_close(w);
	assert_int_equal(q1l(p, "SELECT count(*) FROM contacts"), onsets);
	char want[200];
	snprintf(want, sizeof want, "[0.002,1,2,\"%s\",\"%s\"]", who[0].g.id,
		 who[1].g.id);
	assert_string_equal(q1(p, "SELECT json_array(t, a_life, b_life, "
			       "a_creature, b_creature) FROM contacts ORDER BY t "
			       "LIMIT 1"), want);
	/* both states: pose 7, root velocity 3, joint angles */
	snprintf(want, sizeof want, "[7,3,%d,7,3,%d]",
		 oyk_genome_joints(&who[0].g), oyk_genome_joints(&who[1].g));
	assert_string_equal(q1(p, "SELECT json_array("
			       "json_array_length(a_state, '$.pose'), "
			       "json_array_length(a_state, '$.linvel'), "
			       "json_array_length(a_state, '$.joints'), "
			       "json_array_length(b_state, '$.pose'), "
			       "json_array_length(b_state, '$.linvel'), "
			       "json_array_length(b_state, '$.joints')) FROM "
			       "contacts ORDER BY t LIMIT 1"), want);
	/* b's root is where it was placed, a copy's length away */
	assert_near(atof(q1(p, "SELECT json_extract(b_state, '$.pose[0]') - "
			    "json_extract(a_state, '$.pose[0]') FROM contacts "
			    "ORDER BY t LIMIT 1")), len - 0.01, 0.01);
	/* every onset follows a step apart: no two rows of a pair 2 ms apart */
	assert_int_equal(q1l(p, "SELECT count(*) FROM contacts c JOIN contacts d "
			     "ON d.a_life = c.a_life AND d.b_life = c.b_life AND "
			     "d.t > c.t AND d.t < c.t + 0.0039"), 0);
	oyk_biosphere_free(b);
}

static void a_write_failure_stops_the_recording_once(void **state)
{
	(void)state;
	char err[600];
	const char *p = path_of("gone.rec");
	struct oyk_worldrec *w = oyk_worldrec_open(p, &ses60, err, sizeof err);
	assert_non_null(w);
	struct oyk_biosphere *b = world(2, 0.2, 3);
	oyk_worldrec_attach(w, b);
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	char wal[160];
	snprintf(wal, sizeof wal, "%s-wal", p);
	assert_int_equal(unlink(p), 0);
	unlink(wal);
	double now = 0;
	run_for(b, &now, 0.1);
	assert_int_equal(oyk_worldrec_check(w, err, sizeof err), 0);
	run_for(b, &now, 0.2); /* the first despawn: a write */
	assert_int_equal(oyk_worldrec_check(w, err, sizeof err), -1);
	char want[300];
	snprintf(want, sizeof want, "cannot write '%s': it was removed or "
		 "replaced", p);
	assert_string_equal(err, want);
	/* said once; the World goes on, recording nothing */
	assert_int_equal(oyk_worldrec_check(w, err, sizeof err), 0);
	run_for(b, &now, 0.5);
	assert_int_equal(oyk_biosphere_count(b), 2);
	assert_true(oyk_biosphere_time(b) == 0.8);
	assert_int_equal(oyk_worldrec_stop(w, err, sizeof err), 0);
	oyk_worldrec_close(w);
	oyk_biosphere_free(b);
}

static void the_world_is_the_same_recorded_or_not(void **state)
{
	(void)state;
	char err[600];
	struct oyk_biosphere *b[2];
	struct oyk_worldrec *w = oyk_worldrec_open(path_of("same.rec"), &ses60,
						   err, sizeof err);
	assert_non_null(w);
	struct oyk_rng r[2];
	for (int k = 0; k < 2; k++) {
		oyk_rng_seed(&r[k], 21);
		struct oyk_biosphere_opts o = {
			.residents = 6, .age_out = 0.7, .rng = &r[k],
			.id_rng = &r[k],
		};
		b[k] = oyk_biosphere_new(&o, err, sizeof err);
		assert_non_null(b[k]);
	}
	oyk_worldrec_attach(w, b[1]);
	for (int k = 0; k < 2; k++) {
		double now = 0;
		assert_int_equal(oyk_biosphere_fill(b[k], 0.0, err, sizeof err), 0);
		run_for(b[k], &now, 2.0);
	}
	const mjModel *m = oyk_biosphere_model(b[0]);
	const mjData *d0 = oyk_biosphere_data(b[0]), *d1 = oyk_biosphere_data(b[1]);
	assert_int_equal(m->nq, oyk_biosphere_model(b[1])->nq);
	assert_memory_equal(d0->qpos, d1->qpos, m->nq * sizeof *d0->qpos);
	assert_memory_equal(d0->qvel, d1->qvel, m->nv * sizeof *d0->qvel);
	assert_memory_equal(d0->ctrl, d1->ctrl, m->nu * sizeof *d0->ctrl);
	assert_int_equal(oyk_worldrec_stop(w, err, sizeof err), 0);
	oyk_worldrec_close(w);
	/* 6 residents aged out twice, and 6 stopped */
	assert_int_equal(q1l(path_of("same.rec"), "SELECT count(*) FROM episodes"),
			 18);
	for (int k = 0; k < 2; k++)
		oyk_biosphere_free(b[k]);
}

static void undone_steps_are_forgotten(void **state)
{
	(void)state;
	char err[600];
	const char *p = path_of("undo.rec");
	struct oyk_worldrec_session s = ses60;
	s.hz = 500;
	struct oyk_worldrec *w = oyk_worldrec_open(p, &s, err, sizeof err);
	assert_non_null(w);
	struct oyk_biosphere *b = world(3, 0, 4);
	oyk_worldrec_attach(w, b);
	assert_int_equal(oyk_biosphere_fill(b, 0.0, err, sizeof err), 0);
	double now = 0;
	run_for(b, &now, 0.33);
	/* a test may do what no caller should: break the state */
	const struct oyk_resident *r = oyk_biosphere_resident(b, 1);
	mjData *d = (mjData *)oyk_biosphere_data(b);
	d->qvel[r->dof + 3] = NAN;
	run_for(b, &now, 0.002);
	long back = oyk_biosphere_steps(b);
	assert_true(back < 166);
	run_for(b, &now, 0.1);
	assert_int_equal(oyk_worldrec_stop(w, err, sizeof err), 0);
	oyk_worldrec_close(w);
	/* the culprit ends where the World went back to, without a last
	 * sample from the bad state */
	assert_string_equal(q1(p, "SELECT end_reason FROM episodes WHERE life = 2"),
			    "rebuild_failed");
	struct oyk_traj t = { 0 };
	episode_get(p, 2, &t);
	assert_int_equal(t.step[t.n - 1], back);
	assert_int_equal(t.n, back + 1);
	/* the others: one sample per step, none twice, to the end */
	episode_get(p, 1, &t);
	assert_int_equal(t.n, back + 50 + 1);
	for (long k = 0; k < t.n; k++)
		assert_int_equal(t.step[k], k);
	for (long k = 0; k < t.n * (t.n_joints + 3); k++)
		assert_true(isfinite(t.obs[k]));
	oyk_traj_free(&t);
	oyk_biosphere_free(b);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(the_file_is_made_and_a_foreign_one_refused),
		cmocka_unit_test(an_episode_is_written_and_read_back),
		cmocka_unit_test(onsets_are_new_pairs_only),
		cmocka_unit_test(contacts_between_residents),
		cmocka_unit_test(a_write_failure_stops_the_recording_once),
		cmocka_unit_test(the_world_is_the_same_recorded_or_not),
		cmocka_unit_test(undone_steps_are_forgotten),
	};
	return cmocka_run_group_tests_name("worldrec", tests, setup, teardown);
}
