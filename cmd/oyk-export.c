/* oyk-export — a table of the record as JSON Lines, CSV or Parquet, or
 * the dataset card. */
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
	"                  [--run ID] [--generation MIN:MAX] [--fitness MIN:MAX]\n"
	"                  [--lineage LABEL]\n"
	"       oyk-export --db PATH --card [-o FILE]\n"
	"\n"
	"Write one table of the record, read in one snapshot while oyk-evolve\n"
	"may go on writing, to stdout or FILE, in constant memory: genomes\n"
	"(the flat columns, the lineage label and the genome), generations,\n"
	"populations, lineage (one row per genome with its parent, root, label\n"
	"and depth) or runs; or, with --card, the dataset card (Markdown).\n"
	"\n"
	"  -d, --db PATH          the record (default: $OYK_DB)\n"
	"  -t, --table TABLE      genomes, generations, populations, lineage,\n"
	"                         runs\n"
	"  -f, --format FORMAT    jsonl (default), csv or parquet\n"
	"  -o, --output FILE      write FILE (whole or not at all) instead of\n"
	"                         stdout\n"
	"  -r, --run ID           rows of that run only\n"
	"  -g, --generation MIN:MAX  rows of those generations (either side\n"
	"                         may be left empty)\n"
	"  -F, --fitness MIN:MAX  rows of that fitness (genomes, populations)\n"
	"  -l, --lineage LABEL    rows of that lineage (genomes, lineage)\n"
	"  -c, --card             write the dataset card\n"
	"  -h, --help             show this help\n"
	"  -V, --version          show the version\n"
	"\n"
	"Exit status: 0 success, 1 failure (the record, a write), 2 usage\n"
	"error (a bad filter, or one the table does not have).\n";

/* The temporary FILE while it is being written: a signal removes it. */
static char tmp[PATH_MAX];

static void on_signal(int sig)
{
	if (tmp[0])
		unlink(tmp);
	signal(sig, SIG_DFL);
	raise(sig);
}

static int write_all(FILE *f, const struct oyk_buf *b)
{
	return b->len && fwrite(b->data, 1, b->len, f) != b->len ? -1 : 0;
}

int main(int argc, char **argv)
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
		{ "card", no_argument, NULL, 'c' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	const char *db_path = getenv("OYK_DB"), *output = NULL;
	int table = -1, format = OYK_FORMAT_JSONL, card = 0, formatted = 0, c;
	struct oyk_export_filter filter = { 0 };
	char err[600];
	while ((c = getopt_long(argc, argv, "d:t:f:o:r:g:F:l:chV", opts,
				NULL)) != -1) {
		const char *key = NULL;
		switch (c) {
		case 'd':
			db_path = optarg;
			break;
		case 't':
			if ((table = oyk_export_table_of(optarg)) < 0) {
				snprintf(err, sizeof err, "--table: no table '%s' "
					 "(genomes, generations, populations, "
					 "lineage, runs)", optarg);
				return tool_usage_error(argv0, err);
			}
			break;
		case 'f':
			formatted = 1;
			if ((format = oyk_export_format_of(optarg)) < 0) {
				snprintf(err, sizeof err, "--format: no format "
					 "'%s' (jsonl, csv, parquet)", optarg);
				return tool_usage_error(argv0, err);
			}
			break;
		case 'o':
			output = optarg;
			break;
		case 'r':
			key = "run";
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
		case 'c':
			card = 1;
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
		if (key && oyk_export_filter_set(&filter, key, optarg, err,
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
	if (!db_path || !*db_path)
		return tool_usage_error(argv0, "no record: give --db PATH (or "
					"set OYK_DB)");
	if (!card && table < 0)
		return tool_usage_error(argv0, "no table: give --table TABLE "
					"(or --card)");
	if (card && (table >= 0 || formatted || filter.run ||
		     filter.has_generation || filter.has_fitness || filter.lineage))
		return tool_usage_error(argv0, "--card takes no table, format "
					"or filter");

	struct oyk_db *db = oyk_db_open(db_path, OYK_DB_READONLY, err, sizeof err);
	if (!db) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	struct oyk_export *e = NULL;
	if (!card) {
		e = oyk_export_new(db, table, format, &filter, err, sizeof err);
		if (!e) {
			oyk_db_close(db);
			/* a filter this table does not have is the user's */
			if (strstr(err, " filter")) {
				return tool_usage_error(argv0, err);
			}
			fprintf(stderr, "%s: '%s': %s\n", argv0, db_path, err);
			return OYK_EXIT_FAILURE;
		}
	}

	/* FILE is made beside itself and renamed into place at the end, so
	 * it is the whole export or not there at all */
	FILE *out = stdout;
	char real[PATH_MAX];
	struct stat st;
	/* (no SIGPIPE: a reader that went away is an EPIPE, handled below) */
	signal(SIGPIPE, SIG_IGN);
	int exists = 0, in_place = 0;
	if (output && realpath(output, real) && stat(real, &st) == 0) {
		exists = 1;
		if (S_ISREG(st.st_mode))
			output = real; /* (through a link: the file it names) */
		else
			in_place = 1; /* a device, a FIFO */
	} else if (output && lstat(output, &st) == 0) {
		in_place = 1; /* a link to nothing yet */
	}
	if (in_place) {
		/* written as it is, never replaced */
		if (!(out = fopen(output, "w"))) {
			fprintf(stderr, "%s: cannot open '%s': %s\n", argv0,
				output, strerror(errno));
			oyk_export_free(e);
			oyk_db_close(db);
			return OYK_EXIT_FAILURE;
		}
		tmp[0] = '\0';
	} else if (output) {
		if ((size_t)snprintf(tmp, sizeof tmp, "%s.tmp-XXXXXX", output) >=
		    sizeof tmp) {
			fprintf(stderr, "%s: '%s': name too long\n", argv0, output);
			oyk_export_free(e);
			oyk_db_close(db);
			return OYK_EXIT_FAILURE;
		}
		sigset_t block, was;
		sigemptyset(&block);
		sigaddset(&block, SIGINT);
		sigaddset(&block, SIGTERM);
		sigaddset(&block, SIGHUP);
		sigaddset(&block, SIGXFSZ);
		sigprocmask(SIG_BLOCK, &block, &was);
		int fd = mkstemp(tmp);
		if (fd >= 0) {
			/* the mode a new file would have had (mkstemp makes it
			 * 0600), or the replaced one's */
			mode_t mask = umask(0);
			umask(mask);
			fchmod(fd, exists ? st.st_mode & 07777 : 0666 & ~mask);
			signal(SIGINT, on_signal);
			signal(SIGTERM, on_signal);
			signal(SIGHUP, on_signal);
			signal(SIGXFSZ, on_signal);
		} else {
			tmp[0] = '\0';
		}
		sigprocmask(SIG_SETMASK, &was, NULL);
		if (fd < 0 || !(out = fdopen(fd, "w"))) {
			fprintf(stderr, "%s: cannot create '%s': %s\n", argv0,
				output, strerror(errno));
			if (fd >= 0) {
				close(fd);
				unlink(tmp);
			}
			oyk_export_free(e);
			oyk_db_close(db);
			return OYK_EXIT_FAILURE;
		}
	}

	struct oyk_buf b = OYK_BUF_INIT;
	int status = OYK_EXIT_OK, closed = 0, werr = 0;
	if (card) {
		if (oyk_export_card(db, &b, err, sizeof err)) {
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
		if (status == OYK_EXIT_OK && tmp[0] && rename(tmp, output)) {
			status = OYK_EXIT_FAILURE;
			werr = errno;
		}
		if (status == OYK_EXIT_OK)
			tmp[0] = '\0'; /* in place: a signal now leaves it */
		if (status != OYK_EXIT_OK && werr == EPIPE && !tmp[0]) {
			closed = 1; /* a FIFO's reader had what it wanted */
		} else if (status != OYK_EXIT_OK) {
			if (werr)
				fprintf(stderr, "%s: cannot write '%s': %s\n",
					argv0, output, strerror(werr));
			if (tmp[0])
				unlink(tmp);
		}
	} else if (status != OYK_EXIT_OK && werr) {
		if (werr == EPIPE)
			closed = 1; /* the reader has what it wanted */
		else
			fprintf(stderr, "%s: cannot write to stdout: %s\n", argv0,
				strerror(werr));
	}
	oyk_buf_free(&b);
	oyk_export_free(e);
	oyk_db_close(db);
	return closed ? OYK_EXIT_OK : status;
}
