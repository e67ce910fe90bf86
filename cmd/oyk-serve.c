/* oyk-serve — the live site: REST, the /stream and /biosphere/stream
 * WebSockets and the static pages on one port, composing oyk-evolve,
 * oyk-biosphere and the Lab renderer as children. */
#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "oyk.h"
#include "tool.h"

/* oyk-serve key (serve-key.c) */
int serve_key_main(int argc, char **argv, const char *argv0,
		   const char *usage);

static const char *argv0 = "oyk-serve";

static const char usage[] =
	"usage: oyk-serve [--db PATH] [--port N] [--host ADDR] [--web DIR]\n"
	"                 [--jobs N] [--admin-token-file F] [--duration S]\n"
	"                 [--density KG_M3]\n"
	"                 [--residents N] [--idle-timeout S] [--embed-idle S]\n"
	"                 [--record-trajectories [--trajectory-hz HZ]]\n"
	"                 [--age-out S] [--stall-window S] [--replays N]\n"
	"                 [--eval-cmd CMD [--eval-timeout S]]\n"
	"                 [--no-deflate | --deflate-compact]\n"
	"                 [--exports N] [--exports-per-client N]\n"
	"                 [--export-max-life S] [--max-connections N]\n"
	"                 [--max-connections-per-address N]\n"
	"                 [--trusted-proxy ADDR,...]\n"
	"                 [--rest-rate R] [--rest-burst N] [--readers N]\n"
	"                 [--tls-cert FILE --tls-key FILE]\n"
	"       oyk-serve key add --workspace W [--tier free|paid] [--db PATH]\n"
	"       oyk-serve key list [--workspace W] [--db PATH]\n"
	"       oyk-serve key revoke ID|PREFIX [--db PATH]\n"
	"\n"
	"Serve the live site on one port: the pages, the REST API, and the\n"
	"/stream (the Lab) and /biosphere/stream (the World) WebSockets. It\n"
	"runs oyk-evolve, oyk-biosphere and the Lab renderer (oyk-eval\n"
	"--frames --realtime) as children, restarts them when they die, and\n"
	"relays what they write.\n"
	"\n"
	"  -d, --db PATH             the database (default: $OYK_DB, else\n"
	"                            data/oykos.db); oyk-evolve makes it\n"
	"  -p, --port N              TCP port (default 8765)\n"
	"  -H, --host ADDR           address to listen on (default 127.0.0.1;\n"
	"                            keep it behind a reverse proxy)\n"
	"  -w, --web DIR             the static pages (default: the site built\n"
	"                            beside the binary, ../web, else the\n"
	"                            installed ones)\n"
	"  -j, --jobs N              oyk-evolve's threads (default: online\n"
	"                            CPUs but one)\n"
	"  -a, --admin-token-file F  the token POST /api/run/pause and\n"
	"                            /api/run/resume need (default: none, and\n"
	"                            they answer 403)\n"
	"      --duration S          seconds per evaluation of a new run\n"
	"                            (default 15)\n"
	"      --density KG_M3       creature geom density of a new run, 10 to\n"
	"                            10000 (default 100)\n"
	"      --residents N         the World's residents (default 10)\n"
	"      --record-trajectories oyk-evolve stores each evaluation's\n"
	"                            trajectory (the Lab plots it)\n"
	"      --trajectory-hz HZ    their samples per sim second (default 60)\n"
	"      --eval-cmd CMD        oyk-evolve evaluates through CMD (e.g.\n"
	"                            GNU parallel over many hosts; see\n"
	"                            oyk-evolve(1))\n"
	"      --eval-timeout S      its time per try (oyk-evolve's\n"
	"                            --eval-timeout; 0: no limit)\n"
	"      --age-out S           the World's residents live S seconds\n"
	"                            (default 300; for tests and studies)\n"
	"      --stall-window S      a resident that keeps within 5 cm for S\n"
	"                            seconds is despawned as stalled\n"
	"                            (default 10; 0: never)\n"
	"      --replays N           /replay streams at once (default 4)\n"
	"      --idle-timeout S      close a WebSocket client (or a download)\n"
	"                            that has taken nothing for S seconds\n"
	"                            while messages were due to it, 2 to\n"
	"                            3600 (default 30)\n"
	"      --embed-idle S        close an /embed/v1 session that has had\n"
	"                            no body for S seconds (4008), 1 to 3600\n"
	"                            (default 60)\n"
	"      --exports N           exports streaming at once, 1 to 256\n"
	"                            (default 8); past it 503, Retry-After\n"
	"      --exports-per-client N  of them from one address (default 2);\n"
	"                            past it 429, Retry-After\n"
	"      --export-max-life S   cut an export (and its snapshot of the\n"
	"                            record) short after S seconds, 1 to\n"
	"                            86400 (default 600)\n"
	"      --max-connections N   TCP connections at once, 16 to 1000000\n"
	"                            (default 4096); past it 503\n"
	"      --max-connections-per-address N  of them from one client\n"
	"                            address (default 64; 0: no limit); past\n"
	"                            it 429. Trusted proxies are spared\n"
	"      --trusted-proxy ADDR,...  proxies whose X-Forwarded-For names\n"
	"                            the client for the per-client limits\n"
	"                            (default 127.0.0.1,::1; none: trust no\n"
	"                            one)\n"
	"      --rest-rate R         REST requests a second per client, 0.1\n"
	"                            to 1000000 (default 50; 0: no limit);\n"
	"                            past it 429 with Retry-After\n"
	"      --rest-burst N        of them at once, 1 to 1000000 (default\n"
	"                            200)\n"
	"      --readers N           threads that make the REST answers, each\n"
	"                            with its own connection, 0 to 64\n"
	"                            (default 2; 0: on the service thread)\n"
	"      --no-deflate          do not offer permessage-deflate (every\n"
	"                            WebSocket client gets plain messages)\n"
	"      --deflate-compact     offer it on ?format=compact streams too\n"
	"                            (by default their frames go plain)\n"
	"      --tls-cert FILE       serve HTTPS and WSS only, with this PEM\n"
	"                            certificate (chain); plain HTTP on the\n"
	"                            port gets no answer\n"
	"      --tls-key FILE        its PEM private key, unencrypted (both\n"
	"                            or neither)\n"
	"  -h, --help                show this help\n"
	"  -V, --version             show the version\n"
	"\n"
	"The key commands administer the embedding API's keys (/embed/v1):\n"
	"add prints a new key for workspace W (made when missing, with\n"
	"--tier; default free) once on stdout; only its hash is kept. list\n"
	"writes one JSON line per key; revoke takes a key's id or prefix.\n"
	"\n"
	"SIGINT or SIGTERM stops the children (evolution commits the\n"
	"generation in flight) and the server. Exit status: 0 stopped, 1\n"
	"failure (the port, the pages, the token file, the certificate or\n"
	"key), 2 usage error.\n";

static volatile int stop;
static struct oyk_server *server;
static struct oyk_site *site;
static struct oyk_agents *agents;

static void *wait_signals(void *arg)
{
	sigset_t *set = arg;
	int sig;
	sigwait(set, &sig);
	__atomic_store_n(&stop, 1, __ATOMIC_RELEASE); /* read by the server */
	oyk_server_wake(server);
	return NULL;
}

static void wake(void *ctx)
{
	oyk_server_wake(ctx);
}

static void log_line(void *ctx, const char *msg)
{
	(void)ctx;
	fprintf(stderr, "%s: %s\n", argv0, msg);
}

static int agents_world_write(void *ctx, const char *line, size_t len)
{
	(void)ctx;
	return site ? oyk_site_world_write(site, line, len) : -1;
}

static void agents_wake(void *ctx)
{
	(void)ctx;
	oyk_server_wake(server);
}

static void agent_line(void *ctx, const char *line, size_t len)
{
	(void)ctx;
	oyk_agents_world_line(agents, line, len);
}

static void world_gone(void *ctx)
{
	(void)ctx;
	oyk_agents_world_gone(agents);
}

static void live(void *ctx, struct oyk_live *out)
{
	oyk_site_live(ctx, out);
}

static int pause_run(void *ctx, int paused)
{
	return oyk_site_pause(ctx, paused);
}

/* The token: the file's first line, without its surrounding blanks. */
static int read_token(const char *path, char *out, size_t outsz)
{
	FILE *f = fopen(path, "r");
	if (!f) {
		fprintf(stderr, "%s: cannot open '%s': %s\n", argv0, path,
			strerror(errno));
		return OYK_EXIT_FAILURE;
	}
	char line[1024] = "";
	if (!fgets(line, sizeof line, f))
		line[0] = '\0';
	fclose(f);
	char *p = line;
	while (*p == ' ' || *p == '\t')
		p++;
	size_t n = strlen(p);
	while (n && (p[n - 1] == '\n' || p[n - 1] == '\r' || p[n - 1] == ' ' ||
		     p[n - 1] == '\t'))
		p[--n] = '\0';
	/* the server reads at most 512 bytes of Authorization ("Bearer "
	 * and the token): a longer token could never be given */
	if (n < 8 || n > 400) {
		fprintf(stderr, "%s: '%s': the admin token must be 8 to 400 "
			"characters on its first line\n", argv0, path);
		return OYK_EXIT_USAGE;
	}
	snprintf(out, outsz, "%s", p);
	return -1;
}

/* Where this program lives, for its sibling tools and the pages. */
static void self_dir(char *out, size_t outsz)
{
	char exe[PATH_MAX];
	ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
	out[0] = '\0';
	if (n <= 0)
		return;
	exe[n] = '\0';
	char *slash = strrchr(exe, '/');
	if (slash) {
		*slash = '\0';
		snprintf(out, outsz, "%s", exe);
	}
}

/* oyk-serve key add|list|revoke */
/* What the options say. */
struct args {
	const char *db, *host, *web, *token_file, *tls_cert, *tls_key;
	const char *trusted, *eval_cmd;
	long port, residents, idle, jobs, record_hz, replays_max;
	long exports_max, exports_per, max_conns, per_address, rest_burst;
	long readers;
	double duration, density, age_out, eval_timeout, stall_window;
	double embed_idle, export_life, rest_rate;
	int record, no_deflate, deflate_compact;
};

/* One option c (getopt_long's) with its optarg into a: 0, 1 with the
 * usage error in err, 2 for an option not the server's own. */
static int one_option(int c, struct args *a, char *err, size_t errsz)
{
	int bad = 0;
	switch (c) {
	case 'd':
		a->db = optarg;
		break;
	case 'p':
		bad = oyk_parse_long(optarg, 1, 65535, &a->port, "--port",
				     err, errsz);
		break;
	case 'H':
		a->host = optarg;
		break;
	case 'w':
		a->web = optarg;
		break;
	case 'j':
		bad = oyk_parse_long(optarg, 1, 1024, &a->jobs, "--jobs", err,
				     errsz);
		break;
	case 'a':
		a->token_file = optarg;
		break;
	case 'D':
		bad = oyk_parse_real(optarg, 0.002, 3600, &a->duration,
				     "--duration", err, errsz);
		break;
	case 'P':
		bad = oyk_parse_real(optarg, OYK_DENSITY_MIN,
				     OYK_DENSITY_MAX, &a->density,
				     "--density", err, errsz);
		break;
	case 'n':
		bad = oyk_parse_long(optarg, 1, OYK_RESIDENTS_MAX,
				     &a->residents, "--residents", err,
				     errsz);
		break;
	case 'I':
		bad = oyk_parse_long(optarg, 2, 3600, &a->idle,
				     "--idle-timeout", err, errsz);
		break;
	case 'T':
		a->record = 1;
		break;
	case 'Z' + 1:
		a->no_deflate = 1;
		break;
	case 'Z' + 2:
		a->deflate_compact = 1;
		break;
	case 'Z' + 3:
		bad = oyk_parse_real(optarg, 1, 3600, &a->embed_idle,
				     "--embed-idle", err, errsz);
		break;
	case 'Z' + 4:
		bad = oyk_parse_long(optarg, 1, OYK_EXPORTS_MAX_LIMIT,
				     &a->exports_max, "--exports", err,
				     errsz);
		break;
	case 'Z' + 5:
		bad = oyk_parse_long(optarg, 1, OYK_EXPORTS_MAX_LIMIT,
				     &a->exports_per, "--exports-per-client",
				     err, errsz);
		break;
	case 'Z' + 6:
		bad = oyk_parse_real(optarg, 1, 86400, &a->export_life,
				     "--export-max-life", err, errsz);
		break;
	case 'Z' + 42:
		bad = oyk_parse_long(optarg, 16, 1000000, &a->max_conns,
				     "--max-connections", err, errsz);
		break;
	case 'Z' + 43:
		bad = oyk_parse_long(optarg, 0, 1000000, &a->per_address,
				     "--max-connections-per-address",
				     err, errsz);
		break;
	case 'Z' + 45:
		bad = oyk_parse_real(optarg, 0, 1000000, &a->rest_rate,
				     "--rest-rate", err, errsz);
		if (!bad && a->rest_rate > 0 && a->rest_rate < 0.1) {
			snprintf(err, errsz, "--rest-rate: %s is under 0.1 (0: no "
				 "limit)", optarg);
			bad = 1;
		}
		break;
	case 'Z' + 47:
		bad = oyk_parse_long(optarg, 0, 64, &a->readers, "--readers",
				     err, errsz);
		break;
	case 'Z' + 46:
		bad = oyk_parse_long(optarg, 1, 1000000, &a->rest_burst,
				     "--rest-burst", err, errsz);
		break;
	case 'Z' + 44:
		a->trusted = !strcmp(optarg, "none") ? "" : optarg;
		bad = oyk_peer_list_valid(a->trusted, err, errsz);
		if (bad)
			snprintf(err + strlen(err), errsz - strlen(err),
				 " (--trusted-proxy)");
		break;
	case 'Z' + 40:
		a->tls_cert = optarg;
		break;
	case 'Z' + 41:
		a->tls_key = optarg;
		break;
	case 'A':
		bad = oyk_parse_real(optarg, 0.1, 86400, &a->age_out,
				     "--age-out", err, errsz);
		break;
	case 'W':
		bad = oyk_parse_real(optarg, 0, 1e9, &a->stall_window,
				     "--stall-window", err, errsz);
		break;
	case 'Y':
		bad = oyk_parse_long(optarg, 1, OYK_REPLAY_MAX,
				     &a->replays_max, "--replays", err,
				     errsz);
		break;
	case 'E':
		a->eval_cmd = optarg;
		break;
	case 'X':
		bad = oyk_parse_real(optarg, 0, 1e7, &a->eval_timeout,
				     "--eval-timeout", err, errsz);
		break;
	case 'Z':
		bad = oyk_parse_long(optarg, 1, OYK_TRAJ_MAX_HZ,
				     &a->record_hz, "--trajectory-hz", err,
				     errsz);
		break;
	default:
		return 2;
	}
	return bad ? 1 : 0;
}

/* Parse the options into a: -1 to go on, else the exit status (usage
 * said, or --help and --version done). */
static int parse_args(int argc, char **argv, struct args *a)
{
	static const struct option opts[] = {
		{ "db", required_argument, NULL, 'd' },
		{ "port", required_argument, NULL, 'p' },
		{ "host", required_argument, NULL, 'H' },
		{ "web", required_argument, NULL, 'w' },
		{ "jobs", required_argument, NULL, 'j' },
		{ "admin-token-file", required_argument, NULL, 'a' },
		{ "duration", required_argument, NULL, 'D' },
		{ "density", required_argument, NULL, 'P' },
		{ "residents", required_argument, NULL, 'n' },
		{ "idle-timeout", required_argument, NULL, 'I' },
		{ "record-trajectories", no_argument, NULL, 'T' },
		{ "trajectory-hz", required_argument, NULL, 'Z' },
		{ "age-out", required_argument, NULL, 'A' },
		{ "stall-window", required_argument, NULL, 'W' },
		{ "replays", required_argument, NULL, 'Y' },
		{ "eval-cmd", required_argument, NULL, 'E' },
		{ "eval-timeout", required_argument, NULL, 'X' },
		{ "no-deflate", no_argument, NULL, 'Z' + 1 },
		{ "deflate-compact", no_argument, NULL, 'Z' + 2 },
		{ "embed-idle", required_argument, NULL, 'Z' + 3 },
		{ "exports", required_argument, NULL, 'Z' + 4 },
		{ "exports-per-client", required_argument, NULL, 'Z' + 5 },
		{ "export-max-life", required_argument, NULL, 'Z' + 6 },
		{ "max-connections", required_argument, NULL, 'Z' + 42 },
		{ "max-connections-per-address", required_argument, NULL,
		  'Z' + 43 },
		{ "trusted-proxy", required_argument, NULL, 'Z' + 44 },
		{ "rest-rate", required_argument, NULL, 'Z' + 45 },
		{ "rest-burst", required_argument, NULL, 'Z' + 46 },
		{ "readers", required_argument, NULL, 'Z' + 47 },
		{ "tls-cert", required_argument, NULL, 'Z' + 40 },
		{ "tls-key", required_argument, NULL, 'Z' + 41 },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	long cpus = sysconf(_SC_NPROCESSORS_ONLN);
	*a = (struct args){
		.db = getenv("OYK_DB"), .host = "127.0.0.1", .port = 8765,
		.residents = OYK_RESIDENTS_DEFAULT, .idle = 30,
		.jobs = cpus > 1 ? cpus - 1 : 1, .duration = OYK_EVAL_DURATION,
		.density = OYK_DENSITY, .replays_max = OYK_REPLAY_DEFAULT,
		.eval_timeout = -1, .stall_window = -1,
		.embed_idle = OYK_EMBED_IDLE_SECS, .exports_max = OYK_EXPORTS_MAX,
		.exports_per = OYK_EXPORTS_PER_CLIENT,
		.export_life = OYK_EXPORT_MAX_LIFE,
		.max_conns = OYK_SERVE_CONNECTIONS,
		.per_address = OYK_SERVE_PER_ADDRESS,
		.trusted = OYK_SERVE_TRUSTED_PROXIES,
		.rest_rate = OYK_SERVE_REST_RATE,
		.rest_burst = OYK_SERVE_REST_BURST,
		.readers = OYK_SERVE_READERS,
	};
	char err[600];
	int c;
	while ((c = getopt_long(argc, argv, "d:p:H:w:j:a:hV", opts, NULL)) != -1) {
		int r = one_option(c, a, err, sizeof err);
		if (r == 2)
			return tool_common_option(c, argv0, usage);
		if (r)
			return tool_usage_error(argv0, err);
	}
	if (a->record_hz && !a->record)
		return tool_usage_error(argv0, "--trajectory-hz without "
					"--record-trajectories");
	if (a->record && !a->record_hz)
		a->record_hz = OYK_TRAJ_HZ;
	if (a->eval_timeout >= 0 && !a->eval_cmd)
		return tool_usage_error(argv0, "--eval-timeout without "
					"--eval-cmd");
	if (a->record && a->eval_cmd)
		return tool_usage_error(argv0, "--record-trajectories and "
					"--eval-cmd: trajectories are recorded "
					"by the built-in evaluation");
	if (!a->tls_cert != !a->tls_key)
		return tool_usage_error(argv0, a->tls_cert ? "--tls-cert without "
					"--tls-key" : "--tls-key without "
					"--tls-cert");
	if (optind < argc) {
		snprintf(err, sizeof err, "unexpected argument '%s'", argv[optind]);
		return tool_usage_error(argv0, err);
	}
	if (!a->db || !*a->db)
		a->db = "data/oykos.db";
	return -1;
}

/* The server's options from the command line's. */
static struct oyk_serve_opts serve_opts(const struct args *A, const char *web,
				       const char *token, struct oyk_hub *hub,
				       struct oyk_api *api,
				       struct oyk_replays *replays)
{
	struct oyk_serve_opts so = {
		.agents = agents, .replays = replays,
		.host = A->host, .port = (int)A->port, .web_dir = web,
		.admin_token = token,
		.idle_timeout = (int)A->idle, .hub = hub, .api = api,
		.live = live, .pause = pause_run, .stop = &stop,
		.no_deflate = A->no_deflate, .deflate_compact = A->deflate_compact,
		.tls_cert = A->tls_cert, .tls_key = A->tls_key,
		.exports_max = (int)A->exports_max,
		.exports_per_client = (int)A->exports_per,
		.export_max_life = A->export_life,
		.max_connections = (int)A->max_conns,
		.max_per_address = A->per_address ? (int)A->per_address : -1,
		.trusted_proxies = A->trusted,
		.rest_rate = A->rest_rate > 0 ? A->rest_rate : -1,
		.rest_burst = (int)A->rest_burst,
		.readers = A->readers > 0 ? (int)A->readers : -1,
	};
	return so;
}

/* The children's options (oyk_site) from the command line's. */
static struct oyk_site_opts site_opts(const struct args *A, const char *dir,
				      struct oyk_hub *hub)
{
	const char *db = A->db;
	struct oyk_site_opts to = {
		.db_path = db, .bin_dir = dir[0] ? dir : NULL, .jobs = (int)A->jobs,
		.duration = A->duration, .density = A->density,
		.residents = (int)A->residents,
		.record_hz = (int)A->record_hz, .age_out = A->age_out,
		.stall_window = A->stall_window < 0 ? 0 : A->stall_window == 0
				? -1 : A->stall_window,
		.hub = hub,
		.eval_cmd = A->eval_cmd,
		.eval_timeout = A->eval_timeout < 0 ? 0 : A->eval_timeout == 0
				? -1 : A->eval_timeout,
		.wake = wake, .log = log_line, .agent_line = agent_line,
		.world_gone = world_gone, .ctx = server,
	};
	return to;
}

int main(int argc, char **argv)
{
	if (argc > 1 && !strcmp(argv[1], "key"))
		return serve_key_main(argc - 1, argv + 1, argv0, usage);
	struct args A;
	int done = parse_args(argc, argv, &A);
	if (done >= 0)
		return done;
	const char *db = A.db, *web = A.web, *token_file = A.token_file;
	char err[600];
	char token[1024], dir[PATH_MAX], web_dir[PATH_MAX + 32];
	if (token_file) {
		int rc = read_token(token_file, token, sizeof token);
		if (rc >= 0)
			return rc;
	}
	self_dir(dir, sizeof dir);
	if (!web) {
		/* the site built beside the binary (build/bin, build/web),
		 * else the installed one */
		snprintf(web_dir, sizeof web_dir, "%s/../web/index.html", dir);
		if (dir[0] && access(web_dir, F_OK) == 0)
			snprintf(web_dir, sizeof web_dir, "%s/../web", dir);
		else
			snprintf(web_dir, sizeof web_dir, "%s/../share/oyk/web", dir);
		web = web_dir;
	}

	/* signals are taken by one thread; the others (and, through
	 * oyk_child, the children) never see them */
	sigset_t set;
	sigemptyset(&set);
	sigaddset(&set, SIGINT);
	sigaddset(&set, SIGTERM);
	pthread_sigmask(SIG_BLOCK, &set, NULL);
	signal(SIGPIPE, SIG_IGN);

	struct oyk_hub *hub = oyk_hub_new(OYK_STREAMS, oyk_server_headroom());
	struct oyk_api *api = oyk_api_new(db);
	if (!hub || !api) {
		fprintf(stderr, "%s: out of memory\n", argv0);
		oyk_agents_free(agents);
		return OYK_EXIT_FAILURE;
	}
	char biosphere_bin[PATH_MAX + 32];
	snprintf(biosphere_bin, sizeof biosphere_bin, "%s/oyk-biosphere", dir);
	if (!dir[0] || access(biosphere_bin, X_OK))
		snprintf(biosphere_bin, sizeof biosphere_bin, "oyk-biosphere");
	struct oyk_agents_opts ao = {
		.db_path = db, .biosphere_bin = biosphere_bin,
		.world_write = agents_world_write, .wake = agents_wake,
		.log = log_line, .idle_secs = A.embed_idle,
	};
	agents = oyk_agents_new(&ao, err, sizeof err);
	if (!agents) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	char eval_bin[PATH_MAX + 32];
	snprintf(eval_bin, sizeof eval_bin, "%s/oyk-eval", dir);
	if (!dir[0] || access(eval_bin, X_OK))
		snprintf(eval_bin, sizeof eval_bin, "oyk-eval");
	struct oyk_replay_opts ro = { .db_path = db, .eval_bin = eval_bin,
				      .max = (int)A.replays_max,
				      .wake = agents_wake };
	struct oyk_replays *replays = oyk_replays_new(&ro);
	if (!replays) {
		fprintf(stderr, "%s: out of memory\n", argv0);
		oyk_agents_free(agents);
		return OYK_EXIT_FAILURE;
	}
	struct oyk_serve_opts so = serve_opts(&A, web, token_file ? token : NULL,
					      hub, api, replays);
	/* the site is made after the server (which must have the port
	 * first), and the server needs the site for its callbacks */
	so.ctx = NULL;
	server = oyk_server_new(&so, err, sizeof err);
	if (!server) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		oyk_replays_free(replays);
		oyk_agents_free(agents);
		oyk_api_free(api);
		oyk_hub_free(hub);
		return OYK_EXIT_FAILURE;
	}
	/* the first count of a big record is done before anyone waits on
	 * it (a record that cannot be read yet is tried again later); each
	 * reader thread warms its own */
	if (A.readers == 0)
		oyk_api_warm(api);
	struct oyk_site_opts to = site_opts(&A, dir, hub);
	site = oyk_site_start(&to, err, sizeof err);
	if (!site) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		oyk_server_free(server);
		oyk_replays_free(replays);
		oyk_agents_free(agents);
		oyk_api_free(api);
		oyk_hub_free(hub);
		return OYK_EXIT_FAILURE;
	}
	oyk_server_set_ctx(server, site);
	pthread_t sig_thread;
	pthread_create(&sig_thread, NULL, wait_signals, &set);
	fprintf(stderr, "%s: serving http%s://%s:%ld/ (db '%s', pages '%s')\n",
		argv0, A.tls_cert ? "s" : "", A.host, A.port, db, web);
	int rc = oyk_server_run(server);
	if (rc)
		fprintf(stderr, "%s: the event loop failed\n", argv0);
	fprintf(stderr, "%s: stopping\n", argv0);
	/* the agents' bodies first, while the World can still hear it;
	 * their sockets close with the server */
	oyk_agents_shutdown(agents);
	struct oyk_site *gone = site;
	site = NULL;
	oyk_site_stop(gone);
	pthread_cancel(sig_thread);
	pthread_join(sig_thread, NULL);
	oyk_server_free(server);
	oyk_replays_free(replays);
	oyk_agents_free(agents);
	oyk_api_free(api);
	oyk_hub_free(hub);
	return rc ? OYK_EXIT_FAILURE : OYK_EXIT_OK;
}
