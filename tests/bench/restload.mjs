// tests/bench/restload.mjs — REST under load beside the streams, for
// tests/bench/rest.sh: C keep-alive connections GET one path for S
// seconds (each waits for its answer, as wrk does), while V sampled World
// viewers (plain JSON frames) time the gaps between their frames.
// Prints one JSON line: requests, req/s, p50/p99 ms, non-200 answers, and
// the viewers' frames/s (min) and longest gap (ms).
//
//   node restload.mjs PORT PATH [CONNECTIONS [SECONDS [VIEWERS]]]
import http from 'node:http';
import WebSocket from 'ws';

const [port, path] = [Number(process.argv[2]), process.argv[3]];
const conns = Number(process.argv[4] || 64), secs = Number(process.argv[5] || 10);
const viewers = Number(process.argv[6] || 4);
const agent = new http.Agent({ keepAlive: true, maxSockets: conns });
const lat = [];
let bad = 0, stop = false;

function one() {
  return new Promise((done) => {
    const t0 = process.hrtime.bigint();
    http.get({ host: '127.0.0.1', port, path, agent }, (res) => {
      res.resume();
      res.on('end', () => {
        lat.push(Number(process.hrtime.bigint() - t0) / 1e6);
        if (res.statusCode !== 200) bad++;
        done();
      });
    }).on('error', () => { bad++; done(); });
  });
}

async function loop() { while (!stop) await one(); }

const views = [];
for (let i = 0; i < viewers; i++) {
  const v = { frames: 0, last: 0, gap: 0, on: false };
  v.ws = new WebSocket(`ws://127.0.0.1:${port}/biosphere/stream`);
  v.ws.on('message', (m) => {
    if (!v.on || m[0] !== 0x7b || m.toString('latin1', 0, 5) !== '{"t":') return;
    const t = performance.now();
    if (v.last) v.gap = Math.max(v.gap, t - v.last);
    v.last = t;
    v.frames++;
  });
  views.push(v);
}
await new Promise((r) => setTimeout(r, 1500)); // the viewers settle
for (const v of views) v.on = true;
const t0 = performance.now();
const loops = Array.from({ length: conns }, loop);
await new Promise((r) => setTimeout(r, secs * 1000));
stop = true;
const took = (performance.now() - t0) / 1000;
for (const v of views) v.on = false;
await Promise.all(loops);
for (const v of views) v.ws.terminate();
agent.destroy();
lat.sort((a, b) => a - b);
const q = (p) => (lat.length ? lat[Math.min(lat.length - 1, Math.floor(lat.length * p))] : null);
console.log(JSON.stringify({
  path, connections: conns, seconds: Math.round(took * 10) / 10,
  requests: lat.length, rps: Math.round(lat.length / took), p50_ms: q(0.5), p99_ms: q(0.99),
  not_200: bad,
  viewer_fps_min: Math.min(...views.map((v) => v.frames / took)),
  viewer_gap_max_ms: Math.max(...views.map((v) => v.gap)),
}));
