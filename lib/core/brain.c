/* brain — the controller: a 16-unit tanh MLP from sensors to motors. */
#include <math.h>
#include <string.h>

#include "core/coreint.h"

void oyk_brain_act(const struct oyk_genome *g, const double *obs,
		   double *ctrl)
{
	int in = oyk_genome_inputs(g), nj = oyk_genome_joints(g);
	double h[OYK_HIDDEN];
	for (int j = 0; j < OYK_HIDDEN; j++) {
		double a = g->b0[j];
		for (int i = 0; i < in; i++)
			a += g->w0[j][i] * obs[i];
		h[j] = tanh(a);
	}
	for (int o = 0; o < nj; o++) {
		double a = g->b1[o];
		for (int j = 0; j < OYK_HIDDEN; j++)
			a += g->w1[o][j] * h[j];
		ctrl[o] = tanh(a);
	}
}

void oyk_brain_init(struct oyk_genome *g, struct oyk_rng *r)
{
	int in = oyk_genome_inputs(g), nj = oyk_genome_joints(g);
	memset(g->w0, 0, sizeof g->w0);
	memset(g->w1, 0, sizeof g->w1);
	memset(g->b0, 0, sizeof g->b0);
	memset(g->b1, 0, sizeof g->b1);
	double s0 = 1.0 / sqrt((double)in), s1 = 1.0 / sqrt((double)OYK_HIDDEN);
	for (int h = 0; h < OYK_HIDDEN; h++)
		for (int i = 0; i < in; i++)
			g->w0[h][i] = oyk_rng_normal(r) * s0;
	for (int o = 0; o < nj; o++)
		for (int h = 0; h < OYK_HIDDEN; h++)
			g->w1[o][h] = oyk_rng_normal(r) * s1;
	for (int h = 0; h < OYK_HIDDEN; h++)
		g->b0[h] = oyk_rng_normal(r) * s0;
	for (int o = 0; o < nj; o++)
		g->b1[o] = oyk_rng_normal(r) * s1;
}
