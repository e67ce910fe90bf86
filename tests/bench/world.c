/* world — the costs inside one World of ten residents: a physics step,
 * a rebuild on despawn (draw, MJCF, compile, data, state carried over),
 * and encoding a frame. Prints medians and 95th percentiles.
 *
 * usage: world [--no-mallopt]  (oyk-biosphere sets the malloc options
 * below; without them the figures are those of a plain program) */
#include <malloc.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "oyk.h"

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return t.tv_sec + t.tv_nsec * 1e-9;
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
	size_t bytes = 0;
	for (int k = 0; k < FRAMES; k++) {
		double t0 = now_s();
		oyk_buf_reset(&f);
		oyk_biosphere_frame(b, &f, clock);
		v[k] = now_s() - t0;
		bytes = f.len;
	}
	report("frame encoding", v, FRAMES, "us", 1e6);
	printf("  frame size                   %zu bytes\n", bytes);
	oyk_buf_free(&f);
	oyk_biosphere_free(b);
	return 0;
}
