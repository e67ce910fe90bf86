// The §8 mapping of web/js/coords.mjs: exact values, and that it is a
// proper change of frame (a rotated vector maps to the mapped rotation
// of the mapped vector, handedness kept, sizes follow their axes).
import test from 'node:test';
import assert from 'node:assert/strict';
import * as THREE from '../../web/node_modules/three/build/three.module.js';
import { position, quaternion, scale, applyBodyPose } from '../../web/js/coords.mjs';

test('exact values of §8', () => {
	assert.deepEqual(position([1, 2, 3]), [1, 3, -2]);
	assert.deepEqual(quaternion([0.9, 0.1, 0.2, 0.3]), [0.1, 0.3, -0.2, 0.9]);
	assert.deepEqual(scale([0.4, 0.5, 0.6]), [0.4, 0.6, 0.5]);
});

test('up is up, forward stays +x', () => {
	assert.deepEqual(position([0, 0, 1]), [0, 1, -0]);
	assert.deepEqual(position([1, 0, 0]), [1, 0, -0]);
});

// the same linear map on vectors, as a matrix: sim (x, y, z) → (x, z, -y)
const M = new THREE.Matrix4().set(1, 0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 0, 0, 1);
const toThree = (v) => new THREE.Vector3(...v).applyMatrix4(M);

test('a rotation maps with its vectors', () => {
	const rng = (() => { let s = 7; return () => ((s = (s * 16807) % 2147483647) / 2147483647) * 2 - 1; })();
	for (let i = 0; i < 200; i++) {
		// a random unit quaternion in MuJoCo's order, a random vector
		const q = new THREE.Quaternion(rng(), rng(), rng(), rng()).normalize();
		const mj = [q.w, q.x, q.y, q.z];
		const v = [rng(), rng(), rng()];
		// rotate in the simulation's frame, then map
		const simRot = new THREE.Vector3(...v).applyQuaternion(q);
		const a = toThree(simRot.toArray());
		// map, then rotate by the mapped quaternion
		const qt = new THREE.Quaternion().fromArray(quaternion(mj));
		const b = toThree(v).applyQuaternion(qt);
		assert.ok(a.distanceTo(b) < 1e-12, `quaternion ${mj} vector ${v}: ${a.toArray()} vs ${b.toArray()}`);
	}
	assert.ok(Math.abs(M.determinant() - 1) < 1e-15, 'the map keeps handedness');
});

test('applyBodyPose puts a unit cube where the body is', () => {
	const o = new THREE.Object3D();
	// a body turned 90° about the sim's z (up): its +x points along sim +y
	const h = Math.SQRT1_2;
	applyBodyPose(o, { pos: [1, 2, 0.5], quat: [h, 0, 0, h], size: [0.6, 0.4, 0.2] });
	o.updateMatrixWorld();
	assert.deepEqual(o.position.toArray(), [1, 0.5, -2]);
	assert.deepEqual(o.scale.toArray(), [0.6, 0.2, 0.4]);
	// the cube's +x face centre, in three.js, is the body's +x face in sim
	const face = new THREE.Vector3(0.5, 0, 0).applyMatrix4(o.matrixWorld);
	const want = toThree([1, 2 + 0.3, 0.5]);
	assert.ok(face.distanceTo(want) < 1e-12, `${face.toArray()} vs ${want.toArray()}`);
	// and the top face is the body's top (sim +z, half of 0.2)
	const top = new THREE.Vector3(0, 0.5, 0).applyMatrix4(o.matrixWorld);
	assert.ok(top.distanceTo(toThree([1, 2, 0.6])) < 1e-12, `${top.toArray()}`);
});
