/* child — a tool run as a supervised child process: started in a process
 * group of its own, its stdout read line by line on a thread of its own,
 * its stdin written from a bounded queue by another (a caller never waits
 * on a child that reads slowly), restarted with back-off when it dies,
 * held while the caller says so, stopped with a signal and, failing
 * that, killed; it dies with the server. */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "site/site.h"

struct oyk_child {
	struct oyk_child_opts o;
	pthread_t thread;
	pthread_mutex_t mu;
	pthread_cond_t cv;
	int stopping;    /* the supervisor must end (read by the writer
			    without the lock too: atomic) */
	int stop_sig;    /* what oyk_child_stop sends */
	int restart_now; /* the next start skips the back-off */
	pid_t pid;       /* > 0 while running */
	int in_fd;       /* its stdin, when asked for; -1 otherwise */
	unsigned gen;    /* in_fd's child: one more at every start and end */
	/* stdin's queue: whole writes appended under mu, written by the
	 * writer thread; q_out bytes of them are being written now */
	pthread_t writer;
	int has_writer;
	pthread_cond_t wcv;
	struct oyk_buf q;
	size_t q_out, q_max;
	long refused;
	int starts;
	int last_status;
	double backoff;
};


static void say(struct oyk_child *c, const char *fmt, const char *a, long b)
{
	if (!c->o.log)
		return;
	char msg[400];
	snprintf(msg, sizeof msg, fmt, c->o.name, a, b);
	c->o.log(c->o.ctx, msg);
}

/* argv with stdout (and stdin) on pipes, in a process group of its own
 * (oyk_spawn), dying with the server. */
static pid_t launch(struct oyk_child *c, char *const *argv, int *out_fd,
		    int *in_fd)
{
	struct oyk_spawn_opts so = {
		.argv = (const char *const *)argv,
		.want_stdin = c->o.want_stdin, .die_with_parent = 1,
	};
	char err[200];
	*in_fd = -1;
	return oyk_spawn(&so, out_fd, in_fd, err, sizeof err);
}

/* Hand each complete line to the caller; an unfinished last line (a
 * child killed mid-write) is dropped. Until the pipe ends, or the child
 * has ended and the pipe has nothing more: a process that escaped its
 * group (setsid) may hold the pipe open, and must not keep the child
 * unreaped. Reaps the child: its waitpid status in *st. */
static void read_lines(struct oyk_child *c, int fd, pid_t pid, int *st)
{
	struct oyk_buf line = OYK_BUF_INIT;
	char chunk[65536];
	int reaped = 0;
	for (;;) {
		struct pollfd pf = { .fd = fd, .events = POLLIN };
		int r = poll(&pf, 1, reaped ? 0 : 250);
		if (r < 0 && errno == EINTR)
			continue;
		if (r == 0) {
			if (reaped)
				break; /* gone, and nothing more came */
			reaped = waitpid(pid, st, WNOHANG) == pid;
			continue;
		}
		ssize_t n = read(fd, chunk, sizeof chunk);
		if (n < 0 && errno == EINTR)
			continue;
		if (n <= 0)
			break;
		char *p = chunk, *end = chunk + n;
		while (p < end) {
			char *nl = memchr(p, '\n', end - p);
			if (!nl) {
				oyk_buf_append(&line, p, end - p);
				break;
			}
			oyk_buf_append(&line, p, nl - p);
			if (c->o.line)
				c->o.line(c->o.ctx, line.data ? line.data : "",
					  line.len);
			oyk_buf_reset(&line);
			p = nl + 1;
		}
	}
	oyk_buf_free(&line);
	while (!reaped && waitpid(pid, st, 0) < 0 && errno == EINTR)
		;
}

static void *supervise(void *arg)
{
	struct oyk_child *c = arg;
	for (;;) {
		pthread_mutex_lock(&c->mu);
		while (!c->stopping && c->o.may_start && !c->o.may_start(c->o.ctx))
			pthread_cond_wait(&c->cv, &c->mu);
		if (c->stopping) {
			pthread_mutex_unlock(&c->mu);
			break;
		}
		pthread_mutex_unlock(&c->mu);

		char *const *argv = c->o.args(c->o.ctx);
		int out_fd = -1, in_fd = -1;
		double started = oyk_clock_mono();
		/* forked without the lock (writers and readers of the child
		 * do not wait for a fork); a stop that came meanwhile did not
		 * see this child, so it is told here */
		pid_t pid = launch(c, argv, &out_fd, &in_fd);
		pthread_mutex_lock(&c->mu);
		c->pid = pid > 0 ? pid : 0;
		c->in_fd = in_fd;
		c->gen++;
		if (pid > 0) {
			c->starts++;
			if (c->stopping)
				kill(-pid, c->stop_sig);
		}
		pthread_cond_broadcast(&c->wcv);
		pthread_mutex_unlock(&c->mu);
		if (pid < 0) {
			say(c, "%s: cannot start '%s': errno %ld", argv[0], errno);
		} else {
			if (c->o.state)
				c->o.state(c->o.ctx, 1, 0);
			int st = 0;
			read_lines(c, out_fd, pid, &st);
			close(out_fd);
			pthread_mutex_lock(&c->mu);
			if (c->in_fd >= 0)
				close(c->in_fd);
			c->in_fd = -1;
			c->gen++; /* the writer lets go of what was its */
			oyk_buf_reset(&c->q); /* for a child that is gone */
			c->pid = 0;
			c->last_status = st;
			int expected = c->stopping || c->restart_now;
			pthread_mutex_unlock(&c->mu);
			if (c->o.state)
				c->o.state(c->o.ctx, 0, st);
			if (!expected) {
				if (WIFEXITED(st))
					say(c, "%s: '%s' exited with status %ld",
					    argv[0], WEXITSTATUS(st));
				else if (WIFSIGNALED(st))
					say(c, "%s: '%s' killed by signal %ld",
					    argv[0], WTERMSIG(st));
			}
		}
		/* back off: doubling while it keeps dying young, reset by a
		 * child that lived a while */
		pthread_mutex_lock(&c->mu);
		if (oyk_clock_mono() - started > 30.0)
			c->backoff = c->o.backoff_min;
		double wait = c->restart_now ? 0.0 : c->backoff;
		if (!c->restart_now) {
			c->backoff *= 2;
			if (c->backoff > c->o.backoff_max)
				c->backoff = c->o.backoff_max;
		}
		c->restart_now = 0;
		struct timespec until;
		clock_gettime(CLOCK_REALTIME, &until);
		double t = until.tv_sec + until.tv_nsec * 1e-9 + wait;
		until.tv_sec = (time_t)t;
		until.tv_nsec = (long)((t - (double)until.tv_sec) * 1e9);
		while (!c->stopping && !c->restart_now && wait > 0 &&
		       pthread_cond_timedwait(&c->cv, &c->mu, &until) == 0)
			;
		c->restart_now = 0;
		pthread_mutex_unlock(&c->mu);
	}
	return NULL;
}

/* 1 when what the writer holds is for nobody: the child it was for has
 * ended (gen moved on) or the supervisor is stopping. */
static int writer_let_go(struct oyk_child *c, unsigned gen)
{
	if (__atomic_load_n(&c->stopping, __ATOMIC_ACQUIRE))
		return 1;
	pthread_mutex_lock(&c->mu);
	int moved = c->gen != gen;
	pthread_mutex_unlock(&c->mu);
	return moved;
}

/* The writer: what is queued goes to the child's stdin, on this thread
 * alone, so that a child that does not read blocks nobody else. A write
 * to a child that went away fails (EPIPE; SIGPIPE is held here) and its
 * bytes are dropped, as the supervisor drops the queue. The pipe is
 * written without blocking, waiting in poll a tenth of a second at a
 * time: a process that escaped the child's group and holds its stdin
 * without reading (setsid) keeps the pipe open after the child ended,
 * and must not hold the writer, or a stop, for ever. */
static void *write_queue(void *arg)
{
	struct oyk_child *c = arg;
	sigset_t pipe_sig;
	sigemptyset(&pipe_sig);
	sigaddset(&pipe_sig, SIGPIPE);
	pthread_sigmask(SIG_BLOCK, &pipe_sig, NULL);
	pthread_mutex_lock(&c->mu);
	for (;;) {
		while (!c->stopping && (!c->q.len || c->in_fd < 0))
			pthread_cond_wait(&c->wcv, &c->mu);
		if (c->stopping)
			break;
		struct oyk_buf chunk = c->q;
		c->q = (struct oyk_buf)OYK_BUF_INIT;
		c->q_out = chunk.len;
		unsigned gen = c->gen;
		/* close-on-exec: no other child inherits it */
		int fd = fcntl(c->in_fd, F_DUPFD_CLOEXEC, 0);
		pthread_mutex_unlock(&c->mu);
		if (fd >= 0)
			fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
		const char *p = chunk.data;
		size_t left = fd >= 0 ? chunk.len : 0;
		while (left > 0) {
			ssize_t n = write(fd, p, left);
			if (n < 0 && errno == EINTR)
				continue;
			if (n < 0 && errno == EAGAIN) {
				struct pollfd pf = { .fd = fd, .events = POLLOUT };
				if (writer_let_go(c, gen))
					break;
				poll(&pf, 1, 100);
				continue;
			}
			if (n <= 0) {
				if (errno == EPIPE) {
					struct timespec zero = { 0, 0 };
					sigtimedwait(&pipe_sig, NULL, &zero);
				}
				break; /* it died: the supervisor restarts it */
			}
			p += n;
			left -= (size_t)n;
		}
		if (fd >= 0)
			close(fd);
		oyk_buf_free(&chunk);
		pthread_mutex_lock(&c->mu);
		c->q_out = 0;
	}
	pthread_mutex_unlock(&c->mu);
	return NULL;
}

struct oyk_child *oyk_child_start(const struct oyk_child_opts *o, char *err,
				  size_t errsz)
{
	struct oyk_child *c = calloc(1, sizeof *c);
	if (!c) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	c->o = *o;
	if (c->o.backoff_min <= 0)
		c->o.backoff_min = 0.5;
	if (c->o.backoff_max < c->o.backoff_min)
		c->o.backoff_max = 30.0;
	c->backoff = c->o.backoff_min;
	c->in_fd = -1;
	c->q_max = c->o.queue_max > 0 ? c->o.queue_max : OYK_CHILD_QUEUE_MAX;
	pthread_mutex_init(&c->mu, NULL);
	pthread_cond_init(&c->cv, NULL);
	pthread_cond_init(&c->wcv, NULL);
	if (c->o.want_stdin &&
	    pthread_create(&c->writer, NULL, write_queue, c) == 0)
		c->has_writer = 1;
	if ((c->o.want_stdin && !c->has_writer) ||
	    pthread_create(&c->thread, NULL, supervise, c)) {
		oyk_errf(err, errsz, "cannot start a thread for %s", o->name);
		if (c->has_writer) {
			pthread_mutex_lock(&c->mu);
			__atomic_store_n(&c->stopping, 1, __ATOMIC_RELEASE);
			pthread_cond_broadcast(&c->wcv);
			pthread_mutex_unlock(&c->mu);
			pthread_join(c->writer, NULL);
		}
		pthread_cond_destroy(&c->wcv);
		pthread_cond_destroy(&c->cv);
		pthread_mutex_destroy(&c->mu);
		free(c);
		return NULL;
	}
	return c;
}

int oyk_child_write(struct oyk_child *c, const char *data, size_t len)
{
	pthread_mutex_lock(&c->mu);
	int rc = 0;
	if (c->in_fd < 0 || !c->has_writer)
		rc = -1;
	else if (c->q.len + c->q_out + len > c->q_max) {
		c->refused++;
		rc = -2; /* it reads too slowly: the caller decides */
	} else {
		oyk_buf_append(&c->q, data, len);
		pthread_cond_broadcast(&c->wcv);
	}
	pthread_mutex_unlock(&c->mu);
	return rc;
}

size_t oyk_child_queued(struct oyk_child *c, long *refused)
{
	pthread_mutex_lock(&c->mu);
	size_t n = c->q.len + c->q_out;
	if (refused)
		*refused = c->refused;
	pthread_mutex_unlock(&c->mu);
	return n;
}

int oyk_child_signal(struct oyk_child *c, int sig)
{
	pthread_mutex_lock(&c->mu);
	pid_t pid = c->pid;
	int rc = pid > 0 ? kill(-pid, sig) : -1;
	pthread_mutex_unlock(&c->mu);
	return rc;
}

void oyk_child_restart(struct oyk_child *c, int sig)
{
	pthread_mutex_lock(&c->mu);
	c->restart_now = 1;
	if (c->pid > 0)
		kill(-c->pid, sig);
	pthread_cond_broadcast(&c->cv);
	pthread_mutex_unlock(&c->mu);
}

void oyk_child_wake(struct oyk_child *c)
{
	pthread_mutex_lock(&c->mu);
	pthread_cond_broadcast(&c->cv);
	pthread_mutex_unlock(&c->mu);
}

int oyk_child_running(struct oyk_child *c)
{
	pthread_mutex_lock(&c->mu);
	int r = c->pid > 0;
	pthread_mutex_unlock(&c->mu);
	return r;
}

int oyk_child_starts(struct oyk_child *c)
{
	pthread_mutex_lock(&c->mu);
	int n = c->starts;
	pthread_mutex_unlock(&c->mu);
	return n;
}

void oyk_child_stop(struct oyk_child *c, int sig, double grace)
{
	if (!c)
		return;
	pthread_mutex_lock(&c->mu);
	__atomic_store_n(&c->stopping, 1, __ATOMIC_RELEASE);
	c->stop_sig = sig;
	pid_t pid = c->pid;
	if (pid > 0)
		kill(-pid, sig);
	pthread_cond_broadcast(&c->cv);
	pthread_cond_broadcast(&c->wcv);
	pthread_mutex_unlock(&c->mu);
	/* the supervisor ends once the child has: wait for that, then
	 * make it happen */
	double until = oyk_clock_mono() + grace;
	int killed = 0;
	for (;;) {
		pthread_mutex_lock(&c->mu);
		pid = c->pid;
		pthread_mutex_unlock(&c->mu);
		if (pid <= 0)
			break;
		if (!killed && oyk_clock_mono() > until) {
			kill(-pid, SIGKILL);
			killed = 1;
		}
		struct timespec ts = { 0, 10 * 1000 * 1000 };
		nanosleep(&ts, NULL);
	}
	pthread_join(c->thread, NULL);
	if (c->has_writer)
		pthread_join(c->writer, NULL); /* its child is gone: EPIPE */
	oyk_buf_free(&c->q);
	pthread_cond_destroy(&c->wcv);
	pthread_cond_destroy(&c->cv);
	pthread_mutex_destroy(&c->mu);
	free(c);
}
