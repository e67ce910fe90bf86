/* evalcmd: an outside evaluator that answers, hangs, dies, answers twice,
 * answers garbage, answers late for what an earlier evaluator answered,
 * or leaves a process behind; every wait bounded by the timeout. The
 * fake evaluators are shell scripts over jq: the fitness of genome k is
 * k + 0.5 (its "generation" field carries k). */
#include <signal.h>
#include <time.h>
#include <unistd.h>

#include "helpers.h"

#define N 3

/* A jq filter that answers each genome read. */
#define JQ "jq -c '{id, fitness: (.generation + 0.5)}'"

struct fx {
	char dir[64];
	struct oyk_genome g[N];
	int answered[N];
	struct oyk_buf notes;
	char err[256];
};

static double mono(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return t.tv_sec + t.tv_nsec * 1e-9;
}

static int setup(void **state)
{
	struct fx *f = calloc(1, sizeof *f);
	temp_dir_make(f->dir, "evalcmd");
	for (int k = 0; k < N; k++) {
		fixture_genome(&f->g[k]);
		/* 000...0k: k < 10 */
		memset(f->g[k].id, '0', OYK_ID_LEN);
		f->g[k].id[OYK_ID_LEN - 1] = (char)('0' + k);
		f->g[k].id[OYK_ID_LEN] = '\0';
		f->g[k].generation = k;
	}
	*state = f;
	return 0;
}

static int teardown(void **state)
{
	struct fx *f = *state;
	oyk_buf_free(&f->notes);
	temp_dir_remove(f->dir);
	free(f);
	return 0;
}

static int run(struct fx *f, const char *cmd, double timeout)
{
	oyk_buf_reset(&f->notes);
	f->err[0] = '\0';
	return oyk_evalcmd_run(cmd, 2.5, timeout, f->g, N, f->answered,
			       &f->notes, NULL, f->err, sizeof f->err);
}

static const char *notes(struct fx *f)
{
	return f->notes.data ? f->notes.data : "";
}

/* A process is gone, or a zombie nobody reaps here. */
static int gone(pid_t pid)
{
	char path[64], buf[256];
	snprintf(path, sizeof path, "/proc/%d/stat", (int)pid);
	FILE *p = fopen(path, "r");
	if (!p)
		return 1;
	size_t n = fread(buf, 1, sizeof buf - 1, p);
	fclose(p);
	buf[n] = '\0';
	char *s = strrchr(buf, ')');
	return s && s[1] == ' ' && s[2] == 'Z';
}

static pid_t pid_in(const char *path)
{
	FILE *p = fopen(path, "r");
	int pid = 0;
	if (p) {
		if (fscanf(p, "%d", &pid) != 1)
			pid = 0;
		fclose(p);
	}
	return (pid_t)pid;
}

static void all_answered(void **state)
{
	struct fx *f = *state;
	char cmd[256];
	snprintf(cmd, sizeof cmd, "echo \"$OYK_EVAL_DURATION\" >%s/d; " JQ,
		 f->dir);
	assert_int_equal(run(f, cmd, 10), N);
	for (int k = 0; k < N; k++) {
		assert_int_equal(f->answered[k], 1);
		assert_int_equal(f->g[k].has_fitness, 1);
		assert_true(f->g[k].fitness == k + 0.5);
	}
	assert_string_equal(notes(f), "");
	char path[96], d[16] = "";
	snprintf(path, sizeof path, "%s/d", f->dir);
	FILE *p = fopen(path, "r");
	assert_non_null(p);
	assert_non_null(fgets(d, sizeof d, p));
	fclose(p);
	assert_string_equal(d, "2.5\n");
}

/* A hung evaluator is killed at the timeout, its whole group with it. */
static void hang_is_killed_at_the_timeout(void **state)
{
	struct fx *f = *state;
	char cmd[256];
	snprintf(cmd, sizeof cmd, "sleep 30 & echo $! >%s/pid; wait", f->dir);
	double t0 = mono();
	assert_int_equal(run(f, cmd, 0.5), 0);
	double took = mono() - t0;
	assert_true(took >= 0.5);
	assert_true(took < 4);
	for (int k = 0; k < N; k++)
		assert_int_equal(f->answered[k], 0);
	assert_non_null(strstr(notes(f), "eval-cmd 'sleep 30 & echo"));
	assert_non_null(strstr(notes(f), "' timed out after 0.5 s: killed\n"));
	char path[96];
	snprintf(path, sizeof path, "%s/pid", f->dir);
	pid_t pid = pid_in(path);
	assert_true(pid > 0);
	for (int i = 0; i < 100 && !gone(pid); i++)
		usleep(20000);
	assert_true(gone(pid));
}

/* What came before the hang counts; a stopped (SIGSTOP) evaluator is
 * killed too. */
static void partial_then_stopped(void **state)
{
	struct fx *f = *state;
	assert_int_equal(run(f, "jq -c 'select(.generation != 1) | "
			     "{id, fitness: (.generation + 0.5)}'; "
			     "kill -STOP $$", 1.0), 2);
	assert_int_equal(f->answered[0], 1);
	assert_int_equal(f->answered[1], 0);
	assert_int_equal(f->answered[2], 1);
	assert_true(f->g[2].fitness == 2.5);
	assert_non_null(strstr(notes(f), "timed out after 1.0 s"));
}

/* A dead evaluator: its answers count, its death is noted. */
static void death_is_noted(void **state)
{
	struct fx *f = *state;
	assert_int_equal(run(f, JQ " | head -n 1; kill -9 $$", 10), 1);
	assert_int_equal(f->answered[0], 1);
	assert_int_equal(f->answered[1] + f->answered[2], 0);
	assert_non_null(strstr(notes(f), "was killed by signal 9\n"));
	memset(f->answered, 0, sizeof f->answered);
	assert_int_equal(run(f, "exit 3", 10), 0);
	assert_non_null(strstr(notes(f), "eval-cmd 'exit 3' exited with "
			       "status 3\n"));
}

/* The same answer twice is one answer; two different ones spoil it. */
static void twice(void **state)
{
	struct fx *f = *state;
	char cmd[256];
	snprintf(cmd, sizeof cmd, JQ " | tee %s/a | tac; cat %s/a", f->dir,
		 f->dir);
	assert_int_equal(run(f, cmd, 10), N);
	assert_string_equal(notes(f), "");
	memset(f->answered, 0, sizeof f->answered); /* all asked again */
	snprintf(cmd, sizeof cmd, JQ " | tee %s/a; jq -c 'select(.fitness "
		 "== 1.5) | .fitness += 1' %s/a", f->dir, f->dir);
	assert_int_equal(run(f, cmd, 10), 2);
	assert_int_equal(f->answered[1], 0);
	assert_non_null(strstr(notes(f), "eval-cmd output line 4: "
			       "conflicting answers for "
			       "00000000000000000000000000000001\n"));
}

/* Garbage is noted by line and ignored; the good lines count. */
static void garbage(void **state)
{
	struct fx *f = *state;
	assert_int_equal(run(f, "echo 'not json'; echo '[1]'; "
			     "echo '{\"id\":\"zz\",\"fitness\":1}'; "
			     "echo '{\"fitness\":1}'; echo; " JQ "; "
			     "printf '{\"id\":\"00000000000000000000000000000000\","
			     "\"fitness\":-1}'", 10), 2);
	assert_int_equal(f->answered[0], 0); /* spoiled by the last line */
	const char *s = notes(f);
	assert_non_null(strstr(s, "eval-cmd output line 1: "));
	assert_non_null(strstr(s, "eval-cmd output line 3: an id that was "
			       "not asked for\n"));
	assert_non_null(strstr(s, "eval-cmd output line 4: no \"id\"\n"));
	assert_non_null(strstr(s, "eval-cmd output line 9: no valid "
			       "\"fitness\" (a number >= 0)\n"));
	assert_null(strstr(s, "line 5:"));
}

/* Genomes answered before are not sent; answers for them, late or from
 * a retried evaluator, change nothing. */
static void known_are_kept(void **state)
{
	struct fx *f = *state;
	f->answered[0] = 1;
	f->g[0].fitness = 0.5;
	f->g[0].has_fitness = 1;
	char cmd[512];
	snprintf(cmd, sizeof cmd, "tee %s/in | " JQ "; "
		 "echo '{\"id\":\"00000000000000000000000000000000\","
		 "\"fitness\":0.5}'; "
		 "echo '{\"id\":\"00000000000000000000000000000000\","
		 "\"fitness\":9}'", f->dir);
	assert_int_equal(run(f, cmd, 10), 2);
	assert_int_equal(f->answered[0], 1);
	assert_true(f->g[0].fitness == 0.5);
	assert_int_equal(f->answered[1] + f->answered[2], 2);
	assert_string_equal(notes(f), "eval-cmd output line 4: an answer for "
			    "00000000000000000000000000000000 that differs "
			    "from the one kept\n");
	char path[96];
	snprintf(path, sizeof path, "%s/in", f->dir);
	FILE *p = fopen(path, "r");
	assert_non_null(p);
	int lines = 0, c;
	while ((c = fgetc(p)) != EOF)
		lines += c == '\n';
	fclose(p);
	assert_int_equal(lines, 2);
	/* nothing to send: nothing asked, nothing changed */
	assert_int_equal(run(f, JQ, 10), 0);
	assert_string_equal(notes(f), "");
}

/* An evaluator that has answered everything but does not exit is ended
 * after a few seconds, without a note, and without a timeout. */
static void done_but_lingering(void **state)
{
	struct fx *f = *state;
	double t0 = mono();
	assert_int_equal(run(f, JQ "; sleep 30", 0), N);
	double took = mono() - t0;
	assert_true(took < 10);
	assert_string_equal(notes(f), "");
}

/* A process outside the group holding the output open: the wait for it
 * is bounded too. */
static void escaped_holder(void **state)
{
	struct fx *f = *state;
	char cmd[256];
	snprintf(cmd, sizeof cmd, "setsid sleep 30 & echo $! >%s/pid; sleep 30",
		 f->dir);
	double t0 = mono();
	assert_int_equal(run(f, cmd, 0.5), 0);
	assert_true(mono() - t0 < 5);
	char path[96];
	snprintf(path, sizeof path, "%s/pid", f->dir);
	pid_t pid = pid_in(path);
	if (pid > 0)
		kill(pid, SIGKILL);
}

/* A second stop request ends the command at once. */
static void stop_kills(void **state)
{
	struct fx *f = *state;
	volatile int stop = 2;
	double t0 = mono();
	int n = oyk_evalcmd_run("sleep 30", 1, 0, f->g, N, f->answered,
				&f->notes, &stop, f->err, sizeof f->err);
	assert_int_equal(n, 0);
	assert_true(mono() - t0 < 4);
	assert_null(strstr(notes(f), "timed out"));
}

int main(void)
{
	signal(SIGPIPE, SIG_IGN); /* as the caller must */
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup_teardown(all_answered, setup, teardown),
		cmocka_unit_test_setup_teardown(hang_is_killed_at_the_timeout,
						setup, teardown),
		cmocka_unit_test_setup_teardown(partial_then_stopped, setup,
						teardown),
		cmocka_unit_test_setup_teardown(death_is_noted, setup, teardown),
		cmocka_unit_test_setup_teardown(twice, setup, teardown),
		cmocka_unit_test_setup_teardown(garbage, setup, teardown),
		cmocka_unit_test_setup_teardown(known_are_kept, setup, teardown),
		cmocka_unit_test_setup_teardown(done_but_lingering, setup,
						teardown),
		cmocka_unit_test_setup_teardown(escaped_holder, setup, teardown),
		cmocka_unit_test_setup_teardown(stop_kills, setup, teardown),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
