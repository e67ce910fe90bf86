/* jsonl — reading JSON Lines: lines of any length, records as objects. */
#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include "oyk.h"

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

int oyk_lines_genome(struct oyk_lines *l, struct oyk_genome *g, json_t **obj,
		     char *err, size_t errsz)
{
	int rc;
	while ((rc = oyk_lines_next(l)) == 1 && oyk_line_blank(l->line, l->len))
		;
	if (rc != 1)
		return rc;
	char msg[400];
	json_t *v = oyk_json_record(l->line, l->len, msg, sizeof msg);
	if (v && oyk_genome_from_json(g, v, msg, sizeof msg)) {
		json_decref(v);
		v = NULL;
	}
	if (!v) {
		snprintf(err, errsz, "%s:%ld: %s", l->name, l->lineno, msg);
		return 2;
	}
	if (obj)
		*obj = v;
	else
		json_decref(v);
	return 1;
}

int oyk_write_line(FILE *f, const struct oyk_buf *b)
{
	if (b->len && fwrite(b->data, 1, b->len, f) != b->len)
		return -1;
	if (putc('\n', f) == EOF)
		return -1;
	return 0;
}
