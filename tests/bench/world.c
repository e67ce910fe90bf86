/* world — the costs inside one World of ten residents: a physics step,
 * a rebuild on despawn (draw, MJCF, compile, data, state carried over),
 * and encoding a frame. Prints medians and 95th percentiles.
 *
 * usage: world [--no-mallopt]  (oyk-biosphere sets the malloc options
 * below; without them the figures are those of a plain program) */
#include <malloc.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <mujoco/mujoco.h>

#include "oyk.h"

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return t.tv_sec + t.tv_nsec * 1e-9;
}

/* The frame printer before issue 17 (shortest round-trip sizes and
 * fitness origins, %.9g poses, times to 1e-6 s, everything printed anew
 * each frame), kept here to measure the new one side by side. */
static void old_vec(struct oyk_buf *b, const double *v, int n)
{
	oyk_buf_puts(b, "[");
	for (int i = 0; i < n; i++) {
		double x = v[i];
		if (fabs(x) < 0.5e-12)
			x = 0.0;
		oyk_buf_printf(b, i ? ",%.9g" : "%.9g", x);
	}
	oyk_buf_puts(b, "]");
}

static void old_bodies(struct oyk_buf *b, const struct oyk_genome *g,
		       const mjData *d, int body0, const char *prefix)
{
	oyk_buf_puts(b, "[");
	for (int k = 0; k < g->n_segments; k++) {
		oyk_buf_printf(b, "%s{\"id\":\"%sseg_%d\",\"pos\":",
			       k ? "," : "", prefix, k);
		old_vec(b, d->xpos + 3 * (body0 + k), 3);
		oyk_buf_puts(b, ",\"quat\":");
		old_vec(b, d->xquat + 4 * (body0 + k), 4);
		oyk_buf_puts(b, ",\"size\":[");
		for (int a = 0; a < 3; a++) {
			if (a)
				oyk_buf_puts(b, ",");
			oyk_buf_real(b, 2 * g->seg[k].size[a]);
		}
		oyk_buf_puts(b, "]}");
	}
	oyk_buf_puts(b, "]");
}

static void old_frame(const struct oyk_biosphere *b, struct oyk_buf *out,
		      double now)
{
	oyk_buf_puts(out, "{\"t\":");
	oyk_buf_real(out, oyk_biosphere_time(b));
	oyk_buf_puts(out, ",\"uptime\":");
	oyk_buf_real(out, round(now * 1e6) / 1e6);
	oyk_buf_puts(out, ",\"residents\":[");
	const mjData *d = oyk_biosphere_data(b);
	for (int i = 0; i < oyk_biosphere_count(b); i++) {
		const struct oyk_resident *r = oyk_biosphere_resident(b, i);
		oyk_buf_printf(out, "%s{\"creature_id\":\"%s\",\"lineage\":",
			       i ? "," : "", r->cid[0] ? r->cid : r->who.g.id);
		oyk_json_print_string(out, r->who.lineage,
				      strlen(r->who.lineage));
		oyk_buf_puts(out, ",\"fitness_origin\":");
		oyk_buf_real(out, r->who.fitness_origin);
		oyk_buf_puts(out, ",\"age_seconds\":");
		oyk_buf_real(out, round((now - r->born) * 1e6) / 1e6);
		oyk_buf_puts(out, ",\"bodies\":");
		char pfx[16];
		snprintf(pfx, sizeof pfx, "c%d_", i);
		old_bodies(out, &r->who.g, d, r->body, pfx);
		oyk_buf_puts(out, "}");
	}
	oyk_buf_puts(out, "]}");
}

static int cmp(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

static void report(const char *what, double *v, int n, const char *unit,
		   double scale)
{
	qsort(v, n, sizeof *v, cmp);
	printf("  %-28s median %8.3f %s   p95 %8.3f %s   (n=%d)\n", what,
	       v[n / 2] * scale, unit, v[n * 95 / 100] * scale, unit, n);
}

int main(int argc, char **argv)
{
	int tuned = !(argc > 1 && !strcmp(argv[1], "--no-mallopt"));
	if (tuned) {
		mallopt(M_MMAP_THRESHOLD, 256 << 20);
		mallopt(M_TRIM_THRESHOLD, 512 << 20);
	}
	struct oyk_rng r;
	oyk_rng_seed(&r, 1);
	struct oyk_biosphere_opts o = { .residents = 10, .rng = &r, .id_rng = &r };
	char err[400];
	struct oyk_biosphere *b = oyk_biosphere_new(&o, err, sizeof err);
	if (!b || oyk_biosphere_fill(b, 0, err, sizeof err)) {
		fprintf(stderr, "world: %s\n", err);
		return 1;
	}
	enum { STEPS = 5000, REBUILDS = 200, FRAMES = 2000 };
	static double v[STEPS];
	double clock = 0;
	for (int k = 0; k < STEPS; k++) {
		double t0 = now_s();
		clock += 0.002;
		if (oyk_biosphere_step(b, clock, err, sizeof err)) {
			fprintf(stderr, "world: %s\n", err);
			return 1;
		}
		v[k] = now_s() - t0;
	}
	printf("world of 10 residents%s:\n", tuned ? "" : " (malloc untuned)");
	report("physics step (10 brains)", v, STEPS, "us", 1e6);
	for (int k = 0; k < REBUILDS; k++) {
		double t0 = now_s();
		if (oyk_biosphere_despawn(b, k % 10, OYK_DESPAWN_AGED_OUT, clock,
					  err, sizeof err)) {
			fprintf(stderr, "world: %s\n", err);
			return 1;
		}
		v[k] = now_s() - t0;
		clock += 0.002;
		oyk_biosphere_step(b, clock, err, sizeof err);
	}
	report("despawn + rebuild", v, REBUILDS, "ms", 1e3);
	struct oyk_buf f = OYK_BUF_INIT;
	/* rounds of the old and the new printer, interleaved */
	static double vo[FRAMES];
	size_t bytes = 0, obytes = 0;
	for (int k = 0; k < FRAMES; k++) {
		double t0 = now_s();
		oyk_buf_reset(&f);
		old_frame(b, &f, clock);
		vo[k] = now_s() - t0;
		obytes = f.len;
		t0 = now_s();
		oyk_buf_reset(&f);
		oyk_biosphere_frame(b, &f, clock);
		v[k] = now_s() - t0;
		bytes = f.len;
	}
	report("frame encoding, before (#17)", vo, FRAMES, "us", 1e6);
	report("frame encoding", v, FRAMES, "us", 1e6);
	printf("  frame size                   %zu bytes (before #17: %zu)\n",
	       bytes, obytes);
	oyk_buf_free(&f);
	oyk_biosphere_free(b);
	return 0;
}
