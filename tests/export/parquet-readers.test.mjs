// The Parquet writer's files (lib/record/parquet.c), read by two independent
// readers, DuckDB and hyparquet: both must see exactly the values, types,
// nulls, row groups, statistics and key-value metadata that
// tests/unit/test_parquet.c wrote (its dataset_for_readers,
// zero_rows and levels_for_readers hold the same values as this file).
//
//   node --test tests/export/parquet-readers.test.mjs
//
// builds $B/tests/test_parquet with make (B as in the Makefile, default
// build; e.g. B=/tmp/pqbuild), or runs $OYK_PQ_TEST when that names a
// built binary, with OYK_PQ_OUT set to a temporary file.
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { after, before, test } from 'node:test';
import { fileURLToPath } from 'node:url';

import {
  metaDuckdb, metaHyparquet, readDuckdb, readHyparquet,
} from './parquet-readers.mjs';
import { DuckDBInstance } from '@duckdb/node-api';

const here = dirname(fileURLToPath(import.meta.url));
const root = resolve(here, '../..');
const readers = join(here, 'parquet-readers.mjs');
let dir, file;

before(() => {
  let bin = process.env.OYK_PQ_TEST;
  if (!bin) {
    const target = join(process.env.B || 'build', 'tests/test_parquet');
    execFileSync('make', ['--no-print-directory', target],
      { cwd: root, stdio: ['ignore', 'ignore', 'inherit'] });
    bin = resolve(root, target);
  }
  dir = mkdtempSync(join(tmpdir(), 'oyk-pq-'));
  file = join(dir, 'data.parquet');
  execFileSync(bin, [], {
    cwd: root,
    env: { ...process.env, OYK_PQ_OUT: file },
    stdio: ['ignore', 'ignore', 'inherit'],
  });
});

after(() => {
  if (dir) rmSync(dir, { recursive: true, force: true });
});

const COLUMNS = [
  { name: 'id', type: 'INT64', nullable: false },
  { name: 'score', type: 'DOUBLE', nullable: true },
  { name: 'name', type: 'STRING', nullable: true },
  { name: 'count', type: 'INT64', nullable: true },
  { name: 'label', type: 'STRING', nullable: false },
  { name: 'ratio', type: 'DOUBLE', nullable: false },
];

const MAX = 9223372036854775807n;
const MIN = -9223372036854775808n;
const ID = [1n, -2n, MAX, MIN, 0n, 42n, 7n, 8n, 9n, 10n];
const SCORE = [0.5, null, -0, 1e308, 5e-324, null, Infinity, -1.25, NaN,
  3.141592653589793];
const NAME = ['plain', 'comma, here', 'quote " here', 'new\nline', null,
  'ünïcødé ✓ 日本語 🐛', '', 'tab\there', '\'single\', "double"\r\n', null];
const COUNT = [3n, 4n, null, null, null, null, null, null, -5n, null];
const LABEL = ['a', 'b,c', '"q"', 'x\r\ny', 'é', 'z', 'line1\nline2', '🙂',
  '', 'end'];
const ROWS = ID.map((id, i) => ({
  id, score: SCORE[i], name: NAME[i], count: COUNT[i], label: LABEL[i],
  ratio: i / 4,
}));
const KEY_VALUE = [
  { key: 'oyk.table', value: 'genomes' },
  { key: 'oyk.note', value: 'ünïcødé, "quoted",\nnew line' },
  { key: 'oyk.empty', value: '' },
];

for (const [reader, read] of [['duckdb', readDuckdb], ['hyparquet', readHyparquet]]) {
  test(`${reader} reads the columns, values and nulls exactly`, async () => {
    const got = await read(file);
    assert.deepStrictEqual(got.columns, COLUMNS);
    assert.equal(got.rows.length, 10);
    // deepStrictEqual tells NaN from null, -0 from 0, 1n from 1
    got.rows.forEach((r, i) => assert.deepStrictEqual(r, ROWS[i], `row ${i}`));
    assert.deepStrictEqual(Object.keys(got.rows[0]), COLUMNS.map((c) => c.name));
  });
}

for (const [reader, meta] of [['duckdb', metaDuckdb], ['hyparquet', metaHyparquet]]) {
  test(`${reader} reads the row groups, statistics and key-value metadata`, async () => {
    const m = await meta(file);
    assert.equal(m.numRows, 10n);
    assert.equal(m.createdBy, 'oyk version 0.1.0');
    assert.deepStrictEqual(m.keyValue, KEY_VALUE);
    assert.deepStrictEqual(m.rowGroups.map((g) => g.numRows), [4n, 4n, 2n]);
    const nulls = m.rowGroups.map((g) =>
      COLUMNS.map((c) => g.columns[c.name].nullCount));
    assert.deepStrictEqual(nulls, [
      [0n, 1n, 0n, 2n, 0n, 0n],
      [0n, 1n, 1n, 4n, 0n, 0n],
      [0n, 0n, 1n, 1n, 0n, 0n],
    ]);
    const minmax = m.rowGroups.map((g) =>
      ['id', 'score', 'count', 'ratio'].map((n) => [g.columns[n].min, g.columns[n].max]));
    // strings have none; NaN is never one; an all-null chunk has none;
    // DuckDB shows no infinite ones (it does not use them), hyparquet does
    const inf = reader === 'duckdb' ? null : Infinity;
    const fmt = reader === 'duckdb'
      ? (x) => (x === null ? null : typeof x === 'bigint' ? String(x)
          : Object.is(x, -0) ? '-0.0' : Number.isInteger(x) ? x.toFixed(1) : String(x))
      : (x) => x;
    const want = [
      [[MIN, MAX], [-0, 1e308], [3n, 4n], [0, 0.75]],
      [[0n, 42n], [-1.25, inf], [null, null], [1, 1.75]],
      [[9n, 10n], [3.141592653589793, 3.141592653589793], [-5n, -5n], [2, 2.25]],
    ].map((g) => g.map(([a, b]) => [fmt(a), fmt(b)]));
    // ratio's first chunk is 0 .. 0.75: min written as -0.0 (the format's
    // rule for zeros)
    want[0][3][0] = reader === 'duckdb' ? '-0.0' : -0;
    assert.deepStrictEqual(minmax, want);
    for (const g of m.rowGroups) {
      for (const n of ['name', 'label']) {
        assert.equal(g.columns[n].min, null);
        assert.equal(g.columns[n].max, null);
      }
    }
  });
}

test('DuckDB answers queries that use the statistics', async () => {
  const instance = await DuckDBInstance.create(':memory:');
  const conn = await instance.connect();
  const q = async (where) => (await conn.runAndReadAll(
    `SELECT id FROM read_parquet($1) WHERE ${where} ORDER BY id`, [file]))
    .getRows().map((r) => r[0]);
  try {
    assert.deepStrictEqual(await q('id = 9223372036854775807'), [MAX]);
    assert.deepStrictEqual(await q('id < -3'), [MIN]);
    assert.deepStrictEqual(await q('score > 1e300'), [MIN, 7n]);
    assert.deepStrictEqual(await q('score = 0'), [MAX]);
    assert.deepStrictEqual(await q('isnan(score)'), [9n]);
    assert.deepStrictEqual(await q('count IS NULL'), [MIN, 0n, 7n, 8n, 10n, 42n, MAX]);
    assert.deepStrictEqual(await q('count < 0'), [9n]);
    assert.deepStrictEqual(await q('ratio BETWEEN 1 AND 1.5'), [0n, 7n, 42n]);
    assert.deepStrictEqual(await q("name LIKE '%,%'"), [-2n, 9n]);
    assert.deepStrictEqual(await q("name = ''"), [7n]);
    assert.deepStrictEqual(await q("label = '🙂'"), [8n]);
  } finally {
    conn.closeSync();
    instance.closeSync();
  }
});

test('both readers read a file of zero rows', async () => {
  const columns = [
    { name: 'i', type: 'INT64', nullable: false },
    { name: 'd', type: 'DOUBLE', nullable: true },
    { name: 's', type: 'STRING', nullable: true },
  ];
  for (const read of [readDuckdb, readHyparquet]) {
    assert.deepStrictEqual(await read(`${file}.empty`), { columns, rows: [] });
  }
  for (const meta of [metaDuckdb, metaHyparquet]) {
    const m = await meta(`${file}.empty`);
    assert.equal(m.numRows, 0n);
    assert.deepStrictEqual(m.rowGroups, []);
    assert.deepStrictEqual(m.keyValue, []);
  }
});

test('both readers decode long definition level streams', async () => {
  // levels_for_readers: 20,000 rows in groups of 7,000; column "nulls"
  // says which of v (bit 0), s (bit 1), d (bit 2) are null
  const a = await readDuckdb(`${file}.levels`);
  const b = await readHyparquet(`${file}.levels`);
  assert.equal(a.rows.length, 20000);
  const counts = [0, 0, 0];
  a.rows.forEach((r, i) => {
    const mask = Number(r.nulls);
    const want = {
      i: BigInt(i),
      nulls: r.nulls,
      v: mask & 1 ? null : 3n * BigInt(i) - 1000n,
      s: mask & 2 ? null : `s${i}`,
      d: mask & 4 ? null : i + 0.5,
    };
    assert.deepStrictEqual(r, want, `row ${i}`);
    for (let c = 0; c < 3; c++) counts[c] += (mask >> c) & 1;
  });
  for (const c of counts) assert.ok(c > 5000 && c < 15000, `${counts}`);
  assert.deepStrictEqual(b, a);
  const m = await metaDuckdb(`${file}.levels`);
  assert.deepStrictEqual(m.rowGroups.map((g) => g.numRows), [7000n, 7000n, 6000n]);
  const nullCounts = ['v', 's', 'd'].map((n) =>
    m.rowGroups.reduce((s, g) => s + Number(g.columns[n].nullCount), 0));
  assert.deepStrictEqual(nullCounts, counts);
});

test('the CLI prints both readers as JSON, BigInts exact', () => {
  const out = execFileSync(process.execPath, [readers, file], { encoding: 'utf8' });
  assert.match(out, /"id":9223372036854775807,/);
  assert.match(out, /"id":-9223372036854775808,/);
  const j = JSON.parse(out);
  for (const r of ['duckdb', 'hyparquet']) {
    assert.deepStrictEqual(j[r].columns, COLUMNS);
    assert.equal(j[r].rows.length, 10);
    assert.equal(j[r].rows[8].score, 'NaN');
    assert.equal(j[r].rows[6].score, 'Infinity');
    assert.ok(Object.is(j[r].rows[2].score, -0));
    assert.equal(j[r].rows[5].name, 'ünïcødé ✓ 日本語 🐛');
    assert.deepStrictEqual(j[r].meta.keyValue, KEY_VALUE);
  }
  assert.deepStrictEqual(j.duckdb.rows, j.hyparquet.rows);
});
