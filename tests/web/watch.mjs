// tests/web/watch.mjs — Watch in Debian's chromium against a live
// oyk-serve (held paused): /watch/ID opened as a link plays the genome
// from /replay to its eval_complete (the record's fitness), replayed from
// its recorded trajectory, the Watch
// link of a /dataset row and the Lab's Watch button lead there.
// Screenshots in $OYK_SHOTS (default build/screenshots).
//
// usage: OYK_BIN=build/bin node tests/web/watch.mjs
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
const bin = path.resolve(process.env.OYK_BIN || 'build/bin');
const web = path.resolve(process.env.OYK_WEB || path.join(bin, '..', 'web'));
const port = Number(process.env.OYK_TEST_WATCH_PORT || 8769);
const shots = path.resolve(process.env.OYK_SHOTS || path.join(bin, '..', 'screenshots'));
const base = `http://127.0.0.1:${port}`;
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'oyk-watch-test-'));
const db = path.join(tmp, 'watch.db');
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
async function until(what, fn, ms = 30000) {
	const end = Date.now() + ms;
	let last;
	while (Date.now() < end) {
		try {
			last = await fn();
			if (last)
				return last;
		} catch (e) { last = e.message; }
		await sleep(100);
	}
	ok(`within ${ms / 1000} s: ${what}`, false, last === undefined ? '' : String(last));
	return null;
}

// the record: a real evolution of 1 s evaluations, trajectories kept
execFileSync(path.join(bin, 'oyk-evolve'), ['--db', db, '--seed', '1', '--generations', '3',
	'--duration', '1', '--record-trajectories', '--quiet'], { stdio: ['ignore', 'ignore', 'inherit'] });
fs.writeFileSync(db + '.paused', ''); // no oyk-evolve: the record holds still
const log = fs.openSync(path.join(tmp, 'serve.log'), 'a');
const server = spawn(path.join(bin, 'oyk-serve'), ['--db', db, '--port', String(port), '--jobs', '1',
	'--web', web, '--residents', '1'], { stdio: ['ignore', 'ignore', log] });
let browser = null;
async function cleanup() {
	if (browser)
		await browser.close().catch(() => {});
	if (server.exitCode === null) {
		const done = new Promise((r) => server.once('exit', r));
		server.kill('SIGTERM');
		await Promise.race([done, sleep(10000)]);
	}
	fs.rmSync(tmp, { recursive: true, force: true });
}
process.on('uncaughtException', async (e) => {
	console.log(`FAIL: ${e.stack}`);
	await cleanup();
	process.exit(1);
});

async function plays(page, id, fitness, name) {
	await until(`${name}: complete`, () => page.evaluate(() => document.body.dataset.state === 'complete'), 40000);
	const w = await page.evaluate(() => ({ frames: window.__watch.frames,
		last: window.__watch.last, complete: window.__watch.complete }));
	ok(`${name}: frames`, w.frames === 61, w.frames);
	ok(`${name}: the genome`, w.last && w.last.creature_id === id, w.last && w.last.creature_id);
	ok(`${name}: last fitness so far = the record's`, w.last && w.last.fitness_so_far === fitness,
		[w.last && w.last.fitness_so_far, fitness]);
	ok(`${name}: eval_complete`, w.complete && w.complete.fitness === fitness, w.complete);
	ok(`${name}: the HUD`, (await page.textContent('#hud-fitness')) === `${fitness.toFixed(3)} m`);
	// the record keeps every trajectory: replayed from it, and said so
	ok(`${name}: from its recorded trajectory`, await page.evaluate(() => document.body.dataset.source) === 'trajectory');
	ok(`${name}: the note says how`, /recorded trajectory/.test(await page.textContent('#note')));
}

try {
	await until('the server answers', async () => (await fetch(`${base}/api/stats`)).ok);
	const top = await (await fetch(`${base}/api/lineage`)).json();
	const best = top.genomes[0];
	browser = await chromium.launch({
		executablePath: process.env.OYK_CHROMIUM || '/usr/bin/chromium',
		args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
			'--disable-component-update', '--disable-sync', '--no-first-run',
			'--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
	});
	const page = await browser.newPage({ viewport: { width: 1280, height: 760 } });
	const errors = [];
	page.on('pageerror', (e) => errors.push(e.message));

	// a link: /watch/ID opened directly
	await page.goto(`${base}/watch/${best.id}`);
	await until('parameters', () => page.evaluate(() => document.querySelectorAll('#params dt').length >= 5));
	await plays(page, best.id, best.fitness, 'link');
	await until('trajectory plotted', () => page.evaluate(() => /samples recorded/.test(
		document.getElementById('plot-note').textContent)));
	await page.screenshot({ path: path.join(shots, 'watch.png') });
	// again, from the button
	await page.click('#again');
	await until('again: playing', () => page.evaluate(() => window.__watch.frames > 0 &&
		!window.__watch.complete), 20000);
	// an unknown genome: told so
	await page.goto(`${base}/watch/${'0'.repeat(32)}`);
	await until('unknown: refused', () => page.evaluate(() => document.body.dataset.state === 'refused'));
	ok('unknown: says so', /no genome/.test(await page.textContent('#note')));
	ok('a malformed id is not a page', (await fetch(`${base}/watch/xyz`)).status === 404);

	// from /dataset: a row's Watch link
	await page.goto(`${base}/dataset`);
	await until('dataset rows', () => page.evaluate(() => document.querySelectorAll('#browse tbody tr a.watch').length > 0));
	const rowId = await page.evaluate(() => document.querySelector('#browse tbody tr').dataset.id);
	await page.click('#browse tbody tr:first-child a.watch');
	await until('dataset: on /watch', () => page.url().endsWith(`/watch/${rowId}`), 10000);
	const row = await (await fetch(`${base}/api/genome/${rowId}`)).json();
	const stored = await (await fetch(`${base}/api/lineage/tree?run=1`)).json();
	const fit = stored.nodes.find((n) => n.id === rowId).fitness;
	ok('dataset: the genome', row.id === rowId);
	await plays(page, rowId, fit, 'dataset');

	// from the Lab: its Watch button
	await page.goto(`${base}/lab`);
	await until('the Lab has a genome', () => page.evaluate(() =>
		document.getElementById('hud-creature').textContent !== '—'), 30000);
	await page.click('#watch');
	await until('lab: on /watch', () => /\/watch\/[0-9a-f]{32}$/.test(page.url()), 10000);
	await until('lab: playing', () => page.evaluate(() => window.__watch.frames > 10), 20000);
	await page.screenshot({ path: path.join(shots, 'watch-from-lab.png') });
	ok('no page errors', errors.length === 0, errors);
} finally {
	await cleanup();
}
console.log(`watch: ${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
