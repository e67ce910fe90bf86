/* genome: lossless round trip, key order, and every schema rule's
 * message. */
#include "helpers.h"

static FILE *from(const char *s)
{
	return fmemopen((void *)s, strlen(s), "r");
}

static void round_trip_is_byte_identical(void **state)
{
	(void)state;
	size_t n;
	char *text = fixture("g4.json", &n);
	struct oyk_genome g;
	char err[256];
	assert_int_equal(oyk_genome_parse(&g, text, n, err, sizeof err), 0);
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_genome_print(&b, &g, NULL);
	assert_string_equal(b.data, text);
	/* and the parsed values are what the fixture says */
	assert_int_equal(g.n_segments, 4);
	assert_int_equal(oyk_genome_joints(&g), 3);
	assert_int_equal(oyk_genome_inputs(&g), 6);
	assert_true(g.seg[2].size[0] == 0.3);
	assert_int_equal(g.seg[0].axis, -1);
	assert_int_equal(g.seg[1].axis, 1);
	assert_int_equal(g.seg[2].axis, 0);
	assert_int_equal(g.seg[3].axis, 2);
	assert_string_equal(g.parent_id, "");
	assert_false(g.has_fitness);
	oyk_buf_free(&b);
	free(text);
}

static void random_genomes_round_trip(void **state)
{
	(void)state;
	struct oyk_rng r;
	oyk_rng_seed(&r, 11);
	char err[256];
	struct oyk_buf a = OYK_BUF_INIT, b = OYK_BUF_INIT;
	for (int i = 0; i < 200; i++) {
		struct oyk_genome g, h;
		assert_int_equal(oyk_genome_random(&g, &r, 0, &r, err, sizeof err), 0);
		g.has_fitness = i % 2;
		g.fitness = g.has_fitness ? oyk_rng_uniform(&r) : 0.0;
		oyk_buf_reset(&a);
		oyk_genome_print(&a, &g, NULL);
		assert_int_equal(oyk_genome_parse(&h, a.data, a.len, err, sizeof err), 0);
		assert_memory_equal(&g, &h, sizeof g);
		oyk_buf_reset(&b);
		oyk_genome_print(&b, &h, NULL);
		assert_string_equal(a.data, b.data);
	}
	oyk_buf_free(&a);
	oyk_buf_free(&b);
}

static void key_order_is_the_references(void **state)
{
	(void)state;
	struct oyk_genome g;
	fixture_genome(&g);
	g.has_fitness = 1;
	g.fitness = 1.5;
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_genome_print(&b, &g, NULL);
	const char *keys[] = { "\"id\"", "\"parent_id\"", "\"generation\"",
			       "\"body\"", "\"segments\"", "\"connections\"",
			       "\"brain\"", "\"architecture\"", "\"weights\"",
			       "\"biases\"", "\"fitness\":1.5}" };
	const char *at = b.data;
	for (size_t i = 0; i < sizeof keys / sizeof *keys; i++) {
		const char *p = strstr(at, keys[i]);
		assert_non_null(p);
		at = p;
	}
	oyk_buf_free(&b);
}

static void extra_members_are_carried_over(void **state)
{
	(void)state;
	size_t n;
	char *text = fixture("g4.json", &n);
	json_t *obj = json_loadb(text, n, 0, NULL);
	json_object_set_new(obj, "tag", json_string("a,\"b\""));
	json_object_set_new(obj, "fitness", json_real(9.0));
	struct oyk_genome g;
	char err[256];
	assert_int_equal(oyk_genome_from_json(&g, obj, err, sizeof err), 0);
	assert_true(g.has_fitness);
	assert_true(g.fitness == 9.0);
	g.fitness = 2.25;
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_genome_print(&b, &g, obj);
	const char *tail = ",\"tag\":\"a,\\\"b\\\"\",\"fitness\":2.25}";
	assert_string_equal(b.data + b.len - strlen(tail), tail);
	assert_null(strstr(b.data, "9.0"));
	oyk_buf_free(&b);
	json_decref(obj);
	free(text);
}

static void lineage_label(void **state)
{
	(void)state;
	char t[32];
	assert_string_equal(oyk_lineage_label(t, 192,
			    "5ec947ba1f8c4e2db3a6f0e2d8c9a7b1"), "192-5ec947ba");
}

/* ---- the rejection table ---- */

struct bad {
	const char *path; /* where to change the fixture, "" for the root */
	const char *json; /* the new value (NULL: delete the member) */
	const char *message;
};

static json_t *walk(json_t *v, const char *path, char *last)
{
	/* path like "body.segments[2].size[1]"; returns the container of the
	 * last step and writes that step into last */
	char buf[128];
	snprintf(buf, sizeof buf, "%s", path);
	char *p = buf;
	for (;;) {
		char *dot = strpbrk(p, ".[");
		size_t len = dot ? (size_t)(dot - p) : strlen(p);
		char key[64];
		memcpy(key, p, len);
		key[len] = '\0';
		if (!dot) {
			strcpy(last, key);
			return v;
		}
		if (len)
			v = json_object_get(v, key);
		if (*dot == '[') {
			long idx = strtol(dot + 1, &p, 10);
			p++; /* ']' */
			if (*p == '\0') {
				snprintf(last, 64, "#%ld", idx);
				return v;
			}
			v = json_array_get(v, (size_t)idx);
			if (*p == '.')
				p++;
		} else {
			p = dot + 1;
		}
	}
}

static void check_bad(const struct bad *t)
{
	size_t n;
	char *text = fixture("g4.json", &n);
	json_t *root = json_loadb(text, n, 0, NULL);
	char last[64];
	json_t *c = walk(root, t->path, last);
	json_t *nv = t->json ? json_loads(t->json, JSON_DECODE_ANY, NULL) : NULL;
	if (last[0] == '#') {
		size_t idx = (size_t)atol(last + 1);
		if (nv)
			json_array_set_new(c, idx, nv);
		else
			json_array_remove(c, idx);
	} else if (nv) {
		json_object_set_new(c, last, nv);
	} else {
		json_object_del(c, last);
	}
	char *out = json_dumps(root, JSON_COMPACT);
	struct oyk_genome g;
	char err[256] = "";
	int rc = oyk_genome_parse(&g, out, strlen(out), err, sizeof err);
	if (rc != -1 || strcmp(err, t->message))
		fprintf(stderr, "%s = %s: got '%s'\n", t->path,
			t->json ? t->json : "(deleted)", err);
	assert_int_equal(rc, -1);
	assert_string_equal(err, t->message);
	free(out);
	json_decref(root);
	free(text);
}

static void every_rule_is_checked(void **state)
{
	(void)state;
	static const struct bad table[] = {
		{ "id", NULL, "id: missing" },
		{ "id", "\"0123\"", "id: not 32 lowercase hex digits" },
		{ "id", "\"0123456789ABCDEF0123456789abcdef\"",
		  "id: not 32 lowercase hex digits" },
		{ "id", "7", "id: an integer, not a string" },
		{ "parent_id", NULL, "parent_id: missing" },
		{ "parent_id", "\"xyz\"", "parent_id: not 32 lowercase hex digits" },
		{ "generation", "-1", "generation: -1 is outside [0, 2147483646]" },
		{ "generation", "1.0", "generation: a real, not an integer" },
		{ "generation", "\"3\"", "generation: a string, not an integer" },
		{ "generation", "2147483647",
		  "generation: 2147483647 is outside [0, 2147483646]" },
		{ "body", "[]", "body: an array, not an object" },
		{ "body.segments", "[]", "body.segments: 0 segments, not 3 to 6" },
		{ "body.segments[3]", NULL,
		  "body.connections: 3 elements, not 2" },
		{ "body.segments[0]", NULL,
		  "body.segments[0].joint_type: must be \"free\" for the root segment" },
		{ "body.segments[2].size[1]", "-0.2",
		  "body.segments[2].size[1]: -0.2 is outside [0.10, 0.60]" },
		{ "body.segments[1].size[0]", "0.61",
		  "body.segments[1].size[0]: 0.61 is outside [0.10, 0.60]" },
		{ "body.segments[1].size[0]", "0.0999",
		  "body.segments[1].size[0]: 0.0999 is outside [0.10, 0.60]" },
		{ "body.segments[1].size[2]", "\"big\"",
		  "body.segments[1].size[2]: a string, not a number" },
		{ "body.segments[1].size", "[0.2, 0.2]",
		  "body.segments[1].size: 2 elements, not 3" },
		{ "body.segments[0].joint_axis", "[1, 0, 0]",
		  "body.segments[0].joint_axis: must be null for the root segment" },
		{ "body.segments[1].joint_type", "\"free\"",
		  "body.segments[1].joint_type: must be \"hinge\"" },
		{ "body.segments[1].joint_axis", "[0.5, 0.5, 0]",
		  "body.segments[1].joint_axis: must be one of [1, 0, 0], [0, 1, 0], [0, 0, 1]" },
		{ "body.segments[1].joint_axis", "null",
		  "body.segments[1].joint_axis: null, not an array" },
		{ "body.segments[2].joint_axis", NULL,
		  "body.segments[2].joint_axis: missing" },
		{ "body.connections", NULL, "body.connections: missing" },
		{ "body.connections[2]", NULL, "body.connections: 2 elements, not 3" },
		{ "body.connections[1].from", "0",
		  "body.connections[1].from: must be 1 (a chain)" },
		{ "body.connections[1].to", "3",
		  "body.connections[1].to: must be 2 (a chain)" },
		{ "body.connections[1].anchor", "[0.3, 0, 0]",
		  "body.connections[1].anchor: must be [0.2, 0.0, 0.0], the parent's +X face" },
		{ "brain", NULL, "brain: missing" },
		{ "brain.architecture", "[6, 8, 3]",
		  "brain.architecture: must be [6, 16, 3] for 3 joints" },
		{ "brain.weights[0][15]", NULL,
		  "brain.weights[0]: 15 elements, not 16" },
		{ "brain.weights[0][3]", "[0, 0, 0, 0, 0]",
		  "brain.weights[0][3]: 5 elements, not 6" },
		{ "brain.weights[1][2]", NULL,
		  "brain.weights[1]: 2 elements, not 3" },
		{ "brain.weights[1][0][4]", "true",
		  "brain.weights[1][0][4]: a boolean, not a number" },
		{ "brain.biases[0]", "[1]", "brain.biases[0]: 1 elements, not 16" },
		{ "brain.biases[1][1]", NULL, "brain.biases[1]: 2 elements, not 3" },
		{ "brain.biases", "{}", "brain.biases: an object, not an array" },
	};
	for (size_t i = 0; i < sizeof table / sizeof *table; i++)
		check_bad(&table[i]);
}

static void syntax_errors_and_non_objects(void **state)
{
	(void)state;
	struct oyk_genome g;
	char err[256];
	const char *cases[] = { "{\"id\":", "[1,2]", "42", "nul", "{\"a\":1,\"a\":2}",
				"{\"x\":\"\xff\"}", "{\"x\":1e999}", "{\"x\":NaN}" };
	for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
		err[0] = '\0';
		assert_int_equal(oyk_genome_parse(&g, cases[i], strlen(cases[i]),
						  err, sizeof err), -1);
		assert_true(strlen(err) > 0);
	}
	assert_int_equal(oyk_genome_parse(&g, "[1,2]", 5, err, sizeof err), -1);
	assert_string_equal(err, "record: not a JSON object");
	/* deep nesting is bounded by the parser, not the stack */
	size_t depth = 100000;
	char *deep = malloc(2 * depth + 1);
	memset(deep, '[', depth);
	memset(deep + depth, ']', depth);
	deep[2 * depth] = '\0';
	assert_int_equal(oyk_genome_parse(&g, deep, 2 * depth, err, sizeof err), -1);
	free(deep);
}

static void check_catches_broken_structs(void **state)
{
	(void)state;
	struct oyk_genome g;
	char err[256];
	fixture_genome(&g);
	assert_int_equal(oyk_genome_check(&g, err, sizeof err), 0);
	g.seg[1].size[2] = 0.7;
	assert_int_equal(oyk_genome_check(&g, err, sizeof err), -1);
	assert_string_equal(err, "body.segments[1].size[2]: 0.7 is outside [0.10, 0.60]");
	fixture_genome(&g);
	g.n_segments = 7;
	assert_int_equal(oyk_genome_check(&g, err, sizeof err), -1);
	fixture_genome(&g);
	g.seg[0].axis = 1;
	assert_int_equal(oyk_genome_check(&g, err, sizeof err), -1);
	assert_string_equal(err, "body.segments[0].joint_axis: invalid");
}

/* Records read from JSON Lines (oyk_genome_next): blank lines skipped,
 * rejects named with their line. */
static void genomes_blanks_and_rejects(void **state)
{
	(void)state;
	size_t n;
	char *g4 = fixture("g4.json", &n);
	struct oyk_buf in = OYK_BUF_INIT;
	oyk_buf_printf(&in, "\n   \n%s\n{\"id\":1}\nnot json\n%s", g4, g4);
	FILE *f = from(in.data);
	struct oyk_lines l;
	oyk_lines_init(&l, f, "stdin");
	struct oyk_genome g;
	json_t *obj = NULL;
	char err[400];
	assert_int_equal(oyk_genome_next(&l, &g, &obj, err, sizeof err), 1);
	assert_int_equal(l.lineno, 3);
	assert_non_null(obj);
	json_decref(obj);
	assert_int_equal(oyk_genome_next(&l, &g, NULL, err, sizeof err), 2);
	assert_string_equal(err, "stdin:4: id: an integer, not a string");
	assert_int_equal(oyk_genome_next(&l, &g, NULL, err, sizeof err), 2);
	assert_string_equal(err, "stdin:5: invalid JSON at column 3: "
			    "'[' or '{' expected near 'not'");
	assert_int_equal(oyk_genome_next(&l, &g, NULL, err, sizeof err), 1);
	assert_int_equal(l.lineno, 6);
	assert_int_equal(oyk_genome_next(&l, &g, NULL, err, sizeof err), 0);
	oyk_lines_free(&l);
	fclose(f);
	oyk_buf_free(&in);
	free(g4);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(round_trip_is_byte_identical),
		cmocka_unit_test(genomes_blanks_and_rejects),
		cmocka_unit_test(random_genomes_round_trip),
		cmocka_unit_test(key_order_is_the_references),
		cmocka_unit_test(extra_members_are_carried_over),
		cmocka_unit_test(lineage_label),
		cmocka_unit_test(every_rule_is_checked),
		cmocka_unit_test(syntax_errors_and_non_objects),
		cmocka_unit_test(check_catches_broken_structs),
	};
	return cmocka_run_group_tests_name("genome", tests, NULL, NULL);
}
