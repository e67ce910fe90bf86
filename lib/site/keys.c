/* keys — the embedding API's workspaces and their keys.
 *
 * A key is "oyk_" and 64 hex digits of the OS's randomness (256 bits), so
 * a plain SHA-256 is enough to store it: nothing can be guessed from the
 * hash, and there is no password to stretch. The row is found by the
 * key's first 8 digits (kept in clear to name it in lists) and the hashes
 * are then compared in constant time. */
#include <errno.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <time.h>

#include <openssl/evp.h>

#include "site/siteint.h"

static const char *const tier_names[] = { "free", "paid" };

const char *oyk_tier_name(enum oyk_tier t)
{
	return (int)t >= 0 && (int)t < 2 ? tier_names[t] : "?";
}

int oyk_tier_of(const char *name)
{
	for (int i = 0; i < 2; i++)
		if (!strcmp(name, tier_names[i]))
			return i;
	return -1;
}


static int fail(sqlite3 *h, char *err, size_t errsz)
{
	return oyk_db_sql_error(h, "the record", err, errsz);
}

static void sha256_hex(const char *s, size_t n, char hex[65])
{
	unsigned char md[EVP_MAX_MD_SIZE];
	unsigned int len = 0;
	if (!EVP_Digest(s, n, md, &len, EVP_sha256(), NULL) || len != 32)
		memset(md, 0, 32);
	for (int i = 0; i < 32; i++)
		snprintf(hex + 2 * i, 3, "%02x", md[i]);
}

int oyk_workspace_name_valid(const char *s)
{
	size_t n = strlen(s);
	if (n < 1 || n > OYK_WORKSPACE_MAX)
		return 0;
	for (size_t i = 0; i < n; i++) {
		char c = s[i];
		if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
		      (c >= '0' && c <= '9') || c == '-' || c == '_' || c == '.'))
			return 0;
	}
	return 1;
}

int oyk_key_shape_valid(const char *key)
{
	size_t p = strlen(OYK_KEY_PREFIX);
	if (strncmp(key, OYK_KEY_PREFIX, p) || strlen(key) != OYK_KEY_LEN)
		return 0;
	for (size_t i = p; i < OYK_KEY_LEN; i++) {
		char c = key[i];
		if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f')))
			return 0;
	}
	return 1;
}

/* The workspace's id, made with tier when missing; an existing one takes
 * tier when it is given (>= 0). */
static int64_t workspace_get(sqlite3 *h, const char *name, int tier,
			     enum oyk_tier *got, char *err, size_t errsz)
{
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, "SELECT id, tier FROM workspaces WHERE name = ?",
			       -1, &st, NULL) != SQLITE_OK)
		return fail(h, err, errsz);
	sqlite3_bind_text(st, 1, name, -1, SQLITE_STATIC);
	int64_t id = -1;
	if (sqlite3_step(st) == SQLITE_ROW) {
		id = sqlite3_column_int64(st, 0);
		*got = (enum oyk_tier)oyk_tier_of((const char *)sqlite3_column_text(st, 1));
	}
	sqlite3_finalize(st);
	const char *sql = id < 0 ? "INSERT INTO workspaces (name, tier, created_at) "
				   "VALUES (?1, ?2, ?3)"
				 : "UPDATE workspaces SET tier = ?2 WHERE name = ?1";
	if (id >= 0 && (tier < 0 || (int)*got == tier))
		return id;
	if (tier < 0)
		tier = OYK_TIER_FREE;
	if (sqlite3_prepare_v2(h, sql, -1, &st, NULL) != SQLITE_OK)
		return fail(h, err, errsz);
	sqlite3_bind_text(st, 1, name, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, 2, tier_names[tier], -1, SQLITE_STATIC);
	sqlite3_bind_double(st, 3, oyk_clock_wall());
	int rc = sqlite3_step(st);
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return fail(h, err, errsz);
	*got = (enum oyk_tier)tier;
	return id >= 0 ? id : sqlite3_last_insert_rowid(h);
}

int oyk_key_add(struct oyk_db *db, const char *workspace, int tier,
		struct oyk_key_new *out, char *err, size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	if (!oyk_workspace_name_valid(workspace))
		return oyk_errf(err, errsz, "workspace '%.80s': 1 to %d letters, "
				"digits, '-', '_' or '.'", workspace,
				OYK_WORKSPACE_MAX);
	unsigned char r[32];
	if (getrandom(r, sizeof r, 0) != (ssize_t)sizeof r)
		return oyk_errf(err, errsz, "cannot read entropy: %s",
				strerror(errno));
	memset(out, 0, sizeof *out);
	int p = snprintf(out->key, sizeof out->key, "%s", OYK_KEY_PREFIX);
	for (int i = 0; i < 32; i++)
		snprintf(out->key + p + 2 * i, 3, "%02x", r[i]);
	memcpy(out->prefix, out->key, OYK_KEY_PREFIX_LEN);
	out->prefix[OYK_KEY_PREFIX_LEN] = '\0';
	char hex[65];
	sha256_hex(out->key, OYK_KEY_LEN, hex);
	if (sqlite3_exec(h, "BEGIN IMMEDIATE", NULL, NULL, NULL) != SQLITE_OK)
		return fail(h, err, errsz);
	enum oyk_tier got = OYK_TIER_FREE;
	int64_t ws = workspace_get(h, workspace, tier, &got, err, errsz);
	sqlite3_stmt *st = NULL;
	if (ws < 0)
		goto rollback;
	if (sqlite3_prepare_v2(h, "INSERT INTO api_keys (workspace_id, prefix, "
			       "sha256, created_at) VALUES (?, ?, ?, ?)", -1, &st,
			       NULL) != SQLITE_OK) {
		fail(h, err, errsz);
		goto rollback;
	}
	sqlite3_bind_int64(st, 1, ws);
	sqlite3_bind_text(st, 2, out->prefix, -1, SQLITE_STATIC);
	sqlite3_bind_text(st, 3, hex, -1, SQLITE_STATIC);
	sqlite3_bind_double(st, 4, oyk_clock_wall());
	if (sqlite3_step(st) != SQLITE_DONE) {
		fail(h, err, errsz);
		goto rollback;
	}
	sqlite3_finalize(st);
	out->key_id = sqlite3_last_insert_rowid(h);
	out->workspace_id = ws;
	out->tier = got;
	if (sqlite3_exec(h, "COMMIT", NULL, NULL, NULL) != SQLITE_OK) {
		fail(h, err, errsz);
		sqlite3_exec(h, "ROLLBACK", NULL, NULL, NULL);
		return -1;
	}
	return 0;
rollback:
	sqlite3_finalize(st);
	sqlite3_exec(h, "ROLLBACK", NULL, NULL, NULL);
	memset(out->key, 0, sizeof out->key);
	return -1;
}

int oyk_key_revoke(struct oyk_db *db, const char *which, char *err,
		   size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	sqlite3_stmt *st;
	/* a key's id, the key itself (its hash), or its prefix ("oyk_" and
	 * 8 digits: 32 bits, which two keys may share, so a prefix that
	 * names more than one live key revokes none) */
	char prefix[OYK_KEY_PREFIX_LEN + 1] = "", hex[65] = "";
	char *end;
	long long id = strtoll(which, &end, 10);
	int by_id = *which && !*end && id > 0;
	size_t n = strlen(which);
	int whole = !by_id && n == OYK_KEY_LEN;
	if (!by_id) {
		if (strncmp(which, OYK_KEY_PREFIX, strlen(OYK_KEY_PREFIX)) ||
		    n < OYK_KEY_PREFIX_LEN)
			return oyk_errf(err, errsz, "'%.80s' is not a key id or "
					"a key prefix (oyk_ and 8 hex digits)",
					which);
		memcpy(prefix, which, OYK_KEY_PREFIX_LEN);
		if (whole)
			sha256_hex(which, n, hex);
	}
	if (!by_id && !whole) {
		if (sqlite3_prepare_v2(h, "SELECT count(*) FROM api_keys WHERE "
				       "prefix = ? AND revoked_at IS NULL", -1,
				       &st, NULL) != SQLITE_OK)
			return fail(h, err, errsz);
		sqlite3_bind_text(st, 1, prefix, -1, SQLITE_STATIC);
		long long live = sqlite3_step(st) == SQLITE_ROW
					 ? sqlite3_column_int64(st, 0) : -1;
		sqlite3_finalize(st);
		if (live < 0)
			return fail(h, err, errsz);
		if (live > 1)
			return oyk_errf(err, errsz, "'%s' is the prefix of %lld "
					"live keys: give the key's id (key list) "
					"or the whole key", prefix, live);
	}
	if (sqlite3_prepare_v2(h, by_id
		? "UPDATE api_keys SET revoked_at = ?2 WHERE id = ?1 AND "
		  "revoked_at IS NULL"
		: whole ? "UPDATE api_keys SET revoked_at = ?2 WHERE sha256 = ?1 "
			  "AND revoked_at IS NULL"
		: "UPDATE api_keys SET revoked_at = ?2 WHERE prefix = ?1 AND "
		  "revoked_at IS NULL", -1, &st, NULL) != SQLITE_OK)
		return fail(h, err, errsz);
	if (by_id)
		sqlite3_bind_int64(st, 1, id);
	else
		sqlite3_bind_text(st, 1, whole ? hex : prefix, -1, SQLITE_STATIC);
	sqlite3_bind_double(st, 2, oyk_clock_wall());
	int rc = sqlite3_step(st);
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return fail(h, err, errsz);
	int changed = sqlite3_changes(h);
	if (changed == 0)
		return oyk_errf(err, errsz, "no key '%.80s' that is not already "
				"revoked", which);
	return changed;
}

int oyk_key_list(struct oyk_db *db, const char *workspace, struct oyk_buf *out,
		 char *err, size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, "SELECT k.id, w.name, w.tier, k.prefix, "
			       "k.created_at, k.revoked_at FROM api_keys k JOIN "
			       "workspaces w ON w.id = k.workspace_id WHERE ?1 "
			       "IS NULL OR w.name = ?1 ORDER BY k.id", -1, &st,
			       NULL) != SQLITE_OK)
		return fail(h, err, errsz);
	if (workspace)
		sqlite3_bind_text(st, 1, workspace, -1, SQLITE_STATIC);
	int rc, n = 0;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		const char *name = (const char *)sqlite3_column_text(st, 1);
		oyk_buf_printf(out, "{\"id\":%lld,\"workspace\":",
			       (long long)sqlite3_column_int64(st, 0));
		oyk_json_print_string(out, name, strlen(name));
		oyk_json_printf(out, ",\"tier\":%j,\"prefix\":%j,"
			        "\"created_at\":", sqlite3_column_text(st, 2),
			        sqlite3_column_text(st, 3));
		oyk_buf_real(out, sqlite3_column_double(st, 4));
		oyk_buf_puts(out, ",\"revoked_at\":");
		if (sqlite3_column_type(st, 5) == SQLITE_NULL)
			oyk_buf_puts(out, "null");
		else
			oyk_buf_real(out, sqlite3_column_double(st, 5));
		oyk_buf_puts(out, "}\n");
		n++;
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return fail(h, err, errsz);
	return n;
}

/* Constant time in the length: no early exit on the first difference. */
static int same(const char *a, const char *b, size_t n)
{
	unsigned char d = 0;
	for (size_t i = 0; i < n; i++)
		d |= (unsigned char)(a[i] ^ b[i]);
	return d == 0;
}

int oyk_key_check(struct oyk_db *db, const char *key,
		  struct oyk_key_owner *owner, char *err, size_t errsz)
{
	memset(owner, 0, sizeof *owner);
	if (!oyk_key_shape_valid(key)) {
		owner->why = "not an oyk API key";
		return 0;
	}
	char prefix[OYK_KEY_PREFIX_LEN + 1], hex[65];
	memcpy(prefix, key, OYK_KEY_PREFIX_LEN);
	prefix[OYK_KEY_PREFIX_LEN] = '\0';
	sha256_hex(key, OYK_KEY_LEN, hex);
	sqlite3 *h = oyk_db_handle(db);
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, "SELECT k.id, k.sha256, k.revoked_at, w.id, "
			       "w.name, w.tier FROM api_keys k JOIN workspaces w "
			       "ON w.id = k.workspace_id WHERE k.prefix = ?", -1,
			       &st, NULL) != SQLITE_OK)
		return fail(h, err, errsz);
	sqlite3_bind_text(st, 1, prefix, -1, SQLITE_STATIC);
	int rc, found = 0;
	owner->why = "unknown key";
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		const char *stored = (const char *)sqlite3_column_text(st, 1);
		if (!stored || strlen(stored) != 64 || !same(stored, hex, 64))
			continue;
		if (sqlite3_column_type(st, 2) != SQLITE_NULL) {
			owner->why = "revoked key";
			continue;
		}
		owner->key_id = sqlite3_column_int64(st, 0);
		owner->workspace_id = sqlite3_column_int64(st, 3);
		snprintf(owner->workspace, sizeof owner->workspace, "%s",
			 (const char *)sqlite3_column_text(st, 4));
		owner->tier = (enum oyk_tier)oyk_tier_of(
			(const char *)sqlite3_column_text(st, 5));
		owner->why = NULL;
		found = 1;
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE)
		return fail(h, err, errsz);
	return found;
}
