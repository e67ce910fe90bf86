/* export — the record's tables as JSON Lines, CSV or Parquet, read in one
 * snapshot and written in bounded steps, so that a table of any size
 * goes out in constant memory (a Parquet row group at most) and a server
 * can interleave it with its other work.
 *
 * Every table is one SELECT whose columns are described once below (name,
 * type, nullable); the three writers follow that description. */
#include <ctype.h>
#include <errno.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "record/recordint.h"

#define STEP_BYTES 65536             /* rows read per step, by their size */
#define GROUP_BYTES (16u << 20)      /* a Parquet row group's values */
#define GROUP_ROWS 1000000

enum col_type { C_INT, C_REAL, C_TEXT, C_JSON /* text that is JSON */,
		C_F32 /* a float32 of a trajectory */ };

struct col {
	const char *name;
	enum col_type type;
	int nullable;
};

struct table {
	const char *name;
	const struct col *cols;
	int ncols;
	/* the SELECT up to its WHERE, and its ORDER BY */
	const char *select, *order;
	/* the filters' column expressions: NULL for one it does not take */
	struct oyk_export_cols where;
};

static const struct col genomes_cols[] = {
	{ "id", C_TEXT, 0 }, { "run_id", C_INT, 0 },
	{ "parent_id", C_TEXT, 1 }, { "generation", C_INT, 0 },
	{ "fitness", C_REAL, 0 }, { "n_segments", C_INT, 0 },
	{ "n_joints", C_INT, 0 }, { "created_at", C_REAL, 0 },
	{ "lineage", C_TEXT, 0 }, { "genome_json", C_JSON, 0 },
};
static const struct col generations_cols[] = {
	{ "run_id", C_INT, 0 }, { "generation", C_INT, 0 },
	{ "best_fitness", C_REAL, 0 }, { "mean_fitness", C_REAL, 0 },
	{ "finished_at", C_REAL, 0 },
};
static const struct col populations_cols[] = {
	{ "run_id", C_INT, 0 }, { "generation", C_INT, 0 },
	{ "slot", C_INT, 0 }, { "genome_id", C_TEXT, 0 },
	{ "fitness", C_REAL, 0 }, { "origin", C_TEXT, 0 },
};
static const struct col lineage_cols[] = {
	{ "genome_id", C_TEXT, 0 }, { "parent_id", C_TEXT, 1 },
	{ "root_id", C_TEXT, 0 }, { "label", C_TEXT, 0 },
	{ "depth", C_INT, 0 }, { "run_id", C_INT, 0 },
	{ "born_generation", C_INT, 0 },
};
static const struct col runs_cols[] = {
	{ "id", C_INT, 0 }, { "started_at", C_REAL, 0 }, { "seed", C_INT, 0 },
	{ "generations_target", C_INT, 1 }, { "eval_duration", C_REAL, 1 },
	{ "oyk_version", C_TEXT, 1 }, { "generations", C_INT, 0 },
	{ "genomes", C_INT, 0 },
};

static const struct col sustain_cols[] = {
	{ "genome_id", C_TEXT, 0 }, { "run_id", C_INT, 0 },
	{ "generation", C_INT, 0 }, { "lineage", C_TEXT, 0 },
	{ "fitness", C_REAL, 0 }, { "duration", C_REAL, 0 },
	{ "seconds", C_REAL, 0 }, { "density", C_REAL, 0 },
	{ "sustained_distance", C_REAL, 0 }, { "computed_at", C_REAL, 0 },
};

#define N(a) ((int)(sizeof a / sizeof *a))

static const struct table tables[] = {
	[OYK_TABLE_GENOMES] = {
		"genomes", genomes_cols, N(genomes_cols),
		"SELECT g.id, g.run_id, g.parent_id, g.generation, g.fitness, "
		"g.n_segments, g.n_joints, g.created_at, l.label, g.genome_json "
		"FROM genomes g JOIN lineage l ON l.genome_id = g.id",
		"g.rowid",
		/* "+": no index for the filters, so that the rows come in
		 * rowid order as they are read, never sorted first */
		{ "+g.run_id", "+g.generation", "+g.fitness", "+l.label",
		  "g.id", "+g.n_joints" },
	},
	[OYK_TABLE_GENERATIONS] = {
		"generations", generations_cols, N(generations_cols),
		"SELECT run_id, generation, best_fitness, mean_fitness, "
		"finished_at FROM generations",
		"run_id, generation",
		{ "run_id", "generation", NULL, NULL, NULL, NULL },
	},
	[OYK_TABLE_POPULATIONS] = {
		"populations", populations_cols, N(populations_cols),
		"SELECT run_id, generation, slot, genome_id, fitness, origin "
		"FROM populations",
		"run_id, generation, slot",
		{ "run_id", "generation", "fitness", NULL, NULL, NULL },
	},
	[OYK_TABLE_LINEAGE] = {
		"lineage", lineage_cols, N(lineage_cols),
		"SELECT l.genome_id, g.parent_id, l.root_id, l.label, "
		"g.generation, l.run_id, l.born_generation FROM genomes g "
		"JOIN lineage l ON l.genome_id = g.id",
		"g.rowid",
		{ "+l.run_id", "+g.generation", NULL, "+l.label", NULL, NULL },
	},
	[OYK_TABLE_RUNS] = {
		"runs", runs_cols, N(runs_cols),
		"SELECT r.id, r.started_at, r.seed, s.generations_target, "
		"s.eval_duration, s.oyk_version, (SELECT count(*) FROM "
		"generations x WHERE x.run_id = r.id), (SELECT count(*) FROM "
		"genomes y WHERE y.run_id = r.id) FROM runs r LEFT JOIN "
		"run_settings s ON s.run_id = r.id",
		"r.id",
		{ "r.id", NULL, NULL, NULL, NULL, NULL },
	},
	[OYK_TABLE_TRAJECTORIES] = {
		/* the columns depend on the joints filter: see traj_columns */
		"trajectories", NULL, 0,
		"SELECT t.genome_id, t.run_id, t.generation, t.sha256, t.data "
		"FROM trajectories t JOIN genomes g ON g.id = t.genome_id "
		"JOIN lineage l ON l.genome_id = t.genome_id",
		"t.rowid",
		{ "+t.run_id", "+t.generation", "+g.fitness", "+l.label",
		  "t.genome_id", "+t.n_joints" },
	},
	[OYK_TABLE_SUSTAIN] = {
		/* the sustain table's own order (its key): a few thousand rows */
		"sustain", sustain_cols, N(sustain_cols),
		"SELECT s.genome_id, g.run_id, g.generation, l.label, g.fitness, "
		"s.duration, s.seconds, s.density, s.distance, s.computed_at "
		"FROM sustain s JOIN genomes g ON g.id = s.genome_id "
		"JOIN lineage l ON l.genome_id = s.genome_id",
		"s.genome_id",
		{ "+g.run_id", "+g.generation", "+g.fitness", "+l.label",
		  "s.genome_id", "+g.n_joints" },
	},
};

static const char *const format_names[] = { "jsonl", "csv", "parquet" };

int oyk_export_table_of(const char *name)
{
	for (int i = 0; i < N(tables); i++)
		if (!strcmp(name, tables[i].name))
			return i;
	return -1;
}

int oyk_export_format_of(const char *name)
{
	for (int i = 0; i < N(format_names); i++)
		if (!strcmp(name, format_names[i]))
			return i;
	return -1;
}

const char *oyk_export_table_name(enum oyk_export_table t)
{
	return (int)t >= 0 && (int)t < N(tables) ? tables[t].name : "?";
}

const char *oyk_export_format_name(enum oyk_export_format f)
{
	return (int)f >= 0 && (int)f < N(format_names) ? format_names[f] : "?";
}

/* ---- filters from text ---- */

static int parse_int64(const char *s, size_t n, int64_t *out)
{
	char buf[32];
	if (n == 0 || n >= sizeof buf)
		return -1;
	memcpy(buf, s, n);
	buf[n] = '\0';
	char *end;
	if (buf[0] != '-' && (buf[0] < '0' || buf[0] > '9'))
		return -1;
	errno = 0;
	long long v = strtoll(buf, &end, 10);
	if (*end || end == buf || errno == ERANGE)
		return -1;
	*out = v;
	return 0;
}

static int parse_double(const char *s, size_t n, double *out)
{
	char buf[64];
	if (n == 0 || n >= sizeof buf)
		return -1;
	memcpy(buf, s, n);
	buf[n] = '\0';
	char *end;
	/* strtod would skip any leading white space (a %0C or %0B of a
	 * query among it); the text is the number alone */
	if (isspace((unsigned char)buf[0]))
		return -1;
	double v = strtod(buf, &end);
	if (*end || end == buf || !isfinite(v))
		return -1;
	*out = v;
	return 0;
}

int oyk_export_filter_set(struct oyk_export_filter *f, const char *key,
			  const char *value, char *err, size_t errsz)
{
	if (!strcmp(key, "run")) {
		int64_t run;
		if (parse_int64(value, strlen(value), &run) || run < 1)
			return oyk_errf(err, errsz, "run: '%s' is not a run id "
					"(a whole number, 1 or more)", value);
		f->run = run;
		return 0;
	}
	if (!strcmp(key, "lineage")) {
		if (!*value)
			return oyk_errf(err, errsz, "lineage: empty label");
		if (!oyk_utf8_valid(value, strlen(value)))
			return oyk_errf(err, errsz, "lineage: the label is not "
					"UTF-8");
		f->lineage = value;
		return 0;
	}
	if (!strcmp(key, "genome")) {
		if (!oyk_id_valid(value))
			return oyk_errf(err, errsz, "genome: '%.64s' is not a "
					"genome id (32 lower-case hex digits)",
					value);
		f->genome = value;
		return 0;
	}
	if (!strcmp(key, "joints")) {
		int64_t j;
		if (parse_int64(value, strlen(value), &j) || j < OYK_SEG_MIN - 1 ||
		    j > OYK_JOINT_MAX)
			return oyk_errf(err, errsz, "joints: '%s' is not a joint "
					"count (%d to %d)", value,
					OYK_SEG_MIN - 1, OYK_JOINT_MAX);
		f->joints = (int)j;
		return 0;
	}
	int gen = !strcmp(key, "generation");
	if (!gen && strcmp(key, "fitness"))
		return oyk_errf(err, errsz, "'%s' is not a filter (run, "
				"generation, fitness, lineage, genome, joints)",
				key);
	const char *colon = strchr(value, ':');
	if (!colon || strchr(colon + 1, ':'))
		return oyk_errf(err, errsz, "%s: '%s' is not a range MIN:MAX",
				key, value);
	size_t ln = (size_t)(colon - value), rn = strlen(colon + 1);
	if (!ln && !rn)
		return oyk_errf(err, errsz, "%s: '%s' is an empty range", key,
				value);
	if (gen) {
		int64_t lo = INT64_MIN, hi = INT64_MAX;
		if ((ln && parse_int64(value, ln, &lo)) ||
		    (rn && parse_int64(colon + 1, rn, &hi)))
			return oyk_errf(err, errsz, "generation: '%s' is not a "
					"range of whole numbers MIN:MAX", value);
		if (lo > hi)
			return oyk_errf(err, errsz, "generation: '%s': MIN is "
					"above MAX", value);
		f->has_generation = 1;
		f->generation_min = lo < LONG_MIN ? LONG_MIN : (long)lo;
		f->generation_max = hi > LONG_MAX ? LONG_MAX : (long)hi;
		return 0;
	}
	double lo = -INFINITY, hi = INFINITY;
	if ((ln && parse_double(value, ln, &lo)) ||
	    (rn && parse_double(colon + 1, rn, &hi)))
		return oyk_errf(err, errsz, "fitness: '%s' is not a range of "
				"numbers MIN:MAX", value);
	if (lo > hi)
		return oyk_errf(err, errsz, "fitness: '%s': MIN is above MAX",
				value);
	f->has_fitness = 1;
	f->fitness_min = lo;
	f->fitness_max = hi;
	return 0;
}

/* ---- the export ---- */

#define MAX_COLS 40

struct oyk_export {
	const struct table *t;
	const struct col *cols; /* the table's, or (trajectories) dyn */
	int ncols;
	struct col dyn[MAX_COLS];
	char dyn_names[MAX_COLS][16];
	/* trajectories: the episode being written out, sample by sample */
	struct oyk_traj traj;
	long ti;
	int traj_joints;  /* obs and act columns for this many joints */
	char traj_id[OYK_ID_LEN + 1];
	int64_t traj_run, traj_gen;
	enum oyk_export_format format;
	sqlite3 *h;
	sqlite3_stmt *st;
	int in_txn;
	int started; /* header or magic written */
	int done;
	int64_t rows;
	struct oyk_parquet_writer *pq;
	struct oyk_buf *out; /* where the Parquet sink appends, during a step */
	struct oyk_parquet_value *vals;
	struct oyk_buf scratch;
};

static int pq_sink(void *ctx, const void *data, size_t len)
{
	struct oyk_export *e = ctx;
	oyk_buf_append(e->out, data, len);
	return 0;
}

static int db_error(struct oyk_export *e, char *err, size_t errsz)
{
	return oyk_db_sql_error(e->h, "cannot read the record", err, errsz);
}

/* Provenance for the Parquet footer: the runs the rows come from. */
static int provenance(struct oyk_export *e, const struct oyk_export_filter *f,
		      char *err, size_t errsz)
{
	sqlite3_stmt *st;
	const char *sql = f->run ? "SELECT id, seed, started_at FROM runs WHERE "
				   "id = ? ORDER BY id"
				 : "SELECT id, seed, started_at FROM runs ORDER BY id";
	if (sqlite3_prepare_v2(e->h, sql, -1, &st, NULL) != SQLITE_OK)
		return db_error(e, err, errsz);
	if (f->run)
		sqlite3_bind_int64(st, 1, f->run);
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_buf_puts(&b, "[");
	int n = 0, rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		/* the seed as a string: JSON readers keep 53 bits of a number */
		oyk_buf_printf(&b, "%s{\"id\":%lld,\"seed\":\"%llu\",\"started_at\":",
			       n++ ? "," : "",
			       (long long)sqlite3_column_int64(st, 0),
			       (unsigned long long)sqlite3_column_int64(st, 1));
		oyk_buf_real(&b, sqlite3_column_double(st, 2));
		oyk_buf_puts(&b, "}");
	}
	sqlite3_finalize(st);
	oyk_buf_puts(&b, "]");
	if (rc != SQLITE_DONE) {
		oyk_buf_free(&b);
		return db_error(e, err, errsz);
	}
	char schema[16];
	snprintf(schema, sizeof schema, "%d", oyk_db_schema_version());
	int bad = oyk_parquet_meta(e->pq, "oyk.dataset_schema", "1", err, errsz) ||
		  oyk_parquet_meta(e->pq, "oyk.version", OYK_VERSION, err, errsz) ||
		  oyk_parquet_meta(e->pq, "oyk.db_schema", schema, err, errsz) ||
		  oyk_parquet_meta(e->pq, "oyk.table", e->t->name, err, errsz) ||
		  oyk_parquet_meta(e->pq, "oyk.runs", b.data, err, errsz);
	oyk_buf_free(&b);
	return bad ? -1 : 0;
}

static void describe_filter(struct oyk_buf *b, const struct oyk_export_filter *f)
{
	oyk_buf_puts(b, "{");
	int n = 0;
	if (f->run)
		oyk_buf_printf(b, "%s\"run\":%lld", n++ ? "," : "", (long long)f->run);
	if (f->has_generation) {
		oyk_buf_printf(b, "%s\"generation\":[", n++ ? "," : "");
		if (f->generation_min == LONG_MIN)
			oyk_buf_puts(b, "null");
		else
			oyk_buf_printf(b, "%ld", f->generation_min);
		if (f->generation_max == LONG_MAX)
			oyk_buf_puts(b, ",null]");
		else
			oyk_buf_printf(b, ",%ld]", f->generation_max);
	}
	if (f->has_fitness) {
		oyk_buf_printf(b, "%s\"fitness\":[", n++ ? "," : "");
		if (isfinite(f->fitness_min))
			oyk_buf_real(b, f->fitness_min);
		else
			oyk_buf_puts(b, "null");
		oyk_buf_puts(b, ",");
		if (isfinite(f->fitness_max))
			oyk_buf_real(b, f->fitness_max);
		else
			oyk_buf_puts(b, "null");
		oyk_buf_puts(b, "]");
	}
	if (f->lineage) {
		oyk_buf_printf(b, "%s\"lineage\":", n++ ? "," : "");
		oyk_json_print_string(b, f->lineage, strlen(f->lineage));
	}
	oyk_buf_puts(b, "}");
}

/* trajectories, long format: genome_id, run_id, generation, step, t,
 * obs_0.., act_0.., fitness_so_far, root pose. With a joints filter the
 * obs and act columns are exactly that creature's; otherwise there are as
 * many as the largest creature has, null where one has fewer. */
static const char *const pose_names[OYK_TRAJ_POSE] = {
	"root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz",
};

static void traj_columns(struct oyk_export *e, int joints)
{
	int k = 0, nj = joints ? joints : OYK_JOINT_MAX, opt = joints == 0;
	static const struct col head[] = {
		{ "genome_id", C_TEXT, 0 }, { "run_id", C_INT, 0 },
		{ "generation", C_INT, 0 }, { "step", C_INT, 0 },
		{ "t", C_REAL, 0 },
	};
	for (int i = 0; i < N(head); i++)
		e->dyn[k++] = head[i];
	for (int i = 0; i < nj + 3; i++) {
		/* the last three are the root velocity, present for all */
		snprintf(e->dyn_names[k], sizeof e->dyn_names[k], "obs_%d", i);
		e->dyn[k] = (struct col){ e->dyn_names[k], C_F32,
					  opt && i >= OYK_SEG_MIN - 1 &&
						  i < nj };
		k++;
	}
	for (int i = 0; i < nj; i++) {
		snprintf(e->dyn_names[k], sizeof e->dyn_names[k], "act_%d", i);
		e->dyn[k] = (struct col){ e->dyn_names[k], C_F32,
					  opt && i >= OYK_SEG_MIN - 1 };
		k++;
	}
	e->dyn[k++] = (struct col){ "fitness_so_far", C_REAL, 0 };
	for (int i = 0; i < OYK_TRAJ_POSE; i++)
		e->dyn[k++] = (struct col){ pose_names[i], C_F32, 0 };
	e->cols = e->dyn;
	e->ncols = k;
	e->traj_joints = nj;
}

int oyk_export_filter_check(enum oyk_export_table t,
			    const struct oyk_export_filter *filter, char *err,
			    size_t errsz)
{
	if ((int)t < 0 || (int)t >= N(tables))
		return oyk_errk(err, errsz, OYK_E_INPUT, "no such table");
	const struct table *tb = &tables[t];
	const struct oyk_export_cols *c = &tb->where;
	const char *refused = filter->run && !c->run ? "run"
		: filter->has_generation && !c->generation ? "generation"
		: filter->has_fitness && !c->fitness ? "fitness"
		: filter->lineage && !c->lineage ? "lineage"
		: filter->genome && !c->genome ? "genome"
		: filter->joints && !c->joints ? "joints" : NULL;
	if (refused)
		return oyk_errk(err, errsz, OYK_E_FILTER, "the %s table has no %s "
				"filter", tb->name, refused);
	return 0;
}

/* One term: lead before the first, " AND " before the others. */
static void term(struct oyk_buf *sql, int *n, const char *lead,
		 const char *fmt, const char *col, int p)
{
	oyk_buf_puts(sql, (*n)++ ? " AND " : lead);
	oyk_buf_printf(sql, fmt, col, p, p + 1);
}

int oyk_export_filter_sql(struct oyk_buf *sql,
			  const struct oyk_export_filter *f,
			  const struct oyk_export_cols *c, const char *lead,
			  int base)
{
	int n = 0;
	if (f->run && c->run)
		term(sql, &n, lead, "%s = ?%d", c->run, base);
	if (f->has_generation && c->generation)
		term(sql, &n, lead, "%s BETWEEN ?%d AND ?%d", c->generation,
		     base + 1);
	if (f->has_fitness && c->fitness)
		term(sql, &n, lead, "%s BETWEEN ?%d AND ?%d", c->fitness,
		     base + 3);
	if (f->lineage && c->lineage)
		term(sql, &n, lead, "%s = ?%d", c->lineage, base + 5);
	if (f->genome && c->genome)
		term(sql, &n, lead, "%s = ?%d", c->genome, base + 6);
	if (f->joints && c->joints)
		term(sql, &n, lead, "%s = ?%d", c->joints, base + 7);
	return n;
}

void oyk_export_filter_bind(struct sqlite3_stmt *st,
			    const struct oyk_export_filter *f,
			    const struct oyk_export_cols *c, int base)
{
	if (f->run && c->run)
		sqlite3_bind_int64(st, base, f->run);
	if (f->has_generation && c->generation) {
		sqlite3_bind_int64(st, base + 1, f->generation_min);
		sqlite3_bind_int64(st, base + 2, f->generation_max);
	}
	if (f->has_fitness && c->fitness) {
		sqlite3_bind_double(st, base + 3, f->fitness_min);
		sqlite3_bind_double(st, base + 4, f->fitness_max);
	}
	if (f->lineage && c->lineage)
		sqlite3_bind_text(st, base + 5, f->lineage, -1,
				  SQLITE_TRANSIENT);
	if (f->genome && c->genome)
		sqlite3_bind_text(st, base + 6, f->genome, -1,
				  SQLITE_TRANSIENT);
	if (f->joints && c->joints)
		sqlite3_bind_int(st, base + 7, f->joints);
}

struct oyk_export *oyk_export_new(struct oyk_db *db, enum oyk_export_table t,
				  enum oyk_export_format f,
				  const struct oyk_export_filter *filter,
				  char *err, size_t errsz)
{
	static const struct oyk_export_filter none = { 0 };
	if ((int)t < 0 || (int)t >= N(tables) || (int)f < 0 ||
	    (int)f >= N(format_names)) {
		oyk_errf(err, errsz, "no such table or format");
		return NULL;
	}
	const struct table *tb = &tables[t];
	if (!filter)
		filter = &none;
	if (oyk_export_filter_check(t, filter, err, errsz))
		return NULL;
	struct oyk_export *e = calloc(1, sizeof *e);
	if (e) {
		e->cols = tb->cols;
		e->ncols = tb->ncols;
		if (t == OYK_TABLE_TRAJECTORIES)
			traj_columns(e, filter->joints);
	}
	if (!e || !(e->vals = calloc(e->ncols, sizeof *e->vals))) {
		free(e);
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	e->t = tb;
	e->format = f;
	e->h = oyk_db_handle(db);
	e->scratch = (struct oyk_buf)OYK_BUF_INIT;

	struct oyk_buf sql = OYK_BUF_INIT;
	oyk_buf_puts(&sql, tb->select);
	oyk_export_filter_sql(&sql, filter, &tb->where, " WHERE ", 1);
	oyk_buf_printf(&sql, " ORDER BY %s", tb->order);

	/* one snapshot for the whole file, taken now: a BEGIN alone waits
	 * for the first step (a producer thread's, maybe much later), and a
	 * checkpoint in between would let the file see later commits */
	if (sqlite3_exec(e->h, "BEGIN", NULL, NULL, NULL) != SQLITE_OK) {
		db_error(e, err, errsz);
		goto fail;
	}
	e->in_txn = 1;
	if (sqlite3_exec(e->h, "SELECT 1 FROM sqlite_schema LIMIT 1", NULL, NULL,
			 NULL) != SQLITE_OK) {
		db_error(e, err, errsz);
		goto fail;
	}
	if (sqlite3_prepare_v2(e->h, sql.data, -1, &e->st, NULL) != SQLITE_OK) {
		if (oyk_db_no_tables(e->h))
			oyk_errf(err, errsz, "the record has no tables yet "
				 "(oyk-evolve is making it?)");
		else
			db_error(e, err, errsz);
		goto fail;
	}
	oyk_export_filter_bind(e->st, filter, &tb->where, 1);

	if (f == OYK_FORMAT_PARQUET) {
		struct oyk_parquet_column cols[MAX_COLS];
		for (int i = 0; i < e->ncols; i++)
			cols[i] = (struct oyk_parquet_column){
				e->cols[i].name,
				e->cols[i].type == C_INT ? OYK_PARQUET_INT64
				: e->cols[i].type == C_REAL ? OYK_PARQUET_DOUBLE
				: e->cols[i].type == C_F32 ? OYK_PARQUET_FLOAT
							   : OYK_PARQUET_STRING,
				e->cols[i].nullable,
			};
		struct oyk_buf magic = OYK_BUF_INIT;
		e->out = &magic;
		e->pq = oyk_parquet_new(cols, e->ncols, GROUP_ROWS, GROUP_BYTES,
				   pq_sink, e, err, errsz);
		if (e->pq && provenance(e, filter, err, errsz) == 0) {
			struct oyk_buf fb = OYK_BUF_INIT;
			describe_filter(&fb, filter);
			int bad = oyk_parquet_meta(e->pq, "oyk.filter", fb.data, err,
					      errsz);
			oyk_buf_free(&fb);
			if (!bad) {
				/* the magic waits in scratch for the first step */
				oyk_buf_free(&e->scratch);
				e->scratch = magic;
				e->out = NULL;
				oyk_buf_free(&sql);
				return e;
			}
		}
		oyk_buf_free(&magic);
		e->out = NULL;
		goto fail;
	}
	oyk_buf_free(&sql);
	return e;
fail:
	oyk_buf_free(&sql);
	oyk_export_free(e);
	return NULL;
}

/* One policy for every format: text that is not UTF-8 (SQLite takes any
 * bytes) stops the export, naming the row, rather than going out as
 * invalid JSON, CSV or Parquet. */
static int check_text(struct oyk_export *e, char *err, size_t errsz)
{
	for (int i = 0; i < e->ncols; i++) {
		const struct oyk_parquet_value *v = &e->vals[i];
		if ((e->cols[i].type != C_TEXT && e->cols[i].type != C_JSON) ||
		    v->null || oyk_utf8_valid(v->s, v->len))
			continue;
		const struct oyk_parquet_value *key = &e->vals[0];
		return oyk_errf(err, errsz, "%s: row %lld (%s %.40s): %s is not "
				"UTF-8", e->t->name, (long long)e->rows,
				e->cols[0].name, key->null ? "null" : key->s,
				e->cols[i].name);
	}
	return 0;
}

/* The row of the statement into the cells; *bytes grows by its size. */
static void sql_cells(struct oyk_export *e, size_t *bytes)
{
	for (int i = 0; i < e->ncols; i++) {
		struct oyk_parquet_value *v = &e->vals[i];
		memset(v, 0, sizeof *v);
		if (sqlite3_column_type(e->st, i) == SQLITE_NULL) {
			v->null = 1;
			continue;
		}
		switch (e->cols[i].type) {
		case C_INT:
			v->i = sqlite3_column_int64(e->st, i);
			*bytes += 8;
			break;
		case C_REAL:
		case C_F32:
			v->d = sqlite3_column_double(e->st, i);
			*bytes += 8;
			break;
		case C_TEXT:
		case C_JSON:
			v->s = (const char *)sqlite3_column_text(e->st, i);
			v->len = sqlite3_column_bytes(e->st, i);
			*bytes += v->len + 4;
			break;
		}
	}
}

static void f32_cell(struct oyk_parquet_value *v, float x)
{
	v->null = 0;
	v->d = x;
}

/* The next sample into the cells: 1, 0 when no episode is left, -1 with
 * a message (a damaged blob stops the export: the file would lie). */
static int traj_cells(struct oyk_export *e, size_t *bytes, char *err,
		      size_t errsz)
{
	while (e->ti >= e->traj.n) {
		int rc = sqlite3_step(e->st);
		if (rc == SQLITE_DONE)
			return 0;
		if (rc != SQLITE_ROW)
			return db_error(e, err, errsz);
		const char *id = (const char *)sqlite3_column_text(e->st, 0);
		snprintf(e->traj_id, sizeof e->traj_id, "%s", id ? id : "");
		e->traj_run = sqlite3_column_int64(e->st, 1);
		e->traj_gen = sqlite3_column_int64(e->st, 2);
		const char *sha = (const char *)sqlite3_column_text(e->st, 3);
		char hex[65], why[256];
		if (oyk_traj_decode(&e->traj, sqlite3_column_blob(e->st, 4),
				    (size_t)sqlite3_column_bytes(e->st, 4), hex,
				    why, sizeof why))
			return oyk_errf(err, errsz, "trajectory of %s: %s",
					e->traj_id, why);
		if (!sha || strcmp(sha, hex))
			return oyk_errf(err, errsz, "trajectory of %s: its "
					"content does not match its sha256 (a "
					"damaged record; oyk-eval --verify "
					"tells more)", e->traj_id);
		if (e->traj.n_joints > e->traj_joints)
			return oyk_errf(err, errsz, "trajectory of %s: %d joints",
					e->traj_id, e->traj.n_joints);
		e->ti = 0;
	}
	const struct oyk_traj *t = &e->traj;
	long i = e->ti++;
	int nj = t->n_joints, k = 0;
	struct oyk_parquet_value *v = e->vals;
	memset(v, 0, (size_t)e->ncols * sizeof *v);
	v[k].s = e->traj_id;
	v[k++].len = strlen(e->traj_id);
	v[k++].i = e->traj_run;
	v[k++].i = e->traj_gen;
	v[k++].i = i;
	/* a whole number of steps: round off the noise of step × timestep */
	v[k++].d = round(t->step[i] * t->timestep * 1e6) / 1e6;
	/* joint angles, then (after any absent joints) the root velocity */
	for (int j = 0; j < e->traj_joints; j++, k++)
		if (j < nj)
			f32_cell(&v[k], t->obs[i * (nj + 3) + j]);
		else
			v[k].null = 1;
	for (int j = 0; j < 3; j++)
		f32_cell(&v[k++], t->obs[i * (nj + 3) + nj + j]);
	for (int j = 0; j < e->traj_joints; j++, k++)
		if (j < nj)
			f32_cell(&v[k], t->act[i * nj + j]);
		else
			v[k].null = 1;
	v[k++].d = t->fso[i];
	for (int j = 0; j < OYK_TRAJ_POSE; j++)
		f32_cell(&v[k++], t->pose[i * OYK_TRAJ_POSE + j]);
	*bytes += (size_t)e->ncols * 4 + 48;
	return 1;
}

static void jsonl_row(struct oyk_export *e, struct oyk_buf *out)
{
	oyk_buf_puts(out, "{");
	for (int i = 0; i < e->ncols; i++) {
		const struct col *c = &e->cols[i];
		const struct oyk_parquet_value *v = &e->vals[i];
		if (i)
			oyk_buf_append(out, ",", 1);
		oyk_buf_append(out, "\"", 1);
		oyk_buf_puts(out, c->type == C_JSON ? "genome" : c->name);
		oyk_buf_append(out, "\":", 2);
		if (v->null) {
			oyk_buf_puts(out, "null");
			continue;
		}
		switch (c->type) {
		case C_INT:
			oyk_buf_printf(out, "%lld", (long long)v->i);
			break;
		case C_REAL:
			/* JSON has no NaN or infinities (a foreign or damaged
			 * trajectory's t or fitness_so_far): null, as for
			 * float32 values */
			if (isfinite(v->d))
				oyk_buf_real(out, v->d);
			else
				oyk_buf_puts(out, "null");
			break;
		case C_F32:
			oyk_buf_f32(out, v->d);
			break;
		case C_TEXT:
			oyk_json_print_string(out, v->s, v->len);
			break;
		case C_JSON: /* stored JSON goes in as it is: an object */
			oyk_buf_append(out, v->s, v->len);
			break;
		}
	}
	oyk_buf_puts(out, "}\n");
}

/* RFC 4180: quoted when it holds a comma, a quote or a line break. */
static void csv_field(struct oyk_buf *out, const char *s, size_t n)
{
	if (!memchr(s, ',', n) && !memchr(s, '"', n) && !memchr(s, '\n', n) &&
	    !memchr(s, '\r', n)) {
		oyk_buf_append(out, s, n);
		return;
	}
	oyk_buf_puts(out, "\"");
	for (const char *p = s, *end = s + n; p < end;) {
		const char *q = memchr(p, '"', end - p);
		if (!q) {
			oyk_buf_append(out, p, end - p);
			break;
		}
		oyk_buf_append(out, p, q - p + 1);
		oyk_buf_puts(out, "\"");
		p = q + 1;
	}
	oyk_buf_puts(out, "\"");
}

static void csv_row(struct oyk_export *e, struct oyk_buf *out)
{
	for (int i = 0; i < e->ncols; i++) {
		const struct oyk_parquet_value *v = &e->vals[i];
		if (i)
			oyk_buf_puts(out, ",");
		if (v->null)
			continue; /* an empty field */
		switch (e->cols[i].type) {
		case C_INT:
			oyk_buf_printf(out, "%lld", (long long)v->i);
			break;
		case C_REAL:
			oyk_buf_real(out, v->d);
			break;
		case C_F32:
			oyk_buf_f32(out, v->d);
			break;
		case C_TEXT:
		case C_JSON:
			csv_field(out, v->s, v->len);
			break;
		}
	}
	oyk_buf_puts(out, "\r\n");
}

static void finish_txn(struct oyk_export *e)
{
	if (e->st) {
		sqlite3_finalize(e->st);
		e->st = NULL;
	}
	if (e->in_txn) {
		sqlite3_exec(e->h, "COMMIT", NULL, NULL, NULL);
		e->in_txn = 0;
	}
}

int oyk_export_next(struct oyk_export *e, struct oyk_buf *out, char *err,
		    size_t errsz)
{
	if (e->done)
		return 0;
	size_t start = out->len, bytes = 0;
	if (!e->started) {
		e->started = 1;
		if (e->format == OYK_FORMAT_CSV) {
			for (int i = 0; i < e->ncols; i++)
				oyk_buf_printf(out, "%s%s", i ? "," : "",
					       e->cols[i].name);
			oyk_buf_puts(out, "\r\n");
		} else if (e->format == OYK_FORMAT_PARQUET) {
			oyk_buf_append(out, e->scratch.data, e->scratch.len);
			oyk_buf_reset(&e->scratch);
		}
	}
	e->out = out;
	int rc = 0;
	while (bytes < STEP_BYTES) {
		size_t cell_bytes = 0;
		if (e->t == &tables[OYK_TABLE_TRAJECTORIES]) {
			rc = traj_cells(e, &cell_bytes, err, errsz);
			if (rc <= 0)
				break;
		} else {
			rc = sqlite3_step(e->st);
			if (rc != SQLITE_ROW) {
				if (rc == SQLITE_DONE)
					rc = 0;
				else
					rc = db_error(e, err, errsz);
				break;
			}
			sql_cells(e, &cell_bytes);
		}
		e->rows++;
		if (check_text(e, err, errsz)) {
			e->out = NULL;
			return -1;
		}
		if (e->format == OYK_FORMAT_JSONL) {
			jsonl_row(e, out);
		} else if (e->format == OYK_FORMAT_CSV) {
			csv_row(e, out);
		} else if (oyk_parquet_row(e->pq, e->vals, err, errsz)) {
			e->out = NULL;
			return -1;
		}
		bytes = e->format == OYK_FORMAT_PARQUET ? bytes + cell_bytes
							 : out->len - start;
	}
	if (bytes >= STEP_BYTES) {
		e->out = NULL;
		return 1;
	}
	if (rc < 0) {
		e->out = NULL;
		return -1;
	}
	finish_txn(e);
	e->done = 1;
	if (e->pq) {
		struct oyk_parquet_writer *w = e->pq;
		e->pq = NULL;
		if (oyk_parquet_close(w, err, errsz)) {
			e->out = NULL;
			return -1;
		}
	}
	e->out = NULL;
	return 0;
}

int64_t oyk_export_rows(const struct oyk_export *e)
{
	return e->rows;
}

void oyk_export_free(struct oyk_export *e)
{
	if (!e)
		return;
	finish_txn(e);
	oyk_parquet_free(e->pq);
	oyk_buf_free(&e->scratch);
	oyk_traj_free(&e->traj);
	free(e->vals);
	free(e);
}

/* ---- the columns, for the dataset card (export_card.c) ---- */

static struct oyk_export shape; /* the trajectories' columns, made once */
static pthread_once_t shape_once = PTHREAD_ONCE_INIT;

static void shape_make(void)
{
	traj_columns(&shape, 0);
}

int oyk_export_column(enum oyk_export_table t, int i, const char **name,
		      const char **type, int *nullable)
{
	pthread_once(&shape_once, shape_make);
	if ((int)t < 0 || (int)t >= N(tables))
		return -1;
	const struct col *cols = t == OYK_TABLE_TRAJECTORIES ? shape.cols
							    : tables[t].cols;
	int ncols = t == OYK_TABLE_TRAJECTORIES ? shape.ncols : tables[t].ncols;
	if (i < 0 || i >= ncols)
		return -1;
	const struct col *c = &cols[i];
	*name = c->name;
	*type = c->type == C_INT ? "INT64" : c->type == C_REAL ? "DOUBLE"
		: c->type == C_F32 ? "FLOAT" : "STRING";
	*nullable = c->nullable;
	return 0;
}

const char *oyk_export_select(enum oyk_export_table t)
{
	return (int)t >= 0 && (int)t < N(tables) ? tables[t].select : NULL;
}

/* ---- is this file one of ours? (oyk-export -o replaces only those) ---- */

#define OWN_LINE_MAX (1u << 20) /* a first line longer is not ours */
#define OWN_FOOTER_MAX (64u << 20)

/* Whether the JSON object line's keys are, in order, one table's columns
 * (cols, n), as jsonl_row names them. */
static int keys_are(json_t *o, const struct col *cols, int n)
{
	void *it = json_object_iter(o);
	for (int i = 0; i < n; i++, it = json_object_iter_next(o, it)) {
		const char *want = cols[i].type == C_JSON ? "genome" : cols[i].name;
		if (!it || strcmp(json_object_iter_key(it), want))
			return 0;
	}
	return it == NULL;
}

static int header_is(const char *line, const struct col *cols, int n)
{
	for (int i = 0; i < n; i++) {
		if (i && *line++ != ',')
			return 0;
		size_t len = strlen(cols[i].name);
		if (strncmp(line, cols[i].name, len))
			return 0;
		line += len;
	}
	return !strcmp(line, "\r\n") || !strcmp(line, "\n") || !*line;
}

/* The first line of a JSON Lines or CSV file against every table's
 * columns (the trajectories' for every joints filter). */
static int first_line_is_ours(const char *line)
{
	json_t *o = line[0] == '{' ? json_loads(line, JSON_DISABLE_EOF_CHECK,
						NULL) : NULL;
	if (line[0] == '{' && !json_is_object(o)) {
		json_decref(o);
		return 0;
	}
	struct oyk_export *shape = calloc(1, sizeof *shape);
	int own = 0;
	for (int t = 0; shape && !own && t < N(tables); t++) {
		for (int j = 0; !own && j <= OYK_JOINT_MAX; j++) {
			const struct col *cols = tables[t].cols;
			int n = tables[t].ncols;
			if (t == OYK_TABLE_TRAJECTORIES) {
				if (j == 1)
					continue; /* (no creature has 1 joint) */
				traj_columns(shape, j);
				cols = shape->cols, n = shape->ncols;
			} else if (j) {
				break;
			}
			own = o ? keys_are(o, cols, n) : header_is(line, cols, n);
		}
	}
	free(shape);
	json_decref(o);
	return own;
}

int oyk_export_is_own(const char *path, char *err, size_t errsz)
{
	FILE *f = fopen(path, "rb");
	if (!f)
		return oyk_errf(err, errsz, "cannot read it: %s", strerror(errno));
	char *buf = malloc(OWN_LINE_MAX + 1);
	int own = -1;
	if (!buf) {
		oyk_errf(err, errsz, "out of memory");
		goto out;
	}
	size_t n = fread(buf, 1, OWN_LINE_MAX, f);
	if (ferror(f)) {
		oyk_errf(err, errsz, "cannot read it: %s", strerror(errno));
		goto out;
	}
	buf[n] = '\0';
	own = 0;
	if (n == 0) { /* empty: nothing to lose */
		own = 1;
	} else if (n >= 12 && !memcmp(buf, "PAR1", 4)) {
		/* Parquet: the footer (its length, then PAR1, at the end)
		 * holds our writer's key-value metadata */
		unsigned char tail[8];
		if (fseeko(f, -8, SEEK_END) || fread(tail, 1, 8, f) != 8 ||
		    memcmp(tail + 4, "PAR1", 4))
			goto out;
		uint32_t len = (uint32_t)tail[0] | (uint32_t)tail[1] << 8 |
			       (uint32_t)tail[2] << 16 | (uint32_t)tail[3] << 24;
		off_t size = ftello(f);
		if (len > OWN_FOOTER_MAX || (off_t)len + 12 > size)
			goto out;
		char *footer = malloc(len ? len : 1);
		if (footer && !fseeko(f, size - 8 - (off_t)len, SEEK_SET) &&
		    fread(footer, 1, len, f) == len)
			own = memmem(footer, len, "oyk.dataset_schema", 18) != NULL;
		free(footer);
	} else if (!strncmp(buf, "<?xml", 5)) {
		/* a figure of --plot */
		own = strstr(buf, "<!-- made by oyk-export ") != NULL;
	} else if (!strncmp(buf, "# oyk dataset\n", 14)) {
		own = strstr(buf, "Made by oyk ") != NULL; /* the card */
	} else {
		char *nl = memchr(buf, '\n', n);
		if (nl)
			nl[1] = '\0';
		else if (n == OWN_LINE_MAX)
			goto out; /* no line ends in the first MiB */
		own = first_line_is_ours(buf);
	}
out:
	free(buf);
	fclose(f);
	return own;
}
