/* jsonl — reading JSON Lines: lines of any length, records as objects. */
#include <stdarg.h>
#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include "base/base.h"

void oyk_lines_init(struct oyk_lines *l, FILE *f, const char *name)
{
	memset(l, 0, sizeof *l);
	l->f = f;
	l->name = name;
}

int oyk_lines_next(struct oyk_lines *l)
{
	errno = 0;
	ssize_t n = getline(&l->line, &l->cap, l->f);
	if (n < 0)
		return ferror(l->f) ? -1 : 0;
	l->lineno++;
	if (n > 0 && l->line[n - 1] == '\n')
		l->line[--n] = '\0';
	if (n > 0 && l->line[n - 1] == '\r')
		l->line[--n] = '\0';
	l->len = (size_t)n;
	return 1;
}

void oyk_lines_free(struct oyk_lines *l)
{
	free(l->line);
	l->line = NULL;
	l->cap = l->len = 0;
}

int oyk_line_blank(const char *s, size_t n)
{
	for (size_t i = 0; i < n; i++)
		if (s[i] != ' ' && s[i] != '\t' && s[i] != '\r')
			return 0;
	return 1;
}

json_t *oyk_json_record(const char *text, size_t n, char *err, size_t errsz)
{
	json_error_t je;
	/* Duplicate keys would make a record mean two things. Jansson bounds
	 * nesting depth itself, so deep input cannot exhaust the stack. */
	json_t *v = json_loadb(text, n, JSON_REJECT_DUPLICATES, &je);
	if (!v) {
		snprintf(err, errsz, "invalid JSON at column %d: %s", je.column,
			 je.text);
		return NULL;
	}
	if (!json_is_object(v)) {
		snprintf(err, errsz, "record: not a JSON object");
		json_decref(v);
		return NULL;
	}
	return v;
}

int oyk_json_error(struct oyk_buf *b, int status, const char *msg)
{
	oyk_buf_reset(b);
	oyk_buf_puts(b, "{\"error\":");
	oyk_json_print_string(b, msg, strlen(msg));
	oyk_buf_puts(b, "}");
	return status;
}

int oyk_write_line(FILE *f, const struct oyk_buf *b)
{
	if (b->len && fwrite(b->data, 1, b->len, f) != b->len)
		return -1;
	if (putc('\n', f) == EOF)
		return -1;
	return 0;
}

/* The length of the UTF-8 sequence that starts with byte c (1 for ASCII,
 * 0 for a byte no sequence starts with). */
static size_t utf8_len(unsigned char c)
{
	return c < 0x80 ? 1 : c >= 0xc2 && c <= 0xdf ? 2
	       : c >= 0xe0 && c <= 0xef ? 3 : c >= 0xf0 && c <= 0xf4 ? 4 : 0;
}

/* One conversion of oyk_json_printf other than %j and %%, by printf. */
static void one(struct oyk_buf *b, const char *spec, char conv, int l, int z,
		va_list *ap)
{
	int u = conv == 'u' || conv == 'x';
	switch (conv) {
	case 's':
		oyk_buf_printf(b, spec, va_arg(*ap, const char *));
		break;
	case 'c':
		oyk_buf_printf(b, spec, va_arg(*ap, int));
		break;
	case 'f': case 'g': case 'e':
		oyk_buf_printf(b, spec, va_arg(*ap, double));
		break;
	case 'd': case 'i': case 'u': case 'x':
		if (z)
			oyk_buf_printf(b, spec, va_arg(*ap, size_t));
		else if (l == 2 && u)
			oyk_buf_printf(b, spec, va_arg(*ap, unsigned long long));
		else if (l == 2)
			oyk_buf_printf(b, spec, va_arg(*ap, long long));
		else if (l == 1 && u)
			oyk_buf_printf(b, spec, va_arg(*ap, unsigned long));
		else if (l == 1)
			oyk_buf_printf(b, spec, va_arg(*ap, long));
		else if (u)
			oyk_buf_printf(b, spec, va_arg(*ap, unsigned));
		else
			oyk_buf_printf(b, spec, va_arg(*ap, int));
		break;
	default:
		oyk_buf_puts(b, spec); /* not ours: shown, so a test sees it */
	}
}

void oyk_json_printf(struct oyk_buf *b, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	const char *p = fmt;
	while (*p) {
		const char *pct = strchr(p, '%');
		if (!pct) {
			oyk_buf_puts(b, p);
			break;
		}
		oyk_buf_append(b, p, (size_t)(pct - p));
		const char *q = pct + 1;
		char spec[24] = "%";
		size_t k = 1;
		int l = 0, z = 0;
		while (*q && strchr("-+ #0123456789.", *q) && k < 16)
			spec[k++] = *q++;
		while (*q == 'l' && l < 2)
			spec[k++] = *q++, l++;
		if (*q == 'z')
			spec[k++] = *q++, z = 1;
		char conv = *q ? *q++ : '\0';
		spec[k++] = conv;
		spec[k] = '\0';
		if (conv == 'j') {
			const char *s = va_arg(ap, const char *);
			if (s)
				oyk_json_print_string(b, s, strlen(s));
			else
				oyk_buf_puts(b, "null");
		} else if (conv == '%') {
			oyk_buf_puts(b, "%");
		} else {
			one(b, spec, conv, l, z, &ap);
		}
		p = q;
	}
	va_end(ap);
}

void oyk_json_print_string(struct oyk_buf *b, const char *s, size_t n)
{
	static const char hex[] = "0123456789abcdef";
	oyk_buf_puts(b, "\"");
	for (size_t i = 0; i < n; i++) {
		unsigned char c = (unsigned char)s[i];
		if (c >= 0x80) {
			/* a byte that is not part of well-formed UTF-8 (a message
			 * quoting the bytes of a broken input, a label cut in the
			 * middle of a character) would make the whole text
			 * invalid JSON: it becomes U+FFFD */
			size_t k = utf8_len(c);
			if (k && k <= n - i && oyk_utf8_valid(s + i, k)) {
				oyk_buf_append(b, s + i, k);
				i += k - 1;
			} else {
				oyk_buf_puts(b, "\xef\xbf\xbd");
			}
			continue;
		}
		switch (c) {
		case '"': oyk_buf_puts(b, "\\\""); break;
		case '\\': oyk_buf_puts(b, "\\\\"); break;
		case '\n': oyk_buf_puts(b, "\\n"); break;
		case '\r': oyk_buf_puts(b, "\\r"); break;
		case '\t': oyk_buf_puts(b, "\\t"); break;
		default:
			if (c < 0x20) {
				char u[7] = { '\\', 'u', '0', '0', hex[c >> 4],
					      hex[c & 15], 0 };
				oyk_buf_puts(b, u);
			} else {
				oyk_buf_append(b, (const char *)&s[i], 1);
			}
		}
	}
	oyk_buf_puts(b, "\"");
}

void oyk_json_print(struct oyk_buf *b, const json_t *v)
{
	switch (json_typeof(v)) {
	case JSON_OBJECT: {
		const char *key;
		json_t *val;
		int first = 1;
		oyk_buf_puts(b, "{");
		json_object_foreach((json_t *)v, key, val) {
			if (!first)
				oyk_buf_puts(b, ",");
			first = 0;
			oyk_json_print_string(b, key, strlen(key));
			oyk_buf_puts(b, ":");
			oyk_json_print(b, val);
		}
		oyk_buf_puts(b, "}");
		break;
	}
	case JSON_ARRAY:
		oyk_buf_puts(b, "[");
		for (size_t i = 0; i < json_array_size(v); i++) {
			if (i)
				oyk_buf_puts(b, ",");
			oyk_json_print(b, json_array_get(v, i));
		}
		oyk_buf_puts(b, "]");
		break;
	case JSON_STRING:
		oyk_json_print_string(b, json_string_value(v), json_string_length(v));
		break;
	case JSON_INTEGER:
		oyk_buf_printf(b, "%" JSON_INTEGER_FORMAT, json_integer_value(v));
		break;
	case JSON_REAL:
		oyk_buf_real(b, json_real_value(v));
		break;
	case JSON_TRUE: oyk_buf_puts(b, "true"); break;
	case JSON_FALSE: oyk_buf_puts(b, "false"); break;
	case JSON_NULL: oyk_buf_puts(b, "null"); break;
	}
}
