/*
 * siteint.h — what the site layer's modules share and nothing above it
 * may use (as SQLite's sqliteInt.h): the REST module's state and helpers,
 * split over api.c (the answers), api_args.c (query strings),
 * api_dataset.c (dataset pages and exports) and api_traj.c (one genome's
 * trajectory). Included by the site modules only (tests/cli/layers.sh).
 */
#ifndef OYK_SITEINT_H
#define OYK_SITEINT_H

#include <pthread.h>
#include <sqlite3.h>

#include "site/site.h"

/* ---- api.c ---- */

struct oyk_api {
	char *path;
	pthread_mutex_t mu; /* db's opening and closing, against an interrupt */
	struct oyk_db *db;
	char err[400]; /* why the record cannot be read, or "" */
	/* counts up to these rowids */
	int64_t genomes_seen, generations_seen;
	int64_t genomes, founders, generations;
	/* the record's PRAGMA data_version when the counts and the lineage
	 * answer were last made (-1: never, on this connection): another
	 * connection's commit changes it, so an answer kept at the same
	 * version is the one a query would give */
	int64_t counted_version, lineage_version;
	struct oyk_buf lineage;
	uint64_t kept_answers;
};

/* The filters of a dataset request. */
struct oyk_api_filters {
	struct oyk_export_filter filter;
	char lineage[128]; /* filter.lineage points here */
	unsigned seen;     /* bit per name taken, so none is given twice */
};

struct oyk_api_export {
	struct oyk_db *db; /* its own, read-only */
	struct oyk_export *export;
	struct oyk_api_filters args; /* the filter it reads through */
	char genome[OYK_ID_LEN + 1]; /* args.filter.genome, when set */
	int newick;                  /* format=newick: the text, made whole */
	struct oyk_buf text;
	size_t sent;
};

/* The record in *h: NULL while there is none yet (no file, or one still
 * being made: no schema). -1 when there is a file that cannot be read as
 * an oyk record (a->err says why); the open is tried again next time. */
int oyk_api_db(struct oyk_api *a, sqlite3 **h);
/* A prepared statement on h (the caller's to finalize), or NULL. */
sqlite3_stmt *oyk_api_prep(sqlite3 *h, const char *sql);
/* The first column of sql's first row (with arg bound to its ?, if any);
 * *ok is 0 when there is none. */
int64_t oyk_api_one_int(sqlite3 *h, const char *sql, int64_t arg, int *ok);
/* 503 with SQLite's message for h, or with a->err, as JSON in out. */
int oyk_api_unavailable(struct oyk_buf *out, sqlite3 *h);
int oyk_api_unreadable(struct oyk_api *a, struct oyk_buf *out);

/* ---- api_args.c ---- */

/* The raw value of name in a query string (name=value&...) into v; 0 when
 * absent (for numbers: no decoding). */
int oyk_api_query_arg(const char *q, const char *name, char *v, size_t vsz);
/* The whole number name in [min, max] into *out: 1, 0 when absent, -1
 * with *status and a 400 in body when malformed. */
int oyk_api_int_arg(const char *q, const char *name, long min, long max,
		    long *out, struct oyk_buf *body, int *status);
/* The next name=value pair at *p, both %-decoded: 1, 0 at the end, -1
 * with a message on one that cannot be decoded. */
int oyk_api_next_pair(const char **p, char *name, size_t namesz,
		      char *value, size_t valuesz, char *err, size_t errsz);
/* Take a filter pair (run, generation, fitness, lineage) into d: 0, or -1
 * with a message (own: the endpoint's other parameters, for it). */
int oyk_api_filter_pair(struct oyk_api_filters *d, const char *name,
			const char *value, const char *own, char *err,
			size_t errsz);
/* A page cursor (a decimal rowid >= 1) into *out; -1 if malformed. */
int oyk_api_parse_cursor(const char *s, int64_t *out);

/* ---- api_dataset.c ---- */

/* GET /api/dataset/genomes: the HTTP status, the body in out. */
int oyk_api_dataset_genomes(struct oyk_api *a, const char *q,
			    struct oyk_buf *out);
/* The content type of each export format. */
extern const char *const oyk_api_content_types[];
/* Start x's export of table in format through x->args.filter on a
 * read-only connection of its own: 0, or an HTTP status with the JSON
 * error in out. */
int oyk_api_export_open(struct oyk_api *a, struct oyk_api_export *x,
			int table, int format, struct oyk_buf *out);

/* ---- api_traj.c ---- */

/* Check /api/dataset/trajectories' arguments (and answer format=json in
 * out): the HTTP status, 0 when it is a Parquet export of genome id. */
int oyk_api_trajectory(struct oyk_api *a, const char *q,
		       char id[OYK_ID_LEN + 1], struct oyk_buf *out);

/* ---- readers.c: the REST answers off the service thread ---- */

#define OYK_READERS_QUEUE 256 /* requests waiting at most */

struct oyk_readers_opts {
	const char *db_path;
	int threads;        /* >= 1, each with its own connection */
	int max_queued;     /* 0: OYK_READERS_QUEUE */
	/* an answer is ready (from a reader thread) */
	void (*wake)(void *ctx);
	void *ctx;
	double delay;       /* seconds each query waits first: tests' slow
			       query; 0 */
};
struct oyk_readers;
struct oyk_readers_job;
struct oyk_readers_stats {
	int threads, queued, running;
	uint64_t answered, cancelled, refused;
	double p50_ms, p99_ms; /* queued to answered, the last 1024 */
};
/* The threads (free with oyk_readers_free, which lets the running
 * answers finish); NULL with a message. */
struct oyk_readers *oyk_readers_new(const struct oyk_readers_opts *o,
				    char *err, size_t errsz);
void oyk_readers_free(struct oyk_readers *r);
/* Queue GET path?query with the live snapshot (copied): the job, the
 * caller's to take (oyk_readers_take_export for an export's or a
 * trajectory file's opening) or cancel; NULL when the queue is full (or out of
 * memory). */
struct oyk_readers_job *oyk_readers_submit(struct oyk_readers *r,
					   const char *path,
					   const char *query,
					   const struct oyk_live *live);
/* 0 while j is not answered; then its HTTP status, the body into out,
 * and j is let go. */
int oyk_readers_take(struct oyk_readers *r, struct oyk_readers_job *j,
		     struct oyk_buf *out);
/* The same for a job of /api/dataset/exports or /trajectories, which
 * only opens the file: on 200 *x is the opened export (the caller's),
 * *type its content type and name its file's name. */
int oyk_readers_take_export(struct oyk_readers *r, struct oyk_readers_job *j,
			    struct oyk_api_export **x, const char **type,
			    char name[64], struct oyk_buf *out);
/* Its client left: j is dropped, or its query interrupted; let go. */
void oyk_readers_cancel(struct oyk_readers *r, struct oyk_readers_job *j);
void oyk_readers_stats(struct oyk_readers *r, struct oyk_readers_stats *st);
/* The calling thread gives way to the service thread when the CPUs are
 * all busy (its nice value raised by OYK_READERS_NICE; that thread's
 * alone): the reader threads and the exports' producers, so that a frame
 * is never late for a query. */
#define OYK_READERS_NICE 5
void oyk_readers_background(void);
/* Interrupt the query a's connection is running, from any thread (no-op
 * when none). */
void oyk_api_interrupt(struct oyk_api *a);
/* The record a answers from. */
const char *oyk_api_path(const struct oyk_api *a);

/* ---- for the modules of the layer: keys, embed, replay, api ---- */

/* 1 when key has the shape of a key (not whether it is known). */
int oyk_key_shape_valid(const char *key);
const char *oyk_embed_source_name(enum oyk_embed_source s);
/* When step went out, while it waits; NAN otherwise. */
double oyk_embed_sent_at(const struct oyk_embed_steps *s, long step);
/* Stop a step of x in progress (from any thread: sqlite3_interrupt on
 * its connection); its next bytes are then an error. */
void oyk_api_export_interrupt(struct oyk_api_export *x);
/* Start replaying genome id on a thread of its own, which reads the
 * record (no SQL on the caller's thread): from its recorded trajectory
 * when there is one, else by `oyk-eval --frames --realtime` with its
 * run's duration and density, a child bounded to that duration plus
 * 30 s. NULL with a JSON refusal ({"type":"replay_refused","reason",
 * "retry_after"}) in refusal when id is malformed or the cap is reached
 * (*busy 1 then); a well-formed id not in the record is refused by the
 * replay itself (oyk_replay_refused). */
struct oyk_replay *oyk_replay_start(struct oyk_replays *rs, const char *id,
				    struct oyk_buf *refusal, int *busy);
/* The next line for the client into out: 1, 0 when none yet, -1 when the
 * replay is over and every line was taken. */
int oyk_replay_next(struct oyk_replay *r, struct oyk_buf *out);
/* 1 when the genome was not in the record (or the record could not be
 * read): the replay's one line is its replay_refused, and it is closed
 * as refused. Known once oyk_replay_next has returned -1. */
int oyk_replay_refused(const struct oyk_replay *r);
/* The client left (or was given everything): r is not used again. */
void oyk_replay_stop(struct oyk_replay *r);
/* Replays running now. */
int oyk_replays_running(struct oyk_replays *rs);

/* ---- meter.c: the embodiments' record, written off the service thread ---- */

struct oyk_meter_opts {
	const char *db_path;
	/* an embodiment's row could not be made (on the meter's thread):
	 * its session (and which of its grants) ends it */
	void (*failed)(void *ctx, int64_t session, unsigned grant,
		       const char *err);
	void (*log)(void *ctx, const char *msg); /* any thread; may be NULL */
	void *ctx;
};
struct oyk_meter;
struct oyk_meter_row;
/* The thread; NULL with a message. Free writes what is queued first. */
struct oyk_meter *oyk_meter_new(const struct oyk_meter_opts *o, char *err,
				size_t errsz);
void oyk_meter_free(struct oyk_meter *m);
/* Queue an embodiment's row (r's strings are copied): the row, the
 * caller's until it asks for its end; NULL out of memory. */
struct oyk_meter_row *oyk_meter_start(struct oyk_meter *m, int64_t session,
				      unsigned grant,
				      const struct oyk_embed_record *r);
/* Queue the row's end (e's reason copied; NULL: none) and let go of
 * row. */
void oyk_meter_end(struct oyk_meter *m, struct oyk_meter_row *row,
		   const struct oyk_embed_end *e);
/* Wait until what is queued now is written (tests, shutdown). */
void oyk_meter_flush(struct oyk_meter *m);
/* Rows written (starts and ends), and writes that failed. */
void oyk_meter_counts(struct oyk_meter *m, uint64_t *written,
		      uint64_t *failed);

#endif
