/* trajectory: recording an evaluation, the blob round trip, the hash, and
 * damaged blobs; the pool's recording and its db row; a recorded
 * episode posed again by forward kinematics. */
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

/* frames of an evaluation, as oyk-eval --frames prints them */
struct printed {
	const struct oyk_genome *g;
	json_t *frames;
};

static int print_sample(void *ctx, const struct oyk_eval_sample *s)
{
	struct printed *pr = ctx;
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_frame_print(&b, pr->g, NULL, s);
	json_array_append_new(pr->frames, json_loadb(b.data, b.len, 0, NULL));
	oyk_buf_free(&b);
	return 0;
}

/* the largest difference between two frames' segment poses */
static double pose_gap(json_t *a, json_t *b)
{
	double gap = 0;
	json_t *ba = json_object_get(a, "bodies"), *bb = json_object_get(b, "bodies");
	assert_int_equal(json_array_size(ba), json_array_size(bb));
	for (size_t i = 0; i < json_array_size(ba); i++)
		for (int f = 0; f < 2; f++) {
			const char *key = f ? "quat" : "pos";
			json_t *va = json_object_get(json_array_get(ba, i), key);
			json_t *vb = json_object_get(json_array_get(bb, i), key);
			for (size_t k = 0; k < json_array_size(va); k++) {
				double d = fabs(json_number_value(json_array_get(va, k)) -
						json_number_value(json_array_get(vb, k)));
				gap = d > gap ? d : gap;
			}
		}
	return gap;
}

static void poser_matches_the_simulation(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_traj t = { 0 };
	record(&t, NULL, &g, 0, 20);
	struct printed pr = { &g, json_array() };
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_eval_opts o = { 0, 20, print_sample, &pr, 0, 0 };
	struct oyk_eval_result res;
	char err[300];
	assert_int_equal(oyk_eval_run(ev, &g, &o, &res, err, sizeof err), 0);
	assert_int_equal(json_array_size(pr.frames), t.n);
	struct oyk_traj_poser *p = oyk_traj_poser_new(&g, err, sizeof err);
	assert_non_null(p);
	struct oyk_buf b = OYK_BUF_INIT;
	double worst = 0, sum = 0;
	for (long i = 0; i < t.n; i++) {
		oyk_buf_reset(&b);
		assert_int_equal(oyk_traj_frame(p, &t, t.step[i] * t.timestep,
						i == t.n - 1, &b, err, sizeof err), 0);
		json_t *f = json_loadb(b.data, b.len, 0, NULL);
		assert_non_null(f);
		json_t *sim = json_array_get(pr.frames, (size_t)i);
		double gap = pose_gap(f, sim);
		worst = gap > worst ? gap : worst;
		sum += gap;
		assert_true(json_number_value(json_object_get(f, "t")) ==
			    json_number_value(json_object_get(sim, "t")));
		json_decref(f);
	}
	/* a sample's root pose is the state after its step, its joint
	 * angles what the controller read before it (and the simulation's
	 * frames show the state before it): they differ by one 2 ms step of
	 * motion, most while the body drops at the start; a wrong chain
	 * would be off by tenths */
	assert_true(worst < 0.02);
	assert_true(sum / t.n < 1e-3);
	/* the last frame carries the fitness itself */
	json_t *last = json_loadb(b.data, b.len, 0, NULL);
	assert_true(json_real_value(json_object_get(last, "fitness_so_far")) ==
		    res.fitness);
	json_decref(last);
	/* between two samples: the root between theirs */
	double mid = (t.step[100] + t.step[101]) * t.timestep / 2;
	oyk_buf_reset(&b);
	assert_int_equal(oyk_traj_frame(p, &t, mid, 0, &b, err, sizeof err), 0);
	json_t *f = json_loadb(b.data, b.len, 0, NULL);
	double x = json_number_value(json_array_get(json_object_get(
		json_array_get(json_object_get(f, "bodies"), 0), "pos"), 0));
	double xa = t.pose[100 * OYK_TRAJ_POSE], xb = t.pose[101 * OYK_TRAJ_POSE];
	assert_near(x, (xa + xb) / 2, 2e-4);
	json_decref(f);
	/* another genome's trajectory is refused */
	struct oyk_traj other = { 0 };
	oyk_traj_init(&other, t.n_joints + 1, 20, 0.002);
	double z[OYK_IN_MAX] = { 0 };
	assert_int_equal(oyk_traj_add(&other, 0, 0, z, z, z), 0);
	assert_int_equal(oyk_traj_frame(p, &other, 0, 0, &b, err, sizeof err), -1);
	assert_non_null(strstr(err, "joints"));
	oyk_traj_free(&other);
	oyk_buf_free(&b);
	oyk_traj_poser_free(p);
	json_decref(pr.frames);
	oyk_evaluator_free(ev);
	oyk_traj_free(&t);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(samples_follow_the_rule),
		cmocka_unit_test(blob_round_trip_and_hash),
		cmocka_unit_test(damaged_blobs_are_refused),
		cmocka_unit_test(a_fall_ends_the_episode),
		cmocka_unit_test(poser_matches_the_simulation),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
