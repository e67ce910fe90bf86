/* trajectory — what recording costs an evaluation: the same genomes
 * evaluated plain, recorded at 60 Hz and at 500 Hz, interleaved round by
 * round so the machine's drift hits all three alike; then the parts of a
 * recording (sampling, encoding) and the bytes per evaluation.
 *
 * usage: trajectory [GENOMES [ROUNDS]]   (default 30 genomes, 5 rounds;
 * founders of seed 1 with 15 s evaluations, as oyk-evolve makes them) */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "oyk.h"

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return t.tv_sec + t.tv_nsec * 1e-9;
}

int main(int argc, char **argv)
{
	int n = argc > 1 ? atoi(argv[1]) : 30;
	int rounds = argc > 2 ? atoi(argv[2]) : 5;
	if (n < 1 || rounds < 1) {
		fprintf(stderr, "usage: trajectory [GENOMES [ROUNDS]]\n");
		return 2;
	}
	struct oyk_genome *g = calloc((size_t)n, sizeof *g);
	struct oyk_rng r;
	char err[400];
	oyk_rng_seed(&r, 1);
	for (int i = 0; i < n; i++)
		if (oyk_genome_random(&g[i], &r, 0, NULL, err, sizeof err))
			return fprintf(stderr, "trajectory: %s\n", err), 1;
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_traj t = { 0 };
	struct oyk_traj_record rec = { 0 };
	struct oyk_eval_result res;
	double plain = 0, at60 = 0, at500 = 0, enc60 = 0;
	double bytes60 = 0, bytes500 = 0, raw60 = 0, samples60 = 0;
	for (int k = 0; k < rounds; k++) {
		for (int i = 0; i < n; i++) {
			double t0 = now_s();
			if (oyk_eval_run(ev, &g[i], NULL, &res, err, sizeof err))
				return fprintf(stderr, "trajectory: %s\n", err), 1;
			double t1 = now_s();
			if (oyk_traj_eval(ev, &g[i], 0, 0, 60, &t, &rec, &res, err,
					  sizeof err))
				return fprintf(stderr, "trajectory: %s\n", err), 1;
			double t2 = now_s();
			oyk_traj_encode(&t, &rec, err, sizeof err);
			double t3 = now_s();
			bytes60 += rec.blob.len;
			samples60 += t.n;
			raw60 += t.n * (4 + 8 + 4.0 * (2 * t.n_joints + 3) +
					4 * OYK_TRAJ_POSE);
			if (oyk_traj_eval(ev, &g[i], 0, 0, 500, &t, &rec, &res, err,
					  sizeof err))
				return fprintf(stderr, "trajectory: %s\n", err), 1;
			double t4 = now_s();
			bytes500 += rec.blob.len;
			plain += t1 - t0;
			at60 += t2 - t1;
			enc60 += t3 - t2;
			at500 += t4 - t3;
		}
	}
	double evals = (double)n * rounds;
	printf("trajectory recording, %d genomes x %d rounds, 15 s each\n", n,
	       rounds);
	printf("  plain evaluation            %8.2f ms per evaluation\n",
	       plain / evals * 1e3);
	printf("  recorded at  60 Hz          %8.2f ms  (%+.2f %%; of it "
	       "encoding %.2f ms)\n", at60 / evals * 1e3,
	       (at60 / plain - 1) * 100, enc60 / evals * 1e3);
	printf("  recorded at 500 Hz          %8.2f ms  (%+.2f %%)\n",
	       at500 / evals * 1e3, (at500 / plain - 1) * 100);
	printf("  stored at  60 Hz            %8.0f bytes per evaluation "
	       "(%.0f samples, %.0f bytes raw, %.0f %%)\n", bytes60 / evals,
	       samples60 / evals, raw60 / evals, 100 * bytes60 / raw60);
	printf("  stored at  60 Hz            %8.0f bytes per generation of "
	       "%d evaluations\n", bytes60 / evals * (OYK_POP_SIZE - OYK_TOP_K),
	       OYK_POP_SIZE - OYK_TOP_K);
	printf("  stored at 500 Hz            %8.0f bytes per evaluation\n",
	       bytes500 / evals);
	oyk_buf_free(&rec.blob);
	oyk_traj_free(&t);
	oyk_evaluator_free(ev);
	free(g);
	return 0;
}
