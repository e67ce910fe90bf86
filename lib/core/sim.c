/* sim — compiling MJCF from memory and containing MuJoCo's errors.
 *
 * MuJoCo's default error handler prints and calls exit(), and its warnings
 * go to stdout and to a MUJOCO_LOG.TXT file: neither may happen inside a
 * filter whose stdout is JSON Lines. */
#include <pthread.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "core/core.h"

static _Thread_local jmp_buf *guard_jmp;
static _Thread_local char guard_msg[256];

static void on_error(const char *msg)
{
	snprintf(guard_msg, sizeof guard_msg, "%s", msg);
	if (guard_jmp)
		longjmp(*guard_jmp, 1);
	/* MuJoCo does not expect its error handler to return. With no guard
	 * in place there is nothing safe left to do. */
	fprintf(stderr, "oyk: mujoco error outside a guard: %s\n", msg);
	abort();
}

static void on_warning(const char *msg)
{
	(void)msg; /* counted in mjData.warning; reported by the caller */
}

static pthread_once_t init_once = PTHREAD_ONCE_INIT;

static void init(void)
{
	mju_user_error = on_error;
	mju_user_warning = on_warning;
}

/* Route MuJoCo's errors and warnings away from stdout, once per process;
 * warnings still count in mjData.warning. */
static void sim_init(void)
{
	pthread_once(&init_once, init);
}

int oyk_sim_guard(int (*fn)(void *ctx), void *ctx, char *err, size_t errsz)
{
	sim_init();
	jmp_buf jb;
	jmp_buf *volatile prev = guard_jmp;
	if (setjmp(jb)) {
		guard_jmp = prev;
		snprintf(err, errsz, "mujoco error: %s", guard_msg);
		return -1;
	}
	guard_jmp = &jb;
	int rc = fn(ctx);
	guard_jmp = prev;
	return rc;
}

/* MuJoCo's XML parser keeps global state (the "last model"), so loads are
 * serialised; compiling is a small share of an evaluation. */
static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;

/* The VFS is 2 MB of file table: keep one per thread rather than zeroing
 * a new one for every model. */
static pthread_key_t vfs_key;

static void vfs_free(void *p)
{
	mj_deleteVFS(p);
	free(p);
}

static void init_vfs_key(void)
{
	pthread_key_create(&vfs_key, vfs_free);
}

static mjVFS *thread_vfs(void)
{
	static pthread_once_t once = PTHREAD_ONCE_INIT;
	pthread_once(&once, init_vfs_key);
	mjVFS *vfs = pthread_getspecific(vfs_key);
	if (!vfs && (vfs = malloc(sizeof *vfs))) {
		mj_defaultVFS(vfs);
		pthread_setspecific(vfs_key, vfs);
	}
	return vfs;
}

struct compile_job {
	mjVFS *vfs;
	mjModel *m;
	char *err;
	int errsz;
};

static int compile_fn(void *ctx)
{
	struct compile_job *j = ctx;
	j->m = mj_loadXML("oyk.xml", j->vfs, j->err, j->errsz);
	return j->m ? 0 : -1;
}

struct mjModel_ *oyk_sim_compile(const char *xml, size_t len, char *err,
				 size_t errsz)
{
	sim_init();
	if (len > (size_t)1 << 30) {
		snprintf(err, errsz, "mjcf: %zu bytes is too large", len);
		return NULL;
	}
	mjVFS *vfs = thread_vfs();
	if (!vfs) {
		snprintf(err, errsz, "out of memory");
		return NULL;
	}
	if (mj_makeEmptyFileVFS(vfs, "oyk.xml", (int)len) != 0) {
		snprintf(err, errsz, "mujoco: cannot create the in-memory file");
		return NULL;
	}
	memcpy(vfs->filedata[mj_findFileVFS(vfs, "oyk.xml")], xml, len);
	char msg[512] = "";
	struct compile_job j = { vfs, NULL, msg, (int)sizeof msg };
	pthread_mutex_lock(&load_lock);
	char gerr[300] = "";
	int rc = oyk_sim_guard(compile_fn, &j, gerr, sizeof gerr);
	pthread_mutex_unlock(&load_lock);
	mj_deleteFileVFS(vfs, "oyk.xml");
	if (rc) {
		/* MuJoCo's messages span lines; keep ours to one */
		const char *src = msg[0] ? msg : gerr;
		size_t n = 0;
		char one[512];
		for (const char *p = src; *p && n + 1 < sizeof one; p++)
			one[n++] = (*p == '\n' || *p == '\r') ? ' ' : *p;
		while (n && one[n - 1] == ' ')
			n--;
		one[n] = '\0';
		snprintf(err, errsz, "mujoco cannot compile the model: %s", one);
		return NULL;
	}
	return j.m;
}

const char *oyk_sim_unstable(const struct mjData_ *d)
{
	if (d->warning[mjWARN_BADQACC].number)
		return "bad qacc";
	if (d->warning[mjWARN_BADQVEL].number)
		return "bad qvel";
	if (d->warning[mjWARN_BADQPOS].number)
		return "bad qpos";
	if (d->warning[mjWARN_BADCTRL].number)
		return "bad ctrl";
	return NULL;
}
