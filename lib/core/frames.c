/* frames — an evaluation's samples as the streams' frames (oyk(7)): each
 * segment's pose at fixed precision, its size exact and printed once per
 * creature. The Lab's frames (oyk-eval --frames), the World's bodies and
 * the poser of stored trajectories all print through here. */
#include <stdio.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "core/coreint.h"

/* Poses at the frames' fixed precision (oyk(7)). */
static void vec(struct oyk_buf *b, const double *v, int n, int decimals)
{
	oyk_buf_append(b, "[", 1);
	for (int i = 0; i < n; i++) {
		if (i)
			oyk_buf_append(b, ",", 1);
		oyk_buf_fixed(b, v[i], decimals);
	}
	oyk_buf_append(b, "]", 1);
}

void oyk_frame_sizes(struct oyk_frame_sizes *z, const struct oyk_genome *g)
{
	z->n = g->n_segments;
	for (int k = 0; k < g->n_segments; k++) {
		char r[3][32];
		for (int a = 0; a < 3; a++)
			oyk_fmt_real(r[a], 2 * g->seg[k].size[a]);
		snprintf(z->text[k], sizeof z->text[k], "[%s,%s,%s]", r[0], r[1],
			 r[2]);
	}
}

void oyk_frame_bodies(struct oyk_buf *b, const struct oyk_genome *g,
		      const struct oyk_frame_sizes *z,
		      const struct mjData_ *d, int body0, const char *prefix)
{
	struct oyk_frame_sizes own;
	if (!z || z->n != g->n_segments) {
		oyk_frame_sizes(&own, g);
		z = &own;
	}
	size_t plen = strlen(prefix);
	oyk_buf_append(b, "[", 1);
	for (int k = 0; k < g->n_segments; k++) {
		char seg[2] = { (char)('0' + k), '\0' };
		oyk_buf_puts(b, k ? ",{\"id\":\"" : "{\"id\":\"");
		oyk_buf_append(b, prefix, plen);
		oyk_buf_puts(b, "seg_");
		oyk_buf_append(b, seg, 1);
		oyk_buf_puts(b, "\",\"pos\":");
		vec(b, d->xpos + 3 * (body0 + k), 3, OYK_FRAME_POS_DECIMALS);
		oyk_buf_puts(b, ",\"quat\":");
		vec(b, d->xquat + 4 * (body0 + k), 4, OYK_FRAME_QUAT_DECIMALS);
		oyk_buf_puts(b, ",\"size\":");
		oyk_buf_puts(b, z->text[k]);
		oyk_buf_append(b, "}", 1);
	}
	oyk_buf_append(b, "]", 1);
}

void oyk_frame_print(struct oyk_buf *b, const struct oyk_genome *g,
		     const struct oyk_frame_sizes *z,
		     const struct oyk_eval_sample *s)
{
	oyk_buf_puts(b, "{\"t\":");
	oyk_buf_fixed(b, s->t, OYK_FRAME_TIME_DECIMALS);
	oyk_buf_printf(b, ",\"generation\":%lld,\"creature_id\":",
		       g->generation);
	oyk_json_print_string(b, g->id, strlen(g->id));
	oyk_buf_puts(b, ",\"fitness_so_far\":");
	/* exact: the last one is the recorded fitness */
	oyk_buf_real(b, s->fitness_so_far);
	oyk_buf_puts(b, ",\"bodies\":");
	/* body 0 is the world; the chain follows in MJCF order */
	oyk_frame_bodies(b, g, z, s->d, 1, "");
	oyk_buf_puts(b, "}");
}
