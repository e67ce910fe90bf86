// The World: every resident from /biosphere/stream, orbit controls, a
// label over each, focus mode, recent events and the hour's stats.
import { THREE, createViewer, Creature } from './scene.mjs';
import { OrbitControls } from '../vendor/OrbitControls.js';
import { getJSON, Stream, poll, duration, el, showStreamState } from './net.mjs';

const $ = (id) => document.getElementById(id);
const FADED = 0.1;

const viewer = createViewer($('viewport'), { fog: [12, 40], floor: 15 });
viewer.camera.position.set(0, 14, 20);
const controls = new OrbitControls(viewer.camera, viewer.canvas);
controls.enableDamping = true;
controls.dampingFactor = 0.08;
controls.minDistance = 1.2;
controls.maxDistance = 36;
controls.maxPolarAngle = Math.PI / 2 - 0.05; // never below the floor
controls.target.set(0, 0, 0);

// a border on the plane's edge (±15 m) and the despawn line (±14 m)
const edge = (h, color) => {
	const g = new THREE.EdgesGeometry(new THREE.PlaneGeometry(2 * h, 2 * h));
	const l = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color }));
	l.rotation.x = -Math.PI / 2;
	l.position.y = 0.004;
	viewer.scene.add(l);
};
edge(15, 0x5a6472);
edge(14, 0x4a2f2f);

const residents = new Map(); // creature_id → {creature, tag, row, info}
// an embodied agent shows by its name (the embedding API), others by
// their lineage
const label = (r) => (r.name ? `▶ ${r.name}` : r.lineage);
let focus = null;
const events = [];
// oyk(7) THE WORLD: the camera eases to the root + (2.5, 1.5, 3.0), in the viewer's
// frame (1.5 m up), at 0.05 a frame
const offsetThree = new THREE.Vector3(2.5, 1.5, 3.0);
const wanted = new THREE.Vector3();
const projected = new THREE.Vector3();

function setFocus(id) {
	focus = id && residents.has(id) ? id : null;
	$('focus').textContent = focus ? label(residents.get(focus).info) : 'all';
	document.body.dataset.focus = focus || '';
	renderList();
	renderFocus();
}

function renderFocus() {
	const r = focus && residents.get(focus);
	if (!r) {
		$('focus-info').replaceChildren(el('dt', {}, 'resident'),
			el('dd', {}, 'none: click one on the left'));
		return;
	}
	const i = r.info;
	const kv = [...(i.name ? [['agent', i.name]] : []),
		['creature', i.creature_id.slice(0, 8)], ['lineage', i.lineage],
		['fitness at origin', `${i.fitness_origin.toFixed(3)} m`],
		['age', duration(i.age_seconds)], ['segments', i.bodies.length]];
	$('focus-info').replaceChildren(...kv.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, v)]));
}

// one row per resident, made when it spawns and kept while it lives (a
// row replaced under the pointer would swallow the click)
function rowOf(x) {
	if (!x.row) {
		const id = x.info.creature_id;
		x.row = el('li', { 'data-id': id,
			onclick: () => setFocus(focus === id ? null : id),
		}, el('span', { class: x.info.name ? 'agent' : '' }, label(x.info)),
		el('span', { class: 'f' }, `${x.info.fitness_origin.toFixed(2)} m`));
	}
	x.row.className = x.info.creature_id === focus ? 'active' : '';
	return x.row;
}

function renderList() {
	const list = $('residents');
	const rows = [...residents.values()].map(rowOf);
	if (!rows.length) {
		list.replaceChildren(el('li', { class: 'empty' }, 'waiting for the World…'));
	} else {
		for (const c of [...list.children])
			if (!rows.includes(c))
				c.remove();
		rows.forEach((r, i) => {
			if (list.children[i] !== r)
				list.insertBefore(r, list.children[i] || null);
		});
	}
	$('count').textContent = residents.size;
}

let seeded = false;

function onFrame(f) {
	if (!seeded) {
		// what came before the page: the residents' own spawns, at the
		// times their ages tell (youngest first)
		seeded = true;
		const now = Date.now();
		for (const r of [...f.residents].sort((a, b) => b.age_seconds - a.age_seconds))
			addEvent({ type: 'resident_spawned', creature_id: r.creature_id, lineage: r.lineage, name: r.name },
				new Date(now - r.age_seconds * 1000));
	}
	const seen = new Set();
	let changed = false;
	for (const r of f.residents) {
		seen.add(r.creature_id);
		let x = residents.get(r.creature_id);
		if (!x) {
			x = { creature: new Creature(viewer.scene, r.creature_id),
				tag: el('div', { class: r.name ? 'tag agent' : 'tag', 'data-id': r.creature_id }, label(r)) };
			$('tags').append(x.tag);
			residents.set(r.creature_id, x);
			changed = true;
			if (focus)
				x.creature.setOpacity(FADED);
		}
		x.info = r;
		x.creature.update(r.bodies);
	}
	for (const [id, x] of residents) {
		if (seen.has(id))
			continue;
		x.creature.dispose();
		x.tag.remove();
		residents.delete(id);
		changed = true;
		if (focus === id)
			setFocus(null); // a despawned focus clears itself
	}
	if (changed)
		renderList();
	$('uptime').textContent = duration(f.uptime);
}

function onEvent(e) {
	if (e.type === 'biosphere_stats') {
		$('spawns').textContent = e.spawns_last_hour;
		$('despawns').textContent = e.despawns_last_hour;
		$('mean-age').textContent = duration(e.mean_resident_age);
		$('residents-count').textContent = e.residents_count;
		return;
	}
	if (e.type === 'resident_spawned' || e.type === 'resident_despawned')
		addEvent(e, new Date());
}

function addEvent(e, at) {
	events.unshift({ at, e });
	events.length = Math.min(events.length, 8);
	$('events').replaceChildren(...events.map(({ at, e: ev }) => el('li', {},
		el('span', { class: 'dim' }, at.toLocaleTimeString('en-GB'), ' '),
		ev.type === 'resident_spawned'
			? el('span', { class: 'sp' }, `+ ${label(ev)}`)
			: el('span', { class: 'de' }, `− ${ev.creature_id.slice(0, 8)} ${ev.reason}`))));
}

new Stream('/biosphere/stream', {
	onMessage: (m) => ('type' in m ? onEvent(m) : onFrame(m)),
	onState: (open) => {
		showStreamState(open);
	},
});

$('show-all').onclick = () => setFocus(null);

controls.addEventListener('change', () => viewer.invalidate());
viewer.frame((dt) => {
	// focus: the camera eases to the resident, the target follows its
	// root, everyone else fades (and back when released)
	// (fades by time, not by frame: about 0.4 s whatever the frame rate)
	const k = 1 - Math.exp(-dt / 150);
	let moving = false;
	for (const [id, x] of residents) {
		const want = !focus || id === focus ? 1 : FADED;
		const a = x.creature.opacity + (want - x.creature.opacity) * k;
		x.creature.setOpacity(Math.abs(a - want) < 0.005 ? want : a);
		moving ||= x.creature.opacity !== want;
	}
	const f = focus && residents.get(focus);
	if (f) {
		wanted.copy(f.creature.root).add(offsetThree);
		// (by time too: about a second to arrive)
		const e = 1 - Math.exp(-dt / 300);
		viewer.camera.position.lerp(wanted, e);
		controls.target.lerp(f.creature.root, e);
		moving ||= viewer.camera.position.distanceToSquared(wanted) > 1e-6 ||
			controls.target.distanceToSquared(f.creature.root) > 1e-6;
	}
	// (true while the orbit's damping still turns the camera)
	moving = controls.update() || moving;
	// the labels: above each root, on screen, faded with their creature
	const w = viewer.canvas.clientWidth, h = viewer.canvas.clientHeight;
	for (const x of residents.values()) {
		projected.copy(x.creature.root);
		projected.y += 0.6;
		projected.project(viewer.camera);
		const visible = projected.z < 1 && Math.abs(projected.x) < 1.1 && Math.abs(projected.y) < 1.1;
		x.tag.style.display = visible ? 'block' : 'none';
		x.tag.style.left = `${((projected.x + 1) / 2) * w}px`;
		x.tag.style.top = `${((1 - projected.y) / 2) * h}px`;
		x.tag.style.opacity = String(x.creature.opacity);
	}
	return moving;
});

poll(async () => {
	const b = await getJSON('/api/biosphere');
	if (b.stats) {
		$('spawns').textContent = b.stats.spawns_last_hour;
		$('despawns').textContent = b.stats.despawns_last_hour;
		$('mean-age').textContent = duration(b.stats.mean_resident_age);
	}
	$('residents-count').textContent = b.residents_count;
}, 10000);

// for tests and the curious: the scene's state, read-only
window.oykWorld = {
	residents: () => [...residents.values()].map((x) => ({ id: x.info.creature_id,
		lineage: x.info.lineage, opacity: x.creature.opacity })),
	focus: () => focus,
};
