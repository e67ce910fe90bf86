// /watch/ID: one stored genome's evaluation again, in real time, from the
// /replay WebSocket, in the Lab's viewer with its follow rig; the
// genome's parameters and its recorded trajectory beside it. A shareable
// link: everything comes from the id in the path.
import { createViewer, Creature, followRig } from './scene.mjs';
import { getJSON, el } from './net.mjs';

const $ = (id) => document.getElementById(id);
const id = (location.pathname.match(/^\/watch\/([0-9a-f]{32})$/) || [])[1] || null;
const fmt = (x, d = 3) => (Number.isFinite(x) ? x.toFixed(d) : '—');
const state = { frames: 0, last: null, complete: null, refused: null, source: null };
window.__watch = state; // for the browser test

// ---- the viewer, with the Lab's follow rig (scene.mjs) ----
const viewer = createViewer($('viewport'), { fog: [9, 30], floor: 15 });
let creature = null;
const rig = followRig(viewer, () => creature);

function note(text, bad = false) {
	const n = $('note');
	n.hidden = !text;
	n.textContent = text || '';
	n.className = 'banner' + (text ? ' show' : '') + (bad ? ' bad' : '');
}

function status(text, open) {
	const s = $('status');
	s.textContent = text;
	s.className = `status ${open ? 'open' : 'closed'}`;
}

// ---- the replay ----
let retryTimer = 0;
function watch() {
	if (!id)
		return;
	clearTimeout(retryTimer);
	$('again').disabled = true;
	state.frames = 0;
	state.complete = state.refused = state.source = null;
	note('');
	const ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/replay?genome=${id}`);
	ws.onopen = () => status('PLAYING', true);
	ws.onmessage = (ev) => {
		const m = JSON.parse(ev.data);
		if (m.type === 'replay_start') {
			// from the record's trajectory, or simulated again
			state.source = m.source;
			document.body.dataset.source = m.source;
			return;
		}
		if (m.type === 'eval_complete') {
			state.complete = m;
			const how = state.source === 'trajectory' ? 'replayed from its recorded trajectory' : 'simulated again';
			note(`done: ${fmt(m.fitness, 4)} m in ${fmt(m.steps * 0.002, 2)} s${m.fell ? ' (it fell)' : ''}, ${how}`);
			return;
		}
		if (m.type === 'replay_refused') {
			state.refused = m;
			if (m.retry_after) {
				note(`${m.reason}: retrying in ${m.retry_after} s`, true);
				retryTimer = setTimeout(watch, m.retry_after * 1000);
			} else {
				note(m.reason, true);
			}
			return;
		}
		if (!creature) {
			creature = new Creature(viewer.scene, m.creature_id);
			creature.update(m.bodies);
			rig.snap(creature);
		} else {
			creature.update(m.bodies);
		}
		state.frames++;
		state.last = m;
		$('hud-generation').textContent = m.generation;
		$('hud-creature').textContent = m.creature_id.slice(0, 8);
		$('hud-t').textContent = `${fmt(m.t, 2)} s`;
		$('hud-fitness').textContent = `${fmt(m.fitness_so_far)} m`;
		mark(m.t);
	};
	ws.onclose = () => {
		status('ENDED', false);
		$('again').disabled = false;
		document.body.dataset.state = state.complete ? 'complete' : state.refused ? 'refused' : 'closed';
	};
}
$('again').onclick = watch;

// ---- the genome and its trajectory ----
async function details() {
	if (!id) {
		$('params').replaceChildren(el('dt', {}, 'genome'), el('dd', {}, 'no genome id in the address (/watch/ID)'));
		note('/watch/ID needs a genome id: 32 lower-case hex digits', true);
		return;
	}
	$('gid').textContent = id;
	$('tree-link').href = `/tree?find=${id}`;
	try {
		const g = await getJSON(`/api/genome/${id}`);
		const kv = [['generation', g.generation], ['parent', g.parent_id ? g.parent_id.slice(0, 8) : '—'],
			['segments', g.body.segments.length], ['brain', g.brain.architecture.join(' → ')],
			...g.body.segments.map((s, i) => [`segment ${i}`,
				`${s.size.map((x) => (2 * x).toFixed(2)).join('×')}${s.joint_axis ? ` hinge ${s.joint_axis.join(',')}` : ''}`])];
		$('params').replaceChildren(...kv.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, String(v))]));
	} catch (e) {
		$('params').replaceChildren(el('dt', {}, 'genome'), el('dd', {}, e.message));
	}
	try {
		const r = await fetch(`/api/dataset/trajectories?genome=${id}`, { cache: 'no-store' });
		if (!r.ok) {
			$('plot-note').textContent = r.status === 404
				? 'no trajectory recorded for it (oyk-evolve --record-trajectories)'
				: `the server answered ${r.status}`;
			return;
		}
		traj = await r.json();
		$('plot-note').textContent = `${traj.columns.t.length} samples recorded; the line is the fitness so far`;
		plot();
	} catch (e) {
		$('plot-note').textContent = e.message;
	}
}

let traj = null, now = null;
function mark(t) {
	now = t;
	if (traj)
		plot();
}
function plot() {
	const c = $('plot'), r = c.getBoundingClientRect();
	c.width = Math.max(1, Math.round(r.width));
	c.height = Math.max(1, Math.round(r.height));
	const g = c.getContext('2d'), { t, fitness_so_far: f } = traj.columns;
	const w = c.width, h = c.height, tmax = t[t.length - 1] || 1;
	const fmax = Math.max(0.01, ...f);
	const X = (s) => 30 + (s / tmax) * (w - 38), Y = (v) => h - 16 - (v / fmax) * (h - 28);
	g.fillStyle = '#0c0f14';
	g.fillRect(0, 0, w, h);
	g.strokeStyle = '#232a34';
	g.strokeRect(30.5, 12.5, w - 38, h - 28);
	g.fillStyle = '#8792a2';
	g.font = '11px ui-monospace, monospace';
	g.fillText(`${fmt(fmax, 2)} m`, 2, 16);
	g.fillText(`${fmt(tmax, 0)} s`, w - 30, h - 3);
	g.strokeStyle = '#5ed39a';
	g.lineWidth = 1.5;
	g.beginPath();
	t.forEach((s, i) => (i ? g.lineTo(X(s), Y(f[i])) : g.moveTo(X(s), Y(f[i]))));
	g.stroke();
	if (now !== null) {
		g.strokeStyle = '#7cc4ff';
		g.beginPath();
		g.moveTo(X(now), 12);
		g.lineTo(X(now), h - 16);
		g.stroke();
	}
}

details();
watch();
