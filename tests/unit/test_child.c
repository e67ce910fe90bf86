/* child: /bin/sh children supervised — lines, back-off, holding, stdin,
 * restart, stop (killed after the grace), their own process group. */
#include <errno.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "helpers.h"

#define MAX_LINES 32
#define MAX_RUNS 16

/* What the callbacks saw. */
struct rec {
	pthread_mutex_t mu;
	char *argv[4];
	char lines[MAX_LINES][128];
	size_t lens[MAX_LINES];
	int all_a[MAX_LINES]; /* the line was all 'a' */
	int n_lines;
	int starts, ends; /* state(1), state(0) */
	double started_at[MAX_RUNS];
	int status[MAX_RUNS];
	char logs[8][400];
	int n_logs;
	atomic_int allow;  /* what may_start answers */
	atomic_int asked;  /* how often it was asked */
};

static double mono(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return t.tv_sec + t.tv_nsec * 1e-9;
}

static void nap(double s)
{
	struct timespec ts = { (time_t)s, (long)((s - (time_t)s) * 1e9) };
	nanosleep(&ts, NULL);
}

static char *const *args(void *ctx)
{
	return ((struct rec *)ctx)->argv;
}

static void on_line(void *ctx, const char *line, size_t len)
{
	struct rec *r = ctx;
	pthread_mutex_lock(&r->mu);
	if (r->n_lines < MAX_LINES) {
		int k = r->n_lines++;
		snprintf(r->lines[k], sizeof r->lines[k], "%.*s", (int)len, line);
		r->lens[k] = len;
		r->all_a[k] = len > 0 && strspn(line, "a") == len &&
			      line[len] == '\0';
	}
	pthread_mutex_unlock(&r->mu);
}

static void on_state(void *ctx, int running, int status)
{
	struct rec *r = ctx;
	pthread_mutex_lock(&r->mu);
	if (running) {
		if (r->starts < MAX_RUNS)
			r->started_at[r->starts] = mono();
		r->starts++;
	} else {
		if (r->ends < MAX_RUNS)
			r->status[r->ends] = status;
		r->ends++;
	}
	pthread_mutex_unlock(&r->mu);
}

static void on_log(void *ctx, const char *msg)
{
	struct rec *r = ctx;
	pthread_mutex_lock(&r->mu);
	if (r->n_logs < 8)
		snprintf(r->logs[r->n_logs++], sizeof r->logs[0], "%s", msg);
	pthread_mutex_unlock(&r->mu);
}

static int may_start(void *ctx)
{
	struct rec *r = ctx;
	atomic_fetch_add(&r->asked, 1);
	return atomic_load(&r->allow);
}

static struct rec *rec_new(const char *script)
{
	struct rec *r = calloc(1, sizeof *r);
	assert_non_null(r);
	pthread_mutex_init(&r->mu, NULL);
	r->argv[0] = "sh";
	r->argv[1] = "-c";
	r->argv[2] = (char *)script;
	r->argv[3] = NULL;
	atomic_store(&r->allow, 1);
	return r;
}

static void rec_free(struct rec *r)
{
	pthread_mutex_destroy(&r->mu);
	free(r);
}

static struct oyk_child_opts opts_for(struct rec *r, double backoff_min,
				      double backoff_max)
{
	struct oyk_child_opts o = {
		.name = "t", .args = args, .line = on_line, .state = on_state,
		.log = on_log, .ctx = r, .backoff_min = backoff_min,
		.backoff_max = backoff_max,
	};
	return o;
}

static struct oyk_child *start(const struct oyk_child_opts *o)
{
	char err[300] = "";
	struct oyk_child *c = oyk_child_start(o, err, sizeof err);
	if (!c)
		fail_msg("oyk_child_start: %s", err);
	return c;
}

/* Wait until *field (read under the lock) reaches n; 0 on time out. */
static int wait_for(struct rec *r, const int *field, int n, double timeout)
{
	double until = mono() + timeout;
	for (;;) {
		pthread_mutex_lock(&r->mu);
		int v = *field;
		pthread_mutex_unlock(&r->mu);
		if (v >= n)
			return 1;
		if (mono() > until)
			return 0;
		nap(0.005);
	}
}

static int get(struct rec *r, const int *field)
{
	pthread_mutex_lock(&r->mu);
	int v = *field;
	pthread_mutex_unlock(&r->mu);
	return v;
}

/* A process that is gone: no such pid, or a zombie nobody reaps yet. */
static int gone(pid_t pid)
{
	if (kill(pid, 0) && errno == ESRCH)
		return 1;
	char path[64], buf[256];
	snprintf(path, sizeof path, "/proc/%d/stat", (int)pid);
	FILE *f = fopen(path, "r");
	if (!f)
		return 1;
	size_t n = fread(buf, 1, sizeof buf - 1, f);
	fclose(f);
	buf[n] = '\0';
	const char *p = strrchr(buf, ')');
	return p && p[1] == ' ' && p[2] == 'Z';
}

static void lines_reach_the_callback(void **state)
{
	(void)state;
	struct rec *r = rec_new(
		"printf 'one\\ntwo\\n\\n'; head -c 100000 /dev/zero | "
		"tr '\\000' a; printf '\\nthree'; exit 3");
	struct oyk_child_opts o = opts_for(r, 10, 20); /* no restart here */
	struct oyk_child *c = start(&o);
	assert_true(wait_for(r, &r->ends, 1, 2.0));
	assert_int_equal(get(r, &r->n_lines), 4); /* "three" is unfinished */
	assert_string_equal(r->lines[0], "one");
	assert_int_equal(r->lens[0], 3);
	assert_string_equal(r->lines[1], "two");
	assert_string_equal(r->lines[2], "");
	assert_int_equal(r->lens[2], 0);
	assert_int_equal(r->lens[3], 100000); /* across many reads */
	assert_true(r->all_a[3]);
	assert_int_equal(r->starts, 1);
	assert_true(WIFEXITED(r->status[0]) && WEXITSTATUS(r->status[0]) == 3);
	assert_int_equal(oyk_child_starts(c), 1);
	assert_int_equal(oyk_child_running(c), 0);
	assert_true(wait_for(r, &r->n_logs, 1, 1.0));
	assert_string_equal(r->logs[0], "t: 'sh' exited with status 3");
	double t0 = mono();
	oyk_child_stop(c, SIGTERM, 1.0); /* in its back-off: at once */
	assert_true(mono() - t0 < 0.5);
	assert_int_equal(r->starts, 1);
	rec_free(r);
	oyk_child_stop(NULL, SIGTERM, 1.0);
}

static void restarted_with_backoff(void **state)
{
	(void)state;
	struct rec *r = rec_new("echo hi; exit 1");
	struct oyk_child_opts o = opts_for(r, 0.05, 0.2);
	struct oyk_child *c = start(&o);
	assert_true(wait_for(r, &r->starts, 5, 3.0));
	/* waits of 0.05, 0.1, 0.2 and 0.2 (doubling, capped) between them */
	const double want[4] = { 0.05, 0.1, 0.2, 0.2 };
	for (int k = 0; k < 4; k++) {
		double gap = r->started_at[k + 1] - r->started_at[k];
		if (gap < want[k] - 0.005 || gap > want[k] + 0.15)
			fail_msg("start %d came %.3f s after start %d, expected "
				 "%.2f s", k + 1, gap, k, want[k]);
	}
	assert_true(oyk_child_starts(c) >= 5);
	assert_true(get(r, &r->n_lines) >= 4);
	assert_string_equal(r->lines[0], "hi");
	assert_true(WIFEXITED(r->status[0]) && WEXITSTATUS(r->status[0]) == 1);
	assert_string_equal(r->logs[0], "t: 'sh' exited with status 1");
	oyk_child_stop(c, SIGTERM, 1.0);
	rec_free(r);
}

static void may_start_holds_until_wake(void **state)
{
	(void)state;
	struct rec *r = rec_new("echo up; exec sleep 30");
	atomic_store(&r->allow, 0);
	struct oyk_child_opts o = opts_for(r, 0.05, 0.1);
	o.may_start = may_start;
	struct oyk_child *c = start(&o);
	nap(0.2);
	assert_true(atomic_load(&r->asked) >= 1);
	assert_int_equal(oyk_child_starts(c), 0);
	assert_int_equal(oyk_child_running(c), 0);
	assert_int_equal(oyk_child_signal(c, 0), -1); /* none runs */
	/* allowed now, but nobody said so */
	atomic_store(&r->allow, 1);
	nap(0.15);
	assert_int_equal(oyk_child_starts(c), 0);
	oyk_child_wake(c);
	assert_true(wait_for(r, &r->n_lines, 1, 1.0));
	assert_string_equal(r->lines[0], "up");
	assert_int_equal(oyk_child_starts(c), 1);
	assert_int_equal(oyk_child_running(c), 1);
	assert_int_equal(oyk_child_signal(c, 0), 0);
	/* held again after it ends: no second start */
	atomic_store(&r->allow, 0);
	assert_int_equal(oyk_child_signal(c, SIGTERM), 0);
	assert_true(wait_for(r, &r->ends, 1, 1.0));
	assert_true(WIFSIGNALED(r->status[0]) &&
		    WTERMSIG(r->status[0]) == SIGTERM);
	nap(0.3); /* well past the back-off */
	assert_int_equal(oyk_child_starts(c), 1);
	double t0 = mono();
	oyk_child_stop(c, SIGTERM, 5.0); /* held: stops at once */
	assert_true(mono() - t0 < 0.5);
	rec_free(r);
}

static void write_reaches_stdin(void **state)
{
	(void)state;
	struct rec *r = rec_new("read x; echo \"got $x\"; read y; "
				"echo \"got $y\"");
	struct oyk_child_opts o = opts_for(r, 10, 20);
	o.want_stdin = 1;
	struct oyk_child *c = start(&o);
	assert_true(wait_for(r, &r->starts, 1, 1.0));
	assert_int_equal(oyk_child_write(c, "hello\n", 6), 0);
	assert_true(wait_for(r, &r->n_lines, 1, 1.0));
	assert_string_equal(r->lines[0], "got hello");
	assert_int_equal(oyk_child_write(c, "wor", 3), 0);
	assert_int_equal(oyk_child_write(c, "ld\n", 3), 0);
	assert_true(wait_for(r, &r->ends, 1, 1.0));
	assert_int_equal(r->n_lines, 2);
	assert_string_equal(r->lines[1], "got world");
	/* it ended: nobody to write to */
	assert_int_equal(oyk_child_write(c, "more\n", 5), -1);
	oyk_child_stop(c, SIGTERM, 1.0);
	rec_free(r);

	/* without want_stdin: /dev/null, and no writing */
	r = rec_new("if read x; then echo \"got $x\"; else echo eof; fi; "
		    "exec sleep 30");
	o = opts_for(r, 10, 20);
	c = start(&o);
	assert_true(wait_for(r, &r->n_lines, 1, 1.0));
	assert_string_equal(r->lines[0], "eof");
	assert_int_equal(oyk_child_running(c), 1);
	assert_int_equal(oyk_child_write(c, "x\n", 2), -1);
	oyk_child_stop(c, SIGTERM, 1.0);
	assert_true(WIFSIGNALED(r->status[0]) &&
		    WTERMSIG(r->status[0]) == SIGTERM);
	rec_free(r);
}

static void restart_is_at_once(void **state)
{
	(void)state;
	/* a running child: signalled, and started again without the 10 s */
	struct rec *r = rec_new("echo up; exec sleep 30");
	struct oyk_child_opts o = opts_for(r, 10, 20);
	struct oyk_child *c = start(&o);
	assert_true(wait_for(r, &r->n_lines, 1, 1.0));
	double t0 = mono();
	oyk_child_restart(c, SIGTERM);
	assert_true(wait_for(r, &r->n_lines, 2, 1.0));
	assert_true(mono() - t0 < 1.0);
	assert_int_equal(oyk_child_starts(c), 2);
	assert_int_equal(get(r, &r->ends), 1);
	assert_true(WIFSIGNALED(r->status[0]) &&
		    WTERMSIG(r->status[0]) == SIGTERM);
	assert_string_equal(r->lines[1], "up");
	oyk_child_stop(c, SIGTERM, 1.0);
	rec_free(r);

	/* one waiting out its back-off: started at once */
	r = rec_new("echo up; exit 0");
	o = opts_for(r, 10, 20);
	c = start(&o);
	assert_true(wait_for(r, &r->ends, 1, 1.0));
	nap(0.05);
	assert_int_equal(oyk_child_starts(c), 1);
	oyk_child_restart(c, SIGTERM);
	assert_true(wait_for(r, &r->starts, 2, 1.0));
	assert_true(wait_for(r, &r->ends, 2, 1.0));
	oyk_child_stop(c, SIGTERM, 1.0);
	assert_int_equal(r->starts, 2);
	rec_free(r);
}

static void stop_kills_after_the_grace(void **state)
{
	(void)state;
	struct rec *r = rec_new("trap '' TERM; sleep 30 & echo $$ $!; wait");
	struct oyk_child_opts o = opts_for(r, 0.05, 0.1);
	struct oyk_child *c = start(&o);
	assert_true(wait_for(r, &r->n_lines, 1, 1.0));
	int sh = 0, sl = 0;
	assert_int_equal(sscanf(r->lines[0], "%d %d", &sh, &sl), 2);
	/* its own process group, the shell leading it, sleep in it */
	assert_int_equal(getpgid(sh), sh);
	assert_int_equal(getpgid(sl), sh);
	assert_int_not_equal(getpgid(sh), getpgrp());
	double t0 = mono();
	oyk_child_stop(c, SIGTERM, 0.3);
	double took = mono() - t0;
	if (took < 0.29 || took > 1.5)
		fail_msg("oyk_child_stop took %.3f s with a grace of 0.3 s", took);
	assert_int_equal(r->ends, 1);
	assert_int_equal(r->starts, 1); /* not restarted while stopping */
	assert_true(WIFSIGNALED(r->status[0]) &&
		    WTERMSIG(r->status[0]) == SIGKILL);
	assert_true(gone(sh));
	int sleep_gone = 0;
	for (int i = 0; i < 100 && !(sleep_gone = gone(sl)); i++)
		nap(0.01);
	assert_true(sleep_gone); /* the whole group was killed */
	rec_free(r);
}

static void cannot_exec_is_an_exit_127(void **state)
{
	(void)state;
	struct rec *r = rec_new("");
	r->argv[0] = "/nonexistent/oyk-nothing";
	r->argv[1] = NULL;
	struct oyk_child_opts o = opts_for(r, 10, 20);
	struct oyk_child *c = start(&o);
	assert_true(wait_for(r, &r->ends, 1, 1.0));
	assert_true(WIFEXITED(r->status[0]) &&
		    WEXITSTATUS(r->status[0]) == 127);
	assert_true(wait_for(r, &r->n_logs, 1, 1.0));
	assert_string_equal(r->logs[0],
			    "t: '/nonexistent/oyk-nothing' exited with status 127");
	oyk_child_stop(c, SIGTERM, 1.0);
	rec_free(r);
}

/* A child that never reads its stdin: writes are queued, never wait, and
 * are refused (-2) once queue_max is reached; the queue is dropped with
 * the child. */
static void write_never_waits(void **state)
{
	(void)state;
	struct rec *r = rec_new("echo up; exec sleep 30");
	struct oyk_child_opts o = opts_for(r, 10, 20);
	o.want_stdin = 1;
	o.queue_max = 256 * 1024;
	struct oyk_child *c = start(&o);
	assert_true(wait_for(r, &r->n_lines, 1, 2.0));
	static char line[4096];
	memset(line, 'x', sizeof line - 1);
	line[sizeof line - 1] = '\n';
	double t0 = mono();
	int queued = 0, full = 0;
	/* 4 MB against a 64 kB pipe and a 256 kB queue */
	for (int i = 0; i < 1000; i++) {
		int rc = oyk_child_write(c, line, sizeof line);
		if (rc == 0)
			queued++;
		else if (rc == -2)
			full++;
		else
			fail_msg("oyk_child_write gave %d", rc);
	}
	double took = mono() - t0;
	if (took > 0.5)
		fail_msg("1000 writes to a child that does not read took %.3f s",
			 took);
	assert_true(full > 0);
	/* what the pipe and the queue hold, no more */
	assert_true(queued <= (int)((o.queue_max + 65536 * 2) / sizeof line) + 1);
	long refused;
	assert_true(oyk_child_queued(c, &refused) <= o.queue_max);
	assert_int_equal(refused, full);
	oyk_child_stop(c, SIGTERM, 1.0); /* does not hang on the full pipe */
	rec_free(r);
}

/* A process that left the child's group (setsid) and holds its stdin and
 * stdout without reading: a stop with the pipe full still ends at the
 * grace, and the child is reaped though its stdout never closes. */
static void stop_does_not_wait_for_an_escaped_grandchild(void **state)
{
	(void)state;
	struct rec *r = rec_new("setsid sleep 8 & echo $!; exec sleep 30");
	struct oyk_child_opts o = opts_for(r, 10, 20);
	o.want_stdin = 1;
	o.queue_max = 256 * 1024;
	struct oyk_child *c = start(&o);
	assert_true(wait_for(r, &r->n_lines, 1, 2.0));
	pthread_mutex_lock(&r->mu);
	pid_t escaped = (pid_t)atol(r->lines[0]);
	pthread_mutex_unlock(&r->mu);
	assert_true(escaped > 0);
	static char line[4096];
	memset(line, 'y', sizeof line - 1);
	line[sizeof line - 1] = '\n';
	for (int i = 0; i < 100; i++) /* 400 kB: the pipe full, the writer in it */
		oyk_child_write(c, line, sizeof line);
	nap(0.2);
	double t0 = mono();
	oyk_child_stop(c, SIGTERM, 0.5);
	double took = mono() - t0;
	kill(escaped, SIGKILL);
	if (took > 2.5)
		fail_msg("the stop took %.2f s: it waited for the escaped "
			 "process", took);
	rec_free(r);
}

/* A server killed with SIGKILL takes its children with it. */
static void child_dies_with_its_server(void **state)
{
	(void)state;
	int p[2];
	assert_int_equal(pipe(p), 0);
	pid_t server = fork();
	assert_true(server >= 0);
	if (server == 0) {
		close(p[0]);
		struct rec *r = rec_new("echo $$; exec sleep 30");
		struct oyk_child_opts o = opts_for(r, 10, 20);
		struct oyk_child *c = start(&o);
		if (!wait_for(r, &r->n_lines, 1, 2.0))
			_exit(1);
		(void)c;
		dprintf(p[1], "%s\n", r->lines[0]);
		for (;;)
			pause();
	}
	close(p[1]);
	char buf[32] = "";
	ssize_t n = read(p[0], buf, sizeof buf - 1);
	close(p[0]);
	assert_true(n > 0);
	pid_t kid = (pid_t)atol(buf);
	assert_true(kid > 0);
	assert_int_equal(kill(kid, 0), 0);
	kill(server, SIGKILL);
	waitpid(server, NULL, 0);
	int dead = 0;
	for (int i = 0; i < 200 && !dead; i++) {
		dead = gone(kid);
		if (!dead)
			nap(0.01);
	}
	if (!dead)
		kill(kid, SIGKILL);
	assert_true(dead);
}

int main(void)
{
	/* a child gone while written to must not end the tests */
	signal(SIGPIPE, SIG_IGN);
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(lines_reach_the_callback),
		cmocka_unit_test(restarted_with_backoff),
		cmocka_unit_test(may_start_holds_until_wake),
		cmocka_unit_test(write_reaches_stdin),
		cmocka_unit_test(restart_is_at_once),
		cmocka_unit_test(stop_kills_after_the_grace),
		cmocka_unit_test(cannot_exec_is_an_exit_127),
		cmocka_unit_test(write_never_waits),
		cmocka_unit_test(child_dies_with_its_server),
		cmocka_unit_test(stop_does_not_wait_for_an_escaped_grandchild),
	};
	return cmocka_run_group_tests_name("child", tests, NULL, NULL);
}
