/* fuzz_embed — oyk_embed_parse, the embedding protocol's parser of a
 * client's messages (lib/site/embed.c), and oyk_embed_error, which carries
 * its refusals back.
 *
 * Input: one byte, the body's joint count (mod 7: 0 is a session without
 * a body, 6 more than any body has), then the message's bytes as the
 * socket gave them (not NUL-terminated).
 *
 * Oracle: an accepted message holds only what the protocol allows (its
 * type, a body source with a well-formed reference, rates within their
 * bounds, a printable name of at most 32 characters, an action of
 * exactly n_joints finite values in [-1, 1] for a step >= 0); a refused
 * one has one of the protocol's error codes and a message, and the error
 * line the server sends for it is JSON that gives both back exactly. */
#include <math.h>

#include "fuzz.h"

static int utf8_chars(const char *s)
{
	int n = 0;
	for (; *s; s++)
		n += ((unsigned char)*s & 0xc0) != 0x80;
	return n;
}

static void check_accepted(const struct oyk_embed_msg *m, int nj)
{
	switch (m->type) {
	case OYK_EMBED_EMBODY: {
		const struct oyk_embed_request *r = &m->embody;
		FUZZ_CHECK(r->source >= OYK_EMBED_LINEAGE &&
			   r->source <= OYK_EMBED_RANDOM, "source %d", r->source);
		FUZZ_CHECK(memchr(r->ref, 0, sizeof r->ref), "ref unterminated");
		if (r->source == OYK_EMBED_LINEAGE)
			FUZZ_CHECK(r->ref[0], "lineage source without a label");
		if (r->source == OYK_EMBED_GENOME)
			FUZZ_CHECK(oyk_id_valid(r->ref), "genome ref '%s'", r->ref);
		FUZZ_CHECK(r->sandbox == 0 || r->sandbox == 1, "sandbox %d",
			   r->sandbox);
		FUZZ_CHECK(memchr(r->name, 0, sizeof r->name), "name unterminated");
		size_t nl = strlen(r->name);
		FUZZ_CHECK(oyk_utf8_valid(r->name, nl), "name not UTF-8");
		FUZZ_CHECK(utf8_chars(r->name) <= OYK_EMBED_NAME_MAX,
			   "name of %d characters", utf8_chars(r->name));
		for (size_t i = 0; i < nl; i++)
			FUZZ_CHECK((unsigned char)r->name[i] >= 0x20 &&
				   r->name[i] != 0x7f, "control in name");
		FUZZ_CHECK(r->step_hz >= 1 && r->step_hz <= OYK_EMBED_HZ_MAX,
			   "step_hz %d", r->step_hz);
		FUZZ_CHECK(r->budget_ms >= 1 &&
			   r->budget_ms <= OYK_EMBED_BUDGET_MAX_MS, "budget %d",
			   r->budget_ms);
		FUZZ_CHECK((r->auto_respawn | r->lock_body) <= 1,
			   "booleans %d %d", r->auto_respawn, r->lock_body);
		break;
	}
	case OYK_EMBED_ACTION:
		FUZZ_CHECK(m->step >= 0, "accepted step %ld", m->step);
		FUZZ_CHECK(nj >= 0 && nj <= OYK_JOINT_MAX,
			   "an action accepted for %d joints", nj);
		for (int i = 0; i < nj; i++)
			FUZZ_CHECK(isfinite(m->action[i]) && m->action[i] >= -1 &&
				   m->action[i] <= 1, "action[%d] = %g", i,
				   m->action[i]);
		break;
	case OYK_EMBED_RELEASE:
		break;
	default:
		fuzz_fail("accepted a message of type %d", m->type);
	}
}

static void check_refused(const struct oyk_embed_msg *m)
{
	static const char *const codes[] = { "bad-message", "bad-request",
					     "bad-action" };
	int known = 0;
	for (size_t i = 0; i < sizeof codes / sizeof *codes; i++)
		known |= !strcmp(m->code, codes[i]);
	FUZZ_CHECK(known, "error code '%s'", m->code);
	FUZZ_CHECK(memchr(m->message, 0, sizeof m->message) && m->message[0],
		   "empty or unterminated message");
	/* what the client receives: one JSON text, the same code and message */
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_embed_error(&b, m->code, m->message);
	json_error_t je;
	json_t *v = json_loadb(b.data, b.len, JSON_REJECT_DUPLICATES, &je);
	if (!v)
		fuzz_fail("the error line is not JSON (%s): %s", je.text, b.data);
	const char *code = json_string_value(json_object_get(v, "code"));
	const char *msg = json_string_value(json_object_get(v, "message"));
	FUZZ_CHECK(code && !strcmp(code, m->code), "code changed");
	FUZZ_CHECK(msg && !strcmp(msg, m->message), "message changed: '%s'",
		   m->message);
	json_decref(v);
	oyk_buf_free(&b);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (size < 1)
		return 0;
	int nj = data[0] % 7;
	struct oyk_embed_msg m;
	if (oyk_embed_parse((const char *)data + 1, size - 1, nj, &m) == 0)
		check_accepted(&m, nj);
	else
		check_refused(&m);
	return 0;
}
