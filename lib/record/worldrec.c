/* worldrec — the World's record (oyk-biosphere --record): every
 * resident's life as an episode of the Lab's trajectory format, and the
 * onset of every contact between two residents, in a SQLite file of its
 * own (schema in oyk-biosphere(1)).
 *
 * The recorder is the World's watcher: it samples in memory as the World
 * steps and touches the file only when a resident leaves (one short
 * transaction), once a second of sim time while contacts are pending,
 * and at the end. It only reads the World, so the World is the same,
 * step for step, with or without it. */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <mujoco/mujoco.h>
#include <sqlite3.h>

#include "record/record.h"

#define APPLICATION_ID 0x6f796b57 /* "oykW" */
#define LAB_APPLICATION_ID 0x6f796b31 /* db.c's "oyk1" */
/* Pending contacts are written at least this often, in physics steps
 * (a second of sim time). */
#define CONTACT_FLUSH_STEPS 500
#define STEPS_PER_SEC 500 /* the World's 2 ms step */

static const char schema[] =
	"CREATE TABLE sessions (\n"
	"  id INTEGER PRIMARY KEY AUTOINCREMENT,\n"
	"  started_at REAL NOT NULL,\n"
	"  ended_at REAL,\n"
	"  seed INTEGER,\n"
	"  hz INTEGER NOT NULL,\n"
	"  residents INTEGER NOT NULL,\n"
	"  age_out REAL NOT NULL,\n"
	"  fast INTEGER NOT NULL,\n"
	"  oyk_version TEXT NOT NULL,\n"
	"  db_path TEXT NOT NULL\n"
	");\n"
	"CREATE TABLE episodes (\n"
	"  id INTEGER PRIMARY KEY AUTOINCREMENT,\n"
	"  session_id INTEGER NOT NULL REFERENCES sessions(id),\n"
	"  life INTEGER NOT NULL,\n"
	"  creature_id TEXT NOT NULL,\n"
	"  genome_id TEXT NOT NULL,\n"
	"  lineage TEXT NOT NULL,\n"
	"  source TEXT NOT NULL\n"
	"    CHECK (source IN ('lineage', 'top_quartile', 'fresh', 'roster')),\n"
	"  fitness_origin REAL NOT NULL,\n"
	"  spawned_t REAL NOT NULL,\n"
	"  ended_t REAL NOT NULL,\n"
	"  spawned_at REAL NOT NULL,\n"
	"  ended_at REAL NOT NULL,\n"
	"  end_reason TEXT NOT NULL\n"
	"    CHECK (end_reason IN ('wandered', 'fell', 'aged_out',\n"
	"                          'rebuild_failed', 'stopped', 'stalled')),\n"
	"  hz INTEGER NOT NULL,\n"
	"  n_joints INTEGER NOT NULL,\n"
	"  n_samples INTEGER NOT NULL,\n"
	"  distance REAL NOT NULL,\n"
	"  fitness REAL NOT NULL,\n"
	"  genome_json TEXT NOT NULL,\n"
	"  sha256 TEXT NOT NULL,\n"
	"  data BLOB NOT NULL,\n"
	"  UNIQUE (session_id, life)\n"
	");\n"
	"CREATE INDEX idx_episodes_creature ON episodes(creature_id);\n"
	"CREATE INDEX idx_episodes_genome ON episodes(genome_id);\n"
	"CREATE TABLE contacts (\n"
	"  id INTEGER PRIMARY KEY AUTOINCREMENT,\n"
	"  session_id INTEGER NOT NULL REFERENCES sessions(id),\n"
	"  t REAL NOT NULL,\n"
	"  a_life INTEGER NOT NULL,\n"
	"  b_life INTEGER NOT NULL,\n"
	"  a_creature TEXT NOT NULL,\n"
	"  b_creature TEXT NOT NULL,\n"
	"  a_state TEXT NOT NULL,\n"
	"  b_state TEXT NOT NULL\n"
	");\n"
	"CREATE INDEX idx_contacts_t ON contacts(session_id, t);\n";

/* One resident's life so far. */
struct life {
	long life;        /* its number; 0: a free entry */
	int slot;         /* its place in the roster now */
	int seen;
	struct oyk_draw who;
	long spawn_step;  /* the World's step count at its spawn */
	double spawned_t, spawned_at;
	double x0, y0;    /* root at spawn */
	double x, y;      /* root at the last sample */
	long next;        /* the index of its next sample on the schedule */
	struct oyk_traj traj;
};

/* A contact's onset, waiting to be written; its states are in text. */
struct contact {
	double t;
	long a, b;
	char ca[OYK_ID_LEN + 1], cb[OYK_ID_LEN + 1];
	size_t sa, la, sb, lb; /* offsets and lengths in text */
};

struct oyk_worldrec {
	sqlite3 *h;
	char path[512];
	int64_t session;
	int hz;
	struct oyk_biosphere *b;
	struct life lives[OYK_RESIDENTS_MAX];
	long last_step;
	long *body_life;
	int body_cap;
	struct oyk_touching prev, cur;
	int onset[OYK_TOUCH_MAX];
	struct contact *pend;
	size_t n_pend, cap_pend;
	struct oyk_buf text;
	long flush_step;
	struct oyk_traj_record rec;
	struct oyk_buf json;
	int failed, reported;
	char err[600];
};


static int sql_fail(struct oyk_worldrec *w, char *err, size_t errsz,
		    const char *what)
{
	int code = sqlite3_errcode(w->h);
	const char *msg = sqlite3_errmsg(w->h);
	if (code == SQLITE_BUSY || code == SQLITE_LOCKED)
		msg = "database is locked";
	return oyk_errf(err, errsz, "cannot %s '%s': %s", what, w->path, msg);
}

static int exec(struct oyk_worldrec *w, const char *sql, const char *what,
		char *err, size_t errsz)
{
	if (sqlite3_exec(w->h, sql, NULL, NULL, NULL) != SQLITE_OK)
		return sql_fail(w, err, errsz, what);
	return 0;
}

static int int_query(struct oyk_worldrec *w, const char *sql, int *out)
{
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(w->h, sql, -1, &st, NULL) != SQLITE_OK)
		return -1;
	int rc = sqlite3_step(st);
	if (rc == SQLITE_ROW)
		*out = sqlite3_column_int(st, 0);
	sqlite3_finalize(st);
	return rc == SQLITE_ROW ? 0 : -1;
}

/* The file's identity: application_id, user_version and whether it holds
 * anything, in one snapshot. */
static int identity(struct oyk_worldrec *w, int *app, int *version,
		    int *tables, char *err, size_t errsz)
{
	if (exec(w, "BEGIN", "read", err, errsz))
		return -1;
	if (int_query(w, "PRAGMA application_id", app) ||
	    int_query(w, "PRAGMA user_version", version) ||
	    int_query(w, "SELECT count(*) FROM sqlite_master", tables)) {
		int code = sqlite3_errcode(w->h);
		sql_fail(w, err, errsz, "read");
		sqlite3_exec(w->h, "ROLLBACK", NULL, NULL, NULL);
		return code == SQLITE_NOTADB ? OYK_E_NOT_RECORD : -1;
	}
	sqlite3_exec(w->h, "COMMIT", NULL, NULL, NULL);
	return 0;
}

/* Version 1 knew no "stalled": its episodes table is made again with the
 * CHECK of today's schema (SQLite cannot alter one), rows kept. */
static int upgrade_v1(struct oyk_worldrec *w, char *err, size_t errsz)
{
	const char *from = strstr(schema, "CREATE TABLE episodes (");
	const char *idx = strstr(schema, "CREATE INDEX idx_episodes_creature");
	const char *to = strstr(schema, "CREATE TABLE contacts (");
	struct oyk_buf sql = OYK_BUF_INIT;
	oyk_buf_puts(&sql, "CREATE TABLE episodes_v2 (");
	from += strlen("CREATE TABLE episodes (");
	oyk_buf_append(&sql, from, (size_t)(idx - from));
	oyk_buf_puts(&sql, "INSERT INTO episodes_v2 SELECT * FROM episodes;\n"
			   "DROP TABLE episodes;\n"
			   "ALTER TABLE episodes_v2 RENAME TO episodes;\n");
	/* its indexes went with it */
	oyk_buf_append(&sql, idx, (size_t)(to - idx));
	oyk_buf_puts(&sql, "PRAGMA user_version = 2;\n");
	int rc = exec(w, "BEGIN IMMEDIATE", "upgrade", err, errsz);
	if (rc == 0 && (rc = exec(w, sql.data, "upgrade", err, errsz)) == 0)
		rc = exec(w, "COMMIT", "upgrade", err, errsz);
	if (rc)
		sqlite3_exec(w->h, "ROLLBACK", NULL, NULL, NULL);
	oyk_buf_free(&sql);
	return rc;
}

static int check_identity(struct oyk_worldrec *w, char *err, size_t errsz)
{
	int app, version, tables;
	int rc = identity(w, &app, &version, &tables, err, errsz);
	if (rc == OYK_E_NOT_RECORD)
		return oyk_errk(err, errsz, rc, "'%s' is not a World record "
				"(not SQLite)", w->path);
	if (rc)
		return rc;
	if (app == 0 && version == 0 && tables == 0) {
		/* empty: ours to make, unless another process made it
		 * between the look and the lock */
		if (exec(w, "BEGIN IMMEDIATE", "make", err, errsz))
			return -1;
		if (int_query(w, "SELECT count(*) FROM sqlite_master", &tables)) {
			sqlite3_exec(w->h, "ROLLBACK", NULL, NULL, NULL);
			return sql_fail(w, err, errsz, "make");
		}
		if (tables == 0) {
			char sql[96];
			snprintf(sql, sizeof sql, "PRAGMA application_id = %d; "
				 "PRAGMA user_version = %d", APPLICATION_ID,
				 OYK_WORLDREC_VERSION);
			if (exec(w, schema, "make", err, errsz) ||
			    exec(w, sql, "make", err, errsz)) {
				sqlite3_exec(w->h, "ROLLBACK", NULL, NULL, NULL);
				return -1;
			}
		}
		if (exec(w, "COMMIT", "make", err, errsz)) {
			sqlite3_exec(w->h, "ROLLBACK", NULL, NULL, NULL);
			return -1;
		}
		if (tables == 0)
			return 0;
		if (identity(w, &app, &version, &tables, err, errsz))
			return -1;
	}
	if (app == LAB_APPLICATION_ID)
		return oyk_errf(err, errsz, "'%s' is an oyk database (the Lab's "
				"record), not a World record", w->path);
	if (app != APPLICATION_ID)
		return oyk_errf(err, errsz, "'%s' is not a World record", w->path);
	if (version > OYK_WORLDREC_VERSION)
		return oyk_errf(err, errsz, "'%s' is a World record of version "
				"%d; this oyk knows up to %d: use a newer oyk",
				w->path, version, OYK_WORLDREC_VERSION);
	if (version < 2)
		return upgrade_v1(w, err, errsz);
	return 0;
}

static int session_insert(struct oyk_worldrec *w,
			  const struct oyk_worldrec_session *s, char *err,
			  size_t errsz)
{
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(w->h,
			       "INSERT INTO sessions (started_at, seed, hz, "
			       "residents, age_out, fast, oyk_version, db_path) "
			       "VALUES (?, ?, ?, ?, ?, ?, ?, ?)", -1, &st,
			       NULL) != SQLITE_OK)
		return sql_fail(w, err, errsz, "write");
	sqlite3_bind_double(st, 1, oyk_clock_wall());
	/* the seed's 64 bits as SQLite's signed integer, as runs.seed */
	if (s->seeded)
		sqlite3_bind_int64(st, 2, (int64_t)s->seed);
	else
		sqlite3_bind_null(st, 2);
	sqlite3_bind_int(st, 3, s->hz);
	sqlite3_bind_int(st, 4, s->residents);
	sqlite3_bind_double(st, 5, s->age_out);
	sqlite3_bind_int(st, 6, s->fast != 0);
	sqlite3_bind_text(st, 7, OYK_VERSION, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, 8, s->db_path ? s->db_path : "", -1,
			  SQLITE_STATIC);
	int rc = sqlite3_step(st);
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return sql_fail(w, err, errsz, "write");
	w->session = sqlite3_last_insert_rowid(w->h);
	return 0;
}

struct oyk_worldrec *oyk_worldrec_open(const char *path,
				       const struct oyk_worldrec_session *s,
				       char *err, size_t errsz)
{
	if (s->hz < 1 || s->hz > OYK_TRAJ_MAX_HZ) {
		oyk_errf(err, errsz, "the record's rate must be in [1, %d]",
			 OYK_TRAJ_MAX_HZ);
		return NULL;
	}
	struct oyk_worldrec *w = calloc(1, sizeof *w);
	if (!w) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	snprintf(w->path, sizeof w->path, "%s", path);
	w->hz = s->hz;
	w->last_step = -1;
	if (sqlite3_open_v2(path, &w->h, SQLITE_OPEN_READWRITE |
			    SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, NULL) !=
	    SQLITE_OK) {
		oyk_errf(err, errsz, "cannot open '%s': %s", path,
			 w->h ? sqlite3_errmsg(w->h) : "out of memory");
		oyk_worldrec_close(w);
		return NULL;
	}
	/* several Worlds may record into one file; a real-time one cannot
	 * wait long for another's write */
	sqlite3_busy_timeout(w->h, 2000);
	sqlite3_extended_result_codes(w->h, 0);
	if (check_identity(w, err, errsz) ||
	    exec(w, "PRAGMA journal_mode = WAL", "open", err, errsz) ||
	    exec(w, "PRAGMA synchronous = NORMAL", "open", err, errsz) ||
	    exec(w, "PRAGMA foreign_keys = ON", "open", err, errsz) ||
	    session_insert(w, s, err, errsz)) {
		oyk_worldrec_close(w);
		return NULL;
	}
	return w;
}

int64_t oyk_worldrec_session_id(const struct oyk_worldrec *w)
{
	return w->session;
}

static void detach(struct oyk_worldrec *w)
{
	if (w->b)
		oyk_biosphere_watch(w->b, NULL, NULL);
	w->b = NULL;
}

/* A write failed: say why once, and stop recording (the World goes on
 * without its watcher). */
static void fail(struct oyk_worldrec *w, const char *msg)
{
	if (w->failed)
		return;
	w->failed = 1;
	snprintf(w->err, sizeof w->err, "%s", msg);
	detach(w);
	for (int k = 0; k < OYK_RESIDENTS_MAX; k++) {
		oyk_traj_free(&w->lives[k].traj);
		w->lives[k].life = 0;
	}
	w->n_pend = 0;
}

void oyk_worldrec_close(struct oyk_worldrec *w)
{
	if (!w)
		return;
	detach(w);
	sqlite3_close(w->h);
	for (int k = 0; k < OYK_RESIDENTS_MAX; k++)
		oyk_traj_free(&w->lives[k].traj);
	free(w->body_life);
	free(w->pend);
	oyk_buf_free(&w->text);
	oyk_buf_free(&w->rec.blob);
	oyk_buf_free(&w->json);
	free(w);
}

int oyk_worldrec_check(struct oyk_worldrec *w, char *err, size_t errsz)
{
	if (!w->failed || w->reported)
		return 0;
	w->reported = 1;
	return oyk_errf(err, errsz, "%s", w->err);
}

/* ---- contacts ---- */

static int pair_cmp(long a1, long b1, long a2, long b2)
{
	if (a1 != a2)
		return a1 < a2 ? -1 : 1;
	return b1 < b2 ? -1 : b1 > b2;
}

void oyk_touching_find(struct oyk_touching *t, const struct mjModel_ *m,
		       const struct mjData_ *d, const long *body_life)
{
	t->n = 0;
	for (int c = 0; c < d->ncon; c++) {
		long la = body_life[m->geom_bodyid[d->contact[c].geom1]];
		long lb = body_life[m->geom_bodyid[d->contact[c].geom2]];
		if (!la || !lb || la == lb)
			continue; /* the floor, or a resident touching itself */
		if (la > lb) {
			long x = la;
			la = lb;
			lb = x;
		}
		/* kept sorted: a handful of pairs at most, in practice */
		int k = t->n;
		while (k > 0 && pair_cmp(t->a[k - 1], t->b[k - 1], la, lb) > 0)
			k--;
		if (k > 0 && t->a[k - 1] == la && t->b[k - 1] == lb)
			continue;
		if (t->n == OYK_TOUCH_MAX)
			continue; /* cannot happen with distinct lives */
		memmove(t->a + k + 1, t->a + k, (t->n - k) * sizeof *t->a);
		memmove(t->b + k + 1, t->b + k, (t->n - k) * sizeof *t->b);
		t->a[k] = la;
		t->b[k] = lb;
		t->n++;
	}
}

int oyk_touching_onsets(const struct oyk_touching *prev,
			const struct oyk_touching *cur, int *onset)
{
	int n = 0, p = 0;
	for (int c = 0; c < cur->n; c++) {
		while (p < prev->n && pair_cmp(prev->a[p], prev->b[p], cur->a[c],
					       cur->b[c]) < 0)
			p++;
		if (p < prev->n && prev->a[p] == cur->a[c] &&
		    prev->b[p] == cur->b[c])
			continue;
		onset[n++] = c;
	}
	return n;
}

static struct life *find(struct oyk_worldrec *w, long life)
{
	for (int k = 0; k < OYK_RESIDENTS_MAX; k++)
		if (w->lives[k].life == life)
			return &w->lives[k];
	return NULL;
}

/* Resident r's state as a contact row holds it. */
static void state_json(struct oyk_buf *out, const struct oyk_resident *r,
		       const mjData *d)
{
	int nj = oyk_genome_joints(&r->who.g);
	const double *q = d->qpos + r->qpos, *s = d->sensordata + r->sensor;
	oyk_buf_puts(out, "{\"pose\":[");
	for (int k = 0; k < OYK_TRAJ_POSE; k++) {
		if (k)
			oyk_buf_puts(out, ",");
		oyk_buf_real(out, q[k]);
	}
	oyk_buf_puts(out, "],\"linvel\":[");
	for (int k = 0; k < 3; k++) {
		if (k)
			oyk_buf_puts(out, ",");
		oyk_buf_real(out, s[nj + k]);
	}
	oyk_buf_puts(out, "],\"joints\":[");
	for (int k = 0; k < nj; k++) {
		if (k)
			oyk_buf_puts(out, ",");
		oyk_buf_real(out, s[k]);
	}
	oyk_buf_puts(out, "]}");
}

static void contact_add(struct oyk_worldrec *w, const struct oyk_biosphere *b,
			long la, long lb)
{
	const struct life *ea = find(w, la), *eb = find(w, lb);
	if (!ea || !eb)
		return;
	if (w->n_pend == w->cap_pend) {
		size_t cap = w->cap_pend ? 2 * w->cap_pend : 16;
		struct contact *p = realloc(w->pend, cap * sizeof *p);
		if (!p) {
			fail(w, "out of memory");
			return;
		}
		w->pend = p;
		w->cap_pend = cap;
	}
	const mjData *d = oyk_biosphere_data(b);
	struct contact *c = &w->pend[w->n_pend++];
	c->t = oyk_biosphere_time(b);
	c->a = la;
	c->b = lb;
	snprintf(c->ca, sizeof c->ca, "%s", ea->who.g.id);
	snprintf(c->cb, sizeof c->cb, "%s", eb->who.g.id);
	c->sa = w->text.len;
	state_json(&w->text, oyk_biosphere_resident(b, ea->slot), d);
	c->la = w->text.len - c->sa;
	c->sb = w->text.len;
	state_json(&w->text, oyk_biosphere_resident(b, eb->slot), d);
	c->lb = w->text.len - c->sb;
}

static void contacts_scan(struct oyk_worldrec *w, const struct oyk_biosphere *b)
{
	oyk_touching_find(&w->cur, oyk_biosphere_model(b), oyk_biosphere_data(b),
			  w->body_life);
	int n = oyk_touching_onsets(&w->prev, &w->cur, w->onset);
	for (int k = 0; k < n && !w->failed; k++)
		contact_add(w, b, w->cur.a[w->onset[k]], w->cur.b[w->onset[k]]);
	w->prev.n = w->cur.n;
	memcpy(w->prev.a, w->cur.a, w->cur.n * sizeof *w->cur.a);
	memcpy(w->prev.b, w->cur.b, w->cur.n * sizeof *w->cur.b);
}

/* Which life each body of the current model belongs to. */
static void map_bodies(struct oyk_worldrec *w, const struct oyk_biosphere *b)
{
	const mjModel *m = oyk_biosphere_model(b);
	if (!m)
		return;
	if (m->nbody > w->body_cap) {
		long *bl = realloc(w->body_life, m->nbody * sizeof *bl);
		if (!bl) {
			fail(w, "out of memory");
			return;
		}
		w->body_life = bl;
		w->body_cap = m->nbody;
	}
	memset(w->body_life, 0, m->nbody * sizeof *w->body_life);
	for (int i = 0; i < oyk_biosphere_count(b); i++) {
		const struct oyk_resident *r = oyk_biosphere_resident(b, i);
		if (!r->in_model)
			continue;
		/* a creature's bodies are its seg_0 and the chain nested in it */
		for (int k = 0; k < r->who.g.n_segments; k++)
			w->body_life[r->body + k] = oyk_biosphere_life(b, i);
	}
}

/* ---- writing ---- */

/* The file must still be the one opened: SQLite goes on writing into a
 * file that was removed, and nobody would ever read that. */
static int still_there(struct oyk_worldrec *w, char *err, size_t errsz)
{
	int moved = 0;
	if (sqlite3_file_control(w->h, "main", SQLITE_FCNTL_HAS_MOVED, &moved) ==
	    SQLITE_OK && moved)
		return oyk_errf(err, errsz, "cannot write '%s': it was removed "
				"or replaced", w->path);
	return 0;
}

static int contacts_insert(struct oyk_worldrec *w, char *err, size_t errsz)
{
	if (!w->n_pend)
		return 0;
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(w->h,
			       "INSERT INTO contacts (session_id, t, a_life, "
			       "b_life, a_creature, b_creature, a_state, b_state) "
			       "VALUES (?, ?, ?, ?, ?, ?, ?, ?)", -1, &st,
			       NULL) != SQLITE_OK)
		return sql_fail(w, err, errsz, "write");
	for (size_t k = 0; k < w->n_pend; k++) {
		const struct contact *c = &w->pend[k];
		sqlite3_reset(st);
		sqlite3_bind_int64(st, 1, w->session);
		sqlite3_bind_double(st, 2, c->t);
		sqlite3_bind_int64(st, 3, c->a);
		sqlite3_bind_int64(st, 4, c->b);
		sqlite3_bind_text(st, 5, c->ca, -1, SQLITE_STATIC);
		sqlite3_bind_text(st, 6, c->cb, -1, SQLITE_STATIC);
		sqlite3_bind_text(st, 7, w->text.data + c->sa, (int)c->la,
				  SQLITE_STATIC);
		sqlite3_bind_text(st, 8, w->text.data + c->sb, (int)c->lb,
				  SQLITE_STATIC);
		if (sqlite3_step(st) != SQLITE_DONE) {
			sql_fail(w, err, errsz, "write");
			sqlite3_finalize(st);
			return -1;
		}
	}
	sqlite3_finalize(st);
	return 0;
}

/* by enum oyk_despawn, but for 4: the World stopped (a released agent's
 * body is not recorded) */
static const char *const reasons[] = { "wandered", "fell", "aged_out",
				       "rebuild_failed", "stopped", "stalled" };
#define REASON_STOPPED 4

static int episode_insert(struct oyk_worldrec *w, const struct life *e,
			  int why, double ended_t, char *err, size_t errsz)
{
	if (oyk_traj_encode(&e->traj, &w->rec, err, errsz))
		return -1;
	oyk_buf_reset(&w->json);
	oyk_genome_print(&w->json, &e->who.g, NULL);
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(w->h,
			       "INSERT INTO episodes (session_id, life, "
			       "creature_id, genome_id, lineage, source, "
			       "fitness_origin, spawned_t, ended_t, spawned_at, "
			       "ended_at, end_reason, hz, n_joints, n_samples, "
			       "distance, fitness, genome_json, sha256, data) "
			       "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, "
			       "?, ?, ?, ?, ?, ?)", -1, &st, NULL) != SQLITE_OK)
		return sql_fail(w, err, errsz, "write");
	double dx = e->x - e->x0, dy = e->y - e->y0;
	int k = 1;
	sqlite3_bind_int64(st, k++, w->session);
	sqlite3_bind_int64(st, k++, e->life);
	/* the stream's creature_id is the genome's id */
	sqlite3_bind_text(st, k++, e->who.g.id, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, k++, e->who.g.id, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, k++, e->who.lineage, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, k++, oyk_draw_kind_name(e->who.kind), -1,
			  SQLITE_STATIC);
	sqlite3_bind_double(st, k++, e->who.fitness_origin);
	sqlite3_bind_double(st, k++, e->spawned_t);
	sqlite3_bind_double(st, k++, ended_t);
	sqlite3_bind_double(st, k++, e->spawned_at);
	sqlite3_bind_double(st, k++, oyk_clock_wall());
	sqlite3_bind_text(st, k++, reasons[why], -1, SQLITE_STATIC);
	sqlite3_bind_int(st, k++, w->rec.hz);
	sqlite3_bind_int(st, k++, w->rec.n_joints);
	sqlite3_bind_int64(st, k++, w->rec.n_samples);
	sqlite3_bind_double(st, k++, sqrt(dx * dx + dy * dy));
	sqlite3_bind_double(st, k++, w->rec.fitness);
	sqlite3_bind_text(st, k++, w->json.data, (int)w->json.len,
			  SQLITE_STATIC);
	sqlite3_bind_text(st, k++, w->rec.sha256, -1, SQLITE_STATIC);
	sqlite3_bind_blob(st, k++, w->rec.blob.data, (int)w->rec.blob.len,
			  SQLITE_STATIC);
	int rc = sqlite3_step(st);
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return sql_fail(w, err, errsz, "write");
	return 0;
}

/* One short transaction: the pending contacts, then episode e when there
 * is one. A failure stops the recording. */
static int write_out(struct oyk_worldrec *w, const struct life *e, int why,
		     double ended_t)
{
	char err[600];
	if (w->failed)
		return -1;
	if (still_there(w, err, sizeof err) ||
	    exec(w, "BEGIN IMMEDIATE", "write", err, sizeof err)) {
		fail(w, err);
		return -1;
	}
	if (contacts_insert(w, err, sizeof err) ||
	    (e && episode_insert(w, e, why, ended_t, err, sizeof err)) ||
	    exec(w, "COMMIT", "write", err, sizeof err)) {
		sqlite3_exec(w->h, "ROLLBACK", NULL, NULL, NULL);
		fail(w, err);
		return -1;
	}
	w->n_pend = 0;
	oyk_buf_reset(&w->text);
	return 0;
}

/* ---- sampling ---- */

/* Sample k of a life falls on its step ceil(k·per_sec/hz), as in the
 * Lab's evaluations. */
static long sched(const struct oyk_worldrec *w, long k)
{
	return (k * STEPS_PER_SEC + w->hz - 1) / w->hz;
}

static void sample(struct oyk_worldrec *w, struct life *e,
		   const struct oyk_biosphere *b, long at)
{
	const struct oyk_resident *r = oyk_biosphere_resident(b, e->slot);
	const mjData *d = oyk_biosphere_data(b);
	const double *obs = d->sensordata + r->sensor, *q = d->qpos + r->qpos;
	/* what the brain answers to these observations: the controls of
	 * the next step, as the Lab's observer records them */
	double act[OYK_JOINT_MAX];
	oyk_brain_act(&r->who.g, obs, act);
	double fso = q[0] - e->x0 > 0 ? q[0] - e->x0 : 0.0;
	if (oyk_traj_add(&e->traj, at, fso, obs, act, q)) {
		fail(w, "out of memory");
		return;
	}
	e->x = q[0];
	e->y = q[1];
}

static void sample_due(struct oyk_worldrec *w, struct life *e,
		       const struct oyk_biosphere *b, long steps)
{
	long at = steps - e->spawn_step;
	if (at < sched(w, e->next))
		return;
	sample(w, e, b, at);
	while (sched(w, e->next) <= at)
		e->next++;
}

static void start(struct oyk_worldrec *w, struct life *e,
		  const struct oyk_biosphere *b, int i, long steps)
{
	const struct oyk_resident *r = oyk_biosphere_resident(b, i);
	const mjModel *m = oyk_biosphere_model(b);
	const double *q = oyk_biosphere_data(b)->qpos + r->qpos;
	e->life = oyk_biosphere_life(b, i);
	e->slot = i;
	e->who = r->who;
	e->spawn_step = steps;
	e->spawned_t = oyk_biosphere_time(b);
	e->spawned_at = oyk_clock_wall();
	e->x0 = e->x = q[0];
	e->y0 = e->y = q[1];
	e->next = 0;
	oyk_traj_init(&e->traj, oyk_genome_joints(&r->who.g), w->hz,
		      m->opt.timestep);
}

/* The life leaves: its last state as a last sample (unless a failed
 * rebuild or an undone step makes that state doubtful), then its row. */
static void finish(struct oyk_worldrec *w, struct life *e,
		   const struct oyk_biosphere *b, int why, long steps)
{
	long at = steps - e->spawn_step;
	if (why != OYK_DESPAWN_REBUILD_FAILED && e->slot >= 0 &&
	    (e->traj.n == 0 || e->traj.step[e->traj.n - 1] < at))
		sample(w, e, b, at);
	if (!w->failed)
		write_out(w, e, why, oyk_biosphere_time(b));
	e->life = 0;
	oyk_traj_clear(&e->traj);
}

/* Steps undone (an unstable simulation): forget what was sampled and
 * touched after the state the World went back to. */
static void undo(struct oyk_worldrec *w, long steps, double t)
{
	for (int k = 0; k < OYK_RESIDENTS_MAX; k++) {
		struct life *e = &w->lives[k];
		if (!e->life || !e->traj.n)
			continue;
		long at = steps - e->spawn_step;
		while (e->traj.n > 1 && e->traj.step[e->traj.n - 1] > at)
			e->traj.n--;
		long last = e->traj.step[e->traj.n - 1];
		const float *p = e->traj.pose + (e->traj.n - 1) * OYK_TRAJ_POSE;
		e->x = p[0];
		e->y = p[1];
		e->next = last * w->hz / STEPS_PER_SEC;
		while (sched(w, e->next) <= last)
			e->next++;
	}
	size_t keep = 0;
	while (keep < w->n_pend && w->pend[keep].t <= t)
		keep++;
	w->n_pend = keep;
}

/* Match the recorder's lives to the roster: newcomers start, and a life
 * the roster lost without a word (none should) ends. */
static void match(struct oyk_worldrec *w, const struct oyk_biosphere *b,
		  long steps)
{
	for (int k = 0; k < OYK_RESIDENTS_MAX; k++)
		w->lives[k].seen = 0;
	for (int i = 0; i < oyk_biosphere_count(b) && !w->failed; i++) {
		if (!oyk_biosphere_resident(b, i)->in_model)
			continue;
		struct life *e = find(w, oyk_biosphere_life(b, i));
		if (!e) {
			e = find(w, 0);
			if (!e)
				continue; /* more lives than places: cannot be */
			start(w, e, b, i, steps);
		}
		e->slot = i;
		e->seen = 1;
	}
	for (int k = 0; k < OYK_RESIDENTS_MAX && !w->failed; k++)
		if (w->lives[k].life && !w->lives[k].seen) {
			w->lives[k].slot = -1;
			finish(w, &w->lives[k], b, OYK_DESPAWN_REBUILD_FAILED,
			       steps);
		}
	map_bodies(w, b);
}

static void watch(void *ctx, const struct oyk_biosphere *b,
		  enum oyk_watch what, int i, enum oyk_despawn why)
{
	struct oyk_worldrec *w = ctx;
	if (w->failed || !oyk_biosphere_model(b))
		return;
	long steps = oyk_biosphere_steps(b);
	if (w->last_step >= 0 && steps < w->last_step)
		undo(w, steps, oyk_biosphere_time(b));
	w->last_step = steps;
	if (what == OYK_WATCH_LEAVING) {
		struct life *e = find(w, oyk_biosphere_life(b, i));
		if (e && e->life) {
			/* a failed rebuild may have moved it up since */
			e->slot = i;
			finish(w, e, b, why, steps);
		}
		return;
	}
	if (what == OYK_WATCH_REBUILT)
		match(w, b, steps);
	for (int k = 0; k < OYK_RESIDENTS_MAX && !w->failed; k++)
		if (w->lives[k].life)
			sample_due(w, &w->lives[k], b, steps);
	if (what != OYK_WATCH_STEPPED || w->failed)
		return;
	contacts_scan(w, b);
	if (w->n_pend && steps - w->flush_step >= CONTACT_FLUSH_STEPS) {
		w->flush_step = steps;
		write_out(w, NULL, 0, 0.0);
	}
}

void oyk_worldrec_attach(struct oyk_worldrec *w, struct oyk_biosphere *b)
{
	detach(w);
	if (w->failed)
		return;
	w->b = b;
	w->flush_step = oyk_biosphere_steps(b);
	oyk_biosphere_watch(b, watch, w);
	/* residents already there start their lives now */
	watch(w, b, OYK_WATCH_REBUILT, -1, 0);
}

int oyk_worldrec_stop(struct oyk_worldrec *w, char *err, size_t errsz)
{
	const struct oyk_biosphere *b = w->b;
	if (b && !w->failed) {
		long steps = oyk_biosphere_steps(b);
		for (int k = 0; k < OYK_RESIDENTS_MAX && !w->failed; k++)
			if (w->lives[k].life)
				finish(w, &w->lives[k], b, REASON_STOPPED, steps);
		if (!w->failed && w->n_pend)
			write_out(w, NULL, 0, 0.0);
	}
	detach(w);
	char msg[600];
	sqlite3_stmt *st = NULL;
	if (!w->failed && still_there(w, msg, sizeof msg))
		fail(w, msg);
	if (!w->failed &&
	    (sqlite3_prepare_v2(w->h, "UPDATE sessions SET ended_at = ? WHERE "
				"id = ?", -1, &st, NULL) != SQLITE_OK ||
	     sqlite3_bind_double(st, 1, oyk_clock_wall()) != SQLITE_OK ||
	     sqlite3_bind_int64(st, 2, w->session) != SQLITE_OK ||
	     sqlite3_step(st) != SQLITE_DONE)) {
		sql_fail(w, msg, sizeof msg, "write");
		fail(w, msg);
	}
	sqlite3_finalize(st);
	return oyk_worldrec_check(w, err, errsz);
}
