/* spawn: a command on pipes, in its own process group, with its
 * environment variable; a command that cannot be executed exits 127. */
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include "helpers.h"

static size_t read_all(int fd, char *buf, size_t cap)
{
	size_t n = 0;
	ssize_t r;
	while (n + 1 < cap && (r = read(fd, buf + n, cap - 1 - n)) > 0)
		n += (size_t)r;
	buf[n] = '\0';
	return n;
}

static int status_of(pid_t pid)
{
	int st = 0;
	assert_int_equal(waitpid(pid, &st, 0), pid);
	return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

static void stdin_stdout_group_and_env(void **state)
{
	(void)state;
	const char *argv[] = { "sh", "-c",
			       "read x; echo \"$x $OYK_T $(ps -o pgid= $$ | tr -d ' ')\"",
			       NULL };
	struct oyk_spawn_opts o = { .argv = argv, .want_stdin = 1,
				    .env_name = "OYK_T", .env_value = "v1" };
	int out = -1, in = -1;
	char err[200], buf[256];
	pid_t pid = oyk_spawn(&o, &out, &in, err, sizeof err);
	assert_true(pid > 0);
	assert_int_equal(write(in, "hello\n", 6), 6);
	close(in);
	read_all(out, buf, sizeof buf);
	close(out);
	char want[128];
	snprintf(want, sizeof want, "hello v1 %d\n", (int)pid);
	assert_string_equal(buf, want); /* its own group: pgid = pid */
	assert_int_equal(status_of(pid), 0);
}

static void stdin_is_dev_null_and_signals_are_open(void **state)
{
	(void)state;
	/* a mask the caller holds is not the command's */
	sigset_t term, old;
	sigemptyset(&term);
	sigaddset(&term, SIGTERM);
	sigprocmask(SIG_BLOCK, &term, &old);
	const char *argv[] = { "sh", "-c", "cat; echo done; exec sleep 10",
			       NULL };
	struct oyk_spawn_opts o = { .argv = argv };
	int out = -1;
	char err[200], buf[64];
	pid_t pid = oyk_spawn(&o, &out, NULL, err, sizeof err);
	sigprocmask(SIG_SETMASK, &old, NULL);
	assert_true(pid > 0);
	size_t n = 0;
	ssize_t r;
	while (n < 5 && (r = read(out, buf + n, sizeof buf - 1 - n)) > 0)
		n += (size_t)r;
	buf[n] = '\0';
	assert_string_equal(buf, "done\n"); /* cat saw the end at once */
	kill(-pid, SIGTERM);
	assert_int_equal(status_of(pid), 128 + SIGTERM);
	close(out);
}

/* what runs (file) and what it calls itself ($0) are apart: the
 * evaluators' /bin/sh is "sh" in its own messages */
static void file_and_its_name(void **state)
{
	(void)state;
	const char *argv[] = { "sh", "-c", "echo $0", NULL };
	struct oyk_spawn_opts o = { .argv = argv, .file = "/bin/sh" };
	int out = -1;
	char err[200], buf[64];
	pid_t pid = oyk_spawn(&o, &out, NULL, err, sizeof err);
	assert_true(pid > 0);
	read_all(out, buf, sizeof buf);
	close(out);
	assert_string_equal(buf, "sh\n");
	assert_int_equal(status_of(pid), 0);
}

static void a_missing_command_exits_127(void **state)
{
	(void)state;
	const char *argv[] = { "oyk-no-such-command-here", NULL };
	struct oyk_spawn_opts o = { .argv = argv };
	int out = -1;
	char err[200], buf[16];
	pid_t pid = oyk_spawn(&o, &out, NULL, err, sizeof err);
	assert_true(pid > 0);
	assert_int_equal(read_all(out, buf, sizeof buf), 0);
	close(out);
	assert_int_equal(status_of(pid), 127);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(stdin_stdout_group_and_env),
		cmocka_unit_test(stdin_is_dev_null_and_signals_are_open),
		cmocka_unit_test(file_and_its_name),
		cmocka_unit_test(a_missing_command_exits_127),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
