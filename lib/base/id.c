/* id — UUID4 genome ids, from the OS or from a seeded generator. */
#include <errno.h>
#include <string.h>
#include <sys/random.h>

#include "base/base.h"

int oyk_id_new(char out[OYK_ID_LEN + 1], struct oyk_rng *r, char *err,
	       size_t errsz)
{
	unsigned char b[16];
	if (r) {
		for (int i = 0; i < 16; i += 8) {
			uint64_t x = oyk_rng_u64(r);
			memcpy(b + i, &x, 8);
		}
	} else if (getrandom(b, sizeof b, 0) != (ssize_t)sizeof b) {
		snprintf(err, errsz, "cannot read entropy: %s", strerror(errno));
		return -1;
	}
	b[6] = (unsigned char)((b[6] & 0x0f) | 0x40); /* version 4 */
	b[8] = (unsigned char)((b[8] & 0x3f) | 0x80); /* RFC 4122 variant */
	static const char hex[] = "0123456789abcdef";
	for (int i = 0; i < 16; i++) {
		out[2 * i] = hex[b[i] >> 4];
		out[2 * i + 1] = hex[b[i] & 15];
	}
	out[OYK_ID_LEN] = '\0';
	return 0;
}

int oyk_id_valid(const char *s)
{
	for (int i = 0; i < OYK_ID_LEN; i++) {
		char c = s[i];
		if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f')))
			return 0;
	}
	return s[OYK_ID_LEN] == '\0';
}
