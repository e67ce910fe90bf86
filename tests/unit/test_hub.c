/* hub: frames and events fanned out in publication order, slow readers
 * skipping frames but never events, headroom, streams, threads. */
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <time.h>

#include "helpers.h"

/* Take the next message and check it is exactly (event, text). */
static struct oyk_hub_msg *take(struct oyk_hub *h, int stream,
				struct oyk_hub_cursor *c, int event,
				const char *text)
{
	struct oyk_hub_msg *m = NULL;
	assert_int_equal(oyk_hub_waiting(h, stream, c), 1);
	int rc = oyk_hub_next(h, stream, c, &m);
	if (rc != 1)
		fail_msg("expected %s '%s', oyk_hub_next gave %d",
			 event ? "event" : "frame", text, rc);
	assert_non_null(m);
	assert_int_equal(m->event, event);
	assert_int_equal(m->len, strlen(text));
	assert_string_equal(m->data, text);
	return m;
}

static void take_release(struct oyk_hub *h, int stream,
			 struct oyk_hub_cursor *c, int event, const char *text)
{
	oyk_hub_release(h, take(h, stream, c, event, text));
}

static void nothing_due(struct oyk_hub *h, int stream, struct oyk_hub_cursor *c)
{
	struct oyk_hub_msg *m = (struct oyk_hub_msg *)1;
	assert_int_equal(oyk_hub_waiting(h, stream, c), 0);
	assert_int_equal(oyk_hub_next(h, stream, c, &m), 0);
	assert_null(m);
}

static void pub(struct oyk_hub *h, int stream, int event, const char *text)
{
	assert_int_equal(oyk_hub_publish(h, stream, event, text, strlen(text)), 0);
}

static void empty_hub(void **state)
{
	(void)state;
	struct oyk_hub *h = oyk_hub_new(2, 16);
	assert_non_null(h);
	struct oyk_hub_cursor c;
	oyk_hub_join(h, 0, &c);
	assert_true(c.next_event == 0 && c.next_frame == 0);
	nothing_due(h, 0, &c);
	nothing_due(h, 1, &c);
	oyk_hub_release(h, NULL);
	oyk_hub_free(h);
	oyk_hub_free(NULL);
}

static void fast_subscriber_gets_everything_in_order(void **state)
{
	(void)state;
	struct oyk_hub *h = oyk_hub_new(1, 0);
	assert_non_null(h);
	struct oyk_hub_cursor c;
	oyk_hub_join(h, 0, &c);
	/* one at a time: 100 frames with an event every third */
	uint64_t seq = 0;
	char text[32];
	for (int i = 0; i < 100; i++) {
		snprintf(text, sizeof text, "f%d", i);
		pub(h, 0, 0, text);
		struct oyk_hub_msg *m = take(h, 0, &c, 0, text);
		assert_int_equal(m->seq, seq++);
		oyk_hub_release(h, m);
		if (i % 3 == 0) {
			snprintf(text, sizeof text, "e%d", i);
			pub(h, 0, 1, text);
			m = take(h, 0, &c, 1, text);
			assert_int_equal(m->seq, seq++);
			oyk_hub_release(h, m);
		}
		nothing_due(h, 0, &c);
	}
	/* a batch within the frames' half: interleaving kept exactly */
	const char *kinds = "fefeefffeeeffef"; /* 8 frames, 7 events */
	for (int i = 0; kinds[i]; i++) {
		snprintf(text, sizeof text, "%c%d", kinds[i], i);
		pub(h, 0, kinds[i] == 'e', text);
	}
	for (int i = 0; kinds[i]; i++) {
		snprintf(text, sizeof text, "%c%d", kinds[i], i);
		struct oyk_hub_msg *m = take(h, 0, &c, kinds[i] == 'e', text);
		assert_int_equal(m->seq, seq++);
		oyk_hub_release(h, m);
	}
	nothing_due(h, 0, &c);
	oyk_hub_free(h);
}

static void slow_subscriber_skips_frames_not_events(void **state)
{
	(void)state;
	struct oyk_hub *h = oyk_hub_new(1, 0);
	struct oyk_hub_cursor c;
	oyk_hub_join(h, 0, &c);
	/* exactly half the frames kept behind: every one of them */
	char text[32];
	for (int i = 0; i < OYK_HUB_FRAMES / 2; i++) {
		snprintf(text, sizeof text, "a%d", i);
		pub(h, 0, 0, text);
	}
	for (int i = 0; i < OYK_HUB_FRAMES / 2; i++) {
		snprintf(text, sizeof text, "a%d", i);
		take_release(h, 0, &c, 0, text);
	}
	nothing_due(h, 0, &c);
	/* one more than half: straight to the newest */
	for (int i = 0; i <= OYK_HUB_FRAMES / 2; i++) {
		snprintf(text, sizeof text, "b%d", i);
		pub(h, 0, 0, text);
	}
	snprintf(text, sizeof text, "b%d", OYK_HUB_FRAMES / 2);
	take_release(h, 0, &c, 0, text);
	nothing_due(h, 0, &c);

	/* 40 frames, an event after every fourth, then two events: the
	 * events all in order, the newest frame in its place among them */
	for (int i = 0; i < 40; i++) {
		snprintf(text, sizeof text, "c%d", i);
		pub(h, 0, 0, text);
		if (i % 4 == 3) {
			snprintf(text, sizeof text, "ev%d", i);
			pub(h, 0, 1, text);
		}
	}
	pub(h, 0, 1, "last1");
	pub(h, 0, 1, "last2");
	uint64_t prev = 0;
	for (int i = 3; i < 40; i += 4) {
		snprintf(text, sizeof text, "ev%d", i);
		struct oyk_hub_msg *m = take(h, 0, &c, 1, text);
		if (i > 3)
			assert_true(m->seq > prev);
		prev = m->seq;
		oyk_hub_release(h, m);
		if (i == 35) /* ev35 was published before c39 */
			take_release(h, 0, &c, 0, "c39");
	}
	take_release(h, 0, &c, 1, "last1");
	take_release(h, 0, &c, 1, "last2");
	nothing_due(h, 0, &c);
	oyk_hub_free(h);
}

static void too_far_behind_on_events(void **state)
{
	(void)state;
	struct oyk_hub *h = oyk_hub_new(1, 0);
	struct oyk_hub_cursor a, b;
	oyk_hub_join(h, 0, &a);
	char text[32];
	/* exactly as many as kept: a still has them all */
	for (int i = 0; i < OYK_HUB_EVENTS; i++) {
		snprintf(text, sizeof text, "%d", i);
		pub(h, 0, 1, text);
	}
	oyk_hub_join(h, 0, &b); /* b: from here on */
	nothing_due(h, 0, &b);
	struct oyk_hub_cursor a2 = a;
	take_release(h, 0, &a2, 1, "0");
	/* lots of frames are no reason to give up on a reader */
	for (int i = 0; i < 3 * OYK_HUB_FRAMES; i++)
		pub(h, 0, 0, "frame");
	take_release(h, 0, &a2, 1, "1");
	/* one more event: a lost event 0, a2 (at 2) did not */
	pub(h, 0, 1, "one more");
	struct oyk_hub_msg *m = (struct oyk_hub_msg *)1;
	assert_int_equal(oyk_hub_next(h, 0, &a, &m), -1);
	assert_null(m);
	assert_int_equal(oyk_hub_next(h, 0, &a, &m), -1); /* and stays so */
	for (int i = 2; i < OYK_HUB_EVENTS; i++) {
		snprintf(text, sizeof text, "%d", i);
		take_release(h, 0, &a2, 1, text);
	}
	/* the newest frame came before the last event */
	take_release(h, 0, &a2, 0, "frame");
	take_release(h, 0, &a2, 1, "one more");
	nothing_due(h, 0, &a2);
	take_release(h, 0, &b, 0, "frame");
	take_release(h, 0, &b, 1, "one more");
	nothing_due(h, 0, &b);
	oyk_hub_free(h);
}

static void join_gives_latest_frame_then_new_events(void **state)
{
	(void)state;
	struct oyk_hub *h = oyk_hub_new(1, 0);
	pub(h, 0, 0, "f0");
	pub(h, 0, 1, "e0");
	pub(h, 0, 0, "f1");
	pub(h, 0, 0, "f2");
	pub(h, 0, 1, "e1");
	struct oyk_hub_cursor c;
	oyk_hub_join(h, 0, &c);
	take_release(h, 0, &c, 0, "f2"); /* the latest frame, not e0 or e1 */
	nothing_due(h, 0, &c);
	pub(h, 0, 1, "e2");
	pub(h, 0, 0, "f3");
	take_release(h, 0, &c, 1, "e2");
	take_release(h, 0, &c, 0, "f3");
	nothing_due(h, 0, &c);

	/* a stream of events only: nothing until the next one */
	struct oyk_hub *h2 = oyk_hub_new(1, 0);
	pub(h2, 0, 1, "old");
	oyk_hub_join(h2, 0, &c);
	nothing_due(h2, 0, &c);
	pub(h2, 0, 1, "new");
	take_release(h2, 0, &c, 1, "new");
	oyk_hub_free(h2);
	oyk_hub_free(h);
}

static void headroom_is_writable(void **state)
{
	(void)state;
	enum { ROOM = 16 };
	struct oyk_hub *h = oyk_hub_new(1, ROOM);
	struct oyk_hub_cursor c;
	oyk_hub_join(h, 0, &c);
	const char bin[] = { 'a', '\0', 'b' }; /* any bytes, counted */
	assert_int_equal(oyk_hub_publish(h, 0, 1, bin, sizeof bin), 0);
	pub(h, 0, 0, "payload");
	pub(h, 0, 1, "");
	struct oyk_hub_msg *m = NULL;
	assert_int_equal(oyk_hub_next(h, 0, &c, &m), 1);
	assert_int_equal(m->len, 3);
	assert_memory_equal(m->data, bin, 3);
	assert_int_equal(m->data[3], '\0');
	memset(m->data - ROOM, 'H', ROOM); /* a header before the payload */
	assert_memory_equal(m->data, bin, 3);
	oyk_hub_release(h, m);
	m = take(h, 0, &c, 0, "payload");
	memset(m->data - ROOM, 'H', ROOM);
	assert_string_equal(m->data, "payload");
	oyk_hub_release(h, m);
	m = take(h, 0, &c, 1, "");
	memset(m->data - ROOM, 'H', ROOM);
	assert_int_equal(m->data[0], '\0');
	oyk_hub_release(h, m);
	oyk_hub_free(h);
}

static void streams_are_independent(void **state)
{
	(void)state;
	struct oyk_hub *h = oyk_hub_new(OYK_STREAMS, 8);
	struct oyk_hub_cursor lab, world;
	oyk_hub_join(h, OYK_STREAM_LAB, &lab);
	oyk_hub_join(h, OYK_STREAM_WORLD, &world);
	pub(h, OYK_STREAM_LAB, 1, "lab event");
	for (int i = 0; i < 3 * OYK_HUB_EVENTS; i++)
		pub(h, OYK_STREAM_WORLD, i % 2, i % 2 ? "world event" : "world frame");
	pub(h, OYK_STREAM_LAB, 0, "lab frame");
	/* the World's flood cost the Lab nothing */
	struct oyk_hub_msg *m = take(h, OYK_STREAM_LAB, &lab, 1, "lab event");
	assert_int_equal(m->seq, 0);
	oyk_hub_release(h, m);
	m = take(h, OYK_STREAM_LAB, &lab, 0, "lab frame");
	assert_int_equal(m->seq, 1);
	oyk_hub_release(h, m);
	nothing_due(h, OYK_STREAM_LAB, &lab);
	m = (struct oyk_hub_msg *)1;
	assert_int_equal(oyk_hub_next(h, OYK_STREAM_WORLD, &world, &m), -1);
	oyk_hub_join(h, OYK_STREAM_WORLD, &world);
	m = take(h, OYK_STREAM_WORLD, &world, 0, "world frame");
	assert_int_equal(m->seq, 3 * OYK_HUB_EVENTS - 2);
	oyk_hub_release(h, m);
	nothing_due(h, OYK_STREAM_WORLD, &world);
	oyk_hub_free(h);
}

static void held_messages_outlive_the_ring(void **state)
{
	(void)state;
	struct oyk_hub *h = oyk_hub_new(1, 4);
	struct oyk_hub_cursor a, b;
	oyk_hub_join(h, 0, &a);
	oyk_hub_join(h, 0, &b);
	pub(h, 0, 0, "frame zero");
	pub(h, 0, 1, "event zero");
	struct oyk_hub_msg *fa = take(h, 0, &a, 0, "frame zero");
	struct oyk_hub_msg *fb = take(h, 0, &b, 0, "frame zero");
	assert_ptr_equal(fa, fb); /* shared, not copied */
	struct oyk_hub_msg *ea = take(h, 0, &a, 1, "event zero");
	/* the ring moves on: both slots are overwritten */
	for (int i = 0; i < OYK_HUB_FRAMES + 1; i++)
		pub(h, 0, 0, "later");
	for (int i = 0; i < OYK_HUB_EVENTS + 1; i++)
		pub(h, 0, 1, "later");
	assert_string_equal(fa->data, "frame zero");
	assert_string_equal(ea->data, "event zero");
	oyk_hub_release(h, fa);
	assert_string_equal(fb->data, "frame zero");
	oyk_hub_release(h, fb);
	oyk_hub_release(h, ea);
	/* a newcomer gets the newest frame, which the ring still holds */
	struct oyk_hub_cursor c;
	oyk_hub_join(h, 0, &c);
	struct oyk_hub_msg *last = take(h, 0, &c, 0, "later");
	oyk_hub_release(h, last);
	oyk_hub_free(h);
}

/* ---- threads ---- */

enum { PER_THREAD = 4000, SLACK = OYK_HUB_EVENTS / 2 };

struct shared {
	struct oyk_hub *h;
	atomic_long published, consumed; /* events */
	atomic_int producers_done;
	int id;
};

struct producer {
	struct shared *sh;
	int id;
};

/* the state first, once, then the latest frame and new events; the
 * frames a slow subscriber skips are counted */
static void state_first_and_drops_counted(void **state)
{
	(void)state;
	struct oyk_hub *h = oyk_hub_new(2, 0);
	struct oyk_hub_cursor c, d;
	oyk_hub_join(h, 0, &c);
	nothing_due(h, 0, &c);
	assert_int_equal(oyk_hub_set_state(h, 0, "R1", 2), 0);
	assert_int_equal(oyk_hub_set_state(h, 0, "R2", 2), 0);
	nothing_due(h, 0, &c); /* joined before there was one */
	oyk_hub_publish(h, 0, 0, "f1", 2);
	oyk_hub_join(h, 0, &d);
	take_release(h, 0, &d, 1, "R2");
	take_release(h, 0, &d, 0, "f1");
	nothing_due(h, 0, &d);
	for (int i = 0; i < 12; i++)
		oyk_hub_publish(h, 0, 0, i == 11 ? "last" : "f", i == 11 ? 4 : 1);
	take_release(h, 0, &d, 0, "last");
	assert_int_equal(d.dropped, 11);
	uint64_t frames, events;
	oyk_hub_counts(h, 0, &frames, &events);
	assert_int_equal(frames, 13);
	assert_int_equal(events, 0);
	oyk_hub_counts(h, 1, &frames, &events);
	assert_int_equal(frames, 0);
	oyk_hub_free(h);
}

static void nap(long ns)
{
	struct timespec ts = { 0, ns };
	nanosleep(&ts, NULL);
}

static void *produce(void *arg)
{
	struct producer *p = arg;
	struct shared *sh = p->sh;
	char text[32];
	for (int i = 0; i < PER_THREAD; i++) {
		/* stay within what the hub keeps for the consumer */
		while (atomic_load(&sh->published) - atomic_load(&sh->consumed) >
		       SLACK)
			nap(20000);
		int n = snprintf(text, sizeof text, "e %d %d", p->id, i);
		atomic_fetch_add(&sh->published, 1);
		if (oyk_hub_publish(sh->h, 0, 1, text, (size_t)n))
			return (void *)1;
		n = snprintf(text, sizeof text, "f %d %d", p->id, i);
		if (oyk_hub_publish(sh->h, 0, 0, text, (size_t)n))
			return (void *)1;
		if (i % 64 == 0)
			sched_yield();
	}
	atomic_fetch_add(&sh->producers_done, 1);
	return NULL;
}

static void concurrent_publishers_one_consumer(void **state)
{
	(void)state;
	struct shared sh;
	memset(&sh, 0, sizeof sh);
	sh.h = oyk_hub_new(1, 8);
	assert_non_null(sh.h);
	struct oyk_hub_cursor c;
	oyk_hub_join(sh.h, 0, &c);
	pthread_t t[2];
	struct producer p[2] = { { &sh, 0 }, { &sh, 1 } };
	for (int i = 0; i < 2; i++)
		assert_int_equal(pthread_create(&t[i], NULL, produce, &p[i]), 0);
	int next_event[2] = { 0, 0 }, last_frame[2] = { -1, -1 };
	long events = 0, frames = 0;
	uint64_t last_seq = 0;
	int first = 1;
	/* keep a few references for a while, as a slow socket would */
	struct oyk_hub_msg *held[8] = { NULL };
	for (;;) {
		struct oyk_hub_msg *m;
		int rc = oyk_hub_next(sh.h, 0, &c, &m);
		assert_int_not_equal(rc, -1);
		if (rc == 0) {
			if (atomic_load(&sh.producers_done) == 2) {
				rc = oyk_hub_next(sh.h, 0, &c, &m);
				if (rc == 0)
					break;
				assert_int_equal(rc, 1);
			} else {
				sched_yield();
				continue;
			}
		}
		if (!first)
			assert_true(m->seq > last_seq);
		first = 0;
		last_seq = m->seq;
		char kind;
		int id, i;
		assert_int_equal(sscanf(m->data, "%c %d %d", &kind, &id, &i), 3);
		assert_in_range(id, 0, 1);
		assert_int_equal(m->len, strlen(m->data));
		if (m->event) {
			assert_int_equal(kind, 'e');
			assert_int_equal(i, next_event[id]); /* none lost */
			next_event[id]++;
			events++;
			atomic_fetch_add(&sh.consumed, 1);
		} else {
			assert_int_equal(kind, 'f');
			assert_true(i > last_frame[id]);
			last_frame[id] = i;
			frames++;
		}
		int k = (int)(m->seq % 8);
		oyk_hub_release(sh.h, held[k]);
		held[k] = m;
	}
	for (int i = 0; i < 2; i++) {
		void *r;
		pthread_join(t[i], &r);
		assert_null(r);
	}
	assert_int_equal(events, 2 * PER_THREAD);
	assert_int_equal(next_event[0], PER_THREAD);
	assert_int_equal(next_event[1], PER_THREAD);
	/* the newest frame of all is never skipped */
	assert_true(last_frame[0] == PER_THREAD - 1 ||
		    last_frame[1] == PER_THREAD - 1);
	/* how many frames in between it saw is the scheduler's (a consumer
	 * kept more than OYK_HUB_FRAMES / 2 behind the whole run skips to the
	 * newest each time, and may see the last frame alone: TSan, a loaded
	 * CI machine), but each one was either seen or counted as dropped */
	assert_int_equal(frames + (long)c.dropped, 2 * PER_THREAD);
	for (int k = 0; k < 8; k++)
		oyk_hub_release(sh.h, held[k]);
	oyk_hub_free(sh.h); /* ASan: every message freed exactly once */
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(empty_hub),
		cmocka_unit_test(fast_subscriber_gets_everything_in_order),
		cmocka_unit_test(slow_subscriber_skips_frames_not_events),
		cmocka_unit_test(too_far_behind_on_events),
		cmocka_unit_test(join_gives_latest_frame_then_new_events),
		cmocka_unit_test(headroom_is_writable),
		cmocka_unit_test(streams_are_independent),
		cmocka_unit_test(held_messages_outlive_the_ring),
		cmocka_unit_test(concurrent_publishers_one_consumer),
		cmocka_unit_test(state_first_and_drops_counted),
	};
	return cmocka_run_group_tests_name("hub", tests, NULL, NULL);
}
