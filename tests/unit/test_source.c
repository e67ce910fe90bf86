/* source: the 40/30/30 draw of the World over a prepared record. */
#include <sqlite3.h>
#include <unistd.h>

#include "helpers.h"

static char dir[64];

static int setup(void **state)
{
	(void)state;
	temp_dir_make(dir, "source");
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	return temp_dir_remove(dir);
}

static const char *path(const char *name)
{
	static char p[128];
	snprintf(p, sizeof p, "%s/%s", dir, name);
	return p;
}

#define LINEAGES 40
#define PER 10

/* A record of 40 lineages of 10 genomes: genome j of lineage k has
 * fitness k + j/100, so lineage k's best is its last genome, the best 16
 * lineages are 24..39, and the top quartile (100 genomes) is lineages
 * 30..39, from fitness 30.0 up. */
static void prepare(const char *file, char labels[LINEAGES][32])
{
	char err[600];
	struct oyk_db *db = oyk_db_open(file, 0, err, sizeof err);
	assert_non_null(db);
	int64_t run = oyk_db_run_create(db, 1, 0, 15.0, 0, 0.0, err, sizeof err);
	assert_true(run > 0);
	struct oyk_rng r;
	oyk_rng_seed(&r, 5);
	assert_int_equal(oyk_db_begin(db, err, sizeof err), 0);
	for (int k = 0; k < LINEAGES; k++) {
		struct oyk_genome g, root;
		struct oyk_lineage l;
		for (int j = 0; j < PER; j++) {
			assert_int_equal(oyk_genome_random(&g, &r, 0, &r, err,
							   sizeof err), 0);
			if (j == 0) {
				root = g;
				snprintf(l.root_id, sizeof l.root_id, "%s", g.id);
				oyk_lineage_label(l.label, 0, g.id);
				snprintf(labels[k], 32, "%s", l.label);
				l.born_generation = 0;
			} else {
				snprintf(g.parent_id, sizeof g.parent_id, "%s",
					 root.id);
				g.generation = 1;
			}
			g.has_fitness = 1;
			g.fitness = k + j / 100.0;
			assert_int_equal(oyk_db_genome_insert(db, run, &g, &l, 0.0,
							      err, sizeof err), 0);
		}
	}
	assert_int_equal(oyk_db_commit(db, err, sizeof err), 0);
	oyk_db_close(db);
}

static void no_db_all_fresh(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 1);
	char note[400];
	struct oyk_draw d;
	for (int i = 0; i < 200; i++) {
		assert_int_equal(oyk_source_draw(NULL, &r, &r, NULL, 0, &d, note,
						 sizeof note), 0);
		assert_string_equal(note, "");
		assert_int_equal(d.kind, OYK_DRAW_FRESH);
		char want[40];
		snprintf(want, sizeof want, "fresh-%.8s", d.g.id);
		assert_string_equal(d.lineage, want);
		assert_true(d.fitness_origin == 0.0);
		assert_int_equal(d.g.generation, 0);
		assert_int_equal(oyk_genome_check(&d.g, note, sizeof note), 0);
	}
	assert_string_equal(oyk_draw_kind_name(OYK_DRAW_TOP_QUARTILE),
			    "top_quartile");
}

static void missing_db_until_it_exists(void **state)
{
	(void)state;
	char err[600], labels[LINEAGES][32];
	struct oyk_source *s = oyk_source_new(path("later.db"), err, sizeof err);
	assert_non_null(s);
	assert_int_equal(oyk_source_connected(s), 0);
	struct oyk_rng r;
	oyk_rng_seed(&r, 2);
	struct oyk_draw d;
	for (int i = 0; i < 50; i++) {
		assert_int_equal(oyk_source_draw(s, &r, NULL, NULL, 0, &d, err,
						 sizeof err), 0);
		assert_int_equal(d.kind, OYK_DRAW_FRESH);
	}
	prepare(path("later.db"), labels);
	int from_db = 0;
	for (int i = 0; i < 50; i++) {
		assert_int_equal(oyk_source_draw(s, &r, NULL, NULL, 0, &d, err,
						 sizeof err), 0);
		from_db += d.kind != OYK_DRAW_FRESH;
	}
	assert_int_equal(oyk_source_connected(s), 1);
	assert_true(from_db > 20); /* 70% of 50: P(<= 20) < 1e-9 */
	oyk_source_free(s);
	oyk_source_free(NULL);
}

static void empty_db_is_fresh_without_a_note(void **state)
{
	(void)state;
	char err[600];
	struct oyk_db *db = oyk_db_open(path("empty.db"), 0, err, sizeof err);
	assert_non_null(db);
	oyk_db_close(db);
	struct oyk_source *s = oyk_source_new(path("empty.db"), err, sizeof err);
	assert_non_null(s);
	assert_int_equal(oyk_source_connected(s), 1);
	struct oyk_rng r;
	oyk_rng_seed(&r, 3);
	struct oyk_draw d;
	for (int i = 0; i < 50; i++) {
		assert_int_equal(oyk_source_draw(s, &r, NULL, NULL, 0, &d, err,
						 sizeof err), 0);
		assert_string_equal(err, "");
		assert_int_equal(d.kind, OYK_DRAW_FRESH);
	}
	oyk_source_free(s);
}

static void not_ours_is_refused(void **state)
{
	(void)state;
	char err[600];
	FILE *f = fopen(path("junk.db"), "w");
	assert_non_null(f);
	fputs("not a database, not at all, no sir\n", f);
	fclose(f);
	assert_null(oyk_source_new(path("junk.db"), err, sizeof err));
	assert_non_null(strstr(err, "is not an oyk database"));
}

static void the_mix_and_what_each_kind_draws(void **state)
{
	(void)state;
	char err[600], labels[LINEAGES][32];
	prepare(path("mix.db"), labels);
	struct oyk_source *s = oyk_source_new(path("mix.db"), err, sizeof err);
	assert_non_null(s);
	struct oyk_rng r;
	oyk_rng_seed(&r, 4);
	enum { N = 6000 };
	int kinds[3] = { 0, 0, 0 }, seen_top[LINEAGES][PER], seen_lineage[LINEAGES];
	memset(seen_top, 0, sizeof seen_top);
	memset(seen_lineage, 0, sizeof seen_lineage);
	for (int i = 0; i < N; i++) {
		struct oyk_draw d;
		assert_int_equal(oyk_source_draw(s, &r, NULL, NULL, 0, &d, err,
						 sizeof err), 0);
		assert_string_equal(err, "");
		kinds[d.kind]++;
		if (d.kind == OYK_DRAW_FRESH) {
			assert_true(d.fitness_origin == 0.0);
			continue;
		}
		int k = (int)d.fitness_origin, j = (int)lround((d.fitness_origin - k) * 100);
		assert_true(d.g.has_fitness && d.g.fitness == d.fitness_origin);
		assert_string_equal(d.lineage, labels[k]);
		if (d.kind == OYK_DRAW_LINEAGE) {
			/* the best genome of one of the 16 best lineages */
			assert_true(k >= LINEAGES - OYK_SOURCE_LINEAGES);
			assert_int_equal(j, PER - 1);
			seen_lineage[k]++;
		} else {
			assert_true(k >= 30); /* top quartile */
			seen_top[k][j]++;
		}
	}
	/* 40/30/30 within 4 standard deviations of the binomial */
	double p[3] = { 0.4, 0.3, 0.3 };
	for (int k = 0; k < 3; k++) {
		double sd = sqrt(N * p[k] * (1 - p[k]));
		if (fabs(kinds[k] - N * p[k]) > 4 * sd)
			fail_msg("kind %d drawn %d times of %d, expected %.0f +- %.0f",
				 k, kinds[k], N, N * p[k], 4 * sd);
	}
	/* uniform over its set: every member drawn, none grossly often
	 * (about 150 lineage draws each, about 18 top-quartile draws each) */
	for (int k = LINEAGES - OYK_SOURCE_LINEAGES; k < LINEAGES; k++)
		assert_in_range(seen_lineage[k], 75, 225);
	for (int k = 30; k < LINEAGES; k++)
		for (int j = 0; j < PER; j++)
			assert_in_range(seen_top[k][j], 2, 45);
	oyk_source_free(s);
}

static void lineages_in_the_world_are_avoided(void **state)
{
	(void)state;
	char err[600], labels[LINEAGES][32];
	prepare(path("avoid.db"), labels);
	struct oyk_source *s = oyk_source_new(path("avoid.db"), err, sizeof err);
	assert_non_null(s);
	/* fifteen of the best sixteen are in the World: lineage 24 it is */
	const char *present[15];
	for (int i = 0; i < 15; i++)
		present[i] = labels[LINEAGES - 1 - i];
	struct oyk_rng r;
	oyk_rng_seed(&r, 6);
	int lineage_draws = 0;
	for (int i = 0; i < 300; i++) {
		struct oyk_draw d;
		assert_int_equal(oyk_source_draw(s, &r, NULL, present, 15, &d, err,
						 sizeof err), 0);
		if (d.kind != OYK_DRAW_LINEAGE)
			continue;
		lineage_draws++;
		assert_string_equal(d.lineage, labels[LINEAGES - 16]);
	}
	assert_true(lineage_draws > 80);
	/* all sixteen present: any of them, rather than none */
	const char *all[16];
	for (int i = 0; i < 16; i++)
		all[i] = labels[LINEAGES - 1 - i];
	int distinct = 0, seen[LINEAGES] = { 0 };
	for (int i = 0; i < 600; i++) {
		struct oyk_draw d;
		assert_int_equal(oyk_source_draw(s, &r, NULL, all, 16, &d, err,
						 sizeof err), 0);
		if (d.kind == OYK_DRAW_LINEAGE && !seen[(int)d.fitness_origin]++)
			distinct++;
	}
	assert_int_equal(distinct, 16);
	oyk_source_free(s);
}

static void same_seed_same_draws(void **state)
{
	(void)state;
	char err[600], labels[LINEAGES][32];
	prepare(path("seed.db"), labels);
	struct oyk_source *s = oyk_source_new(path("seed.db"), err, sizeof err);
	assert_non_null(s);
	char first[100][OYK_ID_LEN + 1];
	for (int pass = 0; pass < 2; pass++) {
		struct oyk_rng r, ids;
		oyk_rng_seed(&r, 7);
		oyk_rng_seed(&ids, 8);
		for (int i = 0; i < 100; i++) {
			struct oyk_draw d;
			assert_int_equal(oyk_source_draw(s, &r, &ids, NULL, 0, &d,
							 err, sizeof err), 0);
			if (pass == 0)
				snprintf(first[i], sizeof first[i], "%s", d.g.id);
			else
				assert_string_equal(d.g.id, first[i]);
		}
	}
	oyk_source_free(s);
}

static void a_corrupt_genome_falls_back_with_a_note(void **state)
{
	(void)state;
	char err[600], labels[LINEAGES][32];
	prepare(path("bad.db"), labels);
	sqlite3 *h;
	assert_int_equal(sqlite3_open(path("bad.db"), &h), SQLITE_OK);
	assert_int_equal(sqlite3_exec(h, "UPDATE genomes SET genome_json = '{'",
				      NULL, NULL, NULL), SQLITE_OK);
	sqlite3_close(h);
	struct oyk_source *s = oyk_source_new(path("bad.db"), err, sizeof err);
	assert_non_null(s);
	struct oyk_rng r;
	oyk_rng_seed(&r, 9);
	int notes = 0;
	for (int i = 0; i < 40; i++) {
		struct oyk_draw d;
		assert_int_equal(oyk_source_draw(s, &r, NULL, NULL, 0, &d, err,
						 sizeof err), 0);
		assert_int_equal(d.kind, OYK_DRAW_FRESH);
		if (err[0]) {
			notes++;
			assert_non_null(strstr(err, "a stored genome does not parse"));
		}
	}
	assert_true(notes > 15);
	oyk_source_free(s);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(no_db_all_fresh),
		cmocka_unit_test(missing_db_until_it_exists),
		cmocka_unit_test(empty_db_is_fresh_without_a_note),
		cmocka_unit_test(not_ours_is_refused),
		cmocka_unit_test(the_mix_and_what_each_kind_draws),
		cmocka_unit_test(lineages_in_the_world_are_avoided),
		cmocka_unit_test(same_seed_same_draws),
		cmocka_unit_test(a_corrupt_genome_falls_back_with_a_note),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
