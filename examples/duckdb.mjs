// duckdb.mjs — run SQL on oyk-export's Parquet files with DuckDB, from
// Node (Debian has no duckdb command; DuckDB's Node API comes from npm,
// pinned in tests/package.json: `make test-clients` installs it, and
// `make test` does too).
//
//   node examples/duckdb.mjs "SELECT lineage, max(fitness) FROM 'genomes.parquet' GROUP BY 1"
//
// Prints the result as a table: a header, then one line per row, columns
// separated by " | " (text as it is, numbers as DuckDB prints them).
// Exit status: 0 success, 1 the query failed, 2 usage or no DuckDB.
import { createRequire } from 'node:module';
import { pathToFileURL } from 'node:url';

const sql = process.argv[2];
if (!sql || process.argv.length > 3 || sql === '--help' || sql === '-h') {
  process.stderr.write('usage: node examples/duckdb.mjs "SQL"\n');
  process.exit(2);
}
let duckdb;
try {
  const require = createRequire(new URL('../tests/package.json', import.meta.url));
  duckdb = await import(pathToFileURL(require.resolve('@duckdb/node-api')).href);
} catch {
  process.stderr.write('duckdb.mjs: no @duckdb/node-api in tests/node_modules: ' +
                       'run `make test-clients` first\n');
  process.exit(2);
}
const instance = await duckdb.DuckDBInstance.create(':memory:');
const conn = await instance.connect();
try {
  const reader = await conn.runAndReadAll(sql);
  const names = reader.columnNames();
  const rows = reader.getRowsJson();
  process.stdout.write(names.join(' | ') + '\n');
  for (const row of rows)
    process.stdout.write(row.map((v) => (v === null ? 'NULL' : String(v))).join(' | ') + '\n');
} catch (e) {
  process.stderr.write(`duckdb.mjs: ${e.message}\n`);
  process.exitCode = 1;
} finally {
  conn.closeSync?.();
}
