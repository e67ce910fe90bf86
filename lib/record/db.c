/* db — the SQLite record: opening (one writer, many readers), numbered
 * migrations, and the rows oyk-evolve writes and reads back.
 *
 * The first tables (runs, generations, genomes and their two indexes:
 * oyk-evolve(1) DATABASE) are
 * exactly oykos's (oyk(7)); everything else is added beside them. */
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <sqlite3.h>

#include "record/recordint.h"

#define OYK_APPLICATION_ID 0x6f796b31 /* "oyk1" */

struct oyk_db {
	sqlite3 *h;
	int lock_fd; /* the writer's flock on the file, or -1 */
	int unlocked; /* OYK_DB_SHARED: lock_fd holds no flock */
	int version; /* its schema version when opened */
	char path[512];
};

/* Migration k takes a db from user_version k-1 to k. Append; never edit a
 * migration that has shipped. */
static const char *const migrations[] = {
	/* 1: the first tables (oyk-evolve(1) DATABASE), and our additions */
	"CREATE TABLE runs (\n"
	"  id INTEGER PRIMARY KEY AUTOINCREMENT,\n"
	"  started_at REAL NOT NULL,\n"
	"  seed INTEGER NOT NULL\n"
	");\n"
	"CREATE TABLE generations (\n"
	"  id INTEGER PRIMARY KEY AUTOINCREMENT,\n"
	"  run_id INTEGER NOT NULL REFERENCES runs(id),\n"
	"  generation INTEGER NOT NULL,\n"
	"  best_fitness REAL NOT NULL,\n"
	"  mean_fitness REAL NOT NULL,\n"
	"  finished_at REAL NOT NULL\n"
	");\n"
	"CREATE TABLE genomes (\n"
	"  id TEXT PRIMARY KEY,\n"
	"  run_id INTEGER NOT NULL REFERENCES runs(id),\n"
	"  parent_id TEXT,\n"
	"  generation INTEGER NOT NULL,\n"
	"  fitness REAL NOT NULL,\n"
	"  n_segments INTEGER NOT NULL,\n"
	"  n_joints INTEGER NOT NULL,\n"
	"  genome_json TEXT NOT NULL,\n"
	"  created_at REAL NOT NULL\n"
	");\n"
	"CREATE INDEX idx_genomes_run_gen ON genomes(run_id, generation);\n"
	"CREATE INDEX idx_genomes_fitness ON genomes(run_id, fitness DESC);\n"
	/* ours */
	"CREATE UNIQUE INDEX idx_generations_run_gen\n"
	"  ON generations(run_id, generation);\n"
	"CREATE TABLE populations (\n"
	"  run_id INTEGER NOT NULL REFERENCES runs(id),\n"
	"  generation INTEGER NOT NULL,\n"
	"  slot INTEGER NOT NULL,\n"
	"  genome_id TEXT NOT NULL REFERENCES genomes(id),\n"
	"  fitness REAL NOT NULL,\n"
	"  origin TEXT NOT NULL\n"
	"    CHECK (origin IN ('founder', 'elite', 'child', 'fresh')),\n"
	"  PRIMARY KEY (run_id, generation, slot)\n"
	") WITHOUT ROWID;\n"
	"CREATE TABLE checkpoints (\n"
	"  run_id INTEGER NOT NULL REFERENCES runs(id),\n"
	"  generation INTEGER NOT NULL,\n"
	"  rng_state TEXT NOT NULL,\n"
	"  PRIMARY KEY (run_id, generation)\n"
	") WITHOUT ROWID;\n"
	"CREATE TABLE run_settings (\n"
	"  run_id INTEGER PRIMARY KEY REFERENCES runs(id),\n"
	"  generations_target INTEGER,\n"
	"  eval_duration REAL NOT NULL,\n"
	"  oyk_version TEXT NOT NULL\n"
	");\n"
	"CREATE TABLE lineage (\n"
	"  genome_id TEXT PRIMARY KEY REFERENCES genomes(id),\n"
	"  run_id INTEGER NOT NULL REFERENCES runs(id),\n"
	"  root_id TEXT NOT NULL,\n"
	"  label TEXT NOT NULL,\n"
	"  born_generation INTEGER NOT NULL\n"
	") WITHOUT ROWID;\n"
	"CREATE INDEX idx_lineage_label ON lineage(run_id, label);\n",
	/* 2: what the World samples from without scanning every genome:
	 * each lineage's best genome, kept up to date by the writer, and
	 * the genomes by fitness across runs (top quartile) */
	"CREATE TABLE lineage_best (\n"
	"  root_id TEXT PRIMARY KEY,\n"
	"  run_id INTEGER NOT NULL REFERENCES runs(id),\n"
	"  label TEXT NOT NULL,\n"
	"  genome_id TEXT NOT NULL REFERENCES genomes(id),\n"
	"  fitness REAL NOT NULL\n"
	") WITHOUT ROWID;\n"
	/* SQLite takes the bare columns from the row holding the max */
	"INSERT INTO lineage_best (root_id, run_id, label, genome_id, fitness)\n"
	"  SELECT l.root_id, l.run_id, l.label, g.id, max(g.fitness)\n"
	"  FROM lineage l JOIN genomes g ON g.id = l.genome_id\n"
	"  GROUP BY l.root_id;\n"
	"CREATE INDEX idx_lineage_best_fitness ON lineage_best(fitness DESC);\n"
	"CREATE INDEX idx_genomes_fitness_all ON genomes(fitness DESC);\n",
	/* 3: the founders (lineages_diverged), counted without reading
	 * every genome */
	"CREATE INDEX idx_genomes_founders ON genomes(parent_id)\n"
	"  WHERE parent_id IS NULL;\n",
	/* 4: what each evaluation did, sample by sample (oyk-evolve
	 * --record-trajectories): one encoded blob per evaluated genome */
	"CREATE TABLE trajectories (\n"
	"  genome_id TEXT PRIMARY KEY REFERENCES genomes(id),\n"
	"  run_id INTEGER NOT NULL REFERENCES runs(id),\n"
	"  generation INTEGER NOT NULL,\n"
	"  hz INTEGER NOT NULL,\n"
	"  n_joints INTEGER NOT NULL,\n"
	"  n_samples INTEGER NOT NULL,\n"
	"  fitness REAL NOT NULL,\n"
	"  sha256 TEXT NOT NULL,\n"
	"  data BLOB NOT NULL\n"
	");\n"
	"CREATE INDEX idx_trajectories_run_gen\n"
	"  ON trajectories(run_id, generation);\n",
	/* 5: the embedding API's workspaces, their keys (hashed), and
	 * every session an outside agent drove; written by oyk-serve
	 * beside the evolution (OYK_DB_SHARED) */
	"CREATE TABLE workspaces (\n"
	"  id INTEGER PRIMARY KEY AUTOINCREMENT,\n"
	"  name TEXT NOT NULL UNIQUE,\n"
	"  tier TEXT NOT NULL CHECK (tier IN ('free', 'paid')),\n"
	"  created_at REAL NOT NULL\n"
	");\n"
	"CREATE TABLE api_keys (\n"
	"  id INTEGER PRIMARY KEY AUTOINCREMENT,\n"
	"  workspace_id INTEGER NOT NULL REFERENCES workspaces(id),\n"
	"  prefix TEXT NOT NULL,\n"
	"  sha256 TEXT NOT NULL UNIQUE,\n"
	"  created_at REAL NOT NULL,\n"
	"  revoked_at REAL\n"
	");\n"
	"CREATE INDEX idx_api_keys_prefix ON api_keys(prefix);\n"
	"CREATE TABLE embed_sessions (\n"
	"  id INTEGER PRIMARY KEY AUTOINCREMENT,\n"
	"  workspace_id INTEGER NOT NULL REFERENCES workspaces(id),\n"
	"  key_id INTEGER NOT NULL REFERENCES api_keys(id),\n"
	"  agent_name TEXT NOT NULL,\n"
	"  surface TEXT NOT NULL CHECK (surface IN ('biosphere', 'sandbox')),\n"
	"  body_source TEXT NOT NULL,\n"
	"  creature_id TEXT,\n"
	"  genome_id TEXT,\n"
	"  lineage TEXT,\n"
	"  started_at REAL NOT NULL,\n"
	"  ended_at REAL,\n"
	"  end_reason TEXT,\n"
	"  steps INTEGER NOT NULL DEFAULT 0,\n"
	"  skipped_steps INTEGER NOT NULL DEFAULT 0,\n"
	"  distance REAL,\n"
	"  lifespan_s REAL\n"
	");\n"
	"CREATE INDEX idx_embed_sessions_workspace\n"
	"  ON embed_sessions(workspace_id, started_at);\n",
	/* 6: the physics a run evaluates with. Runs made before it have
	 * NULL: MuJoCo's default density, OYK_DENSITY_LEGACY (1000) */
	"ALTER TABLE run_settings ADD COLUMN density REAL;\n",
	/* 7: how far a genome goes after its evaluation (oyk-eval
	 * --sustain), measured for the World's draws and kept for every
	 * World to share; written beside the evolution (OYK_DB_SHARED) */
	"CREATE TABLE sustain (\n"
	"  genome_id TEXT PRIMARY KEY REFERENCES genomes(id),\n"
	"  duration REAL NOT NULL,\n"
	"  seconds REAL NOT NULL,\n"
	"  density REAL NOT NULL,\n"
	"  distance REAL NOT NULL,\n"
	"  computed_at REAL NOT NULL\n"
	") WITHOUT ROWID;\n",
	/* 8: the indexes two hot queries lacked: a lineage's best by its
	 * label (an embodiment's body, /api/lineage's filter) and a
	 * workspace's embodiments still running or ended today (its daily
	 * minutes, looked at every 10 s of every free agent) */
	"CREATE INDEX IF NOT EXISTS idx_lineage_best_label\n"
	"  ON lineage_best(label);\n"
	"CREATE INDEX IF NOT EXISTS idx_embed_sessions_ended\n"
	"  ON embed_sessions(workspace_id, ended_at);\n",
};
#define N_MIGRATIONS ((int)(sizeof migrations / sizeof *migrations))


int oyk_db_sql_error(struct sqlite3 *h, const char *what, char *err,
		     size_t errsz)
{
	int code = sqlite3_errcode(h);
	const char *msg = sqlite3_errmsg(h);
	if (code == SQLITE_BUSY)
		msg = "database is locked";
	return oyk_errf(err, errsz, "%s: %s", what, msg);
}

int oyk_db_no_tables(struct sqlite3 *h)
{
	return !strncmp(sqlite3_errmsg(h), "no such table", 13);
}

static int db_fail(struct oyk_db *db, char *err, size_t errsz, const char *what)
{
	char where[600];
	snprintf(where, sizeof where, "cannot %s '%s'", what, db->path);
	return oyk_db_sql_error(db->h, where, err, errsz);
}

int oyk_db_schema_version(void)
{
	return N_MIGRATIONS;
}

static int exec(struct oyk_db *db, const char *sql, const char *what,
		char *err, size_t errsz)
{
	if (sqlite3_exec(db->h, sql, NULL, NULL, NULL) != SQLITE_OK)
		return db_fail(db, err, errsz, what);
	return 0;
}

static int pragma_int(struct oyk_db *db, const char *sql, int *out, char *err,
		      size_t errsz)
{
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(db->h, sql, -1, &st, NULL) != SQLITE_OK)
		return db_fail(db, err, errsz, "read");
	int rc = sqlite3_step(st);
	if (rc != SQLITE_ROW) {
		sqlite3_finalize(st);
		return db_fail(db, err, errsz, "read");
	}
	*out = sqlite3_column_int(st, 0);
	sqlite3_finalize(st);
	return 0;
}

/* Is the file ours, and which schema does it have? */
static int check_identity(struct oyk_db *db, int *version, char *err,
			  size_t errsz)
{
	int app, tables;
	/* one snapshot: a writer making the db meanwhile is seen before or
	 * after, not in between */
	if (exec(db, "BEGIN", "read", err, errsz))
		return -1;
	if (pragma_int(db, "PRAGMA application_id", &app, err, errsz) ||
	    pragma_int(db, "PRAGMA user_version", version, err, errsz) ||
	    pragma_int(db, "SELECT count(*) FROM sqlite_master", &tables, err,
		       errsz)) {
		int code = sqlite3_errcode(db->h);
		sqlite3_exec(db->h, "ROLLBACK", NULL, NULL, NULL);
		if (code == SQLITE_NOTADB)
			return oyk_errk(err, errsz, OYK_E_NOT_RECORD, "'%s' is "
					"not an oyk database (not SQLite)",
					db->path);
		return -1;
	}
	sqlite3_exec(db->h, "COMMIT", NULL, NULL, NULL);
	if (app == 0 && *version == 0 && tables == 0)
		return 0; /* empty: ours to make */
	if (app != OYK_APPLICATION_ID)
		return oyk_errk(err, errsz, OYK_E_NOT_RECORD, "'%s' is not an oyk "
				"database", db->path);
	if (*version > N_MIGRATIONS)
		return oyk_errf(err, errsz, "'%s' has schema version %d; this oyk "
			    "knows up to %d: use a newer oyk", db->path,
			    *version, N_MIGRATIONS);
	return 0;
}

/* Every pending migration in one transaction: a reader sees the db as it
 * was or as this build makes it, never half-way (schema 1 of 2, say). */
static int migrate(struct oyk_db *db, int from, char *err, size_t errsz)
{
	if (from >= N_MIGRATIONS)
		return 0;
	if (exec(db, "BEGIN IMMEDIATE", "migrate", err, errsz))
		return -1;
	for (int v = from; v < N_MIGRATIONS; v++) {
		if (exec(db, migrations[v], "migrate", err, errsz)) {
			sqlite3_exec(db->h, "ROLLBACK", NULL, NULL, NULL);
			return -1;
		}
	}
	char sql[96];
	snprintf(sql, sizeof sql,
		 "PRAGMA application_id = %d; PRAGMA user_version = %d",
		 OYK_APPLICATION_ID, N_MIGRATIONS);
	if (exec(db, sql, "migrate", err, errsz) ||
	    exec(db, "COMMIT", "migrate", err, errsz)) {
		sqlite3_exec(db->h, "ROLLBACK", NULL, NULL, NULL);
		return -1;
	}
	return 0;
}

struct oyk_db *oyk_db_open(const char *path, int flags, char *err,
			   size_t errsz)
{
	return oyk_db_open_kind(path, flags, NULL, err, errsz);
}

struct oyk_db *oyk_db_open_kind(const char *path, int flags, int *kind,
				char *err, size_t errsz)
{
	int k_;
	if (!kind)
		kind = &k_;
	*kind = OYK_E_FAIL;
	struct oyk_db *db = calloc(1, sizeof *db);
	if (!db) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	db->lock_fd = -1;
	snprintf(db->path, sizeof db->path, "%s", path);
	int ro = flags & OYK_DB_READONLY, shared = flags & OYK_DB_SHARED;
	if (!ro) {
		/* data/oykos.db on a fresh checkout: make the folder (one
		 * level, as a user would with mkdir) */
		char dir[512];
		snprintf(dir, sizeof dir, "%s", path);
		char *slash = strrchr(dir, '/');
		if (slash && slash != dir) {
			*slash = '\0';
			if (mkdir(dir, 0777) && errno != EEXIST) {
				oyk_errf(err, errsz, "cannot make folder '%s': %s", dir,
				     strerror(errno));
				oyk_db_close(db);
				return NULL;
			}
		}
	}
	int oflags = ro ? SQLITE_OPEN_READONLY
			: SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;
	if (sqlite3_open_v2(path, &db->h, oflags | SQLITE_OPEN_NOMUTEX, NULL) !=
	    SQLITE_OK) {
		oyk_errf(err, errsz, "cannot open '%s': %s", path,
		     db->h ? sqlite3_errmsg(db->h) : "out of memory");
		oyk_db_close(db);
		return NULL;
	}
	sqlite3_busy_timeout(db->h, 5000);
	sqlite3_extended_result_codes(db->h, 0);
	if (!ro) {
		/* One writer at a time. A BSD lock on the file itself: SQLite's
		 * own locks are POSIX ones, which flock does not touch, and the
		 * kernel drops it when the process dies, even by kill -9. */
		db->lock_fd = open(path, O_RDONLY | O_CLOEXEC);
		if (shared && db->lock_fd >= 0 &&
		    flock(db->lock_fd, LOCK_EX | LOCK_NB) && errno == EWOULDBLOCK) {
			/* the evolution is running: it has made the schema.
			 * (The fd stays open until SQLite's are closed: closing
			 * any fd of the file would drop SQLite's POSIX locks.) */
			db->unlocked = 1;
		} else if (db->lock_fd < 0 ||
			   (!shared && flock(db->lock_fd, LOCK_EX | LOCK_NB))) {
			if (errno == EWOULDBLOCK)
				oyk_errf(err, errsz, "'%s' is in use by another "
				     "writer (another oyk-evolve?)", path);
			else
				oyk_errf(err, errsz, "cannot lock '%s': %s", path,
				     strerror(errno));
			oyk_db_close(db);
			return NULL;
		}
	}
	int version;
	if ((*kind = check_identity(db, &version, err, errsz))) {
		oyk_db_close(db);
		return NULL;
	}
	db->version = version;
	if (ro) {
		if (version < N_MIGRATIONS && version != 0) {
			oyk_errf(err, errsz, "'%s' has schema version %d: run "
			     "oyk-evolve on it once to upgrade it", path,
			     version);
			oyk_db_close(db);
			return NULL;
		}
		*kind = 0;
		return db;
	}
	*kind = OYK_E_FAIL;
	if (shared && db->unlocked && version < N_MIGRATIONS) {
		if (version == 0)
			oyk_errf(err, errsz, "'%s' is being made by oyk-evolve: "
				 "try again in a moment", path);
		else
			oyk_errf(err, errsz, "'%s' has schema version %d and is "
				 "in use by oyk-evolve, which upgrades it when it "
				 "starts: restart it", path, version);
		oyk_db_close(db);
		return NULL;
	}
	if (exec(db, "PRAGMA journal_mode = WAL", "open", err, errsz) ||
	    exec(db, "PRAGMA foreign_keys = ON", "open", err, errsz) ||
	    exec(db, "PRAGMA synchronous = NORMAL", "open", err, errsz) ||
	    migrate(db, version, err, errsz)) {
		oyk_db_close(db);
		return NULL;
	}
	db->version = N_MIGRATIONS;
	if (shared && !db->unlocked) {
		/* made and upgraded: the evolution may now start */
		flock(db->lock_fd, LOCK_UN);
		db->unlocked = 1;
	}
	*kind = 0;
	return db;
}

void oyk_db_close(struct oyk_db *db)
{
	if (!db)
		return;
	sqlite3_close(db->h);
	if (db->lock_fd >= 0)
		close(db->lock_fd); /* after SQLite has let go of the file */
	free(db);
}

int oyk_db_version(const struct oyk_db *db)
{
	return db->version;
}

struct sqlite3 *oyk_db_handle(struct oyk_db *db)
{
	return db->h;
}

int oyk_db_begin(struct oyk_db *db, char *err, size_t errsz)
{
	return exec(db, "BEGIN IMMEDIATE", "write", err, errsz);
}

int oyk_db_commit(struct oyk_db *db, char *err, size_t errsz)
{
	if (sqlite3_exec(db->h, "COMMIT", NULL, NULL, NULL) != SQLITE_OK) {
		db_fail(db, err, errsz, "write");
		sqlite3_exec(db->h, "ROLLBACK", NULL, NULL, NULL);
		return -1;
	}
	return 0;
}

void oyk_db_rollback(struct oyk_db *db)
{
	if (!sqlite3_get_autocommit(db->h))
		sqlite3_exec(db->h, "ROLLBACK", NULL, NULL, NULL);
}

/* ---- statements ---- */

/* Prepare, bind by a tiny format ('i' int64, 'n' int64 or NULL when <= 0,
 * 'd' double, 't' text or NULL when the pointer is NULL), step once; SQLITE_DONE or SQLITE_ROW is
 * success. The statement is returned when out is non-NULL. */
static int run(struct oyk_db *db, sqlite3_stmt **out, const char *sql,
	       const char *types, char *err, size_t errsz, ...)
{
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(db->h, sql, -1, &st, NULL) != SQLITE_OK)
		return db_fail(db, err, errsz, "query");
	va_list ap;
	va_start(ap, errsz);
	for (int i = 0; types[i]; i++) {
		switch (types[i]) {
		case 'i':
			sqlite3_bind_int64(st, i + 1, va_arg(ap, int64_t));
			break;
		case 'n': { /* an int64 that is NULL when <= 0 */
			int64_t v = va_arg(ap, int64_t);
			if (v > 0)
				sqlite3_bind_int64(st, i + 1, v);
			else
				sqlite3_bind_null(st, i + 1);
			break;
		}
		case 'd':
			sqlite3_bind_double(st, i + 1, va_arg(ap, double));
			break;
		case 't': {
			const char *s = va_arg(ap, const char *);
			if (s)
				sqlite3_bind_text(st, i + 1, s, -1, SQLITE_STATIC);
			else
				sqlite3_bind_null(st, i + 1);
			break;
		}
		}
	}
	va_end(ap);
	int rc = sqlite3_step(st);
	if (rc != SQLITE_DONE && rc != SQLITE_ROW) {
		db_fail(db, err, errsz, "write");
		sqlite3_finalize(st);
		return -1;
	}
	if (out)
		*out = st;
	else
		sqlite3_finalize(st);
	return 0;
}

int64_t oyk_db_run_create(struct oyk_db *db, uint64_t seed, long target,
			  double duration, double density, double now,
			  char *err, size_t errsz)
{
	if (oyk_db_begin(db, err, errsz))
		return -1;
	/* the seed's 64 bits are stored as SQLite's signed integer */
	if (run(db, NULL, "INSERT INTO runs (started_at, seed) VALUES (?, ?)",
		"di", err, errsz, now, (int64_t)seed)) {
		oyk_db_rollback(db);
		return -1;
	}
	int64_t id = sqlite3_last_insert_rowid(db->h);
	if (run(db, NULL, "INSERT INTO run_settings (run_id, generations_target,"
		" eval_duration, oyk_version, density) VALUES (?, ?, ?, ?, ?)",
		"indtd", err, errsz, id, (int64_t)target, duration, OYK_VERSION,
		density > 0 ? density : OYK_DENSITY)) {
		oyk_db_rollback(db);
		return -1;
	}
	if (oyk_db_commit(db, err, errsz))
		return -1;
	return id;
}

int oyk_db_run_find(struct oyk_db *db, int64_t run_id, struct oyk_run_info *ri,
		    char *err, size_t errsz)
{
	sqlite3_stmt *st;
	memset(ri, 0, sizeof *ri);
	if (run(db, &st,
		"SELECT r.id, r.seed, s.generations_target, s.eval_duration,"
		" coalesce(s.density, " OYK_DENSITY_LEGACY_SQL "),"
		" (SELECT max(generation) FROM checkpoints c WHERE c.run_id = r.id),"
		" (SELECT max(best_fitness) FROM generations g WHERE g.run_id = r.id)"
		" FROM runs r LEFT JOIN run_settings s ON s.run_id = r.id"
		" WHERE r.id = ? OR (? = 0 AND r.id = (SELECT max(id) FROM runs))",
		"ii", err, errsz, run_id, run_id))
		return -1;
	if (sqlite3_column_type(st, 0) == SQLITE_NULL) {
		sqlite3_finalize(st);
		if (run_id)
			return oyk_errf(err, errsz, "'%s' has no run %" PRId64,
				    db->path, run_id);
		return oyk_errf(err, errsz, "'%s' has no run to resume", db->path);
	}
	ri->run_id = sqlite3_column_int64(st, 0);
	ri->seed = (uint64_t)sqlite3_column_int64(st, 1);
	ri->target = sqlite3_column_type(st, 2) == SQLITE_NULL
			     ? 0
			     : (long)sqlite3_column_int64(st, 2);
	ri->duration = sqlite3_column_double(st, 3);
	ri->density = sqlite3_column_double(st, 4);
	ri->last_generation = sqlite3_column_type(st, 5) == SQLITE_NULL
				      ? -1
				      : (long)sqlite3_column_int64(st, 5);
	ri->has_best = sqlite3_column_type(st, 6) != SQLITE_NULL;
	ri->best = sqlite3_column_double(st, 6);
	sqlite3_finalize(st);
	return 0;
}

int oyk_db_set_target(struct oyk_db *db, int64_t run_id, long target,
		      char *err, size_t errsz)
{
	return run(db, NULL, "UPDATE run_settings SET generations_target = ? "
		   "WHERE run_id = ?", "ii", err, errsz, (int64_t)target, run_id);
}

int oyk_db_genome_insert(struct oyk_db *db, int64_t run_id,
			 const struct oyk_genome *g, const struct oyk_lineage *l,
			 double now, char *err, size_t errsz)
{
	struct oyk_genome pure = *g;
	pure.has_fitness = 0; /* genome_json is the genome; fitness has a column */
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_genome_print(&b, &pure, NULL);
	int rc = run(db, NULL,
		     "INSERT INTO genomes (id, run_id, parent_id, generation, "
		     "fitness, n_segments, n_joints, genome_json, created_at) "
		     "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", "titidiitd", err, errsz,
		     g->id, run_id, g->parent_id[0] ? g->parent_id : NULL,
		     (int64_t)g->generation, g->fitness,
		     (int64_t)g->n_segments, (int64_t)oyk_genome_joints(g),
		     b.data, now);
	oyk_buf_free(&b);
	if (rc)
		return -1;
	if (run(db, NULL,
		"INSERT INTO lineage (genome_id, run_id, root_id, label, "
		"born_generation) VALUES (?, ?, ?, ?, ?)", "titti", err,
		errsz, g->id, run_id, l->root_id, l->label,
		(int64_t)l->born_generation))
		return -1;
	/* the first genome to reach a lineage's best fitness keeps it */
	return run(db, NULL,
		   "INSERT INTO lineage_best (root_id, run_id, label, genome_id, "
		   "fitness) VALUES (?, ?, ?, ?, ?) ON CONFLICT (root_id) DO "
		   "UPDATE SET genome_id = excluded.genome_id, fitness = "
		   "excluded.fitness WHERE excluded.fitness > "
		   "lineage_best.fitness", "tittd", err, errsz, l->root_id,
		   run_id, l->label, g->id, g->fitness);
}

static const char *const origin_name[] = { "founder", "elite", "child",
					   "fresh" };

int oyk_db_trajectory_insert(struct oyk_db *db, int64_t run_id, long gen,
			     const char *genome_id,
			     const struct oyk_traj_record *rec, char *err,
			     size_t errsz)
{
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(db->h,
			       "INSERT INTO trajectories (genome_id, run_id, "
			       "generation, hz, n_joints, n_samples, fitness, "
			       "sha256, data) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
			       -1, &st, NULL) != SQLITE_OK)
		return db_fail(db, err, errsz, "query");
	sqlite3_bind_text(st, 1, genome_id, -1, SQLITE_STATIC);
	sqlite3_bind_int64(st, 2, run_id);
	sqlite3_bind_int64(st, 3, gen);
	sqlite3_bind_int(st, 4, rec->hz);
	sqlite3_bind_int(st, 5, rec->n_joints);
	sqlite3_bind_int64(st, 6, rec->n_samples);
	sqlite3_bind_double(st, 7, rec->fitness);
	sqlite3_bind_text(st, 8, rec->sha256, -1, SQLITE_STATIC);
	sqlite3_bind_blob(st, 9, rec->blob.data, (int)rec->blob.len,
			  SQLITE_STATIC);
	int rc = sqlite3_step(st);
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return db_fail(db, err, errsz, "write");
	return 0;
}

int oyk_db_trajectory_get(struct oyk_db *db, const char *genome_id,
			  struct oyk_traj *t, struct oyk_traj_info *info,
			  char *err, size_t errsz)
{
	sqlite3_stmt *st;
	memset(info, 0, sizeof *info);
	if (sqlite3_prepare_v2(db->h,
			       "SELECT t.run_id, t.generation, t.hz, t.n_joints, "
			       "t.n_samples, t.fitness, t.sha256, t.data, "
			       "g.fitness FROM trajectories t JOIN genomes g ON "
			       "g.id = t.genome_id WHERE t.genome_id = ?", -1,
			       &st, NULL) != SQLITE_OK)
		return db_fail(db, err, errsz, "query");
	sqlite3_bind_text(st, 1, genome_id, -1, SQLITE_STATIC);
	int rc = sqlite3_step(st);
	if (rc == SQLITE_DONE) {
		sqlite3_finalize(st);
		return 0;
	}
	if (rc != SQLITE_ROW) {
		db_fail(db, err, errsz, "read");
		sqlite3_finalize(st);
		return -1;
	}
	info->run_id = sqlite3_column_int64(st, 0);
	info->generation = (long)sqlite3_column_int64(st, 1);
	info->hz = sqlite3_column_int(st, 2);
	info->n_joints = sqlite3_column_int(st, 3);
	info->n_samples = (long)sqlite3_column_int64(st, 4);
	info->traj_fitness = sqlite3_column_double(st, 5);
	const unsigned char *sha = sqlite3_column_text(st, 6);
	snprintf(info->sha256, sizeof info->sha256, "%s", sha ? (const char *)sha : "");
	info->fitness = sqlite3_column_double(st, 8);
	rc = oyk_traj_decode(t, sqlite3_column_blob(st, 7),
			     (size_t)sqlite3_column_bytes(st, 7),
			     info->content_sha256, err, errsz);
	sqlite3_finalize(st);
	if (rc) {
		char why[200];
		snprintf(why, sizeof why, "%s", err);
		return oyk_errk(err, errsz, OYK_E_DAMAGED, "trajectory of %s: %s",
				genome_id, why);
	}
	return 1;
}

int oyk_db_population_insert(struct oyk_db *db, int64_t run_id, long gen,
			     int slot, const char *genome_id, double fitness,
			     enum oyk_origin origin, char *err, size_t errsz)
{
	return run(db, NULL,
		   "INSERT INTO populations (run_id, generation, slot, genome_id,"
		   " fitness, origin) VALUES (?, ?, ?, ?, ?, ?)", "iiitdt", err,
		   errsz, run_id, (int64_t)gen, (int64_t)slot, genome_id,
		   fitness, origin_name[origin]);
}

int oyk_db_generation_insert(struct oyk_db *db, int64_t run_id, long gen,
			     double best, double mean, double now, char *err,
			     size_t errsz)
{
	return run(db, NULL,
		   "INSERT INTO generations (run_id, generation, best_fitness, "
		   "mean_fitness, finished_at) VALUES (?, ?, ?, ?, ?)", "iiddd",
		   err, errsz, run_id, (int64_t)gen, best, mean, now);
}

int oyk_db_checkpoint_insert(struct oyk_db *db, int64_t run_id, long gen,
			     const struct oyk_rng *r, char *err, size_t errsz)
{
	char state[4 * 17 + 1];
	snprintf(state, sizeof state, "%016" PRIx64 "%016" PRIx64 "%016" PRIx64
		 "%016" PRIx64, r->s[0], r->s[1], r->s[2], r->s[3]);
	return run(db, NULL, "INSERT INTO checkpoints (run_id, generation, "
		   "rng_state) VALUES (?, ?, ?)", "iit", err, errsz, run_id,
		   (int64_t)gen, state);
}

int oyk_db_population_load(struct oyk_db *db, int64_t run_id, long gen,
			   struct oyk_member *pop, int n, struct oyk_rng *r,
			   char *err, size_t errsz)
{
	sqlite3_stmt *st;
	if (run(db, &st, "SELECT rng_state FROM checkpoints WHERE run_id = ? "
		"AND generation = ?", "ii", err, errsz, run_id, (int64_t)gen))
		return -1;
	const char *state = (const char *)sqlite3_column_text(st, 0);
	int ok = state && strlen(state) == 64;
	for (int i = 0; ok && i < 4; i++) {
		char word[17];
		memcpy(word, state + 16 * i, 16);
		word[16] = '\0';
		r->s[i] = strtoull(word, NULL, 16);
	}
	sqlite3_finalize(st);
	if (!ok)
		return oyk_errf(err, errsz, "'%s': run %" PRId64 " generation %ld "
			    "has no valid checkpoint", db->path, run_id, gen);
	if (sqlite3_prepare_v2(db->h,
			       "SELECT p.slot, p.fitness, p.origin, g.genome_json,"
			       " l.root_id, l.label, l.born_generation"
			       " FROM populations p JOIN genomes g ON g.id = p.genome_id"
			       " JOIN lineage l ON l.genome_id = p.genome_id"
			       " WHERE p.run_id = ? AND p.generation = ?"
			       " ORDER BY p.slot", -1, &st, NULL) != SQLITE_OK)
		return db_fail(db, err, errsz, "read");
	sqlite3_bind_int64(st, 1, run_id);
	sqlite3_bind_int64(st, 2, gen);
	int count = 0, rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		if (count >= n || sqlite3_column_int(st, 0) != count) {
			count = -1;
			break;
		}
		struct oyk_member *m = &pop[count];
		const char *json = (const char *)sqlite3_column_text(st, 3);
		char msg[300];
		if (!json || oyk_genome_parse(&m->g, json, strlen(json), msg,
					      sizeof msg)) {
			sqlite3_finalize(st);
			return oyk_errf(err, errsz, "'%s': a stored genome does not "
				    "parse: %s", db->path, json ? msg : "null");
		}
		m->g.fitness = sqlite3_column_double(st, 1);
		m->g.has_fitness = 1;
		const char *origin = (const char *)sqlite3_column_text(st, 2);
		m->origin = OYK_ORIGIN_CHILD;
		for (int o = 0; o < 4; o++)
			if (origin && !strcmp(origin, origin_name[o]))
				m->origin = (enum oyk_origin)o;
		snprintf(m->lineage.root_id, sizeof m->lineage.root_id, "%s",
			 (const char *)sqlite3_column_text(st, 4));
		snprintf(m->lineage.label, sizeof m->lineage.label, "%s",
			 (const char *)sqlite3_column_text(st, 5));
		m->lineage.born_generation = sqlite3_column_int64(st, 6);
		count++;
	}
	if (rc != SQLITE_ROW && rc != SQLITE_DONE) {
		sqlite3_finalize(st);
		return db_fail(db, err, errsz, "read");
	}
	sqlite3_finalize(st);
	if (count != n)
		return oyk_errf(err, errsz, "'%s': run %" PRId64 " generation %ld "
			    "does not hold a whole population", db->path,
			    run_id, gen);
	return 0;
}
