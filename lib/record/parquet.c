/* parquet — a minimal Apache Parquet file writer: flat schemas, PLAIN
 * values, uncompressed V1 data pages, a Thrift compact protocol footer.
 *
 * Each column buffers its row group in memory: the PLAIN bytes of its
 * non-null values and, for an optional column, one bit per row (its
 * definition level). At a flush every column becomes one column chunk of
 * one data page, and the RowGroup's footer entry is encoded at once, so
 * what stays in memory between row groups is only encoded Thrift.
 *
 * Limits: 1..1000 columns with distinct (case-sensitive), non-empty UTF-8
 * names; strings, names and metadata must be valid UTF-8 (the STRING type
 * promises it); a row group holds at most INT32_MAX rows (a larger
 * max_group_rows is capped) and at most 1 GiB of one column's values (a
 * row that would pass that starts a new group; a string longer than 1 GiB
 * - 4 bytes is refused), since a page's sizes are Thrift i32. A row
 * that is refused (a null in a required column, bad UTF-8) leaves the
 * writer as it was; a sink that fails ends the file: every later call
 * fails with "cannot write". */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "record/record.h"

#define PQ_MAX_COLUMNS 1000
#define PQ_DEFAULT_ROWS 1000000
#define PQ_DEFAULT_BYTES (32u << 20)
/* A page's sizes and value count are Thrift i32. Capping a chunk's values
 * at 1 GiB leaves room for its definition levels (at most a quarter byte
 * per row, and rows are capped at INT32_MAX) under INT32_MAX. */
#define PQ_MAX_VALUES_BYTES ((size_t)1 << 30)
#define PQ_MAX_ROWS ((size_t)INT32_MAX)

/* parquet.thrift enums */
enum { PT_INT64 = 2, PT_FLOAT = 4, PT_DOUBLE = 5, PT_BYTE_ARRAY = 6 };
enum { REP_REQUIRED = 0, REP_OPTIONAL = 1 };
enum { ENC_PLAIN = 0, ENC_RLE = 3 };
enum { CONVERTED_UTF8 = 0 };
enum { CODEC_UNCOMPRESSED = 0 };
enum { PAGE_DATA = 0 };

/* ---- Thrift compact protocol ------------------------------------------ */

enum {
	TT_I32 = 5, TT_I64 = 6, TT_BINARY = 8, TT_LIST = 9, TT_STRUCT = 12,
};

#define TC_DEPTH 16

/* A struct's fields are numbered relative to the previous field of the
 * same struct, so each nesting level keeps its own last field id. */
struct tc {
	struct oyk_buf *b;
	int depth;
	int16_t last[TC_DEPTH];
};

static void tc_init(struct tc *t, struct oyk_buf *b)
{
	t->b = b;
	t->depth = 0;
	t->last[0] = 0;
}

static void tc_byte(struct tc *t, unsigned v)
{
	char c = (char)(unsigned char)v;
	oyk_buf_append(t->b, &c, 1);
}

static void tc_varint(struct tc *t, uint64_t v)
{
	char tmp[10];
	int n = 0;
	while (v >= 0x80) {
		tmp[n++] = (char)(unsigned char)(v | 0x80);
		v >>= 7;
	}
	tmp[n++] = (char)(unsigned char)v;
	oyk_buf_append(t->b, tmp, (size_t)n);
}

static uint64_t zigzag(int64_t v)
{
	return v < 0 ? ~((uint64_t)v << 1) : (uint64_t)v << 1;
}

static void tc_field(struct tc *t, int16_t id, unsigned type)
{
	int d = id - t->last[t->depth];
	if (d > 0 && d <= 15) {
		tc_byte(t, (unsigned)d << 4 | type);
	} else {
		tc_byte(t, type);
		tc_varint(t, zigzag(id));
	}
	t->last[t->depth] = id;
}

static void tc_i32(struct tc *t, int16_t id, int32_t v)
{
	tc_field(t, id, TT_I32);
	tc_varint(t, zigzag(v));
}

static void tc_i64(struct tc *t, int16_t id, int64_t v)
{
	tc_field(t, id, TT_I64);
	tc_varint(t, zigzag(v));
}

/* A binary or string body, as a field's value or a list element. */
static void tc_bytes(struct tc *t, const void *p, size_t n)
{
	tc_varint(t, n);
	oyk_buf_append(t->b, p, n);
}

static void tc_bin(struct tc *t, int16_t id, const void *p, size_t n)
{
	tc_field(t, id, TT_BINARY);
	tc_bytes(t, p, n);
}

static void tc_str(struct tc *t, int16_t id, const char *s)
{
	tc_bin(t, id, s, strlen(s));
}

/* The body of a struct: after its field header, or as a list element. */
static void tc_begin(struct tc *t)
{
	t->last[++t->depth] = 0;
}

static void tc_struct(struct tc *t, int16_t id)
{
	tc_field(t, id, TT_STRUCT);
	tc_begin(t);
}

static void tc_end(struct tc *t)
{
	tc_byte(t, 0);
	t->depth--;
}

static void tc_list(struct tc *t, int16_t id, unsigned elem, size_t n)
{
	tc_field(t, id, TT_LIST);
	if (n < 15) {
		tc_byte(t, (unsigned)n << 4 | elem);
	} else {
		tc_byte(t, 0xf0 | elem);
		tc_varint(t, n);
	}
}

/* ---- the writer ----------------------------------------------------- */

struct pq_col {
	char *name;
	enum oyk_parquet_type type;
	int nullable;
	struct oyk_buf vals;  /* PLAIN bytes of this group's non-null values */
	struct oyk_buf defs;  /* one bit per row, LSB first (nullable only) */
	int64_t nulls;
	int has_minmax;       /* a non-null (and, for DOUBLE, non-NaN) value */
	int64_t imin, imax;
	double dmin, dmax;
};

struct oyk_parquet_writer {
	int ncols;
	struct pq_col *cols;
	size_t max_rows, max_bytes;
	oyk_parquet_sink sink;
	void *ctx;
	int failed;           /* the sink refused: the file is lost */
	uint64_t off;         /* bytes given to the sink so far */
	size_t rows;          /* rows of the current group */
	size_t bytes;         /* buffered bytes of the current group */
	int64_t total_rows;
	struct oyk_buf groups; /* encoded RowGroup structs (footer list) */
	size_t ngroups;
	struct oyk_buf kv;     /* encoded KeyValue structs */
	size_t nkv;
	struct oyk_buf page, hdr, chunks; /* scratch for a flush */
};

static const char MAGIC[4] = { 'P', 'A', 'R', '1' };

static int put(struct oyk_parquet_writer *w, const void *p, size_t n)
{
	if (w->failed)
		return -1;
	if (n == 0)
		return 0;
	if (w->sink(w->ctx, p, n) != 0) {
		w->failed = 1;
		return -1;
	}
	w->off += n;
	return 0;
}

static int cannot_write(char *err, size_t errsz)
{
	return oyk_errf(err, errsz, "cannot write");
}

/* The STRING type promises well-formed UTF-8, and DuckDB refuses a file
 * that breaks the promise. */
static int utf8_valid(const unsigned char *s, size_t n)
{
	return oyk_utf8_valid((const char *)s, n);
}

static int str_valid(const char *s)
{
	return utf8_valid((const unsigned char *)s, strlen(s));
}

static void le64(unsigned char out[8], uint64_t v)
{
	for (int k = 0; k < 8; k++)
		out[k] = (unsigned char)(v >> (8 * k));
}

static void le32(unsigned char out[4], uint32_t v)
{
	for (int k = 0; k < 4; k++)
		out[k] = (unsigned char)(v >> (8 * k));
}

static int physical_type(enum oyk_parquet_type t)
{
	return t == OYK_PARQUET_INT64 ? PT_INT64 :
	       t == OYK_PARQUET_DOUBLE ? PT_DOUBLE :
	       t == OYK_PARQUET_FLOAT ? PT_FLOAT : PT_BYTE_ARRAY;
}

static void col_reset(struct pq_col *c)
{
	oyk_buf_reset(&c->vals);
	oyk_buf_reset(&c->defs);
	c->nulls = 0;
	c->has_minmax = 0;
}

void oyk_parquet_free(struct oyk_parquet_writer *w)
{
	if (!w)
		return;
	for (int i = 0; i < w->ncols; i++) {
		free(w->cols[i].name);
		oyk_buf_free(&w->cols[i].vals);
		oyk_buf_free(&w->cols[i].defs);
	}
	free(w->cols);
	oyk_buf_free(&w->groups);
	oyk_buf_free(&w->kv);
	oyk_buf_free(&w->page);
	oyk_buf_free(&w->hdr);
	oyk_buf_free(&w->chunks);
	free(w);
}

struct oyk_parquet_writer *oyk_parquet_new(const struct oyk_parquet_column *cols, int ncols,
				 size_t max_group_rows, size_t max_group_bytes,
				 oyk_parquet_sink sink, void *ctx, char *err,
				 size_t errsz)
{
	if (!sink) {
		oyk_errf(err, errsz, "no sink");
		return NULL;
	}
	if (ncols < 1 || !cols) {
		oyk_errf(err, errsz, "no columns");
		return NULL;
	}
	if (ncols > PQ_MAX_COLUMNS) {
		oyk_errf(err, errsz, "%d columns, at most %d", ncols,
			 PQ_MAX_COLUMNS);
		return NULL;
	}
	for (int i = 0; i < ncols; i++) {
		const char *name = cols[i].name;
		if (!name || !*name) {
			oyk_errf(err, errsz, "column %d: empty name", i + 1);
			return NULL;
		}
		if (!str_valid(name)) {
			oyk_errf(err, errsz, "column %d: name is not utf-8",
				 i + 1);
			return NULL;
		}
		if (cols[i].type != OYK_PARQUET_INT64 &&
		    cols[i].type != OYK_PARQUET_DOUBLE &&
		    cols[i].type != OYK_PARQUET_FLOAT &&
		    cols[i].type != OYK_PARQUET_STRING) {
			oyk_errf(err, errsz, "column \"%s\": unknown type %d",
				 name, (int)cols[i].type);
			return NULL;
		}
		for (int j = 0; j < i; j++)
			if (!strcmp(cols[j].name, name)) {
				oyk_errf(err, errsz,
					 "column \"%s\": duplicate name", name);
				return NULL;
			}
	}

	struct oyk_parquet_writer *w = calloc(1, sizeof *w);
	if (!w)
		abort();
	w->cols = calloc((size_t)ncols, sizeof *w->cols);
	if (!w->cols)
		abort();
	w->ncols = ncols;
	for (int i = 0; i < ncols; i++) {
		w->cols[i].name = strdup(cols[i].name);
		if (!w->cols[i].name)
			abort();
		w->cols[i].type = cols[i].type;
		w->cols[i].nullable = cols[i].nullable != 0;
	}
	w->max_rows = max_group_rows ? max_group_rows : PQ_DEFAULT_ROWS;
	if (w->max_rows > PQ_MAX_ROWS)
		w->max_rows = PQ_MAX_ROWS;
	w->max_bytes = max_group_bytes ? max_group_bytes : PQ_DEFAULT_BYTES;
	w->sink = sink;
	w->ctx = ctx;
	if (put(w, MAGIC, sizeof MAGIC)) {
		oyk_parquet_free(w);
		cannot_write(err, errsz);
		return NULL;
	}
	return w;
}

/* A NULL value is a key without one (KeyValue.value is optional). */
int oyk_parquet_meta(struct oyk_parquet_writer *w, const char *key, const char *value,
		char *err, size_t errsz)
{
	if (!w)
		return oyk_errf(err, errsz, "no writer");
	if (!key || !*key)
		return oyk_errf(err, errsz, "metadata: empty key");
	if (!str_valid(key))
		return oyk_errf(err, errsz, "metadata: key is not utf-8");
	if (value && !str_valid(value))
		return oyk_errf(err, errsz,
				"metadata \"%s\": value is not utf-8", key);
	struct tc t;
	tc_init(&t, &w->kv);
	tc_begin(&t);
	tc_str(&t, 1, key);
	if (value)
		tc_str(&t, 2, value);
	tc_end(&t);
	w->nkv++;
	return 0;
}

#define PQ_BITPACK_GROUPS 63

static int def_at(const unsigned char *bits, size_t i)
{
	return bits[i >> 3] >> (i & 7) & 1;
}

/* The length of the run of equal levels at i, counting at most cap. */
static size_t run_at(const unsigned char *bits, size_t n, size_t i,
		     size_t cap)
{
	int v = def_at(bits, i);
	size_t r = 1;
	while (i + r < n && r < cap && def_at(bits, i + r) == v)
		r++;
	return r;
}

/* The definition levels (bit width 1) of n rows as one RLE/bit-packed
 * hybrid stream, appended to out. Runs of 8 or more equal levels, and a
 * run that ends the page, are RLE; the rest is bit-packed in groups of 8,
 * the last group padded with zeros, at most PQ_BITPACK_GROUPS groups a
 * run (as parquet-cpp, so a run's header is one byte). */
static void rle_levels(struct oyk_buf *out, const unsigned char *bits,
		       size_t n)
{
	struct tc t; /* only for its varint */
	tc_init(&t, out);
	size_t i = 0;
	while (i < n) {
		size_t r = run_at(bits, n, i, SIZE_MAX);
		if (r >= 8 || i + r == n) {
			tc_varint(&t, (uint64_t)r << 1);
			tc_byte(&t, (unsigned)def_at(bits, i));
			i += r;
			continue;
		}
		size_t j = i;
		do {
			j += 8;
		} while (j < n && j - i < 8 * PQ_BITPACK_GROUPS &&
			 run_at(bits, n, j, 8) < 8 &&
			 j + run_at(bits, n, j, 8) != n);
		size_t groups = (j - i) / 8;
		tc_varint(&t, (uint64_t)groups << 1 | 1);
		for (size_t g = 0; g < groups; g++) {
			unsigned byte = 0;
			for (size_t k = 0; k < 8; k++) {
				size_t p = i + 8 * g + k;
				if (p < n && def_at(bits, p))
					byte |= 1u << k;
			}
			tc_byte(&t, byte);
		}
		i = j;
	}
}

/* The statistic's PLAIN bytes into out; returns their count. */
static int stat_bytes(const struct pq_col *c, int max, unsigned char out[8])
{
	if (c->type == OYK_PARQUET_INT64) {
		le64(out, (uint64_t)(max ? c->imax : c->imin));
	} else if (c->type == OYK_PARQUET_FLOAT) {
		float f = (float)(max ? c->dmax : c->dmin);
		if (f == 0)
			f = max ? 0.0f : -0.0f;
		uint32_t u;
		memcpy(&u, &f, 4);
		le32(out, u);
		return 4;
	} else {
		double d = max ? c->dmax : c->dmin;
		/* The format's rule for zeros: whichever sign was seen, min
		 * is -0.0 and max is +0.0, so both match either. */
		if (d == 0)
			d = max ? 0.0 : -0.0;
		uint64_t u;
		memcpy(&u, &d, 8);
		le64(out, u);
	}
	return 8;
}

/* Write column c's chunk (page header and page) and append its
 * ColumnChunk struct to w->chunks; size gets the chunk's bytes. */
static int write_chunk(struct oyk_parquet_writer *w, struct pq_col *c,
		       uint64_t *size)
{
	uint64_t offset = w->off;
	oyk_buf_reset(&w->page);
	if (c->nullable) {
		unsigned char len[4] = { 0 };
		oyk_buf_append(&w->page, (char *)len, 4);
		rle_levels(&w->page, (const unsigned char *)c->defs.data,
			   w->rows);
		le32(len, (uint32_t)(w->page.len - 4));
		memcpy(w->page.data, len, 4);
	}
	size_t page_size = w->page.len + c->vals.len;

	oyk_buf_reset(&w->hdr);
	struct tc t;
	tc_init(&t, &w->hdr);
	tc_i32(&t, 1, PAGE_DATA);
	tc_i32(&t, 2, (int32_t)page_size);
	tc_i32(&t, 3, (int32_t)page_size);
	tc_struct(&t, 5);
	tc_i32(&t, 1, (int32_t)w->rows);
	tc_i32(&t, 2, ENC_PLAIN);
	tc_i32(&t, 3, ENC_RLE);
	tc_i32(&t, 4, ENC_RLE);
	tc_end(&t);
	tc_byte(&t, 0);

	if (put(w, w->hdr.data, w->hdr.len) ||
	    put(w, w->page.data, w->page.len) ||
	    put(w, c->vals.data, c->vals.len))
		return -1;
	*size = w->hdr.len + page_size;

	tc_init(&t, &w->chunks);
	tc_begin(&t);
	tc_i64(&t, 2, (int64_t)offset); /* file_offset: the chunk's start */
	tc_struct(&t, 3);
	tc_i32(&t, 1, physical_type(c->type));
	tc_list(&t, 2, TT_I32, 2);
	tc_varint(&t, zigzag(ENC_PLAIN));
	tc_varint(&t, zigzag(ENC_RLE));
	tc_list(&t, 3, TT_BINARY, 1);
	tc_bytes(&t, c->name, strlen(c->name));
	tc_i32(&t, 4, CODEC_UNCOMPRESSED);
	tc_i64(&t, 5, (int64_t)w->rows);
	tc_i64(&t, 6, (int64_t)*size);
	tc_i64(&t, 7, (int64_t)*size);
	tc_i64(&t, 9, (int64_t)offset);
	tc_struct(&t, 12);
	unsigned char mn[8], mx[8];
	int mm = c->has_minmax && c->type != OYK_PARQUET_STRING, sn = 8;
	if (mm) {
		stat_bytes(c, 0, mn);
		sn = stat_bytes(c, 1, mx);
		/* The deprecated max and min: signed order, which is right
		 * for INT64 and DOUBLE, so old readers may use them. */
		tc_bin(&t, 1, mx, sn);
		tc_bin(&t, 2, mn, sn);
	}
	tc_i64(&t, 3, c->nulls);
	if (mm) {
		tc_bin(&t, 5, mx, sn);
		tc_bin(&t, 6, mn, sn);
	}
	tc_end(&t); /* Statistics */
	tc_end(&t); /* ColumnMetaData */
	tc_end(&t); /* ColumnChunk */
	return 0;
}

static int flush_group(struct oyk_parquet_writer *w, char *err, size_t errsz)
{
	if (w->failed)
		return cannot_write(err, errsz);
	if (w->rows == 0)
		return 0;
	uint64_t start = w->off, total = 0;
	oyk_buf_reset(&w->chunks);
	for (int i = 0; i < w->ncols; i++) {
		uint64_t size;
		if (write_chunk(w, &w->cols[i], &size))
			return cannot_write(err, errsz);
		total += size;
	}

	struct tc t;
	tc_init(&t, &w->groups);
	tc_begin(&t);
	tc_list(&t, 1, TT_STRUCT, (size_t)w->ncols);
	oyk_buf_append(&w->groups, w->chunks.data, w->chunks.len);
	tc_i64(&t, 2, (int64_t)total);
	tc_i64(&t, 3, (int64_t)w->rows);
	tc_i64(&t, 5, (int64_t)start);
	tc_i64(&t, 6, (int64_t)total);
	tc_end(&t);
	w->ngroups++;

	for (int i = 0; i < w->ncols; i++)
		col_reset(&w->cols[i]);
	w->rows = 0;
	w->bytes = 0;
	return 0;
}

static size_t value_size(const struct pq_col *c, const struct oyk_parquet_value *v)
{
	if (v->null)
		return 0;
	return c->type == OYK_PARQUET_STRING ? 4 + v->len
	       : c->type == OYK_PARQUET_FLOAT ? 4 : 8;
}

int oyk_parquet_row(struct oyk_parquet_writer *w, const struct oyk_parquet_value *v,
	       char *err, size_t errsz)
{
	if (!w)
		return oyk_errf(err, errsz, "no writer");
	if (!v)
		return oyk_errf(err, errsz, "no values");
	if (w->failed)
		return cannot_write(err, errsz);
	/* Check the whole row first, so a refused row leaves nothing. */
	int full = 0;
	for (int i = 0; i < w->ncols; i++) {
		const struct pq_col *c = &w->cols[i];
		if (v[i].null) {
			if (!c->nullable)
				return oyk_errf(err, errsz,
						"column \"%s\": null in a "
						"required column", c->name);
			continue;
		}
		if (c->type == OYK_PARQUET_STRING) {
			if (!v[i].s && v[i].len)
				return oyk_errf(err, errsz,
						"column \"%s\": no string",
						c->name);
			if (v[i].len > PQ_MAX_VALUES_BYTES - 4)
				return oyk_errf(err, errsz,
						"column \"%s\": a string of "
						"%zu bytes, at most %zu",
						c->name, v[i].len,
						PQ_MAX_VALUES_BYTES - 4);
			if (v[i].len && !utf8_valid((const unsigned char *)
						    v[i].s, v[i].len))
				return oyk_errf(err, errsz,
						"column \"%s\": string is not "
						"utf-8", c->name);
		}
		if (c->vals.len + value_size(c, &v[i]) > PQ_MAX_VALUES_BYTES)
			full = 1;
	}
	if (full && flush_group(w, err, errsz))
		return -1;

	for (int i = 0; i < w->ncols; i++) {
		struct pq_col *c = &w->cols[i];
		if (c->nullable) {
			if ((w->rows & 7) == 0) {
				oyk_buf_append(&c->defs, "", 1);
				w->bytes++;
			}
			if (!v[i].null)
				((unsigned char *)c->defs.data)[w->rows >> 3] |=
					(unsigned char)(1u << (w->rows & 7));
		}
		if (v[i].null) {
			c->nulls++;
			continue;
		}
		unsigned char b[8];
		switch (c->type) {
		case OYK_PARQUET_INT64:
			le64(b, (uint64_t)v[i].i);
			oyk_buf_append(&c->vals, (char *)b, 8);
			if (!c->has_minmax || v[i].i < c->imin)
				c->imin = v[i].i;
			if (!c->has_minmax || v[i].i > c->imax)
				c->imax = v[i].i;
			c->has_minmax = 1;
			break;
		case OYK_PARQUET_DOUBLE: {
			uint64_t u;
			memcpy(&u, &v[i].d, 8);
			le64(b, u);
			oyk_buf_append(&c->vals, (char *)b, 8);
			/* NaN has no place in an order: never a min or max */
			if (isnan(v[i].d))
				break;
			if (!c->has_minmax || v[i].d < c->dmin)
				c->dmin = v[i].d;
			if (!c->has_minmax || v[i].d > c->dmax)
				c->dmax = v[i].d;
			c->has_minmax = 1;
			break;
		}
		case OYK_PARQUET_FLOAT: {
			float f = (float)v[i].d;
			uint32_t u;
			memcpy(&u, &f, 4);
			le32(b, u);
			oyk_buf_append(&c->vals, (char *)b, 4);
			if (isnan(f))
				break;
			if (!c->has_minmax || f < c->dmin)
				c->dmin = f;
			if (!c->has_minmax || f > c->dmax)
				c->dmax = f;
			c->has_minmax = 1;
			break;
		}
		case OYK_PARQUET_STRING:
			le32(b, (uint32_t)v[i].len);
			oyk_buf_append(&c->vals, (char *)b, 4);
			if (v[i].len)
				oyk_buf_append(&c->vals, v[i].s, v[i].len);
			break;
		}
		w->bytes += value_size(c, &v[i]);
	}
	w->rows++;
	w->total_rows++;
	if (w->rows >= w->max_rows || w->bytes >= w->max_bytes)
		return flush_group(w, err, errsz);
	return 0;
}

int oyk_parquet_close(struct oyk_parquet_writer *w, char *err, size_t errsz)
{
	if (!w)
		return oyk_errf(err, errsz, "no writer");
	if (flush_group(w, err, errsz)) {
		oyk_parquet_free(w);
		return -1;
	}
	struct oyk_buf f = OYK_BUF_INIT;
	struct tc t;
	tc_init(&t, &f);
	tc_i32(&t, 1, 1); /* version */
	tc_list(&t, 2, TT_STRUCT, (size_t)w->ncols + 1);
	tc_begin(&t);
	tc_str(&t, 4, "schema");
	tc_i32(&t, 5, w->ncols);
	tc_end(&t);
	for (int i = 0; i < w->ncols; i++) {
		const struct pq_col *c = &w->cols[i];
		tc_begin(&t);
		tc_i32(&t, 1, physical_type(c->type));
		tc_i32(&t, 3, c->nullable ? REP_OPTIONAL : REP_REQUIRED);
		tc_str(&t, 4, c->name);
		if (c->type == OYK_PARQUET_STRING) {
			tc_i32(&t, 6, CONVERTED_UTF8);
			tc_struct(&t, 10); /* LogicalType */
			tc_struct(&t, 1);  /* STRING: StringType {} */
			tc_end(&t);
			tc_end(&t);
		}
		tc_end(&t);
	}
	tc_i64(&t, 3, w->total_rows);
	tc_list(&t, 4, TT_STRUCT, w->ngroups);
	if (w->ngroups)
		oyk_buf_append(&f, w->groups.data, w->groups.len);
	if (w->nkv) {
		tc_list(&t, 5, TT_STRUCT, w->nkv);
		oyk_buf_append(&f, w->kv.data, w->kv.len);
	}
	tc_str(&t, 6, "oyk version " OYK_VERSION);
	/* column_orders: TYPE_ORDER for each column, which says that
	 * min_value and max_value are in the type's own (signed) order. */
	tc_list(&t, 7, TT_STRUCT, (size_t)w->ncols);
	for (int i = 0; i < w->ncols; i++) {
		tc_begin(&t);
		tc_struct(&t, 1);
		tc_end(&t);
		tc_end(&t);
	}
	tc_byte(&t, 0);

	int rc = 0;
	if (f.len > INT32_MAX) {
		rc = oyk_errf(err, errsz, "footer of %zu bytes, at most %d",
			      f.len, INT32_MAX);
	} else {
		unsigned char len[4];
		le32(len, (uint32_t)f.len);
		if (put(w, f.data, f.len) || put(w, len, 4) ||
		    put(w, MAGIC, sizeof MAGIC))
			rc = cannot_write(err, errsz);
	}
	oyk_buf_free(&f);
	oyk_parquet_free(w);
	return rc;
}
