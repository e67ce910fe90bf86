/* eval — one evaluation by the pinned fitness rule, with an observer for
 * frames (and, later, trajectories). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "core/core.h"

struct oyk_evaluator {
	struct oyk_buf xml;
};

struct oyk_evaluator *oyk_evaluator_new(void)
{
	return calloc(1, sizeof(struct oyk_evaluator));
}

void oyk_evaluator_free(struct oyk_evaluator *ev)
{
	if (!ev)
		return;
	oyk_buf_free(&ev->xml);
	free(ev);
}

struct run {
	const struct oyk_genome *g;
	const struct oyk_eval_opts *o;
	const mjModel *m;
	mjData *d;
	long steps;
	struct oyk_eval_result *res;
	char *err;
	size_t errsz;
	long sustain_steps;
};

static int observe(struct run *r, long step, double fitness_so_far, int final)
{
	struct oyk_eval_sample s = { step, step * r->m->opt.timestep,
				     fitness_so_far, final, r->m, r->d };
	if (r->o->observe(r->o->ctx, &s)) {
		snprintf(r->err, r->errsz, "stopped by observer");
		return -1;
	}
	return 0;
}

/* The same simulation on past the evaluation: to the evaluation's end
 * first when the fall rule stopped it early, then to sustain_steps; the
 * distance is measured from where the root was at the evaluation's end. */
static int sustain(struct run *r, long step)
{
	const mjModel *m = r->m;
	mjData *d = r->d;
	double x0 = 0, y0 = 0;
	for (;;) {
		if (step == r->steps) {
			x0 = d->qpos[0];
			y0 = d->qpos[1];
		}
		if (step >= r->sustain_steps)
			break;
		oyk_brain_act(r->g, d->sensordata, d->ctrl);
		mj_step(m, d);
		step++;
		if (oyk_sim_unstable(d)) {
			/* the fitness stands; the creature did not keep going */
			r->res->has_sustained = 1;
			r->res->sustained_distance = 0.0;
			return 0;
		}
	}
	r->res->has_sustained = 1;
	r->res->sustained_distance = hypot(d->qpos[0] - x0, d->qpos[1] - y0);
	return 0;
}

static int run_fn(void *ctx)
{
	struct run *r = ctx;
	const mjModel *m = r->m;
	mjData *d = r->d;
	const struct oyk_genome *g = r->g;
	int observing = r->o->observe != NULL;
	long per_sec = lround(1.0 / m->opt.timestep);
	long hz = r->o->sample_hz > 0 ? r->o->sample_hz : OYK_FRAME_HZ;
	long k = 0, next = 0; /* sample k falls on step ceil(k·per_sec/hz) */

	mj_resetData(m, d);
	mj_forward(m, d);
	double x0 = d->qpos[0], x = x0;
	int fell = 0;
	long step = 0;
	if (observing) {
		if (observe(r, 0, 0.0, r->steps == 0))
			return -1;
		k = 1;
		next = (k * per_sec + hz - 1) / hz;
	}
	while (step < r->steps) {
		oyk_brain_act(g, d->sensordata, d->ctrl);
		mj_step(m, d);
		step++;
		const char *bad = oyk_sim_unstable(d);
		if (bad) {
			return oyk_errk(r->err, r->errsz, OYK_E_UNSTABLE,
					"simulation unstable at t=%.3f s (%s)",
					step * m->opt.timestep, bad);
		}
		x = d->qpos[0];
		if (d->qpos[2] < OYK_EARLY_TERM_Z) {
			fell = 1;
			break;
		}
		if (observing && step == next && step < r->steps) {
			double so_far = x - x0 > 0 ? x - x0 : 0.0;
			if (observe(r, step, so_far, 0))
				return -1;
			k++;
			next = (k * per_sec + hz - 1) / hz;
		}
	}
	double gain = x - x0;
	if (fell)
		gain *= OYK_EARLY_TERM_PENALTY;
	r->res->fitness = gain > 0 ? gain : 0.0;
	r->res->steps = step;
	r->res->fell = fell;
	if (observing && step > 0 && observe(r, step, r->res->fitness, 1))
		return -1;
	if (r->sustain_steps > r->steps && !observing)
		return sustain(r, step);
	return 0;
}

int oyk_eval_run(struct oyk_evaluator *ev, const struct oyk_genome *g,
		 const struct oyk_eval_opts *opts, struct oyk_eval_result *res,
		 char *err, size_t errsz)
{
	static const struct oyk_eval_opts defaults = { 0, 0, NULL, NULL, 0, 0 };
	const struct oyk_eval_opts *o = opts ? opts : &defaults;
	double duration = o->duration > 0 ? o->duration : OYK_EVAL_DURATION;
	if (errsz)
		err[0] = '\0';

	oyk_buf_reset(&ev->xml);
	oyk_mjcf_creature(&ev->xml, g, o->density);
	mjModel *m = oyk_sim_compile(ev->xml.data, ev->xml.len, err, errsz);
	if (!m)
		return OYK_E_MUJOCO;
	int nj = oyk_genome_joints(g);
	if (m->nu != nj || m->nsensordata != nj + 3) {
		snprintf(err, errsz, "model has %d actuators and %d sensor "
			 "values, expected %d and %d", m->nu, m->nsensordata,
			 nj, nj + 3);
		mj_deleteModel(m);
		return OYK_E_MUJOCO;
	}
	mjData *d = mj_makeData(m);
	if (!d) {
		snprintf(err, errsz, "mujoco cannot allocate the model's data");
		mj_deleteModel(m);
		return -1;
	}
	memset(res, 0, sizeof *res);
	struct run r = { g, o, m, d, lround(duration / m->opt.timestep), res,
			 err, errsz,
			 o->sustain > duration ? lround(o->sustain / m->opt.timestep)
					       : 0 };
	char gerr[300] = "";
	int rc = oyk_sim_guard(run_fn, &r, gerr, sizeof gerr);
	if (rc && gerr[0]) /* MuJoCo gave up (mju_error) */
		rc = oyk_errk(err, errsz, OYK_E_MUJOCO, "%s", gerr);
	mj_deleteData(d);
	mj_deleteModel(m);
	return rc;
}

