/* curves — a run's course, generation by generation: best and mean
 * fitness and the lineages still alive, with the run's seed and settings;
 * and the figure of up to OYK_CURVES_MAX runs overlaid as SVG (oyk-export
 * --plot generations; /runs draws the same from /api/generations). */
#include <math.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "record/record.h"

void oyk_curve_free(struct oyk_curve *c)
{
	free(c->gen);
	free(c->best);
	free(c->mean);
	free(c->alive);
	memset(c, 0, sizeof *c);
}

static int failed(sqlite3 *h, char *err, size_t errsz)
{
	return oyk_db_sql_error(h, "cannot read the record", err, errsz);
}

int oyk_curve_load(struct oyk_db *db, int64_t run, struct oyk_curve *c,
		   char *err, size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	memset(c, 0, sizeof *c);
	c->run_id = run;
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, "SELECT r.seed, r.started_at, "
			       "s.generations_target, coalesce(s.eval_duration, "
			       "15), coalesce(s.density, " OYK_DENSITY_LEGACY_SQL
			       ") FROM runs r LEFT JOIN run_settings s ON "
			       "s.run_id = r.id WHERE r.id = ?", -1, &st,
			       NULL) != SQLITE_OK)
		return failed(h, err, errsz);
	sqlite3_bind_int64(st, 1, run);
	int rc = sqlite3_step(st);
	if (rc == SQLITE_ROW) {
		c->seed = sqlite3_column_int64(st, 0);
		c->started_at = sqlite3_column_double(st, 1);
		c->target = sqlite3_column_type(st, 2) == SQLITE_NULL
				    ? -1 : (long)sqlite3_column_int64(st, 2);
		c->duration = sqlite3_column_double(st, 3);
		c->density = sqlite3_column_double(st, 4);
	}
	sqlite3_finalize(st);
	if (rc == SQLITE_DONE)
		return oyk_errk(err, errsz, OYK_E_NOT_FOUND, "no run %lld",
				(long long)run);
	if (rc != SQLITE_ROW)
		return failed(h, err, errsz);
	if (sqlite3_prepare_v2(h, "SELECT g.generation, g.best_fitness, "
			       "g.mean_fitness, " OYK_LINEAGES_ALIVE_SQL
			       " FROM generations g WHERE g.run_id = ? ORDER "
			       "BY g.generation", -1, &st, NULL) != SQLITE_OK)
		return failed(h, err, errsz);
	sqlite3_bind_int64(st, 1, run);
	long cap = 0;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		if (c->n == cap) {
			cap = cap ? 2 * cap : 256;
			long *g = realloc(c->gen, cap * sizeof *g);
			if (g)
				c->gen = g;
			double *b = realloc(c->best, cap * sizeof *b);
			if (b)
				c->best = b;
			double *m = realloc(c->mean, cap * sizeof *m);
			if (m)
				c->mean = m;
			long *a = realloc(c->alive, cap * sizeof *a);
			if (a)
				c->alive = a;
			if (!g || !b || !m || !a) {
				sqlite3_finalize(st);
				oyk_curve_free(c);
				return oyk_errf(err, errsz, "out of memory");
			}
		}
		c->gen[c->n] = (long)sqlite3_column_int64(st, 0);
		c->best[c->n] = sqlite3_column_double(st, 1);
		c->mean[c->n] = sqlite3_column_double(st, 2);
		c->alive[c->n] = (long)sqlite3_column_int64(st, 3);
		c->n++;
	}
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE) {
		oyk_curve_free(c);
		return failed(h, err, errsz);
	}
	return 0;
}

int oyk_curves_runs(struct oyk_db *db, int64_t *runs, int max, char *err,
		    size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	sqlite3_stmt *st;
	/* the newest max, oldest first */
	if (sqlite3_prepare_v2(h, "SELECT id FROM (SELECT id FROM runs ORDER BY "
			       "id DESC LIMIT ?) ORDER BY id", -1, &st,
			       NULL) != SQLITE_OK)
		return failed(h, err, errsz);
	sqlite3_bind_int(st, 1, max);
	int n = 0, rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW && n < max)
		runs[n++] = sqlite3_column_int64(st, 0);
	sqlite3_finalize(st);
	if (rc != SQLITE_DONE && rc != SQLITE_ROW)
		return failed(h, err, errsz);
	return n;
}

/* ---- the figure ---- */

#define W 960
#define H 620
#define LEFT 70
#define RIGHT 30
#define TOP1 60  /* fitness panel */
#define H1 330
#define TOP2 450 /* lineages panel */
#define H2 120

static const char *const colour[OYK_CURVES_MAX] = { "#1f6feb", "#d9480f",
						     "#2b8a3e", "#862e9c" };

/* A round step for an axis of span v in about n ticks: 1, 2 or 5 × 10^k. */
static double tick_step(double v, int n)
{
	if (!(v > 0))
		return 1;
	double raw = v / n, p = pow(10, floor(log10(raw)));
	double f = raw / p;
	return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * p;
}

static void axis(struct oyk_buf *b, int top, int h, double ymax, double ystep,
		 long xmax, double xstep, const char *ylabel, int xlabels)
{
	oyk_buf_printf(b, "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" "
		       "fill=\"#fbfbfc\" stroke=\"#c8ccd2\"/>\n", LEFT, top,
		       W - LEFT - RIGHT, h);
	for (double y = 0; y <= ymax + 1e-9; y += ystep) {
		double py = top + h - y / ymax * h;
		oyk_buf_printf(b, "<line x1=\"%d\" x2=\"%d\" y1=\"%.1f\" y2=\"%.1f\" "
			       "stroke=\"#e6e8eb\"/><text x=\"%d\" y=\"%.1f\" "
			       "text-anchor=\"end\">%g</text>\n", LEFT, W - RIGHT,
			       py, py, LEFT - 6, py + 4, y);
	}
	for (double x = 0; x <= xmax + 1e-9; x += xstep) {
		double px = LEFT + x / (xmax ? xmax : 1) * (W - LEFT - RIGHT);
		oyk_buf_printf(b, "<line x1=\"%.1f\" x2=\"%.1f\" y1=\"%d\" y2=\"%d\" "
			       "stroke=\"#c8ccd2\"/>", px, px, top + h, top + h + 4);
		if (xlabels)
			oyk_buf_printf(b, "<text x=\"%.1f\" y=\"%d\" text-anchor="
				       "\"middle\">%g</text>", px, top + h + 18, x);
		oyk_buf_puts(b, "\n");
	}
	oyk_buf_printf(b, "<text x=\"%d\" y=\"%d\" transform=\"rotate(-90 %d %d)\" "
		       "text-anchor=\"middle\">%s</text>\n", 18, top + h / 2, 18,
		       top + h / 2, ylabel);
}

static void polyline(struct oyk_buf *b, const struct oyk_curve *c,
		     const double *v, const long *lv, int top, int h,
		     double ymax, long xmax, const char *col, const char *dash,
		     const char *what)
{
	oyk_buf_printf(b, "<polyline class=\"%s\" data-run=\"%lld\" fill=\"none\" "
		       "stroke=\"%s\" stroke-width=\"%s\"%s%s%s points=\"", what,
		       (long long)c->run_id, col, dash ? "1.5" : "2",
		       dash ? " stroke-dasharray=\"" : "", dash ? dash : "",
		       dash ? "\"" : "");
	for (long i = 0; i < c->n; i++) {
		double y = v ? v[i] : (double)lv[i];
		double px = LEFT + (double)c->gen[i] / (xmax ? xmax : 1) *
					   (W - LEFT - RIGHT);
		double py = top + h - (y < 0 ? 0 : y) / ymax * h;
		oyk_buf_printf(b, "%s%.1f,%.1f", i ? " " : "", px, py);
	}
	oyk_buf_puts(b, "\"/>\n");
}

static void text_escaped(struct oyk_buf *b, const char *s)
{
	for (; *s; s++) {
		if (*s == '<')
			oyk_buf_puts(b, "&lt;");
		else if (*s == '&')
			oyk_buf_puts(b, "&amp;");
		else if (*s == '>')
			oyk_buf_puts(b, "&gt;");
		else
			oyk_buf_append(b, s, 1);
	}
}

void oyk_curves_svg(const struct oyk_curve *c, int n, const char *title,
		    struct oyk_buf *b)
{
	if (n > OYK_CURVES_MAX)
		n = OYK_CURVES_MAX;
	long xmax = 1;
	double fmax = 0;
	long amax = 1;
	for (int r = 0; r < n; r++)
		for (long i = 0; i < c[r].n; i++) {
			xmax = c[r].gen[i] > xmax ? c[r].gen[i] : xmax;
			fmax = c[r].best[i] > fmax ? c[r].best[i] : fmax;
			amax = c[r].alive[i] > amax ? c[r].alive[i] : amax;
		}
	double fstep = tick_step(fmax > 0 ? fmax : 1, 5);
	double ftop = fstep * ceil((fmax > 0 ? fmax : 1) / fstep);
	double astep = tick_step((double)amax, 3);
	double atop = astep * ceil((double)amax / astep);
	double xstep = tick_step((double)xmax, 8);
	oyk_buf_printf(b, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
		       "<!-- made by oyk-export %s, the figure of its plot "
		       "of generations -->\n"
		       "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" "
		       "height=\"%d\" viewBox=\"0 0 %d %d\" font-family=\""
		       "sans-serif\" font-size=\"12\" fill=\"#24292f\">\n"
		       "<rect width=\"%d\" height=\"%d\" fill=\"#ffffff\"/>\n",
		       OYK_VERSION, W, H, W, H, W, H);
	oyk_buf_printf(b, "<text x=\"%d\" y=\"26\" font-size=\"16\" "
		       "font-weight=\"bold\">", LEFT);
	text_escaped(b, title && *title ? title : "Fitness by generation");
	oyk_buf_puts(b, "</text>\n");
	axis(b, TOP1, H1, ftop, fstep, xmax, xstep, "fitness (m)", 0);
	axis(b, TOP2, H2, atop, astep, xmax, xstep, "lineages alive", 1);
	oyk_buf_printf(b, "<text x=\"%d\" y=\"%d\" text-anchor=\"middle\">"
		       "generation</text>\n", (LEFT + W - RIGHT) / 2, H - 12);
	for (int r = 0; r < n; r++) {
		const char *col = colour[r];
		polyline(b, &c[r], c[r].mean, NULL, TOP1, H1, ftop, xmax, col,
			 "5 4", "mean");
		polyline(b, &c[r], c[r].best, NULL, TOP1, H1, ftop, xmax, col,
			 NULL, "best");
		polyline(b, &c[r], NULL, c[r].alive, TOP2, H2, atop, xmax, col,
			 NULL, "alive");
		/* the legend: run, seed, settings, its final best */
		int lx = LEFT + 12, ly = TOP1 + 20 + 18 * r;
		oyk_buf_printf(b, "<line x1=\"%d\" x2=\"%d\" y1=\"%d\" y2=\"%d\" "
			       "stroke=\"%s\" stroke-width=\"2\"/><text x=\"%d\" "
			       "y=\"%d\">run %lld · seed %lld · %g s · %g kg/m³ · "
			       "best %.3f m</text>\n", lx, lx + 22, ly - 4, ly - 4,
			       col, lx + 28, ly, (long long)c[r].run_id,
			       (long long)c[r].seed, c[r].duration, c[r].density,
			       c[r].n ? c[r].best[c[r].n - 1] : 0.0);
	}
	int ly = TOP1 + 20 + 18 * n;
	oyk_buf_printf(b, "<text x=\"%d\" y=\"%d\" fill=\"#57606a\">solid: best, "
		       "dashed: mean</text>\n</svg>\n", LEFT + 12, ly);
}
