// /runs — every run of the record in a table; up to four of them overlaid
// in two charts drawn as SVG: best (solid) and mean (dashed) fitness per
// generation, and the lineages alive in each generation's population.
// The choice lives in the address (?runs=1,2); the charts follow a run
// that is still going (every 10 s).
import { getJSON, el, exactSeed } from './net.mjs';

const MAX = 4;
const COLOURS = ['#7cc4ff', '#ff9f43', '#5ed39a', '#d291ff'];
const SVG = 'http://www.w3.org/2000/svg';
const $ = (id) => document.getElementById(id);
const state = { runs: [], picked: [], curves: new Map(), drawn: 0 };
window.__runs = state; // for the browser tests

function svg(tag, attrs = {}, text) {
	const e = document.createElementNS(SVG, tag);
	for (const [k, v] of Object.entries(attrs))
		e.setAttribute(k, v);
	if (text !== undefined)
		e.textContent = text;
	return e;
}

// a round step for an axis of span v in about n ticks: 1, 2 or 5 × 10^k
function step(v, n) {
	if (!(v > 0))
		return 1;
	const raw = v / n, p = 10 ** Math.floor(Math.log10(raw)), f = raw / p;
	return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * p;
}

const fmt = (x, d = 3) => (Number.isFinite(x) ? x.toFixed(d) : '—');

function pickedFromAddress() {
	const q = new URLSearchParams(location.search).get('runs');
	if (!q)
		return null;
	return q.split(',').map(Number).filter((n) => Number.isInteger(n) && n > 0).slice(0, MAX);
}

function keepInAddress() {
	const u = new URL(location.href);
	if (state.picked.length)
		u.searchParams.set('runs', state.picked.join(','));
	else
		u.searchParams.delete('runs');
	history.replaceState(null, '', u);
}

async function loadCurve(run) {
	const rows = [];
	let from = 0;
	for (;;) { // pages of 10,000 generations
		const page = await getJSON(`/api/generations?run=${run}&from=${from}&limit=10000`);
		rows.push(...page.generations);
		if (page.generations.length < 10000)
			break;
		from = page.generations[page.generations.length - 1].generation + 1;
	}
	state.curves.set(run, rows);
}

// (set through the CSSOM: the server's CSP forbids style attributes)
function swatch(colour) {
	const s = el('span');
	s.style.background = colour;
	return s;
}

function table() {
	const t = $('runs');
	t.querySelectorAll('tr.run').forEach((r) => r.remove());
	for (const r of state.runs) {
		const i = state.picked.indexOf(r.run_id);
		const box = el('input', { type: 'checkbox', 'data-run': r.run_id, 'aria-label': `overlay run ${r.run_id}` });
		box.checked = i >= 0;
		box.onchange = () => toggle(r.run_id, box);
		const started = new Date(r.started_at * 1000).toISOString().replace('T', ' ').slice(0, 16);
		const row = el('tr', { class: `run${i >= 0 ? ' picked' : ''}`, 'data-run': r.run_id },
			el('td', { class: 'swatch' }, box, ' ', i >= 0 ? swatch(COLOURS[i]) : null),
			el('td', { class: 'n' }, r.run_id), el('td', { class: 'n' }, r.seed), el('td', {}, started),
			el('td', { class: 'n' }, `${r.generations}${r.generations_target ? ` / ${r.generations_target}` : ''}`),
			el('td', { class: 'n' }, r.eval_duration ? `${r.eval_duration} s` : '—'),
			el('td', { class: 'n' }, `${r.density} kg/m³`), el('td', {}, r.oyk_version || '—'),
			el('td', { class: 'n' }, fmt(r.best_fitness)));
		t.append(row);
	}
}

async function toggle(run, box) {
	const i = state.picked.indexOf(run);
	if (i >= 0) {
		state.picked.splice(i, 1);
	} else if (state.picked.length >= MAX) {
		box.checked = false;
		$('msg').textContent = `At most ${MAX} runs at once: untick one first.`;
		return;
	} else {
		state.picked.push(run);
	}
	$('msg').textContent = '';
	keepInAddress();
	await refresh(false);
}

// one chart: series [{run, colour, points: [[x, y]], dash}]
function chart(host, series, { ylabel, xmax, ymax, ystep, height }) {
	const W = 900, L = 56, R = 16, T = 12, B = 28, H = height;
	const w = W - L - R, h = H - T - B;
	const X = (x) => L + (xmax ? x / xmax : 0) * w, Y = (y) => T + h - (ymax ? Math.max(0, y) / ymax : 0) * h;
	host.replaceChildren();
	for (let y = 0; y <= ymax + 1e-9; y += ystep) {
		host.append(svg('line', { class: 'grid', x1: L, x2: L + w, y1: Y(y), y2: Y(y) }));
		host.append(svg('text', { x: L - 6, y: Y(y) + 4, 'text-anchor': 'end' }, +y.toFixed(6)));
	}
	const xs = step(xmax, 8);
	for (let x = 0; x <= xmax + 1e-9; x += xs)
		host.append(svg('text', { x: X(x), y: T + h + 16, 'text-anchor': 'middle' }, x));
	host.append(svg('rect', { class: 'frame', x: L, y: T, width: w, height: h }));
	host.append(svg('text', { x: 14, y: T + h / 2, transform: `rotate(-90 14 ${T + h / 2})`, 'text-anchor': 'middle' }, ylabel));
	for (const s of series) {
		const pts = s.points.map(([x, y]) => `${X(x).toFixed(1)},${Y(y).toFixed(1)}`).join(' ');
		host.append(svg('polyline', { points: pts, fill: 'none', stroke: s.colour, 'stroke-width': s.dash ? 1.5 : 2,
			'stroke-dasharray': s.dash || 'none', 'data-run': s.run, class: s.kind }));
	}
	const cursor = svg('line', { class: 'cursor', x1: L, x2: L, y1: T, y2: T + h, visibility: 'hidden' });
	host.append(cursor);
	host.onmousemove = (ev) => {
		const box = host.getBoundingClientRect();
		const x = ((ev.clientX - box.left) / box.width) * W;
		const g = Math.round(((x - L) / w) * xmax);
		if (g < 0 || g > xmax)
			return;
		for (const c of [$('fit'), $('alive')]) {
			const line = c.querySelector('.cursor');
			if (line) {
				line.setAttribute('x1', X(g));
				line.setAttribute('x2', X(g));
				line.setAttribute('visibility', 'visible');
			}
		}
		readout(g);
	};
}

function readout(g) {
	const lines = [`generation ${g}`];
	for (const run of state.picked) {
		const row = (state.curves.get(run) || []).find((r) => r.generation === g);
		if (row)
			lines.push(`run ${run}: best ${fmt(row.best_fitness)} m, mean ${fmt(row.mean_fitness)} m, ${row.lineages_alive} lineages alive`);
	}
	$('readout').textContent = lines.join('\n');
}

function draw() {
	let xmax = 1, fmax = 0, amax = 1;
	const fit = [], alive = [];
	state.picked.forEach((run, i) => {
		const rows = state.curves.get(run) || [];
		for (const r of rows) {
			xmax = Math.max(xmax, r.generation);
			fmax = Math.max(fmax, r.best_fitness);
			amax = Math.max(amax, r.lineages_alive);
		}
		const c = COLOURS[i];
		fit.push({ run, colour: c, kind: 'mean', dash: '5 4', points: rows.map((r) => [r.generation, r.mean_fitness]) });
		fit.push({ run, colour: c, kind: 'best', points: rows.map((r) => [r.generation, r.best_fitness]) });
		alive.push({ run, colour: c, kind: 'alive', points: rows.map((r) => [r.generation, r.lineages_alive]) });
	});
	const fs = step(fmax || 1, 5), as = step(amax, 3);
	chart($('fit'), fit, { ylabel: 'fitness (m)', xmax, ymax: fs * Math.ceil((fmax || 1) / fs), ystep: fs, height: 340 });
	chart($('alive'), alive, { ylabel: 'lineages alive', xmax, ymax: as * Math.ceil(amax / as), ystep: as, height: 150 });
	state.drawn++;
	document.body.dataset.drawn = String(state.drawn);
}

async function refresh(all = true) {
	try {
		state.runs = (await getJSON('/api/runs', exactSeed)).runs;
		if (!state.runs.length)
			$('msg').textContent = 'No run yet: oyk-evolve (or make run) makes one.';
		const known = new Set(state.runs.map((r) => r.run_id));
		state.picked = state.picked.filter((r) => known.has(r));
		for (const run of state.picked)
			if (all || !state.curves.has(run))
				await loadCurve(run);
		table();
		draw();
	} catch (e) {
		$('msg').textContent = e.message;
	}
}

state.picked = pickedFromAddress() || [];
(async () => {
	if (!state.picked.length) {
		try {
			const r = (await getJSON('/api/runs')).runs;
			if (r.length)
				state.picked = [r[0].run_id]; // the newest
		} catch { /* said by refresh */ }
	}
	await refresh();
	setInterval(() => refresh(), 10000);
})();
