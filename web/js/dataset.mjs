// The dataset page: counts, the latest run's top lineages, a genome
// lookup with download.
import { getJSON, count, el, download } from './net.mjs';

const $ = (id) => document.getElementById(id);

async function load() {
	try {
		const s = await getJSON('/api/stats');
		$('d-genomes').textContent = count(s.morphologies_catalogued);
		$('d-generations').textContent = count(s.generations_observed);
		$('d-lineages').textContent = count(s.lineages_diverged);
	} catch { /* shown as dashes */ }
	let l;
	try { l = await getJSON('/api/lineage'); } catch { return; }
	$('d-run').textContent = l.run_id ?? '—';
	const best = new Map();
	for (const g of l.genomes)
		if (!best.has(g.lineage))
			best.set(g.lineage, g);
	const rows = [...best.values()].map((g) => el('tr', {},
		el('td', {}, g.lineage), el('td', { class: 'mono' }, g.id),
		el('td', { class: 'n' }, g.generation), el('td', { class: 'n' }, g.fitness.toFixed(3)),
		el('td', {}, el('a', { href: `#${g.id}`, onclick: () => lookup(g.id) }, 'view'))));
	$('top').append(...rows);
}

async function lookup(id) {
	id = id.trim().toLowerCase();
	$('gid').value = id;
	const msg = $('lookup-msg');
	if (!/^[0-9a-f]{32}$/.test(id)) {
		msg.textContent = 'a genome id is 32 lowercase hex digits';
		$('genome').replaceChildren();
		return;
	}
	const r = await fetch(`/api/genome/${id}`, { cache: 'no-store' });
	if (r.status === 404) {
		msg.textContent = `no genome ${id} in the record`;
		$('genome').replaceChildren();
		return;
	}
	if (!r.ok) {
		msg.textContent = `the server answered ${r.status}`;
		return;
	}
	const text = await r.text();
	const g = JSON.parse(text);
	msg.textContent = '';
	$('genome').replaceChildren(
		el('dl', { class: 'kv' },
			el('dt', {}, 'id'), el('dd', {}, g.id),
			el('dt', {}, 'parent'), el('dd', {}, g.parent_id || 'none (founder)'),
			el('dt', {}, 'generation'), el('dd', {}, g.generation),
			el('dt', {}, 'segments'), el('dd', {}, g.body.segments.length),
			el('dt', {}, 'brain'), el('dd', {}, g.brain.architecture.join(' → '))),
		el('p', {}, el('button', { id: 'download', class: 'primary',
			onclick: () => download(`genome-${g.id}.json`, text) }, 'Download JSON')),
		el('pre', { class: 'code' }, JSON.stringify(g, null, 1).slice(0, 4000)));
}

$('lookup').addEventListener('submit', (e) => {
	e.preventDefault();
	lookup($('gid').value);
});
if (/^#[0-9a-f]{32}$/.test(location.hash))
	lookup(location.hash.slice(1));
load();
