/* oyk-render — one genome's evaluation drawn by MuJoCo's renderer,
 * offscreen, into a video (MP4, WebM, GIF) or a still (PNG). */
#include <getopt.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "oyk.h"
#include "tool.h"

static const char *argv0 = "oyk-render";

static const char usage[] =
	"usage: oyk-render -o FILE.{mp4,webm,gif,png} [--width W] [--height H]\n"
	"                  [--fps N] [--duration S] [--density KG_M3] [--at T]\n"
	"                  [--camera follow|side|top] [--overlay] [--no-shadows]\n"
	"                  [FILE]\n"
	"\n"
	"Read one genome (a JSON line) from FILE or stdin, evaluate it as\n"
	"oyk-eval does and draw the evaluation with MuJoCo's renderer in an\n"
	"offscreen OpenGL context (EGL, no display): a video in real time, or\n"
	"one still. Write one summary line (JSON, with the fitness) to stdout.\n"
	"\n"
	"  -o, --output FILE  the file to write; its extension picks the\n"
	"                     format: .mp4 (H.264), .webm (VP8), .gif, .png\n"
	"  -W, --width W      frame width in pixels (default 1280)\n"
	"  -H, --height H     frame height in pixels (default 720)\n"
	"  -r, --fps N        frames per second of sim time (default 60; 50\n"
	"                     for .gif, whose delays are whole hundredths)\n"
	"  -d, --duration S   seconds of sim time evaluated (default:\n"
	"                     $OYK_EVAL_DURATION, else 15)\n"
	"      --density KG_M3  creature geom density in [10, 10000] (default:\n"
	"                     $OYK_EVAL_DENSITY, else 100), as oyk-eval's\n"
	"  -t, --at T         with .png: the video's frame at sim time T\n"
	"                     (default: the last)\n"
	"  -c, --camera C     follow (the Lab's damped rig, default), side\n"
	"                     or top\n"
	"  -O, --overlay      burn in the generation, id, time and fitness so\n"
	"                     far\n"
	"      --no-shadows   no shadows: about twice as fast in software GL\n"
	"  -h, --help         show this help\n"
	"  -V, --version      show the version\n"
	"\n"
	"Exit status: 0 success, 1 failure (no genome, no GL context, the\n"
	"encoder failed), 2 usage error, 3 the genome was rejected, 4 MuJoCo\n"
	"could not compile or simulate it.\n";

static int summary(const struct oyk_genome *g, const struct oyk_render_result *res,
		   const char *path, int w, int h, int fps, double duration,
		   double density)
{
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_buf_printf(&b, "{\"type\":\"render_complete\",\"creature_id\":\"%s\","
			   "\"generation\":%lld,\"fitness\":", g->id,
		       g->generation);
	oyk_buf_real(&b, res->eval.fitness);
	oyk_buf_printf(&b, ",\"steps\":%ld,\"fell\":%s,\"frames\":%ld,"
			   "\"width\":%d,\"height\":%d,\"fps\":%d,\"duration\":",
		       res->eval.steps, res->eval.fell ? "true" : "false",
		       res->frames, w, h, fps);
	oyk_buf_real(&b, duration);
	oyk_buf_puts(&b, ",\"density\":");
	oyk_buf_real(&b, density);
	oyk_buf_puts(&b, ",\"frame_t\":");
	oyk_buf_real(&b, res->frame_t);
	oyk_buf_puts(&b, ",\"frame_fitness\":");
	oyk_buf_real(&b, res->frame_fitness);
	oyk_buf_puts(&b, ",\"output\":");
	oyk_json_print_string(&b, path, strlen(path));
	oyk_buf_puts(&b, "}");
	int rc = oyk_write_line(stdout, &b) || fflush(stdout);
	oyk_buf_free(&b);
	return rc;
}

/* What the options say. */
struct args {
	const char *path;
	long width, height;
	double duration;
	struct oyk_render_opts ro;
};

/* The options into a: -1 to go on, else the exit status (usage errors). */
static int parse_args(int argc, char **argv, struct args *a)
{
	static const struct option opts[] = {
		{ "output", required_argument, NULL, 'o' },
		{ "width", required_argument, NULL, 'W' },
		{ "height", required_argument, NULL, 'H' },
		{ "fps", required_argument, NULL, 'r' },
		{ "duration", required_argument, NULL, 'd' },
		{ "density", required_argument, NULL, 'p' },
		{ "at", required_argument, NULL, 't' },
		{ "camera", required_argument, NULL, 'c' },
		{ "overlay", no_argument, NULL, 'O' },
		{ "no-shadows", no_argument, NULL, 'S' },
		{ "help", no_argument, NULL, 'h' },
		{ "version", no_argument, NULL, 'V' },
		{ NULL, 0, NULL, 0 },
	};
	const char *path = NULL;
	long width = 1280, height = 720, fps = 0;
	double duration = OYK_EVAL_DURATION, at = -1;
	int have_at = 0, c;
	struct oyk_render_opts ro = { .camera = OYK_RENDER_FOLLOW };
	char err[512];

	const char *env = getenv("OYK_EVAL_DURATION");
	if (env && *env && oyk_parse_real(env, 0.002, 3600, &duration,
					  "OYK_EVAL_DURATION", err, sizeof err))
		goto bad;
	env = getenv("OYK_EVAL_DENSITY");
	if (env && *env && oyk_parse_real(env, OYK_DENSITY_MIN, OYK_DENSITY_MAX,
					  &ro.density, "OYK_EVAL_DENSITY", err,
					  sizeof err))
		goto bad;
	while ((c = getopt_long(argc, argv, "o:W:H:r:d:t:c:OhV", opts,
				NULL)) != -1) {
		switch (c) {
		case 'o':
			path = optarg;
			break;
		case 'W':
			if (oyk_parse_long(optarg, OYK_RENDER_MIN_SIZE,
					   OYK_RENDER_MAX_SIZE, &width, "--width",
					   err, sizeof err))
				goto bad;
			break;
		case 'H':
			if (oyk_parse_long(optarg, OYK_RENDER_MIN_SIZE,
					   OYK_RENDER_MAX_SIZE, &height,
					   "--height", err, sizeof err))
				goto bad;
			break;
		case 'r':
			if (oyk_parse_long(optarg, 1, OYK_RENDER_MAX_FPS, &fps,
					   "--fps", err, sizeof err))
				goto bad;
			break;
		case 'd':
			if (oyk_parse_real(optarg, 0.002, 3600, &duration,
					   "--duration", err, sizeof err))
				goto bad;
			break;
		case 'p':
			if (oyk_parse_real(optarg, OYK_DENSITY_MIN,
					   OYK_DENSITY_MAX, &ro.density,
					   "--density", err, sizeof err))
				goto bad;
			break;
		case 't':
			if (oyk_parse_real(optarg, 0, 3600, &at, "--at", err,
					   sizeof err))
				goto bad;
			have_at = 1;
			break;
		case 'c':
			if (!strcmp(optarg, "follow"))
				ro.camera = OYK_RENDER_FOLLOW;
			else if (!strcmp(optarg, "side"))
				ro.camera = OYK_RENDER_SIDE;
			else if (!strcmp(optarg, "top"))
				ro.camera = OYK_RENDER_TOP;
			else {
				snprintf(err, sizeof err, "--camera: '%.40s' is not "
					 "follow, side or top", optarg);
				goto bad;
			}
			break;
		case 'O':
			ro.overlay = 1;
			break;
		case 'S':
			ro.no_shadows = 1;
			break;
		default:
			return tool_common_option(c, argv0, usage);
		}
	}
	if (!path) {
		snprintf(err, sizeof err, "-o FILE is required");
		goto bad;
	}
	enum oyk_render_format fmt = oyk_render_format_of(path);
	if (fmt == OYK_RENDER_NONE) {
		snprintf(err, sizeof err, "-o %.200s: the name must end in .mp4, "
			 ".webm, .gif or .png", path);
		goto bad;
	}
	if (have_at && fmt != OYK_RENDER_PNG) {
		snprintf(err, sizeof err, "--at goes with a .png still");
		goto bad;
	}
	if ((fmt == OYK_RENDER_MP4 || fmt == OYK_RENDER_WEBM) &&
	    (width % 2 || height % 2)) {
		snprintf(err, sizeof err, "%ld×%ld: a video's width and height "
			 "must be even", width, height);
		goto bad;
	}
	if (!fps)
		fps = fmt == OYK_RENDER_GIF ? 50 : 60;
	ro.fps = (int)fps;
	ro.duration = duration;
	ro.still = fmt == OYK_RENDER_PNG;
	ro.at = at;
	*a = (struct args){ path, width, height, duration, ro };
	return -1;
bad:
	return tool_usage_error(argv0, err);
}

/* The one genome of the input into g: -1 to go on (*status OK, or
 * REJECTED when more followed it), else the exit status. */
static int read_genome(int argc, char **argv, struct oyk_genome *g,
		       const char **name, long *lineno, int *status)
{
	char err[512];

	FILE *in;
	int bad_input = tool_input(argc, argv, optind, argv0, &in, name);
	if (bad_input >= 0)
		return bad_input;
	struct oyk_lines lines;
	oyk_lines_init(&lines, in, *name);
	int rc = oyk_genome_next(&lines, g, NULL, err, sizeof err);
	*status = OYK_EXIT_OK;
	*lineno = lines.lineno;
	if (rc == 1) {
		/* one genome per render: say so about a second one */
		struct oyk_genome extra;
		char e2[512];
		int more = oyk_genome_next(&lines, &extra, NULL, e2, sizeof e2);
		if (more != 0) {
			fprintf(stderr, "%s: %s:%ld: one genome per render; "
				"the rest is not read\n", argv0, *name,
				lines.lineno);
			*status = OYK_EXIT_REJECTED;
		}
	}
	oyk_lines_free(&lines);
	if (in != stdin)
		fclose(in);
	if (rc < 0) {
		fprintf(stderr, "%s: %s: read error: %m\n", argv0, *name);
		return OYK_EXIT_FAILURE;
	}
	if (rc == 0) {
		fprintf(stderr, "%s: %s: no genome\n", argv0, *name);
		return OYK_EXIT_FAILURE;
	}
	if (rc == 2) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_REJECTED;
	}
	return -1;
}

int main(int argc, char **argv)
{
	struct args a;
	int rc = parse_args(argc, argv, &a);
	if (rc >= 0)
		return rc;
	const char *path = a.path, *name;
	long width = a.width, height = a.height, lineno;
	double duration = a.duration;
	struct oyk_render_opts ro = a.ro;
	struct oyk_genome g;
	int status;
	if ((rc = read_genome(argc, argv, &g, &name, &lineno, &status)) >= 0)
		return rc;
	char err[512];
	struct oyk_renderer *r = oyk_render_new((int)width, (int)height, err,
						sizeof err);
	if (!r) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		return OYK_EXIT_FAILURE;
	}
	/* a dead encoder is an error we report, not a signal */
	signal(SIGPIPE, SIG_IGN);
	struct oyk_render_out *out = oyk_render_out_open(path, (int)width,
							 (int)height, ro.fps,
							 err, sizeof err);
	if (!out) {
		fprintf(stderr, "%s: %s\n", argv0, err);
		oyk_render_free(r);
		return OYK_EXIT_FAILURE;
	}
	ro.frame = oyk_render_out_frame;
	ro.ctx = out;
	struct oyk_render_result res;
	rc = oyk_render_genome(r, &g, &ro, &res, err, sizeof err);
	char cerr[512];
	int crc = oyk_render_out_close(out, cerr, sizeof cerr);
	oyk_render_free(r);
	if (rc) {
		if (crc && !res.mujoco_failed)
			fprintf(stderr, "%s: %s: %s\n", argv0, path, cerr);
		else
			fprintf(stderr, "%s: %s:%ld: %s\n", argv0, name,
				lineno, err);
		remove(path);
		return res.mujoco_failed ? OYK_EXIT_MUJOCO : OYK_EXIT_FAILURE;
	}
	if (crc) {
		fprintf(stderr, "%s: %s: %s\n", argv0, path, cerr);
		remove(path);
		return OYK_EXIT_FAILURE;
	}
	if (summary(&g, &res, path, (int)width, (int)height, ro.fps, duration,
		    ro.density > 0 ? ro.density : OYK_DENSITY)) {
		tool_stdout_failed(argv0, 0);
		return OYK_EXIT_FAILURE;
	}
	return status;
}
