/*
 * oyk.h — the public API of liboyk, the library behind the oyk-* tools.
 *
 * This header is the specification. Each section is one module (one .c in
 * lib/). The library never prints and never exits: a function that can fail
 * returns 0 on success and -1 on failure (or NULL), and writes a one-line,
 * lower-case message into the caller's buffer `err` of `errsz` bytes.
 *
 * Ownership: whatever a function returns on the heap is the caller's, freed
 * with the matching oyk_*_free(); every oyk_*_free(NULL) is a no-op. Structs
 * passed by pointer are borrowed for the duration of the call only.
 */
#ifndef OYK_H
#define OYK_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include <jansson.h>

#define OYK_VERSION "0.1.0"

/* Exit codes, the same for every tool (oyk(7)). */
enum oyk_exit {
	OYK_EXIT_OK = 0,       /* success */
	OYK_EXIT_FAILURE = 1,  /* runtime or I/O failure */
	OYK_EXIT_USAGE = 2,    /* bad options */
	OYK_EXIT_REJECTED = 3, /* some input records were rejected; the
				  valid ones were processed and written */
	OYK_EXIT_MUJOCO = 4,   /* MuJoCo could not compile or simulate a
				  model */
};

/* ------------------------------------------------------------------ */
/* buf — growable byte buffers and number formatting                   */
/* ------------------------------------------------------------------ */

/* A growable, always NUL-terminated byte string. Zero-initialise, or use
 * OYK_BUF_INIT; release with oyk_buf_free(). */
struct oyk_buf {
	char *data;
	size_t len;
	size_t cap;
};
#define OYK_BUF_INIT { NULL, 0, 0 }

/* Append printf-formatted text. Aborts the process on out-of-memory, the
 * one failure the library does not report (as jansson and MuJoCo do). */
void oyk_buf_printf(struct oyk_buf *b, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));
/* Append a NUL-terminated string. */
void oyk_buf_puts(struct oyk_buf *b, const char *s);
/* Append n bytes. */
void oyk_buf_append(struct oyk_buf *b, const char *s, size_t n);
/* Append the shortest decimal form of x that parses back to exactly x
 * (at most 17 significant digits; "1.0", never "1"). */
void oyk_buf_real(struct oyk_buf *b, double x);
/* Append the fewest significant digits that read back (strtof) as the
 * float32 nearest x ("1.0", never "1"); "null" when that is not finite:
 * the text of a trajectory's float32 values. */
void oyk_buf_f32(struct oyk_buf *b, double x);
/* Append x rounded to the nearest multiple of 10^-decimals (decimals in
 * 0..9), trailing zeros dropped but one kept ("0.5", "1.0", "-0.0012";
 * never "-0.0"): the fixed precision of frames. Values too large for it
 * and non-finite ones are printed as oyk_buf_real does. */
void oyk_buf_fixed(struct oyk_buf *b, double x, int decimals);
/* Empty the buffer, keeping its storage. */
void oyk_buf_reset(struct oyk_buf *b);
/* Release the storage; the buffer is empty and reusable afterwards. */
void oyk_buf_free(struct oyk_buf *b);
/* 1 if s[0..n) is well-formed UTF-8 (no overlong forms, surrogates or
 * code points past U+10FFFF), else 0. */
int oyk_utf8_valid(const char *s, size_t n);
/* Write a printf-formatted message into err (errsz bytes); returns -1,
 * so that `return oyk_errf(...)` reports a failure. */
int oyk_errf(char *err, size_t errsz, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
/* Format x as oyk_buf_real does into out (at least 32 bytes); returns out. */
char *oyk_fmt_real(char out[32], double x);

/* ------------------------------------------------------------------ */
/* rng — the seeded generator                                          */
/* ------------------------------------------------------------------ */

/* xoshiro256** (Blackman & Vigna, 2018), its 256-bit state seeded from a
 * 64-bit seed by splitmix64. All randomness in oyk flows from one of these,
 * passed explicitly; the state is plain data, so copying it checkpoints it. */
struct oyk_rng {
	uint64_t s[4];
};

/* Seed the generator; the same seed always yields the same sequence. */
void oyk_rng_seed(struct oyk_rng *r, uint64_t seed);
/* Seed stream `name` of a seed: tools that share a seed (oyk-random
 * --seed 1 | oyk-mutate --seed 1) still draw unrelated numbers and ids. */
void oyk_rng_seed_stream(struct oyk_rng *r, uint64_t seed, const char *name);
/* Seed from the operating system's entropy (getrandom); -1 on failure. */
int oyk_rng_seed_os(struct oyk_rng *r, char *err, size_t errsz);
/* Next 64 random bits. */
uint64_t oyk_rng_u64(struct oyk_rng *r);
/* Uniform double in [0, 1), 53 bits of precision. */
double oyk_rng_uniform(struct oyk_rng *r);
/* Uniform integer in [0, n), n > 0, without modulo bias. */
uint64_t oyk_rng_below(struct oyk_rng *r, uint64_t n);
/* Standard normal sample (Box–Muller; one draw of two uniforms each). */
double oyk_rng_normal(struct oyk_rng *r);

/* ------------------------------------------------------------------ */
/* clock — wall and monotonic time                                     */
/* ------------------------------------------------------------------ */

/* Unix seconds, for what the record stores. */
double oyk_clock_wall(void);
/* Seconds of a monotonic clock, for intervals and deadlines. */
double oyk_clock_mono(void);

/* ------------------------------------------------------------------ */
/* id — genome ids                                                     */
/* ------------------------------------------------------------------ */

#define OYK_ID_LEN 32 /* lowercase hex digits, a UUID4 without dashes */

/* Write a new UUID4 id and its NUL into out. With r NULL the 128 bits come
 * from the operating system; otherwise from r (reproducible ids). */
int oyk_id_new(char out[OYK_ID_LEN + 1], struct oyk_rng *r, char *err,
	       size_t errsz);
/* 1 if s is exactly 32 lowercase hex digits, else 0. */
int oyk_id_valid(const char *s);

/* ------------------------------------------------------------------ */
/* genome — the §6 schema: validate, parse, print                      */
/* ------------------------------------------------------------------ */

#define OYK_SEG_MIN 3
#define OYK_SEG_MAX 6
#define OYK_JOINT_MAX (OYK_SEG_MAX - 1)
#define OYK_HIDDEN 16
#define OYK_IN_MAX (OYK_JOINT_MAX + 3)
#define OYK_SIZE_MIN 0.10
#define OYK_SIZE_MAX 0.60
#define OYK_GENERATION_MAX 2147483646LL /* so that a child's +1 still fits */

/* One cuboid segment. axis is -1 for the root (free joint), otherwise 0, 1
 * or 2 for a hinge about x, y or z. */
struct oyk_segment {
	double size[3]; /* half-extents, metres */
	int axis;
};

/* A whole genome, plain data (copy it with =). Connections are not stored:
 * they are fully determined by the sizes (chain k→k+1, anchor at the
 * parent's +X face) and are derived when printing. */
struct oyk_genome {
	char id[OYK_ID_LEN + 1];
	char parent_id[OYK_ID_LEN + 1]; /* "" when the genome is a founder */
	long long generation;
	int n_segments;
	struct oyk_segment seg[OYK_SEG_MAX];
	/* brain: h = tanh(w0·obs + b0); ctrl = tanh(w1·h + b1) */
	double w0[OYK_HIDDEN][OYK_IN_MAX];
	double b0[OYK_HIDDEN];
	double w1[OYK_JOINT_MAX][OYK_HIDDEN];
	double b1[OYK_JOINT_MAX];
	int has_fitness;
	double fitness;
};

/* Number of hinge joints (segments − 1). */
int oyk_genome_joints(const struct oyk_genome *g);
/* Brain input width (joints + 3). */
int oyk_genome_inputs(const struct oyk_genome *g);
/* Check every rule of the schema that the struct can break (segment count,
 * size range, axes, id, parent id, generation); -1 with the field named. */
int oyk_genome_check(const struct oyk_genome *g, char *err, size_t errsz);
/* Fill g from a parsed JSON object, checking every rule of the schema;
 * -1 with a message of the form "field.path: what is wrong". Top-level
 * members it does not know are ignored; a numeric "fitness" is kept. */
int oyk_genome_from_json(struct oyk_genome *g, const json_t *obj, char *err,
			 size_t errsz);
/* Parse one JSON text (one JSON Lines record) of n bytes into g; -1 on a
 * JSON syntax error or a schema violation. */
int oyk_genome_parse(struct oyk_genome *g, const char *text, size_t n,
		     char *err, size_t errsz);
/* Append g as one compact JSON object (no newline) in the reference's key
 * order, reals in their shortest exact form. With extra non-NULL, its
 * top-level members that the schema does not define are carried over after
 * the genome's own (so a pipeline's own annotations survive), then
 * "fitness" when g has one. */
void oyk_genome_print(struct oyk_buf *b, const struct oyk_genome *g,
		      const json_t *extra);
/* The lineage label "<generation>-<first 8 hex digits of id>". out must
 * hold 32 bytes. */
char *oyk_lineage_label(char out[32], long long generation, const char *id);

/* ------------------------------------------------------------------ */
/* variation — random founders and the §7 mutation operators           */
/* ------------------------------------------------------------------ */

/* §7 constants, exactly. */
#define OYK_SIZE_MUT_PROB 0.05
#define OYK_SIZE_MUT_SIGMA 0.20
#define OYK_ADD_SEG_PROB 0.02
#define OYK_REMOVE_SEG_PROB 0.02
#define OYK_JOINT_AXIS_MUT_PROB 0.03
#define OYK_BRAIN_WEIGHT_SIGMA 0.12
#define OYK_BRAIN_RESET_PROB 0.01
#define OYK_BRAIN_RESET_SIGMA 1.0
/* Founders' and added segments' half-extents are uniform in this range. */
#define OYK_FOUNDER_SIZE_MIN 0.10
#define OYK_FOUNDER_SIZE_MAX 0.30

/* Make a random founder: n_segments in [3, 6] (uniform when n_segments is
 * 0), sizes uniform in the founder range, axes uniform, Xavier brain;
 * parent_id "", generation 0, id from id_rng (NULL: the OS). */
int oyk_genome_random(struct oyk_genome *g, struct oyk_rng *r,
		      int n_segments, struct oyk_rng *id_rng, char *err,
		      size_t errsz);
/* Re-initialise g's brain for its current body (Xavier: N(0,1)/sqrt(fan_in)
 * for every weight and bias). */
void oyk_brain_init(struct oyk_genome *g, struct oyk_rng *r);
/* Make child from parent with every §7 operator: new id (from id_rng, NULL:
 * the OS), parent_id = parent's id, generation + 1, no fitness. */
int oyk_genome_mutate(struct oyk_genome *child,
		      const struct oyk_genome *parent, struct oyk_rng *r,
		      struct oyk_rng *id_rng, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* mjcf — the MuJoCo model of one creature or a world of several       */
/* ------------------------------------------------------------------ */

#define OYK_SPAWN_CLEARANCE 0.4
#define OYK_SPAWN_RANGE 12.0 /* spawn x, y uniform in ±12 m */
#define OYK_WORLD_MAX 64     /* creatures in one world model */
#define OYK_MJCF_CONTACTS 60 /* <size nconmax>, per creature */
#define OYK_MJCF_ROWS 250    /* <size njmax>, per creature */
#define OYK_WORLD_CONTACTS 15 /* <size nconmax> of a world, per creature */
#define OYK_WORLD_ROWS 60     /* <size njmax> of a world, per creature */
/* Creature geom density, kg/m³ (oyk(7) PHYSICS). 100 is the pinned value:
 * at MuJoCo's default, water's 1000, no gear-8 motor lifts a segment. A
 * run stores the density it evaluates with; a record made before runs
 * stored one means OYK_DENSITY_LEGACY. */
#define OYK_DENSITY 100.0
#define OYK_DENSITY_LEGACY 1000.0
#define OYK_DENSITY_LEGACY_SQL "1000.0" /* the same, in SQL text */
/* SQL for the density of genome g's run (g the genomes table's alias): a
 * run that stored none was evaluated at MuJoCo's default. */
#define OYK_GENOME_DENSITY_SQL \
	"coalesce((SELECT density FROM run_settings WHERE run_id = g.run_id), " \
	OYK_DENSITY_LEGACY_SQL ")"
#define OYK_DENSITY_MIN 10.0
#define OYK_DENSITY_MAX 10000.0

/* Where a creature of a world starts: root at (x, y) with heading yaw
 * (radians about +z); z always comes from its segment heights. */
struct oyk_pose {
	double x, y, yaw;
};

/* Draw a spawn pose: x, y uniform in ±OYK_SPAWN_RANGE, yaw in [0, 2π). */
void oyk_pose_random(struct oyk_pose *p, struct oyk_rng *r);
/* Root height at spawn: Σ size[2] + 0.4. */
double oyk_spawn_z(const struct oyk_genome *g);
/* Append the MJCF of one creature (names unprefixed, root at (0, 0, z)),
 * every geom of density kg/m³ (0: OYK_DENSITY). */
void oyk_mjcf_creature(struct oyk_buf *b, const struct oyk_genome *g,
		       double density);
/* Append the MJCF of n creatures in one model; creature i has every name
 * prefixed "c{i}_", starts at poses[i] and has geoms of density[i] kg/m³
 * (density NULL, or an entry 0: OYK_DENSITY). */
void oyk_mjcf_world(struct oyk_buf *b, const struct oyk_genome *g,
		    const struct oyk_pose *poses, const double *density, int n);

/* ------------------------------------------------------------------ */
/* brain — the MLP controller                                          */
/* ------------------------------------------------------------------ */

/* ctrl[0..joints) = tanh(w1·tanh(w0·obs + b0) + b1), obs of joints + 3. */
void oyk_brain_act(const struct oyk_genome *g, const double *obs,
		   double *ctrl);

/* ------------------------------------------------------------------ */
/* sim — compiling MJCF text with MuJoCo, and its error handling        */
/* ------------------------------------------------------------------ */

struct mjModel_;
struct mjData_;

/* Compile MJCF text held in memory (MuJoCo's VFS; no file is written).
 * Returns a model the caller frees with mj_deleteModel(), or NULL with
 * MuJoCo's message. Safe to call from several threads. This and
 * oyk_sim_guard route MuJoCo's errors and warnings away from stdout, where
 * they would corrupt JSON Lines (and MuJoCo would exit on an error). */
struct mjModel_ *oyk_sim_compile(const char *xml, size_t len, char *err,
				 size_t errsz);
/* Run fn(ctx) so that a MuJoCo error inside it (mju_error) returns -1 with
 * MuJoCo's message instead of ending the process; otherwise fn's result.
 * The mjData fn was using must then be discarded. */
int oyk_sim_guard(int (*fn)(void *ctx), void *ctx, char *err, size_t errsz);
/* NULL while d's state is sound; otherwise a static description of what
 * MuJoCo found bad ("bad qacc", ...) since the last mj_resetData. */
const char *oyk_sim_unstable(const struct mjData_ *d);

/* ------------------------------------------------------------------ */
/* eval — the fitness rule, and frames of an evaluation                */
/* ------------------------------------------------------------------ */

#define OYK_EVAL_DURATION 15.0 /* seconds of sim time: 7,500 steps */
#define OYK_EARLY_TERM_Z 0.10
#define OYK_EARLY_TERM_PENALTY 0.5
#define OYK_FRAME_HZ 60

/* One sample of an evaluation handed to an observer: the state after `step`
 * physics steps (step 0 is the state after reset). */
struct oyk_eval_sample {
	long step;
	double t;
	double fitness_so_far; /* max(0, x − x0); the final sample carries
				  the fitness itself, penalty included */
	int final;             /* 1 on the last sample of the evaluation */
	const struct mjModel_ *m;
	const struct mjData_ *d;
};

/* Called at every sample; return non-zero to stop the evaluation (the
 * result is then an error: "stopped by observer"). */
typedef int (*oyk_eval_observer)(void *ctx, const struct oyk_eval_sample *s);

struct oyk_eval_opts {
	double duration;          /* seconds; 0 means OYK_EVAL_DURATION */
	int sample_hz;            /* observer rate; 0 means OYK_FRAME_HZ */
	oyk_eval_observer observe; /* may be NULL */
	void *ctx;
	double density;           /* kg/m³; 0 means OYK_DENSITY */
	/* when > duration: go on with the same simulation to this many
	 * seconds after the evaluation and measure sustained_distance;
	 * the fitness is what it would be without (not with an observer) */
	double sustain;
};

#define OYK_SUSTAIN_SECS 60.0 /* oyk-eval --sustain's default */

struct oyk_eval_result {
	double fitness;
	long steps;       /* physics steps taken for the fitness */
	int fell;         /* 1 when the early-termination rule ended it */
	/* with opts.sustain: the root's horizontal (x, y) displacement from
	 * the end of the evaluation (its duration, fallen or not: the
	 * sustained part ignores the fall rule) to opts.sustain seconds */
	int has_sustained;
	double sustained_distance;
};

/* Scratch space for evaluations (the MJCF text), reusable across calls and
 * owned by one thread at a time. */
struct oyk_evaluator;

/* A new evaluator; NULL only when out of memory. */
struct oyk_evaluator *oyk_evaluator_new(void);
void oyk_evaluator_free(struct oyk_evaluator *ev);
/* Evaluate g by the pinned rule (DESIGN.md "Fitness"). Returns 0, or -1
 * when MuJoCo could not compile or simulate the model (message in err).
 * opts may be NULL. Deterministic: same genome, same result. */
int oyk_eval_run(struct oyk_evaluator *ev, const struct oyk_genome *g,
		 const struct oyk_eval_opts *opts, struct oyk_eval_result *res,
		 char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* trajectory — an episode sample by sample, and its stored form       */
/* ------------------------------------------------------------------ */

#define OYK_TRAJ_HZ 60      /* default sample rate */
#define OYK_TRAJ_MAX_HZ 500 /* one sample per physics step */
#define OYK_TRAJ_POSE 7     /* root pose: x, y, z, qw, qx, qy, qz */

/* An episode (one evaluation, or one World resident's life) held in
 * memory, row-major. Sample i was taken after step[i] physics steps, at
 * t = step[i] · timestep; obs[i] is what the controller read there
 * (n_joints joint angles, then the root's linear velocity), act[i] what it
 * answered (the torque coefficients of the next step), fso[i] the fitness
 * so far, pose[i] the root pose. Zero-initialise with oyk_traj_init;
 * release with oyk_traj_free. */
struct oyk_traj {
	int n_joints;
	int hz;
	double timestep;
	long n, cap;
	int32_t *step;
	double *fso;
	float *obs;  /* n × (n_joints + 3) */
	float *act;  /* n × n_joints */
	float *pose; /* n × OYK_TRAJ_POSE */
};

/* An encoded trajectory: the blob stored in the db and the SHA-256 of its
 * canonical content (lower-case hex), as oyk(7) specifies them. Free the
 * blob with oyk_buf_free. */
struct oyk_traj_record {
	struct oyk_buf blob;
	char sha256[65];
	int hz, n_joints;
	long n_samples;
	double fitness;     /* the last sample's fitness so far */
};

void oyk_traj_init(struct oyk_traj *t, int n_joints, int hz, double timestep);
/* Forget the samples, keep the memory. */
void oyk_traj_clear(struct oyk_traj *t);
void oyk_traj_free(struct oyk_traj *t);
/* Append one sample (obs n_joints + 3 values, act n_joints, pose 7); -1
 * when out of memory. */
int oyk_traj_add(struct oyk_traj *t, long step, double fso, const double *obs,
		 const double *act, const double *pose);
/* The SHA-256 of t's canonical content, as 64 hex digits and a NUL. */
void oyk_traj_hash(const struct oyk_traj *t, char hex[65]);
/* Encode t into rec (its blob replaced); -1 with a message on failure. */
int oyk_traj_encode(const struct oyk_traj *t, struct oyk_traj_record *rec,
		    char *err, size_t errsz);
/* Decode a stored blob into t (its samples replaced) and put the hash of
 * what it holds in hex; -1 with a message when the blob is not one. */
int oyk_traj_decode(struct oyk_traj *t, const void *blob, size_t len,
		    char hex[65], char *err, size_t errsz);
/* An eval observer (oyk_eval_opts.observe) that appends each sample to
 * the oyk_traj_recorder at ctx; the observer's rate is the traj's hz. */
struct oyk_traj_recorder {
	struct oyk_traj *traj;
	const struct oyk_genome *g;
	int failed; /* out of memory */
};
int oyk_traj_observe(void *ctx, const struct oyk_eval_sample *s);
/* Evaluate g recording at hz into t (re-initialised) and encode it into
 * rec when rec is non-NULL; as oyk_eval_run otherwise. */
int oyk_traj_eval(struct oyk_evaluator *ev, const struct oyk_genome *g,
		  double duration, double density, int hz, struct oyk_traj *t,
		  struct oyk_traj_record *rec, struct oyk_eval_result *res,
		  char *err, size_t errsz);
/* Forward kinematics of a recorded episode (a replay without physics):
 * genome g's segments posed from a trajectory's root poses and joint
 * angles, no step simulated. g is borrowed and must outlive the poser.
 * NULL with MuJoCo's message when g does not compile. */
struct oyk_traj_poser;
struct oyk_traj_poser *oyk_traj_poser_new(const struct oyk_genome *g,
					  char *err, size_t errsz);
void oyk_traj_poser_free(struct oyk_traj_poser *p);
/* Append the §9 /stream frame (no newline) of trajectory t at time at
 * (seconds, clamped to its span): the sample itself at a sample's time,
 * else root position, quaternion (the shorter way), joint angles and
 * fitness so far interpolated linearly between the two samples around it.
 * The frame at the last sample's time carries the fitness to the bit. A
 * sample's root pose is the state after its step and its joint angles
 * what the controller read before it, so the poses agree with the
 * simulation's own frames to within one step's motion. -1 with a message
 * when t is not g's (another joint count). */
int oyk_traj_frame(struct oyk_traj_poser *p, const struct oyk_traj *t,
		   double at, int final, struct oyk_buf *out, char *err,
		   size_t errsz);

/* ------------------------------------------------------------------ */
/* pool — evaluations on several threads, results in submission order  */
/* ------------------------------------------------------------------ */

/* One evaluation handed through a pool: the genome (fitness filled in on
 * success), the caller's tag, and the outcome. */
struct oyk_pool_item {
	struct oyk_genome g;
	void *tag; /* the caller's, untouched */
	int rc; /* 0, or -1 with err: MuJoCo could not compile or simulate */
	struct oyk_eval_result res;
	char err[400];
	/* when the pool records (oyk_pool_record): the encoded trajectory,
	 * the collector's to free (oyk_buf_free(&traj.blob)) */
	struct oyk_traj_record traj;
};

struct oyk_pool;

/* Start jobs worker threads evaluating with opts (copied; an observer must
 * be thread-safe). NULL with a message on failure. */
struct oyk_pool *oyk_pool_new(int jobs, const struct oyk_eval_opts *opts,
			      char *err, size_t errsz);
/* Evaluate for this many seconds of sim time (0: the pool's opts) from
 * the next submission on. */
void oyk_pool_duration(struct oyk_pool *p, double duration);
/* Evaluate with geoms of this density, kg/m³ (0: the pool's opts) from
 * the next submission on. */
void oyk_pool_density(struct oyk_pool *p, double density);
/* Record every evaluation's trajectory at hz (0: stop recording) from the
 * next submission on; the pool's own observer, if any, is then not
 * called. */
void oyk_pool_record(struct oyk_pool *p, int hz);
/* 1 when the pool holds as many unfinished or uncollected items as it
 * takes (2·jobs + 2): collect before submitting more. */
int oyk_pool_full(struct oyk_pool *p);
/* Queue a copy of g; -1 when the pool is full. */
int oyk_pool_submit(struct oyk_pool *p, const struct oyk_genome *g, void *tag);
/* Take the oldest submitted item into out once it is done (waiting for
 * it when wait is non-zero): 1 when one was taken, 0 when none (or, not
 * waiting, the oldest is not done yet). */
int oyk_pool_collect(struct oyk_pool *p, struct oyk_pool_item *out, int wait);
/* Stop the workers (items not started are dropped) and free the pool. */
void oyk_pool_free(struct oyk_pool *p);

/* The precision of the numbers in frames (oyk(7)): positions to 0.1 mm,
 * quaternions to 1e-5, times to 0.1 ms. Sizes and fitness_so_far stay
 * exact (the Lab's last fitness_so_far is the recorded fitness). */
#define OYK_FRAME_POS_DECIMALS 4
#define OYK_FRAME_QUAT_DECIMALS 5
#define OYK_FRAME_TIME_DECIMALS 4

/* The "size" arrays of a creature's segments as frames print them: they
 * never change, and printing exact reals was most of a frame's cost, so
 * they are printed once per creature. */
struct oyk_frame_sizes {
	int n;
	char text[OYK_SEG_MAX][100];
};
/* Print g's segment sizes (twice the half-extents, exact) into z. */
void oyk_frame_sizes(struct oyk_frame_sizes *z, const struct oyk_genome *g);

/* Append one §9 /stream frame (no newline) for the sample s of genome g;
 * z: g's sizes (oyk_frame_sizes), or NULL to print them now. */
void oyk_frame_print(struct oyk_buf *b, const struct oyk_genome *g,
		     const struct oyk_frame_sizes *z,
		     const struct oyk_eval_sample *s);
/* Append the §9 "bodies" array of g, whose segments are bodies body0, ...
 * of d, each id prefixed with prefix ("" in the Lab, "c{i}_" in a world);
 * z as for oyk_frame_print. */
void oyk_frame_bodies(struct oyk_buf *b, const struct oyk_genome *g,
		      const struct oyk_frame_sizes *z,
		      const struct mjData_ *d, int body0, const char *prefix);

/* ------------------------------------------------------------------ */
/* jsonl — reading JSON Lines records                                  */
/* ------------------------------------------------------------------ */

/* A line reader over a FILE that counts lines for "stdin:LINE" messages.
 * Lines may be of any length; a final line without '\n' still counts. */
struct oyk_lines {
	FILE *f;
	const char *name; /* shown in messages, e.g. "stdin" */
	long lineno;
	char *line;
	size_t cap;
	size_t len;
};

/* Start reading f; name is borrowed. */
void oyk_lines_init(struct oyk_lines *l, FILE *f, const char *name);
/* Read the next line into l->line (without '\n'); 1 when one was read, 0 at
 * the end, -1 on a read error. */
int oyk_lines_next(struct oyk_lines *l);
void oyk_lines_free(struct oyk_lines *l);
/* 1 when the line is empty or only white space. */
int oyk_line_blank(const char *s, size_t n);
/* Read the next genome record, skipping blank lines. Returns 1 with g (and
 * *obj, the record's JSON, which the caller json_decref()s, when obj is
 * non-NULL) filled; 0 at the end; 2 when the record is rejected, with
 * "NAME:LINE: what" in err; -1 on a read error. */
int oyk_lines_genome(struct oyk_lines *l, struct oyk_genome *g, json_t **obj,
		     char *err, size_t errsz);
/* Append v as compact JSON, reals in their shortest exact form (as the
 * genome's own numbers are), members in their order. */
void oyk_json_print(struct oyk_buf *b, const json_t *v);
/* Append the n bytes of UTF-8 text s as a JSON string literal. */
void oyk_json_print_string(struct oyk_buf *b, const char *s, size_t n);
/* Write b's bytes and a newline to f; -1 when the write failed. */
int oyk_write_line(FILE *f, const struct oyk_buf *b);
/* Parse one JSON Lines record into a new object: NULL with a message when
 * it is not a JSON object. The caller json_decref()s the result. */
json_t *oyk_json_record(const char *text, size_t n, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* cli — option values shared by the tools                             */
/* ------------------------------------------------------------------ */

/* Parse a decimal integer in [min, max]; -1 with a message naming opt. */
int oyk_parse_long(const char *s, long min, long max, long *out,
		   const char *opt, char *err, size_t errsz);
/* Parse an unsigned 64-bit seed (decimal, or 0x hex). */
int oyk_parse_seed(const char *s, uint64_t *out, const char *opt, char *err,
		   size_t errsz);
/* Parse a finite real in [min, max]. */
int oyk_parse_real(const char *s, double min, double max, double *out,
		   const char *opt, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* db — the SQLite record                                              */
/* ------------------------------------------------------------------ */

/* Open for reading only (every tool but oyk-evolve); without it the file
 * is created when missing, migrated to the current schema, and locked
 * for this one writer until oyk_db_close. */
#define OYK_DB_READONLY 1
/* Read-write beside the one writer (oyk-serve's keys and sessions):
 * without oyk-evolve running, the file is made and upgraded as the writer
 * would (holding its lock meanwhile); with it running, it must already
 * have the current schema. Never holds the writer's lock once open. */
#define OYK_DB_SHARED 2

struct oyk_db;
struct sqlite3;

/* Where a genome sits in its family tree. label is the founder-rooted
 * "<born_generation of the root>-<root id's first 8 hex digits>"; the
 * depth below the root is the genome's own generation. */
struct oyk_lineage {
	char root_id[OYK_ID_LEN + 1];
	char label[32];
	long born_generation; /* the run generation that first evaluated it */
};

enum oyk_origin { OYK_ORIGIN_FOUNDER, OYK_ORIGIN_ELITE, OYK_ORIGIN_CHILD,
		  OYK_ORIGIN_FRESH };

/* One slot of a population. */
struct oyk_member {
	struct oyk_genome g; /* with its fitness */
	struct oyk_lineage lineage;
	enum oyk_origin origin;
};

struct oyk_run_info {
	int64_t run_id;
	uint64_t seed;
	long target;          /* generations the run is meant to have; 0: open */
	double duration;      /* seconds of sim time per evaluation */
	double density;       /* creature geoms, kg/m³ (OYK_DENSITY_LEGACY
				 for a run that stored none) */
	long last_generation; /* the last committed one; -1 when none */
	int has_best;
	double best;          /* the best fitness so far */
};

/* The schema version this build writes (PRAGMA user_version). */
int oyk_db_schema_version(void);
/* The schema version db had when opened: oyk_db_schema_version(), or 0
 * for a file still empty (opened read-only while a writer makes it). */
int oyk_db_version(const struct oyk_db *db);
/* Open (see OYK_DB_READONLY). NULL with a message naming the file when it
 * is missing (read-only), not SQLite, not ours, newer than this build, or
 * held by another writer. Free with oyk_db_close. */
struct oyk_db *oyk_db_open(const char *path, int flags, char *err,
			   size_t errsz);
void oyk_db_close(struct oyk_db *db);
/* The SQLite connection, borrowed, for queries of other modules. */
struct sqlite3 *oyk_db_handle(struct oyk_db *db);
/* Transactions: BEGIN IMMEDIATE / COMMIT (rolled back when it fails). */
int oyk_db_begin(struct oyk_db *db, char *err, size_t errsz);
int oyk_db_commit(struct oyk_db *db, char *err, size_t errsz);
void oyk_db_rollback(struct oyk_db *db);
/* A new run (its own transaction) evaluated for duration seconds with
 * geoms of density kg/m³ (0: OYK_DENSITY); returns its id, or -1. */
int64_t oyk_db_run_create(struct oyk_db *db, uint64_t seed, long target,
			  double duration, double density, double now,
			  char *err, size_t errsz);
/* Facts of run run_id, or of the latest run when run_id is 0. */
int oyk_db_run_find(struct oyk_db *db, int64_t run_id,
		    struct oyk_run_info *ri, char *err, size_t errsz);
int oyk_db_set_target(struct oyk_db *db, int64_t run_id, long target,
		      char *err, size_t errsz);
/* Rows of one generation, written inside one transaction. */
int oyk_db_genome_insert(struct oyk_db *db, int64_t run_id,
			 const struct oyk_genome *g, const struct oyk_lineage *l,
			 double now, char *err, size_t errsz);
int oyk_db_population_insert(struct oyk_db *db, int64_t run_id, long gen,
			     int slot, const char *genome_id, double fitness,
			     enum oyk_origin origin, char *err, size_t errsz);
int oyk_db_generation_insert(struct oyk_db *db, int64_t run_id, long gen,
			     double best, double mean, double now, char *err,
			     size_t errsz);
int oyk_db_checkpoint_insert(struct oyk_db *db, int64_t run_id, long gen,
			     const struct oyk_rng *r, char *err, size_t errsz);
/* The trajectory of evaluated genome genome_id, in the generation's
 * transaction. */
int oyk_db_trajectory_insert(struct oyk_db *db, int64_t run_id, long gen,
			     const char *genome_id,
			     const struct oyk_traj_record *rec, char *err,
			     size_t errsz);
/* What the trajectories row of a genome says besides its samples. */
struct oyk_traj_info {
	int64_t run_id;
	long generation;      /* the run generation that evaluated it */
	int hz, n_joints;
	long n_samples;
	double traj_fitness;  /* the row's fitness column */
	double fitness;       /* the genome's, from genomes */
	char sha256[65];      /* as stored */
	char content_sha256[65]; /* of what the blob holds */
};
/* Load genome_id's trajectory into t: 1 when found, 0 when the genome
 * has none, -1 with a message (a damaged blob among them). */
int oyk_db_trajectory_get(struct oyk_db *db, const char *genome_id,
			  struct oyk_traj *t, struct oyk_traj_info *info,
			  char *err, size_t errsz);
/* Read back generation gen's n members (in slot order) and the generator
 * state checkpointed with it. */
int oyk_db_population_load(struct oyk_db *db, int64_t run_id, long gen,
			   struct oyk_member *pop, int n, struct oyk_rng *r,
			   char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* keys — the embedding API's workspaces and API keys                  */
/* ------------------------------------------------------------------ */

enum oyk_tier { OYK_TIER_FREE, OYK_TIER_PAID };

#define OYK_KEY_PREFIX "oyk_"
#define OYK_KEY_LEN 68         /* "oyk_" and 64 hex digits */
#define OYK_KEY_PREFIX_LEN 12  /* "oyk_" and the first 8: kept in clear */
#define OYK_WORKSPACE_MAX 64

const char *oyk_tier_name(enum oyk_tier t);
/* The tier of name ("free", "paid"), or -1. */
int oyk_tier_of(const char *name);
/* 1 when s is a workspace name: 1 to 64 of [A-Za-z0-9._-]. */
int oyk_workspace_name_valid(const char *s);
/* 1 when key has the shape of a key (not whether it is known). */
int oyk_key_shape_valid(const char *key);

/* A key just made: the only time it exists in clear. */
struct oyk_key_new {
	char key[OYK_KEY_LEN + 1];
	char prefix[OYK_KEY_PREFIX_LEN + 1];
	int64_t key_id, workspace_id;
	enum oyk_tier tier;  /* the workspace's */
};
/* Make a key for workspace (created when missing; tier >= 0 sets its
 * tier, -1 keeps it, free for a new one), db open read-write
 * (OYK_DB_SHARED). Only the key's SHA-256 and prefix are stored. */
int oyk_key_add(struct oyk_db *db, const char *workspace, int tier,
		struct oyk_key_new *out, char *err, size_t errsz);
/* Revoke the key of id, or of prefix ("oyk_" and 8 hex digits, or the
 * whole key): the number revoked (>= 1), or -1 when none was live. */
int oyk_key_revoke(struct oyk_db *db, const char *which, char *err,
		   size_t errsz);
/* One JSON line per key (of workspace, or all when NULL), oldest first:
 * id, workspace, tier, prefix, created_at, revoked_at. The count, or -1. */
int oyk_key_list(struct oyk_db *db, const char *workspace, struct oyk_buf *out,
		 char *err, size_t errsz);

/* Who holds a key. */
struct oyk_key_owner {
	int64_t key_id, workspace_id;
	char workspace[OYK_WORKSPACE_MAX + 1];
	enum oyk_tier tier;
	const char *why;  /* when refused: "unknown key", "revoked key", ... */
};
/* 1 when key is live (owner filled), 0 when refused (owner->why), -1
 * with a message when the record cannot be read. Hashes are compared in
 * constant time. */
int oyk_key_check(struct oyk_db *db, const char *key,
		  struct oyk_key_owner *owner, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* embed — an embedding API session, apart from the sockets            */
/* ------------------------------------------------------------------ */

#define OYK_EMBED_HZ 60             /* observations per sim second */
#define OYK_EMBED_HZ_MAX 100
#define OYK_EMBED_BUDGET_MS 30      /* an action's latency budget */
#define OYK_EMBED_BUDGET_MAX_MS 100
#define OYK_EMBED_SKIPS 3           /* in a row: the session is closed */
#define OYK_EMBED_CLOSE_LATENCY 4029
#define OYK_EMBED_CLOSE_IDLE 4008    /* no body for OYK_EMBED_IDLE_SECS */
#define OYK_EMBED_CLOSE_OVERFLOW 1008 /* its messages wait unread */
#define OYK_EMBED_IDLE_SECS 60.0
/* What may wait for one client at most (oyk-serve(1) LIMITS). */
#define OYK_EMBED_QUEUE_LINES 1024
#define OYK_EMBED_QUEUE_BYTES (1 << 20)
#define OYK_EMBED_NAME_MAX 32       /* characters */
#define OYK_EMBED_NEIGHBOR_RADIUS 5.0
#define OYK_EMBED_WAITING 16        /* steps waiting for an action */

enum oyk_embed_source { OYK_EMBED_LINEAGE, OYK_EMBED_GENOME, OYK_EMBED_TOP,
			OYK_EMBED_RANDOM };
enum oyk_embed_type { OYK_EMBED_EMBODY = 1, OYK_EMBED_ACTION,
		      OYK_EMBED_RELEASE };

const char *oyk_embed_source_name(enum oyk_embed_source s);

/* An embody_request, defaults filled in. */
struct oyk_embed_request {
	enum oyk_embed_source source;
	char ref[48];        /* the lineage label or genome id */
	int sandbox;
	char name[4 * OYK_EMBED_NAME_MAX + 1]; /* "" when not given */
	int step_hz, budget_ms;
	int auto_respawn, lock_body;
};

/* A client's message, or why it is refused (code and message as the
 * error message carries them). */
struct oyk_embed_msg {
	enum oyk_embed_type type;
	struct oyk_embed_request embody;
	long step;                     /* step_action */
	double action[OYK_JOINT_MAX];  /* clipped to [-1, 1] */
	char code[32];
	char message[200];
};

/* Parse one text message; actions are checked against n_joints. -1 with
 * m->code and m->message when it is refused. */
int oyk_embed_parse(const char *text, size_t len, int n_joints,
		    struct oyk_embed_msg *m);

/* The steps sent and not yet answered, each with its deadline (wall
 * seconds), oldest first. */
struct oyk_embed_steps {
	double budget;
	long step[OYK_EMBED_WAITING];
	double deadline[OYK_EMBED_WAITING];
	int head, n;
	long last_sent, sent, skipped;
	int consecutive; /* skips in a row */
};
void oyk_embed_steps_init(struct oyk_embed_steps *s, int budget_ms);
/* Observation step went out at now. */
void oyk_embed_sent(struct oyk_embed_steps *s, long step, double now);
/* The action for step came: 1 when it was waiting (in time: the count of
 * skips in a row restarts), 0 when it was already skipped or never sent. */
int oyk_embed_answered(struct oyk_embed_steps *s, long step);
/* When step went out, while it waits; NAN otherwise. */
double oyk_embed_sent_at(const struct oyk_embed_steps *s, long step);
/* A refused action for step counts as a skip. */
void oyk_embed_miss(struct oyk_embed_steps *s, long step);
/* The oldest step past its deadline at now, taken as skipped; -1 when
 * none is. */
long oyk_embed_overdue(struct oyk_embed_steps *s, double now);
/* When the oldest waiting step runs out; INFINITY when none waits. */
double oyk_embed_next_deadline(const struct oyk_embed_steps *s);

struct oyk_embed_quota {
	int concurrent;       /* agents live at once per workspace */
	int minutes_per_day;  /* 0: no daily limit */
	int sandbox;          /* the sandbox surface is allowed */
	int sockets;          /* /embed/v1 sockets open at once per key */
};
void oyk_embed_quota(enum oyk_tier tier, struct oyk_embed_quota *q);
/* Minutes the workspace's embodiments used since UTC midnight at now
 * (running ones until now; a dropped one charged half); *ok 0 when the
 * record cannot be read. */
double oyk_embed_minutes_today(struct oyk_db *db, int64_t workspace_id,
			       double now, int *ok);

/* One embodiment in embed_sessions: its start, then its end. */
struct oyk_embed_record {
	int64_t workspace_id, key_id;
	const char *name;
	int sandbox;
	enum oyk_embed_source source;
	const char *creature_id, *genome_id, *lineage;
	double started_at;
};
struct oyk_embed_end {
	double ended_at;
	const char *reason;
	long steps, skipped;
	double distance, lifespan_s;
};
/* The row's id, or -1. */
int64_t oyk_embed_record_start(struct oyk_db *db,
			       const struct oyk_embed_record *r, char *err,
			       size_t errsz);
int oyk_embed_record_end(struct oyk_db *db, int64_t id,
			 const struct oyk_embed_end *e, char *err, size_t errsz);
/* Close the embodiments a server that died (kill -9, a crash) left open,
 * which would otherwise count as running for ever against their
 * workspaces' quotas: reason "server-restart", ended at the last moment
 * the record shows the server alive (the latest start or end of any
 * embodiment; the time the server was down is nobody's). Call before
 * this server records any. How many rows it closed, or -1. */
int oyk_embed_record_recover(struct oyk_db *db, char *err, size_t errsz);
/* Append {"type":"error","code":code,"message":message}. */
void oyk_embed_error(struct oyk_buf *b, const char *code, const char *message);

/* ------------------------------------------------------------------ */
/* agents — the live site's embodied agents (/embed/v1 sessions)       */
/* ------------------------------------------------------------------ */

struct oyk_agents_opts {
	const char *db_path;       /* keys, bodies, the session record */
	const char *biosphere_bin; /* oyk-biosphere, for sandboxes */
	/* one line to the shared World's control channel (stdin); -1 when
	 * the World is not running (service thread) */
	int (*world_write)(void *ctx, const char *line, size_t len);
	/* from other threads: some session has lines from the World (the
	 * caller then pumps its sessions) */
	void (*wake)(void *ctx);
	void (*log)(void *ctx, const char *msg);
	void *ctx;
	double idle_secs; /* a session without a body is closed after;
			     0: OYK_EMBED_IDLE_SECS */
};

struct oyk_agents;
struct oyk_agent;

/* NULL with a message when the db cannot be opened (OYK_DB_SHARED). */
struct oyk_agents *oyk_agents_new(const struct oyk_agents_opts *o, char *err,
				  size_t errsz);
/* Release every body (recorded as stopped) and mark every session to be
 * closed (1001); from then on nothing is written to the World, so the
 * site may be stopped. */
void oyk_agents_shutdown(struct oyk_agents *a);
/* Free the sessions left and a. */
void oyk_agents_free(struct oyk_agents *a);
/* A handshake's key: as oyk_key_check. */
int oyk_agents_auth(struct oyk_agents *a, const char *key,
		    struct oyk_key_owner *owner, char *err, size_t errsz);
/* A session's fair share of the service thread: its client's messages
 * are taken at OYK_EMBED_RATE_PER_HZ x its step rate + OYK_EMBED_RATE_EXTRA
 * a second, in bursts of OYK_EMBED_RATE_BURST_SECS of that; past it the
 * server stops reading the socket (TCP holds the rest back) until the
 * share has refilled (oyk_agent_may_receive). */
#define OYK_EMBED_RATE_PER_HZ 3
#define OYK_EMBED_RATE_EXTRA 30
#define OYK_EMBED_RATE_BURST_SECS 2.0
/* Count one message of s's client (received at now, oyk_clock_mono)
 * against its share: 1 while the share lasts, 0 once it is spent (in
 * debt: messages the server had read already count too), when the
 * caller stops reading the client until oyk_agent_rx_resume_at. */
int oyk_agent_may_receive(struct oyk_agent *s, double now);
/* When s's share has a message again (oyk_clock_mono). */
double oyk_agent_rx_resume_at(const struct oyk_agent *s);
/* How many sessions (sockets) the key has open now (service thread). */
int oyk_agents_sockets(struct oyk_agents *a, int64_t key_id);
/* For GET /api/server (service thread). */
struct oyk_agents_counts {
	int sessions, embodied, sandboxes, sandboxes_stopping;
	long queued_lines;       /* waiting for their clients, all sessions */
	long overflows, idle_closed;
	long paced;              /* times a client's reading was paused */
};
void oyk_agents_counts(struct oyk_agents *a, struct oyk_agents_counts *out);
/* A line of the World (or a sandbox) meant for an agent (types
 * step_observation and embed_*): queued for its session. Any thread. */
void oyk_agents_world_line(struct oyk_agents *a, const char *line, size_t len);
/* The shared World ended: its bodies are gone. Any thread. */
void oyk_agents_world_gone(struct oyk_agents *a);

/* A session for an authenticated socket; user is the caller's. Its
 * session_open waits in the outbox. NULL when out of memory. */
struct oyk_agent *oyk_agent_open(struct oyk_agents *a,
				 const struct oyk_key_owner *owner, void *user);
void *oyk_agent_user(const struct oyk_agent *s);
/* A text message from the client. */
int oyk_agent_message(struct oyk_agent *s, const char *text, size_t len);
/* Take the World's lines and the steps past their budget (at now, wall
 * seconds); call after a wake and at oyk_agent_deadline. */
void oyk_agent_pump(struct oyk_agent *s, double now);
/* When to pump next at the latest; INFINITY: only after a wake. */
double oyk_agent_deadline(const struct oyk_agent *s);
/* Move the next message for the client into out: 1, or 0 when none. */
int oyk_agent_take(struct oyk_agent *s, struct oyk_buf *out);
/* Once the outbox is empty: the close code the socket must close with
 * (and its reason), or 0 to stay open. */
int oyk_agent_close_code(const struct oyk_agent *s, const char **reason);
/* The socket is gone (dropped: without release) or the server stops:
 * the body is released and recorded; s is freed. */
void oyk_agent_close(struct oyk_agent *s, int dropped);

/* ------------------------------------------------------------------ */
/* source — who comes to live in the World (§5's 40/30/30 draw)        */
/* ------------------------------------------------------------------ */

#define OYK_SOURCE_LINEAGE_P 0.40 /* the best of a distinct lineage */
#define OYK_SOURCE_TOP_P 0.30     /* a top-quartile genome; the rest fresh */
/* A lineage draw chooses among this many best lineages (by their best
 * genome's fitness), preferring one not already in the World. */
#define OYK_SOURCE_LINEAGES 16

enum oyk_source_kind { OYK_SOURCE_LINEAGE, OYK_SOURCE_TOP_QUARTILE,
		       OYK_SOURCE_FRESH, OYK_SOURCE_ROSTER,
		       OYK_SOURCE_AGENT /* embodied by an outside agent */ };

/* One drawn genome, and what the World shows of its origin. */
struct oyk_draw {
	struct oyk_genome g;   /* with its recorded fitness, when it has one */
	char lineage[40];      /* "<gen>-<short id>" or "fresh-<short id>" */
	double fitness_origin; /* its recorded fitness; 0 when fresh */
	enum oyk_source_kind kind;
	double density;        /* its geoms, kg/m³: its run's (0: the
				  pinned OYK_DENSITY, as for fresh ones) */
};

struct oyk_source;

/* "lineage", "top_quartile", "fresh" or "roster" (static). */
const char *oyk_source_kind_name(enum oyk_source_kind k);
/* A source over the db at db_path, opened read-only, or over nothing when
 * db_path is NULL. A missing file is no error: draws are fresh until
 * oyk-evolve makes it. NULL with a message when the file is there but is
 * not an oyk db of this schema. */
struct oyk_source *oyk_source_new(const char *db_path, char *err,
				  size_t errsz);
void oyk_source_free(struct oyk_source *s);
/* 1 when the db is open. */
int oyk_source_connected(const struct oyk_source *s);
/* Draw one genome into out: its kind from r with the §5 odds, then a
 * lineage's best (one whose label is not among the n_labels labels, when
 * there is such), a uniform top-quartile genome of all runs, or a fresh
 * random one (ids from id_rng; NULL: the OS). A record that is empty, or
 * cannot be read at the moment, gives a fresh genome and a note saying
 * why (note[0] is '\0' otherwise). s may be NULL (all fresh). -1 only
 * when no genome could be made. */
int oyk_source_draw(struct oyk_source *s, struct oyk_rng *r,
		    struct oyk_rng *id_rng, const char *const *labels,
		    int n_labels, struct oyk_draw *out, char *note,
		    size_t notesz);
/* The two halves of oyk_source_draw: the kind, by the §5 odds (one
 * uniform of r), then a genome of that kind (a fresh one when the record
 * has none of it), so that a candidate can be drawn again by the same
 * rule. */
enum oyk_source_kind oyk_source_pick(struct oyk_rng *r);
int oyk_source_draw_kind(struct oyk_source *s, enum oyk_source_kind kind,
			 struct oyk_rng *r, struct oyk_rng *id_rng,
			 const char *const *labels, int n_labels,
			 struct oyk_draw *out, char *note, size_t notesz);

/* ------------------------------------------------------------------ */
/* sustain — do a genome's gaits last? (the World's filter)            */
/* ------------------------------------------------------------------ */

/* Our extension (oyk(7) THE WORLD): a candidate resident whose sustained
 * distance (oyk-eval --sustain: root travel from 15 s to 60 s) is under
 * 4.5 m (0.1 m/s: the pace of 1 m in 10 s, what the World's liveliness
 * counts) is drawn again by the same rule, up to 3 times, then taken
 * anyway. (1 m, the first default, let through residents that crawl a
 * metre in 45 s: on a --duration 60 record the share of lively windows
 * was 42.9% with it, 50.3% with 4.5 m; tests/bench/liveliness.sh.) */
#define OYK_SUSTAIN_MIN 4.5
#define OYK_SUSTAIN_REDRAWS 3

struct oyk_sustain_opts {
	/* the Lab's record, where measures of its genomes are kept (table
	 * sustain, written beside the evolution); NULL: memory only */
	const char *db_path;
	double seconds;   /* S; 0: OYK_SUSTAIN_SECS */
	double threshold; /* metres; 0: OYK_SUSTAIN_MIN */
	int redraws;      /* 0: OYK_SUSTAIN_REDRAWS; < 0: none */
	/* 1: a candidate not measured yet is queued for a worker thread
	 * and taken (real time: the World never waits); 0: measured at
	 * once (batch runs, where waiting costs nothing and the draws stay
	 * reproducible) */
	int background;
	void (*warn)(void *ctx, const char *msg); /* optional, any thread */
	void *ctx;
};

struct oyk_sustain;

/* A filter (opts copied; strings borrowed); NULL with a message. */
struct oyk_sustain *oyk_sustain_new(const struct oyk_sustain_opts *o,
				    char *err, size_t errsz);
void oyk_sustain_free(struct oyk_sustain *s);
/* 1 when candidate d may be taken (it keeps moving, or, in the
 * background mode, is not measured yet, or it is a fresh genome, which
 * is never measured), 0 when it is a known statue;
 * *distance is its sustained distance, or -1 when unknown. */
int oyk_sustain_check(struct oyk_sustain *s, const struct oyk_draw *d,
		      double *distance);
/* The redraws allowed per draw. */
int oyk_sustain_redraws(const struct oyk_sustain *s);
/* Measures taken (computed here, not found in the record) and found. */
void oyk_sustain_counts(struct oyk_sustain *s, long *measured, long *known);

/* ------------------------------------------------------------------ */
/* biosphere — the World: residents in one model, despawned, replaced  */
/* ------------------------------------------------------------------ */

/* §5 constants, exactly. */
#define OYK_WORLD_HALF_EXTENT 15.0
#define OYK_DESPAWN_OUT_OF_BOUNDS 14.0 /* |root x| or |root y| beyond */
#define OYK_FALLEN_Z 0.10              /* root z below this ... */
#define OYK_FALLEN_LIMIT_SECS 5.0      /* ... for this long */
#define OYK_AGE_OUT_SECS 300.0
#define OYK_RESIDENTS_DEFAULT 10
#define OYK_RESIDENTS_MAX 32
/* Our extension of §5's despawn rules (oyk(7) THE WORLD): a resident
 * whose root stays within this many metres (horizontally) of one point
 * for this long is a statue, despawned as "stalled". */
#define OYK_STALL_DISTANCE 0.05
#define OYK_STALL_SECS 20.0

enum oyk_despawn { OYK_DESPAWN_WANDERED, OYK_DESPAWN_FELL,
		   OYK_DESPAWN_AGED_OUT, OYK_DESPAWN_REBUILD_FAILED,
		   OYK_DESPAWN_RELEASED, /* an embodied agent let go */
		   OYK_DESPAWN_STALLED };

/* One resident: who it is, where it was spawned, and where it lives in
 * the current model (addresses change at every rebuild). */
struct oyk_resident {
	struct oyk_draw who;
	struct oyk_pose pose;
	double born;      /* clock at spawn */
	double low_since; /* clock when its root went below 0.10 m; < 0 above */
	double still_xy[2]; /* where its root has stayed since still_since */
	double still_since;
	int in_model;     /* 0 until a rebuild has placed it */
	int is_new;       /* its resident_spawned is still to be written */
	int body;         /* body id of its seg_0 */
	int qpos, dof;    /* its free joint's qpos and dof addresses */
	int act;          /* its first actuator */
	int sensor;       /* its first sensor value */
	/* an embodied resident (the embedding API): driven by ctrl[], set
	 * from outside, instead of its brain; never replaced when it goes */
	int embodied;
	char slot[16];
	char cid[48];     /* its creature id ("agent-<slot>-<genome>") */
	char name[4 * OYK_EMBED_NAME_MAX + 1];
	double ctrl[OYK_JOINT_MAX];
	int obs_hz;       /* observations per sim second */
	long obs_k;       /* the next observation's number */
	long born_step;   /* the World's step count at its spawn */
	double spawn_xy[2];
	/* what its frames print the same every time: its sizes, and its
	 * head ({"creature_id":…,"lineage":…,"fitness_origin":…) */
	struct oyk_frame_sizes sizes;
	char head[400];
};

struct oyk_biosphere_opts {
	int residents;             /* how many to keep; 0: 10 */
	double age_out;            /* seconds; 0: 300 */
	struct oyk_source *source; /* borrowed; NULL: every draw is fresh */
	struct oyk_rng *rng;       /* draws and poses; borrowed, required */
	struct oyk_rng *id_rng;    /* ids of fresh genomes; NULL: the OS */
	/* optional: one compact JSON event per call (no newline), non-zero
	 * when it could not be written; a warning message */
	int (*event)(void *ctx, const char *json);
	void (*warn)(void *ctx, const char *msg);
	void *ctx;
	/* compiles every rebuilt world; NULL: oyk_sim_compile. A test that
	 * needs a rebuild to fail puts its own here. */
	struct mjModel_ *(*compile)(void *ctx, const char *xml, size_t len,
				    char *err, size_t errsz);
	void *compile_ctx;
	/* a private World for one agent: no residents drawn, bounds ±15 m
	 * (30 × 30 m), no neighbours in observations */
	int sandbox;
	/* the stalled rule: 0 means OYK_STALL_DISTANCE / OYK_STALL_SECS; a
	 * window below 0 turns it off */
	double stall_distance, stall_window;
	/* optional: the sustain filter for draws (borrowed); NULL: the
	 * reference's plain draw */
	struct oyk_sustain *sustain;
};

/* Every clock value `now` below is seconds since the World began on the
 * caller's clock (wall time, or sim time in a batch run): it is the
 * frames' uptime, and ages and the fell rule are measured on it. */

struct oyk_biosphere;

/* "wandered", "fell", "aged_out", "rebuild_failed", "released" or
 * "stalled" (static). */
const char *oyk_despawn_name(enum oyk_despawn why);
/* An empty World (opts copied; what they point to is borrowed). */
struct oyk_biosphere *oyk_biosphere_new(const struct oyk_biosphere_opts *o,
					char *err, size_t errsz);
void oyk_biosphere_free(struct oyk_biosphere *b);
/* Spawn who at pose (NULL: a random one) and rebuild; -1 when full. */
int oyk_biosphere_place(struct oyk_biosphere *b, const struct oyk_draw *who,
			const struct oyk_pose *pose, double now, char *err,
			size_t errsz);
/* Draw residents from the source until the World is full, and rebuild. */
int oyk_biosphere_fill(struct oyk_biosphere *b, double now, char *err,
		       size_t errsz);
/* Take resident i out (resident_despawned), draw its replacement into
 * its slot, and rebuild. */
int oyk_biosphere_despawn(struct oyk_biosphere *b, int i,
			  enum oyk_despawn why, double now, char *err,
			  size_t errsz);
/* One 2 ms physics step: every brain reads its sensor slice and writes
 * its actuators, mj_step, then the despawn rules on clock now, each
 * despawn replaced at once (vacancies left by failed rebuilds are filled
 * a second later). A rebuild MuJoCo refuses drops the newcomer with
 * rebuild_failed; so does an unstable simulation, after going back to
 * the last good state (at most 0.1 s earlier), for the fastest
 * resident. -1 only when no world can be built at all. */
int oyk_biosphere_step(struct oyk_biosphere *b, double now, char *err,
		       size_t errsz);
/* An outside agent's body (the embedding API): slot names it on the
 * control channel, pose NULL for a random one. */
struct oyk_embodiment {
	const char *slot, *name, *lineage;
	const struct oyk_genome *g;
	int hz;                      /* observations per sim second */
	const struct oyk_pose *pose;
	double density;              /* its geoms, kg/m³; 0: OYK_DENSITY */
};
/* Spawn an embodied resident (beside the drawn ones, up to
 * OYK_RESIDENTS_MAX in all; never replaced) and rebuild: its index, or -1
 * with a message (-2 when MuJoCo would not build the World with it: its
 * embed_terminated, reason rebuild_failed, has said so). Events: resident_spawned (with its name), then
 * embed_granted; every step_hz an observation step_observation; when it
 * goes, resident_despawned and embed_terminated. */
int oyk_biosphere_embody(struct oyk_biosphere *b, const struct oyk_embodiment *e,
			 double now, char *err, size_t errsz);
/* The index of the resident embodied as slot, or -1. */
int oyk_biosphere_slot(const struct oyk_biosphere *b, const char *slot);
/* Set embodied resident i's controls (n_joints values, clipped). */
void oyk_biosphere_act(struct oyk_biosphere *b, int i, const double *ctrl);
int oyk_biosphere_count(const struct oyk_biosphere *b);
/* Resident i (borrowed until the next call that changes the roster). */
const struct oyk_resident *oyk_biosphere_resident(const struct oyk_biosphere *b,
						  int i);
/* Sim seconds since the World began (steps × 2 ms, carried over rebuilds). */
double oyk_biosphere_time(const struct oyk_biosphere *b);
/* The current model and data, borrowed until the next rebuild. */
const struct mjModel_ *oyk_biosphere_model(const struct oyk_biosphere *b);
const struct mjData_ *oyk_biosphere_data(const struct oyk_biosphere *b);
/* Append the §9 /biosphere/stream frame (no newline). */
void oyk_biosphere_frame(const struct oyk_biosphere *b, struct oyk_buf *out,
			 double now);
/* Append a biosphere_stats line: residents, spawns and despawns (by
 * reason) and mean lifespan over the last hour, mean resident age. */
void oyk_biosphere_stats(const struct oyk_biosphere *b, struct oyk_buf *out,
			 double now);

/* ------------------------------------------------------------------ */
/* worldrec — the World's record: residents' lives and their contacts  */
/* ------------------------------------------------------------------ */

/* What the World tells its watcher, from inside its own calls. */
enum oyk_watch {
	OYK_WATCH_REBUILT,  /* a new model: newcomers are in, at their spawn
			       state; survivors as they were */
	OYK_WATCH_STEPPED,  /* a physics step, and its despawns, are done */
	OYK_WATCH_LEAVING,  /* resident i goes, for reason why; the model
			       still holds its last state */
};
typedef void (*oyk_biosphere_watcher)(void *ctx,
				      const struct oyk_biosphere *b,
				      enum oyk_watch what, int i,
				      enum oyk_despawn why);
/* (These three are the biosphere module's, lib/biosphere.c.) Set b's
 * one watcher (NULL: none); it only reads b. */
void oyk_biosphere_watch(struct oyk_biosphere *b, oyk_biosphere_watcher fn,
			 void *ctx);
/* Resident i's life number: 1 for the first resident the World ever had,
 * and one more for each newcomer; 0 when there is no resident i. */
long oyk_biosphere_life(const struct oyk_biosphere *b, int i);
/* Physics steps since the World began (carried over rebuilds; back by up
 * to 50 when an unstable simulation was undone). */
long oyk_biosphere_steps(const struct oyk_biosphere *b);

#define OYK_WORLDREC_VERSION 2 /* the record's PRAGMA user_version (2:
				   episodes may end "stalled") */
/* At most this many pairs of residents touch at once. */
#define OYK_TOUCH_MAX (OYK_RESIDENTS_MAX * (OYK_RESIDENTS_MAX - 1) / 2)

/* Pairs of lives (a < b, in increasing order) whose geoms touch. */
struct oyk_touching {
	int n;
	long a[OYK_TOUCH_MAX], b[OYK_TOUCH_MAX];
};
/* The pairs of d's contact list between two different lives; body_life[k]
 * is the life body k belongs to, 0 for none (the floor). */
void oyk_touching_find(struct oyk_touching *t, const struct mjModel_ *m,
		       const struct mjData_ *d, const long *body_life);
/* Put into onset the indexes of cur's pairs that prev does not hold (they
 * began touching); returns how many. */
int oyk_touching_onsets(const struct oyk_touching *prev,
			const struct oyk_touching *cur, int *onset);

/* One oyk-biosphere process, as its sessions row tells it. */
struct oyk_worldrec_session {
	int seeded;          /* 0: the seed came from the OS (NULL) */
	uint64_t seed;
	int hz;              /* samples per sim second, 1..OYK_TRAJ_MAX_HZ */
	int residents;       /* the World's target */
	double age_out;
	int fast;            /* 1: the World's clock is sim time */
	const char *db_path; /* the Lab's record it draws from */
};

struct oyk_worldrec;

/* Open the World record at path, made when missing (WAL), and write the
 * session's row. NULL with a message naming the file when it is not a
 * World record (the Lab's db among them), is of a newer version, or
 * cannot be written. Free with oyk_worldrec_close. */
struct oyk_worldrec *oyk_worldrec_open(const char *path,
				       const struct oyk_worldrec_session *s,
				       char *err, size_t errsz);
/* Record b from now on (it becomes b's watcher): each resident's life,
 * written as an episode when it leaves, and each contact's onset. */
void oyk_worldrec_attach(struct oyk_worldrec *w, struct oyk_biosphere *b);
/* -1 with the message, once, after a write failed: the recording has
 * stopped (the World is not affected); 0 otherwise. */
int oyk_worldrec_check(struct oyk_worldrec *w, char *err, size_t errsz);
/* Write every resident still alive as "stopped", the contacts pending
 * and the session's end, and let go of the World; -1 as check. */
int oyk_worldrec_stop(struct oyk_worldrec *w, char *err, size_t errsz);
/* The session's row id. */
int64_t oyk_worldrec_session_id(const struct oyk_worldrec *w);
/* Close the file (what oyk_worldrec_stop has not written is lost); the
 * World it still watches, if any, must still exist. */
void oyk_worldrec_close(struct oyk_worldrec *w);

/* ------------------------------------------------------------------ */
/* compact — the streams' compact encoding (?format=compact)           */
/* ------------------------------------------------------------------ */

/* The compact encoding of one stream's frames (oyk-serve(1)): a roster
 * text message when what frames hold constant changes, and the poses
 * as a binary message per frame. */
struct oyk_compact;
/* For the World's frames (world 1) or the Lab's (0); NULL when out of
 * memory. */
struct oyk_compact *oyk_compact_new(int world);
void oyk_compact_free(struct oyk_compact *c);
/* Encode the §9 frame line: its binary frame into frame and, when the
 * roster changed with it, the new roster into roster (else roster is
 * left empty). -1 (both empty) when line is not a §9 frame. */
int oyk_compact_frame(struct oyk_compact *c, const char *line, size_t len,
		      struct oyk_buf *roster, struct oyk_buf *frame);

/* ------------------------------------------------------------------ */
/* hub — fan-out of frames and events to subscribers                   */
/* ------------------------------------------------------------------ */

#define OYK_HUB_FRAMES 16   /* frames a stream keeps */
#define OYK_HUB_EVENTS 1024 /* events a stream keeps */

/* One published message. data is NUL-terminated and preceded by the
 * hub's headroom bytes, which whoever sends it may write into (as
 * libwebsockets writes its frame header before the payload). */
struct oyk_hub_msg {
	uint64_t seq; /* order of publication in its stream */
	int event;    /* 1 an event (never skipped), 0 a frame */
	size_t len;
	char *data;
};

/* Where one subscriber is in a stream; plain data, owned by the caller. */
struct oyk_hub_cursor {
	uint64_t next_event, next_frame;
	uint64_t dropped; /* frames skipped because it was behind */
	int want_state;   /* the stream's state is still to be given */
};

struct oyk_hub;

/* A hub of `streams` streams; NULL when out of memory. */
struct oyk_hub *oyk_hub_new(int streams, size_t headroom);
void oyk_hub_free(struct oyk_hub *h);
/* Publish a copy of the len bytes of data (thread-safe); -1 when out of
 * memory. */
int oyk_hub_publish(struct oyk_hub *h, int stream, int event,
		    const char *data, size_t len);
/* A subscriber of stream left (one oyk_hub_join each). */
void oyk_hub_leave(struct oyk_hub *h, int stream);
/* How many subscribers stream has (joined, not yet left). */
int oyk_hub_subscribers(struct oyk_hub *h, int stream);
/* Frames and events published on stream so far. */
void oyk_hub_counts(struct oyk_hub *h, int stream, uint64_t *frames,
		    uint64_t *events);
/* Set the stream's state (a copy of data): the message a subscriber gets
 * first when it joins, before anything else (e.g. the roster the frames
 * refer to; later changes go out as events). -1 when out of memory. */
int oyk_hub_set_state(struct oyk_hub *h, int stream, const char *data,
		      size_t len);
/* Start a subscriber: the stream's state, if any, then every event from
 * now on, and the latest frame. */
void oyk_hub_join(struct oyk_hub *h, int stream, struct oyk_hub_cursor *c);
/* The next message due to c, in publication order: its events all, its
 * frames skipping to the newest when more than half of those kept are
 * waiting. 1 with *out (a reference the caller gives back with
 * oyk_hub_release), 0 when nothing is due, -1 when c has fallen so far
 * behind that an event it has not had is gone. Thread-safe. */
int oyk_hub_next(struct oyk_hub *h, int stream, struct oyk_hub_cursor *c,
		 struct oyk_hub_msg **out);
void oyk_hub_release(struct oyk_hub *h, struct oyk_hub_msg *m);
/* 1 when a message is due to c (oyk_hub_next would give one, or -1), 0
 * otherwise; c is not moved. Thread-safe. */
int oyk_hub_waiting(struct oyk_hub *h, int stream,
		    const struct oyk_hub_cursor *c);

/* ------------------------------------------------------------------ */
/* child — a tool run as a supervised child process                     */
/* ------------------------------------------------------------------ */

struct oyk_child_opts {
	const char *name; /* in messages, e.g. "evolve" */
	/* the command line of the next start (argv[0] looked up in PATH);
	 * called on the supervisor's thread before every start, and must
	 * stay valid until the next call */
	char *const *(*args)(void *ctx);
	int want_stdin;   /* give it a pipe to write to (oyk_child_write);
			     otherwise its stdin is /dev/null */
	/* all optional, called on the supervisor's thread: each line of its
	 * stdout (without the newline; an unfinished last line is dropped);
	 * started (running 1) or ended (running 0, with waitpid's status);
	 * a message worth logging; 0 to hold the next start until
	 * oyk_child_wake */
	void (*line)(void *ctx, const char *line, size_t len);
	void (*state)(void *ctx, int running, int status);
	void (*log)(void *ctx, const char *msg);
	int (*may_start)(void *ctx);
	void *ctx;
	double backoff_min, backoff_max; /* seconds; 0: 0.5 and 30 */
	size_t queue_max; /* stdin bytes queued at most; 0: OYK_CHILD_QUEUE_MAX */
};

/* What a child's stdin may hold queued, not yet read by the child. */
#define OYK_CHILD_QUEUE_MAX (1u << 20)

struct oyk_child;

/* Start supervising: the child is started (when may_start allows), its
 * stdout read, and restarted after it ends, waiting backoff_min seconds,
 * doubled after each death up to backoff_max, reset once a child has
 * lived 30 s. Its stderr is the server's. NULL with a message. */
struct oyk_child *oyk_child_start(const struct oyk_child_opts *o, char *err,
				  size_t errsz);
/* Queue len bytes for the running child's stdin, written whole (never
 * interleaved with another call's) by a thread of the child's own: the
 * caller never waits. 0 when queued; -1 when no child runs (or it has no
 * stdin); -2 when the queue is full (queue_max: the child reads too
 * slowly), nothing queued. Bytes queued for a child that ends are
 * dropped. Thread-safe. */
int oyk_child_write(struct oyk_child *c, const char *data, size_t len);
/* Bytes queued or being written now; *refused (optional) the writes
 * refused as full so far. */
size_t oyk_child_queued(struct oyk_child *c, long *refused);
/* Send sig to the running child's process group; -1 when none runs. */
int oyk_child_signal(struct oyk_child *c, int sig);
/* Send sig to it and start it again at once, without the back-off. */
void oyk_child_restart(struct oyk_child *c, int sig);
/* Look at may_start again. */
void oyk_child_wake(struct oyk_child *c);
/* 1 while a child runs; how many times one was started. */
int oyk_child_running(struct oyk_child *c);
int oyk_child_starts(struct oyk_child *c);
/* Stop supervising: send sig to the child's process group, SIGKILL after
 * grace seconds if it is still there, wait for it, free c. Waits: call it
 * from a thread that may (the agents stop sandboxes on threads of their
 * own). A child also gets SIGTERM when the server dies. */
void oyk_child_stop(struct oyk_child *c, int sig, double grace);

/* ------------------------------------------------------------------ */
/* api — the REST answers of the live site                              */
/* ------------------------------------------------------------------ */

/* What the server knows beyond the record, from its children. */
struct oyk_live_resident {
	char id[OYK_ID_LEN + 1];
	char lineage[40];
	double fitness_origin;
	double born; /* the World's uptime at its spawn */
	int slot;
};

struct oyk_live {
	int biosphere_active;     /* its child is running and has framed */
	double biosphere_uptime;  /* seconds since the World (re)began */
	int residents_count;
	struct oyk_live_resident residents[OYK_RESIDENTS_MAX];
	char biosphere_stats[1024]; /* its latest biosphere_stats, or "" */
	int evolve_running;
	int paused;
	/* the World's control channel (its stdin): bytes queued, writes
	 * refused as full (oyk_child_queued) */
	size_t world_queued;
	long world_refused;
};

struct oyk_api;

/* Answers over the db at db_path, opened read-only once it exists; NULL
 * when out of memory. */
struct oyk_api *oyk_api_new(const char *db_path);
void oyk_api_free(struct oyk_api *a);
/* Answer GET path (query: the raw query string, %-escapes and '+' not
 * yet decoded, or NULL) into out as JSON; returns the HTTP status: 200;
 * 400 on a bad argument or an empty genome id; 404 for an unknown
 * genome, run or endpoint; 503 when the record cannot be read. Paths:
 * /api/stats, /api/lineage (§10 exactly), /api/genome/ID (the stored
 * genome_json, byte for byte), /api/generations?run=&from=&limit=,
 * /api/biosphere, /api/run, and
 * /api/dataset/genomes?limit=&cursor=&run=&generation=&fitness=&lineage=
 * (a page of genomes in rowid order after the cursor, each without its
 * genome_json, and "next_cursor", null at the end; a page reads at most
 * 4096 rows, so a short or empty page with a cursor is not the end; an
 * unknown or repeated parameter is a 400), and
 * /api/dataset/trajectories?genome=ID (as oyk_api_trajectory_new; its
 * format=parquet is not answered here). One thread at a time. */
int oyk_api_get(struct oyk_api *a, const char *path, const char *query,
		const struct oyk_live *live, struct oyk_buf *out);
/* An export that GET /api/dataset/exports asked for. */
struct oyk_api_export;
/* Start the export of /api/dataset/exports?table=T&format=F&filters
 * (query raw, as for oyk_api_get; the filters those of
 * /api/dataset/genomes) on a read-only connection of its own, so that
 * the download is one snapshot however long it takes. Returns it (the
 * caller's, freed with oyk_api_export_free) with *status 200, *type its
 * MIME type (static) and filename "oyk-<table>.<format>"; NULL with
 * *status 400 (a bad or missing table or format, a bad filter, one the
 * table does not have) or 503 (no record yet, or one that cannot be
 * read) and the JSON error in out. */
struct oyk_api_export *oyk_api_export_new(struct oyk_api *a, const char *query,
					  const char **type,
					  char filename[48], int *status,
					  struct oyk_buf *out);
/* The next bytes of the file, as oyk_export_next. */
int oyk_api_export_next(struct oyk_api_export *x, struct oyk_buf *out,
			char *err, size_t errsz);
void oyk_api_export_free(struct oyk_api_export *x);
/* Stop a step of x in progress (from any thread: sqlite3_interrupt on
 * its connection); its next bytes are then an error. */
void oyk_api_export_interrupt(struct oyk_api_export *x);
/* Answer GET /api/dataset/trajectories?genome=ID[&format=json|parquet]
 * (query raw). format=parquet: the trajectories export of that genome
 * (the long format, one row per sample), checked whole before it starts,
 * returned as by oyk_api_export_new with filename
 * "trajectory-<id>.parquet". Otherwise NULL with *status and the answer
 * in out: 200 and the trajectory column by column, {"genome_id",
 * "run_id", "generation" (the run generation that evaluated it), "hz",
 * "n_joints", "n_samples", "fitness" (the genome's), "sha256",
 * "columns": {"t", "fitness_so_far": [n_samples], "joint_angles",
 * "actions": [n_joints][n_samples], "root_velocity": [3][n_samples],
 * "root_pose": [7][n_samples] (x y z qw qx qy qz)}}, values as the
 * export writes them; or the JSON error: 400 a missing or malformed
 * genome id, an unknown format or parameter; 404 an unknown genome, or
 * one whose trajectory was not recorded (the message says which); 500 a
 * damaged trajectory; 503 a record that cannot be read. */
struct oyk_api_export *oyk_api_trajectory_new(struct oyk_api *a,
					      const char *query,
					      const char **type,
					      char filename[64], int *status,
					      struct oyk_buf *out);
/* Count the record now (before serving: on a big record the first count
 * reads its indexes, tens of milliseconds); 0, or -1 when it cannot be
 * read (the requests will say why). */
int oyk_api_warm(struct oyk_api *a);
/* 1 when path is one of the GET endpoints above, /api/dataset/exports
 * and /api/dataset/trajectories among them (for 405 on others). */
int oyk_api_known(const char *path);

/* ------------------------------------------------------------------ */
/* peer — a client's address, and connections counted by address       */
/* ------------------------------------------------------------------ */

#define OYK_PEER_ADDR_MAX 48 /* an IPv6 address, numeric, and its NUL */

struct sockaddr;

/* The numeric address of sa into out (an IPv4 client of a dual-stack
 * socket as a.b.c.d, not ::ffff:a.b.c.d); -1 for another family or a
 * buffer too small. */
int oyk_peer_address(const struct sockaddr *sa, size_t len, char *out,
		     size_t outsz);
/* 1 when addr is one of list's addresses (separated by commas or
 * spaces, compared in canonical form); 0 otherwise. */
int oyk_peer_trusted(const char *list, const char *addr);
/* 0 when every entry of list is a numeric address; -1 naming the first
 * that is not. */
int oyk_peer_list_valid(const char *list, char *err, size_t errsz);
/* The client an X-Forwarded-For value names: its rightmost entry (the
 * one the nearest proxy appended), canonical, into out; -1 when that
 * entry is not an address. */
int oyk_peer_forwarded(const char *xff, char *out, size_t outsz);

/* Connections held by address, in a table of cap addresses (heap; free
 * with oyk_peers_free). */
struct oyk_peers;
struct oyk_peers *oyk_peers_new(size_t cap);
void oyk_peers_free(struct oyk_peers *p);
/* One more connection for addr: its slot (for oyk_peers_give), -1 when
 * addr holds limit already (0: no limit), -2 when the table is full. */
int oyk_peers_take(struct oyk_peers *p, const char *addr, unsigned limit);
/* The connection taken at slot has ended (a slot not held: no-op). */
void oyk_peers_give(struct oyk_peers *p, int slot);
/* Remember that connection key (any pointer, e.g. its wsi) holds slot;
 * -1 for a slot not held. oyk_peers_release(key) then gives it back:
 * 1 when key held one, 0 otherwise. */
int oyk_peers_bind(struct oyk_peers *p, const void *key, int slot);
int oyk_peers_release(struct oyk_peers *p, const void *key);
/* The connections addr holds; with addr NULL, all of them. */
unsigned oyk_peers_held(const struct oyk_peers *p, const char *addr);
/* The addresses holding at least one connection. */
size_t oyk_peers_addresses(const struct oyk_peers *p);

/* ------------------------------------------------------------------ */
/* serve — the live site on one port (libwebsockets)                   */
/* ------------------------------------------------------------------ */

/* hub streams: the §9 ones, and the same in the compact encoding */
enum { OYK_STREAM_LAB, OYK_STREAM_WORLD, OYK_STREAM_LAB_COMPACT,
       OYK_STREAM_WORLD_COMPACT, OYK_STREAMS };

/* Exports (GET /api/dataset/exports, trajectories as Parquet) streaming
 * at once, per client address, and the life of each (oyk-serve(1)). */
#define OYK_EXPORTS_MAX 8
#define OYK_EXPORTS_MAX_LIMIT 256
#define OYK_EXPORTS_PER_CLIENT 2
#define OYK_EXPORT_MAX_LIFE 600.0
/* Connections at once, from one address (trusted proxies aside), and
 * the addresses trusted to forward a client's (oyk-serve(1), LIMITS). */
#define OYK_SERVE_CONNECTIONS 4096
#define OYK_SERVE_PER_ADDRESS 64
#define OYK_SERVE_TRUSTED_PROXIES "127.0.0.1,::1"

struct oyk_serve_opts {
	const char *host;        /* address to listen on; NULL: all */
	int port;
	const char *web_dir;     /* the static pages */
	const char *admin_token; /* NULL: pause and resume answer 403 */
	int idle_timeout;        /* seconds a WebSocket client with messages
				    due may go without taking any before it
				    is closed; 0: 30 */
	struct oyk_hub *hub;     /* OYK_STREAMS streams, headroom LWS_PRE */
	struct oyk_api *api;     /* used on the service thread only */
	/* a snapshot of the live state; pause (1) or resume (0) evolution,
	 * 0 when done */
	void (*live)(void *ctx, struct oyk_live *out);
	int (*pause)(void *ctx, int paused);
	void *ctx;
	volatile int *stop;      /* oyk_server_run returns once it is set
				    (and oyk_server_wake was called) */
	struct oyk_agents *agents; /* /embed/v1; NULL: not served */
	struct oyk_replays *replays; /* /replay; NULL: not served */
	int exports_max;         /* exports streaming at once; 0: OYK_EXPORTS_MAX */
	int exports_per_client;  /* of them per client address; 0: the default */
	double export_max_life;  /* seconds an export (its snapshot) may
				    last; 0: OYK_EXPORT_MAX_LIFE */
	int no_deflate;          /* 1: permessage-deflate is not offered */
	int deflate_compact;     /* 1: offered on ?format=compact streams too */
	const char *tls_cert;    /* PEM certificate (chain) file: everything
				    on the port is TLS; NULL: plain HTTP */
	const char *tls_key;     /* its PEM private key (unencrypted); set
				    with tls_cert, or neither */
	int max_connections;     /* TCP connections at once; 0: the default */
	int max_per_address;     /* of them from one address; 0: the
				    default, < 0: no limit */
	const char *trusted_proxies; /* addresses (commas) whose
				    X-Forwarded-For names the client, and
				    spared the per-address cap; NULL: the
				    default, "": none */
};

struct oyk_server;

/* The MIME type of a file name, by its extension (static). */
const char *oyk_mime_type(const char *path);
/* Where uri leads under root (an absolute, resolved path): "/", "/lab",
 * "/world", "/docs" and "/dataset" are their .html pages; other paths
 * are files under root. 200 with the file's resolved path in out; 404
 * for anything else: a directory, a missing file, a hidden one, any
 * "..", "%" or control character, a link leading out of root; 400 for a
 * uri that is not a path. */
int oyk_static_resolve(const char *root, const char *uri, char *out,
		       size_t outsz);
/* Listen; NULL with a message when the port cannot be had. */
struct oyk_server *oyk_server_new(const struct oyk_serve_opts *o, char *err,
				  size_t errsz);
/* Serve until *stop is set; -1 on a failure of the event loop. */
int oyk_server_run(struct oyk_server *s);
/* Set the ctx its callbacks get (made after the server, before it runs). */
void oyk_server_set_ctx(struct oyk_server *s, void *ctx);
/* The headroom the hub's messages need (LWS_PRE). */
size_t oyk_server_headroom(void);
/* From any thread: new messages in the hub, or *stop was set. */
void oyk_server_wake(struct oyk_server *s);
void oyk_server_free(struct oyk_server *s);

/* ------------------------------------------------------------------ */
/* site — the children oyk-serve composes, and the live state          */
/* ------------------------------------------------------------------ */

struct oyk_site_opts {
	const char *db_path;
	const char *bin_dir;  /* where the oyk-* tools are; NULL: PATH */
	int jobs;             /* oyk-evolve's threads */
	double duration;      /* seconds per evaluation of a new run; 0: 15 */
	double density;       /* creature geoms of a new run, kg/m³; 0: 100 */
	int residents;        /* the World's; 0: 10 */
	int record_hz;        /* oyk-evolve records trajectories at this
				 rate; 0: not */
	double age_out;       /* the World's residents' lifespan; 0: 300 s */
	double stall_window;  /* the World's stalled window (oyk-biosphere
				 --stall-window); 0: its default, < 0: off */
	const char *eval_cmd; /* oyk-evolve --eval-cmd; NULL: in-process */
	double eval_timeout;  /* its --eval-timeout: 0 oyk-evolve's default,
				 < 0 none */
	struct oyk_hub *hub;  /* OYK_STREAMS streams */
	/* optional: the hub has news (from the children's threads); a
	 * message worth logging */
	void (*wake)(void *ctx);
	void (*log)(void *ctx, const char *msg);
	/* optional, from the World's thread: a line for an embodied agent
	 * (kept off the public stream); the World ended */
	void (*agent_line)(void *ctx, const char *line, size_t len);
	void (*world_gone)(void *ctx);
	void *ctx;
};

struct oyk_site;

/* Start the three children: oyk-evolve --resume (or a new open-ended
 * run when the record has none to resume) unless paused, oyk-biosphere,
 * and the Lab renderer oyk-eval --frames --realtime, fed one genome at a
 * time: a new best as soon as it appears (cutting short what is shown),
 * otherwise the best newly evaluated genome of the latest generation,
 * otherwise the last one again. Evolution events and Lab frames go to
 * OYK_STREAM_LAB, the World's lines to OYK_STREAM_WORLD. A child that
 * dies is restarted with back-off. The paused state is the file
 * "<db>.paused". */
struct oyk_site *oyk_site_start(const struct oyk_site_opts *o, char *err,
				size_t errsz);
/* Write a line to the World's control channel (its stdin); -1 when it is
 * not running. Thread-safe. */
int oyk_site_world_write(struct oyk_site *s, const char *line, size_t len);
/* A snapshot of the live state (thread-safe). */
void oyk_site_live(struct oyk_site *s, struct oyk_live *out);
/* Pause (SIGINT: oyk-evolve stops once the generation in flight is
 * committed, and is not started again) or resume (oyk-evolve --resume);
 * -1 when the paused state cannot be recorded. */
int oyk_site_pause(struct oyk_site *s, int paused);
/* Stop every child (evolution commits the generation in flight) and free
 * s. */
void oyk_site_stop(struct oyk_site *s);

/* ------------------------------------------------------------------ */
/* evalcmd — evaluation by an outside command (--eval-cmd)             */
/* ------------------------------------------------------------------ */

/* Run `sh -c cmd`, write the genomes with answered[i] == 0 to its stdin
 * as JSON Lines, and read back lines carrying "id" and "fitness" (any
 * order; duplicates that agree are fine, as GNU parallel may run a job
 * twice). answered[i] is set to 1 and g[i].fitness filled for every
 * genome sent that got one valid answer; a genome with answered[i] == 1
 * on entry is not sent, keeps its fitness, and an answer for it (late,
 * from an evaluator asked before) changes nothing. With timeout > 0 the
 * command's whole process group is killed (SIGTERM, then SIGKILL) once
 * timeout seconds have passed since it was started, and what was
 * answered by then is returned; a command that has answered everything
 * it was sent gets a few seconds more to exit, then is ended too.
 * Returns the number newly answered, or -1 when cmd could not be run
 * (message in err). notes gets a line per oddity seen (garbage,
 * conflicting or unknown answers, a non-zero exit, a timeout). With
 * *stop >= 2 the command is killed and what was answered so far is
 * returned. The caller must ignore SIGPIPE. The command runs in a
 * process group of its own, with OYK_EVAL_DURATION set to duration
 * (oyk-eval's default --duration). */
int oyk_evalcmd_run(const char *cmd, double duration, double timeout,
		    struct oyk_genome *g, int n, int *answered,
		    struct oyk_buf *notes, volatile const int *stop, char *err,
		    size_t errsz);

/* ------------------------------------------------------------------ */
/* evolve — the genetic algorithm of §7 over the SQLite record         */
/* ------------------------------------------------------------------ */

#define OYK_POP_SIZE 20
#define OYK_TOP_K 5
#define OYK_TOURNAMENT 3
#define OYK_FRESH_INTERVAL 10
#define OYK_FRESH_COUNT 4
/* --eval-cmd: each try gets max(OYK_EVAL_TIMEOUT, 40 x the duration)
 * seconds; what is missing is sent again OYK_EVAL_RETRIES times */
#define OYK_EVAL_TIMEOUT 600.0
#define OYK_EVAL_RETRIES 2

struct oyk_progress {
	int64_t run_id;
	long generation;  /* just committed */
	long target;      /* 0 when open-ended */
	double best, mean;
	double evals_per_sec;
	double eta_seconds; /* < 0 when unknown */
};

struct oyk_evolve_opts {
	const char *db_path;
	int seeded;
	uint64_t seed;       /* when seeded; otherwise from the OS */
	long generations;    /* the run's total; 0: until stopped */
	int jobs;            /* evaluation threads */
	double duration;     /* seconds per evaluation; 0: 15 */
	double density;      /* creature geoms, kg/m³, of a new run; 0:
				OYK_DENSITY (a resumed run keeps its own) */
	int resume;          /* continue run resume_run (0: the latest) */
	int64_t resume_run;
	const char *eval_cmd; /* evaluate through this command instead */
	double eval_timeout;  /* seconds an eval_cmd gets per try; 0: the
				 default (OYK_EVAL_TIMEOUT), < 0: none */
	int eval_retries;     /* tries after the first for what is missing;
				 0: the default (OYK_EVAL_RETRIES), < 0: none */
	int record_hz;       /* store each evaluation's trajectory at this
				rate (1..OYK_TRAJ_MAX_HZ); 0: none. Not with
				eval_cmd */
	/* callbacks, all optional: one compact JSON event per call (no
	 * newline); a warning message; progress after each generation */
	int (*event)(void *ctx, const char *json);
	void (*warn)(void *ctx, const char *msg);
	void (*progress)(void *ctx, const struct oyk_progress *p);
	void *ctx;
	/* set asynchronously (a signal handler): 1 stops after the generation
	 * in flight is committed, 2 abandons it */
	volatile const int *stop;
};

/* §7 selection over a population of n sorted best first: three uniform
 * indices (with replacement); the lowest index wins. */
int oyk_tournament(struct oyk_rng *r, int n);
/* Run (or resume) an evolution until its target, a stop request, or a
 * failure. 0 when it ended cleanly (the db holds every committed
 * generation), -1 with a message otherwise; a failed generation is never
 * partly committed. */
int oyk_evolve(const struct oyk_evolve_opts *o, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* verify — re-simulating the record against what it says              */
/* ------------------------------------------------------------------ */

/* What to verify: genomes of run (0: every run), or the one genome; a
 * uniform sample of sample of them (0: all), drawn with seed. */
struct oyk_verify_opts {
	int64_t run;
	const char *genome;
	long sample;
	uint64_t seed;
	int jobs;
};

/* The verdict on one genome. Evaluation is deterministic, so a genome
 * reproduces exactly: the same fitness to the bit and, when it has a
 * trajectory, the same content hash at the stored rate. */
struct oyk_verify_result {
	char id[OYK_ID_LEN + 1];
	int64_t run_id;
	long generation;         /* the run generation that evaluated it */
	double fitness;          /* as stored */
	double replayed_fitness;
	int fitness_ok;
	int has_traj;
	int hz;
	long samples;            /* stored */
	char sha256[65];         /* stored */
	int stored_ok;           /* the blob holds what its hash says */
	char replayed_sha256[65];
	int replayed_ok;         /* the replay's hash is the stored one */
	int ok;                  /* all of the above */
	char error[420];         /* why not, when it could not be replayed */
};

struct oyk_verify;

/* A verification over db (borrowed, open for reading). NULL with a
 * message when the selection cannot be read. */
struct oyk_verify *oyk_verify_new(struct oyk_db *db,
				  const struct oyk_verify_opts *o, char *err,
				  size_t errsz);
/* The next verdict, in rowid order of the genomes: 1 with out filled, 0 at
 * the end, -1 with a message when the record cannot be read. */
int oyk_verify_next(struct oyk_verify *v, struct oyk_verify_result *out,
		    char *err, size_t errsz);
/* How many genomes the selection holds (after sampling). */
long oyk_verify_total(const struct oyk_verify *v);
void oyk_verify_free(struct oyk_verify *v);
/* Append one verdict as a compact JSON object (no newline). */
void oyk_verify_print(struct oyk_buf *b, const struct oyk_verify_result *r);

/* ------------------------------------------------------------------ */
/* parquet — a minimal Apache Parquet file writer                      */
/* ------------------------------------------------------------------ */

/* Flat schemas only: each column is a required or optional (nullable)
 * INT64, DOUBLE, FLOAT (given as d, stored rounded to float32) or UTF-8
 * string (BYTE_ARRAY with the STRING logical type). Data pages are PLAIN encoded, uncompressed, format version 1
 * pages (definition levels of an optional column as one RLE/bit-packed
 * stream, 4-byte length prefixed); one data page per column chunk. A row
 * group is flushed when it holds max_group_rows rows or about
 * max_group_bytes bytes of values, whichever comes first; the footer
 * (FileMetaData, Thrift compact protocol) carries per-chunk statistics
 * (null_count; min and max of INT64 and DOUBLE columns) and the key-value
 * metadata. Bytes go out through sink in order, never sought back:
 * stdout works. */
enum oyk_pq_type { OYK_PQ_INT64, OYK_PQ_DOUBLE, OYK_PQ_STRING, OYK_PQ_FLOAT };

struct oyk_pq_column {
	const char *name;
	enum oyk_pq_type type;
	int nullable;
};

/* One value of a row: null (nullable columns only), else i, d, or s with
 * len bytes (not NUL-terminated; copied). */
struct oyk_pq_value {
	int null;
	int64_t i;
	double d;
	const char *s;
	size_t len;
};

/* Where the file's bytes go: 0, or -1 to stop the writer (its error
 * becomes "cannot write"). */
typedef int (*oyk_pq_sink)(void *ctx, const void *data, size_t len);

struct oyk_pq_writer;

/* A writer of ncols columns (copied, names too); the magic is written
 * at once. 0 for max_group_rows / max_group_bytes: 1,000,000 rows / 32
 * MiB. NULL with a message on a bad schema or a failed write. Free with
 * oyk_pq_close (the footer) or oyk_pq_free (abandon). */
struct oyk_pq_writer *oyk_pq_new(const struct oyk_pq_column *cols, int ncols,
				 size_t max_group_rows, size_t max_group_bytes,
				 oyk_pq_sink sink, void *ctx, char *err,
				 size_t errsz);
/* Add a key-value pair to the footer's metadata (copied); before close. */
int oyk_pq_meta(struct oyk_pq_writer *w, const char *key, const char *value,
		char *err, size_t errsz);
/* Append one row (ncols values in column order); may flush a row group. */
int oyk_pq_row(struct oyk_pq_writer *w, const struct oyk_pq_value *v,
	       char *err, size_t errsz);
/* Flush the last row group, write the footer, free w (in every case). */
int oyk_pq_close(struct oyk_pq_writer *w, char *err, size_t errsz);
/* Free w without finishing the file. NULL is a no-op. */
void oyk_pq_free(struct oyk_pq_writer *w);

/* ------------------------------------------------------------------ */
/* export — the record's tables as JSON Lines, CSV or Parquet           */
/* ------------------------------------------------------------------ */

enum oyk_export_table {
	OYK_TABLE_GENOMES, OYK_TABLE_GENERATIONS, OYK_TABLE_POPULATIONS,
	OYK_TABLE_LINEAGE, OYK_TABLE_RUNS, OYK_TABLE_TRAJECTORIES,
};
enum oyk_export_format { OYK_FORMAT_JSONL, OYK_FORMAT_CSV, OYK_FORMAT_PARQUET };

/* What rows to export; a filter that does not apply to the table (a
 * fitness range for runs, say) is an error. */
struct oyk_export_filter {
	int64_t run;             /* 0: every run */
	int has_generation;
	long generation_min, generation_max;
	int has_fitness;
	double fitness_min, fitness_max;
	const char *lineage;     /* a lineage label, or NULL */
	const char *genome;      /* one genome id, or NULL */
	int joints;              /* only creatures with this many joints; 0:
				    any */
};

/* Set one filter from its text form, as the CLI options and the REST
 * query take them: key "run" (a run id >= 1), "generation" ("MIN:MAX",
 * whole numbers, either side may be empty for open), "fitness"
 * ("MIN:MAX", reals, either side may be empty), "lineage" (a label;
 * value must outlive f). -1 with a message naming the key and the
 * value on a malformed or empty range, MIN > MAX, or an unknown key. */
int oyk_export_filter_set(struct oyk_export_filter *f, const char *key,
			  const char *value, char *err, size_t errsz);
/* Table and format by name ("genomes", "csv"...); -1 if unknown. */
int oyk_export_table_of(const char *name);
int oyk_export_format_of(const char *name);
const char *oyk_export_table_name(enum oyk_export_table t);
const char *oyk_export_format_name(enum oyk_export_format f);

struct oyk_export;

/* An export of table in format from db (open, read-only is enough; not
 * owned). NULL with a message on a filter the table does not have. */
struct oyk_export *oyk_export_new(struct oyk_db *db, enum oyk_export_table t,
				  enum oyk_export_format f,
				  const struct oyk_export_filter *filter,
				  char *err, size_t errsz);
/* Do a bounded step of the export (about 64 kB of rows read) and append
 * what of the file it made to out (possibly nothing, while a Parquet row
 * group fills; a whole row group when one is flushed): 1 while there is
 * more, 0 at the end (the last bytes appended), -1 with a message. The
 * rows are read in one snapshot (one read transaction, held until the end
 * or the free), so a writer meanwhile changes nothing in the file. */
int oyk_export_next(struct oyk_export *e, struct oyk_buf *out, char *err,
		    size_t errsz);
/* Rows written so far. */
int64_t oyk_export_rows(const struct oyk_export *e);
void oyk_export_free(struct oyk_export *e);
/* The dataset card (Markdown) of the record into out: tables, columns,
 * counts, provenance, how to load the files. */
int oyk_export_card(struct oyk_db *db, struct oyk_buf *out, char *err,
		    size_t errsz);
/* Whether the file at path is one oyk-export writes, so that -o may
 * replace it: empty; Parquet whose footer has the key oyk.dataset_schema;
 * a card (first line "# oyk dataset", then "Made by oyk "); CSV whose
 * first line is a table's header; JSON Lines whose first line is an
 * object with exactly a table's columns, in order. 1 yes, 0 no, -1 with
 * a message when it cannot be read. */
int oyk_export_is_own(const char *path, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* minari — the trajectories as a Minari dataset (HDF5)                */
/* ------------------------------------------------------------------ */

#define OYK_MINARI_VERSION "0.5.1" /* the Minari whose standard is written */
#define OYK_MINARI_ID_MAX 200

struct oyk_minari_opts {
	const char *dir;        /* the dataset goes to dir/<dataset_id>;
				   folders on the way are made */
	const char *dataset_id; /* NULL: "oykos/lab-j<joints>-v0" */
	int force;              /* replace an existing dir/<dataset_id> */
	const char *author;     /* NULL: "oyk" */
	const char *code_permalink; /* NULL: oyk's version and tools */
	/* optional: one message per trajectory left out (damaged) */
	void (*warn)(void *ctx, const char *msg);
	void *ctx;
	volatile int *stop;     /* optional: once set (by a signal handler,
				   say), the write stops, leaving nothing */
};

enum oyk_minari_status {
	OYK_MINARI_WRITTEN,  /* the dataset is in place */
	OYK_MINARI_FAILED,   /* the record, a write */
	OYK_MINARI_USAGE,    /* a bad dataset id */
	OYK_MINARI_MIXED,    /* the selection has several joint counts
				and the filter chose none */
	OYK_MINARI_EMPTY,    /* nothing selected */
	OYK_MINARI_EXISTS,   /* dir/<dataset_id> is there, no force */
	OYK_MINARI_DAMAGED,  /* every selected trajectory was damaged */
	OYK_MINARI_STOPPED,  /* *stop was set */
};

struct oyk_minari_report {
	enum oyk_minari_status status;
	int joints;                    /* the dataset's joint count */
	char dataset_id[OYK_MINARI_ID_MAX + 1];
	char path[4096];               /* dir/<dataset_id> */
	int64_t episodes, steps;       /* written (0 on failure) */
	int64_t skipped;               /* damaged trajectories left out */
	/* selected trajectories per joint count, before the joints filter */
	int64_t by_joints[OYK_JOINT_MAX + 1];
};

/* 0 when id is a dataset id Minari loads and a path below a folder:
 * "(namespace/)name-vN" of letters, digits, '_' and '-'; -1 with a
 * message otherwise. */
int oyk_minari_id_check(const char *id, char *err, size_t errsz);
/* Write the trajectories f selects (every filter of oyk_export_filter;
 * generation is the run generation that evaluated the genome), read in
 * one snapshot of db, as the Minari dataset o->dir/<dataset_id>: one
 * episode per trajectory in the order stored, of the one joint count f
 * chooses or the selection has. It is made in a hidden folder beside
 * its place and renamed into it, so that it is there whole or not at
 * all. A trajectory whose content does not match its SHA-256, or that
 * cannot be decoded, is left out with a warning and counted in
 * rep->skipped. 0 when written; -1 with a message and rep->status
 * saying why (the mixed case's message: "trajectories of 2, 3 and 5
 * joints"). */
int oyk_minari_write(struct oyk_db *db, const struct oyk_export_filter *f,
		     const struct oyk_minari_opts *o,
		     struct oyk_minari_report *rep, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* render — one evaluation drawn by MuJoCo's renderer, offscreen       */
/* ------------------------------------------------------------------ */

#define OYK_RENDER_MIN_SIZE 16
#define OYK_RENDER_MAX_SIZE 4096
#define OYK_RENDER_MAX_FPS 500 /* one frame per physics step */

enum oyk_render_camera { OYK_RENDER_FOLLOW, OYK_RENDER_SIDE, OYK_RENDER_TOP };

/* Called with each frame, RGB rows top down (width·height·3 bytes);
 * nonzero stops the rendering. */
typedef int (*oyk_render_sink)(void *ctx, const unsigned char *rgb,
			       int width, int height);

struct oyk_render_opts {
	int fps;            /* frames per second of sim time */
	double duration;    /* seconds of evaluation; 0: OYK_EVAL_DURATION */
	double density;     /* creature geoms, kg/m³; 0: OYK_DENSITY */
	int still;          /* one frame, the video's frame at `at` */
	double at;          /* the still's sim time; < 0: the end */
	enum oyk_render_camera camera;
	int overlay;        /* generation, id, time, fitness so far */
	int no_shadows;     /* skip the sun's shadow pass (twice as fast) */
	oyk_render_sink frame;
	void *ctx;
};

struct oyk_render_result {
	struct oyk_eval_result eval; /* the evaluation, as oyk_eval_run's */
	long frames;                 /* frames handed to the sink */
	double frame_t;              /* the last drawn frame's sim time */
	double frame_fitness;        /* and its fitness so far */
	int mujoco_failed;           /* on failure: MuJoCo's, not the sink's */
};

struct oyk_renderer;
/* An offscreen GL context (EGL, Mesa's surfaceless platform) for frames
 * of width × height; NULL with a message starting "no gl context" when
 * there is none. Free with oyk_render_free. */
struct oyk_renderer *oyk_render_new(int width, int height, char *err,
				    size_t errsz);
void oyk_render_free(struct oyk_renderer *r);
/* Evaluate g exactly as oyk_eval_run does and hand o->frame its frames:
 * a video has round(duration·fps) frames, frame i the state at sim time
 * (i + 1)/fps (the last, the end of the evaluation; a creature that fell
 * holds its last frame); a still one frame, the first sample at or after
 * `at`. 0 on success; -1 with a message, res->mujoco_failed saying
 * whether MuJoCo could not compile or simulate g. */
int oyk_render_genome(struct oyk_renderer *r, const struct oyk_genome *g,
		      const struct oyk_render_opts *o,
		      struct oyk_render_result *res, char *err, size_t errsz);

enum oyk_render_format { OYK_RENDER_NONE, OYK_RENDER_MP4, OYK_RENDER_WEBM,
			 OYK_RENDER_GIF, OYK_RENDER_PNG };
/* The format a file name's extension asks for (case-insensitive). */
enum oyk_render_format oyk_render_format_of(const char *path);

struct oyk_render_out;
/* An encoder writing path in the format its extension names: Debian's
 * ffmpeg ($OYK_FFMPEG, else ffmpeg on PATH) fed raw RGB on a pipe (the
 * caller ignores SIGPIPE). Close with oyk_render_out_close. */
struct oyk_render_out *oyk_render_out_open(const char *path, int width,
					   int height, int fps, char *err,
					   size_t errsz);
/* An oyk_render_sink writing one frame to the encoder at ctx. */
int oyk_render_out_frame(void *ctx, const unsigned char *rgb, int width,
			 int height);
/* Finish the file and free o: 0 when the encoder succeeded, -1 with its
 * last message otherwise. NULL is a no-op. */
int oyk_render_out_close(struct oyk_render_out *o, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* tree — a run's family tree: REST nodes, ancestry, Newick            */
/* ------------------------------------------------------------------ */

#define OYK_TREE_LIMIT 10000     /* nodes per page by default */
#define OYK_TREE_MAX_LIMIT 50000 /* and at most */

struct sqlite3;
/* Answer GET /api/lineage/tree?run=ID&root=ID&depth=N&limit=N&after=C
 * (query raw, every argument optional) from h (NULL: no record yet)
 * into out: the run's genomes (run: the latest; root: only its subtree;
 * depth: born at most N generations after the root, or the run's start)
 * ordered by birth generation and id, at most limit of them, "next" the
 * cursor of the page after. The HTTP status. */
int oyk_tree_nodes(struct sqlite3 *h, const char *query, struct oyk_buf *out);
/* Answer GET /api/genome/ID/ancestry: the genome, its parent, ... up to
 * its founder. The HTTP status. */
int oyk_tree_ancestry(struct sqlite3 *h, const char *id, struct oyk_buf *out);
/* Append the family tree of run (0: every run, one line each) in
 * Newick: labels the first 8 hex digits of the ids, branch lengths in
 * generations between births. 0, or -1 with a message. */
int oyk_tree_newick(struct oyk_db *db, int64_t run, struct oyk_buf *out,
		    char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* curves — a run's course by generation, and its figure               */
/* ------------------------------------------------------------------ */

#define OYK_CURVES_MAX 4 /* runs overlaid in one figure */

/* SQL for the number of lineages alive in generation g (g the
 * generations table's alias): the distinct founders of its population. */
#define OYK_LINEAGES_ALIVE_SQL                                              \
	"(SELECT count(DISTINCT l.root_id) FROM populations p JOIN lineage l " \
	"ON l.genome_id = p.genome_id WHERE p.run_id = g.run_id AND "          \
	"p.generation = g.generation)"

/* One run's course: per generation (in order) its best and mean fitness
 * and the lineages alive, and the run's seed and settings. */
struct oyk_curve {
	int64_t run_id;
	int64_t seed;
	double started_at;
	long target;       /* generations meant; -1 when not stored */
	double duration;   /* s of sim time per evaluation */
	double density;    /* kg/m³ */
	long n;
	long *gen;
	double *best, *mean;
	long *alive;
};
/* Load run's course (c replaced); -1 with a message ("no run N"). */
int oyk_curve_load(struct oyk_db *db, int64_t run, struct oyk_curve *c,
		   char *err, size_t errsz);
void oyk_curve_free(struct oyk_curve *c);
/* The ids of the newest max runs, oldest first: how many, or -1. */
int oyk_curves_runs(struct oyk_db *db, int64_t *runs, int max, char *err,
		    size_t errsz);
/* Append the SVG figure of n curves (at most OYK_CURVES_MAX) overlaid:
 * best (solid) and mean (dashed) fitness above, lineages alive below,
 * one colour per run, a legend with each run's seed and settings. */
void oyk_curves_svg(const struct oyk_curve *c, int n, const char *title,
		    struct oyk_buf *b);

/* ------------------------------------------------------------------ */
/* replay — one stored genome's evaluation streamed to one client      */
/* ------------------------------------------------------------------ */

#define OYK_REPLAY_DEFAULT 4 /* replays at once, by default */
#define OYK_REPLAY_MAX 64

struct oyk_replay_opts {
	const char *db_path;  /* the record (read-only) */
	const char *eval_bin; /* oyk-eval */
	int max;              /* replays at once; 0: OYK_REPLAY_DEFAULT */
	void (*wake)(void *ctx); /* a replay has a line (any thread) */
	void *ctx;
};
struct oyk_replays;
struct oyk_replay;
/* The replays of one server; NULL when out of memory. */
struct oyk_replays *oyk_replays_new(const struct oyk_replay_opts *o);
/* Kill every replay's child and free rs. */
void oyk_replays_free(struct oyk_replays *rs);
/* Start replaying genome id on a thread of its own, which reads the
 * record (no SQL on the caller's thread): from its recorded trajectory
 * when there is one, else by `oyk-eval --frames --realtime` with its
 * run's duration and density, a child bounded to that duration plus
 * 30 s. NULL with a JSON refusal ({"type":"replay_refused","reason",
 * "retry_after"}) in refusal when id is malformed or the cap is reached
 * (*busy 1 then); a well-formed id not in the record is refused by the
 * replay itself (oyk_replay_refused). */
struct oyk_replay *oyk_replay_start(struct oyk_replays *rs, const char *id,
				    struct oyk_buf *refusal, int *busy);
/* The next line for the client into out: 1, 0 when none yet, -1 when the
 * replay is over and every line was taken. */
int oyk_replay_next(struct oyk_replay *r, struct oyk_buf *out);
/* 1 when the genome was not in the record (or the record could not be
 * read): the replay's one line is its replay_refused, and it is closed
 * as refused. Known once oyk_replay_next has returned -1. */
int oyk_replay_refused(const struct oyk_replay *r);
/* The client left (or was given everything): r is not used again. */
void oyk_replay_stop(struct oyk_replay *r);
/* Replays running now. */
int oyk_replays_running(struct oyk_replays *rs);

#endif /* OYK_H */
