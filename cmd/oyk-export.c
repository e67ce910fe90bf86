/* oyk-export — a table of the record as JSON Lines, CSV or Parquet, the
 * trajectories as a Minari dataset, or the dataset card. */
#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "oyk.h"
#include "tool.h"

static const char *argv0 = "oyk-export";

static const char usage[] =
	"usage: oyk-export --db PATH --table TABLE [--format FORMAT] [-o FILE]\n"
	"                  [--force] [--run ID] [--generation MIN:MAX] [--fitness MIN:MAX]\n"
	"                  [--lineage LABEL] [--genome ID] [--joints N]\n"
	"       oyk-export --db PATH --format minari -o DIR [--dataset-id ID]\n"
	"                  [--force] [--run ID] [--generation MIN:MAX]\n"
	"                  [--fitness MIN:MAX] [--lineage LABEL] [--genome ID]\n"
	"                  [--joints N]\n"
	"       oyk-export --db PATH --card [-o FILE [--force]]\n"
	"       oyk-export --db PATH --plot generations [--run ID]... [-o FILE.svg\n"
	"                  [--force]]\n"
	"\n"
	"Write one table of the record, read in one snapshot while oyk-evolve\n"
	"may go on writing, to stdout or FILE, in constant memory: genomes\n"
	"(the flat columns, the lineage label and the genome), generations,\n"
	"populations, lineage (one row per genome with its parent, root, label\n"
	"and depth), runs, trajectories (one row per recorded sample) or\n"
	"sustain (the World's measures of how far a gait goes past its\n"
	"evaluation: sustained_distance, oyk-eval --sustain); or,\n"
	"with --format minari, the recorded trajectories of one joint count as\n"
	"the Minari dataset DIR/ID (HDF5), printing its path; or, with --card,\n"
	"the dataset card (Markdown); or, with --plot generations, the figure\n"
	"(SVG) of best and mean fitness and lineages alive per generation of\n"
	"up to 4 runs overlaid (the newest 4, or each --run given).\n"
	"\n"
	"  -d, --db PATH          the record (default: $OYK_DB)\n"
	"  -t, --table TABLE      genomes, generations, populations, lineage,\n"
	"                         runs, trajectories, sustain\n"
	"  -f, --format FORMAT    jsonl (default), csv or parquet; minari (no\n"
	"                         --table: the trajectories as a Minari dataset);\n"
	"                         newick (--table lineage: each run's family\n"
	"                         tree, one line per run; only --run filters)\n"
	"  -o, --output FILE      write FILE (whole or not at all) instead of\n"
	"                         stdout; an existing FILE only if it is an\n"
	"                         oyk-export output (or empty); minari: the\n"
	"                         folder DIR the dataset goes in (required)\n"
	"  -r, --run ID           rows of that run only\n"
	"  -g, --generation MIN:MAX  rows of those generations (either side\n"
	"                         may be left empty)\n"
	"  -F, --fitness MIN:MAX  rows of that fitness (genomes, populations,\n"
	"                         trajectories, sustain, minari)\n"
	"  -l, --lineage LABEL    rows of that lineage (genomes, lineage,\n"
	"                         trajectories, sustain, minari)\n"
	"      --genome ID        rows of that genome (genomes, trajectories,\n"
	"                         sustain, minari)\n"
	"      --joints N         rows of creatures with N joints (genomes,\n"
	"                         trajectories, sustain, minari: the\n"
	"                         dataset's; needed when the trajectories\n"
	"                         have several counts)\n"
	"      --dataset-id ID    minari: the dataset id, (NAMESPACE/)NAME-vN\n"
	"                         (default: oykos/lab-j<N>-v0)\n"
	"      --force            replace an existing FILE that is not an\n"
	"                         oyk-export output; minari: replace an\n"
	"                         existing DIR/ID\n"
	"  -c, --card             write the dataset card\n"
	"  -p, --plot generations write the runs' curves as SVG; --run may be\n"
	"                         given up to 4 times\n"
	"  -h, --help             show this help\n"
	"  -V, --version          show the version\n"
	"\n"
	"Exit status: 0 success, 1 failure (the record, a write, FILE exists\n"
	"and is not an oyk-export output; minari: nothing selected, DIR/ID\n"
	"exists), 2 usage error (a bad filter, one\n"
	"the table does not have; minari: several joint counts and no\n"
	"--joints), 3 damaged trajectories were left out (minari: the rest\n"
	"were written).\n";

/* The temporary FILE while it is being written: a signal removes it. */
static struct oyk_replace tmp;

static void on_signal(int sig)
{
	if (tmp.tmp[0])
		unlink(tmp.tmp);
	signal(sig, SIG_DFL);
	raise(sig);
}

static int write_all(FILE *f, const struct oyk_buf *b)
{
	return b->len && fwrite(b->data, 1, b->len, f) != b->len ? -1 : 0;
}

enum { OPT_GENOME = 256, OPT_JOINTS, OPT_DATASET_ID, OPT_FORCE };

/* --plot generations: the runs' curves, or the newest OYK_CURVES_MAX */
static int plot_generations(struct oyk_db *db, const char *db_path,
			    const int64_t *runs, int n, struct oyk_buf *b,
			    char *err, size_t errsz)
{
	int64_t newest[OYK_CURVES_MAX];
	if (!n) {
		if ((n = oyk_curves_runs(db, newest, OYK_CURVES_MAX, err,
					 errsz)) < 0)
			return -1;
		if (!n)
			return oyk_errf(err, errsz, "'%s' has no run yet", db_path);
		runs = newest;
	}
	struct oyk_curve c[OYK_CURVES_MAX];
	for (int i = 0; i < n; i++)
		if (oyk_curve_load(db, runs[i], &c[i], err, errsz)) {
			while (i--)
				oyk_curve_free(&c[i]);
			return -1;
		}
	const char *base = strrchr(db_path, '/');
	char title[300];
	snprintf(title, sizeof title, "Fitness by generation: %s",
		 base ? base + 1 : db_path);
	oyk_curves_svg(c, n, title, b);
	for (int i = 0; i < n; i++)
		oyk_curve_free(&c[i]);
	return 0;
}

/* "genomes, generations, ..." of the tables the library knows. */
static void table_names(char *out, size_t outsz)
{
	size_t len = 0;
	out[0] = '\0';
	for (int i = 0; len < outsz; i++) {
		const char *n = oyk_export_table_name(i);
		if (!strcmp(n, "?"))
			break;
		len += (size_t)snprintf(out + len, outsz - len, "%s%s",
					i ? ", " : "", n);
	}
}

/* ---- --format minari ---- */

static const char *minari_db;
/* set by a signal: the write stops between episodes, leaving nothing,
 * and the signal is raised again */
static volatile int stop_sig;

static void on_stop(int sig)
{
	stop_sig = sig;
}

static void minari_warn(void *ctx, const char *msg)
{
	(void)ctx;
	fprintf(stderr, "%s: '%s': %s\n", argv0, minari_db, msg);
}

static int export_minari(const char *db_path, const char *dir,
			 const char *dataset_id, int force,
			 const struct oyk_export_filter *filter)
{
	char err[600];
	struct oyk_db *db = oyk_db_open(db_path, OYK_DB_READONLY, err, sizeof err);
	if (!db) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	minari_db = db_path;
	struct sigaction sa = { 0 };
	sa.sa_handler = on_stop;
	sa.sa_flags = SA_RESTART;
	sigemptyset(&sa.sa_mask);
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	sigaction(SIGHUP, &sa, NULL);
	signal(SIGPIPE, SIG_IGN);
	struct oyk_minari_opts o = { 0 };
	o.dir = dir;
	o.dataset_id = dataset_id;
	o.force = force;
	o.warn = minari_warn;
	o.stop = &stop_sig;
	struct oyk_minari_report rep;
	int rc = oyk_minari_write(db, filter, &o, &rep, err, sizeof err);
	oyk_db_close(db);
	if (rep.status == OYK_MINARI_STOPPED && stop_sig) {
		signal(stop_sig, SIG_DFL);
		raise(stop_sig);
	}
	if (rc == 0) {
		printf("%s\n", rep.path);
		if (fflush(stdout)) {
			tool_stdout_failed(argv0, 0);
			return OYK_EXIT_FAILURE;
		}
		if (rep.skipped) {
			fprintf(stderr, "%s: '%s': %lld damaged trajector%s left "
				"out; %lld episodes written\n", argv0, db_path,
				(long long)rep.skipped, rep.skipped == 1 ? "y" : "ies",
				(long long)rep.episodes);
			return OYK_EXIT_REJECTED;
		}
		return OYK_EXIT_OK;
	}
	switch (rep.status) {
	case OYK_MINARI_MIXED: {
		char msg[700];
		snprintf(msg, sizeof msg, "%s: choose one with --joints", err);
		return tool_usage_error(argv0, msg);
	}
	case OYK_MINARI_USAGE:
		return tool_usage_error(argv0, err);
	case OYK_MINARI_EXISTS:
		fprintf(stderr, "%s: %s: --force replaces it\n", argv0, err);
		return OYK_EXIT_FAILURE;
	case OYK_MINARI_EMPTY: {
		int filtered = filter->run || filter->has_generation ||
			       filter->has_fitness || filter->lineage ||
			       filter->genome || filter->joints;
		fprintf(stderr, "%s: '%s': %s%s\n", argv0, db_path, err,
			filtered ? "" : " (oyk-evolve --record-trajectories "
					"records them)");
		return OYK_EXIT_FAILURE;
	}
	case OYK_MINARI_DAMAGED:
		fprintf(stderr, "%s: '%s': %s\n", argv0, db_path, err);
		return OYK_EXIT_REJECTED;
	case OYK_MINARI_RECORD:
		/* the record's failures name it; the output's name their path */
		fprintf(stderr, "%s: '%s': %s\n", argv0, db_path, err);
		return OYK_EXIT_FAILURE;
	default:
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
}

/* What the options say. */
struct args {
	const char *db_path, *output, *dataset_id;
	int table, format, card, formatted;
	int minari, newick, force, plot, n_runs;
	int64_t runs[OYK_CURVES_MAX];
	struct oyk_export_filter filter;
};

/* Parse the options into a: -1 to go on, else the exit status (usage
 * said, or --help and --version done). */
static int parse_args(int argc, char **argv, struct args *a)
{
	static const struct option opts[] = {
		{ "db", required_argument, NULL, 'd' },
		{ "table", required_argument, NULL, 't' },
		{ "format", required_argument, NULL, 'f' },
		{ "output", required_argument, NULL, 'o' },
		{ "run", required_argument, NULL, 'r' },
		{ "generation", required_argument, NULL, 'g' },
		{ "fitness", required_argument, NULL, 'F' },
		{ "lineage", required_argument, NULL, 'l' },
		{ "genome", required_argument, NULL, OPT_GENOME },
		{ "joints", required_argument, NULL, OPT_JOINTS },
		{ "dataset-id", required_argument, NULL, OPT_DATASET_ID },
		{ "force", no_argument, NULL, OPT_FORCE },
		{ "card", no_argument, NULL, 'c' },
		{ "plot", required_argument, NULL, 'p' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	*a = (struct args){ .db_path = getenv("OYK_DB"), .table = -1,
			    .format = OYK_FORMAT_JSONL };
	char err[600];
	int c;
	while ((c = getopt_long(argc, argv, "d:t:f:o:r:g:F:l:cp:hV", opts,
				NULL)) != -1) {
		const char *key = NULL;
		switch (c) {
		case 'd':
			a->db_path = optarg;
			break;
		case 't':
			if ((a->table = oyk_export_table_of(optarg)) < 0) {
				char names[200];
				table_names(names, sizeof names);
				snprintf(err, sizeof err, "--table: no table '%s' "
					 "(%s)", optarg, names);
				return tool_usage_error(argv0, err);
			}
			break;
		case 'f':
			a->formatted = 1;
			a->minari = !strcmp(optarg, "minari");
			a->newick = !strcmp(optarg, "newick");
			if (a->minari || a->newick) {
				a->format = OYK_FORMAT_JSONL;
			} else if ((a->format = oyk_export_format_of(optarg)) < 0) {
				snprintf(err, sizeof err, "--format: no format "
					 "'%s' (jsonl, csv, parquet, minari, newick)",
					 optarg);
				return tool_usage_error(argv0, err);
			}
			break;
		case 'o':
			a->output = optarg;
			break;
		case 'r':
			key = "run";
			if (a->n_runs == OYK_CURVES_MAX)
				return tool_usage_error(argv0, "--run: at most 4 "
							"runs in one figure");
			a->runs[a->n_runs++] = strtoll(optarg, NULL, 10);
			break;
		case 'p':
			if (strcmp(optarg, "generations")) {
				snprintf(err, sizeof err, "--plot: no figure '%s' "
					 "(generations)", optarg);
				return tool_usage_error(argv0, err);
			}
			a->plot = 1;
			break;
		case 'g':
			key = "generation";
			break;
		case 'F':
			key = "fitness";
			break;
		case 'l':
			key = "lineage";
			break;
		case OPT_GENOME:
			key = "genome";
			break;
		case OPT_JOINTS:
			key = "joints";
			break;
		case OPT_DATASET_ID:
			a->dataset_id = optarg;
			break;
		case OPT_FORCE:
			a->force = 1;
			break;
		case 'c':
			a->card = 1;
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
		if (key && oyk_export_filter_set(&a->filter, key, optarg, err,
						 sizeof err)) {
			char msg[700];
			snprintf(msg, sizeof msg, "--%s", err);
			return tool_usage_error(argv0, msg);
		}
	}
	if (optind < argc) {
		snprintf(err, sizeof err, "unexpected argument '%s'", argv[optind]);
		return tool_usage_error(argv0, err);
	}
	return -1;
}

/* The options that do not go together: -1 when they do, else the usage
 * error's status (said). */
static int check_args(const struct args *a)
{
	char err[600];
	if (!a->db_path || !*a->db_path)
		return tool_usage_error(argv0, "no record: give --db PATH (or "
					"set OYK_DB)");
	if (a->card && (a->table >= 0 || a->formatted || a->filter.run ||
		     a->filter.has_generation || a->filter.has_fitness ||
		     a->filter.lineage || a->filter.genome || a->filter.joints))
		return tool_usage_error(argv0, "--card takes no table, format "
					"or filter");
	if (a->n_runs > 1 && !a->plot)
		return tool_usage_error(argv0, "--run is given once (several "
					"only with --plot generations)");
	if (a->plot && (a->card || a->table >= 0 || a->formatted || a->filter.has_generation ||
		     a->filter.has_fitness || a->filter.lineage || a->filter.genome ||
		     a->filter.joints))
		return tool_usage_error(argv0, "--plot generations takes no "
					"table, format or filter but --run");
	if (!a->minari && a->dataset_id)
		return tool_usage_error(argv0, "--dataset-id is for --format "
					"minari");
	if (!a->minari && a->force && (!a->output || !*a->output))
		return tool_usage_error(argv0, "--force is for -o FILE");
	if (a->minari) {
		if (a->table >= 0)
			return tool_usage_error(argv0, "--format minari writes "
						"the trajectories: it takes no "
						"--table");
		if (!a->output || !*a->output)
			return tool_usage_error(argv0, "--format minari needs -o "
						"DIR, the folder the dataset "
						"goes in");
		if (a->dataset_id && oyk_minari_id_check(a->dataset_id, err, sizeof err)) {
			char msg[700];
			snprintf(msg, sizeof msg, "--%s", err);
			return tool_usage_error(argv0, msg);
		}
		return -1; /* the rest is for the tables */
	}
	if (a->newick && (a->table != OYK_TABLE_LINEAGE || a->filter.has_generation ||
		       a->filter.has_fitness || a->filter.lineage || a->filter.genome ||
		       a->filter.joints))
		return tool_usage_error(argv0, "--format newick writes --table "
					"lineage, and only --run filters it");
	if (!a->card && !a->plot && a->table < 0)
		return tool_usage_error(argv0, "no table: give --table TABLE "
					"(or --card, or --format minari)");

	return -1;
}

/* Where the export goes: stdout without -o; FILE made beside itself
 * (tmp) and renamed into place at the end, so that it is the whole export
 * or not there at all; a device or a FIFO written as it is. *outp becomes
 * the file a link names (real, PATH_MAX bytes). NULL with the message
 * printed when it cannot be written. */
static FILE *open_output(const char **outp, int force, char *real)
{
	FILE *out = stdout;
	const char *output = *outp;
	char err[600];
	struct stat st;
	int exists = 0, in_place = 0;
	const char *named = output; /* as given, for the messages */
	if (output && realpath(output, real) && stat(real, &st) == 0) {
		exists = 1;
		if (S_ISREG(st.st_mode))
			output = real; /* (through a link: the file it names) */
		else
			in_place = 1; /* a device, a FIFO */
	}
	if (exists && !in_place && !force) {
		/* a file oyk-export did not write (README.md, say) is kept */
		int own = oyk_export_is_own(output, err, sizeof err);
		if (own <= 0) {
			if (own < 0)
				fprintf(stderr, "%s: '%s': %s\n", argv0, named, err);
			else
				fprintf(stderr, "%s: '%s': exists and is not an "
					"oyk-export output (--force replaces "
					"it)\n", argv0, named);
			return NULL;
		}
	} else if (output && lstat(output, &st) == 0) {
		in_place = 1; /* a link to nothing yet */
	}
	if (in_place) {
		/* written as it is, never replaced */
		if (!(out = fopen(output, "w"))) {
			fprintf(stderr, "%s: cannot open '%s': %s\n", argv0,
				output, strerror(errno));
			return NULL;
		}
		tmp.tmp[0] = '\0';
	} else if (output) {
		sigset_t block, was;
		sigemptyset(&block);
		sigaddset(&block, SIGINT);
		sigaddset(&block, SIGTERM);
		sigaddset(&block, SIGHUP);
		sigaddset(&block, SIGXFSZ);
		sigprocmask(SIG_BLOCK, &block, &was);
		int fd = oyk_replace_open(&tmp, output, 0, exists ?
					  (int)(st.st_mode & 07777) : -1, err,
					  sizeof err);
		if (fd >= 0) {
			signal(SIGINT, on_signal);
			signal(SIGTERM, on_signal);
			signal(SIGHUP, on_signal);
			signal(SIGXFSZ, on_signal);
		}
		sigprocmask(SIG_SETMASK, &was, NULL);
		if (fd >= 0 && !(out = fdopen(fd, "w"))) {
			snprintf(err, sizeof err, "cannot create '%.512s': %s",
				 output, strerror(errno));
			close(fd);
			oyk_replace_abort(&tmp);
			fd = -1;
		}
		if (fd < 0) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			return NULL;
		}
	}

	*outp = output;
	return out;
}

int main(int argc, char **argv)
{
	struct args A;
	int done = parse_args(argc, argv, &A);
	if (done < 0)
		done = check_args(&A);
	if (done >= 0)
		return done;
	const char *db_path = A.db_path, *output = A.output;
	int table = A.table, format = A.format, card = A.card;
	int newick = A.newick, force = A.force, plot = A.plot;
	int n_runs = A.n_runs;
	const int64_t *runs = A.runs;
	struct oyk_export_filter filter = A.filter;
	char err[600];
	if (A.minari)
		return export_minari(db_path, output, A.dataset_id, force, &filter);
	struct oyk_db *db = oyk_db_open(db_path, OYK_DB_READONLY, err, sizeof err);
	if (!db) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	struct oyk_export *e = NULL;
	if (!card && !newick && !plot) {
		/* a filter this table does not have is the user's */
		if (oyk_export_filter_check(table, &filter, err, sizeof err) ==
		    OYK_E_FILTER) {
			oyk_db_close(db);
			return tool_usage_error(argv0, err);
		}
		e = oyk_export_new(db, table, format, &filter, err, sizeof err);
		if (!e) {
			oyk_db_close(db);
			fprintf(stderr, "%s: '%s': %s\n", argv0, db_path, err);
			return OYK_EXIT_FAILURE;
		}
	}

	/* (no SIGPIPE: a reader that went away is an EPIPE, handled below) */
	signal(SIGPIPE, SIG_IGN);
	char real[PATH_MAX];
	FILE *out = open_output(&output, force, real);
	if (!out) {
		oyk_export_free(e);
		oyk_db_close(db);
		return OYK_EXIT_FAILURE;
	}

	struct oyk_buf b = OYK_BUF_INIT;
	int status = OYK_EXIT_OK, closed = 0, werr = 0;
	if (card || newick || plot) {
		if (plot ? plot_generations(db, db_path, runs, n_runs, &b, err,
					    sizeof err)
		    : card ? oyk_export_card(db, &b, err, sizeof err)
			   : oyk_tree_newick(db, filter.run, &b, err, sizeof err)) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			status = OYK_EXIT_FAILURE;
		} else if (write_all(out, &b)) {
			status = OYK_EXIT_FAILURE;
			werr = errno;
		}
	} else {
		int rc;
		do {
			oyk_buf_reset(&b);
			rc = oyk_export_next(e, &b, err, sizeof err);
			if (rc < 0) {
				fprintf(stderr, "%s: %s\n", argv0, err);
				status = OYK_EXIT_FAILURE;
				break;
			}
			if (write_all(out, &b)) {
				status = OYK_EXIT_FAILURE;
				werr = errno;
				break;
			}
		} while (rc > 0);
	}
	if (fflush(out) == EOF && status == OYK_EXIT_OK) {
		status = OYK_EXIT_FAILURE;
		werr = errno;
	}
	if (output) {
		if (fclose(out) == EOF && status == OYK_EXIT_OK) {
			status = OYK_EXIT_FAILURE;
			werr = errno;
		}
		if (status == OYK_EXIT_OK && tmp.tmp[0] &&
		    oyk_replace_place(&tmp, 1, err, sizeof err)) {
			fprintf(stderr, "%s: %s\n", argv0, err);
			status = OYK_EXIT_FAILURE;
		}
		if (status == OYK_EXIT_OK)
			tmp.tmp[0] = '\0'; /* in place: a signal now leaves it */
		if (status != OYK_EXIT_OK && werr == EPIPE && !tmp.tmp[0]) {
			closed = 1; /* a FIFO's reader had what it wanted */
		} else if (status != OYK_EXIT_OK) {
			if (werr)
				fprintf(stderr, "%s: cannot write '%s': %s\n",
					argv0, output, strerror(werr));
			oyk_replace_abort(&tmp);
		}
	} else if (status != OYK_EXIT_OK && werr) {
		if (werr == EPIPE)
			closed = 1; /* the reader has what it wanted */
		else
			tool_stdout_failed(argv0, werr);
	}
	oyk_buf_free(&b);
	oyk_export_free(e);
	oyk_db_close(db);
	return closed ? OYK_EXIT_OK : status;
}
