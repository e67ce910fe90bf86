/* server — the live site on one port, on libwebsockets: REST, the two
 * WebSocket streams, and the static pages. One service thread does all
 * the network work; other threads publish into the hub and wake it.
 *
 * libwebsockets 4.1 binds a WebSocket that offers no subprotocol to the
 * first protocol, so there is one protocol for everything, and streams
 * are told apart by the request's path. The embedding API's clients
 * offer "oykos.embed.v1" (and their key as a second value): a second
 * protocol of that name binds them, with the same callback. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <linux/tcp.h>

#include <libwebsockets.h>

#include "site/siteint.h"

#define BODY_MAX 4096  /* request bodies (pause, resume need none) */
#define WS_RX_MAX 4096 /* messages clients may send (they need send none) */
/* a stream client closed for too large a message is ended this long after
 * its close began, if lws's own wait for the close ack (5 s) has not ended
 * it: while lws inflates a deflated message it can let the close pass */
#define TOO_BIG_KILL_US (6 * LWS_US_PER_SEC)

enum { KIND_HTTP, KIND_WS, KIND_EMBED, KIND_REPLAY };
#define REPLAY_PATH "/replay"

#define EMBED_PATH "/embed/v1"
#define EMBED_PROTOCOL "oykos.embed.v1"
#define EMBED_KEY_PREFIX "oykos.embed.v1+key."

struct pss {
	int kind;
	/* http: the response being written */
	int status;
	struct oyk_buf body;
	size_t sent;
	int head;          /* HEAD: headers only */
	int awaiting_body; /* a POST whose body is still coming */
	size_t body_seen;
	char route[64];    /* the POST route, answered after its body */
	int close_after;   /* closed once answered (a POST of no length) */
	/* http: an export being streamed, read by its producer thread */
	struct oyk_api_export *x; /* until the producer starts */
	struct xjob *job;
	struct oyk_buf xbuf;   /* the file's bytes not yet written ... */
	size_t xoff;           /* ... from here */
	int xdone;             /* the export has given its last bytes */
	lws_usec_t xstarted;   /* when its snapshot began */
	int cut;               /* cut at its max life (counted once) */
	char peer[OYK_PEER_ADDR_MAX]; /* the client (the per-client cap) */
	char etag[24];         /* the answer's ETag (quoted), or "" */
	/* http: a REST answer being made by a reader thread */
	struct oyk_readers_job *read;
	int read_opens;        /* it opens an export (export_opened next) */
	int traj;              /* the export is a trajectory file */
	int read_tagged;       /* it gets an ETag */
	char inm[128];         /* the request's If-None-Match, or "" */
	int chunked;           /* HTTP/1.1: the chunked transfer coding */
	unsigned char *frame;  /* LWS_PRE, a chunk's framing and its bytes */
	/* ws */
	int stream;
	struct oyk_hub_cursor cur;
	size_t rx;
	int too_big;     /* sent a message over WS_RX_MAX: 1 to close, 2 closing */
	lws_usec_t took; /* when it last took messages, or had none due */
	uint64_t dropped; /* cur.dropped already counted */
	uint64_t acked;   /* its socket's bytes acked, already counted */
	/* embed: the agent's session, its message being received, the
	 * message being written (LWS_PRE first) */
	struct oyk_agent *agent;
	struct oyk_buf msg;
	struct oyk_buf out;
	unsigned char *wbuf;
	size_t wcap;
	lws_usec_t closing_since;
	int rx_paused;   /* embed: its share spent, its socket not read */
	/* replay: the genome's stream, or (NULL) the refusal in out */
	struct oyk_replay *replay;
	int close_code;
};

#define STALL_CHECK_US 1000000 /* how often a client is looked at */
#define EXPORT_WRITE 65536     /* an export's bytes per writeable turn */
#define QUERY_MAX 4096         /* a query's fragments (the headers' room) */
#define BODY_SECS 10           /* a POST body's time to arrive whole */
#define GUESSES 5              /* wrong admin tokens from one address ... */
#define GUESS_WINDOW 60.0      /* ... in this many seconds: then 429 */
#define GUESSERS 64            /* addresses remembered */
#define EMBED_WRITE_LINES 32   /* an embed client's messages a turn, */
#define EMBED_WRITE_BYTES 65536 /* and their bytes at most */
#define FD_RESERVE 128         /* descriptors kept for the record, the
				  children and the exports' snapshots */

/* permessage-deflate (RFC 7692), libwebsockets' own, for the clients that
 * ask for it. Settings by measurement on World frames (oyk-serve(1)):
 * level 1 costs a third of level 6 for 2.3 times the bytes; a window of
 * 32 kB (15 bits) holds the previous frames, and with it a World frame
 * of 8.7 kB goes out as 0.8 kB (14 bits: 1.1 kB, 13: 3.5 kB); a memory
 * level of 5 compresses as 8 does, in 144 kB a client instead of 256 kB.
 * The output buffer holds a whole frame, so a frame is one write. */
static const struct lws_extension extensions[] = {
	{ "permessage-deflate", lws_extension_callback_pm_deflate,
	  "permessage-deflate; client_max_window_bits" },
	{ NULL, NULL, NULL }
};
#define DEFLATE_LEVEL "1"
#define DEFLATE_MEM_LEVEL "5"
#define DEFLATE_TX_BUF_POW2 "14"

/* What GET /api/server reports, by stream (the service thread's). */
struct serve_stats {
	int viewers[OYK_STREAMS];
	uint64_t messages[OYK_STREAMS]; /* given to libwebsockets */
	uint64_t payload[OYK_STREAMS];  /* their bytes, before compression */
	uint64_t wire[OYK_STREAMS];     /* bytes on the wire (TCP, acked) */
	uint64_t dropped[OYK_STREAMS];  /* frames skipped for slow clients */
	/* the rate: wire bytes at the start of the current window */
	lws_usec_t since;
	uint64_t wire_then;
	double wire_rate, payload_rate;
	uint64_t payload_then;
	lws_usec_t started;
};

/* An export's producer: a thread of its own reads the record into a
 * bounded buffer (XJOB_HIGH) that the service thread writes from, so that
 * no step of it (one sqlite3_step of a filter matching nothing scans a
 * whole table) runs on the service thread. Freed by whichever of the two
 * lets go last (refs): the service thread never waits for the thread. */
struct xjob {
	pthread_mutex_t mu;
	pthread_cond_t cv;
	struct oyk_api_export *x;
	struct oyk_server *s;
	struct oyk_buf ready; /* made, not yet taken */
	int done;             /* 1 the end is in ready, -1 failed */
	int cancel;
	int starved;          /* the service thread found nothing: wake it */
	int refs;
};
#define XJOB_HIGH (256 * 1024)

struct oyk_server {
	struct oyk_serve_opts o;
	struct serve_stats st;
	/* the exports streaming now (service thread), and refusals */
	/* wrong admin tokens by address (a ring), for the 429 */
	struct guesser {
		char peer[OYK_PEER_ADDR_MAX];
		int wrong;
		double first;
	} guessers[GUESSERS];
	unsigned next_guesser;
	struct pss *exporting[OYK_EXPORTS_MAX_LIMIT];
	int n_exporting;
	int producers;   /* producer threads alive (atomic): the cap counts
			    them too, a cancelled one until it has ended */
	uint64_t exports_refused, exports_expired;
	/* connections by address (the caps), the one accepted whose wsi is
	 * not made yet, and refusals */
	struct oyk_peers *peers;
	int admitted;
	unsigned max_conns, per_address;
	const char *trusted;
	uint64_t conns_refused, conns_refused_address;
	/* REST's fair share per client, and answers not sent again */
	struct oyk_buckets *rest;
	double rest_rate;
	int rest_burst;
	uint64_t not_modified;
	/* the REST answers' threads (NULL: made on the service thread),
	 * and their wake-ups, which stop before the context goes */
	struct oyk_readers *readers;
	pthread_mutex_t wake_mu;
	int dying;
	struct lws_context *ctx;
	struct lws_protocols protocols[3];
	char web[PATH_MAX];
};

/* ---- static files ---- */

static const struct { const char *ext, *mime; } mimes[] = {
	{ ".html", "text/html; charset=utf-8" },
	{ ".js", "text/javascript; charset=utf-8" },
	{ ".mjs", "text/javascript; charset=utf-8" },
	{ ".css", "text/css; charset=utf-8" },
	{ ".json", "application/json" },
	{ ".svg", "image/svg+xml" },
	{ ".png", "image/png" },
	{ ".jpg", "image/jpeg" },
	{ ".ico", "image/x-icon" },
	{ ".woff2", "font/woff2" },
	{ ".woff", "font/woff" },
	{ ".txt", "text/plain; charset=utf-8" },
	{ ".map", "application/json" },
	{ ".wasm", "application/wasm" },
	{ ".parquet", "application/vnd.apache.parquet" },
	{ ".jsonl", "application/jsonl" },
	{ ".csv", "text/csv; charset=utf-8" },
	{ ".mp4", "video/mp4" },
};

const char *oyk_mime_type(const char *path)
{
	const char *dot = strrchr(path, '.');
	if (dot && !strchr(dot, '/'))
		for (size_t i = 0; i < sizeof mimes / sizeof *mimes; i++)
			if (!strcasecmp(dot, mimes[i].ext))
				return mimes[i].mime;
	return "application/octet-stream";
}

/* The pages have names without .html. */
static const struct { const char *uri, *file; } pages[] = {
	{ "/", "index.html" },   { "/lab", "lab.html" },
	{ "/world", "world.html" }, { "/docs", "docs.html" },
	{ "/dataset", "dataset.html" }, { "/tree", "tree.html" },
	{ "/runs", "runs.html" },
};

int oyk_static_resolve(const char *root, const char *uri, char *out,
		       size_t outsz)
{
	const char *rel = NULL;
	for (size_t i = 0; i < sizeof pages / sizeof *pages; i++)
		if (!strcmp(uri, pages[i].uri))
			rel = pages[i].file;
	/* /watch/ID: one page for every genome, a shareable link */
	if (!strncmp(uri, "/watch/", 7) && oyk_id_valid(uri + 7))
		rel = "watch.html";
	if (!rel) {
		if (uri[0] != '/')
			return 400;
		rel = uri + 1;
		/* no way out of the root: no "..", no hidden files, no empty
		 * segments, nothing a decoder might still turn into them */
		if (!*rel || strstr(rel, "..") || strstr(uri, "//") ||
		    strchr(rel, '\\') || strchr(rel, '%') || rel[0] == '.' ||
		    strstr(rel, "/.") || rel[strlen(rel) - 1] == '/')
			return 404;
		for (const char *p = rel; *p; p++)
			if ((unsigned char)*p < 0x20 || *p == 0x7f)
				return 404;
	}
	char joined[PATH_MAX];
	if ((size_t)snprintf(joined, sizeof joined, "%s/%s", root, rel) >=
	    sizeof joined)
		return 404;
	char real[PATH_MAX];
	if (!realpath(joined, real))
		return 404;
	/* a link may not lead out of the root either */
	size_t n = strlen(root);
	if (strncmp(real, root, n) || real[n] != '/')
		return 404;
	struct stat st;
	if (stat(real, &st) || !S_ISREG(st.st_mode))
		return 404; /* directories are not listed */
	if ((size_t)snprintf(out, outsz, "%s", real) >= outsz)
		return 404;
	return 200;
}

/* ---- http ---- */

/* Let go of what an http response holds (an export included: a client
 * gone mid-way frees it here). Safe to call twice. */
static void xjob_release(struct xjob *j);

static void http_release(struct pss *pss)
{
	oyk_buf_free(&pss->body);
	oyk_api_export_free(pss->x);
	pss->x = NULL;
	if (pss->job) {
		xjob_release(pss->job);
		pss->job = NULL;
	}
	oyk_buf_free(&pss->xbuf);
	free(pss->frame);
	pss->frame = NULL;
}

static int idle_secs(const struct oyk_server *s)
{
	return s->o.idle_timeout > 0 ? s->o.idle_timeout : 30;
}

/* The query string for the api, which decodes it itself: libwebsockets
 * hands over its name=value fragments already %-decoded ('+' made a
 * space), so they are escaped again, and a value holding '&', '=', '+'
 * or '%' arrives as it was meant. -1 when it is too long. */
static int query_of(struct lws *wsi, struct oyk_buf *q)
{
	static const char hex[] = "0123456789ABCDEF";
	char frag[QUERY_MAX];
	oyk_buf_reset(q);
	oyk_buf_puts(q, "");
	for (int i = 0;; i++) {
		int n = lws_hdr_copy_fragment(wsi, frag, sizeof frag,
					      WSI_TOKEN_HTTP_URI_ARGS, i);
		if (n < 0)
			return 0; /* no more (none is longer than the headers) */
		/* "?a=1&" ends in an empty fragment, which libwebsockets
		 * makes "/" as it does an empty path */
		if (!strcmp(frag, "/") && lws_hdr_copy_fragment(wsi, frag,
				sizeof frag, WSI_TOKEN_HTTP_URI_ARGS, i + 1) < 0)
			return 0;
		if (i)
			oyk_buf_puts(q, "&");
		int eq = 0;
		for (int k = 0; k < n; k++) {
			unsigned char c = (unsigned char)frag[k];
			if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
			    (c >= '0' && c <= '9') || strchr("-._~:,/", c) ||
			    (c == '=' && !eq++)) {
				oyk_buf_append(q, (const char *)&c, 1);
			} else {
				char e[3] = { '%', hex[c >> 4], hex[c & 15] };
				oyk_buf_append(q, e, 3);
			}
		}
		if (q->len > 4 * QUERY_MAX)
			return -1;
	}
}

static int add(struct lws *wsi, const char *name, const char *value,
	       unsigned char **p, unsigned char *end)
{
	return lws_add_http_header_by_name(wsi, (const unsigned char *)name,
					   (const unsigned char *)value,
					   (int)strlen(value), p, end);
}

/* Headers for a JSON answer already in pss->body; the body follows on
 * HTTP_WRITEABLE. */
static int respond(struct lws *wsi, struct pss *pss, int status,
		   const char *extra_name, const char *extra_value)
{
	unsigned char buf[LWS_PRE + 1024], *start = buf + LWS_PRE, *p = start,
		      *end = buf + sizeof buf - 1;
	pss->status = status;
	pss->sent = 0;
	/* (an answer with an ETag may be asked again with it; browsers
	 * are still told not to store any) */
	if (lws_add_http_common_headers(wsi, (unsigned)status,
					"application/json", pss->body.len, &p,
					end) ||
	    add(wsi, "cache-control:", "no-store", &p, end) ||
	    (pss->etag[0] && add(wsi, "etag:", pss->etag, &p, end)) ||
	    add(wsi, "access-control-allow-origin:", "*", &p, end) ||
	    (extra_name && add(wsi, extra_name, extra_value, &p, end)) ||
	    (pss->close_after && add(wsi, "connection:", "close", &p, end)) ||
	    lws_finalize_write_http_header(wsi, start, &p, end))
		return -1;
	lws_callback_on_writable(wsi);
	return 0;
}

static int respond_error(struct lws *wsi, struct pss *pss, int status,
			 const char *msg, const char *extra_name,
			 const char *extra_value)
{
	oyk_json_error(&pss->body, status, msg);
	return respond(wsi, pss, status, extra_name, extra_value);
}

/* The CORS preflight a page on another origin sends before a POST with
 * an Authorization header. */
static int preflight(struct lws *wsi, struct pss *pss, const char *methods)
{
	unsigned char buf[LWS_PRE + 1024], *start = buf + LWS_PRE, *p = start,
		      *end = buf + sizeof buf - 1;
	oyk_buf_reset(&pss->body);
	/* headers only, the transaction completed here: nothing is left for
	 * HTTP_WRITEABLE (a status kept would have it write an empty final
	 * on the next wake of this keep-alive connection) */
	pss->status = 0;
	if (lws_add_http_common_headers(wsi, 204, "application/json", 0, &p,
					end) ||
	    add(wsi, "access-control-allow-origin:", "*", &p, end) ||
	    add(wsi, "access-control-allow-methods:", methods, &p, end) ||
	    add(wsi, "access-control-allow-headers:",
		"Authorization, Content-Type", &p, end) ||
	    add(wsi, "access-control-max-age:", "600", &p, end) ||
	    lws_finalize_write_http_header(wsi, start, &p, end))
		return -1;
	return lws_http_transaction_completed(wsi) ? -1 : 0;
}

enum method { M_GET, M_HEAD, M_POST, M_OPTIONS, M_OTHER };

static enum method method_of(struct lws *wsi)
{
	if (lws_hdr_total_length(wsi, WSI_TOKEN_GET_URI))
		return M_GET;
	if (lws_hdr_total_length(wsi, WSI_TOKEN_HEAD_URI))
		return M_HEAD;
	if (lws_hdr_total_length(wsi, WSI_TOKEN_POST_URI))
		return M_POST;
	if (lws_hdr_total_length(wsi, WSI_TOKEN_OPTIONS_URI))
		return M_OPTIONS;
	return M_OTHER;
}

/* Constant time in the length of the expected token. */
static int token_equal(const char *given, const char *want)
{
	size_t n = strlen(want), g = strlen(given);
	unsigned diff = (unsigned)(g ^ n);
	for (size_t i = 0; i < n; i++)
		diff |= (unsigned char)want[i] ^
			(unsigned char)(i < g ? given[i] : 0);
	return diff == 0;
}

/* ---- who a client is, and how many connections it holds ---- */

/* The client's address for the per-client limits: the TCP peer's, or,
 * when the peer is a trusted proxy, the one its X-Forwarded-For ends
 * with (a proxy that sends none, or garbage, is its own client). */
static void client_of(struct oyk_server *s, struct lws *wsi, char *out,
		      size_t outsz)
{
	char peer[OYK_PEER_ADDR_MAX] = "?", xff[QUERY_MAX];
	lws_get_peer_simple(wsi, peer, sizeof peer);
	if (oyk_peer_forwarded(peer, out, outsz)) /* canonical: no ::ffff: */
		snprintf(out, outsz, "%s", peer);
	if (oyk_peer_trusted(s->trusted, out) &&
	    lws_hdr_copy(wsi, xff, sizeof xff, WSI_TOKEN_X_FORWARDED_FOR) > 0)
		oyk_peer_forwarded(xff, out, outsz); /* out unchanged on -1 */
}

/* A connection refused at accept, told why when the port is plain HTTP
 * (a TLS client could not read it): the request that may already be
 * there is read first, so that the close is a FIN, not a reset that
 * would discard the answer. */
static void refuse_connection(struct oyk_server *s, int fd, int status,
			      const char *why)
{
	if (s->o.tls_cert)
		return;
	char buf[512];
	for (int i = 0; i < 4 && recv(fd, buf, sizeof buf, MSG_DONTWAIT) > 0;
	     i++)
		;
	int n = snprintf(buf, sizeof buf, "HTTP/1.1 %d %s\r\n"
			 "Content-Type: text/plain; charset=utf-8\r\n"
			 "Retry-After: 10\r\nConnection: close\r\n"
			 "Content-Length: %zu\r\n\r\n%s\n", status,
			 status == 429 ? "Too Many Requests"
				       : "Service Unavailable",
			 strlen(why) + 1, why);
	if (n > 0 && (size_t)n < sizeof buf &&
	    send(fd, buf, (size_t)n, MSG_DONTWAIT | MSG_NOSIGNAL) == n)
		shutdown(fd, SHUT_WR);
}

/* LWS_CALLBACK_FILTER_NETWORK_CONNECTION: a new TCP connection, its wsi
 * not made yet. The global cap counts everyone; the per-address cap
 * spares trusted proxies (their clients are told apart by the header,
 * and the proxy limits them itself). The slot goes to the next wsi made
 * (LWS_CALLBACK_WSI_CREATE follows in the same accept). */
static int admit(struct oyk_server *s, const struct lws_filter_network_conn_args *a)
{
	char addr[OYK_PEER_ADDR_MAX] = "?", why[160];
	if (s->admitted >= 0) { /* accepted, but its wsi was never made */
		oyk_peers_give(s->peers, s->admitted);
		s->admitted = -1;
	}
	oyk_peer_address((const struct sockaddr *)&a->cli_addr, a->clilen, addr,
			 sizeof addr);
	if (oyk_peers_held(s->peers, NULL) >= s->max_conns) {
		s->conns_refused++;
		snprintf(why, sizeof why, "the server holds its %u connections "
			 "at most (--max-connections): retry later", s->max_conns);
		refuse_connection(s, a->accept_fd, 503, why);
		return 1;
	}
	int slot = oyk_peers_take(s->peers, addr,
				  oyk_peer_trusted(s->trusted, addr)
				  ? 0 : s->per_address);
	if (slot < 0) {
		s->conns_refused_address++;
		snprintf(why, sizeof why, "%s holds %u connections, the most "
			 "one address may (--max-connections-per-address): "
			 "close one and retry", addr, s->per_address);
		refuse_connection(s, a->accept_fd, 429, why);
		return 1;
	}
	s->admitted = slot;
	return 0;
}

static struct guesser *guesser(struct oyk_server *s, const char *peer, int add,
			       double now)
{
	for (int i = 0; i < GUESSERS; i++)
		if (s->guessers[i].peer[0] && !strcmp(s->guessers[i].peer, peer))
			return &s->guessers[i];
	if (!add)
		return NULL;
	for (int k = 0; k < GUESSERS; k++) {
		struct guesser *g = &s->guessers[s->next_guesser++ % GUESSERS];
		if (g->peer[0] && g->wrong >= GUESSES &&
		    now - g->first <= GUESS_WINDOW)
			continue; /* locked out: kept */
		snprintf(g->peer, sizeof g->peer, "%s", peer);
		g->wrong = 0;
		return g;
	}
	return NULL;
}

static int control(struct oyk_server *s, struct lws *wsi, struct pss *pss)
{
	int pause = !strcmp(pss->route, "/api/run/pause");
	if (!s->o.admin_token)
		return respond_error(wsi, pss, 403, "no admin token is "
				     "configured on this server (oyk-serve "
				     "--admin-token-file)", NULL, NULL);
	/* guesses are limited: GUESSES wrong tokens from an address in
	 * GUESS_WINDOW seconds, and it is refused until the window ends */
	char peer[OYK_PEER_ADDR_MAX];
	client_of(s, wsi, peer, sizeof peer);
	double now = oyk_clock_mono();
	struct guesser *g = guesser(s, peer, 0, now);
	if (g && now - g->first > GUESS_WINDOW)
		g->wrong = 0;
	if (g && g->wrong >= GUESSES) {
		char after[16];
		snprintf(after, sizeof after, "%.0f",
			 ceil(GUESS_WINDOW - (now - g->first)));
		return respond_error(wsi, pss, 429, "too many wrong admin "
				     "tokens from this address: try again "
				     "later", "retry-after:", after);
	}
	char auth[512] = "";
	if (lws_hdr_total_length(wsi, WSI_TOKEN_HTTP_AUTHORIZATION) >=
	    (int)sizeof auth ||
	    lws_hdr_copy(wsi, auth, sizeof auth, WSI_TOKEN_HTTP_AUTHORIZATION) < 0)
		auth[0] = '\0';
	if (strncmp(auth, "Bearer ", 7) || !token_equal(auth + 7, s->o.admin_token)) {
		if (auth[0] && !(g = guesser(s, peer, 1, now)))
			return respond_error(wsi, pss, 429, "too many wrong admin "
					     "tokens: try again later",
					     "retry-after:", "60");
		if (auth[0] && g->wrong++ == 0)
			g->first = now;
		return respond_error(wsi, pss, 401, auth[0]
				     ? "wrong admin token"
				     : "an admin token is needed: "
				       "Authorization: Bearer <token>",
				     "www-authenticate:", "Bearer");
	}
	if ((g = guesser(s, peer, 0, now)))
		g->wrong = 0;
	oyk_buf_reset(&pss->body);
	if (s->o.pause(s->o.ctx, pause)) {
		return respond_error(wsi, pss, 500, "cannot record the paused "
				     "state", NULL, NULL);
	}
	oyk_buf_printf(&pss->body, "{\"paused\":%s}", pause ? "true" : "false");
	return respond(wsi, pss, 200, NULL, NULL);
}

static void xjob_free(struct xjob *j)
{
	oyk_api_export_free(j->x);
	oyk_buf_free(&j->ready);
	pthread_cond_destroy(&j->cv);
	pthread_mutex_destroy(&j->mu);
	free(j);
}

/* One reference let go; the last frees. */
static void xjob_unref(struct xjob *j)
{
	pthread_mutex_lock(&j->mu);
	int last = --j->refs == 0;
	pthread_mutex_unlock(&j->mu);
	if (last)
		xjob_free(j);
}

static void *xjob_run(void *arg)
{
	struct xjob *j = arg;
	struct oyk_buf piece = OYK_BUF_INIT;
	char err[400];
	oyk_readers_background();
	for (;;) {
		pthread_mutex_lock(&j->mu);
		while (!j->cancel && j->ready.len >= XJOB_HIGH)
			pthread_cond_wait(&j->cv, &j->mu);
		int cancel = j->cancel;
		pthread_mutex_unlock(&j->mu);
		if (cancel)
			break;
		oyk_buf_reset(&piece);
		int r = oyk_api_export_next(j->x, &piece, err, sizeof err);
		pthread_mutex_lock(&j->mu);
		oyk_buf_append(&j->ready, piece.data, piece.len);
		if (r <= 0)
			j->done = r == 0 ? 1 : -1;
		/* the service thread is woken only when it waits for this
		 * (a wake looks at every client), and never once it has let
		 * go: the server may be gone then */
		if (!j->cancel && (j->starved || r <= 0)) {
			j->starved = 0;
			oyk_server_wake(j->s);
		}
		pthread_mutex_unlock(&j->mu);
		if (r <= 0)
			break;
	}
	oyk_buf_free(&piece);
	/* the snapshot ends here, not when the socket goes */
	pthread_mutex_lock(&j->mu);
	struct oyk_api_export *x = j->x;
	j->x = NULL;
	pthread_mutex_unlock(&j->mu);
	oyk_api_export_free(x);
	struct oyk_server *s = j->s;
	xjob_unref(j);
	__atomic_sub_fetch(&s->producers, 1, __ATOMIC_RELEASE);
	return NULL;
}

/* A producer for x (taken); NULL when no thread could be made. */
static struct xjob *xjob_start(struct oyk_server *s, struct oyk_api_export *x)
{
	struct xjob *j = calloc(1, sizeof *j);
	if (!j) {
		oyk_api_export_free(x);
		return NULL;
	}
	pthread_mutex_init(&j->mu, NULL);
	pthread_cond_init(&j->cv, NULL);
	j->x = x;
	j->s = s;
	j->refs = 2;
	__atomic_add_fetch(&s->producers, 1, __ATOMIC_ACQ_REL);
	pthread_attr_t at;
	pthread_attr_init(&at);
	pthread_attr_setdetachstate(&at, PTHREAD_CREATE_DETACHED);
	pthread_t t;
	int bad = pthread_create(&t, &at, xjob_run, j);
	pthread_attr_destroy(&at);
	if (bad) {
		__atomic_sub_fetch(&s->producers, 1, __ATOMIC_RELEASE);
		xjob_free(j);
		return NULL;
	}
	return j;
}

/* The service thread lets go (the client went, or was cut off): the
 * producer stops at its next step and frees what is left. */
static void xjob_release(struct xjob *j)
{
	pthread_mutex_lock(&j->mu);
	j->cancel = 1;
	/* a step in progress (one sqlite3_step may scan a whole table)
	 * stops now, not when it is done */
	oyk_api_export_interrupt(j->x);
	pthread_cond_signal(&j->cv);
	pthread_mutex_unlock(&j->mu);
	xjob_unref(j);
}

/* What the producer made since (appended to out): 1 more to come, 0 the
 * end is in, -1 it failed. */
static int xjob_take(struct xjob *j, struct oyk_buf *out)
{
	pthread_mutex_lock(&j->mu);
	if (!out->len) { /* (always: what it took last is written) */
		struct oyk_buf t = *out;
		*out = j->ready;
		j->ready = t;
	} else {
		oyk_buf_append(out, j->ready.data, j->ready.len);
	}
	oyk_buf_reset(&j->ready);
	j->starved = !out->len && !j->done;
	int done = j->done;
	pthread_cond_signal(&j->cv);
	pthread_mutex_unlock(&j->mu);
	return done > 0 ? 0 : done < 0 ? -1 : 1;
}

static void exporting_add(struct oyk_server *s, struct pss *pss)
{
	for (int i = 0; i < s->n_exporting; i++)
		if (s->exporting[i] == pss)
			return;
	if (s->n_exporting < OYK_EXPORTS_MAX_LIMIT)
		s->exporting[s->n_exporting++] = pss;
}

static void exporting_drop(struct oyk_server *s, struct pss *pss)
{
	for (int i = 0; i < s->n_exporting; i++)
		if (s->exporting[i] == pss) {
			s->exporting[i] = s->exporting[--s->n_exporting];
			return;
		}
}

static lws_usec_t export_life_us(const struct oyk_server *s)
{
	double life = s->o.export_max_life > 0 ? s->o.export_max_life
					       : OYK_EXPORT_MAX_LIFE;
	return (lws_usec_t)(life * 1e6);
}

static int exports_max(const struct oyk_server *s)
{
	int n = s->o.exports_max > 0 ? s->o.exports_max : OYK_EXPORTS_MAX;
	return n < OYK_EXPORTS_MAX_LIMIT ? n : OYK_EXPORTS_MAX_LIMIT;
}

/* 0 when one more export may start for the client at peer; otherwise
 * the refusal is answered (503 the server's cap, 429 the client's, each
 * with Retry-After) and its status returned. */
static int export_refused(struct oyk_server *s, struct lws *wsi,
			  struct pss *pss)
{
	int mine = 0;
	for (int i = 0; i < s->n_exporting; i++)
		mine += !strcmp(s->exporting[i]->peer, pss->peer);
	int per = s->o.exports_per_client > 0 ? s->o.exports_per_client
					      : OYK_EXPORTS_PER_CLIENT;
	char msg[200];
	int live = __atomic_load_n(&s->producers, __ATOMIC_ACQUIRE);
	if (live < s->n_exporting)
		live = s->n_exporting;
	if (live >= exports_max(s)) {
		snprintf(msg, sizeof msg, "%d exports are streaming, the server's "
			 "limit: try again later", live);
		s->exports_refused++;
		return respond_error(wsi, pss, 503, msg, "retry-after:", "10")
			? -1 : 503;
	}
	if (mine >= per) {
		snprintf(msg, sizeof msg, "this address has %d exports streaming, "
			 "the limit per client: finish one first", mine);
		s->exports_refused++;
		return respond_error(wsi, pss, 429, msg, "retry-after:", "10")
			? -1 : 429;
	}
	return 0;
}

/* Answer GET /api/dataset/exports, or /api/dataset/trajectories (a
 * JSON answer, unless it is a Parquet file): a bad request gets its JSON
 * error before any byte of a file; otherwise the file's headers now, and
 * its bytes on HTTP_WRITEABLE, without a length: chunked to an HTTP/1.1
 * client (so that one cut short knows it), up to the close of the
 * connection to an HTTP/1.0 one, as an HTTP/2 stream to that. */
static int export_opened(struct oyk_server *s, struct lws *wsi,
			 struct pss *pss, struct oyk_api_export *x,
			 const char *type, const char *name, int status);

static int export_start(struct oyk_server *s, struct lws *wsi, struct pss *pss,
			const char *uri, const char *query)
{
	const char *type = NULL;
	char name[64];
	int status;
	client_of(s, wsi, pss->peer, sizeof pss->peer);
	pss->traj = !strcmp(uri, "/api/dataset/trajectories");
	if (!pss->traj && (status = export_refused(s, wsi, pss)))
		return status < 0 ? -1 : 0;
	if (s->readers) {
		/* opened by a reader thread (its snapshot's BEGIN, a
		 * trajectory's blob): answered when it is (http_writeable) */
		struct oyk_live none;
		memset(&none, 0, sizeof none);
		pss->read = oyk_readers_submit(s->readers, uri, query, &none);
		if (!pss->read)
			return respond_error(wsi, pss, 503, "too many requests "
					     "waiting: try again",
					     "retry-after:", "1");
		pss->read_opens = 1;
		if (!pss->traj)
			exporting_add(s, pss); /* counted while it opens */
		return 0;
	}
	struct oyk_api_export *x = pss->traj
		? oyk_api_trajectory_new(s->o.api, query, &type, name, &status,
					 &pss->body)
		: oyk_api_export_new(s->o.api, query, &type, name, &status,
				     &pss->body);
	return export_opened(s, wsi, pss, x, type, name, status);
}

/* The export's file opened (x), or its error (status, the JSON in
 * pss->body): its headers now, its bytes on HTTP_WRITEABLE. */
static int export_opened(struct oyk_server *s, struct lws *wsi,
			 struct pss *pss, struct oyk_api_export *x,
			 const char *type, const char *name, int status)
{
	if (!x) {
		exporting_drop(s, pss);
		return respond(wsi, pss, status, NULL, NULL);
	}
	pss->x = x;
	if (pss->traj && (status = export_refused(s, wsi, pss))) {
		oyk_api_export_free(pss->x);
		pss->x = NULL;
		return status < 0 ? -1 : 0;
	}
	if (pss->head)
		exporting_drop(s, pss); /* nothing streams */
	pss->frame = malloc(LWS_PRE + 16 + EXPORT_WRITE + 8);
	if (!pss->frame)
		return -1;
	if (!pss->head) {
		pss->job = xjob_start(s, pss->x);
		pss->x = NULL;
		if (!pss->job)
			return -1;
		pss->xstarted = lws_now_usecs();
		exporting_add(s, pss); /* (once) */
		lws_set_timer_usecs(wsi, export_life_us(s));
	}
	char version[16] = "";
	pss->chunked = lws_get_network_wsi(wsi) == wsi &&
		       lws_hdr_copy(wsi, version, sizeof version,
				    WSI_TOKEN_HTTP) > 0 &&
		       !strcmp(version, "HTTP/1.1");
	char disposition[96];
	snprintf(disposition, sizeof disposition, "attachment; filename=\"%s\"",
		 name);
	unsigned char buf[LWS_PRE + 2048], *start = buf + LWS_PRE, *p = start,
		      *end = buf + sizeof buf - 1;
	if (pss->chunked) {
		/* keep-alive as asked: the chunks say where the file ends */
		if (lws_add_http_header_status(wsi, 200, &p, end) ||
		    add(wsi, "content-type:", type, &p, end) ||
		    add(wsi, "transfer-encoding:", "chunked", &p, end))
			return -1;
	} else if (lws_add_http_common_headers(wsi, 200, type,
					       LWS_ILLEGAL_HTTP_CONTENT_LEN, &p,
					       end)) {
		return -1;
	}
	if (add(wsi, "content-disposition:", disposition, &p, end) ||
	    add(wsi, "cache-control:", "no-store", &p, end) ||
	    add(wsi, "access-control-allow-origin:", "*", &p, end) ||
	    lws_finalize_write_http_header(wsi, start, &p, end))
		return -1;
	pss->status = 200;
	lws_set_timeout(wsi, PENDING_TIMEOUT_HTTP_CONTENT, idle_secs(s));
	lws_callback_on_writable(wsi);
	return 0;
}

/* The next piece of an export: what its producer has made, at most
 * EXPORT_WRITE bytes a turn, so that other clients and the streams are
 * served in between. A client that takes nothing for the idle timeout is
 * closed, and one whose export has outlived --export-max-life is cut
 * short (no final chunk: it knows), so that no snapshot lives for ever
 * (the record's WAL cannot be checkpointed past it). */
static int export_writeable(struct oyk_server *s, struct lws *wsi,
			    struct pss *pss)
{
	lws_set_timeout(wsi, PENDING_TIMEOUT_HTTP_CONTENT, idle_secs(s));
	if (!pss->head && !pss->xdone &&
	    lws_now_usecs() - pss->xstarted > export_life_us(s)) {
		s->exports_expired += !pss->cut;
		pss->cut = 1;
		return -1;
	}
	if (!pss->head && pss->xoff == pss->xbuf.len && !pss->xdone) {
		oyk_buf_reset(&pss->xbuf);
		pss->xoff = 0;
		int r = xjob_take(pss->job, &pss->xbuf);
		if (r < 0)
			return -1; /* cut short: no final chunk */
		pss->xdone = r == 0;
		if (!pss->xbuf.len && !pss->xdone) {
			/* the producer is slow, not the client: no idle
			 * timeout until it has more (it wakes us then) */
			lws_set_timeout(wsi, NO_PENDING_TIMEOUT, 0);
			return 0;
		}
	}
	size_t left = pss->head ? 0 : pss->xbuf.len - pss->xoff;
	size_t n = left < EXPORT_WRITE ? left : EXPORT_WRITE;
	int final = pss->head || (pss->xdone && n == left);
	unsigned char *start = pss->frame + LWS_PRE, *p = start;
	if (pss->chunked && n)
		p += sprintf((char *)p, "%zx\r\n", n);
	if (n)
		memcpy(p, pss->xbuf.data + pss->xoff, n);
	p += n;
	if (pss->chunked && n) {
		memcpy(p, "\r\n", 2);
		p += 2;
	}
	if (pss->chunked && final && !pss->head) {
		memcpy(p, "0\r\n\r\n", 5);
		p += 5;
	}
	size_t len = (size_t)(p - start);
	if (lws_write(wsi, start, len, final ? LWS_WRITE_HTTP_FINAL
					     : LWS_WRITE_HTTP) != (int)len)
		return -1;
	pss->xoff += n;
	if (!final) {
		lws_callback_on_writable(wsi);
		return 0;
	}
	exporting_drop(s, pss);
	http_release(pss);
	pss->status = 0;
	lws_set_timeout(wsi, NO_PENDING_TIMEOUT, 0);
	return lws_http_transaction_completed(wsi) ? -1 : 0;
}

/* GET /api/server: what serving costs (oyk-serve(1)). Rates are over
 * the time since the previous answer that is at least a second old. */
static void server_stats(struct oyk_server *s, struct oyk_buf *out)
{
	static const char *const names[OYK_STREAMS] = {
		[OYK_STREAM_LAB] = "lab", [OYK_STREAM_WORLD] = "world",
		[OYK_STREAM_LAB_COMPACT] = "lab_compact",
		[OYK_STREAM_WORLD_COMPACT] = "world_compact",
	};
	struct serve_stats *st = &s->st;
	lws_usec_t now = lws_now_usecs();
	uint64_t wire = 0, payload = 0, dropped = 0;
	int viewers = 0;
	for (int i = 0; i < OYK_STREAMS; i++) {
		wire += st->wire[i];
		payload += st->payload[i];
		dropped += st->dropped[i];
		viewers += st->viewers[i];
	}
	if (now - st->since >= 1000000) {
		double dt = (double)(now - st->since) / 1e6;
		st->wire_rate = st->since ? (double)(wire - st->wire_then) / dt : 0;
		st->payload_rate = st->since
			? (double)(payload - st->payload_then) / dt : 0;
		st->since = now;
		st->wire_then = wire;
		st->payload_then = payload;
	}
	struct rusage ru;
	double cpu = 0;
	long rss = 0;
	if (!getrusage(RUSAGE_SELF, &ru))
		cpu = (double)ru.ru_utime.tv_sec + ru.ru_utime.tv_usec / 1e6 +
		      (double)ru.ru_stime.tv_sec + ru.ru_stime.tv_usec / 1e6;
	FILE *f = fopen("/proc/self/statm", "r");
	if (f) {
		long pages;
		if (fscanf(f, "%*s %ld", &pages) == 1)
			rss = pages * (sysconf(_SC_PAGESIZE) / 1024);
		fclose(f);
	}
	oyk_buf_puts(out, "{\"viewers\":{");
	for (int i = 0; i < OYK_STREAMS; i++)
		oyk_json_printf(out, "%s%j:%d", i ? "," : "", names[i],
			        st->viewers[i]);
	oyk_buf_printf(out, "},\"viewers_total\":%d,\"streams\":{", viewers);
	for (int i = 0; i < OYK_STREAMS; i++) {
		uint64_t frames, events;
		oyk_hub_counts(s->o.hub, i, &frames, &events);
		oyk_json_printf(out, "%s%j:{\"frames_published\":%llu,"
			        "\"events_published\":%llu,\"messages_sent\":%llu,"
			        "\"payload_bytes\":%llu,\"wire_bytes\":%llu,"
			        "\"frames_dropped\":%llu}", i ? "," : "", names[i],
			        (unsigned long long)frames,
			        (unsigned long long)events,
			        (unsigned long long)st->messages[i],
			        (unsigned long long)st->payload[i],
			        (unsigned long long)st->wire[i],
			        (unsigned long long)st->dropped[i]);
	}
	oyk_buf_printf(out, "},\"bytes_sent\":%llu,\"payload_bytes\":%llu,"
		       "\"bytes_sent_per_second\":%.0f,"
		       "\"payload_bytes_per_second\":%.0f,"
		       "\"frames_dropped\":%llu,\"cpu_seconds\":%.3f,"
		       "\"rss_kb\":%ld,\"uptime_seconds\":%.3f,"
		       "\"deflate\":%s", (unsigned long long)wire,
		       (unsigned long long)payload, st->wire_rate,
		       st->payload_rate, (unsigned long long)dropped, cpu, rss,
		       (double)(now - st->started) / 1e6,
		       s->o.no_deflate ? "false" : "true");
	/* the embedding API's bounds at work (oyk-serve(1) LIMITS) */
	struct oyk_live live = { 0 };
	if (s->o.live)
		s->o.live(s->o.ctx, &live);
	struct oyk_agents_counts ac = { 0 };
	if (s->o.agents)
		oyk_agents_counts(s->o.agents, &ac);
	oyk_buf_printf(out, ",\"embed\":{\"sessions\":%d,\"embodied\":%d,"
		       "\"sandboxes\":%d,\"sandboxes_stopping\":%d,"
		       "\"queued_messages\":%ld,\"closed_overflow\":%ld,"
		       "\"closed_idle\":%ld,\"reading_paused\":%ld},"
		       "\"world_control\":{"
		       "\"queued_bytes\":%zu,\"refused_writes\":%ld},"
		       "\"exports\":{\"streaming\":%d,\"max\":%d,"
		       "\"refused\":%llu,\"cut_at_max_life\":%llu},"
		       "\"connections\":{\"open\":%u,\"addresses\":%zu,"
		       "\"max\":%u,\"max_per_address\":%u,"
		       "\"refused\":%llu,\"refused_per_address\":%llu},",
		       ac.sessions, ac.embodied, ac.sandboxes,
		       ac.sandboxes_stopping, ac.queued_lines, ac.overflows,
		       ac.idle_closed, ac.paced, live.world_queued,
		       live.world_refused,
		       s->n_exporting, exports_max(s),
		       (unsigned long long)s->exports_refused,
		       (unsigned long long)s->exports_expired,
		       oyk_peers_held(s->peers, NULL),
		       oyk_peers_addresses(s->peers), s->max_conns,
		       s->per_address,
		       (unsigned long long)s->conns_refused,
		       (unsigned long long)s->conns_refused_address);
	uint64_t taken, refused;
	oyk_buckets_counts(s->rest, &taken, &refused);
	struct oyk_readers_stats rs;
	oyk_readers_stats(s->readers, &rs);
	oyk_buf_printf(out, "\"readers\":{\"threads\":%d,\"queued\":%d,"
		       "\"running\":%d,\"answered\":%llu,\"cancelled\":%llu,"
		       "\"refused\":%llu,\"p50_ms\":", rs.threads, rs.queued,
		       rs.running, (unsigned long long)rs.answered,
		       (unsigned long long)rs.cancelled,
		       (unsigned long long)rs.refused);
	oyk_buf_fixed(out, rs.p50_ms, 3);
	oyk_buf_puts(out, ",\"p99_ms\":");
	oyk_buf_fixed(out, rs.p99_ms, 3);
	oyk_buf_puts(out, "},");
	oyk_buf_printf(out, "\"rest\":{\"rate\":");
	oyk_buf_real(out, s->rest ? s->rest_rate : 0);
	oyk_buf_printf(out, ",\"burst\":%d,\"taken\":%llu,\"refused\":%llu,"
		       "\"not_modified\":%llu}}", s->rest ? s->rest_burst : 0,
		       (unsigned long long)taken, (unsigned long long)refused,
		       (unsigned long long)s->not_modified);
}

/* The ETag of an answer: a hash of its bytes, quoted. */
static void tag_of(const struct oyk_buf *body, char tag[24])
{
	uint64_t h = oyk_rng_hash(body->data, body->len);
	snprintf(tag, 24, "\"%016llx\"", (unsigned long long)h);
}

/* A REST answer made (in pss->body, with its status): sent, or 304 to a
 * client that has it. */
static int answer(struct oyk_server *s, struct lws *wsi, struct pss *pss,
		  int status)
{
	if (status == 200 && pss->read_tagged) {
		tag_of(&pss->body, pss->etag);
		if (pss->inm[0] && (!strcmp(pss->inm, "*") ||
				    strstr(pss->inm, pss->etag))) {
			s->not_modified++;
			oyk_buf_reset(&pss->body);
			status = 304;
		}
	}
	return respond(wsi, pss, status, NULL, NULL);
}

/* The connection's REST answer being made is not wanted any more. */
static void read_drop(struct oyk_server *s, struct pss *pss)
{
	if (pss->read)
		oyk_readers_cancel(s->readers, pss->read);
	pss->read = NULL;
}

/* Over its client's fair share of REST: answered 429 with the seconds
 * until its next request is taken (1). */
static int rest_refused(struct oyk_server *s, struct lws *wsi,
			struct pss *pss)
{
	if (!s->rest)
		return 0;
	char client[OYK_PEER_ADDR_MAX];
	client_of(s, wsi, client, sizeof client);
	double wait = oyk_buckets_take(s->rest, client,
				       (double)lws_now_usecs() / 1e6);
	if (wait <= 0)
		return 0;
	char retry[16], msg[160];
	snprintf(retry, sizeof retry, "%.0f", ceil(wait));
	snprintf(msg, sizeof msg, "too many requests from this client: %g "
		 "a second, %d at once (--rest-rate, --rest-burst); retry "
		 "after %s s", s->rest_rate, s->rest_burst, retry);
	respond_error(wsi, pss, 429, msg, "retry-after:", retry);
	return 1;
}

/* Answers whose content a later request can only find the same (a
 * genome, its ancestry) or tell by its ETag (a dataset page, the tree):
 * sent with an ETag, and 304 to a client that has them. */
static int etagged(const char *uri)
{
	return !strncmp(uri, "/api/genome/", 12) ||
	       !strcmp(uri, "/api/dataset/genomes") ||
	       !strcmp(uri, "/api/lineage/tree");
}


static int http_request(struct oyk_server *s, struct lws *wsi, struct pss *pss,
			const char *uri)
{
	if (pss->kind == KIND_HTTP) {
		read_drop(s, pss);
		exporting_drop(s, pss);
		http_release(pss); /* what a previous answer left, if any */
	}
	memset(pss, 0, sizeof *pss);
	pss->kind = KIND_HTTP;
	enum method m = method_of(wsi);
	pss->head = m == M_HEAD;
	if (!strcmp(uri, "/api/run/pause") || !strcmp(uri, "/api/run/resume")) {
		if (m == M_OPTIONS)
			return preflight(wsi, pss, "POST, OPTIONS");
		if (m != M_POST)
			return respond_error(wsi, pss, 405, "use POST", "allow:",
					     "POST, OPTIONS");
		snprintf(pss->route, sizeof pss->route, "%s", uri);
		/* a POST with neither a length nor chunks (curl -X POST, and
		 * nginx passes it so) leaves lws reading the connection's
		 * next request as its body: answered, then closed */
		pss->close_after =
			lws_hdr_total_length(wsi, WSI_TOKEN_HTTP_CONTENT_LENGTH) <= 0 &&
			lws_hdr_total_length(wsi, WSI_TOKEN_HTTP_TRANSFER_ENCODING) <= 0;
		char len[32] = "";
		if (lws_hdr_copy(wsi, len, sizeof len,
				 WSI_TOKEN_HTTP_CONTENT_LENGTH) > 0 &&
		    strtoll(len, NULL, 10) != 0) {
			if (strtoll(len, NULL, 10) > BODY_MAX ||
			    strtoll(len, NULL, 10) < 0)
				return respond_error(wsi, pss, 413, "request "
						     "body too large", NULL, NULL);
			pss->awaiting_body = 1; /* answered once it is in */
			/* a body that trickles in (slowloris) holds a
			 * connection: it has BODY_SECS to arrive whole */
			lws_set_timeout(wsi, PENDING_TIMEOUT_HTTP_CONTENT,
					BODY_SECS);
			/* (lws restarts that timeout at every piece) */
			lws_set_timer_usecs(wsi, BODY_SECS * LWS_US_PER_SEC);
			return 0;
		}
		return control(s, wsi, pss);
	}
	if (!strcmp(uri, "/api/server") && (m == M_GET || m == M_HEAD)) {
		server_stats(s, &pss->body);
		return respond(wsi, pss, 200, NULL, NULL);
	}
	if (!strncmp(uri, "/api/", 5) || !strcmp(uri, "/api")) {
		if (!oyk_api_known(uri))
			return respond_error(wsi, pss, 404, "no such endpoint",
					     NULL, NULL);
		if (m == M_OPTIONS)
			return preflight(wsi, pss, "GET, HEAD, OPTIONS");
		if (m != M_GET && m != M_HEAD)
			return respond_error(wsi, pss, 405, "use GET", "allow:",
					     "GET, HEAD, OPTIONS");
		if (m != M_OPTIONS && rest_refused(s, wsi, pss))
			return 0;
		struct oyk_buf q = OYK_BUF_INIT;
		if (query_of(wsi, &q)) {
			oyk_buf_free(&q);
			return respond_error(wsi, pss, 414, "query too long",
					     NULL, NULL);
		}
		if (!strcmp(uri, "/api/dataset/exports") ||
		    !strcmp(uri, "/api/dataset/trajectories")) {
			int rc = export_start(s, wsi, pss, uri, q.data);
			oyk_buf_free(&q);
			return rc;
		}
		struct oyk_live live;
		s->o.live(s->o.ctx, &live);
		pss->read_tagged = etagged(uri);
		if (lws_hdr_copy(wsi, pss->inm, sizeof pss->inm,
				 WSI_TOKEN_HTTP_IF_NONE_MATCH) <= 0)
			pss->inm[0] = '\0';
		if (s->readers) {
			/* made by a reader thread; answered when it is ready
			 * (http_writeable) */
			pss->read = oyk_readers_submit(s->readers, uri, q.data,
						       &live);
			oyk_buf_free(&q);
			if (!pss->read)
				return respond_error(wsi, pss, 503, "too many "
						     "requests waiting: try "
						     "again", "retry-after:",
						     "1");
			return 0;
		}
		int status = oyk_api_get(s->o.api, uri, q.data, &live, &pss->body);
		oyk_buf_free(&q);
		return answer(s, wsi, pss, status);
	}
	if (m != M_GET && m != M_HEAD)
		return respond_error(wsi, pss, 405, "use GET", "allow:",
				     "GET, HEAD");
	char path[PATH_MAX];
	int status = oyk_static_resolve(s->web, uri, path, sizeof path);
	if (status != 200)
		return respond_error(wsi, pss, status, "not found", NULL, NULL);
	unsigned char hdr[512], *p = hdr, *end = hdr + sizeof hdr;
	if (add(wsi, "cache-control:", "no-cache", &p, end))
		return -1;
	int rc = lws_serve_http_file(wsi, path, oyk_mime_type(path),
				     (const char *)hdr, (int)(p - hdr));
	if (rc < 0)
		return -1;
	if (rc > 0 && lws_http_transaction_completed(wsi))
		return -1;
	return 0;
}

static int http_writeable(struct oyk_server *s, struct lws *wsi,
			  struct pss *pss)
{
	if (pss->read) {
		struct oyk_api_export *x = NULL;
		const char *type = NULL;
		char name[64];
		int status = pss->read_opens
			? oyk_readers_take_export(s->readers, pss->read, &x,
						  &type, name, &pss->body)
			: oyk_readers_take(s->readers, pss->read, &pss->body);
		if (!status) {
			/* not ready yet. lws reads nothing meanwhile, so a
			 * client that has gone is seen here, at a wake-up (the
			 * streams' frames make one every 1/60 s): its query is
			 * given up */
			char c;
			int fd = lws_get_socket_fd(wsi);
			if (fd >= 0 && recv(fd, &c, 1, MSG_PEEK | MSG_DONTWAIT) == 0) {
				read_drop(s, pss);
				return -1;
			}
			return 0;
		}
		pss->read = NULL;
		if (pss->read_opens)
			return export_opened(s, wsi, pss, x, type, name,
					     status);
		return answer(s, wsi, pss, status);
	}
	if (!pss->status)
		return 0; /* a wake-up for the WebSockets; nothing to send */
	if (pss->x || pss->job)
		return export_writeable(s, wsi, pss);
	unsigned char buf[LWS_PRE + 16384];
	size_t left = pss->head ? 0 : pss->body.len - pss->sent;
	size_t n = left < 16384 ? left : 16384;
	int final = n == left;
	if (n)
		memcpy(buf + LWS_PRE, pss->body.data + pss->sent, n);
	if (lws_write(wsi, buf + LWS_PRE, n,
		      final ? LWS_WRITE_HTTP_FINAL : LWS_WRITE_HTTP) != (int)n)
		return -1;
	pss->sent += n;
	if (!final) {
		lws_callback_on_writable(wsi);
		return 0;
	}
	pss->status = 0;
	oyk_buf_free(&pss->body);
	if (pss->close_after)
		return -1;
	return lws_http_transaction_completed(wsi) ? -1 : 0;
}

/* ---- websockets ---- */

static int stream_of(const char *uri)
{
	if (!strcmp(uri, "/stream"))
		return OYK_STREAM_LAB;
	if (!strcmp(uri, "/biosphere/stream"))
		return OYK_STREAM_WORLD;
	return -1;
}

/* The encoding a stream's client asked for: 0 the JSON of oyk(7) FRAMES (no format, or
 * format=json), 1 compact (format=compact), -1 another format (other
 * arguments are ignored). */
static int format_of(struct lws *wsi)
{
	char buf[64];
	const char *v = lws_get_urlarg_by_name(wsi, "format=", buf, sizeof buf);
	if (!v || !strcmp(v, "json"))
		return 0;
	return !strcmp(v, "compact") ? 1 : -1;
}

static int ws_writeable(struct oyk_server *s, struct lws *wsi, struct pss *pss)
{
	struct oyk_hub_msg *m;
	int r = oyk_hub_next(s->o.hub, pss->stream, &pss->cur, &m);
	if (r < 0) {
		static const char why[] = "too far behind: events were lost";
		lws_close_reason(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION,
				 (unsigned char *)why, sizeof why - 1);
		return -1;
	}
	if (r == 0)
		return 0;
	size_t len = m->len; /* m may be gone once released */
	/* compact frames are binary; everything else is JSON text */
	int binary = !m->event && pss->stream >= OYK_STREAM_LAB_COMPACT;
	int n = lws_write(wsi, (unsigned char *)m->data, len,
			  binary ? LWS_WRITE_BINARY : LWS_WRITE_TEXT);
	oyk_hub_release(s->o.hub, m);
	if (n < (int)len)
		return -1;
	s->st.messages[pss->stream]++;
	s->st.payload[pss->stream] += len;
	s->st.dropped[pss->stream] += pss->cur.dropped - pss->dropped;
	pss->dropped = pss->cur.dropped;
	lws_callback_on_writable(wsi); /* there may be more */
	return 0;
}

/* Our settings for a client that negotiated permessage-deflate (no-ops
 * for one that did not). Set before the first write, which starts the
 * compressor with them. */
static void deflate_settings(struct lws *wsi)
{
	static const char *const set[][2] = {
		{ "compression_level", DEFLATE_LEVEL },
		{ "mem_level", DEFLATE_MEM_LEVEL },
		{ "tx_buf_size", DEFLATE_TX_BUF_POW2 },
	};
	for (size_t i = 0; i < sizeof set / sizeof *set; i++)
		lws_set_extension_option(wsi, "permessage-deflate", set[i][0],
					 set[i][1]);
}

/* The bytes its socket has had acknowledged since last counted (TCP
 * payload: WebSocket frames as sent, compressed or not), into the
 * stream's count. */
static void count_wire(struct oyk_server *s, struct lws *wsi, struct pss *pss,
		       int add)
{
	struct tcp_info ti;
	socklen_t n = sizeof ti;
	memset(&ti, 0, sizeof ti);
	int fd = (int)lws_get_socket_fd(wsi);
	if (fd < 0 || getsockopt(fd, IPPROTO_TCP, TCP_INFO, &ti, &n) ||
	    n < offsetof(struct tcp_info, tcpi_bytes_acked) + 8)
		return;
	if (add && ti.tcpi_bytes_acked > pss->acked)
		s->st.wire[pss->stream] += ti.tcpi_bytes_acked - pss->acked;
	pss->acked = ti.tcpi_bytes_acked;
}

/* A client with messages due that has taken none for idle_timeout
 * seconds has stopped reading (libwebsockets offers it more only once
 * its socket has taken what was written): it is closed, and what was
 * queued for it freed, rather than kept for ever. */
static int ws_check_stall(struct oyk_server *s, struct lws *wsi,
			  struct pss *pss)
{
	lws_usec_t now = lws_now_usecs();
	count_wire(s, wsi, pss, 1);
	int idle = s->o.idle_timeout > 0 ? s->o.idle_timeout : 30;
	if (!oyk_hub_waiting(s->o.hub, pss->stream, &pss->cur))
		pss->took = now; /* nothing to take: not behind */
	else if (now - pss->took > (lws_usec_t)idle * 1000000) {
		/* at once: what is still queued for it would never go */
		lws_set_timeout(wsi, PENDING_TIMEOUT_USER_OK, LWS_TO_KILL_ASYNC);
		return 0;
	}
	lws_set_timer_usecs(wsi, STALL_CHECK_US);
	return 0;
}

/* ---- the embedding API ---- */


/* Bound to the embed protocol (each vhost has its own copy of the
 * protocols: compare names, not pointers). */
static int is_embed(struct lws *wsi)
{
	const struct lws_protocols *p = lws_get_protocol(wsi);
	return p && p->name && !strcmp(p->name, EMBED_PROTOCOL);
}

/* The key among the offered subprotocols ("a, b+key.K"), into key. */
static int embed_key(struct lws *wsi, char *key, size_t keysz)
{
	char offered[512];
	key[0] = '\0';
	if (lws_hdr_copy(wsi, offered, sizeof offered, WSI_TOKEN_PROTOCOL) <= 0)
		return -1;
	for (char *tok = strtok(offered, ","); tok; tok = strtok(NULL, ",")) {
		while (*tok == ' ' || *tok == '\t')
			tok++;
		size_t n = strlen(tok);
		while (n && (tok[n - 1] == ' ' || tok[n - 1] == '\t'))
			tok[--n] = '\0';
		size_t p = strlen(EMBED_KEY_PREFIX);
		if (!strncmp(tok, EMBED_KEY_PREFIX, p)) {
			snprintf(key, keysz, "%s", tok + p);
			return 0;
		}
	}
	return -1;
}

/* 1 with owner when the handshake's key is live; otherwise 0 and the
 * handshake is refused with 401 and the reason. */
static int embed_auth(struct oyk_server *s, struct lws *wsi,
		      struct oyk_key_owner *owner)
{
	char key[160], err[300];
	const char *why = "missing key: offer the subprotocols "
			  "\"oykos.embed.v1, oykos.embed.v1+key.<api_key>\"";
	int rc = 0;
	if (!s->o.agents)
		why = "this server has no embedding API";
	else if (embed_key(wsi, key, sizeof key) == 0 &&
		 (rc = oyk_agents_auth(s->o.agents, key, owner, err,
				       sizeof err)) != 1)
		why = rc < 0 ? "the record cannot be read: try again" : owner->why;
	memset(key, 0, sizeof key);
	const char *status = rc < 0 ? "503 Service Unavailable"
				    : "401 Unauthorized";
	char many[200];
	if (rc == 1) {
		struct oyk_embed_quota q;
		oyk_embed_quota(owner->tier, &q);
		if (oyk_agents_sockets(s->o.agents, owner->key_id) < q.sockets)
			return 1;
		snprintf(many, sizeof many, "this key has %d sockets open, the "
			 "%s tier's limit: close one first", q.sockets,
			 oyk_tier_name(owner->tier));
		why = many;
		status = "429 Too Many Requests";
	}
	/* libwebsockets 4.1 hangs up on a refused upgrade; the answer is
	 * written first, raw, so a client can tell why */
	unsigned char buf[LWS_PRE + 700];
	int n = snprintf((char *)buf + LWS_PRE, sizeof buf - LWS_PRE,
			 "HTTP/1.1 %s\r\nContent-Type: text/plain; "
			 "charset=utf-8\r\nContent-Length: %zu\r\nConnection: "
			 "close\r\n\r\n%s\n", status, strlen(why) + 1, why);
	if (n > 0 && n < (int)(sizeof buf - LWS_PRE))
		lws_write(wsi, buf + LWS_PRE, (size_t)n, LWS_WRITE_RAW);
	return 0;
}

static int ws_line(struct lws *wsi, struct pss *pss, const struct oyk_buf *b);

static void embed_timer(struct lws *wsi, struct pss *pss, double now)
{
	/* the next step's deadline, or a second for the stall check, or
	 * when its share refills (reading paused) */
	double d = oyk_agent_deadline(pss->agent) - now;
	double refill = oyk_agent_rx_resume_at(pss->agent) - oyk_clock_mono();
	if (pss->rx_paused && refill < d)
		d = refill;
	if (!(d < 1.0))
		d = 1.0;
	if (d < 0.0005)
		d = 0.0005;
	lws_set_timer_usecs(wsi, (lws_usec_t)(d * 1e6));
}

static int embed_writeable(struct lws *wsi, struct pss *pss)
{
	if (pss->closing_since)
		return 0; /* our close is sent: waiting for the client's */
	double now = oyk_clock_wall();
	oyk_agent_pump(pss->agent, now);
	embed_timer(wsi, pss, now);
	/* several messages a turn, while the socket takes them */
	size_t sent = 0;
	int lines = 0;
	while (lines < EMBED_WRITE_LINES && sent < EMBED_WRITE_BYTES &&
	       (lines == 0 || !lws_send_pipe_choked(wsi)) &&
	       oyk_agent_take(pss->agent, &pss->out)) {
		if (ws_line(wsi, pss, &pss->out))
			return -1;
		sent += pss->out.len;
		lines++;
	}
	if (lines) {
		pss->took = lws_now_usecs();
		lws_callback_on_writable(wsi); /* there may be more */
		return 0;
	}
	pss->took = lws_now_usecs();
	const char *reason;
	int code = oyk_agent_close_code(pss->agent, &reason);
	if (code && pss->rx_paused) {
		/* read again first: the client's answer to the close must
		 * be read (else the socket ends with a reset, and the close
		 * reaches it as 1006); the close goes on the next turn */
		pss->rx_paused = 0;
		lws_rx_flow_control(wsi, 1);
		lws_callback_on_writable(wsi);
		return 0;
	}
	if (code) {
		/* Everything queued has gone; now the close, which lws sends
		 * and then keeps the socket open until the client's close
		 * answers it (or 5 s), what it still sends read and dropped.
		 * From here on every callback returns 0: a second -1 (this
		 * one again, woken by a late action) makes lws close at once,
		 * and a socket closed at once answers the next message of a
		 * client still catching up (one answering late) with a reset
		 * that destroys whatever that client had not read yet: the
		 * skips, the error, the terminated, the close itself (1006). */
		lws_close_reason(wsi, (enum lws_close_status)code,
				 (unsigned char *)reason, strlen(reason));
		pss->closing_since = lws_now_usecs();
		return -1;
	}
	return 0;
}

static int embed_receive(struct lws *wsi, struct pss *pss, const void *in,
			 size_t len)
{
	if (pss->closing_since)
		return 0; /* after our close: read and dropped */
	if (pss->msg.len + len > WS_RX_MAX) {
		static const char why[] = "message too large";
		lws_close_reason(wsi, LWS_CLOSE_STATUS_MESSAGE_TOO_LARGE,
				 (unsigned char *)why, sizeof why - 1);
		return -1;
	}
	oyk_buf_append(&pss->msg, in, len);
	if (!lws_is_final_fragment(wsi))
		return 0;
	if (lws_frame_is_binary(wsi)) {
		static const char m[] = "{\"type\":\"binary\"}";
		oyk_agent_message(pss->agent, m, sizeof m - 1);
	} else {
		oyk_agent_message(pss->agent, pss->msg.data ? pss->msg.data : "",
				  pss->msg.len);
	}
	oyk_buf_reset(&pss->msg);
	lws_callback_on_writable(wsi);
	/* its fair share: past it, this socket is not read until the
	 * share refills (a flood waits in TCP, at the flooder's cost) */
	if (!oyk_agent_may_receive(pss->agent, oyk_clock_mono()) &&
	    !pss->rx_paused) {
		pss->rx_paused = 1;
		lws_rx_flow_control(wsi, 0);
		embed_timer(wsi, pss, oyk_clock_wall());
	}
	return 0;
}

/* A client that stopped reading: its messages pile up and its actions
 * stop, so the session ends by itself (skips, then 4029); what cannot be
 * written is dropped with the socket after idle_timeout. */
static int embed_timer_fired(struct oyk_server *s, struct lws *wsi,
			     struct pss *pss)
{
	if (pss->closing_since)
		return 0; /* lws ends it when the close is not answered */
	lws_usec_t now = lws_now_usecs();
	int idle = s->o.idle_timeout > 0 ? s->o.idle_timeout : 30;
	if (now - pss->took > (lws_usec_t)idle * 1000000) {
		lws_set_timeout(wsi, PENDING_TIMEOUT_USER_OK, LWS_TO_KILL_ASYNC);
		return 0;
	}
	if (pss->rx_paused &&
	    oyk_agent_rx_resume_at(pss->agent) <= oyk_clock_mono()) {
		pss->rx_paused = 0;
		lws_rx_flow_control(wsi, 1);
	}
	lws_callback_on_writable(wsi); /* pumps, and sets the next timer */
	embed_timer(wsi, pss, oyk_clock_wall());
	return 0;
}

/* ---- /replay?genome=ID ---- */

/* Write one line (text) with its LWS_PRE headroom. */
static int ws_line(struct lws *wsi, struct pss *pss, const struct oyk_buf *b)
{
	if (pss->wcap < LWS_PRE + b->len) {
		unsigned char *w = realloc(pss->wbuf, LWS_PRE + b->len);
		if (!w)
			return -1;
		pss->wbuf = w;
		pss->wcap = LWS_PRE + b->len;
	}
	memcpy(pss->wbuf + LWS_PRE, b->data, b->len);
	int n = lws_write(wsi, pss->wbuf + LWS_PRE, b->len, LWS_WRITE_TEXT);
	return n < (int)b->len ? -1 : 0;
}

static int replay_open(struct oyk_server *s, struct lws *wsi, struct pss *pss)
{
	struct oyk_buf q = OYK_BUF_INIT;
	char id[OYK_ID_LEN + 8] = "";
	if (query_of(wsi, &q) == 0) {
		const char *g = strstr(q.data, "genome=");
		if (g && (g == q.data || g[-1] == '&'))
			snprintf(id, sizeof id, "%.*s", (int)strcspn(g + 7, "&"),
				 g + 7);
	}
	oyk_buf_free(&q);
	pss->kind = KIND_REPLAY;
	int busy = 0;
	pss->replay = oyk_replay_start(s->o.replays, id, &pss->out, &busy);
	/* refused: told why (and when to retry), then closed */
	pss->close_code = busy ? 1013 /* try again later */
				: LWS_CLOSE_STATUS_POLICY_VIOLATION;
	lws_callback_on_writable(wsi);
	return 0;
}

static int replay_writeable(struct lws *wsi, struct pss *pss)
{
	if (!pss->replay) {
		if (pss->out.len && ws_line(wsi, pss, &pss->out))
			return -1;
		oyk_buf_reset(&pss->out);
		lws_close_reason(wsi, pss->close_code, (unsigned char *)"refused", 7);
		return -1;
	}
	int r = oyk_replay_next(pss->replay, &pss->out);
	if (r == 0)
		return 0; /* woken again with the next line */
	if (r < 0) {
		static const char why[] = "replay complete";
		if (oyk_replay_refused(pss->replay))
			lws_close_reason(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION,
					 (unsigned char *)"refused", 7);
		else
			lws_close_reason(wsi, LWS_CLOSE_STATUS_NORMAL,
					 (unsigned char *)why, sizeof why - 1);
		return -1;
	}
	if (ws_line(wsi, pss, &pss->out))
		return -1;
	lws_callback_on_writable(wsi); /* there may be more */
	return 0;
}

/* May this handshake go on? 0 yes, 1 refused: a stream and encoding
 * that exist, an embed key that is known, replays when served. */
static int ws_filter(struct oyk_server *s, struct lws *wsi)
{
	char uri[256];
	if (lws_hdr_copy(wsi, uri, sizeof uri, WSI_TOKEN_GET_URI) <= 0)
		return 1;
	int embed = !strcmp(uri, EMBED_PATH);
	if (embed != is_embed(wsi))
		return 1; /* a stream with the embed protocol, or
			     the reverse */
	if (embed) {
		struct oyk_key_owner owner;
		return embed_auth(s, wsi, &owner) ? 0 : 1;
	}
	if (!strcmp(uri, REPLAY_PATH))
		return s->o.replays ? 0 : 1;
	if (stream_of(uri) < 0 || format_of(wsi) < 0)
		return 1; /* no such stream or encoding: refused */
	return 0;
}

/* A WebSocket is open: an agent, a replay or a stream viewer. */
static int ws_established(struct oyk_server *s, struct lws *wsi,
			  struct pss *pss)
{
	char uri[256];
	memset(pss, 0, sizeof *pss);
	if (is_embed(wsi)) {
		struct oyk_key_owner owner;
		char key[160], err[300];
		pss->kind = KIND_EMBED;
		/* the key again (checked at the handshake; revoked
		 * since is refused here) */
		if (embed_key(wsi, key, sizeof key) ||
		    oyk_agents_auth(s->o.agents, key, &owner, err,
				    sizeof err) != 1)
			return -1;
		memset(key, 0, sizeof key);
		pss->agent = oyk_agent_open(s->o.agents, &owner, wsi);
		if (!pss->agent)
			return -1;
		pss->took = lws_now_usecs();
		lws_callback_on_writable(wsi);
		return 0;
	}
	if (lws_hdr_copy(wsi, uri, sizeof uri, WSI_TOKEN_GET_URI) > 0 &&
	    !strcmp(uri, REPLAY_PATH))
		return replay_open(s, wsi, pss);
	pss->kind = KIND_WS;
	if (lws_hdr_copy(wsi, uri, sizeof uri, WSI_TOKEN_GET_URI) <= 0 ||
	    (pss->stream = stream_of(uri)) < 0)
		return -1;
	if (format_of(wsi) == 1)
		pss->stream = pss->stream == OYK_STREAM_LAB
			? OYK_STREAM_LAB_COMPACT : OYK_STREAM_WORLD_COMPACT;
	deflate_settings(wsi);
	oyk_hub_join(s->o.hub, pss->stream, &pss->cur);
	count_wire(s, wsi, pss, 0); /* not the handshake's bytes */
	s->st.viewers[pss->stream]++;
	pss->took = lws_now_usecs();
	lws_set_timer_usecs(wsi, STALL_CHECK_US);
	lws_callback_on_writable(wsi);
	return 0;
}

/* A connection's timer: an agent's budget, a POST body or an export at
 * its max life, a close that did not take, a stream's stall check. */
static int timer_fired(struct oyk_server *s, struct lws *wsi, struct pss *pss)
{
	if (pss->kind == KIND_EMBED)
		return embed_timer_fired(s, wsi, pss);
	if (pss->kind == KIND_REPLAY)
		return 0;
	if (pss->kind == KIND_HTTP && pss->awaiting_body) {
		/* a POST body still not whole after BODY_SECS */
		lws_set_timeout(wsi, PENDING_TIMEOUT_USER_OK,
				LWS_TO_KILL_ASYNC);
		return 0;
	}
	if (pss->kind == KIND_HTTP) {
		/* an export at its max life, however slowly its client
		 * reads (a full socket is never writeable): cut */
		if (pss->job && !pss->xdone && !pss->cut) {
			s->exports_expired++;
			pss->cut = 1;
			/* reset, not closed: the megabytes the
			 * socket still holds for it would take
			 * as long as it reads to drain first */
			struct linger now = { 1, 0 };
			int fd = lws_get_socket_fd(wsi);
			if (fd >= 0)
				setsockopt(fd, SOL_SOCKET, SO_LINGER,
					   &now, sizeof now);
			lws_set_timeout(wsi, PENDING_TIMEOUT_USER_OK,
					LWS_TO_KILL_ASYNC);
		}
		return 0;
	}
	if (pss->too_big == 2)
		return -1; /* the close did not take: ended */
	return ws_check_stall(s, wsi, pss);
}

/* A WebSocket closed: what it held is let go, counted once. */
static int ws_closed(struct oyk_server *s, struct lws *wsi, struct pss *pss)
{
	if (pss && pss->kind == KIND_REPLAY) {
		oyk_replay_stop(pss->replay);
		pss->replay = NULL;
		oyk_buf_free(&pss->out);
		free(pss->wbuf);
		pss->wbuf = NULL;
	}
	if (pss && pss->kind == KIND_WS) {
		count_wire(s, wsi, pss, 1);
		s->st.viewers[pss->stream]--;
		oyk_hub_leave(s->o.hub, pss->stream);
		pss->kind = KIND_HTTP; /* counted once */
	}
	if (pss && pss->kind == KIND_EMBED) {
		if (pss->agent)
			oyk_agent_close(pss->agent, 1);
		pss->agent = NULL;
		oyk_buf_free(&pss->msg);
		oyk_buf_free(&pss->out);
		free(pss->wbuf);
		pss->wbuf = NULL;
	}
	return 0;
}

/* What a WebSocket client sent: an agent's message, or a viewer's
 * (viewers have nothing to say; a flood is cut off). */
static int ws_receive(struct lws *wsi, struct pss *pss, void *in, size_t len)
{
	if (pss->kind == KIND_EMBED)
		return embed_receive(wsi, pss, in, len);
	/* clients have nothing to say yet; a flood is cut off: the
	 * close (1009 and its reason) starts from the writeable
	 * callback, and until lws has the client's close ack (or its
	 * 5 s are up) the rest of the message is read and dropped.
	 * A -1 here would not do: while permessage-deflate inflates a
	 * message lws ignores it (a 100 kB message of one letter, a
	 * few hundred bytes on the wire, went through whole and the
	 * client stayed), and once the close has begun it kills the
	 * socket with the rest of the message unread, so the kernel
	 * answers with a reset that can destroy the close frame
	 * before the client reads it (1006 instead of 1009, one try
	 * in 150 on two loaded cores). */
	if (pss->too_big)
		return 0;
	pss->rx += len;
	if (pss->rx > WS_RX_MAX) {
		static const char why[] = "message too large";
		lws_close_reason(wsi, LWS_CLOSE_STATUS_MESSAGE_TOO_LARGE,
				 (unsigned char *)why, sizeof why - 1);
		pss->too_big = 1;
		lws_callback_on_writable(wsi);
		return 0;
	}
	if (lws_is_final_fragment(wsi))
		pss->rx = 0;
	return 0;
}

static int callback(struct lws *wsi, enum lws_callback_reasons reason,
		    void *user, void *in, size_t len)
{
	struct oyk_server *s = lws_context_user(lws_get_context(wsi));
	struct pss *pss = user;
	switch (reason) {
	case LWS_CALLBACK_FILTER_NETWORK_CONNECTION:
		return admit(s, user);
	case LWS_CALLBACK_WSI_CREATE:
		/* lws clears a new wsi's opaque user data after this: the
		 * wsi is the key instead */
		if (s->admitted >= 0) {
			if (oyk_peers_bind(s->peers, wsi, s->admitted))
				oyk_peers_give(s->peers, s->admitted);
			s->admitted = -1;
		}
		return 0;
	case LWS_CALLBACK_WSI_DESTROY:
		oyk_peers_release(s->peers, wsi);
		return 0;
	case LWS_CALLBACK_HTTP:
		return http_request(s, wsi, pss, (const char *)in);
	case LWS_CALLBACK_HTTP_BODY:
		pss->body_seen += len;
		if (pss->body_seen > BODY_MAX)
			return -1;
		return 0;
	case LWS_CALLBACK_HTTP_BODY_COMPLETION:
		if (!pss->awaiting_body)
			return 0;
		pss->awaiting_body = 0;
		lws_set_timer_usecs(wsi, LWS_SET_TIMER_USEC_CANCEL);
		return control(s, wsi, pss);
	case LWS_CALLBACK_HTTP_WRITEABLE:
		return http_writeable(s, wsi, pss);
	case LWS_CALLBACK_HTTP_FILE_COMPLETION:
		return lws_http_transaction_completed(wsi) ? -1 : 0;
	case LWS_CALLBACK_CLOSED_HTTP:
	case LWS_CALLBACK_HTTP_DROP_PROTOCOL:
		if (pss && pss->kind == KIND_HTTP) {
			read_drop(s, pss);
			exporting_drop(s, pss);
			http_release(pss);
		}
		return 0;
	case LWS_CALLBACK_FILTER_PROTOCOL_CONNECTION:
		return ws_filter(s, wsi);
	case LWS_CALLBACK_CONFIRM_EXTENSION_OKAY:
		/* compact frames are not compressed unless the server was
		 * told to (per-client compression of 1,000 viewers' frames
		 * costs more than a core; oyk-serve(1)); nor are the
		 * embedding API's small messages, which have a latency
		 * budget */
		if (is_embed(wsi))
			return 1;
		return !s->o.deflate_compact && format_of(wsi) == 1;
	case LWS_CALLBACK_ESTABLISHED:
		return ws_established(s, wsi, pss);
	case LWS_CALLBACK_SERVER_WRITEABLE:
		if (pss->kind == KIND_EMBED)
			return embed_writeable(wsi, pss);
		if (pss->kind == KIND_REPLAY)
			return replay_writeable(wsi, pss);
		if (pss->too_big == 1) { /* the close, with RECEIVE's reason */
			pss->too_big = 2;
			lws_set_timer_usecs(wsi, TOO_BIG_KILL_US);
			return -1;
		}
		if (pss->too_big)
			return 0; /* closing: lws waits for the close ack */
		pss->took = lws_now_usecs();
		return ws_writeable(s, wsi, pss);
	case LWS_CALLBACK_TIMER:
		return timer_fired(s, wsi, pss);
	case LWS_CALLBACK_CLOSED:
		return ws_closed(s, wsi, pss);
	case LWS_CALLBACK_RECEIVE:
		return ws_receive(wsi, pss, in, len);
	case LWS_CALLBACK_EVENT_WAIT_CANCELLED:
		/* the hub has news: every stream client gets a look */
		lws_callback_on_writable_all_protocol(lws_get_context(wsi),
						      &s->protocols[0]);
		/* and every agent (a World's line may be for it) */
		if (s->o.agents)
			lws_callback_on_writable_all_protocol(
				lws_get_context(wsi), &s->protocols[1]);
		return 0;
	default:
		break;
	}
	return lws_callback_http_dummy(wsi, reason, user, in, len);
}

static void lws_log(int level, const char *line)
{
	(void)level;
	(void)line; /* libwebsockets' chatter is not ours to print */
}

/* A certificate or key TLS cannot use is refused here, by its file's
 * name, not as a context lws will not make (its messages are muted).
 * The key must be unencrypted: OpenSSL would ask a service's absent
 * terminal for the passphrase ("" answers instead, and fails). */
static int tls_check(const char *cert, const char *key, char *err,
		     size_t errsz)
{
#if !defined(LWS_WITH_TLS) || defined(LWS_WITH_MBEDTLS)
	(void)cert;
	(void)key;
	return oyk_errf(err, errsz, "TLS: libwebsockets %s is built without "
			"OpenSSL", lws_get_library_version());
#else
	if (!cert || !key)
		return oyk_errf(err, errsz, "TLS needs a certificate and its key");
	FILE *f = fopen(cert, "r");
	if (!f)
		return oyk_errf(err, errsz, "cannot read the certificate '%s': %s",
				cert, strerror(errno));
	X509 *x = PEM_read_X509(f, NULL, NULL, NULL);
	fclose(f);
	EVP_PKEY *k = NULL;
	int rc = -1;
	if (!x) {
		oyk_errf(err, errsz, "'%s' holds no PEM certificate", cert);
	} else if (!(f = fopen(key, "r"))) {
		oyk_errf(err, errsz, "cannot read the private key '%s': %s", key,
			 strerror(errno));
	} else {
		k = PEM_read_PrivateKey(f, NULL, NULL, (void *)"");
		fclose(f);
		if (!k)
			oyk_errf(err, errsz, "'%s' holds no unencrypted PEM "
				 "private key", key);
		else if (X509_check_private_key(x, k) != 1)
			oyk_errf(err, errsz, "the private key '%s' does not "
				 "match the certificate '%s'", key, cert);
		else
			rc = 0;
	}
	EVP_PKEY_free(k);
	X509_free(x);
	ERR_clear_error(); /* lws reads OpenSSL's error queue as its own */
	return rc;
#endif
}

/* The connection caps, within what the process may open: the soft limit
 * on descriptors is raised to the hard one, and a cap it cannot hold
 * (with FD_RESERVE to spare) is an error, not a surprise at load. */
static int connection_limits(struct oyk_server *s, char *err, size_t errsz)
{
	const struct oyk_serve_opts *o = &s->o;
	s->max_conns = o->max_connections > 0 ? (unsigned)o->max_connections
					      : OYK_SERVE_CONNECTIONS;
	s->per_address = o->max_per_address > 0 ? (unsigned)o->max_per_address
		: o->max_per_address < 0 ? 0 : OYK_SERVE_PER_ADDRESS;
	s->trusted = o->trusted_proxies ? o->trusted_proxies
					: OYK_SERVE_TRUSTED_PROXIES;
	s->admitted = -1;
	struct rlimit rl;
	if (!getrlimit(RLIMIT_NOFILE, &rl) && rl.rlim_cur != RLIM_INFINITY &&
	    rl.rlim_cur < (rlim_t)s->max_conns + FD_RESERVE) {
		rlim_t want = (rlim_t)s->max_conns + FD_RESERVE;
		rl.rlim_cur = rl.rlim_max == RLIM_INFINITY || rl.rlim_max > want
			? want : rl.rlim_max;
		setrlimit(RLIMIT_NOFILE, &rl);
		if (getrlimit(RLIMIT_NOFILE, &rl) ||
		    rl.rlim_cur < (rlim_t)s->max_conns + FD_RESERVE)
			return oyk_errf(err, errsz, "--max-connections %u needs "
					"%u file descriptors; this process may "
					"open %llu (ulimit -n)", s->max_conns,
					s->max_conns + FD_RESERVE,
					(unsigned long long)rl.rlim_cur);
	}
	if (!(s->peers = oyk_peers_new(s->max_conns)))
		return oyk_errf(err, errsz, "out of memory");
	s->rest_rate = o->rest_rate ? o->rest_rate : OYK_SERVE_REST_RATE;
	s->rest_burst = o->rest_burst > 0 ? o->rest_burst : OYK_SERVE_REST_BURST;
	if (s->rest_rate > 0 &&
	    !(s->rest = oyk_buckets_new(s->rest_rate, s->rest_burst,
					s->max_conns)))
		return oyk_errf(err, errsz, "out of memory");
	return 0;
}

/* An answer is ready (a reader thread's): the service thread looks. */
static void readers_wake(void *ctx)
{
	struct oyk_server *s = ctx;
	pthread_mutex_lock(&s->wake_mu);
	if (!s->dying && s->ctx)
		lws_cancel_service(s->ctx);
	pthread_mutex_unlock(&s->wake_mu);
}

static int readers_start(struct oyk_server *s, char *err, size_t errsz)
{
	int n = s->o.readers > 0 ? s->o.readers : s->o.readers < 0 ? 0
		: OYK_SERVE_READERS;
	if (!n || !s->o.api)
		return 0;
	struct oyk_readers_opts ro = {
		.db_path = oyk_api_path(s->o.api), .threads = n,
		.wake = readers_wake, .ctx = s, .delay = s->o.query_delay,
	};
	s->readers = oyk_readers_new(&ro, err, errsz);
	return s->readers ? 0 : -1;
}

struct oyk_server *oyk_server_new(const struct oyk_serve_opts *o, char *err,
				  size_t errsz)
{
	struct oyk_server *s = calloc(1, sizeof *s);
	if (!s) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	s->o = *o;
	pthread_mutex_init(&s->wake_mu, NULL);
	s->st.started = lws_now_usecs();
	if (!realpath(o->web_dir, s->web)) {
		oyk_errf(err, errsz, "cannot use '%s' for the pages: %s",
			 o->web_dir, strerror(errno));
		free(s);
		return NULL;
	}
	if ((o->tls_cert || o->tls_key) &&
	    tls_check(o->tls_cert, o->tls_key, err, errsz)) {
		free(s);
		return NULL;
	}
	if (connection_limits(s, err, errsz)) {
		free(s);
		return NULL;
	}
	s->protocols[0] = (struct lws_protocols){
		.name = "oyk", .callback = callback,
		.per_session_data_size = sizeof(struct pss),
		.rx_buffer_size = WS_RX_MAX,
	};
	s->protocols[1] = (struct lws_protocols){
		.name = EMBED_PROTOCOL, .callback = callback,
		.per_session_data_size = sizeof(struct pss),
		.rx_buffer_size = WS_RX_MAX,
	};
	lws_set_log_level(LLL_ERR, lws_log);
	struct lws_context_creation_info info;
	memset(&info, 0, sizeof info);
	info.port = o->port;
	info.iface = o->host;
	info.protocols = s->protocols;
	if (!o->no_deflate)
		info.extensions = extensions;
	info.user = s;
	info.max_http_header_data = 4096;
	info.timeout_secs = 20;
	info.keepalive_timeout = 10;
	info.options = LWS_SERVER_OPTION_HTTP_HEADERS_SECURITY_BEST_PRACTICES_ENFORCE |
		       LWS_SERVER_OPTION_VALIDATE_UTF8;
	/* lws 4.1 puts a numeric IPv4 iface where an IPv6 socket's address
	 * does not read it, and listens on every address (127.0.0.1 answered
	 * on the machine's public one): an IPv4 host gets an IPv4 socket */
	uint8_t v4[16];
	if (o->host && lws_parse_numeric_address(o->host, v4, sizeof v4) == 4)
		info.options |= LWS_SERVER_OPTION_DISABLE_IPV6;
	if (o->tls_cert) {
		/* the whole port is TLS: without ALLOW_NON_SSL_ON_SSL_PORT a
		 * plain request fails the handshake and is closed unanswered */
		info.options |= LWS_SERVER_OPTION_DO_SSL_GLOBAL_INIT;
		info.ssl_cert_filepath = o->tls_cert;
		info.ssl_private_key_filepath = o->tls_key;
		/* HTTP/1.1 only (lws would offer h2 by ALPN): WebSockets are
		 * routed by the request line's URI (WSI_TOKEN_GET_URI), and an
		 * h2 stream has a :path instead */
		info.alpn = "http/1.1";
	}
	s->ctx = lws_create_context(&info);
	if (!s->ctx) {
		oyk_errf(err, errsz, "cannot listen on %s:%d%s (in use, or not "
			 "an address of this machine?)", o->host ? o->host : "*",
			 o->port, o->tls_cert ? " with TLS" : "");
		oyk_peers_free(s->peers);
		oyk_buckets_free(s->rest);
		free(s);
		return NULL;
	}
	if (readers_start(s, err, errsz)) {
		oyk_server_free(s);
		return NULL;
	}
	return s;
}

int oyk_server_run(struct oyk_server *s)
{
	/* set by a signal handler or by another thread: read atomically */
	while (!__atomic_load_n(s->o.stop, __ATOMIC_ACQUIRE))
		if (lws_service(s->ctx, 0) < 0)
			return -1;
	return 0;
}

void oyk_server_wake(struct oyk_server *s)
{
	if (s && s->ctx)
		lws_cancel_service(s->ctx);
}

void oyk_server_free(struct oyk_server *s)
{
	if (!s)
		return;
	/* no reader's wake-up from now on: the context goes */
	pthread_mutex_lock(&s->wake_mu);
	s->dying = 1;
	pthread_mutex_unlock(&s->wake_mu);
	lws_context_destroy(s->ctx); /* every export let go: interrupted,
					every answer being made cancelled */
	oyk_readers_free(s->readers);
	pthread_mutex_destroy(&s->wake_mu);
	/* the producers still ending hold s: wait for them (a step that
	 * was interrupted ends at once) */
	for (int i = 0; i < 500 &&
	     __atomic_load_n(&s->producers, __ATOMIC_ACQUIRE) > 0; i++)
		usleep(10000);
	oyk_peers_free(s->peers);
	oyk_buckets_free(s->rest);
	free(s);
}

void oyk_server_set_ctx(struct oyk_server *s, void *ctx)
{
	s->o.ctx = ctx;
}

size_t oyk_server_headroom(void)
{
	return LWS_PRE;
}
