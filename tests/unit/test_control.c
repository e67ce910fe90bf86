/* control: the World's control channel — lines in any split, embody
 * granted or refused (the answer), act, release, rejects with their line
 * number, unknown types ignored, a last line without its newline. */
#include "helpers.h"

struct seen {
	char answers[8][600];
	int n_answers;
	long reject_lines[8];
	char rejects[8][300];
	int n_rejects;
	int events_despawned;
};

static int on_event(void *ctx, const char *json)
{
	struct seen *s = ctx;
	if (strstr(json, "\"type\":\"resident_despawned\"") &&
	    strstr(json, "\"released\""))
		s->events_despawned++;
	return 0;
}

static void on_answer(void *ctx, const char *line)
{
	struct seen *s = ctx;
	if (s->n_answers < 8)
		snprintf(s->answers[s->n_answers++], sizeof s->answers[0], "%s",
			 line);
}

static void on_reject(void *ctx, long lineno, const char *why)
{
	struct seen *s = ctx;
	if (s->n_rejects < 8) {
		s->reject_lines[s->n_rejects] = lineno;
		snprintf(s->rejects[s->n_rejects++], sizeof s->rejects[0], "%s",
			 why);
	}
}

static void feed(struct oyk_control *c, const char *text)
{
	char err[400];
	/* a byte at a time: the split must not matter */
	for (size_t i = 0; text[i]; i++)
		assert_int_equal(oyk_control_feed(c, text + i, 1, 0.0, err,
						  sizeof err), 0);
}

static void a_session_through_the_channel(void **state)
{
	(void)state;
	struct seen s;
	memset(&s, 0, sizeof s);
	struct oyk_rng r;
	oyk_rng_seed(&r, 3);
	struct oyk_biosphere_opts bo = { .residents = 1, .rng = &r,
					 .id_rng = &r, .event = on_event,
					 .ctx = &s };
	char err[400];
	struct oyk_biosphere *b = oyk_biosphere_new(&bo, err, sizeof err);
	assert_non_null(b);
	assert_int_equal(oyk_biosphere_fill(b, 0, err, sizeof err), 0);
	struct oyk_control_opts co = { .b = b, .answer = on_answer,
				       .reject = on_reject, .ctx = &s };
	struct oyk_control *c = oyk_control_new(&co);
	assert_non_null(c);

	size_t n;
	char *g4 = fixture("g4.json", &n);
	while (n && (g4[n - 1] == '\n' || g4[n - 1] == ' '))
		g4[--n] = '\0';
	struct oyk_buf in = OYK_BUF_INIT;
	oyk_buf_printf(&in, "\n{\"type\":\"embody\",\"slot\":\"a1\",\"name\":\"ant\","
		       "\"genome\":%s}\n", g4);                         /* 2 */
	oyk_buf_puts(&in, "not json\n");                                /* 3 */
	oyk_buf_puts(&in, "{\"type\":\"embody\",\"genome\":{}}\n");     /* 4 */
	oyk_buf_puts(&in, "{\"type\":\"embody\",\"slot\":\"a2\",\"genome\":{}}\n");
	oyk_buf_puts(&in, "{\"type\":\"a later kind\"}\n");             /* 6 */
	oyk_buf_printf(&in, "{\"type\":\"embody\",\"slot\":\"a1\",\"genome\":%s,"
		       "\"density\":5}\n", g4);                         /* 7 */
	oyk_buf_puts(&in, "{\"type\":\"act\",\"slot\":\"a1\",\"action\":[1,-1,0.5]}\n");
	feed(c, in.data);
	assert_true(oyk_biosphere_slot(b, "a1") >= 0);
	assert_int_equal(oyk_biosphere_count(b), 2);
	assert_int_equal(s.n_rejects, 2);
	assert_int_equal(s.reject_lines[0], 3);
	assert_int_equal(s.reject_lines[1], 4);
	assert_string_equal(s.rejects[1], "embody: no slot");
	assert_true(oyk_control_rejected(c));
	assert_int_equal(s.n_answers, 2);
	assert_non_null(strstr(s.answers[0], "\"type\":\"embed_refused\",\"slot\":\"a2\""));
	assert_non_null(strstr(s.answers[0], "\"reason\":\"genome: "));
	assert_string_equal(s.answers[1], "{\"type\":\"embed_refused\",\"slot\":"
			    "\"a1\",\"reason\":\"density: not a number in [10, "
			    "10000]\"}");
	/* a release as the channel's last line, without its newline */
	feed(c, "{\"type\":\"release\",\"slot\":\"a1\"}");
	assert_true(oyk_biosphere_slot(b, "a1") >= 0); /* not yet whole */
	assert_int_equal(oyk_control_end(c, 0.0, err, sizeof err), 0);
	assert_int_equal(oyk_biosphere_slot(b, "a1"), -1);
	assert_int_equal(s.events_despawned, 1);
	/* a release of a body already gone is nothing */
	feed(c, "{\"type\":\"release\",\"slot\":\"a1\"}\n");
	assert_int_equal(s.n_rejects, 2);
	oyk_control_free(c);
	oyk_control_free(NULL);
	oyk_biosphere_free(b);
	oyk_buf_free(&in);
	free(g4);
}

static void density_member(void **state)
{
	(void)state;
	char err[200];
	double d = -1;
	json_t *o = json_pack("{s:f}", "density", 250.0);
	assert_int_equal(oyk_control_density(o, &d, err, sizeof err), 0);
	assert_true(d == 250.0);
	json_object_set_new(o, "density", json_string("heavy"));
	assert_int_equal(oyk_control_density(o, &d, err, sizeof err), OYK_E_INPUT);
	json_object_del(o, "density");
	assert_int_equal(oyk_control_density(o, &d, err, sizeof err), 0);
	assert_true(d == 0);
	json_decref(o);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(a_session_through_the_channel),
		cmocka_unit_test(density_member),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
