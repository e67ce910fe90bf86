/* evalcmd — hand genomes to an outside evaluator (any filter that reads
 * genomes and writes them back with "fitness": oyk-eval, GNU parallel
 * over many hosts, a cluster script) and match the answers by id. */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "oyk.h"

static void note(struct oyk_buf *notes, const char *fmt, const char *a,
		 long b)
{
	if (notes) {
		oyk_buf_printf(notes, fmt, a, b);
		oyk_buf_puts(notes, "\n");
	}
}

/* Take one line of the evaluator's output. */
static void answer(const char *line, size_t len, struct oyk_genome *g, int n,
		   int *answered, double *got, long lineno,
		   struct oyk_buf *notes)
{
	if (oyk_line_blank(line, len))
		return;
	char msg[300];
	json_t *v = oyk_json_record(line, len, msg, sizeof msg);
	if (!v) {
		note(notes, "eval-cmd output line %2$ld: %1$s", msg, lineno);
		return;
	}
	const json_t *id = json_object_get(v, "id");
	const json_t *fit = json_object_get(v, "fitness");
	const char *ids = json_is_string(id) ? json_string_value(id) : NULL;
	int i = -1;
	for (int k = 0; ids && k < n; k++)
		if (!strcmp(g[k].id, ids))
			i = k;
	if (i < 0) {
		note(notes, "eval-cmd output line %2$ld: %1$s", ids
		     ? "an id that was not asked for" : "no \"id\"", lineno);
	} else if (!json_is_number(fit) || !isfinite(json_number_value(fit)) ||
		   json_number_value(fit) < 0) {
		note(notes, "eval-cmd output line %2$ld: %1$s", "no valid "
		     "\"fitness\" (a number >= 0)", lineno);
		answered[i] = -1;
	} else if (answered[i] == 1 && got[i] != json_number_value(fit)) {
		note(notes, "eval-cmd output line %2$ld: conflicting answers "
		     "for %1$s", g[i].id, lineno);
		answered[i] = -1;
	} else if (answered[i] == 0) {
		answered[i] = 1;
		got[i] = json_number_value(fit);
	}
	json_decref(v);
}

int oyk_evalcmd_run(const char *cmd, double duration, struct oyk_genome *g,
		    int n,
		    int *answered, struct oyk_buf *notes,
		    volatile const int *stop, char *err, size_t errsz)
{
	int in[2], out[2];
	if (pipe2(in, O_CLOEXEC) || pipe2(out, O_CLOEXEC)) {
		snprintf(err, errsz, "eval-cmd: cannot make a pipe: %s",
			 strerror(errno));
		return -1;
	}
	pid_t pid = fork();
	if (pid < 0) {
		snprintf(err, errsz, "eval-cmd: cannot fork: %s", strerror(errno));
		close(in[0]), close(in[1]), close(out[0]), close(out[1]);
		return -1;
	}
	if (pid == 0) {
		/* its own process group: a ^C at the terminal is ours to
		 * handle (finish the generation), and abandoning can stop
		 * every process the command started */
		setpgid(0, 0);
		dup2(in[0], 0);
		dup2(out[1], 1);
		signal(SIGPIPE, SIG_DFL);
		char d[32];
		setenv("OYK_EVAL_DURATION", oyk_fmt_real(d, duration), 1);
		execl("/bin/sh", "sh", "-c", cmd, (char *)NULL);
		_exit(127);
	}
	setpgid(pid, pid); /* also here: whichever runs first */
	close(in[0]);
	close(out[1]);
	fcntl(in[1], F_SETFL, O_NONBLOCK);

	struct oyk_buf send = OYK_BUF_INIT, recv = OYK_BUF_INIT;
	for (int i = 0; i < n; i++) {
		struct oyk_genome q = g[i];
		q.has_fitness = 0;
		oyk_genome_print(&send, &q, NULL);
		oyk_buf_puts(&send, "\n");
		answered[i] = 0;
	}
	double *got = calloc((size_t)n + 1, sizeof *got);
	size_t sent = 0;
	long lineno = 0;
	int wfd = in[1], rfd = out[0], killed = 0;
	/* Write and read at once: the evaluator may answer before it has
	 * read everything, and both pipes are bounded. */
	while (rfd >= 0) {
		if (stop && *stop >= 2 && !killed) {
			kill(-pid, SIGTERM);
			killed = 1;
		}
		struct pollfd p[2] = { { rfd, POLLIN, 0 }, { wfd, POLLOUT, 0 } };
		int np = wfd >= 0 ? 2 : 1;
		if (poll(p, (nfds_t)np, 200) < 0 && errno != EINTR)
			break;
		if (wfd >= 0 && (p[1].revents & (POLLOUT | POLLERR | POLLHUP))) {
			ssize_t w = write(wfd, send.data + sent, send.len - sent);
			if (w > 0)
				sent += (size_t)w;
			if ((w < 0 && errno != EAGAIN && errno != EINTR) ||
			    sent == send.len) {
				close(wfd); /* done, or the reader went away */
				wfd = -1;
			}
		}
		if (p[0].revents & (POLLIN | POLLHUP | POLLERR)) {
			char chunk[65536];
			ssize_t r = read(rfd, chunk, sizeof chunk);
			if (r < 0 && errno == EINTR)
				continue;
			if (r <= 0) {
				close(rfd);
				rfd = -1;
			} else {
				oyk_buf_append(&recv, chunk, (size_t)r);
			}
			/* take the complete lines */
			char *start = recv.data, *nl;
			while (recv.len && (nl = memchr(start, '\n',
				recv.len - (size_t)(start - recv.data)))) {
				answer(start, (size_t)(nl - start), g, n,
				       answered, got, ++lineno, notes);
				start = nl + 1;
			}
			size_t rest = recv.len - (size_t)(start - recv.data);
			if (rfd < 0 && rest) { /* a last line without newline */
				answer(start, rest, g, n, answered, got,
				       ++lineno, notes);
				rest = 0;
			}
			if (rest)
				memmove(recv.data, start, rest);
			recv.len = rest;
		}
	}
	if (wfd >= 0)
		close(wfd);
	int status = 0;
	while (waitpid(pid, &status, 0) < 0 && errno == EINTR)
		;
	if (!killed && WIFEXITED(status) && WEXITSTATUS(status) != 0)
		note(notes, "eval-cmd '%s' exited with status %ld", cmd,
		     WEXITSTATUS(status));
	else if (!killed && WIFSIGNALED(status))
		note(notes, "eval-cmd '%s' was killed by signal %ld", cmd,
		     WTERMSIG(status));
	int count = 0;
	for (int i = 0; i < n; i++) {
		if (answered[i] == 1) {
			g[i].fitness = got[i];
			g[i].has_fitness = 1;
			count++;
		} else {
			answered[i] = 0;
		}
	}
	free(got);
	oyk_buf_free(&send);
	oyk_buf_free(&recv);
	return count;
}
