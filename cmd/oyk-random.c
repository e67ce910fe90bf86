/* oyk-random — random founder genomes as JSON Lines. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>

#include "oyk.h"
#include "tool.h"

static const char *argv0 = "oyk-random";

static const char usage[] =
	"usage: oyk-random [-n N] [--seed S] [--segments K]\n"
	"\n"
	"Write N random founder genomes (parent_id null, generation 0) to\n"
	"stdout, one JSON object per line.\n"
	"\n"
	"  -n, --count N     how many founders (default 1)\n"
	"  -s, --seed S      seed the generator: the same S gives the same\n"
	"                    bytes, ids included (default: from the OS)\n"
	"  -k, --segments K  every founder gets K segments, 3 to 6\n"
	"                    (default: uniform in 3 to 6)\n"
	"  -h, --help        show this help\n"
	"  -V, --version     show the version\n"
	"\n"
	"Exit status: 0 success, 1 failure (a failed write included), 2 usage\n"
	"error.\n";

int main(int argc, char **argv)
{
	static const struct option opts[] = {
		{ "count", required_argument, NULL, 'n' },
		{ "seed", required_argument, NULL, 's' },
		{ "segments", required_argument, NULL, 'k' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	long count = 1, segments = 0;
	uint64_t seed = 0;
	int seeded = 0, c;
	char err[256];

	while ((c = getopt_long(argc, argv, "n:s:k:hV", opts, NULL)) != -1) {
		switch (c) {
		case 'n':
			if (oyk_parse_long(optarg, 0, 100000000, &count, "-n",
					   err, sizeof err))
				goto bad;
			break;
		case 's':
			if (oyk_parse_seed(optarg, &seed, "--seed", err,
					   sizeof err))
				goto bad;
			seeded = 1;
			break;
		case 'k':
			if (oyk_parse_long(optarg, OYK_SEG_MIN, OYK_SEG_MAX,
					   &segments, "--segments", err,
					   sizeof err))
				goto bad;
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
	}
	if (optind < argc) {
		snprintf(err, sizeof err, "unexpected argument '%s'",
			 argv[optind]);
		goto bad;
	}

	/* Two streams from one seed: genomes and ids, so that a founder's
	 * body and brain do not depend on how its id was made. */
	struct oyk_rng rng, id_rng, *idp = NULL;
	if (seeded) {
		oyk_rng_seed_stream(&rng, seed, "oyk-random");
		oyk_rng_seed_stream(&id_rng, seed, "oyk-random ids");
		idp = &id_rng;
	} else if (oyk_rng_seed_os(&rng, err, sizeof err)) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	struct oyk_buf out = OYK_BUF_INIT;
	for (long i = 0; i < count; i++) {
		struct oyk_genome g;
		if (oyk_genome_random(&g, &rng, (int)segments, idp, err,
				      sizeof err)) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			oyk_buf_free(&out);
			return OYK_EXIT_FAILURE;
		}
		oyk_buf_reset(&out);
		oyk_genome_print(&out, &g, NULL);
		if (oyk_write_line(stdout, &out))
			break;
	}
	oyk_buf_free(&out);
	if (fflush(stdout) || ferror(stdout)) {
		tool_stdout_failed(argv0, 0);
		return OYK_EXIT_FAILURE;
	}
	return OYK_EXIT_OK;
bad:
	return tool_usage_error(argv0, err);
}
