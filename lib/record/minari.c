/* minari — the record's trajectories as a Minari dataset (the 0.5 on-disk
 * standard): DIR/<dataset_id>/data/main_data.hdf5, one group per
 * evaluation, and DIR/<dataset_id>/data/metadata.json beside it.
 *
 * What Minari's loader insists on, and so what this writes: the spaces in
 * metadata.json as JSON *strings* holding serialize_space's object (it
 * asserts str before deserializing; without them it tries to make a
 * Gymnasium environment from env_spec), a minari_version it lists as
 * supported, a dataset id of the form (namespace/)name-vN that is also
 * the folder's path, groups episode_0 ... episode_{N-1} and nothing else
 * at the root (it counts the root's keys), and booleans as h5py stores
 * them: an enum over int8 with FALSE = 0 and TRUE = 1.
 *
 * The dataset is made in a hidden folder beside its place and renamed
 * into it at the end, so it is there whole or not at all. */
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <limits.h>
#include <math.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <hdf5.h>

#include "record/record.h"

#define PATHSZ 4096
#define MAX_MADE 64     /* folders made on the way to the dataset */
#define CHUNK_ROWS 8192 /* rows of an HDF5 chunk: 256 kB of 8-wide obs */
#define JOINT_RANGE 1.57
#define NS_DEFAULT "oykos"

/* ---- dataset ids ---- */

static int id_char(char c)
{
	return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
	       (c >= '0' && c <= '9') || c == '_' || c == '-';
}

int oyk_minari_id_check(const char *id, char *err, size_t errsz)
{
	size_t n = strlen(id);
	if (!n)
		return oyk_errf(err, errsz, "dataset id: empty");
	if (n > OYK_MINARI_ID_MAX)
		return oyk_errf(err, errsz, "dataset id: longer than %d "
				"characters", OYK_MINARI_ID_MAX);
	/* every component a plain name: no "", ".", ".." or hidden ones,
	 * so that the id is a path below DIR and nowhere else */
	const char *p = id;
	while (*p) {
		const char *e = strchr(p, '/');
		size_t k = e ? (size_t)(e - p) : strlen(p);
		if (!k || p[0] == '.')
			return oyk_errf(err, errsz, "dataset id: '%s' has an "
					"empty or hidden component", id);
		for (size_t i = 0; i < k; i++)
			if (!id_char(p[i]))
				return oyk_errf(err, errsz, "dataset id: '%s' has "
						"'%c' (letters, digits, '_', '-' "
						"and '/' only)", id, p[i]);
		if (!e)
			break;
		p = e + 1;
		if (!*p)
			return oyk_errf(err, errsz, "dataset id: '%s' ends in "
					"'/'", id);
	}
	/* Minari parses the version with int() and fails without one, and
	 * its namespace pattern takes two characters at least */
	const char *last = strrchr(id, '/');
	const char *name = last ? last + 1 : id;
	const char *v = strstr(name, "-v");
	const char *w = v;
	while (w && (w = strstr(w + 2, "-v")))
		v = w;
	if (!v || v == name || !v[2] || strspn(v + 2, "0123456789") !=
						strlen(v + 2))
		return oyk_errf(err, errsz, "dataset id: '%s' does not end in "
				"-v<version>, as Minari needs (e.g. "
				"oykos/lab-j3-v0)", id);
	if (last && last - id < 2)
		return oyk_errf(err, errsz, "dataset id: '%s': a namespace of "
				"one character, which Minari does not read", id);
	return 0;
}

/* ---- the write ---- */

struct run_seed {
	int64_t id;
	uint64_t seed;
};

struct w {
	const struct oyk_minari_opts *o;
	struct oyk_minari_report *rep;
	char *err;
	size_t errsz;
	sqlite3 *h;
	int in_txn;
	hid_t file, booltype, strtype;
	H5E_auto2_t old_func;
	void *old_data;
	struct oyk_traj t;
	double *dbuf;
	int8_t *bbuf;
	long bufcap;
	float maxj, maxv; /* largest |angle| and |velocity|, for the bounds */
	unsigned char hz_seen[OYK_TRAJ_MAX_HZ + 1];
	struct run_seed *runs;
	int nruns, runcap;
	struct oyk_replace out; /* the hidden folder being made */
	size_t made[MAX_MADE]; /* prefixes of final that were made */
	int nmade;
	char final[PATHSZ];
};

/* The most specific message of HDF5's error stack (it prints none: its
 * automatic printing is off while a write runs), its capitals lowered as
 * our messages are (acronyms kept). */
static herr_t h5_walk(unsigned n, const H5E_error2_t *e, void *ctx)
{
	char *out = ctx;
	if (n == 0 && e->desc)
		snprintf(out, 200, "%s", e->desc);
	return 0;
}

static int h5_fail(struct w *w, const char *what)
{
	char why[200] = "";
	H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, h5_walk, why);
	H5Eclear2(H5E_DEFAULT);
	for (char *p = why; *p; p++)
		if (*p >= 'A' && *p <= 'Z' && (p == why || p[-1] == ' ') &&
		    !(p[1] >= 'A' && p[1] <= 'Z'))
			*p = (char)(*p - 'A' + 'a');
	return oyk_errf(w->err, w->errsz, "hdf5: cannot %s%s%s", what,
			why[0] ? ": " : "", why);
}

static int db_fail(struct w *w)
{
	w->rep->status = OYK_MINARI_RECORD;
	return oyk_db_sql_error(w->h, "cannot read the record", w->err,
				w->errsz);
}

/* The filters' columns, and "+" so that the scan goes in rowid order,
 * never sorted; the joints filter apart (joints_where), as the counts by
 * joints take every joint count. */
static const struct oyk_export_cols where_cols = {
	"+t.run_id", "+t.generation", "+g.fitness", "+l.label",
	"t.genome_id", NULL,
};
static const struct oyk_export_cols joints_where = {
	"+t.run_id", "+t.generation", "+g.fitness", "+l.label",
	"t.genome_id", "+t.n_joints",
};

#define FROM " FROM trajectories t JOIN genomes g ON g.id = t.genome_id " \
	"JOIN runs r ON r.id = t.run_id JOIN lineage l ON l.genome_id = " \
	"t.genome_id"

static int prepare(struct w *w, const char *sql, sqlite3_stmt **st)
{
	if (sqlite3_prepare_v2(w->h, sql, -1, st, NULL) == SQLITE_OK)
		return 0;
	if (oyk_db_no_tables(w->h)) {
		w->rep->status = OYK_MINARI_RECORD;
		return oyk_errf(w->err, w->errsz, "the record has no "
				"trajectories table (oyk-evolve is making it?)");
	}
	return db_fail(w);
}

/* How many selected trajectories each joint count has (all but the
 * joints filter), into rep->by_joints. */
static int count_joints(struct w *w, const struct oyk_export_filter *f)
{
	struct oyk_buf sql = OYK_BUF_INIT;
	oyk_buf_puts(&sql, "SELECT t.n_joints, count(*)" FROM);
	oyk_export_filter_sql(&sql, f, &where_cols, " WHERE ", 1);
	oyk_buf_puts(&sql, " GROUP BY t.n_joints");
	sqlite3_stmt *st;
	int rc = prepare(w, sql.data, &st);
	oyk_buf_free(&sql);
	if (rc)
		return -1;
	oyk_export_filter_bind(st, f, &where_cols, 1);
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		int nj = sqlite3_column_int(st, 0);
		if (nj >= 0 && nj <= OYK_JOINT_MAX)
			w->rep->by_joints[nj] += sqlite3_column_int64(st, 1);
	}
	sqlite3_finalize(st);
	return rc == SQLITE_DONE ? 0 : db_fail(w);
}

/* "2, 3 and 5" of the joint counts present. */
static void joint_list(const struct oyk_minari_report *rep, char *out,
		       size_t outsz)
{
	int have[OYK_JOINT_MAX + 1], n = 0;
	for (int j = 0; j <= OYK_JOINT_MAX; j++)
		if (rep->by_joints[j])
			have[n++] = j;
	size_t len = 0;
	out[0] = '\0';
	for (int i = 0; i < n && len < outsz; i++)
		len += (size_t)snprintf(out + len, outsz - len, "%s%d",
					i == 0 ? "" : i == n - 1 ? " and " : ", ",
					have[i]);
}

/* ---- folders ---- */

static int path_join(char *out, const char *a, const char *b)
{
	size_t na = strlen(a), nb = strlen(b);
	if (na + 1 + nb >= PATHSZ)
		return -1;
	memcpy(out, a, na);
	out[na] = '/';
	memcpy(out + na + 1, b, nb + 1);
	return 0;
}

/* mkdir -p of final's parent, remembering what was made so that a
 * failure can take it away again. */
static int make_parents(struct w *w)
{
	char p[PATHSZ];
	snprintf(p, sizeof p, "%s", w->final);
	char *slash = strrchr(p, '/');
	if (!slash)
		return 0;
	size_t end = (size_t)(slash - p);
	for (size_t i = 1; i <= end; i++) {
		if (i < end && p[i] != '/')
			continue;
		char c = p[i];
		p[i] = '\0';
		struct stat st;
		if (mkdir(p, 0777) == 0) {
			if (w->nmade < MAX_MADE)
				w->made[w->nmade++] = i;
		} else if (errno != EEXIST) {
			oyk_errf(w->err, w->errsz, "cannot make '%s': %s", p,
				 strerror(errno));
			return -1;
		} else if (stat(p, &st) || !S_ISDIR(st.st_mode)) {
			oyk_errf(w->err, w->errsz, "'%s' is not a folder", p);
			return -1;
		}
		p[i] = c;
	}
	return 0;
}

static void unmake_parents(struct w *w)
{
	char p[PATHSZ];
	for (int k = w->nmade - 1; k >= 0; k--) {
		snprintf(p, sizeof p, "%.*s", (int)w->made[k], w->final);
		rmdir(p);
	}
	w->nmade = 0;
}

/* ---- HDF5 pieces ---- */

/* A scalar attribute of file type ft, from *v of memory type mt. */
static int attr_scalar(struct w *w, hid_t loc, const char *name, hid_t ft,
		       hid_t mt, const void *v)
{
	hid_t sp = H5Screate(H5S_SCALAR);
	hid_t a = sp < 0 ? -1 : H5Acreate2(loc, name, ft, sp, H5P_DEFAULT,
					   H5P_DEFAULT);
	herr_t rc = a < 0 ? -1 : H5Awrite(a, mt, v);
	if (a >= 0)
		H5Aclose(a);
	if (sp >= 0)
		H5Sclose(sp);
	return rc < 0 ? h5_fail(w, "write an attribute") : 0;
}

static int attr_i64(struct w *w, hid_t loc, const char *name, int64_t v)
{
	return attr_scalar(w, loc, name, H5T_STD_I64LE, H5T_NATIVE_INT64, &v);
}

static int attr_f64(struct w *w, hid_t loc, const char *name, double v)
{
	return attr_scalar(w, loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &v);
}

/* A variable-length UTF-8 string, as h5py writes a str (and reads back
 * as one). */
static int attr_str(struct w *w, hid_t loc, const char *name, const char *v)
{
	hid_t sp = H5Screate(H5S_SCALAR);
	hid_t a = sp < 0 ? -1 : H5Acreate2(loc, name, w->strtype, sp,
					   H5P_DEFAULT, H5P_DEFAULT);
	herr_t rc = a < 0 ? -1 : H5Awrite(a, w->strtype, &v);
	if (a >= 0)
		H5Aclose(a);
	if (sp >= 0)
		H5Sclose(sp);
	return rc < 0 ? h5_fail(w, "write an attribute") : 0;
}

/* A rows × cols dataset (cols 0: one-dimensional), chunked and
 * extendable along its rows as Minari's own writer makes them (so that
 * Minari can append to an episode), shuffled and deflated. */
static int put(struct w *w, hid_t loc, const char *name, hid_t ftype,
	       hid_t mtype, hsize_t rows, hsize_t cols, const void *data)
{
	int rank = cols ? 2 : 1;
	hsize_t dims[2] = { rows, cols }, max[2] = { H5S_UNLIMITED, cols };
	hsize_t chunk[2] = { rows < CHUNK_ROWS ? rows : CHUNK_ROWS, cols };
	if (!chunk[0])
		chunk[0] = 1;
	hid_t sp = H5Screate_simple(rank, dims, max);
	hid_t pl = H5Pcreate(H5P_DATASET_CREATE);
	int ok = sp >= 0 && pl >= 0 && H5Pset_chunk(pl, rank, chunk) >= 0;
	if (ok && H5Zfilter_avail(H5Z_FILTER_DEFLATE) > 0)
		ok = H5Pset_shuffle(pl) >= 0 && H5Pset_deflate(pl, 4) >= 0;
	hid_t d = ok ? H5Dcreate2(loc, name, ftype, sp, H5P_DEFAULT, pl,
				  H5P_DEFAULT) : -1;
	ok = d >= 0 && H5Dwrite(d, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT,
				data) >= 0;
	if (d >= 0 && H5Dclose(d) < 0)
		ok = 0;
	if (pl >= 0)
		H5Pclose(pl);
	if (sp >= 0)
		H5Sclose(sp);
	if (!ok) {
		char what[80];
		snprintf(what, sizeof what, "write %s", name);
		return h5_fail(w, what);
	}
	return 0;
}

static int grow(struct w *w, long n)
{
	if (n <= w->bufcap)
		return 0;
	double *d = realloc(w->dbuf, (size_t)n * sizeof *d);
	if (d)
		w->dbuf = d;
	int8_t *b = realloc(w->bbuf, (size_t)n * sizeof *b);
	if (b)
		w->bbuf = b;
	if (!d || !b)
		return oyk_errf(w->err, w->errsz, "out of memory");
	w->bufcap = n;
	return 0;
}

static void note_run(struct w *w, int64_t id, uint64_t seed)
{
	for (int i = 0; i < w->nruns; i++)
		if (w->runs[i].id == id)
			return;
	if (w->nruns == w->runcap) {
		int cap = w->runcap ? 2 * w->runcap : 8;
		struct run_seed *r = realloc(w->runs, (size_t)cap * sizeof *r);
		if (!r)
			return; /* provenance only: the episodes say it too */
		w->runs = r;
		w->runcap = cap;
	}
	w->runs[w->nruns++] = (struct run_seed){ id, seed };
}

/* Why trajectory t of a row cannot be an episode of nj joints, or NULL. */
static const char *unfit(const struct oyk_traj *t, int nj, char *why,
			 size_t whysz)
{
	if (t->n_joints != nj) {
		snprintf(why, whysz, "holds %d joints, its row says %d",
			 t->n_joints, nj);
		return why;
	}
	if (t->n < 2) {
		snprintf(why, whysz, "has %ld sample%s, an episode needs 2",
			 t->n, t->n == 1 ? "" : "s");
		return why;
	}
	if (!(t->timestep > 0) || t->hz < 1 || t->hz > OYK_TRAJ_MAX_HZ) {
		snprintf(why, whysz, "has a timestep of %g s at %d Hz",
			 t->timestep, t->hz);
		return why;
	}
	long no = t->n * (nj + 3), na = t->n * nj;
	for (long i = 0; i < no; i++)
		if (!isfinite(t->obs[i]))
			return "holds an observation that is not finite";
	for (long i = 0; i < na; i++)
		if (!isfinite(t->act[i]) || fabsf(t->act[i]) > 1.0f)
			return "holds an action outside [-1, 1]";
	for (long i = 0; i < t->n; i++)
		if (!isfinite(t->fso[i]))
			return "holds a fitness that is not finite";
	return NULL;
}

struct row {
	const char *genome_id;
	int64_t run_id;
	int64_t generation;
	uint64_t seed;
	double fitness;
	double duration;
};

static int episode(struct w *w, int64_t i, const struct row *r)
{
	const struct oyk_traj *t = &w->t;
	int nj = t->n_joints;
	long T = t->n - 1;
	if (grow(w, t->n))
		return -1;
	char name[40];
	snprintf(name, sizeof name, "episode_%" PRId64, i);
	hid_t g = H5Gcreate2(w->file, name, H5P_DEFAULT, H5P_DEFAULT,
			     H5P_DEFAULT);
	if (g < 0)
		return h5_fail(w, "make an episode group");
	int rc = -1;
	hid_t inf = -1;

	/* the physics steps of a whole evaluation: a last sample short of it
	 * is the early-termination rule ending it; one that falls on its
	 * very last step is told by where the root ended (z < 0.10 m) */
	long full = lround(r->duration / t->timestep);
	int fell = t->step[T] < full ||
		   t->pose[T * OYK_TRAJ_POSE + 2] < OYK_EARLY_TERM_Z;

	if (put(w, g, "observations", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT,
		(hsize_t)t->n, (hsize_t)(nj + 3), t->obs) ||
	    put(w, g, "actions", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT,
		(hsize_t)T, (hsize_t)nj, t->act))
		goto out;
	for (long k = 0; k < T; k++)
		w->dbuf[k] = t->fso[k + 1] - t->fso[k];
	if (put(w, g, "rewards", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
		(hsize_t)T, 0, w->dbuf))
		goto out;
	memset(w->bbuf, 0, (size_t)T);
	w->bbuf[T - 1] = (int8_t)fell;
	if (put(w, g, "terminations", w->booltype, w->booltype, (hsize_t)T,
		0, w->bbuf))
		goto out;
	w->bbuf[T - 1] = (int8_t)!fell;
	if (put(w, g, "truncations", w->booltype, w->booltype, (hsize_t)T, 0,
		w->bbuf))
		goto out;

	if ((inf = H5Gcreate2(g, "infos", H5P_DEFAULT, H5P_DEFAULT,
			      H5P_DEFAULT)) < 0) {
		h5_fail(w, "make an infos group");
		goto out;
	}
	for (long k = 0; k <= T; k++)
		w->dbuf[k] = t->step[k] * t->timestep;
	if (put(w, inf, "t", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
		(hsize_t)t->n, 0, w->dbuf) ||
	    put(w, inf, "fitness_so_far", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
		(hsize_t)t->n, 0, t->fso) ||
	    put(w, inf, "pose", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT,
		(hsize_t)t->n, OYK_TRAJ_POSE, t->pose))
		goto out;

	if (attr_i64(w, g, "id", i) || attr_i64(w, g, "total_steps", T))
		goto out;
	/* a seed past int64 as text, rather than one that reads back as a
	 * negative number */
	if (r->seed <= INT64_MAX) {
		if (attr_i64(w, g, "seed", (int64_t)r->seed))
			goto out;
	} else {
		char s[24];
		snprintf(s, sizeof s, "%" PRIu64, r->seed);
		if (attr_str(w, g, "seed", s))
			goto out;
	}
	if (attr_str(w, g, "genome_id", r->genome_id) ||
	    attr_i64(w, g, "generation", r->generation) ||
	    attr_i64(w, g, "run_id", r->run_id) ||
	    attr_f64(w, g, "fitness", r->fitness) ||
	    attr_i64(w, g, "sample_hz", t->hz))
		goto out;

	long no = t->n * (nj + 3);
	for (long k = 0; k < no; k++) {
		float a = fabsf(t->obs[k]);
		if (k % (nj + 3) < nj) {
			if (a > w->maxj)
				w->maxj = a;
		} else if (a > w->maxv) {
			w->maxv = a;
		}
	}
	w->hz_seen[t->hz] = 1;
	note_run(w, r->run_id, r->seed);
	w->rep->episodes++;
	w->rep->steps += T;
	rc = 0;
out:
	if (inf >= 0 && H5Gclose(inf) < 0 && rc == 0)
		rc = h5_fail(w, "close an infos group");
	if (H5Gclose(g) < 0 && rc == 0)
		rc = h5_fail(w, "close an episode group");
	return rc;
}

static int episodes(struct w *w, const struct oyk_export_filter *f, int nj)
{
	struct oyk_buf sql = OYK_BUF_INIT;
	oyk_buf_puts(&sql, "SELECT t.genome_id, t.run_id, t.generation, "
		     "t.n_joints, t.sha256, t.data, r.seed, g.fitness, "
		     "(SELECT s.eval_duration FROM run_settings s WHERE "
		     "s.run_id = t.run_id)" FROM);
	struct oyk_export_filter fj = *f;
	fj.joints = nj;
	oyk_export_filter_sql(&sql, &fj, &joints_where, " WHERE ", 1);
	oyk_buf_puts(&sql, " ORDER BY t.rowid");
	sqlite3_stmt *st;
	int rc = prepare(w, sql.data, &st);
	oyk_buf_free(&sql);
	if (rc)
		return -1;
	oyk_export_filter_bind(st, &fj, &joints_where, 1);
	int64_t i = 0;
	char why[300], msg[600], hex[65];
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		if (w->o->stop && *w->o->stop) {
			sqlite3_finalize(st);
			w->rep->status = OYK_MINARI_STOPPED;
			return oyk_errf(w->err, w->errsz, "stopped");
		}
		const char *gid = (const char *)sqlite3_column_text(st, 0);
		char id[OYK_ID_LEN + 1];
		snprintf(id, sizeof id, "%s", gid ? gid : "");
		const char *sha = (const char *)sqlite3_column_text(st, 4);
		const char *bad = NULL;
		if (oyk_traj_decode(&w->t, sqlite3_column_blob(st, 5),
				    (size_t)sqlite3_column_bytes(st, 5), hex,
				    why, sizeof why)) {
			bad = why;
		} else if (!sha || strcmp(sha, hex)) {
			bad = "its content does not match its stored sha256";
		} else {
			bad = unfit(&w->t, sqlite3_column_int(st, 3), why,
				    sizeof why);
		}
		if (bad) {
			w->rep->skipped++;
			if (w->o->warn) {
				snprintf(msg, sizeof msg, "trajectory of %s is "
					 "damaged (%s): left out", id, bad);
				w->o->warn(w->o->ctx, msg);
			}
			continue;
		}
		struct row r = {
			id, sqlite3_column_int64(st, 1),
			sqlite3_column_int64(st, 2),
			(uint64_t)sqlite3_column_int64(st, 6),
			sqlite3_column_double(st, 7),
			sqlite3_column_type(st, 8) == SQLITE_NULL
				? OYK_EVAL_DURATION : sqlite3_column_double(st, 8),
		};
		if (episode(w, i, &r)) {
			sqlite3_finalize(st);
			return -1;
		}
		i++;
	}
	sqlite3_finalize(st);
	return rc == SQLITE_DONE ? 0 : db_fail(w);
}

/* ---- metadata.json ---- */

/* Python's json.dumps of a float32 bound, which is what Minari's
 * serialize_space writes (space.low.tolist()). */
static void bound(struct oyk_buf *b, double x)
{
	oyk_buf_real(b, (double)(float)x);
}

static void box(struct oyk_buf *b, int n, const double *low,
		const double *high)
{
	oyk_buf_printf(b, "{\"type\": \"Box\", \"dtype\": \"float32\", "
		       "\"shape\": [%d], \"low\": [", n);
	for (int k = 0; k < n; k++) {
		if (k)
			oyk_buf_puts(b, ", ");
		bound(b, low[k]);
	}
	oyk_buf_puts(b, "], \"high\": [");
	for (int k = 0; k < n; k++) {
		if (k)
			oyk_buf_puts(b, ", ");
		bound(b, high[k]);
	}
	oyk_buf_puts(b, "]}");
}

/* The smallest bound of the form step·k (k ≥ 1 whole) at or above x, as
 * float32 (the space's dtype) still at or above it. */
static double bound_above(float x, double step, double least)
{
	if ((float)least >= x)
		return least;
	double b = ceil((double)x / step) * step;
	while ((float)b < x)
		b += step;
	return b;
}

static void str_member(struct oyk_buf *b, const char *key, const char *v)
{
	oyk_json_printf(b, ", %j: ", key);
	oyk_json_print_string(b, v, strlen(v));
}

static void describe_filter(struct oyk_buf *b, const struct oyk_export_filter *f,
			    int nj)
{
	oyk_buf_puts(b, "{");
	const char *sep = "";
	if (f->run) {
		oyk_buf_printf(b, "\"run\": %" PRId64, f->run);
		sep = ", ";
	}
	if (f->has_generation) {
		oyk_buf_printf(b, "%s\"generation\": [", sep);
		if (f->generation_min == LONG_MIN)
			oyk_buf_puts(b, "null");
		else
			oyk_buf_printf(b, "%ld", f->generation_min);
		if (f->generation_max == LONG_MAX)
			oyk_buf_puts(b, ", null]");
		else
			oyk_buf_printf(b, ", %ld]", f->generation_max);
		sep = ", ";
	}
	if (f->has_fitness) {
		oyk_buf_printf(b, "%s\"fitness\": [", sep);
		if (isfinite(f->fitness_min))
			oyk_buf_real(b, f->fitness_min);
		else
			oyk_buf_puts(b, "null");
		oyk_buf_puts(b, ", ");
		if (isfinite(f->fitness_max))
			oyk_buf_real(b, f->fitness_max);
		else
			oyk_buf_puts(b, "null");
		oyk_buf_puts(b, "]");
		sep = ", ";
	}
	if (f->lineage) {
		oyk_buf_printf(b, "%s\"lineage\": ", sep);
		oyk_json_print_string(b, f->lineage, strlen(f->lineage));
		sep = ", ";
	}
	if (f->genome) {
		oyk_buf_printf(b, "%s\"genome\": ", sep);
		oyk_json_print_string(b, f->genome, strlen(f->genome));
		sep = ", ";
	}
	oyk_buf_printf(b, "%s\"joints\": %d}", sep, nj);
}

static void metadata(struct w *w, struct oyk_buf *b,
		     const struct oyk_export_filter *f, double size_mb)
{
	const struct oyk_minari_report *rep = w->rep;
	int nj = rep->joints, no = nj + 3;
	double lo[OYK_IN_MAX], hi[OYK_IN_MAX];
	double bj = bound_above(w->maxj, 0.01, JOINT_RANGE);
	double bv = bound_above(w->maxv, 1.0, 1.0);
	for (int k = 0; k < no; k++) {
		hi[k] = k < nj ? bj : bv;
		lo[k] = -hi[k];
	}
	struct oyk_buf s = OYK_BUF_INIT;
	oyk_buf_printf(b, "{\"total_episodes\": %" PRId64 ", \"total_steps\": "
		       "%" PRId64 ", \"data_format\": \"hdf5\", "
		       "\"observation_space\": ", rep->episodes, rep->steps);
	box(&s, no, lo, hi);
	oyk_json_print_string(b, s.data, s.len);
	oyk_buf_puts(b, ", \"action_space\": ");
	oyk_buf_reset(&s);
	for (int k = 0; k < nj; k++) {
		lo[k] = -1.0;
		hi[k] = 1.0;
	}
	box(&s, nj, lo, hi);
	oyk_json_print_string(b, s.data, s.len);
	oyk_buf_free(&s);
	/* no Gymnasium environment reproduces these: oyk-eval does */
	oyk_buf_puts(b, ", \"env_spec\": null, \"eval_env_spec\": null");
	str_member(b, "dataset_id", rep->dataset_id);
	str_member(b, "code_permalink", w->o->code_permalink
		   ? w->o->code_permalink : "oyk " OYK_VERSION ": oyk-evolve "
		   "--record-trajectories, oyk-export --format minari");
	oyk_buf_puts(b, ", \"author\": [");
	const char *author = w->o->author ? w->o->author : "oyk";
	oyk_json_print_string(b, author, strlen(author));
	oyk_buf_puts(b, "]");
	str_member(b, "algorithm_name", "oyk-evolve (genetic algorithm, "
		   "population 20, 5 elites)");
	char desc[900];
	snprintf(desc, sizeof desc, "Every evaluation of %d-joint cuboid "
		 "creatures that oyk-evolve made in MuJoCo: one episode each. "
		 "Observations: the %d hinge angles (rad) and the root's linear "
		 "velocity (m/s), as the brain read them; actions: its %d motor "
		 "coefficients in [-1, 1]; reward: the step's gain in fitness so "
		 "far, so an episode's rewards sum to the genome's fitness. "
		 "Terminated: the creature fell (root below 0.10 m, fitness "
		 "halved); truncated: the evaluation's time ran out.", nj, nj, nj);
	str_member(b, "description", desc);
	str_member(b, "minari_version", OYK_MINARI_VERSION);
	oyk_buf_puts(b, ", \"dataset_size\": ");
	oyk_buf_real(b, size_mb);
	/* ours, beside Minari's: where the episodes come from */
	str_member(b, "oyk_version", OYK_VERSION);
	oyk_buf_printf(b, ", \"oyk_db_schema\": %d, \"oyk_joints\": %d, "
		       "\"oyk_sample_hz\": [", oyk_db_schema_version(), nj);
	const char *sep = "";
	for (int hz = 1; hz <= OYK_TRAJ_MAX_HZ; hz++)
		if (w->hz_seen[hz]) {
			oyk_buf_printf(b, "%s%d", sep, hz);
			sep = ", ";
		}
	oyk_buf_puts(b, "], \"oyk_runs\": [");
	for (int i = 0; i < w->nruns; i++)
		/* the seed as text: JSON readers keep 53 bits of a number */
		oyk_buf_printf(b, "%s{\"id\": %" PRId64 ", \"seed\": \"%" PRIu64
			       "\"}", i ? ", " : "", w->runs[i].id,
			       w->runs[i].seed);
	oyk_buf_puts(b, "], \"oyk_filter\": ");
	describe_filter(b, f, nj);
	oyk_buf_printf(b, ", \"oyk_damaged_left_out\": %" PRId64 "}\n",
		       rep->skipped);
}

static int write_file(struct w *w, const char *path, const struct oyk_buf *b)
{
	int fd = open(path, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
	if (fd < 0)
		return oyk_errf(w->err, w->errsz, "cannot create '%s': %s", path,
				strerror(errno));
	size_t off = 0;
	while (off < b->len) {
		ssize_t k = write(fd, b->data + off, b->len - off);
		if (k < 0 && errno == EINTR)
			continue;
		if (k < 0) {
			int e = errno;
			close(fd);
			return oyk_errf(w->err, w->errsz, "cannot write '%s': %s",
					path, strerror(e));
		}
		off += (size_t)k;
	}
	if (fsync(fd) || close(fd))
		return oyk_errf(w->err, w->errsz, "cannot write '%s': %s", path,
				strerror(errno));
	return 0;
}

/* ---- putting it in place ---- */

/* Move the hidden folder to its place (see oyk_replace_place). */
static int place(struct w *w)
{
	int rc = oyk_replace_place(&w->out, w->o->force, w->err, w->errsz);
	if (rc == OYK_E_INPUT && w->out.tmp[0])
		w->rep->status = OYK_MINARI_EXISTS;
	if (rc < 0)
		return -1;
	w->nmade = 0; /* the folders made hold the dataset now */
	if (rc > 0 && w->o->warn)
		w->o->warn(w->o->ctx, w->err);
	return 0;
}

static void cleanup(struct w *w)
{
	if (w->file >= 0)
		H5Fclose(w->file);
	w->file = -1;
	oyk_replace_abort(&w->out);
	unmake_parents(w);
}

/* The joint count of the dataset (the one the filter names, or the one
 * every selected trajectory has) and its id, into w->rep. */
static int choose_joints(struct w *w, const struct oyk_export_filter *f)
{
	struct oyk_minari_report *rep = w->rep;
	char *err = w->err;
	size_t errsz = w->errsz;
	if (count_joints(w, f))
		return -1;
	int64_t total = 0;
	int kinds = 0, only = 0;
	for (int j = 0; j <= OYK_JOINT_MAX; j++)
		if (rep->by_joints[j]) {
			total += rep->by_joints[j];
			kinds++;
			only = j;
		}
	char list[64];
	joint_list(rep, list, sizeof list);
	if (f->joints) {
		rep->joints = f->joints;
		if (!rep->by_joints[f->joints]) {
			rep->status = OYK_MINARI_EMPTY;
			if (total)
				oyk_errf(err, errsz, "no trajectories of %d "
					 "joints selected (there are of %s)",
					 f->joints, list);
			else
				oyk_errf(err, errsz, "no trajectories selected");
			return -1;
		}
	} else if (kinds == 0) {
		rep->status = OYK_MINARI_EMPTY;
		oyk_errf(err, errsz, "no trajectories selected");
		return -1;
	} else if (kinds > 1) {
		rep->status = OYK_MINARI_MIXED;
		oyk_errf(err, errsz, "trajectories of %s joints", list);
		return -1;
	} else {
		rep->joints = only;
	}
	if (w->o->dataset_id)
		snprintf(rep->dataset_id, sizeof rep->dataset_id, "%s",
			 w->o->dataset_id);
	else
		snprintf(rep->dataset_id, sizeof rep->dataset_id,
			 NS_DEFAULT "/lab-j%d-v0", rep->joints);
	return 0;
}

/* Create main_data.hdf5 at path and the types its attributes use (HDF5's
 * own error printing off meanwhile). */
static int h5_open(struct w *w, const char *h5)
{
	H5Eget_auto2(H5E_DEFAULT, &w->old_func, &w->old_data);
	H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
	/* the root's links in creation order, as Minari's writer makes its
	 * file (h5py's track_order) */
	hid_t fcpl = H5Pcreate(H5P_FILE_CREATE);
	if (fcpl >= 0)
		H5Pset_link_creation_order(fcpl, H5P_CRT_ORDER_TRACKED |
					   H5P_CRT_ORDER_INDEXED);
	/* HDF5 1.10's file format (every h5py since 3.0 reads it): its
	 * chunk indexes and object headers halve the file of short
	 * episodes against the 1.8 format's B-trees */
	hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
	if (fapl >= 0)
		H5Pset_libver_bounds(fapl, H5F_LIBVER_V110, H5F_LIBVER_V110);
	w->file = H5Fcreate(h5, H5F_ACC_EXCL, fcpl >= 0 ? fcpl : H5P_DEFAULT,
			   fapl >= 0 ? fapl : H5P_DEFAULT);
	if (fcpl >= 0)
		H5Pclose(fcpl);
	if (fapl >= 0)
		H5Pclose(fapl);
	if (w->file < 0) {
		h5_fail(w, "create main_data.hdf5");
		return -1;
	}
	int8_t v = 0;
	w->booltype = H5Tenum_create(H5T_NATIVE_INT8);
	if (w->booltype < 0 || H5Tenum_insert(w->booltype, "FALSE", &v) < 0 ||
	    (v = 1, H5Tenum_insert(w->booltype, "TRUE", &v) < 0)) {
		h5_fail(w, "make the bool type");
		return -1;
	}
	w->strtype = H5Tcopy(H5T_C_S1);
	if (w->strtype < 0 || H5Tset_size(w->strtype, H5T_VARIABLE) < 0 ||
	    H5Tset_cset(w->strtype, H5T_CSET_UTF8) < 0) {
		h5_fail(w, "make the string type");
		return -1;
	}
	return 0;
}

/* Close main_data.hdf5 with its totals, end the snapshot, and write
 * metadata.json beside it, every file synced. */
static int finish_files(struct w *w, const struct oyk_export_filter *f,
			const char *h5, const char *data, const char *meta)
{
	/* Minari before 0.5 kept these on the file; 0.5 reads metadata.json */
	if (attr_i64(w, w->file, "total_episodes", w->rep->episodes) ||
	    attr_i64(w, w->file, "total_steps", w->rep->steps))
		return -1;
	herr_t cl = H5Fclose(w->file);
	w->file = -1;
	if (cl < 0) {
		h5_fail(w, "write main_data.hdf5");
		return -1;
	}
	if (oyk_replace_sync(h5, 0)) {
		oyk_errf(w->err, w->errsz, "cannot write '%s': %s", h5, strerror(errno));
		return -1;
	}
	sqlite3_exec(w->h, "COMMIT", NULL, NULL, NULL);
	w->in_txn = 0;

	/* dataset_size as Minari computes it: the data folder in MB, to one
	 * decimal */
	struct stat hs;
	double bytes = stat(h5, &hs) == 0 ? (double)hs.st_size : 0;
	struct oyk_buf b = OYK_BUF_INIT;
	metadata(w, &b, f, 0.0);
	double mb = round((bytes + (double)b.len) / 1e5) / 10.0;
	oyk_buf_reset(&b);
	metadata(w, &b, f, mb);
	int wrc = write_file(w, meta, &b);
	oyk_buf_free(&b);
	if (wrc || oyk_replace_sync(data, 1) || oyk_replace_sync(w->out.tmp, 1)) {
		if (!wrc)
			oyk_errf(w->err, w->errsz, "cannot write '%s': %s", data,
				 strerror(errno));
		return -1;
	}
	return 0;
}

int oyk_minari_write(struct oyk_db *db, const struct oyk_export_filter *f,
		     const struct oyk_minari_opts *o,
		     struct oyk_minari_report *rep, char *err, size_t errsz)
{
	static const struct oyk_export_filter none = { 0 };
	static const struct oyk_minari_opts defaults = { 0 };
	if (!f)
		f = &none;
	if (!o)
		o = &defaults;
	memset(rep, 0, sizeof *rep);
	rep->status = OYK_MINARI_FAILED;
	if (errsz)
		err[0] = '\0';
	if (!o->dir || !*o->dir)
		return oyk_errf(err, errsz, "no folder to write the dataset in");
	if (o->dataset_id && oyk_minari_id_check(o->dataset_id, err, errsz)) {
		rep->status = OYK_MINARI_USAGE;
		return -1;
	}

	struct w w = { 0 };
	w.o = o;
	w.rep = rep;
	w.err = err;
	w.errsz = errsz;
	w.h = oyk_db_handle(db);
	w.file = w.booltype = w.strtype = -1;
	int rc = -1;

	/* one snapshot: the joint counts and the episodes agree */
	if (sqlite3_exec(w.h, "BEGIN", NULL, NULL, NULL) != SQLITE_OK) {
		db_fail(&w);
		goto out;
	}
	w.in_txn = 1;
	if (choose_joints(&w, f))
		goto out;
	if (path_join(w.final, o->dir, rep->dataset_id)) {
		oyk_errf(err, errsz, "'%s': name too long", o->dir);
		goto out;
	}
	snprintf(rep->path, sizeof rep->path, "%s", w.final);
	struct stat st;
	if (lstat(w.final, &st) == 0 && !o->force) {
		rep->status = OYK_MINARI_EXISTS;
		oyk_errf(err, errsz, "'%s' exists", w.final);
		goto out;
	}

	if (make_parents(&w))
		goto out;
	if (oyk_replace_open(&w.out, w.final, 1, -1, err, errsz) < 0)
		goto out;
	char data[PATHSZ], h5[PATHSZ], meta[PATHSZ];
	if (path_join(data, w.out.tmp, "data") ||
	    path_join(h5, data, "main_data.hdf5") ||
	    path_join(meta, data, "metadata.json")) {
		oyk_errf(err, errsz, "'%s': name too long", w.final);
		goto out;
	}
	if (mkdir(data, 0777)) {
		oyk_errf(err, errsz, "cannot make '%s': %s", data,
			 strerror(errno));
		goto out;
	}

	if (h5_open(&w, h5))
		goto out;

	if (episodes(&w, f, rep->joints))
		goto out;
	if (rep->episodes == 0) {
		rep->status = OYK_MINARI_DAMAGED;
		oyk_errf(err, errsz, "every selected trajectory (%" PRId64 ") "
			 "is damaged: no dataset written", rep->skipped);
		goto out;
	}
	if (finish_files(&w, f, h5, data, meta))
		goto out;
	if (o->stop && *o->stop) {
		rep->status = OYK_MINARI_STOPPED;
		oyk_errf(err, errsz, "stopped");
		goto out;
	}
	if (place(&w))
		goto out;
	rep->status = OYK_MINARI_WRITTEN;
	rc = 0;
out:
	if (w.in_txn)
		sqlite3_exec(w.h, "ROLLBACK", NULL, NULL, NULL);
	cleanup(&w);
	if (w.booltype >= 0)
		H5Tclose(w.booltype);
	if (w.strtype >= 0)
		H5Tclose(w.strtype);
	if (w.old_func || w.old_data)
		H5Eset_auto2(H5E_DEFAULT, w.old_func, w.old_data);
	oyk_traj_free(&w.t);
	free(w.dbuf);
	free(w.bbuf);
	free(w.runs);
	if (rc)
		rep->episodes = rep->steps = 0;
	return rc;
}
