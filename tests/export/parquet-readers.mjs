// parquet-readers.mjs — a Parquet file as two independent readers see it:
// DuckDB (@duckdb/node-api) and hyparquet, both pinned in tests/package.json.
//
//   readDuckdb(path), readHyparquet(path)
//     -> { columns: [{ name, type, nullable }], rows: [{ name: value }] }
//   metaDuckdb(path), metaHyparquet(path)
//     -> { numRows, createdBy, keyValue: [{ key, value }],
//          rowGroups: [{ numRows, columns: { name: { nullCount, min, max } } }] }
//
// Flat schemas only. A column's type is "INT64", "DOUBLE", "FLOAT" or "STRING" (the
// oyk_pq_type names), anything else the reader's own name for it; nullable
// is the file's repetition (OPTIONAL), not DuckDB's DESCRIBE, which calls
// every column nullable. Values are what each reader gives: INT64 as
// BigInt, DOUBLE as number (NaN, ±Infinity and -0 kept), strings, null.
// Statistics' min and max are each reader's own: DuckDB's are strings
// ("-0.0", "1e+308"), hyparquet's typed; absent ones are null.
//
// CLI: node tests/export/parquet-readers.mjs FILE prints
//   { "duckdb": {columns, rows, meta}, "hyparquet": {columns, rows, meta} }
// as JSON, with BigInts as exact integers and NaN / Infinity / -Infinity
// as strings.
import { resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

import { DuckDBInstance } from '@duckdb/node-api';
import {
  asyncBufferFromFile,
  parquetMetadataAsync,
  parquetReadObjects,
} from 'hyparquet';

const DUCKDB_TYPES = {
  BIGINT: 'INT64', DOUBLE: 'DOUBLE', FLOAT: 'FLOAT', VARCHAR: 'STRING',
};

async function withDuckdb(fn) {
  const instance = await DuckDBInstance.create(':memory:');
  const conn = await instance.connect();
  try {
    return await fn(async (sql, path) =>
      (await conn.runAndReadAll(sql, [path])).getRowObjects());
  } finally {
    conn.closeSync();
    instance.closeSync();
  }
}

export async function readDuckdb(path) {
  return withDuckdb(async (q) => {
    const schema = await q(
      'SELECT name, repetition_type FROM parquet_schema($1) ' +
      'WHERE column_id > 0 ORDER BY column_id', path);
    const described = await q(
      'DESCRIBE SELECT * FROM read_parquet($1)', path);
    const columns = described.map((d, i) => ({
      name: d.column_name,
      type: DUCKDB_TYPES[d.column_type] ?? d.column_type,
      nullable: schema[i]?.repetition_type === 'OPTIONAL',
    }));
    // read_parquet keeps the file's order (preserve_insertion_order)
    const rows = await q('SELECT * FROM read_parquet($1)', path);
    return { columns, rows };
  });
}

export async function metaDuckdb(path) {
  return withDuckdb(async (q) => {
    const [file] = await q(
      'SELECT created_by, num_rows FROM parquet_file_metadata($1)', path);
    const keyValue = await q(
      'SELECT decode(key) AS key, decode(value) AS value ' +
      'FROM parquet_kv_metadata($1)', path);
    const chunks = await q(
      'SELECT row_group_id, row_group_num_rows, path_in_schema, ' +
      'stats_null_count, stats_min_value, stats_max_value ' +
      'FROM parquet_metadata($1) ORDER BY row_group_id, column_id', path);
    const rowGroups = [];
    for (const c of chunks) {
      const g = Number(c.row_group_id);
      rowGroups[g] ??= { numRows: c.row_group_num_rows, columns: {} };
      rowGroups[g].columns[c.path_in_schema] = {
        nullCount: c.stats_null_count,
        min: c.stats_min_value,
        max: c.stats_max_value,
      };
    }
    return {
      numRows: file.num_rows,
      createdBy: file.created_by,
      keyValue: keyValue.map(({ key, value }) => ({ key, value })),
      rowGroups,
    };
  });
}

function hyparquetType(el) {
  const string = el.converted_type === 'UTF8' ||
    el.logical_type?.type === 'STRING';
  if (el.type === 'BYTE_ARRAY' && string) return 'STRING';
  if ((el.type === 'INT64' || el.type === 'DOUBLE' || el.type === 'FLOAT') &&
      !el.converted_type && !el.logical_type) return el.type;
  return el.logical_type?.type ?? el.converted_type ?? el.type;
}

export async function readHyparquet(path) {
  const file = await asyncBufferFromFile(path);
  const metadata = await parquetMetadataAsync(file);
  const columns = metadata.schema.slice(1).map((el) => ({
    name: el.name,
    type: hyparquetType(el),
    nullable: el.repetition_type === 'OPTIONAL',
  }));
  // every row has every column, null (never undefined) for a null
  const read = await parquetReadObjects({ file, metadata });
  const rows = read.map((r) => Object.fromEntries(
    columns.map(({ name }) => [name, r[name] === undefined ? null : r[name]])));
  return { columns, rows };
}

export async function metaHyparquet(path) {
  const file = await asyncBufferFromFile(path);
  const md = await parquetMetadataAsync(file);
  return {
    numRows: md.num_rows,
    createdBy: md.created_by ?? null,
    keyValue: (md.key_value_metadata ?? []).map(({ key, value }) =>
      ({ key, value: value ?? null })),
    rowGroups: md.row_groups.map((g) => ({
      numRows: g.num_rows,
      columns: Object.fromEntries(g.columns.map((c) => {
        const s = c.meta_data.statistics ?? {};
        return [c.meta_data.path_in_schema.join('.'), {
          nullCount: s.null_count ?? null,
          min: s.min_value ?? null,
          max: s.max_value ?? null,
        }];
      })),
    })),
  };
}

// JSON with BigInts exact and the numbers JSON has no words for kept.
export function toJson(v) {
  if (typeof v === 'bigint') return v.toString();
  if (typeof v === 'number') {
    if (Number.isNaN(v)) return '"NaN"';
    if (!Number.isFinite(v)) return v > 0 ? '"Infinity"' : '"-Infinity"';
    return Object.is(v, -0) ? '-0' : JSON.stringify(v);
  }
  if (Array.isArray(v)) return `[${v.map(toJson).join(',')}]`;
  if (v && typeof v === 'object') {
    return `{${Object.entries(v)
      .map(([k, x]) => `${JSON.stringify(k)}:${toJson(x)}`).join(',')}}`;
  }
  return JSON.stringify(v ?? null);
}

async function main(path) {
  const out = {
    duckdb: { ...await readDuckdb(path), meta: await metaDuckdb(path) },
    hyparquet: { ...await readHyparquet(path), meta: await metaHyparquet(path) },
  };
  process.stdout.write(toJson(out) + '\n');
}

if (process.argv[1] && resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  if (process.argv.length !== 3) {
    process.stderr.write('usage: node tests/export/parquet-readers.mjs FILE\n');
    process.exit(2);
  }
  main(process.argv[2]).catch((e) => {
    process.stderr.write(`parquet-readers: ${process.argv[2]}: ${e.message}\n`);
    process.exit(1);
  });
}
