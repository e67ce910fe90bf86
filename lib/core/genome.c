/* genome — the genome schema (oyk(7) GENOME): checking, parsing and printing.
 *
 * Messages name the field by its JSON path, e.g.
 * "body.segments[2].size[1]: -0.2 is outside [0.10, 0.60]". */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"

int oyk_genome_joints(const struct oyk_genome *g)
{
	return g->n_segments - 1;
}

int oyk_genome_inputs(const struct oyk_genome *g)
{
	return g->n_segments - 1 + 3;
}


static const char *type_name(const json_t *v)
{
	switch (json_typeof(v)) {
	case JSON_OBJECT: return "an object";
	case JSON_ARRAY: return "an array";
	case JSON_STRING: return "a string";
	case JSON_INTEGER: return "an integer";
	case JSON_REAL: return "a real";
	case JSON_TRUE: case JSON_FALSE: return "a boolean";
	case JSON_NULL: return "null";
	}
	return "unknown";
}

/* The rules both the struct check and the parser apply, with one message
 * each. */
static int check_generation(long long generation, char *err, size_t errsz)
{
	if (generation < 0 || generation > OYK_GENERATION_MAX)
		return oyk_errf(err, errsz, "generation: %lld is outside [0, %lld]",
				generation, OYK_GENERATION_MAX);
	return 0;
}

static int check_size(int k, int a, double s, char *err, size_t errsz)
{
	if (!(s >= OYK_SIZE_MIN && s <= OYK_SIZE_MAX)) {
		char v[32];
		return oyk_errf(err, errsz, "body.segments[%d].size[%d]: %s is "
				"outside [0.10, 0.60]", k, a, oyk_fmt_real(v, s));
	}
	return 0;
}

int oyk_genome_check(const struct oyk_genome *g, char *err, size_t errsz)
{
	if (!oyk_id_valid(g->id))
		return oyk_errf(err, errsz, "id: not 32 lowercase hex digits");
	if (g->parent_id[0] && !oyk_id_valid(g->parent_id))
		return oyk_errf(err, errsz, "parent_id: not 32 lowercase hex digits");
	if (check_generation(g->generation, err, errsz))
		return -1;
	if (g->n_segments < OYK_SEG_MIN || g->n_segments > OYK_SEG_MAX)
		return oyk_errf(err, errsz, "body.segments: %d segments, not 3 to 6",
			    g->n_segments);
	for (int k = 0; k < g->n_segments; k++) {
		for (int a = 0; a < 3; a++)
			if (check_size(k, a, g->seg[k].size[a], err, errsz))
				return -1;
		int want_root = k == 0;
		if (want_root ? g->seg[k].axis != -1
			      : (g->seg[k].axis < 0 || g->seg[k].axis > 2))
			return oyk_errf(err, errsz, "body.segments[%d].joint_axis: "
				    "invalid", k);
	}
	return 0;
}

/* ---- parsing ---- */

/* A path buffer: the JSON path of the value being checked. */
struct path {
	char s[96];
};

static const char *P(struct path *p, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));

static const char *P(struct path *p, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(p->s, sizeof p->s, fmt, ap);
	va_end(ap);
	return p->s;
}

static int get_real(const json_t *v, const char *path, double *out, char *err,
		    size_t errsz)
{
	if (!json_is_number(v))
		return oyk_errf(err, errsz, "%s: %s, not a number", path,
			    type_name(v));
	*out = json_number_value(v);
	return 0;
}

static const json_t *get_array(const json_t *v, const char *path, size_t len,
			       char *err, size_t errsz)
{
	if (!json_is_array(v)) {
		oyk_errf(err, errsz, "%s: %s, not an array", path, type_name(v));
		return NULL;
	}
	if (len != (size_t)-1 && json_array_size(v) != len) {
		oyk_errf(err, errsz, "%s: %zu elements, not %zu", path,
		     json_array_size(v), len);
		return NULL;
	}
	return v;
}

static const json_t *member(const json_t *obj, const char *key,
			    const char *path, char *err, size_t errsz)
{
	const json_t *v = json_object_get(obj, key);
	if (!v)
		oyk_errf(err, errsz, "%s%s%s: missing", path, *path ? "." : "", key);
	return v;
}

static int get_reals(const json_t *v, const char *path, double *out,
		     size_t n, char *err, size_t errsz)
{
	struct path p;
	if (!get_array(v, path, n, err, errsz))
		return -1;
	for (size_t i = 0; i < n; i++)
		if (get_real(json_array_get(v, i), P(&p, "%s[%zu]", path, i),
			     &out[i], err, errsz))
			return -1;
	return 0;
}

static int get_id(const json_t *v, const char *path, char *out, char *err,
		  size_t errsz)
{
	if (!json_is_string(v))
		return oyk_errf(err, errsz, "%s: %s, not a string", path,
			    type_name(v));
	const char *s = json_string_value(v);
	if (json_string_length(v) != OYK_ID_LEN || !oyk_id_valid(s))
		return oyk_errf(err, errsz, "%s: not 32 lowercase hex digits", path);
	memcpy(out, s, OYK_ID_LEN + 1);
	return 0;
}

static int parse_segments(struct oyk_genome *g, const json_t *segs,
			  char *err, size_t errsz)
{
	struct path p;
	if (!get_array(segs, "body.segments", (size_t)-1, err, errsz))
		return -1;
	size_t n = json_array_size(segs);
	if (n < OYK_SEG_MIN || n > OYK_SEG_MAX)
		return oyk_errf(err, errsz, "body.segments: %zu segments, not 3 to 6",
			    n);
	g->n_segments = (int)n;
	for (size_t k = 0; k < n; k++) {
		const json_t *s = json_array_get(segs, k);
		char base[32];
		snprintf(base, sizeof base, "body.segments[%zu]", k);
		if (!json_is_object(s))
			return oyk_errf(err, errsz, "%s: %s, not an object", base,
				    type_name(s));
		const json_t *size = member(s, "size", base, err, errsz);
		if (!size || get_reals(size, P(&p, "%s.size", base),
				       g->seg[k].size, 3, err, errsz))
			return -1;
		for (int a = 0; a < 3; a++)
			if (check_size((int)k, a, g->seg[k].size[a], err, errsz))
				return -1;
		const json_t *jt = member(s, "joint_type", base, err, errsz);
		if (!jt)
			return -1;
		const char *want = k == 0 ? "free" : "hinge";
		if (!json_is_string(jt) || strcmp(json_string_value(jt), want))
			return oyk_errf(err, errsz, "%s.joint_type: must be \"%s\"%s",
				    base, want,
				    k == 0 ? " for the root segment" : "");
		const json_t *ax = member(s, "joint_axis", base, err, errsz);
		if (!ax)
			return -1;
		if (k == 0) {
			if (!json_is_null(ax))
				return oyk_errf(err, errsz, "%s.joint_axis: must be "
					    "null for the root segment", base);
			g->seg[k].axis = -1;
			continue;
		}
		double v[3];
		if (get_reals(ax, P(&p, "%s.joint_axis", base), v, 3, err,
			      errsz))
			return -1;
		g->seg[k].axis = -1;
		for (int a = 0; a < 3; a++)
			if (v[a] == 1.0 && v[(a + 1) % 3] == 0.0 &&
			    v[(a + 2) % 3] == 0.0)
				g->seg[k].axis = a;
		if (g->seg[k].axis < 0)
			return oyk_errf(err, errsz, "%s.joint_axis: must be one of "
				    "[1, 0, 0], [0, 1, 0], [0, 0, 1]", base);
	}
	return 0;
}

static int parse_connections(const struct oyk_genome *g, const json_t *conns,
			     char *err, size_t errsz)
{
	struct path p;
	size_t n = (size_t)g->n_segments - 1;
	if (!get_array(conns, "body.connections", n, err, errsz))
		return -1;
	for (size_t k = 0; k < n; k++) {
		const json_t *c = json_array_get(conns, k);
		char base[40];
		snprintf(base, sizeof base, "body.connections[%zu]", k);
		if (!json_is_object(c))
			return oyk_errf(err, errsz, "%s: %s, not an object", base,
				    type_name(c));
		const json_t *from = member(c, "from", base, err, errsz);
		const json_t *to = from ? member(c, "to", base, err, errsz) : NULL;
		if (!to)
			return -1;
		if (!json_is_integer(from) ||
		    json_integer_value(from) != (json_int_t)k)
			return oyk_errf(err, errsz, "%s.from: must be %zu (a chain)",
				    base, k);
		if (!json_is_integer(to) ||
		    json_integer_value(to) != (json_int_t)k + 1)
			return oyk_errf(err, errsz, "%s.to: must be %zu (a chain)",
				    base, k + 1);
		const json_t *an = member(c, "anchor", base, err, errsz);
		double a[3];
		if (!an || get_reals(an, P(&p, "%s.anchor", base), a, 3, err,
				     errsz))
			return -1;
		if (a[0] != g->seg[k].size[0] || a[1] != 0.0 || a[2] != 0.0) {
			char t[32];
			return oyk_errf(err, errsz, "%s.anchor: must be [%s, 0.0, "
				    "0.0], the parent's +X face", base,
				    oyk_fmt_real(t, g->seg[k].size[0]));
		}
	}
	return 0;
}

static int parse_matrix(const json_t *m, const char *path, int rows,
			int cols, double *out, int stride, char *err,
			size_t errsz)
{
	struct path p;
	if (!get_array(m, path, (size_t)rows, err, errsz))
		return -1;
	for (int r = 0; r < rows; r++)
		if (get_reals(json_array_get(m, (size_t)r),
			      P(&p, "%s[%d]", path, r), out + r * stride,
			      (size_t)cols, err, errsz))
			return -1;
	return 0;
}

static int parse_brain(struct oyk_genome *g, const json_t *brain, char *err,
		       size_t errsz)
{
	if (!json_is_object(brain))
		return oyk_errf(err, errsz, "brain: %s, not an object",
			    type_name(brain));
	int nj = oyk_genome_joints(g), in = oyk_genome_inputs(g);
	const json_t *arch = member(brain, "architecture", "brain", err, errsz);
	if (!arch || !get_array(arch, "brain.architecture", 3, err, errsz))
		return -1;
	const int want[3] = { in, OYK_HIDDEN, nj };
	for (int i = 0; i < 3; i++) {
		const json_t *v = json_array_get(arch, (size_t)i);
		if (!json_is_integer(v) || json_integer_value(v) != want[i])
			return oyk_errf(err, errsz, "brain.architecture: must be "
				    "[%d, %d, %d] for %d joints", want[0],
				    want[1], want[2], nj);
	}
	const json_t *w = member(brain, "weights", "brain", err, errsz);
	if (!w || !get_array(w, "brain.weights", 2, err, errsz) ||
	    parse_matrix(json_array_get(w, 0), "brain.weights[0]", OYK_HIDDEN,
			 in, &g->w0[0][0], OYK_IN_MAX, err, errsz) ||
	    parse_matrix(json_array_get(w, 1), "brain.weights[1]", nj,
			 OYK_HIDDEN, &g->w1[0][0], OYK_HIDDEN, err, errsz))
		return -1;
	const json_t *b = member(brain, "biases", "brain", err, errsz);
	if (!b || !get_array(b, "brain.biases", 2, err, errsz) ||
	    get_reals(json_array_get(b, 0), "brain.biases[0]", g->b0,
		      OYK_HIDDEN, err, errsz) ||
	    get_reals(json_array_get(b, 1), "brain.biases[1]", g->b1,
		      (size_t)nj, err, errsz))
		return -1;
	return 0;
}

int oyk_genome_from_json(struct oyk_genome *g, const json_t *obj, char *err,
			 size_t errsz)
{
	memset(g, 0, sizeof *g);
	if (!json_is_object(obj))
		return oyk_errf(err, errsz, "record: %s, not an object",
			    type_name(obj));
	const json_t *v = member(obj, "id", "", err, errsz);
	if (!v || get_id(v, "id", g->id, err, errsz))
		return -1;
	v = member(obj, "parent_id", "", err, errsz);
	if (!v)
		return -1;
	if (!json_is_null(v) && get_id(v, "parent_id", g->parent_id, err, errsz))
		return -1;
	v = member(obj, "generation", "", err, errsz);
	if (!v)
		return -1;
	if (!json_is_integer(v))
		return oyk_errf(err, errsz, "generation: %s, not an integer",
			    type_name(v));
	g->generation = json_integer_value(v);
	if (check_generation(g->generation, err, errsz))
		return -1;
	const json_t *body = member(obj, "body", "", err, errsz);
	if (!body)
		return -1;
	if (!json_is_object(body))
		return oyk_errf(err, errsz, "body: %s, not an object",
			    type_name(body));
	v = member(body, "segments", "body", err, errsz);
	if (!v || parse_segments(g, v, err, errsz))
		return -1;
	v = member(body, "connections", "body", err, errsz);
	if (!v || parse_connections(g, v, err, errsz))
		return -1;
	v = member(obj, "brain", "", err, errsz);
	if (!v || parse_brain(g, v, err, errsz))
		return -1;
	v = json_object_get(obj, "fitness");
	if (v && json_is_number(v)) {
		g->has_fitness = 1;
		g->fitness = json_number_value(v);
	}
	return 0;
}

int oyk_genome_parse(struct oyk_genome *g, const char *text, size_t n,
		     char *err, size_t errsz)
{
	json_t *obj = oyk_json_record(text, n, err, errsz);
	if (!obj)
		return -1;
	int rc = oyk_genome_from_json(g, obj, err, errsz);
	json_decref(obj);
	return rc;
}

/* ---- printing ---- */

int oyk_genome_next(struct oyk_lines *l, struct oyk_genome *g, json_t **obj,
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

static void print_reals(struct oyk_buf *b, const double *v, int n)
{
	oyk_buf_puts(b, "[");
	for (int i = 0; i < n; i++) {
		if (i)
			oyk_buf_puts(b, ",");
		oyk_buf_real(b, v[i]);
	}
	oyk_buf_puts(b, "]");
}

static int known_key(const char *k)
{
	static const char *const keys[] = { "id", "parent_id", "generation",
					    "body", "brain", "fitness" };
	for (size_t i = 0; i < sizeof keys / sizeof *keys; i++)
		if (!strcmp(k, keys[i]))
			return 1;
	return 0;
}

void oyk_genome_print(struct oyk_buf *b, const struct oyk_genome *g,
		      const json_t *extra)
{
	int nj = oyk_genome_joints(g), in = oyk_genome_inputs(g);
	oyk_json_printf(b, "{\"id\":%j,\"parent_id\":", g->id);
	if (g->parent_id[0])
		oyk_json_printf(b, "%j", g->parent_id);
	else
		oyk_buf_puts(b, "null");
	oyk_buf_printf(b, ",\"generation\":%lld,\"body\":{\"segments\":[",
		       g->generation);
	for (int k = 0; k < g->n_segments; k++) {
		oyk_buf_puts(b, k ? ",{\"size\":" : "{\"size\":");
		print_reals(b, g->seg[k].size, 3);
		if (k == 0)
			oyk_buf_printf(b, ",\"joint_type\":\"free\","
					  "\"joint_axis\":null}");
		else {
			double ax[3] = { 0, 0, 0 };
			ax[g->seg[k].axis] = 1.0;
			oyk_buf_printf(b, ",\"joint_type\":\"hinge\","
					  "\"joint_axis\":");
			print_reals(b, ax, 3);
			oyk_buf_puts(b, "}");
		}
	}
	oyk_buf_puts(b, "],\"connections\":[");
	for (int k = 0; k < nj; k++) {
		double anchor[3] = { g->seg[k].size[0], 0.0, 0.0 };
		oyk_buf_printf(b, "%s{\"from\":%d,\"to\":%d,\"anchor\":",
			       k ? "," : "", k, k + 1);
		print_reals(b, anchor, 3);
		oyk_buf_puts(b, "}");
	}
	oyk_buf_printf(b, "]},\"brain\":{\"architecture\":[%d,%d,%d],"
			  "\"weights\":[[", in, OYK_HIDDEN, nj);
	for (int r = 0; r < OYK_HIDDEN; r++) {
		if (r)
			oyk_buf_puts(b, ",");
		print_reals(b, g->w0[r], in);
	}
	oyk_buf_puts(b, "],[");
	for (int r = 0; r < nj; r++) {
		if (r)
			oyk_buf_puts(b, ",");
		print_reals(b, g->w1[r], OYK_HIDDEN);
	}
	oyk_buf_puts(b, "]],\"biases\":[");
	print_reals(b, g->b0, OYK_HIDDEN);
	oyk_buf_puts(b, ",");
	print_reals(b, g->b1, nj);
	oyk_buf_puts(b, "]}");
	if (extra && json_is_object(extra)) {
		const char *key;
		json_t *val;
		json_object_foreach((json_t *)extra, key, val) {
			if (known_key(key))
				continue;
			oyk_buf_puts(b, ",");
			oyk_json_print_string(b, key, strlen(key));
			oyk_buf_puts(b, ":");
			oyk_json_print(b, val);
		}
	}
	if (g->has_fitness) {
		oyk_buf_puts(b, ",\"fitness\":");
		oyk_buf_real(b, g->fitness);
	}
	oyk_buf_puts(b, "}");
}

char *oyk_lineage_label(char out[32], long long generation, const char *id)
{
	snprintf(out, 32, "%lld-%.8s", generation, id);
	return out;
}
