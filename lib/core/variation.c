/* variation — random founders and the mutation operators
 * (oyk-evolve(1) Algorithm).
 *
 * The order of draws is part of the reproducibility contract (same seed,
 * same genomes): change it only with a note in the changelog. */
#include <math.h>
#include <string.h>

#include "core/coreint.h"

static double founder_size(struct oyk_rng *r)
{
	return OYK_FOUNDER_SIZE_MIN +
	       (OYK_FOUNDER_SIZE_MAX - OYK_FOUNDER_SIZE_MIN) *
		       oyk_rng_uniform(r);
}

static void random_segment(struct oyk_segment *s, struct oyk_rng *r)
{
	for (int a = 0; a < 3; a++)
		s->size[a] = founder_size(r);
	s->axis = (int)oyk_rng_below(r, 3);
}

int oyk_genome_random(struct oyk_genome *g, struct oyk_rng *r,
		      int n_segments, struct oyk_rng *id_rng, char *err,
		      size_t errsz)
{
	if (n_segments != 0 &&
	    (n_segments < OYK_SEG_MIN || n_segments > OYK_SEG_MAX)) {
		snprintf(err, errsz, "segments: %d is outside [3, 6]",
			 n_segments);
		return -1;
	}
	memset(g, 0, sizeof *g);
	if (oyk_id_new(g->id, id_rng, err, errsz))
		return -1;
	g->n_segments = n_segments
				? n_segments
				: OYK_SEG_MIN + (int)oyk_rng_below(
						  r, OYK_SEG_MAX - OYK_SEG_MIN + 1);
	for (int k = 0; k < g->n_segments; k++)
		random_segment(&g->seg[k], r);
	g->seg[0].axis = -1;
	oyk_brain_init(g, r);
	return 0;
}

static double clamp_size(double v)
{
	return v < OYK_SIZE_MIN ? OYK_SIZE_MIN : v > OYK_SIZE_MAX ? OYK_SIZE_MAX : v;
}

static void jitter_weight(double *w, struct oyk_rng *r)
{
	*w += OYK_BRAIN_WEIGHT_SIGMA * oyk_rng_normal(r);
	if (oyk_rng_uniform(r) < OYK_BRAIN_RESET_PROB)
		*w = oyk_rng_uniform(r) < 0.5
			     ? 0.0
			     : OYK_BRAIN_RESET_SIGMA * oyk_rng_normal(r);
}

int oyk_genome_mutate(struct oyk_genome *child,
		      const struct oyk_genome *parent, struct oyk_rng *r,
		      struct oyk_rng *id_rng, char *err, size_t errsz)
{
	if (parent->generation >= OYK_GENERATION_MAX) {
		snprintf(err, errsz, "generation: %lld has no successor",
			 parent->generation);
		return -1;
	}
	struct oyk_genome g = *parent;
	if (oyk_id_new(g.id, id_rng, err, errsz))
		return -1;
	memcpy(g.parent_id, parent->id, sizeof g.parent_id);
	g.generation = parent->generation + 1;
	g.has_fitness = 0;
	g.fitness = 0.0;

	/* body: size jitter per segment, all three axes at once */
	for (int k = 0; k < g.n_segments; k++)
		if (oyk_rng_uniform(r) < OYK_SIZE_MUT_PROB)
			for (int a = 0; a < 3; a++)
				g.seg[k].size[a] = clamp_size(
					g.seg[k].size[a] *
					(1.0 + OYK_SIZE_MUT_SIGMA *
						       oyk_rng_normal(r)));
	if (oyk_rng_uniform(r) < OYK_ADD_SEG_PROB &&
	    g.n_segments < OYK_SEG_MAX) {
		random_segment(&g.seg[g.n_segments++], r);
	}
	if (oyk_rng_uniform(r) < OYK_REMOVE_SEG_PROB &&
	    g.n_segments > OYK_SEG_MIN) {
		g.n_segments--;
		/* unused slots stay zero, so equal genomes are equal structs */
		memset(&g.seg[g.n_segments], 0, sizeof g.seg[0]);
	}
	for (int k = 1; k < g.n_segments; k++)
		if (oyk_rng_uniform(r) < OYK_JOINT_AXIS_MUT_PROB)
			g.seg[k].axis = (int)oyk_rng_below(r, 3);

	/* brain: a new joint count needs a new brain; otherwise jitter it.
	 * (An add and a remove in one call cancel: the tail comes and goes.) */
	if (g.n_segments != parent->n_segments) {
		oyk_brain_init(&g, r);
	} else {
		int in = oyk_genome_inputs(&g), nj = oyk_genome_joints(&g);
		for (int h = 0; h < OYK_HIDDEN; h++)
			for (int i = 0; i < in; i++)
				jitter_weight(&g.w0[h][i], r);
		for (int o = 0; o < nj; o++)
			for (int h = 0; h < OYK_HIDDEN; h++)
				jitter_weight(&g.w1[o][h], r);
		for (int h = 0; h < OYK_HIDDEN; h++)
			g.b0[h] += OYK_BRAIN_WEIGHT_SIGMA * oyk_rng_normal(r);
		for (int o = 0; o < nj; o++)
			g.b1[o] += OYK_BRAIN_WEIGHT_SIGMA * oyk_rng_normal(r);
	}
	*child = g;
	return 0;
}
