/* oyk-eval — evaluate genomes in MuJoCo: each written back with fitness,
 * or, with --frames, the frames of each evaluation. */
#include <getopt.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "oyk.h"
#include "tool.h"

static const char *argv0 = "oyk-eval";

static const char usage[] =
	"usage: oyk-eval [-j N] [--duration S] [--density KG_M3]\n"
	"                [--sustain[=S] | --frames [--realtime]] [FILE]\n"
	"       oyk-eval --verify [--db PATH] [--run ID | --genome ID]\n"
	"                [--sample N [--seed S]] [-j N]\n"
	"\n"
	"Read genomes (JSON Lines) from FILE or stdin, evaluate each in\n"
	"MuJoCo and write it back with \"fitness\" added, in input order.\n"
	"Fitness is the root's forward (+x) travel in metres over 15 s of\n"
	"sim time, halved (and the run ended) if the root drops below 0.10 m.\n"
	"\n"
	"  -j, --jobs N      evaluate N genomes at a time (default: online\n"
	"                    CPUs); the output does not depend on N\n"
	"  -d, --duration S  seconds of sim time per evaluation (default:\n"
	"                    $OYK_EVAL_DURATION, else 15)\n"
	"      --density KG_M3  creature geom density in [10, 10000] (default:\n"
	"                    $OYK_EVAL_DENSITY, else 100)\n"
	"      --sustain[=S]  go on with each simulation past the evaluation\n"
	"                    to S seconds (default 60) and add\n"
	"                    \"sustained_distance\", the root's travel from the\n"
	"                    evaluation's end to S; fitness is unchanged\n"
	"  -f, --frames      write the /stream frames of each evaluation at\n"
	"                    60 Hz of sim time, then an eval_complete line,\n"
	"                    instead of the genomes; one genome at a time\n"
	"  -r, --realtime    with --frames, pace frames to the wall clock\n"
	"      --verify      re-simulate the genomes stored in the database and\n"
	"                    write one verdict per genome: the same fitness to\n"
	"                    the bit and, when it has a trajectory, the same\n"
	"                    content hash (and a blob that holds what its hash\n"
	"                    says); exit 3 when any does not reproduce\n"
	"      --db PATH     with --verify: the database (default: $OYK_DB,\n"
	"                    else data/oykos.db)\n"
	"      --run ID      with --verify: only the genomes of run ID\n"
	"      --genome ID   with --verify: only this genome\n"
	"      --sample N    with --verify: N genomes drawn uniformly (by\n"
	"                    --seed, default 1), in record order\n"
	"  -h, --help        show this help\n"
	"  -V, --version     show the version\n"
	"\n"
	"Exit status: 0 success, 1 failure, 2 usage error, 3 some records\n"
	"were rejected (or, with --verify, did not reproduce), 4 MuJoCo could not compile or simulate a genome (the\n"
	"others were still written).\n";

/* ---- ordered parallel evaluation ---- */

struct out {
	const char *name;
	struct oyk_buf buf;
	int status;
	int write_failed;
};

/* What the pool carries back for each record: its JSON (for the members
 * we carry over) and its line number (for messages). */
struct record {
	json_t *json;
	long lineno;
};

static void emit(struct out *o, struct oyk_pool_item *it)
{
	struct record *r = it->tag;
	if (it->rc) {
		fprintf(stderr, "%s: %s:%ld: %s\n", argv0, o->name, r->lineno,
			it->err);
		o->status = OYK_EXIT_MUJOCO;
	} else if (!o->write_failed) {
		oyk_buf_reset(&o->buf);
		if (it->res.has_sustained) {
			/* beside the fitness, in place of an old one */
			json_t *v = json_real(it->res.sustained_distance);
			if (!r->json)
				r->json = json_object();
			json_object_set_new(r->json, "sustained_distance", v);
		}
		oyk_genome_print(&o->buf, &it->g, r->json);
		if (oyk_write_line(stdout, &o->buf))
			o->write_failed = 1;
	}
	json_decref(r->json);
	free(r);
}

static int eval_parallel(struct oyk_lines *lines, long jobs,
			 const struct oyk_eval_opts *opts, struct out *o)
{
	char err[512];
	struct oyk_pool *pool = oyk_pool_new((int)jobs, opts, err, sizeof err);
	if (!pool) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return -1;
	}
	static struct oyk_pool_item it; /* large: keep it off the stack */
	int rc, read_failed = 0;
	struct oyk_genome g;
	json_t *json;
	while ((rc = oyk_genome_next(lines, &g, &json, err, sizeof err))) {
		if (rc < 0) {
			read_failed = 1;
			break;
		}
		if (rc == 2) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			if (o->status < OYK_EXIT_REJECTED)
				o->status = OYK_EXIT_REJECTED;
			continue;
		}
		struct record *r = malloc(sizeof *r);
		if (!r) {
			json_decref(json);
			fprintf(stderr, "%s: out of memory\n", argv0);
			read_failed = -1;
			break;
		}
		r->json = json;
		r->lineno = lines->lineno;
		while (oyk_pool_full(pool) && oyk_pool_collect(pool, &it, 1))
			emit(o, &it);
		oyk_pool_submit(pool, &g, r);
		/* write what is ready, so output streams as it is made */
		while (oyk_pool_collect(pool, &it, 0))
			emit(o, &it);
		if (o->write_failed)
			break;
	}
	while (oyk_pool_collect(pool, &it, 1))
		emit(o, &it);
	oyk_pool_free(pool);
	if (read_failed > 0) {
		fprintf(stderr, "%s: %s: read error: %m\n", argv0, lines->name);
		return -1;
	}
	return read_failed;
}

/* ---- frames ---- */

struct frames {
	const struct oyk_genome *g;
	struct oyk_frame_sizes sizes; /* g's */
	struct oyk_buf buf;
	int realtime;
	struct timespec start;
};

static int on_sample(void *ctx, const struct oyk_eval_sample *s)
{
	struct frames *f = ctx;
	if (f->realtime) {
		/* sleep until the wall clock catches up with sim time */
		struct timespec due = f->start;
		long long ns = (long long)(s->t * 1e9);
		due.tv_sec += ns / 1000000000LL;
		due.tv_nsec += ns % 1000000000LL;
		if (due.tv_nsec >= 1000000000L) {
			due.tv_sec++;
			due.tv_nsec -= 1000000000L;
		}
		while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &due,
				       NULL))
			;
	}
	oyk_buf_reset(&f->buf);
	oyk_frame_print(&f->buf, f->g, &f->sizes, s);
	if (oyk_write_line(stdout, &f->buf))
		return -1;
	if (f->realtime && fflush(stdout))
		return -1;
	return 0;
}

static int eval_frames(struct oyk_lines *lines, struct oyk_eval_opts opts,
		       int realtime, struct out *o)
{
	struct oyk_evaluator *ev = oyk_evaluator_new();
	if (!ev) {
		fprintf(stderr, "%s: out of memory\n", argv0);
		return -1;
	}
	struct frames f = { .realtime = realtime };
	opts.observe = on_sample;
	opts.ctx = &f;
	char err[512];
	int rc;
	struct oyk_genome g;
	while ((rc = oyk_genome_next(lines, &g, NULL, err, sizeof err))) {
		if (rc < 0)
			break;
		if (rc == 2) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			if (o->status < OYK_EXIT_REJECTED)
				o->status = OYK_EXIT_REJECTED;
			continue;
		}
		f.g = &g;
		oyk_frame_sizes(&f.sizes, &g);
		clock_gettime(CLOCK_MONOTONIC, &f.start);
		struct oyk_eval_result res;
		if (oyk_eval_run(ev, &g, &opts, &res, err, sizeof err)) {
			if (ferror(stdout)) {
				o->write_failed = 1;
				break;
			}
			fprintf(stderr, "%s: %s:%ld: %s\n", argv0, lines->name,
				lines->lineno, err);
			o->status = OYK_EXIT_MUJOCO;
			continue;
		}
		oyk_buf_reset(&f.buf);
		oyk_buf_printf(&f.buf, "{\"type\":\"eval_complete\","
				       "\"creature_id\":\"%s\",\"generation\":"
				       "%lld,\"fitness\":", g.id, g.generation);
		oyk_buf_real(&f.buf, res.fitness);
		oyk_buf_printf(&f.buf, ",\"steps\":%ld,\"fell\":%s}", res.steps,
			       res.fell ? "true" : "false");
		if (oyk_write_line(stdout, &f.buf) || fflush(stdout)) {
			o->write_failed = 1;
			break;
		}
	}
	oyk_buf_free(&f.buf);
	oyk_evaluator_free(ev);
	if (rc < 0) {
		fprintf(stderr, "%s: %s: read error: %m\n", argv0, lines->name);
		return -1;
	}
	return 0;
}

/* ---- verification of the record ---- */

static int verify(const char *db_path, const struct oyk_verify_opts *vo)
{
	char err[512];
	struct oyk_db *db = oyk_db_open(db_path, OYK_DB_READONLY, err, sizeof err);
	if (!db) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	struct oyk_verify *v = oyk_verify_new(db, vo, err, sizeof err);
	if (!v) {
		fprintf(stderr, "%s: %s: %s\n", argv0, db_path, err);
		oyk_db_close(db);
		return OYK_EXIT_FAILURE;
	}
	if (vo->genome && oyk_verify_total(v) == 0)
		fprintf(stderr, "%s: %s: no genome '%s'\n", argv0, db_path,
			vo->genome);
	struct oyk_verify_result r;
	struct oyk_buf b = OYK_BUF_INIT;
	long good = 0, differ = 0, traj = 0;
	int rc, write_failed = 0;
	while (!write_failed && (rc = oyk_verify_next(v, &r, err, sizeof err)) == 1) {
		if (r.ok)
			good++;
		else
			differ++;
		traj += r.has_traj;
		oyk_buf_reset(&b);
		oyk_verify_print(&b, &r);
		if (oyk_write_line(stdout, &b))
			write_failed = 1;
	}
	oyk_buf_free(&b);
	int status = OYK_EXIT_OK;
	if (write_failed || fflush(stdout)) {
		tool_stdout_failed(argv0, 0);
		status = OYK_EXIT_FAILURE;
	} else if (rc < 0) {
		fprintf(stderr, "%s: %s: %s\n", argv0, db_path, err);
		status = OYK_EXIT_FAILURE;
	} else {
		fprintf(stderr, "%s: %s: %ld genomes verified (%ld with a "
			"trajectory): %ld reproduce, %ld do not\n", argv0,
			db_path, good + differ, traj, good, differ);
		if (differ || (vo->genome && good + differ == 0))
			status = OYK_EXIT_REJECTED;
	}
	oyk_verify_free(v);
	oyk_db_close(db);
	return status;
}

/* What the options say. */
struct args {
	long jobs;
	int frames, realtime, verifying, verify_opts, seeded, density_set;
	struct oyk_verify_opts vo;
	const char *db_path;
	struct oyk_eval_opts eo;
};

/* The options into a: -1 to go on, else the exit status. */
static int parse_args(int argc, char **argv, struct args *a)
{
	static const struct option opts[] = {
		{ "jobs", required_argument, NULL, 'j' },
		{ "duration", required_argument, NULL, 'd' },
		{ "density", required_argument, NULL, 'p' },
		{ "sustain", optional_argument, NULL, 'u' },
		{ "frames", no_argument, NULL, 'f' },
		{ "realtime", no_argument, NULL, 'r' },
		{ "verify", no_argument, NULL, 'v' },
		{ "db", required_argument, NULL, 'D' },
		{ "run", required_argument, NULL, 'R' },
		{ "genome", required_argument, NULL, 'G' },
		{ "sample", required_argument, NULL, 'S' },
		{ "seed", required_argument, NULL, 's' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	long online = sysconf(_SC_NPROCESSORS_ONLN);
	long jobs = online > 0 ? online : 1;
	int frames = 0, realtime = 0, verifying = 0, c;
	int verify_opts = 0, seeded = 0, density_set = 0;
	struct oyk_verify_opts vo = { .seed = 1 };
	const char *db_path = getenv("OYK_DB");
	long n;
	struct oyk_eval_opts eo = { OYK_EVAL_DURATION, OYK_FRAME_HZ, NULL, NULL,
				    OYK_DENSITY, 0 };
	char err[512];

	/* oyk-evolve --eval-cmd tells its evaluator the run's duration */
	const char *env = getenv("OYK_EVAL_DURATION");
	if (env && *env && oyk_parse_real(env, 0.002, 3600, &eo.duration,
					  "OYK_EVAL_DURATION", err, sizeof err))
		goto bad;
	/* ... and its physics */
	env = getenv("OYK_EVAL_DENSITY");
	if (env && *env && oyk_parse_real(env, OYK_DENSITY_MIN, OYK_DENSITY_MAX,
					  &eo.density, "OYK_EVAL_DENSITY", err,
					  sizeof err))
		goto bad;
	while ((c = getopt_long(argc, argv, "j:d:frhV", opts, NULL)) != -1) {
		switch (c) {
		case 'j':
			if (oyk_parse_long(optarg, 1, 256, &jobs, "-j", err,
					   sizeof err))
				goto bad;
			break;
		case 'd':
			if (oyk_parse_real(optarg, 0.002, 3600, &eo.duration,
					   "--duration", err, sizeof err))
				goto bad;
			break;
		case 'p':
			if (oyk_parse_real(optarg, OYK_DENSITY_MIN,
					   OYK_DENSITY_MAX, &eo.density,
					   "--density", err, sizeof err))
				goto bad;
			density_set = 1;
			break;
		case 'u':
			eo.sustain = OYK_SUSTAIN_SECS;
			if (optarg && oyk_parse_real(optarg, 0.002, 3600,
						     &eo.sustain, "--sustain",
						     err, sizeof err))
				goto bad;
			break;
		case 'f':
			frames = 1;
			break;
		case 'r':
			realtime = 1;
			break;
		case 'v':
			verifying = 1;
			break;
		case 'D':
			db_path = optarg;
			verify_opts = 1;
			break;
		case 'R':
			if (oyk_parse_long(optarg, 1, LONG_MAX, &n, "--run", err,
					   sizeof err))
				goto bad;
			vo.run = n;
			verify_opts = 1;
			break;
		case 'G':
			if (!oyk_id_valid(optarg)) {
				snprintf(err, sizeof err, "--genome: '%.64s' is not a "
					 "genome id (32 lower-case hex digits)",
					 optarg);
				goto bad;
			}
			vo.genome = optarg;
			verify_opts = 1;
			break;
		case 'S':
			if (oyk_parse_long(optarg, 1, LONG_MAX, &vo.sample,
					   "--sample", err, sizeof err))
				goto bad;
			verify_opts = 1;
			break;
		case 's':
			if (oyk_parse_seed(optarg, &vo.seed, "--seed", err,
					   sizeof err))
				goto bad;
			seeded = 1;
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
	}
	*a = (struct args){ jobs, frames, realtime, verifying, verify_opts,
			    seeded, density_set, vo, db_path, eo };
	return -1;
bad:
	return tool_usage_error(argv0, err);
}

/* The options that do not go together: 0, or -1 with the message. */
static int check_args(const struct args *a, int argc, char **argv,
		      char *err, size_t errsz)
{
	const struct oyk_eval_opts eo = a->eo;
	const struct oyk_verify_opts vo = a->vo;
	int frames = a->frames, verifying = a->verifying;
	if (eo.sustain > 0 && eo.sustain <= eo.duration) {
		char sus[32], dur[32];
		snprintf(err, errsz, "--sustain %s is not past the "
			 "evaluation's %s s", oyk_fmt_real(sus, eo.sustain),
			 oyk_fmt_real(dur, eo.duration));
		return -1;
	}
	if (eo.sustain > 0 && (frames || verifying)) {
		snprintf(err, errsz, "--sustain goes with evaluation, not "
			 "--frames or --verify");
		return -1;
	}
	if (a->realtime && !frames) {
		snprintf(err, errsz, "--realtime needs --frames");
		return -1;
	}
	if ((a->verify_opts || a->seeded) && !verifying) {
		snprintf(err, errsz, "--db, --run, --genome, --sample and "
			 "--seed go with --verify");
		return -1;
	}
	if (a->seeded && !vo.sample) {
		snprintf(err, errsz, "--seed goes with --sample");
		return -1;
	}
	if (verifying) {
		if (frames) {
			snprintf(err, errsz, "--verify and --frames");
			return -1;
		}
		if (a->density_set) {
			snprintf(err, errsz, "--verify uses each run's own "
				 "density, not --density");
			return -1;
		}
		if (vo.run && vo.genome) {
			snprintf(err, errsz, "--run and --genome: choose one");
			return -1;
		}
		if (optind < argc) {
			snprintf(err, errsz, "--verify reads the database, "
				 "not '%s'", argv[optind]);
			return -1;
		}
	}
	return 0;
}

int main(int argc, char **argv)
{
	struct args a;
	char err[512];
	int rc = parse_args(argc, argv, &a);
	if (rc >= 0)
		return rc;
	if (check_args(&a, argc, argv, err, sizeof err))
		return tool_usage_error(argv0, err);
	if (a.verifying) {
		a.vo.jobs = (int)a.jobs;
		return verify(a.db_path && *a.db_path ? a.db_path
			      : "data/oykos.db", &a.vo);
	}
	const char *name;
	FILE *in;
	int bad_input = tool_input(argc, argv, optind, argv0, &in, &name);
	if (bad_input >= 0)
		return bad_input;

	struct oyk_lines lines;
	struct out o = { .name = name, .status = OYK_EXIT_OK };
	oyk_lines_init(&lines, in, name);
	rc = a.frames ? eval_frames(&lines, a.eo, a.realtime, &o)
		      : eval_parallel(&lines, a.jobs, &a.eo, &o);
	oyk_lines_free(&lines);
	oyk_buf_free(&o.buf);
	if (in != stdin)
		fclose(in);
	if (o.write_failed || fflush(stdout) || ferror(stdout)) {
		tool_stdout_failed(argv0, 0);
		return OYK_EXIT_FAILURE;
	}
	return rc ? OYK_EXIT_FAILURE : o.status;
}
