/* jsonl: line reading, blank lines, records and their line numbers. */
#include "helpers.h"

static FILE *from(const char *s)
{
	return fmemopen((void *)s, strlen(s), "r");
}

static void lines_of_any_length(void **state)
{
	(void)state;
	size_t big = 1 << 20;
	char *s = malloc(big + 16);
	memset(s, 'x', big);
	strcpy(s + big, "\nab\r\nlast");
	FILE *f = from(s);
	struct oyk_lines l;
	oyk_lines_init(&l, f, "t");
	assert_int_equal(oyk_lines_next(&l), 1);
	assert_int_equal(l.len, big);
	assert_int_equal(oyk_lines_next(&l), 1);
	assert_string_equal(l.line, "ab");
	assert_int_equal(oyk_lines_next(&l), 1);
	assert_string_equal(l.line, "last");
	assert_int_equal(l.lineno, 3);
	assert_int_equal(oyk_lines_next(&l), 0);
	oyk_lines_free(&l);
	fclose(f);
	free(s);
}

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
	assert_int_equal(oyk_lines_genome(&l, &g, &obj, err, sizeof err), 1);
	assert_int_equal(l.lineno, 3);
	assert_non_null(obj);
	json_decref(obj);
	assert_int_equal(oyk_lines_genome(&l, &g, NULL, err, sizeof err), 2);
	assert_string_equal(err, "stdin:4: id: an integer, not a string");
	assert_int_equal(oyk_lines_genome(&l, &g, NULL, err, sizeof err), 2);
	assert_string_equal(err, "stdin:5: invalid JSON at column 3: "
			    "'[' or '{' expected near 'not'");
	assert_int_equal(oyk_lines_genome(&l, &g, NULL, err, sizeof err), 1);
	assert_int_equal(l.lineno, 6);
	assert_int_equal(oyk_lines_genome(&l, &g, NULL, err, sizeof err), 0);
	oyk_lines_free(&l);
	fclose(f);
	oyk_buf_free(&in);
	free(g4);
}

static void blank(void **state)
{
	(void)state;
	assert_true(oyk_line_blank("", 0));
	assert_true(oyk_line_blank(" \t\r", 3));
	assert_false(oyk_line_blank(" {", 2));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(lines_of_any_length),
		cmocka_unit_test(genomes_blanks_and_rejects),
		cmocka_unit_test(blank),
	};
	return cmocka_run_group_tests_name("jsonl", tests, NULL, NULL);
}
