/* fuzz_hub — the hub's publish / set_state / join / next / release /
 * leave / waiting sequences (lib/site/hub.c), against a model of what
 * oyk.h's hub section promises.
 *
 * Input: one byte for the headroom (mod 65), then operations of a few
 * bytes each on a hub of 3 streams and 6 subscribers' cursors: publish a
 * frame or an event (or a burst of them), set a stream's state, join,
 * leave, take the next message (kept, or released at once), release a
 * kept one, drain a cursor, ask waiting / counts / subscribers.
 *
 * Oracle: every message is the one the model says is due: a joiner gets
 * the stream's state first (when it had one at the join), then every
 * event from its join on, in order, none missed, and frames, skipping to
 * the newest when more than half of those kept wait, messages in
 * publication order; -1 exactly when an event it has not had is gone
 * (more than OYK_HUB_EVENTS behind); the bytes, length, seq, kind and NUL
 * terminator of a message are the ones published, and its headroom is
 * writable, for as long as it is held (also after newer messages pushed
 * it out of the stream); waiting says what next does; counts and
 * subscribers are what was done. At the end every held message is
 * released and the hub freed: nothing may leak. */
#include "fuzz.h"

#define STREAMS 3
#define CURSORS 6
#define HELD 64
#define PUB_MAX 4096 /* messages published per input, at most */

/* What was published, by stream, in order. */
struct pub {
	uint64_t seq;
	int event;
	unsigned tag; /* the message's bytes are derived from it */
	size_t len;
};

struct model_stream {
	struct pub *msg; /* every message, in publication order */
	long n;
	long *frame, nf; /* indexes in msg of the frames, of the events */
	long *event, ne;
	int has_state;
	unsigned state_tag;
	size_t state_len;
	int subscribers;
};

struct model_cursor {
	int active, stream, dead;
	struct oyk_hub_cursor c;
	/* the model's own view of where it is */
	long next_event, next_frame;
	uint64_t dropped;
	int want_state;
};

struct held {
	struct oyk_hub_msg *m;
	unsigned tag;
	size_t len;
};

static struct model_stream S[STREAMS];
static struct model_cursor C[CURSORS];
static struct held H[HELD];
static int nheld;
static size_t headroom;
static long published;

/* The bytes of a message of tag and len: recognisable, never all alike. */
static void fill(char *buf, unsigned tag, size_t len)
{
	for (size_t i = 0; i < len; i++)
		buf[i] = (char)('a' + (tag * 31 + i * 7) % 26);
}

static void check_bytes(const struct oyk_hub_msg *m, unsigned tag, size_t len,
			const char *what)
{
	static char want[1024];
	FUZZ_CHECK(m->len == len, "%s: length %zu, published %zu", what, m->len,
		   len);
	fill(want, tag, len);
	FUZZ_CHECK(!memcmp(m->data, want, len), "%s: bytes differ", what);
	FUZZ_CHECK(m->data[len] == '\0', "%s: not NUL-terminated", what);
	/* the sender may write its header into the headroom */
	memset(m->data - headroom, 0x5a, headroom);
}

static void publish(struct oyk_hub *h, int st, int event, unsigned tag,
		    size_t len)
{
	if (published >= PUB_MAX)
		return;
	char buf[1024];
	fill(buf, tag, len);
	FUZZ_CHECK(oyk_hub_publish(h, st, event, buf, len) == 0, "publish");
	struct model_stream *s = &S[st];
	if (!s->msg) { /* room for every message an input may publish */
		s->msg = malloc(PUB_MAX * sizeof *s->msg);
		s->frame = malloc(PUB_MAX * sizeof *s->frame);
		s->event = malloc(PUB_MAX * sizeof *s->event);
		if (!s->msg || !s->frame || !s->event)
			abort();
	}
	if (event)
		s->event[s->ne++] = s->n;
	else
		s->frame[s->nf++] = s->n;
	s->msg[s->n] = (struct pub){ (uint64_t)s->n, event, tag, len };
	s->n++;
	published++;
}

/* What the model says next gives c: 1 with *p (NULL for the state), 0,
 * or -1. Moves the model's cursor as next moves the real one. */
static int model_next(struct model_cursor *c, const struct pub **p)
{
	struct model_stream *s = &S[c->stream];
	*p = NULL;
	if (s->ne - c->next_event > OYK_HUB_EVENTS)
		return -1;
	if (c->want_state) {
		c->want_state = 0;
		if (s->has_state)
			return 1;
	}
	if (s->nf - c->next_frame > OYK_HUB_FRAMES / 2) {
		c->dropped += (uint64_t)(s->nf - 1 - c->next_frame);
		c->next_frame = s->nf - 1;
	}
	const struct pub *ev = c->next_event < s->ne
		? &s->msg[s->event[c->next_event]] : NULL;
	const struct pub *fr = c->next_frame < s->nf
		? &s->msg[s->frame[c->next_frame]] : NULL;
	if (!ev && !fr)
		return 0;
	if (ev && (!fr || ev->seq < fr->seq)) {
		c->next_event++;
		*p = ev;
	} else {
		c->next_frame++;
		*p = fr;
	}
	return 1;
}

/* next on cursor k, checked against the model; the message kept (keep)
 * or released. The status. */
static int take(struct oyk_hub *h, int k, int keep)
{
	struct model_cursor *c = &C[k];
	if (!c->active || c->dead)
		return 0;
	const struct pub *p;
	int want = model_next(c, &p);
	struct oyk_hub_msg *m = (struct oyk_hub_msg *)&want; /* overwritten */
	int got = oyk_hub_next(h, c->stream, &c->c, &m);
	FUZZ_CHECK(got == want, "cursor %d: next gave %d, the model %d", k, got,
		   want);
	if (got != 1) {
		FUZZ_CHECK(m == NULL, "next gave %d and a message", got);
		if (got < 0)
			c->dead = 1; /* the server lets it go */
		return got;
	}
	FUZZ_CHECK(m, "next gave 1 and no message");
	unsigned tag;
	size_t len;
	if (!p) {
		tag = S[c->stream].state_tag;
		len = S[c->stream].state_len;
		check_bytes(m, tag, len, "the state");
	} else {
		tag = p->tag;
		len = p->len;
		FUZZ_CHECK(m->seq == p->seq && m->event == p->event,
			   "cursor %d: seq %llu event %d, the model %llu %d", k,
			   (unsigned long long)m->seq, m->event,
			   (unsigned long long)p->seq, p->event);
		check_bytes(m, tag, len, "a message");
	}
	FUZZ_CHECK(c->c.dropped == c->dropped, "cursor %d: dropped %llu, the "
		   "model %llu", k, (unsigned long long)c->c.dropped,
		   (unsigned long long)c->dropped);
	if (keep && nheld < HELD)
		H[nheld++] = (struct held){ m, tag, len };
	else
		oyk_hub_release(h, m);
	return 1;
}

static void join(struct oyk_hub *h, int k, int st)
{
	struct model_cursor *c = &C[k];
	if (c->active && !c->dead)
		return;
	if (c->active) {
		oyk_hub_leave(h, c->stream); /* a dead one leaves first */
		S[c->stream].subscribers--;
	}
	struct model_stream *s = &S[st];
	memset(c, 0, sizeof *c);
	c->active = 1;
	c->stream = st;
	oyk_hub_join(h, st, &c->c);
	c->next_event = s->ne;
	c->next_frame = s->nf ? s->nf - 1 : 0;
	c->want_state = s->has_state;
	s->subscribers++;
	FUZZ_CHECK(c->c.dropped == 0, "a new cursor has dropped frames");
}

static void leave(struct oyk_hub *h, int k)
{
	struct model_cursor *c = &C[k];
	if (!c->active)
		return;
	oyk_hub_leave(h, c->stream);
	S[c->stream].subscribers--;
	c->active = 0;
}

static void release_held(struct oyk_hub *h, int i)
{
	if (i >= nheld)
		return;
	/* still whole, however much was published since */
	check_bytes(H[i].m, H[i].tag, H[i].len, "a held message");
	oyk_hub_release(h, H[i].m);
	H[i] = H[--nheld];
}

static void reset(void)
{
	for (int i = 0; i < STREAMS; i++) {
		free(S[i].msg);
		free(S[i].frame);
		free(S[i].event);
	}
	memset(S, 0, sizeof S);
	memset(C, 0, sizeof C);
	nheld = 0;
	published = 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct fin in = { data, size };
	headroom = fin_u8(&in) % 65;
	struct oyk_hub *h = oyk_hub_new(STREAMS, headroom);
	FUZZ_CHECK(h, "oyk_hub_new");
	while (fin_left(&in)) {
		unsigned op = fin_u8(&in), a = fin_u8(&in);
		int st = (int)(a % STREAMS), k = (int)(a / STREAMS % CURSORS);
		switch (op % 12) {
		case 0: /* a frame */
		case 1: /* an event */
			publish(h, st, op % 12, fin_u8(&in), fin_u8(&in) * 3 % 1000);
			break;
		case 2: { /* a burst: n frames or events, alike but for tags */
			unsigned b = fin_u8(&in);
			int n = (int)(b & 0x7f) * 10; /* up to 1270: past the ring */
			for (int i = 0; i < n; i++)
				publish(h, st, b >> 7, (unsigned)i, (size_t)i % 7);
			break;
		}
		case 3: { /* the state */
			unsigned tag = fin_u8(&in);
			size_t len = fin_u8(&in);
			char buf[1024];
			fill(buf, tag, len);
			FUZZ_CHECK(oyk_hub_set_state(h, st, buf, len) == 0,
				   "set_state");
			S[st].has_state = 1;
			S[st].state_tag = tag;
			S[st].state_len = len;
			break;
		}
		case 4:
			join(h, k, st);
			break;
		case 5:
			leave(h, k);
			break;
		case 6: /* next, released at once */
		case 7: /* next, kept */
			take(h, k, op % 12 == 7);
			break;
		case 8:
			release_held(h, fin_u8(&in) % HELD);
			break;
		case 9: { /* drain: bounded by what the stream keeps */
			int i, bound = 1 + OYK_HUB_EVENTS + OYK_HUB_FRAMES + 1;
			for (i = 0; i <= bound && take(h, k, 0) == 1; i++)
				;
			FUZZ_CHECK(i <= bound, "cursor %d never runs dry", k);
			break;
		}
		case 10: { /* waiting says what next would */
			struct model_cursor *c = &C[k];
			if (!c->active || c->dead)
				break;
			struct model_cursor copy = *c;
			const struct pub *p;
			int want = model_next(&copy, &p);
			int w = oyk_hub_waiting(h, c->stream, &c->c);
			FUZZ_CHECK(w == (want != 0), "cursor %d: waiting %d, next "
				   "would give %d", k, w, want);
			break;
		}
		case 11: { /* counts and subscribers */
			uint64_t frames, events;
			oyk_hub_counts(h, st, &frames, &events);
			FUZZ_CHECK(frames == (uint64_t)S[st].nf &&
				   events == (uint64_t)S[st].ne, "counts of %d", st);
			FUZZ_CHECK(oyk_hub_subscribers(h, st) == S[st].subscribers,
				   "stream %d: %d subscribers, the model %d", st,
				   oyk_hub_subscribers(h, st), S[st].subscribers);
			break;
		}
		}
	}
	/* the server's way out: every held message given back, every
	 * subscriber gone, the hub freed */
	while (nheld)
		release_held(h, 0);
	for (int k = 0; k < CURSORS; k++)
		leave(h, k);
	for (int st = 0; st < STREAMS; st++)
		FUZZ_CHECK(oyk_hub_subscribers(h, st) == 0, "subscribers left");
	oyk_hub_free(h);
	reset();
	return 0;
}
