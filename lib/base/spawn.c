/* spawn — the one fork and exec of the library: a command with its
 * stdout (and stdin) on pipes, in a process group of its own, so that
 * signals meant for the caller (a terminal's ^C) do not reach it and the
 * caller's reach all of it. The supervised children of the site
 * (lib/site/child.c) and the outside evaluators (lib/core/evalcmd.c)
 * both start here. */
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <unistd.h>

#include "base/base.h"

pid_t oyk_spawn(const struct oyk_spawn_opts *o, int *out_fd, int *in_fd,
		char *err, size_t errsz)
{
	int out[2], in[2] = { -1, -1 };
	if (pipe2(out, O_CLOEXEC))
		return oyk_errf(err, errsz, "cannot make a pipe: %s",
				strerror(errno));
	if (o->want_stdin && pipe2(in, O_CLOEXEC)) {
		int e = errno;
		close(out[0]);
		close(out[1]);
		return oyk_errf(err, errsz, "cannot make a pipe: %s",
				strerror(e));
	}
	pid_t parent = getpid();
	pid_t pid = fork();
	if (pid == 0) {
		setpgid(0, 0);
		if (o->die_with_parent) {
			/* a caller killed (-9) takes the command with it; the
			 * thread that forks must outlive the command */
			prctl(PR_SET_PDEATHSIG, SIGTERM);
			if (getppid() != parent)
				_exit(127);
		}
		sigset_t none;
		sigemptyset(&none);
		sigprocmask(SIG_SETMASK, &none, NULL);
		signal(SIGPIPE, SIG_DFL);
		dup2(out[1], 1);
		if (in[0] >= 0) {
			dup2(in[0], 0);
		} else {
			int null = open("/dev/null", O_RDONLY | O_CLOEXEC);
			if (null >= 0)
				dup2(null, 0); /* (fd 0 without close-on-exec) */
		}
		if (o->env_name)
			setenv(o->env_name, o->env_value, 1);
		execvp(o->file ? o->file : o->argv[0], (char *const *)o->argv);
		_exit(127);
	}
	int e = errno;
	close(out[1]);
	if (in[0] >= 0)
		close(in[0]);
	if (pid < 0) {
		close(out[0]);
		if (in[1] >= 0)
			close(in[1]);
		return oyk_errf(err, errsz, "cannot fork: %s", strerror(e));
	}
	setpgid(pid, pid); /* as the command does: whoever runs first */
	*out_fd = out[0];
	if (in_fd)
		*in_fd = in[1];
	return pid;
}
