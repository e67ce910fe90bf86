/* peer — who a client is (its address, or the one a trusted proxy
 * forwards) and how many connections each address holds: the numbers the
 * server's per-address limits are decided on (oyk-serve(1), LIMITS). */
#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>

#include "site/site.h"

int oyk_peer_address(const struct sockaddr *sa, size_t len, char *out,
		     size_t outsz)
{
	char buf[INET6_ADDRSTRLEN];
	if (!sa || outsz == 0)
		return -1;
	out[0] = '\0';
	if (sa->sa_family == AF_INET && len >= sizeof(struct sockaddr_in)) {
		const struct sockaddr_in *v4 = (const void *)sa;
		if (!inet_ntop(AF_INET, &v4->sin_addr, buf, sizeof buf))
			return -1;
	} else if (sa->sa_family == AF_INET6 &&
		   len >= sizeof(struct sockaddr_in6)) {
		const struct sockaddr_in6 *v6 = (const void *)sa;
		/* an IPv4 client on a dual-stack socket is ::ffff:a.b.c.d:
		 * the same client as on an IPv4 socket */
		if (IN6_IS_ADDR_V4MAPPED(&v6->sin6_addr)) {
			if (!inet_ntop(AF_INET, &v6->sin6_addr.s6_addr[12], buf,
				       sizeof buf))
				return -1;
		} else if (!inet_ntop(AF_INET6, &v6->sin6_addr, buf,
				      sizeof buf)) {
			return -1;
		}
	} else {
		return -1;
	}
	if (strlen(buf) >= outsz)
		return -1;
	strcpy(out, buf);
	return 0;
}

/* addr in its canonical numeric form, or -1 when it is not an address */
static int canonical(const char *s, size_t n, char *out, size_t outsz)
{
	char tmp[INET6_ADDRSTRLEN + 1];
	unsigned char bin[16];
	if (n == 0 || n >= sizeof tmp)
		return -1;
	memcpy(tmp, s, n);
	tmp[n] = '\0';
	struct sockaddr_in v4 = { .sin_family = AF_INET };
	struct sockaddr_in6 v6 = { .sin6_family = AF_INET6 };
	if (inet_pton(AF_INET, tmp, bin) == 1) {
		memcpy(&v4.sin_addr, bin, 4);
		return oyk_peer_address((const void *)&v4, sizeof v4, out, outsz);
	}
	if (inet_pton(AF_INET6, tmp, bin) == 1) {
		memcpy(&v6.sin6_addr, bin, 16);
		return oyk_peer_address((const void *)&v6, sizeof v6, out, outsz);
	}
	return -1;
}

int oyk_peer_trusted(const char *list, const char *addr)
{
	char want[INET6_ADDRSTRLEN], one[INET6_ADDRSTRLEN];
	if (!list || !addr || canonical(addr, strlen(addr), want, sizeof want))
		return 0;
	for (const char *p = list; *p;) {
		size_t n = strcspn(p, ", ");
		if (n && !canonical(p, n, one, sizeof one) && !strcmp(one, want))
			return 1;
		p += n;
		p += strspn(p, ", ");
	}
	return 0;
}

int oyk_peer_list_valid(const char *list, char *err, size_t errsz)
{
	char one[INET6_ADDRSTRLEN];
	for (const char *p = list; *p;) {
		size_t n = strcspn(p, ", ");
		if (n && canonical(p, n, one, sizeof one))
			return oyk_errf(err, errsz, "'%.*s' is not a numeric IPv4 "
					"or IPv6 address", (int)(n > 60 ? 60 : n),
					p);
		p += n;
		p += strspn(p, ", ");
	}
	return 0;
}

int oyk_peer_forwarded(const char *xff, char *out, size_t outsz)
{
	/* the rightmost entry is the one the nearest proxy appended (nginx's
	 * $proxy_add_x_forwarded_for): the client may write anything to
	 * its left */
	if (!xff)
		return -1;
	size_t end = strlen(xff);
	while (end > 0 && (xff[end - 1] == ' ' || xff[end - 1] == '\t'))
		end--;
	size_t start = end;
	while (start > 0 && xff[start - 1] != ',')
		start--;
	while (start < end && (xff[start] == ' ' || xff[start] == '\t'))
		start++;
	return canonical(xff + start, end - start, out, outsz);
}

/* ---- connections by address ---- */

struct oyk_peers {
	size_t cap, used; /* entries, and those holding a connection */
	size_t total;     /* connections held */
	struct peer_entry {
		char addr[OYK_PEER_ADDR_MAX];
		unsigned held;
	} *e;
	/* which connection holds which slot: open addressing, linear
	 * probing, at most half full (nbind is a power of two) */
	size_t nbind;
	struct peer_binding {
		const void *key;
		int slot;
	} *b;
};

struct oyk_peers *oyk_peers_new(size_t cap)
{
	struct oyk_peers *p = calloc(1, sizeof *p);
	if (!p)
		return NULL;
	p->cap = cap ? cap : 1;
	for (p->nbind = 16; p->nbind < 2 * p->cap; p->nbind *= 2)
		;
	p->e = calloc(p->cap, sizeof *p->e);
	p->b = calloc(p->nbind, sizeof *p->b);
	if (!p->e || !p->b) {
		oyk_peers_free(p);
		return NULL;
	}
	return p;
}

void oyk_peers_free(struct oyk_peers *p)
{
	if (!p)
		return;
	free(p->e);
	free(p->b);
	free(p);
}

static size_t bind_home(const struct oyk_peers *p, const void *key)
{
	uint64_t h = (uint64_t)(uintptr_t)key * 0x9e3779b97f4a7c15ull;
	return (size_t)(h >> 32) & (p->nbind - 1);
}

int oyk_peers_bind(struct oyk_peers *p, const void *key, int slot)
{
	if (!key || slot < 0 || (size_t)slot >= p->cap || !p->e[slot].held)
		return -1;
	size_t i = bind_home(p, key), n = 0;
	while (p->b[i].key && p->b[i].key != key) {
		i = (i + 1) & (p->nbind - 1);
		if (++n == p->nbind)
			return -1;
	}
	p->b[i].key = key;
	p->b[i].slot = slot;
	return 0;
}

int oyk_peers_release(struct oyk_peers *p, const void *key)
{
	if (!p || !key)
		return 0;
	size_t mask = p->nbind - 1, i = bind_home(p, key);
	while (p->b[i].key != key) {
		if (!p->b[i].key)
			return 0;
		i = (i + 1) & mask;
	}
	oyk_peers_give(p, p->b[i].slot);
	/* backward shift: every later entry of the run that may move
	 * closer to its home moves into the hole */
	size_t hole = i;
	for (size_t j = (i + 1) & mask; p->b[j].key; j = (j + 1) & mask) {
		size_t home = bind_home(p, p->b[j].key);
		if (((j - home) & mask) >= ((j - hole) & mask)) {
			p->b[hole] = p->b[j];
			hole = j;
		}
	}
	p->b[hole].key = NULL;
	return 1;
}

int oyk_peers_take(struct oyk_peers *p, const char *addr, unsigned limit)
{
	long free_slot = -1;
	size_t n = strlen(addr);
	if (n >= OYK_PEER_ADDR_MAX)
		return -2;
	for (size_t i = 0; i < p->cap; i++) {
		if (!p->e[i].held) {
			if (free_slot < 0)
				free_slot = (long)i;
			continue;
		}
		if (strcmp(p->e[i].addr, addr))
			continue;
		if (limit && p->e[i].held >= limit)
			return -1;
		p->e[i].held++;
		p->total++;
		return (int)i;
	}
	if (free_slot < 0)
		return -2;
	struct peer_entry *e = &p->e[free_slot];
	memcpy(e->addr, addr, n + 1);
	e->held = 1;
	p->used++;
	p->total++;
	return (int)free_slot;
}

void oyk_peers_give(struct oyk_peers *p, int slot)
{
	if (!p || slot < 0 || (size_t)slot >= p->cap || !p->e[slot].held)
		return;
	p->total--;
	if (!--p->e[slot].held)
		p->used--;
}

unsigned oyk_peers_held(const struct oyk_peers *p, const char *addr)
{
	if (!addr)
		return (unsigned)p->total;
	for (size_t i = 0; i < p->cap; i++)
		if (p->e[i].held && !strcmp(p->e[i].addr, addr))
			return p->e[i].held;
	return 0;
}

size_t oyk_peers_addresses(const struct oyk_peers *p)
{
	return p->used;
}
