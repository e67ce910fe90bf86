/* fuzz_api — the REST answers (lib/site/api.c, with lib/record/tree.c behind
 * /api/lineage/tree and the ancestry, lib/record/export.c behind the exports):
 * oyk_api_get, oyk_api_export_new / _next and oyk_api_trajectory_new, on
 * a small record made once at init with the library's own writer: two
 * runs, founders and children over three generations with their
 * populations, one genome with a recorded trajectory and one whose
 * trajectory's row does not match its blob.
 *
 * Input: one byte choosing the entry point (an endpoint of oyk_api_get,
 * the exports, the trajectory stream, a path read from the input, or a
 * trajectory made of the input's bytes, stored and then read back by
 * every entry point that serves one: see stored_trajectory),
 * one byte choosing a genome id for the paths that carry one (one of the
 * record's, or a C string of the input), then the raw query string as a
 * C string. In the query, "@0" to "@9" stand for the record's genome
 * ids (so that the fuzzer reaches what needs a real id).
 *
 * Oracle: the status is one of 200, 400, 404, 500, 503; every answer
 * that is JSON (all of oyk_api_get's, the refusals of the exports) is
 * one JSON object, without duplicate members, and an error carries an
 * "error" string; a trajectory's columns hold n_samples values each; an
 * export gives its file within a bounded number of steps, a JSON Lines
 * one a JSON object per line, a Parquet one starting and ending with
 * its magic. */
#include <sqlite3.h>

#include "fuzz.h"

#define IDS 10
#define DAMAGED 4 /* genome 4's trajectory row does not match its blob */
static char ids[IDS][OYK_ID_LEN + 1];
static struct oyk_api *api;
static struct oyk_db *writer; /* kept open: stores the input's trajectory */
#define STORED 7 /* the genome (run 2) whose trajectory an input may give */
static struct oyk_live live;

static void add(struct oyk_db *db, int64_t run, struct oyk_rng *r, int i,
		int parent, long gen, double fit)
{
	char err[400];
	struct oyk_genome g;
	struct oyk_lineage l;
	FUZZ_INIT_CHECK(!oyk_genome_random(&g, r, 3 + i % 4, r, err, sizeof err),
			"genome", err);
	if (parent >= 0) {
		memcpy(g.parent_id, ids[parent], sizeof g.parent_id);
		g.generation = gen;
	}
	memcpy(l.root_id, parent >= 0 ? ids[parent] : g.id, sizeof l.root_id);
	oyk_lineage_label(l.label, 0, l.root_id);
	l.born_generation = gen;
	g.has_fitness = 1;
	g.fitness = fit;
	FUZZ_INIT_CHECK(!oyk_db_genome_insert(db, run, &g, &l, 100.0 + i, err,
					      sizeof err), "insert", err);
	FUZZ_INIT_CHECK(!oyk_db_population_insert(db, run, gen, i % 4, g.id, fit,
						  parent >= 0 ? OYK_ORIGIN_CHILD
						  : OYK_ORIGIN_FOUNDER, err,
						  sizeof err), "population", err);
	memcpy(ids[i], g.id, sizeof ids[i]);
}

/* Trajectory of genome i (nj joints), n samples; damaged: its row's hash
 * is not its content's. */
static void traj(struct oyk_db *db, int64_t run, int i, int nj, int n,
		 int damaged)
{
	char err[400];
	struct oyk_traj t = { 0 };
	struct oyk_traj_record rec = { 0 };
	oyk_traj_init(&t, nj, 60, 0.002);
	for (int k = 0; k < n; k++) {
		double obs[OYK_IN_MAX], act[OYK_JOINT_MAX], pose[OYK_TRAJ_POSE];
		for (int j = 0; j < OYK_IN_MAX; j++)
			obs[j] = 0.1 * k - j;
		for (int j = 0; j < OYK_JOINT_MAX; j++)
			act[j] = j % 2 ? 1.0 : -0.5;
		for (int j = 0; j < OYK_TRAJ_POSE; j++)
			pose[j] = k * 0.01 + j;
		FUZZ_INIT_CHECK(!oyk_traj_add(&t, 8L * k, 0.03 * k, obs, act, pose),
				"traj", "add");
	}
	FUZZ_INIT_CHECK(!oyk_traj_encode(&t, &rec, err, sizeof err), "encode", err);
	if (damaged)
		rec.sha256[0] = rec.sha256[0] == '0' ? '1' : '0';
	FUZZ_INIT_CHECK(!oyk_db_trajectory_insert(db, run, 1, ids[i], &rec, err,
						  sizeof err), "traj", err);
	oyk_buf_free(&rec.blob);
	oyk_traj_free(&t);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	(void)argc;
	(void)argv;
	char err[400];
	fuzz_dir_make("api");
	const char *path = fuzz_path("r.db");
	struct oyk_db *db = oyk_db_open(path, 0, err, sizeof err);
	FUZZ_INIT_CHECK(db, path, err);
	struct oyk_rng r;
	oyk_rng_seed(&r, 16);
	int64_t run1 = oyk_db_run_create(db, 1, 3, 15.0, 0, 10.0, err, sizeof err);
	FUZZ_INIT_CHECK(run1 == 1, "run", err);
	FUZZ_INIT_CHECK(!oyk_db_begin(db, err, sizeof err), "begin", err);
	for (int i = 0; i < 3; i++)
		add(db, run1, &r, i, -1, 0, 1.0 + i);
	FUZZ_INIT_CHECK(!oyk_db_generation_insert(db, run1, 0, 3.0, 2.0, 11.0, err,
						  sizeof err), "gen", err);
	FUZZ_INIT_CHECK(!oyk_db_checkpoint_insert(db, run1, 0, &r, err, sizeof err),
			"checkpoint", err);
	for (int i = 3; i < 7; i++)
		add(db, run1, &r, i, i % 3, 1, 2.5 * i);
	FUZZ_INIT_CHECK(!oyk_db_generation_insert(db, run1, 1, 15.0, 9.0, 12.0,
						  err, sizeof err), "gen", err);
	FUZZ_INIT_CHECK(!oyk_db_checkpoint_insert(db, run1, 1, &r, err, sizeof err),
			"checkpoint", err);
	/* genome i has 3 + i % 4 segments */
	traj(db, run1, 3, 5, 5, 0);
	traj(db, run1, DAMAGED, 2, 2, 1);
	FUZZ_INIT_CHECK(!oyk_db_commit(db, err, sizeof err), "commit", err);
	int64_t run2 = oyk_db_run_create(db, 2, 0, 5.0, 250.0, 20.0, err,
					 sizeof err);
	FUZZ_INIT_CHECK(run2 == 2, "run", err);
	FUZZ_INIT_CHECK(!oyk_db_begin(db, err, sizeof err), "begin", err);
	for (int i = 7; i < 9; i++)
		add(db, run2, &r, i, -1, 0, 0.5 * i);
	add(db, run2, &r, 9, 7, 2, 7.0);
	FUZZ_INIT_CHECK(!oyk_db_generation_insert(db, run2, 0, 4.5, 4.0, 21.0,
						  err, sizeof err), "gen", err);
	FUZZ_INIT_CHECK(!oyk_db_commit(db, err, sizeof err), "commit", err);
	writer = db;
	api = oyk_api_new(path);
	FUZZ_INIT_CHECK(api, "api", "out of memory");
	live.biosphere_active = 1;
	live.biosphere_uptime = 12.5;
	live.residents_count = 2;
	for (int i = 0; i < 2; i++) {
		memcpy(live.residents[i].id, ids[i], sizeof live.residents[i].id);
		snprintf(live.residents[i].lineage, sizeof live.residents[i].lineage,
			 "0-%.8s", ids[i]);
		live.residents[i].fitness_origin = i;
		live.residents[i].born = 3.0 * i;
		live.residents[i].slot = i;
	}
	snprintf(live.biosphere_stats, sizeof live.biosphere_stats,
		 "{\"type\":\"biosphere_stats\",\"residents\":2}");
	live.evolve_running = 1;
	return 0;
}

/* The query with @N replaced by genome id N. */
static char *expand(const char *q)
{
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_buf_puts(&b, "");
	for (const char *p = q; *p; p++) {
		if (p[0] == '@' && p[1] >= '0' && p[1] <= '9') {
			oyk_buf_puts(&b, ids[p[1] - '0']);
			p++;
		} else {
			oyk_buf_append(&b, p, 1);
		}
	}
	return b.data;
}

static json_t *json_answer(int status, const struct oyk_buf *out,
			   const char *what)
{
	FUZZ_CHECK(status == 200 || status == 400 || status == 404 ||
		   status == 500 || status == 503, "%s: status %d", what, status);
	json_error_t je;
	json_t *v = json_loadb(out->data ? out->data : "", out->len,
			       JSON_REJECT_DUPLICATES, &je);
	if (!v || !json_is_object(v))
		fuzz_fail("%s: %d, not a JSON object (%s): %.300s", what, status,
			  je.text, out->data ? out->data : "");
	if (status != 200)
		FUZZ_CHECK(json_is_string(json_object_get(v, "error")),
			   "%s: %d without an error string", what, status);
	return v;
}

/* The columns of a trajectory hold n_samples values each. */
static void check_traj(json_t *v)
{
	json_int_t n = json_integer_value(json_object_get(v, "n_samples"));
	json_int_t nj = json_integer_value(json_object_get(v, "n_joints"));
	json_t *c = json_object_get(v, "columns");
	FUZZ_CHECK(json_is_object(c), "a trajectory without columns");
	FUZZ_CHECK((json_int_t)json_array_size(json_object_get(c, "t")) == n &&
		   (json_int_t)json_array_size(json_object_get(c,
			"fitness_so_far")) == n, "t or fitness_so_far");
	static const char *const arrays[] = { "joint_angles", "actions",
					      "root_velocity", "root_pose" };
	json_int_t want[] = { nj, nj, 3, OYK_TRAJ_POSE };
	for (int i = 0; i < 4; i++) {
		json_t *a = json_object_get(c, arrays[i]);
		FUZZ_CHECK((json_int_t)json_array_size(a) == want[i], "%s: %zu "
			   "columns", arrays[i], json_array_size(a));
		for (size_t k = 0; k < json_array_size(a); k++)
			FUZZ_CHECK((json_int_t)json_array_size(json_array_get(a, k))
				   == n, "%s[%zu]", arrays[i], k);
	}
}

/* Read an export to its end within a bound, and check its file. */
static void drain(struct oyk_api_export *x, const char *type,
		  const char *filename)
{
	FUZZ_CHECK(type && filename[0] && !strchr(filename, '/') &&
		   !strchr(filename, '"'), "export type %s, file '%s'",
		   type ? type : "NULL", filename);
	struct oyk_buf file = OYK_BUF_INIT;
	char err[600];
	int rc, steps = 0;
	while ((rc = oyk_api_export_next(x, &file, err, sizeof err)) == 1)
		FUZZ_CHECK(++steps < 10000, "an export that does not end");
	if (rc < 0) {
		/* the one damaged row of the record may stop it, nothing else */
		char want[64];
		snprintf(want, sizeof want, "trajectory of %s: ", ids[DAMAGED]);
		FUZZ_CHECK(!strncmp(err, want, strlen(want)),
			   "export failed on a sound record: %s", err);
		oyk_buf_free(&file);
		return;
	}
	if (!strcmp(type, "application/jsonl")) {
		const char *p = file.data ? file.data : "";
		const char *end = p + file.len;
		while (p < end) {
			const char *nl = memchr(p, '\n', (size_t)(end - p));
			FUZZ_CHECK(nl, "a JSON Lines file whose last line has no "
				   "newline");
			FUZZ_CHECK(fuzz_json_ok(p, (size_t)(nl - p), 1),
				   "a JSON Lines line is not an object: %.*s",
				   (int)(nl - p), p);
			p = nl + 1;
		}
	} else if (!strcmp(type, "application/vnd.apache.parquet")) {
		FUZZ_CHECK(file.len >= 12 && !memcmp(file.data, "PAR1", 4) &&
			   !memcmp(file.data + file.len - 4, "PAR1", 4),
			   "a Parquet file without its magic");
	}
	oyk_buf_free(&file);
}

/* A trajectory made of the input's bytes (any values, NaN and infinities
 * among them: a record the library did not make itself, or a damaged
 * one), stored for genome STORED with a row that matches it, then read
 * back by every entry point that serves trajectories; the row is gone
 * again afterwards, so that inputs stay independent. */
static void stored_trajectory(struct fin *in)
{
	char err[600];
	/* the joint counts a creature has: the exports' columns assume them */
	int nj = OYK_SEG_MIN - 1 + (int)(fin_u8(in) % (OYK_JOINT_MAX - 1));
	int n = (int)(fin_u8(in) % 8);
	uint64_t raw = 0;
	for (int i = 0; i < 8; i++)
		raw |= (uint64_t)fin_u8(in) << (8 * i);
	double ts;
	memcpy(&ts, &raw, sizeof ts);
	struct oyk_traj t = { 0 };
	oyk_traj_init(&t, nj, (int)fin_u16(in), fin_u8(in) & 1 ? ts : 0.002);
	for (int k = 0; k < n; k++) {
		double v[1 + OYK_IN_MAX + OYK_JOINT_MAX + OYK_TRAJ_POSE];
		uint32_t step = fin_u8(in) | fin_u8(in) << 8;
		for (size_t j = 0; j < sizeof v / sizeof *v; j++) {
			/* a whole byte: a small value; 0xff then 4 more: raw bits */
			unsigned b = fin_u8(in);
			if (b == 0xff) {
				uint32_t bits = 0;
				for (int i = 0; i < 4; i++)
					bits |= (uint32_t)fin_u8(in) << (8 * i);
				float f;
				memcpy(&f, &bits, sizeof f);
				v[j] = j == 0 ? (double)f * 1e30 : f;
			} else {
				v[j] = ((int)b - 128) / 16.0;
			}
		}
		FUZZ_CHECK(!oyk_traj_add(&t, step, v[0], v + 1, v + 1 + OYK_IN_MAX,
					 v + 1 + OYK_IN_MAX + OYK_JOINT_MAX), "add");
	}
	struct oyk_traj_record rec = { 0 };
	FUZZ_CHECK(!oyk_traj_encode(&t, &rec, err, sizeof err), "encode: %s", err);
	oyk_traj_free(&t);
	if (oyk_db_trajectory_insert(writer, 2, 0, ids[STORED], &rec, err,
				     sizeof err)) {
		oyk_buf_free(&rec.blob); /* a NaN fitness: the row refuses it */
		return;
	}
	oyk_buf_free(&rec.blob);
	char q[128];
	struct oyk_buf out = OYK_BUF_INIT;
	snprintf(q, sizeof q, "genome=%s", ids[STORED]);
	int st = oyk_api_get(api, "/api/dataset/trajectories", q, &live, &out);
	json_t *v = json_answer(st, &out, "a stored trajectory");
	if (st == 200)
		check_traj(v);
	json_decref(v);
	const char *type = NULL;
	char filename[64];
	snprintf(q, sizeof q, "genome=%s&format=parquet", ids[STORED]);
	struct oyk_api_export *x = oyk_api_trajectory_new(api, q, &type, filename,
							  &st, &out);
	if (x) {
		drain(x, type, filename);
		oyk_api_export_free(x);
	} else {
		json_decref(json_answer(st, &out, "a stored trajectory's file"));
	}
	static const char *const formats[] = { "jsonl", "csv", "parquet" };
	for (int f = 0; f < 3; f++) {
		snprintf(q, sizeof q, "table=trajectories&format=%s&run=2",
			 formats[f]);
		x = oyk_api_export_new(api, q, &type, filename, &st, &out);
		FUZZ_CHECK(x, "%s: %d %s", q, st, out.data);
		drain(x, type, filename);
		oyk_api_export_free(x);
	}
	oyk_buf_free(&out);
	FUZZ_CHECK(sqlite3_exec(oyk_db_handle(writer), "DELETE FROM trajectories "
				"WHERE run_id = 2", NULL, NULL, NULL) == SQLITE_OK,
		   "delete");
}

static const char *const paths[] = {
	"/api/stats", "/api/lineage", NULL /* genome */, NULL /* ancestry */,
	"/api/lineage/tree", "/api/generations", "/api/runs", "/api/biosphere",
	"/api/run", "/api/dataset/genomes", "/api/dataset/trajectories",
};
#define N_PATHS (sizeof paths / sizeof *paths)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct fin in = { data, size };
	unsigned which = fin_u8(&in) % (N_PATHS + 4);
	if (which == N_PATHS + 3) {
		stored_trajectory(&in);
		return 0;
	}
	unsigned idsel = fin_u8(&in);
	char *own = NULL, *rawpath = NULL;
	const char *id;
	if (idsel < 200) {
		id = ids[idsel % IDS];
	} else {
		own = fin_cstr(&in);
		id = own;
	}
	if (which == N_PATHS + 2)
		rawpath = fin_cstr(&in);
	char *rawq = fin_cstr(&in);
	char *q = expand(rawq);
	struct oyk_buf out = OYK_BUF_INIT;
	char path[600];
	if (which < N_PATHS || which == N_PATHS + 2) {
		if (rawpath)
			snprintf(path, sizeof path, "%s", rawpath);
		else if (which == 2)
			snprintf(path, sizeof path, "/api/genome/%s", id);
		else if (which == 3)
			snprintf(path, sizeof path, "/api/genome/%s/ancestry", id);
		else
			snprintf(path, sizeof path, "%s", paths[which]);
		int st = oyk_api_get(api, path, q, &live, &out);
		json_t *v = json_answer(st, &out, path);
		if (st == 200 && !strcmp(path, "/api/dataset/trajectories"))
			check_traj(v);
		json_decref(v);
	} else {
		const char *type = NULL;
		char filename[64] = "";
		int st = 0;
		struct oyk_api_export *x = which == N_PATHS
			? oyk_api_export_new(api, q, &type, filename, &st, &out)
			: oyk_api_trajectory_new(api, q, &type, filename, &st, &out);
		if (x) {
			FUZZ_CHECK(st == 200, "an export with status %d", st);
			drain(x, type, filename);
			oyk_api_export_free(x);
		} else {
			json_t *v = json_answer(st, &out, which == N_PATHS ?
						"export" : "trajectory");
			if (st == 200)
				check_traj(v);
			json_decref(v);
		}
	}
	oyk_buf_free(&out);
	free(q);
	free(rawq);
	free(rawpath);
	free(own);
	return 0;
}
