/* site: the composition oyk-serve runs, with the real tools built beside
 * this test (../bin): oyk-evolve's events and the Lab renderer's frames
 * reach the Lab stream, the World's frames and its residents the World
 * stream and the live state, the compact streams are made from them, a
 * pause is recorded in <db>.paused and stops the evolution after its
 * generation, a resume starts it again, and a stop leaves the generations
 * committed. */
#include <limits.h>
#include <sqlite3.h>
#include <time.h>
#include <unistd.h>

#include "helpers.h"

static void bin_dir(char *out, size_t outsz)
{
	char self[PATH_MAX - 16];
	ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
	assert_true(n > 0);
	self[n] = '\0';
	*strrchr(self, '/') = '\0'; /* build/tests */
	snprintf(out, outsz, "%s/../bin", self);
	char tool[PATH_MAX + 32];
	snprintf(tool, sizeof tool, "%s/oyk-evolve", out);
	if (access(tool, X_OK))
		fail_msg("%s is not built (make before make test-unit)", tool);
}

static double now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec / 1e9;
}

struct seen {
	long lab_events, lab_frames, generations, world_frames, world_events;
	long compact[2];
};

/* Take what is due on every stream into *s. */
static void drain(struct oyk_hub *h, struct oyk_hub_cursor c[OYK_STREAMS],
		  struct seen *s)
{
	for (int k = 0; k < OYK_STREAMS; k++) {
		struct oyk_hub_msg *m;
		int r;
		while ((r = oyk_hub_next(h, k, &c[k], &m)) == 1) {
			if (k == OYK_STREAM_LAB) {
				if (m->event)
					s->lab_events++;
				else
					s->lab_frames++;
				if (m->event && strstr(m->data, "\"type\":"
						       "\"generation_complete\""))
					s->generations++;
			} else if (k == OYK_STREAM_WORLD) {
				if (m->event)
					s->world_events++;
				else
					s->world_frames++;
			} else {
				s->compact[k == OYK_STREAM_WORLD_COMPACT]++;
			}
			oyk_hub_release(h, m);
		}
		assert_int_not_equal(r, -1); /* never so far behind */
	}
}

static long generations_in(const char *db)
{
	sqlite3 *h;
	long n = -1;
	if (sqlite3_open_v2(db, &h, SQLITE_OPEN_READONLY, NULL) == SQLITE_OK) {
		sqlite3_stmt *st;
		if (sqlite3_prepare_v2(h, "SELECT count(*) FROM generations", -1,
				       &st, NULL) == SQLITE_OK &&
		    sqlite3_step(st) == SQLITE_ROW)
			n = sqlite3_column_int(st, 0);
		sqlite3_finalize(st);
	}
	sqlite3_close(h);
	return n;
}

/* Drain hub's cursors c into seen until cond holds, or secs pass. */
#define WAIT_UNTIL(hub, c, seen, cond, secs)                                \
	do {                                                                \
		double until_ = now() + (secs);                             \
		while (!(cond) && now() < until_) {                         \
			drain((hub), (c), (seen));                          \
			usleep(20000);                                      \
		}                                                           \
		drain((hub), (c), (seen));                                  \
	} while (0)

static void lab_world_pause_resume_stop(void **state)
{
	(void)state;
	char dir[64], db[128], paused[160], bins[PATH_MAX], err[600];
	bin_dir(bins, sizeof bins);
	temp_dir_make(dir, "site");
	snprintf(db, sizeof db, "%s/site.db", dir);
	snprintf(paused, sizeof paused, "%s.paused", db);
	struct oyk_hub *hub = oyk_hub_new(OYK_STREAMS, 16);
	assert_non_null(hub);
	struct oyk_hub_cursor c[OYK_STREAMS];
	for (int k = 0; k < OYK_STREAMS; k++)
		oyk_hub_join(hub, k, &c[k]);
	struct seen s = { 0 };
	/* short evaluations, so that generations come quickly */
	struct oyk_site_opts o = { .db_path = db, .bin_dir = bins, .jobs = 1,
				   .duration = 0.5, .residents = 2, .hub = hub };
	struct oyk_site *site = oyk_site_start(&o, err, sizeof err);
	assert_non_null(site);

	WAIT_UNTIL(hub, c, &s, s.generations >= 2 && s.lab_frames > 0 &&
		   s.world_frames > 0 && s.compact[0] > 0 && s.compact[1] > 0,
		   120);
	assert_true(s.generations >= 2);
	assert_true(s.lab_frames > 0);   /* the Lab renderer's */
	assert_true(s.world_frames > 0); /* the World's */
	assert_true(s.compact[0] > 0 && s.compact[1] > 0);
	struct oyk_live live;
	WAIT_UNTIL(hub, c, &s,
		   (oyk_site_live(site, &live), live.residents_count == 2), 60);
	assert_int_equal(live.residents_count, 2);
	assert_int_equal(live.biosphere_active, 1);
	assert_int_equal(live.evolve_running, 1);
	assert_int_equal(live.paused, 0);
	assert_true(live.biosphere_uptime > 0);
	assert_int_equal(oyk_site_world_write(site, "{\"type\":\"noop\"}\n",
					      16), 0);

	/* pause: recorded at once, the evolution ends after its generation */
	assert_int_equal(oyk_site_pause(site, 1), 0);
	assert_int_equal(access(paused, F_OK), 0);
	WAIT_UNTIL(hub, c, &s,
		   (oyk_site_live(site, &live), !live.evolve_running), 60);
	assert_int_equal(live.evolve_running, 0);
	assert_int_equal(live.paused, 1);
	long held = generations_in(db);
	assert_true(held >= 2);
	long before = s.generations;
	usleep(1500 * 1000); /* three generations' time: none comes */
	drain(hub, c, &s);
	assert_int_equal(s.generations, before);
	assert_int_equal(generations_in(db), held);

	/* resume: the file goes, the run goes on where it stopped */
	assert_int_equal(oyk_site_pause(site, 0), 0);
	assert_int_not_equal(access(paused, F_OK), 0);
	WAIT_UNTIL(hub, c, &s, s.generations > before, 120);
	assert_true(s.generations > before);
	oyk_site_live(site, &live);
	assert_int_equal(live.paused, 0);

	oyk_site_stop(site);
	assert_true(generations_in(db) > held);
	for (int k = 0; k < OYK_STREAMS; k++)
		oyk_hub_leave(hub, k);
	oyk_hub_free(hub);
	temp_dir_remove(dir);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(lab_world_pause_resume_stop),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
