/* parse — parsing option values, with messages that name the option. */
#include <errno.h>
#include <math.h>
#include <stdlib.h>

#include "base/base.h"

int oyk_parse_long(const char *s, long min, long max, long *out,
		   const char *opt, char *err, size_t errsz)
{
	char *end;
	errno = 0;
	long v = strtol(s, &end, 10);
	if (!*s || *end || errno) {
		snprintf(err, errsz, "%s: '%s' is not an integer", opt, s);
		return -1;
	}
	if (v < min || v > max) {
		snprintf(err, errsz, "%s: %ld is outside [%ld, %ld]", opt, v,
			 min, max);
		return -1;
	}
	*out = v;
	return 0;
}

int oyk_parse_seed(const char *s, uint64_t *out, const char *opt, char *err,
		   size_t errsz)
{
	char *end;
	errno = 0;
	/* strtoull would also take " 5", "+5" and "-1" (as 2^64 - 1) */
	const char *digits = (s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) ? s + 2 : s;
	if (!((*digits >= '0' && *digits <= '9') ||
	      (digits != s && ((*digits >= 'a' && *digits <= 'f') ||
			       (*digits >= 'A' && *digits <= 'F'))))) {
		snprintf(err, errsz, "%s: '%s' is not an unsigned integer", opt,
			 s);
		return -1;
	}
	int hex = s[0] == '0' && (s[1] == 'x' || s[1] == 'X');
	unsigned long long v = strtoull(hex ? s + 2 : s, &end, hex ? 16 : 10);
	if (hex && !s[2])
		end = (char *)s; /* "0x" alone */
	if (*end || end == s || errno) {
		snprintf(err, errsz, "%s: '%s' is not an unsigned 64-bit "
			 "integer", opt, s);
		return -1;
	}
	*out = v;
	return 0;
}

int oyk_parse_real(const char *s, double min, double max, double *out,
		   const char *opt, char *err, size_t errsz)
{
	char *end;
	errno = 0;
	double v = strtod(s, &end);
	if (!*s || *end || errno || !isfinite(v)) {
		snprintf(err, errsz, "%s: '%s' is not a finite number", opt, s);
		return -1;
	}
	if (v < min || v > max) {
		char a[32], b[32], c[32];
		snprintf(err, errsz, "%s: %s is outside [%s, %s]", opt,
			 oyk_fmt_real(a, v), oyk_fmt_real(b, min),
			 oyk_fmt_real(c, max));
		return -1;
	}
	*out = v;
	return 0;
}
