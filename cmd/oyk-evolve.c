/* oyk-evolve — the genetic algorithm, recorded in SQLite, events on
 * stdout. */
#include <getopt.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "oyk.h"
#include "tool.h"

static const char *argv0 = "oyk-evolve";

static const char usage[] =
	"usage: oyk-evolve [--db PATH] [--seed S] [--generations N] [-j N]\n"
	"                  [--resume [RUN_ID]] [--duration S] [--density KG_M3]\n"
	"                  [--eval-cmd CMD [--eval-timeout S] [--eval-retries K]]\n"
	"                  [--record-trajectories [--trajectory-hz HZ]]\n"
	"                  [--progress | --quiet]\n"
	"\n"
	"Evolve a population of 20 creatures (5 elites, 15 children of\n"
	"tournaments of 3, 4 fresh genomes every 10 generations), keeping\n"
	"every genome, generation and population in the SQLite database, and\n"
	"write one JSON event per line to stdout (run_started,\n"
	"generation_complete, new_best, fresh_injection).\n"
	"\n"
	"  -d, --db PATH        the database (default: $OYK_DB, else\n"
	"                       data/oykos.db); created when missing\n"
	"  -s, --seed S         seed of the run (default: from the OS; stored)\n"
	"  -g, --generations N  the run's total number of generations\n"
	"                       (default: until stopped)\n"
	"  -j, --jobs N         evaluation threads (default: online CPUs)\n"
	"  -r, --resume [ID]    continue run ID (default: the latest) from its\n"
	"                       last committed generation\n"
	"  -e, --eval-cmd CMD   evaluate each generation through `sh -c CMD`:\n"
	"                       genomes on its stdin, genomes with fitness\n"
	"                       back on its stdout, matched by id\n"
	"      --eval-timeout S  seconds each try of CMD gets before it is\n"
	"                       killed (default: 600, or 40 x the duration\n"
	"                       when that is longer; 0: no limit)\n"
	"      --eval-retries K  send what is missing to a fresh CMD up to K\n"
	"                       times, then stop (default 2)\n"
	"      --duration S     seconds of sim time per evaluation (default\n"
	"                       15; stored with the run, and given to the\n"
	"                       eval-cmd as $OYK_EVAL_DURATION)\n"
	"      --density KG_M3  creature geom density, 10 to 10000 (default\n"
	"                       100; stored with the run, and given to the\n"
	"                       eval-cmd as $OYK_EVAL_DENSITY)\n"
	"  -T, --record-trajectories\n"
	"                       store each evaluation's trajectory (t,\n"
	"                       observation, action, fitness so far, root\n"
	"                       pose) with its generation\n"
	"      --trajectory-hz HZ  samples per sim second, 1 to 500\n"
	"                       (default 60)\n"
	"  -p, --progress       a progress line on stderr even when it is not\n"
	"                       a terminal\n"
	"  -q, --quiet          no progress line\n"
	"  -h, --help           show this help\n"
	"  -V, --version        show the version\n"
	"\n"
	"SIGINT or SIGTERM stops after the generation in flight is committed,\n"
	"and so does a closed stdout; a second signal abandons it. Exit\n"
	"status: 0 done or stopped, 1 failure (database, disk, eval-cmd,\n"
	"stdout), 2 usage error.\n";

static volatile sig_atomic_t stop_requests;

static void on_signal(int sig)
{
	(void)sig;
	if (stop_requests < 2)
		stop_requests++;
}

struct ui {
	int progress; /* 0 none, 1 terminal (one line redrawn), 2 lines */
	int shown;    /* a progress line is on screen */
	int write_failed;
};

static void clear_progress(struct ui *u)
{
	if (u->progress == 1 && u->shown) {
		fputs("\r\033[K", stderr);
		u->shown = 0;
	}
}

static int on_event(void *ctx, const char *json)
{
	struct ui *u = ctx;
	if (u->write_failed)
		return -1;
	if (fputs(json, stdout) == EOF || putchar('\n') == EOF ||
	    fflush(stdout) == EOF) {
		u->write_failed = 1;
		return -1;
	}
	return 0;
}

static void on_warn(void *ctx, const char *msg)
{
	struct ui *u = ctx;
	clear_progress(u);
	fprintf(stderr, "%s: %s\n", argv0, msg);
}

static void on_progress(void *ctx, const struct oyk_progress *p)
{
	struct ui *u = ctx;
	if (!u->progress)
		return;
	char gen[48], eta[48] = "";
	if (p->target > 0)
		snprintf(gen, sizeof gen, "%ld/%ld", p->generation + 1, p->target);
	else
		snprintf(gen, sizeof gen, "%ld", p->generation + 1);
	if (p->eta_seconds >= 0) {
		long s = (long)(p->eta_seconds + 0.5);
		snprintf(eta, sizeof eta, "  eta %ldh%02ldm%02lds", s / 3600,
			 s / 60 % 60, s % 60);
	}
	clear_progress(u);
	fprintf(stderr, "run %lld  generations %s  best %.3f m  mean %.3f m  "
		"%.1f evals/s%s%s", (long long)p->run_id, gen, p->best, p->mean,
		p->evals_per_sec, eta, u->progress == 1 ? "" : "\n");
	u->shown = 1;
	fflush(stderr);
}

/* What the options say, before they are checked together. */
struct args {
	long jobs, gens, run, hz, retries;
	double timeout;
	int record, progress;
	struct oyk_evolve_opts o;
};

/* The options into a: -1 to go on, else the exit status. */
static int parse_args(int argc, char **argv, struct args *a)
{
	static const struct option opts[] = {
		{ "db", required_argument, NULL, 'd' },
		{ "seed", required_argument, NULL, 's' },
		{ "generations", required_argument, NULL, 'g' },
		{ "jobs", required_argument, NULL, 'j' },
		{ "resume", optional_argument, NULL, 'r' },
		{ "eval-cmd", required_argument, NULL, 'e' },
		{ "duration", required_argument, NULL, 'D' },
		{ "eval-timeout", required_argument, NULL, 'X' },
		{ "eval-retries", required_argument, NULL, 'R' },
		{ "density", required_argument, NULL, 'P' },
		{ "record-trajectories", no_argument, NULL, 'T' },
		{ "trajectory-hz", required_argument, NULL, 'H' },
		{ "progress", no_argument, NULL, 'p' },
		{ "quiet", no_argument, NULL, 'q' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	long online = sysconf(_SC_NPROCESSORS_ONLN), jobs, gens = 0, run = 0;
	long hz = 0, retries = -1;
	double timeout = -1;
	int record = 0;
	struct oyk_evolve_opts o = { 0 };
	int progress = -1, c;
	char err[1024];

	jobs = online > 0 ? online : 1;
	o.db_path = getenv("OYK_DB");
	if (!o.db_path || !*o.db_path)
		o.db_path = "data/oykos.db";
	while ((c = getopt_long(argc, argv, "d:s:g:j:r::e:TpqhV", opts,
				NULL)) != -1) {
		switch (c) {
		case 'd':
			o.db_path = optarg;
			break;
		case 's':
			if (oyk_parse_seed(optarg, &o.seed, "--seed", err,
					   sizeof err))
				goto bad;
			o.seeded = 1;
			break;
		case 'g':
			if (oyk_parse_long(optarg, 1, 1000000000, &gens,
					   "--generations", err, sizeof err))
				goto bad;
			break;
		case 'j':
			if (oyk_parse_long(optarg, 1, 256, &jobs, "-j", err,
					   sizeof err))
				goto bad;
			break;
		case 'r':
			o.resume = 1;
			if (optarg && oyk_parse_long(optarg, 1, LONG_MAX, &run,
						     "--resume", err, sizeof err))
				goto bad;
			break;
		case 'e':
			o.eval_cmd = optarg;
			break;
		case 'D':
			if (oyk_parse_real(optarg, 0.002, 3600, &o.duration,
					   "--duration", err, sizeof err))
				goto bad;
			break;
		case 'X':
			if (oyk_parse_real(optarg, 0, 1e7, &timeout,
					   "--eval-timeout", err, sizeof err))
				goto bad;
			break;
		case 'R':
			if (oyk_parse_long(optarg, 0, 100, &retries,
					   "--eval-retries", err, sizeof err))
				goto bad;
			break;
		case 'P':
			if (oyk_parse_real(optarg, OYK_DENSITY_MIN,
					   OYK_DENSITY_MAX, &o.density,
					   "--density", err, sizeof err))
				goto bad;
			break;
		case 'T':
			record = 1;
			break;
		case 'H':
			if (oyk_parse_long(optarg, 1, OYK_TRAJ_MAX_HZ, &hz,
					   "--trajectory-hz", err, sizeof err))
				goto bad;
			break;
		case 'p':
			progress = 2;
			break;
		case 'q':
			progress = 0;
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
	}
	*a = (struct args){ jobs, gens, run, hz, retries, timeout, record,
			    progress, o };
	return -1;
bad:
	return tool_usage_error(argv0, err);
}

/* The options checked together and made the library's options, into o
 * and u: 0, or -1 with the usage error in err. */
static int finish_args(struct args *a, int argc, char **argv,
		       struct oyk_evolve_opts *op, struct ui *u, char *err,
		       size_t errsz)
{
	struct oyk_evolve_opts o = a->o;
	long run = a->run, hz = a->hz, retries = a->retries;
	double timeout = a->timeout;
	int record = a->record, progress = a->progress;
	/* "--resume 3" as well as "--resume=3" */
	if (o.resume && !run && optind < argc) {
		if (oyk_parse_long(argv[optind], 1, LONG_MAX, &run, "--resume",
				   err, errsz))
			return -1;
		optind++;
	}
	if (optind < argc) {
		snprintf(err, errsz, "unexpected argument '%s'",
			 argv[optind]);
		return -1;
	}
	if (o.resume && o.seeded) {
		snprintf(err, errsz, "--seed and --resume: a resumed run "
			 "keeps its own seed");
		return -1;
	}
	if (hz && !record) {
		snprintf(err, errsz, "--trajectory-hz without "
			 "--record-trajectories");
		return -1;
	}
	if (record && o.eval_cmd) {
		snprintf(err, errsz, "--record-trajectories and --eval-cmd: "
			 "trajectories are recorded by the built-in evaluation");
		return -1;
	}
	if ((timeout >= 0 || retries >= 0) && !o.eval_cmd) {
		snprintf(err, errsz, "%s without --eval-cmd",
			 timeout >= 0 ? "--eval-timeout" : "--eval-retries");
		return -1;
	}
	/* the library's 0 is its default, < 0 none */
	o.eval_timeout = timeout < 0 ? 0 : timeout == 0 ? -1 : timeout;
	o.eval_retries = retries < 0 ? 0 : retries == 0 ? -1 : (int)retries;
	o.record_hz = record ? (int)(hz ? hz : OYK_TRAJ_HZ) : 0;
	if (progress == 2)
		u->progress = isatty(2) ? 1 : 2;
	else if (progress == 0)
		u->progress = 0;
	o.generations = a->gens;
	o.jobs = (int)a->jobs;
	o.resume_run = run;
	o.event = on_event;
	o.warn = on_warn;
	o.progress = on_progress;
	o.ctx = u;
	o.stop = (volatile const int *)&stop_requests;
	*op = o;
	return 0;
}

int main(int argc, char **argv)
{
	struct args a;
	struct oyk_evolve_opts o;
	struct ui u = { isatty(2) ? 1 : 0, 0, 0 };
	char err[1024];
	int rc = parse_args(argc, argv, &a);
	if (rc >= 0)
		return rc;
	if (finish_args(&a, argc, argv, &o, &u, err, sizeof err))
		return tool_usage_error(argv0, err);

	struct sigaction sa = { 0 };
	sa.sa_handler = on_signal;
	sigemptyset(&sa.sa_mask);
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	signal(SIGPIPE, SIG_IGN); /* a closed pipe is an error we report */

	rc = oyk_evolve(&o, err, sizeof err);
	clear_progress(&u);
	if (u.progress == 1 && u.shown)
		fputc('\n', stderr);
	if (rc) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	if (u.write_failed) {
		tool_stdout_failed(argv0, 0);
		return OYK_EXIT_FAILURE;
	}
	return OYK_EXIT_OK;
}
