/* fuzz.h — shared by the libFuzzer harnesses (docs/fuzzing.md): reading
 * the fuzz input as a sequence of decisions, failing with a message, and
 * the scratch folder a harness makes at init and removes at exit. */
#ifndef OYK_FUZZ_H
#define OYK_FUZZ_H

#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <sanitizer/common_interface_defs.h>

#include "oyk.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerInitialize(int *argc, char ***argv);

static char fuzz_dir[64];
static void fuzz_dir_remove(void);

/* An oracle failed: say what, and abort so libFuzzer keeps the input. */
static void fuzz_fail(const char *fmt, ...) __attribute__((format(printf, 1, 2),
							      noreturn));
static void fuzz_fail(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	fprintf(stderr, "\n==oracle== ");
	vfprintf(stderr, fmt, ap);
	fprintf(stderr, "\n");
	va_end(ap);
	fuzz_dir_remove();
	abort();
}

#define FUZZ_CHECK(cond, ...)                                                \
	do {                                                                 \
		if (!(cond))                                                 \
			fuzz_fail(__VA_ARGS__);                              \
	} while (0)

/* The input, consumed front to back; past its end every read gives 0 or
 * nothing, so that any input is a valid program of decisions. */
struct fin {
	const uint8_t *p;
	size_t n;
};

static inline int fin_left(const struct fin *f)
{
	return f->n > 0;
}

static inline unsigned fin_u8(struct fin *f)
{
	if (!f->n)
		return 0;
	f->n--;
	return *f->p++;
}

static inline unsigned fin_u16(struct fin *f)
{
	unsigned lo = fin_u8(f);
	return lo | fin_u8(f) << 8;
}

/* Up to max bytes, their count first (one byte); *len is how many. */
static inline const char *fin_bytes(struct fin *f, size_t max, size_t *len)
{
	size_t n = fin_u8(f);
	if (n > max)
		n = max;
	if (n > f->n)
		n = f->n;
	const char *s = (const char *)f->p;
	f->p += n;
	f->n -= n;
	*len = n;
	return s;
}

/* The bytes up to the next NUL (or the end), the NUL consumed: a C
 * string's worth of input, copied into a heap block of exactly its size
 * plus the NUL (so that ASan sees a read past it). Free it. */
static inline char *fin_cstr(struct fin *f)
{
	size_t n = 0;
	while (n < f->n && f->p[n])
		n++;
	char *s = malloc(n + 1);
	if (!s)
		abort();
	memcpy(s, f->p, n);
	s[n] = '\0';
	f->p += n;
	f->n -= n;
	if (f->n) {
		f->p++;
		f->n--;
	}
	return s;
}

/* A scratch folder made once at init (under /dev/shm when there is one:
 * the record's writes cost no disk there), removed at exit, and when a
 * sanitizer or an oracle ends the run. */
static void fuzz_dir_remove(void)
{
	if (fuzz_dir[0]) {
		char cmd[128];
		snprintf(cmd, sizeof cmd, "rm -rf '%s'", fuzz_dir);
		if (system(cmd))
			fprintf(stderr, "fuzz: cannot remove %s\n", fuzz_dir);
		fuzz_dir[0] = '\0';
	}
}

static inline const char *fuzz_dir_make(const char *tag)
{
	const char *base = access("/dev/shm", W_OK) ? "/tmp" : "/dev/shm";
	snprintf(fuzz_dir, sizeof fuzz_dir, "%s/oyk-fuzz-%s-XXXXXX", base, tag);
	if (!mkdtemp(fuzz_dir)) {
		perror("fuzz: mkdtemp");
		exit(1);
	}
	atexit(fuzz_dir_remove);
	__sanitizer_set_death_callback(fuzz_dir_remove);
	return fuzz_dir;
}

/* A path in the scratch folder (a static buffer). */
static inline const char *fuzz_path(const char *name)
{
	static char p[128];
	snprintf(p, sizeof p, "%s/%s", fuzz_dir, name);
	return p;
}

/* Die at init with a message. */
#define FUZZ_INIT_CHECK(cond, what, err)                                      \
	do {                                                                 \
		if (!(cond)) {                                               \
			fprintf(stderr, "fuzz init: %s: %s\n", what, err);   \
			exit(1);                                             \
		}                                                            \
	} while (0)

/* A valid JSON text of n bytes (Jansson), an object when object is 1. */
static inline int fuzz_json_ok(const char *s, size_t n, int object)
{
	json_error_t je;
	json_t *v = json_loadb(s, n, JSON_DECODE_ANY, &je);
	int ok = v && (!object || json_is_object(v));
	json_decref(v);
	return ok;
}

#endif
