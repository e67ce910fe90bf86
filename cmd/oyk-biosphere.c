/* oyk-biosphere — the World: residents drawn from the record, stepped in
 * real time (or as fast as the CPU goes), frames and events on stdout. */
#include <errno.h>
#include <getopt.h>
#include <malloc.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "oyk.h"
#include "tool.h"

static const char *argv0 = "oyk-biosphere";

static const char usage[] =
	"usage: oyk-biosphere [--db PATH] [--residents N] [--seed S] [--fast]\n"
	"                     [--duration S] [--age-out S] [--roster FILE]\n"
	"                     [--no-frames] [--stats-every S]\n"
	"                     [--record PATH [--record-hz N]] [--sandbox]\n"
	"                     [--no-sustain-filter | --sustain-min M]\n"
	"                     [--stall-distance M] [--stall-window S]\n"
	"\n"
	"Run the World: residents drawn from the database (40% the best of a\n"
	"distinct lineage, 30% top-quartile genomes, 30% fresh random ones)\n"
	"share one 30 m x 30 m plane, each driven by its own brain, at 500 Hz\n"
	"of physics. A resident that leaves +-14 m (wandered), keeps its root\n"
	"below 0.10 m for 5 s (fell), lives 300 s (aged_out) or stays within\n"
	"5 cm for 10 s (stalled) is replaced. A candidate of the record that\n"
	"stops after its first 15 s (sustained distance from 15 to 60 s under\n"
	"4.5 m) is drawn again by the same rule, up to 3 times.\n"
	"Writes JSON Lines to stdout: a /biosphere/stream frame every 1/60 s,\n"
	"resident_spawned and resident_despawned events, biosphere_stats.\n"
	"\n"
	"  -d, --db PATH        the database, read only (default: $OYK_DB,\n"
	"                       else data/oykos.db); missing or empty: fresh\n"
	"                       genomes only, until it has some\n"
	"  -n, --residents N    residents to keep, 1 to 32 (default 10)\n"
	"  -s, --seed S         seed of the draws, poses and fresh ids\n"
	"                       (default: from the OS)\n"
	"  -f, --fast           run as fast as the CPU goes; every clock\n"
	"                       (uptime, ages, the rules) is then sim time,\n"
	"                       and with --seed the output is reproducible\n"
	"  -t, --duration S     stop after S seconds (default: never)\n"
	"      --age-out S      age at which residents are replaced\n"
	"                       (default 300)\n"
	"      --roster FILE    spawn these genomes first (JSON Lines; a\n"
	"                       \"pose\" {\"x\",\"y\",\"yaw\"} and a \"lineage\"\n"
	"                       member are honoured)\n"
	"      --no-frames      events and stats only\n"
	"      --stats-every S  a biosphere_stats line every S seconds\n"
	"                       (default 10)\n"
	"      --record PATH    keep each resident's life as an episode, and\n"
	"                       each contact between two residents, in the\n"
	"                       World record PATH (SQLite; made when missing)\n"
	"      --record-hz N    samples per sim second of an episode, 1 to\n"
	"                       500 (default 60)\n"
	"      --no-sustain-filter  oykos's plain draw: no candidate is\n"
	"                       drawn again for stopping after 15 s\n"
	"      --sustain-min M  the sustained distance (m, from 15 s to 60 s)\n"
	"                       under which a candidate is drawn again\n"
	"                       (default 4.5: 0.1 m/s)\n"
	"      --stall-distance M  a resident whose root stays within M metres\n"
	"                       of one point ... (default 0.05)\n"
	"      --stall-window S ... for S seconds is despawned as stalled\n"
	"                       (default 10; 0: never)\n"
	"      --sandbox        a private World for one outside agent: no\n"
	"                       residents drawn, 30 x 30 m (+-15 m), no frames\n"
	"                       or stats (oyk-serve's embedding API runs it)\n"
	"  -h, --help           show this help\n"
	"  -V, --version        show the version\n"
	"\n"
	"stdin is the control channel: JSON lines, read without blocking the\n"
	"physics: embody, act and release drive outside agents' bodies (see\n"
	"oyk-biosphere(1)); other types are ignored, lines that are not JSON\n"
	"objects with a type reported. SIGINT, SIGTERM or a closed stdout\n"
	"stop it.\n"
	"Exit status: 0 stopped, 1 failure (the record could not be written\n"
	"among them: the World then went on without it), 2 usage error, 3\n"
	"some roster or control lines were rejected, 4 MuJoCo cannot build\n"
	"any world.\n";

static volatile sig_atomic_t stopping;

static void on_signal(int sig)
{
	/* A signal that lands in a write to a full pipe after part of it
	 * went through only shortens it: stdio writes the rest, and blocks
	 * again, for ever if nobody reads. The alarm interrupts that one
	 * too, a second later. */
	if (sig != SIGALRM && !stopping)
		alarm(1);
	stopping = 1;
}

struct out {
	int failed;    /* a write failed */
	int closed;    /* the reader went away */
	char last_warning[600];
};

/* A write to stdout failed: a reader that went away, or a signal that
 * stopped a write blocked on a full pipe, stops the World quietly;
 * anything else is an error. */
static int write_failed(struct out *o)
{
	if (errno == EPIPE || (errno == EINTR && stopping))
		o->closed = 1;
	else
		tool_stdout_failed(argv0, errno);
	o->failed = 1;
	return -1;
}

static int put_line(struct out *o, const char *s)
{
	if (o->failed)
		return -1;
	if (fputs(s, stdout) == EOF || putchar('\n') == EOF)
		return write_failed(o);
	return 0;
}

static int on_event(void *ctx, const char *json)
{
	return put_line(ctx, json);
}

static void on_warn(void *ctx, const char *msg)
{
	struct out *o = ctx;
	/* a db that cannot be read says so once, not at every draw */
	if (!strcmp(o->last_warning, msg))
		return;
	snprintf(o->last_warning, sizeof o->last_warning, "%s", msg);
	fprintf(stderr, "%s: %s\n", argv0, msg);
}

static void sleep_until(double at)
{
	struct timespec t = { (time_t)at, (long)((at - floor(at)) * 1e9) };
	while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, NULL) ==
	       EINTR && !stopping)
		;
}

/* ---- the roster file ---- */

static int roster_extras(const json_t *obj, struct oyk_draw *who,
			 struct oyk_pose *pose, int *has_pose, char *err,
			 size_t errsz)
{
	*has_pose = 0;
	const json_t *p = json_object_get(obj, "pose");
	if (p) {
		const char *k[3] = { "x", "y", "yaw" };
		double *v[3] = { &pose->x, &pose->y, &pose->yaw };
		if (!json_is_object(p))
			return oyk_errf(err, errsz, "pose: not an object");
		for (int i = 0; i < 3; i++) {
			const json_t *x = json_object_get(p, k[i]);
			if (!x && i == 2) {
				pose->yaw = 0.0;
				continue;
			}
			if (!json_is_number(x) || !isfinite(json_number_value(x)))
				return oyk_errf(err, errsz, "pose.%s: %s", k[i],
						x ? "not a finite number"
						  : "missing");
			*v[i] = json_number_value(x);
		}
		*has_pose = 1;
	}
	if (oyk_control_density(obj, &who->density, err, errsz))
		return -1;
	const json_t *l = json_object_get(obj, "lineage");
	if (l) {
		if (!json_is_string(l) || json_string_length(l) == 0 ||
		    json_string_length(l) >= sizeof who->lineage)
			return oyk_errf(err, errsz, "lineage: not a string of 1 "
					"to %zu characters",
					sizeof who->lineage - 1);
		snprintf(who->lineage, sizeof who->lineage, "%s",
			 json_string_value(l));
	} else {
		oyk_lineage_label(who->lineage, who->g.generation, who->g.id);
	}
	return 0;
}

/* Spawn the roster's genomes; the exit code so far, or -1 on a failure
 * already reported. */
static int place_roster(struct oyk_biosphere *b, const char *path, int cap,
			int *status)
{
	FILE *f = fopen(path, "r");
	if (!f) {
		fprintf(stderr, "%s: cannot open '%s': %s\n", argv0, path,
			strerror(errno));
		return -1;
	}
	struct oyk_lines l;
	oyk_lines_init(&l, f, path);
	int placed = 0, rc;
	struct oyk_draw who;
	json_t *obj;
	char err[600];
	while ((rc = oyk_genome_next(&l, &who.g, &obj, err, sizeof err))) {
		if (rc < 0) {
			fprintf(stderr, "%s: cannot read '%s': %s\n", argv0,
				path, strerror(errno));
			break;
		}
		if (rc == 2) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			*status = OYK_EXIT_REJECTED;
			continue;
		}
		struct oyk_pose pose;
		int has_pose;
		if (roster_extras(obj, &who, &pose, &has_pose, err, sizeof err)) {
			fprintf(stderr, "%s: %s:%ld: %s\n", argv0, path, l.lineno,
				err);
			*status = OYK_EXIT_REJECTED;
			json_decref(obj);
			continue;
		}
		json_decref(obj);
		placed = oyk_biosphere_count(b);
		if (placed == cap) {
			fprintf(stderr, "%s: %s:%ld: the world is full (%d "
				"residents): not spawned\n", argv0, path,
				l.lineno, cap);
			*status = OYK_EXIT_REJECTED;
			continue;
		}
		who.fitness_origin = who.g.has_fitness ? who.g.fitness : 0.0;
		who.kind = OYK_DRAW_ROSTER;
		if (oyk_biosphere_place(b, &who, has_pose ? &pose : NULL, 0.0,
					err, sizeof err)) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			oyk_lines_free(&l);
			fclose(f);
			return -1;
		}
	}
	oyk_lines_free(&l);
	int bad = ferror(f);
	fclose(f);
	return bad ? -1 : 0;
}

/* ---- the control channel (lib/core/control.c) ---- */

static void control_answer(void *ctx, const char *line)
{
	put_line(ctx, line);
}

static void control_reject(void *ctx, long lineno, const char *why)
{
	(void)ctx;
	fprintf(stderr, "%s: stdin:%ld: %s\n", argv0, lineno, why);
}

static int control_stopped(void *ctx)
{
	return ((struct out *)ctx)->failed;
}

/* Read what stdin has, without waiting, and at most 64 kB a frame, so
 * that a writer faster than the World cannot hold its physics back: -1
 * (said) when the World cannot go on. */
static int control_poll(struct oyk_control *c, int *open, double now)
{
	char err[500];
	for (int chunks = 0; *open && chunks < 16 && !stopping; chunks++) {
		struct pollfd p = { 0, POLLIN, 0 };
		if (poll(&p, 1, 0) <= 0 || !(p.revents & (POLLIN | POLLHUP)))
			return 0;
		char chunk[4096];
		ssize_t n = read(0, chunk, sizeof chunk);
		if (n < 0 && errno == EINTR)
			continue;
		int rc = n > 0 ? oyk_control_feed(c, chunk, (size_t)n, now, err,
						  sizeof err)
			       : oyk_control_end(c, now, err, sizeof err);
		if (n <= 0)
			*open = 0;
		if (rc) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			return -1;
		}
	}
	return 0;
}

/* What the options say. */
struct args {
	const char *db, *roster, *record;
	long residents, record_hz;
	uint64_t seed;
	int seeded, fast, frames, sandbox;
	double duration, age_out, stats_every;
	double sustain_min, stall_d, stall_w;
	int sustain_filter;
};

/* Parse the options into a: -1 to go on, else the exit status (usage
 * said, or --help and --version done). */
static int parse_args(int argc, char **argv, struct args *a)
{
	static const struct option opts[] = {
		{ "db", required_argument, NULL, 'd' },
		{ "residents", required_argument, NULL, 'n' },
		{ "seed", required_argument, NULL, 's' },
		{ "fast", no_argument, NULL, 'f' },
		{ "duration", required_argument, NULL, 't' },
		{ "age-out", required_argument, NULL, 'A' },
		{ "roster", required_argument, NULL, 'R' },
		{ "no-frames", no_argument, NULL, 'N' },
		{ "stats-every", required_argument, NULL, 'S' },
		{ "record", required_argument, NULL, 'r' },
		{ "record-hz", required_argument, NULL, 'H' },
		{ "sandbox", no_argument, NULL, 'X' },
		{ "no-sustain-filter", no_argument, NULL, 'U' },
		{ "sustain-min", required_argument, NULL, 'M' },
		{ "stall-distance", required_argument, NULL, 'L' },
		{ "stall-window", required_argument, NULL, 'W' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	*a = (struct args){
		.db = getenv("OYK_DB"), .residents = OYK_RESIDENTS_DEFAULT,
		.frames = 1, .age_out = OYK_AGE_OUT_SECS, .stats_every = 10,
		.sustain_min = OYK_SUSTAIN_MIN, .stall_d = OYK_STALL_DISTANCE,
		.stall_w = OYK_STALL_SECS, .sustain_filter = 1,
	};
	char err[600];
	int c;
	while ((c = getopt_long(argc, argv, "d:n:s:ft:hV", opts, NULL)) != -1) {
		int bad = 0;
		switch (c) {
		case 'd':
			a->db = optarg;
			break;
		case 'n':
			bad = oyk_parse_long(optarg, 1, OYK_RESIDENTS_MAX,
					     &a->residents, "--residents", err,
					     sizeof err);
			break;
		case 's':
			bad = oyk_parse_seed(optarg, &a->seed, "--seed", err,
					     sizeof err);
			a->seeded = 1;
			break;
		case 'f':
			a->fast = 1;
			break;
		case 't':
			bad = oyk_parse_real(optarg, 1e-3, 1e9, &a->duration,
					     "--duration", err, sizeof err);
			break;
		case 'A':
			bad = oyk_parse_real(optarg, 1e-3, 1e9, &a->age_out,
					     "--age-out", err, sizeof err);
			break;
		case 'R':
			a->roster = optarg;
			break;
		case 'N':
			a->frames = 0;
			break;
		case 'X':
			a->sandbox = 1;
			a->frames = 0;
			break;
		case 'U':
			a->sustain_filter = 0;
			break;
		case 'M':
			bad = oyk_parse_real(optarg, 1e-6, 1e6, &a->sustain_min,
					     "--sustain-min", err, sizeof err);
			break;
		case 'L':
			bad = oyk_parse_real(optarg, 1e-6, 100, &a->stall_d,
					     "--stall-distance", err, sizeof err);
			break;
		case 'W':
			bad = oyk_parse_real(optarg, 0, 1e9, &a->stall_w,
					     "--stall-window", err, sizeof err);
			break;
		case 'S':
			bad = oyk_parse_real(optarg, 1e-3, 1e9, &a->stats_every,
					     "--stats-every", err, sizeof err);
			break;
		case 'r':
			a->record = optarg;
			break;
		case 'H':
			bad = oyk_parse_long(optarg, 1, OYK_TRAJ_MAX_HZ,
					     &a->record_hz, "--record-hz", err,
					     sizeof err);
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
		if (bad)
			return tool_usage_error(argv0, err);
	}
	if (optind < argc) {
		snprintf(err, sizeof err, "unexpected argument '%s'", argv[optind]);
		return tool_usage_error(argv0, err);
	}
	if (a->record_hz && !a->record)
		return tool_usage_error(argv0, "--record-hz needs --record");
	if (a->record && !*a->record)
		return tool_usage_error(argv0, "--record: an empty path");
	if (!a->db || !*a->db)
		a->db = "data/oykos.db";
	if (a->record && !strcmp(a->record, a->db))
		return tool_usage_error(argv0, "--record: the World's record "
					"cannot be the database it draws from");
	return -1;
}

/* The World in real time (or --fast): the control channel read before
 * each frame's steps, the frame and the stats written, the record
 * checked, until the duration, a signal or a failure. 0, or the exit
 * status of the failure. */
static int run_world(const struct args *A, struct oyk_biosphere *b,
		     struct oyk_control *ctl, struct oyk_worldrec *rec,
		     struct out *o, int *rec_failed)
{
	char err[600];
	int ctl_open = 1;
	struct oyk_buf line = OYK_BUF_INIT;
	const double dt = 0.002;
	const long per_sec = 500, hz = OYK_FRAME_HZ;
	double start = oyk_clock_mono(), pace = start; /* wall time of frame 0 */
	long stepped = 0, frame = 0;
	double next_stats = 0.0;
	int failed = 0;
	/* a failed write of an event fails the World's call too: the write
	 * has said why (or the reader went away: nothing to say) */
	if (oyk_biosphere_fill(b, 0.0, err, sizeof err)) {
		if (!o->failed)
			fprintf(stderr, "%s: %s\n", argv0, err);
		failed = OYK_EXIT_MUJOCO;
	}
	while (!failed && !stopping && !o->failed) {
		/* frame k falls on step ceil(k·500/60) of the World */
		long until = (frame * per_sec + hz - 1) / hz;
		double now = A->fast ? stepped * dt : oyk_clock_mono() - start;
		/* what came while the World slept drives the next steps */
		if (control_poll(ctl, &ctl_open, now)) {
			failed = OYK_EXIT_MUJOCO;
			break;
		}
		while (stepped < until) {
			/* the rules apply to the state after the step */
			if (A->fast)
				now = (stepped + 1) * dt;
			if (oyk_biosphere_step(b, now, err, sizeof err)) {
				if (!o->failed)
					fprintf(stderr, "%s: %s\n", argv0, err);
				failed = OYK_EXIT_MUJOCO;
				break;
			}
			stepped++;
		}
		if (failed || o->failed)
			break;
		if (A->frames) {
			oyk_buf_reset(&line);
			oyk_biosphere_frame(b, &line, now);
			if (put_line(o, line.data))
				break;
		}
		if (!A->sandbox && now >= next_stats) {
			oyk_buf_reset(&line);
			oyk_biosphere_stats(b, &line, now);
			if (put_line(o, line.data))
				break;
			next_stats += A->stats_every;
			if (next_stats <= now)
				next_stats = now + A->stats_every;
		}
		if (rec && oyk_worldrec_check(rec, err, sizeof err)) {
			fprintf(stderr, "%s: %s: recording stopped, the World "
				"goes on\n", argv0, err);
			*rec_failed = 1;
		}
		if (A->duration > 0 && now >= A->duration - 1e-9)
			break;
		frame++;
		if (!A->fast) {
			if (fflush(stdout) == EOF) {
				write_failed(o);
				break;
			}
			double wake = pace + (double)frame / hz;
			double late = oyk_clock_mono() - wake;
			/* more than a quarter second behind (a busy machine):
			 * the World slows down rather than rushing to catch up */
			if (late > 0.25)
				pace += late;
			else
				sleep_until(wake);
		}
	}
	oyk_buf_free(&line);
	return failed;
}

/* The process's settings for a World: the heap, and the signals that
 * stop it. */
static void take_signals(void)
{
	/* A world is rebuilt on every despawn: let its few large blocks
	 * come back from the heap instead of fresh pages from mmap, which
	 * MuJoCo would then fault in, megabyte by megabyte, every time. */
	mallopt(M_MMAP_THRESHOLD, 256 << 20);
	mallopt(M_TRIM_THRESHOLD, 512 << 20);
	signal(SIGPIPE, SIG_IGN);
	struct sigaction sa;
	memset(&sa, 0, sizeof sa);
	sa.sa_handler = on_signal;
	/* no SA_RESTART: a write blocked on a pipe nobody reads must give
	 * way to the signal */
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	sigaction(SIGALRM, &sa, NULL);
}

int main(int argc, char **argv)
{
	struct args A;
	int done = parse_args(argc, argv, &A);
	if (done >= 0)
		return done;
	const char *db = A.db, *roster = A.roster, *record = A.record;
	long residents = A.residents, record_hz = A.record_hz;
	uint64_t seed = A.seed;
	int seeded = A.seeded, fast = A.fast, sandbox = A.sandbox;
	double age_out = A.age_out;
	char err[600];

	take_signals();

	struct oyk_rng rng, id_rng;
	if (seeded) {
		oyk_rng_seed_stream(&rng, seed, "biosphere");
		oyk_rng_seed_stream(&id_rng, seed, "biosphere-id");
	} else if (oyk_rng_seed_os(&rng, err, sizeof err)) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	/* a sandbox draws nobody: no db */
	struct oyk_source *src = oyk_source_new(sandbox ? NULL : db, err,
						sizeof err);
	if (!src) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	if (!sandbox && !oyk_source_connected(src))
		fprintf(stderr, "%s: '%s' does not exist yet: fresh genomes "
			"until it does\n", argv0, db);
	struct out o = { 0, 0, "" };
	/* measuring a candidate takes a second of CPU: off the real-time
	 * loop, in a thread; a batch run waits for it, and stays
	 * reproducible */
	struct oyk_sustain *sus = NULL;
	if (A.sustain_filter && !sandbox) {
		struct oyk_sustain_opts so = {
			.db_path = db, .threshold = A.sustain_min,
			.background = !fast, .warn = on_warn, .ctx = &o,
		};
		if (!(sus = oyk_sustain_new(&so, err, sizeof err))) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			oyk_sustain_free(sus);
			oyk_source_free(src);
			return OYK_EXIT_FAILURE;
		}
	}
	struct oyk_biosphere_opts bo = {
		.residents = (int)residents, .age_out = age_out,
		.rng = &rng, .id_rng = seeded ? &id_rng : NULL,
		.event = on_event, .warn = on_warn, .ctx = &o,
		.sandbox = sandbox, .stall_distance = A.stall_d,
		.stall_window = A.stall_w > 0 ? A.stall_w : -1,
	};
	struct oyk_source_world world = { .source = src, .sustain = sus };
	oyk_source_world_opts(&world, &bo);
	struct oyk_biosphere *b = oyk_biosphere_new(&bo, err, sizeof err);
	if (!b) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		oyk_sustain_free(sus);
		oyk_source_free(src);
		return OYK_EXIT_FAILURE;
	}
	struct oyk_worldrec *rec = NULL;
	int rec_failed = 0;
	if (record) {
		struct oyk_worldrec_session ses = {
			.seeded = seeded, .seed = seed,
			.hz = record_hz ? (int)record_hz : OYK_TRAJ_HZ,
			.residents = (int)residents, .age_out = age_out,
			.fast = fast, .db_path = db,
		};
		/* a file-size limit is one more write failure of the record,
		 * not a reason for the World to die */
		signal(SIGXFSZ, SIG_IGN);
		if (!(rec = oyk_worldrec_open(record, &ses, err, sizeof err))) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			oyk_biosphere_free(b);
			oyk_sustain_free(sus);
			oyk_source_free(src);
			return OYK_EXIT_FAILURE;
		}
		oyk_worldrec_attach(rec, b);
	}
	int status = OYK_EXIT_OK;
	if (roster && place_roster(b, roster, (int)residents, &status)) {
		oyk_worldrec_close(rec);
		oyk_biosphere_free(b);
		oyk_sustain_free(sus);
		oyk_source_free(src);
		return OYK_EXIT_FAILURE;
	}
	struct oyk_control_opts co = {
		.b = b, .answer = control_answer, .reject = control_reject,
		.stopped = control_stopped, .ctx = &o,
	};
	struct oyk_control *ctl = oyk_control_new(&co);
	if (!ctl) {
		fprintf(stderr, "%s: out of memory\n", argv0);
		oyk_worldrec_close(rec);
		oyk_biosphere_free(b);
		oyk_sustain_free(sus);
		oyk_source_free(src);
		return OYK_EXIT_FAILURE;
	}
	int failed = run_world(&A, b, ctl, rec, &o, &rec_failed);
	/* stopped by a signal: the last lines get a second to be taken, not
	 * for ever (a reader that stopped reading would hold the World) */
	if (stopping)
		alarm(1);
	if (!o.failed && fflush(stdout) == EOF)
		write_failed(&o);
	alarm(0);
	/* however the World stopped, those alive are written as stopped */
	if (rec && oyk_worldrec_stop(rec, err, sizeof err)) {
		fprintf(stderr, "%s: %s: recording stopped\n", argv0, err);
		rec_failed = 1;
	}
	oyk_worldrec_close(rec);
	int rejected = oyk_control_rejected(ctl);
	oyk_control_free(ctl);
	oyk_biosphere_free(b);
	oyk_sustain_free(sus);
	oyk_source_free(src);
	/* a failed write stops the World from inside too ("event not
	 * written"): what matters is why it failed */
	if (o.failed)
		return o.closed ? status : OYK_EXIT_FAILURE;
	if (failed)
		return failed;
	if (rec_failed)
		return OYK_EXIT_FAILURE;
	if (rejected)
		status = OYK_EXIT_REJECTED;
	return status;
}
