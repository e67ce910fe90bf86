// net — the REST calls and the WebSocket streams the pages use.

import { CompactDecoder } from './compact.mjs';

/**
 * GET a JSON endpoint; throws an Error naming the path on failure. A
 * reviver, if given, is JSON.parse's (with the source text as its third
 * argument where the browser gives it: see exactSeed).
 */
export async function getJSON(path, reviver) {
	const r = await fetch(path, { cache: 'no-store' });
	if (!r.ok) {
		let why = `${r.status}`;
		try { why += ' ' + ((await r.json()).error || ''); } catch { /* not JSON */ }
		throw new Error(`${path}: ${why.trim()}`);
	}
	return reviver ? JSON.parse(await r.text(), reviver) : r.json();
}

/**
 * A reviver that keeps a seed as its digits: a seed is 64 bits, and a
 * JavaScript number rounds an integer past 2^53 (one given with --seed;
 * those from the OS are below). Where the browser gives no source text,
 * the number, as before.
 */
export function exactSeed(key, value, context) {
	return key === 'seed' && context && typeof context.source === 'string' ? context.source : value;
}

/**
 * A stream that reconnects by itself: onMessage(obj) for every message,
 * onState(open) whenever it opens or goes down. Retries after 0.5 s,
 * doubling to 8 s while the server stays away. It takes the compact
 * encoding (?format=compact, a fifth of the bytes) and hands on the JSON
 * frames it stands for, unless compact is false.
 */
export class Stream {
	constructor(path, { onMessage, onState, compact = true }) {
		this.path = path;
		this.compact = compact;
		this.onMessage = onMessage;
		this.onState = onState || (() => {});
		this.delay = 500;
		this.open = false;
		this.messages = 0;
		this.connect();
	}

	connect() {
		const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
		const q = this.compact ? '?format=compact' : '';
		const ws = new WebSocket(`${proto}//${location.host}${this.path}${q}`);
		const dec = new CompactDecoder(); // a roster comes first on each connection
		ws.binaryType = 'arraybuffer';
		this.ws = ws;
		ws.onopen = () => {
			this.delay = 500;
			this.open = true;
			this.onState(true);
		};
		ws.onmessage = (e) => {
			let m;
			if (typeof e.data !== 'string') {
				m = dec.frame(e.data);
				if (!m)
					return;
			} else {
				try { m = JSON.parse(e.data); } catch { return; }
				if (m.type === 'roster') {
					dec.setRoster(m);
					return;
				}
			}
			this.messages++;
			this.onMessage(m);
		};
		ws.onclose = () => {
			this.open = false;
			this.onState(false);
			setTimeout(() => this.connect(), this.delay);
			this.delay = Math.min(this.delay * 2, 8000);
		};
	}
}

/**
 * Show a stream's state: the top bar's #status pill OPEN / CLOSED, and
 * the #down banner where the page has one.
 */
export function showStreamState(open) {
	const s = document.getElementById('status');
	s.textContent = open ? 'OPEN' : 'CLOSED';
	s.className = 'status ' + (open ? 'open' : 'closed');
	const down = document.getElementById('down');
	if (down)
		down.className = 'banner' + (open ? '' : ' show');
}

/** Poll fn every ms milliseconds (and now); errors go to onError. */
export function poll(fn, ms, onError = () => {}) {
	const tick = async () => {
		try { await fn(); } catch (e) { onError(e); }
		setTimeout(tick, ms);
	};
	tick();
}

/** Seconds as "1h 02m 03s", "4m 05s" or "6.1s". */
export function duration(s) {
	if (!Number.isFinite(s) || s < 0)
		return '—';
	if (s < 60)
		return `${s.toFixed(1)}s`;
	const h = Math.floor(s / 3600), m = Math.floor(s / 60) % 60,
		sec = Math.floor(s) % 60;
	const mm = String(m).padStart(2, '0'), ss = String(sec).padStart(2, '0');
	return h ? `${h}h ${mm}m ${ss}s` : `${m}m ${ss}s`;
}

/** A number with thin grouping: 1 234 567. */
export function count(n) {
	return Number.isFinite(n) ? n.toLocaleString('en-US') : '—';
}

/** Make an element: el('div', {class: 'x'}, 'text', child, ...). */
export function el(tag, attrs = {}, ...children) {
	const e = document.createElement(tag);
	for (const [k, v] of Object.entries(attrs)) {
		if (k === 'class')
			e.className = v;
		else if (k.startsWith('on'))
			e.addEventListener(k.slice(2), v);
		else if (v !== undefined && v !== null && v !== false)
			e.setAttribute(k, v === true ? '' : v);
	}
	for (const c of children)
		if (c !== null && c !== undefined)
			e.append(c instanceof Node ? c : String(c));
	return e;
}

/** Save text as a file the browser downloads. */
export function download(name, text, type = 'application/json') {
	const url = URL.createObjectURL(new Blob([text], { type }));
	const a = el('a', { href: url, download: name });
	document.body.append(a);
	a.click();
	a.remove();
	setTimeout(() => URL.revokeObjectURL(url), 1000);
}
