/* peer: addresses in canonical form, the trusted list, X-Forwarded-For,
 * and the table of connections by address. */
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include "helpers.h"

static void addresses_are_canonical(void **state)
{
	(void)state;
	char out[OYK_PEER_ADDR_MAX];
	struct sockaddr_in6 v6 = { .sin6_family = AF_INET6 };
	assert_int_equal(inet_pton(AF_INET6, "::ffff:192.0.2.7", &v6.sin6_addr), 1);
	assert_int_equal(oyk_peer_address((void *)&v6, sizeof v6, out, sizeof out), 0);
	assert_string_equal(out, "192.0.2.7"); /* the same client as on IPv4 */
	assert_int_equal(inet_pton(AF_INET6, "2001:DB8:0::1", &v6.sin6_addr), 1);
	assert_int_equal(oyk_peer_address((void *)&v6, sizeof v6, out, sizeof out), 0);
	assert_string_equal(out, "2001:db8::1");
	struct sockaddr_in v4 = { .sin_family = AF_INET };
	v4.sin_addr.s_addr = htonl(0x7f000002);
	assert_int_equal(oyk_peer_address((void *)&v4, sizeof v4, out, sizeof out), 0);
	assert_string_equal(out, "127.0.0.2");
	assert_int_equal(oyk_peer_address((void *)&v4, sizeof v4, out, 5), -1);
	struct sockaddr un = { .sa_family = AF_UNIX };
	assert_int_equal(oyk_peer_address(&un, sizeof un, out, sizeof out), -1);
}

static void trusted_list(void **state)
{
	(void)state;
	const char *list = "127.0.0.1, ::1 10.1.2.3";
	assert_true(oyk_peer_trusted(list, "127.0.0.1"));
	assert_true(oyk_peer_trusted(list, "0:0::1"));
	assert_true(oyk_peer_trusted(list, "::ffff:10.1.2.3"));
	assert_false(oyk_peer_trusted(list, "127.0.0.2"));
	assert_false(oyk_peer_trusted(list, "10.1.2"));
	assert_false(oyk_peer_trusted("", "127.0.0.1"));
	assert_false(oyk_peer_trusted(NULL, "127.0.0.1"));
	char err[200];
	assert_int_equal(oyk_peer_list_valid(list, err, sizeof err), 0);
	assert_int_equal(oyk_peer_list_valid("", err, sizeof err), 0);
	assert_int_equal(oyk_peer_list_valid("127.0.0.1,localhost", err, sizeof err), -1);
	assert_string_equal(err, "'localhost' is not a numeric IPv4 or IPv6 address");
}

static void forwarded_is_the_rightmost(void **state)
{
	(void)state;
	char out[OYK_PEER_ADDR_MAX];
	assert_int_equal(oyk_peer_forwarded("203.0.113.7", out, sizeof out), 0);
	assert_string_equal(out, "203.0.113.7");
	/* what the client wrote comes first; the proxy appends the truth */
	assert_int_equal(oyk_peer_forwarded("1.2.3.4, 10.0.0.9,\t198.51.100.2 ",
					    out, sizeof out), 0);
	assert_string_equal(out, "198.51.100.2");
	assert_int_equal(oyk_peer_forwarded("x, 2001:DB8::0:1", out, sizeof out), 0);
	assert_string_equal(out, "2001:db8::1");
	strcpy(out, "kept");
	assert_int_equal(oyk_peer_forwarded("203.0.113.7, unknown", out, sizeof out), -1);
	assert_int_equal(oyk_peer_forwarded("", out, sizeof out), -1);
	assert_int_equal(oyk_peer_forwarded("203.0.113.7,", out, sizeof out), -1);
	assert_int_equal(oyk_peer_forwarded("203.0.113.7:8080", out, sizeof out), -1);
	assert_int_equal(oyk_peer_forwarded(NULL, out, sizeof out), -1);
}

static void connections_by_address(void **state)
{
	(void)state;
	struct oyk_peers *p = oyk_peers_new(2);
	assert_non_null(p);
	int keys[5];
	int a = oyk_peers_take(p, "10.0.0.1", 2);
	int b = oyk_peers_take(p, "10.0.0.1", 2);
	assert_true(a >= 0 && a == b);
	assert_int_equal(oyk_peers_take(p, "10.0.0.1", 2), -1); /* its limit */
	int c = oyk_peers_take(p, "10.0.0.2", 2);
	assert_true(c >= 0 && c != a);
	assert_int_equal(oyk_peers_take(p, "10.0.0.3", 2), -2); /* full */
	assert_int_equal(oyk_peers_take(p, "10.0.0.1", 0) >= 0, 1); /* no limit */
	oyk_peers_give(p, a);
	assert_int_equal(oyk_peers_held(p, "10.0.0.1"), 2);
	assert_int_equal(oyk_peers_held(p, NULL), 3);
	assert_int_equal(oyk_peers_addresses(p), 2);
	assert_int_equal(oyk_peers_bind(p, &keys[0], a), 0);
	assert_int_equal(oyk_peers_bind(p, &keys[1], a), 0);
	assert_int_equal(oyk_peers_bind(p, &keys[2], c), 0);
	assert_int_equal(oyk_peers_bind(p, &keys[3], 7), -1); /* not a slot */
	assert_int_equal(oyk_peers_release(p, &keys[2]), 1);
	assert_int_equal(oyk_peers_release(p, &keys[2]), 0); /* once */
	assert_int_equal(oyk_peers_held(p, "10.0.0.2"), 0);
	assert_int_equal(oyk_peers_addresses(p), 1);
	/* the freed entry serves a new address */
	assert_true(oyk_peers_take(p, "10.0.0.3", 2) >= 0);
	assert_int_equal(oyk_peers_release(p, &keys[0]), 1);
	assert_int_equal(oyk_peers_release(p, &keys[1]), 1);
	assert_int_equal(oyk_peers_held(p, "10.0.0.1"), 0);
	assert_int_equal(oyk_peers_release(p, &keys[4]), 0);
	oyk_peers_free(p);
	oyk_peers_free(NULL);
}

/* Many connections bound and released in a scrambled order: the hash's
 * deletions keep every other binding findable. */
static void bindings_survive_deletions(void **state)
{
	(void)state;
	enum { N = 500 };
	struct oyk_peers *p = oyk_peers_new(N);
	static char keys[N];
	struct oyk_rng r;
	oyk_rng_seed(&r, 3);
	for (int i = 0; i < N; i++) {
		int s = oyk_peers_take(p, "10.0.0.1", 0);
		assert_true(s >= 0);
		assert_int_equal(oyk_peers_bind(p, &keys[i], s), 0);
	}
	int order[N];
	for (int i = 0; i < N; i++)
		order[i] = i;
	for (int i = N - 1; i > 0; i--) {
		int j = (int)oyk_rng_below(&r, (uint64_t)(i + 1));
		int t = order[i];
		order[i] = order[j];
		order[j] = t;
	}
	for (int i = 0; i < N; i++) {
		assert_int_equal(oyk_peers_release(p, &keys[order[i]]), 1);
		assert_int_equal(oyk_peers_held(p, NULL), (unsigned)(N - 1 - i));
	}
	assert_int_equal(oyk_peers_addresses(p), 0);
	oyk_peers_free(p);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(addresses_are_canonical),
		cmocka_unit_test(trusted_list),
		cmocka_unit_test(forwarded_is_the_rightmost),
		cmocka_unit_test(connections_by_address),
		cmocka_unit_test(bindings_survive_deletions),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
