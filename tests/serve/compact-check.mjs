#!/usr/bin/env node
// tests/serve/compact-check.mjs — the compact encoding decodes to the
// frames the §9 JSON carries: against a running oyk-serve, one client of
// each encoding on each stream for SECONDS seconds; the compact frames,
// decoded by the pages' own decoder (web/js/compact.mjs), are matched to
// the §9 frames of the same time and compared member by member: poses to
// the frames' precision (1e-4 m, 1e-5), ages to 1e-4 s, everything else
// exactly. Prints one JSON line of figures; exit 1 when a frame differs
// or too few were matched.
//
// usage: node tests/serve/compact-check.mjs --port P [--seconds S]
import WebSocket from 'ws';
import { CompactDecoder } from '../../web/js/compact.mjs';

const args = process.argv.slice(2);
const opt = { port: '8765', seconds: '4' };
for (let i = 0; i < args.length; i += 2)
	opt[args[i].replace(/^--/, '')] = args[i + 1];
const port = Number(opt.port), seconds = Number(opt.seconds);

function collect(path) {
	return new Promise((resolve, reject) => {
		const ws = new WebSocket(`ws://127.0.0.1:${port}${path}`,
			{ perMessageDeflate: true });
		const dec = new CompactDecoder();
		const out = { frames: [], rosters: 0, bytes: 0, skipped: 0,
			deflate: null };
		ws.on('open', () => {
			out.deflate = ws.extensions.includes('permessage-deflate');
			setTimeout(() => ws.close(), seconds * 1000);
		});
		ws.on('message', (data, binary) => {
			out.bytes += data.length;
			if (binary) {
				const f = dec.frame(data);
				if (f)
					out.frames.push(f);
				else
					out.skipped++;
				return;
			}
			const m = JSON.parse(data.toString());
			if (m.type === 'roster') {
				out.rosters++;
				dec.setRoster(m);
			} else if (!('type' in m)) {
				out.frames.push(m);
			}
		});
		ws.on('close', () => resolve(out));
		ws.on('error', reject);
	});
}

const problems = [];
function near(what, a, b, tol) {
	if (!(Math.abs(a - b) <= tol + 1e-9))
		problems.push(`${what}: ${a} vs ${b}`);
}
function same(what, a, b) {
	if (JSON.stringify(a) !== JSON.stringify(b))
		problems.push(`${what}: ${JSON.stringify(a)} vs ${JSON.stringify(b)}`);
}
function bodies(what, a, b) {
	same(`${what} count`, a.length, b.length);
	for (let k = 0; k < Math.min(a.length, b.length); k++) {
		same(`${what}[${k}].id`, a[k].id, b[k].id);
		same(`${what}[${k}].size`, a[k].size, b[k].size);
		same(`${what}[${k}] keys`, Object.keys(a[k]), Object.keys(b[k]));
		for (let i = 0; i < 3; i++)
			near(`${what}[${k}].pos[${i}]`, a[k].pos[i], b[k].pos[i], 1e-4);
		for (let i = 0; i < 4; i++)
			near(`${what}[${k}].quat[${i}]`, a[k].quat[i], b[k].quat[i], 1e-5);
	}
}

const [wj, wc, lj, lc] = await Promise.all([
	collect('/biosphere/stream'), collect('/biosphere/stream?format=compact'),
	collect('/stream'), collect('/stream?format=compact')]);

let world = 0, lab = 0;
const byT = new Map(wj.frames.map((f) => [f.t, f]));
for (const c of wc.frames) {
	const j = byT.get(c.t);
	if (!j)
		continue;
	world++;
	same('world keys', Object.keys(c), Object.keys(j));
	same('world uptime', c.uptime, j.uptime);
	same('world residents', c.residents.length, j.residents.length);
	c.residents.forEach((r, i) => {
		const s = j.residents[i];
		if (!s)
			return;
		same(`resident ${i} keys`, Object.keys(r), Object.keys(s));
		for (const k of ['creature_id', 'lineage', 'fitness_origin', 'name'])
			same(`resident ${i} ${k}`, r[k], s[k]);
		near(`resident ${i} age_seconds`, r.age_seconds, s.age_seconds, 1e-4);
		bodies(`resident ${i} bodies`, r.bodies, s.bodies);
	});
}
const byLab = new Map(lj.frames.map((f) => [`${f.creature_id} ${f.t}`, f]));
for (const c of lc.frames) {
	const j = byLab.get(`${c.creature_id} ${c.t}`);
	if (!j)
		continue;
	lab++;
	same('lab keys', Object.keys(c), Object.keys(j));
	same('lab generation', c.generation, j.generation);
	same('lab fitness_so_far', c.fitness_so_far, j.fitness_so_far);
	bodies('lab bodies', c.bodies, j.bodies);
}
const kBs = (x) => Math.round(x.bytes / seconds / 102.4) / 10;
const summary = {
	world_matched: world, lab_matched: lab,
	world_json_kBps: kBs(wj), world_compact_kBps: kBs(wc),
	lab_json_kBps: kBs(lj), lab_compact_kBps: kBs(lc),
	rosters: { world: wc.rosters, lab: lc.rosters },
	deflate: { world_json: wj.deflate, world_compact: wc.deflate,
		lab_json: lj.deflate, lab_compact: lc.deflate },
	problems: problems.slice(0, 10), problem_count: problems.length,
};
console.log(JSON.stringify(summary));
process.exit(problems.length || world < 10 || wc.rosters < 1 ? 1 : 0);
