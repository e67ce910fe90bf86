/* evalcmd — hand genomes to an outside evaluator (any filter that reads
 * genomes and writes them back with "fitness": oyk-eval, GNU parallel
 * over many hosts, a cluster script) and match the answers by id.
 *
 * Every wait is bounded by the attempt's deadline: an evaluator that
 * hangs (a host stopped, a link down) is killed, process group and all,
 * and the caller asks a fresh one for what is missing. */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "core/core.h"

/* A command that has answered everything gets this long to exit by
 * itself before it is ended (a lingering duplicate job, a slow
 * teardown of ssh connections). */
#define LINGER 5.0
/* After SIGTERM, this long before SIGKILL; then this long again for its
 * output to close (a process that left the group may hold it). */
#define GRACE 1.0

enum { ASKED = 0, GOT = 1, SPOILED = -1, KNOWN = 2 };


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
		   int *st, double *got, long lineno, struct oyk_buf *notes)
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
	int valid = json_is_number(fit) && isfinite(json_number_value(fit)) &&
		    json_number_value(fit) >= 0;
	if (i < 0) {
		note(notes, "eval-cmd output line %2$ld: %1$s", ids
		     ? "an id that was not asked for" : "no \"id\"", lineno);
	} else if (st[i] == KNOWN) {
		/* answered by an earlier evaluator: a late or repeated answer
		 * changes nothing */
		if (!valid || json_number_value(fit) != g[i].fitness)
			note(notes, "eval-cmd output line %2$ld: an answer for "
			     "%1$s that differs from the one kept", g[i].id,
			     lineno);
	} else if (!valid) {
		note(notes, "eval-cmd output line %2$ld: %1$s", "no valid "
		     "\"fitness\" (a number >= 0)", lineno);
		st[i] = SPOILED;
	} else if (st[i] == GOT && got[i] != json_number_value(fit)) {
		note(notes, "eval-cmd output line %2$ld: conflicting answers "
		     "for %1$s", g[i].id, lineno);
		st[i] = SPOILED;
	} else if (st[i] == ASKED) {
		st[i] = GOT;
		got[i] = json_number_value(fit);
	}
	json_decref(v);
}

static int waiting(const int *st, int n)
{
	for (int i = 0; i < n; i++)
		if (st[i] == ASKED)
			return 1;
	return 0;
}

/* Where one evaluator's run stands: when it must end, and how far its
 * ending has gone (SIGTERM to its group, then SIGKILL). */
struct ending {
	pid_t pid;
	double deadline, linger; /* linger: when the done command must go */
	double killed_at;        /* when SIGTERM went to the group, or -1 */
	int hard, timed_out;
};

/* SIGTERM (and SIGCONT, for a stopped one) to the group at time t. */
static void end_group(struct ending *e, double t)
{
	e->killed_at = t;
	kill(-e->pid, SIGTERM);
	kill(-e->pid, SIGCONT);
}

/* The evaluator's answers so far, split at newlines; the last line
 * without one too once the pipe is closed (at_end). */
static void take_lines(struct oyk_buf *recv, int at_end, struct oyk_genome *g,
		       int n, int *st, double *got, long *lineno,
		       struct oyk_buf *notes)
{
	char *start = recv->data, *nl;
	while (recv->len && (nl = memchr(start, '\n',
		recv->len - (size_t)(start - recv->data)))) {
		answer(start, (size_t)(nl - start), g, n, st, got, ++*lineno,
		       notes);
		start = nl + 1;
	}
	size_t rest = recv->len - (size_t)(start - recv->data);
	if (at_end && rest) {
		answer(start, rest, g, n, st, got, ++*lineno, notes);
		rest = 0;
	}
	if (rest)
		memmove(recv->data, start, rest);
	recv->len = rest;
}

/* The shell may outlive its output: wait for it within the same bounds,
 * then end it; its status, and a note on how it ended. */
static void reap(struct ending *e, const char *cmd, double timeout,
		 volatile const int *stop, struct oyk_buf *notes)
{
	int status = 0;
	for (;;) {
		pid_t w = waitpid(e->pid, &status, WNOHANG);
		if (w == e->pid || (w < 0 && errno != EINTR))
			break;
		double t = oyk_clock_mono();
		if (e->killed_at < 0 && (t >= e->deadline || t >= e->linger ||
					 (stop && *stop >= 2))) {
			e->timed_out = t >= e->deadline;
			end_group(e, t);
		} else if (e->killed_at >= 0 && !e->hard &&
			   t >= e->killed_at + GRACE) {
			kill(-e->pid, SIGKILL);
			e->hard = 1;
		}
		struct timespec ts = { 0, 20 * 1000 * 1000 };
		nanosleep(&ts, NULL);
	}
	if (e->killed_at >= 0 && !e->hard)
		kill(-e->pid, SIGKILL); /* what is left of the group */
	if (e->timed_out && notes) {
		char s[32];
		oyk_buf_printf(notes, "eval-cmd '%s' timed out after %s s: "
			       "killed\n", cmd, oyk_fmt_real(s, timeout));
	} else if (e->timed_out) {
		;
	} else if (e->killed_at < 0 && WIFEXITED(status) &&
		   WEXITSTATUS(status) != 0) {
		note(notes, "eval-cmd '%s' exited with status %ld", cmd,
		     WEXITSTATUS(status));
	} else if (e->killed_at < 0 && WIFSIGNALED(status)) {
		note(notes, "eval-cmd '%s' was killed by signal %ld", cmd,
		     WTERMSIG(status));
	}
}

int oyk_evalcmd_run(const char *cmd, double duration, double timeout,
		    struct oyk_genome *g, int n, int *answered,
		    struct oyk_buf *notes, volatile const int *stop, char *err,
		    size_t errsz)
{
	int *st = calloc((size_t)n + 1, sizeof *st);
	double *got = calloc((size_t)n + 1, sizeof *got);
	if (!st || !got) {
		free(st);
		free(got);
		snprintf(err, errsz, "eval-cmd: out of memory");
		return -1;
	}
	/* its own process group: a ^C at the terminal is ours to handle
	 * (finish the generation), and abandoning or a timeout can end
	 * every process the command started */
	const char *argv[] = { "sh", "-c", cmd, NULL };
	char d[32], why[200];
	struct oyk_spawn_opts so = {
		.argv = argv, .file = "/bin/sh", .want_stdin = 1,
		.env_name = "OYK_EVAL_DURATION",
		.env_value = oyk_fmt_real(d, duration),
	};
	int in[2] = { -1, -1 }, out[2] = { -1, -1 };
	pid_t pid = oyk_spawn(&so, &out[0], &in[1], why, sizeof why);
	if (pid < 0) {
		snprintf(err, errsz, "eval-cmd: %s", why);
		free(st), free(got);
		return -1;
	}
	fcntl(in[1], F_SETFL, O_NONBLOCK);

	struct oyk_buf send = OYK_BUF_INIT, recv = OYK_BUF_INIT;
	for (int i = 0; i < n; i++) {
		st[i] = answered[i] == 1 ? KNOWN : ASKED;
		if (st[i] == KNOWN)
			continue;
		struct oyk_genome q = g[i];
		q.has_fitness = 0;
		oyk_genome_print(&send, &q, NULL);
		oyk_buf_puts(&send, "\n");
	}
	double t0 = oyk_clock_mono();
	struct ending e = { pid, timeout > 0 ? t0 + timeout : INFINITY,
			    INFINITY, -1, 0, 0 };
	size_t sent = 0;
	long lineno = 0;
	int wfd = in[1], rfd = out[0];
	if (send.len == 0) {
		close(wfd);
		wfd = -1;
	}
	/* Write and read at once: the evaluator may answer before it has
	 * read everything, and both pipes are bounded. */
	while (rfd >= 0) {
		double t = oyk_clock_mono();
		if (e.killed_at < 0) {
			/* stopped, timed out, or done (the linger: no note) */
			e.timed_out = !(stop && *stop >= 2) && t >= e.deadline;
			if ((stop && *stop >= 2) || t >= e.deadline ||
			    t >= e.linger)
				end_group(&e, t);
		} else if (!e.hard && t >= e.killed_at + GRACE) {
			kill(-pid, SIGKILL);
			e.hard = 1;
		} else if (e.hard && t >= e.killed_at + 2 * GRACE) {
			break; /* held open by a process outside the group */
		}
		double until = e.killed_at >= 0 ? e.killed_at + 2 * GRACE
						: fmin(e.deadline, e.linger);
		int ms = 200;
		if (until - t < 0.2)
			ms = until > t ? (int)((until - t) * 1000) + 1 : 0;
		struct pollfd p[2] = { { rfd, POLLIN, 0 }, { wfd, POLLOUT, 0 } };
		int np = wfd >= 0 ? 2 : 1;
		if (poll(p, (nfds_t)np, ms) < 0 && errno != EINTR)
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
			take_lines(&recv, rfd < 0, g, n, st, got, &lineno,
				   notes);
		}
		if (wfd < 0 && e.linger == INFINITY && !waiting(st, n))
			e.linger = oyk_clock_mono() + LINGER;
	}
	if (rfd >= 0)
		close(rfd);
	if (wfd >= 0)
		close(wfd);
	reap(&e, cmd, timeout, stop, notes);
	int count = 0;
	for (int i = 0; i < n; i++) {
		if (st[i] == GOT) {
			g[i].fitness = got[i];
			g[i].has_fitness = 1;
			answered[i] = 1;
			count++;
		} else if (st[i] != KNOWN) {
			answered[i] = 0;
		}
	}
	free(st);
	free(got);
	oyk_buf_free(&send);
	oyk_buf_free(&recv);
	return count;
}
