/* export_card — the dataset card (README.md) of an export: what each
 * table and column holds, the record's counts and its provenance. */
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "record/recordint.h"

static int64_t count_of(sqlite3 *h, const char *sql, int *ok)
{
	sqlite3_stmt *st;
	int64_t v = 0;
	if (sqlite3_prepare_v2(h, sql, -1, &st, NULL) != SQLITE_OK) {
		*ok = 0;
		return 0;
	}
	if (sqlite3_step(st) == SQLITE_ROW)
		v = sqlite3_column_int64(st, 0);
	else
		*ok = 0;
	sqlite3_finalize(st);
	return v;
}

static const char *const col_docs[][2] = {
	{ "genomes.id", "the genome's id, 32 hex digits" },
	{ "genomes.run_id", "the run that evaluated it" },
	{ "genomes.parent_id", "its parent's id; null for founders and fresh genomes" },
	{ "genomes.generation", "steps from its lineage's root (0 for a root)" },
	{ "genomes.fitness", "forward displacement of the root in metres, clamped at 0" },
	{ "genomes.n_segments", "body segments (3 to 6)" },
	{ "genomes.n_joints", "hinge joints (segments - 1)" },
	{ "genomes.created_at", "commit time of its generation, Unix seconds" },
	{ "genomes.lineage", "its lineage label, G-XXXXXXXX (root's generation, id prefix)" },
	{ "genomes.genome_json", "the genome itself (body and brain), as stored; an object named genome in JSON Lines" },
	{ "generations.run_id", "the run" },
	{ "generations.generation", "0-indexed within the run" },
	{ "generations.best_fitness", "the best fitness of the generation" },
	{ "generations.mean_fitness", "the mean fitness of its 20 members" },
	{ "generations.finished_at", "commit time, Unix seconds" },
	{ "populations.run_id", "the run" },
	{ "populations.generation", "the generation" },
	{ "populations.slot", "0..19, 0 the best" },
	{ "populations.genome_id", "the member" },
	{ "populations.fitness", "its fitness" },
	{ "populations.origin", "founder, elite, child or fresh" },
	{ "lineage.genome_id", "the genome" },
	{ "lineage.parent_id", "its parent; null for a root" },
	{ "lineage.root_id", "the founder or fresh genome its parents lead back to" },
	{ "lineage.label", "the lineage label every descendant of the root shares" },
	{ "lineage.depth", "steps from the root" },
	{ "lineage.run_id", "the run" },
	{ "lineage.born_generation", "the run generation in which it was first evaluated" },
	{ "runs.id", "the run" },
	{ "runs.started_at", "Unix seconds" },
	{ "runs.seed", "the 64-bit seed as SQLite's signed integer (read it as unsigned)" },
	{ "runs.generations_target", "the generations asked for; null when open-ended" },
	{ "runs.eval_duration", "seconds of simulated time per evaluation" },
	{ "runs.oyk_version", "the oyk version that started the run" },
	{ "runs.generations", "generations committed" },
	{ "runs.genomes", "genomes stored" },
	{ "trajectories.genome_id", "the genome evaluated" },
	{ "trajectories.run_id", "the run" },
	{ "trajectories.generation", "the run generation that evaluated it" },
	{ "trajectories.step", "sample index within the evaluation, from 0" },
	{ "trajectories.t", "seconds of simulated time since the start" },
	{ "trajectories.fitness_so_far", "max(0, x − x0) so far; the last sample holds the fitness itself" },
	{ "trajectories.root_x", "root position, metres (MuJoCo world frame, z up)" },
	{ "trajectories.root_y", "" },
	{ "trajectories.root_z", "" },
	{ "trajectories.root_qw", "root orientation quaternion (w, x, y, z)" },
	{ "sustain.genome_id", "the genome measured" },
	{ "sustain.run_id", "the run that evaluated it" },
	{ "sustain.generation", "steps from its lineage's root (0 for a root)" },
	{ "sustain.lineage", "its lineage label" },
	{ "sustain.fitness", "its fitness, as evolution measured it" },
	{ "sustain.duration", "seconds of the pinned evaluation the measure continues (15)" },
	{ "sustain.seconds", "the second the measure ends at (S of oyk-eval --sustain, 60)" },
	{ "sustain.density", "creature density of the measure, kg/m³" },
	{ "sustain.sustained_distance", "the root's horizontal distance from where it was at `duration` to where it is at `seconds` of the same simulation, metres" },
	{ "sustain.computed_at", "when it was measured, Unix seconds" },
};

static const char *doc_of(const char *table, const char *col)
{
	char key[64];
	snprintf(key, sizeof key, "%s.%s", table, col);
	for (size_t i = 0; i < sizeof col_docs / sizeof *col_docs; i++)
		if (!strcmp(col_docs[i][0], key))
			return col_docs[i][1];
	return "";
}

/* The Columns section: every table's columns, typed and explained. */
static void columns(struct oyk_buf *out)
{
	for (int t = OYK_TABLE_GENOMES; t <= OYK_TABLE_SUSTAIN; t++) {
		const char *table = oyk_export_table_name((enum oyk_export_table)t);
		oyk_buf_printf(out, "\n### %s\n\n| column | type | meaning |\n"
				    "|---|---|---|\n", table);
		const char *name, *type;
		int nullable;
		for (int i = 0; !oyk_export_column((enum oyk_export_table)t, i,
						   &name, &type, &nullable); i++) {
			const char *doc = doc_of(table, name);
			char gen[96];
			if (!*doc && t == OYK_TABLE_TRAJECTORIES) {
				int k = atoi(name + 4);
				if (!strncmp(name, "act_", 4))
					snprintf(gen, sizeof gen, "torque "
						 "coefficient of joint %d, in "
						 "[-1, 1] (× gear 8)", k);
				else
					snprintf(gen, sizeof gen, "observation "
						 "%d (see below)", k);
				doc = gen;
			}
			oyk_buf_printf(out, "| %s | %s%s | %s |\n", name, type,
				       nullable ? ", nullable" : "", doc);
		}
	}
}

int oyk_export_card(struct oyk_db *db, struct oyk_buf *out, char *err,
		    size_t errsz)
{
	sqlite3 *h = oyk_db_handle(db);
	int ok = 1;
	if (sqlite3_exec(h, "BEGIN", NULL, NULL, NULL) != SQLITE_OK)
		return oyk_errf(err, errsz, "cannot read the record: %s",
				sqlite3_errmsg(h));
	static const char *const count_sql[] = {
		"SELECT count(*) FROM genomes", "SELECT count(*) FROM generations",
		"SELECT count(*) FROM populations", "SELECT count(*) FROM lineage",
		"SELECT count(*) FROM runs", "SELECT count(*) FROM trajectories",
		"SELECT count(*) FROM sustain",
	};
	enum { N_COUNTS = sizeof count_sql / sizeof *count_sql };
	int64_t counts[N_COUNTS];
	for (int i = 0; i < N_COUNTS; i++)
		counts[i] = count_of(h, count_sql[i], &ok);
	int64_t founders = count_of(h, "SELECT count(*) FROM genomes WHERE "
				    "parent_id IS NULL", &ok);
	int64_t samples = count_of(h, "SELECT coalesce(sum(n_samples), 0) FROM "
				   "trajectories", &ok);
	int64_t traj_bytes = count_of(h, "SELECT coalesce(sum(length(data)), "
				      "0) FROM trajectories", &ok);
	if (!ok) {
		/* (the message first: ROLLBACK clears it) */
		oyk_errf(err, errsz, "cannot read the record: %s",
			 oyk_db_no_tables(h)
			 ? "it has no tables yet" : sqlite3_errmsg(h));
		sqlite3_exec(h, "ROLLBACK", NULL, NULL, NULL);
		return -1;
	}
	time_t now = time(NULL);
	char when[32];
	strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", gmtime(&now));
	oyk_buf_printf(out,
		"# oyk dataset\n\n"
		"Evolved cuboid creatures — bodies and neural controllers that "
		"co-evolved in MuJoCo 2.2 — with every genome evaluated, its "
		"fitness, its parent and its lineage. Made by oyk %s on %s from "
		"a record of schema version %d.\n\n"
		"## Tables\n\n| table | rows | one row per |\n|---|---:|---|\n"
		"| genomes | %lld | genome evaluated (%lld founders or fresh) |\n"
		"| generations | %lld | committed generation |\n"
		"| populations | %lld | member of a generation (20 each) |\n"
		"| lineage | %lld | genome, with its parent, root, label and depth |\n"
		"| runs | %lld | evolution run |\n"
		"| trajectories | %lld | sample of a recorded evaluation (%lld "
		"evaluations, %lld bytes stored) |\n"
		"| sustain | %lld | genome whose gait the World measured past "
		"its evaluation |\n\n",
		OYK_VERSION, when, oyk_db_schema_version(),
		(long long)counts[0], (long long)founders, (long long)counts[1],
		(long long)counts[2], (long long)counts[3], (long long)counts[4],
		(long long)samples, (long long)counts[5], (long long)traj_bytes,
		(long long)counts[6]);
	oyk_buf_puts(out, "## Columns\n\nParquet types: INT64, DOUBLE, FLOAT, "
		     "UTF-8 strings; a nullable column says so. In CSV a null "
		     "is an empty field; in JSON Lines it is `null`.\n");
	columns(out);
	oyk_buf_puts(out,
		"\nA trajectory sample is the state after `t` seconds of an "
		"evaluation (oyk-evolve --record-trajectories, 60 Hz unless "
		"the run says otherwise). `obs_0 … obs_{n-1}` are the n joint "
		"angles (radians) and the last three observation columns the "
		"root's linear velocity (m/s): what the controller read there; "
		"`act_*` is what it answered. Without a --joints filter the "
		"file has columns for 5 joints and a creature with fewer has "
		"nulls in the joint columns it lacks (the velocity stays in "
		"the last three). Each stored trajectory carries a SHA-256 of "
		"its content; `oyk-eval --verify` re-simulates genomes and "
		"checks fitness and hash.\n");
	oyk_buf_puts(out,
		"\nA sustain row says whether a gait lasts past the window it "
		"was selected in: the same simulation as the evaluation, "
		"continued to `seconds`, and the root's horizontal travel "
		"after `duration` (`oyk-eval --sustain`). The World measures "
		"the genomes it considers as residents and keeps the figure "
		"here; `fitness` stays the pinned 15 s measure.\n");
	oyk_buf_puts(out, "\n## Provenance\n\n| run | seed | started (UTC) | "
		     "generations | genomes | eval duration (s) | oyk |\n"
		     "|---:|---:|---|---:|---:|---:|---|\n");
	sqlite3_stmt *st;
	if (sqlite3_prepare_v2(h, oyk_export_select(OYK_TABLE_RUNS), -1, &st, NULL)
	    != SQLITE_OK) {
		oyk_errf(err, errsz, "cannot read the record: %s",
			 sqlite3_errmsg(h));
		sqlite3_exec(h, "ROLLBACK", NULL, NULL, NULL);
		return -1;
	}
	int rc;
	while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
		time_t at = (time_t)sqlite3_column_double(st, 1);
		char day[32];
		strftime(day, sizeof day, "%Y-%m-%d %H:%M:%S", gmtime(&at));
		const char *v = (const char *)sqlite3_column_text(st, 5);
		oyk_buf_printf(out, "| %lld | %llu | %s | %lld | %lld | ",
			       (long long)sqlite3_column_int64(st, 0),
			       (unsigned long long)sqlite3_column_int64(st, 2),
			       day, (long long)sqlite3_column_int64(st, 6),
			       (long long)sqlite3_column_int64(st, 7));
		if (sqlite3_column_type(st, 4) == SQLITE_NULL)
			oyk_buf_puts(out, "—");
		else
			oyk_buf_real(out, sqlite3_column_double(st, 4));
		oyk_buf_printf(out, " | %s |\n", v ? v : "—");
	}
	if (rc != SQLITE_DONE) {
		oyk_errf(err, errsz, "cannot read the record: %s",
			 sqlite3_errmsg(h));
		sqlite3_finalize(st);
		sqlite3_exec(h, "ROLLBACK", NULL, NULL, NULL);
		return -1;
	}
	sqlite3_finalize(st);
	sqlite3_exec(h, "COMMIT", NULL, NULL, NULL);
	oyk_buf_puts(out,
		"\nEvaluation is deterministic: a genome's fitness is reproduced "
		"by `oyk-eval --duration <eval_duration>` on its genome_json.\n\n"
		"## Loading\n\n"
		"Make the files with `oyk-export --db oykos.db --table TABLE "
		"--format jsonl|csv|parquet -o FILE` (filters: --run, "
		"--generation MIN:MAX, --fitness MIN:MAX, --lineage LABEL, "
		"--genome ID, --joints N), and a Minari dataset of the "
		"trajectories with `oyk-export --format minari --joints N -o "
		"DIR`.\n\n"
		"```python\nimport pandas as pd\n"
		"genomes = pd.read_parquet(\"genomes.parquet\")\n"
		"lineage = pd.read_parquet(\"lineage.parquet\")\n"
		"tree = lineage.set_index(\"genome_id\")[\"parent_id\"]   # child -> parent\n"
		"```\n\n"
		"```sql\n-- DuckDB\nSELECT label, max(fitness) FROM 'genomes.parquet' "
		"GROUP BY label ORDER BY 2 DESC LIMIT 10;\n```\n\n"
		"```sh\n# JSON Lines: one object per line; genomes carry the genome "
		"as an object\njq -c 'select(.fitness > 1) | .genome.body.segments "
		"| length' genomes.jsonl\n```\n\n"
		"The Parquet files carry key-value metadata: oyk.dataset_schema, "
		"oyk.version, oyk.db_schema, oyk.table, oyk.runs (ids, seeds, "
		"start times) and oyk.filter.\n");
	return 0;
}
