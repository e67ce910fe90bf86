/* bare_loop — the floor that oyk-eval's throughput is measured against.
 *
 * usage: bare_loop [-r MIN] [-R MAX] [-l] [-s STEPS_OUT] GENOMES
 *                  [-- CMD ARGS...]
 *
 * Before any timing, each genome of GENOMES is compiled exactly as
 * oyk_eval_run compiles it (oyk_mjcf_creature + oyk_sim_compile), its mjData
 * is made, and oyk_eval_run itself is run once with an observer at every
 * physics step, recording the control vector of every step and the number
 * of steps the real evaluation takes (early termination included).
 *
 * The timed "bare" pass then only does, for each genome: mj_resetData,
 * mj_forward, and per recorded step a copy of the recorded ctrl into
 * d->ctrl and mj_step. Its final state must give the recorded fitness bit
 * for bit (same model, same controls), or the run fails.
 *
 * With "-- CMD ...", each round also runs CMD as a whole process (stdin
 * GENOMES, stdout /dev/null), e.g. "oyk-eval -j 1". With -l two more
 * in-process passes split the gap: "brain" (the bare pass with
 * oyk_brain_act in the loop instead of the copy) and "lib" (oyk_eval_run
 * per genome: MJCF text, compile, mjData, brain, checks). The passes of a
 * round run in rotating order, and each notes the CPU other processes used
 * meanwhile (/proc/stat): a pass is clean below 5% of a CPU. The best
 * clean time of each side is reported (the best of all when none was
 * clean, with clean=0). Rounds go on from MIN (default 3) until the best
 * clean bare and cmd times have each been seen twice (within 2%), or MAX
 * rounds (default MIN) were run. -s writes "STEPS FITNESS" per genome,
 * for comparing with what oyk-eval reports.
 *
 * The last line is machine-readable: "RESULT key=value ...". Timing never
 * fails the run; a mismatch in steps or fitness does (exit 1). */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "oyk.h"
#include "spawn.h"

#define MAX_ROUNDS 20
#define OTHER_MAX 0.05 /* of one CPU: what a quiet machine shows */

struct item {
	struct oyk_genome g;
	mjModel *m;
	mjData *d;
	int nu;
	long steps;     /* steps the real evaluation took */
	long recorded;  /* steps the observer saw (must equal steps) */
	double fitness; /* oyk_eval_run's result */
	int fell;
	double *ctrl;   /* steps × nu, the ctrl applied at each step */
	double x0;
};

static int record(void *ctx, const struct oyk_eval_sample *s)
{
	struct item *it = ctx;
	if (s->step < 1)
		return 0; /* the state after reset: no ctrl applied yet */
	/* with sample_hz at the physics rate, oyk_eval_run samples each
	 * step once: in its loop up to the one before the last, then the
	 * final sample; a repeat is harmless, a gap is an error */
	if (s->step != it->recorded + 1)
		return s->step == it->recorded ? 0 : -1;
	memcpy(it->ctrl + (size_t)(s->step - 1) * it->nu, s->d->ctrl,
	       sizeof(double) * it->nu);
	it->recorded = s->step;
	return 0;
}

static void die(const char *fmt, const char *a, const char *b)
{
	fprintf(stderr, "bare_loop: ");
	fprintf(stderr, fmt, a, b);
	fputc('\n', stderr);
	exit(1);
}

/* The pinned rule read off the final state: the loop stops right after the
 * step that takes root z below the threshold, so the final z tells. */
static double fitness_of(const mjData *d, double x0)
{
	double gain = d->qpos[0] - x0;
	if (d->qpos[2] < OYK_EARLY_TERM_Z)
		gain *= OYK_EARLY_TERM_PENALTY;
	return gain > 0 ? gain : 0.0;
}

/* The timed loop: nothing here but MuJoCo and the recorded controls. */
static long bare_pass(struct item *items, long n)
{
	long total = 0;
	for (long i = 0; i < n; i++) {
		struct item *it = &items[i];
		const mjModel *m = it->m;
		mjData *d = it->d;
		size_t bytes = sizeof(double) * it->nu;
		const double *u = it->ctrl;
		mj_resetData(m, d);
		mj_forward(m, d);
		it->x0 = d->qpos[0];
		for (long s = 0; s < it->steps; s++, u += it->nu) {
			memcpy(d->ctrl, u, bytes);
			mj_step(m, d);
		}
		total += it->steps;
	}
	return total;
}

/* bare plus the controller, closed loop, same step counts */
static long brain_pass(struct item *items, long n)
{
	long total = 0;
	for (long i = 0; i < n; i++) {
		struct item *it = &items[i];
		const mjModel *m = it->m;
		mjData *d = it->d;
		mj_resetData(m, d);
		mj_forward(m, d);
		it->x0 = d->qpos[0];
		for (long s = 0; s < it->steps; s++) {
			oyk_brain_act(&it->g, d->sensordata, d->ctrl);
			mj_step(m, d);
		}
		total += it->steps;
	}
	return total;
}

static long lib_pass(struct oyk_evaluator *ev, struct item *items, long n,
		     int *bad)
{
	long total = 0;
	char err[400];
	for (long i = 0; i < n; i++) {
		struct oyk_eval_result res;
		if (oyk_eval_run(ev, &items[i].g, NULL, &res, err, sizeof err))
			die("oyk_eval_run: %s%s", err, "");
		if (res.steps != items[i].steps ||
		    res.fitness != items[i].fitness)
			*bad = 1;
		total += res.steps;
	}
	return total;
}

/* The best of r times: the smallest clean one (*clean = 1), or, when no
 * round was clean, the smallest of all (*clean = 0). */
static void pick_best(const double *t, const double *other, long r,
		      double *best, int *clean)
{
	*best = INFINITY;
	*clean = 0;
	for (int pass = 0; pass < 2 && !isfinite(*best); pass++)
		for (long q = 0; q < r; q++)
			if ((pass || other[q] < OTHER_MAX) && t[q] < *best) {
				*best = t[q];
				*clean = !pass;
			}
}

static int check_final(struct item *items, long n, const char *pass)
{
	int bad = 0;
	for (long i = 0; i < n; i++) {
		double f = fitness_of(items[i].d, items[i].x0);
		if (f != items[i].fitness) {
			char a[32], b[32];
			fprintf(stderr, "bare_loop: %s pass: genome %ld (%s): "
				"fitness %s, oyk_eval_run gave %s\n", pass,
				i + 1, items[i].g.id, oyk_fmt_real(a, f),
				oyk_fmt_real(b, items[i].fitness));
			bad = 1;
		}
	}
	return bad;
}

int main(int argc, char **argv)
{
	long min_rounds = 3, max_rounds = 0;
	int split = 0, c;
	const char *steps_out = NULL;
	char err[512];

	while ((c = getopt(argc, argv, "+r:R:ls:h")) != -1) {
		switch (c) {
		case 'r':
			if (oyk_parse_long(optarg, 1, MAX_ROUNDS, &min_rounds,
					   "-r", err, sizeof err))
				die("%s%s", err, "");
			break;
		case 'R':
			if (oyk_parse_long(optarg, 1, MAX_ROUNDS, &max_rounds,
					   "-R", err, sizeof err))
				die("%s%s", err, "");
			break;
		case 'l':
			split = 1;
			break;
		case 's':
			steps_out = optarg;
			break;
		default:
			fprintf(stderr, "usage: bare_loop [-r MIN] [-R MAX] [-l] "
				"[-s STEPS_OUT] GENOMES [-- CMD ARGS...]\n");
			return c == 'h' ? 0 : 2;
		}
	}
	if (max_rounds < min_rounds)
		max_rounds = min_rounds;
	if (optind >= argc)
		die("no genomes file given%s%s", "", "");
	const char *path = argv[optind++];
	char **cmd = NULL;
	if (optind < argc) {
		if (strcmp(argv[optind], "--") || optind + 1 >= argc)
			die("unexpected argument '%s'%s", argv[optind], "");
		cmd = argv + optind + 1;
	}

	/* ---- setup, untimed ---- */
	FILE *f = fopen(path, "r");
	if (!f)
		die("cannot open '%s'%s", path, "");
	struct oyk_lines lines;
	oyk_lines_init(&lines, f, path);
	struct item *items = NULL;
	long n = 0, cap = 0;
	struct oyk_genome g;
	int rc;
	while ((rc = oyk_genome_next(&lines, &g, NULL, err, sizeof err))) {
		if (rc != 1)
			die("%s%s", rc < 0 ? "read error" : err, "");
		if (n == cap) {
			cap = cap ? 2 * cap : 64;
			items = realloc(items, sizeof *items * cap);
			if (!items)
				die("out of memory%s%s", "", "");
		}
		memset(&items[n], 0, sizeof items[n]);
		items[n++].g = g;
	}
	oyk_lines_free(&lines);
	fclose(f);
	if (n == 0)
		die("'%s' holds no genomes%s", path, "");

	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_buf xml = OYK_BUF_INIT;
	long total = 0, fell = 0, max = 0;
	double t_xml = 0, t_compile = 0, t_data = 0, t_record = 0;
	size_t data_bytes = 0, model_bytes = 0;
	for (long i = 0; i < n; i++) {
		struct item *it = &items[i];
		double t0 = bench_now();
		oyk_buf_reset(&xml);
		oyk_mjcf_creature(&xml, &it->g, 0);
		double t1 = bench_now();
		it->m = oyk_sim_compile(xml.data, xml.len, err, sizeof err);
		double t2 = bench_now();
		if (!it->m)
			die("genome %s: %s", it->g.id, err);
		it->d = mj_makeData(it->m);
		double t3 = bench_now();
		if (!it->d)
			die("genome %s: cannot make mjData%s", it->g.id, "");
		t_xml += t1 - t0;
		t_compile += t2 - t1;
		t_data += t3 - t2;
		model_bytes += (size_t)it->m->nbuffer;
		data_bytes += (size_t)it->d->nbuffer +
			      (size_t)it->d->nstack * sizeof(mjtNum);
		it->nu = it->m->nu;
		long per_sec = lround(1.0 / it->m->opt.timestep);
		max = lround(OYK_EVAL_DURATION / it->m->opt.timestep);
		it->ctrl = malloc(sizeof(double) * (size_t)max *
				  (it->nu ? it->nu : 1));
		if (!it->ctrl)
			die("out of memory%s%s", "", "");
		struct oyk_eval_opts o = { 0, (int)per_sec, record, it, 0, 0 };
		struct oyk_eval_result res;
		double t4 = bench_now();
		if (oyk_eval_run(ev, &it->g, &o, &res, err, sizeof err))
			die("genome %s: recording: %s", it->g.id, err);
		t_record += bench_now() - t4;
		if (it->recorded != res.steps)
			die("genome %s: the observer missed steps%s",
			    it->g.id, "");
		it->steps = res.steps;
		it->fitness = res.fitness;
		it->fell = res.fell;
		total += it->steps;
		fell += it->fell;
	}
	oyk_buf_free(&xml);

	if (steps_out) {
		FILE *so = fopen(steps_out, "w");
		if (!so)
			die("cannot write '%s'%s", steps_out, "");
		for (long i = 0; i < n; i++) {
			char t[32];
			fprintf(so, "%ld %s\n", items[i].steps,
				oyk_fmt_real(t, items[i].fitness));
		}
		if (fclose(so))
			die("cannot write '%s'%s", steps_out, "");
	}

	printf("bare_loop: %ld genomes, %ld steps to replay (%ld fell early)\n",
	       n, total, fell);
	printf("bare_loop: setup per genome: mjcf text %.3f ms, compile "
	       "%.3f ms, mj_makeData %.3f ms; model %.0f KB, mjData %.0f KB\n",
	       1e3 * t_xml / n, 1e3 * t_compile / n, 1e3 * t_data / n,
	       model_bytes / 1024.0 / n, data_bytes / 1024.0 / n);
	printf("bare_loop: recording pass (oyk_eval_run, observer at every "
	       "step) %.3f s\n", t_record);
	fflush(stdout);

	/* ---- timed rounds ---- */
	enum { BARE, CMD, BRAIN, LIB, NSIDES };
	static const char *const names[NSIDES] = { "bare", "cmd", "brain",
						   "lib" };
	int on[NSIDES] = { 1, cmd != NULL, split, split };
	/* other[k][r]: CPU that processes other than the measured one used
	 * during it, as a fraction of one CPU; a round is clean below
	 * OTHER_MAX */
	double times[NSIDES][MAX_ROUNDS], other[NSIDES][MAX_ROUNDS];
	double best[NSIDES];
	int best_clean[NSIDES];
	int bad = 0;
	long r = 0;
	while (r < max_rounds) {
		/* rotate the order, so no side always runs first or after
		 * the same neighbour */
		for (int i = 0; i < NSIDES; i++) {
			int k = (int)((i + r) % NSIDES);
			if (!on[k])
				continue;
			double busy0 = bench_machine_busy();
			double cpu0 = bench_self_cpu();
			double t0 = bench_now(), t, own;
			long steps = total;
			struct rusage ru;
			switch (k) {
			case BARE:
				steps = bare_pass(items, n);
				t = bench_now() - t0;
				own = bench_self_cpu() - cpu0;
				bad |= check_final(items, n, "bare");
				break;
			case CMD:
				if (bench_spawn(cmd, path, NULL, &t, &ru, err,
						sizeof err))
					die("%s%s", err, "");
				own = bench_tv(&ru.ru_utime) +
				      bench_tv(&ru.ru_stime) +
				      (bench_self_cpu() - cpu0);
				break;
			case BRAIN:
				steps = brain_pass(items, n);
				t = bench_now() - t0;
				own = bench_self_cpu() - cpu0;
				bad |= check_final(items, n, "brain");
				break;
			default:
				steps = lib_pass(ev, items, n, &bad);
				t = bench_now() - t0;
				own = bench_self_cpu() - cpu0;
				break;
			}
			double busy = bench_machine_busy() - busy0;
			if (steps != total)
				bad = 1;
			times[k][r] = t;
			other[k][r] = busy0 < 0 ? 0 : (busy - own) / t;
		}
		r++;
		printf("round %ld:", r);
		for (int k = 0, first = 1; k < NSIDES; k++, first = 0) {
			if (!on[k])
				continue;
			printf("%s %s %.3f s", first ? "" : ",", names[k],
			       times[k][r - 1]);
			if (other[k][r - 1] >= OTHER_MAX)
				printf(" (other load %.0f%%)",
				       100 * other[k][r - 1]);
		}
		printf("\n");
		fflush(stdout);
		for (int k = 0; k < NSIDES; k++)
			if (on[k])
				pick_best(times[k], other[k], r, &best[k],
					  &best_clean[k]);
		if (r < min_rounds)
			continue;
		/* enough once the best clean time of bare and cmd was each
		 * seen twice (within 2%): a lone fast round may be luck, a
		 * lone slow best means the machine was busy throughout */
		int settled = 1;
		for (int k = BARE; k <= CMD; k++) {
			int near = 0;
			for (long q = 0; on[k] && q < r; q++)
				near += other[k][q] < OTHER_MAX &&
					times[k][q] <= best[k] * 1.02;
			if (on[k] && near < 2)
				settled = 0;
		}
		if (settled)
			break;
	}
	int all_clean = 1;
	for (int k = 0; k < NSIDES; k++)
		if (on[k] && !best_clean[k])
			all_clean = 0;
	double best_bare = best[BARE], best_cmd = best[CMD];
	double best_brain = best[BRAIN], best_lib = best[LIB];

	printf("RESULT genomes=%ld steps=%ld fell=%ld rounds=%ld bare_s=%.6f "
	       "bare_sps=%.1f", n, total, fell, r, best_bare,
	       total / best_bare);
	if (split)
		printf(" brain_s=%.6f lib_s=%.6f", best_brain, best_lib);
	if (cmd)
		printf(" cmd_s=%.6f cmd_sps=%.1f", best_cmd, total / best_cmd);
	printf(" setup_xml_ms=%.4f setup_compile_ms=%.4f setup_data_ms=%.4f "
	       "data_kb=%.1f clean=%d ok=%d\n", 1e3 * t_xml / n,
	       1e3 * t_compile / n, 1e3 * t_data / n,
	       data_bytes / 1024.0 / n, all_clean, !bad);

	for (long i = 0; i < n; i++) {
		mj_deleteData(items[i].d);
		mj_deleteModel(items[i].m);
		free(items[i].ctrl);
	}
	free(items);
	oyk_evaluator_free(ev);
	if (bad)
		fprintf(stderr, "bare_loop: step counts or fitnesses did not "
			"match oyk_eval_run\n");
	return bad ? 1 : 0;
}
