// tests/web/agent.mjs — an outside agent in the World page: a live
// oyk-serve, an agent embodied over /embed/v1 (Node's ws, answering every
// observation), and Debian's chromium on /world: the agent is listed and
// labelled by its name, its own creature among the residents, and gone
// from the page once released. Screenshot: world-agent.png.
//
// usage: OYK_BIN=build/bin node tests/web/agent.mjs
// Environment as tests/web/site.mjs; OYK_TEST_AGENT_PORT (default 8768).
import { execFileSync, spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { chromium } from 'playwright-core';
import WebSocket from 'ws';

const bin = path.resolve(process.env.OYK_BIN || 'build/bin');
const web = path.resolve(process.env.OYK_WEB || path.join(bin, '..', 'web'));
const port = Number(process.env.OYK_TEST_AGENT_PORT || 8768);
const shots = path.resolve(process.env.OYK_SHOTS || path.join(bin, '..', 'screenshots'));
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'oyk-agent-test-'));
const db = path.join(tmp, 'a.db');
fs.mkdirSync(shots, { recursive: true });

let passed = 0, failed = 0;
function ok(name, cond, detail = '') {
	if (cond) {
		passed++;
	} else {
		failed++;
		console.log(`FAIL: ${name}${detail !== '' ? `: ${JSON.stringify(detail)}` : ''}`);
	}
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
async function until(what, fn, ms = 20000) {
	const end = Date.now() + ms;
	let last;
	while (Date.now() < end) {
		try {
			last = await fn();
			if (last)
				return last;
		} catch (e) { last = e.message; }
		await sleep(200);
	}
	ok(`within ${ms / 1000} s: ${what}`, false, last === undefined ? '' : String(last));
	return null;
}

execFileSync(path.join(bin, 'oyk-evolve'), ['--db', db, '--seed', '3', '--generations', '2',
	'--duration', '2', '--quiet'], { stdio: 'ignore' });
fs.writeFileSync(db + '.paused', 'paused\n');
const key = execFileSync(path.join(bin, 'oyk-serve'), ['key', 'add', '--workspace', 'web',
	'--db', db], { encoding: 'utf8', stdio: ['ignore', 'pipe', 'ignore'] }).trim();
const log = fs.openSync(path.join(tmp, 'serve.log'), 'a');
const server = spawn(path.join(bin, 'oyk-serve'), ['--db', db, '--port', String(port),
	'--residents', '4', '--web', web], { stdio: ['ignore', 'ignore', log] });
const browser = await chromium.launch({
	executablePath: process.env.OYK_CHROMIUM || '/usr/bin/chromium',
	args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
		'--disable-component-update', '--disable-sync', '--no-first-run',
		'--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
});
let ws = null;
try {
	await until('the server', async () => (await (await fetch(`http://127.0.0.1:${port}/api/biosphere`)).json()).active);
	ws = new WebSocket(`ws://127.0.0.1:${port}/embed/v1`, ['oykos.embed.v1', `oykos.embed.v1+key.${key}`]);
	let grant = null, terminated = null, nj = 0;
	ws.on('message', (data) => {
		const m = JSON.parse(data.toString());
		if (m.type === 'session_open')
			// the browser's software rendering loads the machine: the
			// longest budget, so that a slow turn does not end the body
			ws.send(JSON.stringify({ type: 'embody_request', body: { source: 'top' }, name: 'web-agent',
				latency_budget_ms: 100 }));
		else if (m.type === 'embody_grant') {
			grant = m;
			nj = m.n_joints;
		} else if (m.type === 'step_observation')
			ws.send(JSON.stringify({ type: 'step_action', step: m.step, action: new Array(nj).fill(0) }));
		else if (m.type === 'terminated')
			terminated = m;
		else if (m.type === 'error')
			console.log(`agent: ${m.code}: ${m.message}`);
	});
	ok('granted', await until('the grant', async () => grant));
	const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
	const errors = [];
	page.on('pageerror', (e) => errors.push(String(e)));
	await page.goto(`http://127.0.0.1:${port}/world`);
	const row = await until('the agent listed', async () => {
		const rows = await page.$$eval('#residents li[data-id]', (ls) => ls.map((l) => [l.dataset.id, l.textContent]));
		return rows.find(([id]) => id === grant.creature_id);
	});
	ok('listed by its name', row && row[1].includes('▶ web-agent'), row);
	const tag = await until('its label', async () => page.$eval(`.tag[data-id="${grant.creature_id}"]`,
		(t) => [t.textContent, t.className]));
	ok('labelled by its name', tag && tag[0] === '▶ web-agent' && tag[1].includes('agent'), tag);
	const others = await page.$$eval('#residents li[data-id]', (ls) => ls.length);
	ok('beside the drawn residents', others >= 3, others);
	await page.click(`#residents li[data-id="${grant.creature_id}"]`);
	ok('focus names the agent', await until('focus', async () =>
		(await page.textContent('#focus')) === '▶ web-agent'));
	ok('its details say agent', (await page.textContent('#focus-info')).includes('web-agent'));
	await page.screenshot({ path: path.join(shots, 'world-agent.png') });
	ws.send(JSON.stringify({ type: 'release' }));
	ok('released', await until('terminated', async () => terminated && terminated.reason === 'released'));
	ok('gone from the page', await until('gone', async () =>
		!(await page.$(`#residents li[data-id="${grant.creature_id}"]`))));
	ok('no page error', errors.length === 0, errors);
} finally {
	if (ws)
		ws.close();
	await browser.close();
	const done = new Promise((r) => server.once('exit', r));
	server.kill('SIGTERM');
	await done;
	fs.rmSync(tmp, { recursive: true, force: true });
}
console.log(`web agent: ${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
