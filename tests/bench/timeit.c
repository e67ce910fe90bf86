/* timeit — wall time of one command run as a whole process.
 *
 * usage: timeit [-o OUT] IN CMD ARGS...
 *
 * Runs CMD with stdin from IN and stdout to OUT (default /dev/null) and
 * prints its wall time in seconds, "%.6f", on a line of its own: the shell
 * has no clock finer than a second, GNU time's is 10 ms. Exits 1 (with the
 * reason on stderr) when CMD cannot run or does not exit 0. */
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
	if (bench_spawn(argv + i + 1, argv[i], out, &wall, &ru, err,
			sizeof err)) {
		fprintf(stderr, "timeit: %s\n", err);
		return 1;
	}
	printf("%.6f\n", wall);
	return 0;
}
