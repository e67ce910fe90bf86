/* server: where a uri leads under the web root, MIME types, and a server
 * on a local port answering raw HTTP (REST, control, pages, a stream). */
#include <arpa/inet.h>
#include <errno.h>
#include <limits.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <stdatomic.h>
#include <strings.h>
#include <dirent.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <sqlite3.h>

#include "helpers.h"
#include "site/siteint.h"

static char dir[64];          /* the temp dir */
static char root[PATH_MAX];   /* dir/web, resolved */

static void put(const char *rel, const char *text)
{
	char p[PATH_MAX];
	snprintf(p, sizeof p, "%s/%s", dir, rel);
	FILE *f = fopen(p, "w");
	assert_non_null(f);
	fputs(text, f);
	fclose(f);
}

static void link_to(const char *target, const char *rel)
{
	char p[PATH_MAX];
	snprintf(p, sizeof p, "%s/%s", dir, rel);
	assert_int_equal(symlink(target, p), 0);
}

static int setup(void **state)
{
	(void)state;
	snprintf(dir, sizeof dir, "/tmp/oyk-test-serve-XXXXXX");
	assert_non_null(mkdtemp(dir));
	char p[PATH_MAX];
	snprintf(p, sizeof p, "%s/web", dir);
	assert_int_equal(mkdir(p, 0755), 0);
	snprintf(p, sizeof p, "%s/web/sub", dir);
	assert_int_equal(mkdir(p, 0755), 0);
	snprintf(p, sizeof p, "%s/web2", dir);
	assert_int_equal(mkdir(p, 0755), 0);
	put("web/index.html", "<!doctype html><title>oyk</title>\n");
	put("web/lab.html", "<!doctype html><title>lab</title>\n");
	put("web/a.mjs", "export const a = 1;\n");
	put("web/b.json", "{\"b\":2}\n");
	put("web/c.svg", "<svg xmlns=\"http://www.w3.org/2000/svg\"/>\n");
	put("web/d.woff2", "wOF2");
	put("web/.hidden", "secret\n");
	put("web/sub/e.txt", "e\n");
	put("web/sub/.env", "secret\n");
	put("web2/secret.txt", "secret\n");
	put("outside.txt", "secret\n");
	link_to("/etc/passwd", "web/out");
	link_to("../outside.txt", "web/out2");
	link_to("../web2/secret.txt", "web/sib"); /* root is a prefix of web2 */
	link_to("/etc", "web/outdir");
	link_to("a.mjs", "web/in");
	link_to("sub", "web/subl");
	snprintf(p, sizeof p, "%s/web", dir);
	assert_non_null(realpath(p, root));
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	char cmd[128];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	return system(cmd);
}

/* ---- static_resolve, mime_type ---- */

static void resolves_to(const char *uri, const char *rel)
{
	char out[PATH_MAX] = "", want[PATH_MAX + 64];
	int status = oyk_static_resolve(root, uri, out, sizeof out);
	if (status != 200)
		fail_msg("'%s' gave %d, expected 200", uri, status);
	snprintf(want, sizeof want, "%s/%s", root, rel);
	assert_string_equal(out, want);
}

static void refused(const char *uri, int want)
{
	char out[PATH_MAX] = "";
	int status = oyk_static_resolve(root, uri, out, sizeof out);
	if (status != want)
		fail_msg("'%s' gave %d (%s), expected %d", uri, status, out, want);
}

static void pages_and_files(void **state)
{
	(void)state;
	resolves_to("/", "index.html");
	resolves_to("/lab", "lab.html");
	resolves_to("/index.html", "index.html");
	resolves_to("/lab.html", "lab.html");
	resolves_to("/a.mjs", "a.mjs");
	resolves_to("/b.json", "b.json");
	resolves_to("/c.svg", "c.svg");
	resolves_to("/d.woff2", "d.woff2");
	resolves_to("/sub/e.txt", "sub/e.txt");
	/* links that stay inside: the file they lead to */
	resolves_to("/in", "a.mjs");
	resolves_to("/subl/e.txt", "sub/e.txt");
	/* pages whose file is missing */
	refused("/world", 404);
	refused("/docs", 404);
	refused("/dataset", 404);
	refused("/missing.html", 404);
	refused("/LAB", 404);
	refused("/lab/", 404);
	/* the answer does not fit */
	char small[8];
	assert_int_equal(oyk_static_resolve(root, "/a.mjs", small, sizeof small),
			 404);
}

static void no_way_out(void **state)
{
	(void)state;
	static const char *const bad[] = {
		"/sub", "/sub/", "/subl", "/../x", "/..", "/a/../b",
		"/sub/../a.mjs", "/%2e%2e/x", "/%2E%2E/x", "/a%2emjs", "/.hidden",
		"/sub/.env", "/.", "/./a.mjs", "//etc/passwd",
		"/sub//e.txt", "/out", "/out2", "/sib", "/outdir/passwd",
		"/outdir", "/a.mjs\\", "/sub\\e.txt", "/a\x01.mjs", "/a.mjs\x7f",
		"/a.mjs/",
	};
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++)
		refused(bad[i], 404);
	refused("a.mjs", 400);
	refused("", 400);
	refused("../etc/passwd", 400);
	refused("*", 400);
	refused("http://x/a.mjs", 400);
}

static void mime_types(void **state)
{
	(void)state;
	static const char *const m[][2] = {
		{ "index.html", "text/html; charset=utf-8" },
		{ "/x/INDEX.HTML", "text/html; charset=utf-8" },
		{ "a.js", "text/javascript; charset=utf-8" },
		{ "a.mjs", "text/javascript; charset=utf-8" },
		{ "s.css", "text/css; charset=utf-8" },
		{ "b.json", "application/json" },
		{ "b.jsonl", "application/jsonl" },
		{ "c.svg", "image/svg+xml" },
		{ "p.png", "image/png" },
		{ "j.jpg", "image/jpeg" },
		{ "f.ico", "image/x-icon" },
		{ "d.woff2", "font/woff2" },
		{ "d.woff", "font/woff" },
		{ "t.txt", "text/plain; charset=utf-8" },
		{ "m.js.map", "application/json" },
		{ "w.wasm", "application/wasm" },
		{ "x.parquet", "application/vnd.apache.parquet" },
		{ "x.csv", "text/csv; charset=utf-8" },
		{ "v.mp4", "video/mp4" },
		{ "archive.tar.gz", "application/octet-stream" },
		{ "README", "application/octet-stream" },
		{ "/dir.d/file", "application/octet-stream" },
		{ "x.", "application/octet-stream" },
		{ "x.htmlx", "application/octet-stream" },
		{ "", "application/octet-stream" },
	};
	for (size_t i = 0; i < sizeof m / sizeof *m; i++)
		assert_string_equal(oyk_mime_type(m[i][0]), m[i][1]);
}

/* ---- a server ---- */

struct srv {
	struct oyk_server *s;
	struct oyk_hub *hub;
	struct oyk_api *api;
	pthread_t thread;
	volatile int stop;
	int port;
	atomic_int pauses[8];
	atomic_int n_pauses;
	atomic_int pause_rc;
	atomic_int live_calls;
};

static void live(void *ctx, struct oyk_live *out)
{
	struct srv *v = ctx;
	atomic_fetch_add(&v->live_calls, 1);
	memset(out, 0, sizeof *out);
	out->biosphere_active = 1;
	out->biosphere_uptime = 12.5;
	out->residents_count = 3;
}

static int pause_cb(void *ctx, int paused)
{
	struct srv *v = ctx;
	int k = atomic_fetch_add(&v->n_pauses, 1);
	if (k < 8)
		atomic_store(&v->pauses[k], paused);
	return atomic_load(&v->pause_rc);
}

static void *serve(void *arg)
{
	struct srv *v = arg;
	return (void *)(intptr_t)oyk_server_run(v->s);
}

/* REST's share per client for the next server_on (0: the defaults). */
static double rest_rate;
static int rest_burst;
static int readers;        /* 0: the default */
static double query_delay; /* a slow query */

/* A server over the record db (NULL: one that does not exist), closing
 * clients idle for idle seconds (0: the default). */
static struct srv *server_on(const char *token, const char *db, int idle)
{
	struct srv *v = calloc(1, sizeof *v);
	assert_non_null(v);
	v->hub = oyk_hub_new(OYK_STREAMS, oyk_server_headroom());
	char missing[128];
	snprintf(missing, sizeof missing, "%s/missing.db", dir);
	v->api = oyk_api_new(db ? db : missing);
	assert_non_null(v->hub);
	assert_non_null(v->api);
	struct oyk_serve_opts o = {
		.host = "127.0.0.1", .web_dir = root, .admin_token = token,
		.hub = v->hub, .api = v->api, .live = live, .pause = pause_cb,
		.ctx = NULL, .stop = &v->stop, .idle_timeout = idle,
		.rest_rate = rest_rate, .rest_burst = rest_burst,
		.readers = readers, .query_delay = query_delay,
	};
	char err[300] = "";
	int base = 18000 + (int)(getpid() % 1000);
	for (int i = 0; i < 40 && !v->s; i++) {
		o.port = base + (i * 37) % 1000;
		v->s = oyk_server_new(&o, err, sizeof err);
	}
	if (!v->s)
		fail_msg("oyk_server_new: %s", err);
	v->port = o.port;
	oyk_server_set_ctx(v->s, v);
	assert_int_equal(pthread_create(&v->thread, NULL, serve, v), 0);
	return v;
}

static struct srv *server_up(const char *token)
{
	return server_on(token, NULL, 0);
}

static void server_down(struct srv *v)
{
	__atomic_store_n(&v->stop, 1, __ATOMIC_RELEASE);
	oyk_server_wake(v->s);
	void *rc;
	pthread_join(v->thread, &rc);
	assert_int_equal((intptr_t)rc, 0);
	oyk_server_free(v->s);
	oyk_api_free(v->api);
	oyk_hub_free(v->hub);
	free(v);
}

/* ---- a raw client ---- */

struct conn {
	int fd;
	char buf[1 << 16];
	size_t len;
};

/* Connect; with rcvbuf non-zero, a receive buffer of about that size
 * (so that a client that does not read holds little). */
static void dial_buf(struct conn *c, int port, int rcvbuf)
{
	c->len = 0;
	c->buf[0] = '\0';
	c->fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	assert_true(c->fd >= 0);
	if (rcvbuf)
		assert_int_equal(setsockopt(c->fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf,
					    sizeof rcvbuf), 0);
	struct sockaddr_in a = { .sin_family = AF_INET,
				 .sin_port = htons((uint16_t)port) };
	a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	assert_int_equal(connect(c->fd, (struct sockaddr *)&a, sizeof a), 0);
}

static void dial(struct conn *c, int port)
{
	dial_buf(c, port, 0);
}

static void send_all(struct conn *c, const char *data, size_t n)
{
	while (n > 0) {
		ssize_t k = send(c->fd, data, n, MSG_NOSIGNAL);
		assert_true(k > 0);
		data += k;
		n -= (size_t)k;
	}
}

/* Read more into c->buf within timeout seconds; 0 at the end or on
 * time out. */
static int fill(struct conn *c, double timeout)
{
	struct pollfd p = { c->fd, POLLIN, 0 };
	if (c->len >= sizeof c->buf - 1 || poll(&p, 1, (int)(timeout * 1000)) <= 0)
		return 0;
	ssize_t k = recv(c->fd, c->buf + c->len, sizeof c->buf - 1 - c->len, 0);
	if (k <= 0)
		return 0;
	c->len += (size_t)k;
	c->buf[c->len] = '\0';
	return 1;
}

struct resp {
	int status;
	char head[8192]; /* status line and headers */
	char *body;      /* NUL-terminated */
	size_t body_len;
};

/* The value of header name (case-insensitive), or NULL. */
static const char *header(const struct resp *r, const char *name)
{
	static char value[512];
	size_t n = strlen(name);
	for (const char *p = strstr(r->head, "\r\n"); p; p = strstr(p + 2, "\r\n")) {
		if (!strncasecmp(p + 2, name, n) && p[2 + n] == ':') {
			const char *v = p + 3 + n, *e = strstr(v, "\r\n");
			while (*v == ' ')
				v++;
			snprintf(value, sizeof value, "%.*s",
				 (int)(e ? e - v : (long)strlen(v)), v);
			return value;
		}
	}
	return NULL;
}

/* Read one response on c: headers, then the body by its length. */
static void read_response(struct conn *c, struct resp *r, int head_only)
{
	memset(r, 0, sizeof *r);
	char *end;
	while (!(end = strstr(c->buf, "\r\n\r\n")))
		if (!fill(c, 3.0))
			fail_msg("no complete response: '%s'", c->buf);
	size_t hl = (size_t)(end - c->buf) + 2;
	assert_true(hl < sizeof r->head);
	memcpy(r->head, c->buf, hl);
	r->head[hl] = '\0';
	assert_int_equal(sscanf(r->head, "HTTP/1.%*d %d", &r->status), 1);
	size_t start = hl + 2, want = 0;
	const char *cl = header(r, "content-length");
	if (cl)
		want = (size_t)strtoul(cl, NULL, 10);
	if (head_only)
		want = 0;
	while (c->len - start < want)
		if (!fill(c, 3.0))
			fail_msg("short body: %zu of %zu", c->len - start, want);
	r->body = malloc(want + 1);
	memcpy(r->body, c->buf + start, want);
	r->body[want] = '\0';
	r->body_len = want;
	memmove(c->buf, c->buf + start + want, c->len - start - want);
	c->len -= start + want;
	c->buf[c->len] = '\0';
}

/* One request on a connection of its own. */
static void request(struct srv *v, const char *method, const char *target,
		    const char *extra, const char *body, struct resp *r)
{
	struct conn *c = malloc(sizeof *c);
	dial(c, v->port);
	char req[2048];
	int n = snprintf(req, sizeof req,
			 "%s %s HTTP/1.1\r\nHost: 127.0.0.1\r\n"
			 "Connection: close\r\n%s\r\n%s",
			 method, target, extra ? extra : "", body ? body : "");
	send_all(c, req, (size_t)n);
	read_response(c, r, !strcmp(method, "HEAD"));
	close(c->fd);
	free(c);
}

static void resp_free(struct resp *r)
{
	free(r->body);
	r->body = NULL;
}

static void expect(const struct resp *r, int status)
{
	if (r->status != status)
		fail_msg("status %d, expected %d:\n%s\n%s", r->status, status,
			 r->head, r->body);
}

static void has_header(const struct resp *r, const char *name,
		       const char *value)
{
	const char *h = header(r, name);
	if (!h || strcmp(h, value))
		fail_msg("header %s is '%s', expected '%s':\n%s", name,
			 h ? h : "(none)", value, r->head);
}

static json_t *json_body(const struct resp *r)
{
	json_error_t je;
	json_t *v = json_loadb(r->body, r->body_len, 0, &je);
	if (!v)
		fail_msg("not JSON (%s): '%s'", je.text, r->body);
	return v;
}

static void json_error_body(const struct resp *r)
{
	json_t *v = json_body(r);
	assert_true(json_is_string(json_object_get(v, "error")));
	json_decref(v);
}

static void rest_over_http(void **state)
{
	(void)state;
	struct srv *v = server_up(NULL);
	struct resp r;
	request(v, "GET", "/api/stats", NULL, NULL, &r);
	expect(&r, 200);
	has_header(&r, "cache-control", "no-store");
	has_header(&r, "access-control-allow-origin", "*");
	has_header(&r, "content-type", "application/json");
	json_t *j = json_body(&r);
	assert_int_equal(json_integer_value(json_object_get(j, "residents_count")),
			 3);
	assert_true(json_real_value(json_object_get(j, "biosphere_uptime")) ==
		    12.5);
	assert_true(json_is_true(json_object_get(j, "biosphere_active")));
	assert_int_equal(json_integer_value(
				 json_object_get(j, "morphologies_catalogued")), 0);
	json_decref(j);
	size_t len = r.body_len;
	resp_free(&r);
	assert_true(atomic_load(&v->live_calls) >= 1);

	/* HEAD: the same headers, no body */
	request(v, "HEAD", "/api/stats", NULL, NULL, &r);
	expect(&r, 200);
	char cl[32];
	snprintf(cl, sizeof cl, "%zu", len);
	has_header(&r, "content-length", cl);
	resp_free(&r);

	request(v, "DELETE", "/api/stats", NULL, NULL, &r);
	expect(&r, 405);
	has_header(&r, "allow", "GET, HEAD, OPTIONS");
	json_error_body(&r);
	resp_free(&r);
	request(v, "POST", "/api/stats", "Content-Length: 0\r\n", NULL, &r);
	expect(&r, 405);
	resp_free(&r);

	request(v, "GET", "/api/nope", NULL, NULL, &r);
	expect(&r, 404);
	has_header(&r, "cache-control", "no-store");
	json_error_body(&r);
	resp_free(&r);
	request(v, "DELETE", "/api/nope", NULL, NULL, &r);
	expect(&r, 404);
	resp_free(&r);
	request(v, "GET", "/api/genome/", NULL, NULL, &r);
	expect(&r, 400);
	json_error_body(&r);
	resp_free(&r);
	request(v, "GET", "/api/genome/0123456789abcdef0123456789abcdef", NULL,
		NULL, &r);
	expect(&r, 404);
	resp_free(&r);

	/* the query reaches the api, all of its arguments */
	request(v, "GET", "/api/generations?run=0", NULL, NULL, &r);
	expect(&r, 400);
	resp_free(&r);
	request(v, "GET", "/api/generations?from=0&run=1", NULL, NULL, &r);
	expect(&r, 404);
	resp_free(&r);
	request(v, "GET", "/api/generations?from=0&limit=5", NULL, NULL, &r);
	expect(&r, 200);
	assert_string_equal(r.body, "{\"run_id\":null,\"last_generation\":null,"
				    "\"generations\":[]}");
	resp_free(&r);

	request(v, "OPTIONS", "/api/stats", NULL, NULL, &r);
	expect(&r, 204);
	has_header(&r, "access-control-allow-origin", "*");
	has_header(&r, "access-control-allow-methods", "GET, HEAD, OPTIONS");
	resp_free(&r);

	/* control without a configured token */
	request(v, "POST", "/api/run/pause", "Content-Length: 0\r\n", NULL, &r);
	expect(&r, 403);
	json_error_body(&r);
	resp_free(&r);
	request(v, "POST", "/api/run/resume",
		"Authorization: Bearer anything\r\nContent-Length: 0\r\n", NULL,
		&r);
	expect(&r, 403);
	resp_free(&r);
	request(v, "GET", "/api/run/pause", NULL, NULL, &r);
	expect(&r, 405);
	has_header(&r, "allow", "POST, OPTIONS");
	resp_free(&r);
	request(v, "OPTIONS", "/api/run/pause", NULL, NULL, &r);
	expect(&r, 204);
	has_header(&r, "access-control-allow-methods", "POST, OPTIONS");
	resp_free(&r);
	assert_int_equal(atomic_load(&v->n_pauses), 0);

	/* two requests on one kept-alive connection */
	struct conn *c = malloc(sizeof *c);
	dial(c, v->port);
	const char two[] = "GET /api/run HTTP/1.1\r\nHost: x\r\n\r\n"
			   "GET /api/biosphere HTTP/1.1\r\nHost: x\r\n\r\n";
	send_all(c, two, sizeof two - 1);
	read_response(c, &r, 0);
	expect(&r, 200);
	j = json_body(&r);
	assert_true(json_is_null(json_object_get(j, "run_id")));
	json_decref(j);
	resp_free(&r);
	read_response(c, &r, 0);
	expect(&r, 200);
	j = json_body(&r);
	assert_int_equal(json_integer_value(json_object_get(j, "residents_count")),
			 3);
	json_decref(j);
	resp_free(&r);
	close(c->fd);
	free(c);
	server_down(v);
}

static void pages_over_http(void **state)
{
	(void)state;
	struct srv *v = server_up(NULL);
	struct resp r;
	request(v, "GET", "/", NULL, NULL, &r);
	expect(&r, 200);
	assert_string_equal(r.body, "<!doctype html><title>oyk</title>\n");
	has_header(&r, "content-type", "text/html; charset=utf-8");
	resp_free(&r);
	request(v, "GET", "/lab", NULL, NULL, &r);
	expect(&r, 200);
	assert_string_equal(r.body, "<!doctype html><title>lab</title>\n");
	resp_free(&r);
	request(v, "GET", "/a.mjs", NULL, NULL, &r);
	expect(&r, 200);
	has_header(&r, "content-type", "text/javascript; charset=utf-8");
	assert_string_equal(r.body, "export const a = 1;\n");
	resp_free(&r);
	static const char *const missing[] = { "/sub", "/.hidden", "/out",
					       "/nothing.html", "/world" };
	for (size_t i = 0; i < sizeof missing / sizeof *missing; i++) {
		request(v, "GET", missing[i], NULL, NULL, &r);
		expect(&r, 404);
		resp_free(&r);
	}
	request(v, "POST", "/", "Content-Length: 0\r\n", NULL, &r);
	expect(&r, 405);
	has_header(&r, "allow", "GET, HEAD");
	resp_free(&r);
	server_down(v);
}

static void control_with_a_token(void **state)
{
	(void)state;
	struct srv *v = server_up("s3cret-token");
	struct resp r;
	const char *right = "Authorization: Bearer s3cret-token\r\n"
			    "Content-Length: 0\r\n";
	request(v, "POST", "/api/run/pause", right, NULL, &r);
	expect(&r, 200);
	assert_string_equal(r.body, "{\"paused\":true}");
	has_header(&r, "cache-control", "no-store");
	resp_free(&r);
	assert_int_equal(atomic_load(&v->n_pauses), 1);
	assert_int_equal(atomic_load(&v->pauses[0]), 1);
	request(v, "POST", "/api/run/resume", right, NULL, &r);
	expect(&r, 200);
	assert_string_equal(r.body, "{\"paused\":false}");
	resp_free(&r);
	assert_int_equal(atomic_load(&v->n_pauses), 2);
	assert_int_equal(atomic_load(&v->pauses[1]), 0);
	/* with a body: answered once it is in */
	request(v, "POST", "/api/run/pause",
		"Authorization: Bearer s3cret-token\r\nContent-Length: 2\r\n",
		"{}", &r);
	expect(&r, 200);
	assert_string_equal(r.body, "{\"paused\":true}");
	resp_free(&r);
	assert_int_equal(atomic_load(&v->n_pauses), 3);
	request(v, "POST", "/api/run/pause",
		"Authorization: Bearer s3cret-token\r\nContent-Length: 5000\r\n",
		NULL, &r);
	expect(&r, 413);
	resp_free(&r);
	/* the state cannot be recorded */
	atomic_store(&v->pause_rc, -1);
	request(v, "POST", "/api/run/pause", right, NULL, &r);
	expect(&r, 500);
	json_error_body(&r);
	resp_free(&r);
	assert_int_equal(atomic_load(&v->n_pauses), 4);
	/* wrong ones: 401, five of them (a missing header is not a guess),
	 * then this address is refused for the minute, the right one too */
	static const char *const wrong[] = {
		"Content-Length: 0\r\n",
		"Authorization: Bearer nope\r\nContent-Length: 0\r\n",
		"Authorization: Bearer s3cret-token-x\r\nContent-Length: 0\r\n",
		"Authorization: Bearer s3cret-toke\r\nContent-Length: 0\r\n",
		"Authorization: Basic s3cret-token\r\nContent-Length: 0\r\n",
		"Authorization: s3cret-token\r\nContent-Length: 0\r\n",
	};
	for (size_t i = 0; i < sizeof wrong / sizeof *wrong; i++) {
		request(v, "POST", "/api/run/pause", wrong[i], NULL, &r);
		expect(&r, 401);
		has_header(&r, "www-authenticate", "Bearer");
		has_header(&r, "access-control-allow-origin", "*");
		json_error_body(&r);
		resp_free(&r);
	}
	request(v, "POST", "/api/run/pause", wrong[1], NULL, &r);
	expect(&r, 429);
	json_error_body(&r);
	resp_free(&r);
	request(v, "POST", "/api/run/pause", right, NULL, &r);
	expect(&r, 429);
	assert_non_null(header(&r, "retry-after"));
	resp_free(&r);
	assert_int_equal(atomic_load(&v->n_pauses), 4);
	server_down(v);
}

/* Read one unmasked server frame: its opcode and payload (freed by the
 * caller). */
static char *ws_frame(struct conn *c, int *opcode, size_t *len)
{
	while (c->len < 2)
		if (!fill(c, 3.0))
			fail_msg("no frame");
	unsigned char *b = (unsigned char *)c->buf;
	size_t n = b[1] & 0x7f, hl = 2;
	assert_int_equal(b[1] & 0x80, 0); /* servers do not mask */
	if (n == 126) {
		while (c->len < 4)
			assert_true(fill(c, 3.0));
		n = (size_t)b[2] << 8 | b[3];
		hl = 4;
	}
	assert_true(n != 127);
	while (c->len < hl + n)
		if (!fill(c, 3.0))
			fail_msg("short frame");
	*opcode = b[0] & 0x0f;
	assert_true(b[0] & 0x80); /* FIN */
	char *out = malloc(n + 1);
	memcpy(out, c->buf + hl, n);
	out[n] = '\0';
	*len = n;
	memmove(c->buf, c->buf + hl + n, c->len - hl - n);
	c->len -= hl + n;
	c->buf[c->len] = '\0';
	return out;
}

static void expect_text(struct conn *c, const char *text)
{
	int op;
	size_t n;
	char *got = ws_frame(c, &op, &n);
	assert_int_equal(op, 1);
	assert_int_equal(n, strlen(text));
	assert_string_equal(got, text);
	free(got);
}

static const char upgrade[] =
	"Host: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
	"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
	"Sec-WebSocket-Version: 13\r\n\r\n";

/* Dial port and upgrade to the WebSocket at path: 101, its accept the
 * one RFC 6455 gives for the sample key. */
static void ws_open(struct conn *c, int port, const char *path)
{
	dial(c, port);
	char req[512];
	int n = snprintf(req, sizeof req, "GET %s HTTP/1.1\r\n%s", path,
			 upgrade);
	send_all(c, req, (size_t)n);
	struct resp r;
	read_response(c, &r, 1);
	expect(&r, 101);
	has_header(&r, "sec-websocket-accept", "s3pPLMBiTxaQ9kYGzzhZRbK+xOo=");
	resp_free(&r);
}

static void streams_over_websocket(void **state)
{
	(void)state;
	struct srv *v = server_up(NULL);
	const char frame[] = "{\"t\":1}";
	assert_int_equal(oyk_hub_publish(v->hub, OYK_STREAM_LAB, 0, frame,
					 strlen(frame)), 0);
	assert_int_equal(oyk_hub_publish(v->hub, OYK_STREAM_LAB, 1, "old",
					 3), 0);
	struct conn *c = malloc(sizeof *c);
	ws_open(c, v->port, "/stream");
	expect_text(c, frame); /* the latest frame; the old event not */
	assert_int_equal(oyk_hub_publish(v->hub, OYK_STREAM_WORLD, 1, "world",
					 5), 0);
	assert_int_equal(oyk_hub_publish(v->hub, OYK_STREAM_LAB, 1, "new", 3),
			 0);
	oyk_server_wake(v->s);
	expect_text(c, "new"); /* and not the World's */
	/* a long one (16-bit length) */
	char big[3000];
	memset(big, 'x', sizeof big - 1);
	big[sizeof big - 1] = '\0';
	assert_int_equal(oyk_hub_publish(v->hub, OYK_STREAM_LAB, 1, big,
					 strlen(big)), 0);
	oyk_server_wake(v->s);
	expect_text(c, big);
	close(c->fd);

	/* no such stream: no handshake */
	dial(c, v->port);
	char req[512];
	int n = snprintf(req, sizeof req, "GET /nope HTTP/1.1\r\n%s", upgrade);
	send_all(c, req, (size_t)n);
	while (fill(c, 2.0))
		;
	assert_null(strstr(c->buf, " 101 "));
	close(c->fd);
	free(c);
	server_down(v);
}

/* ---- the dataset over http ---- */

/* A record of n genomes in one run, its writer left open. */
static struct oyk_db *record_of(const char *file, int n)
{
	char err[600];
	struct oyk_db *db = oyk_db_open(file, 0, err, sizeof err);
	assert_non_null(db);
	struct oyk_rng r;
	oyk_rng_seed(&r, 5);
	assert_int_equal(oyk_db_run_create(db, 5, 0, 15.0, 0, 0.0, err, sizeof err),
			 1);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	for (int i = 0; i < n; i++) {
		struct oyk_genome g;
		struct oyk_lineage l;
		assert_int_equal(oyk_genome_random(&g, &r, 0, &r, err, sizeof err),
				 0);
		g.has_fitness = 1;
		g.fitness = i * 0.25;
		snprintf(l.root_id, sizeof l.root_id, "%s", g.id);
		oyk_lineage_label(l.label, 0, g.id);
		l.born_generation = 0;
		assert_int_equal(oyk_db_genome_insert(db, 1, &g, &l, 1.0, err,
						      sizeof err), 0);
	}
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	return db;
}

/* The export as the library makes it, for comparison. */
static void export_direct(const char *file, enum oyk_export_table t,
			  enum oyk_export_format f, struct oyk_buf *out)
{
	char err[600];
	struct oyk_db *db = oyk_db_open(file, OYK_DB_READONLY, err, sizeof err);
	assert_non_null(db);
	struct oyk_export_filter none = { 0 };
	struct oyk_export *e = oyk_export_new(db, t, f, &none, err, sizeof err);
	assert_non_null(e);
	int rc;
	while ((rc = oyk_export_next(e, out, err, sizeof err)) == 1)
		;
	assert_int_equal(rc, 0);
	oyk_export_free(e);
	oyk_db_close(db);
}

/* Take n bytes of what c has read (reading more as needed) into out. */
static void take(struct conn *c, size_t n, struct oyk_buf *out)
{
	while (n > 0) {
		if (!c->len && !fill(c, 5.0))
			fail_msg("the connection ended %zu bytes short", n);
		size_t k = c->len < n ? c->len : n;
		if (out)
			oyk_buf_append(out, c->buf, k);
		memmove(c->buf, c->buf + k, c->len - k);
		c->len -= k;
		c->buf[c->len] = '\0';
		n -= k;
	}
}

/* Read a chunked body into out; its largest chunk into *biggest. */
static void read_chunked(struct conn *c, struct oyk_buf *out, size_t *biggest)
{
	*biggest = 0;
	for (;;) {
		char *eol;
		while (!(eol = strstr(c->buf, "\r\n")))
			if (!fill(c, 5.0))
				fail_msg("no chunk size line: '%.40s'", c->buf);
		char *end;
		size_t n = strtoul(c->buf, &end, 16);
		assert_true(end == eol && end > c->buf);
		take(c, (size_t)(eol - c->buf) + 2, NULL);
		if (n > *biggest)
			*biggest = n;
		if (!n)
			break;
		take(c, n, out);
		struct oyk_buf crlf = OYK_BUF_INIT;
		take(c, 2, &crlf);
		assert_string_equal(crlf.data, "\r\n");
		oyk_buf_free(&crlf);
	}
	struct oyk_buf crlf = OYK_BUF_INIT;
	take(c, 2, &crlf); /* no trailers */
	assert_string_equal(crlf.data, "\r\n");
	oyk_buf_free(&crlf);
}

/* Headers only (the body, if any, stays in c). */
static void read_head(struct conn *c, struct resp *r)
{
	memset(r, 0, sizeof *r);
	char *end;
	while (!(end = strstr(c->buf, "\r\n\r\n")))
		if (!fill(c, 5.0))
			fail_msg("no complete response: '%s'", c->buf);
	size_t hl = (size_t)(end - c->buf) + 2;
	assert_true(hl < sizeof r->head);
	memcpy(r->head, c->buf, hl);
	r->head[hl] = '\0';
	assert_int_equal(sscanf(r->head, "HTTP/1.%*d %d", &r->status), 1);
	take(c, hl + 2, NULL);
}

/* 1 while a reader holds a snapshot of the WAL (a checkpoint cannot
 * truncate it). */
static int snapshot_held(const char *file)
{
	sqlite3 *h;
	assert_int_equal(sqlite3_open(file, &h), SQLITE_OK);
	sqlite3_stmt *st;
	assert_int_equal(sqlite3_prepare_v2(h, "PRAGMA wal_checkpoint(TRUNCATE)",
					    -1, &st, NULL), SQLITE_OK);
	assert_int_equal(sqlite3_step(st), SQLITE_ROW);
	int busy = sqlite3_column_int(st, 0);
	sqlite3_finalize(st);
	sqlite3_close(h);
	return busy;
}

static int held_within(const char *file, int want, double secs)
{
	for (int i = 0; i < secs * 20; i++) {
		if (snapshot_held(file) == want)
			return 1;
		usleep(50000);
	}
	return 0;
}

/* A commit, so that the WAL holds frames a reader's snapshot pins. */
static void touch(struct oyk_db *db)
{
	char err[600];
	assert_int_equal(oyk_db_run_create(db, 9, 0, 15.0, 0, 0.0, err, sizeof err)
			 > 0, 1);
}

static void exports_over_http(void **state)
{
	(void)state;
	char file[128];
	snprintf(file, sizeof file, "%s/exports.db", dir);
	enum { N = 3000 };
	struct oyk_db *db = record_of(file, N);
	struct srv *v = server_on(NULL, file, 2);
	struct oyk_buf want = OYK_BUF_INIT, got = OYK_BUF_INIT;
	export_direct(file, OYK_TABLE_GENOMES, OYK_FORMAT_JSONL, &want);
	int lines = 0;
	for (size_t i = 0; i < want.len; i++)
		lines += want.data[i] == '\n';
	assert_int_equal(lines, N);
	assert_true(want.len > 8 << 20); /* more than sockets hold */

	/* HTTP/1.1: chunked, at most 64 kB a chunk, and the connection
	 * serves the next request */
	struct conn *c = malloc(sizeof *c);
	dial(c, v->port);
	const char two[] = "GET /api/dataset/exports?table=genomes&format=jsonl "
			   "HTTP/1.1\r\nHost: x\r\n\r\n"
			   "GET /api/dataset/genomes?limit=2&fitness=0.5%3A1 "
			   "HTTP/1.1\r\nHost: x\r\n\r\n";
	send_all(c, two, sizeof two - 1);
	struct resp r;
	read_head(c, &r);
	expect(&r, 200);
	has_header(&r, "content-type", "application/jsonl");
	has_header(&r, "content-disposition",
		   "attachment; filename=\"oyk-genomes.jsonl\"");
	has_header(&r, "cache-control", "no-store");
	has_header(&r, "access-control-allow-origin", "*");
	has_header(&r, "transfer-encoding", "chunked");
	assert_null(header(&r, "content-length"));
	size_t biggest;
	read_chunked(c, &got, &biggest);
	assert_true(biggest > 0 && biggest <= 65536);
	assert_int_equal(got.len, want.len);
	assert_memory_equal(got.data, want.data, want.len);
	read_response(c, &r, 0);
	expect(&r, 200);
	json_t *j = json_body(&r);
	json_t *list = json_object_get(j, "genomes");
	assert_int_equal(json_array_size(list), 2); /* fitness 0.5 and 0.75 */
	assert_true(json_real_value(json_object_get(json_array_get(list, 1),
						    "fitness")) == 0.75);
	assert_string_equal(json_string_value(json_object_get(j, "next_cursor")),
			    "4");
	json_decref(j);
	resp_free(&r);
	close(c->fd);

	/* HTTP/1.0: the same bytes, up to the close */
	oyk_buf_reset(&got);
	dial(c, v->port);
	const char old[] = "GET /api/dataset/exports?format=csv&table=genomes "
			   "HTTP/1.0\r\n\r\n";
	send_all(c, old, sizeof old - 1);
	read_head(c, &r);
	expect(&r, 200);
	has_header(&r, "content-type", "text/csv; charset=utf-8");
	has_header(&r, "content-disposition",
		   "attachment; filename=\"oyk-genomes.csv\"");
	assert_null(header(&r, "transfer-encoding"));
	assert_null(header(&r, "content-length"));
	do
		take(c, c->len, &got);
	while (fill(c, 5.0));
	oyk_buf_reset(&want);
	export_direct(file, OYK_TABLE_GENOMES, OYK_FORMAT_CSV, &want);
	assert_int_equal(got.len, want.len);
	assert_memory_equal(got.data, want.data, want.len);
	close(c->fd);

	/* Parquet: a file that begins and ends as one */
	oyk_buf_reset(&got);
	dial(c, v->port);
	const char pq[] = "GET /api/dataset/exports?table=generations&format="
			  "parquet&run=1 HTTP/1.1\r\nHost: x\r\nConnection: "
			  "close\r\n\r\n";
	send_all(c, pq, sizeof pq - 1);
	read_head(c, &r);
	expect(&r, 200);
	has_header(&r, "content-type", "application/vnd.apache.parquet");
	has_header(&r, "content-disposition",
		   "attachment; filename=\"oyk-generations.parquet\"");
	read_chunked(c, &got, &biggest);
	assert_true(got.len > 8);
	assert_memory_equal(got.data, "PAR1", 4);
	assert_memory_equal(got.data + got.len - 4, "PAR1", 4);
	close(c->fd);

	/* HEAD: the headers, no body */
	request(v, "HEAD", "/api/dataset/exports?table=runs&format=jsonl", NULL,
		NULL, &r);
	expect(&r, 200);
	has_header(&r, "content-disposition",
		   "attachment; filename=\"oyk-runs.jsonl\"");
	resp_free(&r);

	/* bad requests: JSON errors with a length, before any file */
	static const char *const bad[] = {
		"/api/dataset/exports", "/api/dataset/exports?table=nope&format=csv",
		"/api/dataset/exports?table=runs&format=csv&fitness=1:2",
		"/api/dataset/exports?table=genomes&format=csv&limit=3",
		"/api/dataset/exports?table=genomes&format=csv&generation=9:1",
		"/api/dataset/genomes?limit=0", "/api/dataset/genomes?cursor=x",
		"/api/dataset/genomes?lineage=a%01",
	};
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
		request(v, "GET", bad[i], NULL, NULL, &r);
		expect(&r, 400);
		has_header(&r, "content-type", "application/json");
		assert_null(header(&r, "content-disposition"));
		assert_non_null(header(&r, "content-length"));
		json_error_body(&r);
		resp_free(&r);
	}
	request(v, "POST", "/api/dataset/exports?table=runs&format=csv",
		"Content-Length: 0\r\n", NULL, &r);
	expect(&r, 405);
	resp_free(&r);
	/* values reach the api as they were sent: "%26" is a '&' in the
	 * value, not another parameter */
	request(v, "GET", "/api/dataset/genomes?lineage=0-x%26limit%3D0", NULL,
		NULL, &r);
	expect(&r, 200);
	resp_free(&r);
	request(v, "GET", "/api/dataset/genomes?limit=1&", NULL, NULL, &r);
	expect(&r, 200);
	resp_free(&r);
	request(v, "GET", "/api/dataset/genomes?fitness=1+:2", NULL, NULL, &r);
	expect(&r, 400); /* '+' is a space */
	assert_non_null(strstr(r.body, "'1 :2'"));
	resp_free(&r);
	request(v, "GET", "/api/dataset/genomes?fitness=%2B1:1.25&generation=0%3A",
		NULL, NULL, &r);
	expect(&r, 200);
	j = json_body(&r);
	assert_int_equal(json_array_size(json_object_get(j, "genomes")), 2);
	json_decref(j);
	resp_free(&r);

	/* a client that goes away mid-way: its export (and the snapshot it
	 * holds) is let go at once */
	touch(db);
	assert_int_equal(snapshot_held(file), 0);
	touch(db);
	/* a receive buffer of its own size: autotuned (up to tcp_rmem's 32
	 * MB here) it could take the whole export, which would then end,
	 * snapshot and all, before a loaded machine looked */
	dial_buf(c, v->port, 65536);
	const char one[] = "GET /api/dataset/exports?table=genomes&format=jsonl "
			   "HTTP/1.1\r\nHost: x\r\n\r\n";
	send_all(c, one, sizeof one - 1);
	read_head(c, &r);
	expect(&r, 200);
	assert_true(held_within(file, 1, 3.0));
	close(c->fd);
	assert_true(held_within(file, 0, 3.0));

	/* one that stops reading is closed after the idle timeout (2 s) */
	touch(db);
	dial_buf(c, v->port, 4096);
	send_all(c, one, sizeof one - 1);
	read_head(c, &r);
	expect(&r, 200);
	assert_true(held_within(file, 1, 3.0));
	struct timespec t0, t1;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	assert_true(held_within(file, 0, 8.0));
	clock_gettime(CLOCK_MONOTONIC, &t1);
	double idle = (double)(t1.tv_sec - t0.tv_sec) +
		      (double)(t1.tv_nsec - t0.tv_nsec) / 1e9;
	if (idle < 1.5 || idle > 6.0)
		fail_msg("let go after %.2f s, not about 2", idle);
	while (fill(c, 0.2))
		c->len = 0; /* what was sent before, then the close */
	assert_int_equal(recv(c->fd, c->buf, 1, MSG_DONTWAIT), 0);
	close(c->fd);
	free(c);

	/* the server goes on */
	request(v, "GET", "/api/stats", NULL, NULL, &r);
	expect(&r, 200);
	j = json_body(&r);
	assert_int_equal(json_integer_value(json_object_get(
				 j, "morphologies_catalogued")), N);
	json_decref(j);
	resp_free(&r);
	oyk_buf_free(&want);
	oyk_buf_free(&got);
	server_down(v);
	oyk_db_close(db);

	/* no record: 503 */
	v = server_up(NULL);
	request(v, "GET", "/api/dataset/exports?table=genomes&format=csv", NULL,
		NULL, &r);
	expect(&r, 503);
	json_error_body(&r);
	resp_free(&r);
	server_down(v);
}

static double mono(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec / 1e9;
}

/* REST's fair share per client: a bucket of --rest-burst requests that
 * refills at --rest-rate, 429 with Retry-After past it, counted in
 * /api/server; and a genome or dataset page sent with an ETag, 304 to
 * the client that has it */
static void rest_share_and_etags(void **state)
{
	(void)state;
	char file[128];
	snprintf(file, sizeof file, "%s/etag.db", dir);
	struct oyk_db *db = record_of(file, 3);
	sqlite3_stmt *st;
	char id[OYK_ID_LEN + 1];
	assert_int_equal(sqlite3_prepare_v2(oyk_db_handle(db), "SELECT id FROM "
					    "genomes LIMIT 1", -1, &st, NULL),
			 SQLITE_OK);
	assert_int_equal(sqlite3_step(st), SQLITE_ROW);
	snprintf(id, sizeof id, "%s", sqlite3_column_text(st, 0));
	sqlite3_finalize(st);

	rest_rate = 2;
	rest_burst = 3;
	struct srv *v = server_on(NULL, file, 0);
	rest_rate = 0;
	rest_burst = 0;
	struct resp r;
	double t0 = mono();
	for (int i = 0; i < 3; i++) {
		request(v, "GET", "/api/stats", NULL, NULL, &r);
		expect(&r, 200);
		resp_free(&r);
	}
	request(v, "GET", "/api/lineage", NULL, NULL, &r);
	int refused = mono() - t0 < 0.45; /* (no token came back meanwhile) */
	if (refused) {
		expect(&r, 429);
		has_header(&r, "retry-after", "1");
		json_t *j = json_body(&r);
		assert_non_null(strstr(json_string_value(json_object_get(j,
			"error")), "--rest-rate"));
		json_decref(j);
	}
	resp_free(&r);
	/* the pages are not REST: never counted */
	request(v, "GET", "/", NULL, NULL, &r);
	expect(&r, 200);
	resp_free(&r);
	usleep(600 * 1000); /* a token back (2 a second) */
	request(v, "GET", "/api/server", NULL, NULL, &r);
	expect(&r, 200);
	json_t *j = json_body(&r);
	json_t *rest = json_object_get(j, "rest");
	assert_true(json_number_value(json_object_get(rest, "rate")) == 2);
	assert_int_equal(json_integer_value(json_object_get(rest, "burst")), 3);
	/* (/api/server, the server's own report, is not counted) */
	assert_int_equal(json_integer_value(json_object_get(rest, "taken")),
			 3 + !refused);
	assert_int_equal(json_integer_value(json_object_get(rest, "refused")),
			 refused);
	json_decref(j);
	resp_free(&r);

	/* a genome: its ETag, then 304 with no body for the client that has
	 * it, 200 again for one that has another */
	usleep(1600 * 1000); /* the bucket full again */
	char path[96];
	snprintf(path, sizeof path, "/api/genome/%s", id);
	request(v, "GET", path, NULL, NULL, &r);
	expect(&r, 200);
	has_header(&r, "cache-control", "no-store");
	const char *tag = header(&r, "etag");
	assert_non_null(tag);
	assert_int_equal(strlen(tag), 18);
	assert_true(tag[0] == '"' && tag[17] == '"');
	char etag[32], cond[64];
	snprintf(etag, sizeof etag, "%s", tag);
	resp_free(&r);
	snprintf(cond, sizeof cond, "If-None-Match: %s\r\n", etag);
	request(v, "GET", path, cond, NULL, &r);
	expect(&r, 304);
	has_header(&r, "etag", etag);
	assert_int_equal(r.body_len, 0);
	resp_free(&r);
	request(v, "GET", path, "If-None-Match: \"0000000000000000\"\r\n",
		NULL, &r);
	expect(&r, 200);
	assert_true(r.body_len > 100);
	resp_free(&r);
	/* a dataset page likewise; its tag changes with its content */
	usleep(1600 * 1000);
	request(v, "GET", "/api/dataset/genomes?limit=2", NULL, NULL, &r);
	expect(&r, 200);
	snprintf(etag, sizeof etag, "%s", header(&r, "etag"));
	resp_free(&r);
	snprintf(cond, sizeof cond, "If-None-Match: W/%s\r\n", etag);
	request(v, "GET", "/api/dataset/genomes?limit=2", cond, NULL, &r);
	expect(&r, 304);
	resp_free(&r);
	request(v, "GET", "/api/dataset/genomes?limit=3", cond, NULL, &r);
	expect(&r, 200);
	assert_string_not_equal(header(&r, "etag"), etag);
	resp_free(&r);
	/* what changes with the live state is never kept */
	usleep(600 * 1000);
	request(v, "GET", "/api/stats", cond, NULL, &r);
	expect(&r, 200);
	has_header(&r, "cache-control", "no-store");
	assert_null(header(&r, "etag"));
	resp_free(&r);
	server_down(v);
	oyk_db_close(db);
}

struct publisher {
	struct srv *v;
	atomic_int stop;
};

/* A frame on the Lab stream every 10 ms, as the children would. */
static void *publish(void *arg)
{
	struct publisher *p = arg;
	char frame[64];
	for (long k = 0; !atomic_load(&p->stop); k++) {
		int n = snprintf(frame, sizeof frame, "{\"t\":%ld}", k);
		oyk_hub_publish(p->v->hub, OYK_STREAM_LAB, 0, frame, (size_t)n);
		oyk_server_wake(p->v->s);
		usleep(10000);
	}
	return NULL;
}

/* The REST answers are made by reader threads: a slow query (1 s here)
 * delays its own client and no frame; two pipelined requests are
 * answered in order; a client that leaves mid-query frees its thread. */
/* This process's threads whose nice value is OYK_READERS_NICE over the
 * calling thread's (/proc/self/task/TID/stat, field 19). */
static int threads_niced(void)
{
	int mine = getpriority(PRIO_PROCESS, 0), n = 0;
	DIR *d = opendir("/proc/self/task");
	assert_non_null(d);
	struct dirent *e;
	while ((e = readdir(d))) {
		if (e->d_name[0] == '.')
			continue;
		char path[300], buf[1024];
		snprintf(path, sizeof path, "/proc/self/task/%s/stat", e->d_name);
		FILE *f = fopen(path, "r");
		if (!f)
			continue;
		size_t len = fread(buf, 1, sizeof buf - 1, f);
		fclose(f);
		buf[len] = '\0';
		char *p = strrchr(buf, ')');
		int nice;
		/* after the name: state, then fields 4..18, then nice */
		if (p && sscanf(p + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u "
				"%*u %*u %*u %*d %*d %*d %d", &nice) == 1 &&
		    nice == mine + OYK_READERS_NICE)
			n++;
	}
	closedir(d);
	return n;
}


/* Read ws's frames from t0 for secs seconds: how many came, and the
 * longest wait between two (from t0 for the first) in *gap. */
static int frame_gaps(struct conn *ws, double t0, double secs, double *gap)
{
	double last = t0;
	int frames = 0;
	*gap = 0;
	while (mono() - t0 < secs) {
		int op;
		size_t len;
		free(ws_frame(ws, &op, &len));
		double t = mono();
		if (t - last > *gap)
			*gap = t - last;
		last = t;
		frames++;
	}
	return frames;
}
static void answers_off_the_service_thread(void **state)
{
	(void)state;
	char file[128];
	snprintf(file, sizeof file, "%s/slow.db", dir);
	struct oyk_db *db = record_of(file, 20);
	readers = 1;
	query_delay = 1.0;
	struct srv *v = server_on(NULL, file, 0);
	readers = 0;
	query_delay = 0;
	struct publisher p = { v, 0 };
	pthread_t pub;
	assert_int_equal(pthread_create(&pub, NULL, publish, &p), 0);
	struct conn *ws = malloc(sizeof *ws), *a = malloc(sizeof *a);
	ws_open(ws, v->port, "/stream");
	struct resp r;

	/* a slow query; the frames meanwhile */
	dial(a, v->port);
	const char two[] = "GET /api/stats HTTP/1.1\r\nHost: x\r\n\r\n"
			   "GET /api/runs HTTP/1.1\r\nHost: x\r\n\r\n";
	double t0 = mono(), gap;
	send_all(a, two, sizeof two - 1);
	int frames = frame_gaps(ws, t0, 0.9, &gap);
	print_message("  during a 1 s query: %d frames, the longest gap %.0f ms\n",
		      frames, gap * 1e3);
	assert_true(frames >= 10);
	assert_true(gap < 0.5); /* on the service thread: >= 1 s */
	/* then the answers, in the order asked */
	read_response(a, &r, 0);
	expect(&r, 200);
	assert_non_null(strstr(r.body, "morphologies_catalogued"));
	assert_true(mono() - t0 >= 0.95);
	resp_free(&r);
	read_response(a, &r, 0);
	expect(&r, 200);
	assert_non_null(strstr(r.body, "\"runs\""));
	resp_free(&r);

	/* an export's opening (its snapshot's BEGIN, its statements) is a
	 * reader's too: the frames go on meanwhile, then the file comes */
	const char ex[] = "GET /api/dataset/exports?table=genomes&format=jsonl "
			  "HTTP/1.1\r\nHost: x\r\n\r\n";
	t0 = mono();
	send_all(a, ex, sizeof ex - 1);
	frames = frame_gaps(ws, t0, 0.9, &gap);
	print_message("  during a 1 s export opening: %d frames, the longest "
		      "gap %.0f ms\n", frames, gap * 1e3);
	assert_true(frames >= 10);
	assert_true(gap < 0.5);
	read_head(a, &r);
	expect(&r, 200);
	has_header(&r, "transfer-encoding", "chunked");
	assert_true(mono() - t0 >= 0.95);
	resp_free(&r);
	struct oyk_buf rows = OYK_BUF_INIT;
	size_t biggest;
	read_chunked(a, &rows, &biggest);
	assert_true(rows.len > 0 && rows.data[rows.len - 1] == '\n');
	size_t lines = 0;
	for (size_t i = 0; i < rows.len; i++)
		lines += rows.data[i] == '\n';
	assert_int_equal(lines, 20);
	oyk_buf_free(&rows);
	/* a bad one is answered its error by the reader, before any byte */
	const char bad[] = "GET /api/dataset/exports?table=runs&format=xml "
			   "HTTP/1.1\r\nHost: x\r\n\r\n";
	send_all(a, bad, sizeof bad - 1);
	read_response(a, &r, 0);
	expect(&r, 400);
	assert_non_null(strstr(r.body, "format"));
	resp_free(&r);

	/* the readers give way to the service thread: their nice value
	 * is OYK_READERS_NICE over the process's */
	assert_true(threads_niced() >= 1);

	/* a client that leaves mid-query: its thread is free for the next */
	struct conn *b = malloc(sizeof *b);
	dial(b, v->port);
	const char one[] = "GET /api/stats HTTP/1.1\r\nHost: x\r\n\r\n";
	t0 = mono();
	send_all(b, one, sizeof one - 1);
	usleep(200 * 1000);
	close(b->fd);
	usleep(100 * 1000);
	send_all(a, one, sizeof one - 1);
	read_response(a, &r, 0);
	expect(&r, 200);
	double took = mono() - t0;
	print_message("  after a client left mid-query, the next answered "
		      "%.2f s after it came\n", took);
	assert_true(took < 1.8); /* not waiting for the left one's: >= 2 */
	resp_free(&r);
	request(v, "GET", "/api/server", NULL, NULL, &r);
	expect(&r, 200);
	json_t *j = json_body(&r);
	json_t *rd = json_object_get(j, "readers");
	assert_int_equal(json_integer_value(json_object_get(rd, "threads")), 1);
	assert_int_equal(json_integer_value(json_object_get(rd, "cancelled")), 1);
	assert_int_equal(json_integer_value(json_object_get(rd, "answered")), 5);
	assert_true(json_number_value(json_object_get(rd, "p99_ms")) >= 900);
	json_decref(j);
	resp_free(&r);

	atomic_store(&p.stop, 1);
	pthread_join(pub, NULL);
	close(a->fd);
	close(ws->fd);
	free(a);
	free(b);
	free(ws);
	server_down(v);
	oyk_db_close(db);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(pages_and_files),
		cmocka_unit_test(no_way_out),
		cmocka_unit_test(mime_types),
		cmocka_unit_test(rest_over_http),
		cmocka_unit_test(pages_over_http),
		cmocka_unit_test(control_with_a_token),
		cmocka_unit_test(streams_over_websocket),
		cmocka_unit_test(exports_over_http),
		cmocka_unit_test(rest_share_and_etags),
		cmocka_unit_test(answers_off_the_service_thread),
	};
	return cmocka_run_group_tests_name("serve", tests, setup, teardown);
}
