/*
 * site.h — liboyk's site layer (lib/site/): the live site. API keys and
 * embedding sessions, the hub that fans frames out, supervised children,
 * the REST answers, client addresses, the server on libwebsockets, the
 * children the site composes, and replays. Depends on record and
 * libwebsockets.
 */
#ifndef OYK_SITE_H
#define OYK_SITE_H

#include "record/record.h"

/* ------------------------------------------------------------------ */
/* keys — the embedding API's workspaces and API keys                  */
/* ------------------------------------------------------------------ */

enum oyk_tier { OYK_TIER_FREE, OYK_TIER_PAID };

#define OYK_KEY_PREFIX "oyk_"
#define OYK_KEY_LEN 68         /* "oyk_" and 64 hex digits */
#define OYK_KEY_PREFIX_LEN 12  /* "oyk_" and the first 8: kept in clear */
#define OYK_WORKSPACE_MAX 64

const char *oyk_tier_name(enum oyk_tier t);
/* The tier of name ("free", "paid"), or -1. */
int oyk_tier_of(const char *name);
/* 1 when s is a workspace name: 1 to 64 of [A-Za-z0-9._-]. */
int oyk_workspace_name_valid(const char *s);

/* A key just made: the only time it exists in clear. */
struct oyk_key_new {
	char key[OYK_KEY_LEN + 1];
	char prefix[OYK_KEY_PREFIX_LEN + 1];
	int64_t key_id, workspace_id;
	enum oyk_tier tier;  /* the workspace's */
};
/* Make a key for workspace (created when missing; tier >= 0 sets its
 * tier, -1 keeps it, free for a new one), db open read-write
 * (OYK_DB_SHARED). Only the key's SHA-256 and prefix are stored. */
int oyk_key_add(struct oyk_db *db, const char *workspace, int tier,
		struct oyk_key_new *out, char *err, size_t errsz);
/* Revoke the key of id, or of prefix ("oyk_" and 8 hex digits, or the
 * whole key): the number revoked (>= 1), or -1 when none was live. */
int oyk_key_revoke(struct oyk_db *db, const char *which, char *err,
		   size_t errsz);
/* One JSON line per key (of workspace, or all when NULL), oldest first:
 * id, workspace, tier, prefix, created_at, revoked_at. The count, or -1. */
int oyk_key_list(struct oyk_db *db, const char *workspace, struct oyk_buf *out,
		 char *err, size_t errsz);

/* Who holds a key. */
struct oyk_key_owner {
	int64_t key_id, workspace_id;
	char workspace[OYK_WORKSPACE_MAX + 1];
	enum oyk_tier tier;
	const char *why;  /* when refused: "unknown key", "revoked key", ... */
};
/* 1 when key is live (owner filled), 0 when refused (owner->why), -1
 * with a message when the record cannot be read. Hashes are compared in
 * constant time. */
int oyk_key_check(struct oyk_db *db, const char *key,
		  struct oyk_key_owner *owner, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* embed — an embedding API session, apart from the sockets            */
/* ------------------------------------------------------------------ */

#define OYK_EMBED_HZ OYK_AGENT_HZ   /* observations per sim second */
#define OYK_EMBED_HZ_MAX OYK_AGENT_HZ_MAX
#define OYK_EMBED_BUDGET_MS 30      /* an action's latency budget */
#define OYK_EMBED_BUDGET_MAX_MS 100
#define OYK_EMBED_SKIPS 3           /* in a row: the session is closed */
#define OYK_EMBED_CLOSE_LATENCY 4029
#define OYK_EMBED_CLOSE_IDLE 4008    /* no body for OYK_EMBED_IDLE_SECS */
#define OYK_EMBED_CLOSE_OVERFLOW 1008 /* its messages wait unread */
#define OYK_EMBED_IDLE_SECS 60.0
/* What may wait for one client at most (oyk-serve(1) LIMITS). */
#define OYK_EMBED_QUEUE_LINES 1024
#define OYK_EMBED_QUEUE_BYTES (1 << 20)
#define OYK_EMBED_NAME_MAX OYK_AGENT_NAME_MAX /* characters */
#define OYK_EMBED_NEIGHBOR_RADIUS OYK_AGENT_NEIGHBOR_RADIUS
#define OYK_EMBED_WAITING 16        /* steps waiting for an action */

enum oyk_embed_source { OYK_EMBED_LINEAGE, OYK_EMBED_GENOME, OYK_EMBED_TOP,
			OYK_EMBED_RANDOM };
enum oyk_embed_type { OYK_EMBED_EMBODY = 1, OYK_EMBED_ACTION,
		      OYK_EMBED_RELEASE };


/* An embody_request, defaults filled in. */
struct oyk_embed_request {
	enum oyk_embed_source source;
	char ref[48];        /* the lineage label or genome id */
	int sandbox;
	char name[4 * OYK_EMBED_NAME_MAX + 1]; /* "" when not given */
	int step_hz, budget_ms;
	int auto_respawn, lock_body;
};

/* A client's message, or why it is refused (code and message as the
 * error message carries them). */
struct oyk_embed_msg {
	enum oyk_embed_type type;
	struct oyk_embed_request embody;
	long step;                     /* step_action */
	double action[OYK_JOINT_MAX];  /* clipped to [-1, 1] */
	char code[32];
	char message[200];
};

/* Parse one text message; actions are checked against n_joints. -1 with
 * m->code and m->message when it is refused. */
int oyk_embed_parse(const char *text, size_t len, int n_joints,
		    struct oyk_embed_msg *m);

/* The steps sent and not yet answered, each with its deadline (wall
 * seconds), oldest first. */
struct oyk_embed_steps {
	double budget;
	long step[OYK_EMBED_WAITING];
	double deadline[OYK_EMBED_WAITING];
	int head, n;
	long last_sent, sent, skipped;
	int consecutive; /* skips in a row */
};
void oyk_embed_steps_init(struct oyk_embed_steps *s, int budget_ms);
/* Observation step went out at now. */
void oyk_embed_sent(struct oyk_embed_steps *s, long step, double now);
/* The action for step came: 1 when it was waiting (in time: the count of
 * skips in a row restarts), 0 when it was already skipped or never sent. */
int oyk_embed_answered(struct oyk_embed_steps *s, long step);
/* A refused action for step counts as a skip. */
void oyk_embed_miss(struct oyk_embed_steps *s, long step);
/* The oldest step past its deadline at now, taken as skipped; -1 when
 * none is. */
long oyk_embed_overdue(struct oyk_embed_steps *s, double now);
/* When the oldest waiting step runs out; INFINITY when none waits. */
double oyk_embed_next_deadline(const struct oyk_embed_steps *s);

struct oyk_embed_quota {
	int concurrent;       /* agents live at once per workspace */
	int minutes_per_day;  /* 0: no daily limit */
	int sandbox;          /* the sandbox surface is allowed */
	int sockets;          /* /embed/v1 sockets open at once per key */
};
void oyk_embed_quota(enum oyk_tier tier, struct oyk_embed_quota *q);
/* Minutes the workspace's embodiments used since UTC midnight at now
 * (running ones until now; a dropped one charged half); *ok 0 when the
 * record cannot be read. */
double oyk_embed_minutes_today(struct oyk_db *db, int64_t workspace_id,
			       double now, int *ok);

/* One embodiment in embed_sessions: its start, then its end. */
struct oyk_embed_record {
	int64_t workspace_id, key_id;
	const char *name;
	int sandbox;
	enum oyk_embed_source source;
	const char *creature_id, *genome_id, *lineage;
	double started_at;
};
struct oyk_embed_end {
	double ended_at;
	const char *reason;
	long steps, skipped;
	double distance, lifespan_s;
};
/* The row's id, or -1. */
int64_t oyk_embed_record_start(struct oyk_db *db,
			       const struct oyk_embed_record *r, char *err,
			       size_t errsz);
int oyk_embed_record_end(struct oyk_db *db, int64_t id,
			 const struct oyk_embed_end *e, char *err, size_t errsz);
/* Close the embodiments a server that died (kill -9, a crash) left open,
 * which would otherwise count as running for ever against their
 * workspaces' quotas: reason "server-restart", ended at the last moment
 * the record shows the server alive (the latest start or end of any
 * embodiment; the time the server was down is nobody's). Call before
 * this server records any. How many rows it closed, or -1. */
int oyk_embed_record_recover(struct oyk_db *db, char *err, size_t errsz);
/* Append {"type":"error","code":code,"message":message}. */
void oyk_embed_error(struct oyk_buf *b, const char *code, const char *message);

/* ------------------------------------------------------------------ */
/* agents — the live site's embodied agents (/embed/v1 sessions)       */
/* ------------------------------------------------------------------ */

struct oyk_agents_opts {
	const char *db_path;       /* keys, bodies, the session record */
	const char *biosphere_bin; /* oyk-biosphere, for sandboxes */
	/* one line to the shared World's control channel (stdin); -1 when
	 * the World is not running (service thread) */
	int (*world_write)(void *ctx, const char *line, size_t len);
	/* from other threads: some session has lines from the World (the
	 * caller then pumps its sessions) */
	void (*wake)(void *ctx);
	void (*log)(void *ctx, const char *msg);
	void *ctx;
	double idle_secs; /* a session without a body is closed after;
			     0: OYK_EMBED_IDLE_SECS */
};

struct oyk_agents;
struct oyk_agent;

/* NULL with a message when the db cannot be opened (OYK_DB_SHARED). */
struct oyk_agents *oyk_agents_new(const struct oyk_agents_opts *o, char *err,
				  size_t errsz);
/* Release every body (recorded as stopped) and mark every session to be
 * closed (1001); from then on nothing is written to the World, so the
 * site may be stopped. */
void oyk_agents_shutdown(struct oyk_agents *a);
/* Free the sessions left and a. */
void oyk_agents_free(struct oyk_agents *a);
/* A handshake's key: as oyk_key_check. */
int oyk_agents_auth(struct oyk_agents *a, const char *key,
		    struct oyk_key_owner *owner, char *err, size_t errsz);
/* A session's fair share of the service thread: its client's messages
 * are taken at OYK_EMBED_RATE_PER_HZ x its step rate + OYK_EMBED_RATE_EXTRA
 * a second, in bursts of OYK_EMBED_RATE_BURST_SECS of that; past it the
 * server stops reading the socket (TCP holds the rest back) until the
 * share has refilled (oyk_agent_may_receive). */
#define OYK_EMBED_RATE_PER_HZ 3
#define OYK_EMBED_RATE_EXTRA 30
#define OYK_EMBED_RATE_BURST_SECS 2.0
/* Count one message of s's client (received at now, oyk_clock_mono)
 * against its share: 1 while the share lasts, 0 once it is spent (in
 * debt: messages the server had read already count too), when the
 * caller stops reading the client until oyk_agent_rx_resume_at. */
int oyk_agent_may_receive(struct oyk_agent *s, double now);
/* When s's share has a message again (oyk_clock_mono). */
double oyk_agent_rx_resume_at(const struct oyk_agent *s);
/* How many sessions (sockets) the key has open now (service thread). */
int oyk_agents_sockets(struct oyk_agents *a, int64_t key_id);
/* For GET /api/server (service thread). */
struct oyk_agents_counts {
	int sessions, embodied, sandboxes, sandboxes_stopping;
	long queued_lines;       /* waiting for their clients, all sessions */
	long overflows, idle_closed;
	long paced;              /* times a client's reading was paused */
};
void oyk_agents_counts(struct oyk_agents *a, struct oyk_agents_counts *out);
/* A line of the World (or a sandbox) meant for an agent (types
 * step_observation and embed_*): queued for its session. Any thread. */
void oyk_agents_world_line(struct oyk_agents *a, const char *line, size_t len);
/* The shared World ended: its bodies are gone. Any thread. */
void oyk_agents_world_gone(struct oyk_agents *a);

/* A session for an authenticated socket; user is the caller's. Its
 * session_open waits in the outbox. NULL when out of memory. */
struct oyk_agent *oyk_agent_open(struct oyk_agents *a,
				 const struct oyk_key_owner *owner, void *user);
void *oyk_agent_user(const struct oyk_agent *s);
/* A text message from the client. */
int oyk_agent_message(struct oyk_agent *s, const char *text, size_t len);
/* Take the World's lines and the steps past their budget (at now, wall
 * seconds); call after a wake and at oyk_agent_deadline. */
void oyk_agent_pump(struct oyk_agent *s, double now);
/* When to pump next at the latest; INFINITY: only after a wake. */
double oyk_agent_deadline(const struct oyk_agent *s);
/* Move the next message for the client into out: 1, or 0 when none. */
int oyk_agent_take(struct oyk_agent *s, struct oyk_buf *out);
/* Once the outbox is empty: the close code the socket must close with
 * (and its reason), or 0 to stay open. */
int oyk_agent_close_code(const struct oyk_agent *s, const char **reason);
/* The socket is gone (dropped: without release) or the server stops:
 * the body is released and recorded; s is freed. */
void oyk_agent_close(struct oyk_agent *s, int dropped);

/* ------------------------------------------------------------------ */
/* compact — the streams' compact encoding (?format=compact)           */
/* ------------------------------------------------------------------ */

/* The compact encoding of one stream's frames (oyk-serve(1)): a roster
 * text message when what frames hold constant changes, and the poses
 * as a binary message per frame. */
struct oyk_compact;
/* For the World's frames (world 1) or the Lab's (0); NULL when out of
 * memory. */
struct oyk_compact *oyk_compact_new(int world);
void oyk_compact_free(struct oyk_compact *c);
/* Encode the frame line (oyk(7) FRAMES): its binary frame into frame and, when the
 * roster changed with it, the new roster into roster (else roster is
 * left empty). -1 (both empty) when line is not a frame. */
int oyk_compact_frame(struct oyk_compact *c, const char *line, size_t len,
		      struct oyk_buf *roster, struct oyk_buf *frame);

/* ------------------------------------------------------------------ */
/* hub — fan-out of frames and events to subscribers                   */
/* ------------------------------------------------------------------ */

#define OYK_HUB_FRAMES 16   /* frames a stream keeps */
#define OYK_HUB_EVENTS 1024 /* events a stream keeps */

/* One published message. data is NUL-terminated and preceded by the
 * hub's headroom bytes, which whoever sends it may write into (as
 * libwebsockets writes its frame header before the payload). */
struct oyk_hub_msg {
	uint64_t seq; /* order of publication in its stream */
	int event;    /* 1 an event (never skipped), 0 a frame */
	size_t len;
	char *data;
};

/* Where one subscriber is in a stream; plain data, owned by the caller. */
struct oyk_hub_cursor {
	uint64_t next_event, next_frame;
	uint64_t dropped; /* frames skipped because it was behind */
	int want_state;   /* the stream's state is still to be given */
};

struct oyk_hub;

/* A hub of `streams` streams; NULL when out of memory. */
struct oyk_hub *oyk_hub_new(int streams, size_t headroom);
void oyk_hub_free(struct oyk_hub *h);
/* Publish a copy of the len bytes of data (thread-safe); -1 when out of
 * memory. */
int oyk_hub_publish(struct oyk_hub *h, int stream, int event,
		    const char *data, size_t len);
/* A subscriber of stream left (one oyk_hub_join each). */
void oyk_hub_leave(struct oyk_hub *h, int stream);
/* How many subscribers stream has (joined, not yet left). */
int oyk_hub_subscribers(struct oyk_hub *h, int stream);
/* Frames and events published on stream so far. */
void oyk_hub_counts(struct oyk_hub *h, int stream, uint64_t *frames,
		    uint64_t *events);
/* Set the stream's state (a copy of data): the message a subscriber gets
 * first when it joins, before anything else (e.g. the roster the frames
 * refer to; later changes go out as events). -1 when out of memory. */
int oyk_hub_set_state(struct oyk_hub *h, int stream, const char *data,
		      size_t len);
/* Start a subscriber: the stream's state, if any, then every event from
 * now on, and the latest frame. */
void oyk_hub_join(struct oyk_hub *h, int stream, struct oyk_hub_cursor *c);
/* The next message due to c, in publication order: its events all, its
 * frames skipping to the newest when more than half of those kept are
 * waiting. 1 with *out (a reference the caller gives back with
 * oyk_hub_release), 0 when nothing is due, -1 when c has fallen so far
 * behind that an event it has not had is gone. Thread-safe. */
int oyk_hub_next(struct oyk_hub *h, int stream, struct oyk_hub_cursor *c,
		 struct oyk_hub_msg **out);
void oyk_hub_release(struct oyk_hub *h, struct oyk_hub_msg *m);
/* 1 when a message is due to c (oyk_hub_next would give one, or -1), 0
 * otherwise; c is not moved. Thread-safe. */
int oyk_hub_waiting(struct oyk_hub *h, int stream,
		    const struct oyk_hub_cursor *c);

/* ------------------------------------------------------------------ */
/* child — a tool run as a supervised child process                     */
/* ------------------------------------------------------------------ */

struct oyk_child_opts {
	const char *name; /* in messages, e.g. "evolve" */
	/* the command line of the next start (argv[0] looked up in PATH);
	 * called on the supervisor's thread before every start, and must
	 * stay valid until the next call */
	char *const *(*args)(void *ctx);
	int want_stdin;   /* give it a pipe to write to (oyk_child_write);
			     otherwise its stdin is /dev/null */
	/* all optional, called on the supervisor's thread: each line of its
	 * stdout (without the newline; an unfinished last line is dropped);
	 * started (running 1) or ended (running 0, with waitpid's status);
	 * a message worth logging; 0 to hold the next start until
	 * oyk_child_wake */
	void (*line)(void *ctx, const char *line, size_t len);
	void (*state)(void *ctx, int running, int status);
	void (*log)(void *ctx, const char *msg);
	int (*may_start)(void *ctx);
	void *ctx;
	double backoff_min, backoff_max; /* seconds; 0: 0.5 and 30 */
	size_t queue_max; /* stdin bytes queued at most; 0: OYK_CHILD_QUEUE_MAX */
};

/* What a child's stdin may hold queued, not yet read by the child. */
#define OYK_CHILD_QUEUE_MAX (1u << 20)

struct oyk_child;

/* Start supervising: the child is started (when may_start allows), its
 * stdout read, and restarted after it ends, waiting backoff_min seconds,
 * doubled after each death up to backoff_max, reset once a child has
 * lived 30 s. Its stderr is the server's. NULL with a message. */
struct oyk_child *oyk_child_start(const struct oyk_child_opts *o, char *err,
				  size_t errsz);
/* Queue len bytes for the running child's stdin, written whole (never
 * interleaved with another call's) by a thread of the child's own: the
 * caller never waits. 0 when queued; -1 when no child runs (or it has no
 * stdin); -2 when the queue is full (queue_max: the child reads too
 * slowly), nothing queued. Bytes queued for a child that ends are
 * dropped. Thread-safe. */
int oyk_child_write(struct oyk_child *c, const char *data, size_t len);
/* Bytes queued or being written now; *refused (optional) the writes
 * refused as full so far. */
size_t oyk_child_queued(struct oyk_child *c, long *refused);
/* Send sig to the running child's process group; -1 when none runs. */
int oyk_child_signal(struct oyk_child *c, int sig);
/* Send sig to it and start it again at once, without the back-off. */
void oyk_child_restart(struct oyk_child *c, int sig);
/* Look at may_start again. */
void oyk_child_wake(struct oyk_child *c);
/* 1 while a child runs; how many times one was started. */
int oyk_child_running(struct oyk_child *c);
int oyk_child_starts(struct oyk_child *c);
/* Stop supervising: send sig to the child's process group, SIGKILL after
 * grace seconds if it is still there, wait for it, free c. Waits: call it
 * from a thread that may (the agents stop sandboxes on threads of their
 * own). A child also gets SIGTERM when the server dies. */
void oyk_child_stop(struct oyk_child *c, int sig, double grace);

/* ------------------------------------------------------------------ */
/* api — the REST answers of the live site                              */
/* ------------------------------------------------------------------ */

/* What the server knows beyond the record, from its children. */
struct oyk_live_resident {
	char id[OYK_ID_LEN + 1];
	char lineage[40];
	double fitness_origin;
	double born; /* the World's uptime at its spawn */
	int slot;
};

struct oyk_live {
	int biosphere_active;     /* its child is running and has framed */
	double biosphere_uptime;  /* seconds since the World (re)began */
	int residents_count;
	struct oyk_live_resident residents[OYK_RESIDENTS_MAX];
	char biosphere_stats[1024]; /* its latest biosphere_stats, or "" */
	int evolve_running;
	int paused;
	/* the World's control channel (its stdin): bytes queued, writes
	 * refused as full (oyk_child_queued) */
	size_t world_queued;
	long world_refused;
};

struct oyk_api;

/* Answers over the db at db_path, opened read-only once it exists; NULL
 * when out of memory. */
struct oyk_api *oyk_api_new(const char *db_path);
void oyk_api_free(struct oyk_api *a);
/* Answer GET path (query: the raw query string, %-escapes and '+' not
 * yet decoded, or NULL) into out as JSON; returns the HTTP status: 200;
 * 400 on a bad argument or an empty genome id; 404 for an unknown
 * genome, run or endpoint; 503 when the record cannot be read. Paths:
 * /api/stats, /api/lineage (oyk-serve(1) REST, exactly), /api/genome/ID (the stored
 * genome_json, byte for byte), /api/generations?run=&from=&limit=,
 * /api/biosphere, /api/run, and
 * /api/dataset/genomes?limit=&cursor=&run=&generation=&fitness=&lineage=
 * (a page of genomes in rowid order after the cursor, each without its
 * genome_json, and "next_cursor", null at the end; a page reads at most
 * 4096 rows, so a short or empty page with a cursor is not the end; an
 * unknown or repeated parameter is a 400), and
 * /api/dataset/trajectories?genome=ID (as oyk_api_trajectory_new; its
 * format=parquet is not answered here). One thread at a time. */
int oyk_api_get(struct oyk_api *a, const char *path, const char *query,
		const struct oyk_live *live, struct oyk_buf *out);
/* An export that GET /api/dataset/exports asked for. */
struct oyk_api_export;
/* Start the export of /api/dataset/exports?table=T&format=F&filters
 * (query raw, as for oyk_api_get; the filters those of
 * /api/dataset/genomes) on a read-only connection of its own, so that
 * the download is one snapshot however long it takes. Returns it (the
 * caller's, freed with oyk_api_export_free) with *status 200, *type its
 * MIME type (static) and filename "oyk-<table>.<format>"; NULL with
 * *status 400 (a bad or missing table or format, a bad filter, one the
 * table does not have) or 503 (no record yet, or one that cannot be
 * read) and the JSON error in out. */
struct oyk_api_export *oyk_api_export_new(struct oyk_api *a, const char *query,
					  const char **type,
					  char filename[48], int *status,
					  struct oyk_buf *out);
/* The next bytes of the file, as oyk_export_next. */
int oyk_api_export_next(struct oyk_api_export *x, struct oyk_buf *out,
			char *err, size_t errsz);
void oyk_api_export_free(struct oyk_api_export *x);
/* Answer GET /api/dataset/trajectories?genome=ID[&format=json|parquet]
 * (query raw). format=parquet: the trajectories export of that genome
 * (the long format, one row per sample), checked whole before it starts,
 * returned as by oyk_api_export_new with filename
 * "trajectory-<id>.parquet". Otherwise NULL with *status and the answer
 * in out: 200 and the trajectory column by column, {"genome_id",
 * "run_id", "generation" (the run generation that evaluated it), "hz",
 * "n_joints", "n_samples", "fitness" (the genome's), "sha256",
 * "columns": {"t", "fitness_so_far": [n_samples], "joint_angles",
 * "actions": [n_joints][n_samples], "root_velocity": [3][n_samples],
 * "root_pose": [7][n_samples] (x y z qw qx qy qz)}}, values as the
 * export writes them; or the JSON error: 400 a missing or malformed
 * genome id, an unknown format or parameter; 404 an unknown genome, or
 * one whose trajectory was not recorded (the message says which); 500 a
 * damaged trajectory; 503 a record that cannot be read. */
struct oyk_api_export *oyk_api_trajectory_new(struct oyk_api *a,
					      const char *query,
					      const char **type,
					      char filename[64], int *status,
					      struct oyk_buf *out);
/* Count the record now (before serving: on a big record the first count
 * reads its indexes, tens of milliseconds); 0, or -1 when it cannot be
 * read (the requests will say why). */
int oyk_api_warm(struct oyk_api *a);
/* 1 when path is one of the GET endpoints above, /api/dataset/exports
 * and /api/dataset/trajectories among them (for 405 on others). */
int oyk_api_known(const char *path);

/* ------------------------------------------------------------------ */
/* peer — a client's address, and connections counted by address       */
/* ------------------------------------------------------------------ */

#define OYK_PEER_ADDR_MAX 48 /* an IPv6 address, numeric, and its NUL */

struct sockaddr;

/* The numeric address of sa into out (an IPv4 client of a dual-stack
 * socket as a.b.c.d, not ::ffff:a.b.c.d); -1 for another family or a
 * buffer too small. */
int oyk_peer_address(const struct sockaddr *sa, size_t len, char *out,
		     size_t outsz);
/* 1 when addr is one of list's addresses (separated by commas or
 * spaces, compared in canonical form); 0 otherwise. */
int oyk_peer_trusted(const char *list, const char *addr);
/* 0 when every entry of list is a numeric address; -1 naming the first
 * that is not. */
int oyk_peer_list_valid(const char *list, char *err, size_t errsz);
/* The client an X-Forwarded-For value names: its rightmost entry (the
 * one the nearest proxy appended), canonical, into out; -1 when that
 * entry is not an address. */
int oyk_peer_forwarded(const char *xff, char *out, size_t outsz);

/* Connections held by address, in a table of cap addresses (heap; free
 * with oyk_peers_free). */
struct oyk_peers;
struct oyk_peers *oyk_peers_new(size_t cap);
void oyk_peers_free(struct oyk_peers *p);
/* One more connection for addr: its slot (for oyk_peers_give), -1 when
 * addr holds limit already (0: no limit), -2 when the table is full. */
int oyk_peers_take(struct oyk_peers *p, const char *addr, unsigned limit);
/* The connection taken at slot has ended (a slot not held: no-op). */
void oyk_peers_give(struct oyk_peers *p, int slot);
/* Remember that connection key (any pointer, e.g. its wsi) holds slot;
 * -1 for a slot not held. oyk_peers_release(key) then gives it back:
 * 1 when key held one, 0 otherwise. */
int oyk_peers_bind(struct oyk_peers *p, const void *key, int slot);
int oyk_peers_release(struct oyk_peers *p, const void *key);
/* The connections addr holds; with addr NULL, all of them. */
unsigned oyk_peers_held(const struct oyk_peers *p, const char *addr);
/* The addresses holding at least one connection. */
size_t oyk_peers_addresses(const struct oyk_peers *p);

/* ------------------------------------------------------------------ */
/* bucket — a token bucket per client address (REST's fair share)      */
/* ------------------------------------------------------------------ */

/* Buckets of burst tokens refilled at rate per second, for up to about
 * cap addresses at once (heap; free with oyk_buckets_free). rate 0: no
 * limit. NULL when out of memory. */
struct oyk_buckets;
struct oyk_buckets *oyk_buckets_new(double rate, double burst, size_t cap);
void oyk_buckets_free(struct oyk_buckets *b);
/* One token of addr's bucket at time now (seconds, monotonic): 0 when
 * taken, else the seconds until one is there (> 0). */
double oyk_buckets_take(struct oyk_buckets *b, const char *addr, double now);
/* Tokens taken and requests refused so far. */
void oyk_buckets_counts(const struct oyk_buckets *b, uint64_t *taken,
			uint64_t *refused);

/* ------------------------------------------------------------------ */
/* server — the live site on one port (libwebsockets)                  */
/* ------------------------------------------------------------------ */

/* hub streams: the JSON ones (oyk(7) FRAMES), and the same in the compact encoding */
enum { OYK_STREAM_LAB, OYK_STREAM_WORLD, OYK_STREAM_LAB_COMPACT,
       OYK_STREAM_WORLD_COMPACT, OYK_STREAMS };

/* Exports (GET /api/dataset/exports, trajectories as Parquet) streaming
 * at once, per client address, and the life of each (oyk-serve(1)). */
#define OYK_EXPORTS_MAX 8
#define OYK_EXPORTS_MAX_LIMIT 256
#define OYK_EXPORTS_PER_CLIENT 2
#define OYK_EXPORT_MAX_LIFE 600.0
/* Connections at once, from one address (trusted proxies aside), and
 * the addresses trusted to forward a client's (oyk-serve(1), LIMITS). */
#define OYK_SERVE_CONNECTIONS 4096
#define OYK_SERVE_PER_ADDRESS 64
#define OYK_SERVE_TRUSTED_PROXIES "127.0.0.1,::1"
/* REST requests (/api/...) per client address: a bucket of this many,
 * refilled at this rate per second (oyk-serve(1), LIMITS). */
#define OYK_SERVE_REST_RATE 50.0
#define OYK_SERVE_REST_BURST 200
/* Threads that make the REST answers, each with its own connection to
 * the record, so that no query runs on the service thread. */
#define OYK_SERVE_READERS 2

struct oyk_serve_opts {
	const char *host;        /* address to listen on; NULL: all */
	int port;
	const char *web_dir;     /* the static pages */
	const char *admin_token; /* NULL: pause and resume answer 403 */
	int idle_timeout;        /* seconds a WebSocket client with messages
				    due may go without taking any before it
				    is closed; 0: 30 */
	struct oyk_hub *hub;     /* OYK_STREAMS streams, headroom LWS_PRE */
	struct oyk_api *api;     /* used on the service thread only */
	/* a snapshot of the live state; pause (1) or resume (0) evolution,
	 * 0 when done */
	void (*live)(void *ctx, struct oyk_live *out);
	int (*pause)(void *ctx, int paused);
	void *ctx;
	volatile int *stop;      /* oyk_server_run returns once it is set
				    (and oyk_server_wake was called) */
	struct oyk_agents *agents; /* /embed/v1; NULL: not served */
	struct oyk_replays *replays; /* /replay; NULL: not served */
	int exports_max;         /* exports streaming at once; 0: OYK_EXPORTS_MAX */
	int exports_per_client;  /* of them per client address; 0: the default */
	double export_max_life;  /* seconds an export (its snapshot) may
				    last; 0: OYK_EXPORT_MAX_LIFE */
	int no_deflate;          /* 1: permessage-deflate is not offered */
	int deflate_compact;     /* 1: offered on ?format=compact streams too */
	const char *tls_cert;    /* PEM certificate (chain) file: everything
				    on the port is TLS; NULL: plain HTTP */
	const char *tls_key;     /* its PEM private key (unencrypted); set
				    with tls_cert, or neither */
	int max_connections;     /* TCP connections at once; 0: the default */
	int max_per_address;     /* of them from one address; 0: the
				    default, < 0: no limit */
	double rest_rate;        /* REST requests per second per client;
				    0: the default, < 0: no limit */
	int rest_burst;          /* its bucket; 0: the default */
	int readers;             /* threads making REST answers; 0: the
				    default, < 0: none (made on the service
				    thread) */
	double query_delay;      /* seconds each REST query waits first: a
				    slow query, for tests; 0 */
	const char *trusted_proxies; /* addresses (commas) whose
				    X-Forwarded-For names the client, and
				    spared the per-address cap; NULL: the
				    default, "": none */
};

struct oyk_server;

/* The MIME type of a file name, by its extension (static). */
const char *oyk_mime_type(const char *path);
/* Where uri leads under root (an absolute, resolved path): "/", "/lab",
 * "/world", "/docs" and "/dataset" are their .html pages; other paths
 * are files under root. 200 with the file's resolved path in out; 404
 * for anything else: a directory, a missing file, a hidden one, any
 * "..", "%" or control character, a link leading out of root; 400 for a
 * uri that is not a path. */
int oyk_static_resolve(const char *root, const char *uri, char *out,
		       size_t outsz);
/* Listen; NULL with a message when the port cannot be had. */
struct oyk_server *oyk_server_new(const struct oyk_serve_opts *o, char *err,
				  size_t errsz);
/* Serve until *stop is set; -1 on a failure of the event loop. */
int oyk_server_run(struct oyk_server *s);
/* Set the ctx its callbacks get (made after the server, before it runs). */
void oyk_server_set_ctx(struct oyk_server *s, void *ctx);
/* The headroom the hub's messages need (LWS_PRE). */
size_t oyk_server_headroom(void);
/* From any thread: new messages in the hub, or *stop was set. */
void oyk_server_wake(struct oyk_server *s);
void oyk_server_free(struct oyk_server *s);

/* ------------------------------------------------------------------ */
/* site — the children oyk-serve composes, and the live state          */
/* ------------------------------------------------------------------ */

struct oyk_site_opts {
	const char *db_path;
	const char *bin_dir;  /* where the oyk-* tools are; NULL: PATH */
	int jobs;             /* oyk-evolve's threads */
	double duration;      /* seconds per evaluation of a new run; 0: 15 */
	double density;       /* creature geoms of a new run, kg/m³; 0: 100 */
	int residents;        /* the World's; 0: 10 */
	int record_hz;        /* oyk-evolve records trajectories at this
				 rate; 0: not */
	double age_out;       /* the World's residents' lifespan; 0: 300 s */
	double stall_window;  /* the World's stalled window (oyk-biosphere
				 --stall-window); 0: its default, < 0: off */
	const char *eval_cmd; /* oyk-evolve --eval-cmd; NULL: in-process */
	double eval_timeout;  /* its --eval-timeout: 0 oyk-evolve's default,
				 < 0 none */
	struct oyk_hub *hub;  /* OYK_STREAMS streams */
	/* optional: the hub has news (from the children's threads); a
	 * message worth logging */
	void (*wake)(void *ctx);
	void (*log)(void *ctx, const char *msg);
	/* optional, from the World's thread: a line for an embodied agent
	 * (kept off the public stream); the World ended */
	void (*agent_line)(void *ctx, const char *line, size_t len);
	void (*world_gone)(void *ctx);
	void *ctx;
};

struct oyk_site;

/* Start the three children: oyk-evolve --resume (or a new open-ended
 * run when the record has none to resume) unless paused, oyk-biosphere,
 * and the Lab renderer oyk-eval --frames --realtime, fed one genome at a
 * time: a new best as soon as it appears (cutting short what is shown),
 * otherwise the best newly evaluated genome of the latest generation,
 * otherwise the last one again. Evolution events and Lab frames go to
 * OYK_STREAM_LAB, the World's lines to OYK_STREAM_WORLD. A child that
 * dies is restarted with back-off. The paused state is the file
 * "<db>.paused". */
struct oyk_site *oyk_site_start(const struct oyk_site_opts *o, char *err,
				size_t errsz);
/* Write a line to the World's control channel (its stdin); -1 when it is
 * not running. Thread-safe. */
int oyk_site_world_write(struct oyk_site *s, const char *line, size_t len);
/* A snapshot of the live state (thread-safe). */
void oyk_site_live(struct oyk_site *s, struct oyk_live *out);
/* Pause (SIGINT: oyk-evolve stops once the generation in flight is
 * committed, and is not started again) or resume (oyk-evolve --resume);
 * -1 when the paused state cannot be recorded. */
int oyk_site_pause(struct oyk_site *s, int paused);
/* Stop every child (evolution commits the generation in flight) and free
 * s. */
void oyk_site_stop(struct oyk_site *s);

/* ------------------------------------------------------------------ */
/* replay — one stored genome's evaluation streamed to one client      */
/* ------------------------------------------------------------------ */

#define OYK_REPLAY_DEFAULT 4 /* replays at once, by default */
#define OYK_REPLAY_MAX 64

struct oyk_replay_opts {
	const char *db_path;  /* the record (read-only) */
	const char *eval_bin; /* oyk-eval */
	int max;              /* replays at once; 0: OYK_REPLAY_DEFAULT */
	void (*wake)(void *ctx); /* a replay has a line (any thread) */
	void *ctx;
};
struct oyk_replays;
struct oyk_replay;
/* The replays of one server; NULL when out of memory. */
struct oyk_replays *oyk_replays_new(const struct oyk_replay_opts *o);
/* Kill every replay's child and free rs. */
void oyk_replays_free(struct oyk_replays *rs);

#endif /* OYK_SITE_H */
