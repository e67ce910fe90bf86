/* render — one genome's pinned evaluation drawn by MuJoCo's own renderer
 * (mjv_/mjr_) into an offscreen OpenGL context, and the frames piped to
 * an encoder (Debian's ffmpeg).
 *
 * The frames come from the evaluation itself (oyk_eval_run's observer), so
 * what is drawn is the physics oyk-eval scores, step for step, and the last
 * frame's fitness is its fitness. The renderer reads a copy of each state:
 * mjv_updateScene takes a non-const mjData, and the evaluation's must stay
 * untouched.
 *
 * The GL context is EGL on Mesa's surfaceless platform (no window, no
 * display; llvmpipe when there is no GPU). libEGL is opened at run time,
 * so a machine without it gets a clear error rather than a tool that does
 * not start; MuJoCo's own loader then finds the GL functions through it. */
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <spawn.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <mujoco/mujoco.h>

#include "core/core.h"

extern char **environ;

/* ---- the GL context ---- */

struct egl {
	void *lib;
	EGLDisplay dpy;
	EGLContext ctx;
	PFNEGLGETPROCADDRESSPROC GetProcAddress;
	EGLBoolean (*Initialize)(EGLDisplay, EGLint *, EGLint *);
	EGLBoolean (*Terminate)(EGLDisplay);
	EGLBoolean (*BindAPI)(EGLenum);
	EGLBoolean (*ChooseConfig)(EGLDisplay, const EGLint *, EGLConfig *,
				   EGLint, EGLint *);
	EGLContext (*CreateContext)(EGLDisplay, EGLConfig, EGLContext,
				    const EGLint *);
	EGLBoolean (*DestroyContext)(EGLDisplay, EGLContext);
	EGLBoolean (*MakeCurrent)(EGLDisplay, EGLSurface, EGLSurface,
				  EGLContext);
	EGLint (*GetError)(void);
	const char *(*QueryString)(EGLDisplay, EGLint);
};

struct oyk_renderer {
	struct egl egl;
	struct oyk_evaluator *ev;
	int width, height;
	int have_context; /* mjr context made */
	mjrContext con;
	mjvScene scn;
	int have_scene;
	mjModel *vis;  /* the model's copy the renderer is made from */
	mjData *copy;  /* the state being drawn */
	unsigned char *rgb, *row;
	size_t frame_bytes;
};

static int egl_fail(struct oyk_renderer *r, const char *what, char *err,
		    size_t errsz)
{
	EGLint e = r->egl.GetError ? r->egl.GetError() : 0;
	snprintf(err, errsz, "no gl context: %s (egl error 0x%x); oyk-render "
		 "needs Mesa's EGL (Debian: libegl1, libegl-mesa0, "
		 "libgl1-mesa-dri)", what, (unsigned)e);
	return -1;
}

static int egl_open(struct oyk_renderer *r, char *err, size_t errsz)
{
	struct egl *e = &r->egl;
	/* global, so that MuJoCo's loader finds eglGetProcAddress */
	e->lib = dlopen("libEGL.so.1", RTLD_NOW | RTLD_GLOBAL);
	if (!e->lib) {
		snprintf(err, errsz, "no gl context: cannot load libEGL.so.1 "
			 "(Debian: libegl1, libegl-mesa0, libgl1-mesa-dri)");
		return -1;
	}
#define SYM(f, n) \
	if (!(*(void **)&e->f = dlsym(e->lib, n))) { \
		snprintf(err, errsz, "no gl context: libEGL lacks " n); \
		return -1; \
	}
	SYM(GetProcAddress, "eglGetProcAddress");
	SYM(Initialize, "eglInitialize");
	SYM(Terminate, "eglTerminate");
	SYM(BindAPI, "eglBindAPI");
	SYM(ChooseConfig, "eglChooseConfig");
	SYM(CreateContext, "eglCreateContext");
	SYM(DestroyContext, "eglDestroyContext");
	SYM(MakeCurrent, "eglMakeCurrent");
	SYM(GetError, "eglGetError");
	SYM(QueryString, "eglQueryString");
#undef SYM
	PFNEGLGETPLATFORMDISPLAYEXTPROC get_platform_display =
		(PFNEGLGETPLATFORMDISPLAYEXTPROC)e->GetProcAddress(
			"eglGetPlatformDisplayEXT");
	if (!get_platform_display)
		return egl_fail(r, "no eglGetPlatformDisplayEXT", err, errsz);
	e->dpy = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA,
				      EGL_DEFAULT_DISPLAY, NULL);
	if (e->dpy == EGL_NO_DISPLAY)
		return egl_fail(r, "no surfaceless display", err, errsz);
	EGLint major, minor;
	if (!e->Initialize(e->dpy, &major, &minor)) {
		e->dpy = EGL_NO_DISPLAY;
		return egl_fail(r, "cannot initialise the surfaceless display",
				err, errsz);
	}
	if (!e->BindAPI(EGL_OPENGL_API))
		return egl_fail(r, "no desktop opengl", err, errsz);
	static const EGLint attrs[] = {
		EGL_RED_SIZE, 8, EGL_GREEN_SIZE, 8, EGL_BLUE_SIZE, 8,
		EGL_DEPTH_SIZE, 24, EGL_SURFACE_TYPE, EGL_PBUFFER_BIT,
		EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE,
	};
	EGLConfig cfg;
	EGLint n = 0;
	if (!e->ChooseConfig(e->dpy, attrs, &cfg, 1, &n) || n < 1)
		return egl_fail(r, "no rgb8 depth24 opengl config", err, errsz);
	/* no version asked: a compatibility context, which mjr_ needs */
	e->ctx = e->CreateContext(e->dpy, cfg, EGL_NO_CONTEXT, NULL);
	if (e->ctx == EGL_NO_CONTEXT)
		return egl_fail(r, "cannot create an opengl context", err, errsz);
	if (!e->MakeCurrent(e->dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, e->ctx))
		return egl_fail(r, "cannot make the context current", err,
				errsz);
	return 0;
}

static void egl_close(struct egl *e)
{
	if (e->dpy != EGL_NO_DISPLAY && e->MakeCurrent) {
		e->MakeCurrent(e->dpy, EGL_NO_SURFACE, EGL_NO_SURFACE,
			       EGL_NO_CONTEXT);
		if (e->ctx != EGL_NO_CONTEXT)
			e->DestroyContext(e->dpy, e->ctx);
	}
	/* no eglTerminate, and libEGL stays loaded: Mesa's driver must not
	 * be unloaded while MuJoCo's loader still holds its function
	 * pointers (a second renderer reuses the display) */
}

struct oyk_renderer *oyk_render_new(int width, int height, char *err,
				    size_t errsz)
{
	if (width < OYK_RENDER_MIN_SIZE || width > OYK_RENDER_MAX_SIZE ||
	    height < OYK_RENDER_MIN_SIZE || height > OYK_RENDER_MAX_SIZE) {
		snprintf(err, errsz, "%d×%d: width and height must be in "
			 "[%d, %d]", width, height, OYK_RENDER_MIN_SIZE,
			 OYK_RENDER_MAX_SIZE);
		return NULL;
	}
	struct oyk_renderer *r = calloc(1, sizeof *r);
	size_t bytes = (size_t)width * height * 3;
	if (!r || !(r->rgb = malloc(bytes)) || !(r->row = malloc(width * 3)) ||
	    !(r->ev = oyk_evaluator_new())) {
		if (r) {
			free(r->rgb);
			free(r->row);
		}
		free(r);
		snprintf(err, errsz, "out of memory");
		return NULL;
	}
	r->width = width;
	r->height = height;
	r->frame_bytes = bytes;
	r->egl.dpy = EGL_NO_DISPLAY;
	r->egl.ctx = EGL_NO_CONTEXT;
	mjr_defaultContext(&r->con);
	mjv_defaultScene(&r->scn);
	if (egl_open(r, err, errsz)) {
		oyk_render_free(r);
		return NULL;
	}
	return r;
}

static void drop_model(struct oyk_renderer *r)
{
	if (r->have_context)
		mjr_freeContext(&r->con);
	r->have_context = 0;
	if (r->have_scene)
		mjv_freeScene(&r->scn);
	r->have_scene = 0;
	mj_deleteData(r->copy);
	r->copy = NULL;
	mj_deleteModel(r->vis);
	r->vis = NULL;
}

void oyk_render_free(struct oyk_renderer *r)
{
	if (!r)
		return;
	drop_model(r);
	egl_close(&r->egl);
	oyk_evaluator_free(r->ev);
	free(r->rgb);
	free(r->row);
	free(r);
}

/* ---- drawing one evaluation ---- */

#define GRID_HALF 12 /* grid lines within ±12 m of the look-at point */
#define EXTRA_GEOMS (4 * (2 * GRID_HALF + 1) + 8)

struct draw {
	struct oyk_renderer *r;
	const struct oyk_genome *g;
	const struct oyk_render_opts *o;
	struct oyk_render_result *res;
	float colour[4];
	/* the follow rig, in MuJoCo's frame */
	double target[3], eye[3], last_t;
	int rig_ready;
	long frames_due, frames;
	long still_step; /* the still's step; -1 for a video */
	int sink_failed;
	char *err;
	size_t errsz;
};

/* The Lab's creature colour (web/js/scene.mjs creatureColor): a hue from
 * the id, saturation 0.55, lightness 0.55. */
static void id_colour(const char *id, float rgba[4])
{
	uint32_t h = 0;
	for (const char *p = id; *p; p++)
		h = h * 31 + (unsigned char)*p;
	double hue = (h % 360) / 360.0, s = 0.55, l = 0.55;
	double q = l < 0.5 ? l * (1 + s) : l + s - l * s, p = 2 * l - q;
	for (int i = 0; i < 3; i++) {
		double t = hue + (1 - i) / 3.0;
		if (t < 0)
			t += 1;
		if (t > 1)
			t -= 1;
		double c = t < 1 / 6.0 ? p + (q - p) * 6 * t
			 : t < 0.5     ? q
			 : t < 2 / 3.0 ? p + (q - p) * (2 / 3.0 - t) * 6
				       : p;
		rgba[i] = (float)c;
	}
	rgba[3] = 1;
}

/* The renderer's own model copy: the offscreen buffer sized to the
 * video, a lighter shadow map; the physics model is not touched. */
static int make_context(struct draw *dr, const mjModel *m)
{
	struct oyk_renderer *r = dr->r;
	drop_model(r);
	r->vis = mj_copyModel(NULL, m);
	r->copy = mj_makeData(m);
	if (!r->vis || !r->copy) {
		snprintf(dr->err, dr->errsz, "out of memory");
		return -1;
	}
	r->vis->vis.global.offwidth = r->width;
	r->vis->vis.global.offheight = r->height;
	/* llvmpipe's cost is in pixels: no multisampling (4× makes a frame
	 * about twice as slow); the shadows' pass doubles it again, the
	 * map's size matters little */
	r->vis->vis.quality.offsamples = 0;
	r->vis->vis.quality.shadowsize = 1024;
	r->vis->vis.map.shadowclip = 4;
	/* the Lab's fog, in units of the model's extent */
	double ext = r->vis->stat.extent > 0 ? r->vis->stat.extent : 1;
	r->vis->vis.map.fogstart = (float)(9 / ext);
	r->vis->vis.map.fogend = (float)(30 / ext);
	float sky[4] = { 0x0c / 255.f, 0x0f / 255.f, 0x14 / 255.f, 1 };
	memcpy(r->vis->vis.rgba.fog, sky, sizeof sky);
	r->vis->vis.headlight.ambient[0] = r->vis->vis.headlight.ambient[1] =
		r->vis->vis.headlight.ambient[2] = 0.25f;
	r->vis->vis.headlight.diffuse[0] = r->vis->vis.headlight.diffuse[1] =
		r->vis->vis.headlight.diffuse[2] = 0.45f;
	mjv_makeScene(r->vis, &r->scn, 200 + EXTRA_GEOMS);
	r->have_scene = 1;
	int scale = r->height >= 1000 ? mjFONTSCALE_200
		  : r->height >= 600 ? mjFONTSCALE_150 : mjFONTSCALE_100;
	mjr_makeContext(r->vis, &r->con, scale);
	r->have_context = 1;
	mjr_setBuffer(mjFB_OFFSCREEN, &r->con);
	if (r->con.currentBuffer != mjFB_OFFSCREEN ||
	    r->con.offWidth < r->width || r->con.offHeight < r->height) {
		snprintf(dr->err, dr->errsz, "gl: no %d×%d offscreen buffer",
			 r->width, r->height);
		return -1;
	}
	return 0;
}

static void add_geom(mjvScene *scn, int type, const double size[3],
		     const double pos[3], const float rgba[4])
{
	if (scn->ngeom >= scn->maxgeom)
		return;
	mjvGeom *g = scn->geoms + scn->ngeom++;
	mjv_initGeom(g, type, size, pos, NULL, rgba);
	g->category = mjCAT_DECOR;
	g->objtype = mjOBJ_UNKNOWN;
	g->objid = -1;
}

/* The Lab's floor: a coarse 1 m grid and the start line, as thin flat
 * boxes (lit, shadowed, the same at any resolution). */
static void add_floor(mjvScene *scn, const double at[3])
{
	static const float coarse[4] = { 0.29f, 0.33f, 0.39f, 1 };
	static const float start[4] = { 0.55f, 0.45f, 0.20f, 1 };
	double cx = round(at[0]), cy = round(at[1]);
	for (int i = -GRID_HALF; i <= GRID_HALF; i++) {
		double sx[3] = { 0.008, GRID_HALF, 0.0005 };
		double px[3] = { cx + i, cy, 0.001 };
		add_geom(scn, mjGEOM_BOX, sx, px,
			 cx + i == 0 ? start : coarse);
		double sy[3] = { GRID_HALF, 0.008, 0.0005 };
		double py[3] = { cx, cy + i, 0.001 };
		add_geom(scn, mjGEOM_BOX, sy, py, coarse);
	}
}

/* The camera for this frame. follow is the Lab's rig (web/js/lab.mjs):
 * the look-at point eases towards the root with a 150 ms time constant,
 * the eye towards root + (3, −4, 1.7) m with 350 ms, on sim time. */
static void place_camera(struct draw *dr, const mjData *d, double t,
			 mjvCamera *cam)
{
	const double *root = d->xpos + 3; /* body 1: seg_0 */
	double aspect = (double)dr->r->width / dr->r->height;
	double back = aspect < 1.3 ? 1.3 / aspect : 1;
	double off[3] = { 3.0 * back, -4.0 * back, 1.7 * back };
	mjv_defaultCamera(cam);
	cam->type = mjCAMERA_FREE;
	switch (dr->o->camera) {
	case OYK_RENDER_SIDE:
		for (int i = 0; i < 3; i++)
			cam->lookat[i] = root[i];
		cam->lookat[2] = 0.4;
		cam->distance = 6 * back;
		cam->azimuth = 90;
		cam->elevation = -8;
		return;
	case OYK_RENDER_TOP:
		for (int i = 0; i < 3; i++)
			cam->lookat[i] = root[i];
		cam->lookat[2] = 0;
		cam->distance = 7 * back;
		cam->azimuth = 90;
		cam->elevation = -89.9;
		return;
	case OYK_RENDER_FOLLOW:
		break;
	}
	if (!dr->rig_ready) {
		for (int i = 0; i < 3; i++) {
			dr->target[i] = root[i];
			dr->eye[i] = root[i] + off[i];
		}
		dr->rig_ready = 1;
	} else {
		double dt = (t - dr->last_t) * 1000;
		double a = 1 - exp(-dt / 150), b = 1 - exp(-dt / 350);
		for (int i = 0; i < 3; i++) {
			dr->target[i] += (root[i] - dr->target[i]) * a;
			dr->eye[i] += (root[i] + off[i] - dr->eye[i]) * b;
		}
	}
	dr->last_t = t;
	double v[3], n = 0;
	for (int i = 0; i < 3; i++) {
		v[i] = dr->target[i] - dr->eye[i];
		n += v[i] * v[i];
		cam->lookat[i] = dr->target[i];
	}
	n = sqrt(n);
	cam->distance = n;
	cam->azimuth = atan2(v[1], v[0]) * 180 / M_PI;
	cam->elevation = asin(v[2] / n) * 180 / M_PI;
}

static void draw_overlay(struct draw *dr, double fitness, double t)
{
	char left[100], right[200];
	snprintf(left, sizeof left, "generation\nid\nt\nfitness");
	snprintf(right, sizeof right, "%lld\n%.8s\n%.2f s\n%.3f m",
		 dr->g->generation, dr->g->id, t, fitness);
	mjrRect vp = { 0, 0, dr->r->width, dr->r->height };
	mjr_overlay(mjFONT_NORMAL, mjGRID_TOPLEFT, vp, left, right,
		    &dr->r->con);
}

static int emit(struct draw *dr, const unsigned char *rgb)
{
	if (dr->o->frame(dr->o->ctx, rgb, dr->r->width, dr->r->height)) {
		dr->sink_failed = 1;
		snprintf(dr->err, dr->errsz, "cannot write frame %ld",
			 dr->frames);
		return -1;
	}
	dr->frames++;
	return 0;
}

static int draw_frame(struct draw *dr, const struct oyk_eval_sample *s)
{
	struct oyk_renderer *r = dr->r;
	mj_copyData(r->copy, s->m, s->d);
	mjvOption opt;
	mjv_defaultOption(&opt);
	mjvCamera cam;
	place_camera(dr, s->d, s->t, &cam);
	mjv_updateScene(r->vis, r->copy, &opt, NULL, &cam, mjCAT_ALL, &r->scn);
	for (int i = 0; i < r->scn.ngeom; i++) {
		mjvGeom *g = r->scn.geoms + i;
		if (g->objtype != mjOBJ_GEOM)
			continue;
		if (g->type == mjGEOM_PLANE) {
			static const float floor[4] = { 0.07f, 0.08f, 0.10f, 1 };
			memcpy(g->rgba, floor, sizeof floor);
		} else {
			memcpy(g->rgba, dr->colour, sizeof dr->colour);
		}
	}
	add_floor(&r->scn, cam.lookat);
	/* a sun above and behind, as the Lab's, casting the shadows */
	if (r->scn.nlight < mjMAXLIGHT) {
		mjvLight *l = r->scn.lights + r->scn.nlight++;
		memset(l, 0, sizeof *l);
		const double *root = s->d->xpos + 3;
		l->pos[0] = (float)root[0] + 6;
		l->pos[1] = (float)root[1] - 4;
		l->pos[2] = 12;
		float dir[3] = { -6, 4, -12 }, n = sqrtf(36 + 16 + 144);
		for (int i = 0; i < 3; i++) {
			l->dir[i] = dir[i] / n;
			l->diffuse[i] = 0.6f;
			l->specular[i] = 0.2f;
			l->ambient[i] = 0.05f;
		}
		l->attenuation[0] = 1;
		l->cutoff = 45;
		l->exponent = 10;
		l->directional = 1;
		l->castshadow = 1;
	}
	r->scn.flags[mjRND_FOG] = 1;
	r->scn.flags[mjRND_SHADOW] = !dr->o->no_shadows;
	mjrRect vp = { 0, 0, r->width, r->height };
	mjr_render(vp, &r->scn, &r->con);
	if (dr->o->overlay)
		draw_overlay(dr, s->fitness_so_far, s->t);
	mjr_readPixels(r->rgb, NULL, vp, &r->con);
	/* OpenGL's rows run bottom up; video's top down */
	size_t w = (size_t)r->width * 3;
	for (int y = 0; y < r->height / 2; y++) {
		unsigned char *a = r->rgb + y * w;
		unsigned char *b = r->rgb + (r->height - 1 - y) * w;
		memcpy(r->row, a, w);
		memcpy(a, b, w);
		memcpy(b, r->row, w);
	}
	return 0;
}

static int on_sample(void *ctx, const struct oyk_eval_sample *s)
{
	struct draw *dr = ctx;
	if (!dr->r->have_context && make_context(dr, s->m))
		return -1;
	if (dr->still_step >= 0) {
		/* a still: the camera still moves with every video frame,
		 * so that it is the video's frame at that time */
		int due = !dr->frames && (s->step >= dr->still_step || s->final);
		if (dr->o->camera == OYK_RENDER_FOLLOW && !due) {
			mjvCamera cam;
			place_camera(dr, s->d, s->t, &cam);
		}
		if (!due)
			return 0;
		if (draw_frame(dr, s))
			return -1;
		dr->res->frame_t = s->t;
		dr->res->frame_fitness = s->fitness_so_far;
		return emit(dr, dr->r->rgb);
	}
	/* a video: frame i shows sim time (i + 1)/fps, so the last one is
	 * the end of the evaluation; t = 0 only sets the rig */
	if (s->step == 0 && !s->final) {
		mjvCamera cam;
		place_camera(dr, s->d, s->t, &cam);
		return 0;
	}
	if (dr->frames >= dr->frames_due)
		return 0;
	if (draw_frame(dr, s))
		return -1;
	dr->res->frame_t = s->t;
	dr->res->frame_fitness = s->fitness_so_far;
	return emit(dr, dr->r->rgb);
}

int oyk_render_genome(struct oyk_renderer *r, const struct oyk_genome *g,
		      const struct oyk_render_opts *o,
		      struct oyk_render_result *res, char *err, size_t errsz)
{
	memset(res, 0, sizeof *res);
	double duration = o->duration > 0 ? o->duration : OYK_EVAL_DURATION;
	if (o->fps < 1 || o->fps > OYK_RENDER_MAX_FPS || !o->frame) {
		snprintf(err, errsz, "fps must be in [1, %d]",
			 OYK_RENDER_MAX_FPS);
		return -1;
	}
	struct draw dr = { .r = r, .g = g, .o = o, .res = res, .err = err,
			   .errsz = errsz, .still_step = -1 };
	id_colour(g->id, dr.colour);
	dr.frames_due = lround(duration * o->fps);
	if (dr.frames_due < 1)
		dr.frames_due = 1;
	int hz = o->fps;
	if (o->still) {
		double at = o->at < 0 || o->at > duration ? duration : o->at;
		dr.still_step = (long)ceil(at / 0.002 - 1e-9);
		dr.frames_due = 1;
	}
	struct oyk_eval_opts eo = { .duration = duration, .sample_hz = hz,
				    .observe = on_sample, .ctx = &dr,
				    .density = o->density };
	err[0] = '\0';
	drop_model(r);
	int rc = oyk_eval_run(r->ev, g, &eo, &res->eval, err, errsz);
	drop_model(r);
	if (rc) {
		res->mujoco_failed = !dr.sink_failed;
		return -1;
	}
	/* a creature that fell ended early: its last frame holds */
	while (dr.frames < dr.frames_due)
		if (emit(&dr, r->rgb))
			return -1;
	res->frames = dr.frames;
	return 0;
}

/* ---- the encoder ---- */

struct oyk_render_out {
	pid_t pid;
	int fd;
	FILE *log;
	enum oyk_render_format fmt;
	size_t frame_bytes;
	long frames;
};

enum oyk_render_format oyk_render_format_of(const char *path)
{
	const char *dot = strrchr(path, '.');
	if (!dot || strchr(dot, '/'))
		return OYK_RENDER_NONE;
	if (!strcasecmp(dot, ".mp4"))
		return OYK_RENDER_MP4;
	if (!strcasecmp(dot, ".webm"))
		return OYK_RENDER_WEBM;
	if (!strcasecmp(dot, ".gif"))
		return OYK_RENDER_GIF;
	if (!strcasecmp(dot, ".png"))
		return OYK_RENDER_PNG;
	return OYK_RENDER_NONE;
}

struct oyk_render_out *oyk_render_out_open(const char *path, int width,
					   int height, int fps, char *err,
					   size_t errsz)
{
	enum oyk_render_format fmt = oyk_render_format_of(path);
	if (fmt == OYK_RENDER_NONE) {
		snprintf(err, errsz, "%s: the name must end in .mp4, .webm, "
			 ".gif or .png", path);
		return NULL;
	}
	if ((fmt == OYK_RENDER_MP4 || fmt == OYK_RENDER_WEBM) &&
	    (width % 2 || height % 2)) {
		snprintf(err, errsz, "%d×%d: a video's width and height must be "
			 "even", width, height);
		return NULL;
	}
	const char *ffmpeg = getenv("OYK_FFMPEG");
	if (!ffmpeg || !*ffmpeg)
		ffmpeg = "ffmpeg";
	char size[32], rate[16];
	snprintf(size, sizeof size, "%dx%d", width, height);
	snprintf(rate, sizeof rate, "%d", fps);
	const char *argv[48];
	int n = 0;
	argv[n++] = ffmpeg;
	argv[n++] = "-nostdin";
	argv[n++] = "-hide_banner";
	argv[n++] = "-loglevel";
	argv[n++] = "error";
	argv[n++] = "-y";
	argv[n++] = "-f";
	argv[n++] = "rawvideo";
	argv[n++] = "-pix_fmt";
	argv[n++] = "rgb24";
	argv[n++] = "-s";
	argv[n++] = size;
	argv[n++] = "-r";
	argv[n++] = rate;
	argv[n++] = "-i";
	argv[n++] = "pipe:0";
	/* reproducible output: no encoder string, no creation time */
	argv[n++] = "-map_metadata";
	argv[n++] = "-1";
	argv[n++] = "-fflags";
	argv[n++] = "+bitexact";
	switch (fmt) {
	case OYK_RENDER_MP4:
		argv[n++] = "-c:v";
		argv[n++] = "libx264";
		argv[n++] = "-preset";
		argv[n++] = "veryfast";
		argv[n++] = "-crf";
		argv[n++] = "20";
		argv[n++] = "-pix_fmt";
		argv[n++] = "yuv420p";
		argv[n++] = "-movflags";
		argv[n++] = "+faststart";
		break;
	case OYK_RENDER_WEBM:
		argv[n++] = "-c:v";
		argv[n++] = "libvpx";
		argv[n++] = "-deadline";
		argv[n++] = "realtime";
		argv[n++] = "-cpu-used";
		argv[n++] = "8";
		argv[n++] = "-b:v";
		argv[n++] = "4M";
		argv[n++] = "-pix_fmt";
		argv[n++] = "yuv420p";
		break;
	case OYK_RENDER_GIF:
		argv[n++] = "-vf";
		argv[n++] = "split[a][b];[a]palettegen=stats_mode=diff[p];"
			    "[b][p]paletteuse=dither=bayer";
		argv[n++] = "-loop";
		argv[n++] = "0";
		break;
	case OYK_RENDER_PNG:
		argv[n++] = "-frames:v";
		argv[n++] = "1";
		argv[n++] = "-update";
		argv[n++] = "1";
		break;
	case OYK_RENDER_NONE:
		break;
	}
	argv[n++] = "-f";
	argv[n++] = fmt == OYK_RENDER_MP4    ? "mp4"
		  : fmt == OYK_RENDER_WEBM   ? "webm"
		  : fmt == OYK_RENDER_GIF    ? "gif"
					     : "image2";
	argv[n++] = path;
	argv[n] = NULL;

	struct oyk_render_out *o = calloc(1, sizeof *o);
	if (!o) {
		snprintf(err, errsz, "out of memory");
		return NULL;
	}
	o->fmt = fmt;
	o->frame_bytes = (size_t)width * height * 3;
	o->fd = -1;
	/* ffmpeg's messages go to a file of ours, for the error message:
	 * the library does not print */
	o->log = tmpfile();
	int p[2];
	if (!o->log || pipe2(p, O_CLOEXEC)) {
		snprintf(err, errsz, "cannot start ffmpeg: %s", strerror(errno));
		if (o->log)
			fclose(o->log);
		free(o);
		return NULL;
	}
	posix_spawn_file_actions_t fa;
	posix_spawn_file_actions_init(&fa);
	posix_spawn_file_actions_adddup2(&fa, p[0], 0);
	posix_spawn_file_actions_adddup2(&fa, fileno(o->log), 2);
	int null = open("/dev/null", O_WRONLY | O_CLOEXEC);
	if (null >= 0)
		posix_spawn_file_actions_adddup2(&fa, null, 1);
	int rc = posix_spawnp(&o->pid, ffmpeg, &fa, NULL, (char **)argv,
			      environ);
	posix_spawn_file_actions_destroy(&fa);
	if (null >= 0)
		close(null);
	close(p[0]);
	if (rc) {
		snprintf(err, errsz, "cannot run '%s': %s (Debian: ffmpeg)",
			 ffmpeg, strerror(rc));
		close(p[1]);
		fclose(o->log);
		free(o);
		return NULL;
	}
	o->fd = p[1];
	return o;
}

int oyk_render_out_frame(void *ctx, const unsigned char *rgb, int width,
			 int height)
{
	struct oyk_render_out *o = ctx;
	if ((size_t)width * height * 3 != o->frame_bytes)
		return -1;
	if (o->fmt == OYK_RENDER_PNG && o->frames)
		return 0; /* one still */
	size_t off = 0;
	while (off < o->frame_bytes) {
		ssize_t w = write(o->fd, rgb + off, o->frame_bytes - off);
		if (w < 0 && errno == EINTR)
			continue;
		if (w <= 0)
			return -1;
		off += (size_t)w;
	}
	o->frames++;
	return 0;
}

int oyk_render_out_close(struct oyk_render_out *o, char *err, size_t errsz)
{
	if (!o)
		return 0;
	if (o->fd >= 0)
		close(o->fd);
	int status = 0, rc = 0;
	while (waitpid(o->pid, &status, 0) < 0 && errno == EINTR)
		;
	if (!WIFEXITED(status) || WEXITSTATUS(status)) {
		char msg[300] = "";
		rewind(o->log);
		/* ffmpeg's last line says what went wrong */
		char line[300];
		while (fgets(line, sizeof line, o->log))
			if (line[0] && line[0] != '\n')
				snprintf(msg, sizeof msg, "%s", line);
		msg[strcspn(msg, "\r\n")] = '\0';
		if (WIFEXITED(status) && WEXITSTATUS(status) == 127)
			snprintf(err, errsz, "ffmpeg did not start");
		else
			snprintf(err, errsz, "ffmpeg failed (%s%d)%s%s",
				 WIFEXITED(status) ? "status " : "signal ",
				 WIFEXITED(status) ? WEXITSTATUS(status)
						   : WTERMSIG(status),
				 msg[0] ? ": " : "", msg);
		rc = -1;
	}
	fclose(o->log);
	free(o);
	return rc;
}
