// compact — decoding the streams' compact encoding (?format=compact;
// oyk-serve(1)) back into JSON frames (oyk(7) FRAMES), so that the pages draw exactly what
// the JSON would have them draw. No DOM: Node's tests use it too.
//
// A roster (a text message {"type": "roster", ...}) says what frames hold
// constant; each binary message is one frame's poses, little-endian:
//   u32 roster, f64 t, f64 uptime (World) or fitness_so_far (Lab),
//   u16 bodies, u16 0, then per body pos x, y, z as int24 in 1e-4 m and
//   quat w, x, y, z as 18-bit integers (1e-5, offset by 131072) packed
//   into 9 bytes, least significant bit first.

const POS = 1e-4, QUAT = 1e-5, HEAD = 24, BODY = 18;

function i24(b, o) {
	return ((b[o] | b[o + 1] << 8 | b[o + 2] << 16) << 8) >> 8;
}

// 4 decimals, as the JSON frame printed them (no 0.30000000000000004)
const round4 = (x) => Math.round(x * 1e4) / 1e4;
const round5 = (x) => Math.round(x * 1e5) / 1e5;

export class CompactDecoder {
	constructor() {
		this.roster = null;
	}

	/** Take a roster message (a parsed text message of type "roster"). */
	setRoster(r) {
		this.roster = r;
	}

	/**
	 * The JSON frame a binary message stands for, or null when it is not
	 * for the roster held (a frame sent before the newest roster).
	 */
	frame(buf) {
		const u8 = buf instanceof Uint8Array ? buf : new Uint8Array(buf);
		if (u8.length < HEAD || !this.roster)
			return null;
		const dv = new DataView(u8.buffer, u8.byteOffset, u8.byteLength);
		const id = dv.getUint32(0, true), t = dv.getFloat64(4, true),
			extra = dv.getFloat64(12, true), n = dv.getUint16(20, true);
		const r = this.roster;
		if (id !== r.roster || u8.length !== HEAD + BODY * n)
			return null;
		let o = HEAD, k = 0;
		const pose = (meta) => {
			if (k >= n)
				throw new Error('more bodies in the roster than the frame');
			k++;
			const pos = [round4(i24(u8, o) * POS), round4(i24(u8, o + 3) * POS),
				round4(i24(u8, o + 6) * POS)];
			const q = u8.subarray(o + 9, o + 18);
			const w = [q[0] | q[1] << 8 | (q[2] & 3) << 16,
				q[2] >> 2 | q[3] << 6 | (q[4] & 15) << 14,
				q[4] >> 4 | q[5] << 4 | (q[6] & 63) << 12,
				q[6] >> 6 | q[7] << 2 | q[8] << 10];
			o += BODY;
			return { id: meta.id, pos, quat: w.map((v) => round5((v - 131072) * QUAT)),
				size: meta.size };
		};
		let f;
		if (r.residents) {
			f = { t, uptime: extra, residents: r.residents.map((x) => {
				const res = { creature_id: x.creature_id, lineage: x.lineage,
					fitness_origin: x.fitness_origin,
					age_seconds: round4(extra - x.born) };
				if ('name' in x)
					res.name = x.name;
				res.bodies = x.bodies.map(pose);
				return res;
			}) };
		} else {
			f = { t, generation: r.generation, creature_id: r.creature_id,
				fitness_so_far: extra, bodies: r.bodies.map(pose) };
		}
		return k === n ? f : null;
	}
}
