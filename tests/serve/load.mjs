#!/usr/bin/env node
// tests/serve/load.mjs — many viewers at once against a running
// oyk-serve: CLIENTS WebSocket subscribers split between /stream (the
// Lab) and /biosphere/stream (the World), plus one stalled client (it
// completes the handshake on /biosphere/stream, then never reads), for
// SECONDS seconds. Prints one JSON summary line:
//
//   world, lab: clients, frames/s over the fast clients (min, median,
//     max), the longest gap between two frames any client saw, events
//     received (total and their types), clients closed or never opened
//   stalled: whether its handshake succeeded, and what had piled up for
//     it (read once the run is over: frames, bytes, a close frame)
//   server: RSS (kB) and CPU% of the server process (and of each of its
//     children), sampled every second from /proc/PID/stat and status
//   load_client: this process's own CPU%, since it shares the machine
//
// usage: node tests/serve/load.mjs [--host H] [--port P] [--clients N]
//            [--seconds S] [--pid PID] [--world-share F] [--min-fps F]
//            [--warmup S]
//
// Environment: OYK_HOST (127.0.0.1), OYK_PORT (8765), OYK_LOAD_CLIENTS
// (200), OYK_LOAD_SECONDS (30), OYK_SERVE_PID (no /proc figures without
// it); the options win. --world-share is the World's share of the
// clients (0.5), --min-fps the least frames/s a World client must get
// (55), --warmup the seconds between the last client's handshake and the
// start of the count (1).
//
// Exit status: 1 when a fast World client got fewer than --min-fps
// frames/s, or a fast client (either stream) was closed or could not
// connect; 0 otherwise (2: usage error). The Lab's rate is reported but
// not judged: the Lab streams frames only while it renders something.
import net from 'node:net';
import fs from 'node:fs';
import crypto from 'node:crypto';
import { execFileSync } from 'node:child_process';
import WebSocket from 'ws';

function usage(msg) {
	if (msg)
		process.stderr.write(`load: ${msg}\n`);
	process.stderr.write('usage: load.mjs [--host H] [--port P] ' +
		'[--clients N] [--seconds S] [--pid PID] [--world-share F] ' +
		'[--min-fps F] [--warmup S]\n');
	process.exit(2);
}

const env = process.env;
const opt = {
	host: env.OYK_HOST || '127.0.0.1',
	port: env.OYK_PORT || '8765',
	clients: env.OYK_LOAD_CLIENTS || '200',
	seconds: env.OYK_LOAD_SECONDS || '30',
	pid: env.OYK_SERVE_PID || '',
	'world-share': '0.5',
	'min-fps': '55',
	warmup: '1',
};
const argv = process.argv.slice(2);
for (let i = 0; i < argv.length; i++) {
	if (argv[i] === '-h' || argv[i] === '--help')
		usage();
	const m = /^--([a-z-]+)(?:=(.*))?$/.exec(argv[i]);
	if (!m || !(m[1] in opt))
		usage(`unknown argument '${argv[i]}'`);
	const v = m[2] !== undefined ? m[2] : argv[++i];
	if (v === undefined)
		usage(`--${m[1]} needs a value`);
	opt[m[1]] = v;
}
const nClients = Number(opt.clients), seconds = Number(opt.seconds);
const share = Number(opt['world-share']), minFps = Number(opt['min-fps']);
const warmup = Number(opt.warmup), port = Number(opt.port);
const pid = opt.pid ? Number(opt.pid) : 0;
if (!Number.isInteger(nClients) || nClients < 1)
	usage('--clients must be a whole number >= 1');
if (!(seconds > 0) || !(warmup >= 0))
	usage('--seconds must be > 0 and --warmup >= 0');
if (!(share >= 0 && share <= 1))
	usage('--world-share must be in [0, 1]');
if (!Number.isInteger(port) || port < 1 || port > 65535)
	usage('--port must be in [1, 65535]');
if (opt.pid && !(Number.isInteger(pid) && pid > 0))
	usage('--pid must be a process id');
if (pid && !fs.existsSync(`/proc/${pid}/stat`))
	usage(`no process ${pid}`);
const host = opt.host;
const nWorld = Math.round(nClients * share), nLab = nClients - nWorld;

const now = () => performance.now();
const TYPE = Buffer.from('{"type":"'); // how oyk-serve tells events apart

// ---- /proc ----

let tick = 100;
try {
	tick = Number(execFileSync('getconf', ['CLK_TCK']).toString()) || 100;
} catch {
	// 100 on every Linux we know
}

function procStat(p) {
	try {
		const s = fs.readFileSync(`/proc/${p}/stat`, 'utf8');
		const close = s.lastIndexOf(')');
		const name = s.slice(s.indexOf('(') + 1, close);
		const f = s.slice(close + 2).split(' ');
		// fields 14 and 15 of stat(5): utime, stime; f[0] is field 3
		return { name, ticks: Number(f[11]) + Number(f[12]) };
	} catch {
		return null;
	}
}

function procRss(p) {
	try {
		const m = /VmRSS:\s+(\d+) kB/.exec(
			fs.readFileSync(`/proc/${p}/status`, 'utf8'));
		return m ? Number(m[1]) : null;
	} catch {
		return null;
	}
}

function childrenOf(p) {
	const out = [];
	try {
		for (const t of fs.readdirSync(`/proc/${p}/task`)) {
			const c = fs.readFileSync(`/proc/${p}/task/${t}/children`,
				'utf8').trim();
			if (c)
				out.push(...c.split(/\s+/).map(Number));
		}
	} catch {
		// gone, or no such file on this kernel
	}
	return out;
}

// per process: the first and last sample in the window, RSS seen
const procs = new Map();
function sample(at) {
	if (!pid)
		return;
	for (const p of [pid, ...childrenOf(pid)]) {
		const st = procStat(p);
		if (!st)
			continue;
		const rss = procRss(p);
		let e = procs.get(p);
		if (!e) {
			e = { name: st.name, first: st, firstAt: at, rssMax: 0,
				cpuMax: 0 };
			procs.set(p, e);
		} else if (at > e.lastAt) {
			const cpu = 100 * (st.ticks - e.last.ticks) / tick /
				((at - e.lastAt) / 1e3);
			e.cpuMax = Math.max(e.cpuMax, cpu);
		}
		e.last = st;
		e.lastAt = at;
		if (rss !== null) {
			e.rss = rss;
			e.rssMax = Math.max(e.rssMax, rss);
		}
	}
}

function procSummary(e) {
	const wall = (e.lastAt - e.firstAt) / 1e3;
	const r1 = (x) => Math.round(10 * x) / 10;
	return {
		name: e.name,
		cpu_pct: wall > 0
			? r1(100 * (e.last.ticks - e.first.ticks) / tick / wall)
			: null,
		cpu_pct_max_1s: r1(e.cpuMax),
		rss_kb: e.rss ?? null,
		rss_kb_max: e.rssMax || null,
		sampled_s: r1(wall),
	};
}

// ---- the fast clients ----

let t0 = Infinity, t1 = Infinity; // the counting window
let ending = false;

function fastClient(stream) {
	const c = {
		stream, open: false, closed: null, error: null,
		frames: 0, events: 0, types: new Set(), last: 0, gap: 0,
	};
	const path = stream === 'world' ? '/biosphere/stream' : '/stream';
	const ws = new WebSocket(`ws://${host}:${port}${path}`, {
		perMessageDeflate: false, skipUTF8Validation: true,
		handshakeTimeout: 10000,
	});
	c.ws = ws;
	c.opened = new Promise((resolve) => {
		ws.on('open', () => {
			c.open = true;
			resolve();
		});
		ws.on('error', (e) => {
			c.error = c.error || e.message;
			resolve();
		});
		ws.on('close', (code, reason) => {
			if (!ending && c.open)
				c.closed = { code, reason: reason.toString() };
			resolve();
		});
	});
	ws.on('message', (data) => {
		const t = now();
		if (t < t0 || t >= t1)
			return;
		if (data.length > TYPE.length &&
		    data.subarray(0, TYPE.length).equals(TYPE)) {
			c.events++;
			const m = /^\{"type":"([^"]*)"/.exec(
				data.subarray(0, 80).toString());
			if (m)
				c.types.add(m[1]);
			return;
		}
		if (c.last)
			c.gap = Math.max(c.gap, t - c.last);
		c.last = t;
		c.frames++;
	});
	return c;
}

// ---- the stalled client ----

function stalledClient() {
	const s = { handshake: false, status: null, error: null, sock: null,
		buf: [], bytes: 0, ended: false };
	s.ready = new Promise((resolve) => {
		const sock = net.connect({ host, port });
		s.sock = sock;
		let head = Buffer.alloc(0);
		const onData = (d) => {
			head = Buffer.concat([head, d]);
			const end = head.indexOf('\r\n\r\n');
			if (end < 0)
				return;
			sock.off('data', onData);
			s.status = head.subarray(0, head.indexOf('\r\n')).toString();
			s.handshake = / 101 /.test(s.status);
			s.buf.push(head.subarray(end + 4));
			s.bytes = head.length - end - 4;
			// from now on, read nothing: the kernel's buffers fill,
			// then the server's
			sock.pause();
			sock.on('data', (x) => {
				s.buf.push(x);
				s.bytes += x.length;
			});
			resolve();
		};
		sock.on('data', onData);
		sock.on('end', () => {
			s.ended = true;
		});
		sock.on('error', (e) => {
			s.error = s.error || e.message;
			resolve();
		});
		sock.on('close', resolve);
		sock.on('connect', () => {
			sock.write('GET /biosphere/stream HTTP/1.1\r\n' +
				`Host: ${host}:${port}\r\n` +
				'Upgrade: websocket\r\nConnection: Upgrade\r\n' +
				'Sec-WebSocket-Key: ' +
				crypto.randomBytes(16).toString('base64') + '\r\n' +
				'Sec-WebSocket-Version: 13\r\n\r\n');
		});
	});
	return s;
}

// What had piled up for the stalled client: read it all (for up to
// 3 s, or until the server hangs up), then walk the frames.
async function drainStalled(s) {
	if (!s.sock || s.sock.destroyed)
		return;
	const start = now();
	let lastBytes = -1, quietSince = now();
	s.sock.resume();
	while (!s.ended && now() - start < 3000) {
		await new Promise((r) => setTimeout(r, 100));
		if (s.bytes !== lastBytes) {
			lastBytes = s.bytes;
			quietSince = now();
		} else if (now() - quietSince > 500) {
			break; // drained; the server still has it open
		}
	}
	const b = Buffer.concat(s.buf);
	let off = 0, frames = 0, close = null, partial = false;
	while (off + 2 <= b.length) {
		const op = b[off] & 0x0f;
		let len = b[off + 1] & 0x7f, h = 2;
		if (len === 126) {
			if (off + 4 > b.length) { partial = true; break; }
			len = b.readUInt16BE(off + 2);
			h = 4;
		} else if (len === 127) {
			if (off + 10 > b.length) { partial = true; break; }
			len = Number(b.readBigUInt64BE(off + 2));
			h = 10;
		}
		if (off + h + len > b.length) {
			partial = true;
			break;
		}
		const p = b.subarray(off + h, off + h + len);
		if (op === 0x8)
			close = { code: len >= 2 ? p.readUInt16BE(0) : null,
				reason: p.subarray(2).toString() };
		else
			frames++;
		off += h + len;
	}
	s.piled = { bytes: b.length, messages: frames, close,
		partial_at_end: partial || off < b.length,
		server_hung_up: s.ended };
}

// ---- the run ----

function median(a) {
	if (!a.length)
		return null;
	const s = [...a].sort((x, y) => x - y), m = s.length >> 1;
	return s.length % 2 ? s[m] : (s[m - 1] + s[m]) / 2;
}
const r2 = (x) => x === null ? null : Math.round(100 * x) / 100;

function streamSummary(cs, window) {
	const fps = cs.filter((c) => c.open).map((c) => c.frames / window);
	const types = new Set();
	for (const c of cs)
		for (const t of c.types)
			types.add(t);
	const closes = {};
	for (const c of cs.filter((x) => x.closed)) {
		const k = `${c.closed.code} ${c.closed.reason}`.trim();
		closes[k] = (closes[k] || 0) + 1;
	}
	return {
		clients: cs.length,
		never_opened: cs.filter((c) => !c.open).length,
		closed: cs.filter((c) => c.closed).length,
		close_reasons: closes,
		errors: cs.filter((c) => c.error).length,
		fps_min: fps.length ? r2(Math.min(...fps)) : null,
		fps_median: r2(median(fps)),
		fps_max: fps.length ? r2(Math.max(...fps)) : null,
		longest_gap_ms: cs.length
			? Math.round(Math.max(0, ...cs.map((c) => c.gap))) : null,
		frames: cs.reduce((n, c) => n + c.frames, 0),
		events: cs.reduce((n, c) => n + c.events, 0),
		events_per_client_median: median(cs.map((c) => c.events)),
		event_types: [...types].sort(),
	};
}

const world = [], lab = [];
for (let i = 0; i < nClients; i++) {
	// interleaved, so both streams see the same connection storm
	if (world.length < nWorld && (lab.length >= nLab || i % 2 === 0))
		world.push(fastClient('world'));
	else
		lab.push(fastClient('lab'));
}
const stalled = stalledClient();
const connectStart = now();
await Promise.all([...world, ...lab].map((c) => c.opened));
await stalled.ready;
const connectMs = now() - connectStart;

t0 = now() + warmup * 1e3;
t1 = t0 + seconds * 1e3;
await new Promise((r) => setTimeout(r, Math.max(0, t0 - now())));
const cpu0 = process.cpuUsage();
sample(now());
const sampler = setInterval(() => sample(now()), 1000);
await new Promise((r) => setTimeout(r, Math.max(0, t1 - now())));
clearInterval(sampler);
sample(now());
const cpu = process.cpuUsage(cpu0);
const window = (t1 - t0) / 1e3;

ending = true;
for (const c of [...world, ...lab])
	c.ws.terminate();
await drainStalled(stalled);
if (stalled.sock)
	stalled.sock.destroy();

const out = {
	host, port, seconds: window, warmup_s: warmup,
	connect_ms: Math.round(connectMs),
	world: streamSummary(world, window),
	lab: streamSummary(lab, window),
	stalled: {
		handshake: stalled.handshake, status: stalled.status,
		error: stalled.error, ...stalled.piled,
	},
	server: pid && procs.has(pid) ? procSummary(procs.get(pid)) : null,
	children: pid ? [...procs.entries()].filter(([p]) => p !== pid)
		.map(([p, e]) => ({ pid: p, ...procSummary(e) })) : [],
	load_client: {
		cpu_pct: Math.round(1000 * (cpu.user + cpu.system) / 1e6 /
			window) / 10,
	},
	min_world_fps: minFps,
};
const bad = [];
if (world.some((c) => c.open && c.frames / window < minFps))
	bad.push(`a World client got fewer than ${minFps} frames/s`);
for (const [name, cs] of [['World', world], ['Lab', lab]]) {
	if (cs.some((c) => c.closed))
		bad.push(`${name} clients were closed`);
	if (cs.some((c) => !c.open))
		bad.push(`${name} clients could not connect`);
}
if (pid && !procs.has(pid))
	bad.push(`the server (pid ${pid}) was not found`);
out.ok = bad.length === 0;
out.problems = bad;
process.stdout.write(JSON.stringify(out) + '\n');
process.exit(out.ok ? 0 : 1);
