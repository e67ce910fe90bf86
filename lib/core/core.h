/*
 * core.h — liboyk's core layer (lib/core/): the creature (genome,
 * variation, brain, MJCF), its simulation and evaluation in MuJoCo, its
 * trajectory, the evaluation pool and outside evaluators, the offscreen
 * renderer, and the World (biosphere). Depends on base, MuJoCo, zlib and
 * libcrypto; knows nothing of SQLite or the network.
 */
#ifndef OYK_CORE_H
#define OYK_CORE_H

#include "base/base.h"

/* ------------------------------------------------------------------ */
/* genome — the schema of oyk(7) GENOME: validate, parse, print       */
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
/* Read the next genome record of l, skipping blank lines. Returns 1 with
 * g (and *obj, the record's JSON, which the caller json_decref()s, when
 * obj is non-NULL) filled; 0 at the end; 2 when the record is rejected,
 * with "NAME:LINE: what" in err; -1 on a read error. */
int oyk_genome_next(struct oyk_lines *l, struct oyk_genome *g, json_t **obj,
		    char *err, size_t errsz);
/* Append g as one compact JSON object (no newline) in the pinned key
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
/* variation — random founders and the mutation operators             */
/* ------------------------------------------------------------------ */

/* The constants of oyk-evolve(1) Algorithm, exactly. */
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
/* Make child from parent with every operator (oyk-evolve(1)): new id (from id_rng, NULL:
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
/* eval — the fitness rule, and an evaluation sample by sample          */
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
/* Evaluate g by the pinned rule (oyk(7) PHYSICS). Returns 0, or with the
 * message in err OYK_E_MUJOCO when MuJoCo could not compile or build the
 * model, OYK_E_UNSTABLE when the simulation went unstable (-1 for
 * anything else). opts may be NULL. Deterministic: same genome, same
 * result. */
int oyk_eval_run(struct oyk_evaluator *ev, const struct oyk_genome *g,
		 const struct oyk_eval_opts *opts, struct oyk_eval_result *res,
		 char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* frames — an evaluation's samples as the streams' frames             */
/* ------------------------------------------------------------------ */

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

/* Append one /stream frame (oyk(7) FRAMES; no newline) for the sample s of genome g;
 * z: g's sizes (oyk_frame_sizes), or NULL to print them now. */
void oyk_frame_print(struct oyk_buf *b, const struct oyk_genome *g,
		     const struct oyk_frame_sizes *z,
		     const struct oyk_eval_sample *s);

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
/* Append the /stream frame (oyk(7) FRAMES; no newline) of trajectory t at time at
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

/* ------------------------------------------------------------------ */
/* draw — who a resident of the World is, and by which rule it came    */
/* ------------------------------------------------------------------ */

/* The World's draw (oyk(7)): 40% the best of a distinct lineage, 30% a
 * top-quartile genome, the rest fresh random ones. The record's side of
 * it is record.h's source; the World only picks the rule. */
#define OYK_DRAW_LINEAGE_P 0.40 /* the best of a distinct lineage */
#define OYK_DRAW_TOP_P 0.30     /* a top-quartile genome; the rest fresh */

enum oyk_draw_kind { OYK_DRAW_LINEAGE, OYK_DRAW_TOP_QUARTILE,
		       OYK_DRAW_FRESH, OYK_DRAW_ROSTER,
		       OYK_DRAW_AGENT /* embodied by an outside agent */ };

/* One drawn genome, and what the World shows of its origin. */
struct oyk_draw {
	struct oyk_genome g;   /* with its recorded fitness, when it has one */
	char lineage[40];      /* "<gen>-<short id>" or "fresh-<short id>" */
	double fitness_origin; /* its recorded fitness; 0 when fresh */
	enum oyk_draw_kind kind;
	double density;        /* its geoms, kg/m³: its run's (0: the
				  pinned OYK_DENSITY, as for fresh ones) */
};

/* "lineage", "top_quartile", "fresh", "roster" or "agent" (static). */
const char *oyk_draw_kind_name(enum oyk_draw_kind k);
/* The rule of the next draw, by the odds above: one uniform of r. */
enum oyk_draw_kind oyk_draw_pick(struct oyk_rng *r);
/* A fresh random genome into out (cleared first; ids from id_rng, NULL:
 * the OS), labelled "fresh-<short id>"; -1 with a message when none
 * could be made. */
int oyk_draw_fresh(struct oyk_draw *out, struct oyk_rng *r,
		   struct oyk_rng *id_rng, char *err, size_t errsz);

/* ------------------------------------------------------------------ */
/* biosphere — the World: residents in one model, despawned, replaced  */
/* ------------------------------------------------------------------ */

/* What the World gives a resident an outside agent drives: observations
 * per sim second, the characters of its name, and how near the others
 * must be to be its neighbours (the embedding API's OYK_EMBED_HZ,
 * OYK_EMBED_NAME_MAX and OYK_EMBED_NEIGHBOR_RADIUS are these). */
#define OYK_AGENT_HZ 60
#define OYK_AGENT_HZ_MAX 100
#define OYK_AGENT_NAME_MAX 32
#define OYK_AGENT_NEIGHBOR_RADIUS 5.0

/* The World's constants (oyk(7) THE WORLD), exactly. */
#define OYK_WORLD_HALF_EXTENT 15.0
#define OYK_DESPAWN_OUT_OF_BOUNDS 14.0 /* |root x| or |root y| beyond */
#define OYK_FALLEN_Z 0.10              /* root z below this ... */
#define OYK_FALLEN_LIMIT_SECS 5.0      /* ... for this long */
#define OYK_AGE_OUT_SECS 300.0
#define OYK_RESIDENTS_DEFAULT 10
#define OYK_RESIDENTS_MAX 32
/* Our extension of the despawn rules (oyk(7) THE WORLD): a resident
 * whose root stays within this many metres (horizontally) of one point
 * for this long is a statue, despawned as "stalled". (10 s, not the 20 s
 * first planned: on the 200-generation --duration 60 record of seed 1
 * the share of lively resident windows was 47% with 20 s and 68% with
 * 10 s; tests/bench/liveliness.sh.) */
#define OYK_STALL_DISTANCE 0.05
#define OYK_STALL_SECS 10.0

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
	char name[4 * OYK_AGENT_NAME_MAX + 1];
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
	/* optional: who comes to live here. draw gives a resident of the
	 * rule kind (oyk_draw_pick chose it), not one of the n_labels
	 * lineages in the World when it can, with a warning in note ("":
	 * none); -1 with the reason in note when none could be made.
	 * NULL: every draw is fresh (oyk_draw_fresh). oyk-biosphere wires
	 * it to the record's oyk_source_draw_kind. */
	int (*draw)(void *ctx, enum oyk_draw_kind kind, struct oyk_rng *r,
		    struct oyk_rng *id_rng, const char *const *labels,
		    int n_labels, struct oyk_draw *out, char *note,
		    size_t notesz);
	/* optional: 0 when a candidate should be drawn again by the same
	 * rule (a statue: the sustain filter), at most redraws times; NULL:
	 * oykos's plain draw */
	int (*keep)(void *ctx, const struct oyk_draw *d);
	int redraws;
	void *draw_ctx; /* for draw and keep */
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
 * OYK_RESIDENTS_MAX in all; never replaced) and rebuild: its index, or
 * with a message OYK_E_INPUT when it is refused (the World full, a slot
 * that is no name or is taken), OYK_E_MUJOCO when MuJoCo would not build
 * the World with it (its embed_terminated, reason rebuild_failed, has
 * said so), -1 when the World itself cannot go on (no World MuJoCo will
 * build, an event not written). Events: resident_spawned (with its name), then
 * embed_granted; every step_hz an observation step_observation; when it
 * goes, resident_despawned and embed_terminated. */
int oyk_biosphere_embody(struct oyk_biosphere *b, const struct oyk_embodiment *e,
			 double now, char *err, size_t errsz);
/* The index of the resident embodied as slot, or -1. */
int oyk_biosphere_slot(const struct oyk_biosphere *b, const char *slot);
int oyk_biosphere_count(const struct oyk_biosphere *b);
/* Resident i (borrowed until the next call that changes the roster). */
const struct oyk_resident *oyk_biosphere_resident(const struct oyk_biosphere *b,
						  int i);
/* Sim seconds since the World began (steps × 2 ms, carried over rebuilds). */
double oyk_biosphere_time(const struct oyk_biosphere *b);
/* The current model and data, borrowed until the next rebuild. */
const struct mjModel_ *oyk_biosphere_model(const struct oyk_biosphere *b);
const struct mjData_ *oyk_biosphere_data(const struct oyk_biosphere *b);
/* Append the /biosphere/stream frame (oyk(7) FRAMES; no newline). */
void oyk_biosphere_frame(const struct oyk_biosphere *b, struct oyk_buf *out,
			 double now);
/* Append a biosphere_stats line: residents, spawns and despawns (by
 * reason) and mean lifespan over the last hour, mean resident age. */
void oyk_biosphere_stats(const struct oyk_biosphere *b, struct oyk_buf *out,
			 double now);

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
/* Set b's one watcher (NULL: none); it only reads b. */
void oyk_biosphere_watch(struct oyk_biosphere *b, oyk_biosphere_watcher fn,
			 void *ctx);
/* Resident i's life number: 1 for the first resident the World ever had,
 * and one more for each newcomer; 0 when there is no resident i. */
long oyk_biosphere_life(const struct oyk_biosphere *b, int i);
/* Physics steps since the World began (carried over rebuilds; back by up
 * to 50 when an unstable simulation was undone). */
long oyk_biosphere_steps(const struct oyk_biosphere *b);

/* ------------------------------------------------------------------ */
/* control — the World's control channel (embody, act, release)        */
/* ------------------------------------------------------------------ */

struct oyk_control_opts {
	struct oyk_biosphere *b; /* borrowed: the World the lines drive */
	/* optional: an answer for an agent (an embed_refused line, no
	 * newline), to go where the World's events go */
	void (*answer)(void *ctx, const char *line);
	/* optional: line lineno of the channel is no message (why) */
	void (*reject)(void *ctx, long lineno, const char *why);
	/* optional: 1 once the World's output has failed (nothing more is
	 * answered or reported) */
	int (*stopped)(void *ctx);
	void *ctx;
};

struct oyk_control;

/* A channel over o (copied); NULL when out of memory. */
struct oyk_control *oyk_control_new(const struct oyk_control_opts *o);
void oyk_control_free(struct oyk_control *c);
/* The n bytes the channel gave next, split anywhere: each whole line is
 * carried out at World time now (oyk-biosphere(1) CONTROL CHANNEL): an
 * embody is granted or answered embed_refused, an act sets the
 * resident's motors, a release despawns it. 0, or -1 with the reason
 * when the World cannot go on (MuJoCo would build no World, a despawn
 * not written); the bytes after that line are not read. */
int oyk_control_feed(struct oyk_control *c, const char *data, size_t n,
		     double now, char *err, size_t errsz);
/* The channel ended: a last line without its newline is carried out. */
int oyk_control_end(struct oyk_control *c, double now, char *err,
		    size_t errsz);
/* 1 once a line was rejected (not a JSON object with a "type"). */
int oyk_control_rejected(const struct oyk_control *c);
/* An optional "density" member of obj (kg/m³, a body's run's physics)
 * into *out, 0 when absent; OYK_E_INPUT out of [10, 10000]. */
int oyk_control_density(const json_t *obj, double *out, char *err,
			size_t errsz);

#endif /* OYK_CORE_H */
