/* embed: the session's messages, the steps' deadlines and skips, the
 * quotas and the record. */
#include <sqlite3.h>

#include "helpers.h"

#define PARSE(s, nj, m) oyk_embed_parse((s), strlen(s), (nj), (m))

static void embody_requests(void **state)
{
	(void)state;
	struct oyk_embed_msg m;
	assert_int_equal(PARSE("{\"type\":\"embody_request\",\"body\":{\"source\":"
			       "\"lineage\",\"founder\":\"0-7886132e\"},\"surface\":"
			       "\"biosphere\",\"name\":\"my-agent-01\"}", 0, &m), 0);
	assert_int_equal(m.type, OYK_EMBED_EMBODY);
	assert_int_equal(m.embody.source, OYK_EMBED_LINEAGE);
	assert_string_equal(m.embody.ref, "0-7886132e");
	assert_string_equal(m.embody.name, "my-agent-01");
	assert_int_equal(m.embody.sandbox, 0);
	assert_int_equal(m.embody.step_hz, 60);
	assert_int_equal(m.embody.budget_ms, 30);
	assert_int_equal(m.embody.auto_respawn, 0);
	assert_int_equal(PARSE("{\"type\":\"embody_request\",\"body\":{\"source\":"
			       "\"top\"},\"surface\":\"sandbox\",\"step_hz\":20,"
			       "\"latency_budget_ms\":100,\"auto_respawn\":true,"
			       "\"lock_body\":true}", 0, &m), 0);
	assert_int_equal(m.embody.source, OYK_EMBED_TOP);
	assert_int_equal(m.embody.sandbox, 1);
	assert_int_equal(m.embody.step_hz, 20);
	assert_int_equal(m.embody.budget_ms, 100);
	assert_true(m.embody.auto_respawn && m.embody.lock_body);
	assert_string_equal(m.embody.name, "");
	/* a name of 32 characters, some of two bytes */
	assert_int_equal(PARSE("{\"type\":\"embody_request\",\"body\":{\"source\":"
			       "\"random\"},\"name\":\"ééééééééééééééééééééééééééééééé"
			       "é\"}", 0, &m), 0);
	static const struct { const char *text, *code, *says; } refused[] = {
		{ "{\"type\":\"embody_request\"}", "bad-request", "body must be" },
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"mine\"}}",
		  "bad-request", "body.source must be" },
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"genome\","
		  "\"id\":\"xyz\"}}", "bad-request", "body.id must be" },
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"lineage\"}}",
		  "bad-request", "body.founder" },
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"surface\":\"moon\"}", "bad-request", "surface must be" },
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"123456789012345678901234567890123\"}", "bad-request",
		  "name must be 1 to 32" },
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"tab\\there\"}", "bad-request", "name must be" },
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"quo\\\"te\"}", "bad-request", "name must be" }, /* a quote */
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"it's\"}", "bad-request", "name must be" }, /* an apostrophe */
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"back\\\\slash\"}", "bad-request", "name must be" }, /* a backslash */
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"<b>bold</b>\"}", "bad-request", "name must be" }, /* angle brackets */
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"c1\\u0085\"}", "bad-request", "name must be" }, /* C1 control (NEL) */
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"rtl\\u202eevil\"}", "bad-request", "name must be" }, /* right-to-left override */
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"iso\\u2067x\"}", "bad-request", "name must be" }, /* isolate */
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"mark\\u200fx\"}", "bad-request", "name must be" }, /* right-to-left mark */
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"name\":\"arab\\u061cx\"}", "bad-request", "name must be" }, /* Arabic letter mark */
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"latency_budget_ms\":101}", "bad-request",
		  "latency_budget_ms must be a whole number from 1 to 100" },
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"step_hz\":0}", "bad-request", "step_hz must be" },
		{ "{\"type\":\"embody_request\",\"body\":{\"source\":\"top\"},"
		  "\"auto_respawn\":1}", "bad-request", "auto_respawn must be" },
		{ "not json", "bad-message", "not JSON" },
		{ "[1,2]", "bad-message", "with a type" },
		{ "{\"type\":\"dance\"}", "bad-message", "unknown message type 'dance'" },
		{ "{\"type\":\"release\",\"type\":\"release\"}", "bad-message", "not JSON" },
	};
	for (size_t i = 0; i < sizeof refused / sizeof *refused; i++) {
		assert_int_equal(PARSE(refused[i].text, 3, &m), -1);
		assert_string_equal(m.code, refused[i].code);
		if (!strstr(m.message, refused[i].says))
			fail_msg("%s: '%s' does not say '%s'", refused[i].text,
				 m.message, refused[i].says);
	}
}

static void step_actions(void **state)
{
	(void)state;
	struct oyk_embed_msg m;
	assert_int_equal(PARSE("{\"type\":\"step_action\",\"step\":42,\"action\":"
			       "[0.5,-3,1e300]}", 3, &m), 0);
	assert_int_equal(m.type, OYK_EMBED_ACTION);
	assert_int_equal(m.step, 42);
	assert_true(m.action[0] == 0.5 && m.action[1] == -1 && m.action[2] == 1);
	assert_int_equal(PARSE("{\"type\":\"step_action\",\"step\":42,\"action\":"
			       "[0.5,1]}", 3, &m), -1);
	assert_string_equal(m.code, "bad-action");
	assert_string_equal(m.message, "step 42: action has 2 values, the body "
			    "has 3 joints");
	assert_int_equal(PARSE("{\"type\":\"step_action\",\"step\":7,\"action\":"
			       "[0.5,NaN,1]}", 3, &m), -1);
	assert_string_equal(m.code, "bad-action");
	assert_int_equal(m.step, 7);
	assert_non_null(strstr(m.message, "NaN or Infinity"));
	assert_int_equal(PARSE("{\"type\":\"step_action\",\"step\":7,\"action\":"
			       "[0.5,\"x\",1]}", 3, &m), -1);
	assert_string_equal(m.message, "step 7: action[1] is not a number");
	assert_int_equal(PARSE("{\"type\":\"step_action\",\"action\":[1,1,1]}", 3,
			       &m), -1);
	assert_string_equal(m.code, "bad-request");
	assert_int_equal(PARSE("{\"type\":\"release\"}", 3, &m), 0);
	assert_int_equal(m.type, OYK_EMBED_RELEASE);
}

/* The NaN of a Python client: the step is read from the message's own
 * bytes, which are not NUL-terminated (strtol read past them: found by
 * tests/fuzz/fuzz_embed.c). */
static void nan_step_within_the_message(void **state)
{
	(void)state;
	static const char text[] = "{\"type\":\"step_action\",\"action\":[NaN],"
				   "\"step\":12";
	/* what follows the message in the buffer is not the message's */
	char *buf = malloc(sizeof text + 2);
	memcpy(buf, text, sizeof text - 1);
	memcpy(buf + sizeof text - 1, "345", 3);
	struct oyk_embed_msg m;
	assert_int_equal(oyk_embed_parse(buf, sizeof text - 1, 3, &m), -1);
	assert_string_equal(m.code, "bad-action");
	assert_int_equal(m.step, 12);
	assert_string_equal(m.message, "step 12: the action holds NaN or "
			    "Infinity (not numbers in JSON)");
	free(buf);
}

/* A refusal quoting the client's bytes is UTF-8 still, so that its error
 * line is JSON (found by tests/fuzz/fuzz_embed.c): Jansson's "near" text
 * stops inside a character, and a type is cut at 40 bytes. */
static void refusals_are_utf8(void **state)
{
	(void)state;
	struct oyk_embed_msg m;
	assert_int_equal(PARSE("\"\\\\\\\xd7\xb2", 3, &m), -1);
	assert_string_equal(m.code, "bad-message");
	assert_string_equal(m.message, "not JSON: invalid escape near "
			    "'\"\\\\\\?'");
	char type[80];
	snprintf(type, sizeof type, "{\"type\":\"%s\xc3\xa9\xc3\xa9\"}",
		 "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa"); /* 39 a */
	assert_int_equal(PARSE(type, 3, &m), -1);
	assert_string_equal(m.message, "unknown message type 'aaaaaaaaaaaaaaaaaa"
			    "aaaaaaaaaaaaaaaaaaaaa?' (embody_request, step_action, "
			    "release)");
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_embed_error(&b, m.code, m.message);
	json_t *v = json_loadb(b.data, b.len, 0, NULL);
	assert_non_null(v);
	assert_string_equal(json_string_value(json_object_get(v, "message")),
			    m.message);
	json_decref(v);
	oyk_buf_free(&b);
}

static void deadlines_and_skips(void **state)
{
	(void)state;
	struct oyk_embed_steps s;
	oyk_embed_steps_init(&s, 30);
	assert_true(isinf(oyk_embed_next_deadline(&s)));
	oyk_embed_sent(&s, 0, 10.000);
	oyk_embed_sent(&s, 1, 10.017);
	assert_near(oyk_embed_next_deadline(&s), 10.030, 1e-9);
	assert_int_equal(oyk_embed_overdue(&s, 10.029), -1);
	/* step 1 answered first (out of order is fine), then 0 */
	assert_int_equal(oyk_embed_answered(&s, 1), 1);
	assert_int_equal(oyk_embed_answered(&s, 1), 0);
	assert_int_equal(oyk_embed_answered(&s, 0), 1);
	assert_int_equal(s.n, 0);
	/* three misses in a row */
	oyk_embed_sent(&s, 2, 11.0);
	oyk_embed_sent(&s, 3, 11.017);
	oyk_embed_sent(&s, 4, 11.034);
	assert_int_equal(oyk_embed_overdue(&s, 11.031), 2);
	assert_int_equal(s.consecutive, 1);
	assert_int_equal(oyk_embed_overdue(&s, 11.031), -1);
	assert_int_equal(oyk_embed_answered(&s, 2), 0); /* too late */
	assert_int_equal(oyk_embed_overdue(&s, 11.1), 3);
	assert_int_equal(oyk_embed_overdue(&s, 11.1), 4);
	assert_int_equal(s.consecutive, 3);
	assert_int_equal(s.skipped, 3);
	/* an answer in time starts the count again */
	oyk_embed_sent(&s, 5, 12.0);
	assert_int_equal(oyk_embed_answered(&s, 5), 1);
	assert_int_equal(s.consecutive, 0);
	/* a refused action is a miss */
	oyk_embed_sent(&s, 6, 13.0);
	oyk_embed_miss(&s, 6);
	assert_int_equal(s.consecutive, 1);
	assert_int_equal(s.skipped, 4);
	assert_int_equal(s.n, 0);
	/* the ring forgets the oldest when a client answers nothing for long */
	for (long k = 7; k < 7 + 2 * OYK_EMBED_WAITING; k++)
		oyk_embed_sent(&s, k, 14.0);
	assert_int_equal(s.n, OYK_EMBED_WAITING);
	assert_int_equal(oyk_embed_overdue(&s, 15.0), 7 + OYK_EMBED_WAITING);
	assert_int_equal(s.sent, 7 + 2 * OYK_EMBED_WAITING);
}

static void quotas_and_record(void **state)
{
	(void)state;
	struct oyk_embed_quota q;
	oyk_embed_quota(OYK_TIER_FREE, &q);
	assert_int_equal(q.concurrent, 1);
	assert_int_equal(q.minutes_per_day, 60);
	assert_int_equal(q.sandbox, 0);
	oyk_embed_quota(OYK_TIER_PAID, &q);
	assert_int_equal(q.concurrent, 4);
	assert_int_equal(q.minutes_per_day, 0);
	assert_int_equal(q.sandbox, 1);

	char dir[64], path[128], err[300];
	temp_dir_make(dir, "embed");
	snprintf(path, sizeof path, "%s/e.db", dir);
	struct oyk_db *db = oyk_db_open(path, OYK_DB_SHARED, err, sizeof err);
	assert_non_null(db);
	struct oyk_key_new k;
	assert_int_equal(oyk_key_add(db, "lab", -1, &k, err, sizeof err), 0);
	assert_int_equal(k.tier, OYK_TIER_FREE);
	struct oyk_key_owner o;
	assert_int_equal(oyk_key_check(db, k.key, &o, err, sizeof err), 1);
	assert_string_equal(o.workspace, "lab");
	assert_int_equal(o.key_id, k.key_id);
	char wrong[OYK_KEY_LEN + 1];
	memcpy(wrong, k.key, sizeof wrong);
	wrong[OYK_KEY_LEN - 1] = wrong[OYK_KEY_LEN - 1] == '0' ? '1' : '0';
	assert_int_equal(oyk_key_check(db, wrong, &o, err, sizeof err), 0);
	assert_string_equal(o.why, "unknown key");
	assert_int_equal(oyk_key_check(db, "hunter2", &o, err, sizeof err), 0);
	assert_string_equal(o.why, "not an oyk API key");

	/* today (UTC): 10 minutes ended, 6 dropped (charged 3), one running
	 * for 2; yesterday's 50 do not count, nor the part of one that
	 * started before midnight */
	double now = 1797379200.0 + 12 * 3600; /* 2026-12-16T12:00Z */
	double midnight = 1797379200.0;
	struct oyk_embed_record r = { k.workspace_id, k.key_id, "a", 0,
				      OYK_EMBED_TOP, "c", "g", "l", 0 };
	struct { double start, end; const char *reason; } rows[] = {
		{ now - 3600, now - 3000, "fell" },
		{ now - 2000, now - 1640, "dropped" },
		{ midnight - 86400, midnight - 86400 + 3000, "aged_out" },
		{ midnight - 600, midnight + 60, "released" },
		{ now - 120, 0, NULL },
	};
	for (size_t i = 0; i < sizeof rows / sizeof *rows; i++) {
		r.started_at = rows[i].start;
		int64_t id = oyk_embed_record_start(db, &r, err, sizeof err);
		assert_true(id > 0);
		if (!rows[i].reason)
			continue;
		struct oyk_embed_end e = { rows[i].end, rows[i].reason, 100, 2,
					   1.5, 12.0 };
		assert_int_equal(oyk_embed_record_end(db, id, &e, err, sizeof err), 0);
	}
	int ok;
	double used = oyk_embed_minutes_today(db, k.workspace_id, now, &ok);
	assert_true(ok);
	assert_near(used, 10 + 3 + 1 + 2, 1e-6);
	assert_near(oyk_embed_minutes_today(db, 999, now, &ok), 0, 0);
	/* revoked keys are refused */
	assert_int_equal(oyk_key_revoke(db, k.prefix, err, sizeof err), 1);
	assert_int_equal(oyk_key_check(db, k.key, &o, err, sizeof err), 0);
	assert_string_equal(o.why, "revoked key");
	assert_int_equal(oyk_key_revoke(db, k.prefix, err, sizeof err), -1);

	/* a prefix (32 bits) that two live keys share revokes neither; the
	 * whole key or its id names one */
	struct oyk_key_new k1;
	assert_int_equal(oyk_key_add(db, "lab", -1, &k1, err, sizeof err), 0);
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(db), "INSERT INTO "
			 "api_keys (workspace_id, prefix, sha256, created_at) "
			 "VALUES (?, ?, printf('%064d', 7), 0)", -1, &st, NULL),
			 SQLITE_OK);
	sqlite3_bind_int64(st, 1, k1.workspace_id);
	sqlite3_bind_text(st, 2, k1.prefix, -1, SQLITE_STATIC);
	assert_int_equal(sqlite3_step(st), SQLITE_DONE);
	sqlite3_finalize(st);
	assert_int_equal(oyk_key_revoke(db, k1.prefix, err, sizeof err), -1);
	assert_non_null(strstr(err, "prefix of 2 live keys"));
	assert_int_equal(oyk_key_check(db, k1.key, &o, err, sizeof err), 1);
	assert_int_equal(oyk_key_revoke(db, k1.key, err, sizeof err), 1);
	assert_int_equal(oyk_key_check(db, k1.key, &o, err, sizeof err), 0);
	/* the other keeps its life; now the prefix names it alone */
	assert_int_equal(oyk_key_revoke(db, k1.prefix, err, sizeof err), 1);
	assert_int_equal(oyk_key_revoke(db, k1.prefix, err, sizeof err), -1);

	/* rows a dead server left open: closed as server-restart, at the
	 * last moment the record saw a server (here the newest start) */
	int64_t open1 = oyk_embed_record_start(db, &r, err, sizeof err);
	r.started_at = now - 30;
	int64_t open2 = oyk_embed_record_start(db, &r, err, sizeof err);
	assert_true(open1 > 0 && open2 > 0);
	assert_int_equal(oyk_embed_record_recover(db, err, sizeof err), 3);
	assert_int_equal(oyk_embed_record_recover(db, err, sizeof err), 0);
	assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(db), "SELECT count(*), "
			 "min(ended_at), max(ended_at) FROM embed_sessions WHERE "
			 "end_reason = 'server-restart'", -1, &st, NULL), SQLITE_OK);
	assert_int_equal(sqlite3_step(st), SQLITE_ROW);
	assert_int_equal(sqlite3_column_int(st, 0), 3);
	assert_true(sqlite3_column_double(st, 1) == now - 30);
	assert_true(sqlite3_column_double(st, 2) == now - 30);
	sqlite3_finalize(st);
	oyk_db_close(db);
	temp_dir_remove(dir);
}

static void errors_as_json(void **state)
{
	(void)state;
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_embed_error(&b, "bad-action", "step 3: \"x\"");
	assert_string_equal(b.data, "{\"type\":\"error\",\"code\":\"bad-action\","
			    "\"message\":\"step 3: \\\"x\\\"\"}");
	oyk_buf_free(&b);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(embody_requests),
		cmocka_unit_test(step_actions),
		cmocka_unit_test(nan_step_within_the_message),
		cmocka_unit_test(refusals_are_utf8),
		cmocka_unit_test(deadlines_and_skips),
		cmocka_unit_test(quotas_and_record),
		cmocka_unit_test(errors_as_json),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
