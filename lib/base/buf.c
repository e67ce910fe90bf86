/* buf — growable byte buffers and exact, short number formatting. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <string.h>

#include "base/base.h"

static void buf_reserve(struct oyk_buf *b, size_t extra)
{
	size_t need = b->len + extra + 1;
	if (need <= b->cap)
		return;
	size_t cap = b->cap ? b->cap : 256;
	while (cap < need)
		cap *= 2;
	char *p = realloc(b->data, cap);
	if (!p)
		abort();
	b->data = p;
	b->cap = cap;
}

void oyk_buf_append(struct oyk_buf *b, const char *s, size_t n)
{
	buf_reserve(b, n);
	if (n) /* s may be NULL then: an empty buffer's data */
		memcpy(b->data + b->len, s, n);
	b->len += n;
	b->data[b->len] = '\0';
}

void oyk_buf_puts(struct oyk_buf *b, const char *s)
{
	oyk_buf_append(b, s, strlen(s));
}

void oyk_buf_printf(struct oyk_buf *b, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(NULL, 0, fmt, ap);
	va_end(ap);
	if (n < 0)
		abort();
	buf_reserve(b, (size_t)n);
	va_start(ap, fmt);
	vsnprintf(b->data + b->len, (size_t)n + 1, fmt, ap);
	va_end(ap);
	b->len += (size_t)n;
}

void oyk_buf_reset(struct oyk_buf *b)
{
	b->len = 0;
	if (b->data)
		b->data[0] = '\0';
}

void oyk_buf_free(struct oyk_buf *b)
{
	free(b->data);
	b->data = NULL;
	b->len = b->cap = 0;
}

static int round_trips(char *out, double x, int prec)
{
	snprintf(out, 32, "%.*e", prec - 1, x);
	return strtod(out, NULL) == x;
}

int oyk_errf(char *err, size_t errsz, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(err, errsz, fmt, ap);
	va_end(ap);
	return -1;
}

int oyk_errk(char *err, size_t errsz, enum oyk_error kind, const char *fmt,
	     ...)
{
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(err, errsz, fmt, ap);
	va_end(ap);
	return kind;
}

char *oyk_fmt_real(char out[32], double x)
{
	if (!isfinite(x)) {
		/* JSON has no such numbers; callers never pass them, but a
		 * message about a bad value still needs to show something. */
		snprintf(out, 32, "%s", isnan(x) ? "nan" : x > 0 ? "inf" : "-inf");
		return out;
	}
	/* The fewest significant digits that read back as the same double
	 * (17 always suffice for IEEE binary64), laid out as Python's repr
	 * does: positional for exponents in [-4, 16), scientific beyond. */
	/* Most doubles (random weights) need 16 or 17 digits: try those
	 * first; only values that read back at 15 are searched below it. */
	int prec = 17;
	if (round_trips(out, x, 16)) {
		prec = 16;
		if (round_trips(out, x, 15)) {
			prec = 15;
			while (prec > 1 && round_trips(out, x, prec - 1))
				prec--;
		}
	}
	snprintf(out, 32, "%.*e", prec - 1, x);
	int exp = atoi(strchr(out, 'e') + 1);
	if (exp >= -4 && exp < 16) {
		int decimals = prec - 1 - exp;
		snprintf(out, 32, "%.*f", decimals > 0 ? decimals : 0, x);
		if (!strchr(out, '.'))
			strcat(out, ".0");
	}
	return out;
}

void oyk_buf_real(struct oyk_buf *b, double x)
{
	char tmp[32];
	oyk_fmt_real(tmp, x);
	oyk_buf_append(b, tmp, strlen(tmp));
}

void oyk_buf_real_or_null(struct oyk_buf *b, double x)
{
	if (!isfinite(x))
		oyk_buf_puts(b, "null");
	else
		oyk_buf_real(b, x);
}

void oyk_buf_f32(struct oyk_buf *b, double d)
{
	float x = (float)d;
	char s[32];
	if (!isfinite(x)) {
		oyk_buf_puts(b, "null");
		return;
	}
	/* 9 significant digits always suffice for IEEE binary32 */
	for (int p = 6; p <= 9; p++) {
		snprintf(s, sizeof s, "%.*g", p, (double)x);
		if (strtof(s, NULL) == x)
			break;
	}
	oyk_buf_puts(b, s);
	if (!strpbrk(s, ".e"))
		oyk_buf_puts(b, ".0");
}

int oyk_utf8_valid(const char *str, size_t n)
{
	const unsigned char *s = (const unsigned char *)str;
	size_t i = 0;
	while (i < n) {
		/* ASCII, the common case, eight bytes at a time */
		uint64_t w;
		while (i + 8 <= n) {
			memcpy(&w, s + i, 8);
			if (w & 0x8080808080808080ull)
				break;
			i += 8;
		}
		if (i >= n)
			break;
		unsigned c = s[i];
		if (c < 0x80) {
			i++;
			continue;
		}
		size_t k;
		unsigned lo = 0x80, hi = 0xbf;
		if (c >= 0xc2 && c <= 0xdf) {
			k = 1;
		} else if (c >= 0xe0 && c <= 0xef) {
			k = 2;
			if (c == 0xe0)
				lo = 0xa0;
			else if (c == 0xed)
				hi = 0x9f;
		} else if (c >= 0xf0 && c <= 0xf4) {
			k = 3;
			if (c == 0xf0)
				lo = 0x90;
			else if (c == 0xf4)
				hi = 0x8f;
		} else {
			return 0;
		}
		if (n - i <= k)
			return 0;
		if (s[i + 1] < lo || s[i + 1] > hi)
			return 0;
		for (size_t j = 2; j <= k; j++)
			if ((s[i + j] & 0xc0) != 0x80)
				return 0;
		i += k + 1;
	}
	return 1;
}

void oyk_buf_fixed(struct oyk_buf *b, double x, int decimals)
{
	static const double scale[] = { 1e0, 1e1, 1e2, 1e3, 1e4,
					1e5, 1e6, 1e7, 1e8, 1e9 };
	if (decimals < 0 || decimals > 9 || !isfinite(x) ||
	    fabs(x) * scale[decimals] > 9e15) {
		oyk_buf_real(b, x);
		return;
	}
	/* integer digits, written backwards: no printf, which was most of
	 * a frame's cost */
	long long v = llround(x * scale[decimals]);
	unsigned long long u = v < 0 ? 0ull - (unsigned long long)v
				     : (unsigned long long)v;
	char tmp[40], *p = tmp + sizeof tmp;
	int d = 0, kept = 0;
	for (; d < decimals; d++, u /= 10) {
		int digit = (int)(u % 10);
		if (!kept && !digit && d < decimals - 1)
			continue; /* a trailing zero */
		kept = 1;
		*--p = (char)('0' + digit);
	}
	if (!decimals)
		*--p = '0';
	*--p = '.';
	do {
		*--p = (char)('0' + u % 10);
		u /= 10;
	} while (u);
	if (v < 0)
		*--p = '-';
	oyk_buf_append(b, p, (size_t)(tmp + sizeof tmp - p));
}
