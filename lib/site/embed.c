/* embed — the embedding API's session, apart from the sockets: what a
 * client's message says, which steps wait for an action and when they
 * are skipped, the quotas, and the record of every embodiment
 * (examples/embed-protocol.md is the contract). */
#include <math.h>
#include <sqlite3.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "site/siteint.h"

static int bad(struct oyk_embed_msg *m, const char *code, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));

/* Make s well-formed UTF-8 in place: a message may quote the client's
 * bytes (Jansson's "near '...'" stops inside a character; a type is cut
 * at 40 bytes), and the error line carrying it must be valid JSON and a
 * valid WebSocket text frame. A lead byte too near the end for its
 * character (one cut short) ends the text; any other stray byte becomes
 * '?'. */
static void utf8_clean(char *s)
{
	size_t n = strlen(s);
	for (size_t i = 0; i < n;) {
		unsigned char c = (unsigned char)s[i];
		size_t k = c < 0x80 ? 1 : c >= 0xc2 && c <= 0xdf ? 2
			 : c >= 0xe0 && c <= 0xef ? 3 : c >= 0xf0 && c <= 0xf4 ? 4
			 : 0;
		if (k && k <= n - i && oyk_utf8_valid(s + i, k)) {
			i += k;
		} else if (k > n - i) {
			s[i] = '\0'; /* the last character, cut short */
			return;
		} else {
			s[i++] = '?';
		}
	}
}

static int bad(struct oyk_embed_msg *m, const char *code, const char *fmt, ...)
{
	snprintf(m->code, sizeof m->code, "%s", code);
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(m->message, sizeof m->message, fmt, ap);
	va_end(ap);
	utf8_clean(m->message);
	return -1;
}

static const char *const source_names[] = { "lineage", "genome", "top",
					    "random" };

const char *oyk_embed_source_name(enum oyk_embed_source s)
{
	return (int)s >= 0 && (int)s < 4 ? source_names[s] : "?";
}

/* A name shown over a creature: printable, no quotes, backslashes or
 * angle brackets that a page would have to escape twice, no controls (C0,
 * DEL, C1) and no bidirectional overrides or marks (U+061C, U+200E/F,
 * U+202A-E, U+2066-9) that would turn the text around it; other UTF-8 is
 * fine. */
static int name_ok(const char *s, size_t n)
{
	if (n < 1 || !oyk_utf8_valid(s, n))
		return 0;
	size_t chars = 0;
	const unsigned char *u = (const unsigned char *)s;
	for (size_t i = 0; i < n; i++) {
		unsigned char c = u[i];
		if (c < 0x20 || c == 0x7f || strchr("\"'\\<>`", c))
			return 0;
		if (c == 0xc2 && i + 1 < n && u[i + 1] >= 0x80 && u[i + 1] <= 0x9f)
			return 0; /* C1 */
		if (c == 0xd8 && i + 1 < n && u[i + 1] == 0x9c)
			return 0; /* U+061C */
		if (c == 0xe2 && i + 2 < n && u[i + 1] == 0x80 &&
		    (u[i + 2] == 0x8e || u[i + 2] == 0x8f ||
		     (u[i + 2] >= 0xaa && u[i + 2] <= 0xae)))
			return 0; /* U+200E/F, U+202A-E */
		if (c == 0xe2 && i + 2 < n && u[i + 1] == 0x81 &&
		    u[i + 2] >= 0xa6 && u[i + 2] <= 0xa9)
			return 0; /* U+2066-9 */
		if ((c & 0xc0) != 0x80)
			chars++;
	}
	return chars <= OYK_EMBED_NAME_MAX;
}

static int int_field(json_t *o, const char *key, long lo, long hi, long *out,
		     struct oyk_embed_msg *m)
{
	json_t *v = json_object_get(o, key);
	if (!v)
		return 0;
	if (!json_is_integer(v) || json_integer_value(v) < lo ||
	    json_integer_value(v) > hi)
		return bad(m, "bad-request", "%s must be a whole number from %ld "
			   "to %ld", key, lo, hi);
	*out = (long)json_integer_value(v);
	return 0;
}

static int bool_field(json_t *o, const char *key, int *out,
		      struct oyk_embed_msg *m)
{
	json_t *v = json_object_get(o, key);
	if (!v)
		return 0;
	if (!json_is_boolean(v))
		return bad(m, "bad-request", "%s must be true or false", key);
	*out = json_is_true(v);
	return 0;
}

static int parse_embody(json_t *o, struct oyk_embed_msg *m)
{
	struct oyk_embed_request *r = &m->embody;
	memset(r, 0, sizeof *r);
	r->step_hz = OYK_EMBED_HZ;
	r->budget_ms = OYK_EMBED_BUDGET_MS;
	json_t *body = json_object_get(o, "body");
	if (!json_is_object(body))
		return bad(m, "bad-request", "body must be an object with a "
			   "source: lineage, genome, top or random");
	const char *src = json_string_value(json_object_get(body, "source"));
	int k = -1;
	for (int i = 0; src && i < 4; i++)
		if (!strcmp(src, source_names[i]))
			k = i;
	if (k < 0)
		return bad(m, "bad-request", "body.source must be lineage, "
			   "genome, top or random");
	r->source = (enum oyk_embed_source)k;
	if (r->source == OYK_EMBED_LINEAGE) {
		const char *f = json_string_value(json_object_get(body, "founder"));
		if (!f || !*f || strlen(f) >= sizeof r->ref)
			return bad(m, "bad-request", "body.founder must be a "
				   "lineage label such as 0-7886132e");
		snprintf(r->ref, sizeof r->ref, "%s", f);
	} else if (r->source == OYK_EMBED_GENOME) {
		const char *id = json_string_value(json_object_get(body, "id"));
		if (!id || !oyk_id_valid(id))
			return bad(m, "bad-request", "body.id must be a genome "
				   "id (32 lower-case hex digits)");
		snprintf(r->ref, sizeof r->ref, "%s", id);
	}
	json_t *surface = json_object_get(o, "surface");
	const char *s = surface ? json_string_value(surface) : "biosphere";
	if (!s || (strcmp(s, "biosphere") && strcmp(s, "sandbox")))
		return bad(m, "bad-request", "surface must be biosphere or "
			   "sandbox");
	r->sandbox = !strcmp(s, "sandbox");
	json_t *name = json_object_get(o, "name");
	if (name && !json_is_null(name)) {
		const char *n = json_string_value(name);
		if (!n || !name_ok(n, json_string_length(name)))
			return bad(m, "bad-request", "name must be 1 to %d "
				   "printable characters, without quotes, "
				   "backslashes, angle brackets or direction "
				   "marks", OYK_EMBED_NAME_MAX);
		snprintf(r->name, sizeof r->name, "%s", n);
	}
	long hz = r->step_hz, budget = r->budget_ms;
	if (int_field(o, "step_hz", 1, OYK_EMBED_HZ_MAX, &hz, m) ||
	    int_field(o, "latency_budget_ms", 1, OYK_EMBED_BUDGET_MAX_MS,
		      &budget, m) ||
	    bool_field(o, "auto_respawn", &r->auto_respawn, m) ||
	    bool_field(o, "lock_body", &r->lock_body, m))
		return -1;
	r->step_hz = (int)hz;
	r->budget_ms = (int)budget;
	return 0;
}

static int parse_action(json_t *o, int n_joints, struct oyk_embed_msg *m)
{
	json_t *step = json_object_get(o, "step");
	if (!json_is_integer(step) || json_integer_value(step) < 0)
		return bad(m, "bad-request", "step_action needs the step it "
			   "answers, a whole number");
	m->step = (long)json_integer_value(step);
	json_t *a = json_object_get(o, "action");
	if (!json_is_array(a))
		return bad(m, "bad-action", "step %ld: action must be an array "
			   "of %d numbers", m->step, n_joints);
	if ((int)json_array_size(a) != n_joints)
		return bad(m, "bad-action", "step %ld: action has %zu values, "
			   "the body has %d joints", m->step,
			   json_array_size(a), n_joints);
	for (int i = 0; i < n_joints; i++) {
		json_t *v = json_array_get(a, (size_t)i);
		if (!json_is_number(v))
			return bad(m, "bad-action", "step %ld: action[%d] is not "
				   "a number", m->step, i);
		double x = json_number_value(v);
		if (!isfinite(x))
			return bad(m, "bad-action", "step %ld: action[%d] is not "
				   "finite", m->step, i);
		m->action[i] = x < -1 ? -1 : x > 1 ? 1 : x;
	}
	return 0;
}

int oyk_embed_parse(const char *text, size_t len, int n_joints,
		    struct oyk_embed_msg *m)
{
	memset(m, 0, sizeof *m);
	json_error_t je;
	/* JSON's NaN and Infinity are not JSON: Jansson refuses them, and
	 * numbers too large for a double come back as errors too */
	json_t *o = json_loadb(text, len, JSON_REJECT_DUPLICATES, &je);
	if (!o) {
		/* Python's json.dumps writes NaN and Infinity, which JSON does
		 * not have: name the real fault of such an action */
		if (memmem(text, len, "\"step_action\"", 13) &&
		    (memmem(text, len, "NaN", 3) || memmem(text, len, "Infinity", 8))) {
			m->type = OYK_EMBED_ACTION;
			m->step = -1;
			const char *p = memmem(text, len, "\"step\"", 6);
			if (p) {
				p += 6;
				while (p < text + len && (*p == ' ' || *p == ':'))
					p++;
				/* the text is not NUL-terminated: strtol reads a
				 * copy of the digits, never past len */
				char num[24];
				size_t k = 0;
				while (p + k < text + len && k < sizeof num - 1 &&
				       p[k] >= '0' && p[k] <= '9')
					k++;
				memcpy(num, p, k);
				num[k] = '\0';
				char *end;
				long v = strtol(num, &end, 10);
				if (end != num && v >= 0)
					m->step = v;
			}
			return bad(m, "bad-action", "step %ld: the action holds "
				   "NaN or Infinity (not numbers in JSON)",
				   m->step);
		}
		return bad(m, "bad-message", "not JSON: %s", je.text);
	}
	int rc = -1;
	const char *type = json_string_value(json_object_get(o, "type"));
	if (!json_is_object(o) || !type) {
		bad(m, "bad-message", "a message is a JSON object with a type");
	} else if (!strcmp(type, "embody_request")) {
		m->type = OYK_EMBED_EMBODY;
		rc = parse_embody(o, m);
	} else if (!strcmp(type, "step_action")) {
		m->type = OYK_EMBED_ACTION;
		rc = parse_action(o, n_joints, m);
	} else if (!strcmp(type, "release")) {
		m->type = OYK_EMBED_RELEASE;
		rc = 0;
	} else {
		bad(m, "bad-message", "unknown message type '%.40s' "
		    "(embody_request, step_action, release)", type);
	}
	json_decref(o);
	return rc;
}

/* ---- steps waiting for an action ---- */

void oyk_embed_steps_init(struct oyk_embed_steps *s, int budget_ms)
{
	memset(s, 0, sizeof *s);
	s->budget = budget_ms / 1000.0;
}

void oyk_embed_sent(struct oyk_embed_steps *s, long step, double now)
{
	/* the oldest waiting step is forgotten when the ring is full: it is
	 * long past its budget by then (OYK_EMBED_WAITING × a step) */
	if (s->n == OYK_EMBED_WAITING) {
		s->head = (s->head + 1) % OYK_EMBED_WAITING;
		s->n--;
	}
	int k = (s->head + s->n) % OYK_EMBED_WAITING;
	s->step[k] = step;
	s->deadline[k] = now + s->budget;
	s->n++;
	s->last_sent = step;
	s->sent++;
}

int oyk_embed_answered(struct oyk_embed_steps *s, long step)
{
	for (int i = 0; i < s->n; i++) {
		int k = (s->head + i) % OYK_EMBED_WAITING;
		if (s->step[k] != step)
			continue;
		/* in time: drop it (and the count of misses) */
		for (int j = i; j > 0; j--) {
			int a = (s->head + j) % OYK_EMBED_WAITING;
			int b = (s->head + j - 1) % OYK_EMBED_WAITING;
			s->step[a] = s->step[b];
			s->deadline[a] = s->deadline[b];
		}
		s->head = (s->head + 1) % OYK_EMBED_WAITING;
		s->n--;
		s->consecutive = 0;
		return 1;
	}
	return 0; /* already skipped, or never sent */
}

double oyk_embed_sent_at(const struct oyk_embed_steps *s, long step)
{
	for (int i = 0; i < s->n; i++) {
		int k = (s->head + i) % OYK_EMBED_WAITING;
		if (s->step[k] == step)
			return s->deadline[k] - s->budget;
	}
	return NAN;
}

long oyk_embed_overdue(struct oyk_embed_steps *s, double now)
{
	if (s->n == 0 || s->deadline[s->head] > now)
		return -1;
	long step = s->step[s->head];
	s->head = (s->head + 1) % OYK_EMBED_WAITING;
	s->n--;
	s->consecutive++;
	s->skipped++;
	return step;
}

void oyk_embed_miss(struct oyk_embed_steps *s, long step)
{
	/* a bad action: the step is answered, but as a miss */
	if (oyk_embed_answered(s, step)) {
		s->consecutive++;
		s->skipped++;
	}
}

double oyk_embed_next_deadline(const struct oyk_embed_steps *s)
{
	return s->n ? s->deadline[s->head] : INFINITY;
}

/* ---- quotas ---- */

void oyk_embed_quota(enum oyk_tier tier, struct oyk_embed_quota *q)
{
	q->concurrent = tier == OYK_TIER_PAID ? 4 : 1;
	q->minutes_per_day = tier == OYK_TIER_PAID ? 0 : 60;
	q->sandbox = tier == OYK_TIER_PAID;
	/* room for a reconnect while the old socket closes */
	q->sockets = 2 * q->concurrent + 2;
}

static double day_start(double now)
{
	time_t t = (time_t)now;
	struct tm tm;
	gmtime_r(&t, &tm);
	tm.tm_hour = tm.tm_min = tm.tm_sec = 0;
	return (double)timegm(&tm);
}

double oyk_embed_minutes_today(struct oyk_db *db, int64_t workspace_id,
			       double now, int *ok)
{
	/* ended embodiments as recorded (a dropped socket charged half, as
	 * oyk-serve(1) EMBEDDING API has it); running ones (no end yet) until now */
	static const char sql[] =
		"SELECT coalesce(sum((min(coalesce(ended_at, ?2), ?2) - "
		"max(started_at, ?3)) * CASE end_reason WHEN 'dropped' THEN 0.5 "
		"ELSE 1 END), 0) FROM embed_sessions WHERE workspace_id = ?1 AND "
		"(ended_at IS NULL OR ended_at > ?3)"; /* idx_embed_sessions_ended */
	sqlite3 *h = oyk_db_handle(db);
	sqlite3_stmt *st;
	double v = 0;
	*ok = 0;
	if (sqlite3_prepare_v2(h, sql, -1, &st, NULL) != SQLITE_OK)
		return 0;
	sqlite3_bind_int64(st, 1, workspace_id);
	sqlite3_bind_double(st, 2, now);
	sqlite3_bind_double(st, 3, day_start(now));
	if (sqlite3_step(st) == SQLITE_ROW) {
		v = sqlite3_column_double(st, 0) / 60.0;
		*ok = 1;
	}
	sqlite3_finalize(st);
	return v;
}

/* ---- the record ---- */

int64_t oyk_embed_record_start(struct oyk_db *db,
			       const struct oyk_embed_record *r, char *err,
			       size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, "INSERT INTO embed_sessions (workspace_id, "
			       "key_id, agent_name, surface, body_source, "
			       "creature_id, genome_id, lineage, started_at) "
			       "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", -1, &st,
			       NULL) != SQLITE_OK)
		return oyk_db_sql_error(h, "the record", err, errsz);
	sqlite3_bind_int64(st, 1, r->workspace_id);
	sqlite3_bind_int64(st, 2, r->key_id);
	sqlite3_bind_text(st, 3, r->name, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, 4, r->sandbox ? "sandbox" : "biosphere", -1,
			  SQLITE_STATIC);
	sqlite3_bind_text(st, 5, oyk_embed_source_name(r->source), -1,
			  SQLITE_STATIC);
	sqlite3_bind_text(st, 6, r->creature_id, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, 7, r->genome_id, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, 8, r->lineage, -1, SQLITE_STATIC);
	sqlite3_bind_double(st, 9, r->started_at);
	int rc = sqlite3_step(st);
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return oyk_db_sql_error(h, "the record", err, errsz);
	return sqlite3_last_insert_rowid(h);
}

int oyk_embed_record_end(struct oyk_db *db, int64_t id,
			 const struct oyk_embed_end *e, char *err, size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, "UPDATE embed_sessions SET ended_at = ?2, "
			       "end_reason = ?3, steps = ?4, skipped_steps = ?5, "
			       "distance = ?6, lifespan_s = ?7 WHERE id = ?1",
			       -1, &st, NULL) != SQLITE_OK)
		return oyk_db_sql_error(h, "the record", err, errsz);
	sqlite3_bind_int64(st, 1, id);
	sqlite3_bind_double(st, 2, e->ended_at);
	sqlite3_bind_text(st, 3, e->reason, -1, SQLITE_STATIC);
	sqlite3_bind_int64(st, 4, e->steps);
	sqlite3_bind_int64(st, 5, e->skipped);
	sqlite3_bind_double(st, 6, e->distance);
	sqlite3_bind_double(st, 7, e->lifespan_s);
	int rc = sqlite3_step(st);
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return oyk_db_sql_error(h, "the record", err, errsz);
	return 0;
}

int oyk_embed_record_recover(struct oyk_db *db, char *err, size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	char *msg = NULL;
	if (sqlite3_exec(h, "UPDATE embed_sessions SET end_reason = "
			 "'server-restart', ended_at = max(started_at, (SELECT "
			 "max(max(started_at, coalesce(ended_at, started_at))) "
			 "FROM embed_sessions)) WHERE ended_at IS NULL", NULL,
			 NULL, &msg) != SQLITE_OK) {
		oyk_errf(err, errsz, "the record: %s", msg ? msg : sqlite3_errmsg(h));
		sqlite3_free(msg);
		return -1;
	}
	return sqlite3_changes(h);
}

/* ---- what the server says ---- */

void oyk_embed_error(struct oyk_buf *b, const char *code, const char *message)
{
	oyk_json_printf(b, "{\"type\":\"error\",\"code\":%j,\"message\":", code);
	oyk_json_print_string(b, message, strlen(message));
	oyk_buf_puts(b, "}");
}
