/* serve-key — `oyk-serve key add|list|revoke`: the embedding API's keys
 * in the record, beside a running server (oyk-serve(1) KEYS). */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "oyk.h"
#include "tool.h"

/* What the key command was asked. */
struct key_args {
	const char *db_path, *workspace, *which;
	int tier, add, list, revoke;
};

/* The verb and options into k: -1 to go on, else the exit status. */
static int key_args(int argc, char **argv, const char *argv0,
		    const char *usage, struct key_args *k)
{
	static const struct option opts[] = {
		{ "db", required_argument, NULL, 'd' },
		{ "workspace", required_argument, NULL, 'w' },
		{ "tier", required_argument, NULL, 't' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	const char *db_path = getenv("OYK_DB"), *workspace = NULL;
	int tier = -1, c;
	char err[600];
	if (argc < 2)
		return tool_usage_error(argv0, "key: add, list or revoke?");
	const char *verb = argv[1];
	int add = !strcmp(verb, "add"), list = !strcmp(verb, "list"),
	    revoke = !strcmp(verb, "revoke");
	if (!add && !list && !revoke && strcmp(verb, "--help") &&
	    strcmp(verb, "-h")) {
		snprintf(err, sizeof err, "key: '%s' is not add, list or revoke",
			 verb);
		return tool_usage_error(argv0, err);
	}
	optind = add || list || revoke ? 2 : 1;
	while ((c = getopt_long(argc, argv, "d:w:t:hV", opts, NULL)) != -1) {
		switch (c) {
		case 'd':
			db_path = optarg;
			break;
		case 'w':
			workspace = optarg;
			break;
		case 't':
			tier = oyk_tier_of(optarg);
			if (tier < 0) {
				snprintf(err, sizeof err, "--tier: '%s' is not free "
					 "or paid", optarg);
				return tool_usage_error(argv0, err);
			}
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
	}
	const char *which = NULL;
	if (revoke) {
		if (optind != argc - 1)
			return tool_usage_error(argv0, "key revoke: one key id or "
						"prefix");
		which = argv[optind++];
	}
	if (optind < argc) {
		snprintf(err, sizeof err, "unexpected argument '%s'", argv[optind]);
		return tool_usage_error(argv0, err);
	}
	if (add && !workspace)
		return tool_usage_error(argv0, "key add: --workspace is needed");
	if (!add && tier >= 0)
		return tool_usage_error(argv0, "--tier goes with key add");
	if (revoke && workspace)
		return tool_usage_error(argv0, "--workspace does not go with key "
					"revoke");
	if (add && !oyk_workspace_name_valid(workspace)) {
		snprintf(err, sizeof err, "--workspace: '%.80s' is not 1 to %d "
			 "letters, digits, '-', '_' or '.'", workspace,
			 OYK_WORKSPACE_MAX);
		return tool_usage_error(argv0, err);
	}
	if (!db_path || !*db_path)
		db_path = "data/oykos.db";
	*k = (struct key_args){ db_path, workspace, which, tier, add, list,
				revoke };
	return -1;
}

int serve_key_main(int argc, char **argv, const char *argv0,
		   const char *usage)
{
	struct key_args k;
	int rc = key_args(argc, argv, argv0, usage, &k);
	if (rc >= 0)
		return rc;
	const char *db_path = k.db_path, *workspace = k.workspace,
		*which = k.which;
	int tier = k.tier, add = k.add, list = k.list;
	char err[600];
	struct oyk_db *db = oyk_db_open(db_path, list ? OYK_DB_READONLY
					: OYK_DB_SHARED, err, sizeof err);
	if (!db) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	int status = OYK_EXIT_OK;
	if (add) {
		struct oyk_key_new k;
		if (oyk_key_add(db, workspace, tier, &k, err, sizeof err)) {
			fprintf(stderr, "%s: %s: %s\n", argv0, db_path, err);
			status = OYK_EXIT_FAILURE;
		} else {
			printf("%s\n", k.key);
			fprintf(stderr, "%s: key %lld (%s) of workspace '%s' (%s "
				"tier); it is shown only now\n", argv0,
				(long long)k.key_id, k.prefix, workspace,
				oyk_tier_name(k.tier));
			memset(k.key, 0, sizeof k.key);
		}
	} else if (list) {
		struct oyk_buf b = OYK_BUF_INIT;
		if (oyk_key_list(db, workspace, &b, err, sizeof err) < 0) {
			fprintf(stderr, "%s: %s: %s\n", argv0, db_path, err);
			status = OYK_EXIT_FAILURE;
		} else {
			fwrite(b.data ? b.data : "", 1, b.len, stdout);
		}
		oyk_buf_free(&b);
	} else {
		int n = oyk_key_revoke(db, which, err, sizeof err);
		if (n < 0) {
			fprintf(stderr, "%s: %s: %s\n", argv0, db_path, err);
			status = OYK_EXIT_FAILURE;
		} else {
			fprintf(stderr, "%s: %d key%s revoked\n", argv0, n,
				n == 1 ? "" : "s");
		}
	}
	oyk_db_close(db);
	if (fflush(stdout) || ferror(stdout)) {
		tool_stdout_failed(argv0, 0);
		return OYK_EXIT_FAILURE;
	}
	return status;
}
