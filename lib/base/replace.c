/* replace — an output made beside its place and renamed into it, so that
 * a reader sees the whole file (or folder) or none of it: oyk-export's
 * FILE and the Minari writer's dataset folder. The temporary is hidden in
 * the same folder (a rename never crosses file systems), and the folder
 * is synced after the rename so that the new name survives a crash. */
#include <errno.h>
#include <fcntl.h>
#include <ftw.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "base/base.h"

/* "DIR/.NAME.KIND-XXXXXX" for path DIR/NAME, into out. */
static int beside(char *out, size_t outsz, const char *path,
		  const char *kind)
{
	const char *slash = strrchr(path, '/');
	int head = slash ? (int)(slash - path + 1) : 0;
	int n = snprintf(out, outsz, "%.*s.%s.%s-XXXXXX", head, path,
			 path + head, kind);
	if (n < 0 || (size_t)n >= outsz) {
		out[0] = '\0';
		return -1;
	}
	return 0;
}

static int rm_entry(const char *path, const struct stat *st, int flag,
		    struct FTW *ftw)
{
	(void)st;
	(void)flag;
	(void)ftw;
	return remove(path) ? -1 : 0;
}

int oyk_replace_remove_tree(const char *path)
{
	return nftw(path, rm_entry, 16, FTW_DEPTH | FTW_PHYS);
}

int oyk_replace_sync(const char *path, int dir)
{
	int fd = open(path, (dir ? O_RDONLY | O_DIRECTORY : O_RDONLY) |
		      O_CLOEXEC);
	if (fd < 0)
		return -1;
	int rc = fsync(fd);
	close(fd);
	return rc;
}

int oyk_replace_open(struct oyk_replace *r, const char *path, int dir,
		     int mode, char *err, size_t errsz)
{
	memset(r, 0, sizeof *r);
	r->dir = dir;
	if ((size_t)snprintf(r->path, sizeof r->path, "%s", path) >=
	    sizeof r->path || beside(r->tmp, sizeof r->tmp, path, "tmp"))
		return oyk_errk(err, errsz, OYK_E_INPUT, "'%s': name too long",
				path);
	mode_t mask = umask(0);
	umask(mask);
	if (dir) {
		if (!mkdtemp(r->tmp)) {
			int e = errno;
			r->tmp[0] = '\0';
			return oyk_errf(err, errsz, "cannot make a folder beside "
					"'%s': %s", path, strerror(e));
		}
		/* mkdtemp's is 0700 */
		chmod(r->tmp, mode >= 0 ? (mode_t)mode : 0777 & ~mask);
		return 0;
	}
	int fd = mkostemp(r->tmp, O_CLOEXEC);
	if (fd < 0) {
		int e = errno;
		r->tmp[0] = '\0';
		return oyk_errf(err, errsz, "cannot create '%s': %s", path,
				strerror(e));
	}
	/* mkstemp's is 0600: the mode a new file would have had, or the
	 * replaced one's */
	fchmod(fd, mode >= 0 ? (mode_t)mode : 0666 & ~mask);
	return fd;
}

/* The folder path is in, synced so that its new entry lasts. */
static void sync_parent(const char *path)
{
	char parent[OYK_PATH_MAX];
	const char *slash = strrchr(path, '/');
	if (!slash)
		snprintf(parent, sizeof parent, ".");
	else
		snprintf(parent, sizeof parent, "%.*s",
			 slash == path ? 1 : (int)(slash - path), path);
	oyk_replace_sync(parent, 1);
}

/* A folder that something is at: moved into a hidden folder beside it
 * first (so that the swap is renames within one folder), removed after. */
static int swap_folder(struct oyk_replace *r, char *err, size_t errsz)
{
	char old[OYK_PATH_MAX], inner[OYK_PATH_MAX + 2];
	if (beside(old, sizeof old, r->path, "old") ||
	    (size_t)snprintf(inner, sizeof inner, "%s/x", old) >= sizeof inner)
		return oyk_errk(err, errsz, OYK_E_INPUT, "'%s': name too long",
				r->path);
	if (!mkdtemp(old))
		return oyk_errf(err, errsz, "cannot move '%s' aside: %s",
				r->path, strerror(errno));
	snprintf(inner, sizeof inner, "%s/x", old);
	if (rename(r->path, inner)) {
		int e = errno;
		rmdir(old);
		return oyk_errf(err, errsz, "cannot move '%s' aside: %s",
				r->path, strerror(e));
	}
	if (rename(r->tmp, r->path)) {
		int e = errno;
		if (rename(inner, r->path) == 0) /* put it back */
			rmdir(old);
		return oyk_errf(err, errsz, "cannot move '%s' to '%s': %s",
				r->tmp, r->path, strerror(e));
	}
	r->tmp[0] = '\0';
	sync_parent(r->path);
	if (oyk_replace_remove_tree(old)) {
		oyk_errf(err, errsz, "cannot remove the replaced '%s' in '%s': "
			 "%s", r->path, old, strerror(errno));
		return 1; /* placed all the same */
	}
	return 0;
}

int oyk_replace_place(struct oyk_replace *r, int force, char *err,
		      size_t errsz)
{
	if (!r->tmp[0])
		return oyk_errf(err, errsz, "'%s': nothing to put in place",
				r->path);
	if (!r->dir) {
		/* a file replaces what is there in one rename */
		if (rename(r->tmp, r->path))
			return oyk_errf(err, errsz, "cannot write '%s': %s",
					r->path, strerror(errno));
		r->tmp[0] = '\0';
		sync_parent(r->path);
		return 0;
	}
	int e;
	if (renameat2(AT_FDCWD, r->tmp, AT_FDCWD, r->path,
		      RENAME_NOREPLACE) == 0)
		goto placed;
	e = errno;
	if (e == EINVAL || e == ENOSYS) {
		/* a file system without RENAME_NOREPLACE: look, then move */
		struct stat st;
		if (lstat(r->path, &st) == 0)
			e = EEXIST;
		else if (rename(r->tmp, r->path) == 0)
			goto placed;
		else
			e = errno;
	}
	if (e != EEXIST && e != ENOTEMPTY)
		return oyk_errf(err, errsz, "cannot move '%s' to '%s': %s",
				r->tmp, r->path, strerror(e));
	if (!force)
		return oyk_errk(err, errsz, OYK_E_INPUT, "'%s' exists",
				r->path);
	return swap_folder(r, err, errsz);
placed:
	r->tmp[0] = '\0';
	sync_parent(r->path);
	return 0;
}

void oyk_replace_abort(struct oyk_replace *r)
{
	if (!r->tmp[0])
		return;
	if (r->dir)
		oyk_replace_remove_tree(r->tmp);
	else
		unlink(r->tmp);
	r->tmp[0] = '\0';
}
