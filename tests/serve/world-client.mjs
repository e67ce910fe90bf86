#!/usr/bin/env node
// tests/serve/world-client.mjs — one World viewer: subscribe to
// ws://HOST:PORT/biosphere/stream, collect what comes for a while, check
// every frame against §9 and print one JSON summary line.
//
// usage: node tests/serve/world-client.mjs [--host H] [--port P]
//            [--seconds S] [--residents N] [--url ws://...]
//
// Environment: OYK_HOST (127.0.0.1), OYK_PORT (8765), OYK_SECONDS (5),
// OYK_RESIDENTS (10); the options win.
//
// A frame is a message without a "type" member: {"t", "uptime",
// "residents": [{"creature_id", "lineage", "fitness_origin",
// "age_seconds", "bodies": [{"id": "c<i>_seg_<k>", "pos", "quat",
// "size"}]}]}, where i is the resident's index in the frame and k runs
// 0, 1, ... over its segments. Anything with a "type" is an event.
//
// Exit status: 0 when frames came, all of §9's shape, and the last one
// has the expected number of residents; 1 otherwise (2: usage error).
import WebSocket from 'ws';

function usage(msg) {
	if (msg)
		process.stderr.write(`world-client: ${msg}\n`);
	process.stderr.write('usage: world-client.mjs [--host H] [--port P] ' +
		'[--seconds S] [--residents N] [--url URL]\n');
	process.exit(2);
}

const opt = {
	host: process.env.OYK_HOST || '127.0.0.1',
	port: process.env.OYK_PORT || '8765',
	seconds: process.env.OYK_SECONDS || '5',
	residents: process.env.OYK_RESIDENTS || '10',
	url: '',
};
const argv = process.argv.slice(2);
for (let i = 0; i < argv.length; i++) {
	const m = /^--(host|port|seconds|residents|url)(?:=(.*))?$/.exec(argv[i]);
	if (argv[i] === '-h' || argv[i] === '--help')
		usage();
	if (!m)
		usage(`unknown argument '${argv[i]}'`);
	const v = m[2] !== undefined ? m[2] : argv[++i];
	if (v === undefined)
		usage(`--${m[1]} needs a value`);
	opt[m[1]] = v;
}
const seconds = Number(opt.seconds), expected = Number(opt.residents);
if (!(seconds > 0))
	usage('--seconds must be a positive number');
if (!Number.isInteger(expected) || expected < 0)
	usage('--residents must be a whole number');
const url = opt.url || `ws://${opt.host}:${opt.port}/biosphere/stream`;

const ID = /^[0-9a-f]{32}$/;
const isNum = (x) => typeof x === 'number' && Number.isFinite(x);
const isVec = (v, n) => Array.isArray(v) && v.length === n && v.every(isNum);

// null when frame f has §9's shape, else what is wrong with it
function shapeError(f) {
	if (typeof f !== 'object' || f === null || Array.isArray(f))
		return 'not an object';
	if (!isNum(f.t))
		return 't is not a number';
	if (!isNum(f.uptime))
		return 'uptime is not a number';
	if (!Array.isArray(f.residents))
		return 'residents is not an array';
	for (let i = 0; i < f.residents.length; i++) {
		const r = f.residents[i], at = `residents[${i}]`;
		if (typeof r !== 'object' || r === null)
			return `${at} is not an object`;
		if (typeof r.creature_id !== 'string' || !ID.test(r.creature_id))
			return `${at}.creature_id is not 32 hex digits`;
		if (typeof r.lineage !== 'string' || !r.lineage)
			return `${at}.lineage is not a non-empty string`;
		if (!isNum(r.fitness_origin))
			return `${at}.fitness_origin is not a number`;
		if (!isNum(r.age_seconds) || r.age_seconds < 0)
			return `${at}.age_seconds is not a number >= 0`;
		if (!Array.isArray(r.bodies) || !r.bodies.length)
			return `${at}.bodies is not a non-empty array`;
		for (let k = 0; k < r.bodies.length; k++) {
			const b = r.bodies[k], bat = `${at}.bodies[${k}]`;
			if (typeof b !== 'object' || b === null)
				return `${bat} is not an object`;
			if (b.id !== `c${i}_seg_${k}`)
				return `${bat}.id is ${JSON.stringify(b.id)}, not "c${i}_seg_${k}"`;
			if (!isVec(b.pos, 3) || !isVec(b.quat, 4) || !isVec(b.size, 3))
				return `${bat}: pos, quat or size is not 3, 4, 3 numbers`;
		}
	}
	return null;
}

const s = {
	url, seconds, frames: 0, fps: 0, bytes: 0, events: 0,
	event_types: [], residents_last: null, residents_expected: expected,
	shape_ok: true, shape_errors: 0, first_shape_error: null,
	bad_json: 0, uptime_first: null, uptime_last: null, error: null,
	closed: null,
};
const types = new Set();
let opened = 0, last = null, timer = null, done = false;

function finish() {
	if (done)
		return;
	done = true;
	clearTimeout(timer);
	const wall = opened ? (performance.now() - opened) / 1e3 : 0;
	s.fps = wall > 0 ? Math.round(100 * s.frames / wall) / 100 : 0;
	s.event_types = [...types].sort();
	s.residents_last = last ? last.residents.length : null;
	s.seconds = Math.round(1000 * wall) / 1000;
	const ok = s.frames > 0 && s.shape_ok && s.bad_json === 0 &&
		s.residents_last === expected && !s.error && !s.closed;
	s.ok = ok;
	process.stdout.write(JSON.stringify(s) + '\n');
	try {
		ws.terminate();
	} catch {
		// already gone
	}
	process.exit(ok ? 0 : 1);
}

const ws = new WebSocket(url, { perMessageDeflate: false,
	handshakeTimeout: 5000 });
ws.on('open', () => {
	opened = performance.now();
	timer = setTimeout(finish, seconds * 1e3);
});
ws.on('message', (data, isBinary) => {
	s.bytes += data.length;
	let m;
	try {
		if (isBinary)
			throw new Error('binary');
		m = JSON.parse(data.toString('utf8'));
	} catch {
		s.bad_json++;
		return;
	}
	if (m && typeof m === 'object' && 'type' in m) {
		s.events++;
		types.add(String(m.type));
		return;
	}
	s.frames++;
	const err = shapeError(m);
	if (err) {
		s.shape_ok = false;
		s.shape_errors++;
		if (!s.first_shape_error)
			s.first_shape_error = err;
		return;
	}
	if (s.uptime_first === null)
		s.uptime_first = m.uptime;
	s.uptime_last = m.uptime;
	last = m;
});
ws.on('close', (code, reason) => {
	if (!done) {
		s.closed = { code, reason: reason.toString() };
		finish();
	}
});
ws.on('error', (e) => {
	s.error = e.message;
	if (!opened)
		finish();
});
