/* api_dataset — the dataset pages (/api/dataset/genomes) and the
 * streamed exports (/api/dataset/exports), each on a read-only connection
 * and snapshot of its own. */
#include <math.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "site/siteint.h"

/* A page looks at no more genomes than this past its cursor, so that it
 * costs the same on any record, whatever the filters: a filter that few
 * genomes pass gives short (even empty) pages, with a cursor to go on. */
#define DATASET_SCAN 4096
#define DATASET_LIMIT_MAX 500

/* The filters' columns in a dataset page's scan, the parameters from ?3
 * on (?1 the cursor, ?2 the limit). */
static const struct oyk_export_cols dataset_cols = {
	"g.run_id", "g.generation", "g.fitness", "l.label", NULL, NULL,
};

static int dataset_end(sqlite3 *h, struct oyk_buf *out, int status)
{
	if (status != 200) {
		/* the message first: the rollback would change it */
		int s = oyk_api_unavailable(out, h);
		sqlite3_exec(h, "ROLLBACK", NULL, NULL, NULL);
		return s;
	}
	sqlite3_exec(h, "COMMIT", NULL, NULL, NULL);
	return 200;
}

/* One page of genomes in rowid order after the cursor. The filters are
 * a flag computed on each row of one range scan of the table's b-tree
 * (rowid > cursor), never a search of another index: rows inserted
 * meanwhile have greater rowids (none is ever deleted), so a walk from
 * cursor to cursor meets every genome once, the new ones last. The
 * columns are then read for the page's rows alone (created_at lies past
 * genome_json, on overflow pages). */
int oyk_api_dataset_genomes(struct oyk_api *a, const char *q,
			   struct oyk_buf *out)
{
	struct oyk_api_filters d;
	memset(&d, 0, sizeof d);
	long limit = 100;
	int64_t cursor = 0;
	int seen_limit = 0, seen_cursor = 0;
	char name[64], value[256], err[400];
	const char *p = q;
	int r;
	while ((r = oyk_api_next_pair(&p, name, sizeof name, value, sizeof value, err,
			      sizeof err)) > 0) {
		if (!strcmp(name, "limit")) {
			if (seen_limit++)
				return oyk_json_error(out, 400, "limit is given twice");
			if (oyk_parse_long(value, 1, DATASET_LIMIT_MAX, &limit,
					   "limit", err, sizeof err))
				return oyk_json_error(out, 400, err);
		} else if (!strcmp(name, "cursor")) {
			if (seen_cursor++)
				return oyk_json_error(out, 400, "cursor is given twice");
			if (oyk_api_parse_cursor(value, &cursor)) {
				snprintf(err, sizeof err, "cursor: '%.40s' is not "
					 "a cursor this server gave (next_cursor "
					 "of a page)", value);
				return oyk_json_error(out, 400, err);
			}
		} else if (oyk_api_filter_pair(&d, name, value, "limit, cursor", err,
				       sizeof err)) {
			return oyk_json_error(out, 400, err);
		}
	}
	if (r < 0)
		return oyk_json_error(out, 400, err);
	sqlite3 *h;
	if (oyk_api_db(a, &h))
		return oyk_api_unreadable(a, out);
	if (!h) {
		oyk_buf_printf(out, "{\"genomes\":[],\"next_cursor\":null,"
			       "\"limit\":%ld}", limit);
		return 200;
	}
	struct oyk_buf sql = OYK_BUF_INIT;
	oyk_buf_printf(&sql, "SELECT g.rowid, ");
	if (!oyk_export_filter_sql(&sql, &d.filter, &dataset_cols, "", 3))
		oyk_buf_puts(&sql, "1");
	oyk_buf_printf(&sql, " FROM genomes g%s WHERE g.rowid > ?1 ORDER BY "
		       "g.rowid LIMIT ?2", d.filter.lineage
		       ? " LEFT JOIN lineage l ON l.genome_id = g.id" : "");
	if (sqlite3_exec(h, "BEGIN", NULL, NULL, NULL) != SQLITE_OK) {
		oyk_buf_free(&sql);
		return oyk_api_unavailable(out, h);
	}
	sqlite3_stmt *scan = oyk_api_prep(h, sql.data);
	oyk_buf_free(&sql);
	sqlite3_stmt *row = oyk_api_prep(h, "SELECT g.id, g.run_id, g.parent_id, "
				 "g.generation, g.fitness, g.n_segments, "
				 "g.n_joints, l.label, g.created_at FROM genomes "
				 "g LEFT JOIN lineage l ON l.genome_id = g.id "
				 "WHERE g.rowid = ?");
	if (!scan || !row) {
		sqlite3_finalize(scan);
		sqlite3_finalize(row);
		return dataset_end(h, out, 503);
	}
	sqlite3_bind_int64(scan, 1, cursor);
	sqlite3_bind_int64(scan, 2, DATASET_SCAN > limit ? DATASET_SCAN
							  : limit + 1);
	oyk_export_filter_bind(scan, &d.filter, &dataset_cols, 3);
	int64_t ids[DATASET_LIMIT_MAX], last = cursor, next = 0;
	long n = 0, looked = 0;
	while ((r = sqlite3_step(scan)) == SQLITE_ROW) {
		int64_t rowid = sqlite3_column_int64(scan, 0);
		looked++;
		if (sqlite3_column_int(scan, 1)) {
			if (n == limit) { /* one more: the page is full */
				next = ids[n - 1];
				break;
			}
			ids[n++] = rowid;
		}
		last = rowid;
	}
	sqlite3_finalize(scan);
	if (r != SQLITE_ROW && r != SQLITE_DONE) {
		sqlite3_finalize(row);
		return dataset_end(h, out, 503);
	}
	if (!next && r == SQLITE_DONE && looked == (DATASET_SCAN > limit
						    ? DATASET_SCAN : limit + 1))
		next = last; /* the scan's end, not the table's */
	oyk_buf_puts(out, "{\"genomes\":[");
	for (long i = 0; i < n; i++) {
		sqlite3_reset(row);
		sqlite3_bind_int64(row, 1, ids[i]);
		if (sqlite3_step(row) != SQLITE_ROW) {
			sqlite3_finalize(row);
			return dataset_end(h, out, 503);
		}
		const char *id = (const char *)sqlite3_column_text(row, 0);
		const char *parent = (const char *)sqlite3_column_text(row, 2);
		long long gen = sqlite3_column_int64(row, 3);
		const char *label = (const char *)sqlite3_column_text(row, 7);
		char own[32];
		if (!label)
			label = oyk_lineage_label(own, gen, id);
		oyk_json_printf(out, "%s{\"id\":%j,\"run_id\":%lld,"
			        "\"parent_id\":", i ? "," : "", id,
			        (long long)sqlite3_column_int64(row, 1));
		if (parent)
			oyk_json_printf(out, "%j", parent);
		else
			oyk_buf_puts(out, "null");
		oyk_buf_printf(out, ",\"generation\":%lld,\"fitness\":", gen);
		oyk_buf_real_or_null(out, sqlite3_column_double(row, 4));
		oyk_buf_printf(out, ",\"n_segments\":%d,\"n_joints\":%d,"
			       "\"lineage\":", sqlite3_column_int(row, 5),
			       sqlite3_column_int(row, 6));
		oyk_json_print_string(out, label, strlen(label));
		oyk_buf_puts(out, ",\"created_at\":");
		oyk_buf_real_or_null(out, sqlite3_column_double(row, 8));
		oyk_buf_puts(out, "}");
	}
	sqlite3_finalize(row);
	oyk_buf_puts(out, "],\"next_cursor\":");
	if (next)
		oyk_buf_printf(out, "\"%lld\"", (long long)next);
	else
		oyk_buf_puts(out, "null");
	oyk_buf_printf(out, ",\"limit\":%ld}", limit);
	return dataset_end(h, out, 200);
}

#define FORMAT_NEWICK 100 /* format=newick, of the lineage table only */

/* The lineage table as Newick (lib/record/tree.c): made in memory, a run's tree
 * at a time, then sent in pieces. */
static int newick_open(struct oyk_api *a, struct oyk_api_export *x,
		       int table, struct oyk_buf *out)
{
	const struct oyk_export_filter *f = &x->args.filter;
	if (table != OYK_TABLE_LINEAGE || f->has_generation || f->has_fitness ||
	    f->lineage || f->genome || f->joints)
		return oyk_json_error(out, 400, "format newick is the lineage table's, "
			     "and only run filters it");
	char err[600], msg[700];
	if (access(a->path, F_OK))
		return oyk_json_error(out, 503, "there is no record yet (oyk-evolve "
			     "makes it)");
	x->db = oyk_db_open(a->path, OYK_DB_READONLY, err, sizeof err);
	int rc = x->db && oyk_db_version(x->db) > 0
		? oyk_tree_newick(x->db, f->run, &x->text, err, sizeof err) : -1;
	if (rc) {
		if (rc == OYK_E_NOT_FOUND)
			return oyk_json_error(out, 404, err);
		snprintf(msg, sizeof msg, "cannot read the record: %s", x->db
			 ? err : "it is still being made");
		return oyk_json_error(out, 503, msg);
	}
	x->newick = 1;
	return 0;
}

const char *const oyk_api_content_types[] = {
	[OYK_FORMAT_JSONL] = "application/jsonl",
	[OYK_FORMAT_CSV] = "text/csv; charset=utf-8",
	[OYK_FORMAT_PARQUET] = "application/vnd.apache.parquet",
};

/* Start x's export of table in format through x->args.filter on a
 * read-only connection of its own: 0, or an HTTP status with the JSON
 * error in out. */
int oyk_api_export_open(struct oyk_api *a, struct oyk_api_export *x, int table,
		       int format, struct oyk_buf *out)
{
	char err[600];
	if (access(a->path, F_OK))
		return oyk_json_error(out, 503, "there is no record yet (oyk-evolve "
			     "makes it)");
	x->db = oyk_db_open(a->path, OYK_DB_READONLY, err, sizeof err);
	if (!x->db || oyk_db_version(x->db) == 0) {
		char msg[700];
		snprintf(msg, sizeof msg, "cannot read the record: %s", x->db
			 ? "it is still being made" : err);
		return oyk_json_error(out, 503, msg);
	}
	/* a filter the table does not have is the request's fault;
	 * anything else is the record's */
	if (oyk_export_filter_check((enum oyk_export_table)table,
				    &x->args.filter, err, sizeof err) ==
	    OYK_E_FILTER)
		return oyk_json_error(out, 400, err);
	x->export = oyk_export_new(x->db, (enum oyk_export_table)table,
				   (enum oyk_export_format)format,
				   &x->args.filter, err, sizeof err);
	if (!x->export) {
		char msg[700];
		snprintf(msg, sizeof msg, "%s%s", strstr(err, "cannot read the "
			 "record") ? "" : "cannot read the record: ", err);
		return oyk_json_error(out, 503, msg);
	}
	return 0;
}

struct oyk_api_export *oyk_api_export_new(struct oyk_api *a, const char *query,
					  const char **type,
					  char filename[48], int *status,
					  struct oyk_buf *out)
{
	oyk_buf_reset(out);
	struct oyk_api_export *x = calloc(1, sizeof *x);
	if (!x) {
		*status = oyk_json_error(out, 503, "out of memory");
		return NULL;
	}
	char name[64], value[256], err[600];
	int table = -1, format = -1, r;
	const char *p = query;
	while ((r = oyk_api_next_pair(&p, name, sizeof name, value, sizeof value, err,
			      sizeof err)) > 0) {
		int is_table = !strcmp(name, "table");
		if (is_table || !strcmp(name, "format")) {
			int *slot = is_table ? &table : &format;
			if (*slot >= 0) {
				snprintf(err, sizeof err, "%s is given twice", name);
				goto bad;
			}
			*slot = is_table ? oyk_export_table_of(value)
				: !strcmp(value, "newick") ? FORMAT_NEWICK
				: oyk_export_format_of(value);
			if (*slot < 0) {
				snprintf(err, sizeof err, "%s: '%.64s' is not one "
					 "of %s", name, value, is_table
					 ? "genomes, generations, populations, "
					   "lineage, runs, trajectories, sustain"
					 : "jsonl, csv, parquet, newick");
				goto bad;
			}
		} else if (oyk_api_filter_pair(&x->args, name, value, "table, format",
				       err, sizeof err)) {
			goto bad;
		}
	}
	if (r < 0)
		goto bad;
	if (table < 0 || format < 0) {
		snprintf(err, sizeof err, "%s is needed: %s", table < 0 ? "table"
			 : "format", table < 0 ? "genomes, generations, "
			 "populations, lineage, runs, trajectories or sustain"
			 : "jsonl, csv or parquet");
		goto bad;
	}
	if (format == FORMAT_NEWICK) {
		if ((*status = newick_open(a, x, table, out)))
			goto fail;
		*type = "text/plain; charset=utf-8";
		snprintf(filename, 48, "oyk-lineage.newick");
		*status = 200;
		return x;
	}
	if ((*status = oyk_api_export_open(a, x, table, format, out)))
		goto fail;
	*type = oyk_api_content_types[format];
	snprintf(filename, 48, "oyk-%s.%s",
		 oyk_export_table_name((enum oyk_export_table)table),
		 oyk_export_format_name((enum oyk_export_format)format));
	*status = 200;
	return x;
bad:
	*status = oyk_json_error(out, 400, err);
fail:
	oyk_api_export_free(x);
	return NULL;
}

int oyk_api_export_next(struct oyk_api_export *x, struct oyk_buf *out,
			char *err, size_t errsz)
{
	if (x->newick) {
		size_t n = x->text.len - x->sent;
		if (n > 65536)
			n = 65536;
		oyk_buf_append(out, x->text.data + x->sent, n);
		x->sent += n;
		return x->sent < x->text.len;
	}
	return oyk_export_next(x->export, out, err, errsz);
}

void oyk_api_export_interrupt(struct oyk_api_export *x)
{
	if (x && x->db)
		sqlite3_interrupt(oyk_db_handle(x->db));
}

void oyk_api_export_free(struct oyk_api_export *x)
{
	if (!x)
		return;
	oyk_export_free(x->export); /* before the connection it reads */
	oyk_db_close(x->db);
	oyk_buf_free(&x->text);
	free(x);
}
