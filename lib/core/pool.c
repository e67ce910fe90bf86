/* pool — evaluations on N threads, results handed back in submission
 * order, with a bounded number in flight. oyk-eval streams through it and
 * oyk-evolve evaluates each generation with it. */
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"

enum slot_state { SLOT_FREE, SLOT_PENDING, SLOT_RUNNING, SLOT_DONE };

struct slot {
	enum slot_state state;
	int record_hz; /* as the pool was set when it was submitted */
	double duration;
	double density;
	struct oyk_pool_item item;
};

struct oyk_pool {
	pthread_mutex_t lock;
	pthread_cond_t work; /* a slot became pending, or quitting */
	pthread_cond_t done; /* a slot finished */
	struct slot *slots;
	long cap;
	long head, tail; /* slots [head, tail) are in use, in order */
	long next;       /* the oldest slot not yet claimed by a worker */
	int quit;
	struct oyk_eval_opts opts;
	int record_hz;
	double duration;
	double density;
	pthread_t *threads;
	int nthreads;
};

static void *worker(void *arg)
{
	struct oyk_pool *p = arg;
	struct oyk_evaluator *ev = oyk_evaluator_new();
	struct oyk_traj traj = { 0 };
	pthread_mutex_lock(&p->lock);
	for (;;) {
		while (!p->quit && p->next == p->tail)
			pthread_cond_wait(&p->work, &p->lock);
		if (p->next == p->tail)
			break; /* quitting, and nothing is left to claim */
		struct slot *s = &p->slots[p->next++ % p->cap];
		s->state = SLOT_RUNNING;
		int hz = s->record_hz;
		struct oyk_eval_opts o = p->opts;
		if (s->duration > 0)
			o.duration = s->duration;
		if (s->density > 0)
			o.density = s->density;
		pthread_mutex_unlock(&p->lock);
		struct oyk_pool_item *it = &s->item;
		if (!ev) {
			it->rc = -1;
			snprintf(it->err, sizeof it->err, "out of memory");
		} else if (hz > 0) {
			/* encoded here, in parallel, not by the collector */
			it->rc = oyk_traj_eval(ev, &it->g, o.duration, o.density, hz,
					       &traj, &it->traj, &it->res,
					       it->err, sizeof it->err);
			oyk_traj_clear(&traj);
		} else {
			it->rc = oyk_eval_run(ev, &it->g, &o, &it->res,
					      it->err, sizeof it->err);
		}
		if (it->rc == 0) {
			it->g.fitness = it->res.fitness;
			it->g.has_fitness = 1;
		}
		pthread_mutex_lock(&p->lock);
		s->state = SLOT_DONE;
		pthread_cond_broadcast(&p->done);
	}
	pthread_mutex_unlock(&p->lock);
	oyk_traj_free(&traj);
	oyk_evaluator_free(ev);
	return NULL;
}

struct oyk_pool *oyk_pool_new(int jobs, const struct oyk_eval_opts *opts,
			      char *err, size_t errsz)
{
	if (jobs < 1)
		jobs = 1;
	struct oyk_pool *p = calloc(1, sizeof *p);
	if (!p) {
		snprintf(err, errsz, "out of memory");
		return NULL;
	}
	p->cap = 2 * jobs + 2;
	p->slots = calloc((size_t)p->cap, sizeof *p->slots);
	p->threads = calloc((size_t)jobs, sizeof *p->threads);
	if (opts)
		p->opts = *opts;
	if (!p->slots || !p->threads) {
		free(p->slots);
		free(p->threads);
		free(p);
		snprintf(err, errsz, "out of memory");
		return NULL;
	}
	pthread_mutex_init(&p->lock, NULL);
	pthread_cond_init(&p->work, NULL);
	pthread_cond_init(&p->done, NULL);
	for (; p->nthreads < jobs; p->nthreads++)
		if (pthread_create(&p->threads[p->nthreads], NULL, worker, p))
			break;
	if (p->nthreads == 0) {
		snprintf(err, errsz, "cannot start a thread");
		oyk_pool_free(p);
		return NULL;
	}
	return p;
}

void oyk_pool_record(struct oyk_pool *p, int hz)
{
	pthread_mutex_lock(&p->lock);
	p->record_hz = hz > 0 ? hz : 0;
	pthread_mutex_unlock(&p->lock);
}

void oyk_pool_duration(struct oyk_pool *p, double duration)
{
	pthread_mutex_lock(&p->lock);
	p->duration = duration > 0 ? duration : 0;
	pthread_mutex_unlock(&p->lock);
}

void oyk_pool_density(struct oyk_pool *p, double density)
{
	pthread_mutex_lock(&p->lock);
	p->density = density > 0 ? density : 0;
	pthread_mutex_unlock(&p->lock);
}

int oyk_pool_full(struct oyk_pool *p)
{
	pthread_mutex_lock(&p->lock);
	int full = p->tail - p->head == p->cap;
	pthread_mutex_unlock(&p->lock);
	return full;
}

int oyk_pool_submit(struct oyk_pool *p, const struct oyk_genome *g, void *tag)
{
	pthread_mutex_lock(&p->lock);
	if (p->tail - p->head == p->cap) {
		pthread_mutex_unlock(&p->lock);
		return -1;
	}
	struct slot *s = &p->slots[p->tail % p->cap];
	memset(&s->item, 0, sizeof s->item);
	s->item.g = *g;
	s->item.tag = tag;
	s->record_hz = p->record_hz;
	s->duration = p->duration;
	s->density = p->density;
	s->state = SLOT_PENDING;
	p->tail++;
	pthread_cond_signal(&p->work);
	pthread_mutex_unlock(&p->lock);
	return 0;
}

int oyk_pool_collect(struct oyk_pool *p, struct oyk_pool_item *out, int wait)
{
	pthread_mutex_lock(&p->lock);
	int got = 0;
	if (p->head < p->tail) {
		struct slot *s = &p->slots[p->head % p->cap];
		while (wait && s->state != SLOT_DONE)
			pthread_cond_wait(&p->done, &p->lock);
		if (s->state == SLOT_DONE) {
			*out = s->item;
			s->state = SLOT_FREE;
			p->head++;
			got = 1;
		}
	}
	pthread_mutex_unlock(&p->lock);
	return got;
}

void oyk_pool_free(struct oyk_pool *p)
{
	if (!p)
		return;
	pthread_mutex_lock(&p->lock);
	p->quit = 1;
	/* nothing still pending is worth finishing: drop it */
	for (long i = p->next; i < p->tail; i++)
		p->slots[i % p->cap].state = SLOT_FREE;
	p->tail = p->next;
	pthread_cond_broadcast(&p->work);
	pthread_mutex_unlock(&p->lock);
	for (int i = 0; i < p->nthreads; i++)
		pthread_join(p->threads[i], NULL);
	/* finished but never collected: their trajectories are ours */
	for (long i = p->head; i < p->tail; i++)
		oyk_buf_free(&p->slots[i % p->cap].item.traj.blob);
	pthread_mutex_destroy(&p->lock);
	pthread_cond_destroy(&p->work);
	pthread_cond_destroy(&p->done);
	free(p->threads);
	free(p->slots);
	free(p);
}
