// tests/web/tree.mjs — the /tree page in Debian's chromium against a live
// oyk-serve (held paused, so the record holds still): a real evolution's
// tree draws every genome, zooms, selects (parameters, the path to the
// founder), finds by id and collapses; then a 500-generation run of
// 7,505 genomes (tests/web/make_tree.py) loads and draws, its time
// printed; /runs overlays two real runs' curves (best, mean, lineages
// alive), keeps the choice in the address and adds the big run.
// Screenshots in $OYK_SHOTS (default build/screenshots).
//
// usage: OYK_BIN=build/bin node tests/web/tree.mjs
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
const bin = path.resolve(process.env.OYK_BIN || 'build/bin');
const web = path.resolve(process.env.OYK_WEB || path.join(bin, '..', 'web'));
const port = Number(process.env.OYK_TEST_TREE_PORT || 8767);
const shots = path.resolve(process.env.OYK_SHOTS || path.join(bin, '..', 'screenshots'));
const base = `http://127.0.0.1:${port}`;
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'oyk-tree-test-'));
const db = path.join(tmp, 'tree.db');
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

// the record: two real evolutions (runs 1 and 2), then the big run (3)
for (const [seed, gens] of [[1, 12], [2, 8]])
	execFileSync(path.join(bin, 'oyk-evolve'), ['--db', db, '--seed', String(seed), '--generations', String(gens),
		'--duration', '0.2', '--quiet'], { stdio: ['ignore', 'ignore', 'inherit'] });
const bigRun = Number(execFileSync('/usr/bin/python3', [path.join(here, 'make_tree.py'), db, '500']).toString());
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

try {
	await until('the server answers', async () => (await fetch(`${base}/api/stats`)).ok);
	const tree1 = await (await fetch(`${base}/api/lineage/tree?run=1`)).json();
	browser = await chromium.launch({
		executablePath: process.env.OYK_CHROMIUM || '/usr/bin/chromium',
		args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
			'--disable-component-update', '--disable-sync', '--no-first-run'],
	});
	const page = await browser.newPage({ viewport: { width: 1280, height: 760 } });
	const errors = [];
	page.on('pageerror', (e) => errors.push(e.message));
	page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });

	// ---- a real evolution's tree ----
	await page.goto(`${base}/tree?run=1`);
	await until('run 1 drawn', () => page.evaluate(() => document.body.dataset.state === 'ready'));
	const drawn = await page.evaluate(() => Number(document.body.dataset.drawn));
	ok('every genome of run 1 drawn', drawn === tree1.nodes.length, [drawn, tree1.nodes.length]);
	// the canvas is not blank: many distinct colours
	const colours = await page.evaluate(() => {
		const c = document.getElementById('canvas');
		const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
		const s = new Set();
		for (let i = 0; i < d.length; i += 16)
			s.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
		return s.size;
	});
	ok('the tree has colour', colours > 20, colours);
	await page.screenshot({ path: path.join(shots, 'tree.png') });

	// zoom: the wheel changes the scale
	const k0 = await page.evaluate(() => window.__tree.transform.k);
	const box = await page.locator('#canvas').boundingBox();
	await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
	await page.mouse.wheel(0, -600);
	await until('zoomed in', () => page.evaluate((k) => window.__tree.transform.k > k * 1.5, k0));

	// find by id prefix: selected, the panel shows it, the path to its
	// founder drawn
	const deepest = tree1.nodes.reduce((a, b) => (b.generation > a.generation ? b : a));
	await page.fill('#find', deepest.id.slice(0, 10));
	await page.click('#go');
	await until('found and selected', () => page.evaluate(() => document.getElementById('sel-id')?.textContent),
		10000).then((t) => ok('selected the one asked for', t === deepest.id, t));
	await until('ancestry shown', () => page.evaluate(() => /generations of descent/.test(
		document.getElementById('sel-path')?.textContent || '')));
	const pathLen = await page.evaluate(() => window.__tree.path.size);
	ok('the path to the founder', pathLen === deepest.generation + 1, [pathLen, deepest.generation]);
	await until('its parameters', () => page.evaluate(() =>
		document.querySelectorAll('#sel-params tr').length >= 4));
	await page.screenshot({ path: path.join(shots, 'tree-selected.png') });

	// a click on a node selects it
	const founder = tree1.nodes.find((n) => n.origin === 'founder' && tree1.nodes.some((m) => m.parent === n.id));
	// centre it first, so that it is on screen
	ok('centred', await page.evaluate((id) => window.__tree.centre(id), founder.id));
	const p2 = await page.evaluate((id) => {
		const s = window.__tree, d = s.shown.find((x) => x.data.id === id);
		return s.transform.apply([d.px, d.py]);
	}, founder.id);
	await page.mouse.click(box.x + p2[0], box.y + p2[1]);
	await until('click selects', () => page.evaluate((id) => window.__tree.selected === id, founder.id), 10000);
	// double-click collapses its subtree, again expands it
	const before = await page.evaluate(() => Number(document.body.dataset.drawn));
	await page.mouse.dblclick(box.x + p2[0], box.y + p2[1]);
	await until('collapsed', () => page.evaluate((n) => Number(document.body.dataset.drawn) < n, before), 10000);
	await page.click('#sel-collapse');
	await until('expanded', () => page.evaluate((n) => Number(document.body.dataset.drawn) === n, before), 10000);

	// ---- /runs: two real runs overlaid ----
	const gens1 = (await (await fetch(`${base}/api/generations?run=1`)).json()).generations;
	ok('lineages alive: 20 founders', gens1[0].lineages_alive === 20, gens1[0]);
	ok('lineages alive: fewer later', gens1.at(-1).lineages_alive >= 1 && gens1.at(-1).lineages_alive < 20, gens1.at(-1));
	const lines = () => page.evaluate(() => [...document.querySelectorAll('#fit polyline, #alive polyline')]
		.map((l) => ({ run: Number(l.dataset.run), kind: l.getAttribute('class'), points: l.getAttribute('points').split(' ').length })));
	await page.goto(`${base}/runs?runs=1,2`);
	await until('runs drawn', async () => (await lines()).length === 6);
	let got = await lines();
	ok('runs: best, mean and alive of runs 1 and 2', JSON.stringify(got.map((l) => `${l.run}${l.kind}`).sort())
		=== JSON.stringify(['1alive', '1best', '1mean', '2alive', '2best', '2mean']), got);
	ok('runs: a point per generation', got.every((l) => l.points === (l.run === 1 ? 12 : 8)), got);
	ok('runs: the table has every run', await page.locator('#runs tr.run').count() === 3);
	ok('runs: the table says the seed', (await page.textContent('#runs tr.run[data-run="2"]')).includes('2'));
	// a 64-bit seed with all its digits (a JavaScript number would show 12749967206335005000)
	const bigSeed = await page.textContent(`#runs tr.run[data-run="${bigRun}"] td:nth-child(3)`);
	ok('runs: a 64-bit seed, every digit', bigSeed === '12749967206335004686', bigSeed);
	const chart = await page.locator('#fit').boundingBox();
	await page.mouse.move(chart.x + chart.width * 0.5, chart.y + chart.height / 2);
	await until('runs: the readout', async () => /run 1: best [0-9.]+ m, mean [0-9.]+ m, \d+ lineages alive/
		.test(await page.textContent('#readout')));
	await page.screenshot({ path: path.join(shots, 'runs.png'), fullPage: true });
	// untick run 2, tick the big one: the choice is kept in the address
	await page.click('#runs input[data-run="2"]');
	await until('runs: run 2 gone', async () => (await lines()).every((l) => l.run === 1) && (await lines()).length === 3);
	await page.click(`#runs input[data-run="${bigRun}"]`);
	await until('runs: the big run drawn', async () => (await lines()).some((l) => l.run === bigRun && l.points === 500), 20000);
	ok('runs: the address keeps the choice', new URL(page.url()).searchParams.get('runs') === `1,${bigRun}`, page.url());

	// ---- the 500-generation run ----
	const t0 = Date.now();
	await page.goto(`${base}/tree?run=${bigRun}`);
	await until('the big run drawn', () => page.evaluate(() => document.body.dataset.state === 'ready'), 60000);
	const wall = Date.now() - t0;
	const big = await page.evaluate(() => ({ drawn: Number(document.body.dataset.drawn),
		layout: window.__tree.layoutMs, draw: window.__tree.drawMs, load: window.__tree.loadMs }));
	ok('7,505 genomes drawn', big.drawn === 7505, big);
	console.log(`tree: 7,505 genomes: page ready ${wall} ms after navigation (fetch + layout + draw ` +
		`${Math.round(big.load)} ms: layout ${Math.round(big.layout)} ms, one draw ${Math.round(big.draw)} ms)` +
		` (target: within 3 s)`);
	// a redraw on zoom stays cheap
	await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
	await page.mouse.wheel(0, -300);
	await sleep(300);
	const redraw = await page.evaluate(() => window.__tree.drawMs);
	console.log(`tree: a redraw of 7,505 genomes on zoom: ${Math.round(redraw)} ms`);
	await page.screenshot({ path: path.join(shots, 'tree-500-generations.png') });
	ok('no page errors', errors.length === 0, errors);
} finally {
	await cleanup();
}
console.log(`tree: ${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
