/* mjcf — the MJCF text of a creature, or of a world of creatures, exactly
 * as oyk(7) PHYSICS pins it. oyk-mjcf prints these bytes and oyk-eval compiles
 * the same bytes, so what a user inspects is what is simulated. */
#include <math.h>
#include <string.h>

#include "core/core.h"

void oyk_pose_random(struct oyk_pose *p, struct oyk_rng *r)
{
	p->x = OYK_SPAWN_RANGE * (2.0 * oyk_rng_uniform(r) - 1.0);
	p->y = OYK_SPAWN_RANGE * (2.0 * oyk_rng_uniform(r) - 1.0);
	p->yaw = 2.0 * M_PI * oyk_rng_uniform(r);
}

double oyk_spawn_z(const struct oyk_genome *g)
{
	double z = OYK_SPAWN_CLEARANCE;
	for (int k = 0; k < g->n_segments; k++)
		z += g->seg[k].size[2];
	return z;
}

static void reals(struct oyk_buf *b, const double *v, int n)
{
	for (int i = 0; i < n; i++) {
		char t[32];
		oyk_fmt_real(t, v[i]);
		/* MJCF needs no ".0"; strip it for readability */
		size_t len = strlen(t);
		if (len > 2 && !strcmp(t + len - 2, ".0"))
			t[len - 2] = '\0';
		oyk_buf_printf(b, "%s%s", i ? " " : "", t);
	}
}

static void indent(struct oyk_buf *b, int depth)
{
	for (int i = 0; i < depth; i++)
		oyk_buf_puts(b, "  ");
}

/* The body tree: seg_0 at the spawn pose with a free joint, each further
 * segment nested in its parent, placed so its -X face meets the parent's
 * +X face, hinged at that face. */
static void bodies(struct oyk_buf *b, const struct oyk_genome *g,
		   const char *pfx, const struct oyk_pose *pose, double density)
{
	/* on every geom rather than in <default>: the creatures of a world
	 * may come from runs of different physics */
	double rho = density > 0 ? density : OYK_DENSITY;
	int n = g->n_segments;
	for (int k = 0; k < n; k++) {
		const struct oyk_segment *s = &g->seg[k];
		indent(b, 2 + k);
		if (k == 0) {
			double pos[3] = { pose ? pose->x : 0.0,
					  pose ? pose->y : 0.0, oyk_spawn_z(g) };
			oyk_buf_printf(b, "<body name=\"%sseg_0\" pos=\"", pfx);
			reals(b, pos, 3);
			oyk_buf_puts(b, "\"");
			if (pose && pose->yaw != 0.0) {
				double q[4] = { cos(pose->yaw / 2), 0.0, 0.0,
						sin(pose->yaw / 2) };
				oyk_buf_puts(b, " quat=\"");
				reals(b, q, 4);
				oyk_buf_puts(b, "\"");
			}
			oyk_buf_puts(b, ">\n");
			indent(b, 3);
			oyk_buf_printf(b, "<freejoint name=\"%sroot\"/>\n", pfx);
		} else {
			double pos[3] = { g->seg[k - 1].size[0] + s->size[0],
					  0.0, 0.0 };
			double jpos[3] = { -s->size[0], 0.0, 0.0 };
			double axis[3] = { 0.0, 0.0, 0.0 };
			axis[s->axis] = 1.0;
			oyk_buf_printf(b, "<body name=\"%sseg_%d\" pos=\"", pfx,
				       k);
			reals(b, pos, 3);
			oyk_buf_puts(b, "\">\n");
			indent(b, 3 + k);
			oyk_buf_printf(b, "<joint name=\"%sjoint_%d\" "
					  "type=\"hinge\" pos=\"", pfx, k);
			reals(b, jpos, 3);
			oyk_buf_puts(b, "\" axis=\"");
			reals(b, axis, 3);
			oyk_buf_puts(b, "\" limited=\"true\" "
					  "range=\"-1.57 1.57\"/>\n");
		}
		indent(b, 3 + k);
		oyk_buf_printf(b, "<geom name=\"%sgeom_%d\" type=\"box\" "
				  "size=\"", pfx, k);
		reals(b, s->size, 3);
		oyk_buf_puts(b, "\" density=\"");
		reals(b, &rho, 1);
		oyk_buf_puts(b, "\"/>\n");
	}
	for (int k = n - 1; k >= 0; k--) {
		indent(b, 2 + k);
		oyk_buf_puts(b, "</body>\n");
	}
}

static void actuators(struct oyk_buf *b, const struct oyk_genome *g,
		      const char *pfx)
{
	for (int k = 1; k < g->n_segments; k++)
		oyk_buf_printf(b, "    <motor name=\"%smotor_%d\" "
				  "joint=\"%sjoint_%d\" gear=\"8\" "
				  "ctrllimited=\"true\" ctrlrange=\"-1 1\"/>\n",
			       pfx, k, pfx, k);
}

static void sensors(struct oyk_buf *b, const struct oyk_genome *g,
		    const char *pfx)
{
	for (int k = 1; k < g->n_segments; k++)
		oyk_buf_printf(b, "    <jointpos name=\"%sjointpos_%d\" "
				  "joint=\"%sjoint_%d\"/>\n", pfx, k, pfx, k);
	oyk_buf_printf(b, "    <framelinvel name=\"%sroot_linvel\" "
			  "objtype=\"body\" objname=\"%sseg_0\"/>\n", pfx, pfx);
}

static void model(struct oyk_buf *b, const struct oyk_genome *g,
		  const struct oyk_pose *poses, const double *density, int n,
		  int world)
{
	oyk_buf_printf(b, "<mujoco model=\"%s\">\n"
			  "  <compiler angle=\"radian\"/>\n"
			  "  <option timestep=\"0.002\"/>\n",
		       world ? "oyk-world" : "oyk-creature");
	/* MuJoCo 2.2 preallocates contacts and constraint rows (100 and
	 * 500 by default) and sizes mjData by them, quadratically: 13 MB a
	 * creature. 60 contacts (4 rows each, plus 5 joint limits) are four
	 * times the most seen in hundreds of random and mutated creatures.
	 * Should a creature ever touch more, MuJoCo drops the excess
	 * (mjWARN_CONTACTFULL), the same way on every run. */
	if (!world) {
		oyk_buf_printf(b, "  <size nconmax=\"%d\" njmax=\"%d\"/>\n",
			       OYK_MJCF_CONTACTS, OYK_MJCF_ROWS);
	} else {
		/* A world pools its budget, and is rebuilt on every despawn:
		 * at 250 rows a creature, ten of them take 200 ms and 90 MB
		 * to allocate (efc_AR is rows², and MuJoCo's default stack
		 * grows with it). Ten creatures flailing together used at
		 * most 24 rows and 6 contacts each; 60 and 15 leave room.
		 * The stack holds the Newton solver's nv² matrices (5.1·nv²
		 * used at most in worlds of 3 to 32 creatures). */
		long nv = 0;
		for (int i = 0; i < n; i++)
			nv += 6 + oyk_genome_joints(&g[i]);
		oyk_buf_printf(b, "  <size nconmax=\"%d\" njmax=\"%d\" "
				  "nstack=\"%ld\"/>\n",
			       OYK_WORLD_CONTACTS * n, OYK_WORLD_ROWS * n,
			       12 * nv * nv + 40L * OYK_WORLD_ROWS * n + 10000);
	}
	oyk_buf_printf(b, "  <worldbody>\n"
			  "    <geom name=\"floor\" type=\"plane\" "
			  "size=\"%s\"/>\n",
		       world ? "15 15 0.05" : "0 0 0.05");
	for (int i = 0; i < n; i++) {
		char p[16] = "";
		if (world)
			snprintf(p, sizeof p, "c%d_", i);
		bodies(b, &g[i], p, world ? &poses[i] : NULL,
		       density ? density[i] : 0.0);
	}
	oyk_buf_puts(b, "  </worldbody>\n  <actuator>\n");
	for (int i = 0; i < n; i++) {
		char p[16] = "";
		if (world)
			snprintf(p, sizeof p, "c%d_", i);
		actuators(b, &g[i], p);
	}
	oyk_buf_puts(b, "  </actuator>\n  <sensor>\n");
	for (int i = 0; i < n; i++) {
		char p[16] = "";
		if (world)
			snprintf(p, sizeof p, "c%d_", i);
		sensors(b, &g[i], p);
	}
	oyk_buf_puts(b, "  </sensor>\n</mujoco>\n");
}

void oyk_mjcf_creature(struct oyk_buf *b, const struct oyk_genome *g,
		       double density)
{
	model(b, g, NULL, &density, 1, 0);
}

void oyk_mjcf_world(struct oyk_buf *b, const struct oyk_genome *g,
		    const struct oyk_pose *poses, const double *density, int n)
{
	model(b, g, poses, density, n, 1);
}
