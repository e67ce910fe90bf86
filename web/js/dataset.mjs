// The dataset page: counts, the latest run's top lineages, a browser of
// the genomes (/api/dataset/genomes, filtered, page by page), downloads of
// every table (/api/dataset/exports), and a genome lookup with download.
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

// ---- browse ----

const PAGE = 25;
// A page reads a bounded stretch of the record: with a filter few genomes
// pass it may come back short, with a cursor to go on. The page asks on
// (at most this many times) until it has PAGE rows or reaches the end.
const HOPS = 40;

// The filters as the inputs hold them: name → value, for those given.
function filters() {
	const v = (id) => $(id).value.trim();
	const f = {};
	if (v('f-run'))
		f.run = v('f-run');
	if (v('f-gmin') || v('f-gmax'))
		f.generation = `${v('f-gmin')}:${v('f-gmax')}`;
	if (v('f-fmin') || v('f-fmax'))
		f.fitness = `${v('f-fmin')}:${v('f-fmax')}`;
	if (v('f-lineage'))
		f.lineage = v('f-lineage');
	return f;
}

function query(params) {
	return new URLSearchParams(params).toString();
}

// What the browser shows: the filters it was given, the cursor each page
// shown so far began at (the last is the current page's), and where the
// next page begins (null: this is the last).
const browse = { filters: {}, starts: [null], next: null, busy: false };

async function fetchPage(start) {
	let rows = [], cursor = start, hops = 0;
	do {
		const p = { ...browse.filters, limit: PAGE - rows.length };
		if (cursor)
			p.cursor = cursor;
		const r = await fetch(`/api/dataset/genomes?${query(p)}`, { cache: 'no-store' });
		let body;
		try { body = await r.json(); } catch { body = {}; }
		if (!r.ok)
			throw new Error(body.error || `the server answered ${r.status}`);
		rows = rows.concat(body.genomes);
		cursor = body.next_cursor;
	} while (cursor && rows.length < PAGE && ++hops < HOPS);
	return { rows, next: cursor };
}

const short = (id) => (id ? id.slice(0, 8) : '—');
const when = (t) => new Date(t * 1000).toISOString().slice(0, 19).replace('T', ' ');

function show(rows) {
	const tbody = $('browse').tBodies[0];
	tbody.replaceChildren(...rows.map((g) => el('tr', { class: 'pick', 'data-id': g.id,
		title: g.id, onclick: () => { lookup(g.id); $('lookup-title').scrollIntoView(); } },
	el('td', { class: 'mono' }, short(g.id)), el('td', { class: 'n' }, g.run_id),
	el('td', { class: 'n' }, g.generation), el('td', { class: 'n' }, g.fitness.toFixed(3)),
	el('td', { class: 'n' }, g.n_segments), el('td', {}, g.lineage),
	el('td', { class: 'mono' }, short(g.parent_id)), el('td', {}, when(g.created_at)),
	el('td', {}, el('a', { href: `/watch/${g.id}`, class: 'watch', onclick: (ev) => ev.stopPropagation() }, 'Watch')))));
}

async function turn(start) {
	if (browse.busy)
		return;
	browse.busy = true;
	$('prev').disabled = $('next').disabled = true;
	const msg = $('browse-msg');
	try {
		const { rows, next } = await fetchPage(start);
		show(rows);
		browse.next = next;
		msg.classList.remove('bad');
		msg.textContent = rows.length ? ''
			: next ? 'no genome passes the filters in this stretch of the record; Next looks further'
				: 'no genome passes the filters';
	} catch (e) {
		msg.classList.add('bad');
		msg.textContent = e.message;
		$('browse').tBodies[0].replaceChildren();
		browse.next = null;
		downloads(null); // the same filters would fail there too
	}
	browse.busy = false;
	$('page-no').textContent = `page ${browse.starts.length}`;
	$('prev').disabled = browse.starts.length < 2;
	$('next').disabled = !browse.next;
}

function apply() {
	browse.filters = filters();
	browse.starts = [null];
	downloads(browse.filters);
	turn(null);
}

$('filters').addEventListener('submit', (e) => {
	e.preventDefault();
	apply();
});
$('f-clear').addEventListener('click', () => {
	for (const id of ['f-run', 'f-gmin', 'f-gmax', 'f-fmin', 'f-fmax', 'f-lineage'])
		$(id).value = '';
	apply();
});
$('next').addEventListener('click', () => {
	if (!browse.next || browse.busy)
		return;
	browse.starts.push(browse.next);
	turn(browse.next);
});
$('prev').addEventListener('click', () => {
	if (browse.starts.length < 2 || browse.busy)
		return;
	browse.starts.pop();
	turn(browse.starts[browse.starts.length - 1]);
});

// ---- downloads ----

// The filters each table has (the server refuses any other with a 400).
const TABLES = [
	['genomes', ['run', 'generation', 'fitness', 'lineage']],
	['generations', ['run', 'generation']],
	['populations', ['run', 'generation', 'fitness']],
	['lineage', ['run', 'generation', 'lineage']],
	['runs', ['run']],
	['sustain', ['run', 'generation', 'fitness', 'lineage']],
];
const FORMATS = ['jsonl', 'csv', 'parquet'];

// The links for filters f; none while f is null (filters the server
// refused).
function downloads(f) {
	const rows = TABLES.map(([table, takes]) => {
		if (!f)
			return el('tr', { 'data-table': table }, el('td', {}, table),
				el('td', { class: 'dim' }, 'the filters above are not right'), el('td', {}));
		const used = Object.fromEntries(Object.entries(f).filter(([k]) => takes.includes(k)));
		// Newick is the whole tree of a run (or of every run): only run filters it
		const tree = Object.fromEntries(Object.entries(f).filter(([k]) => k === 'run'));
		const said = Object.entries(used).map(([k, v]) => `${k} ${v}`).join(', ') || 'all rows';
		return el('tr', { 'data-table': table }, el('td', {}, table), el('td', { class: 'dim' }, said),
			el('td', {}, ...FORMATS.concat(table === 'lineage' ? ['newick'] : []).map((format) => el('a', {
				href: `/api/dataset/exports?${query({ table, format, ...(format === 'newick' ? tree : used) })}`,
				download: `oyk-${table}.${format}`, 'data-format': format,
			}, format))));
	});
	$('downloads').tBodies[0].replaceChildren($('downloads').rows[0], ...rows);
}

// ---- lookup ----

async function lookup(id) {
	id = id.trim().toLowerCase();
	$('gid').value = id;
	const msg = $('lookup-msg');
	for (const tr of $('browse').tBodies[0].rows)
		tr.classList.toggle('active', tr.dataset.id === id);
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
apply();
