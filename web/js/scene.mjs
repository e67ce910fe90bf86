// scene — what both viewers share: the renderer, the floor, the lights,
// and creatures drawn as sets of cuboids posed from frames' bodies (oyk(7) FRAMES).
import * as THREE from '../vendor/three.module.js';
import { applyBodyPose } from './coords.mjs';

export { THREE };

/* A grid on the floor, half extent h, lines every `step` metres, each
 * line cut into 1 m pieces: some renderers (SwiftShader) drop a whole
 * line that reaches behind the camera, and a low camera has most of a
 * grid's full-length lines behind it. */
function grid(h, step, color) {
	const pts = [];
	const n = Math.round(h / step);
	for (let i = -n; i <= n; i++) {
		const a = i * step;
		for (let b = -h; b < h; b += 1) {
			const e = Math.min(b + 1, h);
			pts.push(a, 0, b, a, 0, e, b, 0, a, e, 0, a);
		}
	}
	const g = new THREE.BufferGeometry();
	g.setAttribute('position', new THREE.Float32BufferAttribute(pts, 3));
	return new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color }));
}

/**
 * A viewer filling `host`: {scene, camera, renderer, canvas, sun,
 * frame(fn), invalidate(), renders}.
 * fog: [near, far] in metres, or null. floor: the plane's half extent.
 */
export function createViewer(host, { fog = null, floor = 15 } = {}) {
	const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
	renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
	renderer.shadowMap.enabled = true;
	renderer.shadowMap.type = THREE.PCFShadowMap;
	renderer.outputColorSpace = THREE.SRGBColorSpace;
	host.append(renderer.domElement);

	const scene = new THREE.Scene();
	const sky = new THREE.Color(0x0c0f14);
	scene.background = sky;
	if (fog)
		scene.fog = new THREE.Fog(sky, fog[0], fog[1]);

	const camera = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
	camera.position.set(3, 2, 4);

	scene.add(new THREE.HemisphereLight(0xcfd8e6, 0x1a1d22, 1.1));
	const sun = new THREE.DirectionalLight(0xffffff, 2.2);
	sun.position.set(6, 12, 4);
	sun.castShadow = true;
	sun.shadow.mapSize.set(2048, 2048);
	sun.shadow.radius = 4;
	const c = sun.shadow.camera;
	c.left = c.bottom = -floor;
	c.right = c.top = floor;
	c.near = 0.5;
	c.far = 60;
	scene.add(sun, sun.target);

	// the floor: a dark plane, a fine grid (0.25 m) and a coarse one (1 m)
	const ground = new THREE.Mesh(
		new THREE.PlaneGeometry(2 * floor, 2 * floor),
		new THREE.MeshStandardMaterial({ color: 0x0d1014, roughness: 1 }));
	ground.rotation.x = -Math.PI / 2;
	ground.receiveShadow = true;
	scene.add(ground);
	const fine = grid(floor, 0.25, 0x252d37);
	const coarse = grid(floor, 1, 0x4a5563);
	fine.position.y = 0.006;
	coarse.position.y = 0.008;
	scene.add(fine, coarse);

	// drawn on demand: a frame when something changed (a creature
	// posed, the window resized, the camera moved) and for as long as the
	// page's frame function says it is still moving, then nothing: a page
	// whose stream is quiet costs no CPU (software WebGL draws a frame in
	// a tenth of a second or more)
	const viewer = { scene, camera, renderer, canvas: renderer.domElement, sun, renders: 0 };
	let fn = null, pending = false, moving = false, last = 0;
	const loop = (now) => {
		pending = false;
		// after a rest the first step is one nominal frame, not the rest
		const dt = moving ? Math.min(now - last, 500) : 16;
		last = now;
		moving = fn ? fn(dt) === true : false;
		renderer.render(scene, camera);
		viewer.renders++;
		if (moving)
			viewer.invalidate();
	};
	/** Ask for a frame (more asks before it is drawn are one frame). */
	viewer.invalidate = () => {
		if (!pending) {
			pending = true;
			requestAnimationFrame(loop);
		}
	};
	/**
	 * fn(dt) runs before each frame drawn, dt the milliseconds since the
	 * last one; it returns true to be called again next frame (a camera
	 * still easing, a fade not done), anything else to rest until the
	 * next invalidate().
	 */
	viewer.frame = (f) => {
		fn = f;
		viewer.invalidate();
	};
	scene.userData.invalidate = viewer.invalidate;
	renderer.domElement.oykViewer = viewer; // for tests: renders drawn

	const resize = () => {
		const w = host.clientWidth || 1, h = host.clientHeight || 1;
		renderer.setSize(w, h, false);
		renderer.domElement.style.width = '100%';
		renderer.domElement.style.height = '100%';
		camera.aspect = w / h;
		camera.updateProjectionMatrix();
		viewer.invalidate();
	};
	new ResizeObserver(resize).observe(host);
	resize();

	return viewer;
}

const unit = new THREE.BoxGeometry(1, 1, 1);
const edges = new THREE.EdgesGeometry(unit);

/** A colour of its own for a creature, from its id. */
export function creatureColor(id) {
	let h = 0;
	for (let i = 0; i < id.length; i++)
		h = (h * 31 + id.charCodeAt(i)) >>> 0;
	return new THREE.Color().setHSL((h % 360) / 360, 0.55, 0.55);
}

/**
 * One creature: a group of cuboids, one per body, posed from frames (oyk(7) FRAMES).
 * Its opacity can be faded (the World's focus mode).
 */
export class Creature {
	constructor(scene, id) {
		this.id = id;
		this.group = new THREE.Group();
		this.material = new THREE.MeshStandardMaterial({
			color: creatureColor(id), roughness: 0.55, metalness: 0.05,
			transparent: true, opacity: 1,
		});
		this.lines = new THREE.LineBasicMaterial({ color: 0x0b0d10, transparent: true, opacity: 0.6 });
		this.meshes = [];
		this.opacity = 1;
		this.root = new THREE.Vector3();
		scene.add(this.group);
		this.scene = scene;
	}

	/** Pose from a frame's bodies (chain order; body 0 is the root). */
	update(bodies) {
		while (this.meshes.length < bodies.length) {
			const m = new THREE.Mesh(unit, this.material);
			m.castShadow = true;
			m.receiveShadow = true;
			m.add(new THREE.LineSegments(edges, this.lines));
			this.group.add(m);
			this.meshes.push(m);
		}
		while (this.meshes.length > bodies.length)
			this.group.remove(this.meshes.pop());
		bodies.forEach((b, i) => applyBodyPose(this.meshes[i], b));
		if (this.meshes.length)
			this.root.copy(this.meshes[0].position);
		this.changed();
	}

	/** Ask the viewer whose scene this is for a frame. */
	changed() {
		const inv = this.scene.userData.invalidate;
		if (inv)
			inv();
	}

	setOpacity(a) {
		if (a === this.opacity)
			return;
		this.opacity = a;
		this.material.opacity = a;
		this.lines.opacity = 0.6 * a;
		this.material.depthWrite = a > 0.99;
		for (const m of this.meshes)
			m.castShadow = a > 0.5;
		this.changed();
	}

	dispose() {
		this.scene.remove(this.group);
		this.material.dispose();
		this.lines.dispose();
		this.changed();
	}
}

/**
 * The Lab's damped follow rig on viewer, for the creature get() returns
 * (or none): the camera eases towards a point behind and above its root,
 * the look-at point towards the root itself, by time so that it keeps up
 * at any frame rate; a narrow screen (a phone) has the camera further
 * back. Frames go on while it is still easing. snap(creature) puts the
 * camera at once where it starts for a creature just shown.
 */
export function followRig(viewer, get) {
	const target = new THREE.Vector3(0, 0.3, 0);
	const offset = new THREE.Vector3(3.0, 1.7, 4.0);
	const wanted = new THREE.Vector3();
	viewer.frame((dt) => {
		const creature = get();
		if (!creature)
			return false;
		target.lerp(creature.root, 1 - Math.exp(-dt / 150));
		const back = Math.max(1, 1.3 / viewer.camera.aspect);
		wanted.copy(offset).multiplyScalar(back).add(creature.root);
		viewer.camera.position.lerp(wanted, 1 - Math.exp(-dt / 350));
		viewer.camera.lookAt(target);
		viewer.sun.position.set(creature.root.x + 6, 12, creature.root.z + 4);
		viewer.sun.target.position.copy(creature.root);
		// still easing: another frame (a creature at rest lets the page rest)
		return viewer.camera.position.distanceToSquared(wanted) > 1e-6 ||
			target.distanceToSquared(creature.root) > 1e-6;
	});
	return {
		snap(creature) {
			target.copy(creature.root);
			viewer.camera.position.copy(creature.root).add(offset);
		},
	};
}
