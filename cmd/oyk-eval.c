/* oyk-eval — evaluate genomes in MuJoCo: each written back with fitness,
 * or, with --frames, the frames of each evaluation. */
#include <getopt.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "oyk.h"

static const char *argv0 = "oyk-eval";

static const char usage[] =
	"usage: oyk-eval [-j N] [--duration S] [--frames [--realtime]] [FILE]\n"
	"\n"
	"Read genomes (JSON Lines) from FILE or stdin, evaluate each in\n"
	"MuJoCo and write it back with \"fitness\" added, in input order.\n"
	"Fitness is the root's forward (+x) travel in metres over 15 s of\n"
	"sim time, halved (and the run ended) if the root drops below 0.10 m.\n"
	"\n"
	"  -j, --jobs N      evaluate N genomes at a time (default: online\n"
	"                    CPUs); the output does not depend on N\n"
	"  -d, --duration S  seconds of sim time per evaluation (default 15)\n"
	"  -f, --frames      write the /stream frames of each evaluation at\n"
	"                    60 Hz of sim time, then an eval_complete line,\n"
	"                    instead of the genomes; one genome at a time\n"
	"  -r, --realtime    with --frames, pace frames to the wall clock\n"
	"  -h, --help        show this help\n"
	"  -V, --version     show the version\n"
	"\n"
	"Exit status: 0 success, 1 failure, 2 usage error, 3 some records\n"
	"were rejected, 4 MuJoCo could not compile or simulate a genome (the\n"
	"others were still written).\n";

/* ---- ordered parallel evaluation ---- */

enum slot_state { SLOT_FREE, SLOT_PENDING, SLOT_RUNNING, SLOT_DONE };

struct slot {
	enum slot_state state;
	struct oyk_genome g;
	json_t *record;
	long lineno;
	int rc;
	char err[400];
};

struct pool {
	pthread_mutex_t lock;
	pthread_cond_t work; /* a slot became pending, or quitting */
	pthread_cond_t done; /* a slot finished */
	struct slot *slots;
	long cap;
	long head, tail; /* slots [head, tail) are in use, in input order */
	long next;       /* the oldest slot not yet claimed */
	int quit;
	struct oyk_eval_opts opts;
};

static void *worker(void *arg)
{
	struct pool *p = arg;
	struct oyk_evaluator *ev = oyk_evaluator_new();
	pthread_mutex_lock(&p->lock);
	for (;;) {
		while (!p->quit && p->next == p->tail)
			pthread_cond_wait(&p->work, &p->lock);
		if (p->next == p->tail)
			break; /* quitting and nothing left */
		struct slot *s = &p->slots[p->next++ % p->cap];
		s->state = SLOT_RUNNING;
		pthread_mutex_unlock(&p->lock);
		struct oyk_eval_result res;
		if (!ev) {
			s->rc = -1;
			snprintf(s->err, sizeof s->err, "out of memory");
		} else {
			s->rc = oyk_eval_run(ev, &s->g, &p->opts, &res, s->err,
					     sizeof s->err);
		}
		if (s->rc == 0) {
			s->g.fitness = res.fitness;
			s->g.has_fitness = 1;
		}
		pthread_mutex_lock(&p->lock);
		s->state = SLOT_DONE;
		pthread_cond_broadcast(&p->done);
	}
	pthread_mutex_unlock(&p->lock);
	oyk_evaluator_free(ev);
	return NULL;
}

struct out {
	const char *name;
	struct oyk_buf buf;
	int status;
	int write_failed;
};

/* Write the oldest slot (done) and free it. Called with the lock held; the
 * slot is ours until head moves past it. */
static void emit(struct pool *p, struct out *o)
{
	struct slot *s = &p->slots[p->head % p->cap];
	if (s->rc) {
		fprintf(stderr, "%s: %s:%ld: %s\n", argv0, o->name, s->lineno,
			s->err);
		o->status = OYK_EXIT_MUJOCO;
	} else if (!o->write_failed) {
		oyk_buf_reset(&o->buf);
		oyk_genome_print(&o->buf, &s->g, s->record);
		if (oyk_write_line(stdout, &o->buf))
			o->write_failed = 1;
	}
	json_decref(s->record);
	s->record = NULL;
	s->state = SLOT_FREE;
	p->head++;
}

static int eval_parallel(struct oyk_lines *lines, long jobs,
			 const struct oyk_eval_opts *opts, struct out *o)
{
	struct pool p = { .cap = 2 * jobs + 2, .opts = *opts };
	pthread_mutex_init(&p.lock, NULL);
	pthread_cond_init(&p.work, NULL);
	pthread_cond_init(&p.done, NULL);
	p.slots = calloc((size_t)p.cap, sizeof *p.slots);
	pthread_t *th = calloc((size_t)jobs, sizeof *th);
	if (!p.slots || !th) {
		fprintf(stderr, "%s: out of memory\n", argv0);
		free(p.slots);
		free(th);
		return -1;
	}
	long started = 0;
	for (; started < jobs; started++)
		if (pthread_create(&th[started], NULL, worker, &p))
			break;
	if (started == 0) {
		fprintf(stderr, "%s: cannot start a thread\n", argv0);
		free(p.slots);
		free(th);
		return -1;
	}

	char err[512];
	int rc, read_failed = 0;
	struct oyk_genome g;
	json_t *record;
	while ((rc = oyk_lines_genome(lines, &g, &record, err, sizeof err))) {
		if (rc < 0) {
			read_failed = 1;
			break;
		}
		if (rc == 2) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			o->status = o->status > OYK_EXIT_REJECTED
					    ? o->status
					    : OYK_EXIT_REJECTED;
			continue;
		}
		pthread_mutex_lock(&p.lock);
		while (p.tail - p.head == p.cap) {
			while (p.slots[p.head % p.cap].state != SLOT_DONE)
				pthread_cond_wait(&p.done, &p.lock);
			emit(&p, o);
		}
		struct slot *s = &p.slots[p.tail % p.cap];
		s->g = g;
		s->record = record;
		s->lineno = lines->lineno;
		s->state = SLOT_PENDING;
		p.tail++;
		pthread_cond_signal(&p.work);
		/* write what is ready, so output streams as it is made */
		while (p.head < p.tail &&
		       p.slots[p.head % p.cap].state == SLOT_DONE)
			emit(&p, o);
		pthread_mutex_unlock(&p.lock);
		if (o->write_failed)
			break;
	}
	pthread_mutex_lock(&p.lock);
	p.quit = 1;
	pthread_cond_broadcast(&p.work);
	while (p.head < p.tail) {
		while (p.slots[p.head % p.cap].state != SLOT_DONE)
			pthread_cond_wait(&p.done, &p.lock);
		emit(&p, o);
	}
	pthread_mutex_unlock(&p.lock);
	for (long i = 0; i < started; i++)
		pthread_join(th[i], NULL);
	free(th);
	free(p.slots);
	pthread_mutex_destroy(&p.lock);
	pthread_cond_destroy(&p.work);
	pthread_cond_destroy(&p.done);
	if (read_failed) {
		fprintf(stderr, "%s: %s: read error: %m\n", argv0, lines->name);
		return -1;
	}
	return 0;
}

/* ---- frames ---- */

struct frames {
	const struct oyk_genome *g;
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
	oyk_frame_print(&f->buf, f->g, s);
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
	while ((rc = oyk_lines_genome(lines, &g, NULL, err, sizeof err))) {
		if (rc < 0)
			break;
		if (rc == 2) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			if (o->status < OYK_EXIT_REJECTED)
				o->status = OYK_EXIT_REJECTED;
			continue;
		}
		f.g = &g;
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

int main(int argc, char **argv)
{
	static const struct option opts[] = {
		{ "jobs", required_argument, NULL, 'j' },
		{ "duration", required_argument, NULL, 'd' },
		{ "frames", no_argument, NULL, 'f' },
		{ "realtime", no_argument, NULL, 'r' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	long online = sysconf(_SC_NPROCESSORS_ONLN);
	long jobs = online > 0 ? online : 1;
	int frames = 0, realtime = 0, c;
	struct oyk_eval_opts eo = { OYK_EVAL_DURATION, OYK_FRAME_HZ, NULL, NULL };
	char err[512];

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
		case 'f':
			frames = 1;
			break;
		case 'r':
			realtime = 1;
			break;
		case 'h':
			fputs(usage, stdout);
			return OYK_EXIT_OK;
		case 'V':
			printf("%s %s\n", argv0, OYK_VERSION);
			return OYK_EXIT_OK;
		default: /* getopt has said what is wrong */
			fprintf(stderr, "Try '%s --help' for more "
				"information.\n", argv0);
			return OYK_EXIT_USAGE;
		}
	}
	if (realtime && !frames) {
		snprintf(err, sizeof err, "--realtime needs --frames");
		goto bad;
	}
	if (argc - optind > 1) {
		snprintf(err, sizeof err, "unexpected argument '%s'",
			 argv[optind + 1]);
		goto bad;
	}
	const char *name = "stdin";
	FILE *in = stdin;
	if (optind < argc && strcmp(argv[optind], "-")) {
		name = argv[optind];
		if (!(in = fopen(name, "r"))) {
			fprintf(stderr, "%s: cannot open '%s': %m\n", argv0, name);
			return OYK_EXIT_FAILURE;
		}
	}

	struct oyk_lines lines;
	struct out o = { .name = name, .status = OYK_EXIT_OK };
	oyk_lines_init(&lines, in, name);
	int rc = frames ? eval_frames(&lines, eo, realtime, &o)
			: eval_parallel(&lines, jobs, &eo, &o);
	oyk_lines_free(&lines);
	oyk_buf_free(&o.buf);
	if (in != stdin)
		fclose(in);
	if (o.write_failed || fflush(stdout) || ferror(stdout)) {
		fprintf(stderr, "%s: stdout: write error\n", argv0);
		return OYK_EXIT_FAILURE;
	}
	return rc ? OYK_EXIT_FAILURE : o.status;
bad:
	fprintf(stderr, "%s: %s\n", argv0, err);
	fprintf(stderr, "Try '%s --help' for more information.\n", argv0);
	return OYK_EXIT_USAGE;
}
