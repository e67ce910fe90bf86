/* oyk-mutate — mutated children of the genomes on stdin. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "oyk.h"
#include "tool.h"

static const char *argv0 = "oyk-mutate";

static const char usage[] =
	"usage: oyk-mutate [-n K] [--seed S] [FILE]\n"
	"\n"
	"Read genomes (JSON Lines) from FILE or stdin and write K mutated\n"
	"children of each, in input order. A child gets a new id, parent_id\n"
	"set to its parent's id, generation + 1, and no fitness; every\n"
	"mutation operator of the evolution applies.\n"
	"\n"
	"  -n, --children K  children per input genome (default 1)\n"
	"  -s, --seed S      seed the generator: the same S and input give\n"
	"                    the same bytes, ids included (default: the OS)\n"
	"  -h, --help        show this help\n"
	"  -V, --version     show the version\n"
	"\n"
	"Exit status: 0 success, 1 failure, 2 usage error, 3 some records\n"
	"were rejected (the others were still written).\n";

int main(int argc, char **argv)
{
	static const struct option opts[] = {
		{ "children", required_argument, NULL, 'n' },
		{ "seed", required_argument, NULL, 's' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	long children = 1;
	uint64_t seed = 0;
	int seeded = 0, c;
	char err[512];

	while ((c = getopt_long(argc, argv, "n:s:hV", opts, NULL)) != -1) {
		switch (c) {
		case 'n':
			if (oyk_parse_long(optarg, 0, 1000000, &children, "-n",
					   err, sizeof err))
				goto bad;
			break;
		case 's':
			if (oyk_parse_seed(optarg, &seed, "--seed", err,
					   sizeof err))
				goto bad;
			seeded = 1;
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
	}
	const char *name;
	FILE *in;
	int bad_input = tool_input(argc, argv, optind, argv0, &in, &name);
	if (bad_input >= 0)
		return bad_input;

	struct oyk_rng rng, id_rng, *idp = NULL;
	if (seeded) {
		oyk_rng_seed_stream(&rng, seed, "oyk-mutate");
		oyk_rng_seed_stream(&id_rng, seed, "oyk-mutate ids");
		idp = &id_rng;
	} else if (oyk_rng_seed_os(&rng, err, sizeof err)) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}

	int status = OYK_EXIT_OK, rc;
	struct oyk_lines lines;
	struct oyk_buf out = OYK_BUF_INIT;
	struct oyk_genome parent, child;
	oyk_lines_init(&lines, in, name);
	while ((rc = oyk_genome_next(&lines, &parent, NULL, err, sizeof err))) {
		if (rc < 0)
			break;
		if (rc == 2) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			status = OYK_EXIT_REJECTED;
			continue;
		}
		for (long k = 0; k < children; k++) {
			if (oyk_genome_mutate(&child, &parent, &rng, idp, err,
					      sizeof err)) {
				fprintf(stderr, "%s: %s:%ld: %s\n", argv0, name,
					lines.lineno, err);
				status = OYK_EXIT_REJECTED;
				break;
			}
			oyk_buf_reset(&out);
			oyk_genome_print(&out, &child, NULL);
			if (oyk_write_line(stdout, &out))
				goto write_error;
		}
	}
	if (rc < 0) {
		fprintf(stderr, "%s: %s: read error: %m\n", argv0, name);
		status = OYK_EXIT_FAILURE;
	}
	oyk_lines_free(&lines);
	oyk_buf_free(&out);
	if (in != stdin)
		fclose(in);
	if (fflush(stdout) || ferror(stdout)) {
		tool_stdout_failed(argv0, 0);
		return OYK_EXIT_FAILURE;
	}
	return status;
write_error:
	tool_stdout_failed(argv0, 0);
	oyk_lines_free(&lines);
	oyk_buf_free(&out);
	return OYK_EXIT_FAILURE;
bad:
	return tool_usage_error(argv0, err);
}
