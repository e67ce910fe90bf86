/* fuzz_filter — oyk_export_filter_set (lib/record/export.c), the parser of the
 * export filters as oyk-export's options and the REST queries give them.
 *
 * Input: pairs, one after another, set on one filter: a byte choosing
 * the key (run, generation, fitness, lineage, genome, joints, or, for
 * any other value, a key read from the input as a C string), then the
 * value as a C string.
 *
 * Oracle: a refused pair says why, its message starting with the key
 * (or naming an unknown one); an accepted pair leaves exactly what it
 * says in the filter (a run >= 1; a range with MIN <= MAX, whole numbers
 * or reals, no NaN, infinite only on an open side; a UTF-8 label; a
 * genome id; 2 to 5 joints), and what it left, written back as text and
 * set again, is the same to the bit (the text has one meaning). Neither
 * side of an accepted range starts with white space (the parser refuses
 * a leading space: no other blank may slip through). */
#include <ctype.h>
#include <limits.h>
#include <math.h>

#include "fuzz.h"

static const char *const keys[] = { "run", "generation", "fitness",
				    "lineage", "genome", "joints" };

static void set_ok(struct oyk_export_filter *f, const char *key,
		   const char *value)
{
	char err[400];
	if (oyk_export_filter_set(f, key, value, err, sizeof err))
		fuzz_fail("%s=%s, written back, is refused: %s", key, value, err);
}

/* Neither side of "MIN:MAX" starts with a blank. */
static void no_blank(const char *value)
{
	const char *colon = strchr(value, ':');
	FUZZ_CHECK(colon, "accepted range '%s' without a colon", value);
	FUZZ_CHECK(!isspace((unsigned char)value[0]) &&
		   !isspace((unsigned char)colon[1]),
		   "accepted range '%s' with a blank", value);
}

static void check(const struct oyk_export_filter *f, const char *key,
		  const char *value)
{
	struct oyk_export_filter g;
	char text[128];
	if (!strcmp(key, "run")) {
		FUZZ_CHECK(f->run >= 1, "run %lld", (long long)f->run);
		snprintf(text, sizeof text, "%lld", (long long)f->run);
		memset(&g, 0, sizeof g);
		set_ok(&g, key, text);
		FUZZ_CHECK(g.run == f->run, "run changed");
	} else if (!strcmp(key, "generation")) {
		FUZZ_CHECK(f->has_generation && f->generation_min <=
			   f->generation_max, "generation %ld:%ld",
			   f->generation_min, f->generation_max);
		no_blank(value);
		char lo[32] = "", hi[32] = "";
		if (f->generation_min != LONG_MIN)
			snprintf(lo, sizeof lo, "%ld", f->generation_min);
		if (f->generation_max != LONG_MAX)
			snprintf(hi, sizeof hi, "%ld", f->generation_max);
		if (!lo[0] && !hi[0])
			return; /* the whole line: "MIN:MAX" in full */
		snprintf(text, sizeof text, "%s:%s", lo, hi);
		memset(&g, 0, sizeof g);
		set_ok(&g, key, text);
		FUZZ_CHECK(g.generation_min == f->generation_min &&
			   g.generation_max == f->generation_max,
			   "generation changed: %s", text);
	} else if (!strcmp(key, "fitness")) {
		double lo = f->fitness_min, hi = f->fitness_max;
		FUZZ_CHECK(f->has_fitness && !isnan(lo) && !isnan(hi) && lo <= hi,
			   "fitness %g:%g", lo, hi);
		FUZZ_CHECK(lo != INFINITY && hi != -INFINITY, "fitness %g:%g",
			   lo, hi);
		no_blank(value);
		char a[40] = "", b[40] = "";
		if (isfinite(lo))
			snprintf(a, sizeof a, "%.17g", lo);
		if (isfinite(hi))
			snprintf(b, sizeof b, "%.17g", hi);
		if (!a[0] && !b[0])
			return;
		snprintf(text, sizeof text, "%s:%s", a, b);
		memset(&g, 0, sizeof g);
		set_ok(&g, key, text);
		FUZZ_CHECK(!memcmp(&g.fitness_min, &lo, sizeof lo) &&
			   !memcmp(&g.fitness_max, &hi, sizeof hi),
			   "fitness changed: %s", text);
	} else if (!strcmp(key, "lineage")) {
		FUZZ_CHECK(f->lineage == value && value[0] &&
			   oyk_utf8_valid(value, strlen(value)), "lineage");
	} else if (!strcmp(key, "genome")) {
		FUZZ_CHECK(f->genome == value && oyk_id_valid(value), "genome");
	} else if (!strcmp(key, "joints")) {
		FUZZ_CHECK(f->joints >= OYK_SEG_MIN - 1 &&
			   f->joints <= OYK_JOINT_MAX, "joints %d", f->joints);
	} else {
		fuzz_fail("unknown key '%s' accepted", key);
	}
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct fin in = { data, size };
	struct oyk_export_filter f;
	memset(&f, 0, sizeof f);
	/* the values must outlive the filter (lineage, genome) */
	char *held[64];
	int nheld = 0;
	while (fin_left(&in) && nheld < 62) {
		unsigned k = fin_u8(&in);
		char *key = k < 6 ? NULL : fin_cstr(&in);
		const char *kname = key ? key : keys[k];
		char *value = fin_cstr(&in);
		char err[400] = "";
		if (oyk_export_filter_set(&f, kname, value, err, sizeof err)) {
			FUZZ_CHECK(err[0], "refused without a message");
			int known = 0;
			for (int i = 0; i < 6; i++)
				known |= !strcmp(kname, keys[i]);
			if (known)
				FUZZ_CHECK(!strncmp(err, kname, strlen(kname)) &&
					   err[strlen(kname)] == ':',
					   "message '%s' does not start with the key",
					   err);
		} else {
			check(&f, kname, value);
		}
		if (key)
			held[nheld++] = key;
		held[nheld++] = value;
	}
	for (int i = 0; i < nheld; i++)
		free(held[i]);
	return 0;
}
