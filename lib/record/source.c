/* source — who comes to live in the World: the draw (oyk(7) THE WORLD) of 40% the best of a
 * distinct lineage, 30% a top-quartile genome, 30% a fresh random one,
 * over the record that oyk-evolve is writing.
 *
 * A draw is a few indexed lookups (lineage_best, a rowid), so it costs
 * the same on a db of a hundred genomes or of millions, and never holds a
 * read transaction open for long while the writer works. The one
 * exception is the top-quartile threshold, recomputed by walking the
 * genomes-by-fitness index to rank n/4 each time the table has grown by
 * a hundredth (tens of milliseconds on a million genomes, once an hour of
 * evolution at that size). */
#include <limits.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "record/recordint.h"

struct oyk_source {
	char *path;           /* NULL: no db, every draw is fresh */
	struct oyk_db *db;    /* NULL until the file exists */
	/* the top-quartile threshold, recomputed as the table grows */
	int64_t quartile_rows; /* max(rowid) when it was computed; 0: never */
	double quartile_min;   /* fitness of the genome ranked ceil(n/4) */
};

/* Open the db if it is there; -1 with a message when it is there but
 * cannot be read as ours. */
static int connect_db(struct oyk_source *s, char *err, size_t errsz)
{
	if (s->db || !s->path)
		return 0;
	if (access(s->path, F_OK))
		return 0; /* not yet: oyk-evolve may be about to make it */
	s->db = oyk_db_open(s->path, OYK_DB_READONLY, err, errsz);
	return s->db ? 0 : -1;
}

struct oyk_source *oyk_source_new(const char *db_path, char *err,
				  size_t errsz)
{
	struct oyk_source *s = calloc(1, sizeof *s);
	if (!s || (db_path && !(s->path = strdup(db_path)))) {
		free(s);
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	if (connect_db(s, err, errsz)) {
		oyk_source_free(s);
		return NULL;
	}
	return s;
}

void oyk_source_free(struct oyk_source *s)
{
	if (!s)
		return;
	oyk_db_close(s->db);
	free(s->path);
	free(s);
}

int oyk_source_connected(const struct oyk_source *s)
{
	return s && s->db;
}

static int sql_fail(struct oyk_source *s, sqlite3_stmt *st, char *note,
		    size_t notesz)
{
	sqlite3 *h = oyk_db_handle(s->db);
	/* a db that oyk-evolve has only begun to make: empty, not broken */
	if (oyk_db_no_tables(h)) {
		sqlite3_finalize(st);
		return 0;
	}
	char where[PATH_MAX + 16];
	snprintf(where, sizeof where, "cannot read '%s'", s->path);
	oyk_db_sql_error(h, where, note, notesz);
	sqlite3_finalize(st);
	return -1;
}

static sqlite3_stmt *prepare(struct oyk_source *s, const char *sql)
{
	sqlite3_stmt *st = NULL;
	/* prepared per draw: a db that oyk-evolve is still creating gains
	 * its tables between two draws */
	if (sqlite3_prepare_v2(oyk_db_handle(s->db), sql, -1, &st, NULL) !=
	    SQLITE_OK) {
		sqlite3_finalize(st);
		return NULL;
	}
	return st;
}

#define DENSITY_SQL OYK_GENOME_DENSITY_SQL " "

/* One genome row of st into out: columns genome_json, fitness, label
 * (label may be NULL, as in a record another writer made), density. 1 when a row
 * was read, 0 when none, -1 with a note. The caller finalizes st. */
static int read_genome(struct oyk_source *s, sqlite3_stmt *st,
		       struct oyk_draw *out, char *note, size_t notesz)
{
	int rc = sqlite3_step(st);
	if (rc == SQLITE_DONE)
		return 0;
	if (rc != SQLITE_ROW)
		return sql_fail(s, NULL, note, notesz);
	const char *json = (const char *)sqlite3_column_text(st, 0);
	char perr[300];
	if (!json || oyk_genome_parse(&out->g, json, strlen(json), perr,
				      sizeof perr)) {
		oyk_errf(note, notesz, "'%s': a stored genome does not parse: "
			 "%s", s->path, json ? perr : "no genome_json");
		return -1;
	}
	out->fitness_origin = sqlite3_column_double(st, 1);
	out->g.has_fitness = 1;
	out->g.fitness = out->fitness_origin;
	out->density = sqlite3_column_double(st, 3);
	const char *label = (const char *)sqlite3_column_text(st, 2);
	if (label)
		snprintf(out->lineage, sizeof out->lineage, "%s", label);
	else
		oyk_lineage_label(out->lineage, out->g.generation, out->g.id);
	return 1;
}

static int present(const char *label, const char *const *labels, int n)
{
	for (int i = 0; i < n; i++)
		if (!strcmp(labels[i], label))
			return 1;
	return 0;
}

/* The best genome of one of the OYK_SOURCE_LINEAGES best lineages, one
 * not in the World when there is such. */
static int draw_lineage(struct oyk_source *s, struct oyk_rng *r,
			const char *const *labels, int n_labels,
			struct oyk_draw *out, char *note, size_t notesz)
{
	sqlite3_stmt *st = prepare(s, "SELECT genome_id, label FROM "
				   "lineage_best ORDER BY fitness DESC, "
				   "root_id LIMIT ?");
	if (!st)
		return sql_fail(s, st, note, notesz);
	sqlite3_bind_int(st, 1, OYK_SOURCE_LINEAGES);
	char ids[OYK_SOURCE_LINEAGES][OYK_ID_LEN + 1];
	int absent[OYK_SOURCE_LINEAGES], n = 0, n_absent = 0, rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		const char *id = (const char *)sqlite3_column_text(st, 0);
		const char *label = (const char *)sqlite3_column_text(st, 1);
		snprintf(ids[n], sizeof ids[n], "%s", id ? id : "");
		if (!label || !present(label, labels, n_labels))
			absent[n_absent++] = n;
		n++;
	}
	if (rc != SQLITE_DONE)
		return sql_fail(s, st, note, notesz);
	sqlite3_finalize(st);
	if (n == 0)
		return 0;
	int pick = n_absent ? absent[oyk_rng_below(r, n_absent)]
			    : (int)oyk_rng_below(r, n);
	st = prepare(s, "SELECT g.genome_json, g.fitness, l.label, " DENSITY_SQL " FROM genomes "
		     "g LEFT JOIN lineage l ON l.genome_id = g.id WHERE g.id = ?");
	if (!st)
		return sql_fail(s, st, note, notesz);
	sqlite3_bind_text(st, 1, ids[pick], -1, SQLITE_STATIC);
	rc = read_genome(s, st, out, note, notesz);
	sqlite3_finalize(st);
	return rc;
}

static int64_t scalar_int(struct oyk_source *s, const char *sql, int *ok)
{
	sqlite3_stmt *st = prepare(s, sql);
	*ok = st && sqlite3_step(st) == SQLITE_ROW;
	int64_t v = *ok ? sqlite3_column_int64(st, 0) : 0;
	sqlite3_finalize(st);
	return v;
}

/* A genome uniform over those at least as fit as the one ranked ceil(n/4):
 * uniform rowids, rejected below the threshold (four tries on average). */
static int draw_top_quartile(struct oyk_source *s, struct oyk_rng *r,
			     struct oyk_draw *out, char *note, size_t notesz)
{
	int ok;
	int64_t rows = scalar_int(s, "SELECT max(rowid) FROM genomes", &ok);
	if (!ok)
		return sql_fail(s, NULL, note, notesz);
	if (rows <= 0)
		return 0;
	/* the threshold moves slowly: recompute it when the table has grown
	 * by a hundredth (every generation while it is small) */
	if (!s->quartile_rows || rows > s->quartile_rows + s->quartile_rows / 100) {
		int64_t n = scalar_int(s, "SELECT count(*) FROM genomes", &ok);
		if (!ok)
			return sql_fail(s, NULL, note, notesz);
		sqlite3_stmt *st = prepare(s, "SELECT fitness FROM genomes ORDER "
					   "BY fitness DESC LIMIT 1 OFFSET ?");
		if (!st)
			return sql_fail(s, st, note, notesz);
		sqlite3_bind_int64(st, 1, (n + 3) / 4 - 1);
		if (sqlite3_step(st) != SQLITE_ROW)
			return sql_fail(s, st, note, notesz);
		s->quartile_min = sqlite3_column_double(st, 0);
		s->quartile_rows = rows;
		sqlite3_finalize(st);
	}
	sqlite3_stmt *st = prepare(s, "SELECT g.genome_json, g.fitness, l.label, " DENSITY_SQL " "
				   "FROM genomes g LEFT JOIN lineage l ON "
				   "l.genome_id = g.id WHERE g.rowid = ? AND "
				   "g.fitness >= ?");
	if (!st)
		return sql_fail(s, st, note, notesz);
	for (int tries = 0; tries < 256; tries++) {
		sqlite3_reset(st);
		sqlite3_bind_int64(st, 1, 1 + (int64_t)oyk_rng_below(r,
							(uint64_t)rows));
		sqlite3_bind_double(st, 2, s->quartile_min);
		int rc = read_genome(s, st, out, note, notesz);
		if (rc) {
			sqlite3_finalize(st);
			return rc;
		}
	}
	sqlite3_finalize(st);
	/* rowids with holes (rows deleted by hand): the best will do */
	st = prepare(s, "SELECT g.genome_json, g.fitness, l.label, " DENSITY_SQL " FROM genomes "
		     "g LEFT JOIN lineage l ON l.genome_id = g.id ORDER BY "
		     "g.fitness DESC LIMIT 1");
	if (!st)
		return sql_fail(s, st, note, notesz);
	int rc = read_genome(s, st, out, note, notesz);
	sqlite3_finalize(st);
	return rc;
}

int oyk_source_draw(struct oyk_source *s, struct oyk_rng *r,
		    struct oyk_rng *id_rng, const char *const *labels,
		    int n_labels, struct oyk_draw *out, char *note,
		    size_t notesz)
{
	/* the kind is drawn first, whatever the db holds, so that a draw
	 * uses the generator the same way each time */
	enum oyk_draw_kind kind = oyk_draw_pick(r);
	return oyk_source_draw_kind(s, kind, r, id_rng, labels, n_labels, out,
				    note, notesz);
}

int oyk_source_draw_kind(struct oyk_source *s, enum oyk_draw_kind kind,
			 struct oyk_rng *r, struct oyk_rng *id_rng,
			 const char *const *labels, int n_labels,
			 struct oyk_draw *out, char *note, size_t notesz)
{
	if (notesz)
		note[0] = '\0';
	memset(out, 0, sizeof *out);
	if (kind != OYK_DRAW_FRESH && s && s->path) {
		int rc = connect_db(s, note, notesz);
		if (rc == 0 && s->db)
			rc = kind == OYK_DRAW_LINEAGE
				     ? draw_lineage(s, r, labels, n_labels, out,
						    note, notesz)
				     : draw_top_quartile(s, r, out, note, notesz);
		if (rc > 0) {
			out->kind = kind;
			return 0;
		}
		/* an empty record, or one that cannot be read now (the
		 * note says why): the World goes on with a fresh genome */
		memset(out, 0, sizeof *out);
	}
	char err[300];
	if (oyk_draw_fresh(out, r, id_rng, err, sizeof err))
		return oyk_errf(note, notesz, "%s", err);
	return 0;
}

static int world_draw(void *ctx, enum oyk_draw_kind kind, struct oyk_rng *r,
		      struct oyk_rng *id_rng, const char *const *labels,
		      int n_labels, struct oyk_draw *out, char *note,
		      size_t notesz)
{
	struct oyk_source_world *w = ctx;
	return oyk_source_draw_kind(w->source, kind, r, id_rng, labels,
				    n_labels, out, note, notesz);
}

static int world_keep(void *ctx, const struct oyk_draw *d)
{
	struct oyk_source_world *w = ctx;
	double distance;
	return oyk_sustain_check(w->sustain, d, &distance);
}

void oyk_source_world_opts(struct oyk_source_world *w,
			   struct oyk_biosphere_opts *o)
{
	o->draw = world_draw;
	o->keep = w->sustain ? world_keep : NULL;
	o->redraws = w->sustain ? oyk_sustain_redraws(w->sustain) : 0;
	o->draw_ctx = w;
}
