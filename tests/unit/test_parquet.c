/* parquet: the exact bytes of a tiny file and of an empty one, the
 * definition levels' RLE/bit-packed stream, PLAIN values, statistics,
 * row groups split by rows and by bytes, key-value metadata, the errors
 * (schema, null in a required column, bad UTF-8, a failing sink), and
 * the files tests/export/parquet-readers.test.mjs reads with DuckDB and
 * hyparquet (written to $OYK_PQ_OUT, $OYK_PQ_OUT.empty and
 * $OYK_PQ_OUT.levels when OYK_PQ_OUT is set).
 *
 * Everything is decoded back by a small Thrift compact protocol reader
 * written here, independent of the writer's encoder. */
#include "helpers.h"

/* ---- a sink into memory, that can be told to fail -------------------- */

struct mem {
	unsigned char *p;
	size_t len, cap;
	int calls;
	int fail_at; /* fail the call with this number (1-based); 0: never */
};

static int mem_sink(void *ctx, const void *data, size_t len)
{
	struct mem *m = ctx;
	m->calls++;
	if (m->fail_at && m->calls >= m->fail_at)
		return -1;
	assert_true(len > 0);
	if (m->len + len > m->cap) {
		m->cap = (m->len + len) * 2;
		m->p = realloc(m->p, m->cap);
		assert_non_null(m->p);
	}
	memcpy(m->p + m->len, data, len);
	m->len += len;
	return 0;
}

static uint32_t rd32(const unsigned char *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
	       (uint32_t)p[3] << 24;
}

static uint64_t rd64(const unsigned char *p)
{
	return (uint64_t)rd32(p) | (uint64_t)rd32(p + 4) << 32;
}

static double rdd(const unsigned char *p)
{
	uint64_t u = rd64(p);
	double d;
	memcpy(&d, &u, 8);
	return d;
}

/* ---- a Thrift compact protocol reader -------------------------------- */

enum { T_TRUE = 1, T_FALSE = 2, T_BYTE = 3, T_I16 = 4, T_I32 = 5,
       T_I64 = 6, T_DOUBLE = 7, T_BINARY = 8, T_LIST = 9, T_SET = 10,
       T_STRUCT = 12 };

struct tnode {
	int id;     /* field id (0 for a list element) */
	int type;   /* compact type; T_TRUE for either bool */
	int64_t i;  /* integers and bools */
	const unsigned char *bin;
	size_t len;
	int elem;   /* a list's element type */
	struct tnode *kids; /* a struct's fields, a list's elements */
	size_t nkids;
};

struct cur {
	const unsigned char *p, *end;
};

static unsigned rbyte(struct cur *c)
{
	if (c->p >= c->end)
		fail_msg("thrift: read past the end");
	return *c->p++;
}

static uint64_t rvarint(struct cur *c)
{
	uint64_t v = 0;
	for (int shift = 0; shift < 64; shift += 7) {
		unsigned b = rbyte(c);
		v |= (uint64_t)(b & 0x7f) << shift;
		if (!(b & 0x80))
			return v;
	}
	fail_msg("thrift: varint too long");
	return 0;
}

static int64_t unzigzag(uint64_t v)
{
	return (int64_t)(v >> 1) ^ -(int64_t)(v & 1);
}

static void tfree(struct tnode *n)
{
	for (size_t k = 0; k < n->nkids; k++)
		tfree(&n->kids[k]);
	free(n->kids);
}

static struct tnode *tadd(struct tnode *n)
{
	n->kids = realloc(n->kids, (n->nkids + 1) * sizeof *n->kids);
	assert_non_null(n->kids);
	struct tnode *k = &n->kids[n->nkids++];
	memset(k, 0, sizeof *k);
	return k;
}

static void tvalue(struct cur *c, struct tnode *n, int type);

static void tstruct(struct cur *c, struct tnode *n)
{
	n->type = T_STRUCT;
	int last = 0;
	for (;;) {
		unsigned b = rbyte(c);
		if (b == 0)
			return;
		int delta = (int)(b >> 4), type = (int)(b & 15);
		int id = delta ? last + delta : (int)unzigzag(rvarint(c));
		last = id;
		struct tnode *k = tadd(n);
		k->id = id;
		if (type == T_TRUE || type == T_FALSE) {
			k->type = T_TRUE;
			k->i = type == T_TRUE;
		} else {
			tvalue(c, k, type);
		}
	}
}

static void tvalue(struct cur *c, struct tnode *n, int type)
{
	n->type = type;
	switch (type) {
	case T_TRUE: /* a bool list element: one byte */
		n->i = rbyte(c) == 1;
		break;
	case T_BYTE:
		n->i = (int8_t)rbyte(c);
		break;
	case T_I16:
	case T_I32:
	case T_I64:
		n->i = unzigzag(rvarint(c));
		break;
	case T_DOUBLE:
		if (c->end - c->p < 8)
			fail_msg("thrift: short double");
		c->p += 8;
		break;
	case T_BINARY:
		n->len = rvarint(c);
		if ((size_t)(c->end - c->p) < n->len)
			fail_msg("thrift: short binary");
		n->bin = c->p;
		c->p += n->len;
		break;
	case T_LIST:
	case T_SET: {
		unsigned b = rbyte(c);
		size_t size = b >> 4;
		n->elem = (int)(b & 15);
		if (size == 15)
			size = rvarint(c);
		for (size_t k = 0; k < size; k++)
			tvalue(c, tadd(n), n->elem == T_FALSE ? T_TRUE : n->elem);
		n->type = T_LIST;
		break;
	}
	case T_STRUCT:
		tstruct(c, n);
		break;
	default:
		fail_msg("thrift: unexpected type %d", type);
	}
}

/* Parse one struct at p (at most len bytes); returns the bytes used. */
static size_t tparse(const unsigned char *p, size_t len, struct tnode *out)
{
	memset(out, 0, sizeof *out);
	struct cur c = { p, p + len };
	tstruct(&c, out);
	return (size_t)(c.p - p);
}

static const struct tnode *tget(const struct tnode *s, int id)
{
	for (size_t k = 0; k < s->nkids; k++)
		if (s->kids[k].id == id)
			return &s->kids[k];
	return NULL;
}

static const struct tnode *tmust(const struct tnode *s, int id, int type)
{
	const struct tnode *k = tget(s, id);
	if (!k)
		fail_msg("thrift: no field %d", id);
	if (k->type != type)
		fail_msg("thrift: field %d has type %d, expected %d", id,
			 k->type, type);
	return k;
}

static int64_t tint(const struct tnode *s, int id)
{
	const struct tnode *k = tget(s, id);
	if (!k)
		fail_msg("thrift: no field %d", id);
	if (k->type != T_I32 && k->type != T_I64 && k->type != T_I16)
		fail_msg("thrift: field %d has type %d, not an integer", id,
			 k->type);
	return k->i;
}

static void tstr_equal(const struct tnode *s, int id, const char *want)
{
	const struct tnode *k = tmust(s, id, T_BINARY);
	if (k->len != strlen(want) || memcmp(k->bin, want, k->len))
		fail_msg("thrift: field %d is '%.*s', expected '%s'", id,
			 (int)k->len, k->bin, want);
}

static void tbin_equal(const struct tnode *k, const char *want)
{
	assert_int_equal(k->type, T_BINARY);
	if (k->len != strlen(want) || memcmp(k->bin, want, k->len))
		fail_msg("thrift: '%.*s', expected '%s'", (int)k->len, k->bin,
			 want);
}

static const struct tnode *tlist(const struct tnode *s, int id, int elem,
				 size_t n)
{
	const struct tnode *k = tmust(s, id, T_LIST);
	assert_int_equal(k->elem, elem);
	assert_int_equal(k->nkids, n);
	return k;
}

/* ---- the file ---------------------------------------------------------- */

/* Check the frame (magic, footer length) and parse the FileMetaData. */
static void parse_file(const struct mem *m, struct tnode *meta)
{
	assert_true(m->len >= 12);
	assert_memory_equal(m->p, "PAR1", 4);
	assert_memory_equal(m->p + m->len - 4, "PAR1", 4);
	uint32_t flen = rd32(m->p + m->len - 8);
	assert_true(flen > 0 && flen <= m->len - 12);
	const unsigned char *footer = m->p + m->len - 8 - flen;
	assert_int_equal(tparse(footer, flen, meta), flen);
	assert_int_equal(tint(meta, 1), 1); /* version */
}

/* The page of column chunk cc: its header parsed into hdr; returns the
 * page's bytes, of *len bytes. Checks the chunk's offsets and sizes. */
static const unsigned char *chunk_page(const struct mem *m,
				       const struct tnode *cc,
				       struct tnode *hdr, size_t *len)
{
	const struct tnode *md = tmust(cc, 3, T_STRUCT);
	int64_t off = tint(md, 9);
	assert_int_equal(tint(cc, 2), off);
	int64_t total = tint(md, 7);
	assert_int_equal(tint(md, 6), total);
	assert_true(off >= 4 && (size_t)(off + total) <= m->len - 8);
	size_t hl = tparse(m->p + off, (size_t)total, hdr);
	assert_int_equal(tint(hdr, 1), 0); /* DATA_PAGE */
	int64_t size = tint(hdr, 2);
	assert_int_equal(tint(hdr, 3), size);
	assert_int_equal((int64_t)hl + size, total);
	const struct tnode *dp = tmust(hdr, 5, T_STRUCT);
	assert_int_equal(tint(dp, 1), tint(md, 5)); /* num_values */
	assert_int_equal(tint(dp, 2), 0);           /* PLAIN */
	assert_int_equal(tint(dp, 3), 3);           /* RLE */
	assert_int_equal(tint(dp, 4), 3);           /* RLE */
	*len = (size_t)size;
	return m->p + off + hl;
}

/* Decode a bit-width-1 RLE/bit-packed hybrid stream of exactly len bytes
 * into n levels; a bit-packed run may pad past n, nothing else may. */
static void decode_levels(const unsigned char *p, size_t len, int *out,
			  size_t n)
{
	struct cur c = { p, p + len };
	size_t i = 0;
	while (c.p < c.end) {
		uint64_t h = rvarint(&c);
		if (h & 1) {
			size_t groups = h >> 1;
			assert_true(groups > 0);
			for (size_t g = 0; g < groups; g++) {
				unsigned b = rbyte(&c);
				for (int k = 0; k < 8; k++, i++) {
					if (i < n)
						out[i] = b >> k & 1;
					else
						assert_int_equal(b >> k & 1, 0);
				}
			}
			assert_true(i < n + 8);
		} else {
			size_t r = h >> 1;
			unsigned v = rbyte(&c);
			assert_true(r > 0 && v <= 1);
			assert_true(i + r <= n);
			for (size_t k = 0; k < r; k++)
				out[i++] = (int)v;
		}
	}
	assert_true(i >= n);
}

struct pq_test {
	struct mem m;
	struct oyk_parquet_writer *w;
	char err[256];
};

static void open_writer(struct pq_test *t, const struct oyk_parquet_column *cols,
			int ncols, size_t rows, size_t bytes)
{
	memset(t, 0, sizeof *t);
	t->w = oyk_parquet_new(cols, ncols, rows, bytes, mem_sink, &t->m, t->err,
			  sizeof t->err);
	if (!t->w)
		fail_msg("oyk_parquet_new: %s", t->err);
	assert_int_equal(t->m.len, 4);
}

static void row(struct pq_test *t, const struct oyk_parquet_value *v)
{
	if (oyk_parquet_row(t->w, v, t->err, sizeof t->err))
		fail_msg("oyk_parquet_row: %s", t->err);
}

static void close_writer(struct pq_test *t)
{
	if (oyk_parquet_close(t->w, t->err, sizeof t->err))
		fail_msg("oyk_parquet_close: %s", t->err);
	t->w = NULL;
}

static struct oyk_parquet_value V_I(int64_t i)
{
	return (struct oyk_parquet_value){ .i = i };
}

static struct oyk_parquet_value V_D(double d)
{
	return (struct oyk_parquet_value){ .d = d };
}

static struct oyk_parquet_value V_S(const char *s)
{
	return (struct oyk_parquet_value){ .s = s, .len = strlen(s) };
}

static const struct oyk_parquet_value V_NULL = { .null = 1 };

/* Save the file at $OYK_PQ_OUT followed by suffix, for the independent
 * readers' test; nothing when OYK_PQ_OUT is unset. */
static void save_for_readers(const struct mem *m, const char *suffix)
{
	const char *out = getenv("OYK_PQ_OUT");
	if (!out || !*out)
		return;
	char path[4096];
	snprintf(path, sizeof path, "%s%s", out, suffix);
	FILE *f = fopen(path, "wb");
	if (!f)
		fail_msg("%s: cannot open", path);
	assert_int_equal(fwrite(m->p, 1, m->len, f), m->len);
	assert_int_equal(fclose(f), 0);
}

/* n nulls ('.') and values ('x'): short random stretches, runs of one
 * kind, and long random stretches (bit-packed runs past 63 groups). */
static void random_pattern(struct oyk_rng *r, char *p, size_t n)
{
	size_t i = 0;
	while (i < n) {
		int mode = (int)oyk_rng_below(r, 3);
		size_t len = 1 + oyk_rng_below(r, mode == 2 ? 900 : 20);
		char run = oyk_rng_below(r, 2) ? 'x' : '.';
		for (size_t k = 0; k < len && i < n; k++, i++)
			p[i] = mode == 1 ? run
			     : oyk_rng_below(r, 2) ? 'x' : '.';
	}
	p[n] = '\0';
}

/* ---- the exact bytes --------------------------------------------------- */

#define CREATED_BY "oyk version " OYK_VERSION

/* Append the footer tail every file ends with: created_by (field 6,
 * after field 4 or 5), column_orders for n columns (one TYPE_ORDER
 * each), the stop. */
static size_t footer_tail(unsigned char *out, int after_kv, int n)
{
	size_t k = 0;
	out[k++] = after_kv ? 0x18 : 0x28;
	out[k++] = (unsigned char)strlen(CREATED_BY);
	memcpy(out + k, CREATED_BY, strlen(CREATED_BY));
	k += strlen(CREATED_BY);
	out[k++] = 0x19;
	out[k++] = (unsigned char)(n << 4 | 0x0c);
	for (int i = 0; i < n; i++) {
		out[k++] = 0x1c;
		out[k++] = 0x00;
		out[k++] = 0x00;
	}
	out[k++] = 0x00;
	return k;
}

static void tiny_file_bytes(void **state)
{
	(void)state;
	/* one required INT64 column "a", rows 1 and -1 */
	const struct oyk_parquet_column cols[] = { { "a", OYK_PARQUET_INT64, 0 } };
	struct pq_test t;
	open_writer(&t, cols, 1, 0, 0);
	row(&t, (struct oyk_parquet_value[]){ V_I(1) });
	row(&t, (struct oyk_parquet_value[]){ V_I(-1) });
	assert_int_equal(t.m.len, 4); /* buffered until the close */
	close_writer(&t);

	static const unsigned char head[] = {
		'P', 'A', 'R', '1',
		/* PageHeader at 4: type 0, sizes 16 and 16, data_page_header
		 * { num_values 2, PLAIN, RLE, RLE } */
		0x15, 0x00, 0x15, 0x20, 0x15, 0x20, 0x2c,
		0x15, 0x04, 0x15, 0x00, 0x15, 0x06, 0x15, 0x06, 0x00, 0x00,
		/* the page: PLAIN 1 and -1, no levels */
		0x01, 0, 0, 0, 0, 0, 0, 0,
		0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
		/* FileMetaData at 37: version 1 */
		0x15, 0x02,
		/* schema: 2 elements; root { name "schema", num_children 1 } */
		0x19, 0x2c,
		0x48, 0x06, 's', 'c', 'h', 'e', 'm', 'a', 0x15, 0x02, 0x00,
		/* { type INT64, repetition REQUIRED, name "a" } */
		0x15, 0x04, 0x25, 0x00, 0x18, 0x01, 'a', 0x00,
		/* num_rows 2 */
		0x16, 0x04,
		/* row_groups: 1; columns: 1 */
		0x19, 0x1c, 0x19, 0x1c,
		/* ColumnChunk { file_offset 4, meta_data { type INT64,
		 * encodings [PLAIN, RLE], path ["a"], UNCOMPRESSED,
		 * num_values 2, sizes 33 and 33, data_page_offset 4 */
		0x26, 0x08, 0x1c,
		0x15, 0x04, 0x19, 0x25, 0x00, 0x06, 0x19, 0x18, 0x01, 'a',
		0x15, 0x00, 0x16, 0x04, 0x16, 0x42, 0x16, 0x42, 0x26, 0x08,
		/* statistics { max 1, min -1, null_count 0, max_value 1,
		 * min_value -1 } */
		0x3c,
		0x18, 0x08, 0x01, 0, 0, 0, 0, 0, 0, 0,
		0x18, 0x08, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
		0x16, 0x00,
		0x28, 0x08, 0x01, 0, 0, 0, 0, 0, 0, 0,
		0x18, 0x08, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
		0x00, 0x00, 0x00,
		/* total_byte_size 33, num_rows 2, file_offset 4,
		 * total_compressed_size 33 */
		0x16, 0x42, 0x16, 0x04, 0x26, 0x08, 0x16, 0x42, 0x00,
	};
	unsigned char want[256];
	memcpy(want, head, sizeof head);
	size_t n = sizeof head;
	n += footer_tail(want + n, 0, 1);
	uint32_t flen = (uint32_t)(n - 37);
	unsigned char tail[8] = { (unsigned char)flen, (unsigned char)(flen >> 8),
				  0, 0, 'P', 'A', 'R', '1' };
	memcpy(want + n, tail, 8);
	n += 8;
	assert_int_equal(t.m.len, n);
	assert_memory_equal(t.m.p, want, n);

	struct tnode meta;
	parse_file(&t.m, &meta);
	tstr_equal(&meta, 6, CREATED_BY);
	tfree(&meta);
	free(t.m.p);
}

static void zero_rows(void **state)
{
	(void)state;
	const struct oyk_parquet_column cols[] = { { "x", OYK_PARQUET_DOUBLE, 1 } };
	struct pq_test t;
	open_writer(&t, cols, 1, 0, 0);
	close_writer(&t);
	static const unsigned char head[] = {
		'P', 'A', 'R', '1',
		/* FileMetaData at 4: version 1; schema: 2 elements */
		0x15, 0x02, 0x19, 0x2c,
		0x48, 0x06, 's', 'c', 'h', 'e', 'm', 'a', 0x15, 0x02, 0x00,
		/* { type DOUBLE, repetition OPTIONAL, name "x" } */
		0x15, 0x0a, 0x25, 0x02, 0x18, 0x01, 'x', 0x00,
		/* num_rows 0, row_groups: an empty list */
		0x16, 0x00, 0x19, 0x0c,
	};
	unsigned char want[128];
	memcpy(want, head, sizeof head);
	size_t n = sizeof head;
	n += footer_tail(want + n, 0, 1);
	unsigned char flen = (unsigned char)(n - 4);
	unsigned char tail[8] = { flen, 0, 0, 0, 'P', 'A', 'R', '1' };
	memcpy(want + n, tail, 8);
	n += 8;
	assert_int_equal(t.m.len, n);
	assert_memory_equal(t.m.p, want, n);

	struct tnode meta;
	parse_file(&t.m, &meta);
	assert_int_equal(tint(&meta, 3), 0);
	tlist(&meta, 4, T_STRUCT, 0);
	assert_null(tget(&meta, 5));
	tfree(&meta);
	free(t.m.p);

	/* the readers' empty file: all three types */
	const struct oyk_parquet_column three[] = {
		{ "i", OYK_PARQUET_INT64, 0 },
		{ "d", OYK_PARQUET_DOUBLE, 1 },
		{ "s", OYK_PARQUET_STRING, 1 },
	};
	open_writer(&t, three, 3, 0, 0);
	close_writer(&t);
	parse_file(&t.m, &meta);
	tlist(&meta, 2, T_STRUCT, 4);
	tlist(&meta, 4, T_STRUCT, 0);
	tfree(&meta);
	save_for_readers(&t.m, ".empty");
	free(t.m.p);
}

/* ---- definition levels -------------------------------------------------- */

/* Write one nullable INT64 column with nulls where pattern has '.', the
 * row number elsewhere; check the page is the 4-byte length, the stream
 * (want, wlen bytes) and the non-null values, and that it decodes back. */
static void check_levels(const char *pattern, const unsigned char *want,
			 size_t wlen)
{
	const struct oyk_parquet_column cols[] = { { "n", OYK_PARQUET_INT64, 1 } };
	struct pq_test t;
	open_writer(&t, cols, 1, 0, 0);
	size_t n = strlen(pattern), nonnull = 0;
	for (size_t i = 0; i < n; i++) {
		struct oyk_parquet_value v = pattern[i] == '.' ? V_NULL
							  : V_I((int64_t)i);
		row(&t, &v);
		nonnull += pattern[i] != '.';
	}
	close_writer(&t);

	struct tnode meta, hdr;
	parse_file(&t.m, &meta);
	const struct tnode *rg = &tlist(&meta, 4, T_STRUCT, 1)->kids[0];
	const struct tnode *cc = &tlist(rg, 1, T_STRUCT, 1)->kids[0];
	size_t len;
	const unsigned char *page = chunk_page(&t.m, cc, &hdr, &len);
	assert_int_equal(len, 4 + wlen + 8 * nonnull);
	assert_int_equal(rd32(page), wlen);
	if (want)
		assert_memory_equal(page + 4, want, wlen);
	int *lv = calloc(n + 8, sizeof *lv);
	decode_levels(page + 4, wlen, lv, n);
	const unsigned char *val = page + 4 + wlen;
	for (size_t i = 0; i < n; i++) {
		assert_int_equal(lv[i], pattern[i] != '.');
		if (lv[i]) {
			assert_int_equal(rd64(val), i);
			val += 8;
		}
	}
	const struct tnode *st = tmust(tmust(cc, 3, T_STRUCT), 12, T_STRUCT);
	assert_int_equal(tint(st, 3), (int64_t)(n - nonnull));
	free(lv);
	tfree(&hdr);
	tfree(&meta);
	free(t.m.p);
}

static void definition_levels_known_patterns(void **state)
{
	(void)state;
	/* RLE: 5 × 1 */
	check_levels("xxxxx", (const unsigned char[]){ 0x0a, 0x01 }, 2);
	/* RLE: 3 × 0, and no values at all */
	check_levels("...", (const unsigned char[]){ 0x06, 0x00 }, 2);
	/* bit-packed, one group: 1,0,1,0,1 → 0b10101, padded */
	check_levels("x.x.x", (const unsigned char[]){ 0x03, 0x15 }, 2);
	/* RLE 10 × 1, RLE 10 × 0 */
	check_levels("xxxxxxxxxx..........",
		     (const unsigned char[]){ 0x14, 0x01, 0x14, 0x00 }, 4);
	/* bit-packed, two groups: 1,0,1,1,1,1,1,1 | 1,1,1,1,0 */
	check_levels("x.xxxxxxxxxx.",
		     (const unsigned char[]){ 0x05, 0xfd, 0x0f }, 3);
	/* RLE 8 × 0, then bit-packed 1,1,1,0 */
	check_levels("........xxx.",
		     (const unsigned char[]){ 0x10, 0x00, 0x03, 0x07 }, 4);
	/* bit-packed 1,0 then a run to the end: RLE 9 × 1 */
	check_levels("x.xxxxxxxxxxxxxxx",
		     (const unsigned char[]){ 0x03, 0xfd, 0x12, 0x01 }, 4);
	/* one row of each */
	check_levels("x", (const unsigned char[]){ 0x02, 0x01 }, 1 + 1);
	check_levels(".", (const unsigned char[]){ 0x02, 0x00 }, 2);
	/* 520 alternating: bit-packed runs of at most 63 groups (504
	 * values, a one-byte header), then the other 2 groups */
	char alt[521];
	unsigned char alt_want[67];
	for (int i = 0; i < 520; i++)
		alt[i] = i % 2 ? '.' : 'x';
	alt[520] = '\0';
	alt_want[0] = 63 << 1 | 1;
	memset(alt_want + 1, 0x55, 63);
	alt_want[64] = 2 << 1 | 1;
	alt_want[65] = alt_want[66] = 0x55;
	check_levels(alt, alt_want, sizeof alt_want);
	/* 300 rows RLE: the header is a two-byte varint (600) */
	char many[301];
	memset(many, 'x', 300);
	many[300] = '\0';
	check_levels(many, (const unsigned char[]){ 0xd8, 0x04, 0x01 }, 3);
}

static void definition_levels_random_round_trip(void **state)
{
	(void)state;
	/* runs of every length, alternations, long bit-packed stretches
	 * (more than 63 groups), checked by decoding only */
	struct oyk_rng r;
	oyk_rng_seed(&r, 7);
	enum { N = 5000 };
	char *p = malloc(N + 1);
	random_pattern(&r, p, N);

	/* the stream's length is whatever the encoder chose: learn it
	 * from a first pass, then check everything with it */
	const struct oyk_parquet_column cols[] = { { "n", OYK_PARQUET_INT64, 1 } };
	struct pq_test t;
	open_writer(&t, cols, 1, 0, 0);
	for (size_t k = 0; k < N; k++) {
		struct oyk_parquet_value v = p[k] == '.' ? V_NULL : V_I((int64_t)k);
		row(&t, &v);
	}
	close_writer(&t);
	struct tnode meta, hdr;
	parse_file(&t.m, &meta);
	const struct tnode *rg = &tlist(&meta, 4, T_STRUCT, 1)->kids[0];
	const struct tnode *cc = &tlist(rg, 1, T_STRUCT, 1)->kids[0];
	size_t len;
	const unsigned char *page = chunk_page(&t.m, cc, &hdr, &len);
	uint32_t wlen = rd32(page);
	/* a quarter byte a row is the encoder's worst case */
	assert_true(wlen <= N / 4 + 3);
	tfree(&hdr);
	tfree(&meta);
	free(t.m.p);
	check_levels(p, NULL, wlen);
	free(p);
}

/* ---- values, schema, statistics ------------------------------------------ */

static void strings_and_schema(void **state)
{
	(void)state;
	const struct oyk_parquet_column cols[] = {
		{ "s", OYK_PARQUET_STRING, 1 },
		{ "t", OYK_PARQUET_STRING, 0 },
	};
	struct pq_test t;
	open_writer(&t, cols, 2, 0, 0);
	row(&t, (struct oyk_parquet_value[]){ V_S("ab"), V_S("é") });
	row(&t, (struct oyk_parquet_value[]){ V_NULL, V_S("") });
	/* an empty string, not a null; s NULL with len 0 is one too */
	row(&t, (struct oyk_parquet_value[]){ V_S(""),
					 (struct oyk_parquet_value){ .s = NULL } });
	close_writer(&t);

	struct tnode meta, hdr;
	parse_file(&t.m, &meta);
	const struct tnode *schema = tlist(&meta, 2, T_STRUCT, 3);
	tstr_equal(&schema->kids[0], 4, "schema");
	assert_int_equal(tint(&schema->kids[0], 5), 2);
	assert_null(tget(&schema->kids[0], 1));
	for (int c = 1; c <= 2; c++) {
		const struct tnode *e = &schema->kids[c];
		tstr_equal(e, 4, c == 1 ? "s" : "t");
		assert_int_equal(tint(e, 1), 6);      /* BYTE_ARRAY */
		assert_int_equal(tint(e, 3), c == 1); /* OPTIONAL, REQUIRED */
		assert_int_equal(tint(e, 6), 0);      /* UTF8 */
		const struct tnode *lt = tmust(e, 10, T_STRUCT);
		assert_int_equal(lt->nkids, 1);
		assert_int_equal(tmust(lt, 1, T_STRUCT)->nkids, 0); /* STRING */
	}
	const struct tnode *rg = &tlist(&meta, 4, T_STRUCT, 1)->kids[0];
	const struct tnode *ccs = tlist(rg, 1, T_STRUCT, 2);
	size_t len;
	const unsigned char *page = chunk_page(&t.m, &ccs->kids[0], &hdr, &len);
	static const unsigned char s_page[] = {
		0x02, 0, 0, 0, 0x03, 0x05, /* levels 1,0,1 */
		0x02, 0, 0, 0, 'a', 'b',
		0x00, 0, 0, 0,
	};
	assert_int_equal(len, sizeof s_page);
	assert_memory_equal(page, s_page, len);
	tfree(&hdr);
	page = chunk_page(&t.m, &ccs->kids[1], &hdr, &len);
	static const unsigned char t_page[] = {
		0x02, 0, 0, 0, 0xc3, 0xa9, 0, 0, 0, 0, 0, 0, 0, 0,
	};
	assert_int_equal(len, sizeof t_page);
	assert_memory_equal(page, t_page, len);
	tfree(&hdr);
	for (int c = 0; c < 2; c++) {
		const struct tnode *md = tmust(&ccs->kids[c], 3, T_STRUCT);
		tbin_equal(&tlist(md, 3, T_BINARY, 1)->kids[0], c ? "t" : "s");
		const struct tnode *st = tmust(md, 12, T_STRUCT);
		assert_int_equal(st->nkids, 1); /* null_count, no min or max */
		assert_int_equal(tint(st, 3), c ? 0 : 1);
	}
	tfree(&meta);
	free(t.m.p);
}

/* The 8 bytes of statistics field id of column chunk cc. */
static const unsigned char *stat(const struct tnode *cc, int id)
{
	const struct tnode *st = tmust(tmust(cc, 3, T_STRUCT), 12, T_STRUCT);
	const struct tnode *k = tget(st, id);
	if (!k)
		return NULL;
	assert_int_equal(k->type, T_BINARY);
	assert_int_equal(k->len, 8);
	return k->bin;
}

static void statistics(void **state)
{
	(void)state;
	const struct oyk_parquet_column cols[] = {
		{ "i", OYK_PARQUET_INT64, 1 },
		{ "d", OYK_PARQUET_DOUBLE, 1 },
		{ "z", OYK_PARQUET_DOUBLE, 0 },
		{ "e", OYK_PARQUET_INT64, 1 },
	};
	struct pq_test t;
	open_writer(&t, cols, 4, 0, 0);
	row(&t, (struct oyk_parquet_value[]){ V_I(5), V_D(NAN), V_D(0.0), V_NULL });
	row(&t, (struct oyk_parquet_value[]){ V_NULL, V_D(-2.5), V_D(-0.0), V_NULL });
	row(&t, (struct oyk_parquet_value[]){ V_I(INT64_MIN), V_D(INFINITY),
					 V_D(0.0), V_NULL });
	row(&t, (struct oyk_parquet_value[]){ V_I(7), V_NULL, V_D(-0.0), V_NULL });
	close_writer(&t);

	struct tnode meta;
	parse_file(&t.m, &meta);
	const struct tnode *rg = &tlist(&meta, 4, T_STRUCT, 1)->kids[0];
	const struct tnode *cc = tlist(rg, 1, T_STRUCT, 4)->kids;
	/* the deprecated fields (1 max, 2 min) equal the new (5, 6) */
	for (int c = 0; c < 3; c++) {
		assert_memory_equal(stat(&cc[c], 1), stat(&cc[c], 5), 8);
		assert_memory_equal(stat(&cc[c], 2), stat(&cc[c], 6), 8);
	}
	assert_int_equal((int64_t)rd64(stat(&cc[0], 6)), INT64_MIN);
	assert_int_equal((int64_t)rd64(stat(&cc[0], 5)), 7);
	/* NaN is never a min or max; infinity is */
	assert_true(rdd(stat(&cc[1], 6)) == -2.5);
	assert_true(isinf(rdd(stat(&cc[1], 5))) && rdd(stat(&cc[1], 5)) > 0);
	/* zeros: min -0.0, max +0.0 */
	assert_int_equal(rd64(stat(&cc[2], 6)), UINT64_C(0x8000000000000000));
	assert_int_equal(rd64(stat(&cc[2], 5)), 0);
	/* all null: no min or max at all */
	for (int id = 1; id <= 6; id++)
		if (id != 3)
			assert_null(stat(&cc[3], id));
	int64_t nulls[] = { 1, 1, 0, 4 };
	for (int c = 0; c < 4; c++) {
		const struct tnode *md = tmust(&cc[c], 3, T_STRUCT);
		assert_int_equal(tint(tmust(md, 12, T_STRUCT), 3), nulls[c]);
		assert_int_equal(tint(md, 5), 4);
		assert_int_equal(tint(md, 1), c == 1 || c == 2 ? 5 : 2);
		const struct tnode *enc = tlist(md, 2, T_I32, 2);
		assert_int_equal(enc->kids[0].i, 0);
		assert_int_equal(enc->kids[1].i, 3);
		assert_int_equal(tint(md, 4), 0);
	}
	/* one all-NaN double chunk: no min or max either */
	tfree(&meta);
	free(t.m.p);
	open_writer(&t, &cols[1], 1, 0, 0);
	row(&t, (struct oyk_parquet_value[]){ V_D(NAN) });
	close_writer(&t);
	parse_file(&t.m, &meta);
	rg = &tlist(&meta, 4, T_STRUCT, 1)->kids[0];
	cc = tlist(rg, 1, T_STRUCT, 1)->kids;
	assert_null(stat(cc, 5));
	assert_null(stat(cc, 1));
	tfree(&meta);
	free(t.m.p);
}

/* ---- row groups ----------------------------------------------------------- */

/* Check the row groups of a parsed file: their row counts, that chunks
 * follow each other from offset 4 up to the footer, and the sizes. */
static void check_groups(const struct mem *m, const struct tnode *meta,
			 const int64_t *rows, size_t ngroups, int ncols)
{
	const struct tnode *rgs = tlist(meta, 4, T_STRUCT, ngroups);
	int64_t off = 4, total_rows = 0;
	for (size_t g = 0; g < ngroups; g++) {
		const struct tnode *rg = &rgs->kids[g];
		assert_int_equal(tint(rg, 3), rows[g]);
		assert_int_equal(tint(rg, 5), off);
		int64_t start = off;
		const struct tnode *ccs = tlist(rg, 1, T_STRUCT, (size_t)ncols);
		for (int c = 0; c < ncols; c++) {
			const struct tnode *md = tmust(&ccs->kids[c], 3,
						       T_STRUCT);
			assert_int_equal(tint(md, 9), off);
			assert_int_equal(tint(md, 5), rows[g]);
			struct tnode hdr;
			size_t len;
			chunk_page(m, &ccs->kids[c], &hdr, &len);
			tfree(&hdr);
			off += tint(md, 7);
		}
		assert_int_equal(tint(rg, 2), off - start);
		assert_int_equal(tint(rg, 6), off - start);
		total_rows += rows[g];
	}
	assert_int_equal(tint(meta, 3), total_rows);
	assert_int_equal((size_t)off + 8 + rd32(m->p + m->len - 8), m->len);
}

static void groups_split_by_rows(void **state)
{
	(void)state;
	const struct oyk_parquet_column cols[] = {
		{ "a", OYK_PARQUET_INT64, 0 },
		{ "b", OYK_PARQUET_STRING, 1 },
	};
	struct pq_test t;
	open_writer(&t, cols, 2, 3, 0);
	size_t flushed[7];
	for (int i = 0; i < 7; i++) {
		row(&t, (struct oyk_parquet_value[]){ V_I(i),
						 i % 2 ? V_NULL : V_S("v") });
		flushed[i] = t.m.len;
	}
	/* a group goes out as soon as it is full */
	assert_int_equal(flushed[0], 4);
	assert_int_equal(flushed[1], 4);
	assert_true(flushed[2] > 4);
	assert_int_equal(flushed[3], flushed[2]);
	assert_true(flushed[5] > flushed[4]);
	assert_int_equal(flushed[6], flushed[5]);
	close_writer(&t);
	struct tnode meta;
	parse_file(&t.m, &meta);
	check_groups(&t.m, &meta, (const int64_t[]){ 3, 3, 1 }, 3, 2);
	tfree(&meta);
	free(t.m.p);

	/* exactly full: no empty group at the close */
	open_writer(&t, cols, 2, 3, 0);
	for (int i = 0; i < 6; i++)
		row(&t, (struct oyk_parquet_value[]){ V_I(i), V_S("") });
	close_writer(&t);
	parse_file(&t.m, &meta);
	check_groups(&t.m, &meta, (const int64_t[]){ 3, 3 }, 2, 2);
	tfree(&meta);
	free(t.m.p);
}

static void groups_split_by_bytes(void **state)
{
	(void)state;
	/* 8 bytes a row: 13 rows reach 100 bytes (12 are 96) */
	const struct oyk_parquet_column one[] = { { "a", OYK_PARQUET_INT64, 0 } };
	struct pq_test t;
	open_writer(&t, one, 1, 0, 100);
	for (int i = 0; i < 30; i++)
		row(&t, (struct oyk_parquet_value[]){ V_I(i) });
	close_writer(&t);
	struct tnode meta;
	parse_file(&t.m, &meta);
	check_groups(&t.m, &meta, (const int64_t[]){ 13, 13, 4 }, 3, 1);
	tfree(&meta);
	free(t.m.p);

	/* reaching the limit exactly is enough: 12 rows are 96 bytes */
	open_writer(&t, one, 1, 0, 96);
	for (int i = 0; i < 30; i++)
		row(&t, (struct oyk_parquet_value[]){ V_I(i) });
	close_writer(&t);
	parse_file(&t.m, &meta);
	check_groups(&t.m, &meta, (const int64_t[]){ 12, 12, 6 }, 3, 1);
	tfree(&meta);
	free(t.m.p);

	/* strings count their 4-byte length: 10 bytes a row, and a nullable
	 * column one byte of levels per 8 rows: 11 bytes, then 21, reach 21 */
	const struct oyk_parquet_column two[] = {
		{ "s", OYK_PARQUET_STRING, 0 },
		{ "n", OYK_PARQUET_DOUBLE, 1 },
	};
	open_writer(&t, two, 2, 1000, 21);
	for (int i = 0; i < 9; i++)
		row(&t, (struct oyk_parquet_value[]){ V_S("abcdef"), V_NULL });
	close_writer(&t);
	parse_file(&t.m, &meta);
	check_groups(&t.m, &meta, (const int64_t[]){ 2, 2, 2, 2, 1 }, 5, 2);
	tfree(&meta);
	free(t.m.p);

	/* a row bigger than the limit is a group of its own */
	open_writer(&t, two, 2, 0, 5);
	row(&t, (struct oyk_parquet_value[]){ V_S("a long string"), V_D(1) });
	row(&t, (struct oyk_parquet_value[]){ V_S("another"), V_NULL });
	close_writer(&t);
	parse_file(&t.m, &meta);
	check_groups(&t.m, &meta, (const int64_t[]){ 1, 1 }, 2, 2);
	tfree(&meta);
	free(t.m.p);
}

/* ---- key-value metadata ------------------------------------------------------ */

static void key_value_metadata(void **state)
{
	(void)state;
	const struct oyk_parquet_column cols[] = { { "a", OYK_PARQUET_INT64, 0 } };
	struct pq_test t;
	open_writer(&t, cols, 1, 0, 0);
	assert_int_equal(oyk_parquet_meta(t.w, "k1", "v, \"1\"\n", t.err,
				     sizeof t.err), 0);
	assert_int_equal(oyk_parquet_meta(t.w, "k2", NULL, t.err, sizeof t.err), 0);
	row(&t, (struct oyk_parquet_value[]){ V_I(1) });
	assert_int_equal(oyk_parquet_meta(t.w, "ü", "", t.err, sizeof t.err), 0);
	assert_int_equal(oyk_parquet_meta(t.w, "", "x", t.err, sizeof t.err), -1);
	assert_string_equal(t.err, "metadata: empty key");
	assert_int_equal(oyk_parquet_meta(t.w, "k", "\xff", t.err, sizeof t.err),
			 -1);
	assert_string_equal(t.err, "metadata \"k\": value is not utf-8");
	close_writer(&t);
	struct tnode meta;
	parse_file(&t.m, &meta);
	const struct tnode *kv = tlist(&meta, 5, T_STRUCT, 3);
	tstr_equal(&kv->kids[0], 1, "k1");
	tstr_equal(&kv->kids[0], 2, "v, \"1\"\n");
	tstr_equal(&kv->kids[1], 1, "k2");
	assert_null(tget(&kv->kids[1], 2));
	tstr_equal(&kv->kids[2], 1, "ü");
	tstr_equal(&kv->kids[2], 2, "");
	tstr_equal(&meta, 6, CREATED_BY);
	tfree(&meta);
	free(t.m.p);
}

/* ---- errors ---------------------------------------------------------------- */

static void expect_bad_schema(const struct oyk_parquet_column *cols, int ncols,
			      const char *msg)
{
	struct mem m = { 0 };
	char err[256] = "";
	assert_null(oyk_parquet_new(cols, ncols, 0, 0, mem_sink, &m, err,
			       sizeof err));
	assert_string_equal(err, msg);
	assert_int_equal(m.len, 0); /* nothing written */
	free(m.p);
}

static void bad_schemas(void **state)
{
	(void)state;
	struct oyk_parquet_column c[1001];
	for (int i = 0; i < 1001; i++)
		c[i] = (struct oyk_parquet_column){ "x", OYK_PARQUET_INT64, 0 };
	expect_bad_schema(c, 0, "no columns");
	expect_bad_schema(NULL, 1, "no columns");
	expect_bad_schema(c, 1001, "1001 columns, at most 1000");
	expect_bad_schema(c, 2, "column \"x\": duplicate name");
	c[1].name = "";
	expect_bad_schema(c, 2, "column 2: empty name");
	c[1].name = NULL;
	expect_bad_schema(c, 2, "column 2: empty name");
	c[1].name = "b\xc3";
	expect_bad_schema(c, 2, "column 2: name is not utf-8");
	c[1].name = "y";
	c[1].type = (enum oyk_parquet_type)7;
	expect_bad_schema(c, 2, "column \"y\": unknown type 7");

	char err[64];
	assert_null(oyk_parquet_new(c, 1, 0, 0, NULL, NULL, err, sizeof err));
	assert_string_equal(err, "no sink");

	/* 1000 distinct names are fine */
	static char names[1000][16];
	for (int i = 0; i < 1000; i++) {
		snprintf(names[i], sizeof names[i], "c%d", i);
		c[i] = (struct oyk_parquet_column){ names[i], OYK_PARQUET_STRING, 1 };
	}
	struct pq_test t;
	open_writer(&t, c, 1000, 0, 0);
	close_writer(&t);
	struct tnode meta;
	parse_file(&t.m, &meta);
	tlist(&meta, 2, T_STRUCT, 1001);
	tfree(&meta);
	free(t.m.p);
}

static void null_in_required_column_refused(void **state)
{
	(void)state;
	const struct oyk_parquet_column cols[] = {
		{ "a", OYK_PARQUET_INT64, 1 },
		{ "b", OYK_PARQUET_DOUBLE, 0 },
		{ "c", OYK_PARQUET_STRING, 1 },
	};
	struct pq_test t;
	open_writer(&t, cols, 3, 0, 0);
	row(&t, (struct oyk_parquet_value[]){ V_I(1), V_D(1), V_S("one") });
	assert_int_equal(oyk_parquet_row(t.w, (struct oyk_parquet_value[]){
					V_I(2), V_NULL, V_S("two") },
				    t.err, sizeof t.err), -1);
	assert_string_equal(t.err, "column \"b\": null in a required column");
	/* the bad row left nothing behind, and the writer goes on */
	assert_int_equal(oyk_parquet_row(t.w, (struct oyk_parquet_value[]){
					V_I(3), V_D(3), V_S("\xe2\x82") },
				    t.err, sizeof t.err), -1);
	assert_string_equal(t.err, "column \"c\": string is not utf-8");
	assert_int_equal(oyk_parquet_row(t.w, (struct oyk_parquet_value[]){
					V_I(4), V_D(4),
					(struct oyk_parquet_value){ .len = 3 } },
				    t.err, sizeof t.err), -1);
	assert_string_equal(t.err, "column \"c\": no string");
	/* refused on its length alone, before a byte is read */
	assert_int_equal(oyk_parquet_row(t.w, (struct oyk_parquet_value[]){
					V_I(5), V_D(5),
					(struct oyk_parquet_value){
						.s = "x", .len = (1 << 30) - 3 } },
				    t.err, sizeof t.err), -1);
	assert_string_equal(t.err, "column \"c\": a string of 1073741821 "
			    "bytes, at most 1073741820");
	assert_int_equal(oyk_parquet_row(t.w, NULL, t.err, sizeof t.err), -1);
	assert_string_equal(t.err, "no values");
	row(&t, (struct oyk_parquet_value[]){ V_NULL, V_D(5), V_NULL });
	close_writer(&t);

	struct tnode meta, hdr;
	parse_file(&t.m, &meta);
	check_groups(&t.m, &meta, (const int64_t[]){ 2 }, 1, 3);
	const struct tnode *cc = tlist(&tlist(&meta, 4, T_STRUCT, 1)->kids[0],
				       1, T_STRUCT, 3)->kids;
	size_t len;
	const unsigned char *page = chunk_page(&t.m, &cc[1], &hdr, &len);
	assert_int_equal(len, 16);
	assert_true(rdd(page) == 1 && rdd(page + 8) == 5);
	tfree(&hdr);
	tfree(&meta);
	free(t.m.p);

	/* NULL writers */
	char err[64];
	assert_int_equal(oyk_parquet_row(NULL, NULL, err, sizeof err), -1);
	assert_int_equal(oyk_parquet_meta(NULL, "k", "v", err, sizeof err), -1);
	assert_int_equal(oyk_parquet_close(NULL, err, sizeof err), -1);
	assert_string_equal(err, "no writer");
	oyk_parquet_free(NULL);
}

static void sink_failure_reported(void **state)
{
	(void)state;
	const struct oyk_parquet_column cols[] = { { "a", OYK_PARQUET_INT64, 1 } };
	char err[64] = "";

	/* the magic */
	struct mem m = { .fail_at = 1 };
	assert_null(oyk_parquet_new(cols, 1, 0, 0, mem_sink, &m, err, sizeof err));
	assert_string_equal(err, "cannot write");

	/* a row group flushed by a row: that row and every later call fail */
	m = (struct mem){ .fail_at = 3 }; /* magic, a page header, ... */
	struct oyk_parquet_writer *w = oyk_parquet_new(cols, 1, 2, 0, mem_sink, &m, err,
					     sizeof err);
	assert_non_null(w);
	assert_int_equal(oyk_parquet_row(w, (struct oyk_parquet_value[]){ V_I(1) }, err,
				    sizeof err), 0);
	strcpy(err, "");
	assert_int_equal(oyk_parquet_row(w, (struct oyk_parquet_value[]){ V_I(2) }, err,
				    sizeof err), -1);
	assert_string_equal(err, "cannot write");
	int calls = m.calls;
	strcpy(err, "");
	assert_int_equal(oyk_parquet_row(w, (struct oyk_parquet_value[]){ V_I(3) }, err,
				    sizeof err), -1);
	assert_string_equal(err, "cannot write");
	strcpy(err, "");
	assert_int_equal(oyk_parquet_close(w, err, sizeof err), -1); /* frees w */
	assert_string_equal(err, "cannot write");
	assert_int_equal(m.calls, calls); /* nothing more was tried */
	free(m.p);

	/* the footer, at the close: every write from the 2nd to the end */
	for (int at = 2; at <= 8; at++) {
		m = (struct mem){ .fail_at = at };
		w = oyk_parquet_new(cols, 1, 0, 0, mem_sink, &m, err, sizeof err);
		assert_non_null(w);
		assert_int_equal(oyk_parquet_row(w, (struct oyk_parquet_value[]){
						    V_I(1) }, err, sizeof err),
				 0);
		strcpy(err, "");
		int rc = oyk_parquet_close(w, err, sizeof err);
		/* magic; header, levels, values; footer, length, magic */
		if (at <= 7) {
			assert_int_equal(rc, -1);
			assert_string_equal(err, "cannot write");
		} else {
			assert_int_equal(rc, 0);
			assert_int_equal(m.calls, 7);
		}
		free(m.p);
	}

	/* abandoned: free without a footer */
	m = (struct mem){ 0 };
	w = oyk_parquet_new(cols, 1, 0, 0, mem_sink, &m, err, sizeof err);
	assert_int_equal(oyk_parquet_row(w, (struct oyk_parquet_value[]){ V_I(1) }, err,
				    sizeof err), 0);
	oyk_parquet_free(w);
	assert_int_equal(m.len, 4);
	free(m.p);
}

/* ---- the file the independent readers check ------------------------------ */

/* tests/export/parquet-readers.test.mjs holds the same values. */
#define DS_ROWS 10
static const int64_t ds_id[DS_ROWS] = {
	1, -2, INT64_MAX, INT64_MIN, 0, 42, 7, 8, 9, 10,
};
static const char *const ds_name[DS_ROWS] = {
	"plain", "comma, here", "quote \" here", "new\nline", NULL,
	"ünïcødé ✓ 日本語 🐛", "", "tab\there", "'single', \"double\"\r\n", NULL,
};
static const int ds_count_null[DS_ROWS] = { 0, 0, 1, 1, 1, 1, 1, 1, 0, 1 };
static const int64_t ds_count[DS_ROWS] = { 3, 4, 0, 0, 0, 0, 0, 0, -5, 0 };
static const char *const ds_label[DS_ROWS] = {
	"a", "b,c", "\"q\"", "x\r\ny", "é", "z", "line1\nline2", "🙂", "",
	"end",
};

static double ds_score(int i, int *null)
{
	static const double v[DS_ROWS] = {
		0.5, 0, -0.0, 1e308, 5e-324, 0, INFINITY, -1.25, NAN,
		3.141592653589793,
	};
	*null = i == 1 || i == 5;
	return v[i];
}

static void dataset_for_readers(void **state)
{
	(void)state;
	const struct oyk_parquet_column cols[] = {
		{ "id", OYK_PARQUET_INT64, 0 },
		{ "score", OYK_PARQUET_DOUBLE, 1 },
		{ "name", OYK_PARQUET_STRING, 1 },
		{ "count", OYK_PARQUET_INT64, 1 },
		{ "label", OYK_PARQUET_STRING, 0 },
		{ "ratio", OYK_PARQUET_DOUBLE, 0 },
	};
	struct pq_test t;
	open_writer(&t, cols, 6, 4, 0);
	assert_int_equal(oyk_parquet_meta(t.w, "oyk.table", "genomes", t.err,
				     sizeof t.err), 0);
	assert_int_equal(oyk_parquet_meta(t.w, "oyk.note",
				     "ünïcødé, \"quoted\",\nnew line", t.err,
				     sizeof t.err), 0);
	assert_int_equal(oyk_parquet_meta(t.w, "oyk.empty", "", t.err,
				     sizeof t.err), 0);
	for (int i = 0; i < DS_ROWS; i++) {
		struct oyk_parquet_value v[6] = { V_I(ds_id[i]) };
		int null;
		v[1] = V_D(ds_score(i, &null));
		v[1].null = null;
		v[2] = ds_name[i] ? V_S(ds_name[i]) : V_NULL;
		v[3] = ds_count_null[i] ? V_NULL : V_I(ds_count[i]);
		v[4] = V_S(ds_label[i]);
		v[5] = V_D(i / 4.0);
		row(&t, v);
	}
	close_writer(&t);
	struct tnode meta;
	parse_file(&t.m, &meta);
	check_groups(&t.m, &meta, (const int64_t[]){ 4, 4, 2 }, 3, 6);
	tlist(&meta, 5, T_STRUCT, 3);
	tfree(&meta);

	save_for_readers(&t.m, "");
	free(t.m.p);
}

/* Many rows with three nullable columns, each with its own random null
 * pattern, in three row groups: the readers must decode the levels. The
 * required column "nulls" tells which are null (bit 0 v, 1 s, 2 d); v is
 * 3 i - 1000, s is "s" i, d is i + 0.5. */
#define LV_ROWS 20000

static void levels_for_readers(void **state)
{
	(void)state;
	const struct oyk_parquet_column cols[] = {
		{ "i", OYK_PARQUET_INT64, 0 },
		{ "nulls", OYK_PARQUET_INT64, 0 },
		{ "v", OYK_PARQUET_INT64, 1 },
		{ "s", OYK_PARQUET_STRING, 1 },
		{ "d", OYK_PARQUET_DOUBLE, 1 },
	};
	static char pat[3][LV_ROWS + 1];
	struct oyk_rng r;
	for (int c = 0; c < 3; c++) {
		oyk_rng_seed(&r, 11 + (uint64_t)c);
		random_pattern(&r, pat[c], LV_ROWS);
	}
	struct pq_test t;
	open_writer(&t, cols, 5, 7000, 0);
	int64_t nulls[3] = { 0 };
	for (int i = 0; i < LV_ROWS; i++) {
		char s[16];
		snprintf(s, sizeof s, "s%d", i);
		int64_t mask = 0;
		for (int c = 0; c < 3; c++)
			if (pat[c][i] == '.') {
				mask |= 1 << c;
				nulls[c]++;
			}
		struct oyk_parquet_value v[5] = {
			V_I(i), V_I(mask),
			mask & 1 ? V_NULL : V_I(3 * (int64_t)i - 1000),
			mask & 2 ? V_NULL : V_S(s),
			mask & 4 ? V_NULL : V_D(i + 0.5),
		};
		row(&t, v);
	}
	close_writer(&t);
	struct tnode meta;
	parse_file(&t.m, &meta);
	check_groups(&t.m, &meta, (const int64_t[]){ 7000, 7000, 6000 }, 3, 5);
	const struct tnode *rgs = tlist(&meta, 4, T_STRUCT, 3);
	for (int c = 0; c < 3; c++) {
		int64_t n = 0;
		for (int g = 0; g < 3; g++) {
			const struct tnode *md = tmust(
				&tmust(&rgs->kids[g], 1, T_LIST)->kids[2 + c],
				3, T_STRUCT);
			n += tint(tmust(md, 12, T_STRUCT), 3);
		}
		assert_int_equal(n, nulls[c]);
		assert_true(n > LV_ROWS / 4 && n < 3 * LV_ROWS / 4);
	}
	tfree(&meta);
	save_for_readers(&t.m, ".levels");
	free(t.m.p);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(tiny_file_bytes),
		cmocka_unit_test(zero_rows),
		cmocka_unit_test(definition_levels_known_patterns),
		cmocka_unit_test(definition_levels_random_round_trip),
		cmocka_unit_test(strings_and_schema),
		cmocka_unit_test(statistics),
		cmocka_unit_test(groups_split_by_rows),
		cmocka_unit_test(groups_split_by_bytes),
		cmocka_unit_test(key_value_metadata),
		cmocka_unit_test(bad_schemas),
		cmocka_unit_test(null_in_required_column_refused),
		cmocka_unit_test(sink_failure_reported),
		cmocka_unit_test(dataset_for_readers),
		cmocka_unit_test(levels_for_readers),
	};
	return cmocka_run_group_tests_name("parquet", tests, NULL, NULL);
}
