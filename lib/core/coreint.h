/*
 * coreint.h — what the core layer's modules share and nothing above
 * it may use (as SQLite's sqliteInt.h). Included by the core modules
 * only (tests/cli/layers.sh).
 */
#ifndef OYK_COREINT_H
#define OYK_COREINT_H

#include "core/core.h"

/* Set embodied resident i's controls (n_joints values, clipped). */
void oyk_biosphere_act(struct oyk_biosphere *b, int i, const double *ctrl);
/* Re-initialise g's brain for its current body (Xavier: N(0,1)/sqrt(fan_in)
 * for every weight and bias). */
void oyk_brain_init(struct oyk_genome *g, struct oyk_rng *r);
/* Append the "bodies" array (oyk(7) FRAMES) of g, whose segments are bodies body0, ...
 * of d, each id prefixed with prefix ("" in the Lab, "c{i}_" in a world);
 * z as for oyk_frame_print. */
void oyk_frame_bodies(struct oyk_buf *b, const struct oyk_genome *g,
		      const struct oyk_frame_sizes *z,
		      const struct mjData_ *d, int body0, const char *prefix);
/* The eval observer that samples a trajectory (ctx: its oyk_traj). */
int oyk_traj_observe(void *ctx, const struct oyk_eval_sample *s);

#endif
