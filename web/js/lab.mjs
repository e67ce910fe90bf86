// The Lab: one creature at a time from /stream, the population and its
// lineages, the active genome's parameters, and one tick per generation.
import { THREE, createViewer, Creature } from './scene.mjs';
import { getJSON, Stream, poll, duration, count, el, download, showStreamState } from './net.mjs';

const $ = (id) => document.getElementById(id);
const fmt = (x, d = 3) => (Number.isFinite(x) ? x.toFixed(d) : '—');

// ---- the viewport ----
const viewer = createViewer($('viewport'), { fog: [9, 30], floor: 15 });
let creature = null;
let shownId = null;
const target = new THREE.Vector3(0, 0.3, 0);
const offset = new THREE.Vector3(3.0, 1.7, 4.0);
const wanted = new THREE.Vector3();

let lastFrame = performance.now();
viewer.frame(() => {
	const now = performance.now(), dt = Math.min(now - lastFrame, 500);
	lastFrame = now;
	if (!creature)
		return;
	// a damped follow rig: the camera eases towards a point behind and
	// above the root, the look-at point towards the root itself (by
	// time, so that it keeps up at any frame rate)
	target.lerp(creature.root, 1 - Math.exp(-dt / 150));
	// a narrow screen (a phone) needs the camera further back
	const back = Math.max(1, 1.3 / viewer.camera.aspect);
	wanted.copy(offset).multiplyScalar(back).add(creature.root);
	viewer.camera.position.lerp(wanted, 1 - Math.exp(-dt / 350));
	viewer.camera.lookAt(target);
	viewer.sun.position.set(creature.root.x + 6, 12, creature.root.z + 4);
	viewer.sun.target.position.copy(creature.root);
});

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
		target.copy(creature.root);
		viewer.camera.position.copy(creature.root).add(offset);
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
