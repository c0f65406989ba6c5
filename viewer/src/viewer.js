// The browser viewer of a neuroanimator animation: the .glb that `neuroanimator emulate --gltf`,
// `demo --gltf` or `control --gltf` writes (the physical model beside its emulation, the goal
// markers in each view), played with orbit, pause, scrub and speed controls. The page that
// `neuroanimator view` writes carries the file inline, base64, in #neuroanimator-data.
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";

const SPEEDS = [0.25, 0.5, 1, 2, 4];

function bytesOf(base64) {
  const text = atob(base64);
  const bytes = new Uint8Array(text.length);
  for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
  return bytes.buffer;
}

// The model's z-up world (MuJoCo, the dolphin) in three.js's y-up one, as the file's root node turns it.
function yUp([x, y, z]) {
  return new THREE.Vector3(x, z, -y);
}

function status(text, isError = false) {
  const element = document.getElementById("status");
  element.textContent = text;
  element.classList.toggle("error", isError);
}

function start() {
  const data = JSON.parse(document.getElementById("neuroanimator-data").textContent);
  const canvas = document.getElementById("view");
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xe4e9ef);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8f99, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 2.0);
  sun.position.set(3, 8, 5);
  scene.add(sun);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.02, 5000);
  const controls = new OrbitControls(camera, canvas);
  controls.enableDamping = true;

  const play = document.getElementById("play");
  const scrub = document.getElementById("time");
  const speed = document.getElementById("speed");
  const follow = document.getElementById("follow");
  const clock = document.getElementById("clock");
  for (const s of SPEEDS) speed.add(new Option(`${s}×`, String(s), s === 1, s === 1));

  const state = { playing: true, time: 0, duration: 0, mixer: null, followed: null, lastFollow: null };
  window.neuroanimator = state; // for tests and the console

  function resize() {
    const { clientWidth: w, clientHeight: h } = canvas;
    if (canvas.width !== Math.floor(w * renderer.getPixelRatio()) || canvas.height !== Math.floor(h * renderer.getPixelRatio())) {
      renderer.setSize(w, h, false);
      camera.aspect = w / Math.max(h, 1);
      camera.updateProjectionMatrix();
    }
  }

  function frame(meta) {
    const low = yUp(meta.bounds.min), high = yUp(meta.bounds.max);
    const box = new THREE.Box3().setFromPoints([low, high]);
    const centre = box.getCenter(new THREE.Vector3());
    const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 0.5);
    // far enough that the box (its corners seldom all in view at once) fits the height and the width
    const half = Math.tan((camera.fov * Math.PI) / 360);
    const distance = (0.8 * radius) / Math.min(half, half * camera.aspect);
    controls.target.copy(centre);
    camera.position.copy(centre).add(new THREE.Vector3(0.35, 0.55, 1).normalize().multiplyScalar(distance));
    camera.near = distance / 200;
    camera.far = distance * 50;
    camera.updateProjectionMatrix();
    controls.update();
    // Follow the physical body by default when its motion is much larger than the body itself.
    follow.checked = radius > 12;
  }

  function setTime(t) {
    state.time = state.duration > 0 ? ((t % state.duration) + state.duration) % state.duration : 0;
    if (state.mixer) state.mixer.setTime(state.time);
    scrub.value = String(state.time);
    clock.textContent = `${state.time.toFixed(2)} / ${state.duration.toFixed(2)} s`;
  }

  function followBody() {
    if (!state.followed) return;
    const here = state.followed.getWorldPosition(new THREE.Vector3());
    if (follow.checked && state.lastFollow) {
      const shift = here.clone().sub(state.lastFollow);
      camera.position.add(shift);
      controls.target.add(shift);
    }
    state.lastFollow = here;
  }

  play.addEventListener("click", () => {
    state.playing = !state.playing;
    play.textContent = state.playing ? "Pause" : "Play";
  });
  scrub.addEventListener("input", () => {
    state.playing = false;
    play.textContent = "Play";
    setTime(Number(scrub.value));
  });
  window.addEventListener("keydown", (event) => {
    if (event.key === " ") {
      play.click();
      event.preventDefault();
    } else if (event.key === "ArrowRight" || event.key === "ArrowLeft") {
      state.playing = false;
      play.textContent = "Play";
      setTime(state.time + (event.key === "ArrowRight" ? 1 : -1) / (data.meta.fps || 30));
    }
  });

  const loader = new GLTFLoader();
  loader.parse(bytesOf(data.glb), "", async (gltf) => {
    scene.add(gltf.scene);
    const meta = data.meta;
    const clip = gltf.animations[0];
    state.mixer = new THREE.AnimationMixer(gltf.scene);
    if (clip) {
      state.mixer.clipAction(clip).play();
      state.duration = clip.duration;
    }
    scrub.max = String(state.duration);
    scrub.step = String(1 / (meta.fps || 30));
    if (meta.follow_node !== null && meta.follow_node !== undefined) {
      state.followed = await gltf.parser.getDependency("node", meta.follow_node);
    }
    resize();
    frame(meta);
    setTime(0);
    let last = performance.now();
    renderer.setAnimationLoop((now) => {
      const dt = (now - last) / 1000;
      last = now;
      resize();
      if (state.playing) setTime(state.time + dt * Number(speed.value));
      followBody();
      controls.update();
      renderer.render(scene, camera);
      state.frames = (state.frames || 0) + 1;
    });
    status("");
    document.body.dataset.ready = "1";
  }, (error) => {
    status(`cannot read the animation: ${error.message || error}`, true);
    console.error(error);
  });
}

start();
