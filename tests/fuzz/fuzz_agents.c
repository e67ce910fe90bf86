/* fuzz_agents — the embodied agents' state machine (lib/site/agents.c, with
 * lib/site/embed.c under it), driven as oyk-serve drives it: sessions opened
 * for authenticated keys, the clients' messages, the World's lines,
 * pumps at a clock the input moves, the clients taking what waits for
 * them, sockets closed, the World going away and coming back, the
 * server's shutdown. The harness plays the World: it reads what the
 * sessions write to its control channel and keeps which bodies it
 * holds for which workspace.
 *
 * The record, made once at init with the library's own writer: a run of
 * four genomes (for the body sources lineage, genome and top), and keys
 * of two workspaces: "free-ws" (free tier, two keys) and "paid-ws"
 * (paid). A sandbox (paid tier) would start an oyk-biosphere: such
 * requests are left out.
 *
 * Input: operations, a byte each and their arguments (see the switch
 * below): open a session (of one of the three keys), a client message
 * (from a template: embody_request with a source and options, the
 * step_action for the last step observed, release; or raw bytes), a
 * World line (from a template: embed_granted, embed_refused,
 * embed_terminated with a reason, step_observation; or raw bytes), pump
 * a session (the clock moves 0 to 1.3 s, or a minute, or an hour), take
 * everything a session has for its client, close it (dropped or not),
 * the World ends or starts again, the server stops.
 *
 * Oracle: every message for a client is a JSON object with a type; at
 * no time does a workspace hold more bodies in the World than its tier's
 * concurrent quota (oyk_embed_quota); every line to the World is one
 * JSON object with a type and a slot, an embody carrying a genome that
 * parses, an act at most OYK_JOINT_MAX values in [-1, 1], and no more
 * acts for a slot than observations it was sent; nothing is written to
 * the World after oyk_agents_shutdown; what waits for a client stays
 * within OYK_EMBED_QUEUE_LINES (+1, the error saying so) when the API
 * has that bound, else under 65536 lines (a generous cap; inputs are at
 * most 16 kB); close codes are the protocol's; deadlines are not NaN;
 * oyk_agents_counts and oyk_agents_sockets (where the API has them)
 * agree with the sessions open, none with a sandbox; and after
 * oyk_agents_free nothing leaks (LeakSanitizer). */
#include <math.h>
#include <sqlite3.h>

#include "fuzz.h"

#define SESSIONS 6
#define SLOTS 512

#ifdef OYK_EMBED_QUEUE_LINES
#define OUT_CAP (OYK_EMBED_QUEUE_LINES + 1)
#else
#define OUT_CAP 65536
#endif

/* the record */
static char db_path[128];
static sqlite3 *own;   /* the harness's connection: clears the sessions */
static char keys[3][OYK_KEY_LEN + 1];
static char gids[4][OYK_ID_LEN + 1];
static char label[32];

/* one input's run */
static struct oyk_agents *A;
static struct session {
	struct oyk_agent *s;
	int owner;         /* 0, 1: free-ws; 2: paid-ws */
	int nj;            /* its body's joints, from its grant */
	int slot;          /* its latest slot's number, 0: none */
} S[SESSIONS];
static struct oyk_key_owner owners[3];
static int current = -1; /* the session the harness is calling */
static int down;         /* oyk_agents_shutdown was called */
static int world_off;    /* the World is not running */
/* the World's view of slot eN */
static struct slot {
	int issued, held;
	int64_t workspace;
	enum oyk_tier tier;
	long observations, acts;
	long next_step;
} W[SLOTS];

static int slot_number(const char *s)
{
	if (!s || s[0] != 'e')
		return -1;
	char *end;
	long n = strtol(s + 1, &end, 10);
	return *end || n < 1 || n >= SLOTS ? -1 : (int)n;
}

static int held_by(int64_t workspace)
{
	int n = 0;
	for (int i = 0; i < SLOTS; i++)
		n += W[i].held && W[i].workspace == workspace;
	return n;
}

/* The sessions' writes to the World's control channel. */
static int world_write(void *ctx, const char *line, size_t len)
{
	(void)ctx;
	FUZZ_CHECK(!down, "a write to the World after the shutdown");
	FUZZ_CHECK(len && line[len - 1] == '\n', "a World line without its "
		   "newline");
	json_error_t je;
	json_t *v = json_loadb(line, len, JSON_REJECT_DUPLICATES, &je);
	if (!v || !json_is_object(v))
		fuzz_fail("not a JSON object to the World (%s): %.*s", je.text,
			  (int)len, line);
	const char *type = json_string_value(json_object_get(v, "type"));
	const char *slot = json_string_value(json_object_get(v, "slot"));
	int n = slot_number(slot);
	FUZZ_CHECK(type && n > 0, "a World line without type or slot: %.*s",
		   (int)len, line);
	if (world_off) {
		json_decref(v);
		return -1;
	}
	struct slot *w = &W[n];
	if (!strcmp(type, "embody")) {
		FUZZ_CHECK(!w->issued, "slot %s given twice", slot);
		FUZZ_CHECK(current >= 0 && S[current].s, "an embody outside a "
			   "session's call");
		struct oyk_genome g;
		char err[400];
		FUZZ_CHECK(!oyk_genome_from_json(&g, json_object_get(v, "genome"),
						 err, sizeof err),
			   "embody of a genome that does not parse: %s", err);
		const struct oyk_key_owner *o = &owners[S[current].owner];
		*w = (struct slot){ .issued = 1, .held = 1,
				    .workspace = o->workspace_id, .tier = o->tier };
		S[current].slot = n;
		struct oyk_embed_quota q;
		oyk_embed_quota(o->tier, &q);
		FUZZ_CHECK(held_by(o->workspace_id) <= q.concurrent,
			   "workspace %s holds %d bodies, its quota is %d",
			   o->workspace, held_by(o->workspace_id), q.concurrent);
	} else if (!strcmp(type, "release")) {
		w->held = 0;
	} else if (!strcmp(type, "act")) {
		json_t *a = json_object_get(v, "action");
		FUZZ_CHECK(json_is_array(a) && json_array_size(a) <= OYK_JOINT_MAX,
			   "act: %.*s", (int)len, line);
		for (size_t i = 0; i < json_array_size(a); i++) {
			double x = json_number_value(json_array_get(a, i));
			FUZZ_CHECK(json_is_number(json_array_get(a, i)) && x >= -1 &&
				   x <= 1, "act value %g", x);
		}
		w->acts++;
		FUZZ_CHECK(w->acts <= w->observations, "slot %s: %ld acts for %ld "
			   "observations", slot, w->acts, w->observations);
	} else {
		fuzz_fail("a World line of type %s", type);
	}
	json_decref(v);
	return 0;
}

static void wake(void *ctx)
{
	(void)ctx;
}

/* A World line, as the World's reader hands it over; the World's own
 * view follows what it says. */
static void world_line(const char *line, size_t len)
{
	json_t *v = json_loadb(line, len, 0, NULL);
	const char *type = json_string_value(json_object_get(v, "type"));
	int n = slot_number(json_string_value(json_object_get(v, "slot")));
	if (type && n > 0 && (!strcmp(type, "embed_terminated") ||
			      !strcmp(type, "embed_refused")))
		W[n].held = 0; /* the World let it go */
	if (type && n > 0 && !strcmp(type, "step_observation"))
		W[n].observations++;
	json_decref(v);
	oyk_agents_world_line(A, line, len);
}

/* ---- the record ---- */

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	(void)argc;
	(void)argv;
	char err[400];
	fuzz_dir_make("agents");
	snprintf(db_path, sizeof db_path, "%s", fuzz_path("r.db"));
	struct oyk_db *db = oyk_db_open(db_path, 0, err, sizeof err);
	FUZZ_INIT_CHECK(db, db_path, err);
	struct oyk_rng r;
	oyk_rng_seed(&r, 9);
	int64_t run = oyk_db_run_create(db, 1, 0, 15.0, 0, 1.0, err, sizeof err);
	FUZZ_INIT_CHECK(run == 1, "run", err);
	FUZZ_INIT_CHECK(!oyk_db_begin(db, err, sizeof err), "begin", err);
	for (int i = 0; i < 4; i++) {
		struct oyk_genome g;
		struct oyk_lineage l;
		FUZZ_INIT_CHECK(!oyk_genome_random(&g, &r, 3 + i, &r, err,
						   sizeof err), "genome", err);
		if (i) {
			memcpy(g.parent_id, gids[0], sizeof g.parent_id);
			g.generation = 1;
		}
		memcpy(l.root_id, i ? gids[0] : g.id, sizeof l.root_id);
		oyk_lineage_label(l.label, 0, l.root_id);
		l.born_generation = i ? 1 : 0;
		g.has_fitness = 1;
		g.fitness = 1.0 + i;
		FUZZ_INIT_CHECK(!oyk_db_genome_insert(db, run, &g, &l, 2.0, err,
						      sizeof err), "insert", err);
		memcpy(gids[i], g.id, sizeof gids[i]);
		if (!i)
			snprintf(label, sizeof label, "%s", l.label);
	}
	FUZZ_INIT_CHECK(!oyk_db_commit(db, err, sizeof err), "commit", err);
	oyk_db_close(db);
	db = oyk_db_open(db_path, OYK_DB_SHARED, err, sizeof err);
	FUZZ_INIT_CHECK(db, db_path, err);
	static const char *const ws[3] = { "free-ws", "free-ws", "paid-ws" };
	for (int i = 0; i < 3; i++) {
		struct oyk_key_new k;
		FUZZ_INIT_CHECK(!oyk_key_add(db, ws[i], i == 2 ? OYK_TIER_PAID
					     : OYK_TIER_FREE, &k, err, sizeof err),
				"key", err);
		memcpy(keys[i], k.key, sizeof keys[i]);
	}
	oyk_db_close(db);
	FUZZ_INIT_CHECK(sqlite3_open(db_path, &own) == SQLITE_OK, db_path,
			"sqlite3_open");
	sqlite3_busy_timeout(own, 5000);
	return 0;
}

/* ---- the clients ---- */

static void take_all(int k)
{
	struct session *ss = &S[k];
	if (!ss->s)
		return;
	struct oyk_buf b = OYK_BUF_INIT;
	long n = 0;
	while (oyk_agent_take(ss->s, &b)) {
		FUZZ_CHECK(++n <= OUT_CAP, "session %d: more than %d messages wait",
			   k, OUT_CAP);
		json_error_t je;
		json_t *v = json_loadb(b.data, b.len, 0, &je);
		if (!v || !json_is_object(v))
			fuzz_fail("a message for the client is not a JSON object "
				  "(%s): %.*s", je.text, (int)b.len, b.data);
		const char *type = json_string_value(json_object_get(v, "type"));
		FUZZ_CHECK(type, "a message without a type: %s", b.data);
		if (!strcmp(type, "embody_grant"))
			ss->nj = (int)json_integer_value(json_object_get(v,
							"n_joints"));
		json_decref(v);
	}
	oyk_buf_free(&b);
	const char *reason = NULL;
	int code = oyk_agent_close_code(ss->s, &reason);
	FUZZ_CHECK(code == 0 || code == 1001 || code == OYK_EMBED_CLOSE_LATENCY
#ifdef OYK_EMBED_CLOSE_IDLE
		   || code == OYK_EMBED_CLOSE_IDLE
#endif
#ifdef OYK_EMBED_CLOSE_OVERFLOW
		   || code == OYK_EMBED_CLOSE_OVERFLOW
#endif
		   , "close code %d", code);
	FUZZ_CHECK(reason, "a close code without a reason");
	if (code) { /* the server closes the socket */
		current = k;
		oyk_agent_close(ss->s, 0);
		current = -1;
		ss->s = NULL;
	}
}

static void message(int k, const char *text, size_t len)
{
	struct session *ss = &S[k];
	if (!ss->s)
		return;
	/* a sandbox would start a child process: not here */
	struct oyk_embed_msg m;
	if (ss->owner == 2 && !oyk_embed_parse(text, len, 0, &m) &&
	    m.type == OYK_EMBED_EMBODY && m.embody.sandbox)
		return;
	char *copy = malloc(len ? len : 1); /* exactly its bytes */
	if (!copy)
		abort();
	memcpy(copy, text, len);
	current = k;
	FUZZ_CHECK(oyk_agent_message(ss->s, copy, len) == 0, "message");
	current = -1;
	free(copy);
}

static void template_message(struct fin *in, int k)
{
	struct oyk_buf b = OYK_BUF_INIT;
	unsigned t = fin_u8(in), o = fin_u8(in);
	switch (t % 4) {
	case 0: { /* embody_request */
		static const char *const src[] = { "random", "top", "lineage",
						   "genome" };
		oyk_buf_printf(&b, "{\"type\":\"embody_request\",\"body\":"
			       "{\"source\":\"%s\"", src[o % 4]);
		if (o % 4 == 2)
			oyk_buf_printf(&b, ",\"founder\":\"%s\"", o & 4 ? label
				       : "9-deadbeef");
		if (o % 4 == 3)
			oyk_buf_printf(&b, ",\"id\":\"%s\"", o & 4
				       ? gids[(o >> 3) % 4]
				       : "0123456789abcdef0123456789abcdef");
		oyk_buf_puts(&b, "}");
		unsigned f = fin_u8(in);
		if (f & 1)
			oyk_buf_puts(&b, ",\"auto_respawn\":true");
		if (f & 2)
			oyk_buf_puts(&b, ",\"lock_body\":true");
		if (f & 4)
			oyk_buf_printf(&b, ",\"step_hz\":%u", f % 100 + 1);
		if (f & 8)
			oyk_buf_printf(&b, ",\"latency_budget_ms\":%u", f % 100 + 1);
		if (f & 16)
			oyk_buf_puts(&b, ",\"name\":\"fuzz \\u00e9\"");
		if (f & 32)
			oyk_buf_puts(&b, ",\"surface\":\"sandbox\"");
		oyk_buf_puts(&b, "}");
		break;
	}
	case 1: { /* the action for the last step observed, or near it */
		long step = S[k].slot ? W[S[k].slot].next_step - 1 : 0;
		step += (int)(o % 8) - 2;
		int n = o & 0x80 ? (int)(o >> 3) % 7 : S[k].nj;
		oyk_buf_printf(&b, "{\"type\":\"step_action\",\"step\":%ld,"
			       "\"action\":[", step);
		for (int i = 0; i < n; i++)
			oyk_buf_printf(&b, "%s%g", i ? "," : "",
				       ((int)fin_u8(in) - 128) / 64.0);
		oyk_buf_puts(&b, "]}");
		break;
	}
	case 2:
		oyk_buf_puts(&b, "{\"type\":\"release\"}");
		break;
	case 3: /* a Python client's NaN */
		oyk_buf_printf(&b, "{\"type\":\"step_action\",\"step\":%ld,"
			       "\"action\":[NaN]}", S[k].slot
			       ? W[S[k].slot].next_step - 1 : (long)o);
		break;
	}
	message(k, b.data, b.len);
	oyk_buf_free(&b);
}

static void template_world(struct fin *in)
{
	unsigned sel = fin_u8(in), t = fin_u8(in), o = fin_u8(in);
	/* a slot that was given (most often the latest), or one never given */
	int n = 0;
	for (int i = SLOTS - 1; i > 0 && !n; i--)
		if (W[i].issued)
			n = i;
	if (sel & 0x80)
		n = (int)(sel & 0x7f) % SLOTS;
	else if (n && (sel & 0x70))
		n = n - (int)(sel & 0x0f) > 0 ? n - (int)(sel & 0x0f) : n;
	char slot[16];
	snprintf(slot, sizeof slot, "e%d", n);
	struct oyk_buf b = OYK_BUF_INIT;
	static const char *const why[] = { "wandered", "fell", "aged_out",
		"stalled", "released", "rebuild_failed", "stopped", "latency" };
	switch (t % 4) {
	case 0:
		oyk_buf_printf(&b, "{\"type\":\"embed_granted\",\"slot\":\"%s\","
			       "\"creature_id\":\"agent-%s-x\",\"name\":\"n\"}",
			       slot, slot);
		break;
	case 1:
		oyk_buf_printf(&b, "{\"type\":\"embed_refused\",\"slot\":\"%s\","
			       "\"reason\":\"the World is full\"}", slot);
		break;
	case 2:
		oyk_buf_printf(&b, "{\"type\":\"embed_terminated\",\"slot\":\"%s\","
			       "\"reason\":\"%s\"", slot, why[o % 8]);
		if (o & 8)
			oyk_buf_printf(&b, ",\"lifespan_s\":%u.5,\"distance\":%u",
				       o, o / 3);
		oyk_buf_puts(&b, "}");
		break;
	case 3: {
		long step = n > 0 && n < SLOTS ? W[n].next_step : 0;
		if (o & 0x80)
			step += (int)(o & 0x0f) - 8;
		if (n > 0 && n < SLOTS && step >= W[n].next_step)
			W[n].next_step = step + 1;
		oyk_buf_printf(&b, "{\"type\":\"step_observation\",\"slot\":\"%s\","
			       "\"step\":%ld,\"t\":%g,\"root_pose\":[%u,-1.5,0.3,1,"
			       "0,0,0],\"joint_angles\":[0.1,0.2]}", slot, step,
			       step / 60.0, o % 13);
		break;
	}
	}
	world_line(b.data, b.len);
	oyk_buf_free(&b);
}

/* What the server shows of the sessions (GET /api/server) and counts
 * against a key (its sockets) agrees with what is open. */
static void check_counts(void)
{
#ifdef OYK_EMBED_QUEUE_LINES /* the API of the bounded queues */
	struct oyk_agents_counts c;
	oyk_agents_counts(A, &c);
	int open = 0;
	for (int k = 0; k < SESSIONS; k++)
		open += S[k].s != NULL;
	FUZZ_CHECK(c.sessions == open, "%d sessions counted, %d open",
		   c.sessions, open);
	FUZZ_CHECK(c.embodied >= 0 && c.embodied <= open, "%d embodied",
		   c.embodied);
	FUZZ_CHECK(c.queued_lines >= 0 && c.queued_lines <= (long)open * OUT_CAP,
		   "%ld lines queued for %d sessions", c.queued_lines, open);
	FUZZ_CHECK(c.sandboxes == 0 && c.sandboxes_stopping == 0,
		   "sandboxes where none was asked for");
	for (int i = 0; i < 3; i++) {
		int same = 0; /* keys 0 and 1 are two keys, one workspace */
		for (int k = 0; k < SESSIONS; k++)
			same += S[k].s && owners[S[k].owner].key_id == owners[i].key_id;
		FUZZ_CHECK(oyk_agents_sockets(A, owners[i].key_id) == same,
			   "key %d: %d sockets counted, %d open", i,
			   oyk_agents_sockets(A, owners[i].key_id), same);
	}
#endif
}

/* ---- one input ---- */

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct fin in = { data, size };
	char err[400];
	/* every input from an empty record of sessions: the daily quota
	 * starts afresh */
	if (sqlite3_exec(own, "DELETE FROM embed_sessions", NULL, NULL, NULL) !=
	    SQLITE_OK)
		fuzz_fail("cannot clear the sessions: %s", sqlite3_errmsg(own));
	memset(S, 0, sizeof S);
	memset(W, 0, sizeof W);
	down = world_off = 0;
	struct oyk_agents_opts o = { .db_path = db_path,
				     .biosphere_bin = "/nonexistent/oyk-biosphere",
				     .world_write = world_write, .wake = wake };
	A = oyk_agents_new(&o, err, sizeof err);
	FUZZ_CHECK(A, "oyk_agents_new: %s", err);
	for (int i = 0; i < 3; i++)
		FUZZ_CHECK(oyk_agents_auth(A, keys[i], &owners[i], err,
					   sizeof err) == 1, "auth %d: %s", i,
			   owners[i].why ? owners[i].why : err);
	double now = oyk_clock_wall();
	while (fin_left(&in)) {
		unsigned op = fin_u8(&in);
		int k = (int)(fin_u8(&in) % SESSIONS);
		struct session *ss = &S[k];
		switch (op % 10) {
		case 0: { /* a socket opens */
			unsigned who = fin_u8(&in) % 3;
			if (ss->s || down)
				break;
			ss->owner = (int)who;
			ss->s = oyk_agent_open(A, &owners[who], ss);
			FUZZ_CHECK(ss->s && oyk_agent_user(ss->s) == ss,
				   "oyk_agent_open");
			break;
		}
		case 1:
			template_message(&in, k);
			break;
		case 2: {
			size_t len;
			const char *t = fin_bytes(&in, 255, &len);
			message(k, t, len);
			break;
		}
		case 3:
			template_world(&in);
			break;
		case 4: {
			size_t len;
			const char *t = fin_bytes(&in, 255, &len);
			world_line(t, len);
			break;
		}
		case 5: { /* time passes, the session is pumped */
			unsigned dt = fin_u8(&in);
			now += dt == 255 ? 61.0 : dt == 254 ? 3700.0 : dt * 0.005;
			if (!ss->s)
				break;
			current = k;
			oyk_agent_pump(ss->s, now);
			current = -1;
			FUZZ_CHECK(!isnan(oyk_agent_deadline(ss->s)), "deadline NaN");
			break;
		}
		case 6:
			take_all(k);
			break;
		case 7: /* the socket goes */
			if (!ss->s)
				break;
			current = k;
			oyk_agent_close(ss->s, fin_u8(&in) & 1);
			current = -1;
			ss->s = NULL;
			break;
		case 8: /* the World ends, or starts again */
			if ((world_off = !world_off)) {
				oyk_agents_world_gone(A);
				for (int i = 0; i < SLOTS; i++)
					W[i].held = 0;
			}
			break;
		case 9:
			if (fin_u8(&in) == 0x5a && !down) {
				oyk_agents_shutdown(A);
				down = 1;
			} else {
				check_counts();
			}
			break;
		}
	}
	for (int k = 0; k < SESSIONS; k++)
		take_all(k);
	oyk_agents_free(A);
	A = NULL;
	return 0;
}
