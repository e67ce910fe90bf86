/* fuzz_genome — oyk_genome_parse and oyk_genome_print (lib/core/genome.c),
 * with oyk_json_print (lib/base/jsonl.c) for the members a genome carries
 * over.
 *
 * Input: one JSON Lines record, as a pipeline reads it.
 *
 * Oracle (round trip): a record that parses is a genome that passes
 * oyk_genome_check; printed and parsed again it is the same genome, bit
 * for bit, and printed again the same bytes. Printed with the record's
 * own extra members (oyk_genome_print's extra), it parses as JSON to a
 * genome that is the same again, the same members carried over, and
 * prints to the same bytes. */
#include "fuzz.h"

/* Bit-for-bit equality of what a genome holds (not its padding). */
static void same(const struct oyk_genome *a, const struct oyk_genome *b,
		 const char *what)
{
	FUZZ_CHECK(!strcmp(a->id, b->id) && !strcmp(a->parent_id, b->parent_id),
		   "%s: ids differ", what);
	FUZZ_CHECK(a->generation == b->generation, "%s: generation", what);
	FUZZ_CHECK(a->n_segments == b->n_segments, "%s: n_segments", what);
	for (int k = 0; k < a->n_segments; k++) {
		FUZZ_CHECK(!memcmp(a->seg[k].size, b->seg[k].size,
				   sizeof a->seg[k].size), "%s: seg %d size",
			   what, k);
		FUZZ_CHECK(a->seg[k].axis == b->seg[k].axis, "%s: seg %d axis",
			   what, k);
	}
	int nj = oyk_genome_joints(a), in = oyk_genome_inputs(a);
	for (int r = 0; r < OYK_HIDDEN; r++)
		FUZZ_CHECK(!memcmp(a->w0[r], b->w0[r], (size_t)in * sizeof(double)),
			   "%s: w0[%d]", what, r);
	for (int r = 0; r < nj; r++)
		FUZZ_CHECK(!memcmp(a->w1[r], b->w1[r], sizeof a->w1[r]),
			   "%s: w1[%d]", what, r);
	FUZZ_CHECK(!memcmp(a->b0, b->b0, sizeof a->b0), "%s: b0", what);
	FUZZ_CHECK(!memcmp(a->b1, b->b1, (size_t)nj * sizeof(double)),
		   "%s: b1", what);
	FUZZ_CHECK(a->has_fitness == b->has_fitness, "%s: has_fitness", what);
	if (a->has_fitness)
		FUZZ_CHECK(!memcmp(&a->fitness, &b->fitness, sizeof a->fitness),
			   "%s: fitness", what);
}

static void parse_ok(struct oyk_genome *g, const struct oyk_buf *b,
		     const char *what)
{
	char err[400];
	if (oyk_genome_parse(g, b->data, b->len, err, sizeof err))
		fuzz_fail("%s does not parse: %s\n%s", what, err, b->data);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	char err[400];
	struct oyk_genome g, g2, g3;
	if (oyk_genome_parse(&g, (const char *)data, size, err, sizeof err)) {
		FUZZ_CHECK(err[0], "refused without a message");
		return 0;
	}
	FUZZ_CHECK(oyk_genome_check(&g, err, sizeof err) == 0,
		   "parsed, but the check refuses it: %s", err);

	/* without extras: parse . print is the identity on genomes, and
	 * print . parse on its texts */
	struct oyk_buf b1 = OYK_BUF_INIT, b2 = OYK_BUF_INIT;
	oyk_genome_print(&b1, &g, NULL);
	parse_ok(&g2, &b1, "the printed genome");
	same(&g, &g2, "print then parse");
	oyk_genome_print(&b2, &g2, NULL);
	FUZZ_CHECK(b1.len == b2.len && !memcmp(b1.data, b2.data, b1.len),
		   "printed twice, two texts:\n%s\n%s", b1.data, b2.data);

	/* with the record's own members carried over */
	json_t *rec = oyk_json_record((const char *)data, size, err, sizeof err);
	FUZZ_CHECK(rec, "parsed as a genome, not as a record: %s", err);
	struct oyk_buf b3 = OYK_BUF_INIT, b4 = OYK_BUF_INIT;
	oyk_genome_print(&b3, &g, rec);
	json_t *rec3 = oyk_json_record(b3.data, b3.len, err, sizeof err);
	if (!rec3)
		fuzz_fail("printed with extras, not JSON: %s\n%s", err, b3.data);
	parse_ok(&g3, &b3, "the genome printed with extras");
	same(&g, &g3, "print with extras then parse");
	/* every extra member survives, the same value */
	const char *key;
	json_t *val;
	json_object_foreach(rec, key, val) {
		if (!strcmp(key, "id") || !strcmp(key, "parent_id") ||
		    !strcmp(key, "generation") || !strcmp(key, "body") ||
		    !strcmp(key, "brain") || !strcmp(key, "fitness"))
			continue;
		json_t *got = json_object_get(rec3, key);
		FUZZ_CHECK(got && json_equal(val, got), "extra '%s' changed", key);
	}
	oyk_genome_print(&b4, &g3, rec3);
	FUZZ_CHECK(b3.len == b4.len && !memcmp(b3.data, b4.data, b3.len),
		   "printed twice with extras, two texts:\n%s\n%s", b3.data,
		   b4.data);
	json_decref(rec);
	json_decref(rec3);
	oyk_buf_free(&b1);
	oyk_buf_free(&b2);
	oyk_buf_free(&b3);
	oyk_buf_free(&b4);
	return 0;
}
