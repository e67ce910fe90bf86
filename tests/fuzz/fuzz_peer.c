/* fuzz_peer — lib/site/peer.c: the X-Forwarded-For parser and the trusted
 * list, as the server reads them from a proxy's request, and the table
 * of connections by address.
 *
 * Input: a byte choosing the test, then text.
 *   0: the text is an X-Forwarded-For value;
 *   1: the text is a trusted-proxy list, its first entry the address;
 *   otherwise: a sequence of table operations, two bytes each (what,
 *      which of 8 addresses or 16 connections).
 *
 * Oracle: a forwarded address is a canonical numeric address that parses
 * back to itself, and is the value's rightmost entry; an address the
 * list validator accepts is trusted by it when listed; the table's
 * counts always equal a plain model's (per address and in all), a limit
 * is never passed, and every connection bound is given back once. */
#include <arpa/inet.h>

#include "fuzz.h"

static char *text(const uint8_t *d, size_t n)
{
	char *s = malloc(n + 1);
	if (!s)
		abort();
	memcpy(s, d, n);
	s[n] = '\0';
	return s;
}

static void forwarded(const char *xff)
{
	char out[OYK_PEER_ADDR_MAX], again[OYK_PEER_ADDR_MAX];
	if (oyk_peer_forwarded(xff, out, sizeof out))
		return;
	unsigned char bin[16];
	FUZZ_CHECK(inet_pton(AF_INET, out, bin) == 1 ||
		   inet_pton(AF_INET6, out, bin) == 1,
		   "'%s' gave '%s', not an address", xff, out);
	FUZZ_CHECK(!oyk_peer_forwarded(out, again, sizeof again) &&
		   !strcmp(out, again), "'%s' is not canonical ('%s')", out,
		   again);
	const char *last = strrchr(xff, ',');
	if (last)
		FUZZ_CHECK(!oyk_peer_forwarded(last + 1, again, sizeof again) &&
			   !strcmp(out, again), "'%s': '%s' is not its last "
			   "entry", xff, out);
}

static void trusted(const char *list)
{
	char err[200];
	if (oyk_peer_list_valid(list, err, sizeof err)) {
		FUZZ_CHECK(err[0] == '\'', "refusal without naming: %s", err);
		return;
	}
	size_t n = strcspn(list, ", ");
	if (!n)
		return;
	char first[128];
	if (n >= sizeof first)
		return;
	memcpy(first, list, n);
	first[n] = '\0';
	FUZZ_CHECK(oyk_peer_trusted(list, first), "'%s' does not trust its "
		   "first entry '%s'", list, first);
}

static void table(const uint8_t *d, size_t n)
{
	static const char *const addrs[8] = {
		"10.0.0.1", "10.0.0.2", "::1", "2001:db8::1",
		"192.0.2.9", "127.0.0.1", "10.0.0.3", "fe80::1",
	};
	enum { CONNS = 16, LIMIT = 3 };
	struct oyk_peers *p = oyk_peers_new(6);
	FUZZ_CHECK(p, "no table");
	int slot_of[CONNS], addr_of[CONNS];
	unsigned held[8] = { 0 }, total = 0;
	for (int i = 0; i < CONNS; i++)
		slot_of[i] = -1;
	for (size_t i = 0; i + 1 < n; i += 2) {
		int c = d[i + 1] % CONNS, a = d[i + 1] % 8;
		if (d[i] & 1) { /* connection c ends */
			int was = slot_of[c] >= 0;
			FUZZ_CHECK(oyk_peers_release(p, &slot_of[c]) == was,
				   "release of %d: held %d", c, was);
			if (was) {
				held[addr_of[c]]--;
				total--;
				slot_of[c] = -1;
			}
		} else if (slot_of[c] < 0) { /* connection c from address a */
			int s = oyk_peers_take(p, addrs[a], LIMIT);
			if (s == -1) {
				FUZZ_CHECK(held[a] == LIMIT, "%s refused at %u",
					   addrs[a], held[a]);
				continue;
			}
			if (s == -2) {
				unsigned used = 0;
				for (int k = 0; k < 8; k++)
					used += held[k] > 0;
				FUZZ_CHECK(used == 6 && !held[a], "table full "
					   "at %u addresses", used);
				continue;
			}
			FUZZ_CHECK(held[a] < LIMIT, "%s past its limit", addrs[a]);
			FUZZ_CHECK(!oyk_peers_bind(p, &slot_of[c], s), "bind");
			slot_of[c] = s;
			addr_of[c] = a;
			held[a]++;
			total++;
		}
		FUZZ_CHECK(oyk_peers_held(p, NULL) == total, "total %u, model %u",
			   oyk_peers_held(p, NULL), total);
		for (int k = 0; k < 8; k++)
			FUZZ_CHECK(oyk_peers_held(p, addrs[k]) == held[k],
				   "%s holds %u, model %u", addrs[k],
				   oyk_peers_held(p, addrs[k]), held[k]);
	}
	for (int c = 0; c < CONNS; c++)
		FUZZ_CHECK(oyk_peers_release(p, &slot_of[c]) == (slot_of[c] >= 0),
			   "final release of %d", c);
	FUZZ_CHECK(oyk_peers_held(p, NULL) == 0 && oyk_peers_addresses(p) == 0,
		   "not all given back");
	oyk_peers_free(p);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	(void)argc;
	(void)argv;
	return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (size < 1 || size > 4096)
		return 0;
	if (data[0] > 1) {
		table(data + 1, size - 1);
		return 0;
	}
	char *s = text(data + 1, size - 1);
	if (data[0] == 0)
		forwarded(s);
	else
		trusted(s);
	free(s);
	return 0;
}
