/* mjcf: the text compiles, and the compiled model is what DESIGN.md pins. */
#include <mujoco/mujoco.h>

#include "helpers.h"

static mjModel *compile(const struct oyk_buf *b)
{
	char err[600];
	mjModel *m = oyk_sim_compile(b->data, b->len, err, sizeof err);
	if (!m)
		fail_msg("%s", err);
	return m;
}

static void creature_model_is_pinned(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_mjcf_creature(&b, &g, 0);
	assert_non_null(strstr(b.data, "<compiler angle=\"radian\"/>"));
	mjModel *m = compile(&b);
	assert_near(m->opt.timestep, 0.002, 0);
	assert_int_equal(m->nbody, 5);
	assert_int_equal(m->njnt, 4);
	assert_int_equal(m->nu, 3);
	assert_int_equal(m->nsensor, 4);
	assert_int_equal(m->nsensordata, 6);
	assert_int_equal(m->ngeom, 5);
	/* seg_0: free joint at (0, 0, Σ size[2] + 0.4) */
	int b0 = mj_name2id(m, mjOBJ_BODY, "seg_0");
	assert_int_equal(b0, 1);
	assert_near(m->body_pos[3 * b0 + 2], 0.15 + 0.12 + 0.2 + 0.15 + 0.4, 1e-15);
	assert_int_equal(m->jnt_type[0], mjJNT_FREE);
	assert_int_equal(m->jnt_bodyid[0], b0);
	/* children: at parent.size[0] + child.size[0] along x, hinge at the
	 * parent's +X face, axis from the genome, ±1.57 rad */
	const double sx[4] = { 0.25, 0.2, 0.3, 0.15 };
	const int axis[4] = { -1, 1, 0, 2 };
	for (int k = 1; k < 4; k++) {
		char name[16];
		snprintf(name, sizeof name, "seg_%d", k);
		int id = mj_name2id(m, mjOBJ_BODY, name);
		assert_int_equal(id, k + 1);
		assert_int_equal(m->body_parentid[id], k);
		assert_near(m->body_pos[3 * id], sx[k - 1] + sx[k], 1e-15);
		assert_near(m->body_pos[3 * id + 1], 0, 0);
		assert_near(m->body_pos[3 * id + 2], 0, 0);
		int j = m->body_jntadr[id];
		assert_int_equal(m->jnt_type[j], mjJNT_HINGE);
		assert_near(m->jnt_pos[3 * j], -sx[k], 1e-15);
		for (int a = 0; a < 3; a++)
			assert_near(m->jnt_axis[3 * j + a], a == axis[k], 0);
		assert_int_equal(m->jnt_limited[j], 1);
		assert_near(m->jnt_range[2 * j], -1.57, 1e-15);
		assert_near(m->jnt_range[2 * j + 1], 1.57, 1e-15);
		/* geom: a box on the body origin with the genome's half-extents */
		int gid = m->body_geomadr[id];
		assert_int_equal(m->geom_type[gid], mjGEOM_BOX);
		for (int a = 0; a < 3; a++) {
			assert_near(m->geom_pos[3 * gid + a], 0, 0);
			assert_near(m->geom_size[3 * gid + a], g.seg[k].size[a], 0);
		}
		/* motor k-1 drives joint k, gear 8, ctrl in [-1, 1] */
		int u = k - 1;
		assert_int_equal(m->actuator_trnid[2 * u], j);
		assert_near(m->actuator_gear[6 * u], 8, 0);
		assert_int_equal(m->actuator_ctrllimited[u], 1);
		assert_near(m->actuator_ctrlrange[2 * u], -1, 0);
		assert_near(m->actuator_ctrlrange[2 * u + 1], 1, 0);
		/* sensors: jointpos per hinge in chain order, then framelinvel */
		assert_int_equal(m->sensor_type[u], mjSENS_JOINTPOS);
		assert_int_equal(m->sensor_objid[u], j);
		assert_int_equal(m->sensor_adr[u], u);
	}
	assert_int_equal(m->sensor_type[3], mjSENS_FRAMELINVEL);
	assert_int_equal(m->sensor_objid[3], b0);
	assert_int_equal(m->sensor_adr[3], 3);
	/* MuJoCo's default friction; the pinned density, 100 kg/m³ */
	assert_near(m->geom_friction[3], 1.0, 0);
	assert_near(m->body_mass[b0], 100 * 8 * 0.25 * 0.2 * 0.15, 1e-12);
	/* the floor */
	assert_int_equal(m->geom_type[0], mjGEOM_PLANE);
	mj_deleteModel(m);
	oyk_buf_free(&b);
}

/* Every body's mass is density × its box's volume, as MuJoCo compiled it. */
static void masses_follow_the_density(void **state)
{
	(void)state;
	struct oyk_genome g;
	struct oyk_rng r;
	char err[256];
	oyk_rng_seed(&r, 11);
	const double rho[] = { OYK_DENSITY, OYK_DENSITY_LEGACY, 250 };
	for (int t = 0; t < 8; t++) {
		if (t == 0)
			fixture_genome(&g);
		else
			assert_int_equal(oyk_genome_random(&g, &r, 0, &r, err,
							   sizeof err), 0);
		for (int k = 0; k < 3; k++) {
			struct oyk_buf b = OYK_BUF_INIT;
			oyk_mjcf_creature(&b, &g, rho[k]);
			mjModel *m = compile(&b);
			assert_int_equal(m->nbody, g.n_segments + 1);
			for (int s = 0; s < g.n_segments; s++) {
				const double *h = g.seg[s].size;
				double v = 8 * h[0] * h[1] * h[2];
				assert_near(m->body_mass[s + 1], rho[k] * v,
					    1e-12 * rho[k]);
			}
			mj_deleteModel(m);
			oyk_buf_free(&b);
		}
	}
	/* 0 is the pinned density */
	struct oyk_buf a = OYK_BUF_INIT, b = OYK_BUF_INIT;
	oyk_mjcf_creature(&a, &g, 0);
	oyk_mjcf_creature(&b, &g, OYK_DENSITY);
	assert_string_equal(a.data, b.data);
	oyk_buf_free(&a);
	oyk_buf_free(&b);
}

/* A world holds creatures of runs with different physics: each keeps its
 * own density. */
static void a_world_of_two_densities(void **state)
{
	(void)state;
	struct oyk_genome g[2];
	fixture_genome(&g[0]);
	fixture_genome(&g[1]);
	struct oyk_pose poses[2] = { { 1, 2, 0 }, { -3, 4, 1 } };
	const double rho[2] = { OYK_DENSITY_LEGACY, OYK_DENSITY };
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_mjcf_world(&b, g, poses, rho, 2);
	mjModel *m = compile(&b);
	for (int i = 0; i < 2; i++)
		for (int s = 0; s < g[i].n_segments; s++) {
			char name[32];
			snprintf(name, sizeof name, "c%d_seg_%d", i, s);
			int id = mj_name2id(m, mjOBJ_BODY, name);
			assert_true(id > 0);
			const double *h = g[i].seg[s].size;
			assert_near(m->body_mass[id], rho[i] * 8 * h[0] * h[1] * h[2],
				    1e-12 * rho[i]);
		}
	mj_deleteModel(m);
	/* NULL densities: every creature at the pinned one */
	oyk_buf_reset(&b);
	oyk_mjcf_world(&b, g, poses, NULL, 2);
	m = compile(&b);
	int id = mj_name2id(m, mjOBJ_BODY, "c1_seg_0");
	assert_near(m->body_mass[id], OYK_DENSITY * 8 * 0.25 * 0.2 * 0.15, 1e-12);
	mj_deleteModel(m);
	oyk_buf_free(&b);
}

static void world_prefixes_and_poses(void **state)
{
	(void)state;
	struct oyk_genome g[3];
	struct oyk_rng r;
	oyk_rng_seed(&r, 2);
	char err[256];
	fixture_genome(&g[0]);
	oyk_genome_random(&g[1], &r, 6, &r, err, sizeof err);
	oyk_genome_random(&g[2], &r, 3, &r, err, sizeof err);
	struct oyk_pose poses[3] = { { 1, 2, 0 }, { -3, 4, M_PI / 2 }, { 0, -5, 1 } };
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_mjcf_world(&b, g, poses, NULL, 3);
	mjModel *m = compile(&b);
	assert_int_equal(m->nbody, 1 + 4 + 6 + 3);
	assert_int_equal(m->nu, 3 + 5 + 2);
	assert_int_equal(m->nsensordata, 6 + 8 + 5);
	for (int i = 0; i < 3; i++) {
		char name[32];
		snprintf(name, sizeof name, "c%d_seg_0", i);
		int id = mj_name2id(m, mjOBJ_BODY, name);
		assert_true(id > 0);
		assert_near(m->body_pos[3 * id], poses[i].x, 0);
		assert_near(m->body_pos[3 * id + 1], poses[i].y, 0);
		assert_near(m->body_pos[3 * id + 2], oyk_spawn_z(&g[i]), 1e-15);
		assert_near(m->body_quat[4 * id], cos(poses[i].yaw / 2), 1e-15);
		assert_near(m->body_quat[4 * id + 3], sin(poses[i].yaw / 2), 1e-15);
		snprintf(name, sizeof name, "c%d_motor_1", i);
		assert_true(mj_name2id(m, mjOBJ_ACTUATOR, name) >= 0);
		snprintf(name, sizeof name, "c%d_root_linvel", i);
		assert_true(mj_name2id(m, mjOBJ_SENSOR, name) >= 0);
	}
	assert_int_equal(mj_name2id(m, mjOBJ_BODY, "seg_0"), -1);
	/* each creature's sensors are contiguous: its joints, then its root */
	assert_int_equal(m->sensor_type[3], mjSENS_FRAMELINVEL);
	assert_int_equal(m->sensor_type[4], mjSENS_JOINTPOS);
	mj_deleteModel(m);
	oyk_buf_free(&b);
}

static void mjcf_is_deterministic(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	struct oyk_buf a = OYK_BUF_INIT, b = OYK_BUF_INIT;
	oyk_mjcf_creature(&a, &g, 0);
	oyk_mjcf_creature(&b, &g, 0);
	assert_string_equal(a.data, b.data);
	size_t n;
	char *want = fixture("g4.xml", &n);
	/* the golden file, reviewed by hand once; fixture() drops the final
	 * newline */
	assert_int_equal(a.len, n + 1);
	assert_memory_equal(a.data, want, n);
	free(want);
	oyk_buf_free(&a);
	oyk_buf_free(&b);
}

static void spawn_poses(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 3);
	for (int i = 0; i < 1000; i++) {
		struct oyk_pose p;
		oyk_pose_random(&p, &r);
		assert_true(fabs(p.x) <= OYK_SPAWN_RANGE && fabs(p.y) <= OYK_SPAWN_RANGE);
		assert_true(p.yaw >= 0 && p.yaw < 2 * M_PI);
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(creature_model_is_pinned),
		cmocka_unit_test(masses_follow_the_density),
		cmocka_unit_test(a_world_of_two_densities),
		cmocka_unit_test(world_prefixes_and_poses),
		cmocka_unit_test(mjcf_is_deterministic),
		cmocka_unit_test(spawn_poses),
	};
	return cmocka_run_group_tests_name("mjcf", tests, NULL, NULL);
}
