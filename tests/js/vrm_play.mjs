// Plays a VRM file (1.0 VRMC_springBone or 0.x extensions.VRM.secondaryAnimation) as a VRM viewer does:
// three.js's GLTFLoader with three-vrm's VRMLoaderPlugin, clip CLIP from time 0 once (clamped at its
// end), and three-vrm's spring bones stepped once per frame at FPS, and prints every node's world position
// per frame as JSON:
//   node vrm_play.mjs FILE FPS SECONDS [CLIP]   (CLIP: the animation's index, default 0)
//   -> {"fps": FPS, "times": [...], "vrm": a VRM (meta and humanoid) was loaded, "springs": joints simulated, "nodes": {"<node index>": [[x,y,z], ...]},
//       "depth": [...]}  (per frame the deepest entry of a spring joint's tail into one of its colliders,
//       m, with its hitRadius, as three-vrm measures it; 0 when none is inside)
// The humanoid's autoUpdateHumanBones is turned off: the clips key the raw bones, which three-vrm would
// otherwise overwrite each update from its normalized rig. Frame 0 is the clip's pose at t = 0 with the
// springs reset onto it (at rest under their parents); frame k plays the clip k / FPS seconds and steps the
// springs by 1 / FPS. Exit 0 with the JSON, 2 when loading failed.
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { packedGltf } from './gltf_bytes.mjs';

const jsDir = process.env.PINNBAKE_JS_DIR;
const modules = path.join(jsDir, 'node_modules');
const load = (...p) => import(pathToFileURL(path.join(modules, ...p)).href);
// Every module imports the bare 'three', resolved inside PINNBAKE_JS_DIR: one three instance.
const THREE = await load('three', 'build', 'three.module.js');
const { GLTFLoader } = await load('three', 'examples', 'jsm', 'loaders', 'GLTFLoader.js');
const { VRMLoaderPlugin } = await load('@pixiv', 'three-vrm', 'lib', 'three-vrm.module.js');

const [file, fpsArg, secondsArg, clipArg] = process.argv.slice(2);
const clipIndex = Number(clipArg ?? 0);
const fps = Number(fpsArg);
const seconds = Number(secondsArg);

try {
  const { json, glb } = await packedGltf(file);
  const loader = new GLTFLoader();
  loader.register((parser) => new VRMLoaderPlugin(parser));
  const gltf = await new Promise((resolve, reject) => loader.parse(glb, '', resolve, reject));
  const vrm = gltf.userData.vrm ?? null;
  const springs = vrm ? vrm.springBoneManager : gltf.userData.vrmSpringBoneManager;
  if (vrm?.humanoid) vrm.humanoid.autoUpdateHumanBones = false;

  const objects = new Map();
  gltf.scene.traverse((o) => {
    const a = gltf.parser.associations.get(o);
    if (a && a.nodes !== undefined && !objects.has(a.nodes)) objects.set(a.nodes, o);
  });
  const mixer = new THREE.AnimationMixer(gltf.scene);
  for (const clip of gltf.animations.slice(clipIndex, clipIndex + 1)) {
    const action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
  }

  const out = { fps, times: [], vrm: vrm !== null, springs: springs ? springs.joints.size : 0, nodes: {}, rotations: {}, depth: [] };
  for (const index of objects.keys()) out.nodes[index] = [], out.rotations[index] = [];
  const turn = new THREE.Quaternion();
  const scale = new THREE.Vector3();
  const where = new THREE.Vector3();
  const direction = new THREE.Vector3();
  const record = (t) => {
    gltf.scene.updateMatrixWorld(true);
    out.times.push(t);
    for (const [index, o] of objects) {
      o.matrixWorld.decompose(where, turn, scale);
      out.nodes[index].push(where.toArray());
      out.rotations[index].push(turn.toArray());
    }
    let deepest = 0;
    for (const joint of springs ? springs.joints : []) {
      if (!joint.child) where.copy(joint.initialLocalChildPosition).applyMatrix4(joint.bone.matrixWorld);
      else where.setFromMatrixPosition(joint.child.matrixWorld);
      for (const group of joint.colliderGroups)
        for (const c of group.colliders) {
          const matrix = c.colliderMatrix ?? c.matrixWorld;
          deepest = Math.max(deepest, -c.shape.calculateCollision(matrix, where, joint.settings.hitRadius, direction));
        }
    }
    out.depth.push(deepest);
  };

  mixer.setTime(0);
  gltf.scene.updateMatrixWorld(true);
  springs?.reset();
  record(0);
  const frames = Math.round(seconds * fps);
  for (let k = 1; k <= frames; ++k) {
    mixer.update(1 / fps);
    gltf.scene.updateMatrixWorld(true);
    if (vrm) vrm.update(1 / fps);
    else springs?.update(1 / fps);
    record(k / fps);
  }
  process.stdout.write(JSON.stringify(out));
} catch (e) {
  process.stderr.write(String(e && e.stack ? e.stack : e) + '\n');
  process.exit(2);
}
