// StyleG1 viewer: the G1 and its reference ghost from /scene.json (a bag) or /live.json (the running graph).
import * as THREE from 'three';
import { STLLoader } from '/static/STLLoader.js';

const params = new URLSearchParams(location.search);
const scene = await (await fetch('/scene.json')).json();
const live = scene.mode === 'live';

const view = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setClearColor(0x1e2230);
view.appendChild(renderer.domElement);
const world = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(40, 1, 0.05, 200);
camera.up.set(0, 0, 1);  // REP-103: z up
world.add(new THREE.HemisphereLight(0xdde6ff, 0x303440, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 2.2);
sun.position.set(2, -3, 5);
world.add(sun);
const floor = new THREE.Mesh(new THREE.PlaneGeometry(40, 40),
                             new THREE.MeshStandardMaterial({ color: 0x2b3142, roughness: 0.95 }));
world.add(floor);  // PlaneGeometry lies in x-y: the floor at z = 0
const grid = new THREE.GridHelper(20, 40, 0x8a93a8, 0x4a5166);
grid.rotation.x = Math.PI / 2;  // GridHelper lies in x-z: turn it into the x-y plane
grid.position.z = 0.002;
world.add(grid);

// one group per link, the link's meshes inside at their local poses
const loader = new STLLoader();
const geometries = new Map();
async function geometry(file) {
  if (!geometries.has(file)) geometries.set(file, loader.loadAsync('/mesh/' + file));
  return geometries.get(file);
}
const ghostMaterial = new THREE.MeshStandardMaterial({ color: 0x59bfff, transparent: true, opacity: 0.38,
                                                       depthWrite: false, roughness: 0.6 });
async function buildRobot(ghost) {
  const groups = [];
  for (const link of scene.links) {
    const g = new THREE.Group();
    for (const v of link.visuals) {
      const mat = ghost ? ghostMaterial : new THREE.MeshStandardMaterial({
        color: new THREE.Color(v.rgba[0], v.rgba[1], v.rgba[2]), roughness: 0.55, metalness: 0.1 });
      const mesh = new THREE.Mesh(await geometry(v.mesh), mat);
      mesh.position.set(...v.xyz);
      const [w, x, y, z] = v.quat_wxyz;
      mesh.quaternion.set(x, y, z, w);
      g.add(mesh);
    }
    world.add(g);
    groups.push(g);
  }
  return groups;
}
const robot = await buildRobot(false);
const ghost = await buildRobot(true);

function place(groups, poses) {
  const show = !!poses;
  groups.forEach((g, i) => {
    g.visible = show;
    if (!show) return;
    const [x, y, z, qw, qx, qy, qz] = poses[i];
    g.position.set(x, y, z);
    g.quaternion.set(qx, qy, qz, qw);
  });
}

function follow(poses) {
  if (!poses) return;
  const [x, y] = poses[0];
  const target = new THREE.Vector3(x, y, 0.65);
  camera.position.set(x + 2.6, y - 2.2, 1.5);
  camera.lookAt(target);
}

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

// ---- the error trace and the time slider
const plot = document.getElementById('plot');
const slider = document.getElementById('slider');
const timeLabel = document.getElementById('time');
function drawPlot(k) {
  const ctx = plot.getContext('2d');
  plot.width = plot.clientWidth; plot.height = plot.clientHeight;
  ctx.fillStyle = '#151823'; ctx.fillRect(0, 0, plot.width, plot.height);
  const err = scene.error || [];
  const vals = err.filter(e => e !== null);
  if (!vals.length) return;
  const top = Math.max(...vals) * 1.1 || 1, n = err.length;
  ctx.strokeStyle = '#ffb454'; ctx.lineWidth = 1.5; ctx.beginPath();
  err.forEach((e, i) => { if (e === null) return; const px = i / (n - 1) * plot.width, py = plot.height - e / top * (plot.height - 14);
                          i ? ctx.lineTo(px, py) : ctx.moveTo(px, py); });
  ctx.stroke();
  ctx.fillStyle = '#e8eaf0'; ctx.fillText(`tracking error (max ${top.toFixed(3)} rad)`, 8, 12);
  if (k !== undefined) { ctx.strokeStyle = '#ffffff'; ctx.beginPath(); const px = k / (n - 1) * plot.width;
                         ctx.moveTo(px, 0); ctx.lineTo(px, plot.height); ctx.stroke(); }
}

function showFrame(k) {
  place(robot, scene.robot[k]);
  place(ghost, scene.ghost ? scene.ghost[k] : null);
  follow(scene.robot[k]);
  const e = scene.error ? scene.error[k] : null;
  timeLabel.textContent = `t ${scene.t[k].toFixed(2)} s` + (e !== null && e !== undefined ? `   error ${e.toFixed(3)}` : '');
  drawPlot(k);
  renderer.render(world, camera);
}

const title = document.getElementById('title');
if (!live) {
  title.textContent = scene.title;
  slider.max = String(scene.robot.length - 1);
  let k = Math.min(Number(params.get('frame') || 0), scene.robot.length - 1);
  slider.value = String(k);
  slider.addEventListener('input', () => showFrame(Number(slider.value)));
  let timer = null;
  document.getElementById('play').addEventListener('click', (ev) => {
    if (timer) { clearInterval(timer); timer = null; ev.target.textContent = 'play'; return; }
    ev.target.textContent = 'pause';
    timer = setInterval(() => { k = (Number(slider.value) + 1) % scene.robot.length; slider.value = String(k); showFrame(k); }, 20);
  });
  showFrame(k);
} else {
  title.textContent = 'live: /tf and /tracker/status of the running graph';
  slider.disabled = true;
  const trace = [];
  async function poll() {
    const s = await (await fetch('/live.json')).json();
    place(robot, s.robot);
    place(ghost, s.ghost);
    follow(s.robot);
    if (s.status && s.status.tracking_error !== undefined) { trace.push(s.status.tracking_error); if (trace.length > 500) trace.shift(); }
    scene.error = trace;
    timeLabel.textContent = s.status && s.status.t !== undefined ? `t ${s.status.t.toFixed(2)} s` : 'waiting for /tf';
    drawPlot();
    renderer.render(world, camera);
    setTimeout(poll, 100);
  }
  poll();
}
// draw every animation frame (a browser composites a WebGL canvas on its next frame; a one-off draw can be
// missing from a headless screenshot)
renderer.setAnimationLoop(() => renderer.render(world, camera));
window.viewerReady = true;
document.body.dataset.ready = 'true';
