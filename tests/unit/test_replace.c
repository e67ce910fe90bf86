/* replace: a file or folder made beside its place and renamed into it —
 * the old content stays until the new one is whole, no temporary is left
 * after a place or an abort, a folder is not replaced without force. */
#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>

#include "helpers.h"

static int entries(const char *dir) /* how many, "." and ".." aside */
{
	DIR *d = opendir(dir);
	assert_non_null(d);
	int n = 0;
	struct dirent *e;
	while ((e = readdir(d)))
		n += strcmp(e->d_name, ".") && strcmp(e->d_name, "..");
	closedir(d);
	return n;
}

static void put(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	assert_non_null(f);
	fputs(text, f);
	fclose(f);
}

static void slurp(const char *path, char *buf, size_t cap)
{
	FILE *f = fopen(path, "r");
	assert_non_null(f);
	size_t n = fread(buf, 1, cap - 1, f);
	buf[n] = '\0';
	fclose(f);
}

static void a_file_replaces_the_old_one_whole(void **state)
{
	(void)state;
	char dir[64], path[128], buf[64], err[200];
	temp_dir_make(dir, "replace");
	snprintf(path, sizeof path, "%s/out.jsonl", dir);
	put(path, "old\n");
	struct oyk_replace r;
	int fd = oyk_replace_open(&r, path, 0, 0640, err, sizeof err);
	assert_true(fd >= 0);
	assert_int_equal(strncmp(r.tmp, dir, strlen(dir)), 0);
	assert_non_null(strstr(r.tmp, "/.out.jsonl.tmp-")); /* hidden, beside */
	assert_int_equal(write(fd, "new\n", 4), 4);
	close(fd);
	slurp(path, buf, sizeof buf);
	assert_string_equal(buf, "old\n"); /* until it is placed */
	assert_int_equal(entries(dir), 2);
	assert_int_equal(oyk_replace_place(&r, 0, err, sizeof err), 0);
	assert_string_equal(r.tmp, "");
	slurp(path, buf, sizeof buf);
	assert_string_equal(buf, "new\n");
	struct stat st;
	assert_int_equal(stat(path, &st), 0);
	assert_int_equal(st.st_mode & 07777, 0640);
	assert_int_equal(entries(dir), 1);

	/* an abort leaves the old file and nothing else */
	fd = oyk_replace_open(&r, path, 0, -1, err, sizeof err);
	assert_true(fd >= 0);
	close(fd);
	assert_int_equal(entries(dir), 2);
	oyk_replace_abort(&r);
	oyk_replace_abort(&r); /* twice is harmless */
	assert_int_equal(entries(dir), 1);
	slurp(path, buf, sizeof buf);
	assert_string_equal(buf, "new\n");
	temp_dir_remove(dir);
}

static void a_folder_needs_force_to_replace(void **state)
{
	(void)state;
	char dir[64], path[128], inner[OYK_PATH_MAX + 8], buf[64], err[300];
	temp_dir_make(dir, "replace");
	snprintf(path, sizeof path, "%s/set", dir);
	struct oyk_replace r;
	assert_int_equal(oyk_replace_open(&r, path, 1, -1, err, sizeof err), 0);
	snprintf(inner, sizeof inner, "%s/a", r.tmp);
	put(inner, "first\n");
	assert_int_equal(oyk_replace_place(&r, 0, err, sizeof err), 0);
	snprintf(inner, sizeof inner, "%s/a", path);
	slurp(inner, buf, sizeof buf);
	assert_string_equal(buf, "first\n");

	/* something is there: refused without force, the temporary kept */
	assert_int_equal(oyk_replace_open(&r, path, 1, -1, err, sizeof err), 0);
	snprintf(inner, sizeof inner, "%s/b", r.tmp);
	put(inner, "second\n");
	assert_int_equal(oyk_replace_place(&r, 0, err, sizeof err),
			 OYK_E_INPUT);
	char want[200];
	snprintf(want, sizeof want, "'%s' exists", path);
	assert_string_equal(err, want);
	assert_string_not_equal(r.tmp, "");
	assert_int_equal(entries(dir), 2);
	/* with force: swapped in, the old one gone, nothing beside */
	assert_int_equal(oyk_replace_place(&r, 1, err, sizeof err), 0);
	assert_int_equal(entries(dir), 1);
	assert_int_equal(entries(path), 1);
	snprintf(inner, sizeof inner, "%s/b", path);
	slurp(inner, buf, sizeof buf);
	assert_string_equal(buf, "second\n");

	/* an abort removes the folder and what it holds */
	assert_int_equal(oyk_replace_open(&r, path, 1, -1, err, sizeof err), 0);
	snprintf(inner, sizeof inner, "%s/c", r.tmp);
	put(inner, "third\n");
	oyk_replace_abort(&r);
	assert_int_equal(entries(dir), 1);
	temp_dir_remove(dir);
}

static void a_name_too_long_is_input(void **state)
{
	(void)state;
	char path[OYK_PATH_MAX], err[OYK_PATH_MAX + 64];
	memset(path, 'x', sizeof path - 10);
	path[sizeof path - 10] = '\0';
	struct oyk_replace r;
	assert_int_equal(oyk_replace_open(&r, path, 0, -1, err, sizeof err),
			 OYK_E_INPUT);
	assert_non_null(strstr(err, "name too long"));
	assert_int_equal(oyk_replace_place(&r, 0, err, sizeof err), -1);
	oyk_replace_abort(&r);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(a_file_replaces_the_old_one_whole),
		cmocka_unit_test(a_folder_needs_force_to_replace),
		cmocka_unit_test(a_name_too_long_is_input),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
