/* fuzz_traj — oyk_traj_decode (lib/core/trajectory.c), the reader of the
 * trajectory blobs stored in the record.
 *
 * Input: a blob, as the trajectories table holds it.
 *
 * Oracle: a blob that decodes is a trajectory of 0 to 5 joints and at
 * most 2^24 samples whose hash is the one oyk_traj_hash gives for what
 * it holds; encoded again (oyk_traj_encode) and decoded, it is the same
 * trajectory, sample for sample and bit for bit, with the same hash. A
 * blob that does not decode says why. One trajectory struct is reused
 * across inputs, as the exporters reuse theirs. */
#include "fuzz.h"

static struct oyk_traj reused;

static void same(const struct oyk_traj *a, const struct oyk_traj *b)
{
	FUZZ_CHECK(a->n_joints == b->n_joints && a->hz == b->hz && a->n == b->n &&
		   !memcmp(&a->timestep, &b->timestep, sizeof a->timestep),
		   "heads differ: %d %d %ld / %d %d %ld", a->n_joints, a->hz,
		   a->n, b->n_joints, b->hz, b->n);
	size_t n = (size_t)a->n, nj = (size_t)a->n_joints;
	if (!n)
		return;
	FUZZ_CHECK(!memcmp(a->step, b->step, n * sizeof *a->step), "steps");
	FUZZ_CHECK(!memcmp(a->fso, b->fso, n * sizeof *a->fso), "fso");
	FUZZ_CHECK(!memcmp(a->obs, b->obs, n * (nj + 3) * sizeof *a->obs), "obs");
	if (nj)
		FUZZ_CHECK(!memcmp(a->act, b->act, n * nj * sizeof *a->act), "act");
	FUZZ_CHECK(!memcmp(a->pose, b->pose, n * OYK_TRAJ_POSE * sizeof *a->pose),
		   "pose");
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	char hex[65], hex2[65], again[65], err[300] = "";
	/* a copy of exactly its size: a read past the blob is seen */
	uint8_t *blob = malloc(size ? size : 1);
	if (!blob)
		abort();
	memcpy(blob, data, size);
	int rc = oyk_traj_decode(&reused, blob, size, hex, err, sizeof err);
	free(blob);
	if (rc) {
		FUZZ_CHECK(err[0], "refused without a message");
		return 0;
	}
	struct oyk_traj *t = &reused;
	FUZZ_CHECK(t->n_joints >= 0 && t->n_joints <= OYK_JOINT_MAX,
		   "%d joints", t->n_joints);
	FUZZ_CHECK(t->n >= 0 && t->n <= (1L << 24), "%ld samples", t->n);
	FUZZ_CHECK(strlen(hex) == 64, "hash '%s'", hex);
	oyk_traj_hash(t, again);
	FUZZ_CHECK(!strcmp(hex, again), "decode's hash is not oyk_traj_hash's");

	struct oyk_traj_record rec;
	memset(&rec, 0, sizeof rec);
	if (oyk_traj_encode(t, &rec, err, sizeof err))
		fuzz_fail("a decoded trajectory does not encode: %s", err);
	FUZZ_CHECK(!strcmp(rec.sha256, hex), "encode's hash differs");
	FUZZ_CHECK(rec.n_samples == t->n && rec.n_joints == t->n_joints &&
		   rec.hz == t->hz, "the record's counts differ");
	struct oyk_traj t2;
	memset(&t2, 0, sizeof t2);
	if (oyk_traj_decode(&t2, rec.blob.data, rec.blob.len, hex2, err,
			    sizeof err))
		fuzz_fail("its own encoding does not decode: %s", err);
	FUZZ_CHECK(!strcmp(hex, hex2), "hash changed in the round trip");
	same(t, &t2);
	oyk_traj_free(&t2);
	oyk_buf_free(&rec.blob);
	return 0;
}
