/* bucket — the fair share of one client: a token bucket per address in a
 * table of fixed size (memory bounded whatever the addresses a client
 * sprays; a bucket evicted to make room comes back full, which costs the
 * server nothing it did not bound already). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "site/site.h"

#define PROBES 8 /* slots looked at per address: its home and the next 7 */

struct slot {
	char addr[OYK_PEER_ADDR_MAX]; /* "" when free */
	double tokens, at;            /* tokens at time at */
};

struct oyk_buckets {
	double rate, burst;
	size_t mask;
	uint64_t taken, refused;
	struct slot slots[];
};

struct oyk_buckets *oyk_buckets_new(double rate, double burst, size_t cap)
{
	size_t n = 16;
	while (n < cap && n < ((size_t)1 << 24))
		n <<= 1;
	struct oyk_buckets *b = calloc(1, sizeof *b + n * sizeof *b->slots);
	if (!b)
		return NULL;
	b->rate = rate;
	b->burst = burst < 1 ? 1 : burst;
	b->mask = n - 1;
	return b;
}

void oyk_buckets_free(struct oyk_buckets *b)
{
	free(b);
}

/* When s was last used; a free slot's is before any. */
static double last_use(const struct slot *s)
{
	return s->addr[0] ? s->at : -INFINITY;
}

double oyk_buckets_take(struct oyk_buckets *b, const char *addr, double now)
{
	if (!b || b->rate <= 0)
		return 0;
	size_t home = (size_t)oyk_rng_hash(addr, strlen(addr)) & b->mask;
	struct slot *s = NULL, *oldest = NULL;
	for (size_t i = 0; i < PROBES; i++) {
		struct slot *c = &b->slots[(home + i) & b->mask];
		if (!strcmp(c->addr, addr)) {
			s = c;
			break;
		}
		/* a free slot, or else the least recently used (the one
		 * that would be full again soonest) */
		if (!oldest || last_use(c) < last_use(oldest))
			oldest = c;
	}
	if (!s) {
		s = oldest;
		snprintf(s->addr, sizeof s->addr, "%s", addr);
		s->tokens = b->burst;
		s->at = now;
	}
	if (now > s->at) {
		s->tokens = fmin(b->burst, s->tokens + (now - s->at) * b->rate);
		s->at = now;
	}
	if (s->tokens >= 1) {
		s->tokens -= 1;
		b->taken++;
		return 0;
	}
	b->refused++;
	return (1 - s->tokens) / b->rate;
}

void oyk_buckets_counts(const struct oyk_buckets *b, uint64_t *taken,
			uint64_t *refused)
{
	*taken = b ? b->taken : 0;
	*refused = b ? b->refused : 0;
}
