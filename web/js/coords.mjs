// coords — the one mapping from the simulation's frame to three.js's,
// shared by the Lab and the World (oyk-serve(1) PAGES).
//
// MuJoCo is z-up (+x forward, +y left); three.js is y-up. A body's
// position (x, y, z) shows at (x, z, -y), its orientation, MuJoCo's
// quaternion (w, x, y, z), as three's (x, y, z, w) = (qx, qz, -qy, qw),
// and its full extents (sx, sy, sz) scale a unit cube by (sx, sz, sy).
// The -y flips handedness, so a creature going +x in the simulation goes
// +x on screen too.

/** [x, y, z] in the simulation → [x, y, z] in three.js. */
export function position(p) {
	return [p[0], p[2], -p[1]];
}

/** MuJoCo's [w, x, y, z] → three.js's Quaternion.set order [x, y, z, w]. */
export function quaternion(q) {
	return [q[1], q[3], -q[2], q[0]];
}

/** Full extents [sx, sy, sz] → three.js scale of a unit cube. */
export function scale(s) {
	return [s[0], s[2], s[1]];
}

/** Put an Object3D where a frame's body ({pos, quat, size}) says. */
export function applyBodyPose(object, body) {
	object.position.fromArray(position(body.pos));
	object.quaternion.fromArray(quaternion(body.quat));
	object.scale.fromArray(scale(body.size));
}
