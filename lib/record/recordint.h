/*
 * recordint.h — what the record layer's modules share and nothing above
 * it may use (as SQLite's sqliteInt.h). Included by the record modules
 * only (tests/cli/layers.sh).
 */
#ifndef OYK_RECORDINT_H
#define OYK_RECORDINT_H

#include "record/record.h"

/* Record run_id's generations target (a resume given another one). */
int oyk_db_set_target(struct oyk_db *db, int64_t run_id, long target,
		      char *err, size_t errsz);
/* The second half of oyk_source_draw: a genome of the kind oyk_draw_pick
 * chose (a fresh one when the record has none of it), so that a
 * candidate can be drawn again by the same rule. */
int oyk_source_draw_kind(struct oyk_source *s, enum oyk_draw_kind kind,
			 struct oyk_rng *r, struct oyk_rng *id_rng,
			 const char *const *labels, int n_labels,
			 struct oyk_draw *out, char *note, size_t notesz);
/* 1 when candidate d may be taken (it keeps moving, or, in the
 * background mode, is not measured yet, or it is a fresh genome, which
 * is never measured), 0 when it is a known statue;
 * *distance is its sustained distance, or -1 when unknown. */
int oyk_sustain_check(struct oyk_sustain *s, const struct oyk_draw *d,
		      double *distance);
/* Measures taken (computed here, not found in the record) and found. */
void oyk_sustain_counts(struct oyk_sustain *s, long *measured, long *known);
/* The redraws allowed per draw. */
int oyk_sustain_redraws(const struct oyk_sustain *s);
/* Column i of table t as the files have it (the trajectories' without a
 * joints filter): its name, its Parquet type ("INT64", "DOUBLE",
 * "FLOAT", "STRING") and whether it may be null; 0, or -1 past the last
 * (strings static). */
int oyk_export_column(enum oyk_export_table t, int i, const char **name,
		      const char **type, int *nullable);
/* The SELECT of table t up to its WHERE (static), or NULL. */
const char *oyk_export_select(enum oyk_export_table t);

#endif
