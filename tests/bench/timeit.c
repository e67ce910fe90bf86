/* timeit — wall time of one command run as a whole process.
 *
 * usage: timeit [-o OUT] IN CMD ARGS...
 *
 * Runs CMD with stdin from IN and stdout to OUT (default /dev/null) and
 * prints "WALL:OTHER": its wall time in seconds (the shell has no clock
 * finer than a second, GNU time's is 10 ms) and the CPU that processes
 * other than CMD used meanwhile, as a fraction of one CPU (from
 * /proc/stat; 0 when unreadable), which tells a busy machine. Exits 1
 * (with the reason on stderr) when CMD cannot run or does not exit 0. */
#include <stdio.h>
#include <string.h>

#include "spawn.h"

int main(int argc, char **argv)
{
	const char *out = NULL;
	int i = 1;
	if (argc > 2 && !strcmp(argv[1], "-o")) {
		out = argv[2];
		i = 3;
	}
	if (argc - i < 2) {
		fprintf(stderr, "usage: timeit [-o OUT] IN CMD ARGS...\n");
		return 2;
	}
	char err[512];
	double wall;
	struct rusage ru;
	double busy0 = bench_machine_busy(), cpu0 = bench_self_cpu();
	if (bench_spawn(argv + i + 1, argv[i], out, &wall, &ru, err,
			sizeof err)) {
		fprintf(stderr, "timeit: %s\n", err);
		return 1;
	}
	double busy = bench_machine_busy() - busy0;
	double own = bench_tv(&ru.ru_utime) + bench_tv(&ru.ru_stime) +
		     (bench_self_cpu() - cpu0);
	double other = busy0 < 0 ? 0 : (busy - own) / wall;
	printf("%.6f:%.3f\n", wall, other > 0 ? other : 0.0);
	return 0;
}
