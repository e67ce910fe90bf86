/* control — the World's control channel: lines an outside driver (the
 * live site's embedding API, oyk-serve(1)) writes to oyk-biosphere's
 * stdin, carried out at World time: embody a resident for an agent, set
 * its motors, release it (oyk-biosphere(1) CONTROL CHANNEL). The bytes
 * come in any split; a line is one JSON object with a "type" string,
 * others are rejected with their line number, unknown types ignored. */
#include <stdlib.h>
#include <string.h>

#include "core/coreint.h"

/* the longest line kept: one longer than any message is cut short and
 * rejected as it is */
#define LINE_MAX_BYTES (1 << 20)

struct oyk_control {
	struct oyk_control_opts o;
	struct oyk_buf line;
	long lineno;
	int rejected;
};

struct oyk_control *oyk_control_new(const struct oyk_control_opts *o)
{
	struct oyk_control *c = calloc(1, sizeof *c);
	if (!c)
		return NULL;
	c->o = *o;
	c->line = (struct oyk_buf)OYK_BUF_INIT;
	return c;
}

void oyk_control_free(struct oyk_control *c)
{
	if (!c)
		return;
	oyk_buf_free(&c->line);
	free(c);
}

int oyk_control_rejected(const struct oyk_control *c)
{
	return c->rejected;
}

int oyk_control_density(const json_t *obj, double *out, char *err,
			size_t errsz)
{
	const json_t *v = json_object_get(obj, "density");
	*out = 0;
	if (!v)
		return 0;
	double d = json_number_value(v);
	if (!json_is_number(v) || !(d >= OYK_DENSITY_MIN && d <= OYK_DENSITY_MAX))
		return oyk_errk(err, errsz, OYK_E_INPUT, "density: not a number in "
				"[10, 10000]");
	*out = d;
	return 0;
}

static void reject(struct oyk_control *c, const char *why)
{
	c->rejected = 1;
	if (c->o.reject)
		c->o.reject(c->o.ctx, c->lineno, why);
}

/* A refusal for the agent behind slot, as its answer. */
static void refuse(struct oyk_control *c, const char *slot, const char *why)
{
	struct oyk_buf b = OYK_BUF_INIT;
	oyk_buf_puts(&b, "{\"type\":\"embed_refused\",\"slot\":");
	oyk_json_print_string(&b, slot, strlen(slot));
	oyk_buf_puts(&b, ",\"reason\":");
	oyk_json_print_string(&b, why, strlen(why));
	oyk_buf_puts(&b, "}");
	if (c->o.answer)
		c->o.answer(c->o.ctx, b.data);
	oyk_buf_free(&b);
}

/* embody {slot, name, lineage, step_hz, genome, pose?, density?}: a body
 * for an outside agent. -1 only when the World cannot go on. */
static int embody(struct oyk_control *c, json_t *msg, double now, char *err,
		  size_t errsz)
{
	const char *slot = json_string_value(json_object_get(msg, "slot"));
	const char *name = json_string_value(json_object_get(msg, "name"));
	const char *lineage = json_string_value(json_object_get(msg, "lineage"));
	json_t *hz = json_object_get(msg, "step_hz");
	json_t *pose = json_object_get(msg, "pose");
	char why[460];
	struct oyk_genome g;
	if (!slot || !*slot) {
		reject(c, "embody: no slot");
		return 0;
	}
	if (oyk_genome_from_json(&g, json_object_get(msg, "genome"), why,
				 sizeof why)) {
		char msg_[480];
		snprintf(msg_, sizeof msg_, "genome: %s", why);
		refuse(c, slot, msg_);
		return 0;
	}
	struct oyk_pose p, *pp = NULL;
	if (json_is_object(pose)) {
		p.x = json_number_value(json_object_get(pose, "x"));
		p.y = json_number_value(json_object_get(pose, "y"));
		p.yaw = json_number_value(json_object_get(pose, "yaw"));
		pp = &p;
	}
	struct oyk_embodiment e = {
		slot, name ? name : "", lineage ? lineage : "", &g,
		json_is_integer(hz) ? (int)json_integer_value(hz) : 0, pp, 0,
	};
	if (e.hz < 0 || e.hz > OYK_AGENT_HZ_MAX)
		e.hz = 0;
	if (oyk_control_density(msg, &e.density, why, sizeof why)) {
		refuse(c, slot, why);
		return 0;
	}
	int rc = oyk_biosphere_embody(c->o.b, &e, now, why, sizeof why);
	if (c->o.stopped && c->o.stopped(c->o.ctx))
		return 0;
	if (rc == OYK_E_INPUT)
		refuse(c, slot, why); /* full, or the slot is taken */
	else if (rc < 0 && rc != OYK_E_MUJOCO) /* (MuJoCo refused it: its
						  embed_terminated said so) */
		return oyk_errf(err, errsz, "%s", why); /* as a failed step */
	return 0;
}

static int act(struct oyk_control *c, json_t *msg, int release, double now,
	       char *err, size_t errsz)
{
	const char *slot = json_string_value(json_object_get(msg, "slot"));
	int i = slot ? oyk_biosphere_slot(c->o.b, slot) : -1;
	if (i < 0)
		return 0; /* a body already gone: nothing to drive */
	if (release) {
		char why[300];
		if (oyk_biosphere_despawn(c->o.b, i, OYK_DESPAWN_RELEASED, now,
					  why, sizeof why) &&
		    !(c->o.stopped && c->o.stopped(c->o.ctx)))
			return oyk_errf(err, errsz, "%s", why);
		return 0;
	}
	json_t *a = json_object_get(msg, "action");
	double ctrl[OYK_JOINT_MAX] = { 0 };
	for (size_t k = 0; k < OYK_JOINT_MAX && k < json_array_size(a); k++)
		ctrl[k] = json_number_value(json_array_get(a, k));
	oyk_biosphere_act(c->o.b, i, ctrl);
	return 0;
}

static int carry_out(struct oyk_control *c, double now, char *err,
		     size_t errsz)
{
	c->lineno++;
	if (oyk_line_blank(c->line.data, c->line.len))
		return 0;
	char why[300];
	json_t *msg = oyk_json_record(c->line.data, c->line.len, why, sizeof why);
	if (msg && !json_is_string(json_object_get(msg, "type")))
		snprintf(why, sizeof why, "no \"type\" string");
	if (!msg || !json_is_string(json_object_get(msg, "type"))) {
		reject(c, why);
		json_decref(msg);
		return 0;
	}
	const char *type = json_string_value(json_object_get(msg, "type"));
	int rc = 0;
	if (!strcmp(type, "act"))
		rc = act(c, msg, 0, now, err, errsz);
	else if (!strcmp(type, "embody"))
		rc = embody(c, msg, now, err, errsz);
	else if (!strcmp(type, "release"))
		rc = act(c, msg, 1, now, err, errsz);
	/* other well-formed lines are ignored: later versions may add some */
	json_decref(msg);
	return rc;
}

int oyk_control_feed(struct oyk_control *c, const char *data, size_t n,
		     double now, char *err, size_t errsz)
{
	for (size_t i = 0; i < n; i++) {
		if (data[i] != '\n') {
			if (c->line.len < LINE_MAX_BYTES)
				oyk_buf_append(&c->line, data + i, 1);
			continue;
		}
		int rc = carry_out(c, now, err, errsz);
		oyk_buf_reset(&c->line);
		if (rc)
			return rc;
	}
	return 0;
}

int oyk_control_end(struct oyk_control *c, double now, char *err,
		    size_t errsz)
{
	if (!c->line.len)
		return 0;
	int rc = carry_out(c, now, err, errsz);
	oyk_buf_reset(&c->line);
	return rc;
}
