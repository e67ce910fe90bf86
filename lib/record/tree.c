/* tree — a run's family tree from the record: the nodes for the /tree
 * page (GET /api/lineage/tree), one genome's path to its founder (GET
 * /api/genome/ID/ancestry), and the tree in Newick for phylogenetics
 * tools (oyk-export --table lineage --format newick).
 *
 * A node's x is its birth: lineage.born_generation, the run generation
 * that first evaluated it. A child is always born after its parent (it is
 * bred from an evaluated population), so ordering by birth puts every
 * parent before its children, and a subtree is one pass with a set. */
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>

#include "record/record.h"

/* ---- a set of genome ids (open addressing) ---- */

struct idset {
	char (*slot)[OYK_ID_LEN + 1];
	int *val;
	size_t cap, n;
};

static uint64_t idhash(const char *id)
{
	return oyk_rng_hash(id, strlen(id));
}

static int idset_grow(struct idset *s)
{
	size_t cap = s->cap ? s->cap * 2 : 1024;
	char (*slot)[OYK_ID_LEN + 1] = calloc(cap, sizeof *slot);
	int *val = calloc(cap, sizeof *val);
	if (!slot || !val) {
		free(slot);
		free(val);
		return -1;
	}
	for (size_t i = 0; i < s->cap; i++) {
		if (!s->slot[i][0])
			continue;
		size_t j = idhash(s->slot[i]) & (cap - 1);
		while (slot[j][0])
			j = (j + 1) & (cap - 1);
		memcpy(slot[j], s->slot[i], OYK_ID_LEN + 1);
		val[j] = s->val[i];
	}
	free(s->slot);
	free(s->val);
	s->slot = slot;
	s->val = val;
	s->cap = cap;
	return 0;
}

/* index of id's slot, or -1 */
static long idset_find(const struct idset *s, const char *id)
{
	if (!s->cap || !id)
		return -1;
	size_t j = idhash(id) & (s->cap - 1);
	while (s->slot[j][0]) {
		if (!strcmp(s->slot[j], id))
			return (long)j;
		j = (j + 1) & (s->cap - 1);
	}
	return -1;
}

static int idset_put(struct idset *s, const char *id, int v)
{
	if (strlen(id) != OYK_ID_LEN)
		return 0; /* not an id of ours: never a parent either */
	long k = idset_find(s, id);
	if (k >= 0) {
		s->val[k] = v;
		return 0;
	}
	if ((s->n + 1) * 2 > s->cap && idset_grow(s))
		return -1;
	size_t j = idhash(id) & (s->cap - 1);
	while (s->slot[j][0])
		j = (j + 1) & (s->cap - 1);
	memcpy(s->slot[j], id, OYK_ID_LEN + 1);
	s->val[j] = v;
	s->n++;
	return 0;
}

static void idset_free(struct idset *s)
{
	free(s->slot);
	free(s->val);
	memset(s, 0, sizeof *s);
}

/* ---- answers ---- */

static int db_fail(struct oyk_buf *out, sqlite3 *h)
{
	char msg[300];
	oyk_db_sql_error(h, "cannot read the record", msg, sizeof msg);
	return oyk_json_error(out, 503, msg);
}

static int hexval(int c)
{
	return c >= '0' && c <= '9' ? c - '0'
	     : c >= 'a' && c <= 'f' ? c - 'a' + 10
	     : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

/* name=value of a query string into v, %XX decoded (a browser sends the
 * cursor's ':' as %3A); 1 found, 0 absent, -1 too long or malformed */
static int arg(const char *q, const char *name, char *v, size_t vsz)
{
	size_t n = strlen(name);
	for (const char *p = q; p && *p;) {
		const char *amp = strchr(p, '&');
		size_t len = amp ? (size_t)(amp - p) : strlen(p);
		if (len > n && !strncmp(p, name, n) && p[n] == '=') {
			size_t o = 0;
			for (size_t i = n + 1; i < len; i++) {
				int c = (unsigned char)p[i];
				if (c == '%') {
					int hi = i + 2 < len ? hexval(p[i + 1]) : -1;
					int lo = hi >= 0 ? hexval(p[i + 2]) : -1;
					if (lo < 0)
						return -1;
					c = hi * 16 + lo;
					i += 2;
				}
				if (!c || o + 1 >= vsz)
					return -1;
				v[o++] = (char)c;
			}
			v[o] = '\0';
			return 1;
		}
		p = amp ? amp + 1 : NULL;
	}
	return 0;
}

static const char *origin_of(const char *parent, long long born)
{
	return parent ? "child" : born == 0 ? "founder" : "fresh";
}

static void node(struct oyk_buf *out, int comma, const char *id,
		 const char *parent, long long gen, long long born,
		 double fitness, const char *label, int elite)
{
	char own[32];
	if (!label)
		label = oyk_lineage_label(own, gen, id);
	oyk_json_printf(out, "%s{\"id\":%j,\"parent\":", comma ? "," : "",
		        id);
	if (parent)
		oyk_json_print_string(out, parent, strlen(parent));
	else
		oyk_buf_puts(out, "null");
	oyk_buf_printf(out, ",\"generation\":%lld,\"born\":%lld,\"fitness\":",
		       gen, born);
	oyk_buf_real(out, fitness);
	oyk_json_printf(out, ",\"origin\":%j,\"elite\":%d,\"lineage\":",
		        origin_of(parent, born), elite);
	oyk_json_print_string(out, label, strlen(label));
	oyk_buf_puts(out, "}");
}

/* What a /api/lineage/tree request asks. */
struct tree_query {
	long run, depth, limit, after_born;
	char root[OYK_ID_LEN + 1], after_id[OYK_ID_LEN + 1];
};

/* The query string into q: 0, or the HTTP status with the error in out. */
static int tree_query(const char *query, struct tree_query *q,
		      struct oyk_buf *out)
{
	char v[80], err[200];
	int r;
	*q = (struct tree_query){ 0, -1, OYK_TREE_LIMIT, -1, "", "" };
	if ((r = arg(query, "run", v, sizeof v)) &&
	    (r < 0 || oyk_parse_long(v, 1, 1L << 62, &q->run, "run", err,
				     sizeof err)))
		return oyk_json_error(out, 400, r < 0 ? "run: malformed" : err);
	if ((r = arg(query, "depth", v, sizeof v)) &&
	    (r < 0 || oyk_parse_long(v, 0, 1L << 40, &q->depth, "depth", err,
				     sizeof err)))
		return oyk_json_error(out, 400, r < 0 ? "depth: malformed" : err);
	if ((r = arg(query, "limit", v, sizeof v)) &&
	    (r < 0 || oyk_parse_long(v, 1, OYK_TREE_MAX_LIMIT, &q->limit,
				     "limit", err, sizeof err)))
		return oyk_json_error(out, 400, r < 0 ? "limit: malformed" : err);
	if ((r = arg(query, "root", v, sizeof v))) {
		if (r < 0 || !oyk_id_valid(v))
			return oyk_json_error(out, 400, "root: not a genome id (32 "
				    "lower-case hex digits)");
		memcpy(q->root, v, sizeof q->root);
	}
	if ((r = arg(query, "after", v, sizeof v))) {
		/* the cursor: "BORN:ID" of the last node of the page before */
		char *colon = r > 0 ? strchr(v, ':') : NULL;
		if (colon)
			*colon = '\0';
		if (!colon || oyk_parse_long(v, 0, 1L << 62, &q->after_born,
					     "after", err, sizeof err) ||
		    !oyk_id_valid(colon + 1))
			return oyk_json_error(out, 400, "after: not a cursor (the "
				    "\"next\" of the page before)");
		memcpy(q->after_id, colon + 1, sizeof q->after_id);
	}
	return 0;
}

/* The root's lineage label and the generation it was born in; its run
 * into *run (which must agree when given): 0, or the HTTP status with the
 * error in out. */
static int tree_root(sqlite3 *h, const char *root, long *run, char *label,
		     size_t labelsz, long long *root_born, struct oyk_buf *out)
{
	sqlite3_stmt *st = NULL;
	int r;
	if (sqlite3_prepare_v2(h, "SELECT run_id, label, born_generation "
			       "FROM lineage WHERE genome_id = ?", -1, &st,
			       NULL) != SQLITE_OK)
		return db_fail(out, h);
	sqlite3_bind_text(st, 1, root, -1, SQLITE_STATIC);
	r = sqlite3_step(st);
	if (r == SQLITE_ROW) {
		long rr = (long)sqlite3_column_int64(st, 0);
		snprintf(label, labelsz, "%s",
			 (const char *)sqlite3_column_text(st, 1));
		*root_born = sqlite3_column_int64(st, 2);
		if (*run && rr != *run) {
			sqlite3_finalize(st);
			return oyk_json_error(out, 400, "root: not a genome of that "
				    "run");
		}
		*run = rr;
	}
	sqlite3_finalize(st);
	if (r != SQLITE_ROW)
		return r == SQLITE_DONE ? oyk_json_error(out, 404, "root: no such "
					       "genome")
					: db_fail(out, h);
	return 0;
}

/* How often each genome of run was kept as an elite, into elite: 0, or
 * the HTTP status with the error in out. */
static int tree_elites(sqlite3 *h, long run, struct idset *elite,
		       struct oyk_buf *out)
{
	sqlite3_stmt *st;
	int r;
	if (sqlite3_prepare_v2(h, "SELECT genome_id, count(*) FROM populations "
			       "WHERE run_id = ? AND origin = 'elite' GROUP BY "
			       "genome_id", -1, &st, NULL) != SQLITE_OK)
		return db_fail(out, h);
	sqlite3_bind_int64(st, 1, run);
	while ((r = sqlite3_step(st)) == SQLITE_ROW)
		if (idset_put(elite, (const char *)sqlite3_column_text(st, 0),
			      sqlite3_column_int(st, 1)))
			break;
	sqlite3_finalize(st);
	if (r != SQLITE_DONE) {
		idset_free(elite);
		return r == SQLITE_ROW ? oyk_json_error(out, 500, "out of memory")
				       : db_fail(out, h);
	}
	return 0;
}

int oyk_tree_nodes(sqlite3 *h, const char *query, struct oyk_buf *out)
{
	int r;
	struct tree_query q;
	if ((r = tree_query(query, &q, out)))
		return r;
	long run = q.run, depth = q.depth, limit = q.limit;
	long after_born = q.after_born;
	const char *root = q.root, *after_id = q.after_id;
	if (!h) {
		oyk_buf_puts(out, "{\"run_id\":null,\"nodes\":[],\"next\":null}");
		return 200;
	}
	sqlite3_stmt *st = NULL;
	char label[64] = "";
	long long root_born = 0;
	if (root[0] && (r = tree_root(h, root, &run, label, sizeof label,
				      &root_born, out)))
		return r;
	if (!run) {
		if (sqlite3_prepare_v2(h, "SELECT max(id) FROM runs", -1, &st,
				       NULL) != SQLITE_OK)
			return db_fail(out, h);
		if (sqlite3_step(st) == SQLITE_ROW)
			run = (long)sqlite3_column_int64(st, 0);
		sqlite3_finalize(st);
		if (!run) {
			oyk_buf_puts(out, "{\"run_id\":null,\"nodes\":[],"
					  "\"next\":null}");
			return 200;
		}
	}
	/* how often each genome was kept as an elite */
	struct idset elite = { 0 }, sub = { 0 };
	int status = 0;
	if ((r = tree_elites(h, run, &elite, out)))
		return r;
	const char *sql = root[0]
		? "SELECT g.id, g.parent_id, g.generation, g.fitness, l.label, "
		  "l.born_generation FROM lineage l JOIN genomes g ON g.id = "
		  "l.genome_id WHERE l.run_id = ?1 AND l.label = ?2 AND "
		  "l.born_generation >= ?3 AND l.born_generation <= ?4 "
		  "ORDER BY l.born_generation, g.id"
		: "SELECT g.id, g.parent_id, g.generation, g.fitness, l.label, "
		  "l.born_generation FROM genomes g JOIN lineage l ON l.genome_id "
		  "= g.id WHERE g.run_id = ?1 AND l.born_generation <= ?4 "
		  "ORDER BY l.born_generation, g.id";
	if (sqlite3_prepare_v2(h, sql, -1, &st, NULL) != SQLITE_OK) {
		idset_free(&elite);
		return db_fail(out, h);
	}
	sqlite3_bind_int64(st, 1, run);
	if (root[0]) {
		sqlite3_bind_text(st, 2, label, -1, SQLITE_STATIC);
		sqlite3_bind_int64(st, 3, root_born);
	}
	sqlite3_bind_int64(st, 4, depth < 0 ? (1LL << 62)
				     : (root[0] ? root_born : 0) + depth);
	oyk_buf_printf(out, "{\"run_id\":%ld,\"root\":", run);
	if (root[0])
		oyk_json_printf(out, "%j", root);
	else
		oyk_buf_puts(out, "null");
	oyk_buf_puts(out, ",\"depth\":");
	if (depth >= 0)
		oyk_buf_printf(out, "%ld", depth);
	else
		oyk_buf_puts(out, "null");
	oyk_buf_puts(out, ",\"nodes\":[");
	long n = 0;
	char last_id[OYK_ID_LEN + 1] = "";
	long long last_born = 0;
	int more = 0;
	while ((r = sqlite3_step(st)) == SQLITE_ROW) {
		const char *id = (const char *)sqlite3_column_text(st, 0);
		const char *parent = (const char *)sqlite3_column_text(st, 1);
		long long born = sqlite3_column_int64(st, 5);
		if (root[0]) {
			/* in the subtree: the root, or a child of one in it */
			if (strcmp(id, root) && idset_find(&sub, parent) < 0)
				continue;
			if (idset_put(&sub, id, 1)) {
				status = oyk_json_error(out, 500, "out of memory");
				break;
			}
		}
		if (after_born >= 0 && (born < after_born ||
		    (born == after_born && strcmp(id, after_id) <= 0)))
			continue;
		if (n == limit) {
			more = 1;
			break;
		}
		long k = idset_find(&elite, id);
		node(out, n++ > 0, id, parent, sqlite3_column_int64(st, 2), born,
		     sqlite3_column_double(st, 3),
		     (const char *)sqlite3_column_text(st, 4),
		     k >= 0 ? elite.val[k] : 0);
		snprintf(last_id, sizeof last_id, "%s", id);
		last_born = born;
	}
	if (!status && r != SQLITE_ROW && r != SQLITE_DONE)
		status = db_fail(out, h);
	sqlite3_finalize(st);
	idset_free(&elite);
	idset_free(&sub);
	if (status)
		return status;
	oyk_buf_printf(out, "],\"count\":%ld,\"next\":", n);
	if (more)
		oyk_buf_printf(out, "\"%lld:%s\"", last_born, last_id);
	else
		oyk_buf_puts(out, "null");
	oyk_buf_puts(out, "}");
	return 200;
}

int oyk_tree_ancestry(sqlite3 *h, const char *id, struct oyk_buf *out)
{
	if (!oyk_id_valid(id))
		return oyk_json_error(out, 400, "not a genome id (32 lower-case hex "
			    "digits)");
	if (!h)
		return oyk_json_error(out, 404, "no such genome");
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, "SELECT g.id, g.parent_id, g.generation, "
			       "g.fitness, l.label, l.born_generation, g.run_id "
			       "FROM genomes g LEFT JOIN lineage l ON "
			       "l.genome_id = g.id WHERE g.id = ?", -1, &st,
			       NULL) != SQLITE_OK)
		return db_fail(out, h);
	char cur[OYK_ID_LEN + 1];
	snprintf(cur, sizeof cur, "%s", id);
	long n = 0;
	int r = SQLITE_DONE;
	for (;;) {
		sqlite3_reset(st);
		sqlite3_bind_text(st, 1, cur, -1, SQLITE_TRANSIENT);
		if ((r = sqlite3_step(st)) != SQLITE_ROW)
			break;
		const char *parent = (const char *)sqlite3_column_text(st, 1);
		long long gen = sqlite3_column_int64(st, 2);
		if (!n)
			oyk_json_printf(out, "{\"id\":%j,\"run_id\":%lld,"
					     "\"ancestry\":[", id,
				        (long long)sqlite3_column_int64(st, 6));
		node(out, n++ > 0, cur, parent, gen,
		     sqlite3_column_type(st, 5) == SQLITE_NULL
			     ? gen : sqlite3_column_int64(st, 5),
		     sqlite3_column_double(st, 3),
		     (const char *)sqlite3_column_text(st, 4), 0);
		/* a parent is a generation shallower: the walk ends */
		if (!parent || !oyk_id_valid(parent) || gen <= 0 ||
		    n > OYK_TREE_MAX_LIMIT)
			break;
		snprintf(cur, sizeof cur, "%s", parent);
	}
	sqlite3_finalize(st);
	if (r != SQLITE_ROW && r != SQLITE_DONE)
		return db_fail(out, h);
	if (!n)
		return oyk_json_error(out, 404, "no such genome");
	/* a parent missing from the record ends the path early */
	oyk_buf_printf(out, "],\"count\":%ld,\"complete\":%s}", n,
		       r == SQLITE_ROW ? "true" : "false");
	return 200;
}

/* ---- Newick ---- */

struct nw {
	char (*id)[OYK_ID_LEN + 1];
	int *parent;     /* index, or -1 */
	long long *born;
	int *first, *next; /* children lists */
	int n, cap;
};

static void nw_free(struct nw *t)
{
	free(t->id);
	free(t->parent);
	free(t->born);
	free(t->first);
	free(t->next);
	memset(t, 0, sizeof *t);
}

static int nw_add(struct nw *t, const char *id, long long born)
{
	if (t->n == t->cap) {
		int cap = t->cap ? t->cap * 2 : 1024;
		void *a = realloc(t->id, cap * sizeof *t->id);
		if (a)
			t->id = a;
		void *b = realloc(t->parent, cap * sizeof *t->parent);
		if (b)
			t->parent = b;
		void *c = realloc(t->born, cap * sizeof *t->born);
		if (c)
			t->born = c;
		if (!a || !b || !c)
			return -1;
		t->cap = cap;
	}
	snprintf(t->id[t->n], OYK_ID_LEN + 1, "%s", id);
	t->born[t->n] = born;
	t->parent[t->n] = -1;
	t->n++;
	return 0;
}

/* One run's tree: "(A,B,...)run_R;" where each founder or fresh genome
 * hangs from the run's root with its birth as branch length, and a
 * child from its parent with the difference of their births. */
static int newick_run(sqlite3 *h, int64_t run, struct oyk_buf *out,
		      char *err, size_t errsz)
{
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, "SELECT g.id, g.parent_id, coalesce("
			       "l.born_generation, g.generation) AS born FROM "
			       "genomes g LEFT JOIN lineage l ON l.genome_id = "
			       "g.id WHERE g.run_id = ? ORDER BY born, g.id", -1,
			       &st, NULL) != SQLITE_OK) {
		snprintf(err, errsz, "cannot read the record: %s",
			 sqlite3_errmsg(h));
		return -1;
	}
	sqlite3_bind_int64(st, 1, run);
	struct nw t = { 0 };
	struct idset ix = { 0 };
	char (*parents)[OYK_ID_LEN + 1] = NULL;
	int r, rc = -1, pcap = 0;
	while ((r = sqlite3_step(st)) == SQLITE_ROW) {
		const char *id = (const char *)sqlite3_column_text(st, 0);
		const char *p = (const char *)sqlite3_column_text(st, 1);
		if (nw_add(&t, id, sqlite3_column_int64(st, 2)) ||
		    idset_put(&ix, id, t.n - 1))
			goto oom;
		if (t.n > pcap) {
			pcap = t.cap;
			void *np = realloc(parents, pcap * sizeof *parents);
			if (!np)
				goto oom;
			parents = np;
		}
		snprintf(parents[t.n - 1], OYK_ID_LEN + 1, "%s", p ? p : "");
	}
	if (r != SQLITE_DONE) {
		snprintf(err, errsz, "cannot read the record: %s",
			 sqlite3_errmsg(h));
		goto out;
	}
	if (!t.n) {
		rc = 0;
		goto out;
	}
	t.first = malloc(t.n * sizeof *t.first);
	t.next = malloc(t.n * sizeof *t.next);
	if (!t.first || !t.next)
		goto oom;
	for (int i = 0; i < t.n; i++)
		t.first[i] = t.next[i] = -1;
	/* children in birth order: link from the last */
	int top = -1;
	for (int i = t.n - 1; i >= 0; i--) {
		long k = parents[i][0] ? idset_find(&ix, parents[i]) : -1;
		int p = k >= 0 ? ix.val[k] : -1;
		if (p >= 0 && p != i) {
			t.parent[i] = p;
			t.next[i] = t.first[p];
			t.first[p] = i;
		} else {
			t.next[i] = top;
			top = i;
		}
	}
	/* iterative: a 500-generation lineage is 500 deep */
	int *stack = malloc((t.n + 1) * sizeof *stack);
	unsigned char *open = calloc(t.n, 1);
	if (!stack || !open) {
		free(stack);
		free(open);
		goto oom;
	}
	oyk_buf_puts(out, "(");
	int sp = 0, first_top = 1;
	for (int root = top; root >= 0; root = t.next[root]) {
		if (!first_top)
			oyk_buf_puts(out, ",");
		first_top = 0;
		stack[sp++] = root;
		while (sp) {
			int i = stack[sp - 1];
			if (!open[i] && t.first[i] >= 0) {
				open[i] = 1;
				oyk_buf_puts(out, "(");
				stack[sp++] = t.first[i];
				continue;
			}
			if (open[i])
				oyk_buf_puts(out, ")");
			long long len = t.parent[i] >= 0
				? t.born[i] - t.born[t.parent[i]] : t.born[i];
			oyk_buf_printf(out, "%.8s:%lld", t.id[i], len);
			sp--;
			if (t.parent[i] >= 0 && t.next[i] >= 0) {
				oyk_buf_puts(out, ",");
				stack[sp++] = t.next[i];
			}
		}
	}
	oyk_buf_printf(out, ")run_%lld;\n", (long long)run);
	free(stack);
	free(open);
	rc = 0;
	goto out;
oom:
	snprintf(err, errsz, "out of memory");
out:
	sqlite3_finalize(st);
	nw_free(&t);
	idset_free(&ix);
	free(parents);
	return rc;
}

int oyk_tree_newick(struct oyk_db *db, int64_t run, struct oyk_buf *out,
		    char *err, size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, "SELECT id FROM runs WHERE ?1 = 0 OR id = ?1 "
			       "ORDER BY id", -1, &st, NULL) != SQLITE_OK) {
		snprintf(err, errsz, "cannot read the record: %s",
			 sqlite3_errmsg(h));
		return -1;
	}
	sqlite3_bind_int64(st, 1, run);
	int64_t runs[4096];
	int n = 0, r;
	while ((r = sqlite3_step(st)) == SQLITE_ROW && n < 4096)
		runs[n++] = sqlite3_column_int64(st, 0);
	sqlite3_finalize(st);
	if (r == SQLITE_ROW) {
		snprintf(err, errsz, "more than 4096 runs: give one (--run)");
		return -1;
	}
	if (run && !n)
		return oyk_errk(err, errsz, OYK_E_NOT_FOUND, "no run %lld",
				(long long)run);
	/* one snapshot for every run */
	sqlite3_exec(h, "BEGIN", NULL, NULL, NULL);
	int rc = 0;
	for (int i = 0; i < n && !rc; i++)
		rc = newick_run(h, runs[i], out, err, errsz);
	sqlite3_exec(h, "COMMIT", NULL, NULL, NULL);
	return rc;
}
