/* fuzz_static — oyk_static_resolve (lib/site/server.c), which maps a request's
 * path to a file of the site's folder.
 *
 * The folder, made once at init: the pages (index.html, lab.html, ...,
 * watch.html), files in a subfolder, hidden files, and links: to a file
 * inside, to a file and a folder outside the root, to a sibling folder
 * whose name extends the root's (web2 beside web), an absolute one to
 * /etc/passwd, a relative one climbing out, and a loop.
 *
 * Input: one byte for the size of the caller's buffer (mod 160, so that
 * the resolved path sometimes does not fit), then the uri as a C string.
 *
 * Oracle: the status is 200, 400 or 404; on 200 the path fits the buffer,
 * is absolute and resolved (realpath gives it back), lies inside the root
 * (never in the folders beside it), and is a regular file; a uri that
 * does not start with '/' is a 400. */
#include <limits.h>
#include <sys/stat.h>

#include "fuzz.h"

static char root[PATH_MAX], base[PATH_MAX];

static void put(const char *rel, const char *text)
{
	char p[PATH_MAX];
	snprintf(p, sizeof p, "%s/%s", base, rel);
	FILE *f = fopen(p, "w");
	FUZZ_INIT_CHECK(f, p, "cannot write");
	fputs(text, f);
	fclose(f);
}

static void dir(const char *rel)
{
	char p[PATH_MAX];
	snprintf(p, sizeof p, "%s/%s", base, rel);
	FUZZ_INIT_CHECK(!mkdir(p, 0755), p, "cannot make");
}

static void link_(const char *target, const char *rel)
{
	char p[PATH_MAX];
	snprintf(p, sizeof p, "%s/%s", base, rel);
	FUZZ_INIT_CHECK(!symlink(target, p), p, "cannot link");
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	(void)argc;
	(void)argv;
	FUZZ_INIT_CHECK(realpath(fuzz_dir_make("static"), base), "realpath",
			fuzz_dir);
	dir("web");
	dir("web/sub");
	dir("web/sub/deep");
	dir("web2");
	dir("outside");
	static const char *const pages[] = { "index", "lab", "world", "docs",
		"dataset", "tree", "runs", "watch" };
	for (size_t i = 0; i < sizeof pages / sizeof *pages; i++) {
		char rel[64];
		snprintf(rel, sizeof rel, "web/%s.html", pages[i]);
		put(rel, "<!doctype html>\n");
	}
	put("web/app.js", "1;\n");
	put("web/sub/style.css", "a{}\n");
	put("web/sub/deep/data.json", "{}\n");
	put("web/.hidden", "no\n");
	put("web/sub/.env", "no\n");
	put("web2/secret.txt", "outside\n");
	put("outside/secret.txt", "outside\n");
	char p[PATH_MAX];
	snprintf(p, sizeof p, "%s/web/sub/style.css", base);
	link_(p, "web/inside");            /* absolute, inside */
	link_("sub/deep/data.json", "web/rel"); /* relative, inside */
	snprintf(p, sizeof p, "%s/outside/secret.txt", base);
	link_(p, "web/out");               /* a file outside */
	snprintf(p, sizeof p, "%s/outside", base);
	link_(p, "web/outdir");            /* a folder outside */
	snprintf(p, sizeof p, "%s/web2", base);
	link_(p, "web/sib");               /* the sibling web2 */
	link_("../../web2/secret.txt", "web/sub/up"); /* climbing out */
	link_("/etc/passwd", "web/passwd");
	link_("loop", "web/loop");
	link_(".hidden", "web/shown");    /* a visible name for a hidden file */
	snprintf(root, sizeof root, "%s/web", base);
	return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct fin in = { data, size };
	size_t outsz = fin_u8(&in) % 160 + 1;
	char *uri = fin_cstr(&in);
	char *out = malloc(outsz);
	if (!out)
		abort();
	int st = oyk_static_resolve(root, uri, out, outsz);
	FUZZ_CHECK(st == 200 || st == 400 || st == 404, "status %d", st);
	if (uri[0] != '/')
		FUZZ_CHECK(st == 400, "uri '%s' without a '/': %d", uri, st);
	if (st == 200) {
		size_t n = strnlen(out, outsz);
		FUZZ_CHECK(n < outsz, "the path does not fit its buffer");
		size_t r = strlen(root);
		FUZZ_CHECK(!strncmp(out, root, r) && out[r] == '/',
			   "'%s' gave '%s', outside the root", uri, out);
		char real[PATH_MAX];
		FUZZ_CHECK(realpath(out, real) && !strcmp(real, out),
			   "'%s' gave '%s', not a resolved path", uri, out);
		struct stat s;
		FUZZ_CHECK(!stat(out, &s) && S_ISREG(s.st_mode),
			   "'%s' gave '%s', not a regular file", uri, out);
	}
	free(out);
	free(uri);
	return 0;
}
