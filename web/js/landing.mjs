// The landing: the counters from /api/stats (polled) and a small live
// view of the World.
import { THREE, createViewer, Creature } from './scene.mjs';
import { getJSON, Stream, poll, count, duration, showStreamState } from './net.mjs';

const $ = (id) => document.getElementById(id);

poll(async () => {
	const s = await getJSON('/api/stats');
	$('c-genomes').textContent = count(s.morphologies_catalogued);
	$('c-generations').textContent = count(s.generations_observed);
	$('c-lineages').textContent = count(s.lineages_diverged);
	$('c-residents').textContent = count(s.residents_count);
	$('uptime-line').textContent = s.biosphere_active
		? `the World has been up ${duration(s.biosphere_uptime)}`
		: 'the World is starting…';
}, 3000);

const viewer = createViewer($('live'), { fog: [14, 38], floor: 15 });
const creatures = new Map();
let angle = 0, live = false;
// a slow turn (a full one in about a minute) while the World streams;
// at rest while it is down
viewer.frame((dt) => {
	angle += 0.0015 * dt / 16;
	viewer.camera.position.set(Math.sin(angle) * 14, 6.5, Math.cos(angle) * 14);
	viewer.camera.lookAt(new THREE.Vector3(0, 0, 0));
	return live;
});

new Stream('/biosphere/stream', {
	onMessage: (m) => {
		if ('type' in m)
			return;
		const seen = new Set();
		for (const r of m.residents) {
			seen.add(r.creature_id);
			if (!creatures.has(r.creature_id))
				creatures.set(r.creature_id, new Creature(viewer.scene, r.creature_id));
			creatures.get(r.creature_id).update(r.bodies);
		}
		for (const [id, c] of creatures)
			if (!seen.has(id)) {
				c.dispose();
				creatures.delete(id);
			}
		$('live-count').textContent = `${creatures.size} residents`;
	},
	onState: (open) => {
		showStreamState(open);
		live = open;
		if (open)
			viewer.invalidate();
		else
			$('live-count').textContent = 'stream down — reconnecting…';
	},
});
