/* clock — the two clocks the library reads: the wall clock, for what the
 * record stores (Unix seconds), and the monotonic one, for intervals and
 * deadlines (unmoved by clock changes). */
#include <time.h>

#include "base/base.h"

double oyk_clock_wall(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	return (double)ts.tv_sec + ts.tv_nsec / 1e9;
}

double oyk_clock_mono(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + ts.tv_nsec / 1e9;
}
