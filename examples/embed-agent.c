/* embed-agent — drive a creature of the World from outside, over oyk-serve's
 * embedding API (/embed/v1; examples/embed-protocol.md is the contract).
 *
 * It connects with the two subprotocols the protocol asks for, asks for a
 * body, answers every observation with a policy's torques, releases the
 * body after --steps observations, and prints a one-line JSON summary on
 * stdout. Diagnostics go to stderr as "embed-agent: ...".
 *
 * One libwebsockets service thread does everything. The World does not
 * wait for us (an action later than the latency budget is replaced by zero
 * torque, and three late in a row end the session with close code 4029),
 * so the policy runs right in the receive callback, and its action waits
 * only for the next writeable callback (lws writes from there alone).
 *
 * Build (Debian 12: libwebsockets 4.1, Jansson 2.14):
 *   cc -std=c11 -D_GNU_SOURCE -Wall -Wextra -Werror -O2 -o embed-agent \
 *      examples/embed-agent.c $(pkg-config --cflags --libs libwebsockets jansson)
 *
 * Exit: 0 the run ended (the summary says how), 1 failure (cannot connect,
 * key refused, body refused, session closed, 4029), 2 usage. */
#include <errno.h>
#include <getopt.h>
#include <math.h>   /* M_PI only: no libm */
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <jansson.h>
#include <libwebsockets.h>

#ifndef OYK_VERSION
#define OYK_VERSION "0.2"
#endif

#define PROTOCOL "oykos.embed.v1"
#define JOINTS_MAX 16     /* a body has 2 to 5 hinges; room to spare */
#define OUTQ 16           /* messages waiting for a writeable callback */
#define SILENCE_S 15      /* no word from the server this long: give up */

static const char synopsis[] =
	"usage: embed-agent [--url URL] [--key KEY] [--body SOURCE]\n"
	"                   [--surface biosphere|sandbox] [--name NAME]\n"
	"                   [--steps N] [--latency-budget MS]\n"
	"                   [--policy zero|sine] [-v]\n";
static const char options_text[] =
	"  --url URL       default: $OYKOS_URL, else\n"
	"                  ws://127.0.0.1:8765/embed/v1\n"
	"  --key KEY       the workspace's API key (default: $OYKOS_KEY; the\n"
	"                  environment keeps it out of ps)\n"
	"  --body SOURCE   top (default), random, genome:ID or lineage:LABEL\n"
	"  --surface S     biosphere (default) or sandbox (paid tier)\n"
	"  --name NAME     shown over the creature in /world\n"
	"  --steps N       observations to answer before the release (600)\n"
	"  --latency-budget MS  the budget asked for, 1 to 100 (default:\n"
	"                  $OYKOS_LATENCY_MS, else 30)\n"
	"  --policy P      zero torque, or a sine wave along the body (sine)\n"
	"  -v              libwebsockets' own warnings too\n"
	"Prints one JSON line: steps, skipped, terminated, lifespan_s,\n"
	"distance_traveled, respawns, creature_id.\n";

enum policy { POLICY_ZERO, POLICY_SINE };

/* One outgoing message, with the LWS_PRE bytes lws_write() wants before
 * it. */
struct msg {
	unsigned char *buf;
	size_t len;
};

static struct agent {
	/* what was asked */
	const char *url;
	long max_steps;
	long latency_ms;     /* the latency budget asked for */
	enum policy policy;
	char *embody_json;   /* the embody_request, built once */

	/* the connection */
	struct lws_context *ctx;
	struct lws *wsi;
	lws_sorted_usec_list_t watchdog;
	time_t last_heard;
	struct msg outq[OUTQ];
	int out_head, out_n;
	char *rx;            /* a message arriving in fragments */
	size_t rx_len, rx_cap;

	/* the session */
	int granted, release_sent, closing, done;
	int n_joints;
	char creature_id[64];
	long steps, skipped, respawns;
	json_t *terminated;  /* the last terminated message */
	char last_error[32];
	int close_code;
	char close_reason[124];
	int status;          /* the exit status, once something decided it */
} A = { .status = -1 };

static volatile sig_atomic_t interrupted;

/* A string member of m, or dflt when it is missing or not a string. */
static const char *member(const json_t *m, const char *key, const char *dflt)
{
	const char *s = json_string_value(json_object_get(m, key));
	return s ? s : dflt;
}

static void say(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void say(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	fputs("embed-agent: ", stderr);
	vfprintf(stderr, fmt, ap);
	fputc('\n', stderr);
	va_end(ap);
}

/* The first failure decides the exit status and ends the session; later
 * ones (the close that follows an error, say) only add to the story. */
static void fail(void)
{
	if (A.status < 0)
		A.status = 1;
	A.closing = 1;
}

/* ---- sending ---- */

static void send_text(const char *text)
{
	size_t n = strlen(text);
	if (A.out_n == OUTQ) {
		/* the oldest is an action long past its budget by now */
		free(A.outq[A.out_head].buf);
		A.out_head = (A.out_head + 1) % OUTQ;
		A.out_n--;
	}
	struct msg *m = &A.outq[(A.out_head + A.out_n) % OUTQ];
	m->buf = malloc(LWS_PRE + n);
	if (!m->buf) {
		say("out of memory");
		fail();
		return;
	}
	memcpy(m->buf + LWS_PRE, text, n);
	m->len = n;
	A.out_n++;
	if (A.wsi)
		lws_callback_on_writable(A.wsi);
}

static void send_release(void)
{
	if (A.release_sent)
		return;
	A.release_sent = 1;
	send_text("{\"type\":\"release\"}");
}

/* ---- the policy ---- */

/* sin(x) without libm, so that the agent builds with pkg-config's flags
 * alone: x brought into [-pi/2, pi/2], then Taylor to x^9 (error < 4e-6,
 * plenty for a torque). */
static double sine(double x)
{
	x -= 2 * M_PI * (double)(long)(x / (2 * M_PI));   /* (-2pi, 2pi) */
	if (x > M_PI)
		x -= 2 * M_PI;
	else if (x < -M_PI)
		x += 2 * M_PI;
	if (x > M_PI / 2)
		x = M_PI - x;
	else if (x < -M_PI / 2)
		x = -M_PI - x;
	double x2 = x * x;
	return x * (1 - x2 / 6 * (1 - x2 / 20 * (1 - x2 / 42 * (1 - x2 / 72))));
}

/* A travelling wave: each joint a quarter period behind the one before,
 * 1 Hz of sim time, 0.8 of the torque range. Open loop, so it is the same
 * for every body; a real controller would read the angles too. */
static void policy_act(const json_t *obs, double *action, int n)
{
	double t = json_number_value(json_object_get(obs, "t"));
	for (int j = 0; j < n; j++)
		action[j] = A.policy == POLICY_SINE
			? 0.8 * sine(2 * M_PI * t - j * M_PI / 2) : 0.0;
}

/* ---- what the server says ---- */

static void on_session_open(json_t *m)
{
	say("session %lld: workspace %s, tier %s",
	    (long long)json_integer_value(json_object_get(m, "session")),
	    member(m, "workspace", "?"),
	    member(m, "tier", "?"));
	send_text(A.embody_json);
}

static void on_grant(json_t *m)
{
	int n = (int)json_integer_value(json_object_get(m, "n_joints"));
	if (n < 1 || n > JOINTS_MAX) {
		say("the grant says %d joints: not a body this agent can drive", n);
		fail();
		return;
	}
	if (A.granted)
		A.respawns++;
	A.granted = 1;
	A.n_joints = n;
	snprintf(A.creature_id, sizeof A.creature_id, "%s",
		 member(m, "creature_id", ""));
	say("%s %s: creature %s, genome %s, lineage %s, %d joints, %s",
	    A.respawns ? "respawned as" : "embodied as",
	    member(m, "name", "?"), A.creature_id,
	    member(m, "genome_id", "?"),
	    member(m, "lineage", "?"), n,
	    member(m, "surface", "?"));
}

static void on_observation(json_t *m)
{
	/* after the release (or before a grant) there is nothing to drive */
	if (!A.granted || A.release_sent || A.closing)
		return;
	json_t *step = json_object_get(m, "step");
	if (!json_is_integer(step))
		return;
	double action[JOINTS_MAX];
	policy_act(m, action, A.n_joints);
	char text[64 + JOINTS_MAX * 24];
	int k = snprintf(text, sizeof text,
			 "{\"type\":\"step_action\",\"step\":%lld,\"action\":[",
			 (long long)json_integer_value(step));
	for (int j = 0; j < A.n_joints; j++)
		k += snprintf(text + k, sizeof text - (size_t)k, "%s%.6f",
			      j ? "," : "", action[j]);
	snprintf(text + k, sizeof text - (size_t)k, "]}");
	send_text(text);
	if (++A.steps >= A.max_steps)
		send_release();
}

static void on_terminated(json_t *m)
{
	json_decref(A.terminated);
	A.terminated = json_incref(m);
	const char *reason = json_string_value(json_object_get(m, "reason"));
	int respawn = json_is_true(json_object_get(m, "respawn"));
	/* the session is ending for latency: the close (4029) says so */
	if (!strcmp(A.last_error, "latency-budget-exceeded") ||
	    (reason && !strcmp(reason, "latency")))
		return;
	say("terminated: %s after %.1f s%s", reason ? reason : "?",
	    json_number_value(json_object_get(m, "lifespan_s")),
	    respawn ? " (a new body follows)" : "");
	if (respawn && !A.release_sent)
		return;
	if (A.status < 0)
		A.status = 0;
	A.closing = 1;
}

static void on_error(json_t *m)
{
	const char *code = member(m, "code", "?");
	const char *text = member(m, "message", "");
	snprintf(A.last_error, sizeof A.last_error, "%s", code);
	if (!strcmp(code, "latency-budget-exceeded"))
		return; /* the close (4029) follows and says it */
	if (!A.granted) {
		say("the body was refused: %s: %s", code, text);
		fail();
		return;
	}
	/* bad-action, or an action that crossed the end: the session goes on */
	say("server: %s: %s", code, text);
}

static void on_message(const char *text, size_t len)
{
	json_error_t je;
	json_t *m = json_loadb(text, len, 0, &je);
	const char *type = json_string_value(json_object_get(m, "type"));
	if (!m || !type) {
		say("the server sent something that is not a message: %.60s",
		    m ? "(no type)" : je.text);
		json_decref(m);
		fail();
		return;
	}
	if (!strcmp(type, "session_open"))
		on_session_open(m);
	else if (!strcmp(type, "embody_grant"))
		on_grant(m);
	else if (!strcmp(type, "step_observation"))
		on_observation(m);
	else if (!strcmp(type, "step_skipped"))
		A.skipped++;
	else if (!strcmp(type, "terminated"))
		on_terminated(m);
	else if (!strcmp(type, "error"))
		on_error(m);
	/* other types: a later version's, not ours to act on */
	json_decref(m);
}

/* ---- libwebsockets ---- */

static int rx_append(const void *in, size_t len)
{
	if (A.rx_len + len + 1 > A.rx_cap) {
		size_t cap = (A.rx_len + len + 1) * 2;
		char *p = realloc(A.rx, cap);
		if (!p)
			return -1;
		A.rx = p;
		A.rx_cap = cap;
	}
	memcpy(A.rx + A.rx_len, in, len);
	A.rx_len += len;
	A.rx[A.rx_len] = '\0';
	return 0;
}

static int callback(struct lws *wsi, enum lws_callback_reasons reason,
		    void *user, void *in, size_t len)
{
	switch (reason) {
	case LWS_CALLBACK_CLIENT_CONNECTION_ERROR: {
		/* lws keeps the refusal's body to itself: the status and its
		 * own words are what there is */
		const char *why = in ? (const char *)in : "no reason given";
		unsigned int status = wsi ? lws_http_client_http_response(wsi) : 0;
		if (status == 401 || strstr(why, "unauthorized"))
			say("%s: the key was refused (HTTP 401)", A.url);
		else if (status)
			say("%s: cannot connect: the server answered HTTP %u",
			    A.url, status);
		else
			say("%s: cannot connect: %s", A.url, why);
		A.wsi = NULL;
		A.done = 1;
		fail();
		return 0;
	}
	case LWS_CALLBACK_CLIENT_ESTABLISHED:
		A.last_heard = time(NULL);
		return 0;

	case LWS_CALLBACK_CLIENT_RECEIVE:
		A.last_heard = time(NULL);
		if (lws_frame_is_binary(wsi)) {
			say("the server sent a binary message");
			fail();
			lws_callback_on_writable(wsi);
			return 0;
		}
		/* a grant (a whole genome) is larger than one rx buffer */
		if (rx_append(in, len)) {
			say("out of memory");
			fail();
			return -1;
		}
		if (lws_is_final_fragment(wsi) && !lws_remaining_packet_payload(wsi)) {
			on_message(A.rx, A.rx_len);
			A.rx_len = 0;
		}
		if (A.closing)
			lws_callback_on_writable(wsi);
		return 0;

	case LWS_CALLBACK_CLIENT_WRITEABLE:
		if (A.out_n) {
			struct msg *m = &A.outq[A.out_head];
			int n = lws_write(wsi, m->buf + LWS_PRE, m->len, LWS_WRITE_TEXT);
			free(m->buf);
			A.out_head = (A.out_head + 1) % OUTQ;
			A.out_n--;
			if (n < (int)m->len) {
				say("cannot write to the server");
				fail();
				return -1;
			}
			if (A.out_n || A.closing)
				lws_callback_on_writable(wsi);
			return 0;
		}
		if (A.closing) {
			lws_close_reason(wsi, LWS_CLOSE_STATUS_NORMAL,
					 (unsigned char *)"done", 4);
			return -1;
		}
		return 0;

	case LWS_CALLBACK_WS_PEER_INITIATED_CLOSE: {
		const unsigned char *p = in;
		if (len >= 2) {
			A.close_code = p[0] << 8 | p[1];
			snprintf(A.close_reason, sizeof A.close_reason, "%.*s",
				 (int)(len - 2), (const char *)p + 2);
		}
		return 0;
	}
	case LWS_CALLBACK_CLIENT_CLOSED:
		A.wsi = NULL;
		A.done = 1;
		if (A.close_code == 4029 ||
		    !strcmp(A.last_error, "latency-budget-exceeded")) {
			say("closed by the server: latency budget exceeded (4029): "
			    "three steps in a row went unanswered in time");
			fail();
		} else if (A.status < 0 && !A.close_code) {
			say("the connection to the server was lost");
			fail();
		} else if (A.status < 0) {
			say("the server closed the session (code %d%s%s)",
			    A.close_code, *A.close_reason ? ": " : "",
			    A.close_reason);
			fail();
		}
		return 0;

	default:
		break;
	}
	return lws_callback_http_dummy(wsi, reason, user, in, len);
}

static const struct lws_protocols protocols[] = {
	{ PROTOCOL, callback, 0, 0, 0, NULL, 0 },
	{ NULL, NULL, 0, 0, 0, NULL, 0 }
};

/* Once a second: a server that stopped talking ends the run (a silent
 * socket would otherwise keep lws_service() waiting for ever), and the
 * main loop gets a turn to notice a signal. */
static void tick(lws_sorted_usec_list_t *sul)
{
	(void)sul;
	if (A.wsi && time(NULL) - A.last_heard > SILENCE_S) {
		say("no word from the server in %d s", SILENCE_S);
		fail();
		lws_callback_on_writable(A.wsi);
	}
	lws_sul_schedule(A.ctx, 0, &A.watchdog, tick, LWS_US_PER_SEC);
}

static void on_signal(int sig)
{
	(void)sig;
	interrupted++;
}

/* ---- the command line ---- */

static int usage_error(const char *fmt, const char *arg)
{
	fputs("embed-agent: ", stderr);
	fprintf(stderr, fmt, arg);
	fputs("\n", stderr);
	fputs(synopsis, stderr);
	return 2;
}

/* As the server counts them: UTF-8 characters, no control characters. */
static int name_ok(const char *s)
{
	size_t chars = 0;
	for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
		if (*p < 0x20 || *p == 0x7f)
			return 0;
		if ((*p & 0xc0) != 0x80)
			chars++;
	}
	return chars >= 1 && chars <= 32;
}

/* The embody_request for --body, --surface and --name; NULL (and a
 * message) when one of them cannot be one. */
static char *embody_request(const char *body, const char *surface,
			    const char *name)
{
	json_t *b;
	if (!strcmp(body, "top") || !strcmp(body, "random"))
		b = json_pack("{ss}", "source", body);
	else if (!strncmp(body, "genome:", 7) && body[7])
		b = json_pack("{ssss}", "source", "genome", "id", body + 7);
	else if (!strncmp(body, "lineage:", 8) && body[8])
		b = json_pack("{ssss}", "source", "lineage", "founder", body + 8);
	else {
		usage_error("--body %s: top, random, genome:ID or lineage:LABEL",
			    body);
		return NULL;
	}
	json_t *req = json_pack("{sssosssisisbsb}", "type", "embody_request",
				"body", b, "surface", surface, "step_hz", 60,
				"latency_budget_ms", (int)A.latency_ms, "auto_respawn", 0,
				"lock_body", 0);
	if (req && name && json_object_set_new(req, "name", json_string(name))) {
		usage_error("--name %s: not UTF-8", name);
		json_decref(req);
		return NULL;
	}
	char *s = req ? json_dumps(req, JSON_COMPACT) : NULL;
	json_decref(req);
	return s;
}

/* The run in one line: the agent's counts, and the server's word on how
 * the body ended (null members when it never said). */
static void print_summary(void)
{
	const json_t *t = A.terminated;
	json_t *s = json_pack("{sIsIsO?sO?sO?sIss}", "steps", (json_int_t)A.steps,
			      "skipped", (json_int_t)A.skipped,
			      "terminated", json_object_get(t, "reason"),
			      "lifespan_s", json_object_get(t, "lifespan_s"),
			      "distance_traveled", json_object_get(t, "distance_traveled"),
			      "respawns", (json_int_t)A.respawns,
			      "creature_id", A.creature_id);
	/* 15 digits: the server's figures as it wrote them, not their
	 * binary expansion */
	char *line = s ? json_dumps(s, JSON_COMPACT | JSON_REAL_PRECISION(15)) : NULL;
	if (line)
		printf("%s\n", line);
	free(line);
	json_decref(s);
	fflush(stdout);
}

int main(int argc, char **argv)
{
	const char *url = getenv("OYKOS_URL"), *key = getenv("OYKOS_KEY");
	if (!url || !*url)
		url = "ws://127.0.0.1:8765/embed/v1";
	const char *body = "top", *surface = "biosphere", *name = NULL;
	int verbose = 0;
	A.max_steps = 600;
	const char *budget = getenv("OYKOS_LATENCY_MS");
	A.policy = POLICY_SINE;

	static const struct option opts[] = {
		{ "url", required_argument, NULL, 'u' },
		{ "key", required_argument, NULL, 'k' },
		{ "body", required_argument, NULL, 'b' },
		{ "surface", required_argument, NULL, 's' },
		{ "name", required_argument, NULL, 'n' },
		{ "steps", required_argument, NULL, 'N' },
		{ "latency-budget", required_argument, NULL, 'L' },
		{ "policy", required_argument, NULL, 'p' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 }
	};
	int c;
	char *end;
	opterr = 0; /* getopt's messages would not start with "embed-agent:" */
	while ((c = getopt_long(argc, argv, "v", opts, NULL)) != -1) {
		switch (c) {
		case 'u': url = optarg; break;
		case 'k': key = optarg; break;
		case 'b': body = optarg; break;
		case 's': surface = optarg; break;
		case 'n': name = optarg; break;
		case 'N':
			errno = 0;
			A.max_steps = strtol(optarg, &end, 10);
			if (errno || *end || end == optarg || A.max_steps < 1)
				return usage_error("--steps %s: a whole number, 1 or more",
						   optarg);
			break;
		case 'L': budget = optarg; break;
		case 'p':
			if (!strcmp(optarg, "zero"))
				A.policy = POLICY_ZERO;
			else if (!strcmp(optarg, "sine"))
				A.policy = POLICY_SINE;
			else
				return usage_error("--policy %s: zero or sine", optarg);
			break;
		case 'v': verbose = 1; break;
		case 'h': fputs(synopsis, stdout); fputs(options_text, stdout); return 0;
		case 'V': printf("embed-agent %s\n", OYK_VERSION); return 0;
		default:
			return usage_error("%s: an unknown option, or one without "
					   "its argument", argv[optind - 1]);
		}
	}
	if (optind < argc)
		return usage_error("%s: no operands are taken", argv[optind]);
	A.latency_ms = 30;
	if (budget && *budget) {
		errno = 0;
		A.latency_ms = strtol(budget, &end, 10);
		if (errno || *end || A.latency_ms < 1 || A.latency_ms > 100)
			return usage_error("latency budget %s: a whole number of "
					   "milliseconds, 1 to 100", budget);
	}
	if (!key || !*key)
		return usage_error("%s", "no key: --key KEY or $OYKOS_KEY");
	/* the key travels inside a header list: a comma or space would split
	 * it, and the server would only say "not an oyk API key" */
	for (const unsigned char *p = (const unsigned char *)key; *p; p++)
		if (*p <= ' ' || *p == ',' || *p == '"' || *p >= 0x7f)
			return usage_error("%s", "the key holds a character a "
					   "subprotocol cannot carry");
	if (strcmp(surface, "biosphere") && strcmp(surface, "sandbox"))
		return usage_error("--surface %s: biosphere or sandbox", surface);
	if (name && !name_ok(name))
		return usage_error("--name %s: 1 to 32 printable characters", name);
	if (!(A.embody_json = embody_request(body, surface, name)))
		return 2;

	/* lws_parse_uri() cuts its argument up in place */
	char urlbuf[512], path[512];
	const char *scheme, *host, *p;
	int port;
	A.url = url;
	snprintf(urlbuf, sizeof urlbuf, "%s", url);
	if (strlen(url) >= sizeof urlbuf ||
	    lws_parse_uri(urlbuf, &scheme, &host, &port, &p) ||
	    (strcmp(scheme, "ws") && strcmp(scheme, "wss")) || !*host)
		return usage_error("--url %s: ws://HOST[:PORT]/PATH or wss://...", url);
	snprintf(path, sizeof path, "/%s", p);

	char subprotocols[600];
	if ((size_t)snprintf(subprotocols, sizeof subprotocols, "%s, %s+key.%s",
			     PROTOCOL, PROTOCOL, key) >= sizeof subprotocols)
		return usage_error("%s", "the key is too long");

	lws_set_log_level(verbose ? LLL_ERR | LLL_WARN : 0, NULL);
	signal(SIGINT, on_signal);
	signal(SIGTERM, on_signal);

	struct lws_context_creation_info info;
	memset(&info, 0, sizeof info);
	info.port = CONTEXT_PORT_NO_LISTEN;
	info.protocols = protocols;
	info.options = LWS_SERVER_OPTION_DO_SSL_GLOBAL_INIT;
	info.fd_limit_per_thread = 1 + 1 + 1;
	if (!(A.ctx = lws_create_context(&info))) {
		say("cannot start libwebsockets");
		return 1;
	}

	struct lws_client_connect_info ci;
	memset(&ci, 0, sizeof ci);
	ci.context = A.ctx;
	ci.address = host;
	ci.port = port;
	ci.path = path;
	ci.host = host;
	ci.origin = host;
	ci.ssl_connection = strcmp(scheme, "wss") ? 0 : LCCSCF_USE_SSL;
	/* both values go out in one Sec-WebSocket-Protocol list; the server
	 * echoes the plain one, which binds us to protocols[0] */
	ci.protocol = subprotocols;
	ci.local_protocol_name = PROTOCOL;
	ci.pwsi = &A.wsi;
	A.last_heard = time(NULL);
	if (!lws_client_connect_via_info(&ci) && !A.done) {
		say("%s: cannot connect", url);
		fail();
		A.done = 1;
	}
	lws_sul_schedule(A.ctx, 0, &A.watchdog, tick, LWS_US_PER_SEC);

	int released_on_signal = 0;
	while (!A.done && lws_service(A.ctx, 0) >= 0) {
		if (!interrupted || !A.wsi)
			continue;
		if (interrupted > 1 || !A.granted) {
			/* a second signal, or nothing to release: go now */
			if (A.status < 0)
				A.status = 1;
			A.closing = 1;
			lws_callback_on_writable(A.wsi);
		} else if (!released_on_signal) {
			/* the terminated message ends the run as usual */
			released_on_signal = 1;
			say("interrupted: releasing the body");
			send_release();
		}
	}
	lws_sul_cancel(&A.watchdog);
	lws_context_destroy(A.ctx);

	if (A.granted)
		print_summary();
	while (A.out_n) {
		free(A.outq[A.out_head].buf);
		A.out_head = (A.out_head + 1) % OUTQ;
		A.out_n--;
	}
	free(A.rx);
	free(A.embody_json);
	json_decref(A.terminated);
	return A.status < 0 ? 1 : A.status;
}
