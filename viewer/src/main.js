// The bvhlab viewer: one run directory's cases in the browser. `window.bvhlab` exposes the
// state for scripted checks (the browser test reads it).
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
import "./style.css";
import { COUNT_COLOURS, rampCss, ramp, scaleOf } from "./colormap.js";
import { loadManifest, loadTable } from "./data.js";
import { PICKED_COLOURS, boxesLayer, cellsLayer, heatLayer, meshLayer, pickedLayer, raysLayer, volumeLayer } from "./layers.js";

const BACKGROUND = 0x16181d;
const LAYERS = [
  ["mesh", "mesh", true], ["volume", "influence volume and window", true], ["others", "other areas on this scene", false], ["heat", "heat map on the window", true],
  ["visibility", "visibility: first-hit depth on the window", false],
  ["cells", "top-level cells", false], ["boxes", "BVH boxes at the depth", true], ["picked", "picked node and children", true],
  ["raysLocal", "rays resolved locally", true], ["raysFallback", "rays that fell back (dashed)", true],
];

const $ = (id) => document.getElementById(id);
const fmt = (v, digits = 3) => (Number.isFinite(v) ? Number(v).toPrecision(digits) : "n/a");

const view = $("view");
const renderer = new THREE.WebGLRenderer({ antialias: true });
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setClearColor(BACKGROUND);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.add(new THREE.HemisphereLight(0xffffff, 0x404048, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
scene.add(sun);
const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 1000);
const controls = new OrbitControls(camera, renderer.domElement);
controls.addEventListener("change", render);

const state = { manifest: null, case: null, bvh: 0, depth: 0, table: null, cells: null, rays: null, picked: 0,
                layers: Object.fromEntries(LAYERS.map(([k, , on]) => [k, on])), objects: {}, meshes: new Map() };

function render() {
  sun.position.copy(camera.position);
  renderer.render(scene, camera);
}

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  render();
}

function setObject(name, object) {
  const old = state.objects[name];
  if (old) {
    scene.remove(old);
    old.traverse((o) => { o.geometry?.dispose(); o.material?.dispose?.(); });
  }
  state.objects[name] = object;
  if (object) {
    object.visible = state.layers[name] ?? true;
    scene.add(object);
  }
}

async function meshFor(sceneName) {
  if (!state.meshes.has(sceneName)) {
    const url = state.manifest.base + state.manifest.scenes[sceneName].mesh;
    state.meshes.set(sceneName, new GLTFLoader().loadAsync(url).then(meshLayer));
  }
  return state.meshes.get(sceneName);
}

// The first view of a case: the scene and every corner of the area's volume in the picture,
// seen three-quarter from the side the rays come from.
function frame(c) {
  const box = new THREE.Box3();
  const [lo, hi] = state.manifest.scenes[c.scene].bounds;
  box.expandByPoint(new THREE.Vector3(...lo)).expandByPoint(new THREE.Vector3(...hi));
  for (const p of c.area.corners) box.expandByPoint(new THREE.Vector3(...p));
  const centre = box.getCenter(new THREE.Vector3());
  const radius = box.getSize(new THREE.Vector3()).length() / 2;
  // The bounding sphere inside the narrower of the two fields of view, with room for the legend.
  const vertical = (camera.fov * Math.PI) / 180;
  const horizontal = 2 * Math.atan(Math.tan(vertical / 2) * camera.aspect);
  const distance = (1.2 * radius) / Math.sin(Math.min(vertical, horizontal) / 2);
  const a = c.area.spec;
  const towards = new THREE.Vector3(...(a.direction ?? [0, 0, -1])).normalize();
  const side = new THREE.Vector3(...(a.up ?? [0, 1, 0])).cross(towards).normalize();
  const up = new THREE.Vector3(...(a.up ?? [0, 1, 0])).normalize();
  // A three-quarter view from the side of the rays, a little behind the window and above.
  const offset = side.multiplyScalar(0.85).addScaledVector(towards, -0.45).addScaledVector(up, 0.45).normalize();
  camera.position.copy(centre).addScaledVector(offset, distance);
  camera.near = radius / 200;
  camera.far = distance + radius * 20;
  camera.updateProjectionMatrix();
  controls.target.copy(centre);
  controls.update();
  return radius;
}

function rayScale() {
  const col = $("ray-cost").value === "all_hits" ? "all_hits_cost" : "closest_cost";
  const values = [];
  for (let r = 0; r < state.rays.rows; r++) values.push(state.rays.get(r, col));
  const heat = state.case.heat[$("ray-cost").value].filter((v) => v !== null);
  return { col, scale: scaleOf(values.concat(heat)) };
}

function boxScale() {
  const by = $("box-colour").value;
  const bvh = state.case.bvhs[state.bvh];
  const [first, last] = [bvh.levels[state.depth], bvh.levels[state.depth + 1]];
  const values = [];
  for (let r = first; r < last; r++) values.push(state.table.get(r, by));
  return { by, scale: scaleOf(values), first, last };
}

function drawBoxes() {
  const { by, scale, first, last } = boxScale();
  setObject("boxes", boxesLayer(state.table, first, last, (r) => ramp(scale.of(state.table.get(r, by)))));
  if (state.picked < first || state.picked >= last) state.picked = first;
  drawPicked();
  legend();
}

function drawPicked() {
  setObject("picked", pickedLayer(state.table, state.picked));
  const t = state.table, r = state.picked;
  const row = (name, k) => (k < 0 ? `<tr><th>${name}</th><td colspan="3">${k === -2 ? "below the written depth" : "leaf"}</td></tr>`
    : `<tr><th>${name}</th><td>${fmt(t.get(k, "p"))}</td><td>${fmt(t.get(k, "cost"))}</td><td>${t.get(k, "triangles")}</td></tr>`);
  $("picked-info").innerHTML = `<p>level ${t.get(r, "depth")}, row ${r}; P: the area's rays, cost: expected below the node</p>
    <table><tr><th></th><th>P</th><th>cost</th><th>triangles</th></tr>${row("node", r)}${row("left", t.get(r, "left"))}${row("right", t.get(r, "right"))}</table>`;
  render();
}

function drawRays() {
  const { col, scale } = rayScale();
  const dash = state.radius / 60;
  setObject("raysLocal", raysLayer(state.rays, col, scale, true));
  const fallback = raysLayer(state.rays, col, scale, false);
  fallback.material.dashSize = dash;
  fallback.material.gapSize = dash;
  setObject("raysFallback", fallback);
  setObject("heat", heatLayer(state.case.area, state.case.heat[$("ray-cost").value], state.case.heat.bins, scale));
  legend();
}

// The area's visibility: each cell ray's first-hit depth (clear where it hits nothing), on the
// face the heat map uses.
function visibilityScale() {
  return scaleOf(state.case.visibility.depth.filter((v) => v !== null));
}

function drawVisibility() {
  const v = state.case.visibility;
  const layer = heatLayer(state.case.area, v.depth, v.bins, visibilityScale());
  layer.userData.count = v.depth.filter((d) => d !== null).length;
  setObject("visibility", layer);
}

function legend() {
  if (!state.rays || !state.table) return;
  const { scale: rs } = rayScale();
  const { by, scale: bs, first, last } = boxScale();
  const bar = (title, s) => `<div class="scale"><span>${title}</span><div class="ramp" style="background:${rampCss()}"></div>
    <span class="ends"><span>${fmt(s.lo)}</span><span>${fmt(s.hi)}</span></span></div>`;
  const cells = COUNT_COLOURS.map((c, i) => `<span class="swatch" style="background:${c}"></span>${i}${i === COUNT_COLOURS.length - 1 ? "+" : ""}`).join(" ");
  const what = { p: "P", cost: "cost below the node", triangles: "triangles" }[by];
  const boxes = state.depth === 0
    ? `<div class="scale">depth 0 is the root alone (${what} ${fmt(state.table.get(first, by))}); move the depth
       slider to colour each level's nodes by ${what}</div>`
    : bar(`boxes at depth ${state.depth} (${last - first}) by ${what}`, bs);
  const [node, left, right] = PICKED_COLOURS;
  $("legend").innerHTML = `<h2>legend</h2>${boxes}
    ${bar(`rays and heat map: ${$("ray-cost").value === "all_hits" ? "all-hits" : "closest-hit"} cost`, rs)}
    ${state.layers.visibility ? bar("visibility: first-hit depth (t), clear where rays hit nothing", visibilityScale()) : ""}
    <div class="scale"><span>cells: areas listed</span><div>${cells}</div></div>
    <div class="scale"><span>picked: <b style="color:${node}">node</b> <b style="color:${left}">left</b> <b style="color:${right}">right</b>;
    volume <b style="color:#ff8c00">edges</b>, <b style="color:#ffe066">window</b></span></div>`;
  inset(rs);
}

// The heat map flat, as the window sees it (x right, y up), beside the 3-D one.
function inset(scale) {
  const c = state.case, grid = c.heat[$("ray-cost").value], bins = c.heat.bins;
  const canvas = $("inset-map"), g = canvas.getContext("2d");
  const image = g.createImageData(bins, bins);
  const colour = new THREE.Color();
  grid.forEach((value, i) => {
    if (value === null) return;
    const row = bins - 1 - Math.floor(i / bins);  // grid row 0 is y = -h: the bottom
    const o = 4 * (row * bins + (i % bins));
    ramp(scale.of(value), colour);
    image.data.set([colour.r * 255, colour.g * 255, colour.b * 255, 255], o);
  });
  canvas.width = bins;
  canvas.height = bins;
  g.putImageData(image, 0, 0);
  $("inset-caption").textContent = c.area.kind === "point"
    ? "window (image plane, x right, y up); in 3-D on the frustum's far face"
    : "window (x right, y up), as drawn on the area's rectangle";
}

// How many of the volume's 8 corners the camera sees (inside the picture, in front of it).
function cornersInView() {
  let n = 0;
  for (const p of state.case.area.corners) {
    const v = new THREE.Vector3(...p).project(camera);
    if (Math.abs(v.x) <= 1 && Math.abs(v.y) <= 1 && v.z > -1 && v.z < 1) n++;
  }
  return n;
}

function showDepth() {
  const bvh = state.case.bvhs[state.bvh];
  const written = bvh.levels.length - 2;
  const more = written < bvh.depth ? ` (levels 0-${written} of 0-${bvh.depth} written)` : "";
  $("depth-value").textContent = `${state.depth}: ${bvh.levels[state.depth + 1] - bvh.levels[state.depth]} nodes${more}`;
}

async function showBvh(index) {
  state.bvh = index;
  const bvh = state.case.bvhs[index];
  state.table = await loadTable(state.manifest, "bvh", bvh.file);
  const depth = $("depth");
  depth.max = String(bvh.levels.length - 2);
  state.depth = Math.min(state.depth, bvh.levels.length - 2);
  depth.value = String(state.depth);
  showDepth();
  state.picked = 0;
  drawBoxes();
}

async function showCase(id) {
  const c = state.manifest.cases.find((x) => x.id === id);
  state.case = c;
  $("status").textContent = `loading ${id}…`;
  const [mesh, cells, rays] = await Promise.all([meshFor(c.scene), loadTable(state.manifest, "cells", c.top_level.file),
                                                 loadTable(state.manifest, "rays", c.rays.file)]);
  state.cells = cells;
  state.rays = rays;
  if (state.objects.mesh !== mesh) {
    if (state.objects.mesh) scene.remove(state.objects.mesh);
    state.objects.mesh = mesh;
    mesh.visible = state.layers.mesh;
    scene.add(mesh);
  }
  state.radius = frame(c);
  setObject("volume", volumeLayer(c.area));
  const others = new THREE.Group();
  const seen = new Set([c.area.name]);
  for (const o of state.manifest.cases) {
    if (o.scene !== c.scene || seen.has(o.area.name)) continue;
    seen.add(o.area.name);
    others.add(volumeLayer(o.area, 0x8a7a66));
  }
  setObject("others", others);
  setObject("cells", cellsLayer(cells));
  $("bvh").innerHTML = c.bvhs.map((b, i) => `<option value="${i}">${b.name}: ${b.heuristic} ${b.orientation}, ${b.nodes} nodes</option>`).join("");
  $("bvh").value = String(Math.min(state.bvh, c.bvhs.length - 1));
  drawVisibility();
  drawRays();
  await showBvh(Number($("bvh").value));
  const s = c.summary;
  const cellNote = c.top_level.rows < c.top_level.cell_count ? ` (${c.top_level.rows} drawn)` : "";
  $("summary").innerHTML = `<h2>case</h2><table>
    <tr><th>scene</th><td>${c.scene}, ${state.manifest.scenes[c.scene].triangles} triangles</td></tr>
    <tr><th>area</th><td>${c.area.name} (${c.area.kind})</td></tr>
    <tr><th>rays</th><td>${s.rays}, ${fmt(100 * s.resolved_locally, 4)}% resolved locally (${rays.rows} drawn)</td></tr>
    <tr><th>cost per ray</th><td>closest ${fmt(s.closest_cost)}, all hits ${fmt(s.all_hits_cost)}</td></tr>
    <tr><th>index</th><td>${c.top_level.kind}, ${c.top_level.cell_count} cells${cellNote}</td></tr>
    ${c.bvhs.map((b) => `<tr><th>${b.name}</th><td>PAH ${fmt(b.pah_cost)}, SAH ${fmt(b.sah_cost)}, depth ${b.depth}</td></tr>`).join("")}
    </table>`;
  $("status").textContent = "";
  state.shown = id;
  const url = new URL(window.location.href);
  url.searchParams.set("case", id);
  window.history.replaceState(null, "", url);
}

function pick(event) {
  const boxes = state.objects.boxes;
  if (!boxes || !boxes.visible) return;
  const rect = renderer.domElement.getBoundingClientRect();
  const pointer = new THREE.Vector2(((event.clientX - rect.left) / rect.width) * 2 - 1, -((event.clientY - rect.top) / rect.height) * 2 + 1);
  const ray = new THREE.Raycaster();
  ray.setFromCamera(pointer, camera);
  const hits = ray.intersectObject(boxes.userData.solid);
  if (hits.length === 0) return;
  // The smallest box under the pointer: big boxes enclose the rest.
  let best = hits[0];
  const volume = (h) => { const t = state.table, r = boxes.userData.solid.userData.first + h.instanceId;
    return (t.get(r, "hi_x") - t.get(r, "lo_x")) * (t.get(r, "hi_y") - t.get(r, "lo_y")) * (t.get(r, "hi_z") - t.get(r, "lo_z")); };
  for (const h of hits) if (volume(h) < volume(best)) best = h;
  state.picked = boxes.userData.solid.userData.first + best.instanceId;
  drawPicked();
}

function move(where) {
  const t = state.table;
  let target = -1;
  if (where === "parent") {
    for (let r = 0; r < t.rows; r++) if (t.get(r, "left") === state.picked || t.get(r, "right") === state.picked) target = r;
  } else target = t.get(state.picked, where);
  if (target < 0) return;
  state.picked = target;
  const d = t.get(target, "depth");
  if (d === state.depth) return drawPicked();
  state.depth = d;
  $("depth").value = String(d);
  showDepth();
  drawBoxes();  // draws the picked node too: it lies on the new level
}

// The number of canvas pixels that differ from the background, after a fresh render.
function drawnPixels() {
  const gl = renderer.getContext();
  const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
  const target = new Uint8Array(4);
  renderer.clear();
  gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, target);  // the background as drawn
  render();
  const pixels = new Uint8Array(w * h * 4);
  gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
  let n = 0;
  for (let i = 0; i < pixels.length; i += 4)
    if (Math.abs(pixels[i] - target[0]) + Math.abs(pixels[i + 1] - target[1]) + Math.abs(pixels[i + 2] - target[2]) > 6) n++;
  return n;
}

function controlsSetup() {
  const layers = $("layers");
  for (const [key, label] of LAYERS) {
    const id = `layer-${key}`;
    layers.insertAdjacentHTML("beforeend", `<label><input type="checkbox" id="${id}" ${state.layers[key] ? "checked" : ""}/> ${label}</label>`);
    $(id).addEventListener("change", (e) => {
      state.layers[key] = e.target.checked;
      if (state.objects[key]) state.objects[key].visible = e.target.checked;
      if (key === "visibility") legend();
      render();
    });
  }
  $("case").addEventListener("change", (e) => showCase(e.target.value));
  $("bvh").addEventListener("change", (e) => showBvh(Number(e.target.value)));
  $("depth").addEventListener("input", (e) => {
    state.depth = Number(e.target.value);
    showDepth();
    drawBoxes();
  });
  $("box-colour").addEventListener("change", drawBoxes);
  $("ray-cost").addEventListener("change", drawRays);
  $("to-parent").addEventListener("click", () => move("parent"));
  $("to-left").addEventListener("click", () => move("left"));
  $("to-right").addEventListener("click", () => move("right"));
  window.addEventListener("keydown", (e) => {
    if (e.target.tagName === "SELECT" || e.target.tagName === "INPUT") return;
    if (e.key === "p") move("parent");
    if (e.key === "l") move("left");
    if (e.key === "r") move("right");
  });
  let down = null;
  renderer.domElement.addEventListener("pointerdown", (e) => { down = [e.clientX, e.clientY]; });
  renderer.domElement.addEventListener("pointerup", (e) => {
    if (down && Math.hypot(e.clientX - down[0], e.clientY - down[1]) < 4) pick(e);
  });
  window.addEventListener("resize", resize);
}

async function start() {
  controlsSetup();
  resize();
  state.manifest = await loadManifest();
  $("run-name").textContent = state.manifest.name;
  document.title = `bvhlab: ${state.manifest.name}`;
  $("case").innerHTML = state.manifest.cases.map((c) => `<option value="${c.id}">${c.id}</option>`).join("");
  const asked = new URLSearchParams(window.location.search).get("case");
  const chosen = state.manifest.cases.find((c) => c.id === asked) ?? state.manifest.cases.find((c) => c.name === asked) ?? state.manifest.cases[0];
  if (asked && chosen.id !== asked && chosen.name !== asked) $("status").textContent = `no case '${asked}'; showing ${chosen.id}`;
  $("case").value = chosen.id;
  await showCase(chosen.id);
}

const ready = start().catch((e) => {
  $("status").textContent = `error: ${e.message}`;
  throw e;
});

window.bvhlab = {
  ready,
  drawnPixels,
  cornersInView,
  state: () => ({
    case: state.case?.id, shown: state.shown, bvh: state.case?.bvhs[state.bvh].name, depth: state.depth, picked: state.picked,
    boxes: state.objects.boxes?.visible ? state.objects.boxes.userData.count : 0,
    cells: state.objects.cells?.visible ? state.objects.cells.userData.count : 0,
    visibility: state.objects.visibility?.visible ? state.objects.visibility.userData.count : 0,
    rays: ["raysLocal", "raysFallback"].reduce((n, k) => n + (state.objects[k]?.visible ? state.objects[k].userData.count : 0), 0),
    layers: { ...state.layers },
  }),
};
