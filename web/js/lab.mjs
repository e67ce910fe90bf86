// The Lab: one creature at a time from /stream, the population and its
// lineages, the active genome's parameters and recorded trajectory, and
// one tick per generation.
import { createViewer, Creature, followRig } from './scene.mjs';
import { getJSON, Stream, poll, duration, count, el, download, showStreamState } from './net.mjs';

const $ = (id) => document.getElementById(id);
const fmt = (x, d = 3) => (Number.isFinite(x) ? x.toFixed(d) : '—');

// ---- the viewport ----
const viewer = createViewer($('viewport'), { fog: [9, 30], floor: 15 });
let creature = null;
let shownId = null;
const rig = followRig(viewer, () => creature);

// ---- state ----
const state = { run: null, generation: null, active: null, lineage: [], gens: [],
	best: null, mean: null, startedAt: null, paused: false };

function setText(id, v) {
	const e = $(id);
	if (e.textContent !== String(v))
		e.textContent = v;
}

let toastTimer = 0;
function toast(msg, bad = false) {
	const t = $('toast');
	t.textContent = msg;
	t.className = 'toast show' + (bad ? ' bad' : '');
	clearTimeout(toastTimer);
	toastTimer = setTimeout(() => { t.className = 'toast'; }, 4500);
}

// ---- the stream ----
function onFrame(f) {
	if (f.creature_id !== shownId) {
		shownId = f.creature_id;
		if (creature)
			creature.dispose();
		creature = new Creature(viewer.scene, f.creature_id);
		creature.update(f.bodies);
		rig.snap(creature);
	} else {
		creature.update(f.bodies);
	}
	setText('hud-generation', f.generation);
	setText('hud-creature', f.creature_id.slice(0, 8));
	setText('hud-fitness', `${fmt(f.fitness_so_far)} m`);
	if (state.generation === null || f.generation > state.generation)
		setGeneration(f.generation);
}

function setGeneration(g) {
	state.generation = g;
	setText('generation', g);
}

function onEvent(e) {
	if (e.type === 'generation_complete') {
		setGeneration(e.generation);
		state.best = e.best_fitness;
		state.mean = e.mean_fitness;
		addGeneration({ generation: e.generation, best_fitness: e.best_fitness,
			mean_fitness: e.mean_fitness });
		showStats();
		loadLineage();
	} else if (e.type === 'new_best') {
		toast(`new best: ${fmt(e.fitness)} m, lineage ${e.lineage}`);
	} else if (e.type === 'fresh_injection') {
		toast(`fresh injection: ${e.count} new genomes at generation ${e.generation}`);
	}
}

new Stream('/stream', {
	onMessage: (m) => ('type' in m ? onEvent(m) : onFrame(m)),
	onState: (open) => {
		showStreamState(open);
		if (open) {
			loadRun();
			loadLineage();
		}
	},
});

// ---- population and lineage ----
async function loadLineage() {
	let l;
	try { l = await getJSON('/api/lineage'); } catch { return; }
	state.lineage = l.genomes;
	if (l.run_id !== null && l.run_id !== state.run) {
		state.run = l.run_id;
		setText('run', l.run_id);
		loadGenerations();
	}
	renderPopulation();
	if (!state.active && l.genomes.length)
		activate(l.genomes[0].id);
}

function renderPopulation() {
	const pop = $('population');
	const rows = state.lineage.map((g) => el('li', {
		class: g.id === state.active ? 'active' : '', 'data-id': g.id, title: g.id,
		onclick: () => activate(g.id),
	}, el('span', {}, g.id_short, el('span', { class: 'dim' }, ` g${g.generation}`)),
	el('span', { class: 'f' }, `${fmt(g.fitness, 2)} m`)));
	pop.replaceChildren(...(rows.length ? rows
		: [el('li', { class: 'empty' }, 'waiting for the first generation…')]));

	// the same genomes by founder lineage, the best of each as its label
	const groups = new Map();
	for (const g of state.lineage) {
		const k = groups.get(g.lineage);
		if (!k)
			groups.set(g.lineage, { best: g, n: 1 });
		else
			k.n++;
	}
	const lin = [...groups.entries()].map(([label, { best, n }]) => el('li', {
		class: best.id === state.active ? 'active' : '', 'data-lineage': label,
		onclick: () => activate(best.id),
	}, el('span', {}, label, el('span', { class: 'dim' }, ` ×${n}`)),
	el('span', { class: 'f' }, `${fmt(best.fitness, 2)} m`)));
	$('lineage').replaceChildren(...(lin.length ? lin : [el('li', { class: 'empty' }, '—')]));
}

const axisName = (a) => (!a ? '—' : a[0] ? 'x' : a[1] ? 'y' : 'z');

async function activate(id) {
	state.active = id;
	renderPopulation();
	loadTrajectory(id);
	let g;
	try { g = await getJSON(`/api/genome/${id}`); } catch (e) {
		$('params').replaceChildren(el('dt', {}, 'genome'), el('dd', {}, e.message));
		return;
	}
	if (state.active !== id)
		return;
	const row = state.lineage.find((x) => x.id === id);
	const segs = g.body.segments;
	const arch = g.brain.architecture;
	const weights = g.brain.weights.reduce((n, m) => n + m.length * m[0].length, 0) +
		g.brain.biases.reduce((n, b) => n + b.length, 0);
	const kv = [
		['genome', id.slice(0, 8)], ['generation', g.generation],
		['parent', g.parent_id ? g.parent_id.slice(0, 8) : 'none (founder)'],
		['fitness', row ? `${fmt(row.fitness)} m` : '—'],
		['lineage', row ? row.lineage : '—'],
		['segments', segs.length], ['joints', segs.length - 1],
		['brain', arch.join(' → ')], ['parameters', weights],
	];
	const nodes = [];
	for (const [k, v] of kv)
		nodes.push(el('dt', {}, k), el('dd', {}, v));
	segs.forEach((s, i) => nodes.push(el('dt', {}, `seg ${i}`),
		el('dd', {}, `${s.size.map((x) => (2 * x).toFixed(2)).join('×')} ${axisName(s.joint_axis)}`)));
	$('params').replaceChildren(...nodes);
	$('params').dataset.genome = id;
}

// ---- the active genome's trajectory (oyk-evolve --record-trajectories) ----
// one colour per joint (five at most), none of them the fitness's green
const JOINT_COLOURS = ['#7cc4ff', '#ffc46b', '#ff7a7a', '#b39dff', '#e6e17a'];
const FITNESS_COLOUR = '#5ed39a';
let traj = null; // the plotted trajectory (/api/dataset/trajectories), or null

async function loadTrajectory(id) {
	const c = $('traj-plot'), note = $('traj-note');
	let status = 0, body = null;
	try {
		const r = await fetch(`/api/dataset/trajectories?genome=${id}`, { cache: 'no-store' });
		status = r.status;
		body = await r.json();
	} catch { /* the server is away, or the answer is not JSON */ }
	if (state.active !== id)
		return; // another genome was chosen meanwhile
	const box = $('traj');
	box.dataset.genome = id;
	if (status === 200 && body && body.columns) {
		box.dataset.state = 'plot';
		traj = body;
		c.hidden = false;
		c.dataset.genome = id;
		note.className = 'dim';
		note.textContent = `${body.n_joints} joints · ${body.n_samples} samples at ${body.hz} Hz · ` +
			`final ${fmt(body.columns.fitness_so_far[body.n_samples - 1])} m`;
		drawTrajectory();
		return;
	}
	traj = null;
	box.dataset.state = status === 404 ? 'none' : 'error';
	c.hidden = true;
	delete c.dataset.genome;
	note.className = status === 404 ? 'dim' : 'bad';
	if (status === 404) // the flag kept on one line
		note.replaceChildren('no trajectory recorded for this genome — run oyk-evolve with ',
			el('span', { class: 'flag' }, '--record-trajectories'));
	else
		note.textContent = `cannot load the trajectory: ${status || 'no answer'}` +
			`${body && body.error ? ` ${body.error}` : ''}`;
}

// The smallest of 1, 2, 2.5, 5 × 10^k that is at least v (v > 0).
function niceCeil(v) {
	const p = 10 ** Math.floor(Math.log10(v));
	return [1, 2, 2.5, 5, 10].find((m) => m * p >= v * (1 - 1e-9)) * p;
}
const tick = (v) => String(Number(v.toPrecision(3)));

// Joint angles over time above, the fitness so far below, on one canvas
// sized to its box (both plots share the time axis).
function drawTrajectory() {
	const c = $('traj-plot');
	const w = c.clientWidth, h = c.clientHeight;
	if (!traj || c.hidden || !w || !h)
		return;
	const dpr = window.devicePixelRatio || 1;
	if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
		c.width = Math.round(w * dpr);
		c.height = Math.round(h * dpr);
	}
	const g = c.getContext('2d');
	g.setTransform(dpr, 0, 0, dpr, 0, 0);
	g.clearRect(0, 0, w, h);
	g.font = '10px ui-monospace, "DejaVu Sans Mono", "Liberation Mono", monospace';
	g.textBaseline = 'middle';
	g.lineJoin = 'round';
	const { t, fitness_so_far: fso, joint_angles: angles } = traj.columns;
	const n = t.length, tmax = n > 1 ? t[n - 1] : 1;
	const left = 44, right = 8;
	const X = (s) => left + (s / tmax) * (w - left - right);
	const top = { y0: 24, y1: Math.round(h * 0.56) };
	const bottom = { y0: top.y1 + 30, y1: h - 22 };
	// the angles' own range, to a tenth of a radian (hinges stop at ±1.57)
	const amax = Math.ceil(10 * Math.max(0.1, ...angles.map((a) => Math.max(...a.map(Math.abs))))) / 10;
	const fmax = niceCeil(Math.max(0.01, ...fso));

	// time ticks, shared: about one per 60 px
	const step = niceCeil(tmax / Math.max(1, Math.floor((w - left - right) / 60)));
	g.strokeStyle = '#1b2129';
	g.lineWidth = 1;
	g.fillStyle = '#8792a2';
	g.textAlign = 'center';
	for (let s = 0; s <= tmax + 1e-9; s += step) {
		const x = Math.round(X(s)) + 0.5;
		for (const b of [top, bottom]) {
			g.beginPath();
			g.moveTo(x, b.y0);
			g.lineTo(x, b.y1);
			g.stroke();
		}
		g.fillText(tick(s), Math.min(x, w - right - 6), h - 10);
	}
	g.textAlign = 'right';
	g.fillText('t (s)', left - 8, h - 10);

	// one plot: its frame, value ticks at lo, the middle and hi, a title
	const Y = (b, lo, hi) => (v) => b.y1 - ((v - lo) / (hi - lo)) * (b.y1 - b.y0);
	function frame(b, lo, hi, labels, title) {
		const y = Y(b, lo, hi);
		g.strokeStyle = '#232a34';
		g.strokeRect(left + 0.5, b.y0 + 0.5, w - left - right - 1, b.y1 - b.y0);
		g.textAlign = 'right';
		g.fillStyle = '#8792a2';
		for (const [v, text] of labels) {
			g.fillText(text, left - 4, y(v));
			if (v !== lo && v !== hi) {
				g.strokeStyle = '#2c3540';
				g.beginPath();
				g.moveTo(left, Math.round(y(v)) + 0.5);
				g.lineTo(w - right, Math.round(y(v)) + 0.5);
				g.stroke();
			}
		}
		g.textAlign = 'left';
		g.fillStyle = '#d8dee7';
		g.fillText(title, 4, b.y0 - 13);
		return y;
	}
	function line(values, y, colour) {
		g.strokeStyle = colour;
		g.lineWidth = 1.5;
		g.beginPath();
		values.forEach((v, i) => (i ? g.lineTo(X(t[i]), y(v)) : g.moveTo(X(t[i]), y(v))));
		g.stroke();
	}

	const ya = frame(top, -amax, amax, [[amax, `+${tick(amax)}`], [0, '0'], [-amax, `−${tick(amax)}`]],
		'joint angle (rad)');
	g.save();
	g.beginPath();
	g.rect(left, top.y0, w - left - right, top.y1 - top.y0);
	g.clip();
	angles.forEach((a, j) => line(a, ya, JOINT_COLOURS[j % JOINT_COLOURS.length]));
	g.restore();
	// the legend: j0 j1 ... in their colours, right-aligned on the title row
	g.textAlign = 'right';
	let x = w - right;
	for (let j = angles.length - 1; j >= 0; j--) {
		g.fillStyle = JOINT_COLOURS[j % JOINT_COLOURS.length];
		g.fillText(`j${j}`, x, top.y0 - 13);
		x -= g.measureText(`j${j} `).width;
	}

	const yf = frame(bottom, 0, fmax, [[fmax, tick(fmax)], [fmax / 2, tick(fmax / 2)], [0, '0']],
		'fitness so far (m)');
	line(fso, yf, FITNESS_COLOUR);
	g.textAlign = 'right';
	g.fillStyle = FITNESS_COLOUR;
	g.fillText(`${fmt(fso[n - 1])} m`, w - right, bottom.y0 - 13);
	c.dataset.samples = n;
}
new ResizeObserver(drawTrajectory).observe($('traj-plot'));

// ---- the run, its generations, the stats ----
async function loadRun() {
	try {
		const r = await getJSON('/api/run');
		state.paused = r.paused;
		state.startedAt = r.started_at ?? null;
		$('pause').textContent = r.paused ? 'Resume Run' : 'Pause Run';
		if (r.run_id !== null)
			setText('run', r.run_id);
		if (r.last_generation !== null && state.generation === null)
			setGeneration(r.last_generation);
	} catch { /* the banner says the server is away */ }
}

async function loadGenerations() {
	try {
		const g = await getJSON(`/api/generations?run=${state.run}&limit=10000`);
		const seen = new Set(state.gens.map((x) => x.generation));
		state.gens = g.generations.filter((x) => !seen.has(x.generation)).concat(state.gens)
			.sort((a, b) => a.generation - b.generation);
		const last = state.gens[state.gens.length - 1];
		if (last && state.best === null) {
			state.best = last.best_fitness;
			state.mean = last.mean_fitness;
		}
		drawStrip();
		showStats();
	} catch { /* next time */ }
}

function addGeneration(g) {
	if (state.gens.length && state.gens[state.gens.length - 1].generation >= g.generation)
		return;
	state.gens.push(g);
	drawStrip();
}

function drawStrip() {
	const c = $('strip');
	const w = c.clientWidth, h = c.clientHeight;
	const dpr = window.devicePixelRatio || 1;
	if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
		c.width = Math.round(w * dpr);
		c.height = Math.round(h * dpr);
	}
	const x = c.getContext('2d');
	x.setTransform(dpr, 0, 0, dpr, 0, 0);
	x.clearRect(0, 0, w, h);
	const step = 4, n = Math.max(1, Math.floor((w - 20) / step));
	const shown = state.gens.slice(-n);
	const top = Math.max(0.05, ...state.gens.map((g) => g.best_fitness));
	const base = h - 8, room = h - 30;
	shown.forEach((g, i) => {
		const bh = Math.max(1, (g.best_fitness / top) * room);
		x.fillStyle = g.best_fitness >= top ? '#7cc4ff' : '#3f6f96';
		x.fillRect(10 + i * step, base - bh, step - 1, bh);
	});
	c.dataset.ticks = state.gens.length;
}
new ResizeObserver(drawStrip).observe($('strip'));

function showStats() {
	setText('stat-best', state.best === null ? '—' : `${fmt(state.best)} m`);
	setText('stat-mean', state.mean === null ? '—' : `${fmt(state.mean)} m`);
}

poll(async () => {
	const s = await getJSON('/api/stats');
	setText('stat-residents', s.residents_count);
	setText('stat-genomes', count(s.morphologies_catalogued));
}, 5000);
setInterval(() => {
	if (state.startedAt)
		setText('stat-runtime', duration(Date.now() / 1000 - state.startedAt));
}, 1000);

// ---- actions ----
$('add-agent').onclick = () => $('agent-modal').classList.add('show');
$('agent-close').onclick = () => $('agent-modal').classList.remove('show');

// Watch: the active genome again from the start, on its own page
$('watch').onclick = () => {
	const id = state.active || shownId;
	if (!id)
		return toast('no genome to watch yet', true);
	location.href = `/watch/${id}`;
};

$('export').onclick = async () => {
	const id = state.active || shownId;
	if (!id)
		return toast('no genome to export yet', true);
	const r = await fetch(`/api/genome/${id}`, { cache: 'no-store' });
	if (!r.ok)
		return toast(`cannot export ${id.slice(0, 8)}: ${r.status}`, true);
	download(`genome-${id}.json`, await r.text());
	toast(`genome ${id.slice(0, 8)} downloaded`);
};

$('pause').onclick = () => {
	const verb = state.paused ? 'Resume' : 'Pause';
	$('pause-title').textContent = `${verb} the run`;
	$('pause-go').textContent = verb;
	$('pause-msg').textContent = '';
	$('token').value = sessionStorage.getItem('oyk-admin-token') || '';
	$('pause-modal').classList.add('show');
	$('token').focus();
};
$('pause-close').onclick = () => $('pause-modal').classList.remove('show');
$('pause-go').onclick = async () => {
	const token = $('token').value.trim();
	const what = state.paused ? 'resume' : 'pause';
	const r = await fetch(`/api/run/${what}`, { method: 'POST',
		headers: token ? { Authorization: `Bearer ${token}` } : {} });
	const msg = $('pause-msg');
	if (r.status === 403) {
		msg.textContent = 'This server has no admin token: it was started without ' +
			'--admin-token-file, so nobody can pause it from here.';
		msg.className = 'bad';
		return;
	}
	if (r.status === 401) {
		msg.textContent = token ? 'That is not the admin token.' : 'Enter the admin token.';
		msg.className = 'bad';
		return;
	}
	if (!r.ok) {
		msg.textContent = `The server answered ${r.status}.`;
		msg.className = 'bad';
		return;
	}
	sessionStorage.setItem('oyk-admin-token', token);
	const j = await r.json();
	state.paused = j.paused;
	$('pause').textContent = j.paused ? 'Resume Run' : 'Pause Run';
	$('pause-modal').classList.remove('show');
	toast(j.paused ? 'evolution paused' : 'evolution resumed');
};

loadRun();
loadLineage();

// for tests and the curious: the viewer, read-only by convention
window.oykLab = { viewer, creature: () => creature };
