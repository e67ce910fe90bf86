/* helpers.h — shared by the unit tests: cmocka, liboyk, fixtures. */
#ifndef OYK_TEST_HELPERS_H
#define OYK_TEST_HELPERS_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "oyk.h"

/* cmocka 1.1.5 (Debian 12) has no double assertions. */
#define assert_near(a, b, eps)                                               \
	do {                                                                 \
		double a_ = (a), b_ = (b);                                   \
		if (!(fabs(a_ - b_) <= (eps)))                               \
			fail_msg("%s = %.17g, expected %.17g (within %g)", #a, \
				 a_, b_, (double)(eps));                     \
	} while (0)

/* Read a fixture (tests/fixtures/NAME) into a new NUL-terminated string;
 * the tests run from the repository root. */
static inline char *fixture(const char *name, size_t *len)
{
	char path[256];
	snprintf(path, sizeof path, "tests/fixtures/%s", name);
	FILE *f = fopen(path, "rb");
	assert_non_null(f);
	char *buf = NULL;
	size_t cap = 0, n = 0, r;
	do {
		if (n + 4096 + 1 > cap)
			buf = realloc(buf, cap = 2 * cap + 8192);
		r = fread(buf + n, 1, 4096, f);
		n += r;
	} while (r > 0);
	fclose(f);
	while (n && buf[n - 1] == '\n')
		n--;
	buf[n] = '\0';
	if (len)
		*len = n;
	return buf;
}

/* The 4-segment fixture genome, parsed. */
static inline void fixture_genome(struct oyk_genome *g)
{
	size_t n;
	char err[256] = "";
	char *text = fixture("g4.json", &n);
	int rc = oyk_genome_parse(g, text, n, err, sizeof err);
	if (rc)
		fprintf(stderr, "fixture: %s\n", err);
	assert_int_equal(rc, 0);
	free(text);
}

/* A fresh folder /tmp/oyk-test-TAG-XXXXXX into dir (64 bytes), and its
 * removal with everything in it: the setup and teardown of tests that
 * make files. */
static inline void temp_dir_make(char dir[64], const char *tag)
{
	snprintf(dir, 64, "/tmp/oyk-test-%s-XXXXXX", tag);
	assert_non_null(mkdtemp(dir));
}

static inline int temp_dir_remove(const char *dir)
{
	char cmd[128];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	return system(cmd);
}

#endif
