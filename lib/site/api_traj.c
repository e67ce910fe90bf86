/* api_traj — one genome's trajectory (/api/dataset/trajectories): JSON
 * made whole, or Parquet streamed as an export. */
#include <math.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "site/siteint.h"

/* The arguments of /api/dataset/trajectories: genome (required) and
 * format (json or parquet). 0, or an HTTP status with the error in out. */
static int traj_args(const char *q, char id[OYK_ID_LEN + 1], int *parquet,
		     struct oyk_buf *out)
{
	char name[64], value[256], err[400];
	int seen_genome = 0, seen_format = 0, r;
	const char *p = q;
	*parquet = 0;
	while ((r = oyk_api_next_pair(&p, name, sizeof name, value, sizeof value, err,
			      sizeof err)) > 0) {
		if (!strcmp(name, "genome")) {
			if (seen_genome++)
				return oyk_json_error(out, 400, "genome is given twice");
			if (!oyk_id_valid(value)) {
				snprintf(err, sizeof err, "genome: '%.64s' is not "
					 "a genome id (32 lower-case hex digits)",
					 value);
				return oyk_json_error(out, 400, err);
			}
			memcpy(id, value, OYK_ID_LEN + 1);
		} else if (!strcmp(name, "format")) {
			if (seen_format++)
				return oyk_json_error(out, 400, "format is given twice");
			if (strcmp(value, "json") && strcmp(value, "parquet")) {
				snprintf(err, sizeof err, "format: '%.64s' is not "
					 "one of json, parquet", value);
				return oyk_json_error(out, 400, err);
			}
			*parquet = !strcmp(value, "parquet");
		} else {
			snprintf(err, sizeof err, "'%.64s' is not a parameter here "
				 "(genome, format)", name);
			return oyk_json_error(out, 400, err);
		}
	}
	if (r < 0)
		return oyk_json_error(out, 400, err);
	if (!seen_genome)
		return oyk_json_error(out, 400, "genome is needed: ?genome=ID, the "
			     "genome's 32 lower-case hex digits");
	return 0;
}

/* Genome id's trajectory from the record into t: 0, or an HTTP status
 * with the error in out. A genome without one is told apart from a
 * genome that is not there; a blob that does not hold what its row says
 * is the record's damage (500), not its unavailability (503). */
static int traj_load(struct oyk_api *a, const char *id, struct oyk_traj *t,
		     struct oyk_traj_info *info, struct oyk_buf *out)
{
	sqlite3 *h;
	char err[400], msg[600];
	if (oyk_api_db(a, &h))
		return oyk_api_unreadable(a, out);
	if (!h)
		return oyk_json_error(out, 404, "no such genome");
	int r = oyk_db_trajectory_get(a->db, id, t, info, err, sizeof err);
	if (r < 0) {
		if (r == OYK_E_DAMAGED)
			return oyk_json_error(out, 500, err);
		snprintf(msg, sizeof msg, "cannot read the record: %s", err);
		return oyk_json_error(out, 503, msg);
	}
	if (r == 0) {
		sqlite3_stmt *st = oyk_api_prep(h, "SELECT 1 FROM genomes WHERE id = ?");
		if (!st)
			return oyk_api_unavailable(out, h);
		sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
		int rc = sqlite3_step(st);
		sqlite3_finalize(st);
		if (rc == SQLITE_DONE)
			return oyk_json_error(out, 404, "no such genome");
		if (rc != SQLITE_ROW)
			return oyk_api_unavailable(out, h);
		snprintf(msg, sizeof msg, "genome %s has no trajectory: it was "
			 "not recorded (oyk-evolve --record-trajectories records "
			 "them)", id);
		return oyk_json_error(out, 404, msg);
	}
	if (strcmp(info->sha256, info->content_sha256) ||
	    info->n_joints != t->n_joints || info->hz != t->hz ||
	    info->n_samples != t->n) {
		snprintf(msg, sizeof msg, "trajectory of %s: its content does "
			 "not match its row (sha256, joints, rate or samples: a "
			 "damaged record; oyk-eval --verify tells more)", id);
		return oyk_json_error(out, 500, msg);
	}
	return 0;
}

/* n float32 values of column col of a row-major array of stride values
 * a row, as a JSON array. */
static void f32_column(struct oyk_buf *out, const float *v, long n, int stride,
		       int col)
{
	oyk_buf_puts(out, "[");
	for (long i = 0; i < n; i++) {
		if (i)
			oyk_buf_append(out, ",", 1);
		oyk_buf_f32(out, v[i * stride + col]);
	}
	oyk_buf_puts(out, "]");
}

/* k columns from first on, as an array of k arrays. */
static void f32_columns(struct oyk_buf *out, const float *v, long n, int stride,
			int first, int k)
{
	oyk_buf_puts(out, "[");
	for (int c = 0; c < k; c++) {
		if (c)
			oyk_buf_append(out, ",", 1);
		f32_column(out, v, n, stride, first + c);
	}
	oyk_buf_puts(out, "]");
}

/* The trajectory column by column (what a plot takes), values as the
 * export's long format has them: t rounded to the microsecond (whole
 * steps), the float32 values in their shortest form. */
static void traj_json(struct oyk_buf *out, const char *id,
		      const struct oyk_traj *t, const struct oyk_traj_info *info)
{
	long n = t->n;
	int nj = t->n_joints;
	oyk_json_printf(out, "{\"genome_id\":%j,\"run_id\":%lld,"
		        "\"generation\":%ld,\"hz\":%d,\"n_joints\":%d,"
		        "\"n_samples\":%ld,\"fitness\":", id,
		        (long long)info->run_id, info->generation, t->hz, nj, n);
	oyk_buf_real_or_null(out, info->fitness);
	oyk_json_printf(out, ",\"sha256\":%j,\"columns\":{\"t\":[",
		        info->sha256);
	for (long i = 0; i < n; i++) {
		if (i)
			oyk_buf_append(out, ",", 1);
		oyk_buf_real_or_null(out, round(t->step[i] * t->timestep * 1e6) / 1e6);
	}
	oyk_buf_puts(out, "],\"fitness_so_far\":[");
	for (long i = 0; i < n; i++) {
		if (i)
			oyk_buf_append(out, ",", 1);
		oyk_buf_real_or_null(out, t->fso[i]);
	}
	oyk_buf_puts(out, "],\"joint_angles\":");
	f32_columns(out, t->obs, n, nj + 3, 0, nj);
	oyk_buf_puts(out, ",\"root_velocity\":");
	f32_columns(out, t->obs, n, nj + 3, nj, 3);
	oyk_buf_puts(out, ",\"actions\":");
	f32_columns(out, t->act, n, nj, 0, nj);
	oyk_buf_puts(out, ",\"root_pose\":");
	f32_columns(out, t->pose, n, OYK_TRAJ_POSE, 0, OYK_TRAJ_POSE);
	oyk_buf_puts(out, "}}");
}

/* Answer /api/dataset/trajectories up to the stream: the status with the
 * answer in out (the JSON trajectory, or an error), or 0 with id set
 * when a Parquet file of it is to be streamed. */
int oyk_api_trajectory(struct oyk_api *a, const char *q, char id[OYK_ID_LEN + 1],
		      struct oyk_buf *out)
{
	int parquet, status;
	if ((status = traj_args(q, id, &parquet, out)))
		return status;
	struct oyk_traj t;
	struct oyk_traj_info info;
	memset(&t, 0, sizeof t);
	/* a Parquet file is checked whole first: once its bytes flow, a
	 * damaged blob could only cut it short */
	if (!(status = traj_load(a, id, &t, &info, out)) && !parquet) {
		traj_json(out, id, &t, &info);
		status = 200;
	}
	oyk_traj_free(&t);
	return status;
}

struct oyk_api_export *oyk_api_trajectory_new(struct oyk_api *a,
					      const char *query,
					      const char **type,
					      char filename[64], int *status,
					      struct oyk_buf *out)
{
	char id[OYK_ID_LEN + 1];
	oyk_buf_reset(out);
	if ((*status = oyk_api_trajectory(a, query, id, out)))
		return NULL;
	struct oyk_api_export *x = calloc(1, sizeof *x);
	if (!x) {
		*status = oyk_json_error(out, 503, "out of memory");
		return NULL;
	}
	memcpy(x->genome, id, sizeof x->genome);
	x->args.filter.genome = x->genome;
	if ((*status = oyk_api_export_open(a, x, OYK_TABLE_TRAJECTORIES,
				   OYK_FORMAT_PARQUET, out))) {
		oyk_api_export_free(x);
		return NULL;
	}
	*type = oyk_api_content_types[OYK_FORMAT_PARQUET];
	snprintf(filename, 64, "trajectory-%s.parquet", id);
	*status = 200;
	return x;
}
