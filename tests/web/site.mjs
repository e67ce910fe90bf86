// tests/web/site.mjs — the pages in a real browser (Debian's chromium,
// driven by playwright-core) against a live oyk-serve on a temporary
// record: the Lab, the World, the landing, docs and dataset pages, a
// phone-sized screen, reconnection after a server restart, and then the
// Lab's trajectory plot on a second record, made with
// oyk-evolve --record-trajectories.
// Screenshots go to $OYK_SHOTS (default build/screenshots).
//
// usage: OYK_BIN=build/bin node tests/web/site.mjs
// Environment: OYK_BIN (oyk-serve and its children), OYK_WEB (the built
// site, default $OYK_BIN/../web), OYK_TEST_WEB_PORT (default 8766),
// OYK_CHROMIUM (/usr/bin/chromium).
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { chromium } from 'playwright-core';

const bin = path.resolve(process.env.OYK_BIN || 'build/bin');
const web = path.resolve(process.env.OYK_WEB || path.join(bin, '..', 'web'));
const port = Number(process.env.OYK_TEST_WEB_PORT || 8766);
const shots = path.resolve(process.env.OYK_SHOTS || path.join(bin, '..', 'screenshots'));
const base = `http://127.0.0.1:${port}`;
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'oyk-web-test-'));
const db = path.join(tmp, 'site.db');
const tokenFile = path.join(tmp, 'token');
const TOKEN = 'web-test-admin-token';
fs.writeFileSync(tokenFile, TOKEN + '\n');
fs.mkdirSync(shots, { recursive: true });

let passed = 0, failed = 0;
function ok(name, cond, detail = '') {
	if (cond) {
		passed++;
	} else {
		failed++;
		console.log(`FAIL: ${name}${detail !== '' ? `: ${typeof detail === 'string' ? detail : JSON.stringify(detail)}` : ''}`);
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
		await sleep(200);
	}
	ok(`within ${ms / 1000} s: ${what}`, false, last === undefined ? '' : String(last));
	return null;
}

let server = null;
function startServer(record = db, stallWindow = '0') {
	const log = fs.openSync(path.join(tmp, 'serve.log'), 'a');
	// a fresh record's residents are mostly still founders: without the
	// stalled rule they stay while the page's focus is checked
	server = spawn(path.join(bin, 'oyk-serve'), ['--db', record, '--port', String(port),
		'--jobs', '1', '--duration', '2', '--web', web, '--admin-token-file', tokenFile,
		'--stall-window', stallWindow],
	{ stdio: ['ignore', 'ignore', log] });
}
async function stopServer() {
	if (!server || server.exitCode !== null)
		return;
	const done = new Promise((r) => server.once('exit', r));
	server.kill('SIGTERM');
	await done;
}
async function api(p) {
	const r = await fetch(base + p);
	return { status: r.status, text: await r.text() };
}

const browser = await chromium.launch({
	executablePath: process.env.OYK_CHROMIUM || '/usr/bin/chromium',
	args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
		'--disable-component-update', '--disable-sync', '--no-first-run',
		'--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
});

// every page: no script errors, nothing refused by the CSP
const problems = [];
const sockets = []; // every WebSocket a page opened
async function open(url, viewport = { width: 1280, height: 800 }) {
	const ctx = await browser.newContext({ viewport, acceptDownloads: true });
	const page = await ctx.newPage();
	page.on('websocket', (ws) => sockets.push(ws.url()));
	page.on('pageerror', (e) => problems.push(`${url}: ${e.message}`));
	page.on('console', (m) => {
		if (m.type() === 'error' && !/WebSocket connection|Failed to load resource/.test(m.text()))
			problems.push(`${url}: console: ${m.text()}`);
	});
	await page.goto(base + url);
	return page;
}

// How much of a canvas is not the background: the share of sampled
// pixels that differ from the corner pixel's colour, and how many
// distinct colours there are.
async function canvasContent(page, selector) {
	return page.evaluate((sel) => {
		const c = document.querySelector(sel);
		const w = 160, h = 100;
		const x = document.createElement('canvas');
		x.width = w;
		x.height = h;
		const g = x.getContext('2d');
		g.drawImage(c, 0, 0, w, h);
		const d = g.getImageData(0, 0, w, h).data;
		const bg = [d[0], d[1], d[2]];
		let differ = 0;
		const colours = new Set();
		for (let i = 0; i < d.length; i += 4) {
			colours.add((d[i] >> 3) << 10 | (d[i + 1] >> 3) << 5 | d[i + 2] >> 3);
			if (Math.abs(d[i] - bg[0]) + Math.abs(d[i + 1] - bg[1]) + Math.abs(d[i + 2] - bg[2]) > 24)
				differ++;
		}
		return { share: differ / (w * h), colours: colours.size };
	}, selector);
}

try {
	startServer();
	await until('the server answers', async () => (await api('/api/stats')).status === 200, 20000);

	// ---- the Lab ----
	const lab = await open('/lab');
	ok('Lab shows OPEN within 10 s', await until('OPEN', async () =>
		(await lab.textContent('#status')) === 'OPEN', 10000));
	await until('a Lab frame', async () => (await lab.textContent('#hud-fitness')) !== '—', 20000);
	const f1 = await lab.textContent('#hud-fitness');
	const fitnessMoved = await until('the HUD fitness to change', async () =>
		(await lab.textContent('#hud-fitness')) !== f1, 10000);
	ok('HUD fitness changes', !!fitnessMoved, f1);
	ok('HUD shows a creature', /^[0-9a-f]{8}$/.test(await lab.textContent('#hud-creature')));
	const content = await canvasContent(lab, '#viewport canvas');
	ok('the Lab canvas is not blank', content.share > 0.05 && content.colours > 20, content);
	ok('POPULATION fills after the first generation', await until('population rows', async () =>
		(await lab.$$('#population li[data-id]')).length >= 1, 40000));
	// hold evolution still, so that the list and the record agree
	const paused = await fetch(base + '/api/run/pause', { method: 'POST',
		headers: { Authorization: `Bearer ${TOKEN}` } });
	ok('paused through the API', paused.status === 200);
	// the generation in flight is committed first: wait for it, so the
	// list does not change under the clicks below
	ok('evolution stopped', await until('evolve_running false', async () =>
		JSON.parse((await api('/api/run')).text).evolve_running === false, 30000));
	await sleep(1000);
	let lineage = null, rows = null;
	ok('POPULATION is /api/lineage', await until('the list to match the record', async () => {
		lineage = JSON.parse((await api('/api/lineage')).text);
		rows = await lab.$$eval('#population li[data-id]', (ls) => ls.map((l) => l.dataset.id));
		return rows.length === lineage.genomes.length && rows.every((id, i) => lineage.genomes[i].id === id);
	}, 15000), { rows, lineage: lineage && lineage.genomes.map((g) => g.id) });
	ok('LINEAGE groups them', (await lab.$$('#lineage li[data-lineage]')).length >= 1);
	// the README's first ten minutes: the first row is the best; a click
	// on it and Export Genome download it
	const top = rows[0];
	ok('POPULATION: the first row is the best', lineage.genomes[0].id === top &&
		lineage.genomes.every((g) => g.fitness <= lineage.genomes[0].fitness), lineage.genomes);
	await lab.click(`#population li[data-id="${top}"]`);
	ok('the best is active', await until('params of the best', async () =>
		(await lab.getAttribute('#params', 'data-genome')) === top, 5000));
	const [dlBest] = await Promise.all([lab.waitForEvent('download'), lab.click('#export')]);
	const bestFile = path.join(tmp, 'best.json');
	await dlBest.saveAs(bestFile);
	ok('Export Genome: the best', fs.readFileSync(bestFile, 'utf8') === (await api(`/api/genome/${top}`)).text);
	// a click makes a genome active: PARAMETERS shows it
	const pick = rows[rows.length - 1];
	await lab.click(`#population li[data-id="${pick}"]`);
	ok('a click makes it active', await until('params of the clicked genome', async () =>
		(await lab.getAttribute('#params', 'data-genome')) === pick, 5000));
	const stored = JSON.parse((await api(`/api/genome/${pick}`)).text);
	const params = await lab.textContent('#params');
	ok('PARAMETERS: segments, brain shape', params.includes(stored.brain.architecture.join(' → ')) &&
		params.includes(`seg ${stored.body.segments.length - 1}`), params);
	// this server's evolution records no trajectories: the Lab says so
	ok('the genome has no trajectory', (await api(`/api/dataset/trajectories?genome=${pick}`)).status === 404);
	ok('TRAJECTORY: the note for a genome not recorded', await until('the note', async () =>
		(await lab.$(`#traj[data-genome="${pick}"][data-state="none"]`)) !== null, 5000) &&
		(await lab.textContent('#traj-note')).includes('no trajectory recorded for this genome') &&
		!(await lab.isVisible('#traj-plot')), await lab.textContent('#traj-note'));
	// Export Genome downloads exactly /api/genome/:id
	const [dl] = await Promise.all([lab.waitForEvent('download'), lab.click('#export')]);
	const file = path.join(tmp, 'export.json');
	await dl.saveAs(file);
	ok('Export Genome file name', dl.suggestedFilename() === `genome-${pick}.json`, dl.suggestedFilename());
	ok('Export Genome is /api/genome/:id', fs.readFileSync(file, 'utf8') === (await api(`/api/genome/${pick}`)).text);
	// the bottom strip: one tick per generation
	ok('the strip has ticks', await until('ticks', async () =>
		Number(await lab.getAttribute('#strip', 'data-ticks')) >= 1, 5000));
	ok('LIVE STATS best', /m$/.test(await lab.textContent('#stat-best')));
	ok('LIVE STATS residents', await until('residents stat', async () =>
		/^\d+$/.test(await lab.textContent('#stat-residents')), 8000));
	// Add Agent explains the embedding API
	await lab.click('#add-agent');
	ok('Add Agent modal', (await lab.isVisible('#agent-modal')) &&
		(await lab.textContent('#agent-modal')).includes('/embed/v1'));
	await lab.click('#agent-close');
	// Pause Run: a wrong token is told so, the right one pauses
	await lab.click('#pause');
	await lab.fill('#token', 'not-the-token');
	await lab.click('#pause-go');
	ok('Pause Run, wrong token', await until('the refusal', async () =>
		(await lab.textContent('#pause-msg')).includes('not the admin token'), 5000));
	await lab.fill('#token', TOKEN);
	await lab.click('#pause-go');
	ok('Pause Run pauses', await until('paused', async () =>
		JSON.parse((await api('/api/run')).text).paused === true, 5000));
	ok('the button offers Resume', await until('resume label', async () =>
		(await lab.textContent('#pause')) === 'Resume Run', 5000));
	await lab.click('#pause');
	await lab.click('#pause-go');
	ok('Resume Run resumes', await until('resumed', async () =>
		JSON.parse((await api('/api/run')).text).paused === false, 5000));
	await lab.screenshot({ path: path.join(shots, 'lab.png'), timeout: 90000 });

	// ---- the World ----
	const world = await open('/world');
	ok('World shows OPEN', await until('OPEN', async () => (await world.textContent('#status')) === 'OPEN', 10000));
	ok('the World lists >= 8 residents', await until('8 residents', async () =>
		(await world.$$('#residents li[data-id]')).length >= 8, 15000));
	const tags = await world.$$eval('.tag', (ts) => ts.map((t) => t.textContent));
	const listed = await world.$$eval('#residents li[data-id]', (ls) => ls.map((l) => l.dataset.id));
	ok('a label over each resident', tags.length === listed.length && tags.every((t) => /^(fresh|\d+)-[0-9a-f]{8}$/.test(t)), tags);
	const wc = await canvasContent(world, '#viewport canvas');
	ok('the World canvas is not blank', wc.share > 0.05 && wc.colours > 20, wc);
	// the pages take the most compact form the server offers
	ok('the World and the Lab take the compact streams',
		sockets.some((u) => u.endsWith('/biosphere/stream?format=compact')) &&
		sockets.some((u) => u.endsWith('/stream?format=compact')) &&
		!sockets.some((u) => /stream$/.test(u)), sockets);
	await world.screenshot({ path: path.join(shots, 'world.png'), timeout: 90000 });
	// a resident may leave (stalled, aged out) before the click lands:
	// take the next one still listed
	// (software rendering on a busy machine can take seconds between the
	// frames that tell playwright the row holds still)
	let chosen = null;
	for (const id of listed.slice(0, 3)) {
		try {
			// (a click event, not a mouse: seen, the World drawing ten
			// residents in software on two busy cores starved Chromium's
			// input pipeline past 30 s, while scripts still ran)
			await world.dispatchEvent(`#residents li[data-id="${id}"]`, 'click', {}, { timeout: 30000 });
			chosen = id;
			break;
		} catch (e) {
			if (e.name !== 'TimeoutError')
				throw e;
		}
	}
	ok('a listed resident takes the click', chosen !== null, listed);
	const faded = await until('the others to fade', async () => {
		const rs = await world.evaluate(() => window.oykWorld.residents());
		const me = rs.find((r) => r.id === chosen);
		if (!me)
			return 'despawned';
		const others = rs.filter((r) => r.id !== chosen);
		return me.opacity > 0.99 && others.every((r) => Math.abs(r.opacity - 0.1) < 0.02) && rs;
	}, 8000);
	ok('focus fades the others to 0.1', !!faded && faded !== 'despawned', faded);
	const tagOpacity = await world.$$eval('.tag', (ts) => ts.map((t) => [t.dataset.id, Number(t.style.opacity)]));
	ok('their labels fade too', tagOpacity.every(([id, o]) => (id === chosen ? o > 0.99 : Math.abs(o - 0.1) < 0.03)), tagOpacity);
	await sleep(1500);
	await world.screenshot({ path: path.join(shots, 'world-focus.png'), timeout: 90000 });
	ok('focus row marked', (await world.getAttribute(`#residents li[data-id="${chosen}"]`, 'class')) === 'active');
	await world.dispatchEvent('#show-all', 'click'); // (as above)
	ok('Show all restores them', !!await until('all opaque', async () => {
		const rs = await world.evaluate(() => window.oykWorld.residents());
		return rs.every((r) => r.opacity > 0.99) && await world.evaluate(() => window.oykWorld.focus() === null);
	}, 8000));

	// ---- landing, docs, dataset ----
	const home = await open('/');
	ok('landing counters are numbers', await until('numbers', async () => {
		const ns = await home.$$eval('.counter .n', (es) => es.map((e) => e.textContent));
		return ns.length === 4 && ns.every((n) => /^\d[\d,]*$/.test(n)) && ns;
	}, 10000));
	// (evolution is running: the page's count first, then the record's,
	// which can only have grown meanwhile)
	const shownGenomes = Number((await home.textContent('#c-genomes')).replace(/,/g, ''));
	const stats = JSON.parse((await api('/api/stats')).text);
	ok('landing counter is the record\'s', shownGenomes > 0 && shownGenomes <= stats.morphologies_catalogued, [shownGenomes, stats]);
	await sleep(2500);
	const hc = await canvasContent(home, '#live canvas');
	ok('the landing\'s live view is not blank', hc.share > 0.05, hc);
	await home.screenshot({ path: path.join(shots, 'landing.png'), fullPage: true, timeout: 90000 });

	const docs = await open('/docs');
	// the tools of the source tree this test belongs to (the site may be
	// built anywhere: make B=...)
	const repo = path.resolve(path.dirname(new URL(import.meta.url).pathname), '..', '..');
	const tools = fs.readdirSync(path.join(repo, 'cmd')).filter((f) => /^oyk-.*\.c$/.test(f)).map((f) => f.slice(0, -2));
	ok('tools found', tools.length >= 7 && tools.includes('oyk-serve'), tools);
	const index = await docs.textContent('#tool-index');
	for (const t of tools) {
		ok(`docs lists ${t}`, index.includes(`${t}(1)`));
		ok(`docs has the ${t} man page`, (await docs.$(`section.man#${t}`)) !== null);
	}
	ok('docs has the REST and WebSocket contract', (await docs.textContent('#rest')) && (await docs.textContent('main')).includes('/biosphere/stream'));
	await docs.screenshot({ path: path.join(shots, 'docs.png'), timeout: 90000 });

	const ds = await open('/dataset');
	ok('dataset counts', await until('numbers', async () => /^\d[\d,]*$/.test(await ds.textContent('#d-genomes')), 8000));
	ok('dataset top lineages', await until('rows', async () => (await ds.$$('#top tr')).length > 1, 8000));
	await ds.fill('#gid', pick);
	await ds.click('#lookup button');
	await ds.waitForSelector('#download', { timeout: 5000 });
	const [dl2] = await Promise.all([ds.waitForEvent('download'), ds.click('#download')]);
	await dl2.saveAs(file);
	ok('dataset download is /api/genome/:id', fs.readFileSync(file, 'utf8') === (await api(`/api/genome/${pick}`)).text);
	await ds.fill('#gid', '0'.repeat(32));
	await ds.click('#lookup button');
	ok('dataset: unknown genome said so', await until('message', async () =>
		(await ds.textContent('#lookup-msg')).includes('no genome'), 5000));
	// the browser: pages of /api/dataset/genomes, oldest first, over a
	// record held still (evolution paused)
	await fetch(base + '/api/run/pause', { method: 'POST', headers: { Authorization: `Bearer ${TOKEN}` } });
	await until('evolution to stop', async () => JSON.parse((await api('/api/run')).text).evolve_running === false, 30000);
	const walkApi = async (q) => {
		let all = [], cursor = null;
		do {
			const p = JSON.parse((await api(`/api/dataset/genomes?limit=500&${q}${cursor ? `&cursor=${cursor}` : ''}`)).text);
			all = all.concat(p.genomes);
			cursor = p.next_cursor;
		} while (cursor);
		return all;
	};
	const pageIds = async () => ds.$$eval('#browse tbody tr', (rs) => rs.map((r) => r.dataset.id));
	const apiIds = async (q) => JSON.parse((await api(`/api/dataset/genomes?${q}`)).text);
	const first = await apiIds('limit=25');
	ok('dataset browse: the first page', await until('25 rows', async () => {
		const ids = await pageIds();
		return ids.length === 25 && ids.every((id, i) => first.genomes[i].id === id);
	}, 8000), { shown: await pageIds(), api: first.genomes.map((g) => g.id) });
	const cells = await ds.$$eval('#browse tbody tr:first-child td', (ts) => ts.map((t) => t.textContent));
	const g0 = first.genomes[0];
	ok('dataset browse: a row', cells[0] === g0.id.slice(0, 8) && cells[1] === String(g0.run_id) &&
		cells[2] === String(g0.generation) && cells[3] === g0.fitness.toFixed(3) &&
		cells[4] === String(g0.n_segments) && cells[5] === g0.lineage, { cells, g0 });
	ok('dataset browse: Previous off on the first page', await ds.isDisabled('#prev'));
	await ds.click('#next');
	const second = await apiIds(`limit=25&cursor=${first.next_cursor}`);
	ok('dataset browse: Next', await until('page 2', async () => {
		const ids = await pageIds();
		return ids.length === second.genomes.length && ids.every((id, i) => second.genomes[i].id === id) &&
			(await ds.textContent('#page-no')) === 'page 2';
	}, 5000));
	await ds.click('#prev');
	ok('dataset browse: Previous', await until('page 1 again', async () =>
		(await pageIds())[0] === first.genomes[0].id && (await ds.textContent('#page-no')) === 'page 1', 5000));
	// filters: run 1's founders
	await ds.fill('#f-run', '1');
	await ds.fill('#f-gmin', '0');
	await ds.fill('#f-gmax', '0');
	await ds.click('#f-apply');
	const founders = await walkApi('run=1&generation=0:0');
	ok('dataset browse: filtered', founders.length >= 20 && await until('the founders', async () => {
		const ids = await pageIds();
		return ids.length === Math.min(25, founders.length) && ids.every((id, i) => founders[i].id === id);
	}, 5000), founders.length);
	ok('dataset browse: filtered rows', (await ds.$$eval('#browse tbody tr td:nth-child(3)', (ts) =>
		ts.map((t) => t.textContent))).every((g) => g === '0'));
	ok('dataset browse: Next as far as there are more', (await ds.isDisabled('#next')) === (founders.length <= 25));
	// downloads with the filters each table has
	const hrefs = Object.fromEntries(await ds.$$eval('#downloads a', (as) =>
		as.map((a) => [`${a.closest('tr').dataset.table}.${a.dataset.format}`, a.getAttribute('href')])));
	// three formats a table (six tables), and the lineage as Newick too
	ok('dataset downloads: every table and format', Object.keys(hrefs).length === 19 &&
		'lineage.newick' in hrefs, Object.keys(hrefs));
	const argsOf = (h) => Object.fromEntries(new URL(h, base).searchParams);
	ok('dataset downloads: the filters a table has', JSON.stringify(argsOf(hrefs['genomes.jsonl'])) ===
		JSON.stringify({ table: 'genomes', format: 'jsonl', run: '1', generation: '0:0' }) &&
		JSON.stringify(argsOf(hrefs['runs.parquet'])) === JSON.stringify({ table: 'runs', format: 'parquet', run: '1' }) &&
		JSON.stringify(argsOf(hrefs['generations.csv'])) ===
		JSON.stringify({ table: 'generations', format: 'csv', run: '1', generation: '0:0' }), hrefs);
	for (const [k, h] of Object.entries(hrefs)) {
		const r = await fetch(base + h, { method: 'HEAD' });
		ok(`dataset download ${k} answers`, r.status === 200, r.status);
	}
	const [dl3] = await Promise.all([ds.waitForEvent('download'),
		ds.click('#downloads tr[data-table="genomes"] a[data-format="jsonl"]')]);
	const jsonl = path.join(tmp, 'genomes.jsonl');
	await dl3.saveAs(jsonl);
	ok('dataset download file name', dl3.suggestedFilename() === 'oyk-genomes.jsonl', dl3.suggestedFilename());
	const lines = fs.readFileSync(jsonl, 'utf8').trim().split('\n').map((l) => JSON.parse(l));
	ok('dataset download: the rows browsed', lines.length === founders.length &&
		lines.every((g, i) => g.id === founders[i].id && g.genome.id === g.id), [lines.length, founders.length]);
	// a bad filter is told
	await ds.fill('#f-gmin', '5');
	await ds.fill('#f-gmax', '3');
	await ds.click('#f-apply');
	ok('dataset browse: a bad filter is said so', await until('the message', async () =>
		(await ds.textContent('#browse-msg')).includes('MIN is above MAX'), 5000));
	ok('dataset downloads: none for filters refused', (await ds.$$('#downloads a')).length === 0);
	await ds.click('#f-clear');
	ok('dataset browse: cleared', await until('page 1', async () => (await pageIds())[0] === first.genomes[0].id, 5000));
	// a row shows its genome in the lookup
	await ds.click(`#browse tbody tr[data-id="${first.genomes[3].id}"]`);
	ok('dataset browse: a click looks it up', await until('the genome', async () =>
		(await ds.inputValue('#gid')) === first.genomes[3].id &&
		(await ds.textContent('#genome')).includes(first.genomes[3].id), 5000));
	await ds.screenshot({ path: path.join(shots, 'dataset.png'), fullPage: true, timeout: 90000 });
	const dsPhone = await open('/dataset', { width: 390, height: 844 });
	await until('rows on a phone', async () => (await dsPhone.$$('#browse tbody tr')).length > 0, 8000);
	const dsScroll = await dsPhone.evaluate(() => ({ width: document.documentElement.scrollWidth,
		wide: [...document.querySelectorAll('body *')].filter((e) => e.getBoundingClientRect().right > 391)
			.slice(0, 5).map((e) => `${e.tagName}#${e.id}.${e.className}`) }));
	ok('/dataset fits a phone', dsScroll.width <= 390, dsScroll);
	await dsPhone.screenshot({ path: path.join(shots, 'dataset-phone.png'), fullPage: true, timeout: 90000 });
	await dsPhone.context().close();

	// ---- a phone ----
	// (evolution still paused: with it running, the World and the Lab
	// renderer, the phone pages drawing in software once took more than
	// 90 s to give a screenshot on two cores)
	for (const [url, name] of [['/lab', 'lab-phone'], ['/world', 'world-phone'], ['/', 'landing-phone']]) {
		const p = await open(url, { width: 390, height: 844 });
		await sleep(3000);
		const m = await p.evaluate(() => ({ scroll: document.documentElement.scrollWidth,
			canvas: (() => { const c = document.querySelector('canvas'); const r = c.getBoundingClientRect(); return [r.width, r.height]; })() }));
		ok(`${url} fits a phone`, m.scroll <= 390 && m.canvas[0] >= 300 && m.canvas[1] >= 200, m);
		// one retry at most: a page drawing in software on two loaded
		// cores can miss a screenshot's deadline once
		await p.screenshot({ path: path.join(shots, `${name}.png`), timeout: 90000 })
			.catch(() => p.screenshot({ path: path.join(shots, `${name}.png`), timeout: 90000 }));
		await p.context().close(); // each page renders on the CPU: fewer, faster
	}
	await fetch(base + '/api/run/resume', { method: 'POST', headers: { Authorization: `Bearer ${TOKEN}` } });

	// ---- the server goes away and comes back: the pages say so, then reconnect ----
	// (the pages in front again: a background tab's timers are throttled)
	await lab.bringToFront();
	await stopServer();
	// (30 s: seen, the Lab busy drawing in software on two loaded cores
	// took more than 10 to run its close handler, the World less)
	ok('Lab says CLOSED', await until('CLOSED', async () => (await lab.textContent('#status')) === 'CLOSED', 30000));
	ok('Lab says the stream is down', await lab.isVisible('#down'));
	await world.bringToFront();
	ok('World says CLOSED', await until('CLOSED', async () => (await world.textContent('#status')) === 'CLOSED', 30000));
	// drawn on demand: with nothing streaming, a page draws no frames
	// (the camera eases out its last move first)
	const renders = (p) => p.evaluate(() => document.querySelector('canvas').oykViewer.renders);
	for (const [name, p] of [['Lab', lab], ['World', world]]) {
		const r0 = await until(`${name} at rest`, async () => {
			const a = await renders(p);
			await sleep(1500);
			return a === await renders(p) ? a + 1 : 0;
		}, 20000);
		ok(`${name} draws nothing while its stream is down`, r0 > 1, r0);
	}
	// back with the stalled rule on, at 1 s: the young record's founders
	// stand still, and the page's recent events say why they leave
	startServer(db, '1');
	ok('Lab reconnects', await until('OPEN again', async () => (await lab.textContent('#status')) === 'OPEN', 20000));
	ok('World reconnects', await until('OPEN again', async () => (await world.textContent('#status')) === 'OPEN', 20000));
	ok('World frames again', await until('residents', async () => (await world.$$('#residents li[data-id]')).length >= 8, 15000));
	ok('World events list a stalled resident', await until('stalled', async () =>
		(await world.$$eval('#events li .de', (ls) => ls.map((l) => l.textContent))).some((t) => /^− \S+ stalled$/.test(t)),
	30000));
	await world.screenshot({ path: path.join(shots, 'world-stalled.png'), timeout: 90000 });

	// ---- the Lab's trajectory plot: a record made with --record-trajectories ----
	// (held still by its .paused file: the genomes listed are the recorded ones)
	for (const p of [lab, world, home, docs, ds])
		await p.context().close();
	await stopServer();
	const recorded = path.join(tmp, 'recorded.db');
	execFileSync(path.join(bin, 'oyk-evolve'), ['--db', recorded, '--seed', '3', '--generations', '2',
		'--duration', '3', '--record-trajectories', '--quiet'], { stdio: ['ignore', 'ignore', 'inherit'] });
	fs.writeFileSync(recorded + '.paused', '');
	startServer(recorded);
	await until('the recorded record\'s server', async () => (await api('/api/stats')).status === 200, 20000);
	const best = JSON.parse((await api('/api/lineage')).text).genomes;
	const plotted = async (page, id) => until(`the plot of ${id.slice(0, 8)}`, async () =>
		(await page.$(`#traj[data-genome="${id}"][data-state="plot"] canvas[data-genome="${id}"][data-samples]`)) !== null, 20000);
	const labRec = await open('/lab');
	ok('TRAJECTORY: the best genome plotted', !!await plotted(labRec, best[0].id));
	const tj = JSON.parse((await api(`/api/dataset/trajectories?genome=${best[0].id}`)).text);
	ok('TRAJECTORY: every sample', Number(await labRec.getAttribute('#traj-plot', 'data-samples')) === tj.n_samples,
		[await labRec.getAttribute('#traj-plot', 'data-samples'), tj.n_samples]);
	const plot = await canvasContent(labRec, '#traj-plot');
	ok('TRAJECTORY: the plot is not blank', plot.share > 0.03 && plot.colours > 6, plot);
	ok('TRAJECTORY: its caption', (await labRec.textContent('#traj-note')).includes(`${tj.n_samples} samples at ${tj.hz} Hz`),
		await labRec.textContent('#traj-note'));
	await labRec.screenshot({ path: path.join(shots, 'lab-trajectory.png'), timeout: 90000 });
	// another genome (the most joints, for the most lines) replaces it
	const other = best.slice(1).sort((a, b) => b.n_joints - a.n_joints)[0];
	await labRec.click(`#population li[data-id="${other.id}"]`);
	ok('TRAJECTORY: a click plots that genome', !!await plotted(labRec, other.id));
	const plot2 = await canvasContent(labRec, '#traj-plot');
	ok('TRAJECTORY: its plot is not blank', plot2.share > 0.03 && plot2.colours > 6, plot2);
	await (await labRec.$('#traj')).screenshot({ path: path.join(shots, 'lab-trajectory-plot.png'), timeout: 90000 });
	await labRec.context().close();
	const labRecPhone = await open('/lab', { width: 390, height: 844 });
	ok('TRAJECTORY on a phone', !!await plotted(labRecPhone, best[0].id));
	const fit = await labRecPhone.evaluate(() => ({ scroll: document.documentElement.scrollWidth,
		plot: document.getElementById('traj-plot').getBoundingClientRect().width }));
	ok('TRAJECTORY fits a phone', fit.scroll <= 390 && fit.plot >= 300, fit);
	const plot3 = await canvasContent(labRecPhone, '#traj-plot');
	ok('TRAJECTORY on a phone is not blank', plot3.share > 0.03 && plot3.colours > 6, plot3);
	await labRecPhone.screenshot({ path: path.join(shots, 'lab-trajectory-phone.png'), fullPage: true, timeout: 90000 });
	ok('no script errors, nothing refused', problems.length === 0, problems.slice(0, 5));
} finally {
	await browser.close();
	await stopServer();
	fs.rmSync(tmp, { recursive: true, force: true });
}
console.log(`web: ${passed} passed, ${failed} failed (screenshots in ${shots})`);
process.exit(failed ? 1 : 0);
