/* evolve — the genetic algorithm (oyk-evolve(1) Algorithm), one committed generation at a
 * time.
 *
 * Reproducibility: every random draw (founders, tournaments, mutations,
 * fresh genomes) comes from one generator, in the main thread, in a fixed
 * order, before the generation is evaluated; evaluation itself is
 * deterministic. The generator's state is checkpointed with each
 * generation, so a resumed run continues the very same sequence. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "record/recordint.h"

struct evolution {
	const struct oyk_evolve_opts *o;
	struct oyk_db *db;
	int64_t run_id;
	long target;
	double duration;
	double density;
	struct oyk_rng rng;
	struct oyk_member pop[OYK_POP_SIZE]; /* sorted, best first */
	long next;                           /* generation to make */
	int has_best;
	double best;
	struct oyk_pool *pool;
	/* the trajectories of the generation being made, by slot of next */
	struct oyk_traj_record traj[OYK_POP_SIZE];
	double started;    /* when this process began evolving */
	long session_gens; /* generations this process committed */
	int event_failed;  /* the reader of the events went away: stop */
};



static int stopping(const struct evolution *e, int level)
{
	return e->o->stop && *e->o->stop >= level;
}

static void warn(const struct evolution *e, const char *msg)
{
	if (e->o->warn)
		e->o->warn(e->o->ctx, msg);
}

static int emit(struct evolution *e, const struct oyk_buf *b)
{
	if (e->o->event && e->o->event(e->o->ctx, b->data))
		e->event_failed = 1;
	return e->event_failed;
}

static void root_lineage(struct oyk_member *m, long generation)
{
	memcpy(m->lineage.root_id, m->g.id, sizeof m->lineage.root_id);
	oyk_lineage_label(m->lineage.label, generation, m->g.id);
	m->lineage.born_generation = generation;
}

int oyk_tournament(struct oyk_rng *r, int n)
{
	uint64_t best = (uint64_t)n;
	for (int i = 0; i < OYK_TOURNAMENT; i++) {
		uint64_t k = oyk_rng_below(r, (uint64_t)n);
		if (k < best)
			best = k;
	}
	return (int)best;
}

/* Fill next[] with the new generation and return how many of them (from
 * *first_new on) need evaluating. */
static int breed(struct evolution *e, struct oyk_member *next, int *first_new,
		 int *fresh, char *err, size_t errsz)
{
	*fresh = 0;
	if (e->next == 0) {
		for (int i = 0; i < OYK_POP_SIZE; i++) {
			if (oyk_genome_random(&next[i].g, &e->rng, 0, NULL, err,
					      errsz))
				return -1;
			next[i].origin = OYK_ORIGIN_FOUNDER;
			root_lineage(&next[i], 0);
		}
		*first_new = 0;
		return OYK_POP_SIZE;
	}
	for (int i = 0; i < OYK_TOP_K; i++) {
		next[i] = e->pop[i];
		next[i].origin = OYK_ORIGIN_ELITE;
	}
	/* Fresh injection takes the bottom slots, never the elites'. */
	if (e->next % OYK_FRESH_INTERVAL == 0)
		*fresh = OYK_FRESH_COUNT;
	int children_end = OYK_POP_SIZE - *fresh;
	for (int i = OYK_TOP_K; i < children_end; i++) {
		const struct oyk_member *parent =
			&e->pop[oyk_tournament(&e->rng, OYK_POP_SIZE)];
		if (oyk_genome_mutate(&next[i].g, &parent->g, &e->rng, NULL,
				      err, errsz))
			return -1;
		next[i].origin = OYK_ORIGIN_CHILD;
		next[i].lineage = parent->lineage;
		next[i].lineage.born_generation = e->next;
	}
	for (int i = children_end; i < OYK_POP_SIZE; i++) {
		if (oyk_genome_random(&next[i].g, &e->rng, 0, NULL, err, errsz))
			return -1;
		next[i].origin = OYK_ORIGIN_FRESH;
		root_lineage(&next[i], e->next);
	}
	*first_new = OYK_TOP_K;
	return OYK_POP_SIZE - OYK_TOP_K;
}

/* Evaluate in-process; 1 when abandoned by a stop request. */
static int evaluate_pool(struct evolution *e, struct oyk_member *m, int n,
			 struct oyk_traj_record *traj, char *err, size_t errsz)
{
	static _Thread_local struct oyk_pool_item it;
	int submitted = 0, collected = 0, failed = 0;
	while (collected < n) {
		if (stopping(e, 2) || failed)
			break;
		if (submitted < n && !oyk_pool_full(e->pool)) {
			oyk_pool_submit(e->pool, &m[submitted].g, &m[submitted]);
			submitted++;
			continue;
		}
		oyk_pool_collect(e->pool, &it, 1);
		struct oyk_member *dst = it.tag;
		dst->g.fitness = it.g.fitness;
		dst->g.has_fitness = 1;
		oyk_buf_free(&traj[dst - m].blob);
		traj[dst - m] = it.traj;
		collected++;
		if (it.rc == OYK_E_UNSTABLE && !failed) {
			/* a body MuJoCo cannot keep stable scores nothing:
			 * stopping would stop the run for good, as the same
			 * genome comes back on resume */
			char msg[600];
			snprintf(msg, sizeof msg, "genome %s of generation %ld: "
				 "%s: fitness 0", it.g.id, e->next, it.err);
			warn(e, msg);
			dst->g.fitness = 0.0;
		} else if (it.rc && !failed) {
			/* as through --eval-cmd, where oyk-eval gives no answer
			 * for it: the run stops, whatever the evaluator */
			snprintf(err, errsz, "genome %s of generation %ld: %s; "
				 "generation not committed", it.g.id, e->next,
				 it.err);
			failed = 1;
		}
	}
	if (collected < n) {
		/* drain what is running; the generation is abandoned */
		while (collected < submitted && oyk_pool_collect(e->pool, &it, 1)) {
			oyk_buf_free(&it.traj.blob);
			collected++;
		}
	}
	return failed ? -1 : collected < n ? 1 : 0;
}

static void warn_lines(struct evolution *e, struct oyk_buf *notes)
{
	char *line = notes->data;
	while (line && *line) {
		char *nl = strchr(line, '\n');
		if (nl)
			*nl = '\0';
		warn(e, line);
		line = nl ? nl + 1 : NULL;
	}
	oyk_buf_reset(notes);
}

/* The eval-cmd's time per try: given, none, or the default. */
static double eval_timeout(const struct evolution *e)
{
	double t = e->o->eval_timeout;
	if (t < 0)
		return 0;
	if (t > 0)
		return t;
	return fmax(OYK_EVAL_TIMEOUT, 40 * e->duration);
}

/* Evaluate through --eval-cmd: what is missing, garbled or conflicting
 * (or not answered in time) is sent again to a fresh command, up to the
 * retries, then it is an error that names the genomes. */
static int evaluate_cmd(struct evolution *e, struct oyk_member *m, int n,
			char *err, size_t errsz)
{
	struct oyk_genome *g = calloc((size_t)n, sizeof *g);
	int *answered = calloc((size_t)n, sizeof *answered);
	struct oyk_buf notes = OYK_BUF_INIT;
	int rc = -1, todo = n;
	int retries = e->o->eval_retries < 0 ? 0 : e->o->eval_retries > 0
		      ? e->o->eval_retries : OYK_EVAL_RETRIES;
	if (!g || !answered) {
		snprintf(err, errsz, "out of memory");
		goto out;
	}
	for (int i = 0; i < n; i++)
		g[i] = m[i].g;
	for (int attempt = 0; attempt <= retries && todo > 0; attempt++) {
		int got = oyk_evalcmd_run(e->o->eval_cmd, e->duration,
					  eval_timeout(e), g, n, answered,
					  &notes, e->o->stop, err, errsz);
		warn_lines(e, &notes);
		if (got < 0)
			goto out;
		todo -= got;
		if (stopping(e, 1) && todo) {
			rc = 1; /* the evaluator was interrupted too */
			goto out;
		}
		if (todo && attempt < retries) {
			char msg[160];
			snprintf(msg, sizeof msg, "eval-cmd: %d of %d genomes got "
				 "no valid answer; asking again (retry %d of %d)",
				 todo, n, attempt + 1, retries);
			warn(e, msg);
		}
	}
	if (todo) {
		int len = snprintf(err, errsz, "eval-cmd: %d of %d genomes of "
				   "generation %ld got no valid answer in %d "
				   "tr%s (", todo, n, e->next, retries + 1,
				   retries ? "ies" : "y");
		for (int i = 0, k = 0; i < n && len > 0 && (size_t)len < errsz;
		     i++)
			if (!answered[i])
				len += snprintf(err + len, errsz - (size_t)len,
						"%s%s", k++ ? " " : "", g[i].id);
		if (len > 0 && (size_t)len < errsz)
			snprintf(err + len, errsz - (size_t)len,
				 "); generation not committed");
		goto out;
	}
	for (int i = 0; i < n; i++) {
		m[i].g.fitness = g[i].fitness;
		m[i].g.has_fitness = 1;
	}
	rc = 0;
out:
	oyk_buf_free(&notes);
	free(g);
	free(answered);
	return rc;
}

static void sort_population(struct oyk_member *p)
{
	/* stable insertion sort by fitness, best first: ties keep slot
	 * order, so the result is the same on every machine */
	for (int i = 1; i < OYK_POP_SIZE; i++) {
		struct oyk_member m = p[i];
		int j = i - 1;
		while (j >= 0 && p[j].g.fitness < m.g.fitness) {
			p[j + 1] = p[j];
			j--;
		}
		p[j + 1] = m;
	}
}

static int commit(struct evolution *e, const struct oyk_member *next,
		  double best, double mean, char *err, size_t errsz)
{
	double t = oyk_clock_wall();
	if (oyk_db_begin(e->db, err, errsz))
		return -1;
	for (int i = 0; i < OYK_POP_SIZE; i++) {
		const struct oyk_member *m = &next[i];
		if (m->origin != OYK_ORIGIN_ELITE &&
		    oyk_db_genome_insert(e->db, e->run_id, &m->g, &m->lineage,
					 t, err, errsz))
			goto fail;
	}
	/* after the genomes they refer to, in the same transaction */
	for (int i = 0; i < OYK_POP_SIZE; i++)
		if (e->traj[i].blob.data &&
		    oyk_db_trajectory_insert(e->db, e->run_id, e->next,
					     next[i].g.id, &e->traj[i], err,
					     errsz))
			goto fail;
	for (int i = 0; i < OYK_POP_SIZE; i++)
		if (oyk_db_population_insert(e->db, e->run_id, e->next, i,
					     e->pop[i].g.id, e->pop[i].g.fitness,
					     e->pop[i].origin, err, errsz))
			goto fail;
	if (oyk_db_generation_insert(e->db, e->run_id, e->next, best, mean, t,
				     err, errsz) ||
	    oyk_db_checkpoint_insert(e->db, e->run_id, e->next, &e->rng, err,
				     errsz))
		goto fail;
	return oyk_db_commit(e->db, err, errsz);
fail:
	oyk_db_rollback(e->db);
	return -1;
}

static void announce(struct evolution *e, int fresh, double best, double mean)
{
	struct oyk_buf b = OYK_BUF_INIT;
	if (fresh) {
		oyk_buf_printf(&b, "{\"type\":\"fresh_injection\",\"generation\":"
			       "%ld,\"count\":%d}", e->next, fresh);
		emit(e, &b);
	}
	/* the best genome first evaluated in this generation: what a viewer
	 * should watch when no new best appeared */
	const struct oyk_member *newest = NULL;
	for (int i = 0; i < OYK_POP_SIZE && !newest; i++)
		if (e->pop[i].origin != OYK_ORIGIN_ELITE)
			newest = &e->pop[i];
	oyk_buf_reset(&b);
	oyk_buf_printf(&b, "{\"type\":\"generation_complete\",\"generation\":%ld,"
		       "\"best_fitness\":", e->next);
	oyk_buf_real(&b, best);
	oyk_buf_puts(&b, ",\"mean_fitness\":");
	oyk_buf_real(&b, mean);
	oyk_json_printf(&b, ",\"population_size\":%d,\"run_id\":%lld,"
		        "\"best_id\":%j,\"best_new_id\":%j}",
		        OYK_POP_SIZE, (long long)e->run_id, e->pop[0].g.id,
		        newest->g.id);
	emit(e, &b);
	if (!e->has_best || best > e->best) {
		oyk_buf_reset(&b);
		oyk_json_printf(&b, "{\"type\":\"new_best\",\"creature_id\":%j,"
			        "\"fitness\":", e->pop[0].g.id);
		oyk_buf_real(&b, best);
		oyk_json_printf(&b, ",\"lineage\":%j,\"generation\":%ld}",
			        e->pop[0].lineage.label, e->next);
		emit(e, &b);
		e->has_best = 1;
		e->best = best;
	}
	oyk_buf_free(&b);
}

static void clear_traj(struct evolution *e)
{
	for (int i = 0; i < OYK_POP_SIZE; i++)
		oyk_buf_free(&e->traj[i].blob);
}

/* One generation: breed, evaluate, sort, commit, announce. 1 when a stop
 * request abandoned it. */
static int generation(struct evolution *e, char *err, size_t errsz)
{
	struct oyk_member next[OYK_POP_SIZE];
	int first_new, fresh;
	double t0 = oyk_clock_mono();
	int n = breed(e, next, &first_new, &fresh, err, errsz);
	if (n < 0)
		return -1;
	clear_traj(e);
	int rc = e->o->eval_cmd
			 ? evaluate_cmd(e, next + first_new, n, err, errsz)
			 : evaluate_pool(e, next + first_new, n,
					 e->traj + first_new, err, errsz);
	if (rc) {
		clear_traj(e);
		return rc;
	}
	/* the draws are made; keep the state they leave for the checkpoint,
	 * and only then touch the population */
	struct oyk_member before[OYK_POP_SIZE];
	memcpy(before, e->pop, sizeof before);
	memcpy(e->pop, next, sizeof next);
	sort_population(e->pop);
	double best = e->pop[0].g.fitness, sum = 0;
	for (int i = 0; i < OYK_POP_SIZE; i++)
		sum += e->pop[i].g.fitness;
	double mean = sum / OYK_POP_SIZE;
	int failed = commit(e, next, best, mean, err, errsz);
	clear_traj(e);
	if (failed) {
		memcpy(e->pop, before, sizeof before);
		return -1;
	}
	announce(e, fresh, best, mean);
	e->session_gens++;
	if (e->o->progress) {
		double t1 = oyk_clock_mono();
		struct oyk_progress p = { e->run_id, e->next, e->target, best,
					  mean, t1 > t0 ? n / (t1 - t0) : 0, -1 };
		if (e->target > 0)
			p.eta_seconds = (double)(e->target - e->next - 1) *
					(t1 - e->started) / e->session_gens;
		e->o->progress(e->o->ctx, &p);
	}
	e->next++;
	return 0;
}

static int start(struct evolution *e, char *err, size_t errsz)
{
	const struct oyk_evolve_opts *o = e->o;
	struct oyk_buf b = OYK_BUF_INIT;
	uint64_t seed;
	int resumed = 0;
	if (o->resume) {
		struct oyk_run_info ri;
		if (oyk_db_run_find(e->db, o->resume_run, &ri, err, errsz))
			return -1;
		e->run_id = ri.run_id;
		seed = ri.seed;
		e->duration = ri.duration;
		e->density = ri.density;
		e->target = o->generations ? o->generations : ri.target;
		if (o->density > 0 && o->density != ri.density) {
			char a[32], c[32];
			snprintf(err, errsz, "run %lld was made with --density "
				 "%s, not %s: a resumed run keeps its own",
				 (long long)e->run_id, oyk_fmt_real(a, ri.density),
				 oyk_fmt_real(c, o->density));
			return -1;
		}
		if (o->duration > 0 && o->duration != ri.duration) {
			char a[32], c[32];
			snprintf(err, errsz, "run %lld was made with --duration "
				 "%s, not %s: a resumed run keeps its own",
				 (long long)e->run_id, oyk_fmt_real(a, ri.duration),
				 oyk_fmt_real(c, o->duration));
			return -1;
		}
		if (o->generations && o->generations <= ri.last_generation) {
			snprintf(err, errsz, "run %lld already has %ld generations, "
				 "more than --generations %ld", (long long)e->run_id,
				 ri.last_generation + 1, o->generations);
			return -1;
		}
		if (o->generations && o->generations != ri.target &&
		    oyk_db_set_target(e->db, e->run_id, o->generations, err,
				      errsz))
			return -1;
		if (ri.last_generation >= 0) {
			if (oyk_db_population_load(e->db, e->run_id,
						   ri.last_generation, e->pop,
						   OYK_POP_SIZE, &e->rng, err,
						   errsz))
				return -1;
			e->next = ri.last_generation + 1;
			e->has_best = ri.has_best;
			e->best = ri.best;
		} else {
			oyk_rng_seed(&e->rng, seed);
		}
		resumed = 1;
		if (e->target > 0 && e->next >= e->target) {
			char msg[128];
			snprintf(msg, sizeof msg, "run %lld already has its %ld "
				 "generations; --generations N makes it longer",
				 (long long)e->run_id, e->target);
			warn(e, msg);
		}
	} else {
		if (o->seeded) {
			seed = o->seed;
		} else {
			struct oyk_rng os;
			if (oyk_rng_seed_os(&os, err, errsz))
				return -1;
			/* 53 bits: a seed every JSON reader (JavaScript's
			 * numbers, jq, jansson's int64) reads back exactly
			 * from run_started and /api/runs, to be given again */
			seed = oyk_rng_u64(&os) >> (64 - 53);
		}
		e->target = o->generations;
		e->duration = o->duration > 0 ? o->duration : OYK_EVAL_DURATION;
		e->density = o->density > 0 ? o->density : OYK_DENSITY;
		e->run_id = oyk_db_run_create(e->db, seed, e->target, e->duration,
					      e->density, oyk_clock_wall(), err,
					      errsz);
		if (e->run_id < 0)
			return -1;
		oyk_rng_seed(&e->rng, seed);
	}
	oyk_buf_printf(&b, "{\"type\":\"run_started\",\"run_id\":%lld,"
		       "\"seed\":%llu,\"resumed\":%s,\"generation\":%ld}",
		       (long long)e->run_id, (unsigned long long)seed,
		       resumed ? "true" : "false", e->next);
	emit(e, &b);
	oyk_buf_free(&b);
	return 0;
}

int oyk_evolve(const struct oyk_evolve_opts *o, char *err, size_t errsz)
{
	static struct evolution e; /* large; one evolution per process */
	memset(&e, 0, sizeof e);
	e.o = o;
	e.started = oyk_clock_mono();
	e.db = oyk_db_open(o->db_path, 0, err, errsz);
	if (!e.db)
		return -1;
	int rc = start(&e, err, errsz);
	if (rc == 0 && o->record_hz && o->eval_cmd)
		rc = oyk_errf(err, errsz, "trajectories are recorded by the "
			      "built-in evaluation, not through an eval command");
	if (rc == 0 && o->record_hz > OYK_TRAJ_MAX_HZ)
		rc = oyk_errf(err, errsz, "a trajectory rate of %d Hz is above "
			      "%d", o->record_hz, OYK_TRAJ_MAX_HZ);
	if (rc == 0 && o->eval_cmd) {
		/* an outside evaluator (oyk-eval by default) evaluates with
		 * the run's physics: its --density default comes from here,
		 * as --duration's comes from OYK_EVAL_DURATION */
		char d[32];
		setenv("OYK_EVAL_DENSITY", oyk_fmt_real(d, e.density), 1);
	}
	if (rc == 0 && !o->eval_cmd) {
		struct oyk_eval_opts eo = { e.duration, 0, NULL, NULL,
					    e.density, 0 };
		e.pool = oyk_pool_new(o->jobs, &eo, err, errsz);
		if (!e.pool)
			rc = -1;
		else
			oyk_pool_record(e.pool, o->record_hz);
	}
	while (rc == 0 && (e.target <= 0 || e.next < e.target) &&
	       !stopping(&e, 1) && !e.event_failed) {
		rc = generation(&e, err, errsz);
		if (rc == 1) {
			char msg[96];
			snprintf(msg, sizeof msg, "stopped: generation %ld "
				 "abandoned", e.next);
			warn(&e, msg);
			rc = 0;
			break;
		}
	}
	oyk_pool_free(e.pool);
	oyk_db_close(e.db);
	return rc;
}
