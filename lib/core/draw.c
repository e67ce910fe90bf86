/* draw — who a resident of the World is, and by which rule it came: the
 * rules' names, the pick of the next rule by the World's odds, and the
 * fresh random genome that every rule falls back to. The record's draws
 * (the best of a lineage, a top-quartile genome) are record.h's source,
 * which oyk-biosphere hands the World as its draw callback. */
#include <stdio.h>
#include <string.h>

#include "core/core.h"

static const char *const kind_names[] = { "lineage", "top_quartile",
					  "fresh", "roster", "agent" };

const char *oyk_draw_kind_name(enum oyk_draw_kind k)
{
	return kind_names[k];
}

enum oyk_draw_kind oyk_draw_pick(struct oyk_rng *r)
{
	double u = oyk_rng_uniform(r);
	return u < OYK_DRAW_LINEAGE_P ? OYK_DRAW_LINEAGE
		: u < OYK_DRAW_LINEAGE_P + OYK_DRAW_TOP_P
			? OYK_DRAW_TOP_QUARTILE
			: OYK_DRAW_FRESH;
}

int oyk_draw_fresh(struct oyk_draw *out, struct oyk_rng *r,
		   struct oyk_rng *id_rng, char *err, size_t errsz)
{
	memset(out, 0, sizeof *out);
	if (oyk_genome_random(&out->g, r, 0, id_rng, err, errsz))
		return -1;
	snprintf(out->lineage, sizeof out->lineage, "fresh-%.8s", out->g.id);
	out->fitness_origin = 0.0;
	out->kind = OYK_DRAW_FRESH;
	return 0;
}
