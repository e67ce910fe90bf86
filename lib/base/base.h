/*
 * base.h — liboyk's base layer (lib/base/): byte buffers and number
 * formatting, the seeded generator, clocks, genome ids, JSON Lines, the
 * tools' option values. Depends on libc and Jansson alone; every other
 * layer builds on it.
 *
 * The library never prints and never exits: a function that can fail
 * returns 0 on success and -1 on failure (or NULL), and writes a one-line,
 * lower-case message into the caller's buffer `err` of `errsz` bytes.
 *
 * Ownership: whatever a function returns on the heap is the caller's, freed
 * with the matching oyk_*_free(); every oyk_*_free(NULL) is a no-op. Structs
 * passed by pointer are borrowed for the duration of the call only.
 */
#ifndef OYK_BASE_H
#define OYK_BASE_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <sys/types.h>

#include <jansson.h>

#define OYK_VERSION "0.1.0"

/* Exit codes, the same for every tool (oyk(7)). */
enum oyk_exit {
	OYK_EXIT_OK = 0,       /* success */
	OYK_EXIT_FAILURE = 1,  /* runtime or I/O failure */
	OYK_EXIT_USAGE = 2,    /* bad options */
	OYK_EXIT_REJECTED = 3, /* some input records were rejected; the
				  valid ones were processed and written */
	OYK_EXIT_MUJOCO = 4,   /* MuJoCo could not compile or simulate a
				  model */
};

/* ------------------------------------------------------------------ */
/* buf — growable byte buffers and number formatting                   */
/* ------------------------------------------------------------------ */

/* A growable, always NUL-terminated byte string. Zero-initialise, or use
 * OYK_BUF_INIT; release with oyk_buf_free(). */
struct oyk_buf {
	char *data;
	size_t len;
	size_t cap;
};
#define OYK_BUF_INIT { NULL, 0, 0 }

/* Append printf-formatted text. Aborts the process on out-of-memory, the
 * one failure the library does not report (as jansson and MuJoCo do). */
void oyk_buf_printf(struct oyk_buf *b, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));
/* Append a NUL-terminated string. */
void oyk_buf_puts(struct oyk_buf *b, const char *s);
/* Append n bytes. */
void oyk_buf_append(struct oyk_buf *b, const char *s, size_t n);
/* Append the shortest decimal form of x that parses back to exactly x
 * (at most 17 significant digits; "1.0", never "1"). */
void oyk_buf_real(struct oyk_buf *b, double x);
/* As oyk_buf_real, and "null" for a NaN or an infinity (JSON has none). */
void oyk_buf_real_or_null(struct oyk_buf *b, double x);
/* Append the fewest significant digits that read back (strtof) as the
 * float32 nearest x ("1.0", never "1"); "null" when that is not finite:
 * the text of a trajectory's float32 values. */
void oyk_buf_f32(struct oyk_buf *b, double x);
/* Append x rounded to the nearest multiple of 10^-decimals (decimals in
 * 0..9), trailing zeros dropped but one kept ("0.5", "1.0", "-0.0012";
 * never "-0.0"): the fixed precision of frames. Values too large for it
 * and non-finite ones are printed as oyk_buf_real does. */
void oyk_buf_fixed(struct oyk_buf *b, double x, int decimals);
/* Empty the buffer, keeping its storage. */
void oyk_buf_reset(struct oyk_buf *b);
/* Release the storage; the buffer is empty and reusable afterwards. */
void oyk_buf_free(struct oyk_buf *b);
/* 1 if s[0..n) is well-formed UTF-8 (no overlong forms, surrogates or
 * code points past U+10FFFF), else 0. */
int oyk_utf8_valid(const char *s, size_t n);
/* What went wrong, for a caller that must tell failures apart (an exit
 * status, an HTTP status): a call that can fail returns 0 on success and,
 * on failure, -1 or one of these, with the message in err. All are
 * negative, so `if (rc)` and `rc < 0` mean "it failed" whatever the kind;
 * callers decide by the kind, never by the message's text. */
enum oyk_error {
	OYK_E_FAIL = -1,       /* a runtime or I/O failure: the default */
	OYK_E_INPUT = -2,      /* what the caller gave is not valid */
	OYK_E_MUJOCO = -3,     /* MuJoCo could not compile or build a model */
	OYK_E_UNSTABLE = -4,   /* the simulation went unstable */
	OYK_E_NOT_RECORD = -5, /* the file is no oyk record (or no SQLite) */
	OYK_E_FILTER = -6,     /* a filter the table cannot apply */
	OYK_E_NOT_FOUND = -7,  /* no such run, genome or trajectory */
	OYK_E_DAMAGED = -8,    /* what the record holds does not decode */
	OYK_E_RECORD = -9,     /* the record cannot be read (now) */
};
/* Write a printf-formatted message into err (errsz bytes); returns -1
 * (OYK_E_FAIL), so that `return oyk_errf(...)` reports a failure. */
int oyk_errf(char *err, size_t errsz, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
/* As oyk_errf, returning kind. */
int oyk_errk(char *err, size_t errsz, enum oyk_error kind, const char *fmt,
	     ...) __attribute__((format(printf, 4, 5)));
/* Format x as oyk_buf_real does into out (at least 32 bytes); returns out. */
char *oyk_fmt_real(char out[32], double x);

/* ------------------------------------------------------------------ */
/* rng — the seeded generator                                          */
/* ------------------------------------------------------------------ */

/* xoshiro256** (Blackman & Vigna, 2018), its 256-bit state seeded from a
 * 64-bit seed by splitmix64. All randomness in oyk flows from one of these,
 * passed explicitly; the state is plain data, so copying it checkpoints it. */
struct oyk_rng {
	uint64_t s[4];
};

/* Seed the generator; the same seed always yields the same sequence. */
void oyk_rng_seed(struct oyk_rng *r, uint64_t seed);
/* Seed stream `name` of a seed: tools that share a seed (oyk-random
 * --seed 1 | oyk-mutate --seed 1) still draw unrelated numbers and ids. */
void oyk_rng_seed_stream(struct oyk_rng *r, uint64_t seed, const char *name);
/* FNV-1a of n bytes: the one hash of names, ids and answers (for
 * tables, seeds and ETags; not for secrets). */
uint64_t oyk_rng_hash(const void *data, size_t n);
/* Seed from the operating system's entropy (getrandom); -1 on failure. */
int oyk_rng_seed_os(struct oyk_rng *r, char *err, size_t errsz);
/* Next 64 random bits. */
uint64_t oyk_rng_u64(struct oyk_rng *r);
/* Uniform double in [0, 1), 53 bits of precision. */
double oyk_rng_uniform(struct oyk_rng *r);
/* Uniform integer in [0, n), n > 0, without modulo bias. */
uint64_t oyk_rng_below(struct oyk_rng *r, uint64_t n);
/* Standard normal sample (Box–Muller; one draw of two uniforms each). */
double oyk_rng_normal(struct oyk_rng *r);

/* ------------------------------------------------------------------ */
/* clock — wall and monotonic time                                     */
/* ------------------------------------------------------------------ */

/* Unix seconds, for what the record stores. */
double oyk_clock_wall(void);
/* Seconds of a monotonic clock, for intervals and deadlines. */
double oyk_clock_mono(void);

/* ------------------------------------------------------------------ */
/* replace — an output made beside its place, renamed into it           */
/* ------------------------------------------------------------------ */

#define OYK_PATH_MAX 4096

/* A file or folder being made beside path, hidden as "DIR/.NAME.tmp-*",
 * so that path holds the whole output or what it held before. */
struct oyk_replace {
	char path[OYK_PATH_MAX]; /* where it goes */
	char tmp[OYK_PATH_MAX];  /* the temporary: "" once placed or removed */
	int dir;
};
/* Make the temporary beside path: a file (its fd, close-on-exec, the
 * caller's to close) or, with dir, a folder (0). Its mode is mode, or
 * with mode -1 what a new one would have under the umask. -1 with a
 * message (OYK_E_INPUT for a name too long). */
int oyk_replace_open(struct oyk_replace *r, const char *path, int dir,
		     int mode, char *err, size_t errsz);
/* Rename the temporary (written and closed) to its path and sync the
 * folder: a file replaces what is there; a folder is refused
 * (OYK_E_INPUT, "'PATH' exists") where something is, unless force, which
 * swaps it in and removes the old one. 0; 1 when placed but the old
 * folder could not be removed (the message says where it is); -1 with a
 * message, the temporary kept for oyk_replace_abort. */
int oyk_replace_place(struct oyk_replace *r, int force, char *err,
		      size_t errsz);
/* Remove the temporary, if any (a folder with what it holds). */
void oyk_replace_abort(struct oyk_replace *r);
/* rm -rf path, not following links; -1 with errno. */
int oyk_replace_remove_tree(const char *path);
/* fsync path (a folder with dir); -1 with errno. */
int oyk_replace_sync(const char *path, int dir);

/* ------------------------------------------------------------------ */
/* spawn — a command on pipes, in a process group of its own            */
/* ------------------------------------------------------------------ */

struct oyk_spawn_opts {
	const char *const *argv; /* NULL-ended; argv[0] is its $0 */
	const char *file;        /* what to execute; NULL: argv[0], looked
				    up in PATH */
	int want_stdin;          /* a pipe to write to; else /dev/null */
	int die_with_parent;     /* SIGTERM when the caller dies
				    (PR_SET_PDEATHSIG) */
	const char *env_name, *env_value; /* one variable set for it, or
					     NULL */
};

/* Start o's command with its stdout on a pipe (*out_fd, close-on-exec,
 * the caller's to close) and, with want_stdin, its stdin (*in_fd); its
 * signal mask cleared, SIGPIPE at its default, its own process group
 * (pid = pgid). The pid, or -1 with a message; a command that cannot be
 * executed exits 127. */
pid_t oyk_spawn(const struct oyk_spawn_opts *o, int *out_fd, int *in_fd,
		char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* id — genome ids                                                     */
/* ------------------------------------------------------------------ */

#define OYK_ID_LEN 32 /* lowercase hex digits, a UUID4 without dashes */

/* Write a new UUID4 id and its NUL into out. With r NULL the 128 bits come
 * from the operating system; otherwise from r (reproducible ids). */
int oyk_id_new(char out[OYK_ID_LEN + 1], struct oyk_rng *r, char *err,
	       size_t errsz);
/* 1 if s is exactly 32 lowercase hex digits, else 0. */
int oyk_id_valid(const char *s);

/* ------------------------------------------------------------------ */
/* jsonl — reading JSON Lines records                                  */
/* ------------------------------------------------------------------ */

/* A line reader over a FILE that counts lines for "stdin:LINE" messages.
 * Lines may be of any length; a final line without '\n' still counts. */
struct oyk_lines {
	FILE *f;
	const char *name; /* shown in messages, e.g. "stdin" */
	long lineno;
	char *line;
	size_t cap;
	size_t len;
};

/* Start reading f; name is borrowed. */
void oyk_lines_init(struct oyk_lines *l, FILE *f, const char *name);
/* Read the next line into l->line (without '\n'); 1 when one was read, 0 at
 * the end, -1 on a read error. */
int oyk_lines_next(struct oyk_lines *l);
void oyk_lines_free(struct oyk_lines *l);
/* 1 when the line is empty or only white space. */
int oyk_line_blank(const char *s, size_t n);
/* Append v as compact JSON, reals in their shortest exact form (as the
 * genome's own numbers are), members in their order. */
void oyk_json_print(struct oyk_buf *b, const json_t *v);
/* Append the n bytes of UTF-8 text s as a JSON string literal. */
void oyk_json_print_string(struct oyk_buf *b, const char *s, size_t n);
/* Append fmt as oyk_buf_printf does, where %j is a C string printed as
 * a JSON string through the one escaper (quotes included; NULL is null):
 * every string of a JSON text goes through it, none by "\"%s\"". Takes
 * %s %c %d %i %u %x with l, ll or z, %f %g %e, their flags, width and
 * precision, and %%. */
void oyk_json_printf(struct oyk_buf *b, const char *fmt, ...);
/* Make b the JSON error answer {"error": msg} (whatever it held); returns
 * status, so that `return oyk_json_error(out, 404, "...")` answers. */
int oyk_json_error(struct oyk_buf *b, int status, const char *msg);
/* Write b's bytes and a newline to f; -1 when the write failed. */
int oyk_write_line(FILE *f, const struct oyk_buf *b);
/* Parse one JSON Lines record into a new object: NULL with a message when
 * it is not a JSON object. The caller json_decref()s the result. */
json_t *oyk_json_record(const char *text, size_t n, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* parse — option values shared by the tools                           */
/* ------------------------------------------------------------------ */

/* Parse a decimal integer in [min, max]; -1 with a message naming opt. */
int oyk_parse_long(const char *s, long min, long max, long *out,
		   const char *opt, char *err, size_t errsz);
/* Parse an unsigned 64-bit seed (decimal, or 0x hex). */
int oyk_parse_seed(const char *s, uint64_t *out, const char *opt, char *err,
		   size_t errsz);
/* Parse a finite real in [min, max]. */
int oyk_parse_real(const char *s, double min, double max, double *out,
		   const char *opt, char *err, size_t errsz);

#endif /* OYK_BASE_H */
