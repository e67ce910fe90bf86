/* agents: the bounds a hostile client meets, driven through the API as
 * oyk-serve drives it (no World: nothing here needs a body): what waits
 * for a client is capped and a client past it is closed (1008) with one
 * error saying why; a session without a body is closed (4008) after its
 * idle time; a client's messages are taken at its fair share. */
#include <unistd.h>

#include "helpers.h"

static char db_path[64];
static char key[OYK_KEY_LEN + 1];
static struct oyk_key_owner owner;

static int world_write(void *ctx, const char *line, size_t len)
{
	(void)ctx, (void)line, (void)len;
	return -1; /* no World: an embody is refused, nothing else is said */
}

static struct oyk_agents *agents(double idle)
{
	char err[400];
	struct oyk_agents_opts o = { .db_path = db_path, .biosphere_bin = "false",
				     .world_write = world_write, .idle_secs = idle };
	struct oyk_agents *a = oyk_agents_new(&o, err, sizeof err);
	assert_non_null(a);
	/* its record opens at the first handshake, as in oyk-serve */
	assert_int_equal(oyk_agents_auth(a, key, &owner, err, sizeof err), 1);
	return a;
}

static int setup(void **state)
{
	(void)state;
	snprintf(db_path, sizeof db_path, "/tmp/oyk-test-agents-%d.db", (int)getpid());
	char err[400];
	struct oyk_db *db = oyk_db_open(db_path, OYK_DB_SHARED, err, sizeof err);
	assert_non_null(db);
	struct oyk_key_new k;
	assert_int_equal(oyk_key_add(db, "ws", OYK_TIER_FREE, &k, err, sizeof err), 0);
	oyk_db_close(db);
	snprintf(key, sizeof key, "%s", k.key);
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	char p[80];
	unlink(db_path);
	snprintf(p, sizeof p, "%s-wal", db_path);
	unlink(p);
	snprintf(p, sizeof p, "%s-shm", db_path);
	unlink(p);
	return 0;
}

/* Every message the client has waiting, the last into last (types). */
static long take_all(struct oyk_agent *s, char *last, size_t n)
{
	struct oyk_buf b = OYK_BUF_INIT;
	long k = 0;
	while (oyk_agent_take(s, &b)) {
		k++;
		snprintf(last, n, "%.*s", (int)b.len, b.data);
	}
	oyk_buf_free(&b);
	return k;
}

static void a_client_that_does_not_read_is_closed(void **state)
{
	(void)state;
	struct oyk_agents *a = agents(0);
	struct oyk_agent *s = oyk_agent_open(a, &owner, NULL);
	assert_non_null(s);
	assert_int_equal(oyk_agents_sockets(a, owner.key_id), 1);
	const char *why;
	/* session_open and 1023 errors wait: still open */
	for (int i = 0; i < OYK_EMBED_QUEUE_LINES - 1; i++)
		oyk_agent_message(s, "x", 1);
	struct oyk_agents_counts c;
	oyk_agents_counts(a, &c);
	assert_int_equal(c.queued_lines, OYK_EMBED_QUEUE_LINES);
	assert_int_equal(oyk_agent_close_code(s, &why), 0);
	/* one more: past the bound, all of it dropped for one error */
	oyk_agent_message(s, "x", 1);
	for (int i = 0; i < 5000; i++)
		oyk_agent_message(s, "x", 1); /* ignored from now on */
	oyk_agents_counts(a, &c);
	assert_int_equal(c.queued_lines, 1);
	assert_int_equal(c.overflows, 1);
	char last[600];
	assert_int_equal(take_all(s, last, sizeof last), 1);
	assert_non_null(strstr(last, "\"code\":\"queue-overflow\""));
	assert_int_equal(oyk_agent_close_code(s, &why), OYK_EMBED_CLOSE_OVERFLOW);
	assert_string_equal(why, "send queue overflow");
	oyk_agent_close(s, 1);
	oyk_agents_free(a);
}

static void a_session_without_a_body_times_out(void **state)
{
	(void)state;
	struct oyk_agents *a = agents(2.0);
	double t0 = oyk_clock_wall();
	struct oyk_agent *s = oyk_agent_open(a, &owner, NULL);
	assert_true(oyk_agent_deadline(s) > t0 + 1.9);
	assert_true(oyk_agent_deadline(s) < t0 + 2.5);
	oyk_agent_pump(s, t0 + 1.0);
	const char *why;
	assert_int_equal(oyk_agent_close_code(s, &why), 0);
	oyk_agent_pump(s, t0 + 3.0);
	char last[600];
	assert_int_equal(take_all(s, last, sizeof last), 2); /* session_open */
	assert_non_null(strstr(last, "\"code\":\"idle\""));
	assert_int_equal(oyk_agent_close_code(s, &why), OYK_EMBED_CLOSE_IDLE);
	struct oyk_agents_counts c;
	oyk_agents_counts(a, &c);
	assert_int_equal(c.idle_closed, 1);
	oyk_agent_close(s, 0);
	oyk_agents_free(a);
}

static void messages_at_a_fair_share(void **state)
{
	(void)state;
	struct oyk_agents *a = agents(0);
	struct oyk_agent *s = oyk_agent_open(a, &owner, NULL);
	double t = 1000.0, rate = OYK_EMBED_RATE_PER_HZ * OYK_EMBED_HZ +
				  OYK_EMBED_RATE_EXTRA;
	long taken = 0;
	while (oyk_agent_may_receive(s, t))
		taken++;
	/* a burst of two seconds' share, then none */
	assert_int_equal(taken, (long)(rate * OYK_EMBED_RATE_BURST_SECS));
	/* (the call that found it spent counted too: one in debt) */
	assert_false(oyk_agent_may_receive(s, t + 0.5 / rate));
	double at = oyk_agent_rx_resume_at(s);
	assert_true(at > t + 2.0 / rate && at <= t + 3.0 / rate + 1e-9);
	assert_true(oyk_agent_may_receive(s, at));
	/* then the rate: a second gives a second's share, to a reader that
	 * waits when told */
	taken = 0;
	for (double u = at; u < at + 1.0; u += 1e-4)
		if (u >= oyk_agent_rx_resume_at(s))
			taken += oyk_agent_may_receive(s, u);
	assert_true(taken >= rate - 2 && taken <= rate + 2);
	struct oyk_agents_counts c;
	oyk_agents_counts(a, &c);
	assert_true(c.paced > 0);
	oyk_agent_close(s, 0);
	oyk_agents_free(a);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(a_client_that_does_not_read_is_closed),
		cmocka_unit_test(a_session_without_a_body_times_out),
		cmocka_unit_test(messages_at_a_fair_share),
	};
	return cmocka_run_group_tests_name("agents", tests, setup, teardown);
}
