/* jsonl: line reading, blank lines, JSON strings. */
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

static void blank(void **state)
{
	(void)state;
	assert_true(oyk_line_blank("", 0));
	assert_true(oyk_line_blank(" \t\r", 3));
	assert_false(oyk_line_blank(" {", 2));
}

/* The escaper writes valid JSON whatever the bytes: well-formed UTF-8 as
 * it is, controls escaped, any other byte as U+FFFD (a message quoting a
 * broken input was invalid JSON: found by tests/fuzz/fuzz_embed.c). */
static void strings_always_json(void **state)
{
	(void)state;
	struct oyk_buf b = OYK_BUF_INIT;
	static const char ok[] = "a\"\\\n\x01 \xc3\xa9\xe2\x82\xac\xf0\x9f\x98\x80";
	oyk_json_print_string(&b, ok, sizeof ok - 1);
	assert_string_equal(b.data, "\"a\\\"\\\\\\n\\u0001 \xc3\xa9\xe2\x82\xac"
			    "\xf0\x9f\x98\x80\"");
	oyk_buf_reset(&b);
	/* a stray continuation, an overlong form, a surrogate, a lead byte
	 * cut short by the end */
	static const char broken[] = "x\x80y\xc0\xafz\xed\xa0\x80w\xe2\x82";
	oyk_json_print_string(&b, broken, sizeof broken - 1);
	assert_string_equal(b.data, "\"x\xef\xbf\xbdy\xef\xbf\xbd\xef\xbf\xbdz"
			    "\xef\xbf\xbd\xef\xbf\xbd\xef\xbf\xbdw\xef\xbf\xbd"
			    "\xef\xbf\xbd\"");
	assert_true(oyk_utf8_valid(b.data, b.len));
	json_t *v = json_loadb(b.data, b.len, JSON_DECODE_ANY, NULL);
	assert_non_null(v);
	json_decref(v);
	oyk_buf_free(&b);
}

/* %j is a string through the one escaper; the other conversions are
 * printf's, with their lengths, flags and precisions */
static void json_printf_escapes_j(void **state)
{
	(void)state;
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_json_printf(&b, "{\"a\":%j,\"b\":%j,\"n\":%d,\"l\":%ld,"
			"\"ll\":%lld,\"u\":%llu,\"z\":%zu,\"p\":\"%.3s\","
			"\"w\":\"%5d\",\"f\":%.2f,\"raw\":%s}%%", "say \"hi\"\n",
			(const char *)NULL, -7, 123456789012L, -5LL,
			18446744073709551615ULL, (size_t)42, "abcdef", 3, 2.5,
			"true");
	assert_string_equal(b.data, "{\"a\":\"say \\\"hi\\\"\\n\",\"b\":null,"
			    "\"n\":-7,\"l\":123456789012,\"ll\":-5,"
			    "\"u\":18446744073709551615,\"z\":42,\"p\":\"abc\","
			    "\"w\":\"    3\",\"f\":2.50,\"raw\":true}%");
	oyk_buf_free(&b);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(lines_of_any_length),
		cmocka_unit_test(blank),
		cmocka_unit_test(strings_always_json),
		cmocka_unit_test(json_printf_escapes_j),
	};
	return cmocka_run_group_tests_name("jsonl", tests, NULL, NULL);
}
