/* trajectory — an episode sample by sample, and the blob it is stored as.
 *
 * The canonical content (what the SHA-256 covers, oyk(7)) is, little
 * endian: u32 n_joints, u32 hz, u32 n, f64 timestep; then step i32[n],
 * fso f64[n], obs f32[n][n_joints + 3], act f32[n][n_joints],
 * pose f32[n][7], row-major. The blob is an 12-byte header ("OYKT", version
 * 1, codec 1, two zero bytes, u32 length of the content) and a zlib stream
 * of the content with each array turned column-major and byte-shuffled
 * (all first bytes of its values, then all second bytes, ...): a series of
 * nearby floats then compresses to about half its size. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>
#include <openssl/evp.h>
#include <zlib.h>

#include "core/coreint.h"

#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the trajectory codec assumes a little-endian machine"
#endif

#define HEADER 12
#define CANON_HEAD 20
#define MAX_SAMPLES (1L << 24)

void oyk_traj_init(struct oyk_traj *t, int n_joints, int hz, double timestep)
{
	t->n_joints = n_joints;
	t->hz = hz;
	t->timestep = timestep;
	t->n = 0;
}

void oyk_traj_clear(struct oyk_traj *t)
{
	t->n = 0;
}

void oyk_traj_free(struct oyk_traj *t)
{
	free(t->step);
	free(t->fso);
	free(t->obs);
	free(t->act);
	free(t->pose);
	memset(t, 0, sizeof *t);
}

/* Room for n samples of t's joint count; -1 when out of memory. The
 * arrays are sized for the largest joint count, so a struct reused for a
 * creature with more joints never overflows. */
static int reserve(struct oyk_traj *t, long n)
{
	if (n <= t->cap)
		return 0;
	long cap = t->cap ? t->cap : 64;
	while (cap < n)
		cap *= 2;
	size_t c = (size_t)cap;
	int32_t *step = realloc(t->step, c * sizeof *step);
	if (step)
		t->step = step;
	double *fso = realloc(t->fso, c * sizeof *fso);
	if (fso)
		t->fso = fso;
	float *obs = realloc(t->obs, c * (OYK_JOINT_MAX + 3) * sizeof *obs);
	if (obs)
		t->obs = obs;
	float *act = realloc(t->act, c * OYK_JOINT_MAX * sizeof *act);
	if (act)
		t->act = act;
	float *pose = realloc(t->pose, c * OYK_TRAJ_POSE * sizeof *pose);
	if (pose)
		t->pose = pose;
	if (!step || !fso || !obs || !act || !pose)
		return -1;
	t->cap = cap;
	return 0;
}

int oyk_traj_add(struct oyk_traj *t, long step, double fso, const double *obs,
		 const double *act, const double *pose)
{
	if (t->n >= MAX_SAMPLES || reserve(t, t->n + 1))
		return -1;
	int nj = t->n_joints;
	long i = t->n++;
	t->step[i] = (int32_t)step;
	t->fso[i] = fso;
	for (int k = 0; k < nj + 3; k++)
		t->obs[i * (nj + 3) + k] = (float)obs[k];
	for (int k = 0; k < nj; k++)
		t->act[i * nj + k] = (float)act[k];
	for (int k = 0; k < OYK_TRAJ_POSE; k++)
		t->pose[i * OYK_TRAJ_POSE + k] = (float)pose[k];
	return 0;
}

/* The arrays of the canonical content, in order. */
struct part {
	void *data;
	size_t width;  /* bytes per value */
	long rows, cols;
};

static int parts(const struct oyk_traj *t, struct part p[5])
{
	int nj = t->n_joints;
	p[0] = (struct part){ t->step, 4, t->n, 1 };
	p[1] = (struct part){ t->fso, 8, t->n, 1 };
	p[2] = (struct part){ t->obs, 4, t->n, nj + 3 };
	p[3] = (struct part){ t->act, 4, t->n, nj };
	p[4] = (struct part){ t->pose, 4, t->n, OYK_TRAJ_POSE };
	return 5;
}

static size_t canon_size(const struct oyk_traj *t)
{
	int nj = t->n_joints;
	return CANON_HEAD + (size_t)t->n * (4 + 8 + 4 * (nj + 3) + 4 * nj +
					    4 * OYK_TRAJ_POSE);
}

static void put_u32(unsigned char *p, uint32_t v)
{
	memcpy(p, &v, 4);
}

static uint32_t get_u32(const unsigned char *p)
{
	uint32_t v;
	memcpy(&v, p, 4);
	return v;
}

static void canon_head(const struct oyk_traj *t, unsigned char *p)
{
	put_u32(p, (uint32_t)t->n_joints);
	put_u32(p + 4, (uint32_t)t->hz);
	put_u32(p + 8, (uint32_t)t->n);
	memcpy(p + 12, &t->timestep, 8);
}

/* An incremental SHA-256 over the canonical content, straight from t. */
void oyk_traj_hash(const struct oyk_traj *t, char hex[65])
{
	unsigned char head[CANON_HEAD], md[EVP_MAX_MD_SIZE];
	unsigned int mdlen = 0;
	canon_head(t, head);
	EVP_MD_CTX *c = EVP_MD_CTX_new();
	int ok = c && EVP_DigestInit_ex(c, EVP_sha256(), NULL) &&
		 EVP_DigestUpdate(c, head, sizeof head);
	struct part p[5];
	int np = parts(t, p);
	for (int k = 0; ok && k < np; k++)
		if (p[k].rows && p[k].cols)
			ok = EVP_DigestUpdate(c, p[k].data, p[k].width *
					      (size_t)(p[k].rows * p[k].cols));
	if (ok)
		ok = EVP_DigestFinal_ex(c, md, &mdlen);
	EVP_MD_CTX_free(c);
	if (!ok || mdlen != 32)
		memset(md, 0, 32); /* OpenSSL without SHA-256: never matches */
	for (int i = 0; i < 32; i++)
		snprintf(hex + 2 * i, 3, "%02x", md[i]);
}

/* Value (r, c) of a row-major array goes to byte plane b at column-major
 * position c·rows + r. */
static void shuffle(const struct part *p, unsigned char *out)
{
	const unsigned char *in = p->data;
	size_t n = (size_t)(p->rows * p->cols), w = p->width;
	for (long r = 0; r < p->rows; r++)
		for (long c = 0; c < p->cols; c++) {
			const unsigned char *v = in + ((size_t)(r * p->cols + c)) * w;
			size_t pos = (size_t)(c * p->rows + r);
			for (size_t b = 0; b < w; b++)
				out[b * n + pos] = v[b];
		}
}

static void unshuffle(const unsigned char *in, struct part *p)
{
	unsigned char *out = p->data;
	size_t n = (size_t)(p->rows * p->cols), w = p->width;
	for (long r = 0; r < p->rows; r++)
		for (long c = 0; c < p->cols; c++) {
			unsigned char *v = out + ((size_t)(r * p->cols + c)) * w;
			size_t pos = (size_t)(c * p->rows + r);
			for (size_t b = 0; b < w; b++)
				v[b] = in[b * n + pos];
		}
}

int oyk_traj_encode(const struct oyk_traj *t, struct oyk_traj_record *rec,
		    char *err, size_t errsz)
{
	size_t raw = canon_size(t);
	unsigned char *buf = malloc(raw);
	if (!buf)
		return oyk_errf(err, errsz, "out of memory");
	canon_head(t, buf);
	struct part p[5];
	int np = parts(t, p);
	size_t off = CANON_HEAD;
	for (int k = 0; k < np; k++) {
		shuffle(&p[k], buf + off);
		off += p[k].width * (size_t)(p[k].rows * p[k].cols);
	}
	uLongf zlen = compressBound((uLong)raw);
	oyk_buf_reset(&rec->blob);
	/* the blob is binary: grow the buffer by appending zeros */
	size_t need = HEADER + zlen;
	while (rec->blob.len < need) {
		static const char zero[4096];
		size_t k = need - rec->blob.len;
		oyk_buf_append(&rec->blob, zero, k < sizeof zero ? k : sizeof zero);
	}
	unsigned char *out = (unsigned char *)rec->blob.data;
	memcpy(out, "OYKT", 4);
	out[4] = 1; /* version */
	out[5] = 1; /* codec: shuffled zlib */
	out[6] = out[7] = 0;
	put_u32(out + 8, (uint32_t)raw);
	int zrc = compress2(out + HEADER, &zlen, buf, (uLong)raw, 6);
	free(buf);
	if (zrc != Z_OK)
		return oyk_errf(err, errsz, "zlib cannot compress a trajectory "
				"(%d)", zrc);
	rec->blob.len = HEADER + zlen;
	rec->blob.data[rec->blob.len] = '\0';
	oyk_traj_hash(t, rec->sha256);
	rec->hz = t->hz;
	rec->n_joints = t->n_joints;
	rec->n_samples = t->n;
	rec->fitness = t->n ? t->fso[t->n - 1] : 0.0;
	return 0;
}

int oyk_traj_decode(struct oyk_traj *t, const void *blob, size_t len,
		    char hex[65], char *err, size_t errsz)
{
	const unsigned char *in = blob;
	if (len < HEADER || memcmp(in, "OYKT", 4))
		return oyk_errf(err, errsz, "not a trajectory blob");
	if (in[4] != 1 || in[5] != 1)
		return oyk_errf(err, errsz, "trajectory blob of version %d "
				"codec %d, this build reads 1 and 1", in[4],
				in[5]);
	uLongf raw = get_u32(in + 8);
	if (raw < CANON_HEAD || raw > (uLongf)64 << 20)
		return oyk_errf(err, errsz, "trajectory blob: bad length %lu",
				(unsigned long)raw);
	unsigned char *buf = malloc(raw);
	if (!buf)
		return oyk_errf(err, errsz, "out of memory");
	uLongf got = raw;
	int zrc = uncompress(buf, &got, in + HEADER, (uLong)(len - HEADER));
	if (zrc != Z_OK || got != raw) {
		free(buf);
		return oyk_errf(err, errsz, "trajectory blob is damaged (zlib: "
				"%s)", zrc == Z_OK ? "short" : zError(zrc));
	}
	int nj = (int)get_u32(buf);
	int hz = (int)get_u32(buf + 4);
	long n = (long)get_u32(buf + 8);
	double ts;
	memcpy(&ts, buf + 12, 8);
	oyk_traj_init(t, nj, hz, ts);
	if (nj < 0 || nj > OYK_JOINT_MAX || n > MAX_SAMPLES) {
		free(buf);
		return oyk_errf(err, errsz, "trajectory blob: %d joints, %ld "
				"samples", nj, n);
	}
	t->n = n;
	if (canon_size(t) != raw || reserve(t, n)) {
		t->n = 0;
		free(buf);
		return oyk_errf(err, errsz, "trajectory blob: %ld samples do not "
				"fill %lu bytes", n, (unsigned long)raw);
	}
	struct part p[5];
	int np = parts(t, p);
	size_t off = CANON_HEAD;
	for (int k = 0; k < np; k++) {
		unshuffle(buf + off, &p[k]);
		off += p[k].width * (size_t)(p[k].rows * p[k].cols);
	}
	free(buf);
	oyk_traj_hash(t, hex);
	return 0;
}

int oyk_traj_observe(void *ctx, const struct oyk_eval_sample *s)
{
	struct oyk_traj_recorder *r = ctx;
	double act[OYK_JOINT_MAX];
	r->traj->timestep = s->m->opt.timestep;
	oyk_brain_act(r->g, s->d->sensordata, act);
	if (oyk_traj_add(r->traj, s->step, s->fitness_so_far, s->d->sensordata,
			 act, s->d->qpos)) {
		r->failed = 1;
		return 1;
	}
	return 0;
}

int oyk_traj_eval(struct oyk_evaluator *ev, const struct oyk_genome *g,
		  double duration, double density, int hz, struct oyk_traj *t,
		  struct oyk_traj_record *rec, struct oyk_eval_result *res,
		  char *err, size_t errsz)
{
	oyk_traj_init(t, oyk_genome_joints(g), hz, 0.0);
	struct oyk_traj_recorder r = { t, g, 0 };
	struct oyk_eval_opts o = { duration, hz, oyk_traj_observe, &r,
				   density, 0 };
	int rc = oyk_eval_run(ev, g, &o, res, err, errsz);
	if (rc) {
		if (r.failed)
			return oyk_errf(err, errsz, "out of memory");
		return rc; /* its kind: unstable, MuJoCo's */
	}
	return rec ? oyk_traj_encode(t, rec, err, errsz) : 0;
}

/* ---- forward kinematics of a recorded episode ---- */

struct oyk_traj_poser {
	const struct oyk_genome *g;
	struct oyk_frame_sizes sizes;
	mjModel *m;
	mjData *d;
};

struct oyk_traj_poser *oyk_traj_poser_new(const struct oyk_genome *g,
					  char *err, size_t errsz)
{
	struct oyk_traj_poser *p = calloc(1, sizeof *p);
	if (!p) {
		oyk_errf(err, errsz, "out of memory");
		return NULL;
	}
	struct oyk_buf xml = OYK_BUF_INIT;
	/* the density moves no body here: the pinned one serves */
	oyk_mjcf_creature(&xml, g, 0);
	p->m = oyk_sim_compile(xml.data, xml.len, err, errsz);
	oyk_buf_free(&xml);
	if (!p->m || !(p->d = mj_makeData(p->m))) {
		if (p->m)
			oyk_errf(err, errsz, "out of memory");
		oyk_traj_poser_free(p);
		return NULL;
	}
	p->g = g;
	oyk_frame_sizes(&p->sizes, g);
	return p;
}

void oyk_traj_poser_free(struct oyk_traj_poser *p)
{
	if (!p)
		return;
	if (p->d)
		mj_deleteData(p->d);
	if (p->m)
		mj_deleteModel(p->m);
	free(p);
}

struct pose_call {
	const mjModel *m;
	mjData *d;
};

static int kinematics(void *ctx)
{
	struct pose_call *c = ctx;
	mj_kinematics(c->m, c->d);
	return 0;
}

int oyk_traj_frame(struct oyk_traj_poser *p, const struct oyk_traj *t,
		   double at, int final, struct oyk_buf *out, char *err,
		   size_t errsz)
{
	int nj = t->n_joints;
	if (t->n < 1 || nj != oyk_genome_joints(p->g) ||
	    p->m->nq != OYK_TRAJ_POSE + nj)
		return oyk_errf(err, errsz, "the trajectory has %d joints, the "
				"genome %d", nj, oyk_genome_joints(p->g));
	double ts = t->timestep > 0 ? t->timestep : p->m->opt.timestep;
	/* the samples i and i + 1 around at: the last one at or before it */
	long lo = 0, hi = t->n - 1;
	if (at <= t->step[0] * ts) {
		hi = 0;
	} else if (at >= t->step[hi] * ts) {
		lo = hi;
	} else {
		while (hi - lo > 1) {
			long mid = lo + (hi - lo) / 2;
			if (t->step[mid] * ts <= at)
				lo = mid;
			else
				hi = mid;
		}
	}
	double t0 = t->step[lo] * ts, t1 = t->step[hi] * ts;
	double w = hi > lo && t1 > t0 ? (at - t0) / (t1 - t0) : 0.0;
	if (w <= 0)
		hi = lo, w = 0.0;
	const float *a = t->pose + OYK_TRAJ_POSE * lo;
	const float *b = t->pose + OYK_TRAJ_POSE * hi;
	double *q = p->d->qpos;
	for (int k = 0; k < 3; k++)
		q[k] = a[k] + w * ((double)b[k] - a[k]);
	/* the shorter way round; mj_kinematics normalises the quaternion */
	double dot = 0;
	for (int k = 3; k < 7; k++)
		dot += (double)a[k] * b[k];
	double sb = dot < 0 ? -1.0 : 1.0;
	for (int k = 3; k < 7; k++)
		q[k] = a[k] + w * (sb * b[k] - a[k]);
	const float *oa = t->obs + (size_t)(nj + 3) * lo;
	const float *ob = t->obs + (size_t)(nj + 3) * hi;
	for (int j = 0; j < nj; j++)
		q[p->m->jnt_qposadr[j + 1]] = oa[j] + w * ((double)ob[j] - oa[j]);
	struct pose_call c = { p->m, p->d };
	if (oyk_sim_guard(kinematics, &c, err, errsz))
		return -1;
	struct oyk_eval_sample s = { 0 };
	s.t = w > 0 ? at : t0;
	s.step = lround(s.t / ts);
	/* exact at a sample: the last one's is the fitness */
	s.fitness_so_far = w > 0 ? t->fso[lo] + w * (t->fso[hi] - t->fso[lo])
				 : t->fso[lo];
	s.final = final;
	s.m = p->m;
	s.d = p->d;
	oyk_frame_print(out, p->g, &p->sizes, &s);
	return 0;
}
