/* compact — the streams' compact encoding (?format=compact, oyk-serve(1)):
 * what a frame (oyk(7) FRAMES) says that does not change from frame to frame (ids,
 * lineages, sizes, ...) goes in a "roster" text message when it changes,
 * and each frame goes as a small binary message carrying only the poses.
 *
 * A frame, little-endian:
 *   u32 roster    the roster it belongs to
 *   f64 t
 *   f64 uptime    (the World) or fitness_so_far (the Lab)
 *   u16 bodies    how many follow, in the roster's order
 *   u16 0
 *   then per body 18 bytes: pos x, y, z as signed 24-bit integers in
 *   units of 1e-4 m (9 bytes), then quat w, x, y, z in units of 1e-5
 *   (the frames' precision), each plus 131072 as an unsigned 18-bit
 *   integer, packed least significant bit first into 9 bytes.
 *
 * A World resident's age is the frame's uptime less its "born" (an
 * uptime, in the roster), so the frame need not carry it. Made from the
 * frame the child wrote, once per stream. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <jansson.h>

#include "site/site.h"

#define POS_UNIT 1e4  /* units per metre */
#define QUAT_UNIT 1e5
#define I24_MAX 8388607

struct member {
	char id[64];
	int64_t born; /* uptime at spawn, in 1e-4 s */
};

struct oyk_compact {
	int world;
	uint32_t roster;
	struct oyk_buf key; /* the last roster without its id and births */
	double uptime;      /* the last frame's (World) */
	int n;
	struct member m[OYK_RESIDENTS_MAX];
};

struct oyk_compact *oyk_compact_new(int world)
{
	struct oyk_compact *c = calloc(1, sizeof *c);
	if (c)
		c->world = world;
	return c;
}

void oyk_compact_free(struct oyk_compact *c)
{
	if (!c)
		return;
	oyk_buf_free(&c->key);
	free(c);
}

static void put_f64(struct oyk_buf *b, double d)
{
	uint64_t v;
	memcpy(&v, &d, sizeof v);
	char x[8];
	for (int i = 0; i < 8; i++)
		x[i] = (char)(v >> 8 * i & 255);
	oyk_buf_append(b, x, 8);
}

static void put_i24(struct oyk_buf *b, double x, double unit)
{
	double r = round(x * unit);
	long v = !isfinite(r) ? 0 : r > I24_MAX ? I24_MAX
		 : r < -I24_MAX ? -I24_MAX : (long)r; /* clamped: 838 m */
	uint32_t u = (uint32_t)v;
	char s[3] = { (char)(u & 255), (char)(u >> 8 & 255),
		      (char)(u >> 16 & 255) };
	oyk_buf_append(b, s, 3);
}

/* Four components of 18 bits each, 72 bits in 9 bytes. */
static void put_quat(struct oyk_buf *b, const json_t *quat)
{
	uint64_t lo = 0; /* the first 64 bits */
	unsigned hi = 0;  /* the last 8 */
	for (int a = 0; a < 4; a++) {
		double r = round(json_number_value(json_array_get(quat,
				(size_t)a)) * QUAT_UNIT);
		long v = !isfinite(r) ? 0 : r > 131071 ? 131071
			 : r < -131072 ? -131072 : (long)r;
		uint64_t u = (uint64_t)(v + 131072);
		lo |= u << (18 * a); /* bits past 64 are dropped here ... */
		if (18 * a + 18 > 64)
			hi = (unsigned)(u >> (64 - 18 * a)); /* ... kept here */
	}
	char s[9];
	for (int i = 0; i < 8; i++)
		s[i] = (char)(lo >> 8 * i & 255);
	s[8] = (char)(hi & 255);
	oyk_buf_append(b, s, 9);
}

static int vec_ok(const json_t *v, size_t n)
{
	if (!json_is_array(v) || json_array_size(v) != n)
		return 0;
	for (size_t i = 0; i < n; i++)
		if (!json_is_number(json_array_get(v, i)))
			return 0;
	return 1;
}

/* The bodies' poses into the frame, their ids and sizes into the roster's
 * bodies; -1 when they are not a frame's (oyk(7) FRAMES). */
static int bodies(const json_t *bs, json_t *rbodies, struct oyk_buf *frame,
		  int *count)
{
	if (!json_is_array(bs))
		return -1;
	size_t i;
	const json_t *b;
	json_array_foreach(bs, i, b) {
		const json_t *pos = json_object_get(b, "pos"),
			     *quat = json_object_get(b, "quat");
		if (!json_is_string(json_object_get(b, "id")) ||
		    !vec_ok(pos, 3) || !vec_ok(quat, 4) ||
		    !vec_ok(json_object_get(b, "size"), 3))
			return -1;
		json_array_append_new(rbodies, json_pack("{sOsO}", "id",
				      json_object_get(b, "id"), "size",
				      json_object_get(b, "size")));
		for (size_t a = 0; a < 3; a++)
			put_i24(frame, json_number_value(json_array_get(pos, a)),
				POS_UNIT);
		put_quat(frame, quat);
		(*count)++;
	}
	return 0;
}

static int64_t ticks(double s)
{
	return (int64_t)llround(s * 1e4);
}

int oyk_compact_frame(struct oyk_compact *c, const char *line, size_t len,
		      struct oyk_buf *roster, struct oyk_buf *frame)
{
	oyk_buf_reset(roster);
	oyk_buf_reset(frame);
	json_t *f = json_loadb(line, len, 0, NULL);
	json_t *r = json_object();
	int rc = -1, count = 0;
	double t = json_number_value(json_object_get(f, "t"));
	double extra = json_number_value(json_object_get(f, c->world ? "uptime"
							 : "fitness_so_far"));
	/* the poses, after a header whose roster id and count come last */
	oyk_buf_append(frame, "\0\0\0\0", 4);
	put_f64(frame, t);
	put_f64(frame, extra);
	oyk_buf_append(frame, "\0\0\0\0", 4);
	if (!json_is_object(f) || !json_is_number(json_object_get(f, "t")))
		goto out;
	json_object_set_new(r, "type", json_string("roster"));
	json_object_set_new(r, "roster", json_integer(0));
	struct member m[OYK_RESIDENTS_MAX];
	int n = 0;
	if (c->world) {
		const json_t *rs = json_object_get(f, "residents"), *x;
		size_t i;
		if (!json_is_array(rs) || json_array_size(rs) > OYK_RESIDENTS_MAX ||
		    !json_is_number(json_object_get(f, "uptime")))
			goto out;
		json_t *out = json_array();
		json_object_set_new(r, "residents", out);
		json_array_foreach(rs, i, x) {
			const char *id = json_string_value(json_object_get(x,
							   "creature_id"));
			const json_t *age = json_object_get(x, "age_seconds");
			if (!id || strlen(id) >= sizeof m[n].id ||
			    !json_is_number(age))
				goto out;
			json_t *o = json_object();
			json_array_append_new(out, o);
			const char *keep[] = { "creature_id", "lineage",
					       "fitness_origin", "name" };
			for (size_t k = 0; k < 4; k++)
				if (json_object_get(x, keep[k]))
					json_object_set(o, keep[k],
						json_object_get(x, keep[k]));
			json_t *rb = json_array();
			json_object_set_new(o, "bodies", rb);
			if (bodies(json_object_get(x, "bodies"), rb, frame, &count))
				goto out;
			snprintf(m[n].id, sizeof m[n].id, "%s", id);
			m[n].born = ticks(extra) - ticks(json_number_value(age));
			n++;
		}
	} else {
		const json_t *g = json_object_get(f, "generation"),
			     *id = json_object_get(f, "creature_id");
		if (!json_is_integer(g) || !json_is_string(id) ||
		    !json_is_number(json_object_get(f, "fitness_so_far")))
			goto out;
		json_object_set(r, "generation", (json_t *)g);
		json_object_set(r, "creature_id", (json_t *)id);
		json_t *rb = json_array();
		json_object_set_new(r, "bodies", rb);
		if (bodies(json_object_get(f, "bodies"), rb, frame, &count))
			goto out;
	}
	if (count > 65535)
		goto out;
	char *key = json_dumps(r, JSON_COMPACT | JSON_PRESERVE_ORDER);
	if (!key)
		goto out;
	/* a World begun again (its child restarted) may hold the same
	 * residents, born at other times */
	int again = c->world && extra < c->uptime;
	c->uptime = extra;
	if (again || !c->key.data || strcmp(key, c->key.data)) {
		/* a new roster: births carried over for those still there, so
		 * that their ages do not jitter by the rounding of uptime and
		 * age */
		for (int i = 0; i < n && !again; i++)
			for (int k = 0; k < c->n; k++)
				if (!strcmp(m[i].id, c->m[k].id) &&
				    llabs(m[i].born - c->m[k].born) <= 2)
					m[i].born = c->m[k].born;
		memcpy(c->m, m, sizeof m);
		c->n = n;
		c->roster++;
		oyk_buf_reset(&c->key);
		oyk_buf_puts(&c->key, key);
		json_object_set_new(r, "roster", json_integer(c->roster));
		if (c->world) {
			const json_t *x;
			size_t i;
			json_array_foreach(json_object_get(r, "residents"), i, x)
				json_object_set_new((json_t *)x, "born",
					json_real((double)c->m[i].born / 1e4));
		}
		char *text = json_dumps(r, JSON_COMPACT | JSON_PRESERVE_ORDER |
					   JSON_REAL_PRECISION(17));
		if (text)
			oyk_buf_puts(roster, text);
		free(text);
	}
	free(key);
	for (int i = 0; i < 4; i++)
		frame->data[i] = (char)(c->roster >> 8 * i & 255);
	frame->data[20] = (char)(count & 255);
	frame->data[21] = (char)(count >> 8 & 255);
	rc = 0;
out:
	json_decref(f);
	json_decref(r);
	if (rc)
		oyk_buf_reset(frame);
	return rc;
}
