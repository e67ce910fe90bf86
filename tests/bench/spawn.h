/* spawn.h — run one command as a whole process and time it, for the
 * benchmarks (bare_loop, timeit). Header-only: each bench .c file is its
 * own program. */
#ifndef OYK_BENCH_SPAWN_H
#define OYK_BENCH_SPAWN_H

#include <errno.h>
#include <fcntl.h>
#include <spawn.h>
#include <stdio.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/time.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

extern char **environ;

/* Seconds of CPU the whole machine spent busy (not idle, not waiting for
 * I/O) since boot, from /proc/stat; -1 when unreadable. Minus what the
 * measured code itself used, it shows whether something else was running
 * during a timing. */
static inline double bench_machine_busy(void)
{
	FILE *f = fopen("/proc/stat", "r");
	if (!f)
		return -1;
	unsigned long long v[8] = { 0 };
	int got = fscanf(f, "cpu %llu %llu %llu %llu %llu %llu %llu %llu",
			 &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6],
			 &v[7]);
	fclose(f);
	if (got < 4)
		return -1;
	unsigned long long busy = 0;
	for (int i = 0; i < 8; i++)
		if (i != 3 && i != 4) /* idle, iowait */
			busy += v[i];
	long hz = sysconf(_SC_CLK_TCK);
	return (double)busy / (double)(hz > 0 ? hz : 100);
}

static inline double bench_tv(const struct timeval *tv)
{
	return (double)tv->tv_sec + (double)tv->tv_usec * 1e-6;
}

/* CPU seconds (user + system) this process has used, all threads. */
static inline double bench_self_cpu(void)
{
	struct rusage ru;
	getrusage(RUSAGE_SELF, &ru);
	return bench_tv(&ru.ru_utime) + bench_tv(&ru.ru_stime);
}

static inline double bench_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* Run argv (argv[0] a path) with stdin from `in` and stdout to `out`
 * (NULL: /dev/null); stderr is kept, so the command's diagnostics show.
 * Fills the wall time from just before the spawn to just after the reap,
 * and the child's rusage. Not its ru_maxrss: posix_spawn starts the child
 * in the caller's address space, and Linux carries that high-water mark
 * across exec, so it reads the caller's RSS when that is larger (measure
 * RSS from a small parent, e.g. GNU time). -1 with a message unless the
 * command ran and exited 0. */
static inline int bench_spawn(char *const argv[], const char *in,
			      const char *out, double *wall,
			      struct rusage *ru, char *err, size_t errsz)
{
	posix_spawn_file_actions_t fa;
	if (posix_spawn_file_actions_init(&fa)) {
		snprintf(err, errsz, "posix_spawn_file_actions_init failed");
		return -1;
	}
	posix_spawn_file_actions_addopen(&fa, 0, in, O_RDONLY, 0);
	posix_spawn_file_actions_addopen(&fa, 1, out ? out : "/dev/null",
					 O_WRONLY | O_CREAT | O_TRUNC, 0644);
	pid_t pid;
	double t0 = bench_now();
	int rc = posix_spawn(&pid, argv[0], &fa, NULL, argv, environ);
	posix_spawn_file_actions_destroy(&fa);
	if (rc) {
		snprintf(err, errsz, "cannot run '%s': %s", argv[0],
			 strerror(rc));
		return -1;
	}
	int status;
	memset(ru, 0, sizeof *ru);
	while (wait4(pid, &status, 0, ru) < 0) {
		if (errno != EINTR) {
			snprintf(err, errsz, "wait4: %s", strerror(errno));
			return -1;
		}
	}
	*wall = bench_now() - t0;
	if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
		if (WIFEXITED(status))
			snprintf(err, errsz, "'%s' exited with status %d",
				 argv[0], WEXITSTATUS(status));
		else
			snprintf(err, errsz, "'%s' was killed by signal %d",
				 argv[0], WTERMSIG(status));
		return -1;
	}
	return 0;
}

#endif /* OYK_BENCH_SPAWN_H */
