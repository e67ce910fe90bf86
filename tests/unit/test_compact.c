#include <jansson.h>
#include <stdint.h>

#include "helpers.h"

static const char world1[] =
	"{\"t\":1.5,\"uptime\":12.25,\"residents\":[{\"creature_id\":\"a1\","
	"\"lineage\":\"fresh-a1\",\"fitness_origin\":0.0,\"age_seconds\":2.25,"
	"\"bodies\":[{\"id\":\"c0_seg_0\",\"pos\":[-11.2403,1.1885,0.0001],"
	"\"quat\":[0.15441,-0.00001,1.0,-1.0],\"size\":[0.2905335108721817,"
	"0.5,0.3]},{\"id\":\"c0_seg_1\",\"pos\":[0.0,-0.5,838.0],\"quat\":"
	"[1.0,0.0,0.0,0.0],\"size\":[0.2,0.2,0.2]}]},{\"creature_id\":\"b2\","
	"\"lineage\":\"3-b2\",\"fitness_origin\":1.25,\"age_seconds\":12.25,"
	"\"name\":\"agent \\\"x\\\"\",\"bodies\":[{\"id\":\"c1_seg_0\",\"pos\":"
	"[1.0,2.0,3.0],\"quat\":[0.5,0.5,0.5,0.5],\"size\":[1.0,1.0,1.0]}]}]}";

static long i24(const unsigned char *p)
{
	long v = p[0] | p[1] << 8 | (long)p[2] << 16;
	return v >= 1 << 23 ? v - (1 << 24) : v;
}

static void quat(const unsigned char *q, long out[4])
{
	uint64_t lo = 0;
	for (int i = 0; i < 8; i++)
		lo |= (uint64_t)q[i] << 8 * i;
	for (int a = 0; a < 4; a++) {
		uint64_t u = lo >> 18 * a;
		if (a == 3)
			u |= (uint64_t)q[8] << 10;
		out[a] = (long)(u & 0x3ffff) - 131072;
	}
}

static double f64(const unsigned char *p)
{
	uint64_t v = 0;
	for (int i = 0; i < 8; i++)
		v |= (uint64_t)p[i] << 8 * i;
	double d;
	memcpy(&d, &v, sizeof d);
	return d;
}

/* a World frame: the roster says what is constant, the frame the poses */
static void world_frame(void **state)
{
	(void)state;
	struct oyk_compact *c = oyk_compact_new(1);
	struct oyk_buf r = OYK_BUF_INIT, f = OYK_BUF_INIT;
	assert_int_equal(oyk_compact_frame(c, world1, strlen(world1), &r, &f), 0);
	json_t *ro = json_loads(r.data, 0, NULL);
	assert_non_null(ro);
	assert_string_equal(json_string_value(json_object_get(ro, "type")), "roster");
	assert_int_equal(json_integer_value(json_object_get(ro, "roster")), 1);
	json_t *rs = json_object_get(ro, "residents");
	assert_int_equal(json_array_size(rs), 2);
	json_t *a = json_array_get(rs, 0), *b = json_array_get(rs, 1);
	assert_string_equal(json_string_value(json_object_get(a, "lineage")), "fresh-a1");
	assert_true(json_real_value(json_object_get(a, "born")) == 10.0);
	assert_true(json_real_value(json_object_get(b, "born")) == 0.0);
	assert_null(json_object_get(a, "name"));
	assert_string_equal(json_string_value(json_object_get(b, "name")), "agent \"x\"");
	json_t *s0 = json_object_get(json_array_get(json_object_get(a, "bodies"), 0), "size");
	assert_true(json_real_value(json_array_get(s0, 0)) == 0.2905335108721817);
	json_decref(ro);
	/* 24 bytes of header, 18 per body */
	assert_int_equal(f.len, 24 + 18 * 3);
	const unsigned char *p = (const unsigned char *)f.data;
	assert_int_equal(p[0] | p[1] << 8, 1);
	assert_true(f64(p + 4) == 1.5);
	assert_true(f64(p + 12) == 12.25);
	assert_int_equal(p[20] | p[21] << 8, 3);
	assert_int_equal(i24(p + 24), -112403);
	assert_int_equal(i24(p + 27), 11885);
	assert_int_equal(i24(p + 30), 1);
	long q[4];
	quat(p + 33, q);
	assert_int_equal(q[0], 15441);
	assert_int_equal(q[1], -1);
	assert_int_equal(q[2], 100000);
	assert_int_equal(q[3], -100000);
	assert_int_equal(i24(p + 42 + 6), 8380000);
	/* the same constants: no new roster; another one: a new roster */
	assert_int_equal(oyk_compact_frame(c, world1, strlen(world1), &r, &f), 0);
	assert_int_equal(r.len, 0);
	assert_int_equal(f.data[0], 1);
	char other[sizeof world1];
	snprintf(other, sizeof other, "%s", world1);
	memcpy(strstr(other, "fresh-a1"), "fresh-a2", 8);
	assert_int_equal(oyk_compact_frame(c, other, strlen(other), &r, &f), 0);
	assert_true(r.len > 0);
	assert_int_equal(f.data[0], 2);
	/* not a frame: -1, nothing */
	const char *bad[] = { "", "{", "[]", "{\"t\":1}", "{\"t\":1,\"uptime\":2,"
		"\"residents\":[{\"creature_id\":\"x\",\"age_seconds\":1,"
		"\"bodies\":[{\"id\":\"s\",\"pos\":[1,2],\"quat\":[1,0,0,0],"
		"\"size\":[1,1,1]}]}]}" };
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
		assert_int_equal(oyk_compact_frame(c, bad[i], strlen(bad[i]), &r, &f), -1);
		assert_int_equal(f.len, 0);
		assert_int_equal(r.len, 0);
	}
	oyk_buf_free(&r);
	oyk_buf_free(&f);
	oyk_compact_free(c);
	oyk_compact_free(NULL);
}

/* a Lab frame: fitness_so_far exact in the frame */
static void lab_frame(void **state)
{
	(void)state;
	static const char lab[] = "{\"t\":0.018,\"generation\":7,\"creature_id\":"
		"\"abc\",\"fitness_so_far\":0.002926404631502656,\"bodies\":[{\"id\":"
		"\"seg_0\",\"pos\":[0.1,0.2,0.3],\"quat\":[1.0,0.0,0.0,0.0],\"size\":"
		"[0.5,0.4,0.3]}]}";
	struct oyk_compact *c = oyk_compact_new(0);
	struct oyk_buf r = OYK_BUF_INIT, f = OYK_BUF_INIT;
	assert_int_equal(oyk_compact_frame(c, lab, strlen(lab), &r, &f), 0);
	assert_string_equal(r.data, "{\"type\":\"roster\",\"roster\":1,\"generation\":7,"
			    "\"creature_id\":\"abc\",\"bodies\":[{\"id\":\"seg_0\","
			    "\"size\":[0.5,0.40000000000000002,0.29999999999999999]}]}");
	assert_int_equal(f.len, 24 + 18);
	assert_true(f64((const unsigned char *)f.data + 12) == 0.002926404631502656);
	oyk_buf_free(&r);
	oyk_buf_free(&f);
	oyk_compact_free(c);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(world_frame),
		cmocka_unit_test(lab_frame),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
