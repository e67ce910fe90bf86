/* brain — the controller: a 16-unit tanh MLP from sensors to motors. */
#include <math.h>

#include "core/core.h"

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
