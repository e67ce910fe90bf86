/* tool.h — the conventions every oyk-* main shares: --help, --version,
 * usage errors, and the optional FILE operand. cmd/ only: the library
 * never prints. */
#ifndef OYK_TOOL_H
#define OYK_TOOL_H

#include <stdio.h>
#include <string.h>

#include "oyk.h"

/* The options every tool has (-h, -V), and getopt's '?' for the rest:
 * the exit code to return. */
static inline int tool_common_option(int c, const char *argv0,
				     const char *usage)
{
	switch (c) {
	case 'h':
		fputs(usage, stdout);
		return fflush(stdout) ? OYK_EXIT_FAILURE : OYK_EXIT_OK;
	case 'V':
		printf("%s %s\n", argv0, OYK_VERSION);
		return fflush(stdout) ? OYK_EXIT_FAILURE : OYK_EXIT_OK;
	}
	/* '?': getopt has said what is wrong */
	fprintf(stderr, "Try '%s --help' for more information.\n", argv0);
	return OYK_EXIT_USAGE;
}

/* The one message for a failed write to standard output (errnum: its
 * errno, 0 when not known); the failure exit code. */
static inline int tool_stdout_failed(const char *argv0, int errnum)
{
	fprintf(stderr, "%s: stdout: write error%s%s\n", argv0,
		errnum ? ": " : "", errnum ? strerror(errnum) : "");
	return OYK_EXIT_FAILURE;
}

/* Say what is wrong with the command line; the usage exit code. */
static inline int tool_usage_error(const char *argv0, const char *err)
{
	fprintf(stderr, "%s: %s\n", argv0, err);
	fprintf(stderr, "Try '%s --help' for more information.\n", argv0);
	return OYK_EXIT_USAGE;
}

/* The input named by the one optional operand (none or "-": stdin). Sets
 * *in and *name; returns -1 when they are set, else the exit code after
 * saying what is wrong. */
static inline int tool_input(int argc, char **argv, int optind,
			     const char *argv0, FILE **in, const char **name)
{
	*in = stdin;
	*name = "stdin";
	if (argc - optind > 1) {
		char err[300];
		snprintf(err, sizeof err, "unexpected argument '%s'",
			 argv[optind + 1]);
		return tool_usage_error(argv0, err);
	}
	if (optind < argc && strcmp(argv[optind], "-")) {
		*name = argv[optind];
		if (!(*in = fopen(*name, "r"))) {
			fprintf(stderr, "%s: cannot open '%s': %m\n", argv0, *name);
			return OYK_EXIT_FAILURE;
		}
	}
	return -1;
}

#endif
