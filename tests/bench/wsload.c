/* wsload — a load generator for oyk-serve's streams, on libwebsockets:
 * N viewers across /biosphere/stream and /stream that offer
 * permessage-deflate as a browser does ("permessage-deflate;
 * client_max_window_bits"), read and discard, while a sample of them
 * decodes and checks every message (§9 JSON frames parsed and their
 * shape checked; compact frames checked against their roster), and one
 * stalled client (handshake, then it never reads). Bounded: it stops by
 * itself after the warm-up and the measured seconds.
 *
 * Prints one JSON line: per stream the clients, how many opened, were
 * closed or failed, frames/s per client (min, median, max over the
 * measured window), wire bytes per viewer per second (the sockets' TCP
 * bytes received), messages checked and bad; the server's CPU share and
 * RSS (from /proc, with --pid); this process's own CPU share.
 *
 * usage: wsload --port P [--world N] [--lab N] [--seconds S] [--warmup S]
 *               [--format json|compact] [--no-deflate] [--check K]
 *               [--stalled] [--pid PID]
 * Exit status: 0 ran (figures are judged by the caller), 1 a client
 * failed or a checked message was wrong, 2 usage. */
#include <arpa/inet.h>
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <linux/tcp.h>

#include <jansson.h>
#include <libwebsockets.h>

struct client {
	int world;      /* 1 /biosphere/stream, 0 /stream */
	int check;      /* decodes and checks every message */
	int state;      /* 0 connecting, 1 open, 2 closed, 3 failed */
	struct lws *wsi;
	long frames, events, in_window;
	uint64_t rx0, rx1; /* TCP bytes received at the window's ends */
	char *msg;         /* a checked message being put together */
	size_t len, cap;
	json_t *roster;
	long checked, bad;
	uint64_t payload; /* message bytes in the window, inflated */
};

static struct {
	int port, world, lab, check, stalled, pid, compact, deflate;
	double seconds, warmup;
} opt = { 8765, 20, 10, 4, 0, 0, 0, 1, 5, 1 };

static struct client *cl;
static int ncl;
static int in_window;
static char first_bad[300];

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return t.tv_sec + t.tv_nsec * 1e-9;
}

static uint64_t tcp_rx(struct lws *wsi)
{
	struct tcp_info ti;
	socklen_t n = sizeof ti;
	memset(&ti, 0, sizeof ti);
	int fd = wsi ? (int)lws_get_socket_fd(wsi) : -1;
	if (fd < 0 || getsockopt(fd, IPPROTO_TCP, TCP_INFO, &ti, &n))
		return 0;
	return ti.tcpi_bytes_received;
}

static void bad(struct client *c, const char *why)
{
	c->bad++;
	if (!first_bad[0])
		snprintf(first_bad, sizeof first_bad, "%s", why);
}

static int vec(const json_t *v, size_t n)
{
	if (!json_is_array(v) || json_array_size(v) != n)
		return 0;
	for (size_t i = 0; i < n; i++)
		if (!json_is_number(json_array_get(v, i)))
			return 0;
	return 1;
}

static int bodies_ok(const json_t *bs, int poses)
{
	size_t i;
	const json_t *b;
	if (!json_is_array(bs) || !json_array_size(bs))
		return 0;
	json_array_foreach(bs, i, b) {
		if (!json_is_string(json_object_get(b, "id")) ||
		    !vec(json_object_get(b, "size"), 3))
			return 0;
		if (poses && (!vec(json_object_get(b, "pos"), 3) ||
			      !vec(json_object_get(b, "quat"), 4)))
			return 0;
	}
	return 1;
}

static size_t roster_bodies(const json_t *r)
{
	const json_t *rs = json_object_get(r, "residents"), *x;
	size_t i, n = 0;
	if (!rs)
		return json_array_size(json_object_get(r, "bodies"));
	json_array_foreach(rs, i, x)
		n += json_array_size(json_object_get(x, "bodies"));
	return n;
}

static void check(struct client *c, int binary)
{
	c->checked++;
	if (binary) {
		const unsigned char *p = (const unsigned char *)c->msg;
		if (!c->roster || c->len < 24) {
			bad(c, "a compact frame before any roster");
			return;
		}
		uint32_t id = p[0] | p[1] << 8 | p[2] << 16 | (uint32_t)p[3] << 24;
		size_t n = p[20] | p[21] << 8;
		if (id != json_integer_value(json_object_get(c->roster, "roster")))
			return; /* of the roster before: allowed, not drawn */
		if (n != roster_bodies(c->roster) || c->len != 24 + 18 * n)
			bad(c, "a compact frame does not fit its roster");
		return;
	}
	json_error_t je;
	json_t *m = json_loadb(c->msg, c->len, 0, &je);
	if (!m && json_error_code(&je) == json_error_numeric_overflow)
		/* JSON has no integer bound; jansson's is int64's (a run's
		 * seed may be a 64-bit one the user gave): read as a real */
		m = json_loadb(c->msg, c->len, JSON_DECODE_INT_AS_REAL, &je);
	if (!m) {
		/* what it was, to find whose fault: its length, the parser's
		 * complaint, and its first bytes */
		char why[300];
		snprintf(why, sizeof why, "a text message is not JSON (%zu bytes, "
			 "%s at %d: '%.*s')", c->len, je.text, je.position,
			 (int)(c->len < 80 ? c->len : 80), c->msg);
		bad(c, why);
		return;
	}
	const char *type = json_string_value(json_object_get(m, "type"));
	if (type && !strcmp(type, "roster")) {
		json_decref(c->roster);
		c->roster = json_incref(m);
		const json_t *rs = json_object_get(m, "residents"), *x;
		size_t i;
		int ok = json_is_integer(json_object_get(m, "roster"));
		if (c->world)
			json_array_foreach(rs, i, x)
				ok = ok && bodies_ok(json_object_get(x, "bodies"), 0);
		else
			ok = ok && bodies_ok(json_object_get(m, "bodies"), 0);
		if (!ok)
			bad(c, "a roster of the wrong shape");
	} else if (!type) {
		int ok = json_is_number(json_object_get(m, "t"));
		if (c->world) {
			const json_t *rs = json_object_get(m, "residents"), *x;
			size_t i;
			ok = ok && json_is_number(json_object_get(m, "uptime")) &&
			     json_is_array(rs);
			json_array_foreach(rs, i, x)
				ok = ok && json_is_string(json_object_get(x,
							  "creature_id")) &&
				     json_is_number(json_object_get(x,
						    "age_seconds")) &&
				     bodies_ok(json_object_get(x, "bodies"), 1);
		} else {
			ok = ok && json_is_number(json_object_get(m,
						  "fitness_so_far")) &&
			     bodies_ok(json_object_get(m, "bodies"), 1);
		}
		if (!ok)
			bad(c, "a frame not of the §9 shape");
	}
	json_decref(m);
}

static int callback(struct lws *wsi, enum lws_callback_reasons reason,
		    void *user, void *in, size_t len)
{
	struct client *c = lws_get_opaque_user_data(wsi);
	(void)user;
	switch (reason) {
	case LWS_CALLBACK_CLIENT_ESTABLISHED:
		if (c) {
			c->state = 1;
			/* inflate a whole frame at a time (the default 1 kB
			 * leaves the rest for a later turn of the loop) */
			lws_set_extension_option(wsi, "permessage-deflate",
						 "rx_buf_size", "16");
		}
		break;
	case LWS_CALLBACK_CLIENT_RECEIVE:
		if (!c)
			break;
		if (in_window)
			c->payload += len;
		if (c->check) {
			if (c->len + len > c->cap) {
				size_t cap = (c->len + len) * 2;
				char *p = realloc(c->msg, cap);
				if (!p)
					return -1;
				c->msg = p;
				c->cap = cap;
			}
			memcpy(c->msg + c->len, in, len);
			c->len += len;
		}
		if (!lws_is_final_fragment(wsi))
			break;
		int binary = lws_frame_is_binary(wsi);
		/* frames: binary (compact) or JSON without a "type" */
		int frame = binary || !(len >= 9 && !memcmp(in, "{\"type\":\"", 9) &&
				       lws_is_first_fragment(wsi));
		if (c->check) {
			check(c, binary);
			c->len = 0;
		}
		if (frame) {
			c->frames++;
			c->in_window += in_window;
		} else {
			c->events++;
		}
		break;
	case LWS_CALLBACK_CLIENT_CONNECTION_ERROR:
		if (c)
			c->state = 3;
		break;
	case LWS_CALLBACK_CLIENT_CLOSED:
		if (c && c->state == 1)
			c->state = 2;
		if (c)
			c->wsi = NULL;
		break;
	default:
		break;
	}
	return 0;
}

static const struct lws_extension exts[] = {
	{ "permessage-deflate", lws_extension_callback_pm_deflate,
	  "permessage-deflate; client_max_window_bits" },
	{ NULL, NULL, NULL }
};

static struct lws_protocols protocols[] = {
	{ "oyk-load", callback, 0, 65536, 0, NULL, 0 },
	{ NULL, NULL, 0, 0, 0, NULL, 0 }
};

/* The stalled client: a raw socket that completes the handshake and then
 * never reads again. */
static int stall_open(void)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in a = { .sin_family = AF_INET,
				 .sin_port = htons((uint16_t)opt.port) };
	a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	int small = 4096;
	setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
	if (fd < 0 || connect(fd, (struct sockaddr *)&a, sizeof a))
		return -1;
	char req[512];
	int n = snprintf(req, sizeof req, "GET /biosphere/stream HTTP/1.1\r\n"
			 "Host: 127.0.0.1:%d\r\nUpgrade: websocket\r\n"
			 "Connection: Upgrade\r\nSec-WebSocket-Key: "
			 "dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: "
			 "13\r\n\r\n", opt.port);
	if (write(fd, req, (size_t)n) != n)
		return -1;
	char resp[256];
	ssize_t got = read(fd, resp, sizeof resp - 1);
	if (got <= 0)
		return -1;
	resp[got] = '\0';
	return strstr(resp, " 101 ") ? fd : -1;
}

static int proc_cpu(long *ticks, long *rss_kb)
{
	char path[64], buf[2048];
	snprintf(path, sizeof path, "/proc/%d/stat", opt.pid);
	FILE *f = fopen(path, "r");
	if (!f)
		return -1;
	size_t n = fread(buf, 1, sizeof buf - 1, f);
	fclose(f);
	buf[n] = '\0';
	char *p = strrchr(buf, ')');
	long ut = 0, st = 0;
	if (!p || sscanf(p + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u "
			 "%ld %ld", &ut, &st) != 2)
		return -1;
	*ticks = ut + st;
	snprintf(path, sizeof path, "/proc/%d/status", opt.pid);
	f = fopen(path, "r");
	if (!f)
		return -1;
	while (fgets(buf, sizeof buf, f))
		if (!strncmp(buf, "VmRSS:", 6))
			*rss_kb = atol(buf + 6);
	fclose(f);
	return 0;
}

static int cmp(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

static void report(int world, double window, double *v)
{
	int n = 0, opened = 0, closed = 0, failed = 0;
	long checked = 0, badn = 0, events = 0;
	double bytes = 0, payload = 0;
	for (int i = 0; i < ncl; i++) {
		struct client *c = &cl[i];
		if (c->world != world)
			continue;
		opened += c->state == 1 || c->state == 2;
		closed += c->state == 2;
		failed += c->state == 3 || c->state == 0;
		checked += c->checked;
		badn += c->bad;
		events += c->events;
		if (c->state == 1) {
			v[n++] = c->in_window / window;
			bytes += (double)(c->rx1 - c->rx0);
			payload += (double)c->payload;
		}
	}
	qsort(v, (size_t)n, sizeof *v, cmp);
	printf("\"%s\":{\"clients\":%d,\"opened\":%d,\"closed\":%d,"
	       "\"failed\":%d,\"fps_min\":%.1f,"
	       "\"fps_median\":%.1f,\"fps_max\":%.1f,"
	       "\"wire_bytes_per_viewer_per_s\":%.0f,"
	       "\"message_bytes_per_viewer_per_s\":%.0f,\"events\":%ld,"
	       "\"checked\":%ld,\"bad\":%ld}", world ? "world" : "lab",
	       world ? opt.world : opt.lab, opened, closed, failed,
	       n ? v[0] : 0.0, n ? v[n / 2] : 0.0, n ? v[n - 1] : 0.0,
	       n ? bytes / n / window : 0.0, n ? payload / n / window : 0.0,
	       events, checked, badn);
}

static void usage(void)
{
	fprintf(stderr, "usage: wsload --port P [--world N] [--lab N] "
		"[--seconds S] [--warmup S] [--format json|compact] "
		"[--no-deflate] [--check K] [--stalled] [--pid PID]\n");
	exit(2);
}

int main(int argc, char **argv)
{
	static const struct option lo[] = {
		{ "port", 1, NULL, 'p' }, { "world", 1, NULL, 'w' },
		{ "lab", 1, NULL, 'l' }, { "seconds", 1, NULL, 's' },
		{ "warmup", 1, NULL, 'W' }, { "format", 1, NULL, 'f' },
		{ "no-deflate", 0, NULL, 'D' }, { "check", 1, NULL, 'c' },
		{ "stalled", 0, NULL, 'S' }, { "pid", 1, NULL, 'P' },
		{ NULL, 0, NULL, 0 },
	};
	int ch;
	while ((ch = getopt_long(argc, argv, "", lo, NULL)) != -1) {
		switch (ch) {
		case 'p': opt.port = atoi(optarg); break;
		case 'w': opt.world = atoi(optarg); break;
		case 'l': opt.lab = atoi(optarg); break;
		case 's': opt.seconds = atof(optarg); break;
		case 'W': opt.warmup = atof(optarg); break;
		case 'f':
			if (strcmp(optarg, "json") && strcmp(optarg, "compact"))
				usage();
			opt.compact = !strcmp(optarg, "compact");
			break;
		case 'D': opt.deflate = 0; break;
		case 'c': opt.check = atoi(optarg); break;
		case 'S': opt.stalled = 1; break;
		case 'P': opt.pid = atoi(optarg); break;
		default: usage();
		}
	}
	if (optind < argc || opt.port < 1 || opt.port > 65535 ||
	    opt.world < 0 || opt.lab < 0 || opt.world + opt.lab > 20000 ||
	    !(opt.seconds > 0 && opt.seconds <= 3600) ||
	    !(opt.warmup >= 0 && opt.warmup <= 600) || opt.check < 0)
		usage();
	/* a socket per viewer: as many descriptors as the hard limit lets */
	struct rlimit rl;
	if (!getrlimit(RLIMIT_NOFILE, &rl) && rl.rlim_cur < rl.rlim_max) {
		rl.rlim_cur = rl.rlim_max;
		setrlimit(RLIMIT_NOFILE, &rl);
	}
	ncl = opt.world + opt.lab;
	if (!getrlimit(RLIMIT_NOFILE, &rl) && rl.rlim_cur < (rlim_t)ncl + 64) {
		fprintf(stderr, "wsload: %d viewers need %d descriptors, the "
			"limit is %ld (ulimit -n)\n", ncl, ncl + 64,
			(long)rl.rlim_cur);
		return 1;
	}
	cl = calloc((size_t)ncl + 1, sizeof *cl);
	if (!cl)
		return 1;
	for (int i = 0; i < ncl; i++) {
		/* World and Lab viewers interleaved in proportion */
		cl[i].world = (long)(i + 1) * opt.world / ncl >
			      (long)i * opt.world / ncl;
	}
	for (int w = 0; w < 2; w++) {
		int k = 0;
		for (int i = 0; i < ncl && k < opt.check; i++)
			if (cl[i].world == w) {
				cl[i].check = 1;
				k++;
			}
	}
	lws_set_log_level(LLL_ERR, NULL);
	struct lws_context_creation_info info;
	memset(&info, 0, sizeof info);
	info.port = CONTEXT_PORT_NO_LISTEN;
	info.protocols = protocols;
	info.extensions = opt.deflate ? exts : NULL;
	info.fd_limit_per_thread = (unsigned)ncl + 64;
	struct lws_context *ctx = lws_create_context(&info);
	if (!ctx) {
		fprintf(stderr, "wsload: cannot make a libwebsockets context\n");
		return 1;
	}
	int stall = opt.stalled ? stall_open() : -1;
	double start = now_s(), deadline = start + 60 + ncl / 50.0;
	int next = 0;
	/* connect 50 at a time, until all are open or failed */
	for (;;) {
		int pending = 0;
		for (int i = 0; i < ncl; i++)
			pending += cl[i].state == 0 && i < next;
		if (next < ncl && pending < 50) {
			int to = next + 50 < ncl ? next + 50 : ncl;
			for (; next < to; next++) {
				struct client *c = &cl[next];
				struct lws_client_connect_info ci;
				memset(&ci, 0, sizeof ci);
				ci.context = ctx;
				ci.address = "127.0.0.1";
				ci.port = opt.port;
				ci.path = c->world
					? (opt.compact ? "/biosphere/stream?format=compact"
						       : "/biosphere/stream")
					: (opt.compact ? "/stream?format=compact"
						       : "/stream");
				ci.host = "127.0.0.1";
				ci.origin = "127.0.0.1";
				ci.protocol = NULL;
				ci.local_protocol_name = "oyk-load";
				ci.opaque_user_data = c;
				ci.pwsi = &c->wsi;
				if (!lws_client_connect_via_info(&ci))
					c->state = 3;
			}
		}
		if (next >= ncl && !pending)
			break;
		if (now_s() > deadline)
			break;
		lws_service(ctx, 0);
	}
	double opened_at = now_s();
	double w0 = opened_at + opt.warmup, w1 = w0 + opt.seconds;
	long t0 = 0, t1 = 0, rss = 0, rss_max = 0;
	struct rusage r0, r1;
	int started = 0;
	while (now_s() < w1) {
		if (!started && now_s() >= w0) {
			started = 1;
			in_window = 1;
			for (int i = 0; i < ncl; i++)
				cl[i].rx0 = tcp_rx(cl[i].state == 1 ? cl[i].wsi : NULL);
			if (opt.pid)
				proc_cpu(&t0, &rss);
			getrusage(RUSAGE_SELF, &r0);
		}
		lws_service(ctx, 0);
		static double last;
		if (opt.pid && now_s() - last >= 1) {
			long tk;
			last = now_s();
			if (!proc_cpu(&tk, &rss) && rss > rss_max)
				rss_max = rss;
		}
	}
	in_window = 0;
	for (int i = 0; i < ncl; i++)
		cl[i].rx1 = tcp_rx(cl[i].state == 1 ? cl[i].wsi : NULL);
	if (opt.pid && proc_cpu(&t1, &rss) == 0 && rss > rss_max)
		rss_max = rss;
	getrusage(RUSAGE_SELF, &r1);
	double window = opt.seconds;
	double hz = (double)sysconf(_SC_CLK_TCK);
	double self = (r1.ru_utime.tv_sec - r0.ru_utime.tv_sec) +
		      (r1.ru_utime.tv_usec - r0.ru_utime.tv_usec) / 1e6 +
		      (r1.ru_stime.tv_sec - r0.ru_stime.tv_sec) +
		      (r1.ru_stime.tv_usec - r0.ru_stime.tv_usec) / 1e6;
	/* the stalled client: still connected, or let go by the server */
	int stall_state = -1;
	if (stall >= 0) {
		char b[1];
		ssize_t k = recv(stall, b, 1, MSG_DONTWAIT | MSG_PEEK);
		stall_state = k == 0 ? 0 : 1; /* 0: closed by the server */
		close(stall);
	}
	double *v = calloc((size_t)ncl + 1, sizeof *v);
	if (!v)
		return 1;
	printf("{\"format\":\"%s\",\"offered_deflate\":%s,\"seconds\":%.1f,"
	       "\"connect_seconds\":%.2f,", opt.compact ? "compact" : "json",
	       opt.deflate ? "true" : "false", window, opened_at - start);
	report(1, window, v);
	printf(",");
	report(0, window, v);
	printf(",\"stalled\":%s,", opt.stalled ? stall_state < 0 ? "\"refused\""
	       : stall_state ? "\"connected\"" : "\"closed by the server\""
	       : "null");
	if (opt.pid)
		printf("\"server\":{\"cpu_share\":%.3f,\"rss_kb\":%ld,"
		       "\"rss_kb_max\":%ld},", (t1 - t0) / hz / window, rss,
		       rss_max);
	printf("\"load_cpu_share\":%.3f,\"first_bad\":", self / window);
	json_t *fb = json_string(first_bad);
	char *fbs = json_dumps(fb, JSON_ENCODE_ANY);
	printf("%s}\n", fbs ? fbs : "\"\"");
	free(fbs);
	json_decref(fb);
	int failed = 0;
	for (int i = 0; i < ncl; i++)
		failed |= cl[i].state != 1 || cl[i].bad;
	for (int i = 0; i < ncl; i++) {
		free(cl[i].msg);
		json_decref(cl[i].roster);
	}
	lws_context_destroy(ctx);
	free(cl);
	free(v);
	return failed;
}
