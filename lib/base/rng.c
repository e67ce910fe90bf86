/* rng — xoshiro256** seeded through splitmix64, and the draws built on it.
 *
 * Why these: xoshiro256** is small, fast, passes BigCrush, and its whole
 * state is four words we can store in a checkpoint row. splitmix64 is the
 * seeding its authors recommend, so nearby seeds give unrelated streams. */
#include <errno.h>
#include <math.h>
#include <string.h>
#include <sys/random.h>

#include "base/base.h"

static uint64_t splitmix64(uint64_t *x)
{
	uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
	z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
	z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
	return z ^ (z >> 31);
}

void oyk_rng_seed(struct oyk_rng *r, uint64_t seed)
{
	for (int i = 0; i < 4; i++)
		r->s[i] = splitmix64(&seed);
}

uint64_t oyk_rng_hash(const void *data, size_t n)
{
	uint64_t h = 0xcbf29ce484222325ULL; /* FNV-1a */
	const unsigned char *p = data;
	for (size_t i = 0; i < n; i++)
		h = (h ^ p[i]) * 0x100000001b3ULL;
	return h;
}

void oyk_rng_seed_stream(struct oyk_rng *r, uint64_t seed, const char *name)
{
	/* the name's hash, folded into the seed before splitmix64 */
	oyk_rng_seed(r, seed ^ oyk_rng_hash(name, strlen(name)));
}

int oyk_rng_seed_os(struct oyk_rng *r, char *err, size_t errsz)
{
	uint64_t seed;
	if (getrandom(&seed, sizeof seed, 0) != (ssize_t)sizeof seed) {
		snprintf(err, errsz, "cannot read entropy: %s", strerror(errno));
		return -1;
	}
	oyk_rng_seed(r, seed);
	return 0;
}

static inline uint64_t rotl(uint64_t x, int k)
{
	return (x << k) | (x >> (64 - k));
}

uint64_t oyk_rng_u64(struct oyk_rng *r)
{
	uint64_t *s = r->s;
	uint64_t result = rotl(s[1] * 5, 7) * 9;
	uint64_t t = s[1] << 17;
	s[2] ^= s[0];
	s[3] ^= s[1];
	s[1] ^= s[2];
	s[0] ^= s[3];
	s[2] ^= t;
	s[3] = rotl(s[3], 45);
	return result;
}

double oyk_rng_uniform(struct oyk_rng *r)
{
	return (double)(oyk_rng_u64(r) >> 11) * 0x1.0p-53;
}

uint64_t oyk_rng_below(struct oyk_rng *r, uint64_t n)
{
	/* Reject the top partial copy of [0, n) so every value is equally
	 * likely. */
	uint64_t limit = UINT64_MAX - UINT64_MAX % n;
	uint64_t x;
	do
		x = oyk_rng_u64(r);
	while (x >= limit);
	return x % n;
}

double oyk_rng_normal(struct oyk_rng *r)
{
	/* Box–Muller without the cached second value, so the generator's
	 * state alone is the whole state. u1 in (0, 1] keeps log finite. */
	double u1 = 1.0 - oyk_rng_uniform(r);
	double u2 = oyk_rng_uniform(r);
	return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}
