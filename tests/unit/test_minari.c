/* minari: a record's trajectories as a Minari dataset, read back value by
 * value with the HDF5 C API; the joint-count choice, damaged blobs, an
 * existing dataset, bad ids, and that a failure leaves nothing. */
#include <hdf5.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include "helpers.h"

static char dir[64];

/* The record: run 1 (seed past int64) with A (3 joints, walks the whole
 * second), B (3 joints, falls at once), C (2 joints) and D (3 joints,
 * its blob later damaged); run 2 (seed 7) with E (3 joints). */
enum { A, B, C, D, E, N_G };
static struct oyk_genome g[N_G];
static struct oyk_traj t[N_G];
static const uint64_t seed1 = UINT64_MAX - 1;
static const double duration = 1.0;
static char dbpath[128];

static void put(struct oyk_db *db, int64_t run, long gen, int i)
{
	char err[400];
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_traj_record rec = { 0 };
	struct oyk_eval_result res;
	assert_int_equal(oyk_traj_eval(ev, &g[i], duration, 0, 30, &t[i], &rec,
				       &res, err, sizeof err), 0);
	oyk_evaluator_free(ev);
	g[i].fitness = res.fitness;
	g[i].has_fitness = 1;
	struct oyk_lineage l = { "", "", gen };
	memcpy(l.root_id, g[i].id, sizeof l.root_id);
	oyk_lineage_label(l.label, 0, g[i].id);
	assert_int_equal(oyk_db_genome_insert(db, run, &g[i], &l, 0, err,
					      sizeof err), 0);
	assert_int_equal(oyk_db_trajectory_insert(db, run, gen, g[i].id, &rec,
						  err, sizeof err), 0);
	oyk_buf_free(&rec.blob);
}

static int setup(void **state)
{
	(void)state;
	char err[400];
	temp_dir_make(dir, "minari");
	snprintf(dbpath, sizeof dbpath, "%s/r.db", dir);
	fixture_genome(&g[A]);
	g[B] = g[A];
	for (int k = 0; k < g[B].n_segments; k++)
		g[B].seg[k].size[2] = 0.10; /* rests below 0.10 m: falls */
	g[D] = g[A];
	g[D].seg[1].size[0] += 0.05;
	g[E] = g[A];
	g[E].seg[2].size[1] += 0.05;
	struct oyk_rng r;
	oyk_rng_seed(&r, 11);
	assert_int_equal(oyk_genome_random(&g[C], &r, 3, NULL, err, sizeof err), 0);
	for (int i = 0; i < N_G; i++)
		if (i != C)
			snprintf(g[i].id, sizeof g[i].id, "%08x%024x", 0xabc0 + i, i);
	assert_int_equal(oyk_genome_joints(&g[A]), 3);
	assert_int_equal(oyk_genome_joints(&g[C]), 2);

	struct oyk_db *db = oyk_db_open(dbpath, 0, err, sizeof err);
	assert_non_null(db);
	int64_t run1 = oyk_db_run_create(db, seed1, 2, duration, 0, 0, err, sizeof err);
	int64_t run2 = oyk_db_run_create(db, 7, 2, duration, 0, 0, err, sizeof err);
	assert_int_equal(run1, 1);
	assert_int_equal(run2, 2);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	put(db, run1, 0, A);
	put(db, run1, 0, B);
	put(db, run1, 0, C);
	put(db, run1, 1, D);
	put(db, run2, 0, E);
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	oyk_db_close(db);
	/* A walks to the end of its second, B falls within it */
	assert_int_equal(t[A].step[t[A].n - 1], 500);
	assert_true(t[B].step[t[B].n - 1] < 500);
	assert_true(g[D].fitness != g[A].fitness && g[E].fitness != g[A].fitness);
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	for (int i = 0; i < N_G; i++)
		oyk_traj_free(&t[i]);
	return temp_dir_remove(dir);
}

static struct oyk_db *open_ro(void)
{
	char err[400];
	struct oyk_db *db = oyk_db_open(dbpath, OYK_DB_READONLY, err, sizeof err);
	assert_non_null(db);
	return db;
}

static void sql(const char *q)
{
	sqlite3 *h;
	assert_int_equal(sqlite3_open(dbpath, &h), SQLITE_OK);
	assert_int_equal(sqlite3_exec(h, q, NULL, NULL, NULL), SQLITE_OK);
	sqlite3_close(h);
}

static int exists(const char *path)
{
	struct stat st;
	return lstat(path, &st) == 0;
}

struct warns {
	int n;
	char last[600];
};

static void on_warn(void *ctx, const char *msg)
{
	struct warns *w = ctx;
	w->n++;
	snprintf(w->last, sizeof w->last, "%s", msg);
}

/* ---- reading back ---- */

static void read_all(hid_t loc, const char *name, hid_t mtype, void *out,
		     int rank, hsize_t d0, hsize_t d1)
{
	hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
	assert_true(d >= 0);
	hid_t sp = H5Dget_space(d);
	hsize_t dims[2] = { 0, 0 };
	assert_int_equal(H5Sget_simple_extent_ndims(sp), rank);
	H5Sget_simple_extent_dims(sp, dims, NULL);
	assert_int_equal(dims[0], d0);
	if (rank == 2)
		assert_int_equal(dims[1], d1);
	H5Sclose(sp);
	assert_true(H5Dread(d, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, out) >= 0);
	H5Dclose(d);
}

static int64_t attr_int(hid_t loc, const char *name)
{
	int64_t v = -1;
	hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
	assert_true(a >= 0);
	hid_t ty = H5Aget_type(a);
	assert_int_equal(H5Tget_class(ty), H5T_INTEGER);
	H5Tclose(ty);
	assert_true(H5Aread(a, H5T_NATIVE_INT64, &v) >= 0);
	H5Aclose(a);
	return v;
}

static void attr_string(hid_t loc, const char *name, char *out, size_t outsz)
{
	hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
	assert_true(a >= 0);
	hid_t ty = H5Aget_type(a);
	assert_int_equal(H5Tget_class(ty), H5T_STRING);
	assert_true(H5Tis_variable_str(ty) > 0);
	assert_int_equal(H5Tget_cset(ty), H5T_CSET_UTF8);
	char *s = NULL;
	assert_true(H5Aread(a, ty, &s) >= 0);
	snprintf(out, outsz, "%s", s);
	H5free_memory(s);
	H5Tclose(ty);
	H5Aclose(a);
}

/* An enum over int8 of exactly FALSE = 0 and TRUE = 1, as h5py reads a
 * bool. */
static void bool_dataset(hid_t loc, const char *name, long n, int8_t *out)
{
	hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
	assert_true(d >= 0);
	hid_t ty = H5Dget_type(d);
	assert_int_equal(H5Tget_class(ty), H5T_ENUM);
	assert_int_equal(H5Tget_nmembers(ty), 2);
	hid_t base = H5Tget_super(ty);
	assert_true(H5Tequal(base, H5T_STD_I8LE) > 0);
	H5Tclose(base);
	for (unsigned k = 0; k < 2; k++) {
		char *nm = H5Tget_member_name(ty, k);
		int8_t v = -1;
		H5Tget_member_value(ty, k, &v);
		assert_string_equal(nm, v ? "TRUE" : "FALSE");
		assert_int_equal(v, (int)k);
		H5free_memory(nm);
	}
	H5Tclose(ty);
	H5Dclose(d);
	read_all(loc, name, H5T_NATIVE_INT8, out, 1, (hsize_t)n, 0);
}

static void check_episode(hid_t file, int i, const struct oyk_traj *tr,
			  const struct oyk_genome *gen, long generation,
			  int64_t run, int fell)
{
	char name[32];
	snprintf(name, sizeof name, "episode_%d", i);
	hid_t ep = H5Gopen2(file, name, H5P_DEFAULT);
	assert_true(ep >= 0);
	long n = tr->n, T = n - 1;
	int nj = tr->n_joints;
	assert_int_equal(attr_int(ep, "id"), i);
	assert_int_equal(attr_int(ep, "total_steps"), T);
	assert_int_equal(attr_int(ep, "generation"), generation);
	assert_int_equal(attr_int(ep, "run_id"), run);
	char s[64];
	attr_string(ep, "genome_id", s, sizeof s);
	assert_string_equal(s, gen->id);
	if (run == 1) { /* past int64: text */
		attr_string(ep, "seed", s, sizeof s);
		assert_string_equal(s, "18446744073709551614");
	} else {
		assert_int_equal(attr_int(ep, "seed"), 7);
	}

	float *f = calloc((size_t)n * (nj + 3 + OYK_TRAJ_POSE), sizeof *f);
	double *d = calloc((size_t)n, sizeof *d);
	int8_t *b = calloc((size_t)n, 1);
	read_all(ep, "observations", H5T_NATIVE_FLOAT, f, 2, (hsize_t)n,
		 (hsize_t)(nj + 3));
	assert_memory_equal(f, tr->obs, (size_t)n * (nj + 3) * sizeof *f);
	read_all(ep, "actions", H5T_NATIVE_FLOAT, f, 2, (hsize_t)T, (hsize_t)nj);
	assert_memory_equal(f, tr->act, (size_t)T * nj * sizeof *f);
	read_all(ep, "rewards", H5T_NATIVE_DOUBLE, d, 1, (hsize_t)T, 0);
	double sum = 0;
	for (long k = 0; k < T; k++) {
		assert_true(d[k] == tr->fso[k + 1] - tr->fso[k]);
		sum += d[k];
	}
	assert_near(sum, gen->fitness, 1e-12);
	bool_dataset(ep, "terminations", T, b);
	for (long k = 0; k < T; k++)
		assert_int_equal(b[k], k == T - 1 && fell);
	bool_dataset(ep, "truncations", T, b);
	for (long k = 0; k < T; k++)
		assert_int_equal(b[k], k == T - 1 && !fell);
	hid_t inf = H5Gopen2(ep, "infos", H5P_DEFAULT);
	assert_true(inf >= 0);
	read_all(inf, "t", H5T_NATIVE_DOUBLE, d, 1, (hsize_t)n, 0);
	for (long k = 0; k < n; k++)
		assert_true(d[k] == tr->step[k] * 0.002);
	read_all(inf, "fitness_so_far", H5T_NATIVE_DOUBLE, d, 1, (hsize_t)n, 0);
	assert_memory_equal(d, tr->fso, (size_t)n * sizeof *d);
	assert_true(d[n - 1] == gen->fitness);
	read_all(inf, "pose", H5T_NATIVE_FLOAT, f, 2, (hsize_t)n, OYK_TRAJ_POSE);
	assert_memory_equal(f, tr->pose, (size_t)n * OYK_TRAJ_POSE * sizeof *f);
	H5Gclose(inf);
	free(f);
	free(d);
	free(b);
	H5Gclose(ep);
}

static json_t *space(json_t *meta, const char *key, int n, double high)
{
	json_t *s = json_object_get(meta, key);
	/* a JSON string holding the serialized space, as Minari reads it */
	assert_true(json_is_string(s));
	json_t *sp = json_loads(json_string_value(s), 0, NULL);
	assert_non_null(sp);
	assert_string_equal(json_string_value(json_object_get(sp, "type")), "Box");
	assert_string_equal(json_string_value(json_object_get(sp, "dtype")), "float32");
	json_t *shape = json_object_get(sp, "shape");
	assert_int_equal(json_array_size(shape), 1);
	assert_int_equal(json_integer_value(json_array_get(shape, 0)), n);
	assert_int_equal(json_array_size(json_object_get(sp, "low")), n);
	assert_int_equal(json_array_size(json_object_get(sp, "high")), n);
	if (high > 0)
		assert_true(json_real_value(json_array_get(json_object_get(sp, "high"), 0)) ==
			    (double)(float)high);
	return sp;
}

/* ---- the tests ---- */

static void writes_one_joint_count_exactly(void **state)
{
	(void)state;
	char err[600], out[128], path[256];
	snprintf(out, sizeof out, "%s/out1", dir);
	struct oyk_db *db = open_ro();
	struct oyk_export_filter f = { 0 };
	f.joints = 3;
	struct oyk_minari_opts o = { 0 };
	o.dir = out;
	struct oyk_minari_report rep;
	int rc = oyk_minari_write(db, &f, &o, &rep, err, sizeof err);
	if (rc)
		fail_msg("%s", err);
	assert_int_equal(rep.status, OYK_MINARI_WRITTEN);
	assert_int_equal(rep.joints, 3);
	assert_string_equal(rep.dataset_id, "oykos/lab-j3-v0");
	snprintf(path, sizeof path, "%s/oykos/lab-j3-v0", out);
	assert_string_equal(rep.path, path);
	assert_int_equal(rep.episodes, 4);
	int64_t steps = (t[A].n - 1) + (t[B].n - 1) + (t[D].n - 1) + (t[E].n - 1);
	assert_int_equal(rep.steps, steps);
	assert_int_equal(rep.skipped, 0);
	assert_int_equal(rep.by_joints[3], 4);
	assert_int_equal(rep.by_joints[2], 1);
	/* nothing else beside it: the hidden folder went */
	snprintf(path, sizeof path, "%s/oykos", out);
	char cmd[300];
	snprintf(cmd, sizeof cmd, "test \"$(ls -A '%s')\" = lab-j3-v0", path);
	assert_int_equal(system(cmd), 0);

	snprintf(path, sizeof path, "%s/oykos/lab-j3-v0/data/main_data.hdf5", out);
	hid_t file = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
	assert_true(file >= 0);
	assert_int_equal(attr_int(file, "total_episodes"), 4);
	assert_int_equal(attr_int(file, "total_steps"), steps);
	H5G_info_t gi;
	assert_true(H5Gget_info(file, &gi) >= 0);
	assert_int_equal(gi.nlinks, 4); /* Minari counts the root's keys */
	check_episode(file, 0, &t[A], &g[A], 0, 1, 0);
	check_episode(file, 1, &t[B], &g[B], 0, 1, 1);
	check_episode(file, 2, &t[D], &g[D], 1, 1, 0);
	check_episode(file, 3, &t[E], &g[E], 0, 2, 0);
	H5Fclose(file);

	snprintf(path, sizeof path, "%s/oykos/lab-j3-v0/data/metadata.json", out);
	json_error_t je;
	json_t *meta = json_load_file(path, 0, &je);
	assert_non_null(meta);
	assert_int_equal(json_integer_value(json_object_get(meta, "total_episodes")), 4);
	assert_int_equal(json_integer_value(json_object_get(meta, "total_steps")), steps);
	assert_string_equal(json_string_value(json_object_get(meta, "dataset_id")),
			    "oykos/lab-j3-v0");
	assert_string_equal(json_string_value(json_object_get(meta, "data_format")), "hdf5");
	assert_string_equal(json_string_value(json_object_get(meta, "minari_version")),
			    "0.5.1");
	assert_true(json_is_null(json_object_get(meta, "env_spec")));
	assert_true(json_is_null(json_object_get(meta, "eval_env_spec")));
	assert_true(json_is_array(json_object_get(meta, "author")));
	assert_true(json_is_string(json_object_get(meta, "code_permalink")));
	assert_true(json_is_real(json_object_get(meta, "dataset_size")));
	/* the bounds hold the data: joints at ±1.57 or past it to the
	 * hundredth, velocity to the whole m/s */
	json_t *os = space(meta, "observation_space", 6, 0);
	float mj = 0, mv = 0;
	for (int i = 0; i < N_G; i++) {
		if (i == C)
			continue;
		for (long k = 0; k < t[i].n * 6; k++) {
			float a = fabsf(t[i].obs[k]);
			if (k % 6 < 3 && a > mj)
				mj = a;
			if (k % 6 >= 3 && a > mv)
				mv = a;
		}
	}
	json_t *hi = json_object_get(os, "high"), *lo = json_object_get(os, "low");
	double bj = json_real_value(json_array_get(hi, 0));
	double bv = json_real_value(json_array_get(hi, 5));
	assert_true(bj >= mj && bv >= mv);
	assert_true(bj == (double)(float)1.57 || bj < mj + 0.0100001);
	assert_true(bv == ceil(mv) || (mv < 1 && bv == 1.0));
	for (int k = 0; k < 6; k++) {
		double h = json_real_value(json_array_get(hi, k));
		assert_true(h == (k < 3 ? bj : bv));
		assert_true(json_real_value(json_array_get(lo, k)) == -h);
	}
	json_decref(os);
	json_t *as = space(meta, "action_space", 3, 1.0);
	assert_true(json_real_value(json_array_get(json_object_get(as, "low"), 2)) == -1.0);
	json_decref(as);
	json_t *runs = json_object_get(meta, "oyk_runs");
	assert_int_equal(json_array_size(runs), 2);
	assert_string_equal(json_string_value(json_object_get(json_array_get(runs, 0), "seed")),
			    "18446744073709551614");
	json_decref(meta);
	oyk_db_close(db);
}

static void filters_and_own_id(void **state)
{
	(void)state;
	char err[600], out[128], path[256];
	snprintf(out, sizeof out, "%s/out2", dir);
	struct oyk_db *db = open_ro();
	struct oyk_export_filter f = { 0 };
	/* one joint count left by the run filter: no --joints needed */
	assert_int_equal(oyk_export_filter_set(&f, "run", "2", err, sizeof err), 0);
	struct oyk_minari_opts o = { 0 };
	o.dir = out;
	o.dataset_id = "test/sub/mine-v12";
	struct oyk_minari_report rep;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), 0);
	assert_int_equal(rep.episodes, 1);
	assert_int_equal(rep.joints, 3);
	snprintf(path, sizeof path, "%s/test/sub/mine-v12/data/main_data.hdf5", out);
	hid_t file = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
	assert_true(file >= 0);
	check_episode(file, 0, &t[E], &g[E], 0, 2, 0);
	H5Fclose(file);
	/* generation is the run's: D alone was evaluated in generation 1 */
	f = (struct oyk_export_filter){ 0 };
	assert_int_equal(oyk_export_filter_set(&f, "generation", "1:", err, sizeof err), 0);
	o.dataset_id = "gen-v0";
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), 0);
	assert_int_equal(rep.episodes, 1);
	snprintf(path, sizeof path, "%s/gen-v0/data/main_data.hdf5", out);
	file = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
	check_episode(file, 0, &t[D], &g[D], 1, 1, 0);
	H5Fclose(file);
	/* the genome filter */
	f = (struct oyk_export_filter){ 0 };
	f.genome = g[C].id;
	o.dataset_id = NULL;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), 0);
	assert_string_equal(rep.dataset_id, "oykos/lab-j2-v0");
	assert_int_equal(rep.episodes, 1);
	assert_int_equal(rep.steps, t[C].n - 1);
	oyk_db_close(db);
}

static void refusals_leave_nothing(void **state)
{
	(void)state;
	char err[600], out[128], path[256], want[300];
	snprintf(out, sizeof out, "%s/out3", dir);
	struct oyk_db *db = open_ro();
	struct oyk_export_filter f = { 0 };
	struct oyk_minari_opts o = { 0 };
	o.dir = out;
	struct oyk_minari_report rep;
	/* two joint counts and no choice */
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), -1);
	assert_int_equal(rep.status, OYK_MINARI_MIXED);
	assert_string_equal(err, "trajectories of 2 and 3 joints");
	assert_int_equal(rep.by_joints[2], 1);
	assert_int_equal(rep.by_joints[3], 4);
	assert_false(exists(out));
	/* nothing selected */
	f.run = 9;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), -1);
	assert_int_equal(rep.status, OYK_MINARI_EMPTY);
	assert_string_equal(err, "no trajectories selected");
	f.run = 0;
	f.joints = 4;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), -1);
	assert_int_equal(rep.status, OYK_MINARI_EMPTY);
	assert_string_equal(err, "no trajectories of 4 joints selected (there "
			    "are of 2 and 3)");
	assert_false(exists(out));
	/* a bad id */
	f.joints = 3;
	o.dataset_id = "../x-v0";
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), -1);
	assert_int_equal(rep.status, OYK_MINARI_USAGE);
	assert_false(exists(out));
	/* stopped before the end: no dataset, no folders made for it */
	volatile int stop = 1;
	o.dataset_id = NULL;
	o.stop = &stop;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), -1);
	assert_int_equal(rep.status, OYK_MINARI_STOPPED);
	assert_int_equal(rep.episodes, 0);
	assert_false(exists(out));
	/* a folder that cannot be made */
	o.stop = NULL;
	snprintf(path, sizeof path, "%s/file", dir);
	FILE *fp = fopen(path, "w");
	fclose(fp);
	o.dir = path;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), -1);
	assert_int_equal(rep.status, OYK_MINARI_FAILED);
	snprintf(want, sizeof want, "'%s/file' is not a folder", dir);
	assert_string_equal(err, want);

	/* an existing dataset: refused, then replaced with force */
	o.dir = out;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), 0);
	snprintf(path, sizeof path, "%s/oykos/lab-j3-v0/mine.txt", out);
	fp = fopen(path, "w");
	fclose(fp);
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), -1);
	assert_int_equal(rep.status, OYK_MINARI_EXISTS);
	snprintf(path, sizeof path, "'%s/oykos/lab-j3-v0' exists", out);
	assert_string_equal(err, path);
	snprintf(path, sizeof path, "%s/oykos/lab-j3-v0/mine.txt", out);
	assert_true(exists(path));
	o.force = 1;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), 0);
	assert_false(exists(path));
	snprintf(path, sizeof path, "%s/oykos/lab-j3-v0/data/metadata.json", out);
	assert_true(exists(path));
	snprintf(path, sizeof path, "%s/oykos", out);
	char cmd[300];
	snprintf(cmd, sizeof cmd, "test \"$(ls -A '%s')\" = lab-j3-v0", path);
	assert_int_equal(system(cmd), 0);
	oyk_db_close(db);
}

static void damaged_blobs_are_left_out(void **state)
{
	(void)state;
	char err[600], out[128], path[256], q[300];
	snprintf(out, sizeof out, "%s/out4", dir);
	/* D's content no longer matches its hash; E's blob is not one */
	snprintf(q, sizeof q, "UPDATE trajectories SET data = (SELECT data FROM "
		 "trajectories WHERE genome_id = '%s') WHERE genome_id = '%s'",
		 g[A].id, g[D].id);
	sql(q);
	snprintf(q, sizeof q, "UPDATE trajectories SET data = x'00' WHERE "
		 "genome_id = '%s'", g[E].id);
	sql(q);
	struct oyk_db *db = open_ro();
	struct oyk_export_filter f = { 0 };
	f.joints = 3;
	struct warns w = { 0 };
	struct oyk_minari_opts o = { 0 };
	o.dir = out;
	o.warn = on_warn;
	o.ctx = &w;
	struct oyk_minari_report rep;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), 0);
	assert_int_equal(rep.episodes, 2);
	assert_int_equal(rep.skipped, 2);
	assert_int_equal(w.n, 2);
	char want[300];
	snprintf(want, sizeof want, "trajectory of %s is damaged (not a "
		 "trajectory blob): left out", g[E].id);
	assert_string_equal(w.last, want);
	snprintf(path, sizeof path, "%s/oykos/lab-j3-v0/data/main_data.hdf5", out);
	hid_t file = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
	assert_true(file >= 0);
	assert_int_equal(attr_int(file, "total_episodes"), 2);
	check_episode(file, 0, &t[A], &g[A], 0, 1, 0);
	check_episode(file, 1, &t[B], &g[B], 0, 1, 1);
	H5Fclose(file);
	snprintf(path, sizeof path, "%s/oykos/lab-j3-v0/data/metadata.json", out);
	json_t *meta = json_load_file(path, 0, NULL);
	assert_int_equal(json_integer_value(json_object_get(meta, "oyk_damaged_left_out")), 2);
	json_decref(meta);
	/* the first of them named */
	w.n = 0;
	f.genome = g[D].id;
	o.dir = dir;
	assert_int_equal(oyk_minari_write(db, &f, &o, &rep, err, sizeof err), -1);
	assert_int_equal(rep.status, OYK_MINARI_DAMAGED);
	assert_int_equal(rep.skipped, 1);
	snprintf(want, sizeof want, "trajectory of %s is damaged (its content "
		 "does not match its stored sha256): left out", g[D].id);
	assert_string_equal(w.last, want);
	assert_string_equal(err, "every selected trajectory (1) is damaged: no "
			    "dataset written");
	snprintf(path, sizeof path, "%s/oykos", dir);
	assert_false(exists(path));
	oyk_db_close(db);
}

static void ids(void **state)
{
	(void)state;
	char err[300];
	static const char *const good[] = { "oykos/lab-j3-v0", "x-v1",
					    "ab/c-v10", "a_b/c/d-e-v2" };
	for (size_t i = 0; i < sizeof good / sizeof *good; i++) {
		if (oyk_minari_id_check(good[i], err, sizeof err))
			fail_msg("%s: %s", good[i], err);
	}
	static const char *const bad[] = { "", "x", "x-v", "-v1", "a/x-v1",
					   "/ab/x-v1", "ab//x-v1", "ab/../x-v1",
					   "ab/.x-v1", "ab/x-v1/", "ab/x y-v1",
					   "ab/x-vv", "ab/x-v1a" };
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++)
		if (!oyk_minari_id_check(bad[i], err, sizeof err))
			fail_msg("'%s' was taken", bad[i]);
	oyk_minari_id_check("ab/x-v", err, sizeof err);
	assert_string_equal(err, "dataset id: 'ab/x-v' does not end in "
			    "-v<version>, as Minari needs (e.g. oykos/lab-j3-v0)");
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(writes_one_joint_count_exactly),
		cmocka_unit_test(filters_and_own_id),
		cmocka_unit_test(refusals_leave_nothing),
		cmocka_unit_test(damaged_blobs_are_left_out),
		cmocka_unit_test(ids),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
