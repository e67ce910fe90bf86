/* hub — fan-out of lines to many subscribers without anyone waiting for
 * anyone: producers (the children's reader threads) publish, the server's
 * one service thread takes, for each client, the next message it is due.
 *
 * A stream keeps its last OYK_HUB_FRAMES frames and OYK_HUB_EVENTS
 * events. A client that falls behind skips to the newest frame (frames
 * are snapshots; an old one is worth nothing), but gets every event in
 * order; one so far behind that an event it has not had is gone is told
 * so, and the server lets it go rather than hand it a gap. */
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "site/site.h"

struct oyk_hub_msg_ {
	int refs;
	struct oyk_hub_msg pub;
};

struct stream {
	uint64_t seq;        /* messages published */
	uint64_t frames;     /* frames published */
	uint64_t events;     /* events published */
	struct oyk_hub_msg_ *frame[OYK_HUB_FRAMES];
	struct oyk_hub_msg_ *event[OYK_HUB_EVENTS];
	struct oyk_hub_msg_ *state;
	int subscribers;
};

struct oyk_hub {
	pthread_mutex_t mu;
	size_t headroom;
	int n;
	struct stream s[];
};

struct oyk_hub *oyk_hub_new(int streams, size_t headroom)
{
	struct oyk_hub *h = calloc(1, sizeof *h + streams * sizeof(struct stream));
	if (!h)
		return NULL;
	pthread_mutex_init(&h->mu, NULL);
	h->headroom = headroom;
	h->n = streams;
	return h;
}

static void unref(struct oyk_hub_msg_ *m)
{
	if (m && --m->refs == 0)
		free(m);
}

void oyk_hub_free(struct oyk_hub *h)
{
	if (!h)
		return;
	for (int i = 0; i < h->n; i++) {
		for (int k = 0; k < OYK_HUB_FRAMES; k++)
			unref(h->s[i].frame[k]);
		for (int k = 0; k < OYK_HUB_EVENTS; k++)
			unref(h->s[i].event[k]);
		unref(h->s[i].state);
	}
	pthread_mutex_destroy(&h->mu);
	free(h);
}

static struct oyk_hub_msg_ *msg_new(struct oyk_hub *h, int event,
				    const char *data, size_t len)
{
	struct oyk_hub_msg_ *m = malloc(sizeof *m + h->headroom + len + 1);
	if (!m)
		return NULL;
	m->refs = 1;
	m->pub.event = event;
	m->pub.len = len;
	m->pub.data = (char *)(m + 1) + h->headroom;
	memcpy(m->pub.data, data, len);
	m->pub.data[len] = '\0';
	return m;
}

void oyk_hub_leave(struct oyk_hub *h, int stream)
{
	pthread_mutex_lock(&h->mu);
	if (h->s[stream].subscribers > 0)
		h->s[stream].subscribers--;
	pthread_mutex_unlock(&h->mu);
}

int oyk_hub_subscribers(struct oyk_hub *h, int stream)
{
	pthread_mutex_lock(&h->mu);
	int n = h->s[stream].subscribers;
	pthread_mutex_unlock(&h->mu);
	return n;
}

void oyk_hub_counts(struct oyk_hub *h, int stream, uint64_t *frames,
		    uint64_t *events)
{
	pthread_mutex_lock(&h->mu);
	*frames = h->s[stream].frames;
	*events = h->s[stream].events;
	pthread_mutex_unlock(&h->mu);
}

int oyk_hub_set_state(struct oyk_hub *h, int stream, const char *data,
		      size_t len)
{
	struct oyk_hub_msg_ *m = msg_new(h, 1, data, len);
	if (!m)
		return -1;
	pthread_mutex_lock(&h->mu);
	unref(h->s[stream].state);
	h->s[stream].state = m;
	pthread_mutex_unlock(&h->mu);
	return 0;
}

int oyk_hub_publish(struct oyk_hub *h, int stream, int event,
		    const char *data, size_t len)
{
	struct oyk_hub_msg_ *m = msg_new(h, event, data, len);
	if (!m)
		return -1;
	pthread_mutex_lock(&h->mu);
	struct stream *s = &h->s[stream];
	m->pub.seq = s->seq++;
	struct oyk_hub_msg_ **slot = event
		? &s->event[s->events++ % OYK_HUB_EVENTS]
		: &s->frame[s->frames++ % OYK_HUB_FRAMES];
	unref(*slot);
	*slot = m;
	pthread_mutex_unlock(&h->mu);
	return 0;
}

void oyk_hub_join(struct oyk_hub *h, int stream, struct oyk_hub_cursor *c)
{
	pthread_mutex_lock(&h->mu);
	const struct stream *s = &h->s[stream];
	/* from now on, but with the latest frame, so a viewer has something
	 * to draw at once */
	c->next_event = s->events;
	c->next_frame = s->frames ? s->frames - 1 : 0;
	c->dropped = 0;
	c->want_state = s->state != NULL;
	h->s[stream].subscribers++;
	pthread_mutex_unlock(&h->mu);
}

int oyk_hub_next(struct oyk_hub *h, int stream, struct oyk_hub_cursor *c,
		 struct oyk_hub_msg **out)
{
	*out = NULL;
	pthread_mutex_lock(&h->mu);
	struct stream *s = &h->s[stream];
	if (s->events - c->next_event > OYK_HUB_EVENTS) {
		pthread_mutex_unlock(&h->mu);
		return -1;
	}
	if (c->want_state) {
		c->want_state = 0;
		if (s->state) {
			s->state->refs++;
			*out = &s->state->pub;
			pthread_mutex_unlock(&h->mu);
			return 1;
		}
	}
	/* behind by more than half the frames kept: the newest will do */
	if (s->frames - c->next_frame > OYK_HUB_FRAMES / 2) {
		c->dropped += s->frames - 1 - c->next_frame;
		c->next_frame = s->frames - 1;
	}
	struct oyk_hub_msg_ *ev = c->next_event < s->events
		? s->event[c->next_event % OYK_HUB_EVENTS] : NULL;
	struct oyk_hub_msg_ *fr = c->next_frame < s->frames
		? s->frame[c->next_frame % OYK_HUB_FRAMES] : NULL;
	/* whichever came first, so frames and events keep their order */
	struct oyk_hub_msg_ *m = ev && (!fr || ev->pub.seq < fr->pub.seq) ? ev : fr;
	if (m) {
		if (m == ev)
			c->next_event++;
		else
			c->next_frame++;
		m->refs++;
		*out = &m->pub;
	}
	pthread_mutex_unlock(&h->mu);
	return m != NULL;
}

int oyk_hub_waiting(struct oyk_hub *h, int stream,
		    const struct oyk_hub_cursor *c)
{
	pthread_mutex_lock(&h->mu);
	const struct stream *s = &h->s[stream];
	int due = c->want_state || c->next_event < s->events ||
		  c->next_frame < s->frames;
	pthread_mutex_unlock(&h->mu);
	return due;
}

void oyk_hub_release(struct oyk_hub *h, struct oyk_hub_msg *m)
{
	if (!m)
		return;
	struct oyk_hub_msg_ *mm = (struct oyk_hub_msg_ *)((char *)m -
					offsetof(struct oyk_hub_msg_, pub));
	pthread_mutex_lock(&h->mu);
	unref(mm);
	pthread_mutex_unlock(&h->mu);
}
