/* trajectory: recording an evaluation, the blob round trip, the hash, and
 * damaged blobs; the pool's recording and its db row. */
#include <mujoco/mujoco.h>

#include "helpers.h"

static void record(struct oyk_traj *t, struct oyk_traj_record *rec,
		   const struct oyk_genome *g, double duration, int hz)
{
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_result res;
	char err[300];
	assert_int_equal(oyk_traj_eval(ev, g, duration, 0, hz, t, rec, &res, err,
				       sizeof err), 0);
	assert_true(rec == NULL || rec->fitness == res.fitness);
	oyk_evaluator_free(ev);
}

static void samples_follow_the_rule(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_traj t = { 0 };
	struct oyk_traj_record rec = { 0 };
	record(&t, &rec, &g, 0, 60);
	int nj = oyk_genome_joints(&g);
	assert_int_equal(t.n_joints, nj);
	assert_int_equal(t.n, 901); /* 0, 1/60 s, ..., 15 s */
	assert_int_equal(t.step[0], 0);
	assert_int_equal(t.step[1], 9);  /* ceil(500 / 60) */
	assert_int_equal(t.step[60], 500);
	assert_int_equal(t.step[900], 7500);
	assert_true(t.timestep == 0.002);
	assert_true(t.fso[0] == 0.0);
	/* the evaluation's own fitness closes the episode */
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_result plain;
	char err[300];
	assert_int_equal(oyk_eval_run(ev, &g, NULL, &plain, err, sizeof err), 0);
	assert_true(t.fso[900] == plain.fitness);
	assert_true(rec.fitness == plain.fitness);
	/* act is the brain's answer to obs */
	double obs[OYK_IN_MAX], act[OYK_JOINT_MAX];
	for (int k = 0; k < nj + 3; k++)
		obs[k] = t.obs[300 * (nj + 3) + k];
	oyk_brain_act(&g, obs, act);
	for (int k = 0; k < nj; k++)
		assert_near(t.act[300 * nj + k], act[k], 1e-5);
	/* the start pose: spawn height, upright */
	assert_true(t.pose[0] == 0.0f && t.pose[1] == 0.0f);
	assert_near(t.pose[2], oyk_spawn_z(&g), 1e-6);
	assert_true(t.pose[3] == 1.0f);
	assert_int_equal(rec.n_samples, 901);
	assert_int_equal(rec.hz, 60);
	oyk_evaluator_free(ev);
	oyk_buf_free(&rec.blob);
	oyk_traj_free(&t);
}

static void blob_round_trip_and_hash(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_traj t = { 0 }, back = { 0 };
	struct oyk_traj_record rec = { 0 }, again = { 0 };
	record(&t, &rec, &g, 2, 500);
	assert_int_equal(t.n, 1001);
	assert_memory_equal(rec.blob.data, "OYKT\x01\x01\0\0", 8);
	char hex[65], err[300];
	assert_int_equal(oyk_traj_decode(&back, rec.blob.data, rec.blob.len, hex,
					 err, sizeof err), 0);
	assert_string_equal(hex, rec.sha256);
	assert_int_equal(back.n, t.n);
	assert_int_equal(back.n_joints, t.n_joints);
	assert_int_equal(back.hz, 500);
	assert_true(back.timestep == t.timestep);
	int nj = t.n_joints;
	assert_memory_equal(back.step, t.step, t.n * sizeof *t.step);
	assert_memory_equal(back.fso, t.fso, t.n * sizeof *t.fso);
	assert_memory_equal(back.obs, t.obs, t.n * (nj + 3) * sizeof *t.obs);
	assert_memory_equal(back.act, t.act, t.n * nj * sizeof *t.act);
	assert_memory_equal(back.pose, t.pose, t.n * OYK_TRAJ_POSE * sizeof *t.pose);
	/* compressed: well under the raw size */
	size_t raw = 20 + t.n * (4 + 8 + 4 * (2 * nj + 3) + 4 * OYK_TRAJ_POSE);
	assert_true(rec.blob.len < raw * 3 / 4);
	/* the same evaluation, the same hash; one float changed, another */
	record(&back, &again, &g, 2, 500);
	assert_string_equal(again.sha256, rec.sha256);
	back.obs[100] = nextafterf(back.obs[100], 10.0f);
	oyk_traj_hash(&back, hex);
	assert_string_not_equal(hex, rec.sha256);
	/* a different rate is a different trajectory */
	record(&back, &again, &g, 2, 250);
	assert_string_not_equal(again.sha256, rec.sha256);
	oyk_buf_free(&rec.blob);
	oyk_buf_free(&again.blob);
	oyk_traj_free(&t);
	oyk_traj_free(&back);
}

static void damaged_blobs_are_refused(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_traj t = { 0 };
	struct oyk_traj_record rec = { 0 };
	record(&t, &rec, &g, 1, 60);
	char hex[65], err[300];
	char *b = malloc(rec.blob.len);
	memcpy(b, rec.blob.data, rec.blob.len);
	b[0] = 'X';
	assert_int_equal(oyk_traj_decode(&t, b, rec.blob.len, hex, err,
					 sizeof err), -1);
	assert_string_equal(err, "not a trajectory blob");
	memcpy(b, rec.blob.data, rec.blob.len);
	b[4] = 2;
	assert_int_equal(oyk_traj_decode(&t, b, rec.blob.len, hex, err,
					 sizeof err), -1);
	assert_non_null(strstr(err, "version 2"));
	memcpy(b, rec.blob.data, rec.blob.len);
	b[rec.blob.len / 2] ^= 0x55;
	assert_int_equal(oyk_traj_decode(&t, b, rec.blob.len, hex, err,
					 sizeof err), -1);
	assert_non_null(strstr(err, "damaged"));
	assert_int_equal(oyk_traj_decode(&t, rec.blob.data, rec.blob.len - 9,
					 hex, err, sizeof err), -1);
	assert_int_equal(oyk_traj_decode(&t, rec.blob.data, 5, hex, err,
					 sizeof err), -1);
	/* a wrong length in the header */
	memcpy(b, rec.blob.data, rec.blob.len);
	b[8] ^= 4;
	assert_int_equal(oyk_traj_decode(&t, b, rec.blob.len, hex, err,
					 sizeof err), -1);
	free(b);
	oyk_buf_free(&rec.blob);
	oyk_traj_free(&t);
}

static void a_fall_ends_the_episode(void **state)
{
	(void)state;
	/* a root of half-height 0.10 rests below the 0.10 line (contact
	 * penetration, oyk(7)), so the episode ends early by construction:
	 * its last sample is the step it ended on, with the halved fitness
	 * (every segment that flat, so none props the root up) */
	struct oyk_genome g;
	fixture_genome(&g);
	for (int k = 0; k < g.n_segments; k++)
		g.seg[k].size[2] = 0.10;
	struct oyk_traj t = { 0 };
	struct oyk_traj_record rec = { 0 };
	record(&t, &rec, &g, 0, 60);
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_result res;
	char err[300];
	assert_int_equal(oyk_eval_run(ev, &g, NULL, &res, err, sizeof err), 0);
	assert_true(res.fell);
	assert_int_equal(t.step[t.n - 1], res.steps);
	assert_true(t.fso[t.n - 1] == res.fitness);
	assert_true(t.pose[(t.n - 1) * OYK_TRAJ_POSE + 2] < 0.10f);
	oyk_evaluator_free(ev);
	oyk_buf_free(&rec.blob);
	oyk_traj_free(&t);
}

static void pool_records_and_db_keeps_it(void **state)
{
	(void)state;
	char dir[64], path[128], err[400];
	temp_dir_make(dir, "traj");
	snprintf(path, sizeof path, "%s/t.db", dir);
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_eval_opts eo = { 1.0, 0, NULL, NULL, 0, 0 };
	struct oyk_pool *p = oyk_pool_new(2, &eo, err, sizeof err);
	assert_non_null(p);
	oyk_pool_record(p, 30);
	assert_int_equal(oyk_pool_submit(p, &g, NULL), 0);
	oyk_pool_record(p, 0);
	assert_int_equal(oyk_pool_submit(p, &g, NULL), 0);
	static struct oyk_pool_item a, b;
	assert_int_equal(oyk_pool_collect(p, &a, 1), 1);
	assert_int_equal(oyk_pool_collect(p, &b, 1), 1);
	assert_int_equal(a.rc, 0);
	assert_non_null(a.traj.blob.data);
	assert_int_equal(a.traj.n_samples, 31);
	assert_int_equal(a.traj.hz, 30);
	assert_null(b.traj.blob.data); /* recording was off for it */
	assert_true(a.g.fitness == b.g.fitness);
	/* an item recorded but never collected is freed with the pool */
	oyk_pool_record(p, 60);
	assert_int_equal(oyk_pool_submit(p, &g, NULL), 0);
	oyk_pool_free(p);

	struct oyk_db *db = oyk_db_open(path, 0, err, sizeof err);
	assert_non_null(db);
	int64_t run = oyk_db_run_create(db, 1, 1, 1.0, 0, 0, err, sizeof err);
	assert_true(run > 0);
	struct oyk_lineage l = { "", "0-x", 0 };
	memcpy(l.root_id, g.id, sizeof l.root_id);
	g.fitness = a.g.fitness;
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	assert_int_equal(oyk_db_genome_insert(db, run, &g, &l, 0, err, sizeof err), 0);
	assert_int_equal(oyk_db_trajectory_insert(db, run, 0, g.id, &a.traj, err,
						  sizeof err), 0);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	struct oyk_traj t = { 0 };
	struct oyk_traj_info info;
	assert_int_equal(oyk_db_trajectory_get(db, g.id, &t, &info, err,
					       sizeof err), 1);
	assert_int_equal(t.n, 31);
	assert_string_equal(info.sha256, a.traj.sha256);
	assert_string_equal(info.content_sha256, a.traj.sha256);
	assert_true(info.fitness == a.g.fitness);
	assert_true(info.traj_fitness == a.g.fitness);
	assert_int_equal(info.hz, 30);
	assert_int_equal(oyk_db_trajectory_get(db, "fedcba9876543210fedcba9876543210",
					       &t, &info, err, sizeof err), 0);
	oyk_traj_free(&t);
	oyk_buf_free(&a.traj.blob);
	oyk_db_close(db);
	temp_dir_remove(dir);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(samples_follow_the_rule),
		cmocka_unit_test(blob_round_trip_and_hash),
		cmocka_unit_test(damaged_blobs_are_refused),
		cmocka_unit_test(a_fall_ends_the_episode),
		cmocka_unit_test(pool_records_and_db_keeps_it),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
