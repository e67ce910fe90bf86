// The family tree of a run (/tree?run=ID): every genome from
// /api/lineage/tree, laid out by d3-hierarchy (founders at the left, each
// genome at the run generation it was born, along x), drawn on a canvas
// (thousands of nodes stay smooth), panned and zoomed by d3-zoom.
// Double-click collapses a subtree; a click selects a genome.
import { getJSON, el, download } from './net.mjs';

const d3 = window.d3;
const $ = (id) => document.getElementById(id);
const canvas = $('canvas');
const ctx = canvas.getContext('2d');
const DX = 28;   // pixels per generation, at zoom 1
const DY = 7;    // pixels per leaf row

const state = { run: null, nodes: [], byId: new Map(), root: null, shown: [],
	collapsed: new Set(), selected: null, path: new Set(), transform: d3.zoomIdentity,
	maxFit: 0, drawMs: 0, layoutMs: 0 };
window.__tree = state; // for the browser test

// turbo-like ramp for fitness in [0, 1] of the run's best
const RAMP = ['#30123b', '#4686fb', '#1ae4b6', '#a2fc3c', '#fabb39', '#e4460a'];
const ramp = d3.interpolateRgbBasis ? d3.interpolateRgbBasis(RAMP) : () => '#7cc4ff';
const BUCKETS = 24;
const bucketColour = Array.from({ length: BUCKETS }, (_, i) => ramp(i / (BUCKETS - 1)));
const bucket = (f) => Math.max(0, Math.min(BUCKETS - 1,
	Math.round((state.maxFit > 0 ? f / state.maxFit : 0) * (BUCKETS - 1))));

function message(t) {
	$('msg').textContent = t;
}

// ---- the data ----
async function load(run) {
	message('loading…');
	const nodes = [];
	let after = null, runId = null;
	for (let page = 0; page < 20; page++) {
		const q = new URLSearchParams({ limit: '50000' });
		if (run)
			q.set('run', run);
		if (after)
			q.set('after', after);
		const r = await getJSON(`/api/lineage/tree?${q}`);
		runId = r.run_id;
		nodes.push(...r.nodes);
		if (!r.next)
			break;
		after = r.next;
	}
	state.run = runId;
	state.nodes = nodes;
	state.byId = new Map(nodes.map((n) => [n.id, n]));
	state.maxFit = nodes.reduce((m, n) => Math.max(m, n.fitness), 0);
	state.collapsed.clear();
	state.selected = null;
	state.path.clear();
	$('run').value = runId ?? '';
	layout();
	fit();
	legend();
}

// ---- the layout: d3.tree for the rows, birth for the columns ----
function layout() {
	const t0 = performance.now();
	const rows = [{ id: '__run', parent: null }];
	const hidden = new Set();
	for (const n of state.nodes) {
		// under a collapsed genome: not shown
		if (n.parent && (hidden.has(n.parent) || state.collapsed.has(n.parent))) {
			hidden.add(n.id);
			continue;
		}
		rows.push({ id: n.id, parent: n.parent && state.byId.has(n.parent) ? n.parent : '__run', n });
	}
	if (rows.length === 1) {
		state.root = null;
		state.shown = [];
		state.layoutMs = performance.now() - t0;
		return;
	}
	const root = d3.stratify().id((d) => d.id).parentId((d) => d.parent)(rows);
	d3.tree().nodeSize([DY, DX]).separation((a, b) => (a.parent === b.parent ? 1 : 1.5))(root);
	state.root = root;
	state.shown = root.descendants().filter((d) => d.data.n);
	for (const d of state.shown) {
		d.px = d.data.n.born * DX;
		d.py = d.x;
	}
	state.layoutMs = performance.now() - t0;
}

// ---- drawing ----
function resize() {
	const r = canvas.getBoundingClientRect();
	const dpr = Math.min(window.devicePixelRatio || 1, 2);
	canvas.width = Math.max(1, Math.round(r.width * dpr));
	canvas.height = Math.max(1, Math.round(r.height * dpr));
	draw();
}

function draw() {
	const t0 = performance.now();
	const dpr = canvas.width / Math.max(1, canvas.getBoundingClientRect().width);
	const { k, x, y } = state.transform;
	ctx.setTransform(1, 0, 0, 1, 0, 0);
	ctx.fillStyle = '#0c0f14';
	ctx.fillRect(0, 0, canvas.width, canvas.height);
	ctx.setTransform(dpr * k, 0, 0, dpr * k, dpr * x, dpr * y);
	// the generation grid
	if (state.shown.length) {
		const last = state.shown.reduce((m, d) => Math.max(m, d.data.n.born), 0);
		const step = k > 0.5 ? 10 : k > 0.1 ? 50 : 100;
		ctx.strokeStyle = '#1a2029';
		ctx.lineWidth = 1 / k;
		ctx.fillStyle = '#5b6676';
		ctx.font = `${11 / k}px ui-monospace, monospace`;
		const top = -y / k, h = canvas.height / dpr / k;
		ctx.beginPath();
		for (let g = 0; g <= last; g += step) {
			ctx.moveTo(g * DX, top);
			ctx.lineTo(g * DX, top + h);
		}
		ctx.stroke();
		for (let g = 0; g <= last; g += step)
			ctx.fillText(String(g), g * DX + 3 / k, top + 12 / k);
	}
	// links: parent → child, an elbow at the child's column
	ctx.strokeStyle = 'rgba(135, 146, 162, 0.35)';
	ctx.lineWidth = 1 / k;
	ctx.beginPath();
	for (const d of state.shown) {
		const p = d.parent;
		if (!p || !p.data.n)
			continue;
		ctx.moveTo(p.px, p.py);
		ctx.lineTo(d.px - DX * 0.5, p.py);
		ctx.lineTo(d.px - DX * 0.5, d.py);
		ctx.lineTo(d.px, d.py);
	}
	ctx.stroke();
	if (state.path.size) {
		ctx.strokeStyle = '#ffffff';
		ctx.lineWidth = 2 / k;
		ctx.beginPath();
		for (const d of state.shown) {
			const p = d.parent;
			if (!p || !p.data.n || !state.path.has(d.data.id) || !state.path.has(p.data.id))
				continue;
			ctx.moveTo(p.px, p.py);
			ctx.lineTo(d.px - DX * 0.5, p.py);
			ctx.lineTo(d.px - DX * 0.5, d.py);
			ctx.lineTo(d.px, d.py);
		}
		ctx.stroke();
	}
	// nodes, one path per colour
	const r = Math.max(1.2, Math.min(3, 2.4 / Math.sqrt(k)) );
	const paths = Array.from({ length: BUCKETS }, () => new Path2D());
	const rings = new Path2D(), squares = new Path2D();
	for (const d of state.shown) {
		const n = d.data.n;
		const path = paths[bucket(n.fitness)];
		if (n.origin === 'fresh') {
			path.rect(d.px - r, d.py - r, 2 * r, 2 * r);
			squares.rect(d.px - r - 1 / k, d.py - r - 1 / k, 2 * r + 2 / k, 2 * r + 2 / k);
		} else {
			path.moveTo(d.px + r, d.py);
			path.arc(d.px, d.py, r, 0, 2 * Math.PI);
		}
		// (rings only when they can be told apart from the dot)
		if (n.elite > 0 && k > 0.4) {
			rings.moveTo(d.px + r + 1.5 / k, d.py);
			rings.arc(d.px, d.py, r + 1.5 / k, 0, 2 * Math.PI);
		}
		if (state.collapsed.has(n.id)) {
			rings.moveTo(d.px + r + 4 / k, d.py);
			rings.lineTo(d.px + r + 10 / k, d.py);
		}
	}
	for (let i = 0; i < BUCKETS; i++) {
		ctx.fillStyle = bucketColour[i];
		ctx.fill(paths[i]);
	}
	ctx.lineWidth = 1 / k;
	ctx.strokeStyle = '#e8edf4';
	ctx.stroke(rings);
	ctx.strokeStyle = '#ffc46b';
	ctx.stroke(squares);
	const sel = state.selected && state.shown.find((d) => d.data.id === state.selected);
	if (sel) {
		ctx.strokeStyle = '#7cc4ff';
		ctx.lineWidth = 2.5 / k;
		ctx.beginPath();
		ctx.arc(sel.px, sel.py, r + 5 / k, 0, 2 * Math.PI);
		ctx.stroke();
	}
	state.drawMs = performance.now() - t0;
	document.body.dataset.drawn = String(state.shown.length);
}

function legend() {
	$('legend').replaceChildren('fitness 0', el('span', { class: 'bar' }),
		`${state.maxFit.toFixed(2)} m · ○ elite ring · □ fresh · ${state.nodes.length} genomes, run ${state.run ?? '—'}`);
	message(state.nodes.length ? '' : 'no genomes in this run yet');
}

// ---- zoom, pan, fit ----
const zoom = d3.zoom().scaleExtent([0.005, 40]).on('zoom', (e) => {
	state.transform = e.transform;
	draw();
});
const sel = d3.select(canvas).call(zoom).on('dblclick.zoom', null);

function fit() {
	const w = canvas.getBoundingClientRect().width, h = canvas.getBoundingClientRect().height;
	if (!state.shown.length || !w || !h) {
		draw();
		return;
	}
	let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
	for (const d of state.shown) {
		x0 = Math.min(x0, d.px); x1 = Math.max(x1, d.px);
		y0 = Math.min(y0, d.py); y1 = Math.max(y1, d.py);
	}
	const k = Math.min(40, 0.92 * Math.min(w / Math.max(1, x1 - x0 + 2 * DX), h / Math.max(1, y1 - y0 + 2 * DY)));
	const t = d3.zoomIdentity.translate(w / 2 - k * (x0 + x1) / 2, h / 2 - k * (y0 + y1) / 2).scale(k);
	sel.call(zoom.transform, t);
}

function centreOn(d, k = Math.max(state.transform.k, 1.5)) {
	const w = canvas.getBoundingClientRect().width, h = canvas.getBoundingClientRect().height;
	sel.call(zoom.transform, d3.zoomIdentity.translate(w / 2 - k * d.px, h / 2 - k * d.py).scale(k));
}

// for the browser test: centre a genome in view
state.centre = (id) => {
	const d = state.shown.find((x) => x.data.id === id);
	if (d)
		centreOn(d);
	return !!d;
};

// ---- picking ----
function nodeAt(ev) {
	const rect = canvas.getBoundingClientRect();
	const [mx, my] = state.transform.invert([ev.clientX - rect.left, ev.clientY - rect.top]);
	let best = null, bd = (10 / state.transform.k) ** 2;
	for (const d of state.shown) {
		const dd = (d.px - mx) ** 2 + (d.py - my) ** 2;
		if (dd < bd) {
			bd = dd;
			best = d;
		}
	}
	return best;
}

canvas.addEventListener('click', (ev) => {
	const d = nodeAt(ev);
	if (d)
		select(d.data.id);
});
canvas.addEventListener('dblclick', (ev) => {
	const d = nodeAt(ev);
	if (d)
		toggle(d.data.id);
});

function toggle(id) {
	if (state.collapsed.has(id))
		state.collapsed.delete(id);
	else
		state.collapsed.add(id);
	layout();
	draw();
	if (state.selected === id)
		showSelected();
}

async function select(id) {
	state.selected = id;
	state.path.clear();
	draw();
	showSelected();
	try {
		const a = await getJSON(`/api/genome/${id}/ancestry`);
		if (state.selected !== id)
			return;
		state.path = new Set(a.ancestry.map((n) => n.id));
		draw();
		$('sel-path').textContent = `${a.ancestry.length - 1} generations of descent from founder ${a.ancestry[a.ancestry.length - 1].id.slice(0, 8)}`;
	} catch (e) {
		$('sel-path').textContent = `ancestry: ${e.message}`;
	}
}

async function showSelected() {
	const id = state.selected, n = state.byId.get(id);
	if (!n)
		return;
	const kids = state.nodes.filter((m) => m.parent === id).length;
	const row = (k, v) => el('tr', {}, el('td', { class: 'dim' }, k), el('td', { class: 'mono' }, String(v)));
	const actions = el('div', { class: 'actions' },
		el('button', { type: 'button', id: 'sel-collapse', onclick: () => toggle(id) },
			state.collapsed.has(id) ? 'Expand' : 'Collapse'),
		el('button', { type: 'button', id: 'sel-download', onclick: async () => {
			const r = await fetch(`/api/genome/${id}`);
			download(`${id}.json`, await r.text(), 'application/json');
		} }, 'Download'),
		el('a', { href: `/dataset#${id}` }, 'in the dataset'));
	const params = el('table', { id: 'sel-params' });
	$('sel').replaceChildren(
		el('div', { class: 'mono', id: 'sel-id' }, id),
		el('table', {}, row('lineage', n.lineage), row('fitness', `${n.fitness.toFixed(4)} m`),
			row('generation', n.generation), row('born', `generation ${n.born}`),
			row('origin', n.origin), row('elite', `${n.elite} generations`), row('children', kids),
			row('parent', n.parent ? n.parent.slice(0, 8) : '—')),
		el('div', { class: 'dim', id: 'sel-path' }, ''),
		actions, el('h2', { class: 'label' }, 'Body and brain'), params);
	try {
		const g = await getJSON(`/api/genome/${id}`);
		if (state.selected !== id)
			return;
		const segs = g.body.segments.map((s, i) => row(`segment ${i}`,
			`${s.size.map((x) => (2 * x).toFixed(2)).join(' × ')} m${s.joint_axis ? ` · hinge ${s.joint_axis.join(',')}` : ' · root'}`));
		params.replaceChildren(...segs, row('brain', g.brain.architecture.join(' → ')));
	} catch (e) {
		params.replaceChildren(row('genome', e.message));
	}
}

// ---- search ----
function find(q) {
	q = q.trim().toLowerCase();
	if (!q)
		return null;
	const n = state.nodes.find((m) => m.id.startsWith(q)) ||
		state.nodes.find((m) => m.lineage.toLowerCase() === q);
	if (!n) {
		message(`no genome or lineage '${q}' in run ${state.run}`);
		return null;
	}
	// open the collapsed ones above it
	let p = n.parent;
	let changed = false;
	while (p) {
		if (state.collapsed.delete(p))
			changed = true;
		p = state.byId.get(p)?.parent;
	}
	if (changed)
		layout();
	message('');
	const d = state.shown.find((x) => x.data.id === n.id);
	if (d)
		centreOn(d);
	select(n.id);
	return n.id;
}

$('controls').addEventListener('submit', async (ev) => {
	ev.preventDefault();
	const run = $('run').value.trim();
	if (run && String(run) !== String(state.run)) {
		history.replaceState(null, '', `/tree?run=${encodeURIComponent(run)}`);
		await load(run).catch((e) => message(e.message));
	}
	find($('find').value);
});
$('fit').addEventListener('click', fit);
new ResizeObserver(resize).observe($('canvas-host'));

const params = new URLSearchParams(location.search);
const t0 = performance.now();
load(params.get('run')).then(() => {
	state.loadMs = performance.now() - t0;
	document.body.dataset.state = 'ready';
	if (params.get('find')) {
		$('find').value = params.get('find');
		find(params.get('find'));
	}
}).catch((e) => {
	message(e.message);
	document.body.dataset.state = 'error';
});
