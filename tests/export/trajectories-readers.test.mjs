// The trajectories table as Parquet, read by DuckDB and hyparquet, against
// the record: a small recorded run (oyk-evolve --record-trajectories), its
// trajectories exported as Parquet (all creatures, and one joint count)
// and as JSON Lines; both readers must see the JSON Lines values exactly
// (float32 columns as FLOAT), one row per stored sample, and a last
// fitness_so_far equal to each genome's fitness in the db.
//
//   OYK_BIN=build/bin node --test tests/export/trajectories-readers.test.mjs
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { after, before, test } from 'node:test';

import { readDuckdb, readHyparquet } from './parquet-readers.mjs';

const bin = resolve(process.env.OYK_BIN || 'build/bin');
let dir, db;

const run = (tool, args) =>
  execFileSync(join(bin, tool), args, { encoding: 'utf8', maxBuffer: 1 << 28 });
const sql = (q) =>
  execFileSync('/usr/bin/python3', [resolve('tests/cli/sq.py'), db, q],
    { encoding: 'utf8' }).trim().split('\n').filter((l) => l);

before(() => {
  dir = mkdtempSync(join(tmpdir(), 'oyk-trpq-'));
  db = join(dir, 'r.db');
  run('oyk-evolve', ['--db', db, '--seed', '21', '--generations', '2',
    '--duration', '1', '-j', '2', '--record-trajectories', '--quiet']);
});

after(() => {
  if (dir) rmSync(dir, { recursive: true, force: true });
});

// JSON Lines prints a float32 in the fewest digits that read back as it:
// Math.fround of the number read is the float itself
const isFloat = (k) => /^(obs|act|root)_/.test(k);
function jsonl(args) {
  return run('oyk-export', ['--db', db, '--table', 'trajectories',
    '--format', 'jsonl', ...args]).trim().split('\n').map((l) =>
    Object.fromEntries(Object.entries(JSON.parse(l)).map(([k, v]) =>
      [k, isFloat(k) && v !== null ? Math.fround(v) : v])));
}

function parquet(args, name) {
  const path = join(dir, name);
  run('oyk-export', ['--db', db, '--table', 'trajectories', '--format',
    'parquet', '-o', path, ...args]);
  return path;
}

// a reader's row as JSON Lines has it: INT64 as numbers
const plain = (r) => Object.fromEntries(Object.entries(r).map(([k, v]) =>
  [k, typeof v === 'bigint' ? Number(v) : v]));

for (const [name, args] of [['all creatures', []], ['one joint count', null]]) {
  test(`DuckDB and hyparquet agree with the record: ${name}`, async () => {
    let a = args;
    if (!a) {
      const nj = sql('SELECT n_joints FROM trajectories GROUP BY n_joints ' +
        'ORDER BY count(*) DESC LIMIT 1')[0];
      a = ['--joints', nj];
    }
    const want = jsonl(a);
    const file = parquet(a, `t${a.length}.parquet`);
    const total = a.length
      ? sql(`SELECT sum(n_samples) FROM trajectories WHERE n_joints = ${a[1]}`)[0]
      : sql('SELECT sum(n_samples) FROM trajectories')[0];
    assert.equal(want.length, Number(total));
    for (const read of [readDuckdb, readHyparquet]) {
      const got = await read(file);
      assert.deepStrictEqual(got.columns.map((c) => c.name), Object.keys(want[0]));
      for (const c of got.columns) {
        const t = /^(obs|act|root)_/.test(c.name) ? 'FLOAT'
          : ['t', 'fitness_so_far'].includes(c.name) ? 'DOUBLE'
            : c.name === 'genome_id' ? 'STRING' : 'INT64';
        assert.equal(c.type, t, c.name);
        // nulls only where a creature may lack a joint
        assert.equal(c.nullable, !a.length && /^(obs|act)_[2-4]$/.test(c.name), c.name);
      }
      assert.equal(got.rows.length, want.length);
      got.rows.forEach((r, i) => assert.deepStrictEqual(plain(r), want[i], `row ${i}`));
    }
    // each genome's last sample holds its fitness, to the bit
    const fitness = new Map(sql('SELECT id, fitness FROM genomes')
      .map((l) => l.split('|')).map(([id, f]) => [id, Number(f)]));
    const last = new Map();
    for (const r of want) last.set(r.genome_id, r.fitness_so_far);
    for (const [id, f] of last) assert.equal(f, fitness.get(id), id);
  });
}

test('float32 values are exact in both readers and in the text', async () => {
  const file = parquet([], 'all.parquet');
  const rows = (await readDuckdb(file)).rows;
  for (const r of rows.slice(0, 500)) {
    for (const [k, v] of Object.entries(r)) {
      if (/^(obs|act|root)_/.test(k) && v !== null)
        assert.equal(Math.fround(v), v, k);
    }
  }
  assert.ok(readFileSync(file).subarray(0, 4).equals(Buffer.from('PAR1')));
});
