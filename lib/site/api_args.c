/* api_args — the query strings of the REST answers: %-decoding, the
 * dataset filters, page cursors. */
#include <math.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "site/siteint.h"

/* The value of name in a query string (name=value&...), NUL-terminated
 * into v; 0 when absent. No decoding is needed: every value we take is a
 * number. */
int oyk_api_query_arg(const char *q, const char *name, char *v, size_t vsz)
{
	size_t n = strlen(name);
	for (const char *p = q; p && *p;) {
		const char *amp = strchr(p, '&');
		size_t len = amp ? (size_t)(amp - p) : strlen(p);
		if (len > n && !strncmp(p, name, n) && p[n] == '=') {
			snprintf(v, vsz, "%.*s", (int)(len - n - 1), p + n + 1);
			return 1;
		}
		p = amp ? amp + 1 : NULL;
	}
	return 0;
}

int oyk_api_int_arg(const char *q, const char *name, long min, long max,
		   long *out, struct oyk_buf *body, int *status)
{
	char v[64], err[200];
	if (!oyk_api_query_arg(q, name, v, sizeof v))
		return 0;
	if (oyk_parse_long(v, min, max, out, name, err, sizeof err)) {
		*status = oyk_json_error(body, 400, err);
		return -1;
	}
	return 1;
}

static int hexval(char c)
{
	if (c >= '0' && c <= '9')
		return c - '0';
	if (c >= 'a' && c <= 'f')
		return c - 'a' + 10;
	if (c >= 'A' && c <= 'F')
		return c - 'A' + 10;
	return -1;
}

/* 1 when the n bytes of s are UTF-8 without control characters (what
 * may go into a message and a query as it is). */
static int clean_text(const char *s, size_t n)
{
	for (size_t i = 0; i < n; i++)
		if ((unsigned char)s[i] < 0x20 || s[i] == 0x7f)
			return 0;
	return oyk_utf8_valid(s, n);
}

/* Decode the n bytes of one query component (%XX escapes, '+' for a
 * space) into out; -1 on a broken escape, a control character, text that
 * is not UTF-8, or more than outsz - 1 bytes. */
static int decode(const char *s, size_t n, char *out, size_t outsz)
{
	size_t k = 0;
	for (size_t i = 0; i < n; i++) {
		char c = s[i];
		if (c == '+') {
			c = ' ';
		} else if (c == '%') {
			if (i + 2 >= n)
				return -1;
			int hi = hexval(s[i + 1]), lo = hexval(s[i + 2]);
			if (hi < 0 || lo < 0)
				return -1;
			c = (char)(hi << 4 | lo);
			i += 2;
		}
		if (k + 1 >= outsz)
			return -1;
		out[k++] = c;
	}
	out[k] = '\0';
	return clean_text(out, k) ? 0 : -1;
}

/* The next name=value pair of a raw query string at *p, both decoded
 * (value "" when there is no '='); empty pairs are skipped. 1 with a
 * pair, 0 at the end, -1 (message in err) on one that cannot be
 * decoded. */
int oyk_api_next_pair(const char **p, char *name, size_t namesz, char *value,
		     size_t valuesz, char *err, size_t errsz)
{
	const char *s = *p;
	while (s && *s == '&')
		s++;
	if (!s || !*s)
		return 0;
	const char *amp = strchr(s, '&');
	size_t len = amp ? (size_t)(amp - s) : strlen(s);
	const char *eq = memchr(s, '=', len);
	size_t nlen = eq ? (size_t)(eq - s) : len;
	*p = s + len;
	if (decode(s, nlen, name, namesz)) {
		oyk_errf(err, errsz, "a parameter name that cannot be read (a "
			 "broken %%-escape, control characters, not UTF-8, or "
			 "longer than %zu bytes)", namesz - 1);
		return -1;
	}
	if (decode(eq ? eq + 1 : "", eq ? len - nlen - 1 : 0, value, valuesz)) {
		oyk_errf(err, errsz, "%s: a value that cannot be read (a "
			 "broken %%-escape, control characters, not UTF-8, or "
			 "longer than %zu bytes)", name, valuesz - 1);
		return -1;
	}
	return 1;
}

/* Take one pair that is a filter (run, generation, fitness, lineage):
 * 0, or -1 with a message; an unknown name is told the endpoint's own
 * parameters (own) as well. */
int oyk_api_filter_pair(struct oyk_api_filters *d, const char *name,
		       const char *value, const char *own, char *err,
		       size_t errsz)
{
	static const char *const names[] = { "run", "generation", "fitness",
					     "lineage" };
	for (unsigned i = 0; i < 4; i++) {
		if (strcmp(name, names[i]))
			continue;
		if (d->seen & 1u << i)
			return oyk_errf(err, errsz, "%s is given twice", name);
		d->seen |= 1u << i;
		if (i == 3) {
			if (strlen(value) >= sizeof d->lineage)
				return oyk_errf(err, errsz, "lineage: a label "
						"has at most %zu bytes",
						sizeof d->lineage - 1);
			snprintf(d->lineage, sizeof d->lineage, "%s", value);
			value = d->lineage; /* must outlive the filter */
		}
		return oyk_export_filter_set(&d->filter, name, value, err, errsz);
	}
	return oyk_errf(err, errsz, "'%.64s' is not a parameter here (%s, run, "
			"generation, fitness, lineage)", name, own);
}

/* A cursor is the decimal rowid of the last genome of a page (clients
 * treat it as opaque): digits only, no leading zero, at least 1. */
int oyk_api_parse_cursor(const char *s, int64_t *out)
{
	if (*s < '1' || *s > '9' || strlen(s) > 19)
		return -1;
	uint64_t v = 0;
	for (const char *p = s; *p; p++) {
		if (*p < '0' || *p > '9')
			return -1;
		v = v * 10 + (uint64_t)(*p - '0');
	}
	if (v > INT64_MAX)
		return -1;
	*out = (int64_t)v;
	return 0;
}
