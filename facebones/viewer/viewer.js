// facebones viewer: loads /rig.glb, plays its clips, blends poses rest → apex with sliders, and sets
// the mesh's morph targets (one slider per target name, e.g. the 52 ARKit shapes).
//
// Characters (a whole figure rigged by `facebones rig`: several skinned meshes, the input's own
// animations, the face bones named facebones_…): the clips fall in two groups (groupClips): "body"
// clips, the input's animations (they animate no facebones_ bone), and "face" clips, those facebones
// wrote (they animate facebones_ bones and the jaw and eyes, never a body bone). Each group plays one
// clip at a time on its own AnimationAction of the one AnimationMixer, so a body clip (Dance) and a
// face clip (surprise) play together and both apply fully (they animate different nodes). A head rig
// has one group, "clips", played one at a time as before. The emotion / AU / other sliders are the
// face clips'. The "face" button frames a character's head.
//
// Test hook: window.facebonesViewer = {ready, failed, clips, errors, play(name, loop), stop(group?),
// playing (the clip started last that still plays), playingLoop, groups ({clips: [...]} or {body:
// [...], face: [...]}), playingGroups ({group: name or null}), playTime(name?), setTime(t) (every
// playing clip at time t, applied now), advance(dt), nodeState(name) / restState(name) -> {position,
// quaternion [x, y, z, w], scale} now / as loaded, clipNodes(name), frameFace(), setPose(name, w),
// resetPose(), poses, sliders, apex, morphs (target names),
// setMorph(name, w), morphWeights, morphDictionaries() -> the names in each mesh's
// morphTargetDictionary (in target order), showBones(on), renderNow(),
// capture() -> {width, height, data}, regions() -> {mouth, top} rectangles in canvas pixels,
// limited (names of the bones with extras.limits), setLimits(on), limitsOn, boneStates() ->
// {bone: {euler: [x, y, z] (Blender XYZ = three.js order 'ZYX'), position: [x, y, z]}},
// poseSliders (the sliders made here: AU…_L / AU…_R halves, ARKit and viseme bone poses),
// visemeSliders (those of the visemes), audio ({src, clip, following} with --audio, else null)}.
//
// Audio (facebones view --audio FILE; /view.json names the URL and the clip, default speech): the
// page shows an <audio controls> element and that clip follows it. Its action is played paused, so
// the mixer never advances it, and every frame its time is set from audio.currentTime (clamped to
// the clip): play, pause and seeking the audio move the face with the sound, one frame late at most.
//
// Limits (issue 13, schema in facebones/limits.py): every bone whose glTF node has extras.limits
// (three.js: bone.userData.limits) is clamped after each mixer update: the Euler angles of its local
// rotation (order XYZ of the schema = three.js 'ZYX') to their box, then the rotation to the cone, the
// local position to its box. So any mix of sliders (a smile plus a blink) and any clip stays inside.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const EMOTIONS = ['happiness', 'anger', 'sadness', 'fear', 'disgust', 'surprise'];
// Every bone facebones adds to a character's skeleton has this prefix (facebones/character.py
// BONE_PREFIX; the reused or added Jaw / LeftEye / RightEye keep their names).
const FACE_PREFIX = 'facebones_';
const FACE_MARGIN = 1.8; // the "face" framing: radius = this × the face bones' spread
const isAU = (name) => /^AU/.test(name); // action-unit clips: AU12, AU26, ...
const $ = (id) => document.getElementById(id);

const api = {
  ready: false,
  failed: false,
  clips: [],
  sliders: [],
  apex: {},
  poses: {},
  playing: null,
  errors: [],
  morphs: [],
  morphWeights: {},
  limited: [],
  limitsOn: true,
  poseSliders: [],
  visemeSliders: [],
  groups: {},
  playingGroups: {},
  playingLoop: false,
  audio: null,
};
window.facebonesViewer = api;

function report(msg) {
  const text = String(msg);
  api.errors.push(text);
  const box = $('errors');
  box.hidden = false;
  box.textContent = api.errors.join('\n');
}
window.addEventListener('error', (e) => report(e.message || e.error || 'error'));
window.addEventListener('unhandledrejection', (e) => report((e.reason && e.reason.message) || e.reason));

// ------------------------------------------------------------------ renderer, scene, lights
const stage = $('stage');
const renderer = new THREE.WebGLRenderer({ antialias: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
renderer.outputColorSpace = THREE.SRGBColorSpace;
stage.appendChild(renderer.domElement);

const scene = new THREE.Scene();
scene.background = new THREE.Color(0x2a2d33);
const camera = new THREE.PerspectiveCamera(30, 1, 0.01, 1000);
scene.add(camera);
scene.add(new THREE.HemisphereLight(0xf4f1ee, 0x3a342f, 1.4));
// Key, fill and rim lights ride with the camera so the face stays lit while orbiting.
function cameraLight(intensity, x, y, z) {
  const light = new THREE.DirectionalLight(0xffffff, intensity);
  light.position.set(x, y, z);
  light.target.position.set(0, 0, -1);
  camera.add(light, light.target);
  return light;
}
cameraLight(2.2, 0.6, 0.8, 0.6);
cameraLight(0.7, -0.8, 0.1, 0.5);
cameraLight(0.6, 0.0, 0.7, -1.0);

let controls = null;
let mixer = null;
let root = null;
let helper = null;
let jawPoints = [];
let mouthPoints = []; // the rig's named mouth landmarks (scene extras), world = mesh coordinates
const entries = new Map(); // clip name -> {clip, action, pose, apex, peaks, group, slider, out, buttons}
const playingIn = {}; // clip group -> {name, loop} of its playing clip, or null
const startOrder = []; // clip groups, the one started last at the end
const restStates = new Map(); // node name -> {position, quaternion, scale} as loaded (the rest pose)
const objectByName = new Map(); // glTF node name and three.js name -> object (the first of a name)
const gltfNames = new Map(); // three.js object name -> glTF node name
let limited = []; // [{bone, rot: {min, max, cone} | null, tr: {min, max} | null}]
const morphs = new Map(); // morph target name -> {targets: [[mesh, index], ...], slider, out}
let morphMeshes = []; // the meshes that have morph targets (one per glTF primitive)

// Renders on demand: while a clip plays, after a change (pose, orbit, resize), never otherwise,
// so an idle page costs no CPU (software WebGL is slow).
let dirty = true;
let settle = false; // a clip just stopped: apply the remaining poses once more
const invalidate = () => {
  dirty = true;
};

function resize() {
  const w = Math.max(1, stage.clientWidth);
  const h = Math.max(1, stage.clientHeight);
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  dirty = true;
}
new ResizeObserver(resize).observe(stage);
resize();

let last = performance.now();
function tick(now) {
  const dt = Math.min(Math.max((now - last) / 1000, 0), 0.1);
  last = now;
  const moving = controls ? controls.update() : false;
  const heard = followAudio();
  if (mixer && (isPlaying() || settle || heard)) {
    mixer.update(isPlaying() ? dt : 0);
    applyLimits();
    settle = false;
    dirty = true;
  }
  if (dirty || moving) {
    dirty = false;
    renderer.render(scene, camera);
  }
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);

// ------------------------------------------------------------------ clips and poses
function restValue(track) {
  // The node's own (rest) value of an animated property, or null.
  const parsed = THREE.PropertyBinding.parseTrackName(track.name);
  const node = THREE.PropertyBinding.findNode(root, parsed.nodeName);
  const prop = node && node[parsed.propertyName];
  if (!prop || typeof prop.toArray !== 'function' || parsed.propertyIndex !== undefined) return null;
  const v = prop.toArray();
  return v.length === track.getValueSize() ? v : null;
}

function restClip(clip) {
  // One-key clip holding every animated property at rest: the additive reference.
  const tracks = clip.tracks.map((tr) => {
    const v = restValue(tr) || Array.from(tr.values.slice(0, tr.getValueSize()));
    return new tr.constructor(tr.name, [0], v);
  });
  return new THREE.AnimationClip(`${clip.name}__rest`, 0, tracks);
}

function apexOf(clip) {
  // The key time farthest from rest (distances normalised per track, summed), and the number of
  // separate excursions away from rest ("peaks": 1 for rest → apex → hold → rest clips).
  const score = new Map();
  for (const tr of clip.tracks) {
    const n = tr.getValueSize();
    const rest = restValue(tr) || Array.from(tr.values.slice(0, n));
    const quat = tr instanceof THREE.QuaternionKeyframeTrack;
    const d = new Float64Array(tr.times.length);
    let m = 0;
    for (let k = 0; k < tr.times.length; k++) {
      let s = 0;
      if (quat) {
        let dot = 0;
        for (let c = 0; c < 4; c++) dot += tr.values[k * 4 + c] * rest[c];
        s = 1 - Math.min(1, Math.abs(dot));
      } else {
        for (let c = 0; c < n; c++) s += Math.abs(tr.values[k * n + c] - rest[c]);
      }
      d[k] = s;
      m = Math.max(m, s);
    }
    if (!(m > 1e-9)) continue;
    tr.times.forEach((t, k) => score.set(t, (score.get(t) || 0) + d[k] / m));
  }
  const times = [...score.keys()].sort((a, b) => a - b);
  if (!times.length) return { time: 0, peaks: 0 };
  let best = times[0];
  for (const t of times) if (score.get(t) > score.get(best) + 1e-9) best = t;
  const hi = 0.5 * score.get(best);
  let peaks = 0;
  let above = false;
  for (const t of times) {
    const a = score.get(t) >= hi;
    if (a && !above) peaks++;
    above = a;
  }
  return { time: best, peaks };
}

// ------------------------------------------------------------------ audio
const audioEl = $('audio');
let sync = null; // {name, entry, last}: the clip the audio drives and the audio time last applied

function following() {
  const g = sync && playingIn[sync.entry.group];
  return !!g && g.synced && g.name === sync.name;
}

function engageAudio() {
  // The clip follows the audio again (after another clip of its group, or reset, stopped it).
  if (!sync || following()) return;
  play(sync.name, false, true);
  sync.last = null;
}

function followAudio() {
  // Every frame: puts the following clip at the audio's time; true when that time changed.
  if (!sync || !following()) return false;
  const t = Math.min(Math.max(Number(audioEl.currentTime) || 0, 0), sync.entry.clip.duration);
  if (t === sync.last) return false;
  sync.entry.action.time = t;
  sync.last = t;
  return true;
}

function setupAudio(config) {
  // With a recording: the <audio> element and the clip it drives (config.clip, default speech).
  if (!config || !config.audio) return;
  const name = String(config.clip);
  api.audio = { src: config.audio, clip: name, get following() { return following(); } };
  $('audio-section').hidden = false;
  audioEl.addEventListener('error', () => {
    const err = audioEl.error;
    report(`the audio ${config.audio} cannot be played (${(err && err.message) || (err && err.code) || 'error'})`);
  });
  audioEl.src = config.audio;
  const e = entries.get(name);
  if (!e || e.made) {
    $('audio-hint').textContent = `no clip ${name}`;
    report(
      `the rig has no clip named ${JSON.stringify(name)} for the audio to drive; give --clip NAME ` +
        `(clips: ${api.clips.join(', ') || 'none'})`,
    );
    return;
  }
  sync = { name, entry: e, last: null };
  $('audio-hint').textContent = `drives ${name}`;
  for (const ev of ['play', 'seeking']) audioEl.addEventListener(ev, engageAudio);
  engageAudio();
}

// ------------------------------------------------------------------ limits
const _euler = new THREE.Euler();
const _q = new THREE.Quaternion();

function clampLimits(bone, rot, tr) {
  if (rot) {
    _euler.setFromQuaternion(bone.quaternion, 'ZYX');
    const e = [_euler.x, _euler.y, _euler.z];
    let moved = false;
    for (let k = 0; k < 3; k++) {
      const c = Math.min(rot.max[k], Math.max(rot.min[k], e[k]));
      if (c !== e[k]) {
        e[k] = c;
        moved = true;
      }
    }
    if (moved) bone.quaternion.setFromEuler(_euler.set(e[0], e[1], e[2], 'ZYX'));
    if (rot.cone !== undefined && rot.cone !== null) {
      const q = bone.quaternion;
      const w = Math.min(1, Math.abs(q.w));
      const angle = 2 * Math.acos(w);
      if (angle > rot.cone) {
        const s = Math.sqrt(Math.max(0, 1 - w * w));
        const sign = q.w < 0 ? -1 : 1;
        const axis = new THREE.Vector3(q.x, q.y, q.z).multiplyScalar(sign / Math.max(s, 1e-12));
        bone.quaternion.copy(_q.setFromAxisAngle(axis, rot.cone));
      }
    }
  }
  if (tr) {
    const p = bone.position;
    p.set(
      Math.min(tr.max[0], Math.max(tr.min[0], p.x)),
      Math.min(tr.max[1], Math.max(tr.min[1], p.y)),
      Math.min(tr.max[2], Math.max(tr.min[2], p.z)),
    );
  }
}

function applyLimits() {
  if (!api.limitsOn) return;
  for (const { bone, rot, tr } of limited) clampLimits(bone, rot, tr);
}

function collectLimits(bones) {
  limited = [];
  for (const bone of bones) {
    const lim = bone.userData && bone.userData.limits;
    if (!lim) continue;
    const rot = lim.rotation && Array.isArray(lim.rotation.min) ? lim.rotation : null;
    const tr = lim.translation && Array.isArray(lim.translation.min) ? lim.translation : null;
    if (rot || tr) limited.push({ bone, rot, tr });
  }
  api.limited = limited.map((l) => l.bone.name);
}

function boneStates() {
  const out = {};
  for (const { bone } of limited) {
    _euler.setFromQuaternion(bone.quaternion, 'ZYX');
    out[bone.name] = { euler: [_euler.x, _euler.y, _euler.z], position: bone.position.toArray() };
  }
  return out;
}

function setLimits(on) {
  api.limitsOn = !!on;
  renderNow();
}

function renderNow() {
  if (mixer) mixer.update(0);
  applyLimits();
  if (controls) controls.update();
  renderer.render(scene, camera);
  dirty = false;
}

function entry(name) {
  const e = entries.get(name);
  if (!e) throw new Error(`no clip named ${JSON.stringify(name)}; clips: ${api.clips.join(', ')}`);
  return e;
}

function markPlaying() {
  for (const [name, e] of entries) {
    const g = playingIn[e.group];
    for (const [mode, b] of Object.entries(e.buttons)) {
      b.classList.toggle('playing', !!g && g.name === name && g.loop === (mode === 'loop'));
    }
  }
  // api.playing: the clip started last that still plays (the only one with one group)
  api.playingGroups = {};
  for (const group of Object.keys(api.groups)) api.playingGroups[group] = playingIn[group] ? playingIn[group].name : null;
  const last = startOrder.filter((group) => playingIn[group]).pop();
  api.playing = last ? playingIn[last].name : null;
  api.playingLoop = last ? playingIn[last].loop : false;
}

function isPlaying() {
  // A clip the mixer advances (the one following the audio is posed by followAudio instead).
  return Object.values(playingIn).some((g) => g && !g.synced);
}

function stop(group) {
  // Stops every clip, or with a group name ('clips', 'body', 'face') that group's clip only.
  if (group !== undefined && !(group in api.groups)) {
    throw new Error(`no clip group ${JSON.stringify(group)}; groups: ${Object.keys(api.groups).join(', ')}`);
  }
  for (const e of entries.values()) if (group === undefined || e.group === group) e.action.stop();
  for (const g of Object.keys(playingIn)) if (group === undefined || g === group) playingIn[g] = null;
  settle = true;
  markPlaying();
}

function play(name, loop = false, synced = false) {
  // Plays a clip from its start, replacing the clip of its own group only: a body clip and a face
  // clip play together (each on its own action of the one mixer; they animate different nodes).
  // synced: the action is paused at 0, its time set from the audio (followAudio).
  const e = entry(name);
  stop(e.group);
  e.action.reset();
  e.action.setLoop(loop ? THREE.LoopRepeat : THREE.LoopOnce, Infinity);
  e.action.clampWhenFinished = false;
  e.action.play();
  e.action.paused = !!synced;
  playingIn[e.group] = { name, loop: !!loop, synced: !!synced };
  const k = startOrder.indexOf(e.group);
  if (k >= 0) startOrder.splice(k, 1);
  startOrder.push(e.group);
  markPlaying();
}

function setTime(t) {
  // Puts every playing clip at time t (seconds, clamped to each clip's length) and applies the
  // pose now: the clips of all groups at one moment, as the test hook reads them.
  const time = Math.max(0, Number(t) || 0);
  for (const g of Object.values(playingIn)) {
    if (!g) continue;
    const e = entries.get(g.name);
    e.action.time = g.loop ? time % Math.max(e.clip.duration, 1e-9) : Math.min(time, e.clip.duration);
  }
  renderNow();
}

function advance(dt) {
  // Runs the mixer forward by dt seconds (every playing clip), applies the limits and renders.
  if (mixer) mixer.update(Math.max(0, Number(dt) || 0));
  renderNow();
}

function setPose(name, w, render = true) {
  const e = entry(name);
  const weight = Math.min(1, Math.max(0, Number(w) || 0));
  e.pose.setEffectiveWeight(weight);
  api.poses[name] = weight;
  if (e.slider) {
    e.slider.value = String(weight);
    e.out.value = weight.toFixed(2);
  }
  if (render) renderNow();
  return weight;
}

function morph(name) {
  const m = morphs.get(name);
  if (!m) throw new Error(`no morph target named ${JSON.stringify(name)}; targets: ${api.morphs.join(', ')}`);
  return m;
}

function setMorph(name, w, render = true) {
  // Sets the target's influence on every mesh (primitive) that has it; weights are clamped to [0, 1].
  const m = morph(name);
  const weight = Math.min(1, Math.max(0, Number(w) || 0));
  for (const [mesh, index] of m.targets) mesh.morphTargetInfluences[index] = weight;
  api.morphWeights[name] = weight;
  if (m.slider) {
    m.slider.value = String(weight);
    m.out.value = weight.toFixed(2);
  }
  if (render) renderNow();
  return weight;
}

function resetPose() {
  stop();
  for (const name of entries.keys()) setPose(name, 0, false);
  for (const name of morphs.keys()) setMorph(name, 0, false);
  renderNow();
}

function playTime(name) {
  // The time of a playing clip (default: api.playing), else null.
  const which = name === undefined ? api.playing : name;
  const e = which && entries.get(which);
  const g = e && playingIn[e.group];
  return g && g.name === which ? e.action.time : null;
}

function sliderRow(parent, name) {
  const e = entries.get(name);
  const label = document.createElement('label');
  const span = document.createElement('span');
  span.textContent = name;
  span.title = `${name}: apex at ${e.apex.toFixed(2)} s`;
  const input = document.createElement('input');
  Object.assign(input, { type: 'range', min: '0', max: '1', step: '0.01', value: '0' });
  input.dataset.clip = name;
  input.setAttribute('aria-label', `${name} weight`);
  const out = document.createElement('output');
  out.value = '0.00';
  input.addEventListener('input', () => setPose(name, parseFloat(input.value)));
  label.append(span, input, out);
  parent.appendChild(label);
  e.slider = input;
  e.out = out;
  api.sliders.push(name);
}

function clipRow(name) {
  const e = entries.get(name);
  const li = document.createElement('li');
  li.dataset.clip = name;
  const span = document.createElement('span');
  span.className = 'name';
  span.textContent = name;
  const dur = document.createElement('span');
  dur.className = 'dur';
  dur.textContent = `${e.clip.duration.toFixed(1)} s`;
  const once = document.createElement('button');
  once.type = 'button';
  once.textContent = '▶ once';
  once.title = `play ${name} once`;
  once.addEventListener('click', () => play(name, false));
  const loop = document.createElement('button');
  loop.type = 'button';
  loop.textContent = '⟳ loop';
  loop.title = `loop ${name}`;
  loop.addEventListener('click', () => {
    const g = playingIn[e.group];
    if (g && g.name === name && g.loop) stop(e.group);
    else play(name, true);
  });
  e.buttons = { once, loop };
  li.append(span, dur, once, loop);
  $(e.group === 'body' ? 'body-clips' : 'clips').appendChild(li);
}

function trackNodes(clip) {
  // Names of the nodes a clip animates.
  return new Set(clip.tracks.map((tr) => THREE.PropertyBinding.parseTrackName(tr.name).nodeName));
}

function groupClips(animations) {
  // Clip groups: a character rigged by facebones (some clip animates a bone named facebones_…) has
  // "face" clips (those facebones wrote: every face clip animates its facebones_ bones, and only
  // face bones) and "body" clips (the input's own animations, which animate no facebones_ bone);
  // one clip of each group plays at a time, so a body clip and an emotion play together. Any other
  // GLB (a head rig from facebones, whose clips are all face clips) has one group, "clips", played
  // one at a time as before. Returns clip -> group and sets api.groups (group -> clip names).
  const face = new Set(animations.filter((c) => [...trackNodes(c)].some((n) => n.startsWith(FACE_PREFIX))));
  const character = face.size > 0 && face.size < animations.length;
  const groupOf = new Map(animations.map((c) => [c, character ? (face.has(c) ? 'face' : 'body') : 'clips']));
  api.groups = character ? { body: [], face: [] } : { clips: [] };
  for (const g of Object.keys(api.groups)) playingIn[g] = null;
  return groupOf;
}

function recordRest(gltf) {
  // The loaded (rest) local transform of every named node, before any clip is applied, by its glTF
  // name (GLTFLoader drops '.', ':', '/', '[', ']' from names: "UpperArm.L" is object "UpperArmL")
  // and by its three.js name.
  const defs = (gltf.parser && gltf.parser.json && gltf.parser.json.nodes) || [];
  root.traverse((o) => {
    const a = gltf.parser && gltf.parser.associations && gltf.parser.associations.get(o);
    const def = a && a.nodes !== undefined ? defs[a.nodes] : null;
    const names = [o.name, def && def.name].filter(Boolean);
    for (const name of names) {
      if (!objectByName.has(name)) objectByName.set(name, o);
      if (!restStates.has(name)) {
        restStates.set(name, { position: o.position.toArray(), quaternion: o.quaternion.toArray(), scale: o.scale.toArray() });
      }
    }
    if (def && def.name) gltfNames.set(o.name, def.name);
  });
}

function nodeState(name) {
  // A node's current local transform {position, quaternion [x, y, z, w], scale}, or null; name: the
  // glTF node's name or the three.js object's.
  const o = objectByName.get(name) || (root && root.getObjectByName(name));
  return o ? { position: o.position.toArray(), quaternion: o.quaternion.toArray(), scale: o.scale.toArray() } : null;
}

function clipNodes(name) {
  // The glTF names of the nodes a clip animates.
  return [...trackNodes(entry(name).clip)].map((n) => gltfNames.get(n) || n);
}

function buildClips(animations) {
  mixer = new THREE.AnimationMixer(root);
  mixer.addEventListener('finished', (ev) => {
    ev.action.stop();
    const e = [...entries.values()].find((x) => x.action === ev.action);
    if (e && playingIn[e.group] && entries.get(playingIn[e.group].name) === e) playingIn[e.group] = null;
    settle = true;
    markPlaying();
  });
  const groupOf = groupClips(animations);
  for (const clip of animations) {
    if (entries.has(clip.name)) {
      report(`duplicate clip name ${clip.name}; only the first is shown`);
      continue;
    }
    const { time, peaks } = apexOf(clip);
    const additive = THREE.AnimationUtils.makeClipAdditive(clip.clone(), 0, restClip(clip));
    additive.name = `${clip.name}__pose`;
    const pose = mixer.clipAction(additive, root, THREE.AdditiveAnimationBlendMode);
    pose.setLoop(THREE.LoopRepeat, Infinity);
    pose.setEffectiveWeight(0);
    pose.play();
    pose.paused = true;
    pose.time = time;
    const action = mixer.clipAction(clip, root);
    const group = groupOf.get(clip);
    entries.set(clip.name, { clip, action, pose, apex: time, peaks, group, slider: null, out: null, buttons: {} });
    api.clips.push(clip.name);
    api.groups[group].push(clip.name);
    api.apex[clip.name] = time;
    api.poses[clip.name] = 0;
  }
  for (const name of api.clips) clipRow(name);
  // with body clips, the pose sliders are the face clips' (a body clip is played, not posed)
  const posable = api.clips.filter((n) => entries.get(n).group !== 'body');
  const emotions = EMOTIONS.filter((n) => posable.includes(n));
  const aus = posable
    .filter(isAU)
    .sort((a, b) => (parseFloat(a.slice(2)) || 0) - (parseFloat(b.slice(2)) || 0) || a.localeCompare(b));
  const others = posable.filter((n) => !EMOTIONS.includes(n) && !isAU(n) && entries.get(n).peaks === 1);
  for (const n of emotions) sliderRow($('emotions'), n);
  for (const n of aus) sliderRow($('aus'), n);
  for (const n of others) sliderRow($('others'), n);
  const character = 'body' in api.groups;
  $('body-section').hidden = !character;
  $('clips-title').textContent = character ? 'Face clips' : 'Clips';
  $('clips-hint').textContent = character ? 'facebones; play with a body clip' : '';
  $('clips-section').hidden = api.clips.length === 0;
  $('emotions-section').hidden = emotions.length === 0;
  $('aus-section').hidden = aus.length === 0;
  $('others-section').hidden = others.length === 0;
}

function poseClip(name, pose) {
  // A two-key clip rest (t = 0) → pose (t = 1) from {bone name: {q: [x, y, z, w], p: [x, y, z]}}
  // (local rotation, local translation), blended additively like the clip sliders.
  const tracks = [];
  for (const [bone, { q, p }] of Object.entries(pose)) {
    const node = root.getObjectByName(bone);
    if (!node) continue;
    const r = node.position.toArray();
    tracks.push(new THREE.QuaternionKeyframeTrack(`${node.name}.quaternion`, [0, 1], [0, 0, 0, 1, ...q]));
    tracks.push(new THREE.VectorKeyframeTrack(`${node.name}.position`, [0, 1], [...r, ...p]));
  }
  return tracks.length ? new THREE.AnimationClip(name, 1, tracks) : null;
}

function addPoseSlider(parent, name, pose) {
  if (entries.has(name)) return false;
  const clip = poseClip(name, pose);
  if (!clip) return false;
  const rest = new THREE.AnimationClip(`${name}__rest`, 0, clip.tracks.map((t) => new t.constructor(t.name, [0], t.values.slice(0, t.getValueSize()))));
  const additive = THREE.AnimationUtils.makeClipAdditive(clip.clone(), 0, rest);
  const action = mixer.clipAction(additive, root, THREE.AdditiveAnimationBlendMode);
  action.setLoop(THREE.LoopRepeat, Infinity);
  action.setEffectiveWeight(0);
  action.play();
  action.paused = true;
  action.time = 1;
  entries.set(name, { clip, action: { stop() {}, reset() {} }, pose: action, apex: 1, peaks: 1, slider: null, out: null, buttons: {}, made: true });
  api.poses[name] = 0;
  api.apex[name] = 1;
  sliderRow(parent, name);
  api.poseSliders.push(name);
  return true;
}

function trackValues(clip, t) {
  // {bone: {q, p}} of a clip at key time t (its apex), from its quaternion and position tracks.
  const out = {};
  for (const tr of clip.tracks) {
    const parsed = THREE.PropertyBinding.parseTrackName(tr.name);
    const n = tr.getValueSize();
    let k = 0;
    while (k < tr.times.length - 1 && Math.abs(tr.times[k] - t) > 1e-6) k++;
    const v = Array.from(tr.values.slice(k * n, k * n + n));
    const node = root.getObjectByName(parsed.nodeName);
    if (!node) continue;
    const o = out[node.name] || (out[node.name] = { q: [0, 0, 0, 1], p: node.position.toArray() });
    if (parsed.propertyName === 'quaternion') o.q = v;
    if (parsed.propertyName === 'position') o.p = v;
  }
  return out;
}

function buildPoseSliders(userData) {
  // Mirrored halves of every bilateral AU clip (AU12_L / AU12_R: that side's bones fully, mid-line
  // bones half; the two add up to AU12) and, with the ARKit or viseme poses in the extras, one
  // slider per shape posing the bones (rotation vector and offset per joint).
  api.poseSliders = [];
  const aus = api.clips.filter((n) => /^AU\d\d$/.test(n) && entries.get(n).peaks === 1);
  for (const name of aus) {
    const e = entries.get(name);
    const apex = trackValues(e.clip, e.apex);
    const moving = Object.keys(apex).filter((b) => {
      const node = root.getObjectByName(b);
      const { q, p } = apex[b];
      const dp = node ? Math.hypot(p[0] - node.position.x, p[1] - node.position.y, p[2] - node.position.z) : 0;
      return Math.abs(q[3]) < 1 - 1e-12 || dp > 0;
    });
    if (!moving.some((b) => /_L$/.test(b))) continue;
    for (const [side, other] of [['L', 'R'], ['R', 'L']]) {
      const half = {};
      for (const b of moving) {
        if (b.endsWith(`_${other}`)) continue;
        const { q, p } = apex[b];
        if (b.endsWith(`_${side}`)) half[b] = { q, p };
        else {
          const node = root.getObjectByName(b);
          const hq = new THREE.Quaternion().slerp(new THREE.Quaternion().fromArray(q), 0.5);
          const r = node.position.toArray();
          half[b] = { q: hq.toArray(), p: p.map((x, k) => r[k] + 0.5 * (x - r[k])) };
        }
      }
      addPoseSlider($('halves'), `${name}_${side}`, half);
    }
  }
  // The ARKit and the viseme poses of the extras (the same schema): one slider per shape.
  const fb = (userData && userData.facebones) || {};
  const bonePoses = { arkit: [], visemes: [] };
  for (const key of ['arkit', 'visemes']) {
    const set = fb[key];
    if (!set || !Array.isArray(set.names) || !Array.isArray(set.joints)) continue;
    set.names.forEach((shape, k) => {
      const pose = {};
      set.joints.forEach((bone, c) => {
        const rv = set.rotvec[k][c];
        const off = set.offset[k][c];
        if (!rv.some((x) => x !== 0) && !off.some((x) => x !== 0)) return;
        const node = root.getObjectByName(bone);
        if (!node) return;
        const angle = Math.hypot(rv[0], rv[1], rv[2]);
        const q = angle > 0 ? new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(...rv).divideScalar(angle), angle) : new THREE.Quaternion();
        pose[bone] = { q: q.toArray(), p: node.position.toArray().map((x, i) => x + off[i]) };
      });
      if (Object.keys(pose).length && addPoseSlider($(key), shape, pose)) bonePoses[key].push(shape);
    });
  }
  api.visemeSliders = bonePoses.visemes;
  $('halves-section').hidden = !api.poseSliders.some((n) => /^AU\d\d_[LR]$/.test(n));
  $('arkit-section').hidden = !bonePoses.arkit.length;
  $('visemes-section').hidden = !bonePoses.visemes.length;
}

function morphRow(parent, name) {
  const m = morphs.get(name);
  const label = document.createElement('label');
  const span = document.createElement('span');
  span.textContent = name;
  span.title = `morph target ${name}`;
  const input = document.createElement('input');
  Object.assign(input, { type: 'range', min: '0', max: '1', step: '0.01', value: '0' });
  input.dataset.morph = name;
  input.setAttribute('aria-label', `${name} weight`);
  const out = document.createElement('output');
  out.value = '0.00';
  input.addEventListener('input', () => setMorph(name, parseFloat(input.value)));
  label.append(span, input, out);
  parent.appendChild(label);
  m.slider = input;
  m.out = out;
}

function buildMorphs(meshes) {
  // One slider per target name (mesh.extras.targetNames, read by GLTFLoader into
  // morphTargetDictionary), in target order; a name drives that target on every primitive.
  morphMeshes = meshes.filter((o) => o.morphTargetDictionary && o.morphTargetInfluences);
  for (const mesh of morphMeshes) {
    const names = Object.entries(mesh.morphTargetDictionary).sort((a, b) => a[1] - b[1]);
    for (const [name, index] of names) {
      if (!morphs.has(name)) morphs.set(name, { targets: [], slider: null, out: null });
      morphs.get(name).targets.push([mesh, index]);
    }
  }
  for (const name of morphs.keys()) {
    api.morphs.push(name);
    api.morphWeights[name] = 0;
    morphRow($('morphs'), name);
  }
  $('morphs-section').hidden = morphs.size === 0;
}

function morphDictionaries() {
  return morphMeshes.map((o) =>
    Object.entries(o.morphTargetDictionary)
      .sort((a, b) => a[1] - b[1])
      .map(([name]) => name),
  );
}

// ------------------------------------------------------------------ framing
function boneWorld(bones, name) {
  const b = bones.find((x) => x.name === name);
  return b ? b.getWorldPosition(new THREE.Vector3()) : null;
}

function meanOf(bones) {
  const c = new THREE.Vector3();
  for (const b of bones) c.add(b.getWorldPosition(new THREE.Vector3()));
  return bones.length ? c.divideScalar(bones.length) : null;
}

function faceNormal(bones) {
  // Smallest principal axis of the facial bones (they spread over the face's width and height).
  const pts = bones.map((b) => b.getWorldPosition(new THREE.Vector3()));
  const c = meanOf(bones);
  const C = [0, 0, 0, 0, 0, 0, 0, 0, 0];
  for (const p of pts) {
    const d = [p.x - c.x, p.y - c.y, p.z - c.z];
    for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++) C[3 * i + j] += d[i] * d[j];
  }
  // inverse power iteration on C + eps I converges to the smallest eigenvector
  const M = new THREE.Matrix3().fromArray(C).transpose();
  const tr = C[0] + C[4] + C[8];
  M.elements[0] += 1e-9 * tr; M.elements[4] += 1e-9 * tr; M.elements[8] += 1e-9 * tr;
  if (Math.abs(M.determinant()) < 1e-30) return null;
  const inv = M.clone().invert();
  let v = new THREE.Vector3(0.31, 0.42, 0.85);
  for (let k = 0; k < 60; k++) v = v.applyMatrix3(inv).normalize();
  return v;
}

function headFrame(bones, center) {
  // forward: normal of the facial bones' spread, pointing away from the head joint;
  // up: neck → head made perpendicular to forward (the neck line lies in the mid-plane), else
  // forward × left with left = mean of the *_L bones − mean of the *_R bones (x left, y up, z forward).
  // Without facial bones: up = neck → head, forward = head → eyes; finally +Y / +Z.
  const neck = boneWorld(bones, 'neck');
  const head = boneWorld(bones, 'head');
  const face = bones.filter((b) => /^face_/.test(b.name));
  const Ls = bones.filter((b) => /_L$/.test(b.name));
  const Rs = bones.filter((b) => /_R$/.test(b.name));
  let neckUp = null;
  if (neck && head && head.distanceTo(neck) > 1e-9) neckUp = head.clone().sub(neck).normalize();
  const c = meanOf(face.length ? face : bones.filter((b) => /^eye_/.test(b.name)));
  const fwd = face.length >= 4 ? faceNormal(face) : null;
  if (fwd) {
    if (fwd.dot(c.clone().sub(head || center)) < 0) fwd.negate();
    let up = null;
    if (neckUp && Math.abs(neckUp.dot(fwd)) < 0.9) up = neckUp.clone().addScaledVector(fwd, -neckUp.dot(fwd));
    else if (Ls.length && Rs.length) up = new THREE.Vector3().crossVectors(fwd, meanOf(Ls).sub(meanOf(Rs)));
    if (up && up.length() > 1e-9) return { up: up.normalize(), forward: fwd };
  }
  const up = neckUp || new THREE.Vector3(0, 1, 0);
  let forward = new THREE.Vector3(0, 0, 1);
  if (c) {
    const f = c.clone().sub(head || center);
    f.addScaledVector(up, -f.dot(up));
    if (f.length() > 1e-9) forward = f.normalize();
  }
  if (Math.abs(forward.dot(up)) > 0.99) forward = new THREE.Vector3(1, 0, 0).cross(up).normalize();
  return { up, forward };
}

function storedFrame(userData) {
  // The head frame facebones found, as written to the GLB (scene extras: facebones.frame).
  const fr = userData && userData.facebones && userData.facebones.frame;
  if (!fr || !Array.isArray(fr.y_up) || !Array.isArray(fr.z_forward)) return null;
  const up = new THREE.Vector3().fromArray(fr.y_up.map(Number));
  const forward = new THREE.Vector3().fromArray(fr.z_forward.map(Number));
  if (!(up.length() > 1e-9) || !(forward.length() > 1e-9)) return null;
  up.normalize();
  forward.addScaledVector(up, -forward.dot(up));
  if (!(forward.length() > 1e-6)) return null;
  return { up, forward: forward.normalize() };
}

function headBone(faceBones) {
  // The bone most face bones hang from (the character's head bone; lids hang from the eyes).
  const count = new Map();
  for (const b of faceBones) if (b.parent) count.set(b.parent, (count.get(b.parent) || 0) + 1);
  let best = null;
  for (const [bone, n] of count) if (!best || n > count.get(best)) best = bone;
  return best;
}

function characterFrame(faceBones) {
  // A character (its face bones are facebones_…): glTF's +Y up; forward = from the head bone to the
  // mean of the face bones (they sit in front of it), made level; else +Z.
  const up = new THREE.Vector3(0, 1, 0);
  const head = headBone(faceBones);
  const f = meanOf(faceBones).sub(head ? head.getWorldPosition(new THREE.Vector3()) : new THREE.Vector3());
  f.addScaledVector(up, -f.dot(up));
  const forward = f.length() > 1e-9 ? f.normalize() : new THREE.Vector3(0, 0, 1);
  return { up, forward };
}

function faceSphere(faceBones, frame) {
  // The head of a character as a sphere around its face bones and the bone they hang from.
  const pts = faceBones.map((b) => b.getWorldPosition(new THREE.Vector3()));
  const head = headBone(faceBones);
  if (head) pts.push(head.getWorldPosition(new THREE.Vector3()));
  const center = pts.reduce((a, p) => a.add(p), new THREE.Vector3()).divideScalar(pts.length);
  const r = Math.max(...pts.map((p) => p.distanceTo(center)), 1e-6);
  return { up: frame.up, forward: frame.forward, center, radius: FACE_MARGIN * r };
}

let home = null;
let faceBones = []; // a character's facebones_ bones, for the "face" button
function frameFace() {
  // Frames a character's head where it is now (a body clip may have moved it); a head rig: the
  // whole view (frameView).
  if (root) root.updateMatrixWorld(true);
  frameView(faceBones.length ? faceSphere(faceBones, home) : home);
}

function frameView(view = home) {
  if (!view) return;
  const { center, radius, up, forward } = view;
  const dist = (radius / Math.sin(THREE.MathUtils.degToRad(camera.fov / 2))) * 1.02;
  camera.up.copy(up);
  camera.position.copy(center).addScaledVector(forward, dist);
  camera.near = dist / 100;
  camera.far = dist * 100;
  camera.updateProjectionMatrix();
  camera.lookAt(center);
  if (!controls) {
    controls = new OrbitControls(camera, renderer.domElement); // reads camera.up now
    controls.enableDamping = false;
    controls.addEventListener('change', invalidate);
  }
  controls.target.copy(center);
  controls.update();
  dirty = true;
}

// ------------------------------------------------------------------ test helpers
function capture() {
  // Renders now and returns the frame: {width, height, data (RGBA, top row first)}.
  renderNow();
  const gl = renderer.getContext();
  const w = gl.drawingBufferWidth;
  const h = gl.drawingBufferHeight;
  const raw = new Uint8Array(w * h * 4);
  gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, raw);
  const data = new Uint8Array(w * h * 4);
  for (let y = 0; y < h; y++) data.set(raw.subarray((h - 1 - y) * w * 4, (h - y) * w * 4), y * w * 4);
  return { width: w, height: h, data };
}

function regions() {
  // Screen rectangles in drawing-buffer pixels (origin top left) for image comparisons:
  // mouth = the projected mouth landmarks (corners, mid-line lip edges) stored by facebones, else the
  // lower-face bones (children of the jaw, at rest), with a margin; else the lower-centre third.
  const w = renderer.getContext().drawingBufferWidth;
  const h = renderer.getContext().drawingBufferHeight;
  const third = (row) => ({ x: Math.round(w / 3), y: Math.round((row * h) / 3), w: Math.round(w / 3), h: Math.round(h / 3) });
  let mouth = { ...third(2), source: 'lower-centre third of the canvas' };
  const pts = mouthPoints.length >= 3 ? mouthPoints : jawPoints;
  const what = mouthPoints.length >= 3 ? `${pts.length} mouth landmarks` : `rest positions of ${pts.length} jaw-child bones`;
  if (pts.length) {
    camera.updateMatrixWorld();
    let x0 = Infinity;
    let y0 = Infinity;
    let x1 = -Infinity;
    let y1 = -Infinity;
    for (const p of pts) {
      const q = p.clone().project(camera);
      const x = ((q.x + 1) / 2) * w;
      const y = ((1 - q.y) / 2) * h;
      x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
    }
    const pad = Math.max(12, 0.3 * Math.max(x1 - x0, y1 - y0));
    x0 = Math.max(0, Math.floor(x0 - pad)); y0 = Math.max(0, Math.floor(y0 - pad));
    x1 = Math.min(w, Math.ceil(x1 + pad)); y1 = Math.min(h, Math.ceil(y1 + pad));
    if (x1 - x0 >= 4 && y1 - y0 >= 4) {
      mouth = { x: x0, y: y0, w: x1 - x0, h: y1 - y0, source: `projected ${what}` };
    }
  }
  return { width: w, height: h, mouth, top: { ...third(0), source: 'upper-centre third of the canvas' } };
}

Object.assign(api, {
  play,
  stop,
  setPose,
  setMorph,
  morphDictionaries,
  resetPose,
  playTime,
  setTime,
  advance,
  nodeState,
  restState: (name) => restStates.get(name) || null,
  clipNodes,
  frameFace,
  renderNow,
  capture,
  regions,
  frameView,
  setLimits,
  boneStates,
  showBones(on) {
    if (helper) helper.visible = !!on;
    $('show-bones').checked = !!on;
    renderNow();
  },
});

$('show-bones').addEventListener('change', (ev) => api.showBones(ev.target.checked));
$('reset').addEventListener('click', resetPose);
$('frame').addEventListener('click', () => frameView());
$('frame-face').addEventListener('click', frameFace);

// ------------------------------------------------------------------ load
// The page's settings (the recording and the clip it drives), then the rig.
const config = await fetch('/view.json', { cache: 'no-store' })
  .then((r) => (r.ok ? r.json() : null))
  .catch(() => null);
new GLTFLoader().load(
  '/rig.glb',
  (gltf) => {
    try {
      root = gltf.scene;
      scene.add(root);
      recordRest(gltf);
      // A character has several skinned meshes (and skins): the bones of all of them, once each.
      const boneSet = new Set();
      let vertices = 0;
      const meshes = [];
      root.traverse((o) => {
        if (o.isMesh) {
          meshes.push(o);
          vertices += o.geometry.attributes.position.count;
          o.frustumCulled = false; // skinned: the bind-pose bounds are not the posed ones
          for (const m of [].concat(o.material)) m.side = THREE.DoubleSide; // open shells (eye holes, necks)
          if (o.isSkinnedMesh) for (const b of o.skeleton.bones) boneSet.add(b);
        }
      });
      const bones = [...boneSet];
      helper = new THREE.SkeletonHelper(root);
      helper.visible = $('show-bones').checked;
      scene.add(helper);
      root.updateMatrixWorld(true);
      const box = new THREE.Box3().setFromObject(root);
      const center = box.getCenter(new THREE.Vector3());
      const radius = Math.max(box.getBoundingSphere(new THREE.Sphere()).radius, 1e-6);
      faceBones = bones.filter((b) => b.name.startsWith(FACE_PREFIX));
      const frame = storedFrame(gltf.scene.userData) || (faceBones.length ? characterFrame(faceBones) : headFrame(bones, center));
      home = { center, radius, ...frame };
      const jaw = bones.find((b) => b.name === 'jaw');
      jawPoints = jaw ? jaw.children.filter((c) => c.isBone).map((c) => c.getWorldPosition(new THREE.Vector3())) : [];
      const lm = ((gltf.scene.userData.facebones || {}).landmarks || {}).points || {};
      mouthPoints = ['mouth_L', 'mouth_R', 'lip_upper', 'lip_lower']
        .map((k) => lm[k])
        .filter((p) => Array.isArray(p) && p.length === 3)
        .map((p) => new THREE.Vector3().fromArray(p.map(Number)));
      frameView();
      collectLimits(bones);
      buildClips(gltf.animations || []);
      buildPoseSliders(gltf.scene.userData);
      buildMorphs(meshes);
      setupAudio(config);
      $('frame-face').hidden = faceBones.length === 0;
      const info = (gltf.scene.userData && gltf.scene.userData.facebones) || {};
      const groups = api.groups.body ? ` (${api.groups.body.length} body, ${api.groups.face.length} face)` : '';
      $('status').textContent =
        `${vertices} vertices, ${bones.length} bones, ${api.clips.length} clips${groups}` +
        (morphs.size ? `, ${morphs.size} shapes` : '') +
        (limited.length ? `, ${limited.length} limited bones` : '') +
        (info.version ? ` (facebones ${info.version})` : '');
      renderNow();
      api.ready = true;
      document.body.dataset.ready = 'true';
    } catch (err) {
      api.failed = true;
      report(`setting up the rig failed: ${err.message}`);
      console.error(err);
    }
  },
  undefined,
  (err) => {
    api.failed = true;
    $('status').textContent = 'could not load /rig.glb';
    report(`loading /rig.glb failed: ${(err && err.message) || err}`);
    console.error('facebones viewer:', err);
  },
);
