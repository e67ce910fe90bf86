/*
 * record.h — liboyk's record layer (lib/record/): the SQLite record and
 * its migrations, who comes to live in the World (sourcing, the sustain
 * filter, the World's record), evolution over the record, verification,
 * and the exports (JSON Lines, CSV, Parquet, Minari/HDF5), the family
 * tree and the curves. Depends on core, SQLite and HDF5.
 */
#ifndef OYK_RECORD_H
#define OYK_RECORD_H

#include "core/core.h"

/* ------------------------------------------------------------------ */
/* db — the SQLite record                                              */
/* ------------------------------------------------------------------ */

/* Open for reading only (every tool but oyk-evolve); without it the file
 * is created when missing, migrated to the current schema, and locked
 * for this one writer until oyk_db_close. */
#define OYK_DB_READONLY 1
/* Read-write beside the one writer (oyk-serve's keys and sessions):
 * without oyk-evolve running, the file is made and upgraded as the writer
 * would (holding its lock meanwhile); with it running, it must already
 * have the current schema. Never holds the writer's lock once open. */
#define OYK_DB_SHARED 2

struct oyk_db;
struct sqlite3;
struct sqlite3_stmt;

/* Where a genome sits in its family tree. label is the founder-rooted
 * "<born_generation of the root>-<root id's first 8 hex digits>"; the
 * depth below the root is the genome's own generation. */
struct oyk_lineage {
	char root_id[OYK_ID_LEN + 1];
	char label[32];
	long born_generation; /* the run generation that first evaluated it */
};

enum oyk_origin { OYK_ORIGIN_FOUNDER, OYK_ORIGIN_ELITE, OYK_ORIGIN_CHILD,
		  OYK_ORIGIN_FRESH };

/* One slot of a population. */
struct oyk_member {
	struct oyk_genome g; /* with its fitness */
	struct oyk_lineage lineage;
	enum oyk_origin origin;
};

struct oyk_run_info {
	int64_t run_id;
	uint64_t seed;
	long target;          /* generations the run is meant to have; 0: open */
	double duration;      /* seconds of sim time per evaluation */
	double density;       /* creature geoms, kg/m³ (OYK_DENSITY_LEGACY
				 for a run that stored none) */
	long last_generation; /* the last committed one; -1 when none */
	int has_best;
	double best;          /* the best fitness so far */
};

/* The schema version this build writes (PRAGMA user_version). */
int oyk_db_schema_version(void);
/* The schema version db had when opened: oyk_db_schema_version(), or 0
 * for a file still empty (opened read-only while a writer makes it). */
int oyk_db_version(const struct oyk_db *db);
/* Open (see OYK_DB_READONLY). NULL with a message naming the file when it
 * is missing (read-only), not SQLite, not ours, newer than this build, or
 * held by another writer. Free with oyk_db_close. */
struct oyk_db *oyk_db_open(const char *path, int flags, char *err,
			   size_t errsz);
/* As oyk_db_open, and *kind (when not NULL) is 0 on success, else the
 * failure's kind: OYK_E_NOT_RECORD for a file that is not SQLite or not
 * ours, OYK_E_FAIL for the rest. */
struct oyk_db *oyk_db_open_kind(const char *path, int flags, int *kind,
				char *err, size_t errsz);
void oyk_db_close(struct oyk_db *db);
/* The SQLite connection, borrowed, for queries of other modules. */
struct sqlite3 *oyk_db_handle(struct oyk_db *db);
/* The one message for a failed SQLite call on h: "what: SQLite's
 * message" into err ("database is locked" when it was busy); -1. */
int oyk_db_sql_error(struct sqlite3 *h, const char *what, char *err,
		     size_t errsz);
/* 1 when the last failed call on h met a table that is not there: a
 * record oyk-evolve has only begun to make (empty, not broken); else 0.
 * The one place that reads SQLite's words for it (it has no code). */
int oyk_db_no_tables(struct sqlite3 *h);
/* Transactions: BEGIN IMMEDIATE / COMMIT (rolled back when it fails). */
int oyk_db_begin(struct oyk_db *db, char *err, size_t errsz);
int oyk_db_commit(struct oyk_db *db, char *err, size_t errsz);
void oyk_db_rollback(struct oyk_db *db);
/* A new run (its own transaction) evaluated for duration seconds with
 * geoms of density kg/m³ (0: OYK_DENSITY); returns its id, or -1. */
int64_t oyk_db_run_create(struct oyk_db *db, uint64_t seed, long target,
			  double duration, double density, double now,
			  char *err, size_t errsz);
/* Facts of run run_id, or of the latest run when run_id is 0. */
int oyk_db_run_find(struct oyk_db *db, int64_t run_id,
		    struct oyk_run_info *ri, char *err, size_t errsz);
/* Rows of one generation, written inside one transaction. */
int oyk_db_genome_insert(struct oyk_db *db, int64_t run_id,
			 const struct oyk_genome *g, const struct oyk_lineage *l,
			 double now, char *err, size_t errsz);
int oyk_db_population_insert(struct oyk_db *db, int64_t run_id, long gen,
			     int slot, const char *genome_id, double fitness,
			     enum oyk_origin origin, char *err, size_t errsz);
int oyk_db_generation_insert(struct oyk_db *db, int64_t run_id, long gen,
			     double best, double mean, double now, char *err,
			     size_t errsz);
int oyk_db_checkpoint_insert(struct oyk_db *db, int64_t run_id, long gen,
			     const struct oyk_rng *r, char *err, size_t errsz);
/* The trajectory of evaluated genome genome_id, in the generation's
 * transaction. */
int oyk_db_trajectory_insert(struct oyk_db *db, int64_t run_id, long gen,
			     const char *genome_id,
			     const struct oyk_traj_record *rec, char *err,
			     size_t errsz);
/* What the trajectories row of a genome says besides its samples. */
struct oyk_traj_info {
	int64_t run_id;
	long generation;      /* the run generation that evaluated it */
	int hz, n_joints;
	long n_samples;
	double traj_fitness;  /* the row's fitness column */
	double fitness;       /* the genome's, from genomes */
	char sha256[65];      /* as stored */
	char content_sha256[65]; /* of what the blob holds */
};
/* Load genome_id's trajectory into t: 1 when found, 0 when the genome
 * has none, OYK_E_DAMAGED for a blob that does not decode, -1 with a
 * message when the record cannot be read. */
int oyk_db_trajectory_get(struct oyk_db *db, const char *genome_id,
			  struct oyk_traj *t, struct oyk_traj_info *info,
			  char *err, size_t errsz);
/* Read back generation gen's n members (in slot order) and the generator
 * state checkpointed with it. */
int oyk_db_population_load(struct oyk_db *db, int64_t run_id, long gen,
			   struct oyk_member *pop, int n, struct oyk_rng *r,
			   char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* source — who comes to live in the World (the 40/30/30 draw)        */
/* ------------------------------------------------------------------ */

/* A lineage draw chooses among this many best lineages (by their best
 * genome's fitness), preferring one not already in the World. */
#define OYK_SOURCE_LINEAGES 16

struct oyk_source;

/* A source over the db at db_path, opened read-only, or over nothing when
 * db_path is NULL. A missing file is no error: draws are fresh until
 * oyk-evolve makes it. NULL with a message when the file is there but is
 * not an oyk db of this schema. */
struct oyk_source *oyk_source_new(const char *db_path, char *err,
				  size_t errsz);
void oyk_source_free(struct oyk_source *s);
/* 1 when the db is open. */
int oyk_source_connected(const struct oyk_source *s);
/* Draw one genome into out: its kind from r with the World's odds, then a
 * lineage's best (one whose label is not among the n_labels labels, when
 * there is such), a uniform top-quartile genome of all runs, or a fresh
 * random one (ids from id_rng; NULL: the OS). A record that is empty, or
 * cannot be read at the moment, gives a fresh genome and a note saying
 * why (note[0] is '\0' otherwise). s may be NULL (all fresh). -1 only
 * when no genome could be made. */
int oyk_source_draw(struct oyk_source *s, struct oyk_rng *r,
		    struct oyk_rng *id_rng, const char *const *labels,
		    int n_labels, struct oyk_draw *out, char *note,
		    size_t notesz);

/* The World's draw over a source, and the sustain filter (NULL: the
 * plain draw oykos pins): sets o's draw, keep, redraws and draw_ctx to
 * w's, which must outlive the World. */
struct oyk_source_world {
	struct oyk_source *source;
	struct oyk_sustain *sustain;
};
void oyk_source_world_opts(struct oyk_source_world *w,
			   struct oyk_biosphere_opts *o);

/* ------------------------------------------------------------------ */
/* sustain — do a genome's gaits last? (the World's filter)            */
/* ------------------------------------------------------------------ */

/* Our extension (oyk(7) THE WORLD): a candidate resident whose sustained
 * distance (oyk-eval --sustain: root travel from 15 s to 60 s) is under
 * 4.5 m (0.1 m/s: the pace of 1 m in 10 s, what the World's liveliness
 * counts) is drawn again by the same rule, up to 3 times, then taken
 * anyway. (1 m, the first default, let through residents that crawl a
 * metre in 45 s: on a --duration 60 record the share of lively windows
 * was 42.9% with it, 50.3% with 4.5 m; tests/bench/liveliness.sh.) */
#define OYK_SUSTAIN_MIN 4.5
#define OYK_SUSTAIN_REDRAWS 3

struct oyk_sustain_opts {
	/* the Lab's record, where measures of its genomes are kept (table
	 * sustain, written beside the evolution); NULL: memory only */
	const char *db_path;
	double seconds;   /* S; 0: OYK_SUSTAIN_SECS */
	double threshold; /* metres; 0: OYK_SUSTAIN_MIN */
	int redraws;      /* 0: OYK_SUSTAIN_REDRAWS; < 0: none */
	/* 1: a candidate not measured yet is queued for a worker thread
	 * and taken (real time: the World never waits); 0: measured at
	 * once (batch runs, where waiting costs nothing and the draws stay
	 * reproducible) */
	int background;
	void (*warn)(void *ctx, const char *msg); /* optional, any thread */
	void *ctx;
};

struct oyk_sustain;

/* A filter (opts copied; strings borrowed); NULL with a message. */
struct oyk_sustain *oyk_sustain_new(const struct oyk_sustain_opts *o,
				    char *err, size_t errsz);
void oyk_sustain_free(struct oyk_sustain *s);

/* ------------------------------------------------------------------ */
/* worldrec — the World's record: residents' lives and their contacts  */
/* ------------------------------------------------------------------ */

#define OYK_WORLDREC_VERSION 2 /* the record's PRAGMA user_version (2:
				   episodes may end "stalled") */
/* At most this many pairs of residents touch at once. */
#define OYK_TOUCH_MAX (OYK_RESIDENTS_MAX * (OYK_RESIDENTS_MAX - 1) / 2)

/* Pairs of lives (a < b, in increasing order) whose geoms touch. */
struct oyk_touching {
	int n;
	long a[OYK_TOUCH_MAX], b[OYK_TOUCH_MAX];
};
/* The pairs of d's contact list between two different lives; body_life[k]
 * is the life body k belongs to, 0 for none (the floor). */
void oyk_touching_find(struct oyk_touching *t, const struct mjModel_ *m,
		       const struct mjData_ *d, const long *body_life);
/* Put into onset the indexes of cur's pairs that prev does not hold (they
 * began touching); returns how many. */
int oyk_touching_onsets(const struct oyk_touching *prev,
			const struct oyk_touching *cur, int *onset);

/* One oyk-biosphere process, as its sessions row tells it. */
struct oyk_worldrec_session {
	int seeded;          /* 0: the seed came from the OS (NULL) */
	uint64_t seed;
	int hz;              /* samples per sim second, 1..OYK_TRAJ_MAX_HZ */
	int residents;       /* the World's target */
	double age_out;
	int fast;            /* 1: the World's clock is sim time */
	const char *db_path; /* the Lab's record it draws from */
};

struct oyk_worldrec;

/* Open the World record at path, made when missing (WAL), and write the
 * session's row. NULL with a message naming the file when it is not a
 * World record (the Lab's db among them), is of a newer version, or
 * cannot be written. Free with oyk_worldrec_close. */
struct oyk_worldrec *oyk_worldrec_open(const char *path,
				       const struct oyk_worldrec_session *s,
				       char *err, size_t errsz);
/* Record b from now on (it becomes b's watcher): each resident's life,
 * written as an episode when it leaves, and each contact's onset. */
void oyk_worldrec_attach(struct oyk_worldrec *w, struct oyk_biosphere *b);
/* -1 with the message, once, after a write failed: the recording has
 * stopped (the World is not affected); 0 otherwise. */
int oyk_worldrec_check(struct oyk_worldrec *w, char *err, size_t errsz);
/* Write every resident still alive as "stopped", the contacts pending
 * and the session's end, and let go of the World; -1 as check. */
int oyk_worldrec_stop(struct oyk_worldrec *w, char *err, size_t errsz);
/* The session's row id. */
int64_t oyk_worldrec_session_id(const struct oyk_worldrec *w);
/* Close the file (what oyk_worldrec_stop has not written is lost); the
 * World it still watches, if any, must still exist. */
void oyk_worldrec_close(struct oyk_worldrec *w);

/* ------------------------------------------------------------------ */
/* evolve — the genetic algorithm over the SQLite record              */
/* ------------------------------------------------------------------ */

#define OYK_POP_SIZE 20
#define OYK_TOP_K 5
#define OYK_TOURNAMENT 3
#define OYK_FRESH_INTERVAL 10
#define OYK_FRESH_COUNT 4
/* --eval-cmd: each try gets max(OYK_EVAL_TIMEOUT, 40 x the duration)
 * seconds; what is missing is sent again OYK_EVAL_RETRIES times */
#define OYK_EVAL_TIMEOUT 600.0
#define OYK_EVAL_RETRIES 2

struct oyk_progress {
	int64_t run_id;
	long generation;  /* just committed */
	long target;      /* 0 when open-ended */
	double best, mean;
	double evals_per_sec;
	double eta_seconds; /* < 0 when unknown */
};

struct oyk_evolve_opts {
	const char *db_path;
	int seeded;
	uint64_t seed;       /* when seeded; otherwise from the OS */
	long generations;    /* the run's total; 0: until stopped */
	int jobs;            /* evaluation threads */
	double duration;     /* seconds per evaluation; 0: 15 */
	double density;      /* creature geoms, kg/m³, of a new run; 0:
				OYK_DENSITY (a resumed run keeps its own) */
	int resume;          /* continue run resume_run (0: the latest) */
	int64_t resume_run;
	const char *eval_cmd; /* evaluate through this command instead */
	double eval_timeout;  /* seconds an eval_cmd gets per try; 0: the
				 default (OYK_EVAL_TIMEOUT), < 0: none */
	int eval_retries;     /* tries after the first for what is missing;
				 0: the default (OYK_EVAL_RETRIES), < 0: none */
	int record_hz;       /* store each evaluation's trajectory at this
				rate (1..OYK_TRAJ_MAX_HZ); 0: none. Not with
				eval_cmd */
	/* callbacks, all optional: one compact JSON event per call (no
	 * newline); a warning message; progress after each generation */
	int (*event)(void *ctx, const char *json);
	void (*warn)(void *ctx, const char *msg);
	void (*progress)(void *ctx, const struct oyk_progress *p);
	void *ctx;
	/* set asynchronously (a signal handler): 1 stops after the generation
	 * in flight is committed, 2 abandons it */
	volatile const int *stop;
};

/* The selection (oyk-evolve(1) Algorithm) over a population of n sorted
 * best first: three uniform indices (with replacement); the lowest index
 * wins. */
int oyk_tournament(struct oyk_rng *r, int n);
/* Run (or resume) an evolution until its target, a stop request, or a
 * failure. 0 when it ended cleanly (the db holds every committed
 * generation), -1 with a message otherwise; a failed generation is never
 * partly committed. */
int oyk_evolve(const struct oyk_evolve_opts *o, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* verify — re-simulating the record against what it says              */
/* ------------------------------------------------------------------ */

/* What to verify: genomes of run (0: every run), or the one genome; a
 * uniform sample of sample of them (0: all), drawn with seed. */
struct oyk_verify_opts {
	int64_t run;
	const char *genome;
	long sample;
	uint64_t seed;
	int jobs;
};

/* The verdict on one genome. Evaluation is deterministic, so a genome
 * reproduces exactly: the same fitness to the bit and, when it has a
 * trajectory, the same content hash at the stored rate. */
struct oyk_verify_result {
	char id[OYK_ID_LEN + 1];
	int64_t run_id;
	long generation;         /* the run generation that evaluated it */
	double fitness;          /* as stored */
	double replayed_fitness;
	int fitness_ok;
	int has_traj;
	int hz;
	long samples;            /* stored */
	char sha256[65];         /* stored */
	int stored_ok;           /* the blob holds what its hash says */
	char replayed_sha256[65];
	int replayed_ok;         /* the replay's hash is the stored one */
	int ok;                  /* all of the above */
	char error[420];         /* why not, when it could not be replayed */
};

struct oyk_verify;

/* A verification over db (borrowed, open for reading). NULL with a
 * message when the selection cannot be read. */
struct oyk_verify *oyk_verify_new(struct oyk_db *db,
				  const struct oyk_verify_opts *o, char *err,
				  size_t errsz);
/* The next verdict, in rowid order of the genomes: 1 with out filled, 0 at
 * the end, -1 with a message when the record cannot be read. */
int oyk_verify_next(struct oyk_verify *v, struct oyk_verify_result *out,
		    char *err, size_t errsz);
/* How many genomes the selection holds (after sampling). */
long oyk_verify_total(const struct oyk_verify *v);
void oyk_verify_free(struct oyk_verify *v);
/* Append one verdict as a compact JSON object (no newline). */
void oyk_verify_print(struct oyk_buf *b, const struct oyk_verify_result *r);

/* ------------------------------------------------------------------ */
/* parquet — a minimal Apache Parquet file writer                      */
/* ------------------------------------------------------------------ */

/* Flat schemas only: each column is a required or optional (nullable)
 * INT64, DOUBLE, FLOAT (given as d, stored rounded to float32) or UTF-8
 * string (BYTE_ARRAY with the STRING logical type). Data pages are PLAIN encoded, uncompressed, format version 1
 * pages (definition levels of an optional column as one RLE/bit-packed
 * stream, 4-byte length prefixed); one data page per column chunk. A row
 * group is flushed when it holds max_group_rows rows or about
 * max_group_bytes bytes of values, whichever comes first; the footer
 * (FileMetaData, Thrift compact protocol) carries per-chunk statistics
 * (null_count; min and max of INT64 and DOUBLE columns) and the key-value
 * metadata. Bytes go out through sink in order, never sought back:
 * stdout works. */
enum oyk_parquet_type { OYK_PARQUET_INT64, OYK_PARQUET_DOUBLE, OYK_PARQUET_STRING, OYK_PARQUET_FLOAT };

struct oyk_parquet_column {
	const char *name;
	enum oyk_parquet_type type;
	int nullable;
};

/* One value of a row: null (nullable columns only), else i, d, or s with
 * len bytes (not NUL-terminated; copied). */
struct oyk_parquet_value {
	int null;
	int64_t i;
	double d;
	const char *s;
	size_t len;
};

/* Where the file's bytes go: 0, or -1 to stop the writer (its error
 * becomes "cannot write"). */
typedef int (*oyk_parquet_sink)(void *ctx, const void *data, size_t len);

struct oyk_parquet_writer;

/* A writer of ncols columns (copied, names too); the magic is written
 * at once. 0 for max_group_rows / max_group_bytes: 1,000,000 rows / 32
 * MiB. NULL with a message on a bad schema or a failed write. Free with
 * oyk_parquet_close (the footer) or oyk_parquet_free (abandon). */
struct oyk_parquet_writer *oyk_parquet_new(const struct oyk_parquet_column *cols, int ncols,
				 size_t max_group_rows, size_t max_group_bytes,
				 oyk_parquet_sink sink, void *ctx, char *err,
				 size_t errsz);
/* Add a key-value pair to the footer's metadata (copied); before close. */
int oyk_parquet_meta(struct oyk_parquet_writer *w, const char *key, const char *value,
		char *err, size_t errsz);
/* Append one row (ncols values in column order); may flush a row group. */
int oyk_parquet_row(struct oyk_parquet_writer *w, const struct oyk_parquet_value *v,
	       char *err, size_t errsz);
/* Flush the last row group, write the footer, free w (in every case). */
int oyk_parquet_close(struct oyk_parquet_writer *w, char *err, size_t errsz);
/* Free w without finishing the file. NULL is a no-op. */
void oyk_parquet_free(struct oyk_parquet_writer *w);

/* ------------------------------------------------------------------ */
/* export — the record's tables as JSON Lines, CSV or Parquet           */
/* ------------------------------------------------------------------ */

enum oyk_export_table {
	OYK_TABLE_GENOMES, OYK_TABLE_GENERATIONS, OYK_TABLE_POPULATIONS,
	OYK_TABLE_LINEAGE, OYK_TABLE_RUNS, OYK_TABLE_TRAJECTORIES,
	OYK_TABLE_SUSTAIN, /* the sustained distances the World measured */
};
enum oyk_export_format { OYK_FORMAT_JSONL, OYK_FORMAT_CSV, OYK_FORMAT_PARQUET };

/* What rows to export; a filter that does not apply to the table (a
 * fitness range for runs, say) is an error. */
struct oyk_export_filter {
	int64_t run;             /* 0: every run */
	int has_generation;
	long generation_min, generation_max;
	int has_fitness;
	double fitness_min, fitness_max;
	const char *lineage;     /* a lineage label, or NULL */
	const char *genome;      /* one genome id, or NULL */
	int joints;              /* only creatures with this many joints; 0:
				    any */
};

/* Set one filter from its text form, as the CLI options and the REST
 * query take them: key "run" (a run id >= 1), "generation" ("MIN:MAX",
 * whole numbers, either side may be empty for open), "fitness"
 * ("MIN:MAX", reals, either side may be empty), "lineage" (a label;
 * value must outlive f). -1 with a message naming the key and the
 * value on a malformed or empty range, MIN > MAX, or an unknown key. */
int oyk_export_filter_set(struct oyk_export_filter *f, const char *key,
			  const char *value, char *err, size_t errsz);
/* Table and format by name ("genomes", "csv"...); -1 if unknown. */
int oyk_export_table_of(const char *name);
int oyk_export_format_of(const char *name);
const char *oyk_export_table_name(enum oyk_export_table t);
const char *oyk_export_format_name(enum oyk_export_format f);

struct oyk_export;

/* The column expressions a query applies the filters to; NULL for a
 * filter the query does not take (strings borrowed). */
struct oyk_export_cols {
	const char *run, *generation, *fitness, *lineage, *genome, *joints;
};
/* The one filter-to-SQL builder (the export, the Minari writer and the
 * REST dataset pages): append to sql each filter f sets that c takes, as
 * a term joined by " AND ", lead before the first; the number of terms.
 * The parameters are numbered from base: run ?base, generation ?base+1
 * and +2, fitness +3 and +4, lineage +5, genome +6, joints +7, whatever
 * the filters set, so that oyk_export_filter_bind binds them. */
int oyk_export_filter_sql(struct oyk_buf *sql,
			  const struct oyk_export_filter *f,
			  const struct oyk_export_cols *c, const char *lead,
			  int base);
/* Bind to st the parameters oyk_export_filter_sql numbered (copied). */
void oyk_export_filter_bind(struct sqlite3_stmt *st,
			    const struct oyk_export_filter *f,
			    const struct oyk_export_cols *c, int base);
/* 0 when table t can apply every filter filter sets; OYK_E_FILTER naming
 * the first it cannot (OYK_E_INPUT for no such table). */
int oyk_export_filter_check(enum oyk_export_table t,
			    const struct oyk_export_filter *filter, char *err,
			    size_t errsz);
/* An export of table in format from db (open, read-only is enough; not
 * owned). NULL with a message on a filter the table does not have
 * (oyk_export_filter_check tells that apart), or on a record that cannot
 * be read. */
struct oyk_export *oyk_export_new(struct oyk_db *db, enum oyk_export_table t,
				  enum oyk_export_format f,
				  const struct oyk_export_filter *filter,
				  char *err, size_t errsz);
/* Do a bounded step of the export (about 64 kB of rows read) and append
 * what of the file it made to out (possibly nothing, while a Parquet row
 * group fills; a whole row group when one is flushed): 1 while there is
 * more, 0 at the end (the last bytes appended), -1 with a message. The
 * rows are read in one snapshot (one read transaction, held until the end
 * or the free), so a writer meanwhile changes nothing in the file. */
int oyk_export_next(struct oyk_export *e, struct oyk_buf *out, char *err,
		    size_t errsz);
/* Rows written so far. */
int64_t oyk_export_rows(const struct oyk_export *e);
void oyk_export_free(struct oyk_export *e);
/* The dataset card (Markdown) of the record into out: tables, columns,
 * counts, provenance, how to load the files. */
int oyk_export_card(struct oyk_db *db, struct oyk_buf *out, char *err,
		    size_t errsz);
/* Whether the file at path is one oyk-export writes, so that -o may
 * replace it: empty; Parquet whose footer has the key oyk.dataset_schema;
 * a card (first line "# oyk dataset", then "Made by oyk "); CSV whose
 * first line is a table's header; JSON Lines whose first line is an
 * object with exactly a table's columns, in order. 1 yes, 0 no, -1 with
 * a message when it cannot be read. */
int oyk_export_is_own(const char *path, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* minari — the trajectories as a Minari dataset (HDF5)                */
/* ------------------------------------------------------------------ */

#define OYK_MINARI_VERSION "0.5.1" /* the Minari whose standard is written */
#define OYK_MINARI_ID_MAX 200

struct oyk_minari_opts {
	const char *dir;        /* the dataset goes to dir/<dataset_id>;
				   folders on the way are made */
	const char *dataset_id; /* NULL: "oykos/lab-j<joints>-v0" */
	int force;              /* replace an existing dir/<dataset_id> */
	const char *author;     /* NULL: "oyk" */
	const char *code_permalink; /* NULL: oyk's version and tools */
	/* optional: one message per trajectory left out (damaged) */
	void (*warn)(void *ctx, const char *msg);
	void *ctx;
	volatile int *stop;     /* optional: once set (by a signal handler,
				   say), the write stops, leaving nothing */
};

enum oyk_minari_status {
	OYK_MINARI_WRITTEN,  /* the dataset is in place */
	OYK_MINARI_FAILED,   /* a write (the output's) */
	OYK_MINARI_USAGE,    /* a bad dataset id */
	OYK_MINARI_MIXED,    /* the selection has several joint counts
				and the filter chose none */
	OYK_MINARI_EMPTY,    /* nothing selected */
	OYK_MINARI_EXISTS,   /* dir/<dataset_id> is there, no force */
	OYK_MINARI_DAMAGED,  /* every selected trajectory was damaged */
	OYK_MINARI_STOPPED,  /* *stop was set */
	OYK_MINARI_RECORD,   /* the record cannot be read */
};

struct oyk_minari_report {
	enum oyk_minari_status status;
	int joints;                    /* the dataset's joint count */
	char dataset_id[OYK_MINARI_ID_MAX + 1];
	char path[4096];               /* dir/<dataset_id> */
	int64_t episodes, steps;       /* written (0 on failure) */
	int64_t skipped;               /* damaged trajectories left out */
	/* selected trajectories per joint count, before the joints filter */
	int64_t by_joints[OYK_JOINT_MAX + 1];
};

/* 0 when id is a dataset id Minari loads and a path below a folder:
 * "(namespace/)name-vN" of letters, digits, '_' and '-'; -1 with a
 * message otherwise. */
int oyk_minari_id_check(const char *id, char *err, size_t errsz);
/* Write the trajectories f selects (every filter of oyk_export_filter;
 * generation is the run generation that evaluated the genome), read in
 * one snapshot of db, as the Minari dataset o->dir/<dataset_id>: one
 * episode per trajectory in the order stored, of the one joint count f
 * chooses or the selection has. It is made in a hidden folder beside
 * its place and renamed into it, so that it is there whole or not at
 * all. A trajectory whose content does not match its SHA-256, or that
 * cannot be decoded, is left out with a warning and counted in
 * rep->skipped. 0 when written; -1 with a message and rep->status
 * saying why (the mixed case's message: "trajectories of 2, 3 and 5
 * joints"). */
int oyk_minari_write(struct oyk_db *db, const struct oyk_export_filter *f,
		     const struct oyk_minari_opts *o,
		     struct oyk_minari_report *rep, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* tree — a run's family tree: REST nodes, ancestry, Newick            */
/* ------------------------------------------------------------------ */

#define OYK_TREE_LIMIT 10000     /* nodes per page by default */
#define OYK_TREE_MAX_LIMIT 50000 /* and at most */

struct sqlite3;
/* Answer GET /api/lineage/tree?run=ID&root=ID&depth=N&limit=N&after=C
 * (query raw, every argument optional) from h (NULL: no record yet)
 * into out: the run's genomes (run: the latest; root: only its subtree;
 * depth: born at most N generations after the root, or the run's start)
 * ordered by birth generation and id, at most limit of them, "next" the
 * cursor of the page after. The HTTP status. */
int oyk_tree_nodes(struct sqlite3 *h, const char *query, struct oyk_buf *out);
/* Answer GET /api/genome/ID/ancestry: the genome, its parent, ... up to
 * its founder. The HTTP status. */
int oyk_tree_ancestry(struct sqlite3 *h, const char *id, struct oyk_buf *out);
/* Append the family tree of run (0: every run, one line each) in
 * Newick: labels the first 8 hex digits of the ids, branch lengths in
 * generations between births. 0, OYK_E_NOT_FOUND for no such run, or -1
 * with a message. */
int oyk_tree_newick(struct oyk_db *db, int64_t run, struct oyk_buf *out,
		    char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* curves — a run's course by generation, and its figure               */
/* ------------------------------------------------------------------ */

#define OYK_CURVES_MAX 4 /* runs overlaid in one figure */

/* SQL for the number of lineages alive in generation g (g the
 * generations table's alias): the distinct founders of its population. */
#define OYK_LINEAGES_ALIVE_SQL                                              \
	"(SELECT count(DISTINCT l.root_id) FROM populations p JOIN lineage l " \
	"ON l.genome_id = p.genome_id WHERE p.run_id = g.run_id AND "          \
	"p.generation = g.generation)"

/* One run's course: per generation (in order) its best and mean fitness
 * and the lineages alive, and the run's seed and settings. */
struct oyk_curve {
	int64_t run_id;
	int64_t seed;
	double started_at;
	long target;       /* generations meant; -1 when not stored */
	double duration;   /* s of sim time per evaluation */
	double density;    /* kg/m³ */
	long n;
	long *gen;
	double *best, *mean;
	long *alive;
};
/* Load run's course (c replaced); -1 with a message ("no run N"). */
int oyk_curve_load(struct oyk_db *db, int64_t run, struct oyk_curve *c,
		   char *err, size_t errsz);
void oyk_curve_free(struct oyk_curve *c);
/* The ids of the newest max runs, oldest first: how many, or -1. */
int oyk_curves_runs(struct oyk_db *db, int64_t *runs, int max, char *err,
		    size_t errsz);
/* Append the SVG figure of n curves (at most OYK_CURVES_MAX) overlaid:
 * best (solid) and mean (dashed) fitness above, lineages alive below,
 * one colour per run, a legend with each run's seed and settings. */
void oyk_curves_svg(const struct oyk_curve *c, int n, const char *title,
		    struct oyk_buf *b);

#endif /* OYK_RECORD_H */
