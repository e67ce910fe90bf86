/* oyk-mjcf — the MuJoCo model (MJCF XML) of a genome, or of a world. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "oyk.h"
#include "tool.h"

static const char *argv0 = "oyk-mjcf";

static const char usage[] =
	"usage: oyk-mjcf [--world] [--seed S] [--density KG_M3] [FILE]\n"
	"\n"
	"Read genomes (JSON Lines) from FILE or stdin and write MJCF XML to\n"
	"stdout: the model of the one genome, byte for byte what oyk-eval\n"
	"compiles; with --world, every genome in one model, creature i with\n"
	"each name prefixed c{i}_ at a random spawn pose.\n"
	"\n"
	"  -w, --world    one model of all input genomes (at most 64)\n"
	"  -s, --seed S   seed the spawn poses of --world (default: the OS)\n"
	"      --density KG_M3  every creature geom's density, in [10, 10000]\n"
	"                 (default 100)\n"
	"  -h, --help     show this help\n"
	"  -V, --version  show the version\n"
	"\n"
	"Exit status: 0 success, 1 failure (no genome at all included), 2\n"
	"usage error, 3 some records were rejected (the model holds the\n"
	"others).\n";

int main(int argc, char **argv)
{
	static const struct option opts[] = {
		{ "world", no_argument, NULL, 'w' },
		{ "seed", required_argument, NULL, 's' },
		{ "density", required_argument, NULL, 'p' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	int world = 0, seeded = 0, c;
	uint64_t seed = 0;
	double density = OYK_DENSITY;
	char err[512];

	while ((c = getopt_long(argc, argv, "ws:hV", opts, NULL)) != -1) {
		switch (c) {
		case 'w':
			world = 1;
			break;
		case 's':
			if (oyk_parse_seed(optarg, &seed, "--seed", err,
					   sizeof err))
				goto bad;
			seeded = 1;
			break;
		case 'p':
			if (oyk_parse_real(optarg, OYK_DENSITY_MIN,
					   OYK_DENSITY_MAX, &density,
					   "--density", err, sizeof err))
				goto bad;
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
	}
	if (seeded && !world) {
		snprintf(err, sizeof err, "--seed needs --world");
		goto bad;
	}
	const char *name;
	FILE *in;
	int bad_input = tool_input(argc, argv, optind, argv0, &in, &name);
	if (bad_input >= 0)
		return bad_input;

	static struct oyk_genome g[OYK_WORLD_MAX];
	int n = 0, status = OYK_EXIT_OK, rc;
	struct oyk_lines lines;
	struct oyk_genome tmp;
	oyk_lines_init(&lines, in, name);
	while ((rc = oyk_genome_next(&lines, &tmp, NULL, err, sizeof err))) {
		if (rc < 0)
			break;
		if (rc == 2) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			status = OYK_EXIT_REJECTED;
		} else if (n >= (world ? OYK_WORLD_MAX : 1)) {
			fprintf(stderr, "%s: %s:%ld: %s\n", argv0, name,
				lines.lineno,
				world ? "more than 64 genomes in one world"
				      : "one genome only without --world");
			status = OYK_EXIT_REJECTED;
		} else {
			g[n++] = tmp;
		}
	}
	if (rc < 0) {
		fprintf(stderr, "%s: %s: read error: %m\n", argv0, name);
		status = OYK_EXIT_FAILURE;
	}
	oyk_lines_free(&lines);
	if (in != stdin)
		fclose(in);
	if (status == OYK_EXIT_FAILURE)
		return status;
	if (n == 0) {
		fprintf(stderr, "%s: %s: no %sgenome\n", argv0, name,
			status ? "valid " : "");
		return status ? status : OYK_EXIT_FAILURE;
	}

	struct oyk_buf out = OYK_BUF_INIT;
	if (world) {
		struct oyk_rng rng;
		struct oyk_pose poses[OYK_WORLD_MAX];
		if (seeded)
			oyk_rng_seed(&rng, seed);
		else if (oyk_rng_seed_os(&rng, err, sizeof err)) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			return OYK_EXIT_FAILURE;
		}
		double rho[OYK_WORLD_MAX];
		for (int i = 0; i < n; i++) {
			oyk_pose_random(&poses[i], &rng);
			rho[i] = density;
		}
		oyk_mjcf_world(&out, g, poses, rho, n);
	} else {
		oyk_mjcf_creature(&out, g, density);
	}
	int werr = fwrite(out.data, 1, out.len, stdout) != out.len;
	oyk_buf_free(&out);
	if (werr || fflush(stdout) || ferror(stdout)) {
		tool_stdout_failed(argv0, 0);
		return OYK_EXIT_FAILURE;
	}
	return status;
bad:
	return tool_usage_error(argv0, err);
}
