#!/usr/bin/python3
"""Check a dataset written by `oyk-export --format minari` the way Minari
0.5 loads one, and against the record it came from.

    /usr/bin/python3 tests/export/minari_check.py DATASET DB [--run ID]

DATASET is DIR/<dataset_id> (the folder holding data/). Minari itself is
not needed: its loading rules are followed here with h5py and numpy
(Debian's python3-h5py and python3-numpy):

- data/metadata.json: dataset_id of the form (namespace/)name-vN, equal to
  the folder's path below its root; minari_version one Minari 0.5.1 lists
  as supported; data_format "hdf5"; observation_space and action_space as
  JSON strings holding serialize_space's Box (type, dtype, shape, low,
  high); total_episodes and total_steps integers; author a list.
- data/main_data.hdf5: the root holds exactly episode_0 ... episode_{N-1};
  each has observations (T+1 x obs, float32), actions (T x act, float32),
  rewards (T, float64), terminations and truncations (T, bool: h5py's
  enum over int8), infos/ datasets of T+1 rows; attrs id and total_steps.
- the spaces contain the data (as gymnasium's Box.contains: float32 bounds).

And against DB (read with the sqlite3 module; the blobs decoded here, by
an independent reading of the codec oyk(7) describes): the episodes are
exactly the record's undamaged trajectories of the dataset's joint count
(and of run ID, with --run) in the order stored, their samples equal,
rewards summing to the genome's fitness (1e-9), the seed the run's, and
termination true where the creature fell (the evaluation ended early or
the root ended below 0.10 m), truncation otherwise.

Prints what is wrong and exits 1, or prints a summary line and exits 0.
"""
import hashlib
import json
import math
import os
import re
import sqlite3
import struct
import sys
import zlib

import h5py
import numpy as np

SUPPORTED = {"0.4.0", "0.4.1", "0.4.2", "0.4.3", "0.5.0", "0.5.1"}
# minari/dataset/minari_dataset.py
VERSION_RE = r"(?:-v(?P<version>\d+))"
DATASET_NAME_RE = r"(?:(?P<dataset>[-_\w]+?))"
NAMESPACE_RE = r"(?:(?P<namespace>[-_\w][-_\w/]*[-_\w]+)\/)"
DATASET_ID_RE = re.compile(rf"^{NAMESPACE_RE}?{DATASET_NAME_RE}{VERSION_RE}?$")

failures = []


def fail(msg):
    failures.append(msg)


def check(cond, msg):
    if not cond:
        fail(msg)
    return cond


def box(meta, key):
    """Minari's deserialize_space for a Box, with its assertions."""
    raw = meta.get(key)
    if not check(isinstance(raw, str), f"{key}: not a JSON string (Minari asserts str)"):
        return None
    sp = json.loads(raw)
    check(set(sp) == {"type", "dtype", "shape", "low", "high"},
          f"{key}: keys {sorted(sp)}")
    check(sp.get("type") == "Box", f"{key}: type {sp.get('type')!r}")
    check(sp.get("dtype") == "float32", f"{key}: dtype {sp.get('dtype')!r}")
    shape = tuple(sp["shape"])
    low = np.array(sp["low"], dtype=np.float64)
    high = np.array(sp["high"], dtype=np.float64)
    check(low.shape == shape and high.shape == shape, f"{key}: bounds of shape {low.shape}")
    check(np.all(np.isfinite(low)) and np.all(np.isfinite(high)), f"{key}: bounds not finite")
    check(np.all(low <= high), f"{key}: low above high")
    return shape, low.astype(np.float32), high.astype(np.float32)


def decode(blob):
    """The trajectory blob: (nj, hz, timestep, step, fso, obs, act, pose,
    sha256 of the canonical content), or a string saying what is wrong."""
    if len(blob) < 12 or blob[:4] != b"OYKT" or blob[4] != 1 or blob[5] != 1:
        return "not a trajectory blob"
    (raw_len,) = struct.unpack("<I", blob[8:12])
    try:
        raw = zlib.decompress(blob[12:])
    except zlib.error as e:
        return f"zlib: {e}"
    if len(raw) != raw_len:
        return "short"
    nj, hz, n = struct.unpack("<III", raw[:12])
    (ts,) = struct.unpack("<d", raw[12:20])
    off = 20
    canon = [raw[:20]]
    out = []
    for dtype, cols in (("<i4", 1), ("<f8", 1), ("<f4", nj + 3), ("<f4", nj), ("<f4", 7)):
        w = np.dtype(dtype).itemsize
        size = w * n * cols
        planes = np.frombuffer(raw[off:off + size], np.uint8).reshape(w, n * cols)
        colmajor = planes.T.copy().view(dtype).reshape(cols, n)
        arr = np.ascontiguousarray(colmajor.T)  # row-major n x cols
        out.append(arr if cols > 1 else arr[:, 0].copy())
        canon.append(arr.tobytes())
        off += size
    if off != len(raw):
        return "length"
    sha = hashlib.sha256(b"".join(canon)).hexdigest()
    return (nj, hz, ts, *out, sha)


def main():
    args = sys.argv[1:]
    run = None
    if "--run" in args:
        i = args.index("--run")
        run = int(args[i + 1])
        del args[i:i + 2]
    if len(args) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    ds, db = args
    data = os.path.join(ds, "data")

    # ---- metadata.json, as MinariStorage.read and MinariDataset ----
    with open(os.path.join(data, "metadata.json")) as f:
        meta = json.load(f)
    dataset_id = meta.get("dataset_id")
    check(isinstance(dataset_id, str), "dataset_id: not a string")
    m = DATASET_ID_RE.fullmatch(dataset_id or "")
    if check(m is not None, f"dataset_id {dataset_id!r}: not (namespace/)name-vN"):
        check(m.group("version") is not None, f"dataset_id {dataset_id!r}: no version")
    norm = os.path.normpath(ds)
    check(norm == dataset_id or norm.endswith(os.sep + dataset_id),
          f"dataset_id {dataset_id!r} is not the folder's path ({norm})")
    check(meta.get("minari_version") in SUPPORTED, f"minari_version {meta.get('minari_version')!r}")
    check(meta.get("data_format") == "hdf5", f"data_format {meta.get('data_format')!r}")
    for k in ("total_episodes", "total_steps"):
        check(type(meta.get(k)) is int and meta[k] >= 0, f"{k}: {meta.get(k)!r}")
    for k in ("env_spec", "eval_env_spec"):
        check(meta.get(k) is None or isinstance(meta.get(k), str), f"{k}: {meta.get(k)!r}")
    check(isinstance(meta.get("author", []), list), "author: not a list")
    check(isinstance(meta.get("code_permalink", ""), str), "code_permalink: not a string")
    check(isinstance(meta.get("dataset_size", 0.0), (int, float)), "dataset_size")
    obs_space = box(meta, "observation_space")
    act_space = box(meta, "action_space")
    if failures or not obs_space or not act_space:
        return report()
    (n_obs,), obs_low, obs_high = obs_space
    (n_act,), act_low, act_high = act_space
    nj = n_act
    check(n_obs == nj + 3, f"observation width {n_obs} for {nj} joints")
    check(np.all(act_low == -1) and np.all(act_high == 1), "action bounds not [-1, 1]")
    check(np.all(obs_high[:nj] >= np.float32(1.57)), "joint bounds below 1.57")

    # ---- the record: what the episodes must be ----
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    sql = ("SELECT t.genome_id, t.run_id, t.generation, t.n_joints, t.sha256, t.data,"
           " r.seed, g.fitness, s.eval_duration FROM trajectories t"
           " JOIN genomes g ON g.id = t.genome_id JOIN runs r ON r.id = t.run_id"
           " LEFT JOIN run_settings s ON s.run_id = t.run_id WHERE t.n_joints = ?"
           + (" AND t.run_id = ?" if run is not None else "") + " ORDER BY t.rowid")
    want = []
    damaged = 0
    for row in con.execute(sql, (nj,) if run is None else (nj, run)):
        d = decode(row[5])
        if isinstance(d, str) or d[-1] != row[4] or d[0] != nj or len(d[3]) < 2:
            damaged += 1
            continue
        want.append((row, d))
    con.close()

    # ---- main_data.hdf5, as HDF5Storage ----
    f = h5py.File(os.path.join(data, "main_data.hdf5"), "r")
    n_ep = meta["total_episodes"]
    keys = set(f.keys())
    check(keys == {f"episode_{i}" for i in range(n_ep)},
          f"root keys are not episode_0..episode_{n_ep - 1}: {sorted(keys)[:5]}...")
    for k in ("total_episodes", "total_steps"):
        if k in f.attrs:
            check(int(f.attrs[k]) == meta[k], f"root attr {k} {f.attrs[k]} != metadata {meta[k]}")
    check(n_ep == len(want), f"{n_ep} episodes, the record has {len(want)} good trajectories"
          f" of {nj} joints ({damaged} damaged)")
    steps = 0
    for i in range(min(n_ep, len(want))):
        name = f"episode_{i}"
        if name not in f:
            continue
        g = f[name]
        (gid, run_id, gen, _, _, _, seed, fitness, dur), (_, hz, ts, step, fso, obs, act, pose, _) = want[i]
        T = len(step) - 1
        at = dict(g.attrs)
        check(int(at.get("id", -1)) == i, f"{name}: id {at.get('id')!r}")
        check(int(at.get("total_steps", -1)) == T, f"{name}: total_steps {at.get('total_steps')!r}, {T} expected")
        steps += int(at.get("total_steps", 0))
        check(at.get("genome_id") == gid, f"{name}: genome_id {at.get('genome_id')!r}, {gid} expected (order)")
        check(int(at.get("generation", -1)) == gen, f"{name}: generation {at.get('generation')!r}")
        s64 = seed & (2**64 - 1)
        want_seed = s64 if s64 < 2**63 else str(s64)
        got_seed = at.get("seed")
        got_seed = got_seed if isinstance(got_seed, str) else int(got_seed)
        check(got_seed == want_seed, f"{name}: seed {got_seed!r}, {want_seed!r} expected")
        for key in ("observations", "actions", "rewards", "terminations", "truncations"):
            check(isinstance(g.get(key), h5py.Dataset), f"{name}: no dataset {key}")
        if failures:
            break
        o, a, r = g["observations"][()], g["actions"][()], g["rewards"][:]
        te, tr = g["terminations"][:], g["truncations"][:]
        check(o.dtype == np.float32 and o.shape == (T + 1, n_obs), f"{name}: observations {o.dtype} {o.shape}")
        check(a.dtype == np.float32 and a.shape == (T, n_act), f"{name}: actions {a.dtype} {a.shape}")
        check(r.dtype == np.float64 and r.shape == (T,), f"{name}: rewards {r.dtype} {r.shape}")
        for nm, v in (("terminations", te), ("truncations", tr)):
            check(v.dtype == np.bool_ and v.shape == (T,), f"{name}: {nm} {v.dtype} {v.shape} (not h5py's bool)")
        if failures:
            break
        check(np.array_equal(o, obs), f"{name}: observations differ from the record")
        check(np.array_equal(a, act[:T]), f"{name}: actions differ from the record")
        check(np.all(o >= obs_low) and np.all(o <= obs_high), f"{name}: observations outside the space")
        check(np.all(a >= act_low) and np.all(a <= act_high), f"{name}: actions outside the space")
        check(np.array_equal(r, np.diff(fso)), f"{name}: rewards are not the fitness so far's steps")
        check(abs(float(np.sum(r)) - fitness) <= 1e-9, f"{name}: rewards sum to {np.sum(r)!r}, fitness {fitness!r}")
        full = round((dur if dur is not None else 15.0) / ts)
        fell = int(step[-1]) < full or float(pose[-1, 2]) < 0.10
        check(not te[:-1].any() and not tr[:-1].any(), f"{name}: an end before the last step")
        check(bool(te[-1]) == fell and bool(tr[-1]) == (not fell),
              f"{name}: terminated {te[-1]} truncated {tr[-1]}, fell {fell}")
        infos = g.get("infos")
        if check(isinstance(infos, h5py.Group), f"{name}: no infos group"):
            for k, v in infos.items():
                check(isinstance(v, h5py.Dataset) and v.shape[0] == T + 1, f"{name}: infos/{k} shape")
            check(np.array_equal(infos["t"][:], step * ts), f"{name}: infos/t")
            check(np.array_equal(infos["fitness_so_far"][:], fso), f"{name}: infos/fitness_so_far")
        if failures:
            break
    f.close()
    check(steps == meta["total_steps"], f"episodes' total_steps sum to {steps}, metadata says {meta['total_steps']}")
    return report(f"{n_ep} episodes, {steps} steps, {nj} joints, {damaged} damaged in the record")


def report(summary=""):
    for msg in failures:
        print(f"minari_check: FAIL: {msg}")
    if failures:
        return 1
    print(f"minari_check: ok: {summary}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
